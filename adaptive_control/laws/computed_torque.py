"""Baseline: computed torque with the true parameters, the oracle bound (not adaptive).

Inverse dynamics control (Luh, Walker & Paul 1980; Craig, *Introduction to Robotics*, Sec.
10.4; Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, Sec. 8.3): cancel the
dynamics (1) with the exact model and impose linear error dynamics. With the gains of the
other laws, the commanded acceleration is ``q_r_ddot`` and the feedback ``-K_p s``::

    q_r_dot  = q_d_dot - Lambda q_tilde,   q_r_ddot = q_d_ddot - Lambda q_tilde_dot
    tau      = H(q) q_r_ddot + C(q, q_dot) q_dot + D q_dot + f_c(q_dot) + g(q) - K_p s
             = Y(q, q_dot, q_dot, q_r_ddot) theta - K_p s

(``Y`` the regressor (27) evaluated with ``q_r_dot = q_dot``, so ``C``, ``D`` act on the
measured velocity, as in feedback linearisation). Closed loop with the plant the model
describes (no saturation)::

    H(q) s_dot = -K_p s,     q_tilde_dot = -Lambda q_tilde + s

so ``V = 1/2 s^T K_p s`` has ``V_dot = -s^T K_p H^-1 K_p s < 0``: ``s`` and ``q_tilde``
tend to zero exponentially (rates the eigenvalues of ``H^-1 K_p``, what the bandwidth rule
of :class:`~adaptive_control.laws.base.CommonGains` sets), and ``q_tilde(0) = 0``,
``q_tilde_dot(0) = 0`` give ``q_tilde = 0`` for all time. It differs from Slotine-Li with
``theta_hat = theta`` (``Y_a theta - K_p s``, closed loop ``H s_dot + (C + D + K_p) s = 0``)
only in ``C``, ``D`` acting on ``q_dot`` instead of ``q_r_dot``.

``theta`` is the model's nominal parameter vector: the truth of the model's own plant
(``builtin``); against another plant (MuJoCo, a payload) it is the best model known, no
longer an oracle. ``theta_hat`` is this constant ``theta`` (so metrics, plots and bags work
unchanged; ``theta_tilde = 0``); a law swap into this law discards the estimate passed to
:meth:`~AdaptiveLaw.reset`. No internal state: discrete and continuous time are the same map.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..trajectory import Reference
from .base import AdaptiveLaw, CommonGains, default_model, per_joint, sliding_variable


class ComputedTorque(AdaptiveLaw):
    """Computed torque ``Y(q, q_dot, q_dot, q_r_ddot) theta - K_p s`` (module docstring).

    Signals: ``s_1 .. s_n``.

    Parameters
    ----------
    common : CommonGains
        ``K_p`` and ``Lambda`` (the adaptation gains and bounds are not used).
    model : RobotModel
        The arm; its ``theta`` are the true parameters.
    """

    name = 'computed_torque'

    @staticmethod
    def _signal_names(n: int, p: int) -> tuple[str, ...]:
        return per_joint('s', n)

    def __init__(self, common: CommonGains, model):
        super().__init__(common, model)
        #: the true parameters (the model's)
        self.theta = np.asarray(model.theta, dtype=float).copy()
        self._theta_hat = self.theta.copy()

    @classmethod
    def from_params(cls, p: dict, model=None) -> 'ComputedTorque':
        """Build from flat parameters: ``K_p`` and ``Lambda`` (or ``bandwidth.*``).

        The common gains are validated as for every law (``gamma0``, bounds), so that a swap
        to an adaptive law finds them valid.
        """
        model = default_model(p) if model is None else model
        return cls(CommonGains.from_params(p, model), model)

    def configure(self, p: dict) -> None:
        """Set new ``K_p``, ``Lambda`` from flat parameters, validated first."""
        self.common = CommonGains.from_params(p, self.model)

    def _reset_states(self, q: np.ndarray, q_dot: np.ndarray) -> None:
        self._theta_hat = self.theta.copy()

    def _torque(self, q, q_dot, ref: Reference):
        """``(tau, s)`` at a measurement."""
        q = np.asarray(q, dtype=float)
        q_dot = np.asarray(q_dot, dtype=float)
        _, _, _, q_r_ddot, s = sliding_variable(self.common, q, q_dot, ref)
        tau = self.model.Y_a(q, q_dot, q_dot, q_r_ddot) @ self.theta - self.common.K_p * s
        return tau, s

    def update(self, t: float, q, q_dot, ref: Reference, dt: float,
               tau_applied=None) -> np.ndarray:
        """Return ``tau`` of the module docstring (no state; ``dt``, ``tau_applied`` unused)."""
        tau, s = self._torque(q, q_dot, ref)
        self._tau = tau
        self._signals[:] = s
        return tau.copy()

    def ct_initial(self, q, q_dot) -> np.ndarray:
        """``theta`` (constant: its derivative is zero)."""
        return self.theta.copy()

    def ct_rhs(self, t: float, x: np.ndarray, q, q_dot, ref: Reference,
               apply: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(tau_applied, 0)``: the static law at the state."""
        return apply(self._torque(q, q_dot, ref)[0]), np.zeros(self.p)

    def ct_signals(self, t: float, x: np.ndarray, q, q_dot, ref: Reference) -> np.ndarray:
        """Signals (as :meth:`signals`) at a continuous-time state."""
        return self._torque(q, q_dot, ref)[1]
