"""The Foxglove bridge beside the 1 kHz loop: what it forwards, what it costs.

Three real-time runs of ``bench_ros.realtime_phase`` (plant + controller + the probe of this
process, which measures the loop exactly as ``bench_ros`` does), one after the other on the
same domain:

- ``no_bridge``: the loop alone (the reference);
- ``bridge``: ``foxglove_bridge`` running, no client connected;
- ``bridge_client``: ``foxglove_bridge`` with one WebSocket client (a separate process, this
  script with ``--client``) subscribed to every channel -- all default topics at 1 kHz.

Reported per run: the controller's state-to-torque latency at the probe (p50 / p99), deadline
misses, the loop's lost messages (states the controller never got, torques the plant never
got: "dropped control messages in the graph"); for the bridge runs the bridge's CPU (psutil,
user + system time over the run / wall time, 100 % = one core) and, with the client, the rate
the client received per topic (messages / s over the loop's steady window, from sample 0 +
warmup to the last state: start-up bursts such as the nodes' parameter events fall before it;
:func:`client_rates`). The target: no lost
control message, controller latency with a client within 0.05 ms (p50) of without.

Usage::

    python benchmarks/bench_foxglove.py [--seconds 20] [--warmup 2] [--domain N] [--quick]
                                        [--json FILE]

or ``from bench_foxglove import run`` (``benchmarks/run_all.py``).
"""
from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import re
import shutil
import signal
import sys
import time
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_ros  # noqa: E402
from common import fmt, load_average, work_dir  # noqa: E402

from adaptive_control.testing.harness import RosProcess, ros_env  # noqa: E402

TARGETS = {'lost_control_messages': 0, 'latency_p50_with_client_over_without_ms': 0.05}
RUNS = ('no_bridge', 'bridge', 'bridge_client')


# --- the client process -------------------------------------------------------------------------

def client_main(port: int, seconds: float, out: str, settle: float = 1.0) -> int:
    """Connect, subscribe to every channel, count data frames per topic; write JSON to ``out``.

    Runs until ``seconds`` pass or SIGINT/SIGTERM; channels advertised later are subscribed
    as they come. The rates are :func:`client_rates` with ``settle``.
    """
    import struct

    from websockets.sync.client import connect

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    deadline = time.monotonic() + 30.0
    ws = None
    while ws is None:
        try:
            ws = connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],
                         max_size=None, open_timeout=5)
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    topics: dict[int, str] = {}
    arrivals: dict[str, list[float]] = {}
    end = time.monotonic() + seconds
    while not stop and time.monotonic() < end:
        try:
            m = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        except Exception:   # the server went away
            break
        if isinstance(m, str):
            op = json.loads(m)
            unknown = re.match(r'Unknown channel ID: (\d+)', op.get('message', '')) \
                if op.get('op') == 'status' else None
            if unknown and int(unknown.group(1)) in topics:
                # foxglove-sdk 0.30.3 queues an advertise before it registers the channel
                # for the client: a subscribe that comes back at once can miss it; again
                cid = int(unknown.group(1))
                time.sleep(0.05)
                ws.send(json.dumps({'op': 'subscribe',
                                    'subscriptions': [{'id': cid, 'channelId': cid}]}))
            elif op.get('op') == 'unadvertise':
                for cid in op.get('channelIds', []):
                    topics.pop(cid, None)
            if op.get('op') == 'advertise':
                subs = []
                for c in op['channels']:
                    topics[c['id']] = c['topic']
                    subs.append({'id': c['id'], 'channelId': c['id']})
                ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
            continue
        if m[0] != 0x01:
            continue
        topic = topics.get(struct.unpack_from('<I', m, 1)[0], '?')
        arrivals.setdefault(topic, []).append(time.monotonic())
    ws.close()
    counts = {t: len(a) for t, a in arrivals.items()}
    Path(out).write_text(json.dumps({'counts': counts,
                                     'rates': client_rates(arrivals, settle=settle)}))
    return 0


def client_rates(arrivals: dict[str, list[float]], *, settle: float = 1.0,
                 min_window: float = 2.0, loop_topic: str = '/joint_states') -> dict[str, float]:
    """Messages per second per topic at the client, over the loop's steady window.

    The window runs from ``settle`` s after the first ``loop_topic`` message (the loop's
    sample 0) to its last one: the start-up bursts -- the parameter events of the nodes
    declaring their parameters, a transient-local topic's history -- come before it. Without
    ``loop_topic`` each topic's own window is used (from ``settle`` s after its first message
    to its last). Each rate is the topic's messages inside the window over the window's
    length; a window shorter than ``min_window`` s gives NaN (no rate).

    Parameters
    ----------
    arrivals : dict
        ``{topic: receive times (s, monotonic, ascending)}``.
    settle, min_window : float
        Seconds skipped after the start; the shortest window that gives a rate.
    loop_topic : str
        The topic whose messages define the steady window.
    """
    loop = arrivals.get(loop_topic)
    out = {}
    for topic, times in arrivals.items():
        ref = loop if loop else times
        t0, t1 = ref[0] + settle, ref[-1]
        if t1 - t0 < min_window:
            out[topic] = math.nan
            continue
        inside = bisect.bisect_right(times, t1) - bisect.bisect_left(times, t0)
        out[topic] = inside / (t1 - t0)
    return out


