"""Identities of the two-link model and its regressors (SPEC 2, 4)."""
import math

import numpy as np
import pytest

from adaptive_control.robots import closed_form as model
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.robots.closed_form import (FilteredRegressor, Y, Y_1, Y_2, C, D, H, H_dot,
                                                 f_c, forward_dynamics, g, inverse_dynamics, sgn_c)
from adaptive_control.config.files import merged_params
from adaptive_control.plants.two_link import TwoLinkPlant as Plant

RNG = np.random.default_rng(20021198)


@pytest.fixture(scope='module')
def arm():
    return ReyesKelly.from_params(merged_params(None, 'sim_plant'))


def random_states(n=200):
    for _ in range(n):
        yield (RNG.uniform(-math.pi, math.pi, 2), RNG.uniform(-5, 5, 2), RNG.uniform(-5, 5, 2),
               RNG.uniform(-50, 50, 2))


@pytest.mark.parametrize('v_c', [1e-3, 0.0])
def test_control_regressor_matches_dynamics(arm, v_c):
    th = arm.theta
    for q, q_dot, q_r_dot, q_r_ddot in random_states():
        lhs = Y(q, q_dot, q_r_dot, q_r_ddot, v_c) @ th
        rhs = (H(th, q) @ q_r_ddot + C(th, q, q_dot) @ q_r_dot + D(th) @ q_r_dot
               + f_c(th, q_dot, v_c) + g(th, q))
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-12 * max(1.0, np.abs(rhs).max()))


def test_H_symmetric_positive_definite_and_skew_property(arm):  # noqa: N802 (paper symbols)
    th = arm.theta
    for q, q_dot, x, _ in random_states():
        Hq = H(th, q)
        assert np.allclose(Hq, Hq.T)
        assert np.linalg.eigvalsh(Hq).min() > 0
        N = H_dot(th, q, q_dot) - 2.0 * C(th, q, q_dot)
        np.testing.assert_allclose(N, -N.T, atol=1e-12)
        assert abs(x @ N @ x) < 1e-10
        # H_dot is the derivative of H along q(t) = q + t q_dot
        h = 1e-6
        fd = (H(th, q + h * q_dot) - H(th, q - h * q_dot)) / (2 * h)
        np.testing.assert_allclose(H_dot(th, q, q_dot), fd, atol=1e-7)


def test_forward_dynamics_inverts_inverse_dynamics(arm):
    th = arm.theta
    for q, q_dot, q_ddot, _ in random_states():
        tau = inverse_dynamics(th, q, q_dot, q_ddot, arm.v_c)
        np.testing.assert_allclose(forward_dynamics(th, q, q_dot, tau, arm.v_c), q_ddot,
                                   atol=1e-9)
        # and the regressor with q_r = q is the model itself
        np.testing.assert_allclose(Y(q, q_dot, q_dot, q_ddot, arm.v_c) @ th, tau, atol=1e-10)


def test_split_regressors(arm):
    th = arm.theta
    for q, q_dot, _, _ in random_states():
        np.testing.assert_allclose(Y_1(q, q_dot) @ th, H(th, q) @ q_dot, atol=1e-12)
        Cq = C(th, q, q_dot)
        np.testing.assert_allclose(Y_2(q, q_dot, arm.v_c) @ th,
                                   -Cq.T @ q_dot + D(th) @ q_dot + f_c(th, q_dot, arm.v_c)
                                   + g(th, q), atol=1e-11)


def test_sign_function():
    assert sgn_c(0.0, 0.0) == 0 and sgn_c(2.0, 0.0) == 1 and sgn_c(-1e-9, 0.0) == -1
    assert sgn_c(1e-3, 1e-3) == pytest.approx(math.tanh(1.0))
    assert sgn_c(-1.0, 1e-3) == pytest.approx(-1.0)


def test_cicese_physical_data_gives_nominal_theta(arm):
    m1, l1, lc1, I1, m2, lc2, I2, grav = 23.902, 0.45, 0.091, 1.266, 3.880, 0.048, 0.093, 9.81
    phys = [m1 * lc1 ** 2 + m2 * (l1 ** 2 + lc2 ** 2) + I1 + I2, m2 * l1 * lc2,
            m2 * lc2 ** 2 + I2, grav * (m1 * lc1 + m2 * l1), grav * m2 * lc2]
    # SPEC 2 says 0.2 %; t2 = m2 l1 lc2 = 0.08381 against 0.084 is 0.23 % off
    np.testing.assert_allclose(arm.theta[:5], phys, rtol=2.5e-3)
    assert arm.theta[7] == pytest.approx(76.095 / 10)


def _filter_error(arm, rate, v_c, seconds=2.0):
    """Return max ||Y_f theta - tau_f|| along an open-loop run with a torque history with steps."""
    arm = ReyesKelly(arm.theta, v_c, arm.tau_max)
    plant = Plant(arm, substeps=max(1, 40000 // rate), saturate=False)
    T = 1.0 / rate
    filt = FilteredRegressor(1.0, v_c)
    filt.reset(plant.q, plant.q_dot)
    applied = np.zeros(2)
    worst = 0.0
    tau_f_max = 0.0
    for k in range(int(seconds * rate)):
        t = k * T
        Y_f = filt.update(T if k else 0.0, plant.q, plant.q_dot, applied)
        worst = max(worst, float(np.linalg.norm(Y_f @ arm.theta - filt.tau_f)))
        tau_f_max = max(tau_f_max, float(np.linalg.norm(filt.tau_f)))
        tau = np.array([30 * math.sin(3 * t) + 5.0 * (t > 0.5), 3 * math.cos(5 * t) - (t > 1.2)])
        applied = plant.step(tau, T)
    return worst, tau_f_max


def test_filtered_regressor_identity_for_any_torque_history(arm):
    """Y_f theta = tau_f (SPEC 4): small at 1 kHz, and second order in the sampling period."""
    e1, tau_f = _filter_error(arm, 1000, 0.05)
    e4, _ = _filter_error(arm, 4000, 0.05)
    assert e1 < 1e-4 * tau_f
    assert e4 < e1 / 10          # O(T^2): 16x expected for a 4x faster rate
    # with the stiff default Coulomb regularisation the identity still holds to 1e-3
    e_stiff, tau_f = _filter_error(arm, 1000, arm.v_c)
    assert e_stiff < 1e-3 * tau_f


def test_arm_params_validation():
    p = merged_params(None, 'sim_plant')
    with pytest.raises(ValueError, match='model.theta'):
        ReyesKelly.from_params({**p, 'model.theta': [1.0] * 8})
    with pytest.raises(ValueError, match='tau_max'):
        ReyesKelly.from_params({**p, 'tau_max': [150.0, -1.0]})
    with pytest.raises(ValueError, match='model.v_c'):
        ReyesKelly.from_params({**p, 'model.v_c': float('nan')})
    with pytest.raises(ValueError, match='joints'):
        ReyesKelly.from_params({**p, 'joints': ['a', 'a']})


def test_plant_saturation_and_hold(arm):
    plant = Plant(arm, saturate=True)
    applied = plant.step([500.0, -40.0], 1e-3)
    np.testing.assert_array_equal(applied, [150.0, -15.0])
    free = Plant(arm, saturate=False)
    np.testing.assert_array_equal(free.step([500.0, -40.0], 1e-3), [500.0, -40.0])
    assert model.N_PARAMS == 9
