"""The comparison report: ``adaptive-control compare BAG... --out DIR [--params FILE]``.

Inputs are bags (rosbag2 directories or ``.mcap`` files, decoded by
:func:`~adaptive_control.compare.from_bag.run_from_bag`) and ``.npz`` runs written by
:meth:`adaptive_control.run.Run.save_npz` (e.g. the reference simulator's ``run.npz``), one per
law, in any mix. :func:`write_report` writes to the output directory:

- ``report.md`` -- the summary table (``metrics.SUMMARY_KEYS``; for an arm with other
  than two joints the joint-independent ones), one table per per-joint metric (one column
  per joint, any number of joints), the figures, the full metrics table, what each metric
  means, the inputs and every warning met reading them;
- ``metrics.csv`` (one row per run) and ``metrics.json`` (``{label: metrics}``);
- ``fig1.png`` (:func:`~adaptive_control.compare.plots.fig1`) and ``theta_hat.png``
  (:func:`~adaptive_control.compare.plots.theta_hat_panels`).

The robot of a bag (joint names, n, p, the true theta and tau_max) is rebuilt from its
recorded ``/robot_description`` (:mod:`adaptive_control.compare.from_bag`), so any arm's bags
compare without the URDF file. ``--params`` is the same ROS 2 YAML the nodes take: its
``sim_plant`` section gives the true theta and tau_max of a two-link bag (the paper's arm,
with its shipped URDF as description or none), its ``adaptive_controller`` section eps1, rho1
and the gains that define the residual set S. Without it the shipped ``config/paper.yaml``
applies.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..config.files import merged_params, read_yaml
from ..run import Run
from . import metrics as metrics_mod
from . import plots

FILES = ('report.md', 'metrics.csv', 'metrics.json', 'fig1.png', 'theta_hat.png')


def load_run(path: str | Path, plant_params: Mapping[str, Any] | None = None,
             law: str | None = None) -> Run:
    """Return a run from a ``.npz`` file or a bag (directory or ``.mcap``)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f'input not found: {path}')
    if path.suffix == '.npz':
        try:
            run = Run.load_npz(path)
        except Exception as exc:  # numpy raises several types for a bad archive
            raise ValueError(f'{path}: not a run written by Run.save_npz ({exc})') from exc
        run.meta.setdefault('source', str(path))
        if law:
            run.law = law
        return run
    from .from_bag import run_from_bag
    return run_from_bag(path, plant_params, law=law)


def load_runs(paths: Sequence[str | Path], plant_params: Mapping[str, Any] | None = None,
              laws: Sequence[str | None] | None = None, jobs: int | None = None) -> list[Run]:
    """:func:`load_run` for each input, decoding up to ``jobs`` of them in parallel processes.

    Decoding a bag is pure-Python CDR work (about 3 s of CPU for 10 s at 1 kHz), so the
    inputs are spread over ``jobs`` processes (default: one per input, at most the CPU
    count). Every input is checked to exist before any work starts.
    """
    paths = [Path(p) for p in paths]
    laws = list(laws) if laws is not None else [None] * len(paths)
    if len(laws) != len(paths):
        raise ValueError(f'{len(laws)} law names for {len(paths)} inputs')
    for p in paths:
        if not p.exists():
            raise FileNotFoundError(f'input not found: {p}')
    jobs = min(len(paths), os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs <= 1 or len(paths) <= 1:
        return [load_run(p, plant_params, law) for p, law in zip(paths, laws)]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(load_run, p, dict(plant_params) if plant_params else None, law)
                   for p, law in zip(paths, laws)]
        return [f.result() for f in futures]


def file_params(path: str | Path | None, node: str) -> dict:
    """Return ``merged_params(path, node)``, or the shipped defaults.

    The defaults if the file has no section for ``node`` (a file may configure only the
    controller, or only the plant).
    """
    if path is not None:
        doc = read_yaml(path)
        if isinstance(doc, dict) and not any(k in doc for k in ('/**', node, '/' + node)):
            path = None
    return merged_params(path, node)


def _unique_labels(runs: Sequence[Run]) -> list[str]:
    labels: list[str] = []
    for r in runs:
        base = str(r.meta.get('label') or r.law)
        label, i = base, 2
        while label in labels:
            label, i = f'{base}_{i}', i + 1
        labels.append(label)
    return labels


def _md_list(items) -> str:
    return ''.join(f'- {x}\n' for x in items)


