"""Test support shipped with the package (no pytest import: usable from benchmarks and scripts).

- :mod:`adaptive_control.testing.harness` -- the process-level ROS 2 harness: isolated
  domains, real node processes, a test node that spins until something holds. The pytest
  fixtures built on it live in the repository's ``test/conftest.py``.
"""
