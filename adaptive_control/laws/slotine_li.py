"""Baseline: Slotine & Li's adaptive control (1987), with the bound projection of law B.

J.-J. E. Slotine and W. Li, "On the adaptive control of robot manipulators", Int. J. Robotics
Research 6(3), 1987; Slotine & Li, *Applied Nonlinear Control* (1991), Section 9.2. With the
standard reference velocity ``q_r_dot = q_d_dot - Lambda q_tilde`` (so
``s = q_tilde_dot + Lambda q_tilde``) and ``Y_a = Y(q, q_dot, q_r_dot, q_r_ddot)`` of the
paper's (27)::

    tau           = Y_a theta_hat - K_p s                      (the paper's control (3))
    pi            = -Gamma^-1 Y_a^T s,                          Gamma = diag(gamma0)
    theta_hat_dot = pi, except 0 where theta_hat_i is at a bound and pi_i points outward

The projection is law B's (29) (:mod:`.yao_tomizuka`): the discontinuous projection onto the
box ``[m, M]``. Slotine-Li is law B without its robust term ``tau_a`` and without the integral
``z`` in ``s``, and law A without the prediction error, ``rho`` and ``f_b``.

Lyapunov function (for the plant the model describes, no saturation)::

    V = 1/2 s^T H s + 1/2 theta_tilde^T Gamma theta_tilde,     theta_tilde = theta_hat - theta
    V_dot = -s^T (K_p + D) s   (+ a term <= 0 while the projection acts)

from ``H s_dot + (C + D + K_p) s = Y_a theta_tilde`` and the skew symmetry of ``H_dot - 2 C``;
each active bound adds ``-gamma_i theta_tilde_i pi_i <= 0``. Hence ``V`` is non-increasing,
``s`` and ``q_tilde`` tend to zero, and ``theta_hat`` converges to ``theta`` only under
persistent excitation.

Discretisation (the controller, :meth:`SlotineLi.update`), as law B: over the period ``T``
ending at this sample, with the signals of the new sample, ``theta_hat+ = clip(theta_hat + T
pi, m, M)`` (explicit Euler of the projected law; ``m <= theta_hat <= M`` holds exactly at
every sample), then ``tau`` with ``theta_hat+``. An initial estimate outside the box is
projected onto it at construction, at :meth:`~AdaptiveLaw.reset` and when :meth:`configure`
changes the bounds.

Continuous time (:meth:`SlotineLi.ct_rhs`): state ``x = theta_hat``.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..trajectory import Reference
from .base import AdaptiveLaw, CommonGains, default_model, per_joint, sliding_variable


def clip_box(theta_hat: np.ndarray, m: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Project ``theta_hat`` onto the box ``[m, M]`` in place (exact in floating point)."""
    np.maximum(theta_hat, m, out=theta_hat)
    np.minimum(theta_hat, M, out=theta_hat)
    return theta_hat


