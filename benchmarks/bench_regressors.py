"""Compiled regressors (robots/compiled.py) against the Pinocchio path on the shipped Panda.

Per call, p50/p99 us, at random states:

- ``Y_a``, ``Y_1``, ``Y_2`` of :class:`~adaptive_control.robots.urdf.UrdfModel` with
  ``regressors='compiled'`` and with ``regressors='pinocchio'`` (``y2='fd'``, the default, and
  ``y2='exact'``, the form the compiled ``Y_2`` equals);
- the compiled functions' own cost: the ctypes call of the one-pointer entry point (no input
  copy, no result copy), the C code alone (a loop in C, :meth:`CompiledRegressors.c_seconds`)
  and the call by address from numba-compiled code, as the compiled Arteaga-Tang step makes it
  (a loop in compiled code, :func:`from_compiled_code`);
- the floor of the Pinocchio path: one ``pinocchio.computeJointTorqueRegressor`` call;
- the largest relative difference ``max|Y - Y_pin| / max|Y_pin|`` at 200 states;
- generation and compile time of a new URDF (the Panda with a payload, a fresh cache
  directory; ``--quick``: the two-link arm with a payload).

Usage::

    python benchmarks/bench_regressors.py [--quick] [--json FILE]

The load average before and after is printed and stored with the numbers (the machine is
shared: compare ratios measured in the same run).
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

try:
    import adaptive_control  # noqa: F401  (installed package)
except ImportError:  # run from a source checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import fmt, load_average  # noqa: E402

from adaptive_control import robots  # noqa: E402
from adaptive_control.robots import compiled  # noqa: E402
from adaptive_control.robots.urdf import UrdfModel, with_payload  # noqa: E402


def _stats(ns) -> dict:
    us = np.asarray(ns, dtype=float) / 1e3
    return {'p50_us': round(float(np.percentile(us, 50)), 2),
            'p99_us': round(float(np.percentile(us, 99)), 2), 'n': int(us.size)}


def _states(n, count, seed=0):
    rng = np.random.default_rng(seed)
    return [tuple(rng.uniform(-2.5, 2.5, n) if k == 0 else rng.standard_normal(n) * 2
                  for k in range(4)) for _ in range(count)]


def _time(fn, args_list, repeat):
    """Per-call ns of ``fn(*args)`` over ``repeat`` passes of ``args_list``."""
    clock = time.perf_counter_ns
    out = []
    gc.disable()
    try:
        for _ in range(repeat):
            for args in args_list:
                t0 = clock()
                fn(*args)
                out.append(clock() - t0)
    finally:
        gc.enable()
    return out


def _calls(model, states):
    return {'Y_a': (model.Y_a, [s for s in states]),
            'Y_1': (model.Y_1, [s[:2] for s in states]),
            'Y_2': (model.Y_2, [s[:2] for s in states])}


def max_rel_error(model, ref, states) -> dict:
    """Largest ``max|Y - Y_ref| / max|Y_ref|`` of each regressor over ``states``."""
    out = {}
    for (name, (f, args)), (_, (g, _)) in zip(_calls(model, states).items(),
                                              _calls(ref, states).items()):
        out[name] = max(float(np.abs(f(*a) - g(*a)).max() / np.abs(g(*a)).max()) for a in args)
    return out


def new_urdf_build(name: str) -> dict:
    """Return generation and compile time of shipped arm ``name`` with a payload (new URDF)."""
    text = with_payload(robots.shipped_urdf(name).read_text(), mass=0.731)
    saved = os.environ.get('NUMBA_CACHE_DIR')
    with tempfile.TemporaryDirectory(prefix='bench_regressors_') as tmp:
        os.environ['NUMBA_CACHE_DIR'] = tmp
        try:
            t0 = time.perf_counter()
            model = UrdfModel.from_string(text, regressors='compiled')
            total = time.perf_counter() - t0
        finally:
            if saved is None:
                os.environ.pop('NUMBA_CACHE_DIR', None)
            else:
                os.environ['NUMBA_CACHE_DIR'] = saved
    if model.compiled is None or model.compiled.build is None:
        return {'robot': f'{name} + payload', 'error': 'not built (see the warning)'}
    b = model.compiled.build
    return {'robot': f'{name} + payload', 'n': model.n, 'p': model.p,
            'generate_s': round(b['generate_s'], 2), 'compile_s': round(b['compile_s'], 2),
            'construct_s': round(total, 2), 'c_kbytes': round(b['c_bytes'] / 1024),
            'flags': ' '.join(compiled.OPT_FLAGS)}


def from_compiled_code(c, state, batches: int, reps: int = 20) -> dict | None:
    """Median us per call of each regressor called by address from numba-compiled code.

    How the compiled Arteaga-Tang step calls them (:func:`adaptive_control.jit.call_address`):
    ``batches`` loops in compiled code of ``reps`` calls each, the median batch. None
    without numba.
    """
    from adaptive_control import jit

    if not jit.enabled():
        return None
    import numba
    from adaptive_control.jit import call_address, pointer

    @numba.njit(nogil=True)
    def repeat(which, reps, fn, q, v, w, a, out):
        for _ in range(reps):
            if which == 0:
                call_address(fn[0], (pointer(q, 0), pointer(v, 0), pointer(w, 0),
                                     pointer(a, 0), pointer(out, 0)))
            else:
                call_address(fn[which], (pointer(q, 0), pointer(v, 0), pointer(out, 0)))

    fn = np.array([c.addresses[nm] for nm in compiled.NAMES], dtype=np.int64)
    q, v, w, a = (np.ascontiguousarray(x, dtype=float) for x in state)
    out = np.zeros((c.n, c.p))
    clock = time.perf_counter_ns
    result = {}
    for which, nm in enumerate(compiled.NAMES):
        repeat(which, 1, fn, q, v, w, a, out)            # compile
        times = []
        for _ in range(batches):
            t0 = clock()
            repeat(which, reps, fn, q, v, w, a, out)
            times.append(clock() - t0)
        result[nm] = {'p50_us': round(float(np.median(times)) * 1e-3 / reps, 2)}
    return result


def run(quick: bool = False, verbose: bool = True) -> dict:
    """Measure; return the numbers (and print a table when ``verbose``)."""
    import pinocchio as pin

    load_before = load_average()
    fast = robots.load('panda', regressors='compiled')
    if fast.compiled is None:
        raise RuntimeError('the compiled regressors are not available here (see the warning)')
    slow = robots.load('panda', regressors='pinocchio')
    exact = robots.load('panda', regressors='pinocchio', y2='exact')
    n = fast.n
    states = _states(n, 50 if quick else 200)
    repeat = 4 if quick else 20
    result = {'robot': 'panda', 'n': n, 'p': fast.p, 'cc_flags': ' '.join(compiled.OPT_FLAGS),
              'per_call': {}}
    for label, model in (('compiled', fast), ('pinocchio', slow), ('pinocchio exact', exact)):
        calls = _calls(model, states)
        result['per_call'][label] = {nm: _stats(_time(f, args, repeat if label == 'compiled'
                                                      else max(1, repeat // 4)))
                                     for nm, (f, args) in calls.items()}
    c = fast.compiled
    raw = {}
    for nm, fn in zip(compiled.NAMES, (c._fa, c._f1, c._f2)):
        raw[nm] = _stats(_time(fn, [(c._ptr,)] * len(states), repeat))
    result['per_call']['compiled, ctypes call only'] = raw
    result['per_call']['compiled, C alone'] = {
        nm: {'p50_us': round(c.c_seconds(nm, batches=100 if quick else 500) * 1e6, 2)}
        for nm in compiled.NAMES}
    # the inputs c_seconds ran on (the cost of the C code depends a little on the state)
    by_address = from_compiled_code(c, (c._q, c._v, c._w, c._a), batches=100 if quick else 500)
    if by_address is not None:
        result['per_call']['compiled, from numba code'] = by_address
    data = slow.pin_model.createData()
    floor = [(slow.pin_model, data, s[0], s[1], s[3]) for s in states]
    result['floor_us'] = _stats(_time(pin.computeJointTorqueRegressor, floor, repeat))
    check = _states(n, 200, 1)
    result['max_rel_error'] = {'vs pinocchio exact': max_rel_error(fast, exact, check),
                               'vs pinocchio fd': max_rel_error(fast, slow, check)}
    result['new_urdf_build'] = new_urdf_build('reyes_kelly' if quick else 'panda')
    result['load_before'] = load_before
    result['load_after'] = load_average()
    if verbose:
        _print(result)
    return result


def _print(r):
    print(f"regressors of {r['robot']} (n = {r['n']}, p = {r['p']}), per call, us "
          f"(load {r['load_before']['1min']} -> {r['load_after']['1min']} on "
          f"{r['load_before']['cpus']} cpus)")
    print(f"{'':30s}{'Y_a p50':>9s}{'p99':>9s}{'Y_1 p50':>9s}{'p99':>9s}{'Y_2 p50':>9s}"
          f"{'p99':>9s}")
    for label, row in r['per_call'].items():
        cells = ''.join(f"{fmt(row[nm].get('p50_us'), '{:.2f}'):>9s}"
                        f"{fmt(row[nm].get('p99_us'), '{:.2f}'):>9s}" for nm in compiled.NAMES)
        print(f'{label:30s}{cells}')
    f = r['floor_us']
    print(f"{'computeJointTorqueRegressor':30s}{f['p50_us']:9.2f}{f['p99_us']:9.2f}"
          '   (one raw Pinocchio call: the floor of the Pinocchio path)')
    for label, err in r['max_rel_error'].items():
        print(f'max relative error {label:20s}' +
              '  '.join(f'{nm} {e:.2e}' for nm, e in err.items()))
    b = r['new_urdf_build']
    if 'error' in b:
        print(f"new URDF ({b['robot']}): {b['error']}")
    else:
        print(f"new URDF ({b['robot']}, n = {b['n']}, p = {b['p']}): generate {b['generate_s']}"
              f" s, compile {b['compile_s']} s ({b['flags']}, {b['c_kbytes']} kB of C), "
              f"construction {b['construct_s']} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='fewer calls; build the 2-link arm')
    ap.add_argument('--json', type=Path, help='also write the numbers here')
    args = ap.parse_args(argv)
    result = run(quick=args.quick)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + '\n')


if __name__ == '__main__':
    main()
