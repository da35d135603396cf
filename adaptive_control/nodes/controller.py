"""The ``adaptive_controller`` node: one adaptive law, event-driven on each JointState.

Per accepted sample ``k`` (stamp ``ns_k``, ``t_k = seconds(ns_k)``; the state's stamp, never
``now()``)::

    ref = trajectory.evaluate(t_k)                  # the controller owns the reference
    first sample or law swap:  law.reset(q, q_dot[, theta_hat=old.theta_hat]);  dt = 0
    otherwise:                 dt = seconds(ns_k - ns_{k-1})
    tau = law.update(t_k, q, q_dot, ref, dt, tau_applied=effort of this JointState)

exactly the protocol of :func:`adaptive_control.simulate.simulate`. The torque is published
first, then ``theta_hat``, the reference and the law's internals.

Topics (all remappable):

- subscribes ``joint_states`` (sensor_msgs/JointState; joints mapped by name);
- serves ``~/reset`` (std_srvs/Trigger: clear a latched FAULT);
- publishes ``joint_torques`` (std_msgs/Float64MultiArray, labels ``tau_1,tau_2``),
  ``~/theta_hat`` (labels ``theta_1..theta_9``), ``~/reference`` (sensor_msgs/JointState:
  position = q_d, velocity = q_d_dot, effort = q_d_ddot, same stamp as the state it answers),
  ``~/internals`` (labels = ``law.signal_names`` + ``stamp, dt, compute_time, tau_cmd_1,
  tau_cmd_2, fault``) and ``diagnostics`` (diagnostic_msgs/DiagnosticArray at 1 Hz: compute
  time and input period p50/p99/max, deadline misses, lost states, rejected inputs per kind,
  the safety state; at once on every watchdog trip, resume, fault and reset).

Parameters: every parameter of the ``/**`` and ``adaptive_controller`` sections of
``config/paper.yaml`` (the shipped defaults) plus ``input_limits.*``, ``diagnostics_period``,
``skip_stale`` and the safety parameters (``watchdog.*``, ``guard.*``, ``safe_torque``,
``clip_torque``). Unknown or mistyped overrides fail at start-up, naming the parameter and
the file (:func:`~adaptive_control.nodes.common.check_overrides`). Each change is validated
in the on-set callback (registered before the parameters are declared, so params-file values
are validated too) by building the whole candidate configuration (every law's
``from_params``, not only the selected one's, ``Trajectory.from_params``,
``ArmParams.from_params``, the input limits, ``SafetyConfig``); a rejection carries the ``ValueError`` text as the reason. Accepted changes are applied in the
post-set callback: ``law`` -> a new law object, reset at the next sample with the old
``theta_hat``; gains -> ``law.configure(p)``; trajectory -> a new reference.

Safety (issue 5; the state machines are in :mod:`adaptive_control.nodes.safety`):

- *Input validation*: :class:`~adaptive_control.nodes.validation.JointStateValidator`; a
  rejected state gets no torque, a warning rate-limited per kind (1/s, with the number
  suppressed) and a count per kind in the ``input`` diagnostics.
- *Watchdog*: armed once two valid states come within the timeout of each other (a stream
  at the control rate; a slower source, e.g. states published by hand, never arms it). Then
  no valid state for ``watchdog.timeout`` (default 5 ms, wall clock) -> the
  ``safe_torque`` (default zero) is published and an ERROR diagnostic goes out at once; a
  non-zero safe torque is re-published every ``watchdog.timeout`` while stale (the plant
  zeroes the torque on its own ``torque_timeout`` otherwise); such a torque answers no state
  and carries a second layout dimension labelled ``watchdog_safe_torque`` (the plant reads
  ``dim[0]`` only; a bag reader can skip it). In lock-step the plant waits for
  our torque, so the simulated arm cannot move while no state comes, and a torque sent unasked
  would be taken as the answer to the *next* state: the watchdog then waits
  ``watchdog.lockstep_timeout`` (default 1 s) and only reports (ERROR diagnostic), it publishes
  no torque. ``watchdog.mode``: ``auto`` (default) = lock-step when the state source also
  publishes ``/clock`` (the plant does so only in lock-step; checked at the start of each
  stream and before a trip), or ``realtime`` / ``lockstep`` (bringup sets it).
- *Resume*: the first valid state after a trip ends it. A source whose stamps began again
  (a restarted plant counting from 0) is taken up as a new stream on its second consistent
  sample (in lock-step on its first: that plant waits for the answer; see
  :mod:`~adaptive_control.nodes.validation`). If the stamp is exactly one period after the
  last answered one, nothing was lost (both sides stalled) and the law goes on with that dt;
  otherwise the law is re-initialised at that state, ``law.reset(q, q_dot, theta_hat)``
  with the current estimate kept (if finite and within ``guard.theta_hat_max``, else
  ``theta_hat0``), ``dt = 0``: the estimator is not advanced over the gap, filters and the
  robust gain start afresh, as at a law swap. The same restart happens when, with the
  watchdog quiet, more than ``input_limits.max_stamp_gap`` (0.1 s) of stamps lie between two
  answered states (states skipped under load): the law never integrates over such a gap.
- *Divergence guard*: a non-finite torque, ``theta_hat`` or law signal, ``max |theta_hat_i| >
  guard.theta_hat_max``, ``|s_i| > guard.s_max``, ``|rho| > guard.rho_max`` or an exception
  in the law latch a FAULT: every state is then answered with ``safe_torque`` (so a lock-step
  plant keeps stepping), the law is frozen, the ERROR diagnostic names the signal and its
  value. ``~/reset`` (std_srvs/Trigger) clears it; the law restarts at the next state as on
  a resume.
- *Torque limit*: with ``clip_torque: true`` the published torque is clipped to
  ``[-tau_max, tau_max]`` (the ``/**`` section, as the plant saturates), for an actuator
  that does not saturate by itself. Default false: ``/joint_torques`` is the project's record
  of the law's commanded torque (the comparison's torque-demand metrics, SPEC 9) and the plant
  saturates it. The law's demand is always in the internals (``tau_cmd_1``, ``tau_cmd_2``).
  Yao-Tomizuka and Tomei with the paper's gains demand up to ~1e4 N m at 1 kHz: saturated,
  never a fault.
- Nothing raised in a callback stops the node (it is logged; from the law: a FAULT).

A restarted controller process starts like the first one: a fresh law, reset at the first
state it gets, from ``theta_hat0``.

Timing: ``compute_time`` is callback entry to torque published; ``input_period`` is the
time between two state callbacks; a deadline miss is a compute time above one period
(``1 / rate``). The state-to-torque latency (state published to torque received, one clock)
is measured by ``sim_plant`` and is in its diagnostics: rclpy's EventsExecutor, the only
executor that holds 1 kHz here, cannot deliver the DDS source timestamp (MessageInfo) to a
callback (``SystemError: null argument to internal routine``).
"""
from __future__ import annotations

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from ..laws import LAW_NAMES, make_law
from ..model import PARAM_NAMES, ArmParams
from ..params import as_scalar, merged_params
from ..plant import period_ns, seconds, stamp_ns
from ..trajectory import Trajectory
from .common import (QOS_STREAM, ROS_BUILTIN_PARAMETERS, check_overrides, declared_overrides,
                     describe, labelled_layout, ok, percentiles_us, run_node_with_loop,
                     samples_ns, startup_error, sweep, wait_for_all_acked)
