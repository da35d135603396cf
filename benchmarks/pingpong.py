"""The bare transport floor of lock-step: an rclpy ping-pong with no maths and no plant.

Lock-step is one round trip per step: the plant publishes state ``k`` and waits for the
torque answering it before it integrates and publishes ``k + 1``. This script measures the
same round trip with nothing else in it -- what rclpy 7.1 and Fast DDS 2.14 cost at least, so
that the lock-step figures of ``bench_ros.py`` can be read against it:

- the *pinger* publishes a sensor_msgs/JointState like the plant's (``header.stamp`` and
  ``name[]`` filled, two joints, position / velocity / effort of two entries each) and waits
  for the answer before it sends the next, as the plant's lock-step loop does (``spin_once``
  with a 5 ms timeout; a sweep of the reader when it returned without the answer, see
  :func:`adaptive_control.nodes.common.sweep`);
- the *ponger* answers each state with a std_msgs/Float64MultiArray (labels ``tau_1,tau_2``)
  that encodes the stamp, as ``benchmarks/echo_node.py`` does, in the controller's
  ``spin_once`` loop (10 ms timeout, sweep when no callback ran);
- readers use :data:`~adaptive_control.nodes.common.QOS_CONTROL` (reliable KEEP_LAST 10),
  writers :data:`~adaptive_control.nodes.common.QOS_PUBLISH` (reliable KEEP_LAST 1000), the
  echo node's QoS; both sides run on :func:`~adaptive_control.nodes.common.make_executor`
  (the EventsExecutor every node uses).

After ``warmup`` uncounted round trips, ``n`` round trips are timed, each from just before
the publish to the return of the answer's callback (``time.perf_counter_ns``); reported:
round trips per second (``n`` / the wall time of the ``n``), p50 / p99 / max round-trip time,
and answers that did not encode the stamp just sent (``wrong_answers``, should be 0).

Two set-ups, both measured by :func:`run` (``bench_ros.py``'s ``transport_floor`` phase):

- ``cross-process``: the ponger in its own process (``pingpong.py pong``), the pinger in
  another (``pingpong.py ping``), as plant and controller run;
- ``one-process``: both nodes in one process on one executor (``pingpong.py local``). Here
  the sweeps cost something (the answer is already in the reader when ``spin_once`` returns
  from the ponger's callback): ~4400 round trips/s with them, ~5050/s with ``--no-sweep``
  (measured at load ~0.6); cross-process they make no difference.

Usage (the package's interpreter, the ROS environment of
``adaptive_control.testing.harness.ros_env``)::

    python benchmarks/pingpong.py pong  [--ros-args ...]
    python benchmarks/pingpong.py ping  [--n 5000] [--warmup 500] [--ros-args ...]
    python benchmarks/pingpong.py local [--n 5000] [--warmup 500] [--ros-args ...]

``ping`` and ``local`` print one line ``PINGPONG_RESULT {json}`` and exit 0 (1 on failure:
no peer within ``--wait`` seconds, or no answer within ``--retry`` seconds ``--max-retries``
times); ``pong`` runs until SIGINT/SIGTERM (exit 0).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

RESULT_MARK = 'PINGPONG_RESULT '
STATE_TOPIC = 'pingpong/state'
ANSWER_TOPIC = 'pingpong/answer'
PING_NODE = 'pingpong_ping'
PONG_NODE = 'pingpong_pong'
JOINT_NAMES = ('joint_1', 'joint_2')
TORQUE_LABELS = ('tau_1', 'tau_2')
#: the plant's lock-step poll (sim_plant ``_run_lockstep``) and the controller's (``run``)
PING_POLL_S = 0.005
PONG_POLL_S = 0.01


def encode_stamp(sec: int, nanosec: int) -> tuple[float, float]:
    """Return the answer to a state stamped ``(sec, nanosec)`` (as ``echo_node.encode_stamp``)."""
    return (nanosec * 1e-9, sec * 1e-3)


def percentiles_us(values_ns) -> dict:
    """p50 / p99 / max / n of durations in ns, in microseconds (NaN when empty)."""
    import numpy as np
    a = np.asarray(values_ns, dtype=float)
    if a.size == 0:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan, 'n': 0}
    us = a * 1e-3
    p50, p99 = np.percentile(us, [50, 99])
    return {'p50': float(p50), 'p99': float(p99), 'max': float(us.max()), 'n': int(us.size)}


def _node_classes():
    """Return the two node classes (imported late: ``--help`` needs no ROS)."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import (QOS_CONTROL, QOS_PUBLISH, labelled_layout, ok,
                                               sweep)

    class PongNode(Node):
        """JointState in, Float64MultiArray out (the stamp encoded), nothing in between."""

        def __init__(self):
            super().__init__(PONG_NODE)
            self.pub = self.create_publisher(Float64MultiArray, ANSWER_TOPIC, QOS_PUBLISH)
            self.sub = self.create_subscription(JointState, STATE_TOPIC, self._on_state,
                                                QOS_CONTROL)
            self._layout = labelled_layout(TORQUE_LABELS)
            self.answered = 0

        def _on_state(self, msg) -> None:
            stamp = msg.header.stamp
            self.pub.publish(Float64MultiArray(
                layout=self._layout, data=[stamp.nanosec * 1e-9, stamp.sec * 1e-3]))
            self.answered += 1

        def run(self, executor) -> int:
            """Run the controller's loop: ``spin_once``, a sweep when no callback ran."""
            executor.add_node(self)
            try:
                while ok():
                    n0 = self.answered
                    executor.spin_once(timeout_sec=PONG_POLL_S)
                    if self.answered == n0:
                        sweep(self.sub, self._on_state)
            finally:
                executor.remove_node(self)
            return 0

        def close(self) -> None:
            print(f'[{PONG_NODE}] answered {self.answered} states', flush=True)

    class PingNode(Node):
        """Publishes a plant-like JointState, waits for its answer, ``warmup + n`` times."""

        def __init__(self, n: int, warmup: int, wait: float, retry: float, max_retries: int,
                     local: bool, sweep: bool = True):
            super().__init__(PING_NODE)
            self.sweep = bool(sweep)
            self.n, self.warmup, self.wait = int(n), int(warmup), float(wait)
            self.retry, self.max_retries = float(retry), int(max_retries)
            self.pub = self.create_publisher(JointState, STATE_TOPIC, QOS_PUBLISH)
            self.sub = self.create_subscription(Float64MultiArray, ANSWER_TOPIC,
                                                self._on_answer, QOS_CONTROL)
            self.pong = PongNode() if local else None
            self._msg = JointState(name=list(JOINT_NAMES))
            self.got = 0
            self.wrong = 0
            self.retries = 0
            self._expect = (0.0, 0.0)

        def _on_answer(self, msg) -> None:
            d = msg.data
            if len(d) != 2 or (d[0], d[1]) != self._expect:
                self.wrong += 1
            self.got += 1

        def _send(self, k: int) -> None:
            sec, nanosec = divmod(k * 1_000_000, 1_000_000_000)   # 1 kHz stamps
            msg = self._msg
            msg.header.stamp.sec = sec
            msg.header.stamp.nanosec = nanosec
            msg.position = [1e-3 * k, -1e-3 * k]
            msg.velocity = [0.5, -0.5]
            msg.effort = [1.0, 2.0]
            self._expect = encode_stamp(sec, nanosec)
            self.pub.publish(msg)

        def _matched(self) -> bool:
            return self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0

        def run(self, executor) -> int:
            executor.add_node(self)
            if self.pong is not None:
                executor.add_node(self.pong)
            try:
                return self._run(executor)
            finally:
                executor.remove_node(self)
                if self.pong is not None:
                    executor.remove_node(self.pong)

        def _run(self, executor) -> int:
            end = time.monotonic() + self.wait
            while ok() and not self._matched():
                if time.monotonic() > end:
                    print(f'error: no ponger within {self.wait:g} s', file=sys.stderr)
                    return 1
                executor.spin_once(timeout_sec=0.05)
            settle = time.monotonic() + 0.25   # let the other side's matching settle
            while ok() and time.monotonic() < settle:
                executor.spin_once(timeout_sec=0.05)
            rtt = []
            t_start = 0
            for k in range(self.warmup + self.n):
                if k == self.warmup:
                    t_start = time.perf_counter_ns()
                want = self.got + 1
                t0 = time.perf_counter_ns()
                self._send(k)
                next_retry = time.monotonic() + self.retry
                while self.got < want:
                    executor.spin_once(timeout_sec=PING_POLL_S)
                    if not ok():
                        return 1
                    if self.sweep and self.got < want:   # a missed "message ready" event?
                        sweep(self.sub, self._on_answer)
                        if self.pong is not None and self.got < want:
                            sweep(self.pong.sub, self.pong._on_state)
                    if self.got < want and time.monotonic() > next_retry:
                        self.retries += 1
                        if self.retries > self.max_retries:
                            print(f'error: no answer to round trip {k} after {self.retry:g} s'
                                  f' ({self.retries - 1} retries)', file=sys.stderr)
                            return 1
                        self._send(k)
                        next_retry = time.monotonic() + self.retry
                if k >= self.warmup:
                    rtt.append(time.perf_counter_ns() - t0)
            wall = (time.perf_counter_ns() - t_start) * 1e-9
            result = {'setup': 'one-process' if self.pong is not None else 'cross-process',
                      'round_trips': self.n, 'warmup': self.warmup, 'wall_s': wall,
                      'round_trips_per_s': self.n / wall if wall > 0 else math.nan,
                      'rtt_us': percentiles_us(rtt), 'wrong_answers': self.wrong,
                      'retries': self.retries, 'answers': self.got}
            print(RESULT_MARK + json.dumps(result), flush=True)
            return 0

    return PingNode, PongNode


