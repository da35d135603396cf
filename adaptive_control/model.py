"""The Reyes-Kelly two-link direct-drive arm in the vertical plane (SPEC 2, paper eq. (1)).

``H(q) q_ddot + C(q, q_dot) q_dot + D q_dot + f_c(q_dot) + g(q) = tau``, linear in the nine
parameters ``theta = [t1 .. t9]``. Angles are measured from the downward vertical.

This module holds the dynamics, the regressors of the paper and the filtered regressor:

- :func:`Y` -- the control regressor ``Y_a = Y(q, q_dot, q_r_dot, q_r_ddot)`` of (27);
- :func:`Y_1`, :func:`Y_2` -- the split ``tau = d/dt(Y_1 theta) + Y_2 theta`` used to filter
  the regressor without the acceleration;
- :class:`FilteredRegressor` -- ``Y_f = W(s) Y`` and ``tau_f = W(s) tau`` with
  ``W(s) = lambda_f / (s + lambda_f)`` (SPEC 4).

Everything is plain numpy; the 2-joint expressions are written out with scalar maths, which
is several times faster than small-matrix numpy calls at a 1 kHz rate.

Coulomb friction: one sign function :func:`sgn_c` is used by the plant and by every regressor,
``tanh(v / v_c)`` with ``v_c = 1e-3 rad/s`` by default, ``v_c = 0`` the exact sign.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .params import as_scalar, as_vector

N_JOINTS = 2
N_PARAMS = 9
PARAM_NAMES = ('theta_1', 'theta_2', 'theta_3', 'theta_4', 'theta_5',
               'theta_6', 'theta_7', 'theta_8', 'theta_9')
PARAM_UNITS = ('kg m^2', 'kg m^2', 'kg m^2', 'N m', 'N m', 'N m s/rad', 'N m s/rad', 'N m', 'N m')


def sgn_c(v: float, v_c: float) -> float:
    """Coulomb sign: ``tanh(v / v_c)``, or the exact sign (``sgn(0) = 0``) when ``v_c == 0``."""
    if v_c > 0.0:
        return math.tanh(v / v_c)
    return float(v > 0.0) - float(v < 0.0)


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of the arm (SPEC 2); ``theta`` in SI units."""

    theta: np.ndarray
    v_c: float = 1e-3
    tau_max: np.ndarray = field(default_factory=lambda: np.array([150.0, 15.0]))
    joint_names: tuple[str, ...] = ('joint1', 'joint2')

    @classmethod
    def from_params(cls, p: dict) -> 'ArmParams':
        """Build from flat ROS-style parameters (``model.theta``, ``model.v_c``, ``tau_max``)."""
        theta = np.array(as_vector('model.theta', p['model.theta'], N_PARAMS))
        v_c = as_scalar('model.v_c', p.get('model.v_c', 1e-3), nonnegative=True)
        tau_max = np.array(as_vector('tau_max', p.get('tau_max', [150.0, 15.0]), N_JOINTS,
                                     positive=True))
        names = tuple(str(n) for n in p.get('joint_names', ('joint1', 'joint2')))
        if len(names) != N_JOINTS or len(set(names)) != N_JOINTS or not all(names):
            raise ValueError(f"parameter 'joint_names': expected 2 distinct names, got {names}")
        return cls(theta=theta, v_c=v_c, tau_max=tau_max, joint_names=names)


# --- dynamics --------------------------------------------------------------------------------

def H(theta, q) -> np.ndarray:
    """Inertia matrix ``H(q)`` (symmetric positive definite)."""
    c2 = math.cos(q[1])
    h11 = theta[0] + 2.0 * theta[1] * c2
    h12 = theta[2] + theta[1] * c2
    return np.array([[h11, h12], [h12, theta[2]]])


def C(theta, q, q_dot) -> np.ndarray:
    """Coriolis/centrifugal matrix ``C(q, q_dot)``, Christoffel form (``H_dot - 2C`` skew)."""
    t2s2 = theta[1] * math.sin(q[1])
    return np.array([[-t2s2 * q_dot[1], -t2s2 * (q_dot[0] + q_dot[1])],
                     [t2s2 * q_dot[0], 0.0]])


