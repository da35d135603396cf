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

import numpy as np

from ..checks import as_scalar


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


# --- dynamics --------------------------------------------------------------------------------

def H(theta, q) -> np.ndarray:
    """Inertia matrix ``H`` at ``q`` (symmetric positive definite)."""
    c2 = math.cos(q[1])
    h11 = theta[0] + 2.0 * theta[1] * c2
    h12 = theta[2] + theta[1] * c2
    return np.array([[h11, h12], [h12, theta[2]]])


def C(theta, q, q_dot) -> np.ndarray:
    """Coriolis/centrifugal matrix ``C`` at ``(q, q_dot)``: Christoffel, ``H_dot - 2C`` skew."""
    t2s2 = theta[1] * math.sin(q[1])
    return np.array([[-t2s2 * q_dot[1], -t2s2 * (q_dot[0] + q_dot[1])],
                     [t2s2 * q_dot[0], 0.0]])


def H_dot(theta, q, q_dot) -> np.ndarray:
    """Time derivative of ``H(q(t))``."""
    d = -theta[1] * math.sin(q[1]) * q_dot[1]
    return np.array([[2.0 * d, d], [d, 0.0]])


def g(theta, q) -> np.ndarray:
    """Gravity torques ``g`` at ``q``."""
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


def rk4_hold(theta, v_c: float, tau, h: float, n: int, q1: float, q2: float, v1: float,
             v2: float) -> tuple[float, float, float, float]:
    """``n`` classical RK4 steps of size ``h`` of the arm (1) with ``tau`` held constant.

    Returns ``(q1, q2, v1, v2)`` at the end. The four stages are
    :func:`forward_dynamics` written out inline (same operations in the same order, so the
    result is bit-identical to calling it), which removes the call and tuple overhead of the
    40 evaluations per 1 kHz period with 10 sub-steps. Plain scalar code that numba can
    compile unchanged (see :func:`adaptive_control.plants.two_link.integrator`).

    Parameters
    ----------
    theta : sequence of 9 floats
        True parameters.
    v_c : float
        Coulomb sign regularisation (:func:`sgn_c`).
    tau : 2 floats
        Torque held over the ``n`` steps.
    h : float
        Step size (s).
    n : int
        Number of steps.
    q1, q2, v1, v2 : float
        Initial joint angles and velocities.
    """
    t1, t2, t3, t4, t5, t6, t7, t8, t9 = theta
    tau1, tau2 = float(tau[0]), float(tau[1])
    sin, cos, tanh = math.sin, math.cos, math.tanh
    smooth = v_c > 0.0
    hh = 0.5 * h
    h6 = h / 6.0
    h22 = t3
    t2x2 = 2.0 * t2            # (2 t2) c2 is the rounding of 2.0 * t2 * c2
    for _ in range(n):
        # stage 1 at (q, v)
        c2 = cos(q2)
        s12 = sin(q1 + q2)
        h11 = t1 + t2x2 * c2
        h12 = t3 + t2 * c2
        t2s2 = t2 * sin(q2)
        if smooth:
            sg1 = tanh(v1 / v_c)
            sg2 = tanh(v2 / v_c)
        else:
            sg1 = (1.0 if v1 > 0.0 else 0.0) - (1.0 if v1 < 0.0 else 0.0)
            sg2 = (1.0 if v2 > 0.0 else 0.0) - (1.0 if v2 < 0.0 else 0.0)
        b1 = (tau1 + t2s2 * v2 * v1 + t2s2 * (v1 + v2) * v2 - t6 * v1 - t8 * sg1
              - t4 * sin(q1) - t5 * s12)
        b2 = tau2 - t2s2 * v1 * v1 - t7 * v2 - t9 * sg2 - t5 * s12
        det = h11 * h22 - h12 * h12
        k1a = (h22 * b1 - h12 * b2) / det
        k1b = (h11 * b2 - h12 * b1) / det
        # stage 2
        bq1 = q1 + hh * v1
        bq2 = q2 + hh * v2
        bv1 = v1 + hh * k1a
        bv2 = v2 + hh * k1b
        c2 = cos(bq2)
        s12 = sin(bq1 + bq2)
        h11 = t1 + t2x2 * c2
        h12 = t3 + t2 * c2
        t2s2 = t2 * sin(bq2)
        if smooth:
            sg1 = tanh(bv1 / v_c)
            sg2 = tanh(bv2 / v_c)
        else:
            sg1 = (1.0 if bv1 > 0.0 else 0.0) - (1.0 if bv1 < 0.0 else 0.0)
            sg2 = (1.0 if bv2 > 0.0 else 0.0) - (1.0 if bv2 < 0.0 else 0.0)
        b1 = (tau1 + t2s2 * bv2 * bv1 + t2s2 * (bv1 + bv2) * bv2 - t6 * bv1 - t8 * sg1
              - t4 * sin(bq1) - t5 * s12)
        b2 = tau2 - t2s2 * bv1 * bv1 - t7 * bv2 - t9 * sg2 - t5 * s12
        det = h11 * h22 - h12 * h12
        k2a = (h22 * b1 - h12 * b2) / det
        k2b = (h11 * b2 - h12 * b1) / det
        # stage 3
        cq1 = q1 + hh * bv1
        cq2 = q2 + hh * bv2
        cv1 = v1 + hh * k2a
        cv2 = v2 + hh * k2b
        c2 = cos(cq2)
        s12 = sin(cq1 + cq2)
        h11 = t1 + t2x2 * c2
        h12 = t3 + t2 * c2
        t2s2 = t2 * sin(cq2)
        if smooth:
            sg1 = tanh(cv1 / v_c)
            sg2 = tanh(cv2 / v_c)
        else:
            sg1 = (1.0 if cv1 > 0.0 else 0.0) - (1.0 if cv1 < 0.0 else 0.0)
            sg2 = (1.0 if cv2 > 0.0 else 0.0) - (1.0 if cv2 < 0.0 else 0.0)
        b1 = (tau1 + t2s2 * cv2 * cv1 + t2s2 * (cv1 + cv2) * cv2 - t6 * cv1 - t8 * sg1
              - t4 * sin(cq1) - t5 * s12)
        b2 = tau2 - t2s2 * cv1 * cv1 - t7 * cv2 - t9 * sg2 - t5 * s12
        det = h11 * h22 - h12 * h12
        k3a = (h22 * b1 - h12 * b2) / det
        k3b = (h11 * b2 - h12 * b1) / det
        # stage 4
        dq1 = q1 + h * cv1
        dq2 = q2 + h * cv2
        dv1 = v1 + h * k3a
        dv2 = v2 + h * k3b
        c2 = cos(dq2)
        s12 = sin(dq1 + dq2)
        h11 = t1 + t2x2 * c2
        h12 = t3 + t2 * c2
        t2s2 = t2 * sin(dq2)
        if smooth:
            sg1 = tanh(dv1 / v_c)
            sg2 = tanh(dv2 / v_c)
        else:
            sg1 = (1.0 if dv1 > 0.0 else 0.0) - (1.0 if dv1 < 0.0 else 0.0)
            sg2 = (1.0 if dv2 > 0.0 else 0.0) - (1.0 if dv2 < 0.0 else 0.0)
        b1 = (tau1 + t2s2 * dv2 * dv1 + t2s2 * (dv1 + dv2) * dv2 - t6 * dv1 - t8 * sg1
              - t4 * sin(dq1) - t5 * s12)
        b2 = tau2 - t2s2 * dv1 * dv1 - t7 * dv2 - t9 * sg2 - t5 * s12
        det = h11 * h22 - h12 * h12
        k4a = (h22 * b1 - h12 * b2) / det
        k4b = (h11 * b2 - h12 * b1) / det
        q1 += h6 * (v1 + 2.0 * bv1 + 2.0 * cv1 + dv1)
        q2 += h6 * (v2 + 2.0 * bv2 + 2.0 * cv2 + dv2)
        v1 += h6 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
        v2 += h6 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
    return q1, q2, v1, v2


