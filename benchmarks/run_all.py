"""Run every benchmark present, print one table, write the numbers as JSON.

The modules, each run when its file exists in ``benchmarks/`` (a missing one is listed as
``skipped``, one that fails as ``error``, and the others still run):

- ``bench_laws``     -- per-step cost of each adaptive law (p50 / p99 / max us);
- ``bench_core``     -- offline simulator and comparison speed (x real time);
- ``bench_ros``      -- the 1 kHz real-time loop and lock-step, controller vs echo floor;
- ``bench_recorder`` -- recorder throughput and bag size per simulated second;
- ``bench_multihost`` -- the loop across a veth link (network namespaces) against one host
  (skipped, with the reason, where namespaces cannot be made).
- ``bench_foxglove`` -- the Foxglove bridge beside the loop: latency with and without a
  client, lost control messages, bridge CPU, forwarded rates.
- ``bench_study``    -- the rate study's wall time and the speed-up of 2 local workers.

Each module's ``run(...)`` is called with the keyword arguments it accepts among ``steps``
(laws), ``seconds``, ``long``, ``quick`` and ``verbose=False``; the machine's load average is
stored before and after each module (the machine is shared: compare ratios to the floors
measured in the same run, not absolute numbers across runs).

Usage::

    bash run.sh bench [--quick] [--long] [--json PATH] [--only ros,recorder] [--seconds S]
    python benchmarks/run_all.py ...          (with the package installed)

``--quick`` is a smoke run (a minute or so); the default writes ``out/bench/results.json``
in the checkout, and the nodes' logs and the bags of the run go to ``logs/`` next to the JSON
file (``--no-logs``: a temporary directory, removed). Exit code 0 when every present module
ran (targets missed or not), 1 if a module failed.
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib
import inspect
import io
import json
import math
import os
import platform
import shutil
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import fmt, load_average  # noqa: E402

DEFAULT_JSON = HERE.parent / 'out' / 'bench' / 'results.json'

#: (result key, module name) in the order they run
MODULES = (('laws', 'bench_laws'), ('core', 'bench_core'), ('arm', 'bench_arm'),
           ('ros', 'bench_ros'), ('ros_arm', 'bench_ros_arm'), ('recorder', 'bench_recorder'),
           ('multihost', 'bench_multihost'), ('foxglove', 'bench_foxglove'),
           ('study', 'bench_study'))


def _kwargs(fn, key: str, args, logs: Path | None = None) -> dict:
    """Return the keyword arguments of ``fn`` this run sets."""
    params = inspect.signature(fn).parameters
    has_var = any(p.kind is p.VAR_KEYWORD for p in params.values())
    want = {}
    if key == 'laws':
        want['steps'] = args.steps if args.steps else (1000 if args.quick else 10000)
    if key == 'ros' and args.seconds:
        want['seconds'] = args.seconds
    if args.quick:
        want['quick'] = True
    if args.long:
        want['long'] = True
    want['verbose'] = False
    if logs is not None and ('keep_logs' in params or has_var):
        shutil.rmtree(logs / key, ignore_errors=True)   # this run's logs only
        want['keep_logs'] = str(logs / key)
    return {k: v for k, v in want.items() if k in params or has_var}


def run_module(key: str, name: str, args) -> dict:
    """Import and run one module; ``{'status', 'result'|'error', 'seconds', 'load_*'}``."""
    entry: dict = {'module': name}
    if not (HERE / f'{name}.py').is_file():
        entry['status'] = 'skipped'
        entry['reason'] = f'benchmarks/{name}.py is not there'
        return entry
    entry['load_start'] = load_average()
    t0 = time.monotonic()
    buf = io.StringIO()
    try:
        mod = importlib.import_module(name)
        fn = getattr(mod, 'run')
        logs = None if args.no_logs else Path(args.json).resolve().parent / 'logs'
        kwargs = _kwargs(fn, key, args, logs)
        entry['kwargs'] = kwargs
        with contextlib.redirect_stdout(buf):
            result = fn(**kwargs)
        entry['status'] = 'ok'
        entry['result'] = result
        entry['_module'] = mod
        if isinstance(result, dict) and isinstance(result.get('skipped'), str):
            entry['status'] = 'skipped'     # the module cannot run here, and says why
            entry['reason'] = result['skipped']
    except Exception as exc:  # report, run the others
        entry['status'] = 'error'
        entry['error'] = f'{type(exc).__name__}: {exc}'
        entry['traceback'] = traceback.format_exc()
    entry['seconds'] = round(time.monotonic() - t0, 1)
    entry['load_end'] = load_average()
    out = buf.getvalue()
    if out.strip():
        entry['stdout'] = out
    return entry


# --- one table ---------------------------------------------------------------------------------


def _f(v, spec='{:.1f}'):
    return fmt(v, spec)


def rows_laws(res: dict) -> list[tuple]:
    rows = []
    targets = res.get('targets', {})
    meets = res.get('meets_targets', {})
    for law, r in res.get('laws', {}).items():
        if 'error' in r:
            rows.append((f'{law} step', 'error: ' + r['error'], '', '', ''))
            continue
        t = targets.get(law)
        tgt = ''
        if t:
            tgt = ' '.join(f"{k.replace('_us', '')}<={v:g}" for k, v in t.items())
            tgt += ' ok' if meets.get(law) else ' MISSED'
        rows.append((f'{law} step p50/p99/max us',
                     f"{_f(r.get('p50_us'))} / {_f(r.get('p99_us'))} / {_f(r.get('max_us'))}",
                     '', '', tgt))
    return rows


def _numeric_leaves(d, prefix='', depth=0, out=None, limit=24):
    out = [] if out is None else out
    if not isinstance(d, dict) or depth > 2:
        return out
    for k, v in d.items():
        if len(out) >= limit:
            break
        name = f'{prefix}{k}'
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            out.append((name, _f(v, '{:.4g}'), '', '', ''))
        elif isinstance(v, dict):
            _numeric_leaves(v, name + '.', depth + 1, out, limit)
    return out


def rows_generic(res: dict) -> list[tuple]:
    skip = {'load_start', 'load_end', 'targets', 'python', 'machine'}
    return _numeric_leaves({k: v for k, v in res.items() if k not in skip})


def rows_recorder(res: dict) -> list[tuple]:
    rows = []
    t = res.get('throughput', {})
    for st in t.get('steps', []):
        rows.append((f"{_f(st['rate'], '{:.0f}')} msg/s: recorded/sent (CPU %)",
                     f"{st['recorded']}/{st['sent']} ({_f(st['recorder_cpu_percent'])})",
                     '', f"dropped {st['dropped']}", ''))
    if 'max_msg_per_s_without_drops' in t:
        tgt = t.get('target_msg_per_s', 5000)
        rows.append(('max msg/s without drops', _f(t['max_msg_per_s_without_drops'], '{:.0f}'),
                     '', '', f">= {tgt:.0f}" + (' ok' if t.get('meets_target') else ' MISSED')))
    b = res.get('bag', {})
    if 'bytes_per_sim_second' in b:
        rows.append(('bag KiB per simulated s', _f(b['bytes_per_sim_second'] / 1024), '',
                     f"{_f(b.get('messages_per_sim_second'), '{:.0f}')} msg/s", ''))
        rows.append(('bag: /joint_states missing', str(b.get('joint_states_missing')), '', '',
                     '0'))
    return rows


def table(results: dict, meta: dict) -> str:
    """All modules' rows as one text table."""
    header = ('benchmark', 'metric', 'value', 'floor', 'vs floor', 'target')
    rows = [header]
    for key, entry in results.items():
        if entry.get('status') == 'skipped':
            rows.append((key, 'skipped', entry.get('reason', ''), '', '', ''))
            continue
        if entry.get('status') == 'error':
            rows.append((key, 'ERROR', '', '', '', entry.get('error', '')))
            continue
        res = entry.get('result') or {}
        mod = entry.get('_module')
        if key == 'laws':
            part = rows_laws(res)
        elif key == 'ros' and mod is not None and hasattr(mod, 'table_rows'):
            part = mod.table_rows(res)
        elif key == 'recorder':
            part = rows_recorder(res)
        elif mod is not None and hasattr(mod, 'table_rows'):
            part = [tuple(r) + ('',) * (5 - len(r)) for r in mod.table_rows(res)]
        else:
            part = rows_generic(res)
        if key == 'ros':
            part = [(m, c, e, v, t) for m, c, e, v, t in part]
        for i, r in enumerate(part):
            rows.append(((key if i == 0 else ''),) + tuple(str(x) for x in r[:5]))
        errors = _errors(res)
        for where, err in errors:   # the text in the last column: it pads nothing
            rows.append(('', f'ERROR in {where}', '', '', '', err))
        ls, le = entry.get('load_start', {}), entry.get('load_end', {})
        rows.append(('', f"(load {ls.get('1min')} -> {le.get('1min')}, "
                     f"{entry.get('seconds')} s)", '', '', '', ''))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = [f"benchmarks {meta['time']} on {meta['machine']} ({meta['cpus']} cores, python "
             f"{meta['python']}); load {meta['load_start']['1min']} -> "
             f"{meta['load_end']['1min']}" + (' [quick]' if meta['quick'] else '')
             + (' [long]' if meta['long'] else '')]
    for r in rows:
        lines.append('  '.join(s.ljust(w) for s, w in zip(r, widths)).rstrip())
    return '\n'.join(lines)