def H_dot(theta, q, q_dot) -> np.ndarray:
    """Time derivative of ``H(q(t))``."""
    d = -theta[1] * math.sin(q[1]) * q_dot[1]
    return np.array([[2.0 * d, d], [d, 0.0]])


def g(theta, q) -> np.ndarray:
    """Gravity torques ``g(q)``."""
    s12 = math.sin(q[0] + q[1])
    return np.array([theta[3] * math.sin(q[0]) + theta[4] * s12, theta[4] * s12])


def D(theta) -> np.ndarray:
    """Viscous friction matrix ``D = diag(t6, t7)``."""
    return np.diag([theta[5], theta[6]])


def f_c(theta, q_dot, v_c: float) -> np.ndarray:
    """Coulomb friction ``[t8 sgn_c(q1_dot), t9 sgn_c(q2_dot)]``."""
    return np.array([theta[7] * sgn_c(q_dot[0], v_c), theta[8] * sgn_c(q_dot[1], v_c)])


def inverse_dynamics(theta, q, q_dot, q_ddot, v_c: float) -> np.ndarray:
    """``tau = H q_ddot + C q_dot + D q_dot + f_c(q_dot) + g(q)`` (eq. (1) plus Coulomb)."""
    return (H(theta, q) @ q_ddot + C(theta, q, q_dot) @ q_dot + D(theta) @ q_dot
            + f_c(theta, q_dot, v_c) + g(theta, q))


def forward_dynamics(theta, q, q_dot, tau, v_c: float) -> tuple[float, float]:
    """Joint accelerations ``q_ddot = H^-1 (tau - C q_dot - D q_dot - f_c - g)``.

    Scalar code (the plant calls it at every Runge-Kutta stage); returns a 2-tuple.
    """
    q1, q2 = q[0], q[1]
    v1, v2 = q_dot[0], q_dot[1]
    t1, t2, t3, t4, t5, t6, t7, t8, t9 = theta
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    s12 = math.sin(q1 + q2)
    h11 = t1 + 2.0 * t2 * c2
    h12 = t3 + t2 * c2
    h22 = t3
    t2s2 = t2 * s2
    if v_c > 0.0:
        sg1 = math.tanh(v1 / v_c)
        sg2 = math.tanh(v2 / v_c)
    else:
        sg1 = float(v1 > 0.0) - float(v1 < 0.0)
        sg2 = float(v2 > 0.0) - float(v2 < 0.0)
    # right-hand side tau - C q_dot - D q_dot - f_c - g
    b1 = (tau[0] + t2s2 * v2 * v1 + t2s2 * (v1 + v2) * v2 - t6 * v1 - t8 * sg1
          - t4 * math.sin(q1) - t5 * s12)
    b2 = tau[1] - t2s2 * v1 * v1 - t7 * v2 - t9 * sg2 - t5 * s12
    det = h11 * h22 - h12 * h12
    return ((h22 * b1 - h12 * b2) / det, (h11 * b2 - h12 * b1) / det)


# --- regressors ------------------------------------------------------------------------------

