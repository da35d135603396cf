"""TrajectoryServer: ~/joint_trajectory and ~/follow_joint_trajectory on a real rclpy node.

A real node carries the server, a second node in the same process a real ActionClient and a
publisher; a timer on the server's node stands in for the control loop (it samples the
reference and reports a measured state: the reference plus an offset the test sets).
"""
import time

import numpy as np
import pytest

from adaptive_control import joint_trajectory as jt
from adaptive_control.joint_trajectory import ActiveTrajectory
from adaptive_control.testing import harness

pytestmark = pytest.mark.ros

FollowJointTrajectory = pytest.importorskip(
    'control_msgs.action', reason='control_msgs not built (tools/build_interfaces.sh)'
).FollowJointTrajectory

NAMES = ['j1', 'j2', 'j3']
LOWER = np.array([-2.0, -2.0, -2.0])
UPPER = np.array([2.0, 2.0, 2.0])
Q0 = np.array([0.1, -0.2, 0.3])


class Loop:
    """The control loop's side: the reference followed, sampled every 5 ms."""

    def __init__(self, node, **kw):
        from adaptive_control.nodes.trajectory_server import TrajectoryServer
        self.t0 = time.monotonic()
        self.active = ActiveTrajectory.hold(Q0, 0.0)
        self.offset = np.zeros(3)
        self.server = TrajectoryServer(node, NAMES, LOWER, UPPER, now=self.now,
                                       get_active=lambda: self.active, set_active=self.set,
                                       **kw)
        self.timer = node.create_timer(0.005, self.step)

    def now(self):
        return 10.0 + time.monotonic() - self.t0

    def set(self, active):
        self.active = active

    def step(self):
        t = self.now()
        ref = self.active.evaluate(t)
        self.server.update(t, ref, ref.q_d + self.offset, ref.q_d_dot)


@pytest.fixture
def setup(ros_node):
    yield from _setup(ros_node)


@pytest.fixture
def setup_with(ros_node):
    """Return a factory: the setup of a server built with these keyword arguments."""
    gens = []

    def make(**kw):
        gens.append(_setup(ros_node, **kw))
        return next(gens[-1])

    yield make
    for g in gens:
        next(g, None)


def _setup(ros_node, **kw):
    import rclpy
    from rclpy.action import ActionClient
    from trajectory_msgs.msg import JointTrajectory
    loop = Loop(ros_node, **kw)
    client_node = rclpy.create_node('trajectory_client', context=ros_node.context)
    ros_node.executor.add_node(client_node)
    client = ActionClient(client_node, FollowJointTrajectory,
                          f'/{ros_node.get_name()}/follow_joint_trajectory')
    pub = client_node.create_publisher(JointTrajectory,
                                       f'/{ros_node.get_name()}/joint_trajectory', 10)
    assert harness.spin_until(ros_node, client.server_is_ready, 20)
    yield ros_node, loop, client, pub
    client.destroy()
    loop.server.destroy()
    ros_node.executor.remove_node(client_node)
    client_node.destroy_node()