def parse_result(text: str) -> dict | None:
    """Return the last ``PINGPONG_RESULT`` of a pinger's output (None if there is none)."""
    for line in reversed(text.splitlines()):
        if line.startswith(RESULT_MARK):
            return json.loads(line[len(RESULT_MARK):])
    return None


def main(args=None) -> int:
    """Entry point: ``python benchmarks/pingpong.py {pong,ping,local} [options]``."""
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if args is None else args)
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('role', choices=('pong', 'ping', 'local'))
    ap.add_argument('--n', type=int, default=5000, help='timed round trips')
    ap.add_argument('--warmup', type=int, default=500, help='uncounted first round trips')
    ap.add_argument('--wait', type=float, default=30.0, help='s to wait for the ponger')
    ap.add_argument('--retry', type=float, default=2.0, help='s without an answer -> resend')
    ap.add_argument('--max-retries', type=int, default=3)
    ap.add_argument('--no-sweep', action='store_true',
                    help='ping/local: no sweep of the readers when spin_once returned without '
                         'the answer (the nodes sweep; this shows what the sweep costs)')
    opts = ap.parse_args(remove_ros_args(argv)[1:])
    if opts.n < 1 or opts.warmup < 0:
        ap.error('--n must be >= 1 and --warmup >= 0')

    from adaptive_control.nodes.common import run_node_with_loop

    PingNode, PongNode = _node_classes()  # noqa: N806 (classes)
    if opts.role == 'pong':
        factory = PongNode
    else:
        def factory():
            return PingNode(opts.n, opts.warmup, opts.wait, opts.retry, opts.max_retries,
                            local=opts.role == 'local', sweep=not opts.no_sweep)
    return run_node_with_loop(factory, argv, graceful=True)


