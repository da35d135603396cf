"""One verdict for a closed-loop run: ``diverged``, ``chattering``, ``saturated`` or ``tracking``.

ROS-free; every metrics file (``compare``'s ``metrics.json`` / ``.csv``, ``simulate``'s
``summary.json``, the demo report, the studies) takes its verdict from :func:`verdict`, so a
run is judged the same way wherever it is reported. The criteria, checked in this order (the
first that holds is the verdict):

``diverged``
    At some sample ``q``, ``q_dot``, ``tau`` or ``theta_hat`` (unless the run has none) is not
    finite, or ``|q_tilde_j| >= q_tilde_bound`` (default ``pi`` rad) on some joint.
    ``diverged_at_s`` is the first such time.
``chattering``
    On some joint the commanded torque puts more than :data:`CHATTER_FRACTION` (0.05) of its
    *power* (mean square, the mean included) above the cut-off frequency: ``P_j(f > f_c) /
    mean(tau_j^2) > 0.05``, i.e. an RMS above ``f_c`` of more than 22 % of the torque's RMS.
    ``f_c = min(`` :data:`CHATTER_CUTOFF_HZ` ``, fs / 4)`` (50 Hz at a 1 kHz controller; a
    quarter of the sampling rate for a slow one, so the band is never empty). The power spectrum
    is the Welch estimate of :func:`high_frequency` (Hann, 1 s
    segments); the mean square is time-weighted. Dividing by the mean square, not the variance,
    keeps a joint whose torque is a nearly constant gravity load with a tiny ripple from
    counting as chattering, while a torque that flips sign from sample to sample (a sampled loop
    whose gain times the period is too large for the joint's inertia) has nearly all its power
    at the Nyquist frequency. Measured at 1 kHz: tracking runs up to 0.014 (the Panda's joint 7,
    a nearly unloaded wrist, in the first second; 0.004 over 2 s), runs whose torque flips sign
    every sample 0.3 - 1 (Yao-Tomizuka and Tomei on the paper's arm: 0.75 - 0.84; the paper's
    gamma on a hobby arm: 0.99); 0.05 lies between.
``saturated``
    On some joint the commanded torque is at or beyond the effort limit, ``|tau_j| >=
    tau_max_j``, for more than :data:`SATURATION_FRACTION` (0.1) of the run's time
    (zero-order hold weights). A transient hit of the limit is allowed; sitting at it is not.
``tracking``
    None of the above: bounded, smooth and within the limits. (How well it tracks is in the
    other metrics.)

``stable`` (kept for the consumers of older metrics files) is defined as ``verdict ==
'tracking'``: it is never true for a run whose torque chatters or sits at a limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal as sp_signal

#: the verdicts, in the order they are checked
VERDICTS = ('diverged', 'chattering', 'saturated', 'tracking')
#: cut-off (Hz) of the chatter test (capped at a quarter of the sampling rate)
CHATTER_CUTOFF_HZ = 50.0
#: share of a joint's torque power (mean square) above the cut-off that counts as chattering
CHATTER_FRACTION = 0.05
#: share of the run's time a joint's commanded torque may sit at its effort limit
SATURATION_FRACTION = 0.1
#: |q_tilde| (rad) at which a run counts as diverged
Q_TILDE_BOUND = math.pi


@dataclass(frozen=True)
class Verdict:
    """The verdict of one run and the numbers behind it.

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    diverged_at_s : float or None
        First time the run diverged (None if it did not).
    chatter : tuple of (float or None)
        Per joint, the share of the commanded torque's power above ``cutoff_hz`` (None where
        undefined: a non-finite torque, too few samples, or a zero torque).
    saturation : tuple of (float or None)
        Per joint, the share of time with ``|tau_j| >= tau_max_j`` (None without a limit).
    cutoff_hz : float or None
        The chatter cut-off used (None if the run has no sampling rate).
    reasons : tuple of str
        Every criterion that holds, in words (empty for ``tracking``).
    """

    verdict: str
    diverged_at_s: float | None
    chatter: tuple
    saturation: tuple
    cutoff_hz: float | None
    reasons: tuple = field(default=())

    @property
    def stable(self) -> bool:
        """``verdict == 'tracking'``."""
        return self.verdict == 'tracking'

    def as_metrics(self) -> dict:
        """Flat JSON-able keys for a metrics dict.

        ``verdict``, ``verdict_reasons`` (one string, ``'; '``-joined), ``stable``,
        ``diverged_at_s``, ``chatter_cutoff_hz``, ``tau_chatter_frac_max``,
        ``tau_sat_frac_max``, and per joint ``tau_<j>_chatter_frac``, ``tau_<j>_sat_frac``.
        """
        def mx(xs):
            vals = [x for x in xs if x is not None]
            return max(vals) if vals else None
        out = {'verdict': self.verdict, 'verdict_reasons': '; '.join(self.reasons),
               'stable': self.stable, 'diverged_at_s': self.diverged_at_s,
               'chatter_cutoff_hz': self.cutoff_hz,
               'tau_chatter_frac_max': mx(self.chatter),
               'tau_sat_frac_max': mx(self.saturation)}
        for j, (c, s) in enumerate(zip(self.chatter, self.saturation)):
            out[f'tau_{j + 1}_chatter_frac'] = c
            out[f'tau_{j + 1}_sat_frac'] = s
        return out


def _finite_float(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def hold_weights(t: np.ndarray) -> np.ndarray:
    """Zero-order-hold duration of each sample (the last one gets the median period)."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return t.copy()
    dt = np.diff(t)
    last = float(np.median(dt)) if dt.size else 0.0
    return np.append(dt, last)