def trajectory(points, names=NAMES, stamp_ns=0):
    """Build a trajectory_msgs/JointTrajectory of (time, positions[, velocities]) tuples."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=list(names))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    for p in points:
        t = p[0]
        pt = JointTrajectoryPoint(positions=list(p[1]),
                                  time_from_start=Duration(sec=int(t),
                                                           nanosec=int((t % 1) * 1e9)))
        if len(p) > 2:
            pt.velocities = list(p[2])
        msg.points.append(pt)
    return msg


def goal(points, names=NAMES, path=(), goal_tol=(), goal_time=0.0, stamp_ns=0):
    from control_msgs.msg import JointTolerance
    g = FollowJointTrajectory.Goal()
    g.trajectory = trajectory(points, names, stamp_ns)
    g.path_tolerance = [JointTolerance(name=n, position=p) for n, p in path]
    g.goal_tolerance = [JointTolerance(name=n, position=p) for n, p in goal_tol]
    g.goal_time_tolerance.sec = int(goal_time)
    g.goal_time_tolerance.nanosec = int((goal_time % 1) * 1e9)
    return g


def send(node, client, g, feedback=None):
    fut = client.send_goal_async(g, feedback_callback=feedback)
    assert harness.spin_until(node, fut.done, 10)
    return fut.result()


def result_of(node, handle, timeout=15):
    fut = handle.get_result_async()
    assert harness.spin_until(node, fut.done, timeout)
    return fut.result()


def test_a_topic_trajectory_becomes_the_reference(setup):
    node, loop, _, pub = setup
    end = [0.5, 0.0, -0.5]
    pub.publish(trajectory([(0.2, [0.3, -0.1, 0.0]), (0.4, end)]))
    assert harness.spin_until(node, lambda: np.allclose(loop.active.goal, end), 10)
    assert harness.spin_until(node, lambda: np.allclose(loop.active.evaluate(loop.now()).q_d,
                                                        end), 10)


def test_a_bad_topic_trajectory_is_refused_and_the_reference_kept(setup):
    node, loop, _, pub = setup
    before = loop.active
    pub.publish(trajectory([(0.2, [0.3, -0.1])], names=['j1', 'j9']))
    assert harness.spin_until(node, lambda: loop.server.rejections == 1, 10)
    assert loop.active is before


def test_a_goal_succeeds_within_its_goal_tolerance_with_feedback(setup):
    from action_msgs.msg import GoalStatus
    node, loop, client, _ = setup
    fb = []
    h = send(node, client, goal([(0.3, [0.4, 0.0, 0.0], [0.0] * 3)],
                                goal_tol=[(n, 0.01) for n in NAMES]),
             feedback=lambda m: fb.append(m.feedback))
    assert h.accepted
    r = result_of(node, h)
    assert r.status == GoalStatus.STATUS_SUCCEEDED
    assert r.result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
    assert fb and list(fb[-1].joint_names) == NAMES and len(fb[-1].desired.positions) == 3
    np.testing.assert_allclose(loop.active.evaluate(loop.now()).q_d, [0.4, 0.0, 0.0])


@pytest.mark.parametrize('g', [
    goal([(0.3, [2.5, 0.0, 0.0])]),                         # beyond a limit
    goal([(0.3, [0.4, 0.0])], names=['j1', 'jx']),           # unknown joint
    goal([(0.3, [0.4, 0.0, 0.0])], path=[('j1', -3.0)]),     # illegal tolerance
])
def test_an_invalid_goal_is_rejected(setup, g):
    node, loop, client, _ = setup
    before = loop.active
    h = send(node, client, g)
    assert not h.accepted
    assert loop.active is before and loop.server.rejections == 1


def test_a_path_tolerance_violation_aborts_and_holds(setup):
    from action_msgs.msg import GoalStatus
    node, loop, client, _ = setup
    loop.offset = np.array([0.0, 0.2, 0.0])
    h = send(node, client, goal([(2.0, [0.4, 0.0, 0.0])], path=[('j2', 0.1)]))
    assert h.accepted
    r = result_of(node, h)
    assert r.status == GoalStatus.STATUS_ABORTED
    assert r.result.error_code == jt.PATH_TOLERANCE_VIOLATED
    assert 'joint 1 position' in r.result.error_string
    assert loop.active.is_hold


def test_outside_the_goal_tolerance_after_goal_time_aborts(setup):
    from action_msgs.msg import GoalStatus
    node, loop, client, _ = setup
    loop.offset = np.array([0.05, 0.0, 0.0])
    h = send(node, client, goal([(0.2, [0.4, 0.0, 0.0])], goal_tol=[('j1', 0.01)],
                                goal_time=0.1))
    r = result_of(node, h)
    assert r.status == GoalStatus.STATUS_ABORTED
    assert r.result.error_code == jt.GOAL_TOLERANCE_VIOLATED


def test_cancel_holds_the_desired_position(setup):
    from action_msgs.msg import GoalStatus
    node, loop, client, _ = setup
    h = send(node, client, goal([(20.0, [1.5, 0.0, 0.0])]))
    harness.spin_for(node, 0.3)
    fut = h.cancel_goal_async()
    assert harness.spin_until(node, fut.done, 10)
    r = result_of(node, h)
    assert r.status == GoalStatus.STATUS_CANCELED
    assert loop.active.is_hold
    q = loop.active.goal
    assert Q0[0] < q[0] < 1.5  # where it was on the way, not the goal


def test_a_new_goal_preempts_the_running_one(setup):
    from action_msgs.msg import GoalStatus
    node, loop, client, _ = setup
    first = send(node, client, goal([(20.0, [1.5, 0.0, 0.0])]))
    harness.spin_for(node, 0.1)
    second = send(node, client, goal([(0.3, [0.2, 0.0, 0.0])]))
    r1 = result_of(node, first)
    assert r1.status == GoalStatus.STATUS_ABORTED
    assert r1.result.error_code == jt.INVALID_GOAL and 'preempted' in r1.result.error_string
    r2 = result_of(node, second)
    assert r2.status == GoalStatus.STATUS_SUCCEEDED


def test_a_goal_that_ends_before_its_execute_callback_keeps_its_result(setup):
    """A goal ended by the loop between acceptance and its execute callback reports that end.

    The loop's update runs right after acceptance, before rclpy calls execute: the result is
    the path tolerance violation, not 'preempted' (the race a loaded machine produces).
    """
    from action_msgs.msg import GoalStatus
    node, loop, client, _ = setup
    loop.offset = np.array([0.0, 0.2, 0.0])
    server = loop.server
    accepted = server._on_accepted

    def accept_then_step(handle):
        accepted(handle)
        loop.step()  # the control loop ends the goal before execute runs
        assert not server.goal_active

    server.action_server.register_handle_accepted_callback(accept_then_step)
    h = send(node, client, goal([(2.0, [0.4, 0.0, 0.0])], path=[('j2', 0.1)]))
    r = result_of(node, h)
    assert r.status == GoalStatus.STATUS_ABORTED
    assert r.result.error_code == jt.PATH_TOLERANCE_VIOLATED, r.result


# --- when goals are taken; header.stamp -------------------------------------------------------

def test_not_ready_rejects_goals_and_refuses_topic_trajectories(setup_with):
    """A node that cannot take goals (lifecycle inactive) says why; nothing changes."""
    why = ['the controller is not active (lifecycle state inactive)']
    node, loop, client, pub = setup_with(ready=lambda: why[0])
    before = loop.active
    h = send(node, client, goal([(0.3, [0.4, 0.0, 0.0])]))
    assert not h.accepted and loop.server.rejections == 1
    pub.publish(trajectory([(0.2, [0.3, -0.1, 0.0])]))
    assert harness.spin_until(node, lambda: loop.server.rejections == 2, 10)
    assert loop.active is before
    why[0] = None       # ready again: the same goal is taken
    h = send(node, client, goal([(0.3, [0.4, 0.0, 0.0])]))
    assert h.accepted and loop.active is not before


def test_abort_ends_the_running_goal_and_holds(setup):
    from action_msgs.msg import GoalStatus
    node, loop, client, _ = setup
    h = send(node, client, goal([(20.0, [1.5, 0.0, 0.0])]))
    harness.spin_for(node, 0.2)
    assert loop.server.abort('the controller was deactivated while the goal ran')
    r = result_of(node, h)
    assert r.status == GoalStatus.STATUS_ABORTED
    assert r.result.error_code == jt.INVALID_GOAL and 'deactivated' in r.result.error_string
    assert loop.active.is_hold and Q0[0] < loop.active.goal[0] < 1.5
    assert not loop.server.abort('again')        # nothing runs any more


#: ROS time (ns) of the controller's time 0 in the stamp tests (its activation)
ACTIVATION_NS = 1_700_000_000 * 1_000_000_000 + 123_456_789


def _ros_stamp(t: float) -> int:
    """Return the ROS time (ns) of the controller's time ``t`` (s)."""
    return ACTIVATION_NS + int(round(t * 1e9))


