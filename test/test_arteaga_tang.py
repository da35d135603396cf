"""Invariants and guarantees of the Arteaga-Tang law (paper (3), (6)-(12); SPEC 5)."""
import numpy as np
import pytest

from adaptive_control.laws import make_law
from adaptive_control.laws.arteaga_tang import ArteagaTang, ArteagaTangGains, sigma
from adaptive_control.laws.base import CommonGains
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.plants.two_link import TwoLinkPlant as Plant
from adaptive_control.simulate import load_setup, simulate
from adaptive_control.trajectory import Trajectory


@pytest.fixture(scope='module')
def setup():
    return load_setup()


def closed_loop(p, pp, seconds, rate=1000.0, each=None, substeps=10):
    """Drive the law with the plant; call ``each(k, law)`` after every update."""
    arm = ReyesKelly.from_params(pp)
    law, traj = make_law('arteaga_tang', p), Trajectory.from_params(p)
    plant = Plant(arm, substeps=substeps, saturate=False)
    T = 1.0 / rate
    law.reset(plant.q, plant.q_dot)
    applied = np.zeros(2)
    for k in range(int(seconds * rate)):
        t = k * T
        tau = law.update(t, plant.q.copy(), plant.q_dot.copy(), traj.evaluate(t),
                         T if k else 0.0, applied)
        if each:
            each(k, law)
        applied = plant.step(tau, T)
    return law, arm


