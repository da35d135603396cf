"""Comparison figures: the paper's Fig. 1 (and more) and theta_hat against theta.

Plain matplotlib with the Agg canvas (``matplotlib.figure.Figure``, no pyplot state), so it
works headless and from any thread. Every function takes a list of
:class:`adaptive_control.run.Run` (one per law) overlaid with one colour per law, and writes a
PNG.

- :func:`fig1` -- for the two-link arm: q_tilde_1, q_tilde_2 (deg), q_tilde_dot_1,
  q_tilde_dot_2 (deg/s), ||theta_tilde|| (log scale, with the radius of the residual set S),
  ||q_tilde|| (deg, log scale), commanded tau_1 and tau_2 with the actuator limits +-tau_max
  drawn dashed, and the applied (saturated) torques. The paper's Fig. 1 has panels (a), (b)
  errors and (c), (d) torques; this figure covers every reading of (a), (b). For any other
  joint count the panels follow the joints (:func:`make_fig1_joints`): q_tilde per joint and
  ||q_tilde||, then the commanded tau per joint and ||theta_tilde||, on a grid of up to four
  columns (seven joints: 4 x 4 panels).
- :func:`theta_hat_panels` -- theta_hat_i(t) per law against the true theta_i, one small
  panel per parameter (3 x 3 for the nine of the two-link arm) up to
  :data:`MAX_PARAM_PANELS` parameters; beyond that one heat map per law of the normalised
  error ``theta_tilde_i / s_i`` (parameters down, time across), which shows at a glance
  which parameters converge and when (:func:`make_theta_hat_panels`).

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

from matplotlib import colors as mcolors

from ..robots.closed_form import PARAM_UNITS
from ..run import Run
from ..verdict import divergence
from .metrics import residual_radius

#: Fixed colour per law, so every figure of a report uses the same one.
LAW_COLOURS = {'arteaga_tang': '#1f77b4', 'yao_tomizuka': '#ff7f0e', 'tomei': '#2ca02c',
               'slotine_li': '#d62728', 'composite': '#9467bd', 'pd_gravity': '#8c564b',
               'computed_torque': '#7f7f7f'}
_CYCLE = ('#e377c2', '#bcbd22', '#17becf', '#393b79', '#637939', '#8c6d31', '#843c39')
#: Readable law names for legends.
LAW_TITLES = {'arteaga_tang': 'Arteaga-Tang (3)', 'yao_tomizuka': 'Yao-Tomizuka (28)',
              'tomei': 'Tomei (30)', 'slotine_li': 'Slotine-Li', 'composite': 'composite',
              'pd_gravity': 'PD + gravity', 'computed_torque': 'computed torque'}
DEG = 180.0 / math.pi
#: Largest parameter count drawn as one panel per parameter; more: heat maps.
MAX_PARAM_PANELS = 16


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
            bad, t_bad = divergence(r.t, r.q, r.q_dot, r.tau, r.theta_hat, r.q_tilde)
            ok = not bad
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
    """Return the run lines of ``ax`` in run order (``_panel`` draws them in reverse)."""
    return list(reversed(ax.lines[:n]))


def _torque_limits(ax, runs: Sequence[Run], j: int, symlog: bool) -> None:
    limits = sorted({float(np.asarray(r.tau_max).ravel()[j]) for r in runs
                     if np.asarray(r.tau_max).size > j})
    limits = [lim for lim in limits if math.isfinite(lim) and lim > 0]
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


def _joint_count(runs: Sequence[Run]) -> int:
    counts = {int(np.asarray(r.q).shape[1]) for r in runs}
    if len(counts) != 1:
        raise ValueError(f'runs with different joint counts {sorted(counts)} cannot share '
                         'a figure')
    return counts.pop()


def _letter(i: int) -> str:
    """Panel letter ``i``: a .. z, then aa, ab, ..."""
    s = ''
    i += 1
    while i:
        i, r = divmod(i - 1, 26)
        s = chr(ord('a') + r) + s
    return s


def _columns(n_slots: int) -> int:
    """Return the number of grid columns for ``n_slots`` panels.

    2 up to 4 slots, 3 up to 6, then 4 (more than 20: about the square root).
    """
    if n_slots <= 4:
        return 2
    if n_slots <= 6:
        return 3
    if n_slots <= 20:
        return 4
    return int(math.ceil(math.sqrt(n_slots)))


def _span(runs: Sequence[Run]) -> tuple[float, float]:
    t0 = min(float(np.nanmin(r.t)) for r in runs if r.t.size)
    t1 = max(float(np.nanmax(r.t)) for r in runs if r.t.size)
    return t0, t1


def _commanded_torque_panel(ax, st: _Styles, runs: Sequence[Run], j: int, title: str) -> None:
    cmd = [np.asarray(r.tau, dtype=float)[:, j] for r in runs]
    peak = max((float(np.max(np.abs(c[np.isfinite(c)]))) for c in cmd
                if np.isfinite(c).any()), default=0.0)
    lim = max((float(np.asarray(r.tau_max).ravel()[j]) for r in runs
               if np.asarray(r.tau_max).size > j), default=np.inf)
    symlog = peak > 3.0 * lim
    _panel(ax, st, cmd, 'N m' + (' (symlog)' if symlog else ''), title)
    _torque_limits(ax, runs, j, symlog)


def _theta_tilde_panel(ax, st: _Styles, runs: Sequence[Run], radius: float,
                       title: str) -> None:
    _panel(ax, st, [r.theta_tilde_norm for r in runs], '(mixed SI units)', title, log=True)
    ax.axhline(radius, color='k', ls='--', lw=0.8, zorder=30)
    ax.text(0.01, radius, f' S: radius {radius:g}', transform=ax.get_yaxis_transform(),
            va='bottom', fontsize=8, zorder=31, clip_on=True)


def make_fig1(runs: Sequence[Run], *, labels: Sequence[str] | None = None,
              S_radius: float | None = None, transient: float | None = 2.0) -> Figure:
    """Return the paper's Fig. 1 and more, laws overlaid (see the module docstring).

    Two joints, rows: tracking errors; velocity errors; ||theta_tilde|| (log) and ||q_tilde||
    (log); commanded torques; applied torques (after saturation). Any other joint count
    ``n``: :func:`make_fig1_joints`. The commanded-torque axes switch to a symmetric log
    scale (linear inside +-tau_max) when a law asks for more than 3x tau_max, so a law that
    stays within the limits remains readable next to one that does not. The first run is
    drawn on top.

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
        Two joints: axes ``fig.axes[0..9]`` row by row: (a)..(j).
    """
    if runs and _joint_count(runs) != 2:
        return make_fig1_joints(runs, labels=labels, S_radius=S_radius, transient=transient)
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


def make_fig1_joints(runs: Sequence[Run], *, labels: Sequence[str] | None = None,
                     S_radius: float | None = None, transient: float | None = 2.0) -> Figure:
    """Fig. 1 for ``n`` joints: panels that follow the joint count, laws overlaid.

    Two blocks of ``n + 1`` panels on a grid of :func:`_columns` ``(n + 1)`` columns: the
    tracking errors q_tilde_j (deg) of every joint and ||q_tilde|| (deg, log); then the
    commanded torques tau_j (dashed: +-tau_max; symmetric-log axis when a law asks for more
    than 3x the limit) and ||theta_tilde|| (log, dashed: S; right axis: ||theta_tilde|| /
    ||theta|| when all runs share theta). Panel titles carry the joint names. Velocity errors
    and the applied torques are left out here (the time in saturation per joint is in the
    metrics); :func:`make_fig1` draws them for two joints.

    Returns
    -------
    matplotlib.figure.Figure
        Axes ``fig.axes[0 .. n]``: q_tilde_1 .. q_tilde_n, ||q_tilde||; ``fig.axes[n + 1 ..
        2 n + 1]``: tau_1 .. tau_n, ||theta_tilde|| (the unused grid cells are removed).
    """
    st = _Styles(runs, labels)
    n = _joint_count(runs)
    radius = residual_radius() if S_radius is None else float(S_radius)
    names = list(runs[0].joint_names)
    ncol = _columns(n + 1)
    rows = int(math.ceil((n + 1) / ncol))
    fig = Figure(figsize=(4.0 * ncol, 2.7 * 2 * rows + 1.0))
    grid = fig.subplots(2 * rows, ncol, sharex=True, squeeze=False)
    block_a = list(grid[:rows].ravel())
    block_b = list(grid[rows:].ravel())
    qt = [r.q_tilde * DEG for r in runs]
    letter = iter(_letter(i) for i in range(2 * n + 2))
    for j in range(n):
        _panel(block_a[j], st, [x[:, j] for x in qt], 'deg',
               f'({next(letter)}) tracking error $\\tilde q_{{{j + 1}}}$  {names[j]}')
    _panel(block_a[n], st, [np.linalg.norm(x, axis=1) for x in qt], 'deg',
           f'({next(letter)}) tracking error norm $\\|\\tilde q\\|$', log=True)
    for j in range(n):
        _commanded_torque_panel(block_b[j], st, runs, j,
                                f'({next(letter)}) commanded torque $\\tau_{{{j + 1}}}$  '
                                f'{names[j]}')
    ax = block_b[n]
    _theta_tilde_panel(ax, st, runs, radius,
                       f'({next(letter)}) parameter error $\\|\\tilde\\theta\\|$')
    norms = {float(np.linalg.norm(np.asarray(r.theta, dtype=float))) for r in runs}
    if len(norms) == 1 and norms.pop() > 0:
        scale = float(np.linalg.norm(np.asarray(runs[0].theta, dtype=float)))
        sec = ax.secondary_yaxis('right', functions=(lambda x: x / scale,
                                                     lambda x: x * scale))
        sec.set_ylabel('relative to $\\|\\theta\\|$', fontsize=8)
    used = block_a[:n + 1] + block_b[:n + 1]
    for ax in block_a[n + 1:] + block_b[n + 1:]:
        fig.delaxes(ax)
    # x labels on the lowest panel of each column of each block
    for block in (block_a, block_b):
        for c in range(ncol):
            col = [a for k, a in enumerate(block[:n + 1]) if k % ncol == c]
            if col:
                col[-1].set_xlabel('t (s)')
                col[-1].xaxis.set_tick_params(labelbottom=True)
    t0, t1 = _span(runs)
    show_transient = bool(transient) and t0 < transient < t1
    for ax in used:
        if t1 > t0:
            ax.set_xlim(t0, t1)
        if show_transient:
            ax.axvline(transient, color='0.5', ls=':', lw=0.8, zorder=30)
    h = fig.get_figheight()
    fig.legend(_handles(used[0], len(runs)), st.labels, loc='upper center',
               ncol=min(len(runs), 4), fontsize=10, frameon=False,
               bbox_to_anchor=(0.5, 1.0 - 0.02 / h))
    fig.suptitle(f'{n} joints: tracking error, commanded torque and parameter error' +
                 (f' (dotted: end of the {transient:g} s transient)' if show_transient else ''),
                 y=1.0 - 0.38 / h, fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 1.0 - 0.62 / h))
    return fig


def _param_units(run: Run) -> tuple[str, ...]:
    """Return the run's parameter units; unknown: the two-link arm's for 9 parameters, else ''."""
    if run.param_units is not None:
        return tuple(run.param_units)
    p = np.asarray(run.theta_hat).shape[1]
    return tuple(PARAM_UNITS) if p == len(PARAM_UNITS) else ('',) * p


def normalised_error(run: Run, floor: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """``(theta_tilde / s, s)``: each parameter's error relative to its size.

    ``s_i = max(|theta_i|, floor max_k |theta_k|)``: a parameter whose true value is near
    zero (common among base parameters) is measured against ``floor`` (1 %) of the largest
    one instead of against itself.
    """
    theta = np.asarray(run.theta, dtype=float)
    big = float(np.max(np.abs(theta))) if theta.size else 0.0
    s = np.maximum(np.abs(theta), floor * big)
    s = np.where(s > 0, s, 1.0)
    return np.asarray(run.theta_tilde, dtype=float) / s, s


def theta_hat_panels(runs: Sequence[Run], path: str | Path, *,
                     labels: Sequence[str] | None = None) -> Path:
    """Write the figure of :func:`make_theta_hat_panels` to the PNG ``path``; returns it."""
    return _save(make_theta_hat_panels(runs, labels=labels), path)


def _param_count(runs: Sequence[Run]) -> int:
    counts = {int(np.asarray(r.theta_hat).shape[1]) for r in runs}
    if len(counts) != 1:
        raise ValueError(f'runs with different parameter counts {sorted(counts)} cannot share '
                         'a figure')
    return counts.pop()


def make_theta_hat_panels(runs: Sequence[Run], *,
                          labels: Sequence[str] | None = None) -> Figure:
    """theta_hat_i(t) per law against the true theta_i (dashed), one panel per parameter.

    Up to :data:`MAX_PARAM_PANELS` parameters, on a grid of ``ceil(sqrt(p))`` columns (3 x 3
    for nine); more: :func:`make_theta_error_maps`.

    Returns
    -------
    matplotlib.figure.Figure
        Axes ``fig.axes[i]`` for theta_(i+1), row by row.
    """
    p = _param_count(runs) if runs else 0
    if p > MAX_PARAM_PANELS:
        return make_theta_error_maps(runs, labels=labels)
    st = _Styles(runs, labels)
    ncol = int(math.ceil(math.sqrt(p)))
    rows = int(math.ceil(p / ncol))
    fig = Figure(figsize=(13.0 / 3.0 * ncol, 10.0 / 3.0 * rows))
    grid = fig.subplots(rows, ncol, sharex=True, squeeze=False)
    axes = grid.ravel()
    for ax in axes[p:]:
        fig.delaxes(ax)
    t0, t1 = _span(runs)
    units = _param_units(runs[0])
    names = list(runs[0].param_names)
    default_names = names == [f'theta_{i + 1}' for i in range(p)]
    for i, ax in enumerate(axes[:p]):
        truths = sorted({float(np.asarray(r.theta)[i]) for r in runs})
        symbol = (f'$\\hat\\theta_{{{i + 1}}}$; true $\\theta_{{{i + 1}}}$' if default_names
                  else f'$\\hat\\theta_{{{i + 1}}}$ {names[i]}; true')
        _panel(ax, st, [np.asarray(r.theta_hat)[:, i] for r in runs], units[i],
               symbol + ' = ' + ', '.join(f'{v:g}' for v in truths) + f' {units[i]}')
        for value in truths:
            ax.axhline(value, color='k', ls='--', lw=0.9, zorder=30)
        if t1 > t0:
            ax.set_xlim(t0, t1)
        if i + ncol >= p:
            ax.set_xlabel('t (s)')
            ax.xaxis.set_tick_params(labelbottom=True)
    axes = grid
    handles = _handles(axes[0, 0], len(runs))
    fig.legend(handles + [axes[0, 0].lines[len(runs)]], st.labels + ['true value'],
               loc='upper center', ncol=min(len(runs) + 1, 4), fontsize=10, frameon=False,
               bbox_to_anchor=(0.5, 0.995))
    fig.suptitle('Parameter estimates $\\hat\\theta_i$ against the true $\\theta_i$', y=0.955,
                 fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return fig


def make_theta_error_maps(runs: Sequence[Run], *, labels: Sequence[str] | None = None,
                          floor: float = 0.01, max_columns: int = 1500) -> Figure:
    """One heat map per law of the normalised parameter error, for many parameters.

    Row ``i`` of a map is ``theta_tilde_i(t) / s_i`` (:func:`normalised_error`: the error
    relative to the parameter's size), on a diverging symmetric-log colour scale: white
    below 1e-3 (converged), then one shade per decade up to +-1 (red: over-estimated,
    blue: under-estimated; clipped at the parameter's own size), grey: not finite. Decades
    show how far each estimate has converged, where a linear scale would turn white as soon
    as the error is a few per cent. The panel above the maps gives the relative parameter
    error ``||theta_hat - theta|| / ||theta||`` of each law over time (log scale): the one
    number per law that stays readable for many parameters. Consecutive samples are averaged
    into at most ``max_columns`` columns.

    Returns
    -------
    matplotlib.figure.Figure
        Axes ``fig.axes[k]`` the map of run ``k``; then the relative-norm panel (drawn on top),
        then the colour bar.
    """
    st = _Styles(runs, labels)
    p = _param_count(runs)
    names = list(runs[0].param_names)
    t0, t1 = _span(runs)
    height = min(max(2.2, 0.09 * p + 1.0), 7.0)
    rel_height = 3.0
    fig = Figure(figsize=(13, height * len(runs) + rel_height + 1.2))
    grid = fig.add_gridspec(len(runs) + 1, 1, height_ratios=[rel_height] + [height] * len(runs))
    maps = [fig.add_subplot(grid[k + 1, 0]) for k in range(len(runs))]
    for ax in maps[1:]:
        ax.sharex(maps[0])
    top = fig.add_subplot(grid[0, 0], sharex=maps[0])
    axes = maps + [top]          # fig.axes order: the maps, then the relative norm
    cmap = mcolors.LinearSegmentedColormap.from_list(
        'err', ['#2166ac', '#f7f7f7', '#b2182b']).with_extremes(bad='0.6')
    norm = mcolors.SymLogNorm(linthresh=1e-3, linscale=0.3, vmin=-1.0, vmax=1.0, base=10)
    image = None
    for ax, r, label, colour in zip(axes, runs, st.labels, st.colours):
        err, _ = normalised_error(r, floor)
        t = np.asarray(r.t, dtype=float)
        if t.size == 0:
            continue
        # consecutive samples averaged into at most max_columns columns (the last may hold
        # fewer samples); a column with a non-finite sample is not finite
        cols = min(t.size, max_columns)
        edges = np.unique(np.linspace(0, t.size, cols + 1).astype(int))
        with np.errstate(invalid='ignore'):
            data = (np.add.reduceat(err, edges[:-1], axis=0)
                    / np.diff(edges)[:, None]).T
        data = np.ma.masked_invalid(np.clip(data, -1.0, 1.0))
        image = ax.imshow(data, aspect='auto', interpolation='nearest', cmap=cmap, norm=norm,
                          extent=(t[0], t[-1], p + 0.5, 0.5))
        ax.set_ylabel('parameter')
        ax.set_title(f'{label}: $\\tilde\\theta_i / s_i$', fontsize=10, color=colour)
        every = max(1, int(math.ceil(p / 30)))
        ticks = list(range(1, p + 1, every))
        ax.set_yticks(ticks)
        ax.set_yticklabels([names[i - 1] for i in ticks], fontsize=6 if p > 15 else 8)
    rel = []
    for r in runs:
        tn = float(np.linalg.norm(np.asarray(r.theta, dtype=float)))
        rel.append(r.theta_tilde_norm / tn if tn > 0 else np.full(r.t.size, np.nan))
    _panel(axes[-1], st, rel, 'relative (log)',
           'relative parameter error $\\|\\hat\\theta - \\theta\\| / \\|\\theta\\|$',
           log=True)
    for ax in axes:
        if ax is not maps[-1]:
            ax.tick_params(labelbottom=False)
    maps[-1].set_xlabel('t (s)')
    if t1 > t0:
        for ax in axes:
            ax.set_xlim(t0, t1)
    h = fig.get_figheight()
    fig.legend(_handles(axes[-1], len(runs)), st.labels, loc='upper center',
               ncol=min(len(runs), 4), fontsize=10, frameon=False,
               bbox_to_anchor=(0.5, 1.0 - 0.02 / h))
    fig.suptitle(f'Parameter errors, {p} parameters: $\\tilde\\theta_i / s_i$, '
                 f'$s_i = \\max(|\\theta_i|, {floor:g} \\max_k |\\theta_k|)$',
                 y=1.0 - 0.38 / h, fontsize=11)
    fig.tight_layout(rect=(0, 0, 0.89, 1.0 - 0.55 / h))
    if image is not None:
        y0, y1 = maps[-1].get_position().y0, maps[0].get_position().y1
        cax = fig.add_axes((0.905, y0 + 0.1 * (y1 - y0), 0.013, 0.8 * (y1 - y0)))
        bar = fig.colorbar(image, cax=cax)
        bar.set_ticks([-1, -0.1, -0.01, -1e-3, 0, 1e-3, 0.01, 0.1, 1])
        bar.set_ticklabels(['-1', '-0.1', '-0.01', '-0.001', '0', '0.001', '0.01', '0.1',
                            '1'])
        bar.set_label('error / size (symmetric log, clipped at +-1)')
    return fig


__all__ = ['LAW_COLOURS', 'LAW_TITLES', 'MAX_PARAM_PANELS', 'fig1', 'make_fig1',
           'make_fig1_joints', 'make_theta_error_maps', 'make_theta_hat_panels',
           'normalised_error', 'theta_hat_panels']
