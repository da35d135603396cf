"""Law C, Tomei (30)-(31): torque, smooth projection onto the ball, parameters, CT form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from adaptive_control.laws import make_law
from adaptive_control.laws.tomei import Tomei
from adaptive_control.config.files import merged_params
from lawtest_support import THETA, closed_loop, inverse_model, ref_of  # noqa: F401


@pytest.fixture
def params():
    return merged_params()


def regressor(q, q_dot, v, a, v_c):
    """``Y`` column by column from the model matrices (``Y e_i`` = model at ``theta = e_i``)."""
    return np.column_stack([inverse_model(np.eye(9)[i], q, q_dot, v, a, v_c) for i in range(9)])


# --- construction and parameters -------------------------------------------------------------

def test_paper_parameters_build_the_law(params):
    law = make_law('tomei', params)
    assert isinstance(law, Tomei)
    assert law.name == 'tomei'
    assert (law.k_s, law.k_y, law.eps) == (15.0, 15.0, 0.01)
    assert law.theta_M == pytest.approx(394.29, abs=0.01)
    assert law.radius == pytest.approx(law.theta_M + 0.01)
    for name in ('s_1', 's_2', 'p', 'theta_hat_norm'):
        assert name in law.signal_names


@pytest.mark.parametrize('name, value, message', [
    ('tomei.k_s', -1.0, "parameter 'tomei.k_s': must be > 0, got -1.0"),
    ('tomei.k_s', float('nan'), "parameter 'tomei.k_s'"),
    ('tomei.k_y', 0.0, "parameter 'tomei.k_y': must be > 0"),
    ('tomei.k_y', True, "parameter 'tomei.k_y'"),
    ('tomei.eps', 0.0, "parameter 'tomei.eps': must be > 0"),
    ('tomei.eps', float('inf'), "parameter 'tomei.eps'"),
    ('K_p', [150.0, 50.0, 1.0], "parameter 'K_p'"),
    ('Lambda', [0.0, 66.66], "parameter 'Lambda'"),
    ('gamma0', [-0.1] * 9, "parameter 'gamma0'"),
    ('theta_hat0', [0.0] * 9 + [1.0], "parameter 'theta_hat0'"),
    ('model.v_c', float('nan'), "parameter 'model.v_c'"),
])
def test_bad_parameters_raise_naming_the_parameter(params, name, value, message):
    params[name] = value
    with pytest.raises(ValueError, match=message.replace('(', r'\(')):
        Tomei.from_params(params)


def test_missing_parameter_is_named(params):
    del params['tomei.k_y']
    with pytest.raises(ValueError, match="parameter 'tomei.k_y': missing"):
        Tomei.from_params(params)


# --- the torque at a fixed state -------------------------------------------------------------

def test_torque_by_hand(params):
    """(30) from the model matrices, at a general state; theta_hat from one Euler step."""
    v_c = params['model.v_c']
    law = Tomei.from_params(params)
    th0 = 0.5 * THETA
    q, q_dot = np.array([0.31, -0.38]), np.array([0.25, 0.4])
    ref = ref_of([0.26, -0.29], [0.12, 0.55], [0.9, -1.5])
    law.reset(q, q_dot, theta_hat=th0)
    lam = np.array([13.34, 66.66])
    q_tilde, q_tilde_dot = q - ref.q_d, q_dot - ref.q_d_dot
    v = ref.q_d_dot - lam * q_tilde
    a = ref.q_d_ddot - lam * q_tilde_dot
    s = q_dot - v
    Y_a = regressor(q, q_dot, v, a, v_c)

    def expected_tau(th):
        return (inverse_model(th, q, q_dot, v, a, v_c) - np.array([150.0, 50.0]) * s
                - 15.0 * s - 15.0 * Y_a @ (Y_a.T @ s) - q_tilde)

    tau = law.update(0.0, q, q_dot, ref, 0.0)
    np.testing.assert_array_equal(law.theta_hat, th0)
    np.testing.assert_allclose(tau, expected_tau(th0), rtol=1e-11)
    dt = 0.01
    tau = law.update(dt, q, q_dot, ref, dt)
    th1 = th0 - dt * 10.0 * (Y_a.T @ s)          # p < 0: the plain gradient step
    np.testing.assert_allclose(law.theta_hat, th1, rtol=1e-12)
    np.testing.assert_allclose(tau, expected_tau(th1), rtol=1e-11)
    sig = law.signal_dict()
    np.testing.assert_allclose([sig['s_1'], sig['s_2']], s, rtol=1e-12)
    np.testing.assert_allclose([sig['tau_y_1'], sig['tau_y_2']], -15.0 * Y_a @ (Y_a.T @ s),
                               rtol=1e-11)
    assert sig['p'] == pytest.approx((th1 @ th1 - law.theta_M ** 2)
                                     / (0.01 ** 2 + 2 * 0.01 * law.theta_M), rel=1e-12)
    assert sig['theta_hat_norm'] == pytest.approx(np.linalg.norm(th1), rel=1e-12)
    assert sig['Y_a_norm'] == pytest.approx(np.linalg.norm(Y_a), rel=1e-12)
    assert sig['k_y_YYT'] == pytest.approx(15.0 * np.linalg.norm(Y_a, 2) ** 2, rel=1e-10)
    assert sig['projecting'] == 0.0 and sig['clamped'] == 0.0


# --- projection (31) -------------------------------------------------------------------------

def small_ball(params, gamma0=0.002):
    """Bounds with theta_M ~ 9.9 < ||theta|| ~ 39.4 and a fast adaptation: the ball is hit."""
    params['bounds.M'] = (0.25 * THETA).tolist()
    params['gamma0'] = [gamma0] * 9
    return params


def test_ball_invariant_along_a_closed_loop_run(params):
    """||theta_hat|| <= theta_M + eps at every sample, with the projection active."""
    law = Tomei.from_params(small_ball(params))
    R = law.radius
    assert R < 0.5 * np.linalg.norm(THETA)
    projecting = clamped = 0
    max_p = -np.inf
    for k, *_ in closed_loop(law, params, 1.5):
        th = law.theta_hat
        assert np.all(np.isfinite(th))
        assert np.linalg.norm(th) <= R * (1 + 1e-14), (k, np.linalg.norm(th) - R)
        sig = law.signal_dict()
        assert sig['p'] <= 1.0 + 1e-9
        max_p = max(max_p, sig['p'])
        projecting += int(sig['projecting'])
        clamped += int(sig['clamped'])
    assert max_p > 0.5          # the estimate reaches the shell ...
    assert projecting > 100     # ... where the smooth projection acts
    assert clamped > 0          # and the Euler step alone would have left the ball


def test_euler_step_needs_the_radial_projection(params):
    """On the sphere p = 1 a tangential Euler step leaves the ball by T^2 ||v||^2 / (2 R)."""
    law = Tomei.from_params(params)
    R = law.radius
    rng = np.random.default_rng(3)
    th = rng.normal(size=9)
    th *= R / np.linalg.norm(th)
    pi = rng.normal(size=9)
    pi += abs(pi @ th) / (th @ th) * th * 2.0          # outward: p_theta^T pi > 0
    v, active = law.projected_rate(th, pi)
    assert active
    # p = 1: no radial component (to the rounding of p, ~1e-16 ||theta||^2 / (2 eps theta_M))
    assert abs(v @ th) <= 1e-9 * (pi @ th)
    dt = 1e-3
    euler = th + dt * v
    assert np.linalg.norm(euler) > R
    assert np.linalg.norm(euler) - R == pytest.approx(dt ** 2 * (v @ v) / (2 * R), rel=1e-3)


def test_projection_with_a_non_scalar_gamma_keeps_the_radial_rate(params):
    """Weighted form: p_theta^T theta_hat_dot = (1 - p) p_theta^T pi for any diagonal Gamma."""
    params['gamma0'] = np.linspace(0.01, 1.0, 9).tolist()
    law = Tomei.from_params(params)
    rng = np.random.default_rng(4)
    for p_target in (0.3, 0.9, 1.0, 1.5):
        th = rng.normal(size=9)
        r = math.sqrt(law.theta_M ** 2 + p_target * (0.01 ** 2 + 0.02 * law.theta_M))
        th *= r / np.linalg.norm(th)
        assert law.p_function(th) == pytest.approx(p_target, rel=1e-6)
        pi = rng.normal(size=9) + th / r
        if pi @ th <= 0:
            pi = -pi
        v, active = law.projected_rate(th, pi)
        assert active
        assert v @ th == pytest.approx((1 - p_target) * (pi @ th), rel=1e-6,
                                       abs=1e-9 * (pi @ th))
        # the correction is along Gamma^-1 p_theta, pointing inwards, so it never increases
        # 1/2 theta_tilde^T Gamma theta_tilde for a true theta inside the ball (p <= 0)
        g_th = th / law.common.gamma0
        c = (v - pi) @ g_th / (g_th @ g_th)
        assert c < 0.0
        np.testing.assert_allclose(v - pi, c * g_th, rtol=1e-9, atol=1e-12 * np.abs(pi).max())
        for _ in range(20):
            theta = rng.normal(size=9)
            theta *= law.theta_M * rng.uniform() / np.linalg.norm(theta)
            assert (th - theta) @ (law.common.gamma0 * (v - pi)) <= 0.0
        # inward or p <= 0: untouched
        v_in, active_in = law.projected_rate(th, -pi)
        assert not active_in
        np.testing.assert_array_equal(v_in, -pi)


def test_initial_estimate_outside_the_ball_is_projected(params):
    small_ball(params)
    params['theta_hat0'] = THETA.tolist()
    law = Tomei.from_params(params)
    R = law.radius
    assert np.linalg.norm(law.theta_hat) == pytest.approx(R, rel=1e-14)
    np.testing.assert_allclose(law.theta_hat / R, THETA / np.linalg.norm(THETA), rtol=1e-12)
    law.reset([0.0, 0.0], [0.0, 0.0], theta_hat=3 * THETA)
    assert np.linalg.norm(law.theta_hat) == pytest.approx(R, rel=1e-14)
    assert np.linalg.norm(law.ct_initial([0.0, 0.0], [0.0, 0.0])) == pytest.approx(R)
    law.reset([0.0, 0.0], [0.0, 0.0], theta_hat=0.1 * THETA)   # inside: unchanged
    np.testing.assert_array_equal(law.theta_hat, 0.1 * THETA)


def test_saturated_1khz_run_stays_bounded(params):
    """With the actuator limits the 1 kHz loop chatters but stays bounded (a SPEC 9 result)."""
    law = Tomei.from_params(params)
    worst = 0.0
    for k, t, q, q_dot, ref, tau in closed_loop(law, params, 1.0, saturate=True):
        worst = max(worst, float(np.abs(q - ref.q_d).max()))
    assert np.isfinite(worst) and worst < math.radians(10.0)


# --- configure -------------------------------------------------------------------------------

def test_configure_keeps_state_and_is_atomic(params):
    law = Tomei.from_params(params)
    for _ in closed_loop(law, params, 0.05):
        pass
    th = law.theta_hat
    assert np.any(th != 0.0)
    with pytest.raises(ValueError, match="parameter 'tomei.eps'"):
        law.configure(dict(params, **{'tomei.k_s': 30.0, 'tomei.eps': float('nan')}))
    assert law.k_s == 15.0 and law.eps == 0.01
    law.configure(dict(params, **{'tomei.k_s': 30.0, 'tomei.k_y': 1.0,
                                  'theta_hat0': (5 * THETA).tolist()}))
    np.testing.assert_array_equal(law.theta_hat, th)
    assert (law.k_s, law.k_y) == (30.0, 1.0)
    # the new gains act in (30)
    q, q_dot = np.zeros(2), np.zeros(2)
    ref = ref_of([0.1, -0.2], [0.0, 0.0], [0.0, 0.0])
    tau = law.update(1.0, q, q_dot, ref, 0.0)
    sig = law.signal_dict()
    s = np.array([sig['s_1'], sig['s_2']])
    lam = np.array([13.34, 66.66])
    v, a = -lam * (q - ref.q_d), np.zeros(2)
    Y_a = regressor(q, q_dot, v, a, params['model.v_c'])
    expected = (Y_a @ th - (np.array([150.0, 50.0]) + 30.0) * s - 1.0 * Y_a @ (Y_a.T @ s)
                - (q - ref.q_d))
    np.testing.assert_allclose(tau, expected, rtol=1e-11)


def test_configure_shrinking_the_ball_projects_the_estimate(params):
    law = Tomei.from_params(params)
    law.reset([0.0, 0.0], [0.0, 0.0], theta_hat=THETA)
    law.configure(small_ball(params))
    assert np.linalg.norm(law.theta_hat) == pytest.approx(law.radius, rel=1e-14)


# --- continuous time -------------------------------------------------------------------------

@pytest.mark.parametrize('where', ['inside', 'shell'])
def test_continuous_rhs_matches_the_discrete_update_for_a_tiny_dt(params, where):
    params['gamma0'] = np.linspace(0.05, 0.2, 9).tolist()
    law = Tomei.from_params(params)
    q, q_dot = np.array([0.4, -0.7]), np.array([0.9, -1.3])
    ref = ref_of([0.35, -0.6], [1.0, -1.0], [2.0, 3.0])
    th = 0.5 * THETA
    _, pi = law.ct_rhs(0.0, th, q, q_dot, ref, lambda v: v)   # p < 0: the raw gradient
    if where == 'shell':
        # on the shell p = 1/2 with an outward gradient: the projection branch is active
        d = pi / np.linalg.norm(pi) + 0.5 * np.eye(9)[3]
        r = math.sqrt(law.theta_M ** 2 + 0.5 * (0.01 ** 2 + 0.02 * law.theta_M))
        th = d / np.linalg.norm(d) * r
    tau_ct, x_dot = law.ct_rhs(0.0, th, q, q_dot, ref, lambda v: v)
    sig_ct = law.ct_signals(0.0, th, q, q_dot, ref)
    assert sig_ct[law.signal_names.index('projecting')] == (1.0 if where == 'shell' else 0.0)
    dt = 1e-9
    law.reset(q, q_dot, theta_hat=th)
    tau_d = law.update(0.0, q, q_dot, ref, dt)
    np.testing.assert_allclose((law.theta_hat - th) / dt, x_dot, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(tau_d, tau_ct, rtol=1e-7)
    sig_d = law.signals()
    i_p = law.signal_names.index('p')     # p moves by 2 theta^T dtheta / (2 eps theta_M)
    assert sig_d[i_p] == pytest.approx(sig_ct[i_p] + 2 * th @ (law.theta_hat - th)
                                       / (0.01 ** 2 + 0.02 * law.theta_M), abs=1e-6)
    keep = np.arange(len(sig_d)) != i_p
    np.testing.assert_allclose(sig_d[keep], sig_ct[keep], rtol=1e-6, atol=1e-9)