def write_report(runs: Sequence[Run], out_dir: str | Path, extra: Mapping[str, Any] | None = None,
                 *, metrics_kwargs: Mapping[str, Any] | None = None,
                 labels: Sequence[str] | None = None) -> Path:
    """Write the report directory (see the module docstring); returns ``report.md``'s path.

    Parameters
    ----------
    runs : sequence of Run
        One run per law (at least one).
    out_dir : path
        Output directory (created; the files of :data:`FILES` are overwritten).
    extra : mapping, optional
        Additional information for the report: ``extra['metrics']`` (``{label: {key:
        value}}``) is merged into the metrics of that run (tables, CSV, JSON) -- e.g. the
        recorder's drop count; ``extra['notes']`` (list of str) are printed as notes; every
        other entry is listed under "Run information" (``key: value``).
    metrics_kwargs : mapping, optional
        Keyword arguments of :func:`~adaptive_control.compare.metrics.compute` (``transient``,
        ``eps1``, ``rho1``, ``gamma``, ...).
    labels : sequence of str, optional
        Column / legend names (default: ``meta['label']`` or the law, made unique).
    """
    if not runs:
        raise ValueError('no runs to compare')
    runs = list(runs)
    labels = list(labels) if labels is not None else _unique_labels(runs)
    if len(labels) != len(runs) or len(set(labels)) != len(labels):
        raise ValueError(f'need {len(runs)} distinct labels, got {labels}')
    kw = dict(metrics_kwargs or {})
    extra = dict(extra or {})
    extra_metrics = dict(extra.pop('metrics', None) or {})
    extra_notes = list(extra.pop('notes', None) or [])
    unknown = set(extra_metrics) - set(labels)
    if unknown:
        raise ValueError(f"extra['metrics'] names unknown runs {sorted(unknown)}; runs: {labels}")

    shapes = {tuple(int(a.shape[1]) if a.ndim == 2 else -1
                    for a in (np.asarray(r.q), np.asarray(r.theta_hat))) for r in runs}
    if len(shapes) != 1:
        raise ValueError('runs of different arms cannot share a report: (joints, parameters) '
                         f'= {sorted(shapes)}')
    n_joints, n_params = shapes.pop()
    joint_names = list(runs[0].joint_names)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by_label: dict[str, dict] = {}
    for label, run in zip(labels, runs):
        m = metrics_mod.compute(run, **kw)
        m.update(extra_metrics.get(label, {}))
        by_label[label] = m
    metrics_mod.write_csv(by_label, out / 'metrics.csv')
    metrics_mod.write_json(by_label, out / 'metrics.json')
    transient = float(kw.get('transient', 2.0))
    radius = next(iter(by_label.values()))['S_radius']
    # Legends: the readable law title where the label is just the law's name.
    legend = [plots.LAW_TITLES.get(label, label) for label in labels]
    plots.fig1(runs, out / 'fig1.png', labels=legend, S_radius=radius, transient=transient)
    plots.theta_hat_panels(runs, out / 'theta_hat.png', labels=legend)

    first = next(iter(by_label.values()))
    md = ['# Comparison of the adaptive laws\n',
          f'{len(runs)} run(s): ' + ', '.join(f'`{x}`' for x in labels) + '. '
          'Files: `metrics.csv`, `metrics.json` (all metrics), `fig1.png`, `theta_hat.png`.\n',
          '## Summary\n',
          metrics_mod.table(by_label, metrics_mod.summary_keys(n_joints)),
          f'Transient window [0, {transient:g}] s; residual set S radius '
          f'{radius:.4g}; high-frequency cut-off {first["hf_cutoff_hz"]:g} Hz. Angles in '
          'degrees, torques in N m, times in s; `-` = undefined (e.g. the run never enters '
          'S, or is shorter than the time asked for).\n',
          '## Per joint\n',
          f'{n_joints} joint(s), {n_params} parameters{_robot_text(runs)}; one column per '
          'joint (`number: name`).\n']
    for template, caption, total in metrics_mod.JOINT_FAMILIES:
        key = template.replace('{j}', 'j')
        caption = caption.replace('the transient', f'the transient [0, {transient:g}] s')
        md += [f'{caption} (`{key}`):\n',
               metrics_mod.joint_table(by_label, template, joint_names, total)]
    md += ['## Figures\n',
           '![Fig. 1: tracking error, parameter error, torques](fig1.png)\n',
           _fig1_caption(n_joints) + '\n',
           '![theta_hat against theta](theta_hat.png)\n',
           _theta_caption(n_params) + '\n',
           '## All metrics\n',
           metrics_mod.table(by_label),
           '## What the metrics mean\n',
           _md_list(f'`{k}`: {v}' for k, v in metrics_mod.METRIC_NOTES.items()),
           '\n## Inputs\n']
    rows = []
    for label, run in zip(labels, runs):
        meta = run.meta or {}
        bits = [f'law `{run.law}`', f'{run.t.size} samples', f'{by_label[label]["duration_s"]} s',
                f'joints {", ".join(run.joint_names)}']
        for key in ('robot', 'robot_source', 'mode', 'saturate', 'rate', 'law_source'):
            if key in meta:
                bits.append(f'{key} {meta[key]}')
        rows.append(f'`{label}`: {meta.get("source", "(in memory)")} -- ' + ', '.join(bits))
        rec = meta.get('recorder')
        if rec:
            rows.append(f'`{label}` recorder: ' + ', '.join(f'{k} = {v}' for k, v in rec.items()))
    md.append(_md_list(rows))
    if extra:
        md += ['\n## Run information\n', _md_list(f'{k}: {v}' for k, v in extra.items())]
    warn = [f'`{label}`: {w}' for label, run in zip(labels, runs)
            for w in (run.meta or {}).get('warnings', [])]
    unstable = [f'`{label}`: verdict {m["verdict"]}: {m["verdict_reasons"]}'
                for label, m in by_label.items() if m['verdict'] != 'tracking']
    if warn or unstable or extra_notes:
        md += ['\n## Notes and warnings\n', _md_list(extra_notes + unstable + warn)]
    path = out / 'report.md'
    path.write_text('\n'.join(md))
    return path


