"""Joint trajectory goals with ros2_controllers' joint_trajectory_controller (JTC) semantics.

Acceptance rules, the sampler's interpolation (linear / cubic / quintic, the spline option),
the start from the current state, joints as a subset in any order, replacement, hold after the
end, and the path / goal tolerances of FollowJointTrajectory.
"""
import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from adaptive_control import joint_trajectory as jt
from adaptive_control.joint_trajectory import (ActiveTrajectory, JointTrajectory, Tolerances,
                                               TrajectoryRejected, spline_velocities, validate)
from adaptive_control.trajectory import Reference, Trajectory

NAMES = ('j1', 'j2', 'j3')
LOWER = np.array([-2.0, -2.0, -3.0])
UPPER = np.array([2.0, 2.0, 0.0])
STATE = (np.array([0.1, -0.2, -0.5]), np.array([0.3, 0.0, -0.1]), np.array([0.0, 1.0, 0.0]))
EPS = 1e-7
P = jt.TrajectoryPoint


def start(traj, now=0.0, state=STATE, **kw):
    return ActiveTrajectory.start(traj, NAMES, now, state, lower=LOWER, upper=UPPER, **kw)


def quintic_goal():
    return JointTrajectory(NAMES, [
        P(1.0, [0.5, 0.2, -1.0], [0.4, -0.1, 0.0], [0.5, 0.0, -1.0]),
        P(1.7, [0.9, 0.0, -1.2], [0.2, -0.3, 0.1], [-1.0, 0.5, 0.0]),
        P(3.0, [1.0, -0.5, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
    ])


def cubic_goal():
    return JointTrajectory(NAMES, [
        P(0.8, [0.5, 0.2, -1.0], [0.4, -0.1, 0.0]),
        P(1.5, [0.9, 0.0, -1.2], [0.2, -0.3, 0.1]),
        P(2.5, [1.0, -0.5, -1.0], [0.0, 0.0, 0.0]),
    ])


def positions_goal():
    return JointTrajectory(NAMES, [
        P(1.0, [0.5, 0.2, -1.0]), P(1.5, [0.9, 0.0, -1.2]), P(2.5, [1.0, -0.5, -1.0]),
    ])


def around(a, t):
    """Sample just before and just after time t."""
    return a.evaluate(t - EPS), a.evaluate(t + EPS)


# --- interpolation --------------------------------------------------------------------------

def test_quintic_passes_through_the_points_with_their_velocities_and_accelerations():
    g = quintic_goal()
    a = start(g)
    for p in g.points:
        r = a.evaluate(p.time_from_start)
        np.testing.assert_allclose(r.q_d, p.positions, atol=1e-12)
        np.testing.assert_allclose(r.q_d_dot, p.velocities, atol=1e-12)
        np.testing.assert_allclose(r.q_d_ddot, p.accelerations, atol=1e-10)


def test_quintic_is_continuous_up_to_acceleration_at_every_knot():
    a = start(quintic_goal())
    for t in (1.0, 1.7):
        lo, hi = around(a, t)
        for x, y, tol in zip(lo, hi, (1e-6, 1e-5, 1e-4)):
            np.testing.assert_allclose(x, y, atol=tol)


def test_derivatives_are_those_of_the_position():
    for goal in (quintic_goal(), cubic_goal(), positions_goal()):
        a = start(goal)
        h = 1e-6
        for t in np.linspace(0.05, 2.45, 23):
            r, rp, rm = a.evaluate(t), a.evaluate(t + h), a.evaluate(t - h)
            np.testing.assert_allclose(r.q_d_dot, (rp.q_d - rm.q_d) / (2 * h), atol=1e-5)
            np.testing.assert_allclose(r.q_d_ddot, (rp.q_d_dot - rm.q_d_dot) / (2 * h),
                                       atol=1e-4)


def test_cubic_passes_through_the_points_with_their_velocities_continuously():
    g = cubic_goal()
    a = start(g)
    for p in g.points:
        r = a.evaluate(p.time_from_start)
        np.testing.assert_allclose(r.q_d, p.positions, atol=1e-12)
        np.testing.assert_allclose(r.q_d_dot, p.velocities, atol=1e-12)
    for t in (0.8, 1.5):
        lo, hi = around(a, t)
        np.testing.assert_allclose(lo.q_d, hi.q_d, atol=1e-6)
        np.testing.assert_allclose(lo.q_d_dot, hi.q_d_dot, atol=1e-5)


def test_positions_only_is_linear_as_in_jtc():
    g = positions_goal()
    a = start(g)
    pts = [(0.0, STATE[0])] + [(p.time_from_start, np.array(p.positions)) for p in g.points]
    for (t0, q0), (t1, q1) in zip(pts, pts[1:]):
        slope = (q1 - q0) / (t1 - t0)
        for t in np.linspace(t0, t1, 5)[1:-1]:
            r = a.evaluate(t)
            np.testing.assert_allclose(r.q_d, q0 + slope * (t - t0), atol=1e-12)
            np.testing.assert_allclose(r.q_d_dot, slope, atol=1e-12)
            np.testing.assert_array_equal(r.q_d_ddot, 0.0)
        np.testing.assert_allclose(a.evaluate(t1).q_d, q1, atol=1e-12)


def test_positions_only_spline_is_c2_and_continuous_in_velocity_at_the_start():
    g = positions_goal()
    a = start(g, positions_only='spline')
    r0 = a.evaluate(0.0)
    np.testing.assert_allclose(r0.q_d, STATE[0], atol=1e-12)
    np.testing.assert_allclose(r0.q_d_dot, STATE[1], atol=1e-12)
    for t in (1.0, 1.5):
        lo, hi = around(a, t)
        np.testing.assert_allclose(lo.q_d_dot, hi.q_d_dot, atol=1e-5)
        np.testing.assert_allclose(lo.q_d_ddot, hi.q_d_ddot, atol=1e-4)
    end = a.evaluate(2.5)
    np.testing.assert_allclose(end.q_d, g.points[-1].positions, atol=1e-12)
    np.testing.assert_allclose(end.q_d_dot, 0.0, atol=1e-12)


def test_spline_velocities_are_scipys_clamped_spline():
    t = np.array([0.0, 0.4, 1.0, 1.3, 2.5])
    q = np.array([[0.0, 1.0], [0.3, 0.5], [-0.2, 0.7], [0.1, 0.0], [0.4, -0.3]])
    v0 = np.array([0.5, -1.0])
    ref = CubicSpline(t, q, bc_type=((1, v0), (1, np.zeros(2))))
    np.testing.assert_allclose(spline_velocities(t, q, v0), ref(t, 1), atol=1e-12)


# --- the start, the end, the joints ---------------------------------------------------------

@pytest.mark.parametrize('goal', [quintic_goal, cubic_goal, positions_goal])
def test_from_a_far_posture_the_first_sample_is_the_current_state(goal):
    far = (np.array([-1.5, 1.8, -2.9]), np.array([0.2, -0.4, 0.0]), np.array([1.0, 0.0, 0.0]))
    a = start(goal(), now=5.0, state=far)
    r = a.evaluate(5.0)
    np.testing.assert_allclose(r.q_d, far[0], atol=1e-12)
    if goal is not positions_goal:  # the degree the first point gives: linear has its slope
        np.testing.assert_allclose(r.q_d_dot, far[1], atol=1e-12)
    if goal is quintic_goal:
        np.testing.assert_allclose(r.q_d_ddot, far[2], atol=1e-12)
    # and no jump a period later
    np.testing.assert_allclose(a.evaluate(5.001).q_d, far[0], atol=0.01)


def test_times_are_relative_to_receipt_when_the_stamp_is_zero():
    g = cubic_goal()
    a = start(g, now=100.0)
    np.testing.assert_allclose(a.evaluate(100.8).q_d, g.points[0].positions, atol=1e-12)
    assert a.start_time == 100.0 and a.end_time == 102.5


def test_a_first_point_at_time_zero_is_a_step_as_in_jtc():
    g = JointTrajectory(NAMES, [P(0.0, [0.5, 0.2, -1.0], [0, 0, 0]),
                                P(1.0, [0.6, 0.2, -1.0], [0, 0, 0])])
    with np.errstate(all='raise'):  # no zero-length segment to it
        a = start(g, now=2.0)
    for t in (1.9, 2.0):
        np.testing.assert_allclose(a.evaluate(t).q_d, [0.5, 0.2, -1.0], atol=1e-12)
    # then the cubic to point 1 (rest to rest: 1.5 times the mean velocity half-way)
    np.testing.assert_allclose(a.evaluate(2.5).q_d_dot, [0.15, 0.0, 0.0], atol=1e-12)


def test_a_segment_takes_the_degree_both_its_ends_allow():
    g = JointTrajectory(NAMES, [P(1.0, [0.5, 0.2, -1.0], [0.1, 0.0, 0.0]),
                                P(2.0, [0.7, 0.2, -1.0]),
                                P(3.0, [0.8, 0.2, -1.0], [0.0, 0.0, 0.0])])
    a = start(g)
    for t in (1.3, 2.6):  # linear: a point without velocities at one end
        np.testing.assert_array_equal(a.evaluate(t).q_d_ddot, 0.0)
    np.testing.assert_allclose(a.evaluate(1.5).q_d_dot, [0.2, 0.0, 0.0], atol=1e-12)
    r = a.evaluate(0.5)  # cubic from the start state (it has velocities) to point 0
    assert np.any(r.q_d_ddot != 0.0)


def test_after_the_last_point_its_position_is_held_at_rest():
    g = positions_goal()
    a = start(g)
    for t in (2.5, 2.5 + 1e-9, 3.0, 1e6):
        r = a.evaluate(t)
        np.testing.assert_allclose(r.q_d, g.points[-1].positions, atol=1e-12)
        np.testing.assert_array_equal(r.q_d_dot, 0.0)
        np.testing.assert_array_equal(r.q_d_ddot, 0.0)
    np.testing.assert_array_equal(a.goal, g.points[-1].positions)


def test_a_hold_holds():
    a = ActiveTrajectory.hold([0.1, 0.2, 0.3], 4.0)
    for t in (0.0, 4.0, 9.0):
        r = a.evaluate(t)
        np.testing.assert_array_equal(r.q_d, [0.1, 0.2, 0.3])
        np.testing.assert_array_equal(r.q_d_dot, 0.0)
    assert a.is_hold


def test_joints_of_a_subset_in_another_order_go_to_their_own_columns():
    g = JointTrajectory(('j3', 'j1'), [P(1.0, [-1.0, 0.5], [0.0, 0.2]),
                                       P(2.0, [-1.5, 0.7], [0.0, 0.0])])
    a = start(g)
    r = a.evaluate(1.0)
    np.testing.assert_allclose(r.q_d, [0.5, STATE[0][1], -1.0], atol=1e-12)
    np.testing.assert_allclose(r.q_d_dot, [0.2, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(a.evaluate(2.0).q_d, [0.7, STATE[0][1], -1.5], atol=1e-12)


def test_an_omitted_joint_holds_its_start_posture():
    g = JointTrajectory(('j1',), [P(1.0, [0.5], [0.0]), P(2.0, [0.8], [0.0])])
    a = start(g)
    # j2 starts with velocity 0 and acceleration 1 (STATE) and is brought to rest at its
    # posture at the start by the first point, then held there
    for t in (1.0, 1.5, 2.0, 5.0):
        r = a.evaluate(t)
        assert r.q_d[1] == pytest.approx(STATE[0][1], abs=1e-12)
        assert r.q_d_dot[1] == pytest.approx(0.0, abs=1e-12)
        assert r.q_d[2] == pytest.approx(STATE[0][2], abs=1e-12)


def test_from_msg_reads_a_real_trajectory_message():
    from builtin_interfaces.msg import Duration, Time
    from trajectory_msgs.msg import JointTrajectory as Msg, JointTrajectoryPoint
    msg = Msg(joint_names=['j2', 'j1'])
    msg.header.stamp = Time(sec=3, nanosec=500_000_000)
    msg.points = [JointTrajectoryPoint(positions=[0.1, 0.2], velocities=[0.0, 0.0],
                                       time_from_start=Duration(sec=1, nanosec=250_000_000))]
    g = JointTrajectory.from_msg(msg)
    assert g.joint_names == ('j2', 'j1')
    assert g.start_time == pytest.approx(3.5)
    assert g.points[0].time_from_start == pytest.approx(1.25)
    assert g.points[0].positions == (0.1, 0.2) and g.points[0].accelerations == ()


def test_out_is_written_in_place_with_the_same_numbers():
    a = start(quintic_goal())
    out = Reference(np.zeros(3), np.zeros(3), np.zeros(3))
    ids = [id(x) for x in out]
    for t in (-1.0, 0.3, 1.2, 2.9, 4.0):
        got = a.evaluate(t, out)
        assert [id(x) for x in got] == ids
        for x, y in zip(got, a.evaluate(t)):
            np.testing.assert_array_equal(x, y)


# --- replacement ----------------------------------------------------------------------------

def test_a_later_start_follows_the_old_trajectory_until_then():
    old = start(cubic_goal())
    new_goal = JointTrajectory(NAMES, [P(1.0, [0.0, 0.0, -0.5], [0.0, 0.0, 0.0])],
                               start_time=1.2)
    new = ActiveTrajectory.start(new_goal, NAMES, 0.5, state=None, active=old)
    for t in (0.5, 0.9, 1.2 - 1e-9):
        for x, y in zip(new.evaluate(t), old.evaluate(t)):
            np.testing.assert_array_equal(x, y)
    lo, hi = around(new, 1.2)
    np.testing.assert_allclose(lo.q_d, hi.q_d, atol=1e-6)
    np.testing.assert_allclose(lo.q_d_dot, hi.q_d_dot, atol=1e-5)
    np.testing.assert_allclose(new.evaluate(2.2).q_d, [0.0, 0.0, -0.5], atol=1e-12)
    assert new.start_time == 1.2


def test_a_later_start_follows_any_reference_until_then():
    sine = Trajectory(k1=[0.1] * 3, k2=[0.2] * 3, w=[1.0, 2.0, 3.0], k_e=[2.0] * 3)
    g = JointTrajectory(NAMES, [P(1.0, [0.0, 0.0, -0.5], [0.0] * 3, [0.0] * 3)],
                        start_time=2.0)
    a = ActiveTrajectory.start(g, NAMES, 1.0, None, sine)
    out = Reference(np.zeros(3), np.zeros(3), np.zeros(3))
    for t in (1.0, 1.5, 2.0 - 1e-9):
        for x, y, z in zip(a.evaluate(t), a.evaluate(t, out), sine.evaluate(t)):
            np.testing.assert_array_equal(x, z)
            np.testing.assert_array_equal(y, z)
    for x, y in zip(a.evaluate(2.0), sine.evaluate(2.0)):  # q_d to q_d_ddot continuous
        np.testing.assert_allclose(x, y, atol=1e-12)


def test_a_later_start_without_an_active_trajectory_holds_the_state_until_then():
    g = JointTrajectory(NAMES, [P(1.0, [0.0, 0.0, -0.5])], start_time=3.0)
    a = start(g, now=1.0)
    np.testing.assert_array_equal(a.evaluate(2.0).q_d, STATE[0])
    np.testing.assert_array_equal(a.evaluate(2.0).q_d_dot, 0.0)
    np.testing.assert_allclose(a.evaluate(4.0).q_d, [0.0, 0.0, -0.5], atol=1e-12)


def test_a_start_now_replaces_from_the_state_the_caller_passes():
    old = start(cubic_goal())
    desired = old.evaluate(1.1)
    new = ActiveTrajectory.start(positions_goal(), NAMES, 1.1, desired, old)
    np.testing.assert_allclose(new.evaluate(1.1).q_d, desired.q_d, atol=1e-12)
    # without a state: the active trajectory's desired state at now
    same = ActiveTrajectory.start(positions_goal(), NAMES, 1.1, None, old)
    np.testing.assert_allclose(same.evaluate(1.1).q_d, desired.q_d, atol=1e-12)


def test_points_already_past_are_dropped():
    g = JointTrajectory(NAMES, [P(1.0, [0.5, 0.2, -1.0]), P(3.0, [1.0, -0.5, -1.0])],
                        start_time=10.0)
    a = start(g, now=11.5)  # point 0 (at 11 s) is past: go from the state to point 1
    np.testing.assert_allclose(a.evaluate(11.5).q_d, STATE[0], atol=1e-12)
    slope = (np.array([1.0, -0.5, -1.0]) - STATE[0]) / 1.5
    np.testing.assert_allclose(a.evaluate(12.0).q_d_dot, slope, atol=1e-12)


def test_a_goal_whose_points_are_all_past_is_refused_and_changes_nothing():
    g = JointTrajectory(NAMES, [P(1.0, [0.5, 0.2, -1.0])], start_time=10.0)
    with pytest.raises(TrajectoryRejected) as e:
        start(g, now=12.0)
    assert e.value.code == jt.OLD_HEADER_TIMESTAMP
    assert 'before now' in e.value.reason


# --- acceptance -----------------------------------------------------------------------------

def ok_point(**kw):
    d = dict(time_from_start=1.0, positions=[0.1, 0.2, -0.3])
    d.update(kw)
    return P(**d)


@pytest.mark.parametrize('goal, kw, code, words', [
    (JointTrajectory((), [ok_point()]), {}, jt.INVALID_JOINTS, 'no joints'),
    (JointTrajectory(('j1', 'j2', 'j4'), [ok_point()]), {}, jt.INVALID_JOINTS, "'j4'"),
    (JointTrajectory(('j1', 'j2', 'j1'), [ok_point()]), {}, jt.INVALID_JOINTS, 'more than once'),
    (JointTrajectory(('j1',), [P(1.0, [0.1])]), {'allow_partial_joints': False},
     jt.INVALID_JOINTS, 'missing: j2, j3'),
    (JointTrajectory(NAMES, []), {}, jt.INVALID_GOAL, 'no points'),
    (JointTrajectory(NAMES, [ok_point(positions=[0.1, 0.2])]), {}, jt.INVALID_GOAL,
     '2 positions for 3 joints'),
    (JointTrajectory(NAMES, [ok_point(velocities=[0.0])]), {}, jt.INVALID_GOAL,
     '1 velocities for 3 joints'),
    (JointTrajectory(NAMES, [ok_point(velocities=[0.0] * 3, accelerations=[0.0] * 2)]), {},
     jt.INVALID_GOAL, '2 accelerations'),
    (JointTrajectory(NAMES, [ok_point(accelerations=[0.0] * 3)]), {}, jt.INVALID_GOAL,
     'accelerations without velocities'),
    (JointTrajectory(NAMES, [ok_point(effort=[0.0] * 3)]), {}, jt.INVALID_GOAL, 'efforts'),
    (JointTrajectory(NAMES, [ok_point(positions=[0.1, math.nan, 0.0])]), {}, jt.INVALID_GOAL,
     'not finite'),
    (JointTrajectory(NAMES, [ok_point(velocities=[0.0, math.inf, 0.0]),
                             ok_point(time_from_start=2.0)]), {}, jt.INVALID_GOAL, 'not finite'),
    (JointTrajectory(NAMES, [ok_point(time_from_start=math.nan)]), {}, jt.INVALID_GOAL,
     'time_from_start is nan'),
    (JointTrajectory(NAMES, [ok_point(time_from_start=-0.1)]), {}, jt.INVALID_GOAL,
     'before the start'),
    (JointTrajectory(NAMES, [ok_point(), ok_point()]), {}, jt.INVALID_GOAL,
     'not strictly increasing'),
    (JointTrajectory(NAMES, [ok_point(), ok_point(time_from_start=0.5)]), {}, jt.INVALID_GOAL,
     'not strictly increasing'),
    (JointTrajectory(NAMES, [ok_point(velocities=[0.0, 0.1, 0.0])]), {}, jt.INVALID_GOAL,
     'not zero'),
    (JointTrajectory(NAMES, [ok_point(positions=[0.1, 2.5, -0.3])]), {}, jt.INVALID_GOAL,
     'joint j2 position 2.5 is beyond its limits'),
    (JointTrajectory(NAMES, [ok_point(positions=[0.1, 0.2, 0.3])]), {}, jt.INVALID_GOAL,
     'joint j3'),
    (JointTrajectory(NAMES, [ok_point()], start_time=3.0), {'now': 4.5},
     jt.OLD_HEADER_TIMESTAMP, 'before now'),
])
def test_each_rejection_rule(goal, kw, code, words):
    rej = validate(goal, NAMES, LOWER, UPPER, **kw)
    assert rej is not None and rej.code == code
    assert words in rej.reason, rej.reason
    with pytest.raises(TrajectoryRejected) as e:  # and start() refuses it the same way
        start(goal, now=kw.get('now', 0.0), **{k: v for k, v in kw.items() if k != 'now'})
    assert e.value.code == code


@pytest.mark.parametrize('goal, kw', [
    (JointTrajectory(NAMES, [ok_point(time_from_start=0.0)]), {}),  # JTC: point 0 may be at 0
    (JointTrajectory(('j2',), [P(1.0, [0.0])]), {}),
    (JointTrajectory(NAMES, [ok_point(velocities=[0.0, 0.1, 0.0])]),
     {'allow_nonzero_velocity_at_end': True}),
    (JointTrajectory(NAMES, [ok_point(positions=[2.0, -2.0, 0.0])]), {}),  # on the limits
    (JointTrajectory(NAMES, [ok_point()], start_time=3.0), {'now': 3.9}),
])
def test_what_is_accepted(goal, kw):
    assert validate(goal, NAMES, LOWER, UPPER, **kw) is None


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueError, match='positions_only'):
        start(cubic_goal(), positions_only='quadratic')
    with pytest.raises(ValueError, match='state q'):
        start(cubic_goal(), state=([0.0, math.nan, 0.0],))
    with pytest.raises(ValueError, match='lower limits'):
        validate(cubic_goal(), NAMES, [0.0], None)


# --- tolerances -----------------------------------------------------------------------------

def test_goal_tolerances_resolve_over_the_defaults_as_jointtolerance_says():
    d = Tolerances.default(3, path_position=0.1, goal_position=[0.01, 0.02, 0.03],
                           goal_time=0.5)
    t = d.for_goal(NAMES, path_tolerance=[('j2', 0.3, 0.0, -1.0), ('j3', -1.0, 2.0, 0.0)],
                   goal_tolerance=[('j1', 0.0, -1.0, 0.4)], goal_time_tolerance=-1.0)
    np.testing.assert_array_equal(t.path.position, [0.1, 0.3, 0.0])
    np.testing.assert_array_equal(t.path.velocity, [0.0, 0.0, 2.0])
    np.testing.assert_array_equal(t.goal.position, [0.01, 0.02, 0.03])
    np.testing.assert_array_equal(t.goal.velocity, [0.0, 0.01, 0.01])
    np.testing.assert_array_equal(t.goal.acceleration, [0.4, 0.0, 0.0])
    assert t.goal_time == 0.0
    assert d.for_goal(NAMES).goal_time == 0.5
    np.testing.assert_array_equal(d.path.position, 0.1)  # the defaults are not changed


@pytest.mark.parametrize('kw, words', [
    ({'path_tolerance': [('j9', 0.1, 0.0, 0.0)]}, "unknown joint 'j9'"),
    ({'goal_tolerance': [('j1', -2.0, 0.0, 0.0)]}, 'goal_tolerance position of joint j1'),
    ({'path_tolerance': [('j1', 0.0, math.nan, 0.0)]}, 'velocity of joint j1 is nan'),
    ({'goal_time_tolerance': -0.5}, 'goal_time_tolerance is -0.5'),
])
def test_illegal_goal_tolerances_refuse_the_goal(kw, words):
    with pytest.raises(TrajectoryRejected) as e:
        Tolerances.default(3).for_goal(NAMES, **kw)
    assert e.value.code == jt.INVALID_GOAL and words in e.value.reason


def test_joint_tolerance_messages_are_read_by_field():
    from control_msgs.msg import JointTolerance  # built into the venv (test_interfaces.py)
    t = Tolerances.default(3).for_goal(NAMES, path_tolerance=[
        JointTolerance(name='j3', position=0.2, velocity=0.5, acceleration=0.0)])
    np.testing.assert_array_equal(t.path.position, [0.0, 0.0, 0.2])
    np.testing.assert_array_equal(t.path.velocity, [0.0, 0.0, 0.5])


def test_path_check_bounds_the_error_where_a_bound_is_set():
    t = Tolerances.default(3, path_position=[0.1, 0.0, 0.1])
    desired = (np.zeros(3), np.zeros(3), np.zeros(3))
    assert t.check_path(desired, (np.array([0.09, 5.0, -0.1]),)) is None  # j2 unchecked
    why = t.check_path(desired, (np.array([0.0, 0.0, 0.11]),))
    assert 'joint 2 position' in why
    assert t.check_path(desired, (np.array([math.nan, 0.0, 0.0]),)) is not None
    v = Tolerances.default(3).for_goal(NAMES, path_tolerance=[('j1', 0.0, 0.2, 0.0)])
    assert v.check_path(desired, (np.zeros(3), np.array([0.3, 0.0, 0.0]))) is not None
    assert v.check_path(desired, (np.zeros(3),)) is None  # no measured velocity: unchecked
    assert v.check_path(desired, (np.zeros(3), None, None)) is None


def test_outcome_path_then_goal_then_goal_time():
    t = Tolerances.default(3, path_position=0.1, goal_position=0.01, goal_time=0.5)
    d = (np.zeros(3), np.zeros(3))
    near, far = (np.full(3, 0.005), np.zeros(3)), (np.full(3, 0.05), np.zeros(3))
    worse = (np.full(3, 0.2), np.zeros(3))
    assert t.outcome(1.0, 2.0, d, far) is None
    assert t.outcome(1.0, 2.0, d, worse).code == jt.PATH_TOLERANCE_VIOLATED
    assert t.outcome(2.0, 2.0, d, near).code == jt.SUCCESSFUL
    assert t.outcome(2.4, 2.0, d, far) is None          # still within goal_time
    late = t.outcome(2.6, 2.0, d, far)
    assert late.code == jt.GOAL_TOLERANCE_VIOLATED and 'goal_time_tolerance 0.5' in late.reason
    moving = (np.zeros(3), np.full(3, 0.02))             # stopped_velocity_tolerance 0.01
    assert t.outcome(2.0, 2.0, d, moving) is None
    forever = Tolerances.default(3, goal_position=0.01)  # goal_time 0: wait as long as it takes
    assert forever.outcome(1e6, 2.0, d, far) is None
