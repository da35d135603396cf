"""``study rate``: each law at sampling rates from 250 Hz to 20 kHz and in continuous time.

Every law x rate x {no saturation, saturation at the effort limits} (and x continuous time,
the paper's simulation, unless ``--no-continuous``), ``duration`` seconds each from the default
gains. Reported per run: its verdict (``diverged`` with the time of divergence,
``chattering``, ``saturated`` or ``tracking``; :mod:`.verdicts`), the tracking score (max over
joints of the RMS of ``q_tilde`` after 2 s), the final relative parameter error (n/a for the
laws with fixed parameters) and the torque.

Boundary of a law: the longest sampling period ``T`` such that the law tracks (verdict
``tracking``) at this period and at every shorter period of the sweep. When that is the
slowest rate swept the sweep found no boundary: the law tracks "at every rate swept". The
verdicts at the rates slower than the boundary are listed beside it; a law that does not track
at the fastest rate has no boundary in the sweep.
"""
from __future__ import annotations

from .engine import RunConfig
from .report import (FIXED_LAWS, StudyReport, doc_text, log_axes, md_table, param_error,
                     run_verdict, score, status)
from ..verdict import VERDICTS

DEFAULT_RATES = (250.0, 500.0, 1000.0, 2000.0, 3000.0, 5000.0, 7500.0, 10000.0, 15000.0,
                 20000.0)


def configs(opts) -> list[RunConfig]:
    """Return the runs of the study."""
    out = []
    for law in opts.laws:
        for sat in (False, True):
            for rate in opts.rates:
                out.append(RunConfig(law, robot=opts.robot, plant=opts.plant, rate=rate,
                                     saturate=sat, duration=opts.duration))
            if opts.continuous:
                out.append(RunConfig(law, robot=opts.robot, rate=1000.0, continuous=True,
                                     saturate=sat, duration=opts.duration))
    return out


def boundary(rows: dict) -> tuple[float | None, list[float]]:
    """``(lowest rate good together with every faster one, good rates below it)``.

    ``rows`` maps rate -> good (True/False/None); the study's "good" is the verdict
    ``tracking``.
    """
    rates = sorted(rows, reverse=True)
    low = None
    for r in rates:
        if rows[r]:
            low = r
        else:
            break
    odd = [r for r in rates if rows[r] and (low is None or r < low)]
    return low, sorted(odd)