def _h_error(p, pp, v_c, rate, seconds=2.0):
    p = {**p, 'model.v_c': v_c}
    pp = {**pp, 'model.v_c': v_c}
    theta = ReyesKelly.from_params(pp).theta
    worst = [0.0]

    def each(k, law):
        worst[0] = max(worst[0], float(np.linalg.norm(law.h - law.Z @ (law.theta_hat - theta))))
    law, _ = closed_loop(p, pp, seconds, rate, each, substeps=max(1, int(20000 // rate)))
    return worst[0] / (np.linalg.norm(law.Z) * np.linalg.norm(theta))


def test_h_equals_Z_theta_tilde(setup):  # noqa: N802 (paper symbols)
    """Along a closed-loop run h = Z theta_tilde (8), to O(T^2) of the sampled filters."""
    p, pp = setup
    e1 = _h_error(p, pp, 0.05, 1000)
    e4 = _h_error(p, pp, 0.05, 4000)
    assert e1 < 1e-6          # relative to ||Z|| ||theta||
    assert e4 < e1 / 8        # second order in the sampling period
    # with the stiff default tanh(v / 1e-3) the Coulomb switch inside a period dominates
    assert _h_error(p, pp, p['model.v_c'], 1000) < 1e-2


def test_theta_hat_stays_in_L_U_from_outside_m_M(setup):  # noqa: N802 (paper symbols)
    p, pp = setup
    common = CommonGains.from_params(p)
    gains = ArteagaTangGains.from_params(p, common)
    start = common.M.copy()
    start[[0, 3, 5]] = common.M[[0, 3, 5]] + 0.9       # in the upper ramp (u, U)
    start[[1, 6]] = common.m[[1, 6]] - 0.5             # in the lower ramp (L, l)
    start[2] = gains.L[2]                              # on the outer bound
    start[4] = gains.U[4]
    start[[7, 8]] = [1.0, 1.0]                         # inside
    p = {**p, 'theta_hat0': start.tolist()}
    seen = {'min_margin': np.inf, 'left_ramp': set()}

    def each(k, law):
        th = law.theta_hat
        margin = min((th - gains.L).min(), (gains.U - th).min())
        seen['min_margin'] = min(seen['min_margin'], margin)
        if k > 0:
            seen['left_ramp'].update(np.nonzero(sigma(th, gains) == 0.0)[0].tolist())
    law, _ = closed_loop(p, pp, 3.0, each=each)
    assert seen['min_margin'] >= 0.0
    assert law.signal_dict()['bound_clips'] == 0
    # f_b pushed the estimates back: every parameter started in a ramp is inside (l, u) now
    assert {0, 1, 2, 3, 4, 5, 6} <= seen['left_ramp']


def test_stable_for_any_rho(setup):
    """The implicit step contracts whatever rho is (SPEC 5 'Discretisation')."""
    p, pp = setup
    p = {**p, 'arteaga_tang.eps1': 1e-9, 'arteaga_tang.eps2': 1e-9}
    rho_max = [0.0]

    def each(k, law):
        rho_max[0] = max(rho_max[0], law.signal_dict()['rho'])
        assert np.all(np.isfinite(law.theta_hat))
    law, arm = closed_loop(p, pp, 1.0, each=each)
    assert rho_max[0] > 1e9
    assert np.linalg.norm(law.theta_hat - arm.theta) < 0.5 * np.linalg.norm(arm.theta)


def test_explicit_euler_would_diverge_here(setup):
    """The reason for the implicit step: dt rho lambda_max(Gamma^-1 P) >> 2 early in a run."""
    p, pp = setup
    worst = [0.0]

    def each(k, law):
        s = law.signal_dict()
        P = law.Z + law.Y_f.T @ law.Y_f
        lam_max = np.linalg.eigvalsh(P)[-1] / law.gamma(0.0).min()
        worst[0] = max(worst[0], 1e-3 * s['rho'] * lam_max)
    closed_loop(p, pp, 1.0, each=each)
    assert worst[0] > 2.0


def test_paper_results_at_1khz(setup):
    """SPEC 8: fast identification; ||theta_tilde(10 s)|| <= 0.05 at 1 kHz."""
    p, pp = setup
    run = simulate('arteaga_tang', p, 10.0, 1000.0, plant_params=pp)
    err = run.theta_tilde_norm
    assert err[0] == pytest.approx(39.4, abs=0.1)
    assert err[2000] < 0.05
    assert err[-1] < 0.05
    assert np.degrees(np.abs(run.q_tilde[:2000])).max() < 0.3
    assert np.abs(run.tau[:, 0]).max() < 60 and np.abs(run.tau[:, 1]).max() < 15


@pytest.mark.slow
def test_1khz_agrees_with_continuous_time(setup):
    p, pp = setup
    sampled = simulate('arteaga_tang', p, 1.5, 1000.0, plant_params=pp)
    cont = simulate('arteaga_tang', p, 1.5, 1000.0, plant_params=pp, continuous=True,
                    method='BDF', rtol=1e-6, atol=1e-8)
    a = np.abs(sampled.q_tilde).max(axis=0)
    b = np.abs(cont.q_tilde).max(axis=0)
    np.testing.assert_allclose(a, b, rtol=0.10)
    np.testing.assert_allclose(np.abs(sampled.tau).max(axis=0), np.abs(cont.tau).max(axis=0),
                               rtol=0.10)


def test_residual_set_radius(setup):
    p, _ = setup
    common = CommonGains.from_params(p)
    assert ArteagaTangGains.from_params(p, common).residual_radius(common) == pytest.approx(0.008)


@pytest.mark.parametrize('key, value, match', [
    ('arteaga_tang.rho1', 2.0, 'rho1'),
    ('arteaga_tang.rho1', float('nan'), 'rho1'),
    ('arteaga_tang.eps1', -0.01, 'eps1'),
    ('arteaga_tang.lambda_f', 0.0, 'lambda_f'),
    ('arteaga_tang.lambda', float('inf'), 'lambda'),
    ('arteaga_tang.kappa', [1.0] * 9, 'kappa'),
    ('arteaga_tang.kappa', [1.001] * 8, 'kappa'),
    ('arteaga_tang.L_margin', 0.001, 'L_margin'),     # L >= l
    ('arteaga_tang.l_margin', 0.0, 'l_margin'),       # l >= m
    ('arteaga_tang.U_margin', 0.0005, 'U_margin'),    # U <= u
    ('arteaga_tang.gamma_d', [0.2] * 9, 'gamma_d'),   # gamma_d > gamma(0)
    ('arteaga_tang.a', [-1.0] * 9, "'arteaga_tang.a'"),
    ('K_p', [150.0, -50.0], 'K_p'),
    ('Lambda', [13.34], 'Lambda'),
    ('gamma0', [0.1] * 10, 'gamma0'),
    ('bounds.m', [100.0] * 9, 'bounds.m'),
    ('theta_hat0', ['x'] * 9, 'theta_hat0'),
])
def test_bad_configuration_names_the_parameter(setup, key, value, match):
    p, _ = setup
    with pytest.raises(ValueError, match=match):
        ArteagaTang.from_params({**p, key: value})


def test_configure_is_atomic_and_keeps_state(setup):
    p, pp = setup
    law, _ = closed_loop(p, pp, 0.2)
    before = (law.theta_hat, law.Z.copy(), law.gains)
    with pytest.raises(ValueError):
        law.configure({**p, 'arteaga_tang.rho2': 5.0, 'arteaga_tang.rho1': 1.0})
    assert law.gains is before[2]
    law.configure({**p, 'arteaga_tang.rho2': 5.0})
    assert law.gains.rho2 == 5.0
    np.testing.assert_array_equal(law.theta_hat, before[0])
    np.testing.assert_array_equal(law.Z, before[1])


def test_reset_carries_theta_hat(setup):
    p, pp = setup
    law, _ = closed_loop(p, pp, 0.2)
    th = law.theta_hat
    law.reset(np.zeros(2), np.zeros(2), theta_hat=th)
    np.testing.assert_array_equal(law.theta_hat, th)
    assert np.all(law.Z == 0)
    with pytest.raises(ValueError):
        law.reset(np.zeros(2), np.zeros(2), theta_hat=[np.nan] * 9)


@pytest.mark.parametrize('key', ['arteaga_tang.rho1', 'K_p', 'gamma0'])
def test_missing_parameter_is_named(setup, key):
    p, _ = setup
    with pytest.raises(ValueError, match=f"'{key}': missing"):
        ArteagaTang.from_params({k: v for k, v in p.items() if k != key})


def test_absent_bounds_and_initial_estimate_come_from_the_model(setup):
    """Without ``bounds.*`` and ``theta_hat0`` the law takes them from the model.

    The model's bounds (the paper's m = 0, M = 10 theta for the two-link arm), and
    ``theta_hat(0) = 0`` clipped into them.
    """
    p, _ = setup
    law = ArteagaTang.from_params({k: v for k, v in p.items()
                                   if k not in ('bounds.m', 'bounds.M', 'theta_hat0')})
    np.testing.assert_array_equal(law.common.m, np.zeros(9))
    np.testing.assert_allclose(law.common.M, p['bounds.M'], rtol=1e-15)
    np.testing.assert_array_equal(law.theta_hat, np.zeros(9))
