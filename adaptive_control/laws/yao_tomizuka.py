"""Law B: Yao & Tomizuka's smooth robust adaptive sliding-mode law, paper eq. (27)-(29).

Reference velocity with an integral of the tracking error (SPEC 6)::

    q_r_dot  = q_d_dot - y_s,      y_s = C_s z + D_s q_tilde,     z_dot = A_s z + B_s q_tilde
    A_s = 0,  B_s = Lambda^2 / 4,  C_s = I,  D_s = Lambda,        z(0) = 0
    q_r_ddot = q_d_ddot - (B_s q_tilde + Lambda q_tilde_dot)      (= q_d_ddot - d/dt y_s)
    s        = q_dot - q_r_dot = q_tilde_dot + Lambda q_tilde + z

Control (28), with ``Y_a = Y(q, q_dot, q_r_dot, q_r_ddot)`` of (27)::

    tau   = Y_a theta_hat - K_p s + tau_a
    tau_a = -(1 + delta ||Y_a|| theta_M) ||Y_a|| theta_M s / (||s|| + eps),  theta_M = ||M - m||

``||Y_a||`` is the Frobenius norm (``yao_tomizuka.norm = fro``, an upper bound of the 2-norm,
the default) or the spectral norm (``norm = 2``); ``||s||`` is the Euclidean norm.

Adaptation (29): ``pi = -Gamma^-1 Y_a^T s`` with the constant ``Gamma = diag(gamma0)``, and
``theta_hat_dot_i = pi_i`` except ``0`` when ``theta_hat_i`` is at a bound and ``pi_i`` points
outward (``theta_hat_i = M_i, pi_i > 0`` or ``theta_hat_i = m_i, pi_i < 0``): the discontinuous
projection onto the box ``[m, M]``.

Discretisation (the controller, :meth:`YaoTomizuka.update`)
-------------------------------------------------------------
Explicit Euler of the continuous law at the sample, with the signals of the new sample
(the base-class protocol): over the period ``T`` ending at this sample,

1. ``z+ = z + T B_s q_tilde``;
2. ``s``, ``Y_a`` from ``z+`` and the new measurement; ``pi = -Gamma^-1 Y_a^T s``;
3. ``theta_hat+ = clip(theta_hat + T pi, m, M)`` (component-wise);
4. ``tau`` from (28) with ``theta_hat+``.

Step 3 is *exactly* the Euler step of (29) whenever no bound is crossed within the step, and
when one would be it stops at the bound, as the continuous solution does. So the invariant
``m <= theta_hat <= M`` holds exactly in discrete time (``clip`` is exact in floating
point), at every sample, for any ``T`` and any gain. An initial estimate outside ``[m, M]``
(``theta_hat0`` or one carried over at a law swap) is projected onto the box at construction
and :meth:`~AdaptiveLaw.reset`, and so is the current estimate when :meth:`configure`
changes the bounds (29 is only defined on the box).

No stiffness fix is attempted: ``tau_a`` acts as a gain of order ``||Y_a||^2 theta_M^2 delta
/ eps ~ 1e4`` on ``s``, and whether that survives a 1 kHz zero-order hold is a result of the
comparison (SPEC 9), not something to tune away here. The signal ``k_a`` (the scalar factor
multiplying ``-s`` in ``tau_a``) shows how stiff the term is at each sample.

Continuous time (:meth:`YaoTomizuka.ct_rhs`): state ``x = [theta_hat (9), z (2)]``, the
projection switches on ``theta_hat_i >= M_i`` / ``<= m_i`` so integration error at a bound
cannot push the estimate further out.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..model import N_JOINTS, N_PARAMS, Y
from ..params import as_scalar, require
from ..trajectory import Reference
from .base import AdaptiveLaw, CommonGains

#: accepted values of ``yao_tomizuka.norm``
NORMS = ('fro', '2')


def matrix_norm(Y_a: np.ndarray, kind: str) -> float:
    """``||Y_a||``: Frobenius (``'fro'``) or spectral (``'2'``) norm of a 2 x p matrix.

    The spectral norm is the square root of the largest eigenvalue of the 2 x 2 matrix
    ``Y_a Y_a^T``, computed in closed form.
    """
    if kind == 'fro':
        return math.sqrt(float(np.vdot(Y_a, Y_a)))
    r0, r1 = Y_a[0], Y_a[1]
    a = float(np.dot(r0, r0))
    b = float(np.dot(r0, r1))
    c = float(np.dot(r1, r1))
    half = 0.5 * (a - c)
    return math.sqrt(max(0.5 * (a + c) + math.sqrt(half * half + b * b), 0.0))



def _norm_kind(value) -> str:
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise ValueError(f"parameter 'yao_tomizuka.norm': expected 'fro' or '2', got {value!r}")
    kind = str(value).strip().lower()
    if kind not in NORMS:
        raise ValueError(f"parameter 'yao_tomizuka.norm': expected 'fro' or '2', got {value!r}")
    return kind


class YaoTomizuka(AdaptiveLaw):
    """Yao-Tomizuka law (27)-(29); see the module docstring for the equations and scheme.

    Parameters
    ----------
    common : CommonGains
        ``K_p``, ``Lambda``, ``Gamma = diag(gamma0)``, ``theta_hat0`` and the bounds ``m, M``.
    v_c : float
        Coulomb sign regularisation of the regressor (``model.v_c``).
    delta : float
        ``delta`` of ``tau_a`` (>= 0; 0.01 as printed).
    eps : float
        ``eps`` of ``tau_a`` (> 0; 250 as printed).
    norm : {'fro', '2'}
        Matrix norm used for ``||Y_a||``.
    """

    name = 'yao_tomizuka'
    signal_names = ('s_1', 's_2', 'z_1', 'z_2', 'tau_a_1', 'tau_a_2', 'Y_a_norm', 'k_a',
                    'n_at_bound')

    def __init__(self, common: CommonGains, v_c: float, delta: float = 0.01, eps: float = 250.0,
                 norm: str = 'fro'):
        super().__init__(common, v_c)
        self._set_gains(common, float(v_c), float(delta), float(eps), norm)
        self._z = np.zeros(N_JOINTS)
        self._Y_a = np.zeros((N_JOINTS, N_PARAMS))
        self._clip_box(self._theta_hat)

    # --- parameters ------------------------------------------------------------------------
    @staticmethod
    def _validate(p: dict) -> tuple[CommonGains, float, float, float, str]:
        common = CommonGains.from_params(p)
        v_c = as_scalar('model.v_c', p.get('model.v_c', 1e-3), nonnegative=True)
        delta = as_scalar('yao_tomizuka.delta', require(p, 'yao_tomizuka.delta'), nonnegative=True)
        eps = as_scalar('yao_tomizuka.eps', require(p, 'yao_tomizuka.eps'), positive=True)
        norm = _norm_kind(p.get('yao_tomizuka.norm', 'fro'))
        return common, v_c, delta, eps, norm

    @classmethod
    def from_params(cls, p: dict) -> 'YaoTomizuka':
        """From flat parameters: the common gains, ``model.v_c``, ``yao_tomizuka.delta``,
        ``yao_tomizuka.eps`` and ``yao_tomizuka.norm`` (default ``fro``)."""
        common, v_c, delta, eps, norm = cls._validate(p)
        return cls(common, v_c, delta, eps, norm)

    def configure(self, p: dict) -> None:
        """New gains from flat parameters; ``theta_hat`` and ``z`` are kept.

        Everything is validated before anything changes. If the bounds change, the current
        estimate is projected onto the new box (the invariant of (29)).
        """
        common, v_c, delta, eps, norm = self._validate(p)
        self._set_gains(common, v_c, delta, eps, norm)
        self._clip_box(self._theta_hat)

    def _set_gains(self, common: CommonGains, v_c: float, delta: float, eps: float,
                   norm: str) -> None:
        self.common = common
        self.v_c = v_c
        self.delta = delta
        self.eps = eps
        self.norm = _norm_kind(norm)
        self.theta_M = common.theta_M
        self._B_s = common.Lambda ** 2 / 4.0
        self._gamma_inv = 1.0 / common.gamma0
        # plain floats / lists for the per-sample scalar code
        self._lam = tuple(float(v) for v in common.Lambda)
        self._b = tuple(float(v) for v in self._B_s)
        self._kp = tuple(float(v) for v in common.K_p)
        self._m = common.m.tolist()
        self._M = common.M.tolist()

    # --- state -----------------------------------------------------------------------------
    @property
    def z(self) -> np.ndarray:
        """Integral state ``z`` of the reference filter (a copy)."""
        return self._z.copy()

    def _reset_states(self, q: np.ndarray, q_dot: np.ndarray) -> None:
        self._z = np.zeros(N_JOINTS)
        self._clip_box(self._theta_hat)

    def _clip_box(self, theta_hat: np.ndarray) -> None:
        """Project ``theta_hat`` onto ``[m, M]`` in place (exact in floating point)."""
        np.maximum(theta_hat, self.common.m, out=theta_hat)
        np.minimum(theta_hat, self.common.M, out=theta_hat)

    def _n_at_bound(self, theta_hat) -> int:
        """Number of components of ``theta_hat`` at (or beyond) a bound."""
        return sum(1 for x, lo, hi in zip(theta_hat.tolist(), self._m, self._M)
                   if x <= lo or x >= hi)

    # --- the law at one instant -------------------------------------------------------------
    # Scalar maths for the two joints (as in model.py): small-array numpy calls cost ~1 us
    # each, which would dominate the per-sample cost.
    def _sample(self, q, q_dot, ref: Reference, z, Y_a: np.ndarray):
        """``(s, q_tilde)`` as float pairs for the integral state ``z``; fills ``Y_a``."""
        l1, l2 = self._lam
        b1, b2 = self._b
        q1, q2 = float(q[0]), float(q[1])
        v1, v2 = float(q_dot[0]), float(q_dot[1])
        e1, e2 = q1 - float(ref.q_d[0]), q2 - float(ref.q_d[1])
        d1, d2 = float(ref.q_d_dot[0]), float(ref.q_d_dot[1])
        ed1, ed2 = v1 - d1, v2 - d2
        r1 = d1 - (float(z[0]) + l1 * e1)                         # q_r_dot = q_d_dot - y_s
        r2 = d2 - (float(z[1]) + l2 * e2)
        a1 = float(ref.q_d_ddot[0]) - (b1 * e1 + l1 * ed1)       # q_r_ddot
        a2 = float(ref.q_d_ddot[1]) - (b2 * e2 + l2 * ed2)
        Y(q, q_dot, (r1, r2), (a1, a2), self.v_c, Y_a)
        return (v1 - r1, v2 - r2), (e1, e2)

    def _torque(self, Y_a: np.ndarray, s, theta_hat: np.ndarray):
        """``(tau, tau_a, ||Y_a||, k_a)`` of (28) with ``tau_a = -k_a s``."""
        y_norm = matrix_norm(Y_a, self.norm)
        yM = y_norm * self.theta_M
        s1, s2 = s
        k_a = (1.0 + self.delta * yM) * yM / (math.sqrt(s1 * s1 + s2 * s2) + self.eps)
        tau_a = (-k_a * s1, -k_a * s2)
        y1, y2 = (Y_a @ theta_hat).tolist()
        tau = np.array((y1 - self._kp[0] * s1 + tau_a[0], y2 - self._kp[1] * s2 + tau_a[1]))
        return tau, tau_a, y_norm, k_a

    def _pi(self, Y_a: np.ndarray, s) -> np.ndarray:
        """``pi = -Gamma^-1 Y_a^T s``."""
        return (Y_a.T @ np.array(s)) * -self._gamma_inv

    def projected_rate(self, theta_hat: np.ndarray, pi: np.ndarray) -> np.ndarray:
        """Right-hand side of (29): ``pi`` with outward components zeroed at a bound."""
        out = (((theta_hat >= self.common.M) & (pi > 0.0))
               | ((theta_hat <= self.common.m) & (pi < 0.0)))
        return np.where(out, 0.0, pi)

    def _signal_values(self, s, z, tau_a, y_norm, k_a, theta_hat, out: np.ndarray) -> np.ndarray:
        """Fill ``out`` with the signals, ordered as :attr:`signal_names`."""
        out[:] = (s[0], s[1], z[0], z[1], tau_a[0], tau_a[1], y_norm, k_a,
                  self._n_at_bound(theta_hat))
        return out

    # --- discrete time ---------------------------------------------------------------------
    def update(self, t: float, q, q_dot, ref: Reference, dt: float,
               tau_applied=None) -> np.ndarray:
        """Advance ``z`` and ``theta_hat`` over ``dt`` (module docstring), return ``tau``.

        ``tau_applied`` is not used: this law has no torque filter.
        """
        z = self._z
        if dt > 0.0:                                   # z+ = z + T B_s q_tilde
            b1, b2 = self._b
            z[0] += dt * b1 * (float(q[0]) - float(ref.q_d[0]))
            z[1] += dt * b2 * (float(q[1]) - float(ref.q_d[1]))
        Y_a = self._Y_a
        s, _ = self._sample(q, q_dot, ref, z, Y_a)
        th = self._theta_hat
        if dt > 0.0:                                   # theta_hat+ = clip(theta_hat + T pi)
            th += dt * self._pi(Y_a, s)
            self._clip_box(th)
        tau, tau_a, y_norm, k_a = self._torque(Y_a, s, th)
        self._tau = tau
        self._signal_values(s, z, tau_a, y_norm, k_a, th, self._signals)
        return tau.copy()

    # --- continuous time -------------------------------------------------------------------
    def ct_initial(self, q, q_dot) -> np.ndarray:
        """``[theta_hat (projected onto [m, M]), z = 0]``."""
        th = self._theta_hat.copy()
        self._clip_box(th)
        return np.concatenate([th, np.zeros(N_JOINTS)])

    def ct_rhs(self, t: float, x: np.ndarray, q, q_dot, ref: Reference,
               apply: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(tau_applied, [theta_hat_dot, z_dot])`` of (28)-(29) at the state ``x``."""
        theta_hat = x[:N_PARAMS]
        z = x[N_PARAMS:N_PARAMS + N_JOINTS]
        Y_a = np.empty((N_JOINTS, N_PARAMS))
        s, q_tilde = self._sample(q, q_dot, ref, z, Y_a)
        tau, _, _, _ = self._torque(Y_a, s, theta_hat)
        x_dot = np.empty(N_PARAMS + N_JOINTS)
        x_dot[:N_PARAMS] = self.projected_rate(theta_hat, self._pi(Y_a, s))
        x_dot[N_PARAMS:] = self._B_s * np.array(q_tilde)
        return apply(tau), x_dot

    def ct_signals(self, t: float, x: np.ndarray, q, q_dot, ref: Reference) -> np.ndarray:
        """Signals (as :meth:`signals`) at a continuous-time state."""
        theta_hat = x[:N_PARAMS]
        z = x[N_PARAMS:N_PARAMS + N_JOINTS]
        Y_a = np.empty((N_JOINTS, N_PARAMS))
        s, _ = self._sample(q, q_dot, ref, z, Y_a)
        _, tau_a, y_norm, k_a = self._torque(Y_a, s, theta_hat)
        return self._signal_values(s, z, tau_a, y_norm, k_a, theta_hat,
                                   np.empty(len(self.signal_names)))
