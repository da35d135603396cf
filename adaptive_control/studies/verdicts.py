"""The verdict on one study run: ``diverged``, ``chattering``, ``saturated`` or ``tracking``.

LOCAL STAND-IN. The project's one verdict function for runs is being written on another
branch (``anyarm``: ``adaptive_control/verdict.py`` or ``adaptive_control/compare/metrics.py``);
until it is merged the studies call :func:`verdict` here, which has the same four outcomes and
meaning. When the shared function lands, :func:`verdict` should become a call to it (and
these thresholds go away). :func:`adaptive_control.studies.report.run_verdict` already
prefers a ``verdict`` the metrics carry (what ``compare.metrics.compute`` gives once the
shared function is merged), and the cache keys hash the metrics' definitions
(:func:`adaptive_control.studies.engine.metrics_digest`), so merging it is the whole swap:
cached results without a verdict are recomputed, not judged by these thresholds. Then this
module can go.

The verdict is read from a run's metrics (:func:`adaptive_control.compare.metrics.compute`),
first match wins:

- ``diverged``: the state left the bounds (``diverged_at_s`` is set: non-finite, or
  ``|q_tilde_j| >= pi``);
- ``chattering``: on some joint more than :data:`CHATTER_HF_FRAC` of the commanded torque's
  variance is above the metrics' cut-off (``tau_j_hf_frac``, Welch PSD, 50 Hz): the law
  switches from sample to sample instead of following the reference torque, whose content is
  that of the trajectory (below 1 Hz on the paper's arm);
- ``saturated``: a commanded torque is at or beyond an effort limit for more than
  :data:`SAT_TIME_FRAC` of the run (``tau_sat_time_s / duration_s``);
- ``tracking``: none of these: the law tracks within the limits (how well is the tracking
  score).

Only ``tracking`` is "stable" in the sense a controls engineer means: a run that chatters or
sits at a limit stays bounded only because of the limit.
"""
from __future__ import annotations

#: The verdicts, worst first.
VERDICTS = ('diverged', 'chattering', 'saturated', 'tracking')
#: Fraction of the commanded torque variance above the high-frequency cut-off (on any joint)
#: beyond which a run chatters.
CHATTER_HF_FRAC = 0.5
#: Fraction of the run's time with a commanded torque at or beyond a limit beyond which a run
#: is saturated.
SAT_TIME_FRAC = 0.05


def verdict(metrics: dict) -> str:
    """Return the verdict of a run from its metrics (module docstring; one of :data:`VERDICTS`).

    Parameters
    ----------
    metrics : dict
        The run's metrics: ``diverged_at_s`` (or ``unstable_at_s``), ``tau_j_hf_frac``,
        ``tau_sat_time_s`` and ``duration_s``; a missing or ``None`` value counts as "not
        observed" (e.g. no high-frequency fraction when the Nyquist frequency is below the
        cut-off).
    """
    if metrics.get('diverged_at_s', metrics.get('unstable_at_s')) is not None:
        return 'diverged'
    hf = [v for k, v in metrics.items()
          if k.startswith('tau_') and k.endswith('_hf_frac') and v is not None]
    if hf and max(hf) > CHATTER_HF_FRAC:
        return 'chattering'
    sat, duration = metrics.get('tau_sat_time_s'), metrics.get('duration_s')
    if sat is not None and duration and sat > SAT_TIME_FRAC * duration:
        return 'saturated'
    return 'tracking'
