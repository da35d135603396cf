"""MujocoPlant.step with its Python trimmed gives the same bits as the former step.

``_old_step`` below is a copy of the step as it was (``Plant.apply`` with ``np.clip``, fancy
indexing into MjData, the divergence warnings read one by one), applied to a second plant's own
MuJoCo model and data; both plants then run the same torques and must agree to the bit.
"""
from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pytest

from adaptive_control.plants.mujoco import _DIVERGED, FRICTION_TIMECONST_STEPS, MujocoPlant
from adaptive_control.robots import DATA_DIR
from adaptive_control.robots.urdf import UrdfModel


def _old_step(plant, tau, dt):
    """Do the former ``MujocoPlant.step`` (apply, then integrate) on ``plant``'s MuJoCo data."""
    tau = np.asarray(tau, dtype=float)
    tau_max = np.asarray(plant._tau_max, dtype=float)
    tau_a = np.clip(tau, -tau_max, tau_max) if plant.saturate else tau.copy()
    plant.tau_applied = tau_a
    if dt != plant._dt:
        h = dt / plant.substeps
        plant.mjmodel.opt.timestep = h
        plant.mjmodel.dof_solref[:, 0] = FRICTION_TIMECONST_STEPS * h
        plant.mjmodel.dof_solref[:, 1] = 1.0
        plant._dt = dt
    m, d = plant.mjmodel, plant.mjdata
    if not (np.all(np.isfinite(tau_a)) and np.all(np.isfinite(plant.q))
            and np.all(np.isfinite(plant.q_dot))):
        plant.q = np.full(plant.n, np.nan)
        plant.q_dot = np.full(plant.n, np.nan)
        mujoco.mj_resetData(m, d)
        return tau_a
    d.qpos[plant._qadr] = plant.q
    d.qvel[plant._dofadr] = plant.q_dot
    d.qfrc_applied[plant._dofadr] = tau_a
    warnings = [d.warning[w].number for w in _DIVERGED]
    mujoco.mj_step(m, d, nstep=plant.substeps)
    if [d.warning[w].number for w in _DIVERGED] != warnings:
        plant.q = np.full(plant.n, np.nan)
        plant.q_dot = np.full(plant.n, np.nan)
        mujoco.mj_resetData(m, d)
    else:
        plant.q = d.qpos[plant._qadr].copy()
        plant.q_dot = d.qvel[plant._dofadr].copy()
    return tau_a


@pytest.fixture(scope='module')
def panda():
    return UrdfModel.from_file(DATA_DIR / 'panda.urdf', regressors='pinocchio')


def _torques(model, steps, seed):
    """Random torques up to 1.3 tau_max (some saturate), smooth enough for a real motion."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None] * 1e-3
    freq = rng.uniform(0.5, 5.0, model.n)
    return 1.3 * model.tau_max * 0.2 * np.sin(2 * np.pi * freq * t + rng.uniform(0, 6, model.n))


@pytest.mark.parametrize('integrator', ['implicitfast', 'RK4'])
def test_step_is_bit_identical_to_the_former_step(panda, integrator):
    q0 = 0.5 * (panda.limits.lower + panda.limits.upper)
    new = MujocoPlant(panda, q0, integrator=integrator)
    old = MujocoPlant(panda, q0, integrator=integrator)
    taus = _torques(panda, 500, 1)
    taus[::7] *= 6.0                                   # and some far beyond the limits
    for k, tau in enumerate(taus):
        dt = 1e-3 if k < 400 else 2e-3                  # (a change of the period too)
        a_new = new.step(tau, dt)
        a_old = _old_step(old, tau, dt)
        assert np.array_equal(a_new, a_old)
        assert np.array_equal(new.q, old.q) and np.array_equal(new.q_dot, old.q_dot), k
    assert np.max(np.abs(new.q - q0)) > 0.1              # the arm really moved


def test_step_without_saturation_and_a_divergence_match_the_former_step(panda):
    new = MujocoPlant(panda, saturate=False)
    old = MujocoPlant(panda, saturate=False)
    taus = _torques(panda, 50, 2)
    taus[20, 3] = np.nan                               # a non-finite torque: NaN state
    for k, tau in enumerate(taus):
        new.step(tau, 1e-3)
        _old_step(old, tau, 1e-3)
        np.testing.assert_array_equal(new.q, old.q)
        np.testing.assert_array_equal(new.q_dot, old.q_dot)
        if k == 20:
            assert np.isnan(new.q).all()
            new.reset(np.zeros(7), np.zeros(7))
            old.reset(np.zeros(7), np.zeros(7))


def test_joints_out_of_mujocos_order_match_the_former_step(panda):
    """A model naming the joints in another order goes through the address maps."""
    shuffled = copy.copy(panda)
    perm = [6, 0, 5, 1, 4, 2, 3]
    shuffled.joint_names = tuple(panda.joint_names[i] for i in perm)
    lim = panda.limits
    shuffled.limits = dataclasses.replace(lim, lower=lim.lower[perm], upper=lim.upper[perm],
                                          velocity=lim.velocity[perm], effort=lim.effort[perm])
    new = MujocoPlant(shuffled)
    old = MujocoPlant(shuffled)
    assert not new._in_order
    for tau in _torques(shuffled, 100, 3):
        new.step(tau, 1e-3)
        _old_step(old, tau, 1e-3)
        assert np.array_equal(new.q, old.q) and np.array_equal(new.q_dot, old.q_dot)


def test_state_arrays_are_fresh_each_step(panda):
    """``q`` of one step is not overwritten by the next (callers keep them)."""
    plant = MujocoPlant(panda)
    plant.step(np.ones(7), 1e-3)
    q1 = plant.q
    kept = q1.copy()
    plant.step(np.ones(7), 1e-3)
    assert plant.q is not q1
    np.testing.assert_array_equal(q1, kept)


def test_bad_torque_shape_is_refused(panda):
    plant = MujocoPlant(panda)
    with pytest.raises(ValueError, match='expected 7 values'):
        plant.step(np.ones(6), 1e-3)
    with pytest.raises(ValueError, match='dt must be'):
        plant.step(np.ones(7), 0.0)
