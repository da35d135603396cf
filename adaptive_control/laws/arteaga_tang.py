"""Arteaga & Tang (2002): adaptive control with an improved transient performance.

Control (3): ``tau = Y_a theta_hat - K_p s``.

Adaptation (6)-(8)::

    theta_hat_dot = -Gamma(t)^-1 [ Y_a^T s + rho (h + Y_f^T eps) - f_b ]
    Z_dot = -lambda Z + lambda2 Y_f^T Y_f,                       Z(0) = 0
    h_dot = -lambda h + lambda2 Y_f^T eps + Z theta_hat_dot,     h(0) = 0

with ``eps = Y_f theta_hat - tau_f`` (the prediction error), the robust gain (9)
``rho = rho1 ||Y_a^T s|| / (eps1 (lambda_min(P) + eps2)) + rho2``, ``P = Z + Y_f^T Y_f``,
the gain matrix (10) ``gamma_i(t) = (gamma_i(0) - gamma_di) exp(-a_i t) + gamma_di`` (constant
``a_i >= 0``) and the bounding term (11)-(12) ``f_b``.

Implementation form
-------------------
``h`` is carried as ``h = Z theta_hat - r`` with ``r_dot = -lambda r + lambda2 Y_f^T tau_f``,
``r(0) = 0`` (so ``r = Z theta`` and ``h = Z theta_tilde``); then
``h + Y_f^T eps = P theta_hat - b`` with ``b = r + Y_f^T tau_f``. This is algebraically (8)
and avoids differentiating ``theta_hat``.

Discretisation (one call of :meth:`ArteagaTang.update` per sample, period ``T``)
--------------------------------------------------------------------------------
1. Filters: ``w_1, w_2`` exact first-order-hold steps, ``tau_f`` exact zero-order-hold step
   with the applied torque (see :class:`~adaptive_control.model.FilteredRegressor`).
2. ``Z`` and ``r``: exact first-order-hold steps of their linear ODEs (inputs
   ``lambda2 Y_f^T Y_f`` and ``lambda2 Y_f^T tau_f`` linear between samples).
3. ``theta_hat``: the term ``rho Gamma^-1 P theta_hat`` is stiff (``rho`` reaches 1e3-1e4 while
   ``lambda_min(P) ~ 0``, so explicit Euler at 1 kHz diverges). It is taken implicitly with
   ``rho``, ``P``, ``b``, ``Y_a^T s`` frozen at the new sample::

       (Gamma + T rho P) theta_hat+ = Gamma theta_hat - T (Y_a^T s - rho b)

   ``Gamma + T rho P`` is symmetric positive definite, solved by Cholesky: the step is a
   contraction in the ``Gamma``-norm for every ``rho >= 0`` (unconditionally stable).
4. ``f_b`` (11)-(12) acts per component on that nominal increment ``Delta_i``: since
   ``|y_ai^T s + rho (h_i + y_fi^T eps)| = gamma_i |Delta_i| / T`` to first order, the
   continuous law becomes ``Delta_i (1 - kappa_i sigma_i)`` for a move away from the interior
   and ``Delta_i (1 + kappa_i sigma_i)`` for a move towards it. The outward case is solved
   implicitly in ``sigma`` (``x = theta_hat_i + Delta_i (1 - kappa_i sigma_i(x))``, a monotone
   piecewise-linear equation), whose root never passes the point ``sigma = 1 / kappa``: so
   ``L_i <= theta_hat_i <= U_i`` holds exactly in discrete time, for any step size, as
   Theorem 1 a) states for continuous time. A last clip to ``[L, U]`` is a guard only; its
   activations are counted in the ``bound_clips`` signal (expected 0).

The continuous-time right-hand side (:meth:`ArteagaTang.ct_rhs`) is the paper's law as
printed, for ``solve_ivp``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve, eigvalsh

from ..model import N_JOINTS, N_PARAMS, FilteredRegressor, Y, hold_weights
from ..params import as_scalar, as_vector
from ..trajectory import Reference
from .base import AdaptiveLaw, CommonGains, sliding_variable

SIGMA_NAMES = tuple(f'sigma_{i + 1}' for i in range(N_PARAMS))


@dataclass(frozen=True)
class ArteagaTangGains:
    """Gains of law (3), (6)-(12); the paper's Section IV values are in ``config/paper.yaml``."""

    lambda_f: float
    eps1: float
    eps2: float
    rho1: float
    rho2: float
    lambda2: float
    lam: float
    gamma_d: np.ndarray
    a: np.ndarray
    kappa: np.ndarray
    L: np.ndarray
    l: np.ndarray
    u: np.ndarray
    U: np.ndarray

    @classmethod
    def from_params(cls, p: dict, common: CommonGains) -> 'ArteagaTangGains':
        """Validate ``arteaga_tang.*`` parameters against the common bounds ``m``, ``M``."""
        k = 'arteaga_tang.'
        rho1 = as_scalar(k + 'rho1', p[k + 'rho1'], greater_than=2.0)
        gamma_d = np.array(as_vector(k + 'gamma_d', p[k + 'gamma_d'], N_PARAMS, positive=True))
        bad = np.nonzero(gamma_d > common.gamma0)[0]
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"parameter '{k}gamma_d': gamma_d[{i}] = {gamma_d[i]} exceeds "
                             f"gamma0[{i}] = {common.gamma0[i]} (need gamma(0) >= gamma_d > 0)")
        kappa = np.array(as_vector(k + 'kappa', p[k + 'kappa'], N_PARAMS))
        if np.any(kappa <= 1.0):
            raise ValueError(f"parameter '{k}kappa': every kappa_i must be > 1, got "
                             f'{kappa.tolist()}')
        l_margin = as_scalar(k + 'l_margin', p[k + 'l_margin'], positive=True)
        L_margin = as_scalar(k + 'L_margin', p[k + 'L_margin'], positive=True)
        u_margin = as_scalar(k + 'u_margin', p[k + 'u_margin'], positive=True)
        U_margin = as_scalar(k + 'U_margin', p[k + 'U_margin'], positive=True)
        if L_margin <= l_margin:
            raise ValueError(f"parameter '{k}L_margin': need L < l, i.e. L_margin "
                             f'({L_margin}) > l_margin ({l_margin})')
        if U_margin <= u_margin:
            raise ValueError(f"parameter '{k}U_margin': need u < U, i.e. U_margin "
                             f'({U_margin}) > u_margin ({u_margin})')
        return cls(
            lambda_f=as_scalar(k + 'lambda_f', p[k + 'lambda_f'], positive=True),
            eps1=as_scalar(k + 'eps1', p[k + 'eps1'], positive=True),
            eps2=as_scalar(k + 'eps2', p[k + 'eps2'], positive=True),
            rho1=rho1,
            rho2=as_scalar(k + 'rho2', p[k + 'rho2'], positive=True),
            lambda2=as_scalar(k + 'lambda2', p[k + 'lambda2'], positive=True),
            lam=as_scalar(k + 'lambda', p[k + 'lambda'], nonnegative=True),
            gamma_d=gamma_d,
            a=np.array(as_vector(k + 'a', p[k + 'a'], N_PARAMS, nonnegative=True)),
            kappa=kappa,
            L=common.m - L_margin, l=common.m - l_margin,
            u=common.M + u_margin, U=common.M + U_margin,
        )

    def residual_radius(self, common: CommonGains) -> float:
        """Radius of the residual set S of Theorem 1: ``(2 eps1 / rho1) sqrt(gamma_M/gamma_m)``."""
        g_all = np.concatenate([common.gamma0, self.gamma_d])
        return 2.0 * self.eps1 / self.rho1 * math.sqrt(g_all.max() / g_all.min())


