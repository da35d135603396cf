"""The four baselines: Slotine-Li, composite, PD + gravity, computed torque.

One invariant per law that a wrong law breaks, on the paper's two-link arm and on the Panda
(through the URDF model); the registry; bad gains named.
"""
from __future__ import annotations

import signal

import numpy as np
import pytest

from adaptive_control import robots
from adaptive_control.laws import BASELINE_LAWS, LAW_NAMES, PAPER_LAWS, make_law
from adaptive_control.laws.base import sliding_variable
from adaptive_control.config.files import merged_params
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.simulate import load_setup, simulate
from adaptive_control.trajectory import Trajectory
from lawtest_support import THETA, inverse_model, ref_of


@pytest.fixture
def params():
    return merged_params()


@pytest.fixture(scope='module')
def panda():
    arm = robots.load('panda')
    p, pp = load_setup(None, 'panda')
    return arm, p, pp


def lyapunov(run, model, gamma0):
    """``V = 1/2 s^T H s + 1/2 theta_tilde^T Gamma theta_tilde`` and ``s^T K_p s`` per sample."""
    common = make_law('slotine_li', merged_params(), model).common
    s = run.q_tilde_dot + common.Lambda * run.q_tilde
    V = np.array([0.5 * s_k @ model.H(q_k) @ s_k for s_k, q_k in zip(s, run.q)])
    V += 0.5 * np.einsum('ki,i,ki->k', run.theta_tilde, gamma0, run.theta_tilde)
    return V, np.einsum('ki,i,ki->k', s, common.K_p, s)


def integral(t, y):
    """Trapezoidal running integral of ``y`` over ``t``, starting at 0."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])


# --- registry --------------------------------------------------------------------------------

def test_registry_names_every_law_and_the_paper_three():
    assert PAPER_LAWS == ('arteaga_tang', 'yao_tomizuka', 'tomei')
    assert BASELINE_LAWS == ('slotine_li', 'composite', 'pd_gravity', 'computed_torque')
    assert LAW_NAMES == PAPER_LAWS + BASELINE_LAWS


@pytest.mark.parametrize('law', BASELINE_LAWS)
def test_shipped_files_build_every_baseline_for_both_arms(law, params, panda):
    two_link = make_law(law, params)
    assert two_link.name == law and (two_link.n, two_link.p) == (2, 9)
    arm, p, _ = panda
    seven = make_law(law, p, arm)
    assert (seven.n, seven.p) == (7, arm.p)
    assert seven.signal_names[:7] == tuple(f's_{i}' for i in range(1, 8))


@pytest.mark.parametrize('robot', ['reyes_kelly', 'panda'])
def test_controller_config_starts_with_each_baseline(robot):
    """The node's configuration (every law built at start-up) for the paper's arm and a URDF."""
    from adaptive_control.config.controller import ControllerConfig, controller_defaults

    defaults = controller_defaults({'robot': robot})
    for law in BASELINE_LAWS:
        cfg = ControllerConfig(dict(defaults, law=law))
        assert cfg.law.name == law and cfg.law.n == cfg.model.n


# --- computed torque: the oracle ---------------------------------------------------------------

def test_computed_torque_is_the_inverse_dynamics_at_q_r_ddot(params):
    """``tau = H q_r_ddot + C q_dot + D q_dot + f_c + g - K_p s`` from the model matrices."""
    law = make_law('computed_torque', params)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, q_dot = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        ref = ref_of(rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-9, 9, 2))
        tau = law.update(0.0, q, q_dot, ref, 0.0)
        _, _, _, q_r_ddot, s = sliding_variable(law.common, q, q_dot, ref)
        expected = inverse_model(THETA, q, q_dot, q_dot, q_r_ddot, 1e-3) - law.common.K_p * s
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-10)
    np.testing.assert_array_equal(law.theta_hat, THETA)


@pytest.mark.parametrize('arm_name', ['reyes_kelly', 'panda'])
def test_computed_torque_closes_the_loop_to_linear_s_dynamics(arm_name, params, panda):
    """With the exact model, the plant's acceleration is ``q_r_ddot - H^-1 K_p s``."""
    if arm_name == 'panda':
        arm, p, _ = panda
    else:
        arm, p = ReyesKelly.from_params(params), params
    law = make_law('computed_torque', p, arm)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = arm.home + rng.uniform(-0.5, 0.5, arm.n)
        q_dot = rng.uniform(-1, 1, arm.n)
        ref = ref_of(q + rng.uniform(-0.1, 0.1, arm.n), rng.uniform(-1, 1, arm.n),
                     rng.uniform(-3, 3, arm.n))
        tau = law.update(0.0, q, q_dot, ref, 0.0)
        _, _, _, q_r_ddot, s = sliding_variable(law.common, q, q_dot, ref)
        q_ddot = arm.forward_dynamics(q, q_dot, tau)
        np.testing.assert_allclose(arm.H(q) @ (q_ddot - q_r_ddot), -law.common.K_p * s,
                                   rtol=1e-7, atol=1e-7 * np.abs(tau).max())


