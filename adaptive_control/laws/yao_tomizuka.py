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

from ..trajectory import Reference
from ..config.schema import Param, ge, gt
from .base import AdaptiveLaw, CommonGains, default_model, law_values, per_joint

#: accepted values of ``yao_tomizuka.norm``
NORMS = ('fro', '2')


def matrix_norm(Y_a: np.ndarray, kind: str) -> float:
    """Return ``||Y_a||`` of an n x p matrix: Frobenius (``'fro'``) or spectral (``'2'``).

    The spectral norm is the largest singular value.
    """
    if kind == 'fro':
        return math.sqrt(float(np.vdot(Y_a, Y_a)))
    return float(np.linalg.norm(Y_a, 2))


def euclidean_norm(x: np.ndarray) -> float:
    """``||x||`` as ``sqrt(x_1^2 + ... + x_n^2)`` summed left to right."""
    return math.sqrt(sum(v * v for v in x.tolist()))


def _norm_kind(value) -> str:
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise ValueError(f"parameter 'yao_tomizuka.norm': expected 'fro' or '2', got {value!r}")
    kind = str(value).strip().lower()
    if kind not in NORMS:
        raise ValueError(f"parameter 'yao_tomizuka.norm': expected 'fro' or '2', got {value!r}")
    return kind


#: the law's gains (its section of the controller's schema), eq. (28)
PARAMETERS = (
    Param('yao_tomizuka.delta', 'double', 'Yao-Tomizuka: delta of the robust term tau_a, '
          'eq. (28)', range=(0.0, 1.0e9), validators=(ge(0.0),), group='gains'),
    Param('yao_tomizuka.eps', 'double', 'Yao-Tomizuka: eps of the robust term tau_a, eq. (28)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('yao_tomizuka.norm', 'string', "Yao-Tomizuka: norm used for ||Y_a||: 'fro' (an upper "
          "bound of the 2-norm) or '2' (checked by the law)", group='gains'),
)


