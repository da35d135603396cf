"""``adaptive-control study KIND [options] --out DIR``: the design studies of the laws.

KIND is one of :data:`KINDS` (``rate``, ``gains``, ``noise``, ``payload``, ``mismatch``;
one module each in this package). Every study writes to ``DIR``: ``report.md`` (written
last and atomically: a ``report.md`` there always belongs to a finished study), ``runs.csv``
(every run: configuration and metrics) and PNG figures; results are cached per run under
``DIR/cache/`` (:mod:`.cache`), so the same command again computes only what is new and an
interrupted study resumes. Runs go to ``--jobs`` local processes (default: the cores) or to a
Dask cluster (``--dask ADDRESS``; ``--jobs`` does not go with it: the workers' threads set the
parallelism). Everything that can be checked before the first run is (the options, the robot,
the output directory, the form of the Dask address and the scheduler's answer), so bad input
costs no run. Exit status: 0 done, 2 bad arguments or an unusable backend, 3 interrupted
(``--max-runs`` reached; rerun to resume), 130 Ctrl-C or SIGTERM.
"""
from __future__ import annotations

import argparse
import importlib
import math
import os
import shlex
import signal
import sys
from pathlib import Path

from .execution import Incomplete, StudyError, run_configs

KINDS = ('rate', 'gains', 'noise', 'payload', 'mismatch')


def _floats(name):
    def parse(text):
        try:
            vals = tuple(float(v) for v in text.replace(',', ' ').split())
        except ValueError:
            raise argparse.ArgumentTypeError(f'{name}: not a list of numbers: {text!r}') \
                from None
        if not vals:
            raise argparse.ArgumentTypeError(f'{name}: empty sweep')
        if not all(math.isfinite(v) for v in vals):
            raise argparse.ArgumentTypeError(f'{name}: values must be finite, got {text!r}')
        return vals
    return parse


def parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    from . import gains, noise, rate

    ap = argparse.ArgumentParser(prog='adaptive-control study',
                                 description=__doc__.split('\n\n')[0].split(': ', 1)[1])
    ap.add_argument('kind', choices=KINDS, help='the study')
    ap.add_argument('--out', required=True, help='output directory (cache in OUT/cache)')
    ap.add_argument('--laws', help='comma-separated laws (default: every registered law)')
    ap.add_argument('--robot', default='reyes_kelly',
                    help="the arm: a shipped name or a URDF path (default: the paper's arm)")
    ap.add_argument('--plant', default='builtin', choices=('builtin', 'pinocchio', 'mujoco'))
    ap.add_argument('--duration', type=float, help='simulated seconds per run (default 10; '
                    'payload 15)')
    ap.add_argument('--rate', type=float, default=1000.0,
                    help='controller rate (Hz) of gains, noise, payload, mismatch')
    ap.add_argument('--jobs', type=int, help='local worker processes (default: the cores)')
    ap.add_argument('--dask', metavar='ADDRESS', help='run on this Dask scheduler')
    ap.add_argument('--max-runs', type=int, help='compute at most N runs, then stop (exit 3)')
    ap.add_argument('--quiet', action='store_true', help='no progress output')
    g = ap.add_argument_group('rate')
    g.add_argument('--rates', type=_floats('--rates'), default=rate.DEFAULT_RATES,
                   help='sampling rates (Hz), e.g. "250,1000,5000"')
    g.add_argument('--no-continuous', dest='continuous', action='store_false',
                   help='leave out the continuous-time runs')
    g = ap.add_argument_group('gains')
    g.add_argument('--delta', type=_floats('--delta'), default=gains.DEFAULT_DELTA)
    g.add_argument('--eps', type=_floats('--eps'), default=gains.DEFAULT_EPS)
    g.add_argument('--k-s', type=_floats('--k-s'), default=gains.DEFAULT_K_S)
    g.add_argument('--k-y', type=_floats('--k-y'), default=gains.DEFAULT_K_Y)
    g.add_argument('--kp-scales', type=_floats('--kp-scales'), default=gains.DEFAULT_KP_SCALES)
    g = ap.add_argument_group('noise')
    g.add_argument('--levels', type=_floats('--levels'), default=noise.DEFAULT_LEVELS,
                   help='position noise standard deviations (rad)')
    g.add_argument('--seeds', type=int, default=3, help='seeds per level')
    g.add_argument('--velocity-factor', type=float,
                   help='sigma_q_dot / sigma_q (1/s; default sqrt(2) * rate)')
    g = ap.add_argument_group('payload')
    g.add_argument('--mass', type=float, default=1.0, help='payload mass (kg)')
    g.add_argument('--r', type=float, default=0.1, help='its distance from joint 2 (m)')
    g.add_argument('--payload-time', type=float, default=5.0, help='time of the change (s)')
    g = ap.add_argument_group('mismatch')
    g.add_argument('--stribeck', type=float, default=0.05,
                   help='unmodelled Stribeck peak / effort limit')
    return ap


