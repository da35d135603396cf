"""Per-step cost of each adaptive law: p50 / p99 / max of one ``update``.

The states are realistic: one closed-loop run of a source law (Arteaga-Tang by default, with
the shipped parameters, 1 kHz, arm integrated by
:class:`~adaptive_control.plants.two_link.TwoLinkPlant`) is
recorded first, then every law in :data:`~adaptive_control.laws.LAW_NAMES` is replayed over
the same samples ``(t, q, q_dot, q_d, q_d_dot, q_d_ddot, tau_applied)`` at the same period, its
internal states adapting along them. Only ``law.update`` is timed (``time.perf_counter_ns``
around each call; the desired trajectory is evaluated beforehand), after ``warmup`` untimed
calls. The garbage collector stays enabled, as in a running node.

Usage::

    python benchmarks/bench_laws.py [--steps 10000] [--source arteaga_tang] [--json FILE]

or ``from bench_laws import run; results = run(steps=10000)`` (``benchmarks/run_all.py``).
Targets: Arteaga-Tang p50 <= 40 us, p99 <= 100 us on the 2-core machine. With numba
installed the Arteaga-Tang step is the compiled kernel (same results); ``ADAPTIVE_CONTROL_JIT=0``
times the Python form.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

try:
    import adaptive_control  # noqa: F401  (installed package)
except ImportError:  # run from a source checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from adaptive_control import jit
from adaptive_control.laws import LAW_NAMES, law_class, make_law
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.config.files import merged_params
from adaptive_control.plants.two_link import TwoLinkPlant as Plant
from adaptive_control.trajectory import Reference, Trajectory

#: per-step targets (microseconds)
TARGETS = {'arteaga_tang': {'p50_us': 40.0, 'p99_us': 100.0}}


def record(source: str, n: int, rate: float = 1000.0, params: dict | None = None,
           saturate: bool = False) -> list[tuple]:
    """Closed-loop samples ``(t, q, q_dot, ref, tau_applied_before)`` of law ``source``.

    Raises
    ------
    RuntimeError
        If the source run diverges (its states would not be realistic).
    """
    p = merged_params() if params is None else params
    arm = ReyesKelly.from_params(p)
    traj = Trajectory.from_params(p)
    law = make_law(source, p)
    plant = Plant(arm, saturate=saturate)
    dt = 1.0 / rate
    law.reset(plant.q, plant.q_dot)
    applied = np.zeros(2)
    samples = []
    for k in range(n):
        t = k * dt
        ref = traj.evaluate(t)
        q, q_dot = plant.q.copy(), plant.q_dot.copy()
        tau = law.update(t, q, q_dot, ref, dt if k else 0.0, applied)
        if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(q))):
            raise RuntimeError(f'source law {source!r} diverged at t = {t:.3f} s; '
                               'choose another --source or --saturate')
        samples.append((t, q, q_dot, Reference(*(a.copy() for a in ref)), applied.copy()))
        applied = plant.step(tau, dt)
    return samples


def time_law(name: str, samples: list[tuple], rate: float, warmup: int,
             params: dict | None = None) -> np.ndarray:
    """Wall time (ns) of each timed ``update`` of law ``name`` replayed over ``samples``."""
    p = merged_params() if params is None else params
    law = make_law(name, p)
    dt = 1.0 / rate
    t0, q0, qd0, _, _ = samples[0]
    law.reset(q0, qd0)
    out = np.empty(len(samples) - warmup, dtype=np.int64)
    clock = time.perf_counter_ns
    update = law.update
    gc.collect()
    for k, (t, q, q_dot, ref, applied) in enumerate(samples):
        step = dt if k else 0.0
        start = clock()
        update(t, q, q_dot, ref, step, applied)
        stop = clock()
        if k >= warmup:
            out[k - warmup] = stop - start
    return out


def stats_us(ns: np.ndarray) -> dict:
    """p50 / p99 / max / mean of a sample of durations in ns, in microseconds."""
    us = ns.astype(float) * 1e-3
    return {'p50_us': float(np.percentile(us, 50)), 'p99_us': float(np.percentile(us, 99)),
            'max_us': float(us.max()), 'mean_us': float(us.mean()), 'n': int(us.size)}


def run(steps: int = 10000, source: str = 'arteaga_tang', rate: float = 1000.0,
        warmup: int = 500, laws=LAW_NAMES, verbose: bool = True,
        saturate: bool = False) -> dict:
    """Benchmark each law over ``steps`` timed calls; print a table, return the numbers.

    Returns
    -------
    dict
        ``{'laws': {name: {'p50_us', 'p99_us', 'max_us', 'mean_us', 'n'}}, 'steps', 'rate',
        'warmup', 'source', 'saturate', 'targets', 'meets_targets': {name: bool}, 'python',
        'machine', 'load_avg'}`` (``load_avg``: 1-minute load average before the run; the
        numbers are only comparable on an otherwise idle machine).
        A law that cannot be built or run has ``{'error': message}`` instead of numbers.
    """
    if steps < 1:
        raise ValueError(f'steps must be >= 1, got {steps}')
    params = merged_params()
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan')
    samples = record(source, steps + warmup, rate, params, saturate)
    results = {}
    for name in laws:
        try:
            results[name] = stats_us(time_law(name, samples, rate, warmup, params))
        except Exception as exc:  # report, keep benchmarking the other laws
            results[name] = {'error': f'{type(exc).__name__}: {exc}'}
    meets = {}
    for name, target in TARGETS.items():
        r = results.get(name, {})
        meets[name] = bool('p50_us' in r and all(r[k] <= v for k, v in target.items()))
    out = {'laws': results, 'steps': steps, 'rate': rate, 'warmup': warmup, 'source': source,
           'saturate': saturate, 'targets': TARGETS, 'meets_targets': meets,
           'python': platform.python_version(), 'machine': platform.machine(),
           'load_avg': load, 'backend': jit.backend(),
           'law_classes': {n: law_class(n).__name__ for n in laws}}
    if verbose:
        print(format_table(out))
    return out


def format_table(res: dict) -> str:
    """Return the result of :func:`run` as a text table."""
    sat = ', saturated' if res['saturate'] else ''
    lines = [f"law step cost, {res['steps']} steps at {res['rate']:g} Hz replaying a "
             f"{res['source']} closed loop{sat} (us); load average {res['load_avg']:.2f}; "
             f"kernels: {res.get('backend', '?')} ({jit.JIT_ENV}=0 for the Python forms)",
             f"{'law':<14} {'p50':>8} {'p99':>8} {'max':>9} {'mean':>8}  target"]
    for name, r in res['laws'].items():
        target = TARGETS.get(name)
        tgt = ''
        if target:
            tgt = (f"p50<={target['p50_us']:g} p99<={target['p99_us']:g} "
                   + ('ok' if res['meets_targets'][name] else 'MISSED'))
        if 'error' in r:
            lines.append(f"{name:<14} error: {r['error']}")
        else:
            lines.append(f"{name:<14} {r['p50_us']:8.1f} {r['p99_us']:8.1f} {r['max_us']:9.1f} "
                         f"{r['mean_us']:8.1f}  {tgt}")
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--steps', type=int, default=10000, help='timed steps per law')
    ap.add_argument('--source', choices=LAW_NAMES, default='arteaga_tang',
                    help='law whose closed loop provides the replayed states')
    ap.add_argument('--rate', type=float, default=1000.0, help='controller rate (Hz)')
    ap.add_argument('--saturate', action='store_true',
                    help='apply the actuator limits in the recorded closed loop')
    ap.add_argument('--json', help='also write the results to this JSON file')
    args = ap.parse_args(argv)
    res = run(args.steps, args.source, args.rate, saturate=args.saturate)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
