"""The ``adaptive_controller`` node: one adaptive law, event-driven on each JointState.

The ROS wiring of a :class:`~adaptive_control.nodes.session.ControlSession` (which holds the
per-sample logic: law, reference, validation, resume and restarts, law swap, dt, divergence
guard, clipping, watchdog decisions; ROS-free, unit-tested). Here: topics, parameters,
timers, the loop and diagnostics. One torque per received state, computed at the state's
stamp (exactly the protocol of :func:`adaptive_control.simulate.simulate`). The torque is
published first, then ``theta_hat``, the reference and the law's internals.

Topics (all remappable):

- subscribes ``joint_states`` (sensor_msgs/JointState; joints mapped by name, in any order;
  joints besides ``joint_names``, as a ``joint_state_broadcaster`` names them, are ignored and
  counted: ``with_extra_joints`` in the ``input`` diagnostics, their names in its message);
- serves ``~/reset`` (std_srvs/Trigger: clear a latched FAULT);
- with ``reference: trajectory``: ``~/joint_trajectory`` (trajectory_msgs/JointTrajectory) and
  the ``~/follow_joint_trajectory`` action (control_msgs, when built), with the semantics of
  ros2_controllers' joint_trajectory_controller
  (:class:`~adaptive_control.nodes.trajectory_server.TrajectoryServer`); a goal running when
  the joint states stop (a watchdog trip, or the end of the plant's run) is aborted
  (``INVALID_GOAL``) and its desired position held; goals and topic trajectories are taken
  only while active and after the first state of the activation (else rejected, refused,
  with a log line saying why); a non-zero ``header.stamp`` is ROS time (the clock of the
  joint states' stamps), placed on the controller's time through the stamp at activation;
- publishes ``joint_torques`` (std_msgs/Float64MultiArray, labels ``tau_<joint>``, in the
  order of ``command_joints``: a forward command controller's ``joints``; remap it, e.g.
  ``-r joint_torques:=/effort_controller/commands``), ``~/theta_hat`` (labels: the model's
  parameter names, ``theta_1 .. theta_9`` for the paper's arm), ``~/reference``
  (sensor_msgs/JointState: position = q_d, velocity = q_d_dot, effort = q_d_ddot, same stamp
  as the state it answers),
  ``~/internals`` (labels = ``law.signal_names`` + ``stamp, dt, compute_time, tau_cmd_1 ..
  tau_cmd_n, fault``; ``stamp`` is the state's stamp in seconds, the law's ``t`` counts from
  the activation; ``~/internals`` and ``~/theta_hat`` at every ``publish.internals_every``-
  and ``publish.theta_hat_every``-th answered state, the first included, default every one;
  the messages are laid out and serialised once, per sample only their numbers change:
  :mod:`adaptive_control.nodes.messages`) and ``diagnostics``
  (diagnostic_msgs/DiagnosticArray every ``diagnostics_period``: compute time and input
  period p50/p99/max, deadline misses, lost states, rejected inputs per kind, the safety
  state; at once on every watchdog trip, resume, fault and reset).

Time and reference (:mod:`adaptive_control.nodes.session`): the law's time ``t`` counts from
the activation, the first accepted state (``t = seconds(stamp - stamp at activation)`` from
integer nanoseconds, so that any stamp epoch gives the same run: ROS time, ``/clock``, 0);
``dt`` is the stamp difference. ``reference``: ``builtin`` the SPEC 3 trajectory (from
``trajectory.q0_deg``, or with ``trajectory.start: measured`` from the posture at
activation), ``hold`` the posture at activation, ``trajectory`` that posture until a goal.
``applied_torque: commanded`` (and any JointState without efforts): the law's
``tau_applied`` is the torque last published, clipped at ``tau_max``.

Lifecycle (a managed node, ``rclpy.lifecycle``, as ros2_control controllers are; the
``~/change_state`` and ``~/get_state`` services of lifecycle_msgs): the parameters and the
model are read and checked when the node is built (as before: a bad start-up set fails
there, naming the parameter); ``configure`` checks the values in force again as a whole;
``activate``: the next accepted state is the activation (time origin, posture, a new stream
of stamps, the law reset with ``theta_hat0``, the watchdog re-armed from it); ``deactivate``
aborts a running trajectory goal (``INVALID_GOAL``, as joint_trajectory_controller does),
publishes the safe torque once (marked as the watchdog's) and then answers no state (they
are counted, ``states_inactive`` in the ``safety`` diagnostics); the watchdog sleeps while
not active. ``autostart`` (default true) configures and activates at start, so that
``ros2 run`` and the launch files work as before.

The robot (read-only): ``robot`` (a shipped name, default the paper's arm), ``urdf`` (a
path) or ``robot_description`` (the URDF text); its model gives the joints, the parameters
and every label (:mod:`adaptive_control.config.robot`).

Parameters: :data:`adaptive_control.config.controller.SCHEMA` (reference:
``docs/parameters.md``); the deployment data (arm, gains, trajectory) default to the shipped
``config/paper.yaml`` for the paper's arm, and to ``config/arm.yaml`` expanded for the model
for any other robot (per-joint and per-parameter arrays of the model's lengths). Unknown or
mistyped overrides, and bad values, fail at start-up naming
the parameter and where it was given: the params file or the command line
(:func:`~adaptive_control.nodes.common.startup_values`). Each change is validated in the
on-set callback (registered before the parameters are declared) by building the whole
candidate :class:`~adaptive_control.config.controller.ControllerConfig`; a rejection
carries the ``ValueError`` text as the reason. Accepted changes are applied in the post-set
callback by the parameter's ``group``: ``law`` -> a new law, reset at the next sample with the
old ``theta_hat``; ``gains`` -> ``law.configure(p)``; ``trajectory`` -> a new reference; the
others -> the matching piece of the session or the node.

Safety (the session and :mod:`adaptive_control.nodes.safety` hold the logic):

- a rejected state gets no torque, a warning rate-limited per kind (1/s, with the number
  suppressed) and a count per kind in the ``input`` diagnostics;
- watchdog: armed once two valid states come within the timeout of each other. Then no valid
  state for ``watchdog.timeout`` (wall clock) -> the ``safe_torque`` is published and an
  ERROR diagnostic goes out at once; a non-zero safe torque is re-published every
  ``watchdog.timeout`` while stale; such a torque answers no state and carries a second
  layout dimension labelled ``watchdog_safe_torque`` (the plant reads ``dim[0]`` only). In
  lock-step (``watchdog.mode``: ``auto`` = the state source also publishes ``/clock``) the
  plant waits for our torque, and a torque sent unasked would be taken as the answer to the
  *next* state: the watchdog then waits ``watchdog.lockstep_timeout`` and only reports; if by
  then no node publishes the states any more (the plant removes its publisher at the end of
  its run), that is the end of the run: an info line, no trip;
- resume, restarts and the divergence guard: see :mod:`adaptive_control.nodes.session`;
  ``~/reset`` clears a FAULT, the law restarts at the next state;
- the log lines after each watchdog trip (``joint states resumed``, ``law ... restarted``)
  are rate-limited like the input warnings (1/s per kind, with the number suppressed);
- nothing raised in a callback stops the node (it is logged; from the law: a FAULT).

A restarted controller process starts like the first one: a fresh law, reset at the first
state it gets, from ``theta_hat0``.

Timing: ``compute_time`` is callback entry to torque published; ``input_period`` is the
time between two state callbacks; a deadline miss is a compute time above one period
(``1 / rate``), which means something in real time only: in lock-step the plant waits for
each torque, so there is no deadline (the run summary then gives no deadline misses, and the
diagnostics do not warn about them). The state-to-torque latency (state published to torque
received, one clock) is measured by ``sim_plant`` and is in its diagnostics: rclpy's
EventsExecutor, the only executor that holds 1 kHz here, cannot deliver the DDS source
timestamp (MessageInfo) to a callback (``SystemError: null argument to internal routine``).
"""
from __future__ import annotations

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from ..laws import make_law
from ..timebase import period_ns, seconds, stamp_ns
from ..config.robot import load_model, torque_labels
from ..trajectory import Trajectory
from .common import (QOS_STREAM, ROS_BUILTIN_PARAMETERS, declare_parameters, labelled_layout,
                     ok, percentiles_us, plain, run_node_with_loop, startup_values, sweep,
                     wait_for_all_acked, write_summary)
