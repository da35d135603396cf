"""``study rate``: each law at sampling rates from 250 Hz to 20 kHz and in continuous time.

Every law x rate x {no saturation, saturation at the effort limits} (and x continuous time,
the paper's simulation, unless ``--no-continuous``), ``duration`` seconds each from the default
gains. Reported: stable or not and the time of divergence, the tracking score (max over joints
of the RMS of ``q_tilde`` after 2 s), the final relative parameter error and the applied torque.

Stability boundary of a law: the longest sampling period ``T`` such that the law is stable at
this period and at every shorter period of the sweep ("stable at T and faster"); a law that is
unstable at the fastest rate has none. A period that is stable although a shorter one is not
is listed as such (non-monotonic).
"""
from __future__ import annotations

from .engine import RunConfig
from .report import StudyReport, doc_text, fmt, log_axes, md_table, score, stable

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
    """``(lowest rate stable together with every faster one, rates stable below it)``.

    ``rows`` maps rate -> stable (True/False/None).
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
    for law in laws:
        row = [law]
        for sat in (False, True):
            low, odd = boundary({r: stable(get(law, sat, r)) for r in rates})
            cell = (f'T <= {1e3 / low:.3g} ms ({low:g} Hz and faster)' if low is not None
                    else 'none in the sweep')
            if odd:
                cell += '; also stable at ' + ', '.join(f'{r:g}' for r in odd) + ' Hz'
            row.append(cell)
            if opts.continuous:
                ct = get(law, sat)
                row.append(_status(ct))
        bound_rows.append(row)
    header = ['law', 'no saturation: stable for'] + (['continuous'] if opts.continuous else []) \
        + ['saturation: stable for'] + (['continuous'] if opts.continuous else [])

    detail = []
    for law in laws:
        for sat in (False, True):
            for rate in rates + ([None] if opts.continuous else []):
                r = get(law, sat, rate)
                m = r.get('metrics', {})
                detail.append([law, 'yes' if sat else 'no',
                               'continuous' if rate is None else f'{rate:g}', _status(r),
                               score(m), m.get('theta_tilde_rel_final'),
                               m.get('tau_applied_rms_norm'), m.get('tau_peak_norm'),
                               m.get('tau_sat_time_s')])
    sections = [
        ('Stability boundary per law', md_table(header, bound_rows)
         + '\nA law is "stable" at a rate when q, q_dot, tau and theta_hat stay finite and '
           '|q_tilde_j| < pi rad for the whole run (runs stop at the first failure; '
           '"diverged at t" gives that time). With saturation "stable" only means bounded: '
           'the table below gives the time each law spends with a commanded torque at or '
           'beyond a limit (chattering between the limits counts as stable).'),
        ('Every run', md_table(['law', 'saturation', 'rate (Hz)', 'result',
                                'tracking RMS after 2 s, max joint (deg)',
                                'rel. parameter error at the end', 'applied RMS torque / limit',
                                'commanded peak / limit', 'time saturated (s)'], detail)),
    ]
    intro = (f'Each law at {len(rates)} sampling rates ({rates[0]:g} Hz to {rates[-1]:g} Hz)'
             + (' and in continuous time' if opts.continuous else '')
             + f', without and with saturation at the effort limits; robot `{opts.robot}`, '
             f'plant `{opts.plant}`, {opts.duration:g} s per run, default gains.\n\n'
             + doc_text(__doc__))
    figures = [
        ('stability.png', 'Stability per law and sampling rate (green: stable; red: diverged, '
                          'labelled with the time of divergence)',
         lambda p: _fig_stability(p, laws, rates, get, opts.continuous)),
        ('tracking_vs_rate.png', 'Tracking error and parameter error against the sampling '
                                 'rate (stable runs only)',
         lambda p: _fig_metrics(p, laws, rates, get)),
    ]
    return StudyReport('Sampling-rate study', intro, results, sections, figures)


def _status(r) -> str:
    if r is None:
        return '-'
    if 'error' in r:
        return 'error'
    d = r['metrics'].get('diverged_at_s')
    return 'stable' if d is None else f'diverged at {fmt(d)} s'


def _fig_stability(path, laws, rates, get, continuous):
    import matplotlib.pyplot as plt

    cols = [f'{r:g}' for r in rates] + (['CT'] if continuous else [])
    fig, axes = plt.subplots(1, 2, figsize=(13, 1.2 + 0.55 * len(laws)), sharey=True)
    for ax, sat in zip(axes, (False, True)):
        for i, law in enumerate(laws):
            for j, rate in enumerate(rates + ([None] if continuous else [])):
                r = get(law, sat, rate)
                s = stable(r)
                color = 'tab:green' if s else ('tab:red' if s is False else 'tab:gray')
                ax.scatter(j, i, s=160, c=color, marker='o' if s else 'X')
                if s is False:
                    ax.annotate(f"{r['metrics']['diverged_at_s']:.2g}", (j, i),
                                xytext=(0, -13), textcoords='offset points', ha='center',
                                fontsize=7)
        ax.set_xticks(range(len(cols)), cols, rotation=45)
        ax.set_yticks(range(len(laws)), laws)
        ax.set_ylim(len(laws) - 0.5, -0.7)
        ax.set_xlabel('controller rate (Hz); CT = continuous time')
        ax.set_title('with saturation at the effort limits' if sat else 'without saturation')
        ax.grid(alpha=0.3)
    fig.suptitle('Stability vs sampling rate (red X: diverged, label = time of divergence, s)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_metrics(path, laws, rates, get):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True)
    for col, sat in enumerate((False, True)):
        for law in laws:
            xs, ys, zs = [], [], []
            for rate in rates:
                r = get(law, sat, rate)
                if stable(r):
                    xs.append(rate)
                    ys.append(score(r['metrics']))
                    zs.append(r['metrics'].get('theta_tilde_rel_final'))
            axes[0, col].plot(xs, ys, 'o-', label=law)
            axes[1, col].plot(xs, zs, 'o-', label=law)
        axes[0, col].set_title('with saturation' if sat else 'without saturation')
        axes[0, col].set_ylabel('RMS q_tilde after 2 s, worst joint (deg)')
        axes[1, col].set_ylabel('||theta_tilde|| / ||theta|| at the end (-)')
        axes[1, col].set_xlabel('controller rate (Hz)')
        for ax in axes[:, col]:
            log_axes(ax, x=True)
            ax.grid(alpha=0.3, which='both')
        axes[0, col].legend(fontsize=8)
    fig.suptitle('Tracking and parameter error vs sampling rate (stable runs)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