from .safety import (FAULT, OK, SAFETY_DEFAULTS, STALE, DivergenceGuard, RateLimiter,
                     SafetyConfig, Watchdog, clip_torque)
from .validation import REJECT_KINDS, InputLimits, InvalidSample, JointStateValidator

NODE_NAME = 'adaptive_controller'
TORQUE_LABELS = ('tau_1', 'tau_2')
EXTRA_SIGNALS = ('stamp', 'dt', 'compute_time', 'tau_cmd_1', 'tau_cmd_2', 'fault')

#: parameters of the node that are not in config/paper.yaml, with their defaults
EXTRA_DEFAULTS = {
    'input_limits.position': 50.0,
    'input_limits.velocity': 500.0,
    'input_limits.effort': 1.0e4,
    'input_limits.max_stamp_gap': 0.1,
    'diagnostics_period': 1.0,
    'skip_stale': True,
    **SAFETY_DEFAULTS,
}
#: parameters that are not gains of the law (a change does not call ``law.configure``)
NOT_GAINS = ('law', 'rate', 'joint_names', 'diagnostics_period', 'theta_hat0', 'skip_stale',
             'safe_torque', 'clip_torque', 'tau_max')
NOT_GAIN_PREFIXES = ('trajectory.', 'input_limits.', 'watchdog.', 'guard.')
#: ``layout.dim[1].label`` of a torque the watchdog published unasked (it answers no state)
SAFE_TORQUE_MARK = 'watchdog_safe_torque'
#: period of the rate-limited warnings (per kind of rejected input, watchdog, faults)
WARN_PERIOD_NS = 1_000_000_000


def controller_defaults() -> dict:
    """Every parameter of the node with its default (config/paper.yaml + extras)."""
    p = merged_params(None, NODE_NAME)
    for k, v in EXTRA_DEFAULTS.items():
        p.setdefault(k, v)
    return p


