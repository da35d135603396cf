"""``study payload``: a point mass on the last link from ``t = 5 s``; re-identification per law.

On the paper's two-link arm (closed form) the payload is a change of the true parameters
(:func:`~.perturb.payload_theta`: ``--mass`` kg at ``--r`` m from joint 2, default 1 kg at
0.1 m: +9 % t1, +54 % t2, +10 % t3, +11 % t4, +54 % t5). Every law at ``rate`` with
saturation, ``duration`` (default 15) s. Re-identification (:func:`~.engine.reidentification`):

- parameters: time after the change until ``||theta_hat - theta_new|| / ||theta_new||`` is
  at most 0.2, and 0.05, and stays so to the end of the run;
- tracking: time after the change until every ``|q_tilde_j|`` is back within twice its
  maximum over the second before the change (at least 0.01 deg) and stays so (0: it never
  left that band).

Non-adaptive laws keep their parameters: ``pd_gravity`` the nominal ones, ``computed_torque``
the true parameters *before* the change (the oracle does not see the payload).
"""
from __future__ import annotations

from .engine import REID_THETA_TOL, REID_THETA_TOL_LOOSE, RunConfig
from .perturb import payload_theta
from .report import StudyReport, doc_text, fmt, log_axes, md_table, status


def configs(opts) -> list[RunConfig]:
    """Return the runs of the study."""
    return [RunConfig(law, robot=opts.robot, plant=opts.plant, rate=opts.rate, saturate=True,
                      duration=opts.duration, payload_mass=opts.mass, payload_r=opts.r,
                      payload_time=opts.payload_time)
            for law in opts.laws]


def study(opts, runner) -> StudyReport:
    """Run the study and build its report."""
    if opts.robot != 'reyes_kelly' or opts.plant != 'builtin':
        raise ValueError('the payload study needs the closed-form two-link arm '
                         '(--robot reyes_kelly --plant builtin): only it can change its '
                         'parameters during a run')
    if not opts.duration > opts.payload_time:
        raise ValueError(f'--duration ({opts.duration:g} s) must exceed the payload time '
                         f'({opts.payload_time:g} s)')
    cfgs = configs(opts)
    results = runner(cfgs)
    rows = []
    for c, r in zip(cfgs, results):
        m = r.get('metrics', {})
        rows.append([c.law, status(r), m.get('theta_rel_before'), m.get('reid_theta_loose_s'),
                     m.get('reid_theta_s'),
                     m.get('theta_rel_end'), m.get('reid_track_s')])
    from ..simulate import load_setup
    theta0 = load_setup(None, 'reyes_kelly')[1]['model.theta']
    theta1 = payload_theta(theta0, opts.mass, opts.r)
    change = ', '.join(f't{i + 1}: {a:.4g} -> {b:.4g}' for i, (a, b) in
                       enumerate(zip(theta0, theta1)) if a != b)
    sections = [('Re-identification', md_table(
        ['law', 'verdict', 'rel. parameter error just before (old theta)',
         f'time to within {REID_THETA_TOL_LOOSE:g} of theta_new (s)',
         f'time to within {REID_THETA_TOL:g} (s)',
         'rel. parameter error at the end (new theta)', 'tracking recovery time (s)'], rows)
        + '\n"-" in a time column: not reached (and kept) by the end of the run.')]
    intro = (f'Payload {opts.mass:g} kg at {opts.r:g} m on link 2 from t = '
             f'{opts.payload_time:g} s ({change}); {opts.rate:g} Hz, saturation on, '
             f'{opts.duration:g} s per run. ' + '\n\n' + doc_text(__doc__))
    figures = [('payload.png', 'Relative parameter error (against the true parameters of the '
                               'moment) and tracking error around the payload change',
                lambda p: _fig(p, opts, cfgs, results))]
    return StudyReport('Payload-change study', intro, results, sections, figures)


def _fig(path, opts, cfgs, results):
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, 1, figsize=(10, 8), sharex=True)
    for c, r in zip(cfgs, results):
        if 'series' not in r:
            continue
        s = r['series']
        t = np.array(s['t'], dtype=float)
        rel = np.array([np.nan if v is None else v for v in s['theta_rel']], dtype=float)
        qt = np.array([[np.nan if v is None else abs(v) for v in row]
                       for row in s['q_tilde_deg']], dtype=float)
        axes[0].plot(t, rel, label=c.law)
        axes[1].plot(t, np.nanmax(qt, axis=1), label=c.law)
    for ax in axes:
        ax.axvline(opts.payload_time, color='k', ls='--', lw=1)
        log_axes(ax)
        ax.grid(alpha=0.3, which='both')
    axes[0].axhline(REID_THETA_TOL, color='0.5', ls=':', label=f'tolerance {fmt(REID_THETA_TOL)}')
    axes[0].set_ylabel('||theta_hat - theta|| / ||theta|| (-)')
    axes[1].set_ylabel('max_j |q_tilde_j| (deg)')
    axes[1].set_xlabel('time (s); dashed: payload added')
    axes[0].legend(fontsize=8)
    axes[0].set_title(f'Payload {opts.mass:g} kg at t = {opts.payload_time:g} s '
                      f'({opts.rate:g} Hz, saturation on)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
