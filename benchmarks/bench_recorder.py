"""Recorder throughput (messages/s without drops) and bag size per simulated second.

Two measurements, both with the real ``recorder`` executable on an isolated localhost domain
(environment as ``adaptive_control.testing.harness``'s ``ros_env``):

1. **Throughput.** A load process (this file with ``--publish``) publishes
   ``sensor_msgs/JointState`` messages shaped like the plant's (two joints, stamps ``k`` ms,
   the plant's writer QoS: reliable, KEEP_LAST 1000) at a staircase of rates, ``step_seconds``
   each with a ``pause`` between steps, in bursts of ``rate / 1000`` every millisecond. The
   recorder records the topic; after the last step and once the recorder is idle, it is
   stopped with SIGINT, and the bag is read back: a step's *drops* are the stamps of that
   step missing from the bag. The result is the highest achieved rate of a step without
   drops (all slower steps without drops too), the recorder's CPU during each step
   (``psutil``, 100 % = one core), and its own loss counters (``metadata.yaml``).
2. **Bag size.** ``sim_plant`` (real time, 1 kHz) + ``controller`` + ``recorder`` with its
   default topics for ``sim_seconds`` simulated seconds: bag bytes (every file of the bag
   directory) per simulated second, messages per topic, and the recorder's losses.

Usage::

    python benchmarks/bench_recorder.py [--rates 1000,2000,5000,10000,20000]
        [--step-seconds 3] [--sim-seconds 10] [--quick] [--domain N] [--json FILE]

or ``from bench_recorder import run; results = run()`` (``benchmarks/run_all.py``).
Target: >= 5000 msg/s without drops.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_ros import (Proc, _attempt, _clean, _plant_cmd, _target_cmd,  # noqa: E402
                       choose_domain, cpu_percent, executable, load_average, params_file,
                       release_domain, ros_env)

from common import fmt, work_dir  # noqa: E402

from adaptive_control.testing.harness import summaries  # noqa: E402


TOPIC = '/bench/joint_states'
PERIOD_NS = 1_000_000
DEFAULT_RATES = (1000, 2000, 5000, 10000, 20000)
#: target (messages per second without drops)
TARGET_MSG_PER_S = 5000.0


# --- the load process ----------------------------------------------------------------------

def publish_main(argv) -> int:
    """``--publish``: wait for a subscriber, publish the staircase, print one JSON line."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--publish', action='store_true')
    ap.add_argument('--topic', default=TOPIC)
    ap.add_argument('--rates', required=True)
    ap.add_argument('--step-seconds', type=float, required=True)
    ap.add_argument('--pause', type=float, default=1.0)
    ap.add_argument('--wait', type=float, default=30.0)
    args = ap.parse_args(argv)
    rates = [float(r) for r in args.rates.split(',')]

    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('bench_load')
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    pub = node.create_publisher(JointState, args.topic, qos)
    steps = []
    try:
        end = time.monotonic() + args.wait
        while pub.get_subscription_count() < 1:
            if time.monotonic() > end:
                print(json.dumps({'error': f'no subscriber on {args.topic} after '
                                           f'{args.wait:g} s'}), flush=True)
                return 1
            time.sleep(0.05)
        time.sleep(1.0)   # let the reliable endpoints settle
        msg = JointState()
        msg.name = ['joint1', 'joint2']
        msg.position = [0.1, 0.2]
        msg.velocity = [0.3, 0.4]
        msg.effort = [0.5, 0.6]
        stamp = msg.header.stamp
        k = 0
        publish = pub.publish
        for rate in rates:
            n = int(round(rate * args.step_seconds))
            batch = max(1, int(round(rate / 1000.0)))
            tick = batch / rate
            first = k
            t0 = time.monotonic_ns()
            t_next = time.monotonic()
            sent = 0
            while sent < n:
                for _ in range(min(batch, n - sent)):
                    ns = k * PERIOD_NS
                    stamp.sec = ns // 1_000_000_000
                    stamp.nanosec = ns % 1_000_000_000
                    publish(msg)
                    k += 1
                    sent += 1
                t_next += tick
                delay = t_next - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            t1 = time.monotonic_ns()
            steps.append({'rate': rate, 'first_k': first, 'last_k': k - 1, 'sent': sent,
                          't0_ns': t0, 't1_ns': t1,
                          'achieved_msg_per_s': sent / ((t1 - t0) * 1e-9)})
            time.sleep(args.pause)
        print(json.dumps({'steps': steps}), flush=True)
        return 0
    finally:
        node.destroy_publisher(pub)
        node.destroy_node()
        rclpy.try_shutdown()