def _errors(res, path='') -> list[tuple[str, str]]:
    """``(where, message)`` of every ``'error'`` entry inside a result."""
    out = []
    if isinstance(res, dict):
        for k, v in res.items():
            if k == 'error' and isinstance(v, str):
                out.append((path or '.', v))
            elif isinstance(v, dict):
                out.extend(_errors(v, f'{path}.{k}' if path else k))
    return out


def _clean(obj):
    """JSON-safe copy (NaN/inf -> None, numpy scalars and arrays -> Python)."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items() if not str(k).startswith('_')}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, 'tolist') and not isinstance(obj, (str, bytes)):
        return _clean(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    return str(obj)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true', help='short smoke run of every module')
    ap.add_argument('--long', action='store_true',
                    help='long ROS runs (>= 62 s each): RSS at 10 s vs 60 s')
    ap.add_argument('--json', default=str(DEFAULT_JSON),
                    help=f'results file (default {DEFAULT_JSON})')
    ap.add_argument('--only', help='comma-separated subset of: '
                    + ', '.join(k for k, _ in MODULES))
    ap.add_argument('--seconds', type=float, help='measured real-time seconds (bench_ros)')
    ap.add_argument('--no-logs', action='store_true',
                    help='do not keep the nodes\' logs and bags (default: logs/ next to the '
                    'JSON file, replaced by the next run)')
    ap.add_argument('--steps', type=int, help='timed steps per law (bench_laws)')
    args = ap.parse_args(argv)
    only = None
    if args.only:
        only = [s.strip() for s in args.only.split(',') if s.strip()]
        unknown = set(only) - {k for k, _ in MODULES}
        if unknown:
            ap.error(f"--only: unknown benchmark(s) {', '.join(sorted(unknown))}")
    meta = {'time': datetime.datetime.now().isoformat(timespec='seconds'),
            'machine': platform.machine(), 'node': platform.node(),
            'python': platform.python_version(), 'cpus': os.cpu_count(),
            'quick': bool(args.quick), 'long': bool(args.long), 'argv': list(argv or sys.argv[1:]),
            'load_start': load_average()}
    results = {}
    for key, name in MODULES:
        if only is not None and key not in only:
            continue
        print(f'[run_all] {name} ...', file=sys.stderr, flush=True)
        results[key] = run_module(key, name, args)
        print(f"[run_all] {name}: {results[key]['status']}"
              + (f" ({results[key].get('seconds')} s)" if 'seconds' in results[key] else ''),
              file=sys.stderr, flush=True)
    meta['load_end'] = load_average()
    text = table(results, meta)
    print(text)
    doc = {'meta': meta, 'results': results, 'table': text.splitlines()}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_clean(doc), indent=2) + '\n')
    print(f'[run_all] results written to {path}', file=sys.stderr)
    return 1 if any(e.get('status') == 'error' for e in results.values()) else 0


if __name__ == '__main__':
    sys.exit(main())