def check(opts) -> None:
    """Validate what argparse cannot; raise ValueError with the option's name."""
    from ..laws import LAW_NAMES

    if opts.laws is None:
        opts.laws = tuple(LAW_NAMES)
    else:
        laws = tuple(x.strip() for x in opts.laws.split(',') if x.strip())
        if not laws:
            raise ValueError('--laws: empty list')
        bad = [x for x in laws if x not in LAW_NAMES]
        if bad:
            raise ValueError(f"--laws: unknown law {bad[0]!r}; choose from "
                             f"{', '.join(LAW_NAMES)}")
        opts.laws = tuple(dict.fromkeys(laws))
    if opts.duration is None:
        opts.duration = 15.0 if opts.kind == 'payload' else 10.0
    for name in ('duration', 'rate'):
        v = getattr(opts, name)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f'--{name} must be > 0, got {v:g}')
    if any(not r > 0 for r in opts.rates):
        raise ValueError(f'--rates: every rate must be > 0, got {list(opts.rates)}')
    if opts.jobs is not None and opts.jobs < 1:
        raise ValueError(f'--jobs must be >= 1, got {opts.jobs}')
    if opts.seeds < 1:
        raise ValueError(f'--seeds must be >= 1, got {opts.seeds}')
    if any(v < 0 for v in opts.levels):
        raise ValueError('--levels: noise levels must be >= 0')
    for name in ('delta', 'eps', 'k_s', 'k_y', 'kp_scales'):
        if any(not v > 0 for v in getattr(opts, name)):
            raise ValueError(f"--{name.replace('_', '-')}: values must be > 0")
    if opts.max_runs is not None and opts.max_runs < 0:
        raise ValueError('--max-runs must be >= 0')
    if opts.dask is not None:
        from .execution import check_dask_address

        if opts.jobs is not None:
            raise ValueError('--jobs is for local processes and cannot go with --dask: on a '
                             'Dask cluster each worker runs as many runs at once as it has '
                             'threads (dask worker --nthreads N)')
        try:
            opts.dask = check_dask_address(opts.dask)
        except StudyError as exc:
            raise ValueError(str(exc)) from None
    check_robot(opts.robot)


def check_robot(robot: str) -> None:
    """Build the model of ``robot`` once, or raise ValueError naming ``--robot``."""
    from ..config.robot import robot_model
    from ..simulate import load_setup

    try:
        robot_model(robot, load_setup(None, robot)[1])
    except (ValueError, OSError, KeyError) as exc:
        raise ValueError(f'--robot: {exc}') from None


def check_out(out: Path) -> None:
    """Make the output directory and its cache directory, or raise StudyError saying why."""
    for d in (out, out / 'cache'):
        if d.exists() and not d.is_dir():
            raise StudyError(f'--out {out}: {d} exists and is not a directory')
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StudyError(f'--out {out}: cannot create {d} ({exc.strerror or exc})') \
                from None
        if not os.access(d, os.W_OK | os.X_OK):
            raise StudyError(f'--out {out}: {d} is not writable')


def main(argv=None) -> int:
    """Run one study; return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = parser()
    opts = ap.parse_args(argv)
    try:
        check(opts)
    except ValueError as exc:
        ap.error(str(exc))
    out = Path(opts.out)
    try:
        if opts.dask:                   # the scheduler answers (before anything is written)
            from .execution import dask_client
            dask_client(opts.dask).close()
        check_out(out)
    except StudyError as exc:
        print(f'adaptive-control study: error: {exc}', file=sys.stderr)
        return 2
    report_path = out / 'report.md'
    if report_path.exists():       # a stale report must not pass for this study's result
        report_path.unlink()
    from . import report as report_mod
    module = importlib.import_module(f'{__package__}.{opts.kind}')
    budget = [opts.max_runs]
    counts = {'total': 0, 'done': 0}      # over every runner call (a study may have stages)

    def terminated(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, terminated)

    def runner(cfgs):
        if budget[0] is not None and budget[0] <= 0:
            raise Incomplete(0, len({c.key() for c in cfgs}))
        stats = {}
        try:
            return run_configs(cfgs, out / 'cache', jobs=opts.jobs, dask=opts.dask,
                               budget=budget[0], progress=not opts.quiet, stats=stats)
        finally:
            counts['total'] += stats.get('total', 0)
            counts['done'] += stats.get('cached', 0) + stats.get('computed', 0)
            if budget[0] is not None:
                budget[0] -= stats.get('computed', 0)

    try:
        rep = module.study(opts, runner)
        path = report_mod.write(rep, out, 'adaptive-control study ' + shlex.join(argv))
    except (StudyError, ValueError) as exc:
        print(f'adaptive-control study: error: {exc}', file=sys.stderr)
        return 2
    except Incomplete as exc:
        print(f'adaptive-control study: interrupted: {exc}', file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"\nadaptive-control study: interrupted after {counts['done']} of "
              f"{counts['total']} runs; the finished runs are cached: rerun to resume",
              file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
