"""Per-period cost of the plants on the Panda, and offline simulation speed (x real time).

- ``period``: one 1 kHz period (10 sub-steps) of
  :class:`~adaptive_control.plants.rigid.RigidPlant` (its default IMEX step, and the former
  explicit RK4 for comparison) and of :meth:`MujocoPlant.step
  <adaptive_control.plants.mujoco.MujocoPlant.step>`, p50/p99 us, open loop (gravity at the
  state plus sinusoids beyond the friction levels, so the joints move and stick); and, in the
  same run, MuJoCo's own floor: ``mujoco.mj_step(m, d, nstep=10)`` alone on the same model;
- ``simulator``: :func:`adaptive_control.simulate.simulate` of Arteaga-Tang at 1 kHz on the
  Panda with each plant, in x real time (targets: MuJoCo >= 5x, Pinocchio >= 3x).

Usage::

    python benchmarks/bench_plants.py [--quick] [--json FILE]

Every number depends on the machine's load: the load average (``uptime``) before and after is
printed and stored with them.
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
from common import fmt, load_average  # noqa: E402

import mujoco  # noqa: E402
import pinocchio as pin  # noqa: E402

from adaptive_control import robots  # noqa: E402
from adaptive_control.plants.mujoco import MujocoPlant  # noqa: E402
from adaptive_control.plants.rigid import RigidPlant  # noqa: E402
from adaptive_control.simulate import load_setup, simulate  # noqa: E402

DT = 1e-3


def _stats(ns) -> dict:
    us = np.asarray(ns, dtype=float) / 1e3
    return {'p50_us': round(float(np.percentile(us, 50)), 1),
            'p99_us': round(float(np.percentile(us, 99)), 1), 'n': int(us.size)}


def _torques(model, periods: int) -> np.ndarray:
    """Sinusoids of twice the Coulomb level plus 2 % of the effort limit, one row a period."""
    t = np.arange(periods)[:, None] * DT
    amp = 2.0 * model.coulomb + 0.02 * model.tau_max
    return amp * np.sin(2 * np.pi * np.linspace(0.5, 2.0, model.n) * t)


def bench_period(model, periods: int) -> dict:
    """Time one period of each plant, and MuJoCo's mj_step x 10 alone, on the same torques."""
    q0 = 0.5 * (model.limits.lower + model.limits.upper)
    data = model.pin_model.createData()
    taus = _torques(model, periods)
    plants = {'pinocchio (imex)': RigidPlant(model, q0),
              'pinocchio (rk4, former)': RigidPlant(model, q0, integrator='rk4'),
              'mujoco': MujocoPlant(model, q0)}
    clock = time.perf_counter_ns
    out = {}
    for name, plant in plants.items():
        times = []
        gc.collect()
        for k in range(periods + 1):
            tau = taus[max(k - 1, 0)] + pin.computeGeneralizedGravity(
                model.pin_model, data, model.pin_configuration(plant.q))
            a = clock()
            plant.step(tau, DT)
            b = clock()
            if k:                                       # (the first period sets the step)
                times.append(b - a)
        out[name] = _stats(times)
    # MuJoCo's own floor: the same 10 implicitfast steps with nothing around them
    floor = MujocoPlant(model, q0)
    floor.step(np.zeros(model.n), DT)
    m, d = floor.mjmodel, floor.mjdata
    times = []
    for k in range(periods):
        d.qfrc_applied[:] = taus[k]
        a = clock()
        mujoco.mj_step(m, d, nstep=floor.substeps)
        b = clock()
        times.append(b - a)
    out['mj_step x 10 (floor)'] = _stats(times)
    return out


def bench_simulator(robot: str, duration: float) -> dict:
    """simulate() of Arteaga-Tang at 1 kHz with each plant: x real time (wall clock)."""
    out = {}
    for plant in ('mujoco', 'pinocchio'):
        p_ctrl, p_plant = load_setup(None, robot)
        simulate('arteaga_tang', p_ctrl, 0.05, 1000.0, saturate=True, plant_params=p_plant,
                 robot=robot, plant=plant)                       # (warm: caches, kernels)
        gc.collect()
        a = time.perf_counter()
        run = simulate('arteaga_tang', p_ctrl, duration, 1000.0, saturate=True,
                       plant_params=p_plant, robot=robot, plant=plant)
        wall = time.perf_counter() - a
        out[plant] = {'x_real_time': round(duration / wall, 2), 'wall_s': round(wall, 2),
                      'finite': bool(np.all(np.isfinite(run.q)))}
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='fewer periods, a shorter run')
    ap.add_argument('--robot', default='panda')
    ap.add_argument('--json', help='write the numbers here too')
    args = ap.parse_args(argv)
    periods, duration = (300, 1.0) if args.quick else (2000, 4.0)
    model = robots.load(args.robot)
    before = load_average()
    res = {'robot': args.robot, 'load_before': before,
           'period': bench_period(model, periods),
           'simulator': bench_simulator(args.robot, duration)}
    res['load_after'] = load_average()
    print(f'plants on {args.robot}, 1 kHz, 10 sub-steps; load before {before["1min"]} '
          f'{before["5min"]} {before["15min"]} ({before["cpus"]} cpus), after '
          f'{res["load_after"]["1min"]}')
    print(f'{"one period":<28}{"p50 us":>10}{"p99 us":>10}')
    for name, s in res['period'].items():
        print(f'{name:<28}{fmt(s["p50_us"]):>10}{fmt(s["p99_us"]):>10}')
    mj, fl = res['period']['mujoco'], res['period']['mj_step x 10 (floor)']
    print(f'{"  mujoco above its floor":<28}{fmt(mj["p50_us"] - fl["p50_us"]):>10}')
    print(f'{"simulate() " + str(duration) + " s":<28}{"x real":>10}{"wall s":>10}')
    for name, s in res['simulator'].items():
        print(f'{name:<28}{fmt(s["x_real_time"], "{:.2f}"):>10}{fmt(s["wall_s"], "{:.2f}"):>10}')
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return res


if __name__ == '__main__':
    main()