def test_computed_torque_tracks_exactly_in_continuous_time_and_to_first_order_sampled(params):
    """Zero initial error: q_tilde = 0 up to the integrator; sampled, the error is O(T)."""
    ct = simulate('computed_torque', params, 2.0, 1000.0, continuous=True)
    assert np.abs(ct.q_tilde).max() < 1e-7
    errs = [np.abs(simulate('computed_torque', params, 2.0, rate).q_tilde).max()
            for rate in (1000.0, 4000.0)]
    assert errs[0] < 1e-4                                # 0.006 deg at 1 kHz
    assert errs[1] < 0.35 * errs[0]                      # first order in T (ratio 1/4)
    np.testing.assert_array_equal(ct.theta_tilde, 0.0)


# --- Slotine-Li ---------------------------------------------------------------------------------

def test_slotine_li_lyapunov_function_decreases_in_continuous_time(params):
    """``V(t) - V(0) <= -int s^T K_p s`` (``V_dot = -s^T (K_p + D) s``, projection <= 0)."""
    run = simulate('slotine_li', params, 3.0, 1000.0, continuous=True)
    model = make_law('slotine_li', params).model
    V, s_k_s = lyapunov(run, model, np.asarray(params['gamma0']))
    assert np.all(np.diff(V) <= 1e-9 * V[0])
    assert V[-1] < V[0]
    assert np.all(V - V[0] <= -integral(run.t, s_k_s) + 1e-6 * V[0])
    assert np.all(run.theta_hat >= -1e-7)             # the box, to the integrator tolerance


def test_slotine_li_lyapunov_function_without_the_projection(params):
    """From the interior, while no bound is reached, ``V`` falls at least by ``int s^T K_p s``."""
    params['theta_hat0'] = (0.5 * THETA).tolist()
    run = simulate('slotine_li', params, 2.0, 1000.0, continuous=True)
    model = make_law('slotine_li', params).model
    V, s_k_s = lyapunov(run, model, np.asarray(params['gamma0']))
    drop = V[0] - V[-1]
    assert drop >= integral(run.t, s_k_s)[-1] * (1 - 1e-6)
    assert drop > 1e-3 * V[0]


@pytest.mark.parametrize('law_name', ['slotine_li', 'composite'])
def test_projection_keeps_theta_hat_in_the_box(law_name, params, panda):
    """Fast adaptation against a tight box: every sample in [m, M], the bounds are reached."""
    params['gamma0'] = [1e-3] * 9
    params['bounds.m'] = (0.8 * THETA).tolist()
    params['bounds.M'] = (1.1 * THETA).tolist()
    params['theta_hat0'] = (0.8 * THETA).tolist()
    run = simulate(law_name, params, 2.0, 1000.0, saturate=True)
    m, M = np.array(params['bounds.m']), np.array(params['bounds.M'])
    assert np.all(run.theta_hat >= m) and np.all(run.theta_hat <= M)
    assert run.signals['n_at_bound'][1:].max() >= 1
    assert np.any(run.theta_hat[-1] > m)
    # the Panda: 0.5 s from theta_hat = 0 with the default bounds
    arm, p, pp = panda
    run = simulate(law_name, dict(p, gamma0=1e-3), 0.5, 1000.0, robot=arm, plant_params=pp,
                   saturate=True)
    assert np.all(run.theta_hat >= arm.m) and np.all(run.theta_hat <= arm.M)
    assert np.abs(run.theta_hat[-1]).max() > 0.0


# --- composite adaptation -----------------------------------------------------------------------

def test_composite_with_zero_weight_is_slotine_li(params):
    a = simulate('slotine_li', params, 1.0, 1000.0, saturate=True)
    b = simulate('composite', dict(params, **{'composite.R': 0.0}), 1.0, 1000.0, saturate=True)
    np.testing.assert_allclose(b.theta_hat, a.theta_hat, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.tau, a.tau, rtol=0, atol=1e-9)