class ControllerConfig:
    """The validated configuration built from flat parameters (ROS-free)."""

    def __init__(self, p: dict):
        law = p['law']
        if not isinstance(law, str):
            raise ValueError(f"parameter 'law': expected a string, got {law!r}")
        self.law_name = law
        self.law = make_law(self.law_name, p)
        # the other laws' gains too: a swap to them must not be the first check of their values
        for other in LAW_NAMES:
            if other != law:
                make_law(other, p)
        self.trajectory = Trajectory.from_params(p)
        self.arm = ArmParams.from_params(p)
        self.rate = as_scalar('rate', p['rate'], positive=True)
        self.period_ns = period_ns(self.rate)
        self.limits = InputLimits.from_params(p)
        if self.limits.max_stamp_gap < 2.0 / self.rate:
            raise ValueError(f"parameter 'input_limits.max_stamp_gap': must be at least two "
                             f'periods (2 / rate = {2.0 / self.rate:g} s), got '
                             f'{self.limits.max_stamp_gap:g}')
        self.diagnostics_period = as_scalar('diagnostics_period', p['diagnostics_period'],
                                            positive=True)
        for name in ('skip_stale',):
            if not isinstance(p[name], bool):
                raise ValueError(f'parameter {name!r}: expected true or false, got {p[name]!r}')
        self.safety = SafetyConfig.from_params(p)


def _plain(value):
    """rclpy parameter value -> plain Python (arrays become lists)."""
    if isinstance(value, (str, bool, int, float)) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return value



