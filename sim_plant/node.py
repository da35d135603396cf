"""The ``sim_plant`` node: a simulated arm on the ROS graph.

A thin wrapper over a plant of :mod:`adaptive_control.plants` (the integrators the offline
simulator uses too), chosen by ``engine``: ``builtin`` (the compiled closed form of the
paper's arm; Pinocchio for a URDF robot), ``pinocchio`` (RK4 of ``pinocchio.aba``, ``substeps``
steps per period) or ``mujoco`` (MuJoCo loading the URDF, at the fixed timestep
``1 / (rate * substeps)``, finer than the control period). The robot: ``robot``, ``urdf`` or
``robot_description`` (as the controller's); it is published once on ``robot_description``
(std_msgs/String, transient local, the URDF text). The torque is saturated at ``tau_max``
(default: the URDF's effort limits) with ``saturate``. ``payload.mass`` adds a mass on a link
at ``payload.time`` (any engine; :func:`adaptive_control.plants.payload_change`).

Sample ``k`` has ``header.stamp = k * period_ns(rate)`` (simulated
time); ``effort`` is the torque *applied* (after saturation) during the period that ended at
that stamp, zeros at sample 0.

Modes (parameter ``mode``):

- ``realtime`` -- a 1 kHz wall timer; each tick integrates the latest torque received over
  one period and publishes the new state. No torque for ``torque_timeout`` seconds -> zero
  torque and a warning. Per tick the node counts ticks without a new torque (``missed``)
  and extra torques (``late``); both are in its diagnostics.
- ``lockstep`` -- publish ``/clock`` and state ``k``, wait for the torque answering it,
  ``Plant.step(tau, dt)``, repeat as fast as the graph allows. Exactly the protocol of
  :func:`adaptive_control.simulate.simulate`, so the numbers equal the offline run.

Start-up: before sample 0 the node waits (``wait_for_controller`` seconds) until a node that
subscribes the state topic also publishes the torque topic, both endpoints are matched and
``min_subscribers`` readers of the state topic are matched (e.g. 2 with a recorder). While it
waits (every 5 s) and when it gives up it says what is missing, naming the nodes the graph
shows on both topics (a controller that is there while the recorder is not is named).
In lock-step, a state whose torque has not come within ``lockstep_retry`` seconds is
published again (the controller answers a repeated stamp with the torque it already computed).
When the first copy's answer was only late, that state gets two answers: the second is dropped
(equal to the first, bit for bit, and before the next state's answer), not applied to the next
state.

Topics (remappable): publishes ``joint_states`` (sensor_msgs/JointState), ``clock``
(rosgraph_msgs/Clock, lock-step only), ``diagnostics``; subscribes ``joint_torques``
(std_msgs/Float64MultiArray, labels ``tau_<joint>``).

``duration > 0``: after sample ``N = round(duration * rate)`` (``N + 1`` samples, like the
simulator) the node waits until its readers have acknowledged the last states, then removes
its ``joint_states`` and ``clock`` publishers from the graph at once (the end of the run, as
the other nodes see it: the controller's lock-step watchdog then takes the end of the states
for the end of the run, not for a stalled plant), logs a summary and exits 0. The summary's
wall time and steps/s cover sample 0 to the last torque; the end-of-run wait is given apart.

Real time: the diagnostics and the summary give the *real-time factor* (simulated time over
wall time); below 0.9 over one diagnostics period (1 s) the node warns that it falls behind
the wall clock (a descheduled or overloaded process: ticks are skipped, not caught up).

Safe behaviour when the controller dies: in real time the plant applies zero
torque ``torque_timeout`` (20 ms) after the last torque and keeps doing so until torques come
again (a restarted controller takes over at the current state; the node logs that torques
came back, and after how long: once per outage, at most once a second, counting the others);
in lock-step it waits for the torque (re-publishing the state every ``lockstep_retry``), so
the simulated arm does not move.
A torque that is not one finite value per joint labelled ``tau_<joint>`` is rejected (zero
torque, counted; the error names the joints without a torque: a controller of another robot).

Interface (parameter ``interface``): ``native`` is the above. ``ros2_control`` makes the node a
stand-in for a ros2_control robot running joint_state_broadcaster and an effort
JointGroupEffortController (forward_command_controller), for tests and demos without the C++
controller manager:

- ``joint_states`` names every model joint plus ``ros2_control.extra_joints`` (unactuated,
  position, velocity and effort 0, as the broadcaster's ``extra_joints``), in the order
  ``ros2_control.joint_order`` (``model``: the model's joints then the extra ones;
  ``reversed``, the default: that list reversed); sample ``k`` is stamped
  ``ros2_control.epoch + k * period`` (a robot's clock does not start at 0; still simulated
  time, so runs are reproducible); ``effort`` is empty with ``ros2_control.publish_effort``
  false. In lock-step ``/clock`` carries the same stamps (a simulator's clock), so a
  controller on sim time and the controller's lock-step watchdog see the sim clock.
- effort commands come on ``ros2_control.command_topic`` (default
  ``/effort_controller/commands``, the controller's ``~/commands``) as Float64MultiArray, one
  value per ``ros2_control.command_joints`` entry in that order, the layout ignored (as
  forward_command_controller does); a model joint not listed gets zero torque. A command of
  the wrong size, or with a non-finite value, is refused with an error log (at most once a
  second) and counted (``torques_rejected``); the torque applied before is held (what the
  hardware's command interfaces do), in real time until ``torque_timeout`` after the last
  applied command (then zero torque, as above). In lock-step any command answers its state.
- modes, engines, start-up, duration, payload and noise are as with ``native``.

Parameters: :data:`adaptive_control.config.plant.SCHEMA` (reference:
``docs/parameters.md``), every one read-only; the deployment data (arm, rate, initial state)
default to the shipped ``config/paper.yaml``. Unknown or mistyped overrides, and bad values,
fail at start-up naming the parameter and where it was given, the params file or the command
line (exit code 2).
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from adaptive_control.nodes.common import (QOS_LATCHED, QOS_STREAM, declare_parameters,
                                           labels_of, ok, percentiles_us, run_node_with_loop,
                                           samples_ns,
                                           startup_error, startup_values, sweep,
                                           wait_for_all_acked, write_summary)
from adaptive_control.config.plant import NODE_NAME, SCHEMA, PlantConfig, plant_defaults
from adaptive_control.timebase import NS_PER_S, seconds
from adaptive_control.config.robot import torque_labels

#: real time: a real-time factor (simulated over wall time, per diagnostics period) below this
#: is warned about
RTF_WARN = 0.9


class SimPlantNode(Node):
    """See the module docstring."""

    def __init__(self):
        super().__init__(NODE_NAME)
        #: callables run when a wait for a torque saw nothing (composition: the other nodes
        #: of this process sweep their own subscriptions, see adaptive_control.nodes.composed)
        self.idle_hooks: list = []
        # unknown or mistyped overrides, bad values: fail before declaring, naming them
        _, _, defaults = startup_values(self, SCHEMA, plant_defaults, PlantConfig)
        values = declare_parameters(self, SCHEMA, defaults)
        try:
            self.cfg = PlantConfig(values)
        except ValueError as exc:
            raise startup_error(exc, NODE_NAME) from None
        cfg = self.cfg
        try:
            self.plant = cfg.make_plant()
            self._payload = cfg.make_payload_change()
        except ValueError as exc:
            raise startup_error(exc, NODE_NAME) from None
        self.rng = np.random.default_rng(cfg.noise_seed)
        self.k = 0
        self.n = cfg.n_joints
        self.torque_labels = torque_labels(cfg.joint_names)
        self.tau_cmd = np.zeros(self.n)
        self.effort = np.zeros(self.n)     # applied during the period ending at sample k
        self.torque_seq = 0                # torques received (valid or not)
        self.torque_rejects = 0
        self.last_torque_time = None       # monotonic s of the last torque
        self.payload_done = cfg.payload_time < 0.0
        self.done = False
        # statistics
        self.tick_periods_ns = samples_ns()
        self.latencies_ns = samples_ns()  # state published -> its torque received
        self._unanswered: int | None = None  # publish time (monotonic ns) of the last state
        self._diag_latency_start = 0
        self.missed = 0                    # real time: ticks without a new torque
        self.late = 0                      # real time: extra torques in one tick
        self.timeouts = 0                  # real time: ticks with zero torque (torque_timeout)
        self.retries = 0                   # lock-step: states published again
        # lock-step: answers of the state answered last that may still come (one per copy of
        # it published again), and the data of its answer; see _late_copy
        self._copies_due = 0
        self._answer_data = None
        self.late_answers = 0              # lock-step: such second answers, dropped
        self.published = 0
        self._seq_at_tick = 0
        self._last_tick_ns = None
        self._t_start = None
        self._t_end = None                 # monotonic s of the last torque of the run
        self._end_wait = None              # s from then until the last states were acked
        self._diag_last = (time.monotonic(), 0)
        self._rtf_last = None              # (monotonic s, k) at the last real-time check
        self.rtf_window = math.nan         # real-time factor over the last diagnostics period
        self.rtf_warnings = 0
        self.outages = 0                   # real time: torque timeouts ended by a torque
        self._outage_from = None           # monotonic s of the last torque before an outage
        self._outage_ticks = 0
        self._outage_longest = 0.0
        self._outage_logged = -math.inf    # monotonic s of the last "came back" message
        self._outages_unlogged = 0

        # the ros2_control interface: JointState order, stamp epoch, command mapping
        r2c = cfg.interface == 'ros2_control'
        self._epoch_ns = cfg.epoch_ns if r2c else 0
        self._order = cfg.state_order if r2c else None
        self._extra_values = [0.0] * len(cfg.extra_joints)
        self._command_index = np.array(cfg.command_index) if r2c else None
        self._n_command = len(cfg.command_joints)
        self._on_message = self._on_command if r2c else self._on_torque

        self.state_pub = self.create_publisher(JointState, 'joint_states', QOS_STREAM)
        self.clock_pub = (self.create_publisher(Clock, 'clock', QOS_STREAM)
                          if cfg.mode == 'lockstep' else None)
        self.diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # the robot, for the recorder (compare rebuilds the model from it), viewers and
        # robot_state_publisher-style consumers: latched (transient local)
        self.description_pub = self.create_publisher(String, 'robot_description',
                                                     QOS_LATCHED)
        self.description_pub.publish(String(data=cfg.model.urdf or ''))
        self.torque_sub = self.create_subscription(
            Float64MultiArray, cfg.command_topic if r2c else 'joint_torques', self._on_message,
            QOS_STREAM)
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self._msg = JointState()
        self._msg.name = cfg.state_joint_names
        if r2c:
            self.get_logger().info(
                f'ros2_control interface: {self.state_pub.topic_name} names '
                f'{cfg.state_joint_names} (effort {"on" if cfg.publish_effort else "empty"}), '
                f'stamps from {cfg.epoch_ns * 1e-9:.9f} s; effort commands on '
                f'{self.torque_sub.topic_name} for {cfg.command_joints}')
        self.get_logger().info(
            f'{cfg.mode} at {cfg.rate:g} Hz, duration '
            f"{cfg.duration:g} s{' (forever)' if cfg.n_last is None else ''}, "
            f'saturate={cfg.saturate}, substeps={cfg.substeps}; publishing '
            f'{self.state_pub.topic_name}, torques from {self.torque_sub.topic_name}')

    # --- torque input ------------------------------------------------------------------------
    def _late_copy(self, data) -> bool:
        """Lock-step: whether ``data`` is a second answer to the state answered last.

        A state published again (no torque within ``lockstep_retry``) can be answered twice:
        the first copy's answer was only late. The controller answers a repeated stamp with
        the torque it already sent, and a writer's messages arrive in order, so the next
        messages equal to that answer, as many as there were copies, are those answers:
        dropped, or each would be applied to the next state, one sample late from then on.
        A message that differs ends the wait (the second answer was lost). A real answer to
        the next state equal to the last one bit for bit is dropped too; the retry recovers
        it, a ``lockstep_retry`` later. Any other message is the answer now: its data is kept.
        """
        if self._copies_due:
            if data == self._answer_data:
                self._copies_due -= 1
                self.late_answers += 1
                return True
            self._copies_due = 0
        self._answer_data = data
        return False

    def _on_torque(self, msg: Float64MultiArray) -> None:
        if self._late_copy(msg.data):
            return
        now_ns = time.monotonic_ns()
        self.torque_seq += 1
        self.last_torque_time = now_ns * 1e-9
        if self._outage_from is not None:
            self._outage_ended()
        if self._unanswered is not None:
            # first torque after the newest state: its latency (exact when one state is in
            # flight, as in lock-step; a controller that is behind answers older states)
            self.latencies_ns.append(now_ns - self._unanswered)
            self._unanswered = None
        labels = labels_of(msg.layout)
        data = msg.data
        if (labels and labels != self.torque_labels) or len(data) != self.n \
                or not all(math.isfinite(v) for v in data):
            self.torque_rejects += 1
            self.tau_cmd = np.zeros(self.n)
            why = ''
            if labels and labels != self.torque_labels:
                missing = [j for j, lab in zip(self.cfg.joint_names, self.torque_labels)
                           if lab not in labels]
                why = (f'; the joints {missing} of robot {self.cfg.model.name!r} have no torque '
                       f'(labels {labels}; expected {self.torque_labels}): is the controller '
                       'running another robot?' if missing else
                       f'; labels {labels}, expected {self.torque_labels}')
            self.get_logger().error(
                f'invalid torque (labels {labels}, data {list(data)}): applying zero torque'
                + why, throttle_duration_sec=1.0)
            return
        self.tau_cmd = np.array(data, dtype=float)

    def _on_command(self, msg: Float64MultiArray) -> None:
        """ros2_control: an effort command, one value per ``command_joints`` entry.

        As forward_command_controller: the layout is ignored; a command of the wrong size or
        with a non-finite value is refused (error log, at most once a second) and the torque
        applied before is held -- in real time until ``torque_timeout`` after the last
        applied command. In lock-step any command answers the state.
        """
        if self._late_copy(msg.data):
            return
        now_ns = time.monotonic_ns()
        self.torque_seq += 1
        if self._unanswered is not None:
            self.latencies_ns.append(now_ns - self._unanswered)
            self._unanswered = None
        data = msg.data
        m = self._n_command
        if len(data) != m:     # each kind throttled on its own (one log call each)
            self.torque_rejects += 1
            self.get_logger().error(
                f'refused effort command on {self.torque_sub.topic_name}: command size '
                f'({len(data)}) does not match number of interfaces ({m}: '
                f'{self.cfg.command_joints}); holding the previous torque '
                f'{self.tau_cmd.tolist()}', throttle_duration_sec=1.0)
            return
        if not all(math.isfinite(v) for v in data):
            self.torque_rejects += 1
            self.get_logger().error(
                f'refused effort command on {self.torque_sub.topic_name}: non-finite value in '
                f'{list(data)}; holding the previous torque {self.tau_cmd.tolist()}',
                throttle_duration_sec=1.0)
            return
        self.last_torque_time = now_ns * 1e-9
        if self._outage_from is not None:
            self._outage_ended()
        tau = np.zeros(self.n)
        tau[self._command_index] = data
        self.tau_cmd = tau

    def _outage_ended(self) -> None:
        """Log the first torque after a torque timeout: once per outage, at most once a second.

        Outages in between (an overloaded machine has many short ones) are counted in the
        next message.
        """
        self.outages += 1
        duration = self.last_torque_time - self._outage_from
        self._outage_from = None
        self._outage_longest = max(self._outage_longest, duration)
        if self.last_torque_time - self._outage_logged < 1.0:
            self._outages_unlogged += 1
            return
        more = (f'; {self._outages_unlogged} more outages since the last such message'
                if self._outages_unlogged else '')
        self._outage_logged, self._outages_unlogged = self.last_torque_time, 0
        self.get_logger().info(
            f'torques came back after {duration * 1e3:.0f} ms without a torque '
            f'({self._outage_ticks} ticks with zero torque){more}: applying the torques again')

    # --- state output ------------------------------------------------------------------------
    def _publish_state(self) -> None:
        ns = self._epoch_ns + self.k * self.cfg.period_ns
        sec, nanosec = divmod(ns, NS_PER_S)
        stamp = Time(sec=int(sec), nanosec=int(nanosec))
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=stamp))
        q, q_dot = self.plant.q, self.plant.q_dot
        if self.cfg.position_std > 0.0:
            q = q + self.rng.normal(0.0, self.cfg.position_std, self.n)
        if self.cfg.velocity_std > 0.0:
            q_dot = q_dot + self.rng.normal(0.0, self.cfg.velocity_std, self.n)
        msg = self._msg
        msg.header.stamp = stamp
        if self._order is None:
            msg.position = q.tolist()
            msg.velocity = q_dot.tolist()
            msg.effort = self.effort.tolist()
        else:
            msg.position = self._arranged(q)
            msg.velocity = self._arranged(q_dot)
            msg.effort = self._arranged(self.effort) if self.cfg.publish_effort else []
        self.state_pub.publish(msg)
        self._unanswered = time.monotonic_ns()
        self.published += 1

    def _arranged(self, values) -> list:
        """ros2_control: model-order ``values`` plus 0 per extra joint, in the JointState order."""
        full = values.tolist() + self._extra_values    # plain lists: 2 us, numpy's 7 us
        return [full[i] for i in self._order]

    def _advance(self, tau) -> None:
        """Integrate over the period starting at sample k (payload change first), k += 1."""
        t_k = seconds(self.k * self.cfg.period_ns)
        if not self.payload_done and t_k >= self.cfg.payload_time:
            self.plant = self._payload(self.plant)
            self.payload_done = True
            cfg = self.cfg
            what = (f'{cfg.payload_mass:g} kg on {cfg.payload_link or "the last link"} at '
                    f'{cfg.payload_offset}' if cfg.payload_mass > 0.0 else
                    f'theta := {cfg.payload_theta}')
            self.get_logger().info(f'payload change at t = {t_k:.6f} s: {what}')
        self.effort = self.plant.step(tau, seconds(self.cfg.period_ns))
        self.k += 1

    # --- start-up --------------------------------------------------------------------------------
    def controller_ready(self) -> bool:
        """Return whether a node subscribes the states and publishes torques, endpoints matched."""
        if self.state_pub.get_subscription_count() < max(1, self.cfg.min_subscribers):
            return False
        if self.torque_sub.get_publisher_count() < 1:
            return False
        subs = {(i.node_namespace, i.node_name)
                for i in self.get_subscriptions_info_by_topic(self.state_pub.topic_name)}
        pubs = {(i.node_namespace, i.node_name)
                for i in self.get_publishers_info_by_topic(self.torque_sub.topic_name)}
        return bool(subs & pubs)

    def waiting_for(self) -> str:
        """Say what :meth:`controller_ready` still misses, naming the nodes the graph shows.

        Empty when nothing is missing.
        """
        state, torque = self.state_pub.topic_name, self.torque_sub.topic_name
        own = (self.get_namespace(), self.get_name())

        def names(infos):
            return sorted({(i.node_namespace, i.node_name) for i in infos} - {own})

        def shown(nodes):
            return ', '.join((ns.rstrip('/') + '/' + n) for ns, n in nodes) or 'none'
        readers = names(self.get_subscriptions_info_by_topic(state))
        writers = names(self.get_publishers_info_by_topic(torque))
        need = max(1, self.cfg.min_subscribers)
        matched = self.state_pub.get_subscription_count()
        parts = []
        if matched < need:
            parts.append(f'{need} matched reader{"s" if need > 1 else ""} of {state} '
                         f'(min_subscribers), {matched} so '
                         f'far; on the graph: {shown(readers)}')
        both = set(readers) & set(writers)
        if not writers or self.torque_sub.get_publisher_count() < 1:
            parts.append(f'a publisher of {torque} (on the graph: {shown(writers)})')
        elif not both:
            parts.append(f'a node that reads {state} and publishes {torque} (readers: '
                         f'{shown(readers)}; publishers: {shown(writers)})')
        return '; '.join(parts)

    def controller_nodes(self) -> list[str]:
        """Return the nodes that read the states and publish torques (the controllers)."""
        readers = {(i.node_namespace, i.node_name)
                   for i in self.get_subscriptions_info_by_topic(self.state_pub.topic_name)}
        writers = {(i.node_namespace, i.node_name)
                   for i in self.get_publishers_info_by_topic(self.torque_sub.topic_name)}
        return sorted(ns.rstrip('/') + '/' + n for ns, n in readers & writers)

    def _spin_for(self, executor, seconds_: float) -> None:
        end = time.monotonic() + seconds_
        while ok() and time.monotonic() < end:
            executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    def _drain_torques(self, executor, quiet: float = 0.1, limit: float = 1.0) -> None:
        """Receive the torques still in flight (for the statistics) before exiting."""
        end = time.monotonic() + limit
        while ok() and time.monotonic() < end:
            if time.monotonic() - (self.last_torque_time or 0.0) > quiet:
                return
            executor.spin_once(timeout_sec=0.02)

    def _wait_for_controller(self, executor) -> bool:
        limit = self.cfg.wait_for_controller
        if limit <= 0.0:
            return True
        end = time.monotonic() + limit
        next_report = time.monotonic() + 5.0
        while ok() and time.monotonic() < end:
            if self.controller_ready():
                self._spin_for(executor, 0.25)  # let the other side's matching settle
                self.get_logger().info('controller connected: starting at sample 0')
                return True
            if time.monotonic() >= next_report:
                next_report += 5.0
                self.get_logger().info(f'waiting for {self.waiting_for()}')
            executor.spin_once(timeout_sec=0.05)
        return False

    # --- the two modes ----------------------------------------------------------------------
    def run(self, executor) -> int:
        """Run the main loop (called by :func:`run_node_with_loop`); return the exit code."""
        executor.add_node(self)
        try:
            ready = self._wait_for_controller(executor)
            if not ok():
                return 0
            if not ready:
                controllers = self.controller_nodes()
                what = (f'controller {", ".join(controllers)} on the graph, but still waiting '
                        f'for {self.waiting_for()}' if controllers else
                        f'no controller (waiting for {self.waiting_for()})')
                if self.cfg.mode == 'lockstep':
                    self.get_logger().error(
                        f'not started after {self.cfg.wait_for_controller:g} s: {what}: '
                        'giving up')
                    return 1
                self.get_logger().warn(f'not started after {self.cfg.wait_for_controller:g} '
                                       f's: {what}: running with zero torque')
            self._t_start = time.monotonic()
            if self.cfg.mode == 'lockstep':
                self._run_lockstep(executor)
            else:
                self._run_realtime(executor)
            if self.done:
                self._t_end = time.monotonic()
                self._drain_torques(executor)
                # every reader (controller, recorder) gets the last states before we exit
                wait_for_all_acked([p for p in (self.state_pub, self.clock_pub) if p], 2.0)
                self._leave_loop()
                self.get_logger().info('duration reached: ' + self._summarise('duration'))
            return 0
        finally:
            executor.remove_node(self)

    def _leave_loop(self) -> None:
        """Remove the state and clock publishers from the graph: the run is over.

        DDS announces a deleted writer at once, while the process may take a second or more
        to exit on a loaded machine; the controller's lock-step watchdog reads the end of the
        states from the graph (no publisher of the state topic left) instead of reporting a
        stalled plant.
        """
        for pub in (self.state_pub, self.clock_pub):
            if pub is not None:
                self.destroy_publisher(pub)
        self.state_pub = self.clock_pub = None
        self._end_wait = time.monotonic() - self._t_end

    def _finished(self) -> bool:
        return self.cfg.n_last is not None and self.k > self.cfg.n_last

    def _run_lockstep(self, executor) -> None:
        retry = self.cfg.lockstep_retry
        while ok():
            seq0 = self.torque_seq
            self._publish_state()
            copies = 0
            next_retry = time.monotonic() + retry
            while self.torque_seq == seq0:
                executor.spin_once(timeout_sec=0.005)
                if not ok():
                    return
                if self.torque_seq == seq0:  # a missed "message ready" event?
                    sweep(self.torque_sub, self._on_message)
                    for hook in self.idle_hooks:
                        hook()
                if self.torque_seq == seq0 and time.monotonic() > next_retry:
                    self.retries += 1
                    copies += 1
                    self.get_logger().warn(f'lock-step: no torque for sample {self.k} after '
                                           f'{retry:g} s; publishing it again',
                                           throttle_duration_sec=5.0)
                    self.published -= 1
                    self._publish_state()
                    next_retry = time.monotonic() + retry
            # second answers of this state still to come (a sweep may have taken some)
            self._copies_due = max(0, copies - (self.torque_seq - seq0 - 1))
            if self.k == 0:
                self.get_logger().info(f'lock-step: first torque after '
                                       f'{(time.monotonic() - self._t_start) * 1e3:.0f} ms')
            self._advance(self.tau_cmd)
            if self._finished():
                self.done = True
                return

    def _run_realtime(self, executor) -> None:
        self._publish_state()
        self._last_tick_ns = time.monotonic_ns()
        self._seq_at_tick = self.torque_seq
        if self.last_torque_time is None:
            self.last_torque_time = time.monotonic()
        timer = self.create_timer(seconds(self.cfg.period_ns), self._tick)
        try:
            while ok() and not self.done:
                executor.spin_once(timeout_sec=0.1)
                for hook in self.idle_hooks:
                    hook()
        finally:
            self.destroy_timer(timer)

    def _tick(self) -> None:
        if self.done:
            return
        now_ns = time.monotonic_ns()
        self.tick_periods_ns.append(now_ns - self._last_tick_ns)
        self._last_tick_ns = now_ns
        new = self.torque_seq - self._seq_at_tick
        self._seq_at_tick = self.torque_seq
        if new == 0:
            self.missed += 1
        elif new > 1:
            self.late += new - 1
        tau = self.tau_cmd
        timeout = self.cfg.torque_timeout
        if timeout > 0.0 and time.monotonic() - self.last_torque_time > timeout:
            tau = np.zeros(self.n)
            self.timeouts += 1
            if self._outage_from is None:
                self._outage_from, self._outage_ticks = self.last_torque_time, 0
            self._outage_ticks += 1
            self.get_logger().warn(f'no torque for more than {timeout * 1e3:g} ms: applying '
                                   'zero torque', throttle_duration_sec=1.0)
        self._advance(tau)
        if self._finished():
            self.done = True
            return
        self._publish_state()

    # --- statistics -----------------------------------------------------------------------------
    def summary_values(self) -> dict:
        """Return the run's figures: what :meth:`summary` says, for the run summary file.

        The wall time ends at the last torque: the end-of-run wait (the last torques, the
        readers acknowledging the last states) is reported on its own.
        """
        end = self._t_end if self._t_end is not None else time.monotonic()
        wall = end - self._t_start if self._t_start else 0.0
        sim = seconds(self.k * self.cfg.period_ns)
        l50, l99, lmax = percentiles_us(self.latencies_ns)
        out = {'mode': self.cfg.mode, 'interface': self.cfg.interface,
               'states_published': self.published,
               'sim_time': sim, 'wall_time': wall,
               'steps_per_s': self.published / wall if wall else 0.0,
               'real_time_factor': sim / wall if wall else 0.0,
               'end_wait': self._end_wait,
               'torques_received': self.torque_seq, 'torques_rejected': self.torque_rejects,
               'latency_p50_us': l50, 'latency_p99_us': l99, 'latency_max_us': lmax}
        if self.cfg.mode == 'realtime':
            p50, p99, pmax = percentiles_us(self.tick_periods_ns)
            out.update({'tick_period_p50_us': p50, 'tick_period_p99_us': p99,
                        'tick_period_max_us': pmax, 'ticks_without_torque': self.missed,
                        'extra_torques': self.late, 'torque_timeouts': self.timeouts,
                        'outages_ended': self.outages,
                        'outage_longest_ms': self._outage_longest * 1e3,
                        'real_time_factor_warnings': self.rtf_warnings})
        else:
            out['lockstep_retries'] = self.retries
            out['lockstep_late_answers'] = self.late_answers
        return out

    def summary(self, v: dict | None = None) -> str:
        v = self.summary_values() if v is None else v
        text = (f"{v['states_published']} states (sim time {v['sim_time']:.3f} s) in "
                f"{v['wall_time']:.3f} s wall ({v['steps_per_s']:.0f} steps/s); real-time "
                f"factor {v['real_time_factor']:.3f}")
        if v['end_wait'] is not None:
            text += (f"; end-of-run wait {v['end_wait']:.3f} s (the last torques, the readers "
                     'acknowledging the last states; not in the wall time)')
        text += (f"; torques received {v['torques_received']}, rejected "
                 f"{v['torques_rejected']}; state->torque latency p50 "
                 f"{v['latency_p50_us']:.1f} us, p99 {v['latency_p99_us']:.1f} us, max "
                 f"{v['latency_max_us']:.1f} us")
        if self.cfg.mode == 'realtime':
            text += (f"; tick period p50 {v['tick_period_p50_us']:.1f} us, p99 "
                     f"{v['tick_period_p99_us']:.1f} us, max {v['tick_period_max_us']:.1f} us;"
                     f" ticks without a new torque {v['ticks_without_torque']}, extra torques "
                     f"{v['extra_torques']}, torque timeouts {v['torque_timeouts']} (outages "
                     f"ended {v['outages_ended']}, longest {v['outage_longest_ms']:.0f} ms); "
                     f"real-time factor below {RTF_WARN:g} in "
                     f"{v['real_time_factor_warnings']} periods")
        else:
            text += (f"; re-published states {v['lockstep_retries']} (second answers "
                     f"dropped {v['lockstep_late_answers']})")
        return text

    def _summarise(self, end: str) -> str:
        """Write the run summary file (``end``: duration, stopped); return the summary line."""
        v = self.summary_values()
        write_summary(self.get_name(), {'end': end, **v})
        self._summarised = True
        return self.summary(v)

    def _check_real_time(self, now: float) -> None:
        """Real time: the real-time factor over the last period; warn below :data:`RTF_WARN`."""
        if self._t_start is None or self.done:
            return
        last = self._rtf_last or (self._t_start, 0)
        self._rtf_last = (now, self.k)
        wall = now - last[0]
        if wall <= 0.0:
            return
        sim = seconds((self.k - last[1]) * self.cfg.period_ns)
        self.rtf_window = sim / wall
        if self.cfg.mode == 'realtime' and self.rtf_window < RTF_WARN:
            self.rtf_warnings += 1
            self.get_logger().warn(
                f'real-time factor {self.rtf_window:.2f} over the last {wall:.2f} s '
                f'({sim:.3f} s simulated): the plant falls behind the wall clock (ticks '
                'skipped: descheduled or overloaded)')

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        self._check_real_time(now)
        t_last, n_last = self._diag_last
        rate = (self.published - n_last) / (now - t_last) if now > t_last else 0.0
        self._diag_last = (now, self.published)
        periods = self.tick_periods_ns[-2000:]
        p50, p99, pmax = percentiles_us(periods)
        l50, l99, lmax = percentiles_us(self.latencies_ns[self._diag_latency_start:])
        self._diag_latency_start = len(self.latencies_ns)
        level = DiagnosticStatus.OK
        message = 'running' if self._t_start else 'waiting for the controller'
        if self.timeouts or self.torque_rejects:
            level = DiagnosticStatus.WARN
            message = 'torque timeouts or invalid torques'
        if self.cfg.mode == 'realtime' and self.rtf_window < RTF_WARN:
            level = DiagnosticStatus.WARN
            message = f'behind the wall clock: real-time factor {self.rtf_window:.2f}'
        values = {
            'mode': self.cfg.mode, 'sample': self.k,
            'sim_time': seconds(self.k * self.cfg.period_ns),
            'states_published': self.published, 'steps_per_s': round(rate, 1),
            'torques_received': self.torque_seq, 'torques_rejected': self.torque_rejects,
            'ticks_without_torque': self.missed, 'extra_torques': self.late,
            'torque_timeouts': self.timeouts, 'lockstep_retries': self.retries,
            'real_time_factor': round(self.rtf_window, 3), 'torque_outages_ended': self.outages,
            'tick_period_p50_us': p50, 'tick_period_p99_us': p99, 'tick_period_max_us': pmax,
            'latency_p50_us': l50, 'latency_p99_us': l99, 'latency_max_us': lmax,
        }
        status = DiagnosticStatus(level=level, name=f'{self.get_name()}: simulation',
                                  message=message, hardware_id=self.get_name(),
                                  values=[KeyValue(key=k, value=str(v)) for k, v in
                                          values.items()])
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)
        if len(self.tick_periods_ns) > 2_000_000:
            del self.tick_periods_ns[:1_000_000]
        if len(self.latencies_ns) > 2_000_000:
            del self.latencies_ns[:1_000_000]
            self._diag_latency_start = len(self.latencies_ns)

    def close(self) -> None:
        if self._t_start is not None and not self.done:
            self._t_end = time.monotonic()   # stopped mid-run: the wall time ends here
            wait_for_all_acked([p for p in (self.state_pub, self.clock_pub) if p], 1.0)
        if self._t_start is not None and not getattr(self, '_summarised', False):
            # plain stderr: rosout may be gone
            print(f"[INFO] [{self.get_name()}]: stopped: {self._summarise('stopped')}",
                  file=sys.stderr, flush=True)


def main(args=None) -> int:
    """Entry point of the ``sim_plant`` executable."""
    return run_node_with_loop(SimPlantNode, args, node_name=NODE_NAME, graceful=True)


if __name__ == '__main__':
    sys.exit(main())