from ..config.controller import NODE_NAME, SCHEMA, ControllerConfig, controller_defaults
from .messages import Decimator, InternalsMessage, LabelledArray, ReferenceMessage
from .safety import FAULT, OK, STALE, SafetyConfig
from .session import ControlSession
from .timing import TimingStats
from .validation import REJECT_KINDS, InputLimits, InvalidSample

#: ``layout.dim[1].label`` of a torque the watchdog published unasked (it answers no state)
SAFE_TORQUE_MARK = 'watchdog_safe_torque'


def changed_parameters(params, current: dict) -> list:
    """Return the parameters of ``params`` whose value differs from ``current[name]``.

    Setting a parameter to the value it has (``ros2 param load`` of an unchanged file sets
    every parameter) is then a no-op: no law swap or rebuild, no log line.
    """
    return [p for p in params if p.name not in current or plain(p.value) != current[p.name]]


def publish_raw_or_message(publisher, handle, msg) -> None:
    """``publisher.publish(msg)``; serialised bytes go straight to the handle's ``publish_raw``.

    What ``Publisher.publish`` does with bytes (under the handle's lock), without its per-call
    type dispatch; ``handle`` is ``publisher.handle``, looked up once.
    """
    if msg.__class__ is bytes:
        with handle:
            handle.publish_raw(msg)
    else:
        publisher.publish(msg)


