"""Trajectory goals for a controller node: ``~/joint_trajectory`` and ``~/follow_joint_trajectory``.

:class:`TrajectoryServer` owns the ``trajectory_msgs/JointTrajectory`` subscription and the
``control_msgs/action/FollowJointTrajectory`` action server of a node, with the semantics of
ros2_controllers' joint_trajectory_controller (JTC, ``src/joint_trajectory_controller.cpp``):
goals are accepted or refused by :func:`adaptive_control.joint_trajectory.validate` (a refusal is
logged with its reason), an accepted goal or topic message becomes the node's reference
(:class:`~adaptive_control.joint_trajectory.ActiveTrajectory`, through the ``set_active``
callback) from the desired state at receipt, a new goal aborts the one before
(``INVALID_GOAL``, "preempted"), and while a goal runs the control loop calls :meth:`update`,
which publishes feedback (desired, actual, error; at most ``feedback_rate`` Hz, as JTC's
action monitor does) and ends the goal: ``PATH_TOLERANCE_VIOLATED`` while it moves,
``SUCCESSFUL`` within the goal tolerance after its last point, ``GOAL_TOLERANCE_VIOLATED``
when that is not reached within ``goal_time_tolerance``. On an abort or a cancel the reference
holds the desired position of that instant (JTC holds the measured one; holding the desired
one leaves ``q_d`` continuous).

While the node cannot take goals (``ready`` gives a reason: a lifecycle node that is not
active, as JTC's ``goal_received_callback`` refuses goals in the inactive state) a goal is
rejected and a topic trajectory refused, each with a log line saying why (JTC drops such a
topic message silently); :meth:`abort` ends a running goal (the node's ``on_deactivate``, as
JTC's: ``INVALID_GOAL``).

``header.stamp`` (JTC): zero = start on receipt; any other stamp is the ROS time of the start,
converted to the controller's time by ``stamp_time`` (the controller node: through the stamp
of the state at activation, the instant its time counts from). A trajectory whose end
(stamp + last ``time_from_start``) is before the controller's time now is refused
(``OLD_HEADER_TIMESTAMP``), as in JTC; one that started in the past drops its past points.

Without control_msgs (a venv where tools/build_interfaces.sh could not build it) the topic is
served and the action is not (one log line says so). The server keeps the executor's thread:
every callback, and :meth:`update`, must run on the node's (single-threaded) executor.

Wiring into a node (``now`` in the law's time, seconds)::

    self.goals = TrajectoryServer(self, joint_names, limits.lower, limits.upper,
                                  now=lambda: session.last_t,
                                  get_active=lambda: session.trajectory,
                                  set_active=lambda a: setattr(session, 'trajectory', a),
                                  ready=lambda: None if self.active else 'not active',
                                  stamp_time=lambda ns: (ns - activation_ns) * 1e-9)
    ...  # each control step, after the reference was sampled:
    self.goals.update(t, ref, q, q_dot)
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np
from rclpy.node import Node

from ..joint_trajectory import (INVALID_GOAL, SUCCESSFUL, ActiveTrajectory, JointTrajectory,
                                Rejection, Tolerances, TrajectoryRejected)
from ..timebase import NS_PER_S
from ..trajectory import Reference

TOPIC = '~/joint_trajectory'
ACTION = '~/follow_joint_trajectory'


class _Goal:
    """The running action goal: its handle, reference, tolerances and the result future."""

    __slots__ = ('handle', 'active', 'tolerances', 'future', 'last_feedback')

    def __init__(self, handle, active, tolerances, future):
        self.handle = handle
        self.active = active
        self.tolerances = tolerances
        self.future = future
        self.last_feedback = -np.inf


class TrajectoryServer:
    """The trajectory topic and FollowJointTrajectory action of a controller node.

    Parameters
    ----------
    node : rclpy.node.Node
    joint_names : sequence of str
        The controller's joints (the reference's order).
    lower, upper : (n,) array_like, optional
        Position limits (rad); goals beyond them are refused.
    now : callable () -> float
        The controller's time (s): the ``t`` of the law.
    get_active : callable () -> object
        The reference now followed (an :class:`ActiveTrajectory`, or anything with
        ``evaluate(t) -> Reference``).
    set_active : callable (ActiveTrajectory) -> None
        Make a new reference the one followed.
    tolerances : Tolerances, optional
        Defaults of the goals' tolerances (default: :meth:`Tolerances.default`).
    positions_only : {'linear', 'spline'}
    allow_partial_joints, allow_nonzero_velocity_at_end : bool
        As in :func:`adaptive_control.joint_trajectory.validate`.
    feedback_rate : float
        Most feedback messages per second (JTC: ``action_monitor_rate``, 20 Hz).
    qos : int or QoSProfile
        Of the subscription.
    ready : callable () -> str or None, optional
        None while goals are taken; else why not (a goal is rejected, a topic trajectory
        refused, with that reason in the log line). Default: always ready.
    stamp_time : callable (int) -> float, optional
        The controller's time (s) of a non-zero ``header.stamp`` given in integer nanoseconds
        of ROS time; it raises :class:`TrajectoryRejected` when the stamp cannot be placed.
        Default: the stamp in seconds is the controller's time.
    """

    def __init__(self, node: Node, joint_names: Sequence[str], lower=None, upper=None, *,
                 now: Callable[[], float], get_active: Callable[[], object],
                 set_active: Callable[[ActiveTrajectory], None],
                 tolerances: Tolerances | None = None, positions_only: str = 'linear',
                 allow_partial_joints: bool = True, allow_nonzero_velocity_at_end: bool = False,
                 feedback_rate: float = 20.0, qos=10,
                 ready: Callable[[], str | None] | None = None,
                 stamp_time: Callable[[int], float] | None = None):
        from trajectory_msgs.msg import JointTrajectory as TrajectoryMsg
        self.node = node
        self.joint_names = list(joint_names)
        n = len(self.joint_names)
        self.lower = None if lower is None else np.asarray(lower, dtype=float)
        self.upper = None if upper is None else np.asarray(upper, dtype=float)
        self._now = now
        self._get_active = get_active
        self._set_active = set_active
        self._ready = ready or (lambda: None)
        self._stamp_time = stamp_time or (lambda ns: ns / NS_PER_S)
        self.tolerances = tolerances or Tolerances.default(n)
        self._options = dict(positions_only=positions_only,
                             allow_partial_joints=allow_partial_joints,
                             allow_nonzero_velocity_at_end=allow_nonzero_velocity_at_end)
        self._feedback_period = 1.0 / feedback_rate if feedback_rate > 0 else np.inf
        self._goal: _Goal | None = None
        self._pending: dict[int, tuple] = {}
        self._accepted: dict[int, _Goal] = {}  # by handle, until its execute callback runs
        self.rejections = 0
        self.subscription = node.create_subscription(TrajectoryMsg, TOPIC, self._on_topic, qos)
        self.action_server = None
        try:
            from control_msgs.action import FollowJointTrajectory
        except ImportError as exc:
            node.get_logger().warning(
                f'control_msgs is not installed ({exc}): {ACTION} is not offered; '
                f'{TOPIC} works (a pip venv builds control_msgs with tools/build_interfaces.sh)')
            self._action = None
            return
        from rclpy.action import ActionServer, CancelResponse, GoalResponse
        self._action = FollowJointTrajectory
        self._responses = (GoalResponse, CancelResponse)
        fb = FollowJointTrajectory.Feedback()
        fb.joint_names = self.joint_names
        self._feedback = fb
        self.action_server = ActionServer(
            node, FollowJointTrajectory, ACTION, execute_callback=self._execute,
            goal_callback=self._on_goal, handle_accepted_callback=self._on_accepted,
            cancel_callback=self._on_cancel)

    # --- building a reference ---------------------------------------------------------------

    def _read(self, msg) -> JointTrajectory:
        """Return the message as a :class:`JointTrajectory` whose start time is the controller's."""
        traj = JointTrajectory.from_msg(msg)
        stamp_ns = int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)
        if stamp_ns == 0:
            return traj._replace(start_time=0.0)   # start on receipt
        start = float(self._stamp_time(stamp_ns))
        if start == 0.0:
            # the activation instant itself: 0 would read "on receipt"; the next float is it
            start = math.nextafter(0.0, 1.0)
        return traj._replace(start_time=start)

    def _start(self, msg, now: float) -> ActiveTrajectory:
        # from the desired state at now (JTC's interpolate_from_desired_state)
        traj = self._read(msg)
        try:
            return ActiveTrajectory.start(traj, self.joint_names, now, None, self._get_active(),
                                          lower=self.lower, upper=self.upper, **self._options)
        except TrajectoryRejected as exc:
            if traj.start_time == 0.0:
                raise
            stamp = msg.header.stamp
            raise TrajectoryRejected(Rejection(
                exc.code, f'{exc.reason} (controller time; header.stamp '
                f'{stamp.sec}.{stamp.nanosec:09d} s of ROS time is {traj.start_time:.6f} s '
                'there)')) from None

    def _not_ready(self) -> Rejection | None:
        why = self._ready()
        return None if why is None else Rejection(INVALID_GOAL, why)

    def _refuse(self, where: str, reason: str) -> None:
        self.rejections += 1
        self.node.get_logger().warning(f'{where} refused: {reason}')

    def _hold_here(self, now: float) -> None:
        q = np.array(self._get_active().evaluate(now)[0], dtype=float)
        self._set_active(ActiveTrajectory.hold(q, now))

    # --- the topic --------------------------------------------------------------------------

    def _on_topic(self, msg) -> None:
        now = self._now()
        try:
            not_ready = self._not_ready()
            if not_ready is not None:
                raise TrajectoryRejected(not_ready)
            active = self._start(msg, now)
        except TrajectoryRejected as exc:
            self._refuse(f'trajectory on {TOPIC}', exc.reason)
            return
        # JTC replaces the trajectory; the action goal it belonged to cannot be met any more
        self._finish(INVALID_GOAL, f'preempted by a trajectory on {TOPIC}', hold=False)
        self._set_active(active)

    # --- the action -------------------------------------------------------------------------

    def _on_goal(self, goal):
        GoalResponse = self._responses[0]  # noqa: N806 (rclpy's enum)
        now = self._now()
        try:
            not_ready = self._not_ready()
            if not_ready is not None:
                raise TrajectoryRejected(not_ready)
            tolerances = self.tolerances.for_goal(
                self.joint_names, goal.path_tolerance, goal.goal_tolerance,
                float(goal.goal_time_tolerance.sec) + 1e-9 * goal.goal_time_tolerance.nanosec)
            if len(goal.multi_dof_trajectory.joint_names):
                raise TrajectoryRejected(Rejection(INVALID_GOAL, 'multi-DOF trajectories are '
                                                   'not supported'))
            active = self._start(goal.trajectory, now)
        except TrajectoryRejected as exc:
            self._refuse(f'goal on {ACTION}', exc.reason)
            return GoalResponse.REJECT
        self._pending[id(goal)] = (active, tolerances)
        return GoalResponse.ACCEPT

    def _on_accepted(self, handle) -> None:
        from rclpy.task import Future
        active, tolerances = self._pending.pop(id(handle.request))
        self._finish(INVALID_GOAL, 'preempted by a new goal', hold=False)
        self._goal = _Goal(handle, active, tolerances, Future(executor=self.node.executor))
        self._accepted[id(handle)] = self._goal
        self._set_active(active)
        handle.execute()

    def _on_cancel(self, handle):
        CancelResponse = self._responses[1]  # noqa: N806 (rclpy's enum)
        g = self._goal
        if g is not None and g.handle is handle:
            self._finish(None, 'canceled', hold=True)
        return CancelResponse.ACCEPT

    async def _execute(self, handle):
        # the goal may have ended (a tolerance, a preemption, a cancel) before this callback
        # ran: its future holds how, and that is its result
        g = self._accepted.pop(id(handle))
        code, reason = await g.future
        result = self._action.Result(error_code=int(code if code is not None else SUCCESSFUL),
                                     error_string=reason)
        if code is None:
            handle.canceled()
        elif code == SUCCESSFUL:
            handle.succeed()
        else:
            handle.abort()
        return result

    def _finish(self, code: int | None, reason: str, hold: bool) -> None:
        """End the running goal (``code`` None: canceled); hold the reference if asked."""
        g = self._goal
        if g is None:
            return
        self._goal = None
        if hold:
            self._hold_here(self._now())
        if code not in (None, SUCCESSFUL):
            self.node.get_logger().warning(f'goal aborted: {reason}')
        if not g.future.done():
            g.future.set_result((code, reason))

    # --- the control loop -------------------------------------------------------------------

    @property
    def goal_active(self) -> bool:
        """True while an action goal runs."""
        return self._goal is not None

    def update(self, t: float, desired: Reference, q, q_dot=None, q_ddot=None) -> None:
        """Check the running goal at time ``t`` (s): feedback, tolerances, its end.

        Parameters
        ----------
        t : float
            The controller's time of the sample.
        desired : Reference
            The reference at ``t`` (what the law tracked).
        q, q_dot, q_ddot : (n,) array_like
            The measured state (``q_dot``, ``q_ddot`` optional: unchecked where not given).
        """
        g = self._goal
        if g is None:
            return
        actual = (q, q_dot, q_ddot)
        if t - g.last_feedback >= self._feedback_period:
            g.last_feedback = t
            self._publish_feedback(t, desired, actual)
        outcome = g.tolerances.outcome(t, g.active.end_time, desired, actual)
        if outcome is None:
            return
        code, reason = outcome
        self._finish(code, reason, hold=code != SUCCESSFUL)

    def _publish_feedback(self, t: float, desired: Reference, actual) -> None:
        fb = self._feedback
        sec = int(np.floor(t))
        fb.header.stamp.sec = sec
        fb.header.stamp.nanosec = min(int(round((t - sec) * 1e9)), 999_999_999)
        d_q, d_v, d_a = (np.asarray(x, dtype=float) for x in desired)
        fb.desired.positions = d_q.tolist()
        fb.desired.velocities = d_v.tolist()
        fb.desired.accelerations = d_a.tolist()
        fb.actual.positions = np.asarray(actual[0], dtype=float).tolist()
        fb.error.positions = (d_q - np.asarray(actual[0], dtype=float)).tolist()
        fb.actual.velocities = [] if actual[1] is None else \
            np.asarray(actual[1], dtype=float).tolist()
        fb.error.velocities = [] if actual[1] is None else \
            (d_v - np.asarray(actual[1], dtype=float)).tolist()
        self._goal.handle.publish_feedback(fb)

    def abort(self, reason: str) -> bool:
        """Abort the running goal (``INVALID_GOAL``, ``reason``), holding its desired position.

        For the control loop when it cannot go on with the goal (e.g. the joint states stopped).
        Returns whether a goal was running.
        """
        if self._goal is None:
            return False
        self._finish(INVALID_GOAL, reason, hold=True)
        return True

    def destroy(self) -> None:
        """Abort a running goal and destroy the subscription and the action server."""
        self._finish(INVALID_GOAL, 'the controller is shutting down', hold=False)
        if self.action_server is not None:
            self.action_server.destroy()
            self.action_server = None
        self.node.destroy_subscription(self.subscription)