def Y(q, q_dot, q_r_dot, q_r_ddot, v_c: float, out: np.ndarray | None = None) -> np.ndarray:
    """Control regressor ``Y_a = Y(q, q_dot, q_r_dot, q_r_ddot)`` of (27), 2 x 9.

    ``Y_a theta = H(q) q_r_ddot + C(q, q_dot) q_r_dot + D q_r_dot + f_c(q_dot) + g(q)``;
    with ``q_r = q`` it is the regressor of the model (1) itself. Coulomb friction uses the
    measured velocity, as in (27).
    """
    q1, q2 = q[0], q[1]
    v1, v2 = q_dot[0], q_dot[1]
    r1, r2 = q_r_dot[0], q_r_dot[1]
    a1, a2 = q_r_ddot[0], q_r_ddot[1]
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    s1 = math.sin(q1)
    s12 = math.sin(q1 + q2)
    if out is None:
        out = np.zeros((N_JOINTS, N_PARAMS))
    else:
        out.fill(0.0)
    out[0, 0] = a1
    out[0, 1] = c2 * (2.0 * a1 + a2) - s2 * (v2 * r1 + (v1 + v2) * r2)
    out[0, 2] = a2
    out[0, 3] = s1
    out[0, 4] = s12
    out[0, 5] = r1
    out[0, 7] = sgn_c(v1, v_c)
    out[1, 1] = c2 * a1 + s2 * v1 * r1
    out[1, 2] = a1 + a2
    out[1, 4] = s12
    out[1, 6] = r2
    out[1, 8] = sgn_c(v2, v_c)
    return out


def Y_1(q, q_dot, out: np.ndarray | None = None) -> np.ndarray:
    """Momentum regressor: ``Y_1(q, q_dot) theta = H(q) q_dot`` (SPEC 4)."""
    v1, v2 = q_dot[0], q_dot[1]
    c2 = math.cos(q[1])
    if out is None:
        out = np.zeros((N_JOINTS, N_PARAMS))
    else:
        out.fill(0.0)
    out[0, 0] = v1
    out[0, 1] = c2 * (2.0 * v1 + v2)
    out[0, 2] = v2
    out[1, 1] = c2 * v1
    out[1, 2] = v1 + v2
    return out


def Y_2(q, q_dot, v_c: float, out: np.ndarray | None = None) -> np.ndarray:
    """Acceleration-free remainder: ``Y_2 theta = -C^T q_dot + D q_dot + f_c(q_dot) + g(q)``.

    With ``H_dot = C + C^T`` this gives ``tau = d/dt(H q_dot) + Y_2 theta`` (SPEC 4).
    """
    q1, q2 = q[0], q[1]
    v1, v2 = q_dot[0], q_dot[1]
    s12 = math.sin(q1 + q2)
    if out is None:
        out = np.zeros((N_JOINTS, N_PARAMS))
    else:
        out.fill(0.0)
    out[0, 3] = math.sin(q1)
    out[0, 4] = s12
    out[0, 5] = v1
    out[0, 7] = sgn_c(v1, v_c)
    out[1, 1] = math.sin(q2) * v1 * (v1 + v2)
    out[1, 4] = s12
    out[1, 6] = v2
    out[1, 8] = sgn_c(v2, v_c)
    return out


def hold_weights(a: float, T: float) -> tuple[float, float, float]:
    """Exact step of ``x_dot = -a x + u(t)`` over ``T`` with ``u`` linear from ``u0`` to ``u1``.

    Returns ``(e, w0, w1)`` with ``x(T) = e x(0) + w0 u0 + w1 u1`` (first-order hold;
    ``w0 + w1 = (1 - e) / a`` is the zero-order-hold gain). ``a >= 0``; small ``a T`` uses
    the series of the phi-functions to avoid cancellation.
    """
    aT = a * T
    e = math.exp(-aT)
    if aT < 1e-3:
        # phi1 = (1 - e) / aT, phi2 = (aT - (1 - e)) / aT^2, by their Taylor series
        phi1 = 1.0 - aT / 2.0 + aT * aT / 6.0 - aT ** 3 / 24.0
        phi2 = 0.5 - aT / 6.0 + aT * aT / 24.0 - aT ** 3 / 120.0
    else:
        one_e = -math.expm1(-aT)
        phi1 = one_e / aT
        phi2 = (aT - one_e) / (aT * aT)
    return e, T * (phi1 - phi2), T * phi2


