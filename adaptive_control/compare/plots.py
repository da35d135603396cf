"""Comparison figures: the paper's Fig. 1 (and more) and theta_hat against theta.

Plain matplotlib with the Agg canvas (``matplotlib.figure.Figure``, no pyplot state), so it
works headless and from any thread. Every function takes a list of
:class:`adaptive_control.run.Run` (one per law) overlaid with one colour per law, and writes a
PNG.

- :func:`fig1` -- q_tilde_1, q_tilde_2 (deg), q_tilde_dot_1, q_tilde_dot_2 (deg/s),
  ||theta_tilde|| (log scale, with the radius of the residual set S), ||q_tilde|| (deg, log
  scale), commanded tau_1 and tau_2 with the actuator limits +-tau_max drawn dashed, and the
  applied (saturated) torques. The paper's Fig. 1
  has panels (a), (b) errors and (c), (d) torques; this figure covers every reading of (a), (b).
- :func:`theta_hat_panels` -- a 3 x 3 grid, theta_hat_i(t) per law against the true theta_i.

A run that diverges (see :func:`adaptive_control.compare.metrics.compute`'s ``stable``) is
drawn up to where it leaves the scale of the stable runs; the axes keep the stable runs
readable and the legend says "unstable at t s, off scale".
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..model import PARAM_UNITS
from ..run import Run
from .metrics import _stability, residual_radius

#: Fixed colour per law, so every figure of a report uses the same one.
LAW_COLOURS = {'arteaga_tang': '#1f77b4', 'yao_tomizuka': '#ff7f0e', 'tomei': '#2ca02c'}
_CYCLE = ('#d62728', '#9467bd', '#8c564b', '#e377c2', '#7f7f7f', '#bcbd22', '#17becf')
#: Readable law names for legends.
LAW_TITLES = {'arteaga_tang': 'Arteaga-Tang (3)', 'yao_tomizuka': 'Yao-Tomizuka (28)',
              'tomei': 'Tomei (30)'}
DEG = 180.0 / math.pi


def _labels(runs: Sequence[Run], labels: Sequence[str] | None) -> list[str]:
    if labels is not None:
        if len(labels) != len(runs):
            raise ValueError(f'{len(labels)} labels for {len(runs)} runs')
        return [str(x) for x in labels]
    return [str(r.meta.get('label') or LAW_TITLES.get(r.law, r.law)) for r in runs]


def _colours(runs: Sequence[Run]) -> list[str]:
    out, spare, used = [], iter(_CYCLE), set()
    for r in runs:
        c = LAW_COLOURS.get(r.law)
        if c is None or c in used:
            c = next(spare, '#000000')
        used.add(c)
        out.append(c)
    return out


class _Styles:
    """Per-run label, colour and the stable / diverged status used for axis scaling."""

    def __init__(self, runs: Sequence[Run], labels: Sequence[str] | None):
        if not runs:
            raise ValueError('no runs to plot')
        self.runs = list(runs)
        self.colours = _colours(runs)
        self.t_bad: list[float | None] = []
        self.labels = []
        for r, label in zip(runs, _labels(runs, labels)):
            ok, t_bad = _stability(r, math.pi)
            self.t_bad.append(None if ok else (t_bad if t_bad is not None else -math.inf))
            self.labels.append(label if ok else f'{label} (unstable at {t_bad:.3g} s)')

    def clip(self, ax, series: Sequence[np.ndarray], log: bool = False) -> None:
        """Fit the y axis to the bounded runs if a diverged run would crush them.

        The scale is set by the stable runs, plus the values of a diverged run before it
        became unstable that lie within 3x that scale (with no stable run: everything before
        each run's divergence). A log axis also gets a floor 1e-7 below its top (zero
        crossings of the data would otherwise stretch it to 1e-16).
        """
        finite = [np.asarray(s, dtype=float) for s in series]
        finite = [s[np.isfinite(s)] for s in finite]
        stable = [s for s, t_bad in zip(finite, self.t_bad) if t_bad is None and s.size]
        ref = max((float(np.max(np.abs(s))) for s in stable), default=None)
        good = list(stable)
        for r, s, t_bad in zip(self.runs, series, self.t_bad):
            if t_bad is None:
                continue
            s = np.asarray(s, dtype=float)
            keep = np.isfinite(s) & (np.asarray(r.t) < t_bad)
            if ref is not None:
                keep &= np.abs(np.where(np.isfinite(s), s, 0.0)) <= 3.0 * ref
            good.append(s[keep])
        good = [g for g in good if g.size]
        every = [e for e in finite if e.size]
        if not good:
            return
        lo = min(float(g.min()) for g in good)
        hi = max(float(g.max()) for g in good)
        top = max(abs(lo), abs(hi))
        worst = max(float(np.max(np.abs(e))) for e in every)
        clipped = top > 0 and worst > 3.0 * top
        if log:
            pos = [np.abs(g)[np.abs(g) > 0] for g in good]
            pos = [p for p in pos if p.size]
            if not pos:
                return
            top_log = 1.5 * (top if clipped else worst)
            low = max(min(float(p.min()) for p in pos) / 1.5, top_log * 1e-7)
            ax.set_ylim(low, top_log)
        elif clipped:
            span = max(hi - lo, 1e-12 * top, 1e-300)
            ax.set_ylim(lo - 0.08 * span, hi + 0.08 * span)
        if clipped:
            ax.text(0.99, 0.02, 'diverged run off scale', transform=ax.transAxes,
                    ha='right', va='bottom', fontsize=7, color='0.3')


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def _panel(ax, styles: _Styles, series: Sequence[np.ndarray], ylabel: str, title: str,
           log: bool = False) -> None:
    # Reverse order with rising zorder: the first run (the paper's law in a report) is drawn
    # on top, so a smooth trace stays visible over a chattering one.
    items = list(zip(styles.runs, series, styles.colours))
    for z, (r, s, c) in reversed(list(enumerate(items))):
        y = np.where(np.abs(s) > 0, s, np.nan) if log else s
        ax.plot(r.t, y, color=c, lw=0.8, zorder=10 + len(items) - z)
    if log:
        ax.set_yscale('log')
    styles.clip(ax, series, log)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, lw=0.3, alpha=0.6, which='major')


def _handles(ax, n: int) -> list:
    """The run lines of ``ax`` in run order (``_panel`` draws them in reverse)."""
    return list(reversed(ax.lines[:n]))


def _torque_limits(ax, runs: Sequence[Run], j: int, symlog: bool) -> None:
    limits = sorted({float(np.asarray(r.tau_max).ravel()[j]) for r in runs
                     if np.asarray(r.tau_max).size > j})
    if not limits:
        return
    for lim in limits:
        for sign in (1, -1):
            ax.axhline(sign * lim, color='k', ls='--', lw=0.8, zorder=30)
    ax.text(0.99, max(limits), f'$\\pm\\tau_{{max}}$ = {max(limits):g} N m ',
            transform=ax.get_yaxis_transform(), ha='right', va='bottom', fontsize=8,
            zorder=31, clip_on=True)
    if symlog:
        ax.set_yscale('symlog', linthresh=max(limits), linscale=1.5)
    else:
        lo, hi = ax.get_ylim()
        top = 1.15 * max(limits)
        ax.set_ylim(min(lo, -top), max(hi, top))


def fig1(runs: Sequence[Run], path: str | Path, *, labels: Sequence[str] | None = None,
         S_radius: float | None = None, transient: float | None = 2.0) -> Path:
    """Write the figure of :func:`make_fig1` to the PNG ``path``; returns ``path``."""
    return _save(make_fig1(runs, labels=labels, S_radius=S_radius, transient=transient), path)


def make_fig1(runs: Sequence[Run], *, labels: Sequence[str] | None = None,
              S_radius: float | None = None, transient: float | None = 2.0) -> Figure:
    """The paper's Fig. 1 and more, laws overlaid (see the module docstring).

    Rows: tracking errors; velocity errors; ||theta_tilde|| (log) and ||q_tilde|| (log);
    commanded torques; applied torques (after saturation). The commanded-torque axes switch
    to a symmetric log scale (linear inside +-tau_max) when a law asks for more than 3x
    tau_max, so a law that stays within the limits remains readable next to one that does
    not. The first run is drawn on top.

    Parameters
    ----------
    runs : sequence of Run
        One run per law (any number >= 1).
    labels : sequence of str, optional
        Legend entries (default: ``meta['label']`` or the law's name).
    S_radius : float, optional
        Radius of the residual set S drawn on the ||theta_tilde|| panel (default: the paper's
        0.008 from :func:`residual_radius`).
    transient : float or None
        End of the transient window, marked with a dotted vertical line (None: no line).

    Returns
    -------
    matplotlib.figure.Figure
        Axes ``fig.axes[0..9]`` row by row: (a)..(j).
    """
    st = _Styles(runs, labels)
    radius = residual_radius() if S_radius is None else float(S_radius)
    fig = Figure(figsize=(12, 16))
    axes = fig.subplots(5, 2, sharex=True)
    qt = [r.q_tilde * DEG for r in runs]
    qtd = [r.q_tilde_dot * DEG for r in runs]
    for j in range(2):
        _panel(axes[0, j], st, [x[:, j] for x in qt], 'deg',
               f'({"ab"[j]}) tracking error $\\tilde q_{j + 1}$')
        _panel(axes[1, j], st, [x[:, j] for x in qtd], 'deg/s',
               f'({"cd"[j]}) velocity error $\\dot{{\\tilde q}}_{j + 1}$')
    ax = axes[2, 0]
    _panel(ax, st, [r.theta_tilde_norm for r in runs], '(mixed SI units)',
           '(e) parameter error $\\|\\tilde\\theta\\|$', log=True)
    ax.axhline(radius, color='k', ls='--', lw=0.8, zorder=30)
    ax.text(0.01, radius, f' S: radius {radius:g}', transform=ax.get_yaxis_transform(),
            va='bottom', fontsize=8, zorder=31, clip_on=True)
    _panel(axes[2, 1], st, [np.linalg.norm(x, axis=1) for x in qt], 'deg',
           '(f) tracking error norm $\\|\\tilde q\\|$', log=True)
    for j in range(2):
        cmd = [np.asarray(r.tau, dtype=float)[:, j] for r in runs]
        peak = max((float(np.max(np.abs(c[np.isfinite(c)]))) for c in cmd
                    if np.isfinite(c).any()), default=0.0)
        lim = max((float(np.asarray(r.tau_max).ravel()[j]) for r in runs), default=np.inf)
        symlog = peak > 3.0 * lim
        _panel(axes[3, j], st, cmd, 'N m' + (' (symlog)' if symlog else ''),
               f'({"gh"[j]}) commanded torque $\\tau_{j + 1}$')
        _torque_limits(axes[3, j], runs, j, symlog)
        _panel(axes[4, j], st, [np.asarray(r.tau_applied, dtype=float)[:, j] for r in runs],
               'N m', f'({"ij"[j]}) applied torque $\\tau_{j + 1}$ (after saturation)')
        _torque_limits(axes[4, j], runs, j, False)
        axes[4, j].set_xlabel('t (s)')
    t0 = min(float(np.nanmin(r.t)) for r in runs if r.t.size)
    t1 = max(float(np.nanmax(r.t)) for r in runs if r.t.size)
    show_transient = bool(transient) and t0 < transient < t1
    for ax in axes.ravel():
        if t1 > t0:
            ax.set_xlim(t0, t1)
        if show_transient:
            ax.axvline(transient, color='0.5', ls=':', lw=0.8, zorder=30)
    fig.legend(_handles(axes[0, 0], len(runs)), st.labels, loc='upper center',
               ncol=min(len(runs), 4), fontsize=10, frameon=False, bbox_to_anchor=(0.5, 0.995))
    fig.suptitle('Tracking error, parameter error and torque' +
                 (f' (dotted: end of the {transient:g} s transient)' if show_transient else ''),
                 y=0.972, fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return fig


def theta_hat_panels(runs: Sequence[Run], path: str | Path, *,
                     labels: Sequence[str] | None = None) -> Path:
    """Write the figure of :func:`make_theta_hat_panels` to the PNG ``path``; returns it."""
    return _save(make_theta_hat_panels(runs, labels=labels), path)


def make_theta_hat_panels(runs: Sequence[Run], *,
                          labels: Sequence[str] | None = None) -> Figure:
    """theta_hat_i(t) per law against the true theta_i (dashed), one panel per parameter.

    Returns
    -------
    matplotlib.figure.Figure
        Axes ``fig.axes[i]`` for theta_(i+1), row by row.
    """
    st = _Styles(runs, labels)
    fig = Figure(figsize=(13, 10))
    axes = fig.subplots(3, 3, sharex=True)
    t0 = min(float(np.nanmin(r.t)) for r in runs if r.t.size)
    t1 = max(float(np.nanmax(r.t)) for r in runs if r.t.size)
    for i, ax in enumerate(axes.ravel()):
        truths = sorted({float(np.asarray(r.theta)[i]) for r in runs})
        _panel(ax, st, [np.asarray(r.theta_hat)[:, i] for r in runs], PARAM_UNITS[i],
               f'$\\hat\\theta_{{{i + 1}}}$; true $\\theta_{{{i + 1}}}$ = '
               + ', '.join(f'{v:g}' for v in truths) + f' {PARAM_UNITS[i]}')
        for value in truths:
            ax.axhline(value, color='k', ls='--', lw=0.9, zorder=30)
        if t1 > t0:
            ax.set_xlim(t0, t1)
        if i >= 6:
            ax.set_xlabel('t (s)')
    handles = _handles(axes[0, 0], len(runs))
    fig.legend(handles + [axes[0, 0].lines[len(runs)]], st.labels + ['true value'],
               loc='upper center', ncol=min(len(runs) + 1, 4), fontsize=10, frameon=False,
               bbox_to_anchor=(0.5, 0.995))
    fig.suptitle('Parameter estimates $\\hat\\theta_i$ against the true $\\theta_i$', y=0.955,
                 fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return fig


__all__ = ['LAW_COLOURS', 'LAW_TITLES', 'fig1', 'make_fig1', 'make_theta_hat_panels',
           'theta_hat_panels']
