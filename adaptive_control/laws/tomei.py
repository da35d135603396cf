"""Law C: Tomei's robust adaptive law with nonlinear damping, paper eq. (30)-(31).

With the standard reference velocity ``q_r_dot = q_d_dot - Lambda q_tilde`` (so
``s = q_tilde_dot + Lambda q_tilde``) and ``Y_a = Y(q, q_dot, q_r_dot, q_r_ddot)`` of (27),
control (30) is (SPEC 7)::

    tau = Y_a (theta_0 + theta_hat) - K_p s - k_s s - k_y Y_a Y_a^T s - q_tilde,  theta_0 = 0

(the paper prints ``k = 15`` for both damping gains; they are the two parameters
``tomei.k_s`` and ``tomei.k_y``). ``- q_tilde`` cancels the cross term of the Lyapunov function
with ``1/2 q_tilde^T q_tilde``; ``- k_y Y_a Y_a^T s`` is nonlinear damping against
``theta_tilde``; ``- k_s s`` damping against disturbances.

Adaptation (31), a smooth projection onto the ball ``||theta_hat|| <= theta_M + eps``
(``theta_M = ||M - m||``)::

    p(theta_hat) = (theta_hat^T theta_hat - theta_M^2) / (eps^2 + 2 eps theta_M)
    p_theta      = dp / dtheta_hat = 2 theta_hat / (eps^2 + 2 eps theta_M)
    pi           = -Gamma^-1 Y_a^T s                                    (Gamma = diag(gamma0))
    theta_hat_dot = pi                                   if p <= 0 or p_theta^T pi <= 0
                  = pi - p (p_theta^T pi) Gamma^-1 p_theta / (p_theta^T Gamma^-1 p_theta)
                                                         otherwise

``p = 0`` on the sphere of radius ``theta_M`` and ``p = 1`` on the sphere of radius
``theta_M + eps``. For ``Gamma = gamma I`` (the paper's ``Gamma = 0.1 I``) the second branch is
exactly SPEC 7's ``-Gamma^-1 G Y_a^T s`` with ``G = I - p p_theta p_theta^T / ||p_theta||^2``.
For a non-scalar ``Gamma`` the printed form does not keep the ball invariant (its radial
component ``p_theta^T Gamma^-1 G Y_a^T s`` has no sign), and ``G pi`` keeps the ball but not the
Lyapunov argument. The ``Gamma^-1``-weighted form used here (Pomet & Praly's) keeps both:
``p_theta^T theta_hat_dot = (1 - p) p_theta^T pi``, which is ``<= 0`` for ``p >= 1``, and the
correction ``theta_hat_dot - pi = -c Gamma^-1 p_theta`` (``c >= 0``) gives
``theta_tilde^T Gamma (theta_hat_dot - pi) = -c p_theta^T (theta_hat - theta) <= 0`` for every
``theta`` in the ball ``p(theta) <= 0`` (convexity of ``p``), so the projection never increases
``1/2 theta_tilde^T Gamma theta_tilde``.

Discretisation (the controller, :meth:`Tomei.update`)
------------------------------------------------------
Over the period ``T`` ending at this sample, with the signals of the new sample (the
base-class protocol):

1. ``s``, ``Y_a`` from the new measurement; ``pi = -Gamma^-1 Y_a^T s``;
2. ``v`` = the right-hand side of (31) at the old ``theta_hat`` and this ``pi``;
3. ``theta_hat+ = theta_hat + T v`` (explicit Euler), then, only if
   ``||theta_hat+|| > R = theta_M + eps``, ``theta_hat+ <- R theta_hat+ / ||theta_hat+||``;
4. ``tau`` from (30) with ``theta_hat+``.

What is exact: the continuous law keeps ``p <= 1``, i.e. ``||theta_hat|| <= R``, but the Euler
step alone does not: inside the shell ``0 < p < 1`` it may overshoot the sphere ``p = 1``
radially when ``T`` is large, and even on it the tangential part of ``v`` raises the norm by
``T^2 ||v||^2 / (2 R)`` per step. Step 3's radial projection (the closest point of the ball)
removes exactly that excess, so ``||theta_hat|| <= theta_M + eps`` holds at every sample to
floating-point rounding (relative 1e-15), for any ``T``; it is inactive whenever the Euler step
stays in the ball, so elsewhere the scheme is the plain Euler step of (31). The signal
``clamped`` is 1 at the samples where it acted. An initial estimate outside the ball
(``theta_hat0`` or one carried over at a law swap) is projected onto it at construction and at
:meth:`~AdaptiveLaw.reset`, and so is the current estimate when :meth:`configure` shrinks the
ball (31 is only defined for ``p <= 1``).

No stiffness fix is attempted: ``k_y Y_a Y_a^T`` is a state-dependent gain on ``s`` of order
``k_y ||Y_a||^2`` (1e4 at the paper's values), and whether it survives a 1 kHz zero-order hold
is a result of the comparison (SPEC 9). The signal ``k_y_YYT`` (``k_y ||Y_a Y_a^T||_2``) shows
how stiff the term is at each sample.

Continuous time (:meth:`Tomei.ct_rhs`): state ``x = theta_hat``, right-hand side (31).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..trajectory import Reference
from ..config.schema import Param, gt
from .base import AdaptiveLaw, CommonGains, default_model, law_values, per_joint, sliding_variable


#: the law's gains (its section of the controller's schema), eq. (30)-(31)
PARAMETERS = (
    Param('tomei.k_s', 'double', 'Tomei: damping gain k of - k s, eq. (30)', range=(0.0, 1.0e9),
          validators=(gt(0.0),), group='gains'),
    Param('tomei.k_y', 'double', 'Tomei: nonlinear damping gain k of - k Y_a Y_a^T s, eq. (30)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('tomei.eps', 'double', 'Tomei: eps of the smooth projection p(theta_hat), eq. (31)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
)


class Tomei(AdaptiveLaw):
    """Tomei law (30)-(31); see the module docstring for the equations and scheme.

    Parameters
    ----------
    common : CommonGains
        ``K_p``, ``Lambda``, ``Gamma = diag(gamma0)``, ``theta_hat0`` and the bounds (through
        ``theta_M = ||M - m||``).
    model : RobotModel
        The arm (regressor ``Y_a``).
    k_s : float
        Linear damping gain (> 0; 15 as printed).
    k_y : float
        Nonlinear damping gain of ``k_y Y_a Y_a^T s`` (> 0; 15 as printed).
    eps : float
        Width of the projection shell (> 0; 0.01 as printed).
    """

    name = 'tomei'

    @staticmethod
    def _signal_names(n: int, p: int) -> tuple[str, ...]:
        return (per_joint('s', n) + ('p', 'theta_hat_norm', 'projecting', 'clamped')
                + per_joint('tau_y', n) + ('Y_a_norm', 'k_y_YYT'))

    def __init__(self, common: CommonGains, model, k_s: float = 15.0, k_y: float = 15.0,
                 eps: float = 0.01):
        super().__init__(common, model)
        self._set_gains(common, float(k_s), float(k_y), float(eps))
        self._project_ball(self._theta_hat)

    # --- parameters ------------------------------------------------------------------------
    @staticmethod
    def _validate(p: dict, model) -> tuple[CommonGains, float, float, float]:
        common = CommonGains.from_params(p, model)
        v = law_values(PARAMETERS, p, common)
        k_s, k_y, eps = (float(v[f'tomei.{k}']) for k in ('k_s', 'k_y', 'eps'))
        return common, k_s, k_y, eps

    @classmethod
    def from_params(cls, p: dict, model=None) -> 'Tomei':
        """Build from flat parameters: the common gains, ``tomei.k_s``, ``.k_y`` and ``.eps``."""
        model = default_model(p) if model is None else model
        common, k_s, k_y, eps = cls._validate(p, model)
        return cls(common, model, k_s, k_y, eps)

    def configure(self, p: dict) -> None:
        """Set new gains from flat parameters; ``theta_hat`` is kept.

        Everything is validated before anything changes. If the ball shrinks below the
        current estimate, the estimate is projected onto it.
        """
        common, k_s, k_y, eps = self._validate(p, self.model)
        self._set_gains(common, k_s, k_y, eps)
        self._project_ball(self._theta_hat)

    def _set_gains(self, common: CommonGains, k_s: float, k_y: float, eps: float) -> None:
        self.common = common
        self.k_s = k_s
        self.k_y = k_y
        self.eps = eps
        self.theta_M = common.theta_M
        #: radius of the invariant ball, ``theta_M + eps`` (``p = 1`` on its boundary)
        self.radius = self.theta_M + eps
        self._p_den = eps * eps + 2.0 * eps * self.theta_M
        self._gamma_inv = 1.0 / common.gamma0
        self._K_s = common.K_p + k_s

    # --- the projection --------------------------------------------------------------------
    def p_function(self, theta_hat) -> float:
        """``p(theta_hat) = (theta_hat^T theta_hat - theta_M^2) / (eps^2 + 2 eps theta_M)``."""
        th = np.asarray(theta_hat, dtype=float)
        return (float(th @ th) - self.theta_M ** 2) / self._p_den

    def projected_rate(self, theta_hat: np.ndarray, pi: np.ndarray,
                       p: float | None = None) -> tuple[np.ndarray, bool]:
        """Right-hand side of (31) and whether the projection branch is active.

        ``p`` is ``p(theta_hat)`` if the caller already has it.
        """
        if p is None:
            p = self.p_function(theta_hat)
        if p <= 0.0:
            return pi, False
        # p_theta = 2 theta_hat / p_den; only its direction matters below
        radial = float(theta_hat @ pi)
        if radial <= 0.0:
            return pi, False
        g_th = self._gamma_inv * theta_hat
        return pi - (p * radial / float(theta_hat @ g_th)) * g_th, True

    def _project_ball(self, theta_hat: np.ndarray) -> bool:
        """Radially project ``theta_hat`` (in place) onto ``||theta_hat|| <= radius``."""
        norm = math.sqrt(float(theta_hat @ theta_hat))
        if norm > self.radius:
            theta_hat *= self.radius / norm
            return True
        return False

    # --- state -----------------------------------------------------------------------------
    def _reset_states(self, q: np.ndarray, q_dot: np.ndarray) -> None:
        self._project_ball(self._theta_hat)

    # --- the law at one instant -------------------------------------------------------------
    def _sample(self, q, q_dot, ref: Reference):
        """``(s, q_tilde, Y_a)`` with ``s = q_tilde_dot + Lambda q_tilde``."""
        q = np.asarray(q, dtype=float)
        q_dot = np.asarray(q_dot, dtype=float)
        q_tilde, _, q_r_dot, q_r_ddot, s = sliding_variable(self.common, q, q_dot, ref)
        return s, q_tilde, self.model.Y_a(q, q_dot, q_r_dot, q_r_ddot)

    def _torque(self, Y_a: np.ndarray, s, q_tilde, Yts: np.ndarray, theta_hat: np.ndarray):
        """``(tau, tau_y)`` of (30), ``tau_y = -k_y Y_a Y_a^T s``; ``Yts = Y_a^T s``."""
        tau_y = -self.k_y * (Y_a @ Yts)
        tau = Y_a @ theta_hat - self._K_s * s + tau_y - q_tilde
        return tau, tau_y

    def _signal_values(self, s, nn, projecting, clamped, tau_y, Y_a,
                       out: np.ndarray) -> np.ndarray:
        """Fill ``out`` with the signals (``nn = theta_hat^T theta_hat``)."""
        YYT = Y_a @ Y_a.T
        out[:] = np.concatenate([
            s, [(nn - self.theta_M ** 2) / self._p_den, math.sqrt(nn), float(projecting),
                float(clamped)], tau_y,
            [math.sqrt(float(np.trace(YYT))), self.k_y * float(np.linalg.eigvalsh(YYT)[-1])]])
        return out

    # --- discrete time ---------------------------------------------------------------------
    def update(self, t: float, q, q_dot, ref: Reference, dt: float,
               tau_applied=None) -> np.ndarray:
        """Advance ``theta_hat`` over ``dt`` (module docstring), return ``tau`` of (30).

        ``tau_applied`` is not used: this law has no torque filter.
        """
        s, q_tilde, Y_a = self._sample(q, q_dot, ref)
        Yts = Y_a.T @ s
        th = self._theta_hat
        projecting = clamped = False
        if dt > 0.0:
            p_old = (float(th @ th) - self.theta_M ** 2) / self._p_den
            v, projecting = self.projected_rate(th, Yts * -self._gamma_inv, p_old)
            th += dt * v                                       # explicit Euler of (31)
            clamped = self._project_ball(th)                   # exact ball invariant
        tau, tau_y = self._torque(Y_a, s, q_tilde, Yts, th)
        self._tau = tau
        self._signal_values(s, float(th @ th), projecting, clamped, tau_y, Y_a, self._signals)
        return tau.copy()

    # --- continuous time -------------------------------------------------------------------
    def ct_initial(self, q, q_dot) -> np.ndarray:
        """``theta_hat``, projected onto the ball ``||theta_hat|| <= theta_M + eps``."""
        th = self._theta_hat.copy()
        self._project_ball(th)
        return th

    def _ct_parts(self, x, q, q_dot, ref):
        theta_hat = np.asarray(x[:self.p], dtype=float)
        s, q_tilde, Y_a = self._sample(q, q_dot, ref)
        Yts = Y_a.T @ s
        v, projecting = self.projected_rate(theta_hat, Yts * -self._gamma_inv)
        tau, tau_y = self._torque(Y_a, s, q_tilde, Yts, theta_hat)
        return theta_hat, Y_a, s, v, projecting, tau, tau_y

    def ct_rhs(self, t: float, x: np.ndarray, q, q_dot, ref: Reference,
               apply: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(tau_applied, theta_hat_dot)`` of (30)-(31) at the state ``x = theta_hat``."""
        _, _, _, v, _, tau, _ = self._ct_parts(x, q, q_dot, ref)
        return apply(tau), v

    def ct_signals(self, t: float, x: np.ndarray, q, q_dot, ref: Reference) -> np.ndarray:
        """Signals (as :meth:`signals`) at a continuous-time state (``clamped`` is 0)."""
        theta_hat, Y_a, s, _, projecting, _, tau_y = self._ct_parts(x, q, q_dot, ref)
        return self._signal_values(s, float(theta_hat @ theta_hat), projecting, False, tau_y,
                                   Y_a, np.empty(len(self.signal_names)))
