"""Joint trajectories as ros2_controllers' joint_trajectory_controller (JTC) takes them.

A goal (``trajectory_msgs/JointTrajectory`` on a topic, or the trajectory of a
``control_msgs/action/FollowJointTrajectory`` goal) becomes the reference ``q_d``, ``q_d_dot``,
``q_d_ddot`` of the law. This module is the ROS-free part: a value type for the message
(:class:`JointTrajectory`), JTC's acceptance rules (:func:`validate`), the sampler with JTC's
interpolation and replacement rules (:class:`ActiveTrajectory`, whose :meth:`~ActiveTrajectory.
evaluate` has the signature of :meth:`adaptive_control.trajectory.Trajectory.evaluate`), and the
path and goal tolerances of the action (:class:`Tolerances`). Times are seconds on the
controller's clock (the ``t`` the law gets).

The rules, and the JTC sources (ros2_controllers, branch jazzy) they follow:

- Interpolation, per segment, by the fields both of its end points have
  (``src/trajectory.cpp``, ``interpolate_between_points``; ``doc/trajectory.rst``): positions,
  velocities and accelerations -> quintic (``q_d`` to ``q_d_ddot`` continuous); positions and
  velocities -> cubic (``q_d``, ``q_d_dot`` continuous, ``q_d_ddot`` steps at the knots);
  positions only -> linear (``q_d_dot`` the segment's slope, ``q_d_ddot = 0``: ``q_d_dot``
  steps at the knots). ``positions_only='spline'`` instead gives positions-only goals the knot
  velocities of a cubic spline with continuous ``q_d_ddot`` (JTC's ``positions_upsampling``,
  on its rolling branch), here clamped to the start state's velocity at the start and to zero
  at the last point, so ``q_d_dot`` is continuous through the hand-off too.
- The start (``Trajectory::set_point_before_trajectory_msg`` and ``sample``): the segment
  before point 0 runs from the state at the trajectory's start time to point 0, with the
  degree point 0's fields give (missing start velocities or accelerations are zero). A point 0
  at ``time_from_start = 0`` has no such segment: the reference steps to it (as in JTC).
- ``header.stamp = 0`` means "start on receipt"; after the last point its position is held
  with ``q_d_dot = q_d_ddot = 0``.
- Joints as a subset in any order (``fill_partial_goal``, ``sort_to_local_joint_order`` in
  ``src/joint_trajectory_controller.cpp``): the goal is put in the controller's joint order;
  the joints it omits hold the position they have at its start, with zero velocity and
  acceleration at its points.
- Replacement (``doc/trajectory.rst``, "Trajectory Replacement"): a new trajectory replaces the
  current one from its start time. Until then the current one is followed; its state at that
  instant is the start state of the new one (so the hand-off has no jump in ``q_d`` or, where
  the new goal has velocities, in ``q_d_dot``). Points whose time is already past when the goal
  arrives are dropped; a goal with none left is refused.
- Acceptance (``validate_trajectory_msg`` in ``src/joint_trajectory_controller.cpp``), see
  :func:`validate`; this module adds three checks JTC does not make: duplicate joint names,
  non-finite numbers, positions beyond the joint limits.
- Tolerances (``include/joint_trajectory_controller/tolerances.hpp`` and the goal handling in
  ``JointTrajectoryController::update``), see :class:`Tolerances`.

Not taken over from JTC: angle wrap-around of continuous joints, speed scaling, effort
feed-forward (a goal with efforts is refused: the law computes the torque), goals without
positions (``allow_integration_in_goal_trajectories``), interpolation ``none``.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import numpy as np

from .trajectory import Reference

#: Result codes of ``control_msgs/action/FollowJointTrajectory`` (control_msgs 5.8.0).
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5

#: JTC's threshold for "zero" (a last velocity, a tolerance of -1): float's epsilon.
_FLOAT_EPS = float(np.finfo(np.float32).eps)

#: The interpolations of a segment (the polynomial's degree).
LINEAR, CUBIC, QUINTIC = 1, 3, 5

POSITIONS_ONLY_RULES = ('linear', 'spline')


class TrajectoryPoint(NamedTuple):
    """One point of a :class:`JointTrajectory` (``trajectory_msgs/JointTrajectoryPoint``).

    Parameters
    ----------
    time_from_start : float
        Seconds after the trajectory's start time at which the point is reached.
    positions : sequence of float
        One per joint of the trajectory, in its order (rad).
    velocities, accelerations, effort : sequence of float, optional
        Empty (not given) or one per joint (rad/s, rad/s^2, N m).
    """

    time_from_start: float
    positions: Sequence[float]
    velocities: Sequence[float] = ()
    accelerations: Sequence[float] = ()
    effort: Sequence[float] = ()


class JointTrajectory(NamedTuple):
    """A joint trajectory goal (``trajectory_msgs/JointTrajectory``), ROS-free.

    Parameters
    ----------
    joint_names : sequence of str
        The joints the points refer to: a subset of the controller's, in any order.
    points : sequence of TrajectoryPoint
    start_time : float
        The start in seconds on the controller's clock; ``0`` means "start on receipt".
        :meth:`from_msg` takes ``header.stamp`` in seconds as it is; a node whose clock is not
        ROS time converts it (:class:`adaptive_control.nodes.trajectory_server.TrajectoryServer`:
        ROS time through the activation's stamp).
    """

    joint_names: Sequence[str]
    points: Sequence[TrajectoryPoint]
    start_time: float = 0.0

    @classmethod
    def from_msg(cls, msg: Any) -> 'JointTrajectory':
        """Read a ``trajectory_msgs/msg/JointTrajectory`` (or anything with its fields)."""
        def seconds(t):
            return float(t.sec) + 1e-9 * float(t.nanosec)

        return cls(tuple(str(n) for n in msg.joint_names),
                   tuple(TrajectoryPoint(seconds(p.time_from_start), tuple(p.positions),
                                         tuple(p.velocities), tuple(p.accelerations),
                                         tuple(p.effort))
                         for p in msg.points),
                   seconds(msg.header.stamp))


class Outcome(NamedTuple):
    """A ``FollowJointTrajectory`` result code and a sentence saying why."""

    code: int
    reason: str


#: Why a goal is refused (:func:`validate`).
Rejection = Outcome


class TrajectoryRejected(ValueError):
    """A goal that :func:`validate` (or :meth:`ActiveTrajectory.start`) refuses."""

    def __init__(self, rejection: Rejection):
        super().__init__(rejection.reason)
        self.code = rejection.code
        self.reason = rejection.reason


def _limits(name, value, n):
    if value is None:
        return np.full(n, -math.inf if name == 'lower' else math.inf)
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f'{name} limits: expected {n} values (one per controller joint), '
                         f'got shape {a.shape}')
    return a


def validate(traj: JointTrajectory, joint_names: Sequence[str], lower=None, upper=None, *,
             now: float | None = None, allow_partial_joints: bool = True,
             allow_nonzero_velocity_at_end: bool = False) -> Rejection | None:
    """Check a goal against the controller's joints and limits, as JTC does; None if accepted.

    The rules, in this order (JTC's ``validate_trajectory_msg`` unless said otherwise):

    1. joint names: not empty; all of the controller's if ``allow_partial_joints`` is false
       (JTC's ``allow_partial_joints_goal``, whose default there is false); each one of the
       controller's joints; none twice (not checked by JTC) -> ``INVALID_JOINTS``;
    2. at least one point -> ``INVALID_GOAL``;
    3. the last point's velocities zero (within float's epsilon) unless
       ``allow_nonzero_velocity_at_end`` -> ``INVALID_GOAL``;
    4. with a start time (``start_time != 0``) and ``now`` given, the trajectory must not end
       before ``now`` -> ``OLD_HEADER_TIMESTAMP``;
    5. each point: ``time_from_start`` finite, point 0's ``>= 0`` (it may be 0), each later
       one strictly greater than the one before; positions given, one per joint; velocities
       and accelerations empty or one per joint, accelerations only with velocities (JTC
       would sample zeros there); no efforts; every number finite (not checked by JTC); the
       positions within ``[lower, upper]`` (not checked by JTC) -> ``INVALID_GOAL``.

    Parameters
    ----------
    traj : JointTrajectory
    joint_names : sequence of str
        The controller's joints.
    lower, upper : (n,) array_like, optional
        Position limits of the controller's joints (rad), in their order; ``inf`` or None: none.
    now : float, optional
        The controller's time (s), for rule 4.

    Returns
    -------
    Rejection or None
    """
    names = list(joint_names)
    n = len(names)
    lo, hi = _limits('lower', lower, n), _limits('upper', upper, n)
    got = [str(j) for j in traj.joint_names]
    if not got:
        return Rejection(INVALID_JOINTS, 'the trajectory names no joints')
    index = {j: i for i, j in enumerate(names)}
    unknown = [j for j in got if j not in index]
    if unknown:
        return Rejection(INVALID_JOINTS, f'unknown joint(s) {", ".join(map(repr, unknown))}: '
                         f'the controller has {", ".join(names)}')
    dup = sorted({j for j in got if got.count(j) > 1})
    if dup:
        return Rejection(INVALID_JOINTS, f'joint(s) named more than once: {", ".join(dup)}')
    if not allow_partial_joints and len(got) != n:
        missing = [j for j in names if j not in got]
        return Rejection(INVALID_JOINTS, 'the trajectory must name all the controller\'s joints '
                         f'(partial goals are not allowed); missing: {", ".join(missing)}')
    points = list(traj.points)
    if not points:
        return Rejection(INVALID_GOAL, 'the trajectory has no points')
    m = len(got)
    if not allow_nonzero_velocity_at_end:
        for j, v in zip(got, points[-1].velocities):
            if not abs(v) <= _FLOAT_EPS:
                return Rejection(INVALID_GOAL, f'the last point\'s velocity of joint {j} is {v}, '
                                 'not zero (a trajectory must end at rest)')
    t_end = points[-1].time_from_start
    start = traj.start_time
    if not math.isfinite(start):
        return Rejection(INVALID_GOAL, f'the start time (header.stamp) is {start}')
    if start != 0.0 and now is not None and math.isfinite(t_end) and start + t_end < now:
        return Rejection(OLD_HEADER_TIMESTAMP, f'the trajectory starts at {start:.6f} s and ends '
                         f'at {start + t_end:.6f} s, before now ({now:.6f} s)')
    cols = [index[j] for j in got]
    prev = None
    for k, p in enumerate(points):  # structure: times, sizes, fields
        t = p.time_from_start
        if not math.isfinite(t):
            return Rejection(INVALID_GOAL, f'point {k}: time_from_start is {t}')
        if prev is None and t < 0.0:
            return Rejection(INVALID_GOAL, f'point 0: time_from_start is {t} s, before the '
                             'start')
        if prev is not None and not t > prev:
            return Rejection(INVALID_GOAL, f'time_from_start is not strictly increasing: '
                             f'point {k - 1} at {prev} s, point {k} at {t} s')
        prev = t
        if len(p.effort):
            return Rejection(INVALID_GOAL, f'point {k}: efforts are not accepted (the '
                             'adaptive law computes the torque)')
        for field, required in (('positions', True), ('velocities', False),
                                ('accelerations', False)):
            size = len(getattr(p, field))
            if (size or required) and size != m:
                return Rejection(INVALID_GOAL, f'point {k}: {size} {field} for {m} joints')
        if len(p.accelerations) and not len(p.velocities):
            return Rejection(INVALID_GOAL, f'point {k}: accelerations without velocities')
    for field in ('positions', 'velocities', 'accelerations'):  # values, all points at once
        rows = [k for k, p in enumerate(points) if len(getattr(p, field))]
        if not rows:
            continue
        try:
            a = np.array([getattr(points[k], field) for k in rows], dtype=float)
        except (TypeError, ValueError) as exc:
            return Rejection(INVALID_GOAL, f'{field}: not numbers ({exc})')
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            k = rows[int(bad[0])]
            return Rejection(INVALID_GOAL, f'point {k}: {field} not finite: '
                             f'{list(getattr(points[k], field))}')
        if field == 'positions':
            out = (a < lo[cols]) | (a > hi[cols])
            if out.any():
                k, i = (int(x) for x in np.argwhere(out)[0])
                c = cols[i]
                return Rejection(INVALID_GOAL, f'point {k}: joint {got[i]} position {a[k, i]} '
                                 f'is beyond its limits [{lo[c]}, {hi[c]}]')
    return None


def _state(state, n):
    """(q, q_dot, q_ddot) as three (n,) float arrays from a Reference or a tuple of 1-3."""
    parts = list(state)
    if not 1 <= len(parts) <= 3:
        raise ValueError('state: expected (q[, q_dot[, q_ddot]])')
    out = []
    for k, name in enumerate(('q', 'q_dot', 'q_ddot')):
        v = parts[k] if k < len(parts) and parts[k] is not None else np.zeros(n)
        a = np.array(v, dtype=float)
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            raise ValueError(f'state {name}: expected {n} finite values, got {v!r}')
        out.append(a)
    return out


def _coefficients(T, p_a, v_a, a_a, p_b, v_b, a_b, degree):
    """Coefficients ``c_0..c_5`` of segments in ``tau = t - t_a``: (S, 6, n).

    Segment ``s`` (arrays (S, n), its duration ``T[s]``, its degree ``degree[s]``) is the
    polynomial with ``p(0) = p_a``, ``p(T) = p_b`` and, for a cubic, ``p'(0) = v_a``,
    ``p'(T) = v_b``, for a quintic also ``p''(0) = a_a``, ``p''(T) = a_b``.
    """
    T = np.asarray(T, dtype=float)[:, None]  # noqa: N806 (the segments' durations)
    c = np.zeros((T.shape[0], 6, p_a.shape[1]))
    h = p_b - p_a
    lin, cub, qui = (np.asarray(degree) == d for d in (LINEAR, CUBIC, QUINTIC))
    c[:, 0] = p_a
    c[lin, 1] = (h / T)[lin]
    # cubic: c_2, c_3 from p(T) = p_b, p'(T) = v_b
    c[cub, 1] = v_a[cub]
    c[cub, 2] = ((3.0 * h - (2.0 * v_a + v_b) * T) / T ** 2)[cub]
    c[cub, 3] = ((-2.0 * h + (v_a + v_b) * T) / T ** 3)[cub]
    # quintic: c_0..c_2 from the start; c_3..c_5 take up what is left at T of position,
    # velocity and acceleration (dh, dv, da): c_3 T^3 + c_4 T^4 + c_5 T^5 = dh,
    # 3 c_3 T^2 + 4 c_4 T^3 + 5 c_5 T^4 = dv, 6 c_3 T + 12 c_4 T^2 + 20 c_5 T^3 = da
    dh = h - (v_a + 0.5 * a_a * T) * T
    dv = v_b - v_a - a_a * T
    da = a_b - a_a
    c[qui, 1] = v_a[qui]
    c[qui, 2] = 0.5 * a_a[qui]
    c[qui, 3] = ((10.0 * dh - 4.0 * dv * T + 0.5 * da * T ** 2) / T ** 3)[qui]
    c[qui, 4] = ((-15.0 * dh + 7.0 * dv * T - da * T ** 2) / T ** 4)[qui]
    c[qui, 5] = ((6.0 * dh - 3.0 * dv * T + 0.5 * da * T ** 2) / T ** 5)[qui]
    return c


def spline_velocities(times, positions, v_start=None, v_end=None) -> np.ndarray:
    """Knot velocities of the cubic spline through ``positions`` at ``times`` (C2 at the knots).

    The interpolating cubic spline clamped to ``v_start`` at the first knot and ``v_end`` at the
    last (default zero): with ``h_k = t_{k+1} - t_k`` and ``d_k = (q_{k+1} - q_k) / h_k``,
    continuity of the second derivative at an interior knot ``k`` gives
    ``v_{k-1} / h_{k-1} + 2 (1/h_{k-1} + 1/h_k) v_k + v_{k+1} / h_k
    = 3 (d_{k-1} / h_{k-1} + d_k / h_k)``, a tridiagonal system solved here by elimination.
    (JTC's ``positions_upsampling``, ``fill_cubic_spline_velocities``, is the case of zero
    velocities at both ends.)

    Parameters
    ----------
    times : (K,) array_like
        Strictly increasing.
    positions : (K, n) array_like
    v_start, v_end : (n,) array_like, optional

    Returns
    -------
    (K, n) ndarray
    """
    t = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    K, n = q.shape  # noqa: N806 (the number of knots)
    v = np.zeros((K, n))
    v[0] = 0.0 if v_start is None else v_start
    v[-1] = 0.0 if v_end is None else v_end
    if K <= 2:
        return v
    h = np.diff(t)
    d = np.diff(q, axis=0) / h[:, None]
    # unknowns v_1..v_{K-2}; row k-1: sub 1/h_{k-1}, diag 2(1/h_{k-1} + 1/h_k), super 1/h_k
    sub = 1.0 / h[:-1]
    sup = 1.0 / h[1:]
    diag = 2.0 * (sub + sup)
    rhs = 3.0 * (d[:-1] * sub[:, None] + d[1:] * sup[:, None])
    rhs[0] -= sub[0] * v[0]
    rhs[-1] -= sup[-1] * v[-1]
    m = K - 2
    cp = np.zeros(m)
    dp = np.zeros((m, n))
    cp[0] = sup[0] / diag[0]
    dp[0] = rhs[0] / diag[0]
    for i in range(1, m):
        den = diag[i] - sub[i] * cp[i - 1]
        cp[i] = sup[i] / den
        dp[i] = (rhs[i] - sub[i] * dp[i - 1]) / den
    x = np.zeros((m, n))
    x[-1] = dp[-1]
    for i in range(m - 2, -1, -1):
        x[i] = dp[i] - cp[i] * x[i + 1]
    v[1:-1] = x
    return v


class ActiveTrajectory:
    """The reference a goal gives, ready to be sampled every control period.

    Build it with :meth:`hold` or :meth:`start`; sample it with :meth:`evaluate`.

    It is a piecewise polynomial on knots ``t_0 < t_1 < ... < t_K`` (``t_0`` the start time,
    ``t_1..`` the goal's points), in the controller's joint order. Before ``t_0`` it gives the
    trajectory it replaced (or its start state); after ``t_K``, the last point's position with
    zero velocity and acceleration.

    Attributes
    ----------
    n : int
        Number of joints.
    start_time, end_time : float
        ``t_0`` and ``t_K`` (s): the hand-off from the trajectory before, the last point.
    goal : (n,) ndarray
        The last point's positions.
    """

    def __init__(self, knots, coefficients, goal, previous=None):
        # knots (K+1,), coefficients (K, 6, n) of tau = t - knots[k], goal (n,), previous: the
        # reference before knots[0] (None: the start state)
        self._t = [float(x) for x in knots]
        self._c = np.ascontiguousarray(coefficients, dtype=float)  # (K, 6, n)
        self.goal = np.array(goal, dtype=float)
        self.goal.setflags(write=False)
        self.n = self.goal.shape[0]
        self.start_time = self._t[0]
        self.end_time = self._t[-1]
        self._previous = previous
        self._powers = np.zeros((3, 6))
        self._out = np.zeros((3, self.n))
        self._hold = np.zeros((3, self.n))
        self._hold[0] = self.goal

    @classmethod
    def hold(cls, q, t: float = 0.0) -> 'ActiveTrajectory':
        """Hold position ``q`` (zero velocity and acceleration) from time ``t`` on (and before)."""
        q = np.array(q, dtype=float)
        if q.ndim != 1 or not np.all(np.isfinite(q)):
            raise ValueError(f'hold: expected a finite position vector, got {q!r}')
        return cls([t], np.zeros((0, 6, q.shape[0])), q)

    @classmethod
    def start(cls, traj: JointTrajectory, joint_names: Sequence[str], now: float, state=None,
              active: 'ActiveTrajectory | None' = None, *, lower=None, upper=None,
              positions_only: str = 'linear', allow_partial_joints: bool = True,
              allow_nonzero_velocity_at_end: bool = False) -> 'ActiveTrajectory':
        """Build the reference of a goal received at ``now``, replacing ``active`` (if any).

        Parameters
        ----------
        traj : JointTrajectory
        joint_names : sequence of str
            The controller's joints (the order of the reference).
        now : float
            The controller's time at receipt (s).
        state : Reference or tuple (q[, q_dot[, q_ddot]]), optional
            The state the trajectory starts from when it starts now: the current desired state
            (JTC's ``interpolate_from_desired_state``) or the measured one (JTC's default);
            missing derivatives are zero. Default: ``active`` at ``now``.
        active : ActiveTrajectory, optional
            The reference being followed (or any object whose ``evaluate(t)`` gives a
            Reference, such as :class:`adaptive_control.trajectory.Trajectory`). A goal that
            starts later (``start_time > now``) follows it until then and starts from its state
            at that time (``state`` is then not used).
        lower, upper : (n,) array_like, optional
            Position limits, for :func:`validate`.
        positions_only : {'linear', 'spline'}
            Positions-only goals: JTC's linear segments, or a C2 cubic spline (module docstring).
        allow_partial_joints, allow_nonzero_velocity_at_end : bool
            As in :func:`validate`.

        Raises
        ------
        TrajectoryRejected
            The goal is refused (with the ``FollowJointTrajectory`` result code); nothing is
            changed.
        ValueError
            A bad ``state`` or argument (a programming error, not a bad goal).
        """
        if positions_only not in POSITIONS_ONLY_RULES:
            raise ValueError(f'positions_only: expected one of {POSITIONS_ONLY_RULES}, '
                             f'got {positions_only!r}')
        names = list(joint_names)
        n = len(names)
        rej = validate(traj, names, lower, upper, now=now,
                       allow_partial_joints=allow_partial_joints,
                       allow_nonzero_velocity_at_end=allow_nonzero_velocity_at_end)
        if rej is not None:
            raise TrajectoryRejected(rej)
        if state is None and active is None:
            raise ValueError('start: give the current state or the active trajectory')
        t0 = traj.start_time if traj.start_time != 0.0 else now
        if t0 > now:
            # follow the current reference until the new one's start time
            if active is None:
                active = cls.hold(_state(state, n)[0], now)
            q_a, v_a, a_a = _state(active.evaluate(t0), n)
            previous = active
        else:
            t0 = now
            if state is None:
                state = active.evaluate(now)
            q_a, v_a, a_a = _state(state, n)
            previous = None
        cols = [names.index(j) for j in traj.joint_names]
        base = traj.start_time if traj.start_time != 0.0 else now
        pts = [p for p in traj.points if base + p.time_from_start >= t0]
        if not pts:
            raise TrajectoryRejected(Rejection(
                OLD_HEADER_TIMESTAMP, f'all points of the trajectory are before now ({now} s)'))
        K = len(pts)  # noqa: N806 (the number of points)
        times = np.array([base + p.time_from_start for p in pts])
        # the goal in the controller's order; omitted joints hold their start position
        pos = np.tile(q_a, (K, 1))
        vel = np.zeros((K, n))
        acc = np.zeros((K, n))
        has_v = np.array([len(p.velocities) > 0 for p in pts])
        has_a = np.array([len(p.accelerations) > 0 for p in pts])
        pos[:, cols] = [p.positions for p in pts]
        if has_v.any():
            vel[np.ix_(has_v, cols)] = [p.velocities for p in pts if len(p.velocities)]
        if has_a.any():
            acc[np.ix_(has_a, cols)] = [p.accelerations for p in pts if len(p.accelerations)]
        step = times[0] <= t0  # point 0 at the start time: no segment to it (JTC)
        if positions_only == 'spline' and not has_v.any():
            if step:
                vel = spline_velocities(times, pos)
            else:
                vel = spline_velocities(np.r_[t0, times], np.vstack([q_a, pos]), v_a)[1:]
            has_v[:] = True
        degree = np.where(has_a, QUINTIC, np.where(has_v, CUBIC, LINEAR))
        # segments: [start state ->] point 0 -> point 1 -> ... (the degree both ends allow)
        if step:
            knots = times
            ends = (pos[:-1], vel[:-1], acc[:-1], pos[1:], vel[1:], acc[1:])
            deg = np.minimum(degree[:-1], degree[1:])
        else:
            knots = np.r_[t0, times]
            ends = (np.vstack([q_a, pos[:-1]]), np.vstack([v_a, vel[:-1]]),
                    np.vstack([a_a, acc[:-1]]), pos, vel, acc)
            deg = np.r_[degree[0], np.minimum(degree[:-1], degree[1:])]
        coeffs = _coefficients(np.diff(knots), *ends, deg)
        return cls(knots, coeffs, pos[-1], previous)

    @property
    def is_hold(self) -> bool:
        """True for a trajectory without segments (it holds :attr:`goal`)."""
        return self._c.shape[0] == 0

    def evaluate(self, t: float, out: Reference | None = None) -> Reference:
        """Sample the reference ``q_d, q_d_dot, q_d_ddot`` at time ``t`` (s).

        Parameters
        ----------
        t : float
        out : Reference, optional
            Three (n,) float arrays to write into (no allocation per call); default new ones.

        Returns
        -------
        Reference
            ``out`` if given.
        """
        prev = self._previous
        if prev is not None and t >= self._t[0]:
            self._previous = prev = None  # handed over: the old reference is no longer needed
        t_k = self._t
        k = bisect.bisect_right(t_k, t) - 1
        nseg = self._c.shape[0]
        if prev is not None:
            if isinstance(prev, ActiveTrajectory):
                return prev.evaluate(t, out)
            r = np.asarray(prev.evaluate(t), dtype=float)  # any reference (the built-in sine)
        elif k >= nseg or nseg == 0:
            r = self._hold
        else:
            if k < 0:
                k, tau = 0, 0.0
            else:
                tau = t - t_k[k]
            tau2 = tau * tau
            tau3 = tau2 * tau
            pw = self._powers
            pw[0] = (1.0, tau, tau2, tau3, tau3 * tau, tau3 * tau2)
            pw[1] = (0.0, 1.0, 2.0 * tau, 3.0 * tau2, 4.0 * tau3, 5.0 * tau3 * tau)
            pw[2] = (0.0, 0.0, 2.0, 6.0 * tau, 12.0 * tau2, 20.0 * tau3)
            r = np.matmul(pw, self._c[k], out=self._out)
        if out is None:
            return Reference(r[0].copy(), r[1].copy(), r[2].copy())
        out.q_d[:] = r[0]
        out.q_d_dot[:] = r[1]
        out.q_d_ddot[:] = r[2]
        return out


class StateTolerance(NamedTuple):
    """Per-joint bounds on the error ``desired - actual``; 0 means "not checked".

    Each field is an (n,) array in the controller's joint order.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def _resolve(default: float, requested: float, what: str) -> float:
    """Resolve a goal's tolerance over the default (control_msgs/JointTolerance's rules).

    ``> 0``: the requested value; ``0``: the default; ``-1``: erased (not checked); any other
    negative value is an error (JTC logs it and falls back to all the defaults; here the goal is
    refused, so that the client learns of it).
    """
    requested = float(requested)
    if requested > 0.0 and math.isfinite(requested):
        return requested
    if requested == 0.0:
        return default
    if abs(requested + 1.0) < _FLOAT_EPS:
        return 0.0
    raise TrajectoryRejected(Rejection(INVALID_GOAL, f'{what} is {requested}: a tolerance is '
                                       '> 0, 0 (the default) or -1 (not checked)'))


def _field(item, name, index):
    return getattr(item, name) if hasattr(item, name) else item[index]


@dataclass(frozen=True)
class Tolerances:
    """The path and goal tolerances of a trajectory goal, with JTC's semantics.

    Parameters
    ----------
    path : StateTolerance
        Checked while the trajectory runs (before its last point's time): a violation aborts the
        goal with ``PATH_TOLERANCE_VIOLATED``.
    goal : StateTolerance
        From the last point's time on: inside it the goal has succeeded.
    goal_time : float
        Seconds after the last point's time by which the goal tolerance must be met, else
        ``GOAL_TOLERANCE_VIOLATED``; 0: no limit (wait for it as long as it takes).

    The error is ``desired - actual``; a bound of 0 is not checked; the velocity (acceleration)
    error is checked only where the actual velocity (acceleration) is given.
    """

    path: StateTolerance
    goal: StateTolerance
    goal_time: float = 0.0

    @classmethod
    def default(cls, n: int, path_position=0.0, goal_position=0.0,
                stopped_velocity: float = 0.01, goal_time: float = 0.0) -> 'Tolerances':
        """Build the tolerances of JTC's parameters, with their defaults.

        ``path_position``, ``goal_position``: JTC's ``constraints.<joint>.trajectory`` and
        ``.goal`` (scalar or per joint, default 0); ``stopped_velocity``:
        ``constraints.stopped_velocity_tolerance`` (the goal's velocity bound, default 0.01
        rad/s); ``goal_time``: ``constraints.goal_time`` (default 0).
        """
        def vec(name, v):
            a = np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()
            if not np.all(np.isfinite(a) & (a >= 0.0)):
                raise ValueError(f'tolerance {name}: expected values >= 0, got {v!r}')
            return a

        z = np.zeros(n)
        if not (math.isfinite(goal_time) and goal_time >= 0.0):
            raise ValueError(f'tolerance goal_time: expected >= 0, got {goal_time!r}')
        return cls(StateTolerance(vec('path_position', path_position), z.copy(), z.copy()),
                   StateTolerance(vec('goal_position', goal_position),
                                  vec('stopped_velocity', stopped_velocity), z.copy()),
                   float(goal_time))

    def for_goal(self, joint_names: Sequence[str], path_tolerance=(), goal_tolerance=(),
                 goal_time_tolerance: float = 0.0) -> 'Tolerances':
        """Override these defaults by a goal's tolerances (JTC's ``get_segment_tolerances``).

        Parameters
        ----------
        joint_names : sequence of str
            The controller's joints.
        path_tolerance, goal_tolerance : sequence
            ``control_msgs/JointTolerance`` messages, or tuples ``(name, position, velocity,
            acceleration)``.
        goal_time_tolerance : float
            Seconds; 0 keeps the default, -1 erases it.

        Raises
        ------
        TrajectoryRejected
            ``INVALID_GOAL`` for an unknown joint or an illegal value (see :func:`_resolve`).
        """
        names = list(joint_names)
        out = {}
        for key, given in (('path', path_tolerance), ('goal', goal_tolerance)):
            base = getattr(self, key)
            arrays = [base.position.copy(), base.velocity.copy(), base.acceleration.copy()]
            for item in given:
                name = str(_field(item, 'name', 0))
                if name not in names:
                    raise TrajectoryRejected(Rejection(
                        INVALID_GOAL, f'{key}_tolerance names unknown joint {name!r}'))
                i = names.index(name)
                for f, field in enumerate(('position', 'velocity', 'acceleration')):
                    arrays[f][i] = _resolve(arrays[f][i], _field(item, field, f + 1),
                                            f'{key}_tolerance {field} of joint {name}')
            out[key] = StateTolerance(*arrays)
        goal_time = _resolve(self.goal_time, goal_time_tolerance, 'goal_time_tolerance')
        return Tolerances(out['path'], out['goal'], goal_time)

    @staticmethod
    def _check(tol: StateTolerance, kind: str, desired, actual) -> str | None:
        for f, field in enumerate(('position', 'velocity', 'acceleration')):
            if f >= len(actual) or actual[f] is None:
                continue
            bound = tol[f]
            err = np.asarray(desired[f], dtype=float) - np.asarray(actual[f], dtype=float)
            bad = np.flatnonzero((bound > 0.0) & ~(np.abs(err) <= bound))
            if bad.size:
                i = int(bad[0])
                return (f'{kind} tolerance violated: joint {i} {field} error {err[i]:.6g} '
                        f'(bound {bound[i]:.6g})')
        return None

    def check_path(self, desired, actual) -> str | None:
        """None if ``actual`` is inside the path tolerance about ``desired``, else why not.

        Parameters
        ----------
        desired : Reference or sequence (q, q_dot[, q_ddot])
        actual : sequence (q[, q_dot[, q_ddot]])
            Entries that are missing or None are not checked.
        """
        return self._check(self.path, 'path', desired, actual)

    def check_goal(self, desired, actual) -> str | None:
        """None if ``actual`` is inside the goal tolerance about ``desired``, else why not."""
        return self._check(self.goal, 'goal', desired, actual)

    def outcome(self, t: float, end_time: float, desired, actual) -> Outcome | None:
        """Decide the goal's result at time ``t``, or None while it runs (JTC's ``update``).

        Before ``end_time`` (the last point's time): ``PATH_TOLERANCE_VIOLATED`` if the path
        tolerance is violated. From then on: ``SUCCESSFUL`` inside the goal tolerance;
        ``GOAL_TOLERANCE_VIOLATED`` once ``t - end_time > goal_time`` (with ``goal_time > 0``)
        outside it.
        """
        if t < end_time:
            why = self.check_path(desired, actual)
            return None if why is None else Outcome(PATH_TOLERANCE_VIOLATED, why)
        why = self.check_goal(desired, actual)
        if why is None:
            return Outcome(SUCCESSFUL, 'goal reached')
        late = t - end_time
        if self.goal_time > 0.0 and late > self.goal_time:
            return Outcome(GOAL_TOLERANCE_VIOLATED, f'{why} {late:.3f} s after the end of the '
                           f'trajectory (goal_time_tolerance {self.goal_time} s)')
        return None