# --- reading the bag ------------------------------------------------------------------------

def bag_stamps(bag_dir, topic: str) -> list[int]:
    """``header.stamp`` (ns) of every message of ``topic`` in the bag."""
    from adaptive_control.bag.drops import header_stamp_ns
    from adaptive_control.bag.reader import BagReader
    reader = BagReader(bag_dir)
    return [header_stamp_ns(m.data) for m in reader.messages([topic])]


def bag_bytes(bag_dir) -> int:
    """Total size of the files of a bag directory."""
    return sum(p.stat().st_size for p in Path(bag_dir).rglob('*') if p.is_file())


def bag_metadata(bag_dir) -> dict:
    from adaptive_control.bag.metadata import read_metadata
    meta = read_metadata(bag_dir)
    if meta is None:
        return {}
    return {'message_count': meta.message_count, 'duration_s': meta.duration_ns * 1e-9,
            'topics': meta.topic_counts(), 'custom_data': dict(meta.custom_data)}


def _wait_idle(proc: Proc, limit: float, threshold: float = 10.0) -> None:
    """Wait (up to ``limit`` s) until ``proc`` uses less than ``threshold`` % CPU."""
    end = time.monotonic() + limit
    last = proc.sample()
    while time.monotonic() < end and proc.running():
        time.sleep(0.5)
        now = proc.sample()
        if last is None or now is None:
            return
        if 100.0 * (now[1] - last[1]) / ((now[0] - last[0]) * 1e-9) < threshold:
            return
        last = now


# --- the two measurements -------------------------------------------------------------------