# --- regressors ------------------------------------------------------------------------------

def Y(q, q_dot, q_r_dot, q_r_ddot, v_c: float, out: np.ndarray | None = None) -> np.ndarray:
    """Control regressor ``Y_a`` of (27) at ``(q, q_dot, q_r_dot, q_r_ddot)``, 2 x 9.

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
    """Momentum regressor ``Y_1``: ``Y_1 theta = H(q) q_dot`` (SPEC 4)."""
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
    aT = a * T  # noqa: N806 (the product a T)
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

    Implementation: only the structurally non-zero entries are carried, as Python floats
    (5 of ``Y_1``/``w_1``, 8 of ``Y_2``/``w_2``; see :data:`W1_ENTRIES`, :data:`W2_ENTRIES`),
    with exactly the element-wise arithmetic of the matrix form; ``w_1``, ``w_2`` and
    ``tau_f`` are arrays built on access, ``Y_f`` is this object's output buffer.

    Parameters
    ----------
    lambda_f : float
        Filter bandwidth (rad/s), > 0.
    v_c : float
        Coulomb sign regularisation, as for the plant.
    """

    #: ``(row, column)`` of the entries of ``Y_1`` (and ``w_1``) that can be non-zero
    W1_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2))
    #: ``(row, column)`` of the entries of ``Y_2`` (and ``w_2``) that can be non-zero
    W2_ENTRIES = ((0, 3), (0, 4), (0, 5), (0, 7), (1, 1), (1, 4), (1, 6), (1, 8))
    #: flat indices (row-major, 2 x 9) of the entries of ``Y_f`` that can be non-zero, in the
    #: order of :attr:`yf`
    YF_FLAT = (0, 1, 2, 3, 4, 5, 7, 10, 11, 13, 15, 17)

    def __init__(self, lambda_f: float, v_c: float):
        self.lambda_f = as_scalar('lambda_f', lambda_f, positive=True)
        self.v_c = float(v_c)
        self.Y_f = np.zeros((N_JOINTS, N_PARAMS))
        self._Y_f_flat = self.Y_f.reshape(-1)
        self._w1 = [0.0] * 5
        self._w2 = [0.0] * 8
        self._y1 = [0.0] * 5
        self._y2 = [0.0] * 8
        self._tf = (0.0, 0.0)
        #: the 12 possibly non-zero entries of ``Y_f`` (order of :attr:`YF_FLAT`), floats
        self.yf = [0.0] * 12
        self._hw = (None, None, None)      # (lambda_f, dt, hold_weights(lambda_f, dt))

    # --- state as arrays (new arrays: assign to change the state) ----------------------------
    @staticmethod
    def _to_array(entries, values) -> np.ndarray:
        out = np.zeros((N_JOINTS, N_PARAMS))
        for (i, j), v in zip(entries, values):
            out[i, j] = v
        return out

    @staticmethod
    def _from_array(entries, value, name) -> list:
        a = np.asarray(value, dtype=float)
        if a.shape != (N_JOINTS, N_PARAMS):
            raise ValueError(f'{name} must be 2 x 9, got shape {a.shape}')
        mask = np.ones(a.shape, dtype=bool)
        for i, j in entries:
            mask[i, j] = False
        if np.any(a[mask] != 0.0):
            raise ValueError(f'{name} is non-zero outside its structural entries {entries}')
        return [float(a[i, j]) for i, j in entries]

    @property
    def w_1(self) -> np.ndarray:
        """``w_1 = W(s) Y_1`` (2 x 9, a new array)."""
        return self._to_array(self.W1_ENTRIES, self._w1)

    @w_1.setter
    def w_1(self, value) -> None:
        self._w1 = self._from_array(self.W1_ENTRIES, value, 'w_1')

    @property
    def w_2(self) -> np.ndarray:
        """``w_2 = W(s) Y_2`` (2 x 9, a new array)."""
        return self._to_array(self.W2_ENTRIES, self._w2)

    @w_2.setter
    def w_2(self, value) -> None:
        self._w2 = self._from_array(self.W2_ENTRIES, value, 'w_2')

    @property
    def tau_f(self) -> np.ndarray:
        """Filtered applied torque ``tau_f`` (a new array)."""
        return np.array(self._tf)

    @tau_f.setter
    def tau_f(self, value) -> None:
        t1, t2 = np.broadcast_to(np.asarray(value, dtype=float), (N_JOINTS,)).tolist()
        self._tf = (t1, t2)

    @property
    def tau_f_pair(self) -> tuple[float, float]:
        """``tau_f`` as two floats."""
        return self._tf

    # --- discrete time ------------------------------------------------------------------------
    @staticmethod
    def _entries(q, q_dot, v_c):
        """``(Y_1 entries, Y_2 entries)`` at ``(q, q_dot)``, as :func:`Y_1` and :func:`Y_2`."""
        q1, q2 = float(q[0]), float(q[1])
        v1, v2 = float(q_dot[0]), float(q_dot[1])
        return _y12_entries(v1, v2, math.cos(q2), math.sin(q2), math.sin(q1),
                            math.sin(q1 + q2), sgn_c(v1, v_c), sgn_c(v2, v_c))

    def reset(self, q, q_dot) -> np.ndarray:
        """Set the initial conditions at a first sample: ``w_1 = Y_1``, ``w_2 = 0``, ``tau_f = 0``.

        Returns ``Y_f`` (zero) at that sample.
        """
        self._y1, self._y2 = self._entries(q, q_dot, self.v_c)
        self._w1 = list(self._y1)
        self._w2 = [0.0] * 8
        self._tf = (0.0, 0.0)
        return self._output()

    def update(self, dt: float, q, q_dot, tau_applied) -> np.ndarray:
        """Advance over the last period ``dt`` to the new sample ``(q, q_dot)``; return ``Y_f``.

        ``tau_applied`` is the torque that acted during that period. The returned array is
        this object's buffer: copy it to keep it.
        """
        y1, y2 = self._entries(q, q_dot, self.v_c)
        if dt > 0.0:
            tau1, tau2 = np.broadcast_to(np.asarray(tau_applied, dtype=float), (2,)).tolist()
        else:                        # not used: no time passes
            tau1 = tau2 = 0.0
        return self.advance(dt, y1, y2, tau1, tau2)

    def advance(self, dt: float, y1, y2, tau1: float, tau2: float) -> np.ndarray:
        """:meth:`update` from the entries of ``Y_1``, ``Y_2`` at the new sample (scalar API).

        ``y1``, ``y2`` are as returned by :func:`_y12_entries` (5 and 8 floats). Returns the
        ``Y_f`` buffer; :attr:`yf` and :attr:`tau_f_pair` hold the same values as floats.
        """
        y1_prev, y2_prev = self._y1, self._y2
        self._y1, self._y2 = y1, y2
        if dt > 0.0:
            lf = self.lambda_f
            key = self._hw
            if key[0] == lf and key[1] == dt:
                e, w0, w1 = key[2]
            else:
                e, w0, w1 = hold_weights(lf, dt)
                self._hw = (lf, dt, (e, w0, w1))
            # w <- e w + (lf w0) Y_prev + (lf w1) Y_new, element-wise as the matrix form
            c0 = lf * w0
            c1 = lf * w1
            a0, a1, a2, a3, a4 = self._w1
            p0, p1, p2, p3, p4 = y1_prev
            n0, n1, n2, n3, n4 = y1
            w_1 = [a0 * e + c0 * p0 + c1 * n0, a1 * e + c0 * p1 + c1 * n1,
                   a2 * e + c0 * p2 + c1 * n2, a3 * e + c0 * p3 + c1 * n3,
                   a4 * e + c0 * p4 + c1 * n4]
            self._w1 = w_1
            a0, a1, a2, a3, a4, a5, a6, a7 = self._w2
            p0, p1, p2, p3, p4, p5, p6, p7 = y2_prev
            n0, n1, n2, n3, n4, n5, n6, n7 = y2
            self._w2 = w_2 = [a0 * e + c0 * p0 + c1 * n0, a1 * e + c0 * p1 + c1 * n1,
                              a2 * e + c0 * p2 + c1 * n2, a3 * e + c0 * p3 + c1 * n3,
                              a4 * e + c0 * p4 + c1 * n4, a5 * e + c0 * p5 + c1 * n5,
                              a6 * e + c0 * p6 + c1 * n6, a7 * e + c0 * p7 + c1 * n7]
            one_e = 1.0 - e
            tf1, tf2 = self._tf
            self._tf = (tf1 * e + one_e * tau1, tf2 * e + one_e * tau2)
        else:
            w_1, w_2 = self._w1, self._w2
        # Y_f = lambda_f (Y_1 - w_1) + w_2 into the buffer and yf (see _output)
        lf = self.lambda_f
        yf = [(y1[0] - w_1[0]) * lf, (y1[1] - w_1[1]) * lf, (y1[2] - w_1[2]) * lf,
              w_2[0], w_2[1], w_2[2], w_2[3],
              (y1[3] - w_1[3]) * lf + w_2[4], (y1[4] - w_1[4]) * lf, w_2[5], w_2[6], w_2[7]]
        self.yf = yf
        f = self._Y_f_flat
        (f[0], f[1], f[2], f[3], f[4], f[5], f[7], f[10], f[11], f[13], f[15],
         f[17]) = yf
        return self.Y_f

    def _output(self) -> np.ndarray:
        """``Y_f = lambda_f (Y_1 - w_1) + w_2`` into the buffer and :attr:`yf`."""
        lf = self.lambda_f
        y1, w1, w2 = self._y1, self._w1, self._w2
        # (written out again in advance(), for speed)
        yf = [(y1[0] - w1[0]) * lf, (y1[1] - w1[1]) * lf, (y1[2] - w1[2]) * lf,
              w2[0], w2[1], w2[2], w2[3],
              (y1[3] - w1[3]) * lf + w2[4], (y1[4] - w1[4]) * lf, w2[5], w2[6], w2[7]]
        self.yf = yf
        f = self._Y_f_flat
        (f[0], f[1], f[2], f[3], f[4], f[5], f[7], f[10], f[11], f[13], f[15],
         f[17]) = yf
        return self.Y_f

    # continuous-time form (for solve_ivp) ----------------------------------------------------
    def derivatives(self, q, q_dot, w_1, w_2, tau_f, tau_applied):
        """``(w_1_dot, w_2_dot, tau_f_dot, Y_f)`` for given filter states (continuous time)."""
        y1 = Y_1(q, q_dot)
        y2 = Y_2(q, q_dot, self.v_c)
        lf = self.lambda_f
        Y_f = lf * (y1 - w_1) + w_2
        return lf * (y1 - w_1), lf * (y2 - w_2), lf * (np.asarray(tau_applied) - tau_f), Y_f


def _y12_entries(v1, v2, c2, s2, s1, s12, sg1, sg2):
    """Return the non-zero entries of ``Y_1`` (5) and ``Y_2`` (8).

    With the arithmetic of :func:`Y_1` and :func:`Y_2`, in the order of
    :attr:`FilteredRegressor.W1_ENTRIES`, ``W2_ENTRIES``.

    Arguments: joint velocities, ``cos q2``, ``sin q2``, ``sin q1``, ``sin(q1 + q2)`` and the
    Coulomb signs ``sgn_c(v1)``, ``sgn_c(v2)``.
    """
    return ([v1, c2 * (2.0 * v1 + v2), v2, c2 * v1, v1 + v2],
            [s1, s12, v1, sg1, s2 * v1 * (v1 + v2), s12, v2, sg2])
