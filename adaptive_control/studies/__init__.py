"""Studies: plain functions over the simulator that answer a question a controls engineer asks
before choosing a law (no ROS). Each module has a ``main`` for ``python -m``."""