def _robot_text(runs: Sequence[Run]) -> str:
    """`` of the robot NAME`` if the runs name one robot (``meta['robot']``), else ``''``."""
    names = {str((r.meta or {}).get('robot') or '') for r in runs}
    if len(names) != 1 or not next(iter(names)):
        return ''
    return f' of the robot `{names.pop()}`'


def _fig1_caption(n: int) -> str:
    if n == 2:
        return ('Fig. 1 (the paper\'s panels and more): (a), (b) q_tilde; (c), (d) '
                'q_tilde_dot; (e) ||theta_tilde|| (log, dashed: S); (f) ||q_tilde|| (log); '
                '(g), (h) commanded torque (dashed: +-tau_max; symmetric-log axis when a law '
                'asks for more than 3x the limit); (i), (j) applied torque after saturation.')
    return (f'Fig. 1 for {n} joints: q_tilde_1 .. q_tilde_{n} and ||q_tilde|| (log); then the '
            f'commanded torques tau_1 .. tau_{n} (dashed: +-tau_max; symmetric-log axis when '
            'a law asks for more than 3x the limit) and ||theta_tilde|| (log, dashed: S; '
            'right axis: relative to ||theta||).')


def _theta_caption(p: int) -> str:
    if p <= plots.MAX_PARAM_PANELS:
        return 'Parameter estimates theta_hat_i (solid) against the true theta_i (dashed).'
    return (f'Parameter errors of the {p} parameters: on top the relative parameter error '
            '||theta_hat - theta|| / ||theta|| of each law (log); below, one map per law of '
            'theta_tilde_i / s_i (s_i = max(|theta_i|, 1 % of the largest |theta_k|)), '
            'symmetric-log colours (white below 1e-3).')


def main(argv=None) -> int:
    """``adaptive-control compare INPUT... --out DIR [--params FILE]``; returns the exit code."""
    ap = argparse.ArgumentParser(
        prog='adaptive-control compare',
        description='Metrics, tables and Fig. 1 plots comparing runs (bags or .npz files).')
    ap.add_argument('inputs', nargs='+', metavar='BAG',
                    help='rosbag2 directory, .mcap file or .npz run (one per law)')
    ap.add_argument('--out', required=True, help='report directory')
    ap.add_argument('--params', help='ROS 2 params YAML (true theta, tau_max, S constants)')
    ap.add_argument('--law', action='append', default=None, metavar='NAME',
                    help='law name of each input, in order (default: found in the input)')
    ap.add_argument('--transient', type=float, default=2.0, help='transient window (s)')
    ap.add_argument('--hf-cutoff', type=float, default=50.0,
                    help='torque high-frequency cut-off (Hz)')
    ap.add_argument('--jobs', type=int, default=None,
                    help='inputs decoded in parallel (default: one process per input, at '
                         'most the CPU count)')
    args = ap.parse_args(argv)
    if args.law is not None and len(args.law) != len(args.inputs):
        ap.error(f'{len(args.law)} --law for {len(args.inputs)} inputs')
    try:
        plant = file_params(args.params, 'sim_plant')
        ctrl = file_params(args.params, 'adaptive_controller')
        kw = metrics_mod.compute_kwargs_from_params(ctrl)
        kw.update(transient=args.transient, hf_cutoff=args.hf_cutoff)
        print(f'reading {len(args.inputs)} input(s)', file=sys.stderr)
        runs = load_runs(args.inputs, plant, args.law, args.jobs)
        for path, run in zip(args.inputs, runs):
            print(f'{path}: law {run.law}, {run.t.size} samples, '
                  f'{len(run.meta.get("warnings", []))} warning(s)', file=sys.stderr)
            for w in run.meta.get('warnings', []):
                print(f'  warning: {w}', file=sys.stderr)
        report = write_report(runs, args.out, metrics_kwargs=kw)
    except (FileNotFoundError, ValueError) as exc:
        print(f'adaptive-control compare: error: {exc}', file=sys.stderr)
        return 2
    print(f'report: {report.resolve()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
