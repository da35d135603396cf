"""The desired trajectory (SPEC 3).

The paper's two joints and any n, its excitation of the parameters, and the default derived
from a model's joint limits.
"""
import math
import re

import numpy as np
import pytest

from adaptive_control.robots.closed_form import FilteredRegressor, hold_weights
from adaptive_control.config.files import load_params, merged_params
from adaptive_control.robots import JointLimits, RobotModel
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
    from adaptive_control.config.files import config_dir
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
    from adaptive_control.config.files import config_dir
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


# --- any number of joints ---------------------------------------------------------------------

def _loop_reference(traj, t):
    """Evaluate the module docstring's formulas per joint with math (independent of both paths)."""
    n = traj.n
    q, v, a = np.zeros(n), np.zeros(n), np.zeros(n)
    for i in range(n):
        k1, k2, w, ke, q0 = traj.k1[i], traj.k2[i], traj.w[i], traj.k_e[i], traj.q0[i]
        tt = max(t, 0.0)
        A = k1 + k2 * math.sin(w * tt)
        A1 = k2 * w * math.cos(w * tt)  # noqa: N806 (a' of the docstring)
        A2 = -k2 * w * w * math.sin(w * tt)  # noqa: N806 (a'')
        e = math.exp(-ke * tt ** 3)
        B, B1, B2 = (1.0 - e, 3 * ke * tt ** 2 * e,  # noqa: N806 (b, b', b'')
                     (6 * ke * tt - 9 * ke ** 2 * tt ** 4) * e)
        q[i], v[i], a[i] = q0 + A * B, A1 * B + A * B1, A2 * B + 2 * A1 * B1 + A * B2
    return q, v, a


