"""Summary metrics of one closed-loop run.

ROS-free: everything is computed from a :class:`adaptive_control.run.Run`, whether it came
from the reference simulator, a ``.npz`` file or a bag (:mod:`.from_bag`), for any number of
joints ``n`` and parameters ``p``: the per-joint keys exist for ``j = 1 .. n`` (1-based).

:func:`compute` returns one flat dict per run whose values are plain Python ``str``, ``int``,
``float``, ``bool`` or ``None`` (``None`` wherever a value is undefined: a NaN in the data, a
window with no samples, a time after the end of the run), so ``json.dumps(m,
allow_nan=False)`` always works. Key names carry their unit and window::

    q_tilde_1_max_deg_transient   max |q_tilde_1| over [0, transient], degrees
    q_tilde_1_rms_rad_after       RMS of q_tilde_1 over t > transient, radians
    theta_tilde_norm_2s           ||theta_tilde|| at the sample nearest t = 2 s
    theta_tilde_rel_2s            the same divided by ||theta|| (theta_norm)
    t_enter_S_s                   time to enter and stay in the residual set S (SPEC 5)
    tau_1_peak_Nm                 max |tau_1| (commanded); tau_applied_1_peak_Nm (applied)
    tau_1_sat_time_s              time with |tau_1| >= tau_max_1 (commanded)
    tau_sat_time_s                time with any |tau_j| >= tau_max_j (commanded)
    tau_1_tv_Nm                   total variation of the commanded tau_1
    tau_1_hf_frac, tau_1_hf_rms_Nm  high-frequency part of the commanded tau_1

Definitions (also in :data:`METRIC_NOTES`, which the report prints):

- Samples are zero-order-hold values: sample ``k`` holds over ``[t_k, t_{k+1})``; its weight is
  ``dt_k = t_{k+1} - t_k`` (the last sample gets the median period). RMS values and times are
  weighted with ``dt_k``, so they equal the usual sample RMS / count x period for a uniformly
  sampled run and stay right for a non-uniform (continuous-time solver) output grid.
- Transient window: ``0 <= t <= transient``; "after": ``t > transient``.
- Residual set (SPEC 5, after (18)): ``S = {||theta_tilde|| <= (2 eps1 / rho1)
  sqrt(gamma_M / gamma_m)}`` with ``gamma_M, gamma_m`` the largest and smallest adaptation
  gain (0.008 with the paper's values). ``t_enter_S_s`` is the first sample time after which
  every later sample of the run is in S; ``None`` if the run ends outside S.
- Total variation: ``TV = sum_k |tau_{k+1} - tau_k|`` (N m) over the whole run; for
  ``A sin(w t)`` over ``n`` whole periods it is ``4 A n``.
- High-frequency energy: Welch power spectral density of the commanded torque (Hann window,
  1 s segments, mean removed per segment; ``scipy.signal.welch``);
  ``hf_frac = P(f > hf_cutoff) / P(all f)`` is the fraction of the torque's variance above
  ``hf_cutoff`` (default 50 Hz) and ``hf_rms = sqrt(P(f > hf_cutoff))`` the RMS (N m) of that
  part. Needs a uniform grid (a non-uniform one is linearly resampled at the median period)
  and a Nyquist frequency above the cut-off; ``None`` otherwise or if the torque is not finite.
- Controller timing (bags only): ``timing_compute_{p50,p99,max}_us`` of the per-sample
  ``compute_time`` signal, ``timing_deadline_misses`` (compute time above one period) and
  ``timing_diag_*`` from the controller's diagnostics (see :mod:`.from_bag`).
- ``verdict``: ``diverged``, ``chattering``, ``saturated`` or ``tracking``, from
  :func:`adaptive_control.verdict.verdict` (the one definition every metrics file uses; its
  thresholds are documented there), with ``verdict_reasons`` in words and the numbers behind
  it (``tau_j_chatter_frac``: share of the torque's power above ``chatter_cutoff_hz``,
  ``tau_j_sat_frac``: share of time at the effort limit). ``stable`` is ``verdict ==
  'tracking'`` (never true for a run whose torque chatters or sits at a limit);
  ``unstable_at_s`` = ``diverged_at_s`` is the first time q, q_dot, tau or theta_hat is not
  finite or ``|q_tilde| >= q_tilde_bound`` (default pi rad), ``None`` if the run did not
  diverge.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from .. import verdict as verdict_mod
from ..verdict import high_frequency
from ..run import Run

#: Human-readable definition of each family of metrics (printed under the report's table).
METRIC_NOTES = {
    'n_samples, duration_s, rate_hz': 'number of controller samples, t_last - t_first, '
                                      '1 / median sampling period',
    'verdict, verdict_reasons': 'diverged (non-finite or |q_tilde| >= pi rad), chattering (a '
                                'joint puts > 5 % of its torque power above the cut-off, '
                                '50 Hz at 1 kHz), saturated (a joint at its effort limit > '
                                '10 % of the time) or tracking; checked in that order '
                                '(adaptive_control.verdict)',
    'stable, unstable_at_s, diverged_at_s': "verdict == 'tracking'; first time the run "
                                            'diverged (empty: never)',
    'tau_j_chatter_frac, tau_j_sat_frac': 'share of the commanded tau_j power (mean square) '
                                          'above chatter_cutoff_hz; share of time with '
                                          '|tau_j| >= tau_max_j',
    'q_tilde_j_{max,rms}_{deg,rad}_{transient,after}':
        'max |q_tilde_j| and RMS of q_tilde_j (time-weighted, zero-order hold) over '
        '[0, transient] and over t > transient; degrees or radians as named',
    'theta_tilde_norm_Ts': '||theta_hat - theta|| (Euclidean, mixed SI units) at the sample '
                           'nearest t = T s; empty if the run is shorter',
    'theta_norm, theta_tilde_rel_Ts': '||theta|| of the true parameters; '
                                      '||theta_tilde|| / ||theta|| at T s (dimensionless; '
                                      'comparable between arms)',
    'S_radius, t_enter_S_s': 'radius (2 eps1 / rho1) sqrt(gamma_M / gamma_m) of the residual '
                             'set S of SPEC 5 (18); first time after which ||theta_tilde|| '
                             'stays <= radius until the end of the run (empty: never)',
    'tau_j_peak_Nm, tau_applied_j_peak_Nm': 'max |tau_j| commanded by the law, and applied '
                                            'by the plant after saturation',
    'tau_j_sat_time_s': 'time with |commanded tau_j| >= tau_max_j (zero-order hold)',
    'tau_sat_time_s': 'time with at least one joint saturated, |commanded tau_j| >= '
                      'tau_max_j (zero-order hold)',
    'tau_j_tv_Nm': 'total variation sum |tau_j(k+1) - tau_j(k)| of the commanded torque '
                   '(smaller = smoother)',
    'tau_j_hf_frac, tau_j_hf_rms_Nm': 'fraction of the commanded torque variance above the '
                                      'cut-off (Welch PSD, Hann, 1 s segments) and the RMS of '
                                      'that part',
    'timing_compute_*, timing_deadline_misses': 'controller compute time per sample (signal '
                                                '`compute_time` of the internals, state '
                                                'received to torque published): p50 / p99 / '
                                                'max in us; samples above one period',
    'timing_diag_*': "the controller's /diagnostics: counters of the last message; `_worst`: "
                     'largest window p99 / max, `_median`: median window p50 (us); '
                     '`rejected_inputs`: joint states rejected',
}

DEFAULT_TIMES = (1, 2, 5, 10)


def _num(x: Any) -> float | None:
    """Return a finite Python float, or None."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _time_key(T: float) -> str:
    return f'{float(T):g}s'