class FilteredRegressor:
    """Filtered regressor ``Y_f = W(s) Y(q, q_dot, q_ddot)`` and torque ``tau_f = W(s) tau``.

    SPEC 4: with ``w_1 = W(s) Y_1`` (``w_1(0) = Y_1(q(0), q_dot(0))``) and ``w_2 = W(s) Y_2``
    (``w_2(0) = 0``), ``Y_f = lambda_f (Y_1 - w_1) + w_2`` needs no acceleration, and
    ``Y_f theta = tau_f`` holds for every torque history (``tau_f(0) = 0``). ``tau`` must be
    the torque actually applied (after saturation).

    Discretisation (exact first-order steps): the torque is piecewise constant (the plant holds
    it), so ``tau_f`` uses the exact zero-order-hold step ``x+ = x + (1 - exp(-lambda_f T))
    (tau - x)``; ``Y_1`` and ``Y_2`` vary continuously between samples, so ``w_1`` and ``w_2``
    use the exact first-order-hold step (:func:`hold_weights`), which keeps the identity
    ``Y_f theta = tau_f`` to O(T^2) instead of O(T).

    Parameters
    ----------
    lambda_f : float
        Filter bandwidth (rad/s), > 0.
    v_c : float
        Coulomb sign regularisation, as for the plant.
    """

    def __init__(self, lambda_f: float, v_c: float):
        self.lambda_f = as_scalar('lambda_f', lambda_f, positive=True)
        self.v_c = float(v_c)
        shape = (N_JOINTS, N_PARAMS)
        self.w_1 = np.zeros(shape)
        self.w_2 = np.zeros(shape)
        self.tau_f = np.zeros(N_JOINTS)
        self.Y_f = np.zeros(shape)
        self._Y_1 = np.zeros(shape)
        self._Y_2 = np.zeros(shape)
        self._Y_1_prev = np.zeros(shape)
        self._Y_2_prev = np.zeros(shape)

    def reset(self, q, q_dot) -> np.ndarray:
        """Initial conditions at a first sample: ``w_1 = Y_1``, ``w_2 = 0``, ``tau_f = 0``.

        Returns ``Y_f`` (zero) at that sample.
        """
        Y_1(q, q_dot, self._Y_1)
        Y_2(q, q_dot, self.v_c, self._Y_2)
        self.w_1[:] = self._Y_1
        self.w_2.fill(0.0)
        self.tau_f.fill(0.0)
        return self._output()

    def update(self, dt: float, q, q_dot, tau_applied) -> np.ndarray:
        """Advance over the last period ``dt`` to the new sample ``(q, q_dot)``; return ``Y_f``.

        ``tau_applied`` is the torque that acted during that period. The returned array is
        this object's buffer: copy it to keep it.
        """
        self._Y_1, self._Y_1_prev = self._Y_1_prev, self._Y_1
        self._Y_2, self._Y_2_prev = self._Y_2_prev, self._Y_2
        Y_1(q, q_dot, self._Y_1)
        Y_2(q, q_dot, self.v_c, self._Y_2)
        if dt > 0.0:
            lf = self.lambda_f
            e, w0, w1 = hold_weights(lf, dt)
            for w, prev, new in ((self.w_1, self._Y_1_prev, self._Y_1),
                                 (self.w_2, self._Y_2_prev, self._Y_2)):
                w *= e
                w += (lf * w0) * prev
                w += (lf * w1) * new
            self.tau_f *= e
            self.tau_f += (1.0 - e) * np.asarray(tau_applied, dtype=float)
        return self._output()

    def _output(self) -> np.ndarray:
        np.subtract(self._Y_1, self.w_1, out=self.Y_f)
        self.Y_f *= self.lambda_f
        self.Y_f += self.w_2
        return self.Y_f

    # continuous-time form (for solve_ivp) ----------------------------------------------------
    def derivatives(self, q, q_dot, w_1, w_2, tau_f, tau_applied):
        """``(w_1_dot, w_2_dot, tau_f_dot, Y_f)`` for given filter states (continuous time)."""
        y1 = Y_1(q, q_dot)
        y2 = Y_2(q, q_dot, self.v_c)
        lf = self.lambda_f
        Y_f = lf * (y1 - w_1) + w_2
        return lf * (y1 - w_1), lf * (y2 - w_2), lf * (np.asarray(tau_applied) - tau_f), Y_f
