"""The loop across a network link against one host.

Plant (``sim_plant``) and controller run as real processes in network namespaces
(:mod:`adaptive_control.testing.netns`): *one host* (both in one namespace, talking over its
loopback) or *two hosts* (one namespace each, over a veth link through a bridge), both with
Fast DDS on UDPv4 only (namespaces share ``/dev/shm``; real hosts have no shared memory) and
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``. The two layouts run alternately, ``repeats`` times
each, so that the load of the shared machine hits both alike.

- Real time (``mode:=realtime``, 1 kHz wall timer, ``seconds`` simulated seconds): from the
  nodes' own summaries (as :mod:`bench_ros` parses them): the plant's state-to-torque latency
  (state published -> torque received, p50 / p99 / max; matched in arrival order, so right
  while no state is skipped), *deadline misses*: the plant's ticks that brought no new torque
  (it integrated an older one; % of the ticks), the controller's states skipped (stale) and
  lost, the plant's torque timeouts.
  ``added_latency_*_us``: two hosts minus one host (medians over the repeats).
- Lock-step (``lockstep_steps`` steps): the plant's steps/s, one host and two hosts.

Skipped, with the reason, where network namespaces cannot be made (not root, no iproute2):
the result is ``{'skipped': reason}``.

Usage::

    python benchmarks/bench_multihost.py [--seconds 10] [--lockstep-steps 5000] [--repeats 2]
                                         [--quick] [--json FILE] [--keep-logs DIR]

Targets: deadline misses <= 1 % across the link on a quiet machine; the added
latency and the lock-step rates are reported next to the one-host figures.
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_ros import (executable, params_file, parse_controller_summary,  # noqa: E402
                       parse_plant_summary)
from common import fmt, load_average  # noqa: E402

from adaptive_control.testing import harness, netns  # noqa: E402

TARGETS = {'deadline_miss_percent': 1.0}
LAYOUTS = ('one_host', 'two_hosts')


def _phase(lan: netns.Lan, layout: str, mode: str, duration: float, domain: int,
           log_dir: Path) -> dict:
    """One run of plant + controller; the numbers of both summaries."""
    log_dir.mkdir(parents=True, exist_ok=True)
    hosts = ('a', 'a') if layout == 'one_host' else ('a', 'b')
    pfile = params_file()
    procs = []
    try:
        env = lan.env(domain, log_dir / 'ros', 'subnet')
        ctrl = harness.RosProcess(lan.command(hosts[1], [
            executable('controller'), '--ros-args', '--params-file', pfile,
            '-p', f'watchdog.mode:={mode}']), env=env, log_path=log_dir / 'controller.log',
            name='controller')
        procs.append(ctrl)
        plant = harness.RosProcess(lan.command(hosts[0], [
            executable('sim_plant'), '--ros-args', '--params-file', pfile,
            '-p', f'mode:={mode}', '-p', f'duration:={float(duration)!r}']), env=env,
            log_path=log_dir / 'sim_plant.log', name='sim_plant')
        procs.append(plant)
        code = plant.wait(120 + 3 * duration)
        if code is None:
            raise RuntimeError(f'{layout} {mode}: the plant did not finish; see {log_dir}')
        time.sleep(0.2)
        ctrl.stop()
        if code != 0:
            raise RuntimeError(f'{layout} {mode}: plant exit {code}: '
                               + '\n'.join(plant.output().splitlines()[-5:]))
        out = {'plant': parse_plant_summary(plant),
               'controller': parse_controller_summary(ctrl)}
        pl = out['plant']
        if mode == 'realtime' and pl.get('published'):
            # a tick whose period brought no new torque: the torque missed its deadline
            pl['deadline_miss_percent'] = 100.0 * pl.get('ticks_without_torque', 0) / \
                pl['published']
        return out
    finally:
        for p in procs:
            if p.running():
                p.stop()


def _median(runs: list[dict], *path):
    values = []
    for r in runs:
        v = r
        for key in path:
            v = v.get(key) if isinstance(v, dict) else None
        if isinstance(v, (int, float)):
            values.append(float(v))
    return statistics.median(values) if values else float('nan')


def run(seconds: float = 10.0, *, lockstep_steps: int = 5000, repeats: int = 2,
        quick: bool = False, verbose: bool = True, keep_logs: str | None = None) -> dict:
    """Run the benchmark; return the numbers (``{'skipped': reason}`` without namespaces)."""
    reason = netns.unavailable()
    if reason:
        return {'skipped': f'network namespaces unavailable: {reason}'}
    if quick:
        seconds, lockstep_steps, repeats = min(seconds, 1.0), min(lockstep_steps, 500), 1
    netns.sweep_stale()
    log_root = Path(keep_logs) if keep_logs else Path(tempfile.mkdtemp(prefix='bench_mh_'))
    lease = harness.allocate_domain()
    res: dict = {'seconds': seconds, 'lockstep_steps': lockstep_steps, 'repeats': repeats,
                 'load_start': load_average(), 'targets': TARGETS,
                 'transport': 'UDPv4 (no shared memory), ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET',
                 'realtime': {k: [] for k in LAYOUTS}, 'lockstep': {k: [] for k in LAYOUTS}}
    try:
        with netns.Lan(['a', 'b']) as lan:
            for i in range(repeats):
                order = LAYOUTS if i % 2 == 0 else LAYOUTS[::-1]
                for layout in order:
                    r = _phase(lan, layout, 'realtime', seconds, lease.domain_id,
                               log_root / f'realtime_{layout}_{i}')
                    res['realtime'][layout].append(r)
                    if verbose:
                        print(f'[bench_multihost] realtime {layout}: {r}', file=sys.stderr)
                for layout in order:
                    r = _phase(lan, layout, 'lockstep', lockstep_steps / 1000.0,
                               lease.domain_id, log_root / f'lockstep_{layout}_{i}')
                    res['lockstep'][layout].append(r)
                    if verbose:
                        print(f'[bench_multihost] lockstep {layout}: {r}', file=sys.stderr)
    finally:
        lease.release()
        if not keep_logs:
            shutil.rmtree(log_root, ignore_errors=True)
    summary = {}
    for layout in LAYOUTS:
        rt, ls = res['realtime'][layout], res['lockstep'][layout]
        summary[layout] = {
            'latency_p50_us': _median(rt, 'plant', 'latency_p50_us'),
            'latency_p99_us': _median(rt, 'plant', 'latency_p99_us'),
            'latency_max_us': _median(rt, 'plant', 'latency_max_us'),
            'deadline_miss_percent': _median(rt, 'plant', 'deadline_miss_percent'),
            'compute_over_period_percent': _median(rt, 'controller',
                                                   'compute_over_period_percent'),
            'states_skipped': _median(rt, 'controller', 'states_skipped'),
            'states_lost': _median(rt, 'controller', 'states_lost'),
            'torque_timeouts': _median(rt, 'plant', 'torque_timeouts'),
            'lockstep_steps_per_s': _median(ls, 'plant', 'steps_per_s'),
        }
    one, two = summary['one_host'], summary['two_hosts']
    summary['added_latency_p50_us'] = two['latency_p50_us'] - one['latency_p50_us']
    summary['added_latency_p99_us'] = two['latency_p99_us'] - one['latency_p99_us']
    summary['lockstep_ratio'] = (two['lockstep_steps_per_s'] / one['lockstep_steps_per_s']
                                 if one['lockstep_steps_per_s'] else float('nan'))
    summary['meets_deadline_target'] = two['deadline_miss_percent'] <= \
        TARGETS['deadline_miss_percent']
    res['summary'] = summary
    res['load_end'] = load_average()
    if verbose:
        print(format_table(res))
    return res


def table_rows(res: dict) -> list[tuple[str, str, str, str, str]]:
    """``(metric, two hosts, one host, difference, target)`` rows for run_all's table."""
    if 'skipped' in res:
        return [('skipped', res['skipped'], '', '', '')]
    s = res['summary']
    one, two = s['one_host'], s['two_hosts']
    f = fmt
    miss = ('<= 1 % ' + ('ok' if s['meets_deadline_target'] else 'MISSED'))
    return [
        ('1 kHz latency p50 us (2 hosts | 1 host)', f(two['latency_p50_us']),
         f(one['latency_p50_us']), fmt(s['added_latency_p50_us'], '{:+.1f}'), ''),
        ('1 kHz latency p99 us', f(two['latency_p99_us']), f(one['latency_p99_us']),
         fmt(s['added_latency_p99_us'], '{:+.1f}'), ''),
        ('1 kHz deadline misses %', f(two['deadline_miss_percent'], '{:.2f}'),
         f(one['deadline_miss_percent'], '{:.2f}'), '', miss),
        ('1 kHz states skipped / lost', f"{f(two['states_skipped'], '{:.0f}')} / "
         f"{f(two['states_lost'], '{:.0f}')}", f"{f(one['states_skipped'], '{:.0f}')} / "
         f"{f(one['states_lost'], '{:.0f}')}", '', ''),
        ('lock-step steps/s', f(two['lockstep_steps_per_s'], '{:.0f}'),
         f(one['lockstep_steps_per_s'], '{:.0f}'), f"x{f(s['lockstep_ratio'], '{:.2f}')}", ''),
    ]


def format_table(res: dict) -> str:
    """Return the rows as text, with the load average."""
    rows = [('metric', '2 hosts (veth)', '1 host (lo)', 'difference', 'target')]
    rows += table_rows(res)
    widths = [max(len(str(r[i])) for r in rows) for i in range(5)]
    lines = ['  '.join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    if 'load_start' in res:
        lines.append(f"load {res['load_start'].get('1min')} -> "
                     f"{res.get('load_end', {}).get('1min')}")
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=10.0)
    ap.add_argument('--lockstep-steps', type=int, default=5000)
    ap.add_argument('--repeats', type=int, default=2)
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--json', help='write the results here')
    ap.add_argument('--keep-logs', help='keep the nodes\' logs in this directory')
    args = ap.parse_args(argv)
    res = run(args.seconds, lockstep_steps=args.lockstep_steps, repeats=args.repeats,
              quick=args.quick, keep_logs=args.keep_logs)
    if 'skipped' in res:
        print(f'[bench_multihost] skipped: {res["skipped"]}')
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2, default=str) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
