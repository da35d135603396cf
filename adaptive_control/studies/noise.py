"""``study noise``: seeded measurement noise on ``q`` and ``q_dot``, several levels and seeds.

The law reads ``q + n_q`` and ``q_dot + n_v`` (i.i.d. Gaussian per sample and joint,
:mod:`.perturb`) with ``sigma_v = sqrt(2) * rate * sigma_q`` by default (the noise of a
backward difference of the noisy encoder, unfiltered; ``--velocity-factor`` sets
``sigma_v / sigma_q`` instead). The metrics are of the true states. Each law at ``rate`` with
saturation, ``--seeds`` seeds per level; reported as mean and range over the seeds.
"""
from __future__ import annotations

import math

import numpy as np

from .engine import RunConfig
from .report import StudyReport, doc_text, log_axes, md_table, run_verdict, score, stable

DEFAULT_LEVELS = (0.0, 1e-5, 1e-4, 1e-3)


def velocity_sigma(opts, sigma_q: float) -> float:
    """Return the velocity noise for position noise ``sigma_q``."""
    f = opts.velocity_factor if opts.velocity_factor is not None else math.sqrt(2) * opts.rate
    return f * sigma_q


def configs(opts) -> list[RunConfig]:
    """Return the runs of the study."""
    return [RunConfig(law, robot=opts.robot, plant=opts.plant, rate=opts.rate, saturate=True,
                      duration=opts.duration, sigma_q=s, sigma_q_dot=velocity_sigma(opts, s),
                      seed=seed)
            for law in opts.laws for s in opts.levels
            for seed in (range(opts.seeds) if s > 0 else [0])]


_KEYS = (('score', 'tracking RMS after 2 s, worst joint (deg)'),
         ('theta_tilde_rel_final', 'rel. parameter error at the end'),
         ('tau_applied_rms_norm', 'applied RMS torque / limit'),
         ('tau_1_hf_frac', 'share of tau_1 variance above 50 Hz'))


def _value(r, key):
    if not stable(r):
        return None
    return score(r['metrics']) if key == 'score' else r['metrics'].get(key)


def study(opts, runner) -> StudyReport:
    """Run the study and build its report."""
    cfgs = configs(opts)
    results = runner(cfgs)
    table = {}
    rows = []
    for law in opts.laws:
        for s in opts.levels:
            rs = [r for c, r in zip(cfgs, results) if c.law == law and c.sigma_q == s]
            n_tracking = sum(1 for r in rs if run_verdict(r) == 'tracking')
            n_bounded = sum(1 for r in rs if stable(r))
            cells = [law, f'{s:g}', f'{velocity_sigma(opts, s):.3g}',
                     f'{n_tracking}/{len(rs)}', f'{n_bounded}/{len(rs)}']
            for key, _ in _KEYS:
                vals = [v for v in (_value(r, key) for r in rs) if v is not None]
                table[(law, s, key)] = vals
                cells.append(_mean_range(vals))
            rows.append(cells)
    sections = [('Results (mean [min, max] over seeds; runs that did not diverge)',
                 md_table(['law', 'sigma_q (rad)', 'sigma_q_dot (rad/s)', 'tracking',
                           'did not diverge']
                          + [h for _, h in _KEYS], rows))]
    intro = (f'Robot `{opts.robot}`, plant `{opts.plant}`, {opts.rate:g} Hz, saturation on, '
             f'{opts.duration:g} s per run, {opts.seeds} seeds per non-zero level. '
             + '\n\n' + doc_text(__doc__))
    figures = [('noise.png', 'Tracking error, parameter error and torque against the noise '
                             'level (mean over seeds, bars: min to max)',
                lambda p: _fig(p, opts, table))]
    return StudyReport('Measurement-noise study', intro, results, sections, figures)


def _mean_range(vals) -> str:
    if not vals:
        return '-'
    return f'{np.mean(vals):.3g} [{min(vals):.3g}, {max(vals):.3g}]'


def _fig(path, opts, table):
    import matplotlib.pyplot as plt

    levels = list(opts.levels)
    # the zero level drawn at a tenth of the smallest non-zero one (log axis)
    nz = [s for s in levels if s > 0]
    x0 = min(nz) / 10 if nz else 1e-6
    xs = [s if s > 0 else x0 for s in levels]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for ax, (key, label) in zip(axes, _KEYS[:3]):
        for law in opts.laws:
            m, lo, hi, xx = [], [], [], []
            for s, x in zip(levels, xs):
                vals = table[(law, s, key)]
                if vals:
                    xx.append(x)
                    m.append(np.mean(vals))
                    lo.append(np.mean(vals) - min(vals))
                    hi.append(max(vals) - np.mean(vals))
            ax.errorbar(xx, m, yerr=[lo, hi], fmt='o-', capsize=3, label=law)
        log_axes(ax, x=True)
        ax.set_xlabel(f'position noise sigma_q (rad); leftmost point: none ({x0:g})')
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which='both')
    axes[0].legend(fontsize=8)
    fig.suptitle(f'Measurement noise at {opts.rate:g} Hz with saturation '
                 '(sigma_q_dot = factor x sigma_q, see report)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
