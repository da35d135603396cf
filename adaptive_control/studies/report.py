"""What every study kind writes: the CSV of its runs, tables, figures, and ``report.md`` last.

A kind's ``study`` function returns a :class:`StudyReport`: Markdown sections and figure
functions. :func:`write` saves the figures, ``runs.csv`` (one row per run: key, label, the
configuration, the error if any, every metric) and finally ``report.md``, atomically, so a
``report.md`` in a directory always belongs to a finished study.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

from .cache import write_atomic
from ..plants import PLANT_STEP_S
from ..verdict import CHATTER_CUTOFF_HZ, CHATTER_FRACTION, SATURATION_FRACTION, VERDICTS


@dataclass
class StudyReport:
    """A study's output before it is written."""

    title: str
    intro: str
    results: list
    sections: list = field(default_factory=list)      # (heading, markdown text)
    figures: list = field(default_factory=list)       # (file name, caption, fn(path))
    summary: str = ''       # a few lines first in the report (default: verdicts per law)


def verdict_summary(results) -> str:
    """Return one line per law: how many of its runs got each verdict (worst first)."""
    counts: dict = {}
    seen = set()
    for r in results:
        if r['key'] in seen:
            continue
        seen.add(r['key'])
        c = counts.setdefault(r['config']['law'], {})
        v = run_verdict(r)
        c[v] = c.get(v, 0) + 1
    order = ('error',) + VERDICTS
    return '\n'.join(f'- `{law}`: ' + ', '.join(f'{c[v]} {v}' for v in order if v in c)
                     + f' (of {sum(c.values())} runs)' for law, c in counts.items())


#: What the verdicts mean (every report says it under its summary).
VERDICT_NOTE = ('`diverged` (the state left the bounds), `chattering` (more than '
                f'{CHATTER_FRACTION:.0%} of the commanded torque power of a joint above '
                f'min({CHATTER_CUTOFF_HZ:g} Hz, fs / 4)), `saturated` (a commanded torque at a '
                f'limit more than {SATURATION_FRACTION:.0%} of the time), `tracking` (none of '
                'these; adaptive_control.verdict); a run is called stable only when it is '
                '`tracking`.')


def substeps_rule() -> str:
    """Return the plant integration rule of sampled runs, as the report states it."""
    return (f'sampled runs integrate the plant with RK4 steps of at most '
            f'{PLANT_STEP_S * 1e3:g} ms: `substeps = ceil(T / {PLANT_STEP_S * 1e3:g} ms)` per '
            'controller period T (10 at 1 kHz as in the paper, 40 at 250 Hz, 1 at 10 kHz and '
            'above), the same rule as `adaptive-control simulate`.')


def doc_text(doc: str) -> str:
    """Return a module docstring after its first paragraph as Markdown (roles, double quotes)."""
    import re

    text = doc.split('\n\n', 1)[1] if '\n\n' in doc else doc
    text = re.sub(r':\w+:`~?\.*([^`]+)`', r'`\1`', text)
    return text.replace('``', '`').strip()


def score(m: dict | None) -> float | None:
    """Tracking score of a run: max over joints of the RMS of ``q_tilde_j`` after 2 s (deg)."""
    if not m:
        return None
    vals = [v for k, v in m.items() if k.startswith('q_tilde_') and
            k.endswith('_rms_deg_after')]
    if not vals or any(v is None for v in vals) or m.get('diverged_at_s') is not None:
        return None
    return float(max(vals))


def stable(r: dict) -> bool | None:
    """Tell whether the run of result ``r`` stayed bounded (did not diverge); None if it failed.

    Bounded is not "stable" in a report: a run bounded only by a limit, or chattering, is
    called so by :func:`run_verdict`.
    """
    if 'error' in r:
        return None
    return r['metrics'].get('diverged_at_s') is None


#: The laws with fixed parameters (``adaptive_control.laws``: a constant ``theta_hat``, the
#: nominal or the true parameters): a parameter error says nothing about them.
FIXED_LAWS = ('pd_gravity', 'computed_torque')


def param_error(law: str, value):
    """Return a parameter-error cell: ``'n/a'`` for a law of :data:`FIXED_LAWS`, else ``value``."""
    return 'n/a' if law in FIXED_LAWS else value


def status(r: dict | None) -> str:
    """Return the verdict cell of a run with its number; ``-`` for no run.

    The number: the time of divergence, the time at a limit, or the high-frequency fraction.
    """
    if r is None:
        return '-'
    v = run_verdict(r)
    m = r.get('metrics', {})
    if v != 'diverged' and m.get('verdict') == v:        # the shared verdict: its own words
        return f"{v} ({m['verdict_reasons']})" if m.get('verdict_reasons') else v
    if v == 'diverged':
        return f"diverged at {fmt(m['diverged_at_s'])} s"
    if v == 'saturated':
        return (f"saturated ({fmt(m.get('tau_sat_time_s'))} s of "
                f"{fmt(m.get('duration_s'))} s at a limit)")
    if v == 'chattering':
        hf = max(x for k, x in m.items() if k.startswith('tau_') and k.endswith('_hf_frac')
                 and x is not None)
        return (f'chattering ({hf:.0%} of a joint torque\'s variance above '
                f'{fmt(m.get("hf_cutoff_hz"))} Hz)')
    return v


