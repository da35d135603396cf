"""``study gains``: tune laws B and C at 1 kHz under saturation, then compare all at equal torque.

Stage 1: law B (Yao-Tomizuka) over a grid of its robust gains ``(delta, eps)`` (paper eq.
(28)) and law C (Tomei) over ``(k_s, k_y)`` (eq. (30)), every run at ``rate`` (1 kHz) with the
effort limits (150 / 15 N m on the paper's arm). The best setting of a law is the run that
did not diverge with the smallest tracking score (max over joints of the RMS of ``q_tilde``
after 2 s); its verdict (``tracking``, ``chattering`` or ``saturated``) is reported with it.

Stage 2, "at the same torque": every law (B and C at their best setting, the others at their
defaults) runs with its ``K_p`` scaled by each factor of ``--kp-scales``. The torque of a run is
its normalised applied RMS torque ``sqrt(mean_j (rms(tau_applied_j) / tau_max_j)^2)``; the
peak is the same for every law by construction (the actuators saturate at the limits; the
table gives each run's time in saturation). The reference torque is Arteaga-Tang's at scale 1
(the paper's gains). A law is compared at the same torque through its best bounded run whose
torque is within 5 % of the reference; a law none of whose runs comes within 5 % is reported
as not comparable at that torque, with its nearest run. (On the paper's arm the RMS torque is
set by the task, gravity and inertia along the trajectory: every law that tracks without
chattering uses the reference torque within a few per cent at any K_p scale, so the K_p
sweep shows what feedback gain buys at that torque; a law that chatters between the limits
uses several times more and cannot be brought to it by K_p.)
"""
from __future__ import annotations

import math

import numpy as np

from .engine import RunConfig
from .report import (StudyReport, doc_text, fmt, log_axes, md_table, run_verdict, score, stable,
                     status)

B, C, A = 'yao_tomizuka', 'tomei', 'arteaga_tang'
DEFAULT_DELTA = (0.001, 0.003, 0.01, 0.03, 0.1)
DEFAULT_EPS = (10.0, 30.0, 100.0, 250.0, 1000.0, 3000.0, 10000.0)
DEFAULT_K_S = (1.0, 3.0, 5.0, 10.0, 15.0, 30.0)
DEFAULT_K_Y = (0.001, 0.01, 0.03, 0.1, 0.3, 1.0, 15.0)
DEFAULT_KP_SCALES = (0.5, 1.0, 2.0, 4.0)
#: Relative tolerance on the normalised applied RMS torque for "the same torque".
TORQUE_TOL = 0.05


def _cfg(opts, law, **gains):
    return RunConfig(law, robot=opts.robot, plant=opts.plant, rate=opts.rate, saturate=True,
                     duration=opts.duration, gains=tuple(gains.items()))


def sweep_configs(opts) -> list[RunConfig]:
    """Stage 1 runs."""
    out = [_cfg(opts, B, **{'yao_tomizuka.delta': d, 'yao_tomizuka.eps': e})
           for d in opts.delta for e in opts.eps]
    out += [_cfg(opts, C, **{'tomei.k_s': ks, 'tomei.k_y': ky})
            for ks in opts.k_s for ky in opts.k_y]
    return out


def best(cfgs, results, law):
    """Return ``(config, result)`` of the best bounded setting of ``law`` (or ``(None, None)``)."""
    cands = [(score(r.get('metrics')), c, r) for c, r in zip(cfgs, results)
             if c.law == law and stable(r) and score(r.get('metrics')) is not None]
    if not cands:
        return None, None
    s, c, r = min(cands, key=lambda x: x[0])
    return c, r


def at_torque(points, target, tol: float = TORQUE_TOL):
    """Best score among ``[(torque, score, k_p_scale), ...]`` within ``tol`` of ``target``.

    Returns ``(score, k_p_scale, how)``; ``score`` is None when no bounded run's torque is within
    the tolerance (then ``how`` names the nearest torque).
    """
    pts = [p for p in points if p[0] and p[1]]
    if not pts:
        return None, None, 'no bounded run'
    near = [p for p in pts if abs(p[0] / target - 1.0) <= tol]
    if near:
        best_pt = min(near, key=lambda p: p[1])
        return best_pt[1], best_pt[2], f'{len(near)} of {len(pts)} runs within the tolerance'
    closest = min(pts, key=lambda p: abs(math.log(p[0] / target)))
    return None, None, (f'no run within the tolerance: torque {closest[0]:.3g} at best '
                        f'(K_p scale {closest[2]:g}, score {closest[1]:.3g} deg)')


