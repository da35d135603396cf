"""The paper's desired trajectory (Section IV, SPEC 3), per joint, with analytic derivatives.

For each of the ``n`` joints::

    q_d_i(t) = q0_i + (k_i1 + k_i2 sin(w_i t)) (1 - exp(-k_ei t^3))

The paper's form (SPEC 3) is ``q0 = 0``, ``n = 2``. The offset ``q0`` (default zero) lets an
arm start at a posture inside its joint limits (the Panda's joint 4 range is
[-3.07, -0.07] rad, so ``q = 0`` is outside it): ``q_d(0) = q0``, so the plant should start
there too.

With ``a = k1 + k2 sin(w t)`` and ``b = 1 - e``, ``e = exp(-k_e t^3)``:
``b' = 3 k_e t^2 e``, ``b'' = (6 k_e t - 9 k_e^2 t^4) e``, so
``q_d = q0 + a b``, ``q_d_dot = a' b + a b'``, ``q_d_ddot = a'' b + 2 a' b' + a b''``;
``q_d(0) = q0`` and the two derivatives vanish at t = 0.

Three implementations of the same formulas, with the same order of operations:

- :meth:`Trajectory.evaluate` in the paper's case (``n = 2``, ``q0 = 0``): both joints written
  out with scalar maths (a 1 kHz controller calls it every sample, and its numbers are those
  of every published run of this package);
- :meth:`Trajectory.evaluate` in any other case: one loop over the joints with scalar maths
  (for the 1 to ~10 joints of an arm this is about 3 times faster than numpy on vectors of
  that size, whose per-call overhead dominates; measured with 7 joints);
- :meth:`Trajectory.sample`: numpy, vectorised over many times and all joints at once (for
  analysis, plots, checks of a trajectory).

``test/test_trajectory.py`` checks that they agree.

:meth:`Trajectory.default_for` derives a trajectory from a robot model's joint limits (see
there for the choices).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping, NamedTuple

import numpy as np

from .checks import as_vector
from .config.schema import PER_JOINT, Derived, Param, gt, resolve

if TYPE_CHECKING:  # pragma: no cover
    from .robots.base import RobotModel


#: the trajectory's parameters (SPEC 3), in the controller's schema
PARAMETERS = (
    Param('trajectory.k1_deg', 'double_array', 'desired trajectory offsets k_i1, SPEC 3', 'deg',
          validators=(PER_JOINT,), group='trajectory'),
    Param('trajectory.k2_deg', 'double_array', 'desired trajectory amplitudes k_i2, SPEC 3',
          'deg', validators=(PER_JOINT,), group='trajectory'),
    Param('trajectory.w', 'double_array', 'desired trajectory frequencies w_i, SPEC 3', 'rad/s',
          validators=(PER_JOINT,), group='trajectory'),
    Param('trajectory.k_e', 'double_array', 'desired trajectory start-up rates k_ei, SPEC 3',
          '1/s^3', validators=(PER_JOINT, gt(0.0)), group='trajectory'),
    Param('trajectory.q0_deg', 'double_array', 'desired trajectory posture q0_i about which it '
          'moves (the paper: 0)', 'deg',
          default=Derived(lambda d: [0.0] * len(d['joints']), 'zero, one per joint'),
          validators=(PER_JOINT,), group='trajectory'),
)


class Reference(NamedTuple):
    """Desired position, velocity and acceleration at one instant (each shape (n,))."""

    q_d: np.ndarray
    q_d_dot: np.ndarray
    q_d_ddot: np.ndarray


#: Defaults of :meth:`Trajectory.default_for` (documented there).
DEFAULT_POSITION_FRACTION = 0.5
DEFAULT_VELOCITY_FRACTION = 0.5
DEFAULT_K_E = 2.0
DEFAULT_W_SCALE = 1.0
#: Half-range (rad) assumed for a joint without (finite) position limits: +-pi.
CONTINUOUS_HALF_RANGE = math.pi


def startup_rate_peak(k_e) -> np.ndarray:
    """Largest value over t >= 0 of ``b'(t) = 3 k_e t^2 exp(-k_e t^3)`` (1/s).

    With ``u = k_e t^3``, ``b' = 3 k_e^(1/3) u^(2/3) e^(-u)``, largest at ``u = 2/3``:
    ``3 k_e^(1/3) (2/3)^(2/3) e^(-2/3)`` (about ``1.175 k_e^(1/3)``), at
    ``t = (2 / (3 k_e))^(1/3)``.
    """
    k_e = np.asarray(k_e, dtype=float)
    return 3.0 * np.cbrt(k_e) * (2.0 / 3.0) ** (2.0 / 3.0) * math.exp(-2.0 / 3.0)


def _primes(n: int) -> list[int]:
    out: list[int] = []
    c = 2
    while len(out) < n:
        if all(c % p for p in out if p * p <= c):
            out.append(c)
        c += 1
    return out


@dataclass(frozen=True)
class Trajectory:
    """Desired trajectory of SPEC 3, one set of constants per joint (see the module docstring).

    Parameters
    ----------
    k1, k2 : sequence of float
        Offsets ``k_i1`` and amplitudes ``k_i2`` in radians, one per joint.
    w : sequence of float
        Angular frequencies ``w_i`` (rad/s).
    k_e : sequence of float
        Start-up rates ``k_ei`` (s^-3), > 0.
    q0 : sequence of float, optional
        Offsets ``q0_i`` (rad), the posture at t <= 0; default zero (the paper's form).

    All have the same length ``n`` (the number of joints, >= 1); the attributes are tuples.
    """

    k1: tuple[float, ...]
    k2: tuple[float, ...]
    w: tuple[float, ...]
    k_e: tuple[float, ...]
    q0: tuple[float, ...] | None = None
    _v: tuple = field(init=False, repr=False, compare=False)
    _rows: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        k1 = as_vector('trajectory.k1', self.k1)
        n = len(k1)
        if n == 0:
            raise ValueError("parameter 'trajectory.k1': expected one value per joint, got none")
        object.__setattr__(self, 'k1', tuple(k1))
        for name in ('k2', 'w'):
            object.__setattr__(self, name, tuple(as_vector(f'trajectory.{name}',
                                                           getattr(self, name), n)))
        object.__setattr__(self, 'k_e', tuple(as_vector('trajectory.k_e', self.k_e, n,
                                                        positive=True)))
        q0 = (0.0,) * n if self.q0 is None else tuple(as_vector('trajectory.q0', self.q0, n))
        object.__setattr__(self, 'q0', q0)
        K1, K2, W, KE, Q0 = (np.array(v, dtype=float)  # noqa: N806 (arrays of k1, k2, w, k_e, q0)
                             for v in (k1, self.k2, self.w, self.k_e, q0))
        # constant prefixes of the products in the formulas, per joint (see evaluate())
        object.__setattr__(self, '_v', (Q0, K1, K2, W, K2 * W, -K2 * W * W, -KE, 3.0 * KE,
                                        6.0 * KE, 9.0 * KE * KE))
        # the same constants per joint as Python floats, for the loop of evaluate()
        object.__setattr__(self, '_rows', tuple(zip(*(v.tolist() for v in self._v))))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.k1)

    # --- construction ----------------------------------------------------------------------
    @classmethod
    def from_params(cls, p: Mapping[str, Any], n: int | None = None) -> 'Trajectory':
        """From flat parameters, angles in degrees.

        ``trajectory.k1_deg``, ``trajectory.k2_deg`` (deg), ``trajectory.w`` (rad/s),
        ``trajectory.k_e`` (s^-3) and, optionally, ``trajectory.q0_deg`` (deg; missing or
        empty: zero), each with one value per joint.

        Parameters
        ----------
        p : mapping
            The flat parameters.
        n : int, optional
            Number of joints expected (default: the length of ``trajectory.k1_deg``).

        Raises
        ------
        ValueError
            A parameter is missing, not a list of finite numbers, not one per joint (``n``),
            or a start-up rate ``<= 0``: the message of its entry of :data:`PARAMETERS` (the
            one the controller's schema gives), naming the parameter.
        """
        k1 = p.get('trajectory.k1_deg')
        if callable(getattr(k1, 'tolist', None)):
            k1 = k1.tolist()
        if n is None:   # as many joints as k1 has values
            n = len(k1) if isinstance(k1, (list, tuple)) else 1
            if n == 0:
                raise ValueError("parameter 'trajectory.k1_deg': expected one value per joint, "
                                 'got none')
        q0_deg = p.get('trajectory.q0_deg')
        no_q0 = q0_deg is None or (hasattr(q0_deg, '__len__') and not isinstance(q0_deg, str)
                                   and len(q0_deg) == 0)
        table = [q for q in PARAMETERS if not (no_q0 and q.name == 'trajectory.q0_deg')]
        v = resolve(table, {**p, 'joints': [f'joint{i + 1}' for i in range(n)]},
                    defaults=False)

        def radians(name):
            return tuple(math.radians(x) for x in v[name])
        return cls(k1=radians('trajectory.k1_deg'), k2=radians('trajectory.k2_deg'),
                   w=tuple(float(x) for x in v['trajectory.w']),
                   k_e=tuple(float(x) for x in v['trajectory.k_e']),
                   q0=None if no_q0 else radians('trajectory.q0_deg'))

    def to_params(self) -> dict:
        """Return the flat parameters :meth:`from_params` reads (degrees), e.g. for a file."""
        return {'trajectory.k1_deg': [math.degrees(v) for v in self.k1],
                'trajectory.k2_deg': [math.degrees(v) for v in self.k2],
                'trajectory.w': list(self.w), 'trajectory.k_e': list(self.k_e),
                'trajectory.q0_deg': [math.degrees(v) for v in self.q0]}

    @classmethod
    def default_for(cls, model: 'RobotModel', *,
                    position_fraction: float = DEFAULT_POSITION_FRACTION,
                    velocity_fraction: float = DEFAULT_VELOCITY_FRACTION,
                    k_e: float = DEFAULT_K_E, w_scale: float = DEFAULT_W_SCALE) -> 'Trajectory':
        """Return a trajectory for ``model``, from its joint limits, exciting every parameter.

        One sinusoid per joint about the middle of its range, with distinct incommensurate
        frequencies, so that the regressor sees every combination of joint motions (each
        ``sin q_i`` of a sinusoidal ``q_i`` is rich in harmonics, and the frequency sums and
        differences of different joints never coincide). Per joint ``i``, with position
        limits ``[l_i, u_i]`` and velocity limit ``v_i`` (``model.limits``):

        - ``q0_i = (l_i + u_i) / 2``, the middle of the range; half-range
          ``r_i = (u_i - l_i) / 2``;
        - ``k_i1 = 0``, ``k_i2 = A_i`` with
          ``A_i = min(position_fraction r_i, velocity_fraction v_i / V_i)`` and
          ``V_i = sqrt(w_i^2 + b'_max^2)``, ``b'_max`` = :func:`startup_rate_peak` ``(k_e)``;
        - ``w_i = w_scale sqrt(P_i)`` rad/s with ``P_i`` the i-th prime (1.41, 1.73, 2.24,
          2.65, 3.32, 3.61, 4.12 rad/s for seven joints): square roots of distinct primes
          are linearly independent over the rationals, so no two frequencies (nor sums of
          them) are commensurate. The proximal joints, which move the most inertia, get the
          slowest ones;
        - ``k_ei = k_e`` (default 2 s^-3, the paper's ``k_e1``: the start-up factor reaches
          0.99 at 1.3 s).

        Guarantees, analytically (for every t >= 0, start-up included):
        ``|q_d_i - q0_i| = |A_i sin(w_i t)| b(t) <= A_i <= position_fraction r_i``, so the
        desired position stays in the middle ``position_fraction`` of the range (the default
        0.5 leaves a quarter of the range on each side for tracking errors); and
        ``|q_d_dot_i| = A_i |w_i cos(w_i t) b + sin(w_i t) b'| <= A_i V_i <=
        velocity_fraction v_i`` (Cauchy-Schwarz with ``b <= 1``, ``b' <= b'_max``).
        :meth:`position_bound` and :meth:`velocity_bound` return these bounds. Accelerations
        and torques are not limited by construction (``JointLimits`` has no acceleration
        limit); check the torque the arm needs against its effort limits for a new arm.

        Joints without finite limits: a continuous joint (both position limits infinite) gets
        ``q0_i = 0`` and the half-range ``r_i = pi`` (amplitude 90 deg with the default
        fraction); a joint with one finite limit is centred ``pi`` inside it with the same
        half-range. A velocity limit that is infinite, NaN or ``<= 0`` (URDFs without one
        often write 0) is treated as absent: the amplitude is then set by the position alone.

        Parameters
        ----------
        model : RobotModel
            Uses ``model.n`` and ``model.limits.lower``, ``.upper``, ``.velocity``.
        position_fraction, velocity_fraction : float
            In (0, 1]: the share of the half-range and of the velocity limit the desired
            motion may use.
        k_e : float
            Start-up rate of every joint (s^-3), > 0.
        w_scale : float
            Scale of the frequencies (rad/s), > 0.

        Raises
        ------
        ValueError
            A fraction outside (0, 1], a non-positive ``k_e`` or ``w_scale``, or a joint whose
            position range is empty or inverted (named).
        """
        for name, v in (('position_fraction', position_fraction),
                        ('velocity_fraction', velocity_fraction)):
            if not (isinstance(v, (int, float)) and 0.0 < v <= 1.0):
                raise ValueError(f'{name} must be in (0, 1], got {v!r}')
        for name, v in (('k_e', k_e), ('w_scale', w_scale)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {v!r}')
        n = model.n
        names = tuple(model.joint_names)
        lim = model.limits
        lower = np.broadcast_to(np.asarray(lim.lower, dtype=float), (n,))
        upper = np.broadcast_to(np.asarray(lim.upper, dtype=float), (n,))
        vel = np.broadcast_to(np.asarray(lim.velocity, dtype=float), (n,))
        w = float(w_scale) * np.sqrt(np.array(_primes(n), dtype=float))
        bpeak = float(startup_rate_peak(k_e))
        q0 = np.zeros(n)
        amp = np.zeros(n)
        for i in range(n):
            lo, hi = float(lower[i]), float(upper[i])
            if math.isnan(lo) or math.isnan(hi):
                raise ValueError(f'joint {names[i]!r}: position limit is NaN ({lo}, {hi})')
            fin_lo, fin_hi = math.isfinite(lo), math.isfinite(hi)
            if fin_lo and fin_hi:
                if not hi > lo:
                    raise ValueError(f'joint {names[i]!r}: position range [{lo}, {hi}] is '
                                     'empty or inverted; a trajectory cannot move it')
                q0[i], half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            elif fin_lo:
                q0[i], half = lo + CONTINUOUS_HALF_RANGE, CONTINUOUS_HALF_RANGE
            elif fin_hi:
                q0[i], half = hi - CONTINUOUS_HALF_RANGE, CONTINUOUS_HALF_RANGE
            else:
                if lo > hi:
                    raise ValueError(f'joint {names[i]!r}: position range [{lo}, {hi}] is '
                                     'inverted')
                q0[i], half = 0.0, CONTINUOUS_HALF_RANGE
            a = position_fraction * half
            v = float(vel[i])
            if math.isfinite(v) and v > 0.0:
                a = min(a, velocity_fraction * v / math.hypot(w[i], bpeak))
            amp[i] = a
        return cls(k1=(0.0,) * n, k2=tuple(amp.tolist()), w=tuple(w.tolist()),
                   k_e=(float(k_e),) * n, q0=tuple(q0.tolist()))

    # --- bounds ------------------------------------------------------------------------------
    def position_bound(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)``: ``lo <= q_d(t) <= hi`` for all t, ``q0 -+ (|k1| + |k2|)``.

        Since ``0 <= b(t) < 1``, ``|q_d - q0| = |a| b <= |k1| + |k2|``.
        """
        Q0, K1, K2 = self._v[0], self._v[1], self._v[2]  # noqa: N806 (arrays)
        r = np.abs(K1) + np.abs(K2)
        return Q0 - r, Q0 + r

    def velocity_bound(self) -> np.ndarray:
        """Per joint ``max_t |q_d_dot| <= |k2| sqrt(w^2 + b'_max^2) + |k1| b'_max``.

        From ``q_d_dot = k2 (w cos(w t) b + sin(w t) b') + k1 b'`` with ``b <= 1`` and
        ``b' <= b'_max`` (:func:`startup_rate_peak`).
        """
        K1, K2, W = self._v[1], self._v[2], self._v[3]  # noqa: N806 (arrays)
        bp = startup_rate_peak(self.k_e)
        return np.abs(K2) * np.hypot(W, bp) + np.abs(K1) * bp

    # --- evaluation ----------------------------------------------------------------------------
    def evaluate(self, t: float) -> Reference:
        """``q_d, q_d_dot, q_d_ddot`` at time ``t`` (s); constant ``q_d = q0`` for t <= 0.

        The formulas joint by joint, as Python floats (cheaper than numpy for a few joints);
        the constant factors are the left-to-right prefixes of the products in the module
        docstring's formulas. The three arrays are views of one buffer of ``3 n`` numbers, new
        at every call.
        """
        rows = self._rows
        n = len(rows)
        out = _empty(3 * n)
        if t <= 0.0:
            out[:n] = self.q0
            out[n:].fill(0.0)
            return Reference(out[:n], out[n:2 * n], out[2 * n:])
        vals = [0.0] * (3 * n)
        t2 = t * t
        for i, (q0, k1, k2, w, kw, kww, nke, ke3, ke6, ke9) in enumerate(rows):
            sw = _sin(w * t)
            a = k1 + k2 * sw
            a1 = kw * _cos(w * t)
            a2 = kww * sw
            x = nke * t2 * t
            e = _exp(x)
            b = -_expm1(x)
            b1 = ke3 * t2 * e
            b2 = (ke6 * t - ke9 * t2 * t2) * e
            vals[i] = q0 + a * b
            vals[n + i] = a1 * b + a * b1
            vals[2 * n + i] = a2 * b + 2.0 * a1 * b1 + a * b2
        out[:] = vals
        return Reference(out[:n], out[n:2 * n], out[2 * n:])

    def sample(self, t) -> Reference:
        """:meth:`evaluate` at many times: ``t`` of shape (N,) gives arrays of shape (N, n).

        Vectorised with numpy over times and joints; the same order of operations as
        :meth:`evaluate`.
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        n = len(self.k1)
        out = np.empty((3, t.size, n))
        tt = np.maximum(t, 0.0)[:, None]   # t <= 0: b = b' = b'' = 0, q_d = q0
        self._formulas(tt, out[0], out[1], out[2])
        return Reference(out[0], out[1], out[2])

    def _formulas(self, t, q, q_dot, q_ddot) -> None:
        """Write ``q_d``, ``q_d_dot``, ``q_d_ddot`` at ``t`` into the given arrays.

        ``t`` is a column of times, broadcast against the joints; the order of operations is
        that of :meth:`evaluate`.
        """
        Q0, K1, K2, W, KW, KWW, NKE, KE3, KE6, KE9 = self._v  # noqa: N806 (arrays)
        t2 = t * t
        wt = W * t
        sw = np.sin(wt)
        a = K1 + K2 * sw
        a1 = KW * np.cos(wt)
        a2 = KWW * sw
        x = NKE * t2 * t
        e = np.exp(x)
        b = -np.expm1(x)
        b1 = KE3 * t2 * e
        b2 = (KE6 * t - KE9 * t2 * t2) * e
        np.add(Q0, a * b, out=q)
        np.add(a1 * b, a * b1, out=q_dot)
        np.add(a2 * b + 2.0 * a1 * b1, a * b2, out=q_ddot)


_empty = np.empty
_sin, _cos, _exp, _expm1 = math.sin, math.cos, math.exp, math.expm1