def run_verdict(r: dict) -> str:
    """Return ``'error'`` if the run failed to run, else its verdict.

    The metrics' ``verdict`` (:func:`adaptive_control.verdict.verdict`, which
    :func:`adaptive_control.compare.metrics.compute` gives); a cached result is computed anew
    when the metrics' definitions change (:func:`.engine.metrics_digest`).
    """
    if 'error' in r:
        return 'error'
    return r['metrics'].get('verdict', 'unknown')


def fmt(v, digits: int = 3) -> str:
    """Format a cell: ``-`` for None, 3 significant digits for floats."""
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, float):
        return '-' if not math.isfinite(v) else f'{v:.{digits}g}'
    return str(v)


def md_table(header, rows) -> str:
    """Return a Markdown table."""
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(fmt(c) if not isinstance(c, str) else c for c in row) + ' |'
              for row in rows]
    return '\n'.join(lines) + '\n'


def runs_csv(results) -> str:
    """Return the CSV text of every run: key, label, configuration, error, verdict, metrics.

    Every column name is unique: a metric named like a configuration field (``law``) or
    ``verdict`` is in that one column.
    """
    from .engine import config_from_dict

    cfg_keys: list[str] = []
    metric_keys: list[str] = []
    for r in results:
        cfg_keys += [k for k in r['config'] if k not in cfg_keys]
    fixed = ['key', 'label'] + cfg_keys + ['error', 'verdict']
    for r in results:        # (the metrics' own ``law`` and ``verdict``: in their one column)
        metric_keys += [k for k in r.get('metrics', {}) if k not in metric_keys
                        and k not in fixed]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(fixed + metric_keys)
    seen = set()
    for r in results:
        if r['key'] in seen:
            continue
        seen.add(r['key'])
        cfg = r['config']
        row = [r['key'], config_from_dict(cfg).label()]
        row += [_cell(cfg.get(k)) for k in cfg_keys]
        row += [r.get('error', ''), '' if 'error' in r else run_verdict(r)]
        row += [_cell(r.get('metrics', {}).get(k)) for k in metric_keys]
        w.writerow(row)
    return buf.getvalue()


def _cell(v):
    if v is None:
        return ''
    if isinstance(v, dict):
        return ';'.join(f'{k}={x}' for k, x in v.items())
    if isinstance(v, float):
        return repr(v)
    return v


def write(report: StudyReport, out, command: str) -> Path:
    """Write figures, ``runs.csv`` and last ``report.md`` to ``out``; return report.md's path."""
    import matplotlib
    matplotlib.use('Agg')

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = report.summary.strip() or verdict_summary(report.results)
    lines = [f'# {report.title}', '', '## Summary', '', summary, '',
             f'Verdicts: {VERDICT_NOTE}', '', f'Command: `{command}`', '',
             report.intro.strip(), '', f'Simulation: {substeps_rule()}', '']
    for name, caption, fn in report.figures:
        fn(out / name)
    for heading, text in report.sections:
        lines += [f'## {heading}', '', text.strip(), '']
    if report.figures:
        lines += ['## Figures', '']
        for name, caption, _ in report.figures:
            lines += [f'![{caption}]({name})', '', f'*{caption}*', '']
    errors = [r for r in report.results if 'error' in r]
    if errors:
        from .engine import config_from_dict
        lines += ['## Runs that failed to run', '']
        lines += [f"- {config_from_dict(r['config']).label()}: {r['error']}" for r in errors]
        lines.append('')
    lines += [f'Every run: `runs.csv` ({len({r["key"] for r in report.results})} runs, one row '
              'each: configuration, `verdict` and all metrics; `diverged_at_s` empty = did not '
              'diverge).', '']
    write_atomic(out / 'runs.csv', runs_csv(report.results))
    return write_atomic(out / 'report.md', '\n'.join(lines))


def log_axes(ax, x: bool = False, y: bool = True) -> None:
    """Set log scales on ``ax`` where its data has positive values; else say there is none.

    (A log axis over no positive value makes matplotlib fail at drawing time: a study of runs
    too short for a metric, or whose runs all diverged, still gets its figure.)
    """
    import numpy as np

    xs, ys = [], []
    for line in ax.get_lines():
        xs.append(np.asarray(line.get_xdata(), dtype=float).ravel())
        ys.append(np.asarray(line.get_ydata(), dtype=float).ravel())
    for patch in ax.patches:
        ys.append(np.array([patch.get_height()], dtype=float))
    empty = False
    for flag, data, setter in ((x, xs, ax.set_xscale), (y, ys, ax.set_yscale)):
        if not flag:
            continue
        v = np.concatenate(data) if data else np.zeros(0)
        if np.any(np.isfinite(v) & (v > 0)):
            setter('log')
        else:
            empty = True
    if empty:
        ax.text(0.5, 0.5, 'no data to show\n(no run that did not diverge, or none long '
                'enough for this metric)',
                ha='center', va='center', transform=ax.transAxes, color='0.4')
