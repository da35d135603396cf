"""Law B, Yao & Tomizuka (27)-(29): torque, integral state, projection, parameters, CT form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from adaptive_control.laws import make_law
from adaptive_control.laws.yao_tomizuka import YaoTomizuka, matrix_norm
from adaptive_control.config.files import merged_params
from lawtest_support import THETA, closed_loop, inverse_model, ref_of  # noqa: F401


@pytest.fixture
def params():
    return merged_params()


def regressor_transpose_times(s, q, q_dot, v, a, v_c):
    """``Y^T s`` column by column: ``s^T (inverse model at theta = e_i)`` (Y is linear)."""
    return np.array([s @ inverse_model(np.eye(9)[i], q, q_dot, v, a, v_c) for i in range(9)])


# --- construction and parameters -------------------------------------------------------------

def test_paper_parameters_build_the_law(params):
    law = make_law('yao_tomizuka', params)
    assert isinstance(law, YaoTomizuka)
    assert law.name == 'yao_tomizuka'
    assert (law.delta, law.eps, law.norm) == (0.01, 250.0, 'fro')
    assert law.theta_M == pytest.approx(394.29, abs=0.01)   # ||M - m||, SPEC 6
    for name in ('s_1', 's_2', 'tau_a_1', 'tau_a_2', 'Y_a_norm', 'n_at_bound'):
        assert name in law.signal_names
    assert law.signals().shape == (len(law.signal_names),)


@pytest.mark.parametrize('name, value, message', [
    ('yao_tomizuka.delta', -1.0, "parameter 'yao_tomizuka.delta': must be >= 0"),
    ('yao_tomizuka.delta', float('nan'), "parameter 'yao_tomizuka.delta'"),
    ('yao_tomizuka.eps', 0.0, "parameter 'yao_tomizuka.eps': must be > 0"),
    ('yao_tomizuka.eps', float('inf'), "parameter 'yao_tomizuka.eps'"),
    ('yao_tomizuka.eps', 'big', "parameter 'yao_tomizuka.eps'"),
    ('yao_tomizuka.norm', 'max', "parameter 'yao_tomizuka.norm'"),
    ('yao_tomizuka.norm', 1.5, "parameter 'yao_tomizuka.norm'"),
    ('K_p', [150.0, -50.0], "parameter 'K_p'"),
    ('Lambda', [13.34], "parameter 'Lambda'"),
    ('gamma0', [0.1] * 8 + [0.0], "parameter 'gamma0'"),
    ('bounds.m', [0.0] * 8 + [100.0], "parameter 'bounds.m'"),
    ('model.v_c', -1e-3, "parameter 'model.v_c'"),
])
def test_bad_parameters_raise_naming_the_parameter(params, name, value, message):
    params[name] = value
    with pytest.raises(ValueError, match=message.replace('(', r'\(')):
        YaoTomizuka.from_params(params)


def test_missing_parameter_is_named(params):
    del params['yao_tomizuka.eps']
    with pytest.raises(ValueError, match="parameter 'yao_tomizuka.eps': missing"):
        YaoTomizuka.from_params(params)


def test_norm_choice(params):
    params['yao_tomizuka.norm'] = '2'
    law = YaoTomizuka.from_params(params)
    assert law.norm == '2'
    rng = np.random.default_rng(1)
    for _ in range(20):
        Y_a = rng.normal(size=(2, 9))
        assert matrix_norm(Y_a, '2') == pytest.approx(np.linalg.norm(Y_a, 2), rel=1e-12)
        assert matrix_norm(Y_a, 'fro') == pytest.approx(np.linalg.norm(Y_a), rel=1e-12)


# --- the torque at a fixed state -------------------------------------------------------------

def test_torque_by_hand_at_rest_with_zero_estimate(params):
    """At q = q_dot = 0, theta_hat = 0, z = 0: every entry of (28) written out by hand."""
    law = YaoTomizuka.from_params(params)
    law.reset([0.0, 0.0], [0.0, 0.0], theta_hat=np.zeros(9))
    ref = ref_of([0.1, -0.2], [0.0, 0.0], [0.0, 0.0])
    tau = law.update(0.0, [0.0, 0.0], [0.0, 0.0], ref, 0.0)
    lam = np.array([13.34, 66.66])
    q_tilde = np.array([-0.1, 0.2])
    s = lam * q_tilde                              # z = 0, q_tilde_dot = 0
    qr_dot = -lam * q_tilde
    qr_ddot = -(lam ** 2 / 4.0) * q_tilde          # B_s q_tilde, q_tilde_dot = 0
    # rows of (27) at q = q_dot = 0 (c2 = 1, s2 = 0, sin q = 0, sgn 0 = 0)
    Y_a = np.zeros((2, 9))
    Y_a[0, [0, 1, 2, 5]] = [qr_ddot[0], 2 * qr_ddot[0] + qr_ddot[1], qr_ddot[1], qr_dot[0]]
    Y_a[1, [1, 2, 6]] = [qr_ddot[0], qr_ddot[0] + qr_ddot[1], qr_dot[1]]
    yM = math.sqrt((Y_a ** 2).sum()) * law.theta_M
    tau_a = -(1.0 + 0.01 * yM) * yM * s / (math.hypot(*s) + 250.0)
    expected = -np.array([150.0, 50.0]) * s + tau_a
    np.testing.assert_allclose(tau, expected, rtol=1e-12)
    sig = law.signal_dict()
    np.testing.assert_allclose([sig['s_1'], sig['s_2']], s, rtol=1e-12)
    np.testing.assert_allclose([sig['tau_a_1'], sig['tau_a_2']], tau_a, rtol=1e-12)
    assert sig['Y_a_norm'] == pytest.approx(yM / law.theta_M, rel=1e-12)
    assert abs(tau_a[1]) > 1e3                     # the stiff robust term dominates here


def test_torque_z_and_theta_hat_after_one_step(params):
    """A general state: z and theta_hat advance per the scheme, tau = model terms + (28)."""
    v_c = params['model.v_c']
    law = YaoTomizuka.from_params(params)
    th0 = 0.5 * THETA
    q0, qd0 = np.array([0.3, -0.4]), np.array([0.2, 0.5])
    law.reset(q0, qd0, theta_hat=th0)
    law.update(0.0, q0, qd0, ref_of([0.25, -0.3], [0.1, 0.6], [1.0, -2.0]), 0.0)
    assert np.all(law.z == 0.0)
    np.testing.assert_array_equal(law.theta_hat, th0)      # dt = 0: nothing advances
    # second sample, 10 ms later
    dt = 0.01
    q, q_dot = np.array([0.31, -0.38]), np.array([0.25, 0.4])
    ref = ref_of([0.26, -0.29], [0.12, 0.55], [0.9, -1.5])
    tau = law.update(dt, q, q_dot, ref, dt)
    lam = np.array([13.34, 66.66])
    B_s = lam ** 2 / 4.0
    q_tilde, q_tilde_dot = q - ref.q_d, q_dot - ref.q_d_dot
    z = dt * B_s * q_tilde
    np.testing.assert_allclose(law.z, z, rtol=1e-14)
    v = ref.q_d_dot - (z + lam * q_tilde)                  # q_r_dot
    a = ref.q_d_ddot - (B_s * q_tilde + lam * q_tilde_dot)  # q_r_ddot
    s = q_dot - v
    th = np.clip(th0 - dt * 10.0 * regressor_transpose_times(s, q, q_dot, v, a, v_c),
                 0.0, 10 * THETA)
    np.testing.assert_allclose(law.theta_hat, th, rtol=1e-12, atol=1e-14)
    Y_a = np.array([[inverse_model(np.eye(9)[i], q, q_dot, v, a, v_c)[j] for i in range(9)]
                    for j in range(2)])
    yM = np.linalg.norm(Y_a) * law.theta_M
    tau_a = -(1 + 0.01 * yM) * yM * s / (np.linalg.norm(s) + 250.0)
    expected = inverse_model(th, q, q_dot, v, a, v_c) - np.array([150.0, 50.0]) * s + tau_a
    np.testing.assert_allclose(tau, expected, rtol=1e-11)
    np.testing.assert_allclose(law.tau, expected, rtol=1e-11)


def test_zero_dt_does_not_advance(params):
    law = YaoTomizuka.from_params(params)
    law.reset([0.0, 0.0], [0.0, 0.0], theta_hat=0.5 * THETA)
    ref = ref_of([0.1, -0.2], [0.3, 0.1], [0.0, 1.0])
    t1 = law.update(0.0, [0.0, 0.0], [0.0, 0.0], ref, 0.0)
    t2 = law.update(0.0, [0.0, 0.0], [0.0, 0.0], ref, 0.0)
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(law.z, [0.0, 0.0])
    np.testing.assert_array_equal(law.theta_hat, 0.5 * THETA)


# --- projection (29) -------------------------------------------------------------------------

def test_projection_invariant_along_a_closed_loop_run(params):
    """At every sample m <= theta_hat <= M, at 1 kHz with the paper's gains (saturated arm).

    The lower bounds are active from the start (theta_hat(0) = m); with tight upper bounds
    M = theta and a faster adaptation the upper bounds are hit too.
    """
    for M, gamma0 in ((10 * THETA, 0.1), (THETA.copy(), 0.002)):
        params['bounds.M'] = M.tolist()
        params['gamma0'] = [gamma0] * 9
        law = YaoTomizuka.from_params(params)
        at_lower = at_upper = 0
        for k, t, *_ in closed_loop(law, params, 1.5):
            th = law.theta_hat
            assert np.all(np.isfinite(th))
            assert np.all(th >= 0.0) and np.all(th <= M), (k, th)
            if k > 100:
                at_lower += int(np.any(th == 0.0))
                at_upper += int(np.any(th == M))
            assert law.signal_dict()['n_at_bound'] == np.count_nonzero((th == 0.0) | (th == M))
        assert at_lower > 0
        if gamma0 < 0.1:
            assert at_upper > 0


def test_initial_estimate_outside_the_box_is_projected(params):
    params['theta_hat0'] = (-THETA).tolist()
    law = YaoTomizuka.from_params(params)
    np.testing.assert_array_equal(law.theta_hat, np.zeros(9))
    law.reset([0.0, 0.0], [0.0, 0.0], theta_hat=20 * THETA)
    np.testing.assert_allclose(law.theta_hat, 10 * THETA)
    x0 = law.ct_initial([0.0, 0.0], [0.0, 0.0])
    np.testing.assert_allclose(x0[:9], 10 * THETA)
    np.testing.assert_array_equal(x0[9:], [0.0, 0.0])


def test_saturated_1khz_run_stays_bounded(params):
    """With the actuator limits the 1 kHz loop chatters but stays bounded (a SPEC 9 result)."""
    law = YaoTomizuka.from_params(params)
    worst = 0.0
    for k, t, q, q_dot, ref, tau in closed_loop(law, params, 1.0, saturate=True):
        worst = max(worst, float(np.abs(q - ref.q_d).max()))
    assert np.isfinite(worst) and worst < math.radians(5.0)


# --- configure -------------------------------------------------------------------------------

def test_configure_keeps_states_and_is_atomic(params):
    law = YaoTomizuka.from_params(params)
    for k, *_ in closed_loop(law, params, 0.05):
        pass
    th, z = law.theta_hat, law.z
    assert np.any(z != 0.0)
    bad = dict(params, **{'K_p': [300.0, 100.0], 'yao_tomizuka.eps': -1.0})
    with pytest.raises(ValueError, match="parameter 'yao_tomizuka.eps'"):
        law.configure(bad)
    assert law.common.K_p.tolist() == [150.0, 50.0] and law.eps == 250.0
    new = dict(params, **{'K_p': [300.0, 100.0], 'yao_tomizuka.delta': 0.0,
                          'theta_hat0': (5 * THETA).tolist()})
    law.configure(new)
    np.testing.assert_array_equal(law.theta_hat, th)   # theta_hat0 is not applied
    np.testing.assert_array_equal(law.z, z)
    assert law.common.K_p.tolist() == [300.0, 100.0] and law.delta == 0.0
    # the new gains act: tau_a without delta is ||Y_a|| theta_M s / (||s|| + eps)
    ref = ref_of([0.1, 0.2], [0.0, 0.0], [0.0, 0.0])
    law.update(1.0, [0.0, 0.0], [0.0, 0.0], ref, 0.0)
    sig = law.signal_dict()
    s = np.array([sig['s_1'], sig['s_2']])
    k_a = sig['Y_a_norm'] * law.theta_M / (np.linalg.norm(s) + 250.0)
    np.testing.assert_allclose([sig['tau_a_1'], sig['tau_a_2']], -k_a * s, rtol=1e-12)


def test_configure_with_narrower_bounds_projects_the_estimate(params):
    law = YaoTomizuka.from_params(params)
    law.reset([0.0, 0.0], [0.0, 0.0], theta_hat=5 * THETA)
    law.configure(dict(params, **{'bounds.M': (2 * THETA).tolist()}))
    np.testing.assert_allclose(law.theta_hat, 2 * THETA)


# --- continuous time -------------------------------------------------------------------------

def test_continuous_rhs_matches_the_discrete_update_for_a_tiny_dt(params):
    """(x(dt) - x(0)) / dt of the sampled law -> ct_rhs, including components at a bound."""
    params['gamma0'] = np.linspace(0.05, 0.2, 9).tolist()   # a non-scalar Gamma
    law = YaoTomizuka.from_params(params)
    q, q_dot = np.array([0.4, -0.7]), np.array([0.9, -1.3])
    ref = ref_of([0.35, -0.6], [1.0, -1.0], [2.0, 3.0])
    z = np.array([0.01, -0.02])
    th = 0.5 * THETA
    # find pi at this state, then put components at a bound: two pointing outward, one inward
    x = np.concatenate([th, z])
    _, x_dot = law.ct_rhs(0.0, x, q, q_dot, ref, lambda v: v)
    pi = x_dot[:9].copy()
    out_lo = int(np.argmax(pi < 0.0))
    out_hi = int(np.argmax(pi > 0.0))
    th[out_lo], th[out_hi] = 0.0, 10 * THETA[out_hi]
    inward = [i for i in range(9) if i not in (out_lo, out_hi) and pi[i] > 0.0][0]
    th[inward] = 0.0
    x = np.concatenate([th, z])
    tau_ct, x_dot = law.ct_rhs(0.0, x, q, q_dot, ref, lambda v: v)
    assert x_dot[out_lo] == 0.0 and x_dot[out_hi] == 0.0 and x_dot[inward] > 0.0
    # the sampled law from the same state, one tiny step to the same sample
    dt = 1e-8
    law.reset(q, q_dot, theta_hat=th)
    law._z[:] = z
    tau_d = law.update(0.0, q, q_dot, ref, dt)
    np.testing.assert_allclose((law.theta_hat - th) / dt, x_dot[:9], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose((law.z - z) / dt, x_dot[9:], rtol=1e-9)
    np.testing.assert_allclose(tau_d, tau_ct, rtol=1e-6)
    sig_d, sig_ct = law.signals(), law.ct_signals(0.0, x, q, q_dot, ref)
    np.testing.assert_allclose(sig_d[:-1], sig_ct[:-1], rtol=1e-4)
    # n_at_bound: three at a bound in x, the inward one has left it after the step
    assert (sig_ct[-1], sig_d[-1]) == (3.0, 2.0)


def test_continuous_rhs_passes_the_torque_through_apply(params):
    law = YaoTomizuka.from_params(params)
    x = law.ct_initial([0.0, 0.0], [0.0, 0.0])
    ref = ref_of([0.1, -0.2], [0.0, 0.0], [0.0, 0.0])
    tau, _ = law.ct_rhs(0.0, x, [0.0, 0.0], [0.0, 0.0], ref, lambda v: v)
    tau_sat, _ = law.ct_rhs(0.0, x, [0.0, 0.0], [0.0, 0.0], ref,
                            lambda v: np.clip(v, -15.0, 15.0))
    assert abs(tau[1]) > 15.0
    np.testing.assert_allclose(tau_sat, np.clip(tau, -15.0, 15.0))
