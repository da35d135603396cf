"""What every simulated arm (plant) offers the simulator and the ``sim_plant`` node.

A plant holds the state ``(q, q_dot)`` of an n-joint arm and integrates it over one
controller period with the torque held constant (zero-order hold), after saturating it at the
arm's effort limits::

    plant = make_plant('mujoco', model, q0, q_dot0)
    tau_applied = plant.step(tau, dt)          # hold saturate(tau) for dt seconds
    plant.q, plant.q_dot                       # the state at the end of the period
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


def saturate(tau, tau_max) -> np.ndarray:
    """Return ``clip(tau, -tau_max, tau_max)`` element-wise.

    ``np.clip`` semantics: NaN passes, an infinite limit does not clip.
    """
    tau_max = np.asarray(tau_max, dtype=float)
    return np.clip(np.asarray(tau, dtype=float), -tau_max, tau_max)


class Plant(ABC):
    """An n-joint arm integrated with the torque held between samples.

    Attributes
    ----------
    model : RobotModel
        The arm (joint names, effort limits).
    q, q_dot : (n,) arrays
        Current state (read them; :meth:`reset` sets them).
    tau_applied : (n,) array
        The torque applied during the last :meth:`step` (after saturation).
    saturate : bool
        Clip commanded torques at ``model.tau_max``.
    substeps : int
        Integration steps per :meth:`step`.
    """

    #: short name of the plant kind (``builtin``, ``pinocchio``, ``mujoco``)
    kind: str

    def __init__(self, model, q0=None, q_dot0=None, substeps: int = 10, saturate: bool = True):
        if int(substeps) < 1:
            raise ValueError(f"parameter 'substeps': must be >= 1, got {substeps}")
        self.model = model
        self.substeps = int(substeps)
        self.saturate = bool(saturate)
        self._tau_max = np.asarray(model.tau_max, dtype=float)
        self.tau_applied = np.zeros(model.n)
        self.reset(np.zeros(model.n) if q0 is None else q0,
                   np.zeros(model.n) if q_dot0 is None else q_dot0)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.model.n

    def reset(self, q0, q_dot0) -> None:
        """Set the state (finite, ``n`` values each)."""
        self.q = self.model.check_state('q0', q0).copy()
        self.q_dot = self.model.check_state('q_dot0', q_dot0).copy()
        self.tau_applied = np.zeros(self.n)

    @property
    def tau_max(self) -> np.ndarray:
        """The effort limits it saturates at (a copy)."""
        return np.array(self._tau_max, dtype=float)

    def set_effort_limits(self, tau_max) -> None:
        """Saturate at ``tau_max`` (n values > 0) instead of the model's effort limits."""
        tau_max = np.asarray(tau_max, dtype=float)
        if tau_max.shape != (self.n,) or not np.all(tau_max > 0.0):
            raise ValueError(f"parameter 'tau_max': expected {self.n} values > 0, got "
                             f'{tau_max.tolist()}')
        self._tau_max = tau_max

    def apply(self, tau) -> np.ndarray:
        """Return the torque that reaches the joints for a commanded ``tau`` (saturation)."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,):
            raise ValueError(f'torque: expected {self.n} values, got shape {tau.shape}')
        return saturate(tau, self._tau_max) if self.saturate else tau.copy()

    def step(self, tau, dt: float) -> np.ndarray:
        """Hold ``apply(tau)`` for ``dt`` seconds; return the applied torque."""
        tau_a = self.apply(tau)
        self.tau_applied = tau_a
        self._integrate(tau_a, float(dt))
        return tau_a

    @abstractmethod
    def _integrate(self, tau: np.ndarray, dt: float) -> None:
        """Advance ``q``, ``q_dot`` over ``dt`` with ``tau`` held."""