# --- the benchmark ------------------------------------------------------------------------------

def _start_bridge(env: dict, log_dir: Path) -> tuple[RosProcess, int]:
    proc = RosProcess([bench_ros.executable('foxglove_bridge'), '--ros-args', '-p', 'port:=0'],
                      env=env, log_path=log_dir / 'foxglove_bridge.log', name='foxglove_bridge')
    if not proc.wait_for_output('Foxglove WebSocket server on ws://', 60.0):
        proc.stop()
        raise RuntimeError(f'foxglove_bridge did not start:\n{proc.output()[-2000:]}')
    port = int(re.search(r'ws://127\.0\.0\.1:(\d+)', proc.output()).group(1))
    return proc, port


def _cpu_seconds(pid: int) -> float:
    try:
        t = psutil.Process(pid).cpu_times()
        return t.user + t.system
    except psutil.Error:
        return math.nan


def _loop_summary(r: dict) -> dict:
    lost = r.get('lost_messages', {})
    control = {k: v for k, v in lost.items() if k in ('states_at_controller',
                                                      'torques_at_plant')}
    published = {'/joint_states': (r.get('plant') or {}).get('published'),
                 '/joint_torques': (r.get('controller') or {}).get('samples')}
    return {'latency_us': r.get('latency_us'), 'deadline': r.get('deadline'),
            'published': published,
            'lost_control_messages': sum(control.values()) if control else None,
            'lost_messages': lost, 'cpu_percent': r.get('cpu_percent'),
            'load_start': r.get('load_start'), 'load_end': r.get('load_end'),
            'exit_codes': r.get('exit_codes'), **({'error': r['error']} if 'error' in r
                                                  else {})}