def sigma(theta_hat: np.ndarray, g: ArteagaTangGains) -> np.ndarray:
    """``sigma_i`` of (12): 0 inside (l, u), linear ramps in [L, l] and [u, U], 1 outside."""
    lo = np.clip((g.l - theta_hat) / (g.l - g.L), 0.0, 1.0)
    hi = np.clip((theta_hat - g.u) / (g.U - g.u), 0.0, 1.0)
    return np.maximum(lo, hi)


def sign_theta_tilde(theta_hat: np.ndarray, common: CommonGains) -> np.ndarray:
    """``sgn(theta_tilde_i)`` where it is known: -1 below ``m_i``, +1 above ``M_i``, else 0."""
    return (theta_hat > common.M).astype(float) - (theta_hat < common.m).astype(float)


def f_b(theta_hat, g_vec, common: CommonGains, gains: ArteagaTangGains) -> np.ndarray:
    """Bounding term (11): ``f_bi = -sgn(theta_tilde_i) sigma_i kappa_i |g_i|``.

    ``g_vec = Y_a^T s + rho (h + Y_f^T eps)``.
    """
    return (-sign_theta_tilde(theta_hat, common) * sigma(theta_hat, gains) * gains.kappa
            * np.abs(g_vec))


def _outward_root(x0: float, delta: float, kappa: float, edge: float, outer: float) -> float:
    """Solve ``x = x0 + delta (1 - kappa sigma(x))`` for a move towards ``outer``.

    ``sigma`` ramps linearly from 0 at ``edge`` (l or u) to 1 at ``outer`` (L or U) and is 1
    beyond. The right-hand side is monotone in ``x``, so the root is unique; it never crosses
    the point where ``kappa sigma = 1``.
    """
    width = edge - outer            # > 0 on the lower side, < 0 on the upper side
    x = x0 + delta
    if (x - edge) * width >= 0.0:   # stays on the interior side of ``edge``: sigma = 0
        return x
    # inside the ramp: sigma(x) = (edge - x) / width
    c = delta * kappa / width
    x = (x0 + delta - c * edge) / (1.0 - c)
    if (x - outer) * width >= 0.0:
        return x
    return x0 + delta * (1.0 - kappa)  # beyond ``outer``: sigma = 1 (moves back inwards)


