"""Simulated arms (plants). ``mujoco``: :class:`~adaptive_control.plants.mujoco.MujocoPlant`."""