def study(opts, runner) -> StudyReport:
    """Run the study through ``runner`` (configs to results) and build its report."""
    cfgs = configs(opts)
    results = runner(cfgs)
    res = {c.key(): r for c, r in zip(cfgs, results)}
    laws = list(opts.laws)
    rates = sorted(opts.rates)

    def get(law, sat, rate=None):
        for c in cfgs:
            if c.law == law and c.saturate == sat and (
                    (rate is None and c.continuous) or (rate is not None and not c.continuous
                                                        and c.rate == rate)):
                return res[c.key()]
        return None

    bound_rows = []
    summary = []
    for law in laws:
        row = [law]
        parts = []
        for sat in (False, True):
            verdicts = {r: _verdict(get(law, sat, r)) for r in rates}
            row.append(boundary_text(verdicts))
            part = ('with' if sat else 'without') + ' saturation: ' + ranges_text(verdicts)
            if opts.continuous:
                ct = get(law, sat)
                row.append(status(ct))
                part += f'; continuous time: {status(ct)}'
            parts.append(part)
        bound_rows.append(row)
        summary.append(f'- `{law}`: ' + '; '.join(parts) + '.')
    header = ['law', 'no saturation: tracks for'] + (['continuous'] if opts.continuous else []) \
        + ['saturation: tracks for'] + (['continuous'] if opts.continuous else [])

    detail = []
    for law in laws:
        for sat in (False, True):
            for rate in rates + ([None] if opts.continuous else []):
                r = get(law, sat, rate)
                m = r.get('metrics', {})
                detail.append([law, 'yes' if sat else 'no',
                               'continuous' if rate is None else f'{rate:g}', status(r),
                               score(m), param_error(law, m.get('theta_tilde_rel_final')),
                               m.get('tau_applied_rms_norm'), m.get('tau_peak_norm'),
                               m.get('tau_sat_time_s')])
    sections = [
        ('Boundary per law', md_table(header, bound_rows)
         + '\nA law "tracks" at a rate when its run ends with the verdict `tracking`: q, q_dot, '
           'tau and theta_hat stay finite and |q_tilde_j| < pi rad for the whole run (runs '
           'stop at the first failure; "diverged at t" gives that time), its commanded torque '
           'does not chatter and is not at a limit for long. A run that is bounded only because '
           'its torque sits at a limit, or that chatters between the limits, is `saturated` or '
           '`chattering`, not stable. The table below gives, for every run, the time with a '
           'commanded torque at or beyond a limit.'),
        ('Every run', md_table(['law', 'saturation', 'rate (Hz)', 'verdict',
                                'tracking RMS after 2 s, max joint (deg)',
                                'rel. parameter error at the end', 'applied RMS torque / limit',
                                'commanded peak / limit', 'time saturated (s)'], detail)
         + f'\nThe parameter error is n/a for the laws with fixed parameters '
           f"({', '.join(f'`{x}`' for x in FIXED_LAWS)}): they do not estimate theta."),
    ]
    intro = (f'Each law at {len(rates)} sampling rates ({rates[0]:g} Hz to {rates[-1]:g} Hz)'
             + (' and in continuous time' if opts.continuous else '')
             + f', without and with saturation at the effort limits; robot `{opts.robot}`, '
             f'plant `{opts.plant}`, {opts.duration:g} s per run, default gains.\n\n'
             + doc_text(__doc__))
    figures = [
        ('stability.png', 'Verdict per law and sampling rate (green circle: tracking; orange '
                          'square: saturated; purple triangle: chattering; red X: diverged, '
                          'labelled with the time of divergence in s)',
         lambda p: _fig_stability(p, laws, rates, get, opts.continuous)),
        ('tracking_vs_rate.png', 'Tracking error and parameter error against the sampling '
                                 'rate (runs that did not diverge; hollow markers: chattering '
                                 'or saturated; no parameter error for the fixed-parameter '
                                 'laws)',
         lambda p: _fig_metrics(p, laws, rates, get)),
    ]
    return StudyReport('Sampling-rate study', intro, results, sections, figures,
                       summary='\n'.join(summary))


def _verdict(r) -> str:
    return '-' if r is None else run_verdict(r)


def boundary_text(verdicts: dict) -> str:
    """Return the boundary cell of one law: ``verdicts`` maps rate (Hz) -> verdict."""
    low, _ = boundary({r: v == 'tracking' for r, v in verdicts.items()})
    slowest = min(verdicts)
    if low is None:
        return 'none in the sweep: ' + ranges_text(verdicts)
    if low == slowest:
        return f'at every rate swept ({slowest:g} Hz and faster, T <= {1e3 / slowest:.3g} ms)'
    below = {r: v for r, v in verdicts.items() if r < low}
    return (f'T <= {1e3 / low:.3g} ms ({low:g} Hz and faster); slower: '
            + ranges_text(below, whole=False))


def ranges_text(verdicts: dict, whole: bool = True) -> str:
    """Describe ``verdicts`` (rate -> verdict) as runs of equal verdicts over increasing rates.

    ``{250: 'diverged', 500: 'diverged', 1000: 'tracking'}`` -> ``'diverged at 250-500 Hz,
    tracking at 1000 Hz'``; one verdict everywhere (``whole``: ``verdicts`` is the whole sweep)
    -> ``'tracking at every rate swept'``.
    """
    rates = sorted(verdicts)
    if whole and len({verdicts[r] for r in rates}) == 1:
        return f'{verdicts[rates[0]]} at every rate swept'
    groups = []
    for r in rates:
        if groups and groups[-1][0] == verdicts[r]:
            groups[-1][2] = r
        else:
            groups.append([verdicts[r], r, r])
    return ', '.join(f'{v} at {a:g} Hz' if a == b else f'{v} at {a:g}-{b:g} Hz'
                     for v, a, b in groups)


