"""The two-link fast path of the Arteaga-Tang law equals its canonical matrix form.

:class:`~adaptive_control.laws.arteaga_tang.ArteagaTang` (generic in n and p, matrix form)
and :class:`~adaptive_control.laws.arteaga_tang_two_link.ArteagaTangTwoLink` (unrolled scalar
code; compiled by numba when available) are driven side by side on the same closed loop: the
torque, the estimate, ``Z``, ``r``, ``Y_f`` and ``tau_f`` must agree to round-off at every
sample (the two forms round differently: BLAS products against scalar sums).
"""
from __future__ import annotations

import numpy as np
import pytest

from adaptive_control.laws import law_class, make_law
from adaptive_control.laws.arteaga_tang import ArteagaTang
from adaptive_control.config.files import merged_params
from adaptive_control.plants import make_plant
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.trajectory import Trajectory

RTOL = 1e-9


@pytest.fixture(scope='module')
def setup():
    p = merged_params(None, 'adaptive_controller')
    return p, ReyesKelly.from_params(p)


def _close(a, b, scale, what, k):
    err = float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
    assert err <= RTOL * max(scale, 1.0), f'{what} at sample {k}: |diff| = {err:.3g}'


def _side_by_side(p, model, duration, saturate=False):
    canonical = ArteagaTang.from_params(p, model)
    fast = make_law('arteaga_tang', p, model)
    assert type(fast) is not ArteagaTang and isinstance(fast, ArteagaTang)
    traj = Trajectory.from_params(p, model.n)
    plant = make_plant('builtin', model, saturate=saturate)
    for law in (canonical, fast):
        law.reset(plant.q, plant.q_dot)
    dt, ramps = 0.0, 0
    for k in range(int(round(duration * 1000)) + 1):
        t = k * 1e-3
        ref = traj.evaluate(t)
        q, q_dot, held = plant.q.copy(), plant.q_dot.copy(), plant.tau_applied.copy()
        tau_c = canonical.update(t, q, q_dot, ref, dt, held)
        tau_f = fast.update(t, q, q_dot, ref, dt, held)
        th_scale = float(np.max(np.abs(canonical.theta_hat)))
        _close(tau_f, tau_c, float(np.max(np.abs(tau_c))), 'tau', k)
        _close(fast.theta_hat, canonical.theta_hat, th_scale, 'theta_hat', k)
        _close(fast.Z, canonical.Z, float(np.max(np.abs(canonical.Z))), 'Z', k)
        _close(fast.r, canonical.r, float(np.max(np.abs(canonical.r))), 'r', k)
        _close(fast.Y_f, canonical.Y_f, float(np.max(np.abs(canonical.Y_f))), 'Y_f', k)
        _close(fast.tau_f, canonical.tau_f, float(np.max(np.abs(canonical.tau_f))), 'tau_f', k)
        sig_c, sig_f = canonical.signal_dict(), fast.signal_dict()
        assert list(sig_c) == list(sig_f)
        for name in ('rho', 'lambda_min_P', 'f_b_norm', 'bound_clips'):
            assert sig_f[name] == pytest.approx(sig_c[name], rel=1e-7, abs=1e-9), name
        ramps += int(sig_c['f_b_norm'] > 0.0)
        dt = 1e-3
        plant.step(tau_c, dt)
    return ramps


def test_paper_run_fast_path_equals_canonical_form(setup):
    p, model = setup
    _side_by_side(p, model, 3.0)


def test_estimates_in_the_ramps_and_time_varying_gamma(setup):
    """theta_hat(0) below m (in the ramp of f_b) and a_i > 0 (Gamma(t) of (10) varies)."""
    p, model = setup
    q = dict(p)
    q['theta_hat0'] = [-0.5] * 9
    q['gamma0'] = [0.2] * 9
    q['arteaga_tang.a'] = [0.5] * 9
    ramps = _side_by_side(q, model, 1.0, saturate=True)
    assert ramps > 10          # the bounding term really acted


def test_law_class_picks_the_fast_path_only_for_the_two_link_arm(setup):
    p, model = setup
    assert law_class('arteaga_tang', model) is not ArteagaTang
    assert law_class('yao_tomizuka', model).__module__.endswith('yao_tomizuka')


