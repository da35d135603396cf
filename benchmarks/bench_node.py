"""The controller node's own per-sample work, in process: the Panda and the paper's arm.

An :class:`~adaptive_control.nodes.controller.AdaptiveControllerNode` is constructed with
rclpy in this process (``robot``, ``law: arteaga_tang``, and the decimation of
``~/internals`` and ``~/theta_hat`` when the installed schema has it), and fed prebuilt
``sensor_msgs/JointState`` messages through its state callback directly, one per period
(stamps ``k / rate``; positions and velocities on the reference plus a small offset, so the
law adapts and no guard trips). By default a second node in the same process subscribes to
the four per-sample topics (``joint_torques``, ``~/theta_hat``, ``~/reference``,
``~/internals``), as a plant and a recorder would: every publish then delivers to a matched
reader (``--no-readers`` leaves them unmatched). Nothing spins; the readers' queues overwrite.

Per sample it times (``perf_counter_ns``):

- ``callback``: the whole state callback (validation, reference, session, law step, the
  publishes);
- ``law_step``: the law's ``update`` call alone (wrapped);
- ``node``: callback minus law step -- the node's own work (validation, reference, session,
  the four publishes);
- ``state_to_torque``: the node's ``compute_time`` (callback entry to torque published), as
  its diagnostics report it;
- ``node_cpu``: ``node`` in this thread's CPU time (``thread_time_ns``): what the node's work
  costs without the time the loaded machine gave to other processes meanwhile.

p50/p99/max in us over ``--samples`` samples after ``--warmup``, each configuration in its own
process (one rclpy context each, no state shared), with the load (``uptime``) before and
after. Targets (7 joints): node <= 60 us p50; state to torque <= 150 us p50. Numbers only: no
target is asserted; a loaded machine shows in the load column.

Usage (the package installed, the venv's python)::

    python benchmarks/bench_node.py [--samples 3000] [--robots panda,paper] [--every 1,10]
        [--no-readers] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

from common import fmt, load_average

TARGETS = {'node_p50_us': 60.0, 'state_to_torque_p50_us': 150.0}
ROBOTS = ('panda', 'reyes_kelly')


def _percentiles(values_ns) -> dict:
    a = np.asarray(values_ns, dtype=float) * 1e-3
    if not a.size:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan}
    return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)),
            'max': float(a.max())}


def _states(joint_names, trajectory, rate: float, count: int):
    """``count`` JointState messages at stamps ``k / rate`` near the reference."""
    from sensor_msgs.msg import JointState
    from adaptive_control.timebase import period_ns
    T = period_ns(rate)
    out = []
    n = len(joint_names)
    offset = 0.01 * np.cos(np.arange(n))
    for k in range(count):
        ns = k * T
        ref = trajectory.evaluate(ns * 1e-9)
        msg = JointState(name=list(joint_names))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.position = [float(v) for v in ref.q_d + offset]
        msg.velocity = [float(v) for v in ref.q_d_dot]
        msg.effort = [0.0] * n
        out.append(msg)
    return out


def measure(robot: str, every: int, samples: int, warmup: int, readers: bool) -> dict:
    """Run one configuration in this process (rclpy initialised here); return its numbers."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.config.controller import SCHEMA
    from adaptive_control.nodes.controller import AdaptiveControllerNode

    args = ['--ros-args', '-p', f'robot:={robot}', '-p', 'law:=arteaga_tang']
    decimation = 'publish.internals_every' in SCHEMA
    if decimation:
        args += ['-p', f'publish.internals_every:={every}',
                 '-p', f'publish.theta_hat_every:={every}']
    elif every != 1:
        return {'robot': robot, 'every': every, 'skipped': 'no publish.*_every parameters'}
    rclpy.init(args=args)
    node = AdaptiveControllerNode()
    reader = None
    if readers:
        reader = rclpy.create_node('bench_node_reader')
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        ns = node.get_fully_qualified_name()
        for msg_type, topic in ((Float64MultiArray, '/joint_torques'),
                                (Float64MultiArray, f'{ns}/theta_hat'),
                                (JointState, f'{ns}/reference'),
                                (Float64MultiArray, f'{ns}/internals')):
            reader.create_subscription(msg_type, topic, lambda m: None, qos)
        deadline = time.monotonic() + 10.0
        pubs = (node.torque_pub, node.theta_pub, node.ref_pub, node.internals_pub)
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() > 0 for p in pubs):
            time.sleep(0.01)
        matched = all(p.get_subscription_count() > 0 for p in pubs)
    law_ns, law_cpu = [], []
    law = node.session.law
    update = law.update
    clock, cpu = time.perf_counter_ns, time.thread_time_ns

    def timed_update(*a, **k):
        c, t = cpu(), clock()
        try:
            return update(*a, **k)
        finally:
            law_ns.append(clock() - t)
            law_cpu.append(cpu() - c)

    law.update = timed_update
    rate = 1e9 / node.session.period_ns
    msgs = _states(node.joint_names, node.session.trajectory, rate, warmup + samples)
    cb_ns, cb_cpu = [], []
    for msg in msgs:
        c, t = cpu(), clock()
        node._on_state(msg)
        cb_ns.append(clock() - t)
        cb_cpu.append(cpu() - c)
    compute = node.stats.take_window()['compute']
    law_ns, cb_ns, compute = (np.asarray(law_ns[warmup:]), np.asarray(cb_ns[warmup:]),
                              np.asarray(list(compute)[warmup:]))
    law_cpu, cb_cpu = np.asarray(law_cpu[warmup:]), np.asarray(cb_cpu[warmup:])
    out = {'robot': robot, 'joints': len(node.joint_names),
           'parameters': len(node.model.param_names), 'every': every if decimation else 1,
           'readers': bool(readers) and matched if readers else False, 'samples': samples,
           'answered': int(node.stats.samples), 'state': node.session.state,
           'callback': _percentiles(cb_ns), 'law_step': _percentiles(law_ns),
           'node': _percentiles(cb_ns - law_ns), 'state_to_torque': _percentiles(compute),
           'node_cpu': _percentiles(cb_cpu - law_cpu), 'law_step_cpu': _percentiles(law_cpu),
           # the compiled Arteaga-Tang step: regressors in its kernel or through the model
           'regressor_path': getattr(law, 'regressor_path', None)}
    node.destroy_node()
    if reader is not None:
        reader.destroy_node()
    rclpy.shutdown()
    return out