def divergence(t, q, q_dot, tau, theta_hat, q_tilde, bound: float = Q_TILDE_BOUND):
    """``(diverged, first failing time)`` of the arrays of a run (rows = samples)."""
    t = np.asarray(t, dtype=float)
    ok = np.ones(t.size, dtype=bool)
    for arr in (q, q_dot, tau):
        ok &= np.all(np.isfinite(np.asarray(arr, dtype=float)), axis=1)
    th = np.asarray(theta_hat, dtype=float)
    if th.size and not np.all(np.isnan(th)):
        ok &= np.all(np.isfinite(th), axis=1)
    with np.errstate(invalid='ignore'):
        ok &= np.all(np.abs(np.asarray(q_tilde, dtype=float)) < bound, axis=1)
    if np.all(ok):
        return False, None
    return True, _finite_float(t[int(np.argmin(ok))])


def chatter_cutoff(t) -> float | None:
    """Cut-off of the chatter test: ``min(CHATTER_CUTOFF_HZ, fs / 4)`` (None without a rate)."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0 or not np.median(dt) > 0:
        return None
    return float(min(CHATTER_CUTOFF_HZ, 0.25 / np.median(dt)))


def chatter_fraction(t, x, cutoff: float) -> float | None:
    """Share of the power (mean square) of ``x(t)`` above ``cutoff`` Hz; None if undefined."""
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        return None
    _, hf_rms = high_frequency(t, x, cutoff)
    if hf_rms is None:
        return None
    w = hold_weights(t)
    ms = float(np.sum(w * x * x) / w.sum()) if w.sum() > 0 else float(np.mean(x * x))
    if not ms > 0:
        return None
    return float(min(1.0, hf_rms ** 2 / ms))


def saturation_fraction(t, x, limit: float) -> float | None:
    """Share of the time (zero-order hold) with ``|x| >= limit``; None for an infinite limit."""
    if not (math.isfinite(limit) and limit > 0):
        return None
    w = hold_weights(t)
    total = float(w.sum())
    if not total > 0:
        return None
    with np.errstate(invalid='ignore'):
        at = np.abs(np.asarray(x, dtype=float)) >= limit
    return float(np.sum(w[at]) / total)


def verdict(run, *, q_tilde_bound: float = Q_TILDE_BOUND,
            chatter_threshold: float = CHATTER_FRACTION,
            saturation_threshold: float = SATURATION_FRACTION) -> Verdict:
    """Return the :class:`Verdict` of ``run`` (an :class:`adaptive_control.run.Run`).

    See the module docstring for the criteria. Only the samples before a divergence matter
    for the torque criteria (a diverged run is ``diverged`` whatever its torque did).

    Raises
    ------
    ValueError
        If the run has no samples, or a threshold is not in ``(0, 1)``.
    """
    for name, v in (('chatter_threshold', chatter_threshold),
                    ('saturation_threshold', saturation_threshold)):
        if not (0.0 < float(v) < 1.0):
            raise ValueError(f'{name} must be in (0, 1), got {v!r}')
    t = np.asarray(run.t, dtype=float)
    if t.size == 0:
        raise ValueError(f'run {getattr(run, "law", "?")!r} has no samples')
    tau = np.asarray(run.tau, dtype=float)
    n = tau.shape[1]
    diverged, at = divergence(t, run.q, run.q_dot, tau, run.theta_hat, run.q_tilde,
                              q_tilde_bound)
    tau_max = np.asarray(run.tau_max, dtype=float).ravel()
    cutoff = chatter_cutoff(t)
    chatter, sat = [], []
    for j in range(n):
        chatter.append(None if cutoff is None or diverged else
                       chatter_fraction(t, tau[:, j], cutoff))
        sat.append(saturation_fraction(t, tau[:, j], tau_max[j]) if j < tau_max.size
                   else None)
    reasons = []
    if diverged:
        reasons.append(f'diverged at {at:g} s (non-finite state or |q_tilde| >= '
                       f'{q_tilde_bound:g} rad)' if at is not None else 'diverged')
    hot = [(j, c) for j, c in enumerate(chatter) if c is not None and c > chatter_threshold]
    if hot:
        reasons.append('torque chatters on joint(s) ' + ', '.join(
            f'{j + 1} ({c:.0%} of its power above {cutoff:g} Hz)' for j, c in hot))
    full = [(j, s) for j, s in enumerate(sat) if s is not None and s > saturation_threshold]
    if full:
        reasons.append('torque at the effort limit on joint(s) ' + ', '.join(
            f'{j + 1} ({s:.0%} of the time)' for j, s in full))
    word = ('diverged' if diverged else 'chattering' if hot else 'saturated' if full
            else 'tracking')
    return Verdict(verdict=word, diverged_at_s=at, chatter=tuple(chatter),
                   saturation=tuple(sat), cutoff_hz=cutoff, reasons=tuple(reasons))


__all__ = ['CHATTER_CUTOFF_HZ', 'CHATTER_FRACTION', 'Q_TILDE_BOUND', 'SATURATION_FRACTION',
           'VERDICTS', 'Verdict', 'chatter_cutoff', 'chatter_fraction', 'divergence',
           'saturation_fraction', 'verdict']


def high_frequency(t: np.ndarray, x: np.ndarray, cutoff: float = 50.0,
                   segment: float = 1.0) -> tuple[float | None, float | None]:
    """``(hf_frac, hf_rms)`` of ``x(t)``: share of its variance above ``cutoff`` Hz, and RMS.

    Welch PSD (``scipy.signal.welch``, Hann window, ``segment``-second segments, mean
    removed per segment). A non-uniform ``t`` is linearly resampled at its median period.
    Returns ``(None, None)`` if ``x`` is not finite, too short (< 8 samples) or the Nyquist
    frequency is not above ``cutoff``.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.size < 8 or not np.all(np.isfinite(x)) or not np.all(np.isfinite(t)):
        return None, None
    dt = np.diff(t)
    T = float(np.median(dt))
    if not T > 0:
        return None, None
    if np.max(np.abs(dt - T)) > 1e-6 * T:
        grid = t[0] + T * np.arange(int(math.floor((t[-1] - t[0]) / T)) + 1)
        x = np.interp(grid, t, x)
    fs = 1.0 / T
    if fs / 2.0 <= cutoff:
        return None, None
    nperseg = int(min(x.size, max(8, round(fs * segment))))
    f, P = sp_signal.welch(x, fs=fs, window='hann', nperseg=nperseg, detrend='constant',
                           scaling='density')
    df = f[1] - f[0]
    total = float(np.sum(P) * df)
    hf = float(np.sum(P[f > cutoff]) * df)
    frac = hf / total if total > 0 else 0.0
    return frac, math.sqrt(max(hf, 0.0))
