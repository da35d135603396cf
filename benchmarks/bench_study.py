"""Speed of the study engine: the rate study, and 1 vs 2 local workers.

- ``rate_study``: the runs of ``study rate`` -- every law of the registry x 10 sampling rates
  (250 Hz .. 20 kHz) x {no saturation, saturation} x 10 s, no continuous-time runs -- on 2
  local worker processes from an empty cache: wall time (target < 600 s on the 2-core machine);
- ``throughput``: the same set of runs (every law x {no saturation, saturation} at 2 kHz,
  4 s each) from an empty cache with 1 and with 2 workers: runs per second and the ratio
  (target >= 1.7);
- ``cached_rerun_s``: the rate study again over its cache (nothing to compute).

``--quick`` (the suite's smoke form): 2 laws x 2 rates x 2 x 1 s, and a throughput set of
3 laws x 2 at 0.5 s per run. The load average before and after is stored with the numbers:
the machine is shared, so the ratio is the figure to compare, not the wall times.

Usage::

    python benchmarks/bench_study.py [--quick] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

try:
    import adaptive_control  # noqa: F401  (installed package)
except ImportError:  # run from a source checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import load_average  # noqa: E402

from adaptive_control.laws import LAW_NAMES  # noqa: E402
from adaptive_control.studies.engine import RunConfig  # noqa: E402
from adaptive_control.studies.execution import run_configs  # noqa: E402
from adaptive_control.studies.rate import DEFAULT_RATES  # noqa: E402


def rate_configs(laws, rates, duration):
    """Return the sampled runs of ``study rate``."""
    return [RunConfig(law, rate=r, saturate=sat, duration=duration)
            for law in laws for sat in (False, True) for r in rates]


def timed(cfgs, jobs: int, cache=None) -> float:
    """Wall seconds of ``cfgs`` on ``jobs`` workers (a fresh cache unless given)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_configs(cfgs, cache or Path(tmp) / 'cache', jobs=jobs, progress=False)
        return time.perf_counter() - t0


def run(quick: bool = False, verbose: bool = True) -> dict:
    """Run the benchmark; return its numbers."""
    laws = LAW_NAMES[:2] if quick else LAW_NAMES
    rates = (1000.0, 2000.0) if quick else DEFAULT_RATES
    res: dict = {'load_before': load_average(), 'laws': list(laws), 'rates': list(rates),
                 'quick': quick}
    timed(rate_configs(laws[:1], (1000.0,), 0.2), 1)          # imports, compiled kernels
    full = rate_configs(laws, rates, 1.0 if quick else 10.0)
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / 'cache'
        wall = timed(full, 2, cache)
        res['rate_study'] = {'runs': len(full), 'jobs': 2, 'wall_s': round(wall, 1),
                             'target_s': 600, 'met': wall < 600}
        res['cached_rerun_s'] = round(timed(full, 2, cache), 2)
    thr = [RunConfig(law, rate=2000.0, saturate=sat, duration=0.5 if quick else 4.0)
           for law in (LAW_NAMES[:3] if quick else LAW_NAMES) for sat in (False, True)]
    t1 = timed(thr, 1)
    t2 = timed(thr, 2)
    res['throughput'] = {'runs': len(thr), 'runs_per_s_1': round(len(thr) / t1, 3),
                         'runs_per_s_2': round(len(thr) / t2, 3), 'wall_1_s': round(t1, 1),
                         'wall_2_s': round(t2, 1), 'ratio': round(t1 / t2, 2),
                         'target_ratio': 1.7, 'met': t1 / t2 >= 1.7}
    res['load_after'] = load_average()
    if verbose:
        for row in table_rows(res):
            print('  '.join(str(c) for c in row))
        print(f"load {res['load_before']} -> {res['load_after']}")
    return res


def table_rows(res: dict) -> list[tuple]:
    """Rows for the suite's table: (metric, value, floor, vs floor, target)."""
    rs, th = res['rate_study'], res['throughput']
    return [(f"rate study, {rs['runs']} runs, 2 workers (s)", rs['wall_s'], '', '', '< 600'),
            ('the same over its cache (s)', res['cached_rerun_s'], '', '', ''),
            (f"runs/s with 2 workers ({th['runs']} runs)", th['runs_per_s_2'],
             th['runs_per_s_1'], f"{th['ratio']}x", '>= 1.7x')]


def main(argv=None) -> int:
    """Command line."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--json', help='write the numbers here')
    args = ap.parse_args(argv)
    res = run(args.quick)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