def test_bounded_step_equals_the_cases_of_item_4(setup):
    """Check :func:`bounded_step` against the cases of item 4, component by component.

    Interior components go through one array operation, the others one by one; both must give
    what the inward formula and :func:`_outward_root` give, in every region of (12).
    """
    from adaptive_control.laws.arteaga_tang import (ArteagaTangGains, CommonGains,
                                                    _outward_root, bounded_step)

    p, model = setup
    common = CommonGains.from_params(p, model)
    g = ArteagaTangGains.from_params(p, common)
    rng = np.random.default_rng(7)
    for _ in range(200):
        span = g.U - g.L
        theta_hat = g.L + rng.uniform(-0.1, 1.1, 9) * span
        delta = rng.choice([-1.0, 1.0], 9) * rng.uniform(0, 0.5, 9) * span
        delta[rng.uniform(size=9) < 0.1] = 0.0
        out, _ = bounded_step(theta_hat, theta_hat + delta, g)
        for i in range(9):
            x0, d = theta_hat[i], (theta_hat + delta)[i] - theta_hat[i]
            up_ramp = min(max((x0 - g.u[i]) / (g.U[i] - g.u[i]), 0.0), 1.0)
            low_ramp = min(max((g.l[i] - x0) / (g.l[i] - g.L[i]), 0.0), 1.0)
            if d < 0.0:
                want = (x0 + d * (1.0 + g.kappa[i] * up_ramp) if x0 > g.u[i]
                        else _outward_root(x0, d, g.kappa[i], g.l[i], g.L[i]))
            elif d > 0.0:
                want = (x0 + d * (1.0 + g.kappa[i] * low_ramp) if x0 < g.l[i]
                        else _outward_root(x0, d, g.kappa[i], g.u[i], g.U[i]))
            else:
                want = x0 + d
            assert out[i] == min(max(want, g.L[i]), g.U[i]), (i, x0, d)


def test_lambda_min_tracker_equals_dsyevr_along_a_panda_run():
    """The tracked lambda_min(P) of a 57-parameter run is dsyevr's to its tolerance.

    At every sample, for the P of the run itself. Not compared: whole runs with the tracker
    and with dsyevr. The saturated 7-joint loop amplifies a 1e-13 difference in lambda_min
    (near 0 at the start, rho ~ 1e5) to 1e-7 in theta_hat within 10 samples and to percents
    within 0.1 s: both runs are equally valid, neither equals the other.
    """
    from adaptive_control.laws.arteaga_tang import (TRACK_MIN_P, LambdaMinTracker,
                                                    lambda_min)
    from adaptive_control.config.nodes import node_params
    from adaptive_control.config.robot import load_model
    from adaptive_control.simulate import simulate

    p = node_params({'robot': 'panda'}, 'adaptive_controller')
    pp = node_params({'robot': 'panda'}, 'sim_plant')
    model = load_model(pp)
    assert model.p > TRACK_MIN_P
    errors = []

    def observe(k, t, law):
        tracker = law._lambda_min
        assert isinstance(tracker, LambdaMinTracker)
        P = law.Z + law._YtY
        lam = law.signal_dict()['lambda_min_P']
        exact = max(lambda_min(P), 0.0)
        tol = tracker.atol + tracker.rtol * max(1.0, float(P.diagonal().max()))
        errors.append(abs(lam - exact) / tol)

    run = simulate('arteaga_tang', p, 0.6, robot=model, plant='pinocchio', saturate=True,
                   plant_params=pp, observe=observe)
    assert len(errors) == len(run.t) and max(errors) <= 1.0, max(errors)


def test_lambda_min_tracker_certificate_catches_a_jump():
    """A matrix whose smallest eigenvalue drops far below the last one: dsyevr again."""
    from adaptive_control.laws.arteaga_tang import LambdaMinTracker, lambda_min

    rng = np.random.default_rng(3)
    A = rng.normal(size=(30, 30))
    P = A @ A.T / 30 + 0.5 * np.eye(30)
    tracker = LambdaMinTracker()
    assert tracker(P) == lambda_min(P) and tracker.fallbacks == 1
    p_2 = P + 1e-6 * np.eye(30)
    assert abs(tracker(p_2) - lambda_min(p_2)) < 1e-11 and tracker.fallbacks == 1
    w, V = np.linalg.eigh(p_2)
    p_3 = p_2 - 0.4 * np.outer(V[:, 3], V[:, 3])        # a new smallest eigenvalue elsewhere
    assert abs(tracker(p_3) - lambda_min(p_3)) < 1e-11
    assert tracker.fallbacks == 2
