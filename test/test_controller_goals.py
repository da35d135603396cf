"""Trajectory goals on the real controller node: its lifecycle, and ``header.stamp`` in ROS time.

As joint_trajectory_controller: a goal (FollowJointTrajectory) sent while the controller is not
active is rejected, a topic trajectory refused (here with a log line saying why); a goal
running when the controller is deactivated is aborted (``INVALID_GOAL``). A non-zero
``header.stamp`` is the ROS time of the start (the clock of the joint states' stamps), placed
on the controller's time through the stamp of its activation; a trajectory that ended before
now is refused (``OLD_HEADER_TIMESTAMP``). The test is the lock-step plant (``LockStep`` of
test_nodes_drive: JointState out, torque in) and the client (a real rclpy ActionClient).
"""
from __future__ import annotations

import numpy as np
import pytest

from adaptive_control.testing import harness
from adaptive_control.timebase import NS_PER_S
from test_nodes_drive import EPOCH_S, LockStep, _config, _lifecycle_state, _transition

pytestmark = [pytest.mark.ros]

FollowJointTrajectory = pytest.importorskip(
    'control_msgs.action', reason='control_msgs not built (tools/build_interfaces.sh)'
).FollowJointTrajectory

ACTION = '/adaptive_controller/follow_joint_trajectory'
TOPIC = '/adaptive_controller/joint_trajectory'
Q_HOLD = [0.2, -0.3]


def _trajectory(target, t_end, stamp_ns=0):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=['joint1', 'joint2'], points=[JointTrajectoryPoint(
        positions=list(target), time_from_start=Duration(sec=int(t_end),
                                                         nanosec=int(t_end % 1 * 1e9)))])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS_PER_S)
    return msg


def _goal(target, t_end, stamp_ns=0):
    g = FollowJointTrajectory.Goal()
    g.trajectory = _trajectory(target, t_end, stamp_ns)
    return g


class Client:
    """The action client and the topic publisher of the test."""

    def __init__(self, node):
        from rclpy.action import ActionClient
        from trajectory_msgs.msg import JointTrajectory
        self.node = node
        self.action = ActionClient(node, FollowJointTrajectory, ACTION)
        self.pub = node.create_publisher(JointTrajectory, TOPIC, 10)
        assert harness.spin_until(node, lambda: self.action.server_is_ready()
                                  and self.pub.get_subscription_count() > 0, 30)

    def send(self, g):
        fut = self.action.send_goal_async(g)
        assert harness.spin_until(self.node, fut.done, 10)
        return fut.result()

    def result(self, handle, timeout=15):
        fut = handle.get_result_async()
        assert harness.spin_until(self.node, fut.done, timeout)
        return fut.result()


def _hold(ls, cfg, ns0, k0, k1):
    """Answer the states ``k0 .. k1 - 1`` (stamps ``ns0 + k * period``) at ``Q_HOLD``."""
    for k in range(k0, k1):
        ls.answer(cfg.joint_names, Q_HOLD, [0.0, 0.0], [], ns0 + k * cfg.period_ns)


def test_goals_while_inactive_are_refused_and_deactivate_aborts(launch, ros_node):
    from action_msgs.msg import GoalStatus
    from lifecycle_msgs.msg import Transition

    cfg = _config(reference='trajectory')
    ls = LockStep(ros_node, launch, 'autostart:=false', 'reference:=trajectory')
    client = Client(ros_node)
    # unconfigured, then inactive: the goal is rejected, the topic trajectory refused
    assert _lifecycle_state(ros_node) == 'unconfigured'
    assert not client.send(_goal([0.3, 0.1], 0.5)).accepted
    assert _transition(ros_node, Transition.TRANSITION_CONFIGURE)
    assert not client.send(_goal([0.3, 0.1], 0.5)).accepted
    client.pub.publish(_trajectory([0.3, 0.1], 0.5))
    assert ls.proc.wait_for_output('trajectory on ~/joint_trajectory refused', 10), \
        ls.proc.output()
    out = ls.proc.output()
    assert out.count('refused: the controller is not active') == 3, out
    assert 'trajectory on ~/joint_trajectory refused: the controller is not active' in out
    assert 'lifecycle state unconfigured' in out and 'lifecycle state inactive' in out
    # active: taken after the first state; then a deactivation aborts the running goal
    assert _transition(ros_node, Transition.TRANSITION_ACTIVATE)
    ns0 = EPOCH_S * NS_PER_S
    _hold(ls, cfg, ns0, 0, 3)
    h = client.send(_goal([0.3, 0.1], 5.0))
    assert h.accepted, ls.proc.output()
    _hold(ls, cfg, ns0, 3, 50)
    assert _transition(ros_node, Transition.TRANSITION_DEACTIVATE)
    r = client.result(h)
    assert r.status == GoalStatus.STATUS_ABORTED
    assert r.result.error_code == FollowJointTrajectory.Result.INVALID_GOAL
    assert 'deactivated' in r.result.error_string
    assert not client.send(_goal([0.3, 0.1], 0.5)).accepted
    ls.stop()