def labels(prefix: str, n: int) -> tuple[str, ...]:
    """``prefix_1 .. prefix_n`` (labels of the law's demand in the internals)."""
    return tuple(f'{prefix}_{i + 1}' for i in range(n))


class AdaptiveControllerNode(LifecycleNode):
    """See the module docstring."""

    def __init__(self):
        super().__init__(NODE_NAME)
        # the start-up set (the robot's defaults + every override) is validated as a whole
        # before the parameters are declared: the error names the offending parameter and its
        # source
        self._startup_values, _, self._defaults = startup_values(
            self, SCHEMA, controller_defaults, ControllerConfig)
        self._declaring = True
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._values = declare_parameters(self, SCHEMA, self._defaults)
        self._declaring = False
        cfg = ControllerConfig(self._values)
        self.model = cfg.model
        self.joint_names = list(cfg.joint_names)
        self.session = ControlSession(cfg.law, cfg.trajectory, cfg.period_ns, self.joint_names,
                                      cfg.limits, cfg.safety, reference=cfg.reference,
                                      start=cfg.trajectory_start,
                                      applied_torque=cfg.applied_torque)
        self.command_joints = list(cfg.command_joints)
        self._cmd_index = None
        self._skip_stale = cfg.skip_stale
        self.states_skipped = 0
        self.torques_published = 0         # every torque message (answers, repeats, safe)
        self._state_callbacks = 0
        self.stats = TimingStats()
        try:
            self._clock_topic = self.resolve_topic_name('clock')
        except Exception:  # older rclpy
            self._clock_topic = '/clock'

        self.torque_pub = self.create_publisher(Float64MultiArray, 'joint_torques', QOS_STREAM)
        self.theta_pub = self.create_publisher(Float64MultiArray, '~/theta_hat', QOS_STREAM)
        self.ref_pub = self.create_publisher(JointState, '~/reference', QOS_STREAM)
        self.internals_pub = self.create_publisher(Float64MultiArray, '~/internals',
                                                   QOS_STREAM)
        self.diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # the per-sample publishes: (publisher, its handle), looked up once
        self._torque_out = (self.torque_pub, self.torque_pub.handle)
        self._theta_out = (self.theta_pub, self.theta_pub.handle)
        self._ref_out = (self.ref_pub, self.ref_pub.handle)
        self._internals_out = (self.internals_pub, self.internals_pub.handle)
        self.state_sub = self.create_subscription(JointState, 'joint_states', self._on_state,
                                                  QOS_STREAM)
        self.reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)
        self.session.reset_name = self.reset_srv.srv_name
        self.diag_timer = self.create_timer(cfg.diagnostics_period, self._publish_diagnostics)
        self.goals = None
        if cfg.reference == 'trajectory':
            from .trajectory_server import TrajectoryServer
            s = self.session
            limits = self.model.limits
            self.goals = TrajectoryServer(
                self, self.joint_names, limits.lower, limits.upper, now=lambda: s.last_t,
                get_active=lambda: s.trajectory,
                set_active=lambda active: setattr(s, 'trajectory', active),
                ready=self._goals_refused_because, stamp_time=self._controller_time)
        self._tau_msg = Float64MultiArray()
        self._safe_msg = Float64MultiArray()
        self._set_torque_layout()
        # built once, refilled per sample (nodes/messages.py); internals and theta_hat at
        # publish.internals_every / publish.theta_hat_every
        self._theta = LabelledArray(self.model.param_names)
        self._ref = ReferenceMessage(self.joint_names)
        self._set_internals_layout()
        self._internals_due = Decimator(cfg.internals_every)
        self._theta_due = Decimator(cfg.theta_hat_every)
        safety = self.session.safety
        self.get_logger().info(
            f'law {self.session.law.name}, rate {cfg.rate:g} Hz; states from '
            f'{self.state_sub.topic_name}, torques to {self.torque_pub.topic_name}; watchdog '
            f'{safety.mode} ({safety.timeout * 1e3:g} ms real time, '
            f'{safety.lockstep_timeout:g} s lock-step), safe torque {list(safety.safe_torque)}')
        self.active = False             # lifecycle: states are answered only while active
        self.states_inactive = 0        # states that came while not active (not answered)
        if cfg.autostart:
            self.trigger_configure()
            self.trigger_activate()

    # --- lifecycle --------------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        """Check the parameters in force (model and all) as a whole; FAILURE names the problem."""
        try:
            ControllerConfig(dict(self._values))
        except (ValueError, TypeError, KeyError) as exc:
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Answer states again; the next accepted state is the activation (time, posture)."""
        self.session.activate()
        self.active = True
        return TransitionCallbackReturn.SUCCESS

    def _goals_refused_because(self) -> str | None:
        """None while trajectory goals are taken, else why.

        Taken while active, from the first state after the activation on, while the states
        come: not in FAULT, not while the watchdog is STALE, not after the lock-step stream
        ended (until a new one begins).
        """
        if not self.active:
            try:
                state = self._state_machine.current_state[1]
            except (AttributeError, IndexError, TypeError):  # rclpy without it
                state = 'not active'
            return (f'the controller is not active (lifecycle state {state}): goals are taken '
                    'only while it is active')
        s = self.session
        if s.activation_ns is None:
            return ('the controller has had no joint state since its activation: its time '
                    '(and the posture a goal starts from) begins at the first one')
        state = s.state
        if state == FAULT:
            return (f'the controller is in FAULT ({s.fault.describe()}), publishing the safe '
                    f'torque: call {self.reset_srv.srv_name} first')
        if state == STALE:
            return ('the joint states stopped (watchdog STALE): no goal can be followed until '
                    'they resume')
        if s.stream_ended:
            return ('the joint states ended (no node publishes them any more: the plant '
                    'finished its run): no goal can be followed until a new stream begins')
        return None

    def _controller_time(self, stamp_ns: int) -> float:
        """Return the controller's time (s) of a ROS time ``stamp_ns``: since the activation."""
        return seconds(stamp_ns - self.session.activation_ns)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """Abort a running goal; publish the safe torque once (marked); answer no state."""
        self.active = False
        if self.goals is not None:
            self.goals.abort('the controller was deactivated while the goal ran')
        self._publish_safe(self.session.safe_torque_now(time.perf_counter_ns()))
        self.get_logger().info(f'deactivated: safe torque {list(self.session.safety.safe_torque)}'
                               ' published; joint states are not answered until activated')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        if self.active:
            self.active = False
            self._publish_safe(self.session.safe_torque_now(time.perf_counter_ns()))
        return TransitionCallbackReturn.SUCCESS

    @property
    def law(self):
        """The law in force."""
        return self.session.law

    # --- parameters -------------------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        """Validate the whole candidate configuration; the reason names the parameter."""
        if self._declaring and all(plain(p.value) == self._startup_values.get(p.name)
                                   for p in params):
            return SetParametersResult(successful=True)  # the start-up set, validated above
        unknown = [p.name for p in params if p.name not in SCHEMA
                   and p.name not in ROS_BUILTIN_PARAMETERS]
        if unknown and not self._declaring:
            return SetParametersResult(successful=False,
                                       reason=f'unknown parameter(s) {unknown}')
        cand = dict(self._startup_values if self._declaring else self._values)
        cand.update({p.name: plain(p.value) for p in params})
        try:
            ControllerConfig(cand)
        except (ValueError, TypeError, KeyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params) -> None:
        """Apply accepted changes; they take effect at the next sample."""
        if self._declaring:
            return
        params = changed_parameters(params, self._values)
        if not params:
            return
        try:
            self._apply(params)
        except Exception as exc:  # validated in the on-set callback: should not happen
            self.get_logger().error(f'could not apply {[p.name for p in params]}: '
                                    f'{type(exc).__name__}: {exc}')

    def _apply(self, params) -> None:
        names = [p.name for p in params]
        v = self._values
        v.update({p.name: plain(p.value) for p in params})
        groups = {SCHEMA[n].group for n in names if n in SCHEMA}
        s = self.session
        if 'law' in groups:
            s.swap_law(make_law(v['law'], v, load_model(v)))
            self.get_logger().info(f"law := {v['law']} (from the next sample, theta_hat "
                                   'carried over)')
        elif 'gains' in groups:
            s.configure_gains(v, lambda: make_law(v['law'], v, load_model(v)))
            self.get_logger().info(f'gains changed: {names}')
        if 'trajectory' in groups:
            s.set_trajectory(Trajectory.from_params(v, len(self.joint_names)))
        if 'applied_torque' in groups:
            s.set_applied_torque(v['applied_torque'])
        if 'input_limits' in groups:
            s.set_limits(InputLimits.from_params(v))
        if 'joints' in groups:
            self.joint_names = [str(n) for n in v['joints']]
            self.command_joints = [str(n) for n in v['command_joints']]
            self._ref.set_joint_names(self.joint_names)
            s.set_joint_names(self.joint_names)
            self._set_torque_layout()
        if 'skip_stale' in groups:
            self._skip_stale = v['skip_stale']
        if 'rate' in groups:
            s.period_ns = period_ns(v['rate'])
        if 'diagnostics' in groups:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(v['diagnostics_period'],
                                                self._publish_diagnostics)
        if 'safety' in groups:
            s.set_safety(SafetyConfig.from_params(v))
        if 'publish' in groups:
            self._internals_due.set_every(v['publish.internals_every'])
            self._theta_due.set_every(v['publish.theta_hat_every'])

    def _set_torque_layout(self) -> None:
        """Labels of the torque messages, in ``command_joints`` order (and that order)."""
        order = [self.joint_names.index(j) for j in self.command_joints]
        self._cmd_index = None if order == list(range(len(order))) else order
        names = torque_labels(self.command_joints)
        self._tau_msg.layout = labelled_layout(names)
        # a safe torque of the watchdog answers no state: marked by a second, empty dimension
        # (the plant reads dim[0] only), so a reader of the bag can tell it from the answers
        safe_layout = labelled_layout(names)
        safe_layout.dim.append(MultiArrayDimension(label=SAFE_TORQUE_MARK, size=0, stride=0))
        self._safe_msg.layout = safe_layout
        self._tau = LabelledArray(names)      # the answers' bytes, built once (messages.py)

    def _set_internals_layout(self) -> None:
        self._internals = InternalsMessage(self.law.signal_names, len(self.joint_names))

    # --- control ---------------------------------------------------------------------------
    def _newest(self, msg: JointState) -> JointState:
        """Return the newest state waiting in the subscription's queue (``msg`` if none).

        When the controller falls behind (real time on a loaded machine), answering every
        queued state would answer each one late; skipping to the newest keeps the latency at
        one compute time. Skipped states are counted (``states_skipped``). In lock-step there
        is never more than one state in flight, so nothing is skipped.
        """
        if not self._skip_stale:
            return msg
        sub = self.state_sub
        try:
            handle = sub.handle
            take, msg_type, raw = handle.take_message, sub.msg_type, sub.raw
            while True:
                with handle:
                    taken = take(msg_type, raw)
                if taken is None:
                    return msg
                msg = taken[0]
                self.states_skipped += 1
        except (AttributeError, TypeError):  # rclpy without this API: no skipping
            self._skip_stale = False
            return msg

    def _on_state(self, msg: JointState) -> None:
        """State callback: :meth:`_handle_state`; nothing raised here stops the node."""
        if not self.active:
            self.states_inactive += 1
            return
        try:
            self._handle_state(msg)
        except Exception as exc:
            if not ok():
                return  # shutting down: publishers may be gone
            try:
                self._publish_safe(self.session.callback_error(exc, time.perf_counter_ns()))
                self.get_logger().error(f'error in the state callback ({type(exc).__name__}: '
                                        f'{exc}): FAULT, safe torque published',
                                        throttle_duration_sec=1.0)
            except Exception:  # noqa: S110 (nothing more can be done here)
                pass

    def _in_command_order(self, tau) -> list:
        """``tau`` (the law's joint order) in ``command_joints`` order."""
        index = self._cmd_index
        return tau if index is None else [tau[i] for i in index]

    def _publish_tau(self, tau) -> None:
        # Messages are built once and refilled: construction costs as much as a publish.
        publish_raw_or_message(*self._torque_out, self._tau.fill(self._in_command_order(tau)))
        self.torques_published += 1

    def _publish_safe(self, tau) -> None:
        """Publish a safe torque, unasked (watchdog; marked, see :data:`SAFE_TORQUE_MARK`)."""
        self._safe_msg.data = self._in_command_order(tau)
        self.torque_pub.publish(self._safe_msg)
        self.torques_published += 1

    def _log_messages(self) -> None:
        logger = self.get_logger()
        for level, text in self.session.take_messages():
            # one call site per severity: rclpy refuses another severity at the same call site
            if level == 'error':
                logger.error(text)
            elif level == 'warn':
                logger.warn(text)
            else:
                logger.info(text)

    def _handle_state(self, msg: JointState) -> None:
        t0 = time.perf_counter_ns()
        self._state_callbacks += 1
        skipped0 = self.states_skipped
        msg = self._newest(msg)
        skipped = self.states_skipped - skipped0
        stamp = msg.header.stamp
        s = self.session
        try:
            sample = s.check(msg.name, msg.position, msg.velocity, msg.effort,
                             stamp_ns(stamp.sec, stamp.nanosec), stamp.nanosec, skipped)
        except InvalidSample as exc:
            tau = s.rejected(exc, t0)
            if tau is not None:     # a repeated state (lock-step retry): the same torque
                self._publish_tau(tau)
            else:
                self._log_messages()
            return
        a = s.step(sample, t0, skipped, self._clock_published)
        self._publish_tau(a.tau)
        compute = time.perf_counter_ns() - t0
        self.stats.add(compute, a.period_in, s.period_ns)
        if a.law_swapped:
            self._set_internals_layout()
        if self._theta_due.due():
            publish_raw_or_message(*self._theta_out, self._theta.fill(a.theta_hat))
        ref = a.ref
        publish_raw_or_message(*self._ref_out,
                               self._ref.fill(stamp, ref.q_d, ref.q_d_dot, ref.q_d_ddot))
        if self._internals_due.due():
            publish_raw_or_message(*self._internals_out, self._internals.fill_sample(
                a.signals, a.stamp, a.dt, compute * 1e-9, a.tau_cmd, s.guard.latched))
        if self.goals is not None:   # feedback, tolerances and the end of a running goal
            self.goals.update(a.t, a.ref, sample.q, sample.q_dot)
        if a.safety_changed:
            self._log_messages()
            self._publish_safety_now()
        elif s.has_messages:
            self._log_messages()

    def _on_reset(self, request, response):
        """``~/reset``: clear a latched FAULT; the law restarts at the next state."""
        cleared, response.message = self.session.reset_fault()
        response.success = True
        if cleared:
            self.get_logger().info(response.message)
            self._publish_safety_now()
        return response

    # --- watchdog ---------------------------------------------------------------------------
    def _clock_published(self) -> bool:
        """Something publishes ``/clock``: the plant runs in lock-step (``watchdog.mode`` auto)."""
        try:
            return self.count_publishers(self._clock_topic) > 0
        except Exception:
            return False

    def _states_published(self) -> bool:
        """Return whether some node publishes the state topic (in lock-step: else the run ended)."""
        try:
            return self.count_publishers(self.state_sub.topic_name) > 0
        except Exception:
            return True

    def check_watchdog(self, now_ns: int | None = None) -> None:
        """Trip the watchdog when no valid state came for the timeout (called by the loop)."""
        if not self.active:
            return
        now = time.perf_counter_ns() if now_ns is None else now_ns
        action = self.session.check_watchdog(now, self._clock_published, self._states_published)
        if action.publish_safe:
            self._publish_safe(self.session.safe_torque_now(now))
        if action.safety_changed and self.goals is not None \
                and self.session.watchdog.state != OK:
            # the states stopped (watchdog trip, or the stream ended): a goal cannot go on
            self.goals.abort('the joint states stopped while the goal ran (watchdog '
                             f'{self.session.watchdog.state})')
        if action.safety_changed:
            self._log_messages()
            self._publish_safety_now()

    # --- main loop --------------------------------------------------------------------------
    def run(self, executor) -> int:
        """Spin until SIGINT/SIGTERM (called by :func:`run_node_with_loop`).

        ``spin_once`` with a short timeout; when it returned without a state callback, the
        state queue is swept (a missed EventsExecutor event would otherwise stall lock-step);
        then the watchdog is checked.
        """
        executor.add_node(self)
        try:
            while ok():
                n0 = self._state_callbacks
                executor.spin_once(timeout_sec=self.session.poll_timeout())
                if self._state_callbacks == n0:
                    self.idle()
                else:
                    self.check_watchdog()
        finally:
            executor.remove_node(self)
        return 0

    def idle(self) -> None:
        """Take the states waiting without an executor event, then check the watchdog.

        For when a wait saw no state (see :func:`~adaptive_control.nodes.common.sweep`).
        Called by :meth:`run`, and by the plant's loop when both run in one process
        (``composed``).
        """
        sweep(self.state_sub, self._on_state)
        self.check_watchdog()

    # --- diagnostics ------------------------------------------------------------------------
    def safety_state(self) -> str:
        return self.session.state

    def _safety_status(self) -> DiagnosticStatus:
        s, hw = self.session, self.get_name()
        wd, safety, fault = s.watchdog, s.safety, s.fault
        state = s.state
        reactions = wd.reactions_ns
        if state == FAULT:
            level = DiagnosticStatus.ERROR
            message = (f'FAULT: {fault.describe()}; safe torque '
                       f'{list(safety.safe_torque)} until {self.reset_srv.srv_name}')
        elif state == STALE:
            level = DiagnosticStatus.ERROR
            age = wd.age_ns(time.perf_counter_ns()) or 0
            message = (f'STALE: no valid joint state for {age * 1e-6:.1f} ms'
                       + (' (lock-step: no torque published)' if s.lockstep else
                          f'; safe torque {list(safety.safe_torque)}'))
        elif state == OK:
            level = DiagnosticStatus.OK
            message = 'OK'
        else:
            level = DiagnosticStatus.OK
            message = ('not armed: waiting for joint states at the control rate'
                       if wd.trips == 0 else 'joint states resumed (re-arming)')
        values = {
            'state': state, 'watchdog_mode': 'lockstep' if s.lockstep else 'realtime',
            'watchdog_timeout_ms': wd.timeout_ns * 1e-6,
            'watchdog_lockstep_timeout_s': safety.lockstep_timeout,
            'watchdog_trips': wd.trips,
            'watchdog_reaction_last_ms': reactions[-1] * 1e-6 if reactions else math.nan,
            'watchdog_reaction_max_ms': max(reactions) * 1e-6 if reactions else math.nan,
            'stream_restarts': s.stream_restarts, 'safe_torques': s.safe_torques,
            'fault': fault.describe() if fault else '',
            'fault_signal': fault.signal if fault else '',
            'fault_value': fault.value if fault else '',
            'faults': s.guard.faults, 'resets': s.resets,
            'torques_clipped': s.torques_clipped, 'callback_errors': s.callback_errors,
            'lifecycle': 'active' if self.active else 'inactive',
            'states_inactive': self.states_inactive,
        }
        return DiagnosticStatus(level=level, name=f'{hw}: safety', message=message,
                                hardware_id=hw,
                                values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])

    def _publish_safety_now(self) -> None:
        """Publish the safety status alone, at once (a transition must not wait for 1 Hz)."""
        arr = DiagnosticArray(status=[self._safety_status()])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)

    def _publish_diagnostics(self) -> None:
        s = self.session
        w = self.stats.take_window()
        c50, c99, cmax = percentiles_us(w['compute'])
        p50, p99, pmax = percentiles_us(w['period'])
        n = len(w['compute'])
        total = self.stats.samples
        miss_pct = 100.0 * self.stats.deadline_misses / total if total else 0.0
        window_pct = 100.0 * w['misses'] / n if n else 0.0
        level = DiagnosticStatus.OK
        message = f'{self.law.name}: {n} samples in the last period'
        if n == 0:
            message = f'{self.law.name}: no joint states'
        if (window_pct > 1.0 and not s.lockstep) or s.non_finite_torques:
            level = DiagnosticStatus.WARN
            message += (f', {window_pct:.1f} % deadline misses' if not s.lockstep else
                        ', non-finite torques')
        timing = {
            'law': self.law.name, 'samples': total, 'window_samples': n,
            'compute_time_p50_us': c50, 'compute_time_p99_us': c99, 'compute_time_max_us': cmax,
            'input_period_p50_us': p50, 'input_period_p99_us': p99, 'input_period_max_us': pmax,
            'deadline_us': s.period_ns * 1e-3, 'deadline_misses_window': w['misses'],
            'deadline_misses': self.stats.deadline_misses,
            'deadline_miss_percent': round(miss_pct, 3),
            'states_skipped': self.states_skipped, 'states_lost': s.states_lost,
            'non_finite_torques': s.non_finite_torques, 'law_swaps': s.swaps,
        }
        validator = s.validator
        inputs = {f'rejected_{k}': validator.counts[k] for k in REJECT_KINDS}
        inputs['accepted'] = validator.accepted
        inputs['with_extra_joints'] = validator.with_extra_joints
        in_level = DiagnosticStatus.WARN if validator.rejected else DiagnosticStatus.OK
        in_message = f'{validator.rejected} joint states rejected'
        if validator.extra_joints:
            in_message += (f'; {validator.with_extra_joints} named joints not controlled '
                           f'here, ignored: {validator.extra_joints}')
        hw = self.get_name()
        arr = DiagnosticArray(status=[
            DiagnosticStatus(level=level, name=f'{hw}: timing', message=message, hardware_id=hw,
                             values=[KeyValue(key=k, value=str(v)) for k, v in timing.items()]),
            DiagnosticStatus(level=in_level, name=f'{hw}: input', hardware_id=hw,
                             message=in_message,
                             values=[KeyValue(key=k, value=str(v)) for k, v in inputs.items()]),
            self._safety_status(),
        ])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)

    def close(self) -> None:
        """Log the whole-run timing summary (called once at shutdown)."""
        # the last answers reach every reader (plant, recorder) before the writers go away
        wait_for_all_acked([self.torque_pub, self.theta_pub, self.ref_pub,
                            self.internals_pub], 1.0)
        if self.stats.samples:
            s = self.session
            wd = s.watchdog
            reaction = (f', reaction max {max(wd.reactions_ns) * 1e-6:.2f} ms'
                        if wd.reactions_ns else '')
            # plain stderr: rosout may be gone
            print(f'[INFO] [{self.get_name()}]: run summary: {self.torques_published} samples '
                  f'published ({self.stats.samples} states answered, {s.repeated_answers} '
                  f'repeated answers, {s.watchdog_torques} watchdog safe torques); '
                  f'{self.stats.summary(with_count=False, deadlines=not s.lockstep)}; '
                  f'states skipped (stale) {self.states_skipped}; states lost '
                  f'{s.states_lost}; law swaps {s.swaps}; watchdog trips {wd.trips}'
                  f'{reaction}; law restarts {s.stream_restarts}; faults '
                  f'{s.guard.faults}; resets {s.resets}; torques clipped '
                  f'{s.torques_clipped}; safe torques {s.safe_torques}'
                  + (f'; state streams ended {s.streams_ended}' if s.lockstep else ''),
                  file=sys.stderr, flush=True)
            write_summary(self.get_name(), {
                'end': 'stopped', 'law': s.law.name, 'samples_published': self.torques_published,
                'states_answered': self.stats.samples, 'repeated_answers': s.repeated_answers,
                'watchdog_torques': s.watchdog_torques,
                **self.stats.values(deadlines=not s.lockstep),
                'states_skipped': self.states_skipped, 'states_lost': s.states_lost,
                'law_swaps': s.swaps, 'watchdog_trips': wd.trips,
                'watchdog_reaction_max_ms': (max(wd.reactions_ns) * 1e-6 if wd.reactions_ns
                                             else None),
                'law_restarts': s.stream_restarts, 'faults': s.guard.faults,
                'resets': s.resets, 'torques_clipped': s.torques_clipped,
                'safe_torques': s.safe_torques,
                'streams_ended': s.streams_ended if s.lockstep else None})


def main(args=None) -> int:
    """Entry point of the ``controller`` executable."""
    return run_node_with_loop(AdaptiveControllerNode, args, node_name=NODE_NAME, graceful=True)


if __name__ == '__main__':
    sys.exit(main())