def test_composite_converges_faster_than_slotine_li_with_the_same_gamma(params):
    """The paper's trajectory, 1 kHz, saturation: prediction error -> 0, theta_tilde shrinks."""
    sl = simulate('slotine_li', params, 10.0, 1000.0, saturate=True)
    co = simulate('composite', params, 10.0, 1000.0, saturate=True)
    assert co.meta['diverged_at'] is None
    assert co.theta_tilde_norm[-1] < 0.3 * sl.theta_tilde_norm[-1]
    assert co.theta_tilde_norm[-1] < 0.2 * co.theta_tilde_norm[0]
    eps = co.signals['eps_norm']
    assert eps[-1000:].max() < 0.2 * eps.max()


def test_composite_filters_the_applied_torque(params):
    """``Y_f theta = tau_f`` (to O(T^2)) also while the actuators saturate."""
    params['tau_max'] = [25.0, 2.0]
    law = make_law('composite', params)
    seen = []
    run = simulate(law, params, 2.0, 1000.0, saturate=True,
                   observe=lambda k, t, lw: seen.append(
                       (np.abs(lw.Y_f @ THETA - lw.tau_f).max(), np.abs(lw.tau_f).max())))
    assert np.abs(run.tau - run.tau_applied)[:-1].max() > 1.0          # it did saturate
    err, size = np.array(seen).T
    assert err.max() < 1e-3 * size.max()                 # 1.2e-4; the commanded torque: 1


def test_composite_lyapunov_function_decreases_in_continuous_time(params):
    """``V(t) - V(0) <= -int (s^T K_p s + R ||eps||^2)``."""
    run = simulate('composite', params, 2.0, 1000.0, continuous=True)
    model = make_law('composite', params).model
    V, s_k_s = lyapunov(run, model, np.asarray(params['gamma0']))
    eps2 = run.signals['eps_norm'] ** 2
    assert np.all(np.diff(V) <= 1e-9 * V[0])
    bound = -integral(run.t, s_k_s + params['composite.R'] * eps2)
    assert np.all(V - V[0] <= bound + 1e-6 * V[0])
    assert integral(run.t, eps2)[-1] > 0.0


@pytest.mark.parametrize('arm_name', ['reyes_kelly', 'panda'])
def test_composite_implicit_step_solves_the_p_by_p_system(arm_name, params, panda):
    """The n x n (Woodbury) solve is ``(Gamma + T R Y_f^T Y_f)^-1 rhs``."""
    arm, p = (panda[0], panda[1]) if arm_name == 'panda' else (None, params)
    rng = np.random.default_rng(11)
    for R in (0.0, 1.0, 1e6):
        law = make_law('composite', dict(p, **{'composite.R': R}), arm)
        Y_f = rng.normal(size=(law.n, law.p))
        rhs = rng.normal(size=law.p)
        A = np.diag(law.common.gamma0) + 1e-3 * R * Y_f.T @ Y_f
        np.testing.assert_allclose(A @ law.implicit_step(Y_f, rhs, 1e-3), rhs, rtol=1e-9,
                                   atol=1e-9 * np.abs(rhs).max())


