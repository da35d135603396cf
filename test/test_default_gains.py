"""Default gains of a new arm (adaptive_control.laws.defaults) and the verdict of its runs.

A small 6-joint hobby arm (test/data/small_arm.urdf, 0.03 - 0.2 kg links) chattered with the
defaults of config/arm.yaml (the paper's gamma = 0.1 on a 1e4 times smaller inertia) while
summary.json said "stable": true. Real engines (Pinocchio plant); no mocks.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from adaptive_control import simulate as sim
from adaptive_control.laws.base import CommonGains
from adaptive_control.config.files import merged_params
from adaptive_control.config.nodes import node_params
from adaptive_control.laws import defaults
from adaptive_control.robots import load
from adaptive_control.verdict import CHATTER_FRACTION

SMALL_ARM = str(Path(__file__).resolve().parent / 'data' / 'small_arm.urdf')


@pytest.fixture(scope='module')
def small():
    return load(SMALL_ARM)


@pytest.fixture(scope='module')
def panda():
    return load('panda')


def test_the_panda_keeps_its_gains(panda):
    d = defaults.derive(panda, 1000.0, bandwidth_K_p=50.0, bandwidth_Lambda=10.0, gamma0=0.1)
    assert d.gamma_factor == 1.0 and d.K_p_factor == 1.0
    np.testing.assert_array_equal(d.gamma0, np.full(panda.p, 0.1))
    np.testing.assert_allclose(d.K_p, 50.0 / np.diag(np.linalg.inv(panda.H(panda.home))),
                               rtol=1e-15)
    np.testing.assert_array_equal(d.Lambda, np.full(panda.n, 10.0))
    assert d.omega_theta * 1e-3 < defaults.ADAPTATION_NYQUIST_FRACTION * math.pi
    p = node_params({'robot': 'panda'}, 'adaptive_controller')
    assert p['gamma0'] == [0.1] * panda.p and p['Lambda'] == [10.0] * panda.n
    assert not any(k.startswith('bandwidth.') for k in p)


def test_a_light_arm_gets_a_slower_adaptation(small):
    d = defaults.derive(small, 1000.0, bandwidth_K_p=50.0, bandwidth_Lambda=10.0, gamma0=0.1)
    assert d.omega_theta * 1e-3 > math.pi                       # 0.1 is beyond Nyquist here
    assert d.gamma_factor > 10.0
    assert d.omega_theta_final * 1e-3 == pytest.approx(
        defaults.ADAPTATION_NYQUIST_FRACTION * math.pi, rel=1e-12)
    # measured again on the slower gain: the rule holds what it says
    again = defaults.adaptation_frequency(small, d.gamma0, defaults._states(
        small, __import__('adaptive_control.trajectory', fromlist=['Trajectory'])
        .Trajectory.default_for(small)))
    assert again == pytest.approx(d.omega_theta_final, rel=1e-9)
    # the node's parameters and the simulator's agree
    p = node_params({'urdf': SMALL_ARM}, 'adaptive_controller')
    common = CommonGains.from_params(sim.load_setup(None, SMALL_ARM)[0], small)
    np.testing.assert_allclose(p['gamma0'], d.gamma0, rtol=1e-12)
    np.testing.assert_allclose(common.gamma0, d.gamma0, rtol=1e-12)


@pytest.mark.parametrize('robot', ['panda', SMALL_ARM])
def test_a_slow_controller_gets_capped_feedback_gains(robot):
    model = load(robot)
    d = defaults.derive(model, 100.0, bandwidth_K_p=50.0, bandwidth_Lambda=30.0, gamma0=0.1)
    assert d.K_p_factor < 1.0
    assert d.feedback_step == pytest.approx(defaults.FEEDBACK_STEP, rel=1e-9)
    np.testing.assert_array_equal(d.Lambda, np.full(model.n, 30.0))
    assert defaults.derive(model, 20.0, bandwidth_K_p=50.0, bandwidth_Lambda=30.0,
                           gamma0=0.1).Lambda.max() == pytest.approx(10.0)


def test_the_paper_arm_keeps_paper_yaml():
    p = merged_params(None, 'adaptive_controller')
    common = CommonGains.from_params(p)
    np.testing.assert_array_equal(common.K_p, p['K_p'])
    np.testing.assert_array_equal(common.Lambda, p['Lambda'])
    np.testing.assert_array_equal(common.gamma0, np.broadcast_to(p['gamma0'], (9,)))


def _run(tmp_path, plant, params=None):
    p_ctrl, p_plant = sim.load_setup(None, SMALL_ARM)
    p_ctrl.update(params or {})
    run = sim.simulate('arteaga_tang', p_ctrl, 2.0, 1000.0, saturate=True,
                       plant_params=p_plant, robot=SMALL_ARM, plant=plant)
    sim.save(run, tmp_path, plots=False)
    return json.loads((tmp_path / 'summary.json').read_text())['metrics']


def test_the_small_arm_tracks_with_its_defaults_on_mujoco(tmp_path):
    m = _run(tmp_path, 'mujoco')
    assert m['verdict'] == 'tracking' and m['stable'] is True
    assert m['tau_chatter_frac_max'] < CHATTER_FRACTION
    assert m['theta_tilde_rel_final'] < 1.0


def test_the_paper_gamma_on_the_small_arm_chatters_and_is_not_stable(tmp_path):
    """The case summary.json called "stable": the torque flips sign every sample.

    That was the Pinocchio plant's explicit RK4 (``integrator='rk4'``, the former default)
    ringing under the wrist roll's stiff tanh Coulomb friction (1e-5 kg m^2): with the
    friction implicit (the default plant) the paper's gamma tracks, as on MuJoCo.
    """
    from adaptive_control.plants.rigid import RigidPlant
    explicit = RigidPlant(load(SMALL_ARM), substeps=10, saturate=True, integrator='rk4')
    old = _run(tmp_path / 'old', explicit, {'gamma0': 0.1})
    assert old['verdict'] == 'chattering' and old['stable'] is False
    assert old['tau_6_chatter_frac'] > 0.5 and old['diverged_at_s'] is None
    assert 'chatters on joint(s)' in old['verdict_reasons']
    assert old['theta_tilde_rel_final'] > 5.0
    implicit = _run(tmp_path / 'implicit', 'pinocchio', {'gamma0': 0.1})
    assert implicit['verdict'] == 'tracking'
    assert implicit['tau_chatter_frac_max'] < CHATTER_FRACTION
    # the derived gain: 50 times less of the torque above 50 Hz on the worst joint (what is
    # left on this plant is at the wrist roll, 1e-5 kg m^2, under its tanh Coulomb friction)
    new = _run(tmp_path / 'new', 'pinocchio')
    assert new['verdict'] == 'tracking' and new['stable'] is True
    assert new['tau_chatter_frac_max'] < old['tau_chatter_frac_max'] / 50
    assert new['theta_tilde_rel_final'] < 1.0