class ArteagaTang(AdaptiveLaw):
    """Arteaga-Tang adaptive law, eq. (3), (6)-(12); discretisation in the module docstring.

    Signals: ``s_1, s_2``; ``rho`` (9); ``lambda_min_P``; ``eps_norm = ||eps||``;
    ``h_norm = ||h||``; ``f_b_norm``; ``gamma_min``; ``bound_clips`` (guard activations,
    expected 0); ``sigma_1 .. sigma_9`` (12).
    """

    name = 'arteaga_tang'
    signal_names = ('s_1', 's_2', 'rho', 'lambda_min_P', 'eps_norm', 'h_norm', 'f_b_norm',
                    'gamma_min', 'bound_clips') + SIGMA_NAMES

    def __init__(self, common: CommonGains, gains: ArteagaTangGains, v_c: float):
        self.gains = gains
        self.filt = FilteredRegressor(gains.lambda_f, v_c)
        self.Z = np.zeros((N_PARAMS, N_PARAMS))
        self.r = np.zeros(N_PARAMS)
        self._YtY = np.zeros((N_PARAMS, N_PARAMS))
        self._Ytt = np.zeros(N_PARAMS)
        self._Y_a = np.zeros((N_JOINTS, N_PARAMS))
        self._elapsed = 0.0
        self._clips = 0
        super().__init__(common, v_c)

    # --- parameters ------------------------------------------------------------------------
    @classmethod
    def from_params(cls, p: dict) -> 'ArteagaTang':
        common = CommonGains.from_params(p)
        gains = ArteagaTangGains.from_params(p, common)
        return cls(common, gains, as_scalar('model.v_c', p['model.v_c'], nonnegative=True))

    def configure(self, p: dict) -> None:
        common = CommonGains.from_params(p)
        gains = ArteagaTangGains.from_params(p, common)
        if gains.lambda_f != self.gains.lambda_f:
            self.filt.lambda_f = gains.lambda_f
        self.common, self.gains = common, gains

    # --- helpers -----------------------------------------------------------------------------
    def gamma(self, t: float) -> np.ndarray:
        """``gamma_i(t)`` of (10) for constant ``a_i``."""
        g = self.gains
        return (self.common.gamma0 - g.gamma_d) * np.exp(-g.a * t) + g.gamma_d

    @property
    def h(self) -> np.ndarray:
        """``h = Z theta_hat - r`` (= ``Z theta_tilde``)."""
        return self.Z @ self._theta_hat - self.r

    @property
    def Y_f(self) -> np.ndarray:
        """Filtered regressor at the last sample (a copy)."""
        return self.filt.Y_f.copy()

    @property
    def tau_f(self) -> np.ndarray:
        """Filtered applied torque at the last sample (a copy)."""
        return self.filt.tau_f.copy()

    # --- discrete time -------------------------------------------------------------------
    def _reset_states(self, q, q_dot) -> None:
        Y_f = self.filt.reset(q, q_dot)
        self.Z.fill(0.0)
        self.r.fill(0.0)
        np.matmul(Y_f.T, Y_f, out=self._YtY)
        self._Ytt[:] = Y_f.T @ self.filt.tau_f
        self._elapsed = 0.0
        self._clips = 0

    def update(self, t, q, q_dot, ref: Reference, dt, tau_applied=None) -> np.ndarray:
        g = self.gains
        q = np.asarray(q, dtype=float)
        q_dot = np.asarray(q_dot, dtype=float)
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(self.common, q, q_dot, ref)
        Y_a = Y(q, q_dot, q_r_dot, q_r_ddot, self.v_c, self._Y_a)
        Yas = Y_a.T @ s
        if dt > 0.0:
            Y_f = self.filt.update(dt, q, q_dot, self._held_torque(tau_applied))
            tau_f = self.filt.tau_f
            YtY = Y_f.T @ Y_f
            Ytt = Y_f.T @ tau_f
            e, w0, w1 = hold_weights(g.lam, dt)
            self.Z *= e
            self.Z += (g.lambda2 * w0) * self._YtY + (g.lambda2 * w1) * YtY
            self.r *= e
            self.r += (g.lambda2 * w0) * self._Ytt + (g.lambda2 * w1) * Ytt
            self._YtY, self._Ytt = YtY, Ytt
            self._elapsed += dt
        else:
            Y_f = self.filt.Y_f
            tau_f = self.filt.tau_f
        P = self.Z + self._YtY
        lam_min = max(float(eigvalsh(P, subset_by_index=[0, 0], check_finite=False)[0]), 0.0)
        rho = g.rho1 * float(np.linalg.norm(Yas)) / (g.eps1 * (lam_min + g.eps2)) + g.rho2
        gamma = self.gamma(self._elapsed)
        b = self.r + self._Ytt
        f_b_now = np.zeros(N_PARAMS)
        if dt > 0.0:
            th = self._theta_hat
            A = dt * rho * P
            A[np.diag_indices(N_PARAMS)] += gamma
            rhs = gamma * th - dt * (Yas - rho * b)
            delta = cho_solve(cho_factor(A, check_finite=False), rhs,
                              check_finite=False) - th
            new = th + delta
            for i in range(N_PARAMS):
                d = delta[i]
                x0 = th[i]
                if d < 0.0:
                    if x0 > g.u[i]:    # moving down from the upper ramp: towards the interior
                        new[i] = x0 + d * (1.0 + g.kappa[i] * sigma_upper(x0, g, i))
                    else:
                        new[i] = _outward_root(x0, d, g.kappa[i], g.l[i], g.L[i])
                elif d > 0.0:
                    if x0 < g.l[i]:    # moving up from the lower ramp: towards the interior
                        new[i] = x0 + d * (1.0 + g.kappa[i] * sigma_lower(x0, g, i))
                    else:
                        new[i] = _outward_root(x0, d, g.kappa[i], g.u[i], g.U[i])
            clipped = np.clip(new, g.L, g.U)
            self._clips += int(np.count_nonzero(clipped != new))
            f_b_now = gamma * (clipped - th - delta) / dt
            self._theta_hat = clipped
        th = self._theta_hat
        tau = Y_a @ th - self.common.K_p * s
        self._tau = tau
        eps = Y_f @ th - tau_f
        sig = self._signals
        sig[0:2] = s
        sig[2] = rho
        sig[3] = lam_min
        sig[4] = float(np.linalg.norm(eps))
        sig[5] = float(np.linalg.norm(self.Z @ th - self.r))
        sig[6] = float(np.linalg.norm(f_b_now))
        sig[7] = float(gamma.min())
        sig[8] = self._clips
        sig[9:] = sigma(th, g)
        return tau.copy()

    # --- continuous time -----------------------------------------------------------------
    # state: theta_hat (9) | Z (81) | r (9) | w_1 (18) | w_2 (18) | tau_f (2)
    _SLICES = {'theta_hat': slice(0, 9), 'Z': slice(9, 90), 'r': slice(90, 99),
               'w_1': slice(99, 117), 'w_2': slice(117, 135), 'tau_f': slice(135, 137)}

    def ct_initial(self, q, q_dot) -> np.ndarray:
        from ..model import Y_1
        x = np.zeros(137)
        x[self._SLICES['theta_hat']] = self._theta_hat
        x[self._SLICES['w_1']] = Y_1(np.asarray(q, float), np.asarray(q_dot, float)).ravel()
        return x

    def _ct_parts(self, t, x, q, q_dot, ref):
        S = self._SLICES
        th = x[S['theta_hat']]
        Z = x[S['Z']].reshape(N_PARAMS, N_PARAMS)
        r = x[S['r']]
        w_1 = x[S['w_1']].reshape(N_JOINTS, N_PARAMS)
        w_2 = x[S['w_2']].reshape(N_JOINTS, N_PARAMS)
        tau_f = x[S['tau_f']]
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(self.common, q, q_dot, ref)
        Y_a = Y(q, q_dot, q_r_dot, q_r_ddot, self.v_c)
        return th, Z, r, w_1, w_2, tau_f, s, Y_a

    def ct_rhs(self, t, x, q, q_dot, ref, apply):
        g = self.gains
        th, Z, r, w_1, w_2, tau_f, s, Y_a = self._ct_parts(t, x, q, q_dot, ref)
        tau_a = apply(Y_a @ th - self.common.K_p * s)
        w1_dot, w2_dot, tauf_dot, Y_f = self.filt.derivatives(q, q_dot, w_1, w_2, tau_f, tau_a)
        YtY = Y_f.T @ Y_f
        P = Z + YtY
        lam_min = max(float(eigvalsh(P, subset_by_index=[0, 0], check_finite=False)[0]), 0.0)
        Yas = Y_a.T @ s
        rho = g.rho1 * float(np.linalg.norm(Yas)) / (g.eps1 * (lam_min + g.eps2)) + g.rho2
        g_vec = Yas + rho * (P @ th - r - Y_f.T @ tau_f)
        th_dot = -(g_vec - f_b(th, g_vec, self.common, g)) / self.gamma(t)
        x_dot = np.empty_like(x)
        S = self._SLICES
        x_dot[S['theta_hat']] = th_dot
        x_dot[S['Z']] = (-g.lam * Z + g.lambda2 * YtY).ravel()
        x_dot[S['r']] = -g.lam * r + g.lambda2 * (Y_f.T @ tau_f)
        x_dot[S['w_1']] = w1_dot.ravel()
        x_dot[S['w_2']] = w2_dot.ravel()
        x_dot[S['tau_f']] = tauf_dot
        return tau_a, x_dot

    def ct_signals(self, t, x, q, q_dot, ref) -> np.ndarray:
        g = self.gains
        th, Z, r, w_1, w_2, tau_f, s, Y_a = self._ct_parts(t, x, q, q_dot, ref)
        Y_f = self.filt.derivatives(q, q_dot, w_1, w_2, tau_f, np.zeros(2))[3]
        P = Z + Y_f.T @ Y_f
        lam_min = max(float(eigvalsh(P, subset_by_index=[0, 0], check_finite=False)[0]), 0.0)
        Yas = Y_a.T @ s
        rho = g.rho1 * float(np.linalg.norm(Yas)) / (g.eps1 * (lam_min + g.eps2)) + g.rho2
        g_vec = Yas + rho * (P @ th - r - Y_f.T @ tau_f)
        out = np.zeros(len(self.signal_names))
        out[0:2] = s
        out[2] = rho
        out[3] = lam_min
        out[4] = float(np.linalg.norm(Y_f @ th - tau_f))
        out[5] = float(np.linalg.norm(Z @ th - r))
        out[6] = float(np.linalg.norm(f_b(th, g_vec, self.common, g)))
        out[7] = float(self.gamma(t).min())
        out[9:] = sigma(th, g)
        return out


def sigma_lower(x: float, g: ArteagaTangGains, i: int) -> float:
    """``sigma_i`` on the lower side (0 above ``l_i``, 1 below ``L_i``)."""
    return min(max((g.l[i] - x) / (g.l[i] - g.L[i]), 0.0), 1.0)


def sigma_upper(x: float, g: ArteagaTangGains, i: int) -> float:
    """``sigma_i`` on the upper side (0 below ``u_i``, 1 above ``U_i``)."""
    return min(max((x - g.u[i]) / (g.U[i] - g.u[i]), 0.0), 1.0)
