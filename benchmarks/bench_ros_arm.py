"""The 1 kHz ROS loop and lock-step for the shipped 7-joint arm on the MuJoCo plant.

:mod:`bench_ros` with ``robot='panda', engine='mujoco'``: the controller (Arteaga-Tang, 7
joints, 57 parameters) against the bare echo node answering the same 7-joint states, the
plant integrating MuJoCo at ``substeps`` steps per period, and the ping-pong floor of the same
run next to lock-step. Targets: deadline misses <= 1 %, latency over the echo
floor <= +0.3 ms p50, 0 lost messages; lock-step steps/s are reported against the floor (no
target).

Usage::

    python benchmarks/bench_ros_arm.py [--seconds 30] [--robot panda] [--engine mujoco]
"""
from __future__ import annotations

import argparse
import math
import sys

import bench_ros

TARGETS = {**bench_ros.TARGETS, 'latency_p50_over_floor_ms': 0.3,
           'lockstep_steps_per_s': math.nan}


def run(seconds: float = 30.0, *, robot: str = 'panda', engine: str = 'mujoco', **options):
    """Run :func:`bench_ros.run` for ``robot`` on ``engine`` with this arm's targets."""
    return bench_ros.run(seconds, robot=robot, engine=engine, targets=TARGETS, **options)


table_rows = bench_ros.table_rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=30.0)
    ap.add_argument('--lockstep-steps', type=int, default=5000)
    ap.add_argument('--robot', default='panda')
    ap.add_argument('--engine', default='mujoco')
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--phases', default=','.join(bench_ros.PHASES))
    args = ap.parse_args(argv)
    run(args.seconds, robot=args.robot, engine=args.engine, quick=args.quick,
        lockstep_steps=args.lockstep_steps,
        phases=[p.strip() for p in args.phases.split(',') if p.strip()])
    return 0


if __name__ == '__main__':
    sys.exit(main())
