"""What a study does to the plant: delay, unmodelled friction, a payload step, sensor noise.

:class:`StudyPlant` wraps any plant of :func:`adaptive_control.plants.make_plant` and is
handed to :func:`adaptive_control.simulate.simulate` in its place (sampled mode only). Per
controller period ``k`` (held torque, as the plant itself):

- **payload step** (two-link closed form only): at the first sample with ``t_k >= time`` the
  plant's true parameters become :func:`payload_theta` (as the ``sim_plant`` node's
  ``payload.time`` / ``payload.theta``);
- **delay** of ``d`` samples: the actuator applies the torque commanded ``d`` samples earlier
  (zeros before the first); the applied torque (what the law is told in ``tau_applied``, the
  ``effort`` field of the ROS graph) is that delayed torque after saturation;
- **unmodelled friction**: a Stribeck hump, not in any regressor,
  ``tau_s,j = -F_s,j exp(-(v_j / v_s)^2) tanh(v_j / v_c)`` with ``F_s,j = stribeck *
  tau_max,j``, ``v_s = 0.05 rad/s``, ``v_c = 1e-3 rad/s``, at the velocity of the start of the
  period and held over it; it adds to the saturated actuator torque (it is not clipped);
- **measurement noise**: the law reads ``q + n_q``, ``q_dot + n_v`` with ``n_q ~ N(0,
  sigma_q^2)``, ``n_v ~ N(0, sigma_v^2)`` i.i.d. per sample and joint, from
  ``numpy.random.default_rng(seed)``; :attr:`true_q`, :attr:`true_q_dot` keep the true states
  so the metrics judge the arm, not the sensor;
- **runaway guard**: every millisecond of simulated time (every period below 1 kHz), a
  non-finite state or ``|q - q_d| >= q_tilde_bound``
  (default pi rad, the ``stable`` criterion of :mod:`adaptive_control.compare.metrics`) raises
  ``ValueError``, which the simulator records as divergence at that sample and stops the run.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

#: Stribeck velocity (rad/s) and Coulomb regularisation (rad/s) of the unmodelled friction.
STRIBECK_V_S = 0.05
STRIBECK_V_C = 1e-3
#: Gravity (m/s^2) and link-1 length (m) of the Reyes-Kelly arm (SPEC 2; the URDF).
GRAVITY = 9.81
L1 = 0.45


def payload_theta(theta, mass: float, r: float, l1: float = L1, g: float = GRAVITY):
    """Return the two-link ``theta`` with a point mass ``mass`` (kg) on link 2 at ``r`` (m).

    From the physical meaning of SPEC 2 (``t1 = m1 lc1^2 + m2 (l1^2 + lc2^2) + I1 + I2``,
    ``t2 = m2 l1 lc2``, ``t3 = m2 lc2^2 + I2``, ``t4 = g (m1 lc1 + m2 l1)``, ``t5 = g m2 lc2``): a
    point mass at distance ``r`` from joint 2 adds ``mass (l1^2 + r^2)``, ``mass l1 r``,
    ``mass r^2``, ``g mass l1``, ``g mass r`` to ``t1 .. t5``; friction ``t6 .. t9`` is unchanged.
    """
    theta = np.array(theta, dtype=float)
    if theta.shape != (9,):
        raise ValueError(f'payload: the closed-form payload needs the 9 two-link parameters, '
                         f'got {theta.size}')
    if not (math.isfinite(mass) and mass >= 0 and math.isfinite(r) and r >= 0):
        raise ValueError(f'payload: mass and r must be finite and >= 0, got {mass}, {r}')
    theta[:5] += mass * np.array([l1 * l1 + r * r, l1 * r, r * r, g * l1, g * r])
    return theta


class StudyPlant:
    """A plant with the perturbations of the module docstring; the simulator's plant interface.

    Parameters
    ----------
    inner : Plant
        The plant (any kind); its ``saturate`` and ``substeps`` apply.
    trajectory : Trajectory
        The desired trajectory (for the runaway guard).
    period : float
        Controller period (s).
    delay : int
        Actuator delay in samples (>= 0).
    stribeck : float
        Stribeck friction peak as a fraction of each joint's effort limit (>= 0).
    payload : (float, array) or None
        ``(time, theta_after)``: the payload step.
    sigma_q, sigma_q_dot : float
        Standard deviations of the measurement noise (rad, rad/s).
    seed : int
        Seed of the noise.
    q_tilde_bound : float
        Runaway threshold on ``|q - q_d|`` (rad).
    """

    def __init__(self, inner, trajectory, period: float, *, delay: int = 0,
                 stribeck: float = 0.0, payload=None, sigma_q: float = 0.0,
                 sigma_q_dot: float = 0.0, seed: int = 0, q_tilde_bound: float = math.pi):
        if int(delay) < 0:
            raise ValueError(f'delay must be >= 0 samples, got {delay}')
        for name, v in (('stribeck', stribeck), ('sigma_q', sigma_q),
                        ('sigma_q_dot', sigma_q_dot)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'{name} must be finite and >= 0, got {v}')
        if payload is not None and not hasattr(inner, 'set_theta'):
            raise ValueError(f'payload: the {inner.kind} plant of {inner.model.name!r} cannot '
                             'change its parameters (only the closed-form two-link arm can)')
        self.inner = inner
        self.model = inner.model
        self.kind = inner.kind
        self.traj = trajectory
        self.period = float(period)
        self.delay = int(delay)
        self.f_s = float(stribeck) * np.asarray(inner.model.tau_max, dtype=float)
        self.payload = payload
        self.sigma_q = float(sigma_q)
        self.sigma_q_dot = float(sigma_q_dot)
        self.seed = int(seed)
        self.bound = float(q_tilde_bound)
        self._guard_every = max(1, int(round(1e-3 / self.period)))
        self.reset(inner.q, inner.q_dot)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.inner.n

    @property
    def saturate(self) -> bool:
        """Whether the inner plant saturates."""
        return self.inner.saturate

    def reset(self, q0, q_dot0) -> None:
        """Reset the inner plant, the delay line, the noise generator and the logs."""
        self.inner.reset(q0, q_dot0)
        self.k = 0
        self.payload_done = self.payload is None
        self._queue = deque([np.zeros(self.n)] * self.delay)
        self._rng = np.random.default_rng(self.seed)
        self._noisy = self.sigma_q > 0 or self.sigma_q_dot > 0
        self._plain = not (self.delay or self.f_s.any())
        self.tau_applied = np.zeros(self.n)
        self.true_q = [self.inner.q.copy()]
        self.true_q_dot = [self.inner.q_dot.copy()]
        self._measure()

    def _measure(self) -> None:
        if self._noisy:
            self.true_q.append(self.inner.q.copy())
            self.true_q_dot.append(self.inner.q_dot.copy())
            self._q = self.inner.q + self.sigma_q * self._rng.standard_normal(self.n)
            self._q_dot = self.inner.q_dot + self.sigma_q_dot * self._rng.standard_normal(self.n)

    @property
    def q(self) -> np.ndarray:
        """Joint positions as measured (true plus noise)."""
        return self._q if self._noisy else self.inner.q

    @property
    def q_dot(self) -> np.ndarray:
        """Joint velocities as measured (true plus noise)."""
        return self._q_dot if self._noisy else self.inner.q_dot

    def step(self, tau, dt: float) -> np.ndarray:
        """Hold the (delayed, saturated) torque plus the friction for ``dt``; return it."""
        inner = self.inner
        if not self.payload_done and self.k * self.period >= self.payload[0] - 1e-12:
            inner.set_theta(self.payload[1])
            self.payload_done = True
        if self._plain:
            tau_a = inner.step(tau, dt)
        else:
            tau = np.array(tau, dtype=float)
            if self.delay:
                self._queue.append(tau)
                tau = self._queue.popleft()
            tau_a = inner.apply(tau)
            total = tau_a
            if self.f_s.any():
                v = inner.q_dot
                total = tau_a - self.f_s * np.exp(-(v / STRIBECK_V_S) ** 2) * np.tanh(
                    v / STRIBECK_V_C)
            sat, inner.saturate = inner.saturate, False
            try:
                inner.step(total, dt)
            finally:
                inner.saturate = sat
            inner.tau_applied = tau_a
        self.tau_applied = tau_a
        self.k += 1
        if self.k % self._guard_every == 0:
            q, v = inner.q, inner.q_dot
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                raise ValueError('runaway: non-finite state')
            if np.any(np.abs(q - self.traj.evaluate(self.k * self.period).q_d) >= self.bound):
                raise ValueError('runaway: |q_tilde| >= bound')
        self._measure()
        return tau_a

    def true_states(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Return the true ``(q, q_dot)`` of the first ``n`` samples (NaN where not reached)."""
        q = np.full((n, self.n), np.nan)
        v = np.full((n, self.n), np.nan)
        m = min(n, len(self.true_q))
        q[:m] = np.array(self.true_q[:m])
        v[:m] = np.array(self.true_q_dot[:m])
        return q, v
