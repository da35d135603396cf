"""The paper's desired trajectory (SPEC 3) and its excitation of the nine parameters."""
import math

import numpy as np
import pytest

from adaptive_control.model import FilteredRegressor, hold_weights
from adaptive_control.params import load_params, merged_params
from adaptive_control.trajectory import Trajectory


@pytest.fixture(scope='module')
def traj():
    return Trajectory.from_params(merged_params())


def test_vanishes_at_zero(traj):
    for v in traj.evaluate(0.0):
        np.testing.assert_array_equal(v, 0.0)


def test_derivatives_are_analytic(traj):
    h = 1e-5
    for t in np.linspace(0.05, 9.0, 37):
        q0, v0, a0 = traj.evaluate(t)
        qp, vp, _ = traj.evaluate(t + h)
        qm, vm, _ = traj.evaluate(t - h)
        np.testing.assert_allclose(v0, (qp - qm) / (2 * h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(a0, (vp - vm) / (2 * h), rtol=1e-6, atol=1e-6)


def test_values_in_degrees_and_limit(traj):
    # for large t the start-up factor is 1: q_d = k1 + k2 sin(w t)
    t = 7.3
    q_d = traj.evaluate(t).q_d
    expected = [math.radians(45 + 10 * math.sin(4 * t)), math.radians(60 + 125 * math.sin(3 * t))]
    np.testing.assert_allclose(q_d, expected, rtol=1e-12)


def test_k22_variant_config_differs_only_in_amplitude():
    from adaptive_control.params import config_dir
    a = load_params(config_dir() / 'paper.yaml')
    b = load_params(config_dir() / 'paper_k22_25.yaml')
    assert b['trajectory.k2_deg'] == [10.0, 25.0]
    assert {k: v for k, v in a.items() if k != 'trajectory.k2_deg'} == \
        {k: v for k, v in b.items() if k != 'trajectory.k2_deg'}


def test_bad_trajectory_parameters():
    p = merged_params()
    with pytest.raises(ValueError, match='trajectory.k_e'):
        Trajectory.from_params({**p, 'trajectory.k_e': [2.0, 0.0]})
    with pytest.raises(ValueError, match='trajectory.w'):
        Trajectory.from_params({**p, 'trajectory.w': [4.0]})


@pytest.mark.parametrize('config', ['paper.yaml', 'paper_k22_25.yaml'])
def test_default_trajectory_excites_all_nine_parameters(config):
    """lambda_min(Z) along q = q_d becomes positive and grows (condition (13))."""
    from adaptive_control.params import config_dir
    p = merged_params(config_dir() / config)
    traj = Trajectory.from_params(p)
    lam, lam2 = p['arteaga_tang.lambda'], p['arteaga_tang.lambda2']
    T = 1e-3
    filt = FilteredRegressor(p['arteaga_tang.lambda_f'], p['model.v_c'])
    filt.reset(np.zeros(2), np.zeros(2))
    Z = np.zeros((9, 9))
    prev = np.zeros((9, 9))
    e, w0, w1 = hold_weights(lam, T)
    lam_min = {}
    for k in range(1, 10001):
        ref = traj.evaluate(k * T)
        Y_f = filt.update(T, ref.q_d, ref.q_d_dot, np.zeros(2))
        YtY = Y_f.T @ Y_f
        Z = e * Z + lam2 * (w0 * prev + w1 * YtY)
        prev = YtY
        if k % 1000 == 0:
            lam_min[k // 1000] = np.linalg.eigvalsh(Z)[0]
    assert lam_min[1] > 0.0 or lam_min[2] > 0.0
    assert lam_min[2] > 1e-6
    assert lam_min[10] > lam_min[5] > lam_min[2]