def throughput(rates, step_seconds: float, pause: float, domain: int, work: Path) -> dict:
    """Return the staircase (see the module docstring); one entry per step plus the verdict."""
    env = ros_env(domain, work / 'ros_log')
    bag = work / 'throughput_bag'
    res: dict = {'rates': list(rates), 'step_seconds': step_seconds,
                 'load_start': load_average()}
    procs: list[Proc] = []
    try:
        rec = Proc('recorder', [executable('recorder'), '--ros-args', '-p', f'output:={bag}',
                                '-p', f'topics:=[{TOPIC}]', '-p', 'overwrite:=true'],
                   env, work)
        procs.append(rec)
        load = Proc('load', [sys.executable, str(Path(__file__).resolve()), '--publish',
                             '--rates', ','.join(str(r) for r in rates),
                             '--step-seconds', repr(step_seconds), '--pause', repr(pause)],
                    env, work)
        procs.append(load)
        limit = time.monotonic() + 60.0 + len(rates) * (step_seconds + pause) * 3
        while load.running() and time.monotonic() < limit:
            rec.sample()
            time.sleep(0.1)
        if load.running():
            res['error'] = 'the load process did not finish in time'
        load_code = load.stop()
        _wait_idle(rec, 30.0)
        rec_code = rec.stop(timeout=30.0)
        res['load_end'] = load_average()
        res['exit_codes'] = {'load': load_code, 'recorder': rec_code}
        lines = [ln for ln in load.output().splitlines() if ln.startswith('{')]
        report = json.loads(lines[-1]) if lines else {'error': 'no report from the load process'}
        if 'error' in report:
            res['error'] = report['error']
            res['logs'] = {p.name: p.tail() for p in procs}
            return res
        if rec_code != 0:
            res['error'] = (f'recorder exit code {rec_code}' if rec_code != -9 else
                            'the recorder did not exit within 30 s of SIGINT and was killed '
                            '(it had stopped receiving: a hang)')
            res['logs'] = {'recorder': rec.tail()}
        stamps = bag_stamps(bag, TOPIC)
        ks = sorted({s // PERIOD_NS for s in stamps if s is not None})
        import bisect
        steps = []
        for st in report['steps']:
            lo = bisect.bisect_left(ks, st['first_k'])
            hi = bisect.bisect_right(ks, st['last_k'])
            recorded = hi - lo
            steps.append({'rate': st['rate'], 'achieved_msg_per_s': st['achieved_msg_per_s'],
                          'sent': st['sent'], 'recorded': recorded,
                          'dropped': st['sent'] - recorded,
                          'recorder_cpu_percent': cpu_percent(rec, st['t0_ns'], st['t1_ns'])})
        res['steps'] = steps
        # a step counts at its nominal rate if the load process reached 90 % of it
        best = math.nan
        best_achieved = math.nan
        for st in steps:
            if st['dropped'] != 0:
                break
            if st['achieved_msg_per_s'] >= 0.9 * st['rate']:
                best, best_achieved = st['rate'], st['achieved_msg_per_s']
        res['max_msg_per_s_without_drops'] = best
        res['achieved_msg_per_s_at_max'] = best_achieved
        res['all_steps_without_drops'] = all(st['dropped'] == 0 for st in steps)
        res['bag'] = bag_metadata(bag)
        res['target_msg_per_s'] = TARGET_MSG_PER_S
        res['meets_target'] = bool(math.isfinite(best) and best >= TARGET_MSG_PER_S)
        return res
    finally:
        for p in procs:
            if p.running():
                p.kill()


def bag_size(sim_seconds: float, domain: int, work: Path, law: str = 'arteaga_tang') -> dict:
    """Plant (real time) + controller + recorder (default topics): bytes per simulated second."""
    env = ros_env(domain, work / 'ros_log')
    pfile = params_file()
    bag = work / 'graph_bag'
    res: dict = {'sim_seconds': float(sim_seconds), 'load_start': load_average()}
    procs: list[Proc] = []
    try:
        rec = Proc('recorder', [executable('recorder'), '--ros-args', '-p', f'output:={bag}',
                                '-p', 'overwrite:=true'], env, work)
        procs.append(rec)
        # the graph's commands (node-specific rules after the params file: the law wins)
        ctrl = Proc('controller', _target_cmd('controller', law, pfile), env, work)
        procs.append(ctrl)
        plant = Proc('sim_plant', _plant_cmd(pfile, 'realtime', float(sim_seconds), 2), env,
                     work)
        procs.append(plant)
        limit = time.monotonic() + sim_seconds + 90.0
        while plant.running() and time.monotonic() < limit:
            rec.sample()
            time.sleep(0.25)
        if plant.running():
            res['error'] = 'the plant did not finish in time'
        codes = {'sim_plant': plant.stop()}
        codes['controller'] = ctrl.stop()
        _wait_idle(rec, 20.0)
        codes['recorder'] = rec.stop(timeout=30.0)
        res['load_end'] = load_average()
        res['exit_codes'] = codes
        if any(codes.values()):
            res['error'] = res.get('error', f'non-zero exit codes {codes}')
            res['logs'] = {p.name: p.tail() for p in procs}
        meta = bag_metadata(bag)
        size = bag_bytes(bag) if bag.is_dir() else 0
        res['bag_bytes'] = size
        res['bytes_per_sim_second'] = size / sim_seconds
        res['messages'] = meta.get('message_count')
        res['messages_per_sim_second'] = (meta['message_count'] / sim_seconds
                                          if meta.get('message_count') is not None else None)
        res['topics'] = meta.get('topics', {})
        # the recorder's losses from its run summary (none if it did not close its bag)
        done = recorder_summary(work / 'ros_log')
        if done is None:
            res['error'] = res.get('error', 'the recorder wrote no run summary')
            return res
        res['recorder_end'] = done['end']
        res['dropped_stamp_gaps'] = done['dropped_stamp_gaps']
        # an integer, or 'not counted' (the recorder's count_lost_events is off by default)
        lost = done['dropped_message_lost_events']
        res['dropped_message_lost_events'] = 'not counted' if lost is None else lost
        # per JointState stream: only /joint_states is complete by design (the controller's
        # ~/reference skips the states the controller skipped or lost)
        res['stamp_gaps'] = {t: e['stamp_gaps'] for t, e in done['topics'].items()
                             if 'stamp_gaps' in e}
        res['joint_states_missing'] = res['stamp_gaps'].get('/joint_states', {}).get('missing')
        return res
    finally:
        for p in procs:
            if p.running():
                p.kill()


def recorder_summary(ros_log_dir: Path) -> dict | None:
    """Return the newest run summary of the recorder under ``ros_log_dir`` (None if none)."""
    found = summaries(ros_log_dir, 'recorder')
    return found[-1] if found else None


def run(rates=DEFAULT_RATES, step_seconds: float = 3.0, pause: float = 1.0,
        sim_seconds: float = 10.0, *, quick: bool = False, domain: int | None = None,
        law: str = 'arteaga_tang', keep_logs=None, verbose: bool = True) -> dict:
    """Both recorder measurements; print a table, return the numbers.

    Returns
    -------
    dict
        ``{'throughput': {'steps': [...], 'max_msg_per_s_without_drops', 'meets_target',
        ...}, 'bag': {'bytes_per_sim_second', 'messages_per_sim_second', 'topics', ...},
        'load_start', 'load_end', 'domain'}``; a part that fails has an ``'error'`` entry.
    """
    if quick:
        rates, step_seconds, pause, sim_seconds = (1000, 5000), 0.3, 0.3, 1.0
    rates = [float(r) for r in rates]
    if not rates or min(rates) <= 0 or step_seconds <= 0 or sim_seconds <= 0:
        raise ValueError('rates, step_seconds and sim_seconds must be positive')
    domain_id, lease = choose_domain(domain)
    work, tmp = work_dir(keep_logs, 'bench_recorder_')
    out: dict = {'domain': domain_id, 'load_start': load_average()}
    try:
        for key, fn in (('throughput', lambda: throughput(rates, step_seconds, pause,
                                                          domain_id, work / 'throughput')),
                        ('bag', lambda: bag_size(sim_seconds, domain_id, work / 'bag', law))):
            (work / key).mkdir(parents=True, exist_ok=True)
            # a recorder that hangs under overload is a finding, not a flake: no second try
            out[key] = _attempt(fn, tries=1 if key == 'throughput' else 2)
    finally:
        release_domain(lease)
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    out['load_end'] = load_average()
    if verbose:
        print(format_table(out))
    return out


def _f(v, spec='{:.0f}'):
    return fmt(v, spec)


def format_table(res: dict) -> str:
    """Return the result of :func:`run` as a text table."""
    ls, le = res.get('load_start', {}), res.get('load_end', {})
    lines = [f"recorder: domain {res.get('domain')}; load {ls.get('1min')} -> {le.get('1min')}"
             f" on {ls.get('cpus')} cores"]
    t = res.get('throughput', {})
    if t.get('steps'):
        lines.append(f"{'rate':>8} {'achieved':>9} {'sent':>7} {'recorded':>8} {'dropped':>7} "
                     f"{'rec CPU %':>9}")
        for st in t['steps']:
            lines.append(f"{_f(st['rate']):>8} {_f(st['achieved_msg_per_s']):>9} "
                         f"{st['sent']:>7} {st['recorded']:>8} {st['dropped']:>7} "
                         f"{_f(st['recorder_cpu_percent'], '{:.1f}'):>9}")
        lines.append(f"max msg/s without drops: {_f(t.get('max_msg_per_s_without_drops'))} "
                     f"(achieved {_f(t.get('achieved_msg_per_s_at_max'))}; "
                     f"target >= {TARGET_MSG_PER_S:.0f}: "
                     f"{'ok' if t.get('meets_target') else 'MISSED'})")
    if t.get('error'):
        lines.append(f"throughput: ERROR {t['error']}")
    b = res.get('bag', {})
    if 'bytes_per_sim_second' in b:
        lines.append(f"bag: {_f(b['bytes_per_sim_second'] / 1024, '{:.1f}')} KiB per simulated s"
                     f" ({_f(b.get('messages_per_sim_second'))} msg/s, "
                     f"{b.get('sim_seconds'):g} s real time; /joint_states missing "
                     f"{b.get('joint_states_missing')}, all stamp gaps "
                     f"{b.get('dropped_stamp_gaps')}, lost events "
                     f"{b.get('dropped_message_lost_events')})")
    if b.get('error'):
        lines.append(f"bag: ERROR {b['error']}")
    for part in (t, b):
        for name, tail in (part.get('logs') or {}).items():
            lines.append(f'  --- {name} log (tail) ---\n{tail}')
    return '\n'.join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if '--publish' in argv:
        return publish_main(argv)
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rates', default=','.join(str(r) for r in DEFAULT_RATES),
                    help='comma-separated publish rates (msg/s), ascending')
    ap.add_argument('--step-seconds', type=float, default=3.0)
    ap.add_argument('--pause', type=float, default=1.0)
    ap.add_argument('--sim-seconds', type=float, default=10.0)
    ap.add_argument('--quick', action='store_true', help='smoke run')
    ap.add_argument('--domain', type=int)
    ap.add_argument('--keep-logs')
    ap.add_argument('--json')
    args = ap.parse_args(argv)
    res = run([float(r) for r in args.rates.split(',')], args.step_seconds, args.pause,
              args.sim_seconds, quick=args.quick, domain=args.domain, keep_logs=args.keep_logs)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(_clean(res), indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
