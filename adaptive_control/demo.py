"""The project's main job: the three laws through the ROS graph, recorded, then compared.

``adaptive-control demo [--mode lockstep|realtime] [--duration S] [--robot NAME|URDF]
[--plant builtin|pinocchio|mujoco] [--params FILE] --out DIR``

``--scenario trajectory``: instead, a FollowJointTrajectory goal on the ros2_control stand-in
per law (:mod:`adaptive_control.demo_trajectory`).

For each law in turn it runs ``adaptive-control bringup`` (sim_plant + adaptive_controller +
recorder, real processes on an isolated localhost graph), which leaves a rosbag2 directory in
``DIR/bags/<law>/``; then it decodes the bags and writes the comparison report to
``DIR/report/`` (``report.md``, ``metrics.csv``, ``metrics.json``, ``fig1.png``, ...).

``--continuous-reference`` also solves each closed loop in continuous time offline (the
paper's simulation as published, ``solve_ivp`` BDF) and writes that comparison to
``DIR/report_continuous/``: the 1 kHz sampled-data graph and the continuous-time laws side
by side (laws B and C behave very differently in the two, see SPEC 9).
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

from .laws import LAW_NAMES as ALL_LAWS
from .laws import PAPER_LAWS as LAW_NAMES  # the demo runs the paper's three laws
from .plants import PLANT_KINDS


def _bringup_cmd(law, args, bag_dir) -> list[str]:
    cmd = [sys.executable, '-m', 'adaptive_control.cli', 'bringup', '--mode', args.mode,
           '--law', law, '--duration', str(args.duration), '--record', str(bag_dir)]
    if args.params:
        cmd += ['--params', str(args.params)]
    if args.robot:
        cmd += ['--robot', args.robot]
    if args.plant:
        cmd += ['--plant', args.plant]
    return cmd


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='adaptive-control demo', description=__doc__.split('\n')[0])
    ap.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    ap.add_argument('--duration', type=float, default=10.0, help='simulated seconds per law')
    ap.add_argument('--laws', nargs='+', choices=ALL_LAWS, default=None,
                    help=f"default: {' '.join(LAW_NAMES)} (the paper's; any law with "
                    '--scenario)')
    ap.add_argument('--robot', help='the arm: reyes_kelly (default), panda or a URDF path; the '
                    'report rebuilds its model from the bags (robot_description)')
    ap.add_argument('--plant', choices=PLANT_KINDS,
                    help='the simulator engine of sim_plant (default builtin)')
    ap.add_argument('--params', help='ROS 2 params YAML for plant and controller')
    ap.add_argument('--out', default='out/demo', help='output directory (default out/demo)')
    ap.add_argument('--continuous-reference', action='store_true',
                    help='also compare the laws in continuous time (offline, ~1 min more)')
    ap.add_argument('--scenario', choices=('trajectory',),
                    help='trajectory: a FollowJointTrajectory goal on the ros2_control stand-in '
                    'with a payload picked up mid-way, per law (arteaga_tang, pd_gravity, '
                    'computed_torque by default; see adaptive_control.demo_trajectory)')
    args = ap.parse_args(argv)
    args.laws_given = args.laws is not None
    if args.scenario == 'trajectory':
        from . import demo_trajectory
        return demo_trajectory.main(args, Path(args.out).resolve())
    if args.laws is None:
        args.laws = list(LAW_NAMES)
    elif set(args.laws) - set(LAW_NAMES):
        ap.error(f"--laws: without --scenario, one of {', '.join(LAW_NAMES)}")
    if args.duration <= 0:
        ap.error('--duration must be > 0')
    out = Path(args.out).resolve()
    bags = out / 'bags'
    bags.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    failed = []
    for i, law in enumerate(args.laws, 1):
        bag_dir = bags / law
        if bag_dir.exists():
            shutil.rmtree(bag_dir)
        print(f'[demo] ({i}/{len(args.laws)}) {law}: {args.mode}, {args.duration:g} s simulated '
              f'-> {bag_dir}', flush=True)
        t0 = time.monotonic()
        code = subprocess.call(_bringup_cmd(law, args, bag_dir))
        print(f'[demo] {law}: bringup exited {code} after {time.monotonic() - t0:.1f} s',
              flush=True)
        if code != 0 or not bag_dir.is_dir():
            failed.append(law)
    recorded = [bags / law for law in args.laws if (bags / law).is_dir()]
    if not recorded:
        print('[demo] error: no bag was recorded', file=sys.stderr)
        return 1
    print(f'[demo] comparing {len(recorded)} bags', flush=True)
    from .compare import report
    cmd = [str(b) for b in recorded] + ['--out', str(out / 'report')]
    if args.params:
        cmd += ['--params', str(args.params)]
    code = report.main(cmd)
    if args.continuous_reference:
        code = max(int(code or 0), _continuous_reference(args, out))
    print(f'[demo] done in {time.monotonic() - t_start:.1f} s: '
          f'report {out / "report" / "report.md"}, bags {bags}', flush=True)
    if failed:
        print(f'[demo] error: bringup failed for {", ".join(failed)}', file=sys.stderr)
        return 1
    return int(code or 0)


def _continuous_reference(args, out: Path) -> int:
    """Continuous-time runs of every law, saved as ``run.npz``, and their comparison."""
    from .compare import report
    from .config.nodes import node_params
    from .config.robot import load_model, robot_arguments
    from .simulate import simulate
    robot = robot_arguments(args.robot)
    p_ctrl = node_params(robot, 'adaptive_controller', args.params)
    p_plant = node_params(robot, 'sim_plant', args.params)
    saturate = bool(p_plant.get('saturate', True))
    files = []
    for law in args.laws:
        t0 = time.monotonic()
        run = simulate(law, p_ctrl, args.duration, plant_params=p_plant, saturate=saturate,
                       continuous=True, robot=load_model(p_plant))
        path = out / 'reference' / f'{law}.npz'
        path.parent.mkdir(parents=True, exist_ok=True)
        run.save_npz(path)
        files.append(str(path))
        print(f'[demo] continuous-time {law}: {time.monotonic() - t0:.1f} s -> {path}', flush=True)
    cmd = files + ['--out', str(out / 'report_continuous')]
    if args.params:
        cmd += ['--params', str(args.params)]
    return int(report.main(cmd) or 0)


if __name__ == '__main__':
    sys.exit(main())