def test_a_stamp_is_ros_time_placed_through_the_activation(setup_with):
    """A stamp 0.5 s after now in ROS time starts the goal 0.5 s after now (JTC)."""
    node, loop, client, pub = setup_with(stamp_time=lambda ns: (ns - ACTIVATION_NS) * 1e-9)
    start = loop.now() + 0.5
    h = send(node, client, goal([(0.3, [0.4, 0.0, 0.0])], stamp_ns=_ros_stamp(start)))
    assert h.accepted
    # the old reference is followed until the start, the new one ends 0.3 s after it
    assert abs(loop.active.end_time - (start + 0.3)) < 1e-6
    np.testing.assert_allclose(loop.active.evaluate(start - 0.1).q_d, Q0)
    # a topic trajectory that started 0.1 s ago in ROS time: 0.1 s into it now
    t = loop.now()
    pub.publish(trajectory([(1.0, [0.2, 0.0, 0.0])], stamp_ns=_ros_stamp(t - 0.1)))
    assert harness.spin_until(node, lambda: np.allclose(loop.active.goal, [0.2, 0.0, 0.0]),
                              10)
    assert abs(loop.active.end_time - (t + 0.9)) < 1e-6


def test_a_stamp_whose_trajectory_ended_is_refused(setup_with):
    """The end (stamp + the last time_from_start) before now: OLD_HEADER_TIMESTAMP."""
    node, loop, client, pub = setup_with(stamp_time=lambda ns: (ns - ACTIVATION_NS) * 1e-9)
    before = loop.active
    old = _ros_stamp(loop.now() - 2.0)       # ended 1.7 s ago
    with pytest.raises(jt.TrajectoryRejected) as exc:
        loop.server._start(trajectory([(0.3, [0.4, 0.0, 0.0])], stamp_ns=old), loop.now())
    assert exc.value.code == jt.OLD_HEADER_TIMESTAMP
    assert 'ROS time' in exc.value.reason and 'header.stamp 1700000' in exc.value.reason
    h = send(node, client, goal([(0.3, [0.4, 0.0, 0.0])], stamp_ns=old))
    assert not h.accepted and loop.server.rejections == 1
    pub.publish(trajectory([(0.3, [0.4, 0.0, 0.0])], stamp_ns=old))
    assert harness.spin_until(node, lambda: loop.server.rejections == 2, 10)
    assert loop.active is before
