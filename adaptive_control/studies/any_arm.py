"""The three laws on an arm, through two independent plants (docs/any-arm.md: on the Panda).

For a robot (default: the shipped 7-joint Panda) and each plant (Pinocchio, MuJoCo), each law
runs ``duration`` seconds at ``rate`` Hz with saturation at the effort limits, from the default
trajectory of the model (:meth:`~adaptive_control.trajectory.Trajectory.default_for`) and the
gains of ``config/arm.yaml`` (or ``--params``). Reported per run:

- max ``|q_tilde_i|`` per joint over ``[0, 2]`` s (deg);
- ``||theta_tilde|| / ||theta||`` at 1, 2, 5 and 10 s;
- peak ``|tau_i|`` per joint (commanded, N m) and time in saturation (s, any joint);
- for Arteaga-Tang, ``lambda_min(Z)`` at 2, 5 and 10 s (does the trajectory excite every base
  parameter?);

and the model's base-parameter count.

Usage::

    python -m adaptive_control.studies.any_arm [--robot panda] [--duration 10] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .. import robots
from ..compare import metrics
from ..laws import PAPER_LAWS
from ..simulate import load_setup, simulate

TIMES = (1.0, 2.0, 5.0, 10.0)
Z_TIMES = (2.0, 5.0, 10.0)


def summarise(run, z_min: dict | None = None) -> dict:
    """Return the per-run numbers of the module docstring, read from :func:`metrics.compute`.

    Saturation is the time with at least one joint's commanded torque at or beyond its limit.
    """
    m = metrics.compute(run)
    n = run.q.shape[1]
    out = {
        'diverged_at': run.meta.get('diverged_at'),
        'q_tilde_max_deg_0_2s': [_rounded(m[f'q_tilde_{j}_max_deg_transient'], 4)
                                 for j in range(1, n + 1)],
        'theta_tilde_rel': {f'{t:g}s': _rounded(m[f'theta_tilde_rel_{t:g}s'], 5) for t in TIMES},
        'tau_peak_Nm': [_rounded(m[f'tau_{j}_peak_Nm'], 3) for j in range(1, n + 1)],
        'saturation_time_s': _rounded(m['tau_sat_time_s'], 3),
        'wall_s': round(run.meta.get('wall_time_s', float('nan')), 1),
    }
    if z_min:
        out['lambda_min_Z'] = z_min
    return out


def _rounded(value, digits: int):
    """``value`` rounded, NaN for a metric that is undefined (None)."""
    return float('nan') if value is None else round(float(value), digits)


def study(robot: str = 'panda', duration: float = 10.0, rate: float = 1000.0,
          plants=('pinocchio', 'mujoco'), laws=PAPER_LAWS, params_file=None) -> dict:
    """Run every law on every plant; returns ``{'model': ..., 'runs': {plant: {law: ...}}}``."""
    model = robots.load(robot)
    p_ctrl, p_plant = load_setup(params_file, robot)
    result = {'robot': model.name, 'n': model.n, 'p': model.p,
              'param_names': list(model.param_names), 'runs': {}}
    for plant in plants:
        result['runs'][plant] = {}
        for law in laws:
            z_min = {}
            z_samples = {int(round(t * rate)): t for t in Z_TIMES}

            def observe(k, t, obj, z_samples=z_samples, z_min=z_min):
                if k in z_samples and hasattr(obj, 'Z'):
                    z_min[f'{z_samples[k]:g}s'] = float(np.linalg.eigvalsh(obj.Z)[0])

            run = simulate(law, p_ctrl, duration, rate, saturate=True, plant_params=p_plant,
                           robot=model, plant=plant, observe=observe)
            result['runs'][plant][law] = summarise(run, z_min)
    return result


def table(result: dict) -> str:
    """Return the study as a Markdown table, one row per (plant, law)."""
    n = result['n']
    lines = [f"{result['robot']}: n = {n} joints, p = {result['p']} base parameters", '',
             '| plant | law | max abs q_tilde 0-2 s (deg), per joint | theta_tilde rel. 1/2/5/10 s '
             '| peak abs tau (N m), per joint | saturated (s) | lambda_min(Z) 2/5/10 s |',
             '|---|---|---|---|---|---|---|']
    for plant, runs in result['runs'].items():
        for law, r in runs.items():
            rel = ' / '.join(f'{v:.3g}' for v in r['theta_tilde_rel'].values())
            z = ' / '.join(f'{v:.3g}' for v in r.get('lambda_min_Z', {}).values()) or '-'
            lines.append(f"| {plant} | {law} "
                         f"| {', '.join(f'{v:.3g}' for v in r['q_tilde_max_deg_0_2s'])} "
                         f"| {rel} | {', '.join(f'{v:.3g}' for v in r['tau_peak_Nm'])} "
                         f"| {r['saturation_time_s']:g} | {z} |")
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m adaptive_control.studies.any_arm',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('--robot', default='panda')
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--params', help='ROS 2 params YAML over config/arm.yaml')
    ap.add_argument('--out', help='directory for study.json and study.md')
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    try:
        result = study(args.robot, args.duration, params_file=args.params)
    except (ValueError, FileNotFoundError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    text = table(result)
    print(text)
    print(f'({time.monotonic() - t0:.0f} s)')
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'study.json').write_text(json.dumps(result, indent=1))
        (out / 'study.md').write_text(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