def test_a_goal_stamp_is_ros_time_from_the_activation(launch, ros_node):
    """A goal stamped 0.3 s of ROS time after the activation starts at 0.3 s; an old one not.

    The stamps of the states are ROS time (from 1.7e9 s); a trajectory whose end is past is
    refused.
    """
    cfg = _config(reference='trajectory')
    ls = LockStep(ros_node, launch, 'reference:=trajectory')
    client = Client(ros_node)
    ns0 = EPOCH_S * NS_PER_S + 123_456_789      # the activation's state
    _hold(ls, cfg, ns0, 0, 100)                 # the controller's time is 0.099 s now
    start_ns = ns0 + 300 * cfg.period_ns        # ROS time of the start: controller time 0.3 s
    assert client.send(_goal([0.3, 0.1], 0.2, stamp_ns=start_ns)).accepted, ls.proc.output()
    _hold(ls, cfg, ns0, 100, 600)
    assert harness.spin_until(ros_node, lambda: len(ls.refs) >= 600, 10)
    refs = np.array([list(r.position) for r in ls.refs[:600]])
    assert (refs[:301] == Q_HOLD).all()                 # held until 0.3 s (its stamp)
    assert not (refs[301:500] == Q_HOLD).all(axis=1).any()   # moving from 0.3 s on
    np.testing.assert_allclose(refs[500:], np.tile([0.3, 0.1], (100, 1)), atol=1e-12)
    # ended 0.1 s ago (0.2 s + 0.3 s of a stamp 0.7 s in the past): refused
    old_ns = ns0 + 599 * cfg.period_ns - 700 * cfg.period_ns
    assert not client.send(_goal([0.0, 0.0], 0.3, stamp_ns=old_ns)).accepted
    client.pub.publish(_trajectory([0.0, 0.0], 0.3, stamp_ns=old_ns))
    assert ls.proc.wait_for_output('trajectory on ~/joint_trajectory refused', 10)
    _hold(ls, cfg, ns0, 600, 610)
    assert harness.spin_until(ros_node, lambda: len(ls.refs) >= 610, 10)
    np.testing.assert_allclose(list(ls.refs[609].position), [0.3, 0.1], atol=1e-12)
    out = ls.stop()
    assert out.count('ends at') == 2 and 'of ROS time is' in out, out


def test_goals_are_refused_while_the_states_have_stopped_or_ended(launch, ros_node):
    """No goal is taken while no state comes: the watchdog STALE, or the stream ended.

    A goal accepted then would never be followed, nor ended (no state drives it). Lock-step
    (``watchdog.lockstep_timeout`` 0.3 s): the states stop -> the goal is refused; they resume
    -> a goal is taken; the state publisher leaves the graph (the plant's end of run) -> that
    goal is aborted, and the next one refused.
    """
    from action_msgs.msg import GoalStatus
    cfg = _config(reference='trajectory')
    ls = LockStep(ros_node, launch, 'reference:=trajectory', 'watchdog.lockstep_timeout:=0.3')
    client = Client(ros_node)
    ns0 = EPOCH_S * NS_PER_S
    _hold(ls, cfg, ns0, 0, 50)
    assert ls.proc.wait_for_output('watchdog: no valid joint state', 20), ls.proc.output()
    assert not client.send(_goal([0.3, 0.1], 0.5)).accepted
    assert ls.proc.wait_for_output('refused: the joint states stopped (watchdog STALE)', 10), \
        ls.proc.output()
    _hold(ls, cfg, ns0, 50, 60)                      # they resume: taken again
    h = client.send(_goal([0.3, 0.1], 5.0))
    assert h.accepted, ls.proc.output()
    _hold(ls, cfg, ns0, 60, 70)
    ros_node.destroy_publisher(ls.pub)               # the end of the run
    r = client.result(h, timeout=30)
    assert r.status == GoalStatus.STATUS_ABORTED
    assert 'joint states stopped' in r.result.error_string, r.result.error_string
    assert ls.proc.wait_for_output('joint states ended', 10), ls.proc.output()
    assert not client.send(_goal([0.3, 0.1], 0.5)).accepted
    assert ls.proc.wait_for_output('refused: the joint states ended', 10), ls.proc.output()
    ls.stop()
