"""Arteaga & Tang (2002): adaptive control with an improved transient performance.

The canonical form of the law, for any arm (n joints, p parameters), in matrix form.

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
   with the applied torque (:class:`~adaptive_control.filters.FilteredRegressor`).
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
   piecewise-linear equation, :func:`_outward_root`), whose root never passes the point
   ``sigma = 1 / kappa``: so ``L_i <= theta_hat_i <= U_i`` holds exactly in discrete time, for
   any step size, as Theorem 1 a) states for continuous time. A last clip to ``[L, U]`` is a
   guard only; its activations are counted in the ``bound_clips`` signal (expected 0).

``lambda_min(P)`` of (9) is LAPACK's ``dsyevr`` (:func:`lambda_min`); for more than
:data:`TRACK_MIN_P` parameters the sampled law follows it from sample to sample by inverse
iteration with a Cholesky certificate (:class:`LambdaMinTracker`, within 1e-12 of
``dsyevr``, about twice as fast for p = 57).

The continuous-time right-hand side (:meth:`ArteagaTang.ct_rhs`) is the paper's law as
printed, for ``solve_ivp``.

The two-link arm has a fast path beside this form
(:mod:`~adaptive_control.laws.arteaga_tang_two_link`: unrolled scalar code and a compiled
kernel), and every other arm a compiled sampled step when numba is available
(:mod:`~adaptive_control.laws.arteaga_tang_compiled`), both tested against it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, lapack

from ..filters import FilteredOutputs, FilteredRegressor
from ..robots.closed_form import hold_weights
from ..trajectory import Reference
from ..config.schema import PER_PARAMETER, Param, ge, gt
from .base import (AdaptiveLaw, CommonGains, default_model, law_values, per_joint,
                   sliding_variable)


_AT = 'Arteaga-Tang'

#: the law's gains (its section of the controller's schema), eq. (6)-(12)
PARAMETERS = (
    Param('arteaga_tang.lambda_f', 'double', f'{_AT}: pole of the filter W(s) = lambda_f / (s + '
          'lambda_f), SPEC 4', '1/s', range=(0.0, 1.0e6), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.eps1', 'double', f'{_AT}: eps1 of the robust gain rho, eq. (9)',
          range=(0.0, 1.0e6), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.eps2', 'double', f'{_AT}: eps2 of the robust gain rho, eq. (9)',
          range=(0.0, 1.0e6), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.rho1', 'double', f'{_AT}: rho1 of the robust gain rho, eq. (9)',
          range=(2.0, 1.0e9), validators=(gt(2.0),), group='gains'),
    Param('arteaga_tang.rho2', 'double', f'{_AT}: rho2 of the robust gain rho, eq. (9)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.lambda2', 'double', f'{_AT}: lambda2 of Z_dot and h_dot, eq. (7)-(8)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.lambda', 'double', f'{_AT}: forgetting rate lambda of Z_dot and h_dot, '
          'eq. (7)-(8)', '1/s', range=(0.0, 1.0e6), group='gains'),
    Param('arteaga_tang.gamma_d', 'double_array', f'{_AT}: gamma_di (gamma_di <= gamma_i(0)), '
          'eq. (10)', validators=(PER_PARAMETER, gt(0.0)), group='gains'),
    Param('arteaga_tang.a', 'double_array', f'{_AT}: a_i, the decay of gamma_i, eq. (10)',
          validators=(PER_PARAMETER, ge(0.0)), group='gains'),
    Param('arteaga_tang.kappa', 'double_array', f'{_AT}: kappa_i of the bounding term f_b, '
          'eq. (11)', validators=(PER_PARAMETER, gt(1.0)), group='gains'),
    Param('arteaga_tang.l_margin', 'double', f'{_AT}: l_i = m_i - l_margin, eq. (11)-(12)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.L_margin', 'double', f'{_AT}: L_i = m_i - L_margin (L_margin > '
          'l_margin), eq. (11)-(12)', range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.u_margin', 'double', f'{_AT}: u_i = M_i + u_margin, eq. (11)-(12)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.U_margin', 'double', f'{_AT}: U_i = M_i + U_margin (U_margin > '
          'u_margin), eq. (11)-(12)', range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
)


@dataclass(frozen=True)
class ArteagaTangGains:
    """Gains of law (3), (6)-(12); the paper's Section IV values are in ``config/paper.yaml``.

    ``gamma_d``, ``a`` and ``kappa`` have p entries (a single number is repeated); the ramps
    of (12) are ``l = m - l_margin``, ``L = m - L_margin``, ``u = M + u_margin``,
    ``U = M + U_margin``.
    """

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
        """Resolve the ``arteaga_tang.*`` parameters (:data:`PARAMETERS`) for ``common``.

        The table's checks, then the cross-field ones: ``gamma_d <= gamma0`` and the margins
        ``L_margin > l_margin``, ``U_margin > u_margin`` of the bounds ``m``, ``M``.
        """
        k = 'arteaga_tang.'
        v = law_values(PARAMETERS, p, common)
        gamma_d = np.array(v[k + 'gamma_d'], dtype=float)
        bad = np.nonzero(gamma_d > common.gamma0)[0]
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"parameter '{k}gamma_d': gamma_d[{i}] = {gamma_d[i]} exceeds "
                             f"gamma0[{i}] = {common.gamma0[i]} (need gamma(0) >= gamma_d > 0)")
        l_margin, L_margin = v[k + 'l_margin'], v[k + 'L_margin']
        u_margin, U_margin = v[k + 'u_margin'], v[k + 'U_margin']
        if L_margin <= l_margin:
            raise ValueError(f"parameter '{k}L_margin': need L < l, i.e. L_margin "
                             f'({L_margin}) > l_margin ({l_margin})')
        if U_margin <= u_margin:
            raise ValueError(f"parameter '{k}U_margin': need u < U, i.e. U_margin "
                             f'({U_margin}) > u_margin ({u_margin})')
        return cls(
            lambda_f=float(v[k + 'lambda_f']), eps1=float(v[k + 'eps1']),
            eps2=float(v[k + 'eps2']), rho1=float(v[k + 'rho1']), rho2=float(v[k + 'rho2']),
            lambda2=float(v[k + 'lambda2']), lam=float(v[k + 'lambda']),
            gamma_d=gamma_d,
            a=np.array(v[k + 'a'], dtype=float),
            kappa=np.array(v[k + 'kappa'], dtype=float),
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


def bounded_step(theta_hat: np.ndarray, nominal: np.ndarray, g: ArteagaTangGains):
    """Item 4 of the module docstring: apply ``f_b`` (11)-(12) to the nominal step.

    ``theta_hat`` is the estimate before the step, ``nominal`` the solution of the implicit
    step 3. Returns ``(theta_hat+, clips)``: the bounded estimate, clipped to ``[L, U]`` as a
    guard, and the number of components the guard clipped.

    Per component, with ``Delta = nominal - theta_hat``: a move towards the interior from a
    ramp is sped up, ``Delta (1 + kappa sigma(theta_hat))``; a move away from it is the root of
    ``x = theta_hat + Delta (1 - kappa sigma(x))`` (:func:`_outward_root`); ``Delta = 0`` (or
    NaN) leaves the nominal value. A component that starts strictly inside ``(l, u)`` and whose
    nominal step ends in ``[l, u]`` has ``sigma = 0`` all along: it keeps the nominal value
    (what the cases give), so only the others are solved one by one.
    """
    delta = nominal - theta_hat
    out = theta_hat + delta
    rest = np.nonzero(~((g.l < theta_hat) & (theta_hat < g.u) & (g.l <= out) & (out <= g.u)))[0]
    if rest.size == 0:
        return out, 0
    for i in rest.tolist():
        x0, d = float(theta_hat[i]), float(delta[i])
        L, lo, u, U, kappa = (float(g.L[i]), float(g.l[i]), float(g.u[i]), float(g.U[i]),
                              float(g.kappa[i]))
        if d < 0.0:
            out[i] = (x0 + d * (1.0 + kappa * min(max((x0 - u) / (U - u), 0.0), 1.0))
                      if x0 > u else _outward_root(x0, d, kappa, lo, L))
        elif d > 0.0:
            out[i] = (x0 + d * (1.0 + kappa * min(max((lo - x0) / (lo - L), 0.0), 1.0))
                      if x0 < lo else _outward_root(x0, d, kappa, u, U))
    clipped = np.clip(out, g.L, g.U)
    return clipped, int(np.count_nonzero(clipped != out))


def lambda_min(P: np.ndarray) -> float:
    """Return the smallest eigenvalue of the symmetric matrix ``P``.

    LAPACK ``dsyevr`` for the first eigenvalue only (what
    ``scipy.linalg.eigh(P, eigvals_only=True, subset_by_index=[0, 0])`` calls, without its
    wrapper).
    """
    return float(_dsyevr_smallest(P, 0)[0][0])


def _dsyevr_smallest(P: np.ndarray, jobz: int):
    """``(w, z)`` of LAPACK ``dsyevr`` for the smallest eigenvalue (``jobz = 1``: and vector)."""
    lwork, liwork = _evr_work(P.shape[0])
    w, z, _, _, info = lapack.dsyevr(P, jobz, 'I', 1, 0.0, 1.0, 1, 1, 0.0, lwork, liwork, 0)
    if info != 0:
        raise LinAlgError(f'dsyevr failed (info = {info}) for lambda_min(P)')
    return w, z


#: above this many parameters the sampled law tracks lambda_min(P) (:class:`LambdaMinTracker`)
TRACK_MIN_P = 16


class LambdaMinTracker:
    """``lambda_min(P)`` of a symmetric matrix that changes little from one sample to the next.

    Certified to ``tol = atol + rtol * max(1, max_i P_ii)`` (default 1e-12 each; ``max_i
    P_ii`` is within a factor p of ``||P||``). From the eigenvector estimate ``v`` and the value
    ``lambda_prev`` of the last call:

    1. ``sigma = lambda_prev - margin |lambda_prev| - tol``; the Cholesky factorisation of
       ``P - sigma I`` (if it fails, ``lambda_min`` fell below ``sigma``: step 4);
    2. ``iterations`` steps of inverse iteration with that factor: ``v <- (P - sigma I)^-1 v``,
       normalised; then the Rayleigh quotient ``mu = v^T P v >= lambda_min(P)``;
    3. the certificate: if ``P - (mu - tol) I`` has a Cholesky factor, ``lambda_min(P) > mu -
       tol``, so ``mu`` is ``lambda_min`` to ``tol``: return it;
    4. otherwise (and on the first call) ``dsyevr`` gives ``lambda_min`` and ``v``
       (``fallbacks`` counts these calls).

    Two Cholesky factorisations and two triangular solves instead of a partial
    eigendecomposition: about twice as fast for p = 57 (the Panda's base parameters). On a
    3 s Panda run (3000 samples) it fell back 26 times (the first samples, where ``P`` is
    nearly singular and changes fast) and was within 5e-13 of ``dsyevr`` at every sample.
    """

    def __init__(self, atol: float = 1e-12, rtol: float = 1e-12, margin: float = 1e-3,
                 iterations: int = 2):
        self.atol, self.rtol, self.margin = float(atol), float(rtol), float(margin)
        self.iterations = int(iterations)
        self.v = None
        self.value = 0.0
        self.calls = 0
        self.fallbacks = 0
        self._buf = None

    def reset(self) -> None:
        """Forget the last eigenpair (the next call uses ``dsyevr``)."""
        self.v = None

    def _factor(self, P: np.ndarray, shift: float):
        """Cholesky factor of ``P - shift I`` (or None if it is not positive definite)."""
        buf = self._buf
        if buf is None or buf.shape != P.shape:
            buf = self._buf = np.empty_like(P, order='F')
        buf[...] = P
        buf.flat[::P.shape[0] + 1] -= shift
        c, info = lapack.dpotrf(buf, 1, 0, 1)
        return c if info == 0 else None

    def __call__(self, P: np.ndarray) -> float:
        self.calls += 1
        v = self.v
        if v is not None:
            tol = self.atol + self.rtol * max(1.0, float(P.diagonal().max()))
            lam = self.value
            c = self._factor(P, lam - self.margin * abs(lam) - tol)
            if c is not None:
                for _ in range(self.iterations):
                    y, _ = lapack.dpotrs(c, v, 1, 0)
                    norm = float(np.linalg.norm(y))
                    if not (norm > 0.0 and math.isfinite(norm)):
                        break
                    v = y / norm
                mu = float(v @ (P @ v))
                if math.isfinite(mu) and self._factor(P, mu - tol) is not None:
                    self.v, self.value = v, mu
                    return mu
        self.fallbacks += 1
        self.value, self.v = _lambda_min_vector(P)
        return self.value


def _lambda_min_vector(P: np.ndarray) -> tuple[float, np.ndarray]:
    """Return the smallest eigenvalue of ``P`` and a unit eigenvector (``dsyevr``)."""
    w, z = _dsyevr_smallest(P, 1)
    return float(w[0]), np.array(z[:, 0])


def solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return ``A^-1 b`` for a symmetric positive definite ``A``, by Cholesky.

    LAPACK ``dposv``, the routine behind ``scipy.linalg.cho_factor`` and ``cho_solve``.
    """
    _, x, info = lapack.dposv(A, b, 0, 0, 0)
    if info != 0:
        raise LinAlgError(f'{info}-th leading minor of Gamma + T rho P is not positive '
                          'definite' if info > 0 else f'dposv: illegal argument {-info}')
    return x


_EVR_WORK: dict[int, tuple[int, int]] = {}


def _evr_work(p: int) -> tuple[int, int]:
    """Work-space sizes of ``dsyevr`` for order ``p`` (queried once per size)."""
    if p not in _EVR_WORK:
        _EVR_WORK[p] = tuple(int(v) for v in lapack.dsyevr_lwork(p, 1)[:2])
    return _EVR_WORK[p]


class ArteagaTang(FilteredOutputs, AdaptiveLaw):
    """Arteaga-Tang adaptive law, eq. (3), (6)-(12); discretisation in the module docstring.

    Signals: ``s_1 .. s_n``; ``rho`` (9); ``lambda_min_P``; ``eps_norm = ||eps||``;
    ``h_norm = ||h||``; ``f_b_norm``; ``gamma_min``; ``bound_clips`` (guard activations,
    expected 0); ``sigma_1 .. sigma_p`` (12).

    Parameters
    ----------
    common : CommonGains
    gains : ArteagaTangGains
    model : RobotModel
    """

    name = 'arteaga_tang'

    @staticmethod
    def _signal_names(n: int, p: int) -> tuple[str, ...]:
        return (per_joint('s', n) + ('rho', 'lambda_min_P', 'eps_norm', 'h_norm', 'f_b_norm',
                                     'gamma_min', 'bound_clips') + per_joint('sigma', p))

    def __init__(self, common: CommonGains, gains: ArteagaTangGains, model):
        super().__init__(common, model)
        self.gains = gains
        self.filt = FilteredRegressor(model, gains.lambda_f)
        self.Z = np.zeros((self.p, self.p))
        self._r = np.zeros(self.p)
        self._YtY = np.zeros((self.p, self.p))     # Y_f^T Y_f at the last sample
        self._Ytt = np.zeros(self.p)               # Y_f^T tau_f at the last sample
        self._elapsed = 0.0
        self._clips = 0
        # lambda_min(P) in the sampled law: tracked for many parameters (URDF arms), a
        # partial eigendecomposition for few (the paper's arm: the fast path's own call)
        self._lambda_min = LambdaMinTracker() if self.p > TRACK_MIN_P else lambda_min

    # --- parameters ------------------------------------------------------------------------
    @classmethod
    def from_params(cls, p: dict, model=None) -> 'ArteagaTang':
        model = default_model(p) if model is None else model
        common = CommonGains.from_params(p, model)
        return cls(common, ArteagaTangGains.from_params(p, common), model)

    def configure(self, p: dict) -> None:
        common = CommonGains.from_params(p, self.model)
        gains = ArteagaTangGains.from_params(p, common)
        self.filt.lambda_f = gains.lambda_f
        self.common, self.gains = common, gains

    def gamma(self, t: float) -> np.ndarray:
        """``gamma_i(t)`` of (10) for constant ``a_i``."""
        g = self.gains
        return (self.common.gamma0 - g.gamma_d) * np.exp(-g.a * t) + g.gamma_d

    # --- state -------------------------------------------------------------------------------
    @property
    def r(self) -> np.ndarray:
        """``r`` of the implementation form (a copy); ``h = Z theta_hat - r``."""
        return np.array(self._r)

    @property
    def h(self) -> np.ndarray:
        """``h = Z theta_hat - r`` (= ``Z theta_tilde``)."""
        return self.Z @ self._theta_hat - self._r

    # --- discrete time -------------------------------------------------------------------
    def _reset_states(self, q, q_dot) -> None:
        Y_f = self.filt.reset(q, q_dot)
        self.Z = np.zeros((self.p, self.p))
        self._r = np.zeros(self.p)
        self._YtY = Y_f.T @ Y_f
        self._Ytt = Y_f.T @ self.filt.tau_f
        self._elapsed = 0.0
        self._clips = 0
        if isinstance(self._lambda_min, LambdaMinTracker):
            self._lambda_min.reset()

    def update(self, t, q, q_dot, ref: Reference, dt, tau_applied=None) -> np.ndarray:
        g, c = self.gains, self.common
        q, q_dot = np.asarray(q, dtype=float), np.asarray(q_dot, dtype=float)
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(c, q, q_dot, ref)
        Y_a = self.model.Y_a(q, q_dot, q_r_dot, q_r_ddot)
        Yas = Y_a.T @ s
        if dt > 0.0:
            # 1. filters, with the torque held over the last period
            Y_f = self.filt.update(dt, q, q_dot, self._held_torque(tau_applied))
            YtY, Ytt = Y_f.T @ Y_f, Y_f.T @ self.filt.tau_f
            # 2. Z and r, exact first-order hold
            e, w0, w1 = hold_weights(g.lam, dt)
            # Z <- e Z + lambda2 (w0 YtY_prev + w1 YtY), in place (p x p: no temporaries)
            Z = self.Z
            Z *= e
            Z += (g.lambda2 * w0) * self._YtY
            Z += (g.lambda2 * w1) * YtY
            self._r = e * self._r + g.lambda2 * (w0 * self._Ytt + w1 * Ytt)
            self._YtY, self._Ytt = YtY, Ytt
            self._elapsed += dt
        # robust gain (9) with P = Z + Y_f^T Y_f
        P = self.Z + self._YtY
        lam_min = max(self._lambda_min(P), 0.0)
        rho = g.rho1 * float(np.linalg.norm(Yas)) / (g.eps1 * (lam_min + g.eps2)) + g.rho2
        gamma = self.gamma(self._elapsed)
        th = self._theta_hat
        f_b_now = np.zeros(self.p)
        if dt > 0.0:
            # 3. (Gamma + T rho P) theta_hat+ = Gamma theta_hat - T (Y_a^T s - rho b)
            b = self._r + self._Ytt
            A = dt * rho * P + np.diag(gamma)
            nominal = solve_spd(A, gamma * th - dt * (Yas - rho * b))
            # 4. the bounding term f_b (11)-(12), per component
            bounded, clips = bounded_step(th, nominal, g)
            f_b_now = gamma * (bounded - (th + (nominal - th))) / dt
            self._clips += clips
            th = self._theta_hat = bounded
        # control (3)
        self._tau = tau = Y_a @ th - c.K_p * s
        eps = self.filt.Y_f @ th - self.filt.tau_f
        self._signals[:] = np.concatenate([
            s, [rho, lam_min, np.linalg.norm(eps), np.linalg.norm(self.Z @ th - self._r),
                np.linalg.norm(f_b_now), gamma.min(), self._clips], sigma(th, g)])
        return tau.copy()

    # --- continuous time -----------------------------------------------------------------
    def _slices(self) -> dict:
        """Layout of the continuous-time state: theta_hat | Z | r | w_1 | w_2 | tau_f."""
        n, p = self.n, self.p
        sizes = (('theta_hat', p), ('Z', p * p), ('r', p), ('w_1', n * p), ('w_2', n * p),
                 ('tau_f', n))
        out, start = {}, 0
        for name, size in sizes:
            out[name] = slice(start, start + size)
            start += size
        return out

    def ct_initial(self, q, q_dot) -> np.ndarray:
        S = self._slices()
        x = np.zeros(S['tau_f'].stop)
        x[S['theta_hat']] = self._theta_hat
        x[S['w_1']] = self.model.Y_1(np.asarray(q, float), np.asarray(q_dot, float)).ravel()
        return x

    def _ct_parts(self, t, x, q, q_dot, ref):
        S, n, p = self._slices(), self.n, self.p
        th = x[S['theta_hat']]
        Z = x[S['Z']].reshape(p, p)
        r = x[S['r']]
        w_1 = x[S['w_1']].reshape(n, p)
        w_2 = x[S['w_2']].reshape(n, p)
        tau_f = x[S['tau_f']]
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(self.common, q, q_dot, ref)
        Y_a = self.model.Y_a(q, q_dot, q_r_dot, q_r_ddot)
        return th, Z, r, w_1, w_2, tau_f, s, Y_a

    def _ct_gain(self, th, Z, r, Y_f, tau_f, Y_a, s):
        """``(P, lambda_min(P), rho, g_vec)`` of the continuous law at one state."""
        g = self.gains
        P = Z + Y_f.T @ Y_f
        lam_min = max(lambda_min(P), 0.0)
        Yas = Y_a.T @ s
        rho = g.rho1 * float(np.linalg.norm(Yas)) / (g.eps1 * (lam_min + g.eps2)) + g.rho2
        return P, lam_min, rho, Yas + rho * (P @ th - r - Y_f.T @ tau_f)

    def ct_rhs(self, t, x, q, q_dot, ref, apply):
        g = self.gains
        th, Z, r, w_1, w_2, tau_f, s, Y_a = self._ct_parts(t, x, q, q_dot, ref)
        tau_a = apply(Y_a @ th - self.common.K_p * s)
        w1_dot, w2_dot, tauf_dot, Y_f = self.filt.derivatives(q, q_dot, w_1, w_2, tau_f, tau_a)
        _, _, _, g_vec = self._ct_gain(th, Z, r, Y_f, tau_f, Y_a, s)
        x_dot = np.empty_like(x)
        S = self._slices()
        x_dot[S['theta_hat']] = -(g_vec - f_b(th, g_vec, self.common, g)) / self.gamma(t)
        x_dot[S['Z']] = (-g.lam * Z + g.lambda2 * (Y_f.T @ Y_f)).ravel()
        x_dot[S['r']] = -g.lam * r + g.lambda2 * (Y_f.T @ tau_f)
        x_dot[S['w_1']] = w1_dot.ravel()
        x_dot[S['w_2']] = w2_dot.ravel()
        x_dot[S['tau_f']] = tauf_dot
        return tau_a, x_dot

    def ct_signals(self, t, x, q, q_dot, ref) -> np.ndarray:
        g = self.gains
        th, Z, r, w_1, w_2, tau_f, s, Y_a = self._ct_parts(t, x, q, q_dot, ref)
        Y_f = self.filt.derivatives(q, q_dot, w_1, w_2, tau_f, np.zeros(self.n))[3]
        _, lam_min, rho, g_vec = self._ct_gain(th, Z, r, Y_f, tau_f, Y_a, s)
        return np.concatenate([
            s, [rho, lam_min, np.linalg.norm(Y_f @ th - tau_f), np.linalg.norm(Z @ th - r),
                np.linalg.norm(f_b(th, g_vec, self.common, g)), self.gamma(t).min(), 0.0],
            sigma(th, g)])