def box_rate(theta_hat: np.ndarray, pi: np.ndarray, m: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Projected rate of law B's (29): ``pi`` with its outward components zeroed at a bound."""
    out = ((theta_hat >= M) & (pi > 0.0)) | ((theta_hat <= m) & (pi < 0.0))
    return np.where(out, 0.0, pi)


def n_at_bound(theta_hat: np.ndarray, m: np.ndarray, M: np.ndarray) -> int:
    """Return the number of components of ``theta_hat`` at (or beyond) a bound."""
    return int(np.count_nonzero((theta_hat <= m) | (theta_hat >= M)))


class SlotineLi(AdaptiveLaw):
    """Slotine-Li adaptive law with box projection; equations in the module docstring.

    Signals: ``s_1 .. s_n``; ``n_at_bound`` (components of ``theta_hat`` at a bound).

    Parameters
    ----------
    common : CommonGains
        ``K_p``, ``Lambda``, ``Gamma = diag(gamma0)``, ``theta_hat0`` and the bounds ``m, M``.
    model : RobotModel
        The arm (regressor ``Y_a``).
    """

    name = 'slotine_li'

    @staticmethod
    def _signal_names(n: int, p: int) -> tuple[str, ...]:
        return per_joint('s', n) + ('n_at_bound',)

    def __init__(self, common: CommonGains, model):
        super().__init__(common, model)
        self._set_common(common)
        clip_box(self._theta_hat, common.m, common.M)

    # --- parameters ------------------------------------------------------------------------
    @classmethod
    def from_params(cls, p: dict, model=None) -> 'SlotineLi':
        """Build from flat parameters: the common gains only.

        That is ``K_p``, ``Lambda`` (or ``bandwidth.*``), ``gamma0``, ``theta_hat0``,
        ``bounds.*``; Slotine-Li has no gains of its own.
        """
        model = default_model(p) if model is None else model
        return cls(CommonGains.from_params(p, model), model)

    def configure(self, p: dict) -> None:
        """Set new gains from flat parameters; ``theta_hat`` is kept (projected onto the box)."""
        self._set_common(CommonGains.from_params(p, self.model))
        clip_box(self._theta_hat, self.common.m, self.common.M)

    def _set_common(self, common: CommonGains) -> None:
        self.common = common
        self._gamma_inv = 1.0 / common.gamma0

    def _reset_states(self, q: np.ndarray, q_dot: np.ndarray) -> None:
        clip_box(self._theta_hat, self.common.m, self.common.M)

    # --- the law at one instant -------------------------------------------------------------
    def _sample(self, q, q_dot, ref: Reference):
        """``(s, Y_a)`` at a measurement."""
        q = np.asarray(q, dtype=float)
        q_dot = np.asarray(q_dot, dtype=float)
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(self.common, q, q_dot, ref)
        return s, self.model.Y_a(q, q_dot, q_r_dot, q_r_ddot)

    def _pi(self, Y_a: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``pi = -Gamma^-1 Y_a^T s``."""
        return (Y_a.T @ s) * -self._gamma_inv

    def _signal_values(self, s, theta_hat, out: np.ndarray) -> np.ndarray:
        out[:self.n] = s
        out[self.n] = n_at_bound(theta_hat, self.common.m, self.common.M)
        return out

    # --- discrete time ---------------------------------------------------------------------
    def update(self, t: float, q, q_dot, ref: Reference, dt: float,
               tau_applied=None) -> np.ndarray:
        """Advance ``theta_hat`` over ``dt`` (projected Euler), return ``tau``.

        ``tau = Y_a theta_hat+ - K_p s``; ``tau_applied`` is not used.
        """
        s, Y_a = self._sample(q, q_dot, ref)
        th = self._theta_hat
        if dt > 0.0:
            th += dt * self._pi(Y_a, s)
            clip_box(th, self.common.m, self.common.M)
        self._tau = tau = Y_a @ th - self.common.K_p * s
        self._signal_values(s, th, self._signals)
        return tau.copy()

    # --- continuous time -------------------------------------------------------------------
    def ct_initial(self, q, q_dot) -> np.ndarray:
        """``theta_hat`` projected onto ``[m, M]``."""
        return clip_box(self._theta_hat.copy(), self.common.m, self.common.M)

    def ct_rhs(self, t: float, x: np.ndarray, q, q_dot, ref: Reference,
               apply: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(tau_applied, theta_hat_dot)`` at the state ``x = theta_hat``."""
        s, Y_a = self._sample(q, q_dot, ref)
        tau = Y_a @ x - self.common.K_p * s
        return apply(tau), box_rate(x, self._pi(Y_a, s), self.common.m, self.common.M)

    def ct_signals(self, t: float, x: np.ndarray, q, q_dot, ref: Reference) -> np.ndarray:
        """Signals (as :meth:`signals`) at a continuous-time state."""
        s, _ = self._sample(q, q_dot, ref)
        return self._signal_values(s, x, np.empty(len(self.signal_names)))
