"""The controller on a ros2_control arm, end to end: FollowJointTrajectory through real nodes.

The graph of a ros2_control robot: ``sim_plant interface:=ros2_control`` stands in for
joint_state_broadcaster and an effort JointGroupEffortController (``/joint_states`` with every
joint plus a finger joint, in the hardware's order, stamped from an epoch of 1.7e9 s; effort
commands on ``/effort_controller/commands``), the Panda on MuJoCo in lock-step. The controller
(``reference:=trajectory``) has its ``joint_torques`` remapped onto the command topic. The test
is the client: a real rclpy ActionClient sends a 3-waypoint goal for the 7 Panda joints from
the posture it reads on ``/joint_states`` (header.stamp 0: start on receipt, as the
controller's clock counts from its activation).
"""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FollowJointTrajectory = pytest.importorskip(
    'control_msgs.action', reason='control_msgs not built (tools/build_interfaces.sh)'
).FollowJointTrajectory
pytest.importorskip('mujoco')

COMMANDS = '/effort_controller/commands'
ACTION = '/adaptive_controller/follow_joint_trajectory'
JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
#: the goal's waypoints: offsets from the start posture (rad) at times (s)
WAYPOINTS = ((0.5, (0.1, -0.1, 0.1, -0.1, 0.1, -0.1, 0.1)),
             (1.0, (0.2, -0.15, 0.15, -0.2, 0.15, -0.15, 0.2)),
             (1.5, (0.15, -0.1, 0.1, -0.15, 0.1, -0.1, 0.15)))
PATH_TOL = 0.1     # rad, every joint
GOAL_TOL = 0.01    # rad, every joint
GOAL_VEL_TOL = 0.05   # rad/s
GOAL_TIME_TOL = 1.0   # s after the last point


class Graph:
    """The controller and the stand-in plant, and the test's client side."""

    def __init__(self, launch, ros_node, applied_torque='effort', duration=60.0):
        from rclpy.action import ActionClient
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        self.node = ros_node
        self.states = harness.collect(ros_node, JointState, '/joint_states')
        self.torques = harness.collect(ros_node, Float64MultiArray, COMMANDS)
        # the controller first: its action server is up before the plant's first sample
        self.controller = launch(
            'controller', '--ros-args', '-r', f'joint_torques:={COMMANDS}',
            '-p', 'robot:=panda', '-p', 'reference:=trajectory',
            '-p', f'applied_torque:={applied_torque}', name='controller')
        self.client = ActionClient(ros_node, FollowJointTrajectory, ACTION)
        assert harness.spin_until(ros_node, self.client.server_is_ready, 60), \
            self.controller.output()
        effort = 'false' if applied_torque == 'commanded' else 'true'
        self.plant = launch(
            'sim_plant', '--ros-args', '-p', 'robot:=panda', '-p', 'engine:=mujoco',
            '-p', 'mode:=lockstep', '-p', 'interface:=ros2_control',
            '-p', f'duration:={duration}', '-p', f'ros2_control.publish_effort:={effort}',
            name='sim_plant')
        assert harness.spin_until(ros_node, lambda: len(self.states) > 0, 60), \
            self.plant.output()[-3000:]
        # and the controller has answered one: it takes goals from its first state on. The
        # plant starts once one reader of its states is matched, which may be this test's
        # while the controller's endpoint is still being matched (it then gets the state
        # again after lockstep_retry): a goal sent before that is refused, as it should be
        assert harness.spin_until(ros_node, lambda: len(self.torques) > 0, 60), \
            self.controller.output()[-3000:]

    def q(self, msg=None) -> np.ndarray:
        """Return the positions of the 7 arm joints (model order) of a JointState."""
        msg = msg or self.states[-1]
        pos = dict(zip(msg.name, msg.position))
        return np.array([pos[j] for j in JOINTS])

    def send(self, names, points, path_tol=PATH_TOL, goal_tol=GOAL_TOL):
        """Send a goal of ``points`` ((time, positions), in ``names`` order); return its handle."""
        from builtin_interfaces.msg import Duration
        from control_msgs.msg import JointTolerance
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        goal = FollowJointTrajectory.Goal()
        goal.trajectory = JointTrajectory(joint_names=list(names))   # header.stamp 0
        for t, q in points:
            sec, frac = divmod(t, 1.0)
            goal.trajectory.points.append(JointTrajectoryPoint(
                positions=[float(v) for v in q],
                time_from_start=Duration(sec=int(sec), nanosec=int(round(frac * 1e9)))))
        # the tolerances name the controller's joints (an unknown joint there is refused too)
        goal.path_tolerance = [JointTolerance(name=n, position=path_tol) for n in JOINTS]
        goal.goal_tolerance = [JointTolerance(name=n, position=goal_tol, velocity=GOAL_VEL_TOL)
                               for n in JOINTS]
        sec, frac = divmod(GOAL_TIME_TOL, 1.0)
        goal.goal_time_tolerance = Duration(sec=int(sec), nanosec=int(round(frac * 1e9)))
        self.feedback = []
        future = self.client.send_goal_async(goal,
                                             feedback_callback=self.feedback.append)
        assert harness.spin_until(self.node, future.done, 30), self.controller.output()
        return future.result()

    def result(self, handle, timeout=120.0):
        future = handle.get_result_async()
        assert harness.spin_until(self.node, future.done, timeout), \
            (len(self.states), self.controller.output()[-3000:])
        return future.result().result

    def assert_finite_torques(self):
        assert self.torques, 'no torque command seen'
        for m in self.torques:
            assert len(m.data) == 7 and all(math.isfinite(v) for v in m.data), m.data

    def stop(self):
        self.client.destroy()
        if self.plant.returncode is None:
            assert self.plant.stop(signal.SIGINT) == 0, self.plant.output()[-3000:]
        assert self.controller.stop(signal.SIGINT) == 0, self.controller.output()[-3000:]
        for p in (self.plant, self.controller):
            assert 'Traceback' not in p.output(), p.output()
        return self.controller.output()


