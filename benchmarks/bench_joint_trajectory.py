"""Per-sample cost of a joint trajectory goal's reference (ActiveTrajectory.evaluate).

A 7-joint goal of 50 points (quintic, cubic, positions only) is sampled at 1 kHz over its
whole length; each ``evaluate`` is timed with ``time.perf_counter_ns``, with a new Reference
per call and with ``out=`` (written in place), next to the built-in sine
(``Trajectory.evaluate``, what the controller samples today). Prints p50 / p99 / max in
microseconds and the load average (the machine is shared: compare the rows of one run), and
the cost of building a goal's reference (``ActiveTrajectory.start``, validation included: it
runs once per goal, in the node's receive callback) for 50 and 1000 points.

Usage::

    python benchmarks/bench_joint_trajectory.py [--seconds 10]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

try:
    import adaptive_control  # noqa: F401  (installed package)
except ImportError:  # run from a source checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from adaptive_control.joint_trajectory import ActiveTrajectory, JointTrajectory, TrajectoryPoint
from adaptive_control.trajectory import Reference, Trajectory

N = 7


def goal(kind: str, points: int, seconds: float) -> JointTrajectory:
    rng = np.random.default_rng(0)
    ts = np.linspace(seconds / points, seconds, points)
    pts = []
    for k, t in enumerate(ts):
        q = 0.5 * np.sin(t + np.arange(N))
        v = [] if kind == 'positions' else (np.zeros(N) if k == points - 1
                                            else rng.normal(0, 0.1, N)).tolist()
        a = rng.normal(0, 0.1, N).tolist() if kind == 'quintic' else []
        pts.append(TrajectoryPoint(float(t), q.tolist(), v, a))
    return JointTrajectory([f'j{i}' for i in range(N)], pts)


def timed(fn, times) -> np.ndarray:
    out = np.empty(len(times))
    for i, t in enumerate(times):
        t0 = time.perf_counter_ns()
        fn(t)
        out[i] = time.perf_counter_ns() - t0
    return out * 1e-3


def run(seconds: float = 10.0) -> dict:
    names = [f'j{i}' for i in range(N)]
    times = np.arange(0.0, seconds + 0.5, 1e-3)
    res = {}
    state = (np.zeros(N), np.zeros(N), np.zeros(N))
    for kind in ('quintic', 'cubic', 'positions'):
        a = ActiveTrajectory.start(goal(kind, 50, seconds), names, 0.0, state)
        out = Reference(np.zeros(N), np.zeros(N), np.zeros(N))
        timed(a.evaluate, times[:1000])  # warm-up
        res[f'{kind} (new Reference)'] = timed(a.evaluate, times)
        res[f'{kind} (out=)'] = timed(lambda t: a.evaluate(t, out), times)
    tr = Trajectory(k1=[0.1] * N, k2=[0.2] * N, w=[1.0] * N, k_e=[2.0] * N)
    res['built-in sine Trajectory.evaluate'] = timed(tr.evaluate, times)
    out = {k: {'p50_us': float(np.percentile(v, 50)), 'p99_us': float(np.percentile(v, 99)),
               'max_us': float(v.max())} for k, v in res.items()}
    for points in (50, 1000):
        for kind, rule in (('quintic', 'linear'), ('positions', 'linear'),
                           ('positions', 'spline')):
            g = goal(kind, points, seconds)
            ms = []
            for _ in range(5):
                t0 = time.perf_counter_ns()
                ActiveTrajectory.start(g, names, 0.0, state, positions_only=rule)
                ms.append((time.perf_counter_ns() - t0) * 1e-6)
            out[f'start(): {points} points, {kind}, {rule}'] = {'median_ms': float(np.median(ms))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=10.0)
    args = ap.parse_args(argv)
    load = os.getloadavg()
    res = run(args.seconds)
    print(f'{N} joints, 50 points, 1 kHz over {args.seconds:g} s; load average before '
          f'{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, after '
          f'{" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    print(f'{"":40s} {"p50 us":>8s} {"p99 us":>8s} {"max us":>8s}')
    for k, v in res.items():
        if 'median_ms' in v:
            print(f'{k:40s} {v["median_ms"]:8.2f} ms (median of 5)')
        else:
            print(f'{k:40s} {v["p50_us"]:8.2f} {v["p99_us"]:8.2f} {v["max_us"]:8.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