def one_run(kind: str, seconds: float, warmup: float, domain: int, log_dir: Path) -> dict:
    """One real-time run of ``kind`` (:data:`RUNS`)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    env = ros_env(domain, log_dir / 'ros_log')
    bridge = client = None
    res: dict = {'kind': kind}
    try:
        if kind != 'no_bridge':
            bridge, port = _start_bridge(env, log_dir)
        if kind == 'bridge_client':
            out = log_dir / 'client.json'
            client = RosProcess([sys.executable, str(Path(__file__).resolve()), '--client',
                                 str(port), str(seconds + warmup + 60.0), str(out),
                                 str(warmup)],
                                env=env, log_path=log_dir / 'client.log', name='client')
        cpu0 = _cpu_seconds(bridge.pid) if bridge else math.nan
        t0 = time.monotonic()
        r = bench_ros.realtime_phase('controller', seconds, warmup, domain, log_dir)
        wall = time.monotonic() - t0
        res.update(_loop_summary(r))
        if bridge is not None:
            res['bridge_cpu_percent'] = 100.0 * (_cpu_seconds(bridge.pid) - cpu0) / wall
            res['bridge_alive'] = bridge.running()
        if client is not None:
            client.stop(signal.SIGINT, timeout=10.0)
            try:
                got = json.loads(out.read_text())
                res['client_rates_per_s'] = {k: round(v, 1) for k, v in sorted(
                    got['rates'].items())}
                res['client_counts'] = got['counts']
                # what reached the client of what the nodes published over the whole run
                res['client_fraction'] = {
                    t: round(got['counts'].get(t, 0) / n, 4)
                    for t, n in res['published'].items() if n}
            except (OSError, ValueError) as exc:
                res['client_error'] = f'{exc}: {client.output()[-1000:]}'
    finally:
        if client is not None and client.running():
            client.kill()
        if bridge is not None:
            code = bridge.stop(signal.SIGINT, timeout=15.0)
            res['bridge_exit_code'] = code
            m = re.search(r'forwarded (\d+) messages on (\d+) topics', bridge.output())
            if m:
                res['bridge_forwarded'] = int(m.group(1))
    return res


def run(seconds: float = 20.0, *, warmup: float = 2.0, domain: int | None = None,
        quick: bool = False, keep_logs=None, verbose: bool = True) -> dict:
    """Measure the three runs (see the module docstring); print a table.

    Returns
    -------
    dict
        ``{'runs': {kind: {...}}, 'comparison': {...}, 'targets', 'load_start', ...}``.
    """
    if quick:
        seconds, warmup = 2.0, 0.5
    domain_id, lease = bench_ros.choose_domain(domain)
    log_root, tmp = work_dir(keep_logs, 'bench_foxglove_')
    out: dict = {'seconds': float(seconds), 'warmup': float(warmup), 'domain': domain_id,
                 'load_start': load_average(), 'targets': TARGETS, 'runs': {}}
    try:
        for kind in RUNS:
            try:
                out['runs'][kind] = one_run(kind, seconds, warmup, domain_id, log_root / kind)
            except Exception as exc:  # report, run the others
                out['runs'][kind] = {'error': f'{type(exc).__name__}: {exc}'}
    finally:
        bench_ros.release_domain(lease)
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    out['load_end'] = load_average()
    out['comparison'] = compare(out['runs'])
    if keep_logs:
        out['logs'] = str(log_root)
    if verbose:
        print(format_table(out))
    return out


def _p50(r: dict) -> float:
    try:
        return float(r['latency_us']['p50'])
    except (KeyError, TypeError, ValueError):
        return math.nan


def compare(runs: dict) -> dict:
    """Latency differences (ms) and whether the targets are met."""
    base, bridge, client = (runs.get(k, {}) for k in RUNS)
    d_client = (_p50(client) - _p50(bridge)) * 1e-3
    d_none = (_p50(client) - _p50(base)) * 1e-3
    lost = [r.get('lost_control_messages') for r in (base, bridge, client)]
    return {'latency_p50_with_client_minus_without_ms': d_client,
            'latency_p50_with_client_minus_no_bridge_ms': d_none,
            'lost_control_messages': lost,
            'meets_latency_target': bool(math.isfinite(d_client) and d_client <=
                                         TARGETS['latency_p50_with_client_over_without_ms']),
            'meets_loss_target': all(v == 0 for v in lost)}


def table_rows(res: dict) -> list[tuple]:
    """Rows ``(metric, value, reference, difference, target)`` for run_all's table."""
    rows = []
    runs = res.get('runs', {})
    for kind in RUNS:
        r = runs.get(kind, {})
        if 'error' in r:
            rows.append((f'{kind}: ERROR', r['error'][:80], '', '', ''))
            continue
        lat = r.get('latency_us') or {}
        rows.append((f'{kind}: latency p50 / p99 (us)',
                     f"{fmt(lat.get('p50'))} / {fmt(lat.get('p99'))}", '', '', ''))
        rows.append((f'{kind}: lost control messages', str(r.get('lost_control_messages')),
                     '', '', '0'))
        dl = r.get('deadline') or {}
        rows.append((f'{kind}: deadline misses (%)', fmt(dl.get('miss_percent'), '{:.2f}'),
                     '', '', ''))
        if 'bridge_cpu_percent' in r:
            rows.append((f'{kind}: bridge CPU (% of a core)', fmt(r['bridge_cpu_percent']),
                         '', '', ''))
        for topic, frac in (r.get('client_fraction') or {}).items():
            rows.append((f'{kind}: {topic} at the client / published (%)',
                         fmt(100.0 * frac), '', '', ''))
        for topic, rate in (r.get('client_rates_per_s') or {}).items():
            if not math.isfinite(rate):
                continue
            rows.append((f'{kind}: client rate {topic} (msg/s)', fmt(rate), '', '', ''))
    c = res.get('comparison', {})
    rows.append(('latency p50 with client - without (ms)',
                 fmt(c.get('latency_p50_with_client_minus_without_ms'), '{:.3f}'), '', '',
                 '<= 0.05'))
    return rows


def format_table(res: dict) -> str:
    rows = [('metric', 'value', '', '', 'target')] + table_rows(res)
    widths = [max(len(str(r[i])) for r in rows) for i in range(5)]
    lines = ['  '.join(str(x).ljust(w) for x, w in zip(r, widths)).rstrip() for r in rows]
    load = res.get('load_start', {})
    lines.append(f"load average at start: {load.get('1min')} (1 min), "
                 f"{load.get('cpus')} cores")
    return '\n'.join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == '--client':
        return client_main(int(argv[1]), float(argv[2]), argv[3],
                           *(float(a) for a in argv[4:5]))
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--warmup', type=float, default=2.0)
    ap.add_argument('--domain', type=int, default=None)
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--keep-logs', default=None)
    ap.add_argument('--json', default=None, help='write the results as JSON here')
    args = ap.parse_args(argv)
    res = run(args.seconds, warmup=args.warmup, domain=args.domain, quick=args.quick,
              keep_logs=args.keep_logs)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(bench_ros._clean(res), indent=2))
    return 0


if __name__ == '__main__':
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    sys.exit(main())