#: How each verdict is drawn in stability.png: (colour, marker).
_STYLE = {'tracking': ('tab:green', 'o'), 'saturated': ('tab:orange', 's'),
          'chattering': ('tab:purple', '^'), 'diverged': ('tab:red', 'X'),
          'error': ('tab:gray', 'D')}


def _fig_stability(path, laws, rates, get, continuous):
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    cols = [f'{r:g}' for r in rates] + (['CT'] if continuous else [])
    fig, axes = plt.subplots(1, 2, figsize=(13, 1.6 + 0.55 * len(laws)), sharey=True)
    drawn = set()
    for ax, sat in zip(axes, (False, True)):
        for i, law in enumerate(laws):
            for j, rate in enumerate(rates + ([None] if continuous else [])):
                r = get(law, sat, rate)
                v = _verdict(r)
                color, marker = _STYLE.get(v, ('tab:gray', 'D'))
                drawn.add(v)
                ax.scatter(j, i, s=160, c=color, marker=marker)
                if v == 'diverged':
                    ax.annotate(f"{r['metrics']['diverged_at_s']:.2g}", (j, i),
                                xytext=(0, -13), textcoords='offset points', ha='center',
                                fontsize=7)
        ax.set_xticks(range(len(cols)), cols, rotation=45)
        ax.set_yticks(range(len(laws)), laws)
        ax.set_ylim(len(laws) - 0.5, -0.7)
        ax.set_xlabel('controller rate (Hz)' + ('; CT = continuous time' if continuous else ''))
        ax.set_title('with saturation at the effort limits' if sat else 'without saturation')
        ax.grid(alpha=0.3)
    handles = [Line2D([], [], linestyle='', color=_STYLE[v][0], marker=_STYLE[v][1],
                      markersize=9, label=v + (' (label: time, s)' if v == 'diverged' else ''))
               for v in ('error',) + VERDICTS[::-1] if v in drawn]
    fig.legend(handles=handles, loc='lower center', ncol=len(handles), fontsize=8,
               frameon=False)
    fig.suptitle('Verdict per law and sampling rate')
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_metrics(path, laws, rates, get):
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True)
    hollow_drawn = False
    for col, sat in enumerate((False, True)):
        for k, law in enumerate(laws):
            color = f'C{k % 10}'
            pts = []
            for rate in rates:
                r = get(law, sat, rate)
                v = _verdict(r)
                if v in ('-', 'error', 'diverged'):
                    continue
                pts.append((rate, score(r['metrics']), r['metrics'].get('theta_tilde_rel_final'),
                            v == 'tracking'))
            for row, idx in ((0, 1), (1, 2)):
                if row == 1 and law in FIXED_LAWS:
                    continue              # no parameter error: not in this panel's legend
                xy = [(p[0], p[idx], p[3]) for p in pts if p[idx] is not None]
                if not xy:
                    continue              # nothing plotted: not in the legend either
                ax = axes[row, col]
                ax.plot([x for x, _, _ in xy], [y for _, y, _ in xy], '-', color=color,
                        label=law)
                full = [(x, y) for x, y, ok in xy if ok]
                empty = [(x, y) for x, y, ok in xy if not ok]
                if full:
                    ax.plot(*zip(*full), 'o', color=color)
                if empty:
                    ax.plot(*zip(*empty), 'o', mfc='none', color=color)
                    hollow_drawn = True
        axes[0, col].set_title('with saturation' if sat else 'without saturation')
        axes[0, col].set_ylabel('RMS q_tilde after 2 s, worst joint (deg)')
        axes[1, col].set_ylabel('||theta_tilde|| / ||theta|| at the end (-)')
        axes[1, col].set_xlabel('controller rate (Hz)')
        for ax in axes[:, col]:
            log_axes(ax, x=True)
            ax.grid(alpha=0.3, which='both')
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                ax.legend(fontsize=8)
    if hollow_drawn:
        fig.legend(handles=[Line2D([], [], linestyle='', marker='o', color='k',
                                   label='tracking'),
                            Line2D([], [], linestyle='', marker='o', mfc='none', color='k',
                                   label='chattering or saturated')],
                   loc='lower center', ncol=2, fontsize=8, frameon=False)
    fig.suptitle('Tracking and parameter error vs sampling rate (runs that did not diverge)')
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
