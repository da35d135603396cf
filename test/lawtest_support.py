"""Shared pieces of the law tests.

The true theta, references, a sampled closed loop, and the inverse model written from the
model matrices (independent of the regressor ``Y``).
"""
from __future__ import annotations

import numpy as np

from adaptive_control.robots import closed_form as model
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.plants.two_link import TwoLinkPlant as Plant
from adaptive_control.trajectory import Reference, Trajectory

THETA = np.array([2.351, 0.084, 0.102, 38.465, 1.825, 2.288, 0.175, 7.6095, 1.734])


def ref_of(q_d, q_d_dot, q_d_ddot) -> Reference:
    return Reference(np.array(q_d, float), np.array(q_d_dot, float), np.array(q_d_ddot, float))


def closed_loop(law, p, duration, rate=1000.0, saturate=True):
    """Run a sampled closed loop with the plant; yield ``(k, t, q, q_dot, ref, tau)`` per sample."""
    arm = ReyesKelly.from_params(p)
    traj = Trajectory.from_params(p)
    plant = Plant(arm, saturate=saturate)
    dt = 1.0 / rate
    law.reset(plant.q, plant.q_dot)
    for k in range(int(round(duration * rate)) + 1):
        t = k * dt
        ref = traj.evaluate(t)
        q, q_dot = plant.q.copy(), plant.q_dot.copy()
        tau = law.update(t, q, q_dot, ref, dt if k else 0.0, plant.tau_applied)
        yield k, t, q, q_dot, ref, tau
        plant.step(tau, dt)


def inverse_model(theta, q, q_dot, v, a, v_c):
    """``H(theta) a + C v + D v + f_c(q_dot) + g`` from the model matrices (not from ``Y``)."""
    return (model.H(theta, q) @ a + model.C(theta, q, q_dot) @ v + model.D(theta) @ v
            + model.f_c(theta, q_dot, v_c) + model.g(theta, q))