class TimingStats:
    """Per-sample timing records (ns): a window (reset at each report) and the whole run.

    A deadline miss is a compute time above ``deadline_ns``.
    """

    KEYS = ('compute', 'period')

    def __init__(self):
        self.window = {k: [] for k in self.KEYS}
        self.run = {k: samples_ns() for k in self.KEYS}
        self.deadline_misses = 0
        self.window_misses = 0
        self.samples = 0

    def add(self, compute_ns: int, period_ns_: int | None, deadline_ns: int) -> None:
        self.samples += 1
        for store in (self.window, self.run):
            store['compute'].append(compute_ns)
            if period_ns_ is not None:
                store['period'].append(period_ns_)
        if compute_ns > deadline_ns:
            self.deadline_misses += 1
            self.window_misses += 1

    def take_window(self) -> dict:
        w = {k: list(v) for k, v in self.window.items()}
        w['misses'] = self.window_misses
        for v in self.window.values():
            v.clear()
        self.window_misses = 0
        if len(self.run['compute']) > 5_000_000:  # bounded memory on very long runs
            for v in self.run.values():
                del v[:len(v) // 2]
        return w

    def summary(self, with_count: bool = True) -> str:
        parts = [f'{self.samples} samples'] if with_count else []
        for key, label in (('compute', 'compute time'), ('period', 'input period')):
            p50, p99, pmax = percentiles_us(self.run[key])
            parts.append(f'{label} p50 {p50:.1f} us p99 {p99:.1f} us max {pmax:.1f} us')
        pct = 100.0 * self.deadline_misses / self.samples if self.samples else 0.0
        parts.append(f'deadline misses {self.deadline_misses} ({pct:.2f} %)')
        return '; '.join(parts)


class AdaptiveControllerNode(Node):
    """See the module docstring."""

    def __init__(self):
        super().__init__(NODE_NAME)
        self._defaults = controller_defaults()
        self._values = dict(self._defaults)
        try:
            check_overrides(self, self._defaults)
        except ValueError as exc:
            raise startup_error(exc) from None
        # During declaration the on-set callback sees one parameter at a time: validate it
        # against the final start-up set (defaults + all overrides), not a half-declared mix.
        overrides = declared_overrides(self)
        self._startup_values = dict(self._defaults)
        self._startup_values.update({k: _plain(v) for k, v in overrides.items()
                                     if k in self._defaults})
        # The start-up set is validated as a whole first, so the error names the offending
        # parameter (and the params file) rather than the first one declared.
        try:
            ControllerConfig(self._startup_values)
        except (ValueError, TypeError, KeyError) as exc:
            raise startup_error(exc) from None
        self._declaring = True
        self._pending_law = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        for name, value in self._defaults.items():
            self.declare_parameter(name, value, describe(name, value))
        self._declaring = False
        self._values = {n: _plain(self.get_parameter(n).value) for n in self._defaults}
        cfg = ControllerConfig(self._values)
        self.law = cfg.law
        self.trajectory = cfg.trajectory
        self.period_ns = cfg.period_ns
        self.validator = JointStateValidator(cfg.arm.joint_names, cfg.limits)
        self.joint_names = list(cfg.arm.joint_names)

        self._needs_reset = True
        self._last_ns = None
        self._last_arrival_ns = None
        self._last_tau = None
        self._last_t = 0.0
        self.states_lost = 0
        self.states_skipped = 0
        self._callbacks = 0
        self._skip_stale = bool(self._values['skip_stale'])
        self.non_finite_torques = 0
        self.swaps = 0
        self.stats = TimingStats()

        # --- safety ---
        self.safety = cfg.safety
        self.watchdog = Watchdog(int(round(cfg.safety.timeout * 1e9)))
        self.guard = DivergenceGuard(cfg.safety.theta_hat_max, cfg.safety.s_max,
                                     cfg.safety.rho_max)
        self._warn_limiter = RateLimiter(WARN_PERIOD_NS)
        self._lockstep = cfg.safety.mode == 'lockstep'
        self._restart_pending = False      # ~/reset: restart the law at the next state
        self._last_safe_ns = 0
        self.stream_restarts = 0           # law re-initialised after a gap
        self.safe_torques = 0              # safe torques published (watchdog and FAULT)
        self.torques_clipped = 0
        self.resets = 0
        self.callback_errors = 0
        self.torques_published = 0         # every torque message (answers, repeats, safe)
        self.repeated_answers = 0          # duplicate states answered again (lock-step retry)
        self.watchdog_torques = 0          # safe torques published by the watchdog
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
        self.state_sub = self.create_subscription(JointState, 'joint_states', self._on_state,
                                                  QOS_STREAM)
        self.reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)
        self.diag_timer = self.create_timer(cfg.diagnostics_period, self._publish_diagnostics)
        self._tau_msg = Float64MultiArray(layout=labelled_layout(TORQUE_LABELS))
        # a safe torque of the watchdog answers no state: marked by a second, empty dimension
        # (the plant reads dim[0] only), so a reader of the bag can tell it from the answers
        safe_layout = labelled_layout(TORQUE_LABELS)
        safe_layout.dim.append(MultiArrayDimension(label=SAFE_TORQUE_MARK, size=0, stride=0))
        self._safe_msg = Float64MultiArray(layout=safe_layout)
        self._theta_msg = Float64MultiArray(layout=labelled_layout(PARAM_NAMES))
        self._ref_msg = JointState(name=self.joint_names)
        self._internals_msg = Float64MultiArray()
        self._set_internals_layout()
        self.get_logger().info(
            f'law {self.law.name}, rate {cfg.rate:g} Hz; states from '
            f'{self.state_sub.topic_name}, torques to {self.torque_pub.topic_name}; watchdog '
            f'{self.safety.mode} ({self.safety.timeout * 1e3:g} ms real time, '
            f'{self.safety.lockstep_timeout:g} s lock-step), safe torque '
            f'{list(self.safety.safe_torque)}')

    # --- parameters -------------------------------------------------------------------------
    def _candidate(self, params) -> dict:
        base = self._startup_values if self._declaring else self._values
        cand = dict(base)
        for p in params:
            cand[p.name] = _plain(p.value)
        return cand

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Validate the whole candidate configuration; the reason names the parameter."""
        if self._declaring and all(_plain(p.value) == self._startup_values.get(p.name)
                                   for p in params):
            return SetParametersResult(successful=True)  # the start-up set, validated above
        unknown = [p.name for p in params if p.name not in self._defaults
                   and p.name not in ROS_BUILTIN_PARAMETERS]
        if unknown and not self._declaring:
            return SetParametersResult(successful=False,
                                       reason=f'unknown parameter(s) {unknown}')
        cand = self._candidate(params)
        try:
            ControllerConfig(cand)
        except (ValueError, TypeError, KeyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params) -> None:
        """Apply accepted changes; they take effect at the next sample."""
        if self._declaring:
            return
        try:
            self._apply(params)
        except Exception as exc:  # validated in the on-set callback: should not happen
            self.get_logger().error(f'could not apply {[p.name for p in params]}: '
                                    f'{type(exc).__name__}: {exc}')

    def _apply(self, params) -> None:
        names = [p.name for p in params]
        for p in params:
            self._values[p.name] = _plain(p.value)
        v = self._values
        if 'law' in names:
            self._pending_law = make_law(v['law'], v)
            self.get_logger().info(f"law := {v['law']} (from the next sample, theta_hat "
                                   'carried over)')
        elif any(n not in NOT_GAINS and not n.startswith(NOT_GAIN_PREFIXES) for n in names):
            if self._pending_law is not None:
                self._pending_law = make_law(v['law'], v)
            else:
                self.law.configure(v)
            self.get_logger().info(f'gains changed: {names}')
        if any(n.startswith('trajectory.') for n in names):
            self.trajectory = Trajectory.from_params(v)
        if any(n.startswith('input_limits.') for n in names):
            self.validator.limits = InputLimits.from_params(v)
        if 'joint_names' in names:
            self.joint_names = [str(n) for n in v['joint_names']]
            self._ref_msg.name = self.joint_names
            self.validator = JointStateValidator(self.joint_names, self.validator.limits,
                                                 last_ns=self.validator.last_ns,
                                                 counts=self.validator.counts,
                                                 accepted=self.validator.accepted)
        if 'skip_stale' in names:
            self._skip_stale = bool(v['skip_stale'])
        if 'rate' in names:
            self.period_ns = period_ns(as_scalar('rate', v['rate'], positive=True))
        if 'diagnostics_period' in names:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(float(v['diagnostics_period']),
                                                self._publish_diagnostics)
        if any(n in SAFETY_DEFAULTS or n == 'tau_max' for n in names):
            self.safety = SafetyConfig.from_params(v)
            self.watchdog.timeout_ns = int(round(self.safety.timeout * 1e9))
            self.guard.set_limits(self.safety.theta_hat_max, self.safety.s_max,
                                  self.safety.rho_max)
            if self.safety.mode != 'auto':
                self._lockstep = self.safety.mode == 'lockstep'

    def _set_internals_layout(self) -> None:
        self._internals_labels = tuple(self.law.signal_names) + EXTRA_SIGNALS
        self._internals_msg.layout = labelled_layout(self._internals_labels)

    # --- control ---------------------------------------------------------------------------
    def _newest(self, msg: JointState) -> JointState:
        """The newest state waiting in the subscription's queue (``msg`` if none).

        When the controller falls behind (real time on a loaded machine), answering every
        queued state would answer each one late; skipping to the newest keeps the latency at
        one compute time. Skipped states are counted (``states_skipped``). In lock-step there
        is never more than one state in flight, so nothing is skipped.
        """
        if not self._skip_stale:
            return msg
        sub = self.state_sub
        try:
            while True:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    return msg
                msg = taken[0]
                self.states_skipped += 1
        except (AttributeError, TypeError):  # rclpy without this API: no skipping
            self._skip_stale = False
            return msg

    def _on_state(self, msg: JointState) -> None:
        """State callback: :meth:`_handle_state`; nothing raised here stops the node."""
        try:
            self._handle_state(msg)
        except Exception as exc:
            if not ok():
                return  # shutting down: publishers may be gone
            self.callback_errors += 1
            self.guard.latch_exception(exc, self._last_t)
            try:
                self._publish_safe(time.perf_counter_ns())
                self.get_logger().error(f'error in the state callback ({type(exc).__name__}: '
                                        f'{exc}): FAULT, safe torque published',
                                        throttle_duration_sec=1.0)
            except Exception:  # noqa: S110 (nothing more can be done here)
                pass

    def _publish_tau(self, tau) -> None:
        # Messages are built once and refilled: construction costs as much as a publish.
        self._tau_msg.data = tau
        self.torque_pub.publish(self._tau_msg)
        self.torques_published += 1

    def _publish_safe(self, now_ns: int) -> None:
        """The safe torque, unasked (watchdog; marked, see :data:`SAFE_TORQUE_MARK`)."""
        self._safe_msg.data = list(self.safety.safe_torque)
        self.torque_pub.publish(self._safe_msg)
        self.torques_published += 1
        self.safe_torques += 1
        self._last_safe_ns = now_ns

    def _warn_rejected(self, exc: InvalidSample, now_ns: int) -> None:
        suppressed = self._warn_limiter.allow(('input', exc.kind), now_ns)
        if suppressed is None:
            return
        more = f' ({suppressed} more {exc.kind} rejections since the last warning)' \
            if suppressed else ''
        self.get_logger().warn(f'rejected joint state ({exc.kind}): {exc}{more}')

    def _restart_law(self, q, q_dot, why: str) -> None:
        """Re-initialise the law at this state, keeping a usable estimate."""
        keep = self.guard.restart_theta_hat(self.law.theta_hat)
        self.law.reset(q, q_dot, theta_hat=keep)
        self.stream_restarts += 1
        self.get_logger().info(f'law {self.law.name} restarted at the current state ({why}); '
                               + ('theta_hat kept' if keep is not None else
                                  'theta_hat := theta_hat0 (the estimate was unusable)'))

    def _watchdog_limit_ns(self) -> int:
        """The watchdog timeout in force: lock-step or real time."""
        if self._lockstep:
            return int(round(self.safety.lockstep_timeout * 1e9))
        return self.watchdog.timeout_ns

    def _handle_state(self, msg: JointState) -> None:
        t0 = time.perf_counter_ns()
        self._callbacks += 1
        skipped0 = self.states_skipped
        msg = self._newest(msg)
        stamp = msg.header.stamp
        ns = stamp_ns(stamp.sec, stamp.nanosec)
        wd = self.watchdog
        armed = wd.state == OK
        try:
            sample = self.validator.check(
                msg.name, msg.position, msg.velocity, msg.effort, ns, nanosec=stamp.nanosec,
                allow_restart=not armed,
                extra_gap_ns=(self.states_skipped - skipped0) * self.period_ns,
                restart_immediately=self._lockstep and wd.state == STALE)
        except InvalidSample as exc:
            if exc.kind == 'duplicate' and self._last_tau is not None:
                # a repeated state (lock-step retry): answer it again with the same torque
                self.repeated_answers += 1
                wd.feed(t0, self._watchdog_limit_ns())
                self._publish_tau(list(self._last_tau))
                return
            self._warn_rejected(exc, t0)
            return
        if not armed and self.safety.mode == 'auto':
            self._lockstep = self._clock_published()
        resumed = wd.feed(t0, self._watchdog_limit_ns())
        period_in = None if (self._last_arrival_ns is None or resumed) \
            else t0 - self._last_arrival_ns
        self._last_arrival_ns = t0
        q, q_dot = sample.q, sample.q_dot
        dt = None
        if resumed or sample.restarted:
            contiguous = (not sample.restarted and self._last_ns is not None
                          and ns - self._last_ns == self.period_ns)
            if resumed:
                self.get_logger().info(
                    f'joint states resumed at stamp {ns * 1e-9:.6f} s'
                    + (' (the next one: the law goes on)' if contiguous else ''))
            if not contiguous and not self._needs_reset and self._pending_law is None:
                why = ('joint states resumed after a watchdog trip' if resumed else
                       'a new stream of joint states (stamps began again)')
                self._restart_law(q, q_dot, why)
                dt = 0.0
            self._publish_safety_now()
        if self._restart_pending:
            self._restart_pending = False
            if self._pending_law is None and not self._needs_reset and dt is None:
                self._restart_law(q, q_dot, '~/reset')
                dt = 0.0
        if self._pending_law is not None:
            old, self.law = self.law, self._pending_law
            self._pending_law = None
            self.law.reset(q, q_dot, theta_hat=self.guard.restart_theta_hat(old.theta_hat))
            self._set_internals_layout()
            self.swaps += 1
            dt = 0.0
        elif self._needs_reset:
            self.law.reset(q, q_dot)
            self._needs_reset = False
            dt = 0.0
        elif dt is None:
            gap = ns - self._last_ns
            if gap > self.period_ns:  # stamps missing beyond the ones skipped on purpose
                missing = int(round(gap / self.period_ns)) - 1
                self.states_lost += max(0, missing - (self.states_skipped - skipped0))
            max_gap = self.validator.limits.max_gap_ns
            if max_gap is not None and gap > max_gap and not self.guard.latched:
                # a gap made of skipped states, longer than the law may integrate over
                self._restart_law(q, q_dot, f'{gap * 1e-6:.1f} ms since the last answered '
                                            'state (more than input_limits.max_stamp_gap)')
                dt = 0.0
            else:
                dt = seconds(gap)
        self._last_ns = ns
        t = seconds(ns)
        self._last_t = t
        ref = self.trajectory.evaluate(t)
        law = self.law
        tau_cmd = [math.nan, math.nan]
        if not self.guard.latched:
            try:
                tau = law.update(t, q, q_dot, ref, dt, tau_applied=sample.effort)
                tau_cmd = [float(tau[0]), float(tau[1])]
                theta = law.theta_hat.tolist()
                signals = law.signals().tolist()
                fault = self.guard.check(tau_cmd, theta, law.signal_names, signals, t)
            except Exception as exc:  # the law must never take the node down
                fault = self.guard.latch_exception(exc, t)
                theta, signals = law.theta_hat.tolist(), law.signals().tolist()
            if fault is not None:
                if not all(math.isfinite(v) for v in tau_cmd):
                    self.non_finite_torques += 1
                self._on_fault(fault)
        else:
            theta, signals = law.theta_hat.tolist(), law.signals().tolist()
        if self.guard.latched:
            out = list(self.safety.safe_torque)
            self.safe_torques += 1
        elif self.safety.clip_torque:
            out, clipped = clip_torque(tau_cmd, self.safety.tau_max)
            self.torques_clipped += clipped
        else:
            out = tau_cmd
        self._publish_tau(out)
        compute = time.perf_counter_ns() - t0
        self._last_tau = tuple(out)
        self.stats.add(compute, period_in, self.period_ns)

        theta_msg = self._theta_msg
        theta_msg.data = theta
        self.theta_pub.publish(theta_msg)
        ref_msg = self._ref_msg
        ref_msg.header.stamp = msg.header.stamp
        ref_msg.position = ref.q_d.tolist()
        ref_msg.velocity = ref.q_d_dot.tolist()
        ref_msg.effort = ref.q_d_ddot.tolist()
        self.ref_pub.publish(ref_msg)
        internals_msg = self._internals_msg
        internals_msg.data = signals + [t, dt, compute * 1e-9, tau_cmd[0], tau_cmd[1],
                                        1.0 if self.guard.latched else 0.0]
        self.internals_pub.publish(internals_msg)

    def _on_fault(self, fault) -> None:
        self.get_logger().error(f'FAULT: {fault.describe()}: law {self.law.name} frozen, '
                                f'publishing the safe torque {list(self.safety.safe_torque)} '
                                f'until {self.reset_srv.srv_name} is called')
        self._publish_safety_now()

    def _on_reset(self, request, response):
        """``~/reset``: clear a latched FAULT; the law restarts at the next state."""
        fault = self.guard.clear()
        response.success = True
        if fault is None:
            response.message = 'no FAULT latched: nothing to reset'
            return response
        self.resets += 1
        self._restart_pending = True
        keep = self.guard.restart_theta_hat(self.law.theta_hat)
        response.message = (f'FAULT cleared ({fault.describe()}); law {self.law.name} '
                            'restarts at the next joint state with theta_hat '
                            + ('kept' if keep is not None else ':= theta_hat0'))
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

    def _poll_timeout(self) -> float:
        """spin_once timeout: fine-grained only while the real-time watchdog is armed."""
        wd = self.watchdog
        if (wd.state == OK and not self._lockstep) or (
                wd.state == STALE and any(self.safety.safe_torque)):
            return min(0.01, wd.timeout_ns * 0.2e-9)
        return 0.01

    def check_watchdog(self, now_ns: int | None = None) -> None:
        """Trip the watchdog when no valid state came for the timeout (called by the loop)."""
        wd = self.watchdog
        now = time.perf_counter_ns() if now_ns is None else now_ns
        if wd.state == STALE:
            if not self._lockstep and any(self.safety.safe_torque) and \
                    now - self._last_safe_ns >= wd.timeout_ns:
                self._publish_safe(now)   # keep a non-zero safe torque alive
                self.watchdog_torques += 1
            return
        if wd.state != OK:
            return
        if not wd.overdue(now, self._watchdog_limit_ns()):
            return
        if not self._lockstep and self.safety.mode == 'auto' and self._clock_published():
            self._lockstep = True      # lock-step after all: wait for the longer timeout
            return
        reaction = wd.trip(now)
        safe = list(self.safety.safe_torque)
        if not self._lockstep:
            self.watchdog_torques += 1
        if self._lockstep:
            text = (f'watchdog: no valid joint state for {reaction * 1e-6:.1f} ms in lock-step '
                    f'(watchdog.lockstep_timeout {self.safety.lockstep_timeout:g} s): the plant '
                    'is stopped or gone; no torque published (in lock-step it would be taken '
                    'as the answer to the next state)')
        else:
            self._publish_safe(now)
            text = (f'watchdog: no valid joint state for {reaction * 1e-6:.2f} ms '
                    f'(watchdog.timeout {wd.timeout_ns * 1e-6:g} ms): safe torque {safe} '
                    'published')
        if self._warn_limiter.allow('watchdog', now) is not None:
            self.get_logger().error(text)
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
                n0 = self._callbacks
                executor.spin_once(timeout_sec=self._poll_timeout())
                if self._callbacks == n0:
                    self.idle()
                else:
                    self.check_watchdog()
        finally:
            executor.remove_node(self)
        return 0

    def idle(self) -> None:
        """When a wait saw no state: take the states waiting without an executor event (see
        :func:`~adaptive_control.nodes.common.sweep`), then check the watchdog. Called by
        :meth:`run`, and by the plant's loop when both run in one process (``composed``)."""
        sweep(self.state_sub, self._on_state)
        self.check_watchdog()

    # --- diagnostics ------------------------------------------------------------------------
    def safety_state(self) -> str:
        if self.guard.latched:
            return FAULT
        return self.watchdog.state

    def _safety_status(self) -> DiagnosticStatus:
        wd, hw = self.watchdog, self.get_name()
        state = self.safety_state()
        reactions = wd.reactions_ns
        fault = self.guard.fault
        if state == FAULT:
            level = DiagnosticStatus.ERROR
            message = (f'FAULT: {fault.describe()}; safe torque '
                       f'{list(self.safety.safe_torque)} until {self.reset_srv.srv_name}')
        elif state == STALE:
            level = DiagnosticStatus.ERROR
            age = wd.age_ns(time.perf_counter_ns()) or 0
            message = (f'STALE: no valid joint state for {age * 1e-6:.1f} ms'
                       + (' (lock-step: no torque published)' if self._lockstep else
                          f'; safe torque {list(self.safety.safe_torque)}'))
        elif state == OK:
            level = DiagnosticStatus.OK
            message = 'OK'
        else:
            level = DiagnosticStatus.OK
            message = ('not armed: waiting for joint states at the control rate'
                       if wd.trips == 0 else 'joint states resumed (re-arming)')
        values = {
            'state': state, 'watchdog_mode': 'lockstep' if self._lockstep else 'realtime',
            'watchdog_timeout_ms': wd.timeout_ns * 1e-6,
            'watchdog_lockstep_timeout_s': self.safety.lockstep_timeout,
            'watchdog_trips': wd.trips,
            'watchdog_reaction_last_ms': reactions[-1] * 1e-6 if reactions else math.nan,
            'watchdog_reaction_max_ms': max(reactions) * 1e-6 if reactions else math.nan,
            'stream_restarts': self.stream_restarts, 'safe_torques': self.safe_torques,
            'fault': fault.describe() if fault else '',
            'fault_signal': fault.signal if fault else '',
            'fault_value': fault.value if fault else '',
            'faults': self.guard.faults, 'resets': self.resets,
            'torques_clipped': self.torques_clipped, 'callback_errors': self.callback_errors,
        }
        return DiagnosticStatus(level=level, name=f'{hw}: safety', message=message,
                                hardware_id=hw,
                                values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])

    def _publish_safety_now(self) -> None:
        """The safety status alone, at once (a transition must not wait for the 1 Hz report)."""
        arr = DiagnosticArray(status=[self._safety_status()])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)

    def _publish_diagnostics(self) -> None:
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
        if window_pct > 1.0 or self.non_finite_torques:
            level = DiagnosticStatus.WARN
            message += f', {window_pct:.1f} % deadline misses'
        timing = {
            'law': self.law.name, 'samples': total, 'window_samples': n,
            'compute_time_p50_us': c50, 'compute_time_p99_us': c99, 'compute_time_max_us': cmax,
            'input_period_p50_us': p50, 'input_period_p99_us': p99, 'input_period_max_us': pmax,
            'deadline_us': self.period_ns * 1e-3, 'deadline_misses_window': w['misses'],
            'deadline_misses': self.stats.deadline_misses,
            'deadline_miss_percent': round(miss_pct, 3),
            'states_skipped': self.states_skipped, 'states_lost': self.states_lost,
            'non_finite_torques': self.non_finite_torques, 'law_swaps': self.swaps,
        }
        counts = self.validator.counts
        inputs = {f'rejected_{k}': counts[k] for k in REJECT_KINDS}
        inputs['accepted'] = self.validator.accepted
        in_level = DiagnosticStatus.WARN if self.validator.rejected else DiagnosticStatus.OK
        hw = self.get_name()
        arr = DiagnosticArray(status=[
            DiagnosticStatus(level=level, name=f'{hw}: timing', message=message, hardware_id=hw,
                             values=[KeyValue(key=k, value=str(v)) for k, v in timing.items()]),
            DiagnosticStatus(level=in_level, name=f'{hw}: input', hardware_id=hw,
                             message=f'{self.validator.rejected} joint states rejected',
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
            wd = self.watchdog
            reaction = (f', reaction max {max(wd.reactions_ns) * 1e-6:.2f} ms'
                        if wd.reactions_ns else '')
            # plain stderr: rosout may be gone
            print(f'[INFO] [{self.get_name()}]: run summary: {self.torques_published} samples '
                  f'published ({self.stats.samples} states answered, {self.repeated_answers} '
                  f'repeated answers, {self.watchdog_torques} watchdog safe torques); '
                  f'{self.stats.summary(with_count=False)}; '
                  f'states skipped (stale) {self.states_skipped}; states lost '
                  f'{self.states_lost}; law swaps {self.swaps}; watchdog trips {wd.trips}'
                  f'{reaction}; law restarts {self.stream_restarts}; faults '
                  f'{self.guard.faults}; resets {self.resets}; torques clipped '
                  f'{self.torques_clipped}; safe torques {self.safe_torques}',
                  file=sys.stderr, flush=True)


def main(args=None) -> int:
    """Entry point of the ``controller`` executable."""
    return run_node_with_loop(AdaptiveControllerNode, args, node_name=NODE_NAME, graceful=True)


if __name__ == '__main__':
    sys.exit(main())
