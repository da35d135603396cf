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
- publishes ``joint_torques`` (std_msgs/Float64MultiArray, labels ``tau_1,tau_2``),
  ``~/theta_hat`` (labels ``theta_1..theta_9``), ``~/reference`` (sensor_msgs/JointState:
  position = q_d, velocity = q_d_dot, effort = q_d_ddot, same stamp as the state it answers),
  ``~/internals`` (labels = ``law.signal_names`` + ``stamp, dt, compute_time``) and
  ``diagnostics`` (diagnostic_msgs/DiagnosticArray at 1 Hz: compute time and input period
  p50/p99/max, deadline misses, lost states, rejected inputs per kind).

Parameters: every parameter of the ``/**`` and ``adaptive_controller`` sections of
``config/paper.yaml`` (the shipped defaults) plus ``input_limits.*`` and
``diagnostics_period``. Each change is validated in the on-set callback (registered before
the parameters are declared, so params-file values are validated too) by building the whole
candidate configuration (``make_law``, ``Trajectory.from_params``, ``ArmParams.from_params``);
a rejection carries the ``ValueError`` text as the reason. Accepted changes are applied in the
post-set callback: ``law`` -> a new law object, reset at the next sample with the old
``theta_hat``; gains -> ``law.configure(p)``; trajectory -> a new reference.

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

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..laws import make_law
from ..model import PARAM_NAMES, ArmParams
from ..params import as_scalar, merged_params
from ..plant import period_ns, seconds, stamp_ns
from ..trajectory import Trajectory
from .common import (QOS_STREAM, declared_overrides, describe, labelled_layout, ok,
                     run_node_with_loop, startup_error, sweep, wait_for_all_acked)
from .validation import REJECT_KINDS, InputLimits, InvalidSample, JointStateValidator

NODE_NAME = 'adaptive_controller'
TORQUE_LABELS = ('tau_1', 'tau_2')
EXTRA_SIGNALS = ('stamp', 'dt', 'compute_time')

#: parameters of the node that are not in config/paper.yaml, with their defaults
EXTRA_DEFAULTS = {
    'input_limits.position': 50.0,
    'input_limits.velocity': 500.0,
    'input_limits.effort': 1.0e4,
    'diagnostics_period': 1.0,
    'skip_stale': True,
}
#: parameters that are not gains of the law (a change does not call ``law.configure``)
NOT_GAINS = ('law', 'rate', 'joint_names', 'diagnostics_period', 'theta_hat0', 'skip_stale')
NOT_GAIN_PREFIXES = ('trajectory.', 'input_limits.')


def controller_defaults() -> dict:
    """Every parameter of the node with its default (config/paper.yaml + extras)."""
    p = merged_params(None, NODE_NAME)
    for k, v in EXTRA_DEFAULTS.items():
        p.setdefault(k, v)
    return p


class ControllerConfig:
    """The validated configuration built from flat parameters (ROS-free)."""

    def __init__(self, p: dict):
        self.law_name = str(p['law'])
        self.law = make_law(self.law_name, p)
        self.trajectory = Trajectory.from_params(p)
        self.arm = ArmParams.from_params(p)
        self.rate = as_scalar('rate', p['rate'], positive=True)
        self.period_ns = period_ns(self.rate)
        self.limits = InputLimits.from_params(p)
        self.diagnostics_period = as_scalar('diagnostics_period', p['diagnostics_period'],
                                            positive=True)


def _plain(value):
    """rclpy parameter value -> plain Python (arrays become lists)."""
    if isinstance(value, (str, bool, int, float)) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return value


def _pct(values) -> tuple[float, float, float]:
    """p50, p99, max of ``values`` (ns) in microseconds; NaN when empty."""
    if len(values) == 0:
        return (math.nan, math.nan, math.nan)
    a = np.asarray(values, dtype=float) * 1e-3
    p50, p99 = np.percentile(a, [50, 99])
    return float(p50), float(p99), float(a.max())


class TimingStats:
    """Per-sample timing records (ns): a window (reset at each report) and the whole run.

    A deadline miss is a compute time above ``deadline_ns``.
    """

    KEYS = ('compute', 'period')

    def __init__(self):
        self.window = {k: [] for k in self.KEYS}
        self.run = {k: [] for k in self.KEYS}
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

    def summary(self) -> str:
        parts = [f'{self.samples} samples']
        for key, label in (('compute', 'compute time'), ('period', 'input period')):
            p50, p99, pmax = _pct(self.run[key])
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
        self.states_lost = 0
        self.states_skipped = 0
        self._callbacks = 0
        self._skip_stale = bool(self._values['skip_stale'])
        self.non_finite_torques = 0
        self.swaps = 0
        self.stats = TimingStats()

        self.torque_pub = self.create_publisher(Float64MultiArray, 'joint_torques', QOS_STREAM)
        self.theta_pub = self.create_publisher(Float64MultiArray, '~/theta_hat', QOS_STREAM)
        self.ref_pub = self.create_publisher(JointState, '~/reference', QOS_STREAM)
        self.internals_pub = self.create_publisher(Float64MultiArray, '~/internals',
                                                   QOS_STREAM)
        self.diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.state_sub = self.create_subscription(JointState, 'joint_states', self._on_state,
                                                  QOS_STREAM)
        self.diag_timer = self.create_timer(cfg.diagnostics_period, self._publish_diagnostics)
        self._tau_msg = Float64MultiArray(layout=labelled_layout(TORQUE_LABELS))
        self._theta_msg = Float64MultiArray(layout=labelled_layout(PARAM_NAMES))
        self._ref_msg = JointState(name=self.joint_names)
        self._internals_msg = Float64MultiArray()
        self._set_internals_layout()
        self.get_logger().info(
            f'law {self.law.name}, rate {cfg.rate:g} Hz; states from '
            f'{self.state_sub.topic_name}, torques to {self.torque_pub.topic_name}')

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
                                                 counts=self.validator.counts)
        if 'skip_stale' in names:
            self._skip_stale = bool(v['skip_stale'])
        if 'rate' in names:
            self.period_ns = period_ns(as_scalar('rate', v['rate'], positive=True))
        if 'diagnostics_period' in names:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(float(v['diagnostics_period']),
                                                self._publish_diagnostics)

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
        t0 = time.perf_counter_ns()
        self._callbacks += 1
        skipped0 = self.states_skipped
        msg = self._newest(msg)
        ns = stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
        try:
            sample = self.validator.check(msg.name, msg.position, msg.velocity, msg.effort, ns)
        except InvalidSample as exc:
            if exc.kind == 'duplicate' and self._last_tau is not None:
                # a repeated state (lock-step retry): answer it again with the same torque
                self._tau_msg.data = list(self._last_tau)
                self.torque_pub.publish(self._tau_msg)
                return
            self.get_logger().warn(f'rejected joint state ({exc.kind}): {exc}',
                                   throttle_duration_sec=1.0)
            return
        period_in = None if self._last_arrival_ns is None else t0 - self._last_arrival_ns
        self._last_arrival_ns = t0
        q, q_dot = sample.q, sample.q_dot
        if self._pending_law is not None:
            old, self.law = self.law, self._pending_law
            self._pending_law = None
            self.law.reset(q, q_dot, theta_hat=old.theta_hat)
            self._set_internals_layout()
            self.swaps += 1
            dt = 0.0
        elif self._needs_reset:
            self.law.reset(q, q_dot)
            self._needs_reset = False
            dt = 0.0
        else:
            gap = ns - self._last_ns
            if gap > self.period_ns:  # stamps missing beyond the ones skipped on purpose
                missing = int(round(gap / self.period_ns)) - 1
                self.states_lost += max(0, missing - (self.states_skipped - skipped0))
            dt = seconds(gap)
        self._last_ns = ns
        t = seconds(ns)
        ref = self.trajectory.evaluate(t)
        tau = self.law.update(t, q, q_dot, ref, dt, tau_applied=sample.effort)
        tau_1, tau_2 = float(tau[0]), float(tau[1])
        if not (math.isfinite(tau_1) and math.isfinite(tau_2)):
            self.non_finite_torques += 1
            self.get_logger().error(f'law {self.law.name} returned a non-finite torque '
                                    f'{[tau_1, tau_2]} at t = {t:.6f} s: publishing zero torque',
                                    throttle_duration_sec=1.0)
            tau_1 = tau_2 = 0.0
        # Messages are built once and refilled: construction costs as much as a publish.
        tau_msg = self._tau_msg
        tau_msg.data = [tau_1, tau_2]
        self.torque_pub.publish(tau_msg)
        compute = time.perf_counter_ns() - t0
        self._last_tau = (tau_1, tau_2)
        self.stats.add(compute, period_in, self.period_ns)

        theta_msg = self._theta_msg
        theta_msg.data = self.law.theta_hat.tolist()
        self.theta_pub.publish(theta_msg)
        ref_msg = self._ref_msg
        ref_msg.header.stamp = msg.header.stamp
        ref_msg.position = ref.q_d.tolist()
        ref_msg.velocity = ref.q_d_dot.tolist()
        ref_msg.effort = ref.q_d_ddot.tolist()
        self.ref_pub.publish(ref_msg)
        internals_msg = self._internals_msg
        internals_msg.data = self.law.signals().tolist() + [t, dt, compute * 1e-9]
        self.internals_pub.publish(internals_msg)

    # --- main loop --------------------------------------------------------------------------
    def run(self, executor) -> int:
        """Spin until SIGINT/SIGTERM (called by :func:`run_node_with_loop`).

        ``spin_once`` with a short timeout; when it returned without a state callback, the
        state queue is swept (a missed EventsExecutor event would otherwise stall lock-step).
        """
        executor.add_node(self)
        try:
            while ok():
                n0 = self._callbacks
                executor.spin_once(timeout_sec=0.01)
                if self._callbacks == n0:
                    sweep(self.state_sub, self._on_state)
        finally:
            executor.remove_node(self)
        return 0

    # --- diagnostics ------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        w = self.stats.take_window()
        c50, c99, cmax = _pct(w['compute'])
        p50, p99, pmax = _pct(w['period'])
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
        ])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)

    def close(self) -> None:
        """Log the whole-run timing summary (called once at shutdown)."""
        # the last answers reach every reader (plant, recorder) before the writers go away
        wait_for_all_acked([self.torque_pub, self.theta_pub, self.ref_pub,
                            self.internals_pub], 1.0)
        if self.stats.samples:
            # plain stderr: rosout may be gone
            print(f'[INFO] [{self.get_name()}]: run summary: {self.stats.summary()}; '
                  f'states skipped (stale) {self.states_skipped}; states lost '
                  f'{self.states_lost}; law swaps {self.swaps}', file=sys.stderr, flush=True)


def main(args=None) -> int:
    """Entry point of the ``controller`` executable."""
    return run_node_with_loop(AdaptiveControllerNode, args, node_name=NODE_NAME, graceful=True)


if __name__ == '__main__':
    sys.exit(main())
