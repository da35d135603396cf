"""The simulated arm: the two-link model integrated with the torque held between samples.

Shared by the reference simulator and the ``sim_plant`` node, so a lock-step run through ROS
and an offline run integrate the very same numbers. Also home of the time base both use:
times are integer nanoseconds (as in ``header.stamp``), converted to seconds by one function.
"""
from __future__ import annotations

import numpy as np

from .model import ArmParams, forward_dynamics

NS_PER_S = 1_000_000_000


def period_ns(rate_hz: float) -> int:
    """Sampling period in integer nanoseconds."""
    if not rate_hz > 0.0:
        raise ValueError(f'rate must be > 0, got {rate_hz}')
    return int(round(NS_PER_S / rate_hz))


def seconds(ns: int) -> float:
    """Nanoseconds to seconds: the one conversion every node and the simulator use."""
    return ns * 1e-9


def stamp_ns(sec: int, nanosec: int) -> int:
    """``builtin_interfaces/Time`` fields to integer nanoseconds."""
    return int(sec) * NS_PER_S + int(nanosec)


class Plant:
    """Two-link arm with actuator saturation, integrated by fixed-step RK4.

    Parameters
    ----------
    arm : ArmParams
        Model parameters (``theta``, ``v_c``, ``tau_max``).
    q0, q_dot0 : (2,) arrays
        Initial state.
    substeps : int
        RK4 steps per call of :meth:`step`. The smooth Coulomb term ``tanh(v / v_c)`` makes
        the model stiff near ``v = 0`` (eigenvalue ~ t9 / (v_c * H_min) ~ 2e4 1/s for
        ``v_c = 1e-3``); RK4 needs ``h * 2e4 < 2.78``, hence 10 sub-steps at 1 kHz.
    saturate : bool
        Clip the commanded torque to ``[-tau_max, tau_max]``.
    """

    def __init__(self, arm: ArmParams, q0=(0.0, 0.0), q_dot0=(0.0, 0.0), substeps: int = 10,
                 saturate: bool = True):
        if int(substeps) < 1:
            raise ValueError(f"parameter 'substeps': must be >= 1, got {substeps}")
        self.arm = arm
        self.theta = tuple(float(v) for v in arm.theta)
        self.substeps = int(substeps)
        self.saturate = bool(saturate)
        self.q = np.array(q0, dtype=float)
        self.q_dot = np.array(q_dot0, dtype=float)
        self.tau_applied = np.zeros(2)

    def set_theta(self, theta) -> None:
        """Change the true parameters (e.g. a payload step) from now on."""
        theta = tuple(float(v) for v in theta)
        if len(theta) != 9 or not all(np.isfinite(theta)):
            raise ValueError(f'theta must be 9 finite numbers, got {theta}')
        self.theta = theta

    def apply(self, tau) -> np.ndarray:
        """The torque that reaches the joints for a commanded ``tau`` (saturation)."""
        tau = np.asarray(tau, dtype=float)
        if self.saturate:
            return np.clip(tau, -self.arm.tau_max, self.arm.tau_max)
        return tau.copy()

    def step(self, tau, dt: float) -> np.ndarray:
        """Hold ``tau`` (after saturation) for ``dt`` seconds; return the applied torque."""
        tau_a = self.apply(tau)
        self.tau_applied = tau_a
        th, v_c = self.theta, self.arm.v_c
        tau_t = (float(tau_a[0]), float(tau_a[1]))
        h = dt / self.substeps
        q1, q2 = float(self.q[0]), float(self.q[1])
        v1, v2 = float(self.q_dot[0]), float(self.q_dot[1])
        for _ in range(self.substeps):
            a1 = forward_dynamics(th, (q1, q2), (v1, v2), tau_t, v_c)
            b_q = (q1 + 0.5 * h * v1, q2 + 0.5 * h * v2)
            b_v = (v1 + 0.5 * h * a1[0], v2 + 0.5 * h * a1[1])
            a2 = forward_dynamics(th, b_q, b_v, tau_t, v_c)
            c_q = (q1 + 0.5 * h * b_v[0], q2 + 0.5 * h * b_v[1])
            c_v = (v1 + 0.5 * h * a2[0], v2 + 0.5 * h * a2[1])
            a3 = forward_dynamics(th, c_q, c_v, tau_t, v_c)
            d_q = (q1 + h * c_v[0], q2 + h * c_v[1])
            d_v = (v1 + h * a3[0], v2 + h * a3[1])
            a4 = forward_dynamics(th, d_q, d_v, tau_t, v_c)
            q1 += h / 6.0 * (v1 + 2.0 * b_v[0] + 2.0 * c_v[0] + d_v[0])
            q2 += h / 6.0 * (v2 + 2.0 * b_v[1] + 2.0 * c_v[1] + d_v[1])
            v1 += h / 6.0 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
            v2 += h / 6.0 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
        self.q = np.array([q1, q2])
        self.q_dot = np.array([v1, v2])
        return tau_a