def table_rows(results: list) -> list[str]:
    head = (f"{'robot':<6} {'n':>2} {'p':>3} {'every':>5} {'readers':>7}  "
            f"{'node p50/p99':>14}  {'law p50/p99':>14}  {'callback p50/p99':>16}  "
            f"{'state->torque p50/p99':>21}  {'node CPU p50/p99':>16}  state")
    rows = [head]
    for r in results:
        if 'skipped' in r:
            rows.append(f"{r['robot']:<6} every {r['every']}: skipped ({r['skipped']})")
            continue

        def pp(key):
            return f"{fmt(r[key]['p50'])}/{fmt(r[key]['p99'])}"
        rows.append(f"{r['robot']:<6} {r['joints']:>2} {r['parameters']:>3} {r['every']:>5} "
                    f"{str(r['readers']):>7}  {pp('node'):>14}  {pp('law_step'):>14}  "
                    f"{pp('callback'):>16}  {pp('state_to_torque'):>21}  {pp('node_cpu'):>16}  "
                    f"{r['state']}" + (f"  regressors: {r['regressor_path']}"
                                       if r.get('regressor_path') else ''))
    return rows


def run(samples: int = 3000, warmup: int = 300, robots=ROBOTS, every=(1, 10),
        readers: bool = True) -> dict:
    """Each (robot, every) in a fresh process; print the table; return the results."""
    before = load_average()
    results = []
    env = dict(os.environ)
    env.setdefault('ROS_LOG_DIR', os.path.join(os.environ.get('TMPDIR', '/tmp'),
                                               'bench_node_logs'))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    for robot in robots:
        for e in every:
            cmd = [sys.executable, os.path.abspath(__file__), '--one', robot, str(e),
                   '--samples', str(samples), '--warmup', str(warmup)]
            if not readers:
                cmd.append('--no-readers')
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
            line = [ln for ln in proc.stdout.splitlines() if ln.startswith('{')]
            if proc.returncode != 0 or not line:
                results.append({'robot': robot, 'every': e,
                                'skipped': f'failed: {proc.stderr.strip()[-400:]}'})
                continue
            results.append(json.loads(line[-1]))
    after = load_average()
    print(f'load before {before}, after {after}')
    for row in table_rows(results):
        print(row)
    print(f"targets (7 joints): node <= {TARGETS['node_p50_us']:g} us p50; node compute per "
          f"7-joint sample, state in to torque out: p50 <= "
          f"{TARGETS['state_to_torque_p50_us']:g} us")
    for r in results:
        if r.get('joints') == 7 and 'node' in r:
            print(f"  {r['robot']} every {r['every']}: node p50 {fmt(r['node']['p50'])} us "
                  f"({'met' if r['node']['p50'] <= TARGETS['node_p50_us'] else 'missed'}); "
                  f"state to torque p50 {fmt(r['state_to_torque']['p50'])} us ("
                  + ('met' if r['state_to_torque']['p50'] <= TARGETS['state_to_torque_p50_us']
                     else 'missed') + ')')
    return {'meta': {'load_before': before, 'load_after': after, 'targets': TARGETS},
            'results': results}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--samples', type=int, default=3000)
    ap.add_argument('--warmup', type=int, default=300)
    ap.add_argument('--robots', default=','.join(ROBOTS))
    ap.add_argument('--every', default='1,10', help='decimations of internals and theta_hat')
    ap.add_argument('--no-readers', action='store_true')
    ap.add_argument('--json', help='write the results here')
    ap.add_argument('--one', nargs=2, metavar=('ROBOT', 'EVERY'), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.samples < 1 or args.warmup < 0:
        ap.error('--samples must be >= 1 and --warmup >= 0')
    if args.one:
        print(json.dumps(measure(args.one[0], int(args.one[1]), args.samples, args.warmup,
                                 not args.no_readers)))
        return 0
    every = [int(e) for e in args.every.split(',') if e.strip()]
    if not every or min(every) < 1:
        ap.error('--every: positive integers, e.g. 1,10')
    out = run(args.samples, args.warmup, [r for r in args.robots.split(',') if r], every,
              not args.no_readers)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
