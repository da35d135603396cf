"""The one verdict of a run (adaptive_control.verdict) and its use by the metrics files."""
import json
import math

import numpy as np
import pytest

from adaptive_control import verdict as vd
from adaptive_control.compare import metrics
from adaptive_control.run import Run


def make_run(tau, rate=1000.0, tau_max=(50.0, 50.0), q_tilde=None):
    """Return a two-joint run with the commanded torque ``tau`` (N, 2), small q_tilde."""
    tau = np.asarray(tau, dtype=float)
    n = tau.shape[0]
    t = np.arange(n) / rate
    q_d = np.column_stack([0.3 * np.sin(t), 0.2 * np.cos(t)])
    qt = 0.001 * np.ones_like(q_d) if q_tilde is None else q_tilde
    return Run(law='x', t=t, q=q_d + qt, q_dot=np.zeros_like(q_d), q_d=q_d,
               q_d_dot=np.zeros_like(q_d), tau=tau,
               tau_applied=np.clip(tau, -np.asarray(tau_max), np.asarray(tau_max)),
               theta_hat=np.zeros((n, 3)), theta=np.ones(3), tau_max=np.array(tau_max))


def smooth(n=3001, rate=1000.0):
    t = np.arange(n) / rate
    return np.column_stack([10 * np.sin(2 * np.pi * t), 3 + 2 * np.cos(2 * np.pi * 0.5 * t)])


def test_smooth_run_is_tracking_and_stable():
    v = vd.verdict(make_run(smooth()))
    assert v.verdict == 'tracking' and v.stable and v.reasons == ()
    assert v.cutoff_hz == 50.0
    assert max(v.chatter) < 1e-3 and v.saturation == (0.0, 0.0)


def test_sign_flip_every_sample_is_chattering():
    tau = smooth()
    tau[:, 1] += 1.5 * (-1.0) ** np.arange(tau.shape[0])        # +-1.5 N m at Nyquist
    v = vd.verdict(make_run(tau))
    assert v.verdict == 'chattering' and not v.stable
    assert v.chatter[1] > vd.CHATTER_FRACTION and v.chatter[0] < 1e-3
    assert 'joint(s) 2' in v.reasons[0] and '50 Hz' in v.reasons[0]


def test_tiny_ripple_on_a_gravity_load_is_not_chattering():
    # the ripple is all of the variance above 50 Hz, but a negligible part of the power
    tau = np.zeros((3001, 2))
    tau[:, 0] = 20.0 + 0.05 * (-1.0) ** np.arange(3001)
    tau[:, 1] = smooth()[:, 1]
    m = metrics.compute(make_run(tau))
    assert m['tau_1_hf_frac'] > 0.9                     # of the variance
    assert m['tau_1_chatter_frac'] < vd.CHATTER_FRACTION  # of the power
    assert m['verdict'] == 'tracking'


def test_sitting_at_the_limit_is_saturated_a_touch_is_not():
    tau = smooth()
    tau[:, 0] = np.where(np.arange(tau.shape[0]) < 1500, 60.0, 10.0)   # half the run at 50
    v = vd.verdict(make_run(tau))
    assert v.verdict == 'saturated' and not v.stable
    assert v.saturation[0] == pytest.approx(0.5, abs=1e-3)
    tau[:, 0] = np.where(np.arange(tau.shape[0]) < 100, 50.0, 10.0)    # 3 % of the time
    assert vd.verdict(make_run(tau)).verdict == 'tracking'


def test_chattering_between_the_limits_is_chattering():
    tau = smooth()
    tau[:, 0] = 50.0 * (-1.0) ** np.arange(tau.shape[0])
    v = vd.verdict(make_run(tau))
    assert v.verdict == 'chattering'
    assert len(v.reasons) == 2 and 'effort limit' in v.reasons[1]


def test_divergence_wins_and_gives_its_time():
    tau = smooth()
    tau[:, 1] += (-1.0) ** np.arange(tau.shape[0])
    run = make_run(tau)
    run.q[2000:] = np.nan
    v = vd.verdict(run)
    assert v.verdict == 'diverged' and v.diverged_at_s == pytest.approx(2.0)
    qt = np.zeros((3001, 2))
    qt[1000:, 0] = 4.0                                  # finite, beyond pi
    assert vd.verdict(make_run(smooth(), q_tilde=qt)).diverged_at_s == pytest.approx(1.0)


def test_slow_controller_uses_a_quarter_of_its_rate():
    tau = smooth(n=301, rate=100.0)
    tau[:, 0] += 5 * (-1.0) ** np.arange(301)
    v = vd.verdict(make_run(tau, rate=100.0))
    assert v.cutoff_hz == pytest.approx(25.0) and v.verdict == 'chattering'


def test_metrics_carry_the_verdict_and_stable_follows_it():
    tau = smooth()
    tau[:, 1] += 1.5 * (-1.0) ** np.arange(tau.shape[0])
    m = metrics.compute(make_run(tau))
    assert m['verdict'] == 'chattering' and m['stable'] is False
    assert m['unstable_at_s'] is None and m['diverged_at_s'] is None
    assert 'chatters' in m['verdict_reasons']
    json.dumps(m, allow_nan=False)
    for keys in (metrics.SUMMARY_KEYS, metrics.SUMMARY_KEYS_ANY_N):
        assert keys[:2] == ('verdict', 'stable')


def test_bad_thresholds_are_refused():
    with pytest.raises(ValueError, match='chatter_threshold'):
        vd.verdict(make_run(smooth()), chatter_threshold=1.5)
    with pytest.raises(ValueError, match='saturation_threshold'):
        vd.verdict(make_run(smooth()), saturation_threshold=0.0)
    assert math.isfinite(vd.CHATTER_CUTOFF_HZ)