def _goal_points(q0):
    return [(t, q0 + np.array(dq)) for t, dq in WAYPOINTS]


@pytest.mark.parametrize('applied_torque', ['effort', 'commanded'])
def test_follow_joint_trajectory_goal_succeeds(launch, ros_node, applied_torque):
    """A goal with an unknown joint is refused; then a 3-waypoint goal succeeds within tolerance.

    ``applied_torque:=commanded`` runs with a plant that publishes no effort.
    """
    from control_msgs.action import FollowJointTrajectory as Fjt
    g = Graph(launch, ros_node, applied_torque)
    q0 = g.q()
    points = _goal_points(q0)
    # bad input first: an unknown joint (INVALID_JOINTS) -> rejected, the arm keeps holding
    bad = g.send(JOINTS[:6] + ['panda_joint8'], points)
    assert not bad.accepted
    assert g.controller.wait_for_output("unknown joint(s) 'panda_joint8'", 10), \
        g.controller.output()[-3000:]
    n0 = len(g.states)
    handle = g.send(JOINTS, points)
    assert handle.accepted
    result = g.result(handle)
    n_res = len(g.states)
    n_goal = n_res - n0
    assert result.error_code == Fjt.Result.SUCCESSFUL, (result.error_code, result.error_string)
    # the state the verdict was taken at (the first at or after the goal's end, 1.5 s from its
    # start) is within the goal tolerance of the last waypoint: one of the states from 0.1 s
    # before the end (the goal started a few samples after n0) to the result is. Not a state
    # later: holding, the wrist drifts (about 9 mrad/s measured) and may leave the tolerance
    window = g.states[n0 + round(1000 * (WAYPOINTS[-1][0] - 0.1)):n_res]
    assert window, (n0, n_res)
    errs = np.array([np.abs(g.q(m) - points[-1][1]).max() for m in window])
    err = errs.min()
    assert err < GOAL_TOL, errs
    assert np.abs(g.q() - q0).max() > 0.1, 'the arm moved'
    # the path stayed within the path tolerance (feedback: desired - actual)
    assert g.feedback, 'no feedback'
    path_err = max(np.abs(f.feedback.error.positions).max() for f in g.feedback)
    assert path_err < PATH_TOL
    g.assert_finite_torques()
    out = g.stop()
    assert 'goal aborted' not in out, out
    print(f'\n{applied_torque}: {n_goal} samples from goal to result, path error max '
          f'{path_err:.4g} rad, error at the verdict {err:.3g} rad')


def test_goal_aborted_when_the_joint_states_stop(launch, ros_node):
    """The plant's run ends (0.5 s of simulated time) while a 1.5 s goal runs: goal aborted.

    Lock-step: the controller sees the state stream end (no node publishes it any more, after
    ``watchdog.lockstep_timeout``) and aborts the goal with ``INVALID_GOAL``.
    """
    from control_msgs.action import FollowJointTrajectory as Fjt
    g = Graph(launch, ros_node, duration=0.5)
    handle = g.send(JOINTS, _goal_points(g.q()))
    assert handle.accepted, g.controller.output()[-3000:]
    result = g.result(handle, timeout=60.0)
    assert g.plant.wait(30) == 0, g.plant.output()[-3000:]
    assert result.error_code == Fjt.Result.INVALID_GOAL, \
        (result.error_code, result.error_string)
    assert 'joint states stopped' in result.error_string, result.error_string
    g.assert_finite_torques()
    out = g.stop()
    assert 'goal aborted: the joint states stopped' in out, out
