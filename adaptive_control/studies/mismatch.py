"""``study mismatch``: the plant is not the controller's model.

Cases (each law at ``rate`` with saturation, default gains; :mod:`.perturb`):

- ``nominal``: the model's own dynamics (the reference);
- ``delay``: the actuator applies the torque of the previous sample (one sample of delay);
- ``friction``: an unmodelled Stribeck hump of 5 % of the effort limits (``--stribeck``),
  ``v_s = 0.05 rad/s``, on top of the modelled viscous and Coulomb friction;
- ``mujoco``: MuJoCo simulating the arm's URDF (an independent engine: its own integrator,
  joint damping and frictionloss for the friction terms).
"""
from __future__ import annotations

from .engine import RunConfig
from .report import StudyReport, doc_text, log_axes, md_table, score, stable, status

CASES = ('nominal', 'delay', 'friction', 'mujoco')


def case_config(opts, law: str, case: str) -> RunConfig:
    """Return the run of ``law`` in ``case``."""
    base = dict(robot=opts.robot, plant=opts.plant, rate=opts.rate, saturate=True,
                duration=opts.duration)
    if case == 'delay':
        base['delay'] = 1
    elif case == 'friction':
        base['stribeck'] = opts.stribeck
    elif case == 'mujoco':
        base['plant'] = 'mujoco'
    return RunConfig(law, **base)


def study(opts, runner) -> StudyReport:
    """Run the study and build its report."""
    cfgs = [case_config(opts, law, case) for law in opts.laws for case in CASES]
    results = runner(cfgs)
    res = dict(zip([(c.law, case) for c, case in zip(cfgs, CASES * len(opts.laws))], results))
    rows = []
    for law in opts.laws:
        for case in CASES:
            r = res[(law, case)]
            m = r.get('metrics', {})
            rows.append([law, case, status(r), score(m) if stable(r) else None,
                         m.get('theta_tilde_rel_final') if stable(r) else None,
                         m.get('tau_applied_rms_norm'), m.get('tau_sat_time_s')])
    sections = [('Results', md_table(['law', 'plant', 'verdict',
                                      'tracking RMS after 2 s, worst joint (deg)',
                                      'rel. parameter error at the end',
                                      'applied RMS torque / limit', 'time saturated (s)'],
                                     rows))]
    intro = (f'Robot `{opts.robot}`, {opts.rate:g} Hz, saturation on, {opts.duration:g} s per '
             'run, default gains. ' + '\n\n' + doc_text(__doc__))
    figures = [('mismatch.png', 'Tracking error per law and plant mismatch (X: diverged)',
                lambda p: _fig(p, opts, res))]
    return StudyReport('Model-mismatch study', intro, results, sections, figures)


def _fig(path, opts, res):
    import matplotlib.pyplot as plt
    import numpy as np

    laws = list(opts.laws)
    width = 0.8 / len(CASES)
    fig, ax = plt.subplots(figsize=(max(8, 1.6 * len(laws)), 5))
    diverged = []
    for i, case in enumerate(CASES):
        x = np.arange(len(laws)) + (i - (len(CASES) - 1) / 2) * width
        vals = [score(res[(law, case)].get('metrics')) if stable(res[(law, case)]) else None
                for law in laws]
        ax.bar(x, [v if v else np.nan for v in vals], width, label=case)
        diverged += [xi for xi, v in zip(x, vals) if v is None]
    ax.set_xticks(range(len(laws)), laws)
    log_axes(ax)
    for xi in diverged:            # (after the scale: these are in axes coordinates)
        ax.plot(xi, 0.97, 'kX', ms=9, transform=ax.get_xaxis_transform())
    ax.set_ylabel('RMS q_tilde after 2 s, worst joint (deg)')
    ax.set_title(f'Model mismatch at {opts.rate:g} Hz with saturation (X at top: diverged)')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis='y', which='both')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