def residual_radius(eps1: float = 0.01, rho1: float = 2.5,
                    gamma: Sequence[float] = (0.1, 0.1)) -> float:
    """Radius ``(2 eps1 / rho1) sqrt(gamma_M / gamma_m)`` of the residual set S (SPEC 5).

    ``gamma`` holds the adaptation gains (any number of them, e.g. ``(gamma_M, gamma_m)`` or
    all ``gamma_i(0)`` and ``gamma_di``); their largest and smallest value are used.
    """
    g = np.asarray(gamma, dtype=float).ravel()
    if not (math.isfinite(eps1) and eps1 > 0):
        raise ValueError(f'eps1 must be finite and > 0, got {eps1}')
    if not (math.isfinite(rho1) and rho1 > 0):
        raise ValueError(f'rho1 must be finite and > 0, got {rho1}')
    if g.size == 0 or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ValueError(f'gamma must be finite positive gains, got {list(g)}')
    return float(2.0 * eps1 / rho1 * math.sqrt(g.max() / g.min()))


def compute_kwargs_from_params(p: Mapping[str, Any]) -> dict:
    """``eps1``, ``rho1``, ``gamma`` for :func:`compute` from flat controller parameters.

    ``gamma`` collects ``gamma0`` (gamma_i(0)) and ``arteaga_tang.gamma_d`` (gamma_di): by (10)
    every gamma_i(t) lies between them, so their extremes bound gamma_M and gamma_m. Missing
    entries fall back to :func:`compute`'s defaults.
    """
    out: dict = {}
    if 'arteaga_tang.eps1' in p:
        out['eps1'] = float(p['arteaga_tang.eps1'])
    if 'arteaga_tang.rho1' in p:
        out['rho1'] = float(p['arteaga_tang.rho1'])
    # a gain given as one number is used for every parameter (config/arm.yaml)
    gains = [float(v) for key in ('gamma0', 'arteaga_tang.gamma_d')
             for v in np.ravel(np.asarray(p.get(key, []), dtype=float))]
    if gains:
        out['gamma'] = tuple(gains)
    return out