def test_evaluate_is_independent_of_the_number_of_joints_and_equals_sample(traj):
    """The joint loop of evaluate() gives a joint the same numbers whatever the others are.

    A three-joint trajectory whose first two joints are the paper's; the numpy sample() does
    the same operations in the same order (bit for bit with the same libm; 1e-14 allows
    numpy's own sin/cos where it has them).
    """
    three = Trajectory(k1=traj.k1 + (0.1,), k2=traj.k2 + (0.4,), w=traj.w + (2.2,),
                       k_e=traj.k_e + (1.0,))
    ts = np.concatenate([[-1.0, 0.0, 1e-9], np.linspace(1e-3, 12.0, 2001)])
    s2, s3 = traj.sample(ts), three.sample(ts)
    for k, t in enumerate(ts):
        a, b = traj.evaluate(t), three.evaluate(t)
        for x, y, z2, z3 in zip(a, b, s2, s3):
            assert x.shape == (2,) and y.shape == (3,)
            np.testing.assert_array_equal(x, y[:2])          # both scalar maths
            np.testing.assert_allclose(z2[k], x, rtol=1e-14, atol=1e-14)
            np.testing.assert_allclose(z3[k], y, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize('n', [1, 3, 7])
def test_vector_path_matches_the_formulas(n):
    rng = np.random.default_rng(n)
    traj = Trajectory(k1=rng.uniform(-1, 1, n), k2=rng.uniform(-1, 1, n),
                      w=rng.uniform(0.5, 5, n), k_e=rng.uniform(0.5, 3, n),
                      q0=rng.uniform(-2, 2, n))
    assert traj.n == n
    for t in (-0.5, 0.0, 0.01, 0.7, 1.3, 4.0, 9.9):
        got = traj.evaluate(t)
        want = _loop_reference(traj, t)
        for x, y in zip(got, want):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
    # derivatives are those of q_d
    h = 1e-5
    for t in np.linspace(0.05, 6.0, 13):
        q0, v0, a0 = traj.evaluate(t)
        np.testing.assert_allclose(v0, (traj.evaluate(t + h).q_d - traj.evaluate(t - h).q_d)
                                   / (2 * h), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(a0, (traj.evaluate(t + h).q_d_dot
                                        - traj.evaluate(t - h).q_d_dot) / (2 * h),
                                   rtol=1e-6, atol=1e-6)
    # sample() is evaluate() at many times
    ts = np.linspace(-1.0, 8.0, 301)
    s = traj.sample(ts)
    assert s.q_d.shape == (301, n)
    for k in (0, 50, 111, 300):
        for x, y in zip(s, traj.evaluate(ts[k])):
            np.testing.assert_allclose(x[k], y, rtol=1e-14, atol=1e-14)


def test_offset_q0_is_the_rest_posture():
    traj = Trajectory(k1=(0.1, 0.2, 0.3), k2=(0.5, 0.5, 0.5), w=(1.0, 2.0, 3.0),
                      k_e=(2.0, 2.0, 2.0), q0=(0.0, -1.5, 2.0))
    for t in (-3.0, 0.0):
        r = traj.evaluate(t)
        np.testing.assert_array_equal(r.q_d, [0.0, -1.5, 2.0])
        np.testing.assert_array_equal(r.q_d_dot, 0.0)
        np.testing.assert_array_equal(r.q_d_ddot, 0.0)
    t = 8.0   # start-up over: q0 + k1 + k2 sin(w t)
    np.testing.assert_allclose(traj.evaluate(t).q_d,
                               np.array([0.0, -1.5, 2.0]) + np.array([0.1, 0.2, 0.3])
                               + 0.5 * np.sin(np.array([1.0, 2.0, 3.0]) * t), rtol=1e-12)
    # a two-joint trajectory with an offset keeps the offset
    two = Trajectory(k1=(0.1, 0.2), k2=(0.5, 0.5), w=(1.0, 2.0), k_e=(2.0, 2.0), q0=(0.3, 0.0))
    np.testing.assert_array_equal(two.evaluate(0.0).q_d, [0.3, 0.0])


def test_from_params_any_n_and_q0():
    p = {'trajectory.k1_deg': [10.0, 20.0, 30.0], 'trajectory.k2_deg': [5.0, 5.0, 5.0],
         'trajectory.w': [1.0, 2.0, 3.0], 'trajectory.k_e': [1.0, 2.0, 3.0],
         'trajectory.q0_deg': [0.0, -90.0, 45.0]}
    traj = Trajectory.from_params(p)
    assert traj.n == 3
    np.testing.assert_allclose(traj.q0, np.radians([0.0, -90.0, 45.0]))
    np.testing.assert_allclose(traj.k1, np.radians([10.0, 20.0, 30.0]))
    assert Trajectory.from_params(traj.to_params()) == traj       # round trip
    assert Trajectory.from_params(p, n=3) == traj
    no_q0 = {k: v for k, v in p.items() if k != 'trajectory.q0_deg'}
    assert Trajectory.from_params(no_q0).q0 == (0.0, 0.0, 0.0)
    assert Trajectory.from_params({**no_q0, 'trajectory.q0_deg': []}).q0 == (0.0, 0.0, 0.0)
    # the paper's file still gives the paper's two-joint trajectory
    paper = Trajectory.from_params(merged_params(), n=2)
    assert paper.n == 2 and paper.q0 == (0.0, 0.0)


# the messages of the parameters' table (trajectory.PARAMETERS): the ones the controller's
# schema gives for the same values (test_schema.py), whether a node or an offline tool reads them
@pytest.mark.parametrize('key, value, n, message', [
    ('trajectory.k2_deg', [5.0, 5.0], None,
     "parameter 'trajectory.k2_deg': expected 3 values (one per joint), got 2"),
    ('trajectory.q0_deg', [1.0], None,
     "parameter 'trajectory.q0_deg': expected 3 values (one per joint), got 1"),
    ('trajectory.k_e', [1.0, 0.0, 1.0], None, "parameter 'trajectory.k_e': must be > 0, got 0.0"),
    ('trajectory.w', [1.0, float('nan'), 1.0], None,
     "parameter 'trajectory.w': value nan is not finite"),
    ('trajectory.w', [1.0, True, 1.0], None,
     "parameter 'trajectory.w': expected a list of numbers, got [1.0, True, 1.0]"),
    ('trajectory.k2_deg', 'x', None,
     "parameter 'trajectory.k2_deg': expected a list of numbers, got 'x'"),
    ('trajectory.k1_deg', [1.0, 2.0, 3.0], 7,
     "parameter 'trajectory.k1_deg': expected 7 values (one per joint), got 3"),
    ('trajectory.k1_deg', [], None, "'trajectory.k1_deg': expected one value per joint"),
])
def test_from_params_errors_name_the_parameter(key, value, n, message):
    p = {'trajectory.k1_deg': [10.0, 20.0, 30.0], 'trajectory.k2_deg': [5.0, 5.0, 5.0],
         'trajectory.w': [1.0, 2.0, 3.0], 'trajectory.k_e': [1.0, 2.0, 3.0]}
    with pytest.raises(ValueError, match=re.escape(message)):
        Trajectory.from_params({**p, key: value}, n=n)


def test_from_params_messages_are_the_schemas():
    """The controller's schema check and the offline reader say the same about a value."""
    from adaptive_control.config.controller import SCHEMA
    p = dict(merged_params())
    for key, value in (('trajectory.k_e', [2.0, -1.0]), ('trajectory.k2_deg', [1.0]),
                       ('trajectory.q0_deg', [0.0, float('inf')])):
        bad = {**p, key: value}
        with pytest.raises(ValueError) as node:
            SCHEMA.check(bad, [key])
        with pytest.raises(ValueError) as offline:
            Trajectory.from_params(bad, n=2)
        assert str(offline.value) == str(node.value)


def test_missing_parameter_is_named():
    p = dict(merged_params())
    del p['trajectory.w']
    with pytest.raises(ValueError, match=re.escape("parameter 'trajectory.w': missing")):
        Trajectory.from_params(p)


def test_analytic_bounds_hold():
    traj = Trajectory(k1=(0.2, -0.1, 0.0), k2=(0.5, 0.3, 1.0), w=(1.0, 4.0, 0.5),
                      k_e=(2.0, 0.5, 8.0), q0=(1.0, -1.0, 0.0))
    ts = np.linspace(0.0, 40.0, 400001)
    s = traj.sample(ts)
    lo, hi = traj.position_bound()
    assert np.all(s.q_d >= lo) and np.all(s.q_d <= hi)
    vb = traj.velocity_bound()
    vmax = np.max(np.abs(s.q_d_dot), axis=0)
    assert np.all(vmax <= vb)
    # the start-up rate peak is the maximum of 3 k_e t^2 exp(-k_e t^3)
    from adaptive_control.trajectory import startup_rate_peak
    for k_e in (0.5, 2.0, 8.0):
        b1 = 3 * k_e * ts ** 2 * np.exp(-k_e * ts ** 3)
        assert startup_rate_peak(k_e) == pytest.approx(b1.max(), rel=1e-6)


# --- the default trajectory of a model ------------------------------------------------------------

PANDA_LOWER = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
PANDA_UPPER = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
PANDA_VELOCITY = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]


class Pendulums(RobotModel):
    """Stand-in model: n independent pendulums, 4 parameters each.

    Inertia, gravity, viscous, Coulomb: enough to see whether every joint's motion excites its
    columns.
    """

    def __init__(self, lower, upper, velocity):
        n = len(lower)
        self.name = 'pendulums'
        self.joint_names = tuple(f'j{i + 1}' for i in range(n))
        self.param_names = tuple(f'{k}_{i + 1}' for i in range(n) for k in ('I', 'g', 'd', 'c'))
        self.param_units = ('kg m^2', 'N m', 'N m s/rad', 'N m') * n
        self.theta = np.tile([0.5, 3.0, 0.2, 0.4], n)
        self.m, self.M = 0.0 * self.theta, 10.0 * self.theta
        self.v_c = 1e-3
        self.limits = JointLimits(np.array(lower, float), np.array(upper, float),
                                  np.array(velocity, float), np.full(n, 50.0))

    def _rows(self, q, q_dot, acc, vel):
        Y = np.zeros((self.n, self.p))
        for i in range(self.n):
            Y[i, 4 * i:4 * i + 4] = (acc[i], math.sin(q[i]), vel[i],
                                     math.tanh(q_dot[i] / self.v_c))
        return Y

    def Y_a(self, q, q_dot, q_r_dot, q_r_ddot):
        return self._rows(q, q_dot, q_r_ddot, q_r_dot)

    def Y_1(self, q, q_dot):
        Y = np.zeros((self.n, self.p))
        Y[np.arange(self.n), 4 * np.arange(self.n)] = q_dot
        return Y

    def Y_2(self, q, q_dot):
        return self._rows(q, q_dot, np.zeros(self.n), q_dot)

    def forward_dynamics(self, q, q_dot, tau):
        return np.linalg.solve(self.H(q), tau - self.Y_2(q, q_dot) @ self.theta)


def _excitation(model, traj, duration=10.0, rate=100.0):
    """Smallest / largest eigenvalue of the column-scaled sum of Y_a^T Y_a along q = q_d."""
    ts = np.arange(1, int(duration * rate) + 1) / rate
    r = traj.sample(ts)
    Y = np.vstack([model.Y_a(r.q_d[k], r.q_d_dot[k], r.q_d_dot[k], r.q_d_ddot[k])
                   for k in range(ts.size)])
    Y = Y / np.sqrt(np.mean(Y * Y, axis=0))
    lam = np.linalg.eigvalsh(Y.T @ Y / ts.size)
    return lam[0] / lam[-1]


def test_default_for_a_seven_joint_arm_stays_inside_its_limits():
    model = Pendulums(PANDA_LOWER, PANDA_UPPER, PANDA_VELOCITY)
    traj = Trajectory.default_for(model)
    lo, hi, vel = map(np.array, (PANDA_LOWER, PANDA_UPPER, PANDA_VELOCITY))
    assert traj.n == 7
    np.testing.assert_allclose(traj.q0, (lo + hi) / 2)         # the middle of each range
    assert traj.k1 == (0.0,) * 7
    assert len(set(traj.w)) == 7 and list(traj.w) == sorted(traj.w)
    # square roots of distinct primes (incommensurate), and no low-order resonance: no ratio
    # of two frequencies is near a ratio of integers up to 5
    np.testing.assert_allclose(np.square(traj.w), [2, 3, 5, 7, 11, 13, 17], rtol=1e-12)
    for i in range(7):
        for j in range(i + 1, 7):
            ratio = traj.w[j] / traj.w[i]
            assert all(abs(ratio - a / b) > 2e-3 for a in range(1, 6) for b in range(1, 6))
    # analytic bounds inside the limits, and the sampled motion inside the bounds
    b_lo, b_hi = traj.position_bound()
    half = (hi - lo) / 2
    assert np.all(b_lo >= lo + 0.5 * half - 1e-12) and np.all(b_hi <= hi - 0.5 * half + 1e-12)
    assert np.all(traj.velocity_bound() <= 0.5 * vel + 1e-12)
    s = traj.sample(np.linspace(0.0, 30.0, 300001))            # start-up included
    assert np.all(s.q_d >= b_lo) and np.all(s.q_d <= b_hi)
    assert np.all(np.max(np.abs(s.q_d_dot), axis=0) <= 0.5 * vel)
    # the motion is not timid: each joint uses most of its velocity budget or position range
    use = np.maximum(np.max(np.abs(s.q_d_dot), axis=0) / (0.5 * vel),
                     np.max(np.abs(s.q_d - traj.q0), axis=0) / (0.5 * half))
    assert np.all(use > 0.75)
    # every parameter excited over 10 s
    assert _excitation(model, traj) > 1e-3
    # the fractions are the documented knobs
    wide = Trajectory.default_for(model, position_fraction=0.9, velocity_fraction=1.0)
    assert np.all(wide.velocity_bound() <= vel + 1e-12)
    assert np.all(np.array(wide.k2) > np.array(traj.k2))


def test_default_for_the_two_link_arm_excites_all_nine_parameters():
    from adaptive_control.robots import load
    rk = load('reyes_kelly')                   # continuous joints, no velocity limit
    traj = Trajectory.default_for(rk)
    assert traj.q0 == (0.0, 0.0)
    np.testing.assert_allclose(traj.k2, [math.pi / 2, math.pi / 2])
    assert _excitation(rk, traj) > 1e-3
    rk.limits = JointLimits(np.array([-1.0, 0.5]), np.array([2.0, 2.5]), np.array([3.0, 3.0]),
                            rk.limits.effort)
    traj = Trajectory.default_for(rk)
    np.testing.assert_allclose(traj.q0, [0.5, 1.5])
    assert np.all(traj.velocity_bound() <= 1.5 + 1e-12)
    assert _excitation(rk, traj) > 1e-3


def test_default_for_one_sided_limits_and_bad_limits():
    inf = math.inf
    model = Pendulums([-inf, 0.0, -inf], [inf, inf, 1.0], [0.0, inf, math.nan])
    traj = Trajectory.default_for(model)
    np.testing.assert_allclose(traj.q0, [0.0, math.pi, 1.0 - math.pi])
    np.testing.assert_allclose(traj.k2, [math.pi / 2] * 3)      # no velocity limit applies
    for lower, upper, bad in (([0.0, 1.0, 0.0], [1.0, 1.0, 1.0], "'j2'"),
                              ([0.0, 0.0, 2.0], [1.0, 1.0, 1.0], "'j3'"),
                              ([0.0, math.nan, 0.0], [1.0, 1.0, 1.0], "'j2'")):
        with pytest.raises(ValueError, match=bad):
            Trajectory.default_for(Pendulums(lower, upper, [1.0] * 3))
    with pytest.raises(ValueError, match='position_fraction'):
        Trajectory.default_for(model, position_fraction=1.5)
    with pytest.raises(ValueError, match='k_e'):
        Trajectory.default_for(model, k_e=0.0)