# --- run from bench_ros.py -----------------------------------------------------------------

#: result keys of :func:`run` -> the pinger's ``setup``
SETUPS = {'cross_process': 'cross-process', 'one_process': 'one-process'}


def run(n: int = 5000, warmup: int = 500, *, domain: int, log_dir,
        setups=('cross_process', 'one_process'), timeout: float = 120.0) -> dict:
    """Run both set-ups as real processes on ``domain``, one after the other.

    Returns ``{setup: result}`` (keys of :data:`SETUPS`: ``cross_process``, ``one_process``).

    Each result has ``round_trips_per_s``, ``rtt_us`` (p50/p99/max/n), ``wrong_answers``,
    ``retries``, ``exit_codes``, ``load_start`` / ``load_end``, or ``error`` (with the log
    tails). The processes get ``adaptive_control.testing.harness``'s :func:`ros_env`.
    """
    here = Path(__file__).resolve().parent
    sys.path.insert(0, str(here))
    from common import load_average
    from adaptive_control.testing.harness import RosProcess, ros_env

    log_dir = Path(log_dir)
    env = ros_env(domain, log_dir / 'ros_log')
    script = [sys.executable, str(Path(__file__).resolve())]
    counts = ['--n', str(int(n)), '--warmup', str(int(warmup))]
    out: dict = {}
    for setup in setups:
        res: dict = {'load_start': load_average()}
        procs = []
        try:
            if setup == 'cross_process':
                procs.append(RosProcess(script + ['pong'], env=env, name='pong',
                                        log_path=log_dir / f'{setup}_pong.log'))
                procs.append(RosProcess(script + ['ping'] + counts, env=env, name='ping',
                                        log_path=log_dir / f'{setup}_ping.log'))
            elif setup == 'one_process':
                procs.append(RosProcess(script + ['local'] + counts, env=env, name='ping',
                                        log_path=log_dir / f'{setup}_ping.log'))
            else:
                raise ValueError(f'unknown set-up {setup!r}')
            pinger = procs[-1]
            finished = pinger.wait(timeout) is not None
            res['load_end'] = load_average()
            codes = {}
            for p in reversed(procs):
                codes[p.name] = p.stop(timeout=10.0) if p.running() else p.finish(1.0)
            res['exit_codes'] = codes
            found = parse_result(pinger.output())
            if found:
                res.update(found)
            if not finished:
                res['error'] = f'the pinger did not finish within {timeout:g} s'
            elif not found:
                res['error'] = 'the pinger printed no result'
            elif any(codes.values()):
                res['error'] = f'non-zero exit codes {codes}'
            elif found.get('wrong_answers'):
                res['error'] = f"{found['wrong_answers']} answers did not match their state"
            if res.get('error'):
                res['logs'] = {p.name: '\n'.join(p.output().splitlines()[-15:]) for p in procs}
        finally:
            for p in procs:
                if p.running():
                    p.kill()
        out[setup] = res
    return out


if __name__ == '__main__':
    sys.exit(main())