def _hold_weights(t: np.ndarray) -> np.ndarray:
    """Zero-order-hold duration of each sample (the last one gets the median period)."""
    if t.size == 0:
        return t.copy()
    dt = np.diff(t)
    last = float(np.median(dt)) if dt.size else 0.0
    return np.append(dt, last)


def _window(x: np.ndarray, w: np.ndarray,
            mask: np.ndarray) -> tuple[float | None, float | None]:
    """(max |x|, weighted RMS of x) over ``mask``, ignoring non-finite samples."""
    sel = mask & np.isfinite(x)
    if not np.any(sel):
        return None, None
    xs, ws = x[sel], w[sel]
    peak = float(np.max(np.abs(xs)))
    if ws.sum() > 0:
        rms = math.sqrt(float(np.sum(ws * xs * xs) / ws.sum()))
    else:
        rms = math.sqrt(float(np.mean(xs * xs)))
    return peak, rms


def _nanmax_abs(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else None


def compute(run: Run, *, transient: float = 2.0, times: Iterable[float] = DEFAULT_TIMES,
            eps1: float = 0.01, rho1: float = 2.5, gamma: Sequence[float] = (0.1, 0.1),
            hf_cutoff: float = 50.0, q_tilde_bound: float = math.pi) -> dict:
    """Return the summary metrics of one run as a flat, JSON-able dict (see the module docstring).

    Parameters
    ----------
    run : Run
        The run (at least one sample).
    transient : float
        End of the transient window ``[0, transient]`` (s).
    times : iterable of float
        Times (s) at which ``||theta_tilde||`` is reported: the nearest sample, ``None`` if
        the time is more than one sampling period outside the run (so a run with samples
        0 .. 9.999 s at 1 kHz still reports 10 s: the estimate held over the last period).
    eps1, rho1, gamma : float, float, sequence of float
        Law A's constants defining the residual set S (SPEC 5); ``gamma`` is reduced to its
        largest and smallest value (gamma_M, gamma_m).
    hf_cutoff : float
        Cut-off (Hz) of the torque high-frequency energy.
    q_tilde_bound : float
        ``|q_tilde|`` (rad) beyond which a run counts as unstable.

    Returns
    -------
    dict
        Values are ``str``, ``int``, ``float``, ``bool`` or ``None`` (undefined).

    Raises
    ------
    ValueError
        If the run has no samples, inconsistent array shapes, or a bad argument.
    """
    t = np.asarray(run.t, dtype=float)
    n = t.size
    if n == 0:
        raise ValueError(f'run {run.law!r} has no samples')
    for name in ('q', 'q_dot', 'q_d', 'q_d_dot', 'tau', 'tau_applied', 'theta_hat'):
        arr = np.asarray(getattr(run, name))
        if arr.ndim != 2 or arr.shape[0] != n:
            raise ValueError(f'run {run.law!r}: {name} has shape {arr.shape}, expected '
                             f'({n}, ...) like t')
    if not (math.isfinite(transient) and transient >= 0):
        raise ValueError(f'transient must be finite and >= 0, got {transient}')
    radius = residual_radius(eps1, rho1, gamma)
    n_joints = np.asarray(run.q).shape[1]
    tau_max = np.asarray(run.tau_max, dtype=float).ravel()
    w = _hold_weights(t)
    dt = np.diff(t)

    m: dict[str, Any] = {'law': str(run.law), 'n_samples': int(n),
                         'duration_s': _num(t[-1] - t[0]),
                         'rate_hz': _num(1.0 / np.median(dt)) if dt.size and np.median(dt) > 0
                         else None}
    v = verdict_mod.verdict(run, q_tilde_bound=q_tilde_bound).as_metrics()
    m['verdict'], m['verdict_reasons'], m['stable'] = (v.pop('verdict'),
                                                       v.pop('verdict_reasons'), v.pop('stable'))
    m['unstable_at_s'] = v['diverged_at_s']
    m.update(v)
    m['transient_s'] = float(transient)

    # Tracking error over the transient and after it.
    q_tilde = np.asarray(run.q_tilde, dtype=float)
    windows = {'transient': t <= transient, 'after': t > transient}
    for j in range(n_joints):
        for wname, mask in windows.items():
            peak, rms = _window(q_tilde[:, j], w, mask)
            for unit, scale in (('deg', 180.0 / math.pi), ('rad', 1.0)):
                m[f'q_tilde_{j + 1}_max_{unit}_{wname}'] = None if peak is None else peak * scale
                m[f'q_tilde_{j + 1}_rms_{unit}_{wname}'] = None if rms is None else rms * scale

    # Parameter error at the requested times, and the residual set S.
    norm = np.asarray(run.theta_tilde_norm, dtype=float)
    period = float(np.median(dt)) if dt.size else 0.0
    m['theta_tilde_norm_0s'] = _num(norm[0])
    for T in times:
        T = float(T)
        if T < t[0] - period * (1 + 1e-9) or T > t[-1] + period * (1 + 1e-9):
            value = None
        else:
            value = _num(norm[int(np.argmin(np.abs(t - T)))])
        m[f'theta_tilde_norm_{_time_key(T)}'] = value
    m['theta_tilde_norm_final'] = _num(norm[-1])
    theta_norm = float(np.linalg.norm(np.asarray(run.theta, dtype=float)))
    m['theta_norm'] = _num(theta_norm)
    for key in [k for k in m if k.startswith('theta_tilde_norm_')]:
        value = m[key]
        rel = key.replace('theta_tilde_norm_', 'theta_tilde_rel_')
        m[rel] = (value / theta_norm if value is not None and theta_norm > 0
                  and math.isfinite(theta_norm) else None)
    m['S_radius'] = radius
    with np.errstate(invalid='ignore'):
        inside = norm <= radius  # NaN counts as outside
    if not inside[-1]:
        m['t_enter_S_s'] = None
    else:
        outside = np.nonzero(~inside)[0]
        m['t_enter_S_s'] = _num(t[0] if outside.size == 0 else t[outside[-1] + 1])

    # Torques: peaks, saturation, smoothness.
    tau = np.asarray(run.tau, dtype=float)
    tau_app = np.asarray(run.tau_applied, dtype=float)
    for j in range(n_joints):
        x = tau[:, j]
        m[f'tau_{j + 1}_peak_Nm'] = _nanmax_abs(x)
        m[f'tau_applied_{j + 1}_peak_Nm'] = _nanmax_abs(tau_app[:, j])
        if j < tau_max.size:
            with np.errstate(invalid='ignore'):
                sat = np.abs(x) >= tau_max[j]
            m[f'tau_{j + 1}_sat_time_s'] = float(np.sum(w[sat]))
        else:
            m[f'tau_{j + 1}_sat_time_s'] = None
        with np.errstate(invalid='ignore'):
            steps = np.abs(np.diff(x))
        m[f'tau_{j + 1}_tv_Nm'] = float(np.sum(steps[np.isfinite(steps)]))
        frac, hf_rms = high_frequency(t, x, hf_cutoff)
        m[f'tau_{j + 1}_hf_frac'] = frac
        m[f'tau_{j + 1}_hf_rms_Nm'] = hf_rms
    if tau_max.size:
        k = min(n_joints, tau_max.size)
        with np.errstate(invalid='ignore'):
            any_sat = np.any(np.abs(tau[:, :k]) >= tau_max[:k], axis=1)
        m['tau_sat_time_s'] = float(np.sum(w[any_sat]))
    else:
        m['tau_sat_time_s'] = None
    m['hf_cutoff_hz'] = float(hf_cutoff)

    # Controller timing: per-sample compute time (the controller's internals), and what the
    # run carries in meta['timing'] (e.g. decoded from /diagnostics by from_bag).
    ct = np.asarray(run.signals.get('compute_time', []), dtype=float)
    ct = ct[np.isfinite(ct)]
    if ct.size:
        p50, p99 = np.percentile(ct, [50, 99])
        m['timing_compute_p50_us'] = float(p50 * 1e6)
        m['timing_compute_p99_us'] = float(p99 * 1e6)
        m['timing_compute_max_us'] = float(ct.max() * 1e6)
        m['timing_deadline_misses'] = int(np.sum(ct > period)) if period > 0 else None
    timing = run.meta.get('timing') if isinstance(run.meta, Mapping) else None
    if isinstance(timing, Mapping):
        for key, value in timing.items():
            m[f'timing_{key}'] = _num(value)
    return m


# --- tables and files ------------------------------------------------------------------------

#: Rows of the short summary table, in order.
SUMMARY_KEYS = ('verdict', 'stable', 'q_tilde_1_max_deg_transient', 'q_tilde_2_max_deg_transient',
                'q_tilde_1_rms_deg_after', 'q_tilde_2_rms_deg_after',
                'theta_tilde_norm_1s', 'theta_tilde_norm_2s', 'theta_tilde_norm_5s',
                'theta_tilde_norm_10s', 't_enter_S_s', 'tau_1_peak_Nm', 'tau_2_peak_Nm',
                'tau_applied_1_peak_Nm', 'tau_applied_2_peak_Nm',
                'tau_1_sat_time_s', 'tau_2_sat_time_s', 'tau_1_tv_Nm', 'tau_2_tv_Nm',
                'tau_1_hf_frac', 'tau_2_hf_frac', 'timing_compute_p50_us',
                'timing_compute_p99_us', 'timing_compute_max_us', 'timing_deadline_misses')

#: Rows of the summary table for any other joint count: what does not depend on the joint
#: (the per-joint values are in the tables of :data:`JOINT_FAMILIES`).
SUMMARY_KEYS_ANY_N = ('verdict', 'stable', 'theta_tilde_norm_1s', 'theta_tilde_norm_2s',
                      'theta_tilde_norm_5s', 'theta_tilde_norm_10s', 'theta_tilde_rel_1s',
                      'theta_tilde_rel_2s', 'theta_tilde_rel_5s', 'theta_tilde_rel_10s',
                      't_enter_S_s', 'tau_sat_time_s', 'timing_compute_p50_us',
                      'timing_compute_p99_us', 'timing_compute_max_us',
                      'timing_deadline_misses')

#: Per-joint metric families for :func:`joint_table`: key template (``{j}`` = 1-based
#: joint), caption, and the key of a total column (or None).
JOINT_FAMILIES = (
    ('q_tilde_{j}_max_deg_transient', 'max |q_tilde_j| over the transient (deg)', None),
    ('q_tilde_{j}_rms_deg_after', 'RMS of q_tilde_j after the transient (deg)', None),
    ('tau_{j}_peak_Nm', 'peak |tau_j| commanded (N m)', None),
    ('tau_applied_{j}_peak_Nm', 'peak |tau_j| applied (N m)', None),
    ('tau_{j}_sat_time_s', 'time in saturation (s)', 'tau_sat_time_s'),
    ('tau_{j}_tv_Nm', 'total variation of the commanded tau_j (N m)', None),
    ('tau_{j}_hf_frac', 'share of the commanded tau_j variance above the cut-off', None),
)


def summary_keys(n_joints: int) -> tuple[str, ...]:
    """Rows of the summary table of a run with ``n_joints`` joints.

    Two joints: :data:`SUMMARY_KEYS`, the table of the paper's comparison (unchanged since it
    was first published, so reports stay comparable). Any other count:
    :data:`SUMMARY_KEYS_ANY_N`, with the per-joint values in :func:`joint_table` tables.
    """
    return SUMMARY_KEYS if int(n_joints) == 2 else SUMMARY_KEYS_ANY_N


def _fmt(v: Any) -> str:
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return '-'
        return f'{v:.4g}'
    return str(v).replace('|', '\\|')


def _all_keys(metrics_by_law: Mapping[str, Mapping[str, Any]]) -> list[str]:
    keys: list[str] = []
    for metrics in metrics_by_law.values():
        keys += [k for k in metrics if k not in keys]
    return keys


def table(metrics_by_law: Mapping[str, Mapping[str, Any]],
          keys: Sequence[str] | None = None) -> str:
    """Markdown table: one row per metric, one column per run (label -> metrics dict).

    ``keys`` selects and orders the rows (default: every key, in first-seen order; keys no
    run has are skipped). Floats print with 4 significant digits, undefined values as ``-``.
    """
    labels = list(metrics_by_law)
    if keys is None:
        keys = [k for k in _all_keys(metrics_by_law) if k != 'law']
    else:
        present = set(_all_keys(metrics_by_law))
        keys = [k for k in keys if k in present]
    lines = ['| metric | ' + ' | '.join(_fmt(label) for label in labels) + ' |',
             '|---|' + '---:|' * len(labels)]
    for k in keys:
        cells = [_fmt(metrics_by_law[label].get(k)) for label in labels]
        lines.append(f'| `{k}` | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def joint_table(metrics_by_law: Mapping[str, Mapping[str, Any]], template: str,
                joint_names: Sequence[str], total_key: str | None = None) -> str:
    """Markdown table of one per-joint family: one row per run, one column per joint.

    ``template`` is a key with ``{j}`` for the 1-based joint (e.g.
    ``'tau_{j}_peak_Nm'``); ``joint_names`` head the columns (``j: name``); ``total_key``
    adds a last column ``total``. Missing values print as ``-``, floats with 4 significant
    digits (as :func:`table`).
    """
    names = [str(x) for x in joint_names]
    head = [f'{j + 1}: {name}' for j, name in enumerate(names)]
    if total_key:
        head.append('total')
    lines = ['| run | ' + ' | '.join(_fmt(h) for h in head) + ' |',
             '|---|' + '---:|' * len(head)]
    for label, metrics in metrics_by_law.items():
        cells = [_fmt(metrics.get(template.format(j=j + 1))) for j in range(len(names))]
        if total_key:
            cells.append(_fmt(metrics.get(total_key)))
        lines.append(f'| {_fmt(label)} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return _jsonable(v.item())
    return v


def write_json(metrics_by_law: Mapping[str, Mapping[str, Any]], path: str | Path) -> Path:
    """``{label: metrics}`` as strict JSON (non-finite numbers become ``null``)."""
    path = Path(path)
    doc = {str(label): {k: _jsonable(v) for k, v in metrics.items()}
           for label, metrics in metrics_by_law.items()}
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + '\n')
    return path


def write_csv(metrics_by_law: Mapping[str, Mapping[str, Any]], path: str | Path) -> Path:
    """One row per run (first column ``run`` = label), one column per metric; empty = None."""
    path = Path(path)
    keys = _all_keys(metrics_by_law)
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(['run'] + keys)
        for label, metrics in metrics_by_law.items():
            row = [label]
            for k in keys:
                v = _jsonable(metrics.get(k))
                row.append('' if v is None else repr(v) if isinstance(v, float) else v)
            writer.writerow(row)
    return path


__all__ = ['JOINT_FAMILIES', 'METRIC_NOTES', 'SUMMARY_KEYS', 'SUMMARY_KEYS_ANY_N', 'compute',
           'compute_kwargs_from_params', 'high_frequency', 'joint_table', 'residual_radius',
           'summary_keys', 'table', 'write_csv', 'write_json']
