"""Studies: plain functions over the simulator (no ROS).

They answer a question a controls engineer asks before choosing a law. Each module has a
``main`` for ``python -m``.
"""