class YaoTomizuka(AdaptiveLaw):
    """Yao-Tomizuka law (27)-(29); see the module docstring for the equations and scheme.

    Parameters
    ----------
    common : CommonGains
        ``K_p``, ``Lambda``, ``Gamma = diag(gamma0)``, ``theta_hat0`` and the bounds ``m, M``.
    model : RobotModel
        The arm (regressor ``Y_a``).
    delta : float
        ``delta`` of ``tau_a`` (>= 0; 0.01 as printed).
    eps : float
        ``eps`` of ``tau_a`` (> 0; 250 as printed).
    norm : {'fro', '2'}
        Matrix norm used for ``||Y_a||``.
    """

    name = 'yao_tomizuka'

    @staticmethod
    def _signal_names(n: int, p: int) -> tuple[str, ...]:
        return (per_joint('s', n) + per_joint('z', n) + per_joint('tau_a', n)
                + ('Y_a_norm', 'k_a', 'n_at_bound'))

    def __init__(self, common: CommonGains, model, delta: float = 0.01, eps: float = 250.0,
                 norm: str = 'fro'):
        super().__init__(common, model)
        self._set_gains(common, float(delta), float(eps), norm)
        self._z = np.zeros(self.n)
        self._clip_box(self._theta_hat)

    # --- parameters ------------------------------------------------------------------------
    @staticmethod
    def _validate(p: dict, model) -> tuple[CommonGains, float, float, str]:
        common = CommonGains.from_params(p, model)
        v = law_values(PARAMETERS, {'yao_tomizuka.norm': 'fro', **p}, common)
        delta, eps = float(v['yao_tomizuka.delta']), float(v['yao_tomizuka.eps'])
        norm = _norm_kind(v['yao_tomizuka.norm'])
        return common, delta, eps, norm

    @classmethod
    def from_params(cls, p: dict, model=None) -> 'YaoTomizuka':
        """Build from flat parameters: the common gains and ``yao_tomizuka.*``.

        That is ``yao_tomizuka.delta``, ``yao_tomizuka.eps`` and ``yao_tomizuka.norm``
        (default ``fro``).
        """
        model = default_model(p) if model is None else model
        common, delta, eps, norm = cls._validate(p, model)
        return cls(common, model, delta, eps, norm)

    def configure(self, p: dict) -> None:
        """Set new gains from flat parameters; ``theta_hat`` and ``z`` are kept.

        Everything is validated before anything changes. If the bounds change, the current
        estimate is projected onto the new box (the invariant of (29)).
        """
        common, delta, eps, norm = self._validate(p, self.model)
        self._set_gains(common, delta, eps, norm)
        self._clip_box(self._theta_hat)

    def _set_gains(self, common: CommonGains, delta: float, eps: float, norm: str) -> None:
        self.common = common
        self.delta = delta
        self.eps = eps
        self.norm = _norm_kind(norm)
        self.theta_M = common.theta_M
        self._B_s = common.Lambda ** 2 / 4.0
        self._gamma_inv = 1.0 / common.gamma0
        self._m = common.m.tolist()
        self._M = common.M.tolist()

    # --- state -----------------------------------------------------------------------------
    @property
    def z(self) -> np.ndarray:
        """Integral state ``z`` of the reference filter (a copy)."""
        return self._z.copy()

    def _reset_states(self, q: np.ndarray, q_dot: np.ndarray) -> None:
        self._z = np.zeros(self.n)
        self._clip_box(self._theta_hat)

    def _clip_box(self, theta_hat: np.ndarray) -> None:
        """Project ``theta_hat`` onto ``[m, M]`` in place (exact in floating point)."""
        np.maximum(theta_hat, self.common.m, out=theta_hat)
        np.minimum(theta_hat, self.common.M, out=theta_hat)

    def _n_at_bound(self, theta_hat) -> int:
        """Return the number of components of ``theta_hat`` at (or beyond) a bound."""
        return sum(1 for x, lo, hi in zip(theta_hat.tolist(), self._m, self._M)
                   if x <= lo or x >= hi)

    # --- the law at one instant -------------------------------------------------------------
    def _sample(self, q, q_dot, ref: Reference, z):
        """``(s, q_tilde, Y_a)`` for the integral state ``z``."""
        q = np.asarray(q, dtype=float)
        q_dot = np.asarray(q_dot, dtype=float)
        c = self.common
        q_tilde = q - ref.q_d
        q_r_dot = ref.q_d_dot - (z + c.Lambda * q_tilde)                 # q_d_dot - y_s
        q_r_ddot = ref.q_d_ddot - (self._B_s * q_tilde + c.Lambda * (q_dot - ref.q_d_dot))
        Y_a = self.model.Y_a(q, q_dot, q_r_dot, q_r_ddot)
        return q_dot - q_r_dot, q_tilde, Y_a

    def _torque(self, Y_a: np.ndarray, s: np.ndarray, theta_hat: np.ndarray):
        """``(tau, tau_a, ||Y_a||, k_a)`` of (28) with ``tau_a = -k_a s``."""
        y_norm = matrix_norm(Y_a, self.norm)
        yM = y_norm * self.theta_M
        k_a = (1.0 + self.delta * yM) * yM / (euclidean_norm(s) + self.eps)
        tau_a = -k_a * s
        tau = Y_a @ theta_hat - self.common.K_p * s + tau_a
        return tau, tau_a, y_norm, k_a

    def _pi(self, Y_a: np.ndarray, s) -> np.ndarray:
        """``pi = -Gamma^-1 Y_a^T s``."""
        return (Y_a.T @ s) * -self._gamma_inv

    def projected_rate(self, theta_hat: np.ndarray, pi: np.ndarray) -> np.ndarray:
        """Right-hand side of (29): ``pi`` with outward components zeroed at a bound."""
        out = (((theta_hat >= self.common.M) & (pi > 0.0))
               | ((theta_hat <= self.common.m) & (pi < 0.0)))
        return np.where(out, 0.0, pi)

    def _signal_values(self, s, z, tau_a, y_norm, k_a, theta_hat, out: np.ndarray) -> np.ndarray:
        """Fill ``out`` with the signals, ordered as :attr:`signal_names`."""
        out[:] = np.concatenate([s, z, tau_a, [y_norm, k_a, self._n_at_bound(theta_hat)]])
        return out

    # --- discrete time ---------------------------------------------------------------------
    def update(self, t: float, q, q_dot, ref: Reference, dt: float,
               tau_applied=None) -> np.ndarray:
        """Advance ``z`` and ``theta_hat`` over ``dt`` (module docstring), return ``tau``.

        ``tau_applied`` is not used: this law has no torque filter.
        """
        z = self._z
        if dt > 0.0:                                   # z+ = z + T B_s q_tilde
            z += dt * self._B_s * (np.asarray(q, dtype=float) - ref.q_d)
        s, _, Y_a = self._sample(q, q_dot, ref, z)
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
        return np.concatenate([th, np.zeros(self.n)])

    def ct_rhs(self, t: float, x: np.ndarray, q, q_dot, ref: Reference,
               apply: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(tau_applied, [theta_hat_dot, z_dot])`` of (28)-(29) at the state ``x``."""
        theta_hat = x[:self.p]
        z = x[self.p:self.p + self.n]
        s, q_tilde, Y_a = self._sample(q, q_dot, ref, z)
        tau, _, _, _ = self._torque(Y_a, s, theta_hat)
        x_dot = np.empty(self.p + self.n)
        x_dot[:self.p] = self.projected_rate(theta_hat, self._pi(Y_a, s))
        x_dot[self.p:] = self._B_s * q_tilde
        return apply(tau), x_dot

    def ct_signals(self, t: float, x: np.ndarray, q, q_dot, ref: Reference) -> np.ndarray:
        """Signals (as :meth:`signals`) at a continuous-time state."""
        theta_hat = x[:self.p]
        z = x[self.p:self.p + self.n]
        s, _, Y_a = self._sample(q, q_dot, ref, z)
        _, tau_a, y_norm, k_a = self._torque(Y_a, s, theta_hat)
        return self._signal_values(s, z, tau_a, y_norm, k_a, theta_hat,
                                   np.empty(len(self.signal_names)))