def test_composite_reports_a_diverged_loop_as_nan_not_an_exception(params):
    law = make_law('composite', params)
    ref = ref_of([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    law.reset(np.zeros(2), np.zeros(2))
    law.update(0.001, np.zeros(2), np.zeros(2), ref, 0.001, np.zeros(2))
    with np.errstate(all='ignore'):
        tau = law.update(0.002, np.zeros(2), np.array([1e160, 0.0]), ref, 0.001, np.zeros(2))
    assert not np.all(np.isfinite(law.theta_hat)) and not np.all(np.isfinite(tau))


# --- PD + gravity -------------------------------------------------------------------------------

def set_point(model, offset):
    """Return a trajectory that settles at ``home + offset`` (no sinusoid)."""
    n = model.n
    k1 = np.asarray(offset, dtype=float)
    return Trajectory(k1=tuple(k1), k2=(0.0,) * n, w=(1.0,) * n, k_e=(20.0,) * n,
                      q0=tuple(model.home))


def test_pd_gravity_set_point_error_is_the_gravity_mismatch_over_the_stiffness(params):
    """Two-link arm at rest: ``K_p Lambda q_tilde = g(q; theta_nom) - g(q; theta)``; exact: 0.

    Coulomb friction with ``v_c = 0.1`` rad/s: with the shipped 1e-3, ``f_c / v_c`` is a
    damping of 7600 N m s/rad near rest on joint 1, a creep of minutes to the set point.
    """
    params['model.v_c'] = 0.1
    arm, pp = ReyesKelly.from_params(params), merged_params(None, 'sim_plant')
    traj = set_point(arm, np.radians([40.0, 30.0]))
    pp = {k: v for k, v in pp.items() if k != 'q0'}
    for scale in (0.7, 1.0):
        p = dict(params, **{'pd_gravity.theta_scale': scale})
        run = simulate('pd_gravity', p, 5.0, 1000.0, robot=arm, plant_params=pp,
                       trajectory=traj)
        law = make_law('pd_gravity', p, arm)
        np.testing.assert_array_equal(run.theta_hat[-1], scale * arm.theta)
        assert np.abs(run.q_dot[-1]).max() < 1e-6
        q_end = run.q[-1]
        mismatch = arm.g(q_end, scale * arm.theta) - arm.g(q_end)
        np.testing.assert_allclose(run.q_tilde[-1],
                                   mismatch / (law.common.K_p * law.common.Lambda),
                                   rtol=1e-4, atol=1e-9)
        if scale == 1.0:
            assert np.abs(run.q_tilde[-1]).max() < 1e-6
        else:
            assert np.abs(run.q_tilde[-1]).max() > 1e-3           # 0.23 deg


def test_pd_gravity_predicted_set_point_is_an_equilibrium_on_the_panda(panda):
    """The Panda started at rest at ``q*`` solving ``K_p Lambda (q* - q_d) = g_nom - g`` stays.

    (Settling there takes minutes with the default gains: joint 7's stiffness ``K_p Lambda``
    is 0.09 N m/rad against its friction, and joints 1 and 3 have a slow common mode.)
    """
    _, p, pp = panda
    arm = robots.load('panda', v_c=0.1)
    q_d = arm.home + 0.2
    traj = Trajectory(k1=(0.0,) * 7, k2=(0.0,) * 7, w=(1.0,) * 7, k_e=(1.0,) * 7,
                      q0=tuple(q_d))
    for scale in (0.7, 1.0):
        p_s = dict(p, **{'pd_gravity.theta_scale': scale})
        law = make_law('pd_gravity', p_s, arm)
        stiffness = law.common.K_p * law.common.Lambda
        q = q_d.copy()
        for _ in range(200):                       # fixed point of the set-point equation
            q = q_d + (arm.g(q, scale * arm.theta) - arm.g(q)) / stiffness
        if scale == 1.0:
            np.testing.assert_allclose(q, q_d, rtol=0, atol=1e-12)
        else:
            assert np.abs(q - q_d).max() > 1e-3
        run = simulate('pd_gravity', p_s, 1.0, 1000.0, robot=arm, trajectory=traj,
                       plant_params=dict(pp, q0=q.tolist(), q_dot0=[0.0] * 7))
        np.testing.assert_allclose(run.q, np.broadcast_to(q, run.q.shape), rtol=0, atol=1e-7)
        assert np.abs(run.q_dot).max() < 1e-6


# --- every baseline in continuous time, and swaps ------------------------------------------------

@pytest.mark.parametrize('law', BASELINE_LAWS)
def test_continuous_time_runs_and_matches_the_sampled_loop(law, params):
    ct = simulate(law, params, 1.0, 1000.0, continuous=True)
    dt = simulate(law, params, 1.0, 10000.0)
    assert ct.meta['solver_status'] == 0
    np.testing.assert_allclose(dt.q[::10], ct.q, rtol=0, atol=2e-4)


@pytest.mark.parametrize('law', ['pd_gravity', 'computed_torque'])
def test_a_swap_into_a_fixed_law_keeps_its_parameters(law, params):
    fixed = make_law(law, params)
    before = fixed.theta_hat
    fixed.reset(np.zeros(2), np.zeros(2), theta_hat=np.ones(9))
    np.testing.assert_array_equal(fixed.theta_hat, before)


@pytest.mark.parametrize('law', BASELINE_LAWS)
def test_default_guard_passes_the_baseline_runs(law, params):
    """10 s of the comparison's setup: no sample would latch the node's divergence FAULT."""
    from adaptive_control.nodes.safety import DivergenceGuard, SafetyConfig

    run = simulate(law, params, 10.0, 1000.0, saturate=True)
    guard = DivergenceGuard.from_config(SafetyConfig.from_params(params))
    names = list(make_law(law, params).signal_names)
    sig = np.column_stack([run.signals[n] for n in names])
    for k in range(0, len(run.t), 5):
        fault = guard.find(run.tau[k].tolist(), run.theta_hat[k].tolist(), names,
                           sig[k].tolist(), float(run.t[k]))
        assert fault is None, fault.describe()


# --- bad input ------------------------------------------------------------------------------------

@pytest.mark.parametrize('law, name, value, message', [
    ('composite', 'composite.R', -1.0, "parameter 'composite.R': must be >= 0"),
    ('composite', 'composite.R', float('nan'), "parameter 'composite.R'"),
    ('composite', 'composite.lambda_f', 0.0, "parameter 'composite.lambda_f': must be > 0"),
    ('composite', 'composite.lambda_f', 'fast', "parameter 'composite.lambda_f'"),
    ('pd_gravity', 'pd_gravity.theta_scale', -0.5, "parameter 'pd_gravity.theta_scale'"),
    ('pd_gravity', 'pd_gravity.theta_scale', [1.0], "parameter 'pd_gravity.theta_scale'"),
    ('slotine_li', 'gamma0', [0.1] * 8 + [0.0], "parameter 'gamma0'"),
    ('slotine_li', 'bounds.M', [0.0] * 9 + [1.0], "parameter 'bounds.M'"),
    ('computed_torque', 'K_p', [150.0, -50.0], "parameter 'K_p'"),
    ('computed_torque', 'Lambda', [13.34], "parameter 'Lambda'"),
])
def test_bad_gains_raise_naming_the_parameter(law, name, value, message, params):
    params[name] = value
    with pytest.raises(ValueError, match=message):
        make_law(law, params)


def test_missing_composite_gain_is_named_and_configure_is_atomic(params):
    law = make_law('composite', params)
    bad = dict(params, **{'composite.R': 5.0, 'K_p': [1.0, -1.0]})
    with pytest.raises(ValueError, match="parameter 'K_p'"):
        law.configure(bad)
    assert law.R == params['composite.R'] and law.common.K_p.tolist() == [150.0, 50.0]
    del params['composite.R']
    with pytest.raises(ValueError, match="parameter 'composite.R': missing"):
        make_law('composite', params)


# --- through the controller node ---------------------------------------------------------------

@pytest.mark.ros
@pytest.mark.slow
def test_controller_node_starts_with_slotine_li_and_swaps_baselines(launch, ros_node):
    """``law: slotine_li`` at start-up adapts; run-time swaps to composite, computed torque."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labels_of
    from adaptive_control.testing import harness
    from test_nodes_params import get_params, set_params

    theta = harness.collect(ros_node, Float64MultiArray, '/adaptive_controller/theta_hat')
    internals = harness.collect(ros_node, Float64MultiArray, '/adaptive_controller/internals')
    harness.collect(ros_node, JointState, '/joint_states')      # the plant waits for 2 readers
    ctrl = launch('controller', '--ros-args', '-p', 'law:=slotine_li', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'min_subscribers:=2',
                   name='sim_plant')
    assert harness.spin_until(ros_node, lambda: len(theta) > 200, 60), \
        (plant.output(), ctrl.output())
    assert get_params(ros_node, ['law']) == ['slotine_li']
    assert labels_of(internals[-1].layout)[:3] == ['s_1', 's_2', 'n_at_bound']
    assert np.linalg.norm(theta[-1].data) > 0.0                # adapting from theta_hat0 = 0

    def swap_to(law, first_label):
        (res,) = set_params(ros_node, {'law': law})
        assert res.successful, res.reason
        n = len(internals)
        assert harness.spin_until(ros_node, lambda: len(internals) > n + 20 and labels_of(
            internals[-1].layout)[:3] == ['s_1', 's_2', first_label], 30), ctrl.output()

    swap_to('composite', 'eps_1')
    swap_to('computed_torque', 'stamp')
    np.testing.assert_array_equal(theta[-1].data, THETA)         # the true parameters
    (res,) = set_params(ros_node, {'composite.R': -1.0})
    assert not res.successful and 'composite.R' in res.reason
    assert plant.stop(signal.SIGINT) == 0, plant.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    assert 'law swaps 2' in ctrl.output()