def study(opts, runner) -> StudyReport:
    """Run both stages and build the report."""
    for law in (A, B, C):
        if law not in opts.laws:
            raise ValueError(f'the gains study needs law {law!r} in --laws')
    s_cfgs = sweep_configs(opts)
    s_res = runner(s_cfgs)
    best_gains = {}
    rows = []
    for law in (B, C):
        c, r = best(s_cfgs, s_res, law)
        best_gains[law] = dict(c.gains) if c else {}
        mine = [rr for cc, rr in zip(s_cfgs, s_res) if cc.law == law]
        n_tracking = sum(1 for rr in mine if run_verdict(rr) == 'tracking')
        n_bounded = sum(1 for rr in mine if stable(rr))
        rows.append([law, f'{n_tracking} / {n_bounded} / {len(mine)}',
                     ', '.join(f'{k.split(".")[1]} = {v:g}' for k, v in c.gains) if c else
                     'none bounded', status(r) if r else '-', score(r['metrics']) if r else None,
                     r['metrics'].get('tau_applied_rms_norm') if r else None,
                     r['metrics'].get('tau_sat_time_s') if r else None])
    c_cfgs = []
    for law in opts.laws:
        for k in opts.kp_scales:
            c_cfgs.append(_cfg(opts, law, **best_gains.get(law, {}), K_p_scale=k))
    c_res = runner(c_cfgs)
    ref = next((r for c, r in zip(c_cfgs, c_res) if c.law == A and
                dict(c.gains).get('K_p_scale') == 1.0 and stable(r)), None)
    target = ref['metrics']['tau_applied_rms_norm'] if ref else None
    eq_rows, curves = [], {}
    for law in opts.laws:
        pts = []
        for c, r in zip(c_cfgs, c_res):
            if c.law != law:
                continue
            m = r.get('metrics', {})
            eq_rows.append([law, dict(c.gains)['K_p_scale'], status(r), score(m),
                            m.get('tau_applied_rms_norm'), m.get('tau_applied_peak_norm'),
                            m.get('tau_peak_norm'), m.get('tau_sat_time_s'),
                            m.get('theta_tilde_rel_final')])
            if stable(r):
                pts.append((m.get('tau_applied_rms_norm'), score(m), dict(c.gains)['K_p_scale']))
        curves[law] = pts
    summary = []
    for law in opts.laws:
        v, k, how = at_torque(curves[law], target) if target else (None, None, 'no reference')
        summary.append([law, v, k, how])
    sections = [
        ('Stage 1: best robust gains at '
         f'{opts.rate:g} Hz with saturation',
         md_table(['law', 'settings tracking / bounded / all', 'best setting', 'its verdict',
                   'tracking score (deg)',
                   'applied RMS torque / limit', 'time saturated (s)'], rows)),
        ('Stage 2: all laws at the same torque',
         f'Reference torque: Arteaga-Tang at the paper\'s gains, normalised applied RMS torque '
         f'{fmt(target)}. Peak torque: the effort limits for every law (saturation).\n\n'
         + md_table(['law', f'best tracking score within {TORQUE_TOL:.0%} of the '
                    'reference torque (deg)', 'K_p scale', 'runs'], summary)
         + '\n' + md_table(['law', 'K_p scale', 'verdict', 'tracking score (deg)',
                            'applied RMS / limit', 'applied peak / limit',
                            'commanded peak / limit', 'time saturated (s)',
                            'rel. parameter error at the end'], eq_rows)),
    ]
    intro = (f'Robot `{opts.robot}`, plant `{opts.plant}`, {opts.rate:g} Hz, saturation on, '
             f'{opts.duration:g} s per run. Tracking score = max over joints of the RMS of '
             'q_tilde after 2 s (deg). ' + '\n\n' + doc_text(__doc__))
    figures = [
        ('gains_sweep.png', 'Tracking score over the robust-gain grids of laws B and C '
                            '(grey X: diverged)',
         lambda p: _fig_grid(p, s_cfgs, s_res, opts)),
        ('equal_torque.png', 'Tracking score against applied RMS torque over the K_p sweep; '
                             'dashed: the reference torque',
         lambda p: _fig_curves(p, curves, target)),
    ]
    return StudyReport('Gain tuning and equal-torque comparison', intro, s_res + c_res,
                       sections, figures)


def _fig_grid(path, cfgs, results, opts):
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    specs = ((B, 'yao_tomizuka.delta', 'yao_tomizuka.eps', opts.delta, opts.eps,
              'delta (-)', 'eps (-)'),
             (C, 'tomei.k_s', 'tomei.k_y', opts.k_s, opts.k_y, 'k_s (N m s/rad)', 'k_y (-)'))
    for ax, (law, kx, ky, xs, ys, lx, ly) in zip(axes, specs):
        grid = np.full((len(ys), len(xs)), np.nan)
        for c, r in zip(cfgs, results):
            if c.law != law:
                continue
            g = dict(c.gains)
            i, j = list(ys).index(g[ky]), list(xs).index(g[kx])
            sc = score(r.get('metrics')) if stable(r) else None
            if sc is None:
                ax.plot(j, i, 'X', color='0.4', ms=12)
            else:
                grid[i, j] = sc
        finite = grid[np.isfinite(grid)]
        if finite.size:
            im = ax.imshow(grid, origin='lower', cmap='viridis',
                           norm=LogNorm(finite.min(), max(finite.max(), finite.min() * 1.01)))
            fig.colorbar(im, ax=ax, label='RMS q_tilde after 2 s, worst joint (deg)')
            for i in range(len(ys)):
                for j in range(len(xs)):
                    if np.isfinite(grid[i, j]):
                        ax.text(j, i, f'{grid[i, j]:.2g}', ha='center', va='center',
                                fontsize=7, color='w')
        ax.set_xticks(range(len(xs)), [f'{x:g}' for x in xs])
        ax.set_yticks(range(len(ys)), [f'{y:g}' for y in ys])
        ax.set_xlim(-0.5, len(xs) - 0.5)
        ax.set_ylim(-0.5, len(ys) - 0.5)
        ax.set_xlabel(lx)
        ax.set_ylabel(ly)
        ax.set_title(f'{law}: {opts.rate:g} Hz, saturation on')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_curves(path, curves, target):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for law, pts in curves.items():
        pts = sorted(p for p in pts if p[0] and p[1])
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], 'o-', label=law)
    if target:
        ax.axvline(target, ls='--', color='k', label='reference torque (Arteaga-Tang, paper)')
    log_axes(ax, x=True)
    ax.set_xlabel('applied RMS torque, normalised by the limits (-)')
    ax.set_ylabel('RMS q_tilde after 2 s, worst joint (deg)')
    ax.set_title('Tracking vs torque over a K_p sweep (best robust gains for B and C)')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
