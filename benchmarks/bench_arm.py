"""Speed of the any-arm path: the shipped 7-joint arm through Pinocchio and MuJoCo.

- ``regressors``: one call of ``Y_a``, ``Y_1``, ``Y_2`` of
  :class:`~adaptive_control.robots.urdf.UrdfModel` (Pinocchio), p50/p99 us, at the states of a
  closed loop;
- ``law_step``: one :meth:`ArteagaTang.update <adaptive_control.laws.arteaga_tang.ArteagaTang.
  update>` (canonical form: regressors, filters, Z, lambda_min(P), the implicit step, f_b) at
  1 kHz, p50/p99/max us; target p50 <= 250 us, p99 <= 600 us;
- ``simulator``: :func:`adaptive_control.simulate.simulate` of Arteaga-Tang at 1 kHz with the
  MuJoCo and the Pinocchio plant, in x real time (target >= 5x with MuJoCo); and the plant
  alone (``plant_us``: one period, p50).

Usage::

    python benchmarks/bench_arm.py [--quick] [--robot panda] [--json FILE]

The load average before and after is stored with the numbers.
"""
from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

import numpy as np

try:
    import adaptive_control  # noqa: F401  (installed package)
except ImportError:  # run from a source checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import load_average  # noqa: E402

from adaptive_control import robots  # noqa: E402
from adaptive_control.laws import make_law  # noqa: E402
from adaptive_control.plants import make_plant  # noqa: E402
from adaptive_control.simulate import load_setup, simulate  # noqa: E402
from adaptive_control.trajectory import Trajectory  # noqa: E402


def _stats(ns: list[int]) -> dict:
    us = np.asarray(ns, dtype=float) / 1e3
    return {'p50_us': round(float(np.percentile(us, 50)), 1),
            'p99_us': round(float(np.percentile(us, 99)), 1),
            'max_us': round(float(us.max()), 1), 'n': int(us.size)}


def bench_step(robot: str, steps: int) -> dict:
    """Regressor calls and the law step along an Arteaga-Tang closed loop (MuJoCo plant)."""
    p_ctrl, p_plant = load_setup(None, robot)
    model = robots.load(robot)
    law = make_law('arteaga_tang', p_ctrl, model)
    traj = Trajectory.default_for(model)
    q0 = traj.evaluate(0.0).q_d
    plant = make_plant('mujoco', model, q0, np.zeros(model.n), saturate=True)
    law.reset(plant.q, plant.q_dot)
    clock = time.perf_counter_ns
    t_step, t_ya, t_y1, t_y2 = [], [], [], []
    dt = 0.0
    for k in range(steps + 1):
        t = k * 1e-3
        ref = traj.evaluate(t)
        q, v = plant.q.copy(), plant.q_dot.copy()
        a = clock()
        tau = law.update(t, q, v, ref, dt, plant.tau_applied)
        b = clock()
        if k:
            t_step.append(b - a)
            a = clock()
            model.Y_a(q, v, ref.q_d_dot, ref.q_d_ddot)
            b = clock()
            model.Y_1(q, v)
            c = clock()
            model.Y_2(q, v)
            d = clock()
            t_ya.append(b - a)
            t_y1.append(c - b)
            t_y2.append(d - c)
        plant.step(tau, 1e-3)
        dt = 1e-3
    return {'robot': model.name, 'n': model.n, 'p': model.p, 'law_step': _stats(t_step),
            'Y_a': _stats(t_ya), 'Y_1': _stats(t_y1), 'Y_2': _stats(t_y2)}


def bench_simulator(robot: str, duration: float) -> dict:
    """Whole offline runs (x real time) per plant, and the plant's own period."""
    out = {}
    for plant in ('mujoco', 'pinocchio'):
        simulate('arteaga_tang', duration=0.05, robot=robot, plant=plant, saturate=True)
        wall = time.perf_counter()
        run = simulate('arteaga_tang', duration=duration, robot=robot, plant=plant,
                       saturate=True)
        wall = time.perf_counter() - wall
        model = robots.load(robot)
        sim = make_plant(plant, model, run.q[0], np.zeros(model.n), saturate=True)
        ns = []
        for k in range(min(2000, run.t.size - 1)):
            a = time.perf_counter_ns()
            sim.step(run.tau_applied[k], 1e-3)
            ns.append(time.perf_counter_ns() - a)
        out[plant] = {'x_real_time': round(duration / wall, 2), 'wall_s': round(wall, 2),
                      'diverged_at': run.meta.get('diverged_at'),
                      'plant_us': _stats(ns)}
    return out


def run(quick: bool = False, robot: str = 'panda', verbose: bool = True) -> dict:
    gc.collect()
    res = {'load_start': load_average()}
    res['step'] = bench_step(robot, 500 if quick else 5000)
    res['simulator'] = bench_simulator(robot, 1.0 if quick else 5.0)
    res['load_end'] = load_average()
    if verbose:
        print(json.dumps(res, indent=1))
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--robot', default='panda')
    ap.add_argument('--json', help='also write the results here')
    args = ap.parse_args(argv)
    res = run(args.quick, args.robot)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
