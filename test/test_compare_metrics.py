"""compare.metrics against closed-form values on an analytic synthetic run."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from adaptive_control.compare import metrics
from test_compare_common import THETA, THETA_TILDE0, synthetic_run, synthetic_run_n


@pytest.fixture(scope='module')
def run():
    return synthetic_run(duration=10.0)


@pytest.fixture(scope='module')
def m(run):
    return metrics.compute(run)


def test_tracking_error_windows(m):
    deg = 180.0 / math.pi
    for j, a in ((1, 0.01), (2, 0.02)):
        # max of a sin(2 pi t) is hit exactly at t = 0.25 s; RMS of a sine = a / sqrt(2)
        # (2001 samples on [0, 2] include both zero end points: factor sqrt(2000 / 2001)).
        assert m[f'q_tilde_{j}_max_rad_transient'] == pytest.approx(a, rel=1e-12)
        assert m[f'q_tilde_{j}_max_deg_transient'] == pytest.approx(a * deg, rel=1e-12)
        rms_tr = a / math.sqrt(2) * math.sqrt(2000 / 2001)
        assert m[f'q_tilde_{j}_rms_rad_transient'] == pytest.approx(rms_tr, rel=1e-9)
        assert m[f'q_tilde_{j}_rms_deg_transient'] == pytest.approx(rms_tr * deg, rel=1e-9)
        assert m[f'q_tilde_{j}_max_rad_after'] == pytest.approx(0.1 * a, rel=1e-9)
        assert m[f'q_tilde_{j}_rms_rad_after'] == pytest.approx(0.1 * a / math.sqrt(2),
                                                                rel=1e-3)


def test_theta_tilde_at_times_and_residual_set(m, run):
    for T in (1, 2, 5, 10):
        assert m[f'theta_tilde_norm_{T}s'] == pytest.approx(THETA_TILDE0 * math.exp(-T),
                                                            rel=1e-12)
    assert m['theta_tilde_norm_0s'] == pytest.approx(THETA_TILDE0)
    assert m['S_radius'] == pytest.approx(0.008)
    # 39.4 exp(-t) <= 0.008  <=>  t >= ln(39.4 / 0.008) = 8.502 s: the first sample after it.
    t_s = math.log(THETA_TILDE0 / 0.008)
    assert t_s <= m['t_enter_S_s'] < t_s + 1e-3
    # Wider S (rho1 smaller, unequal gains): radius scales with sqrt(gamma_M / gamma_m).
    m2 = metrics.compute(run, rho1=0.25, gamma=(0.1, 0.4))
    assert m2['S_radius'] == pytest.approx(0.16)
    t_s2 = math.log(THETA_TILDE0 / 0.16)
    assert t_s2 <= m2['t_enter_S_s'] < t_s2 + 1e-3


def test_times_beyond_the_run_are_none():
    m = metrics.compute(synthetic_run(duration=3.0), times=(1, 2.5, 5, 10))
    assert m['theta_tilde_norm_2.5s'] == pytest.approx(THETA_TILDE0 * math.exp(-2.5))
    assert m['theta_tilde_norm_5s'] is None and m['theta_tilde_norm_10s'] is None
    assert m['t_enter_S_s'] is None           # 39.4 e^-3 = 1.96 is far outside S
    assert m['q_tilde_1_max_rad_after'] == pytest.approx(0.001, rel=1e-6)


def test_leaving_S_again_moves_the_entry_time(run):  # noqa: N802 (paper symbols)
    bumped = synthetic_run(duration=10.0)
    k = int(np.searchsorted(bumped.t, 9.0))
    bumped.theta_hat[k] += 1.0                # one sample outside S at t = 9 s
    m = metrics.compute(bumped)
    assert m['t_enter_S_s'] == pytest.approx(bumped.t[k + 1])


def test_torque_peaks_saturation_and_smoothness(m):
    assert m['tau_2_peak_Nm'] == pytest.approx(16.0)
    assert m['tau_applied_2_peak_Nm'] == pytest.approx(15.0)
    assert m['tau_applied_1_peak_Nm'] == pytest.approx(m['tau_1_peak_Nm'])
    # |16 sin| >= 15 for a fraction 1 - (2/pi) asin(15/16) of the time.
    frac = 1 - 2 / math.pi * math.asin(15 / 16)
    assert m['tau_2_sat_time_s'] == pytest.approx(10 * frac, abs=5e-3)
    assert m['tau_1_sat_time_s'] == 0.0
    # TV of 16 sin(2 pi t) over 10 periods sampled at its extrema = 4 * 16 * 10.
    assert m['tau_2_tv_Nm'] == pytest.approx(640.0, rel=1e-9)
    # tau_1 = 20 sin(2 pi 5 t) + 2 sin(2 pi 200 t): power above 50 Hz is 2^2 / (20^2 + 2^2).
    assert m['tau_1_hf_frac'] == pytest.approx(4 / 404, rel=1e-3)
    assert m['tau_1_hf_rms_Nm'] == pytest.approx(2 / math.sqrt(2), rel=1e-3)
    assert m['tau_2_hf_frac'] < 1e-6


def test_hf_cutoff_is_where_it_says(run):
    t, tau_1 = run.t, run.tau[:, 0]
    # tones at 5 and 200 Hz: any cut-off between them gives the same split, none outside.
    for cutoff, frac in ((2.5, 1.0), (10.0, 4 / 404), (190.0, 4 / 404), (210.0, 0.0)):
        got, _ = metrics.high_frequency(t, tau_1, cutoff)
        assert got == pytest.approx(frac, rel=1e-3, abs=1e-6), cutoff
    # a non-uniform grid is resampled, not rejected
    keep = np.ones(t.size, dtype=bool)
    keep[1::7] = False
    got, _ = metrics.high_frequency(t[keep], tau_1[keep], 50.0)
    assert got is not None


def test_basic_fields_and_json(m):
    # tau_2 = 16 sin(2 pi t) sits above its 15 N m limit 23 % of the time: not "stable"
    assert m['verdict'] == 'saturated' and m['stable'] is False
    assert m['unstable_at_s'] is None and m['diverged_at_s'] is None
    assert m['tau_2_sat_frac'] == pytest.approx(m['tau_2_sat_time_s'] / 10.0, rel=1e-3)
    assert m['n_samples'] == 10001 and m['duration_s'] == pytest.approx(10.0)
    assert m['rate_hz'] == pytest.approx(1000.0)
    json.dumps(m, allow_nan=False)
    assert all(isinstance(v, (str, int, float, bool, type(None))) for v in m.values())


def test_divergence_is_reported_and_nan_safe():
    run = synthetic_run(duration=5.0)
    k = int(np.searchsorted(run.t, 3.0))
    run.q[k:] = np.nan
    run.tau[k + 5:] = np.inf
    m = metrics.compute(run)
    assert m['stable'] is False and m['verdict'] == 'diverged'
    assert m['unstable_at_s'] == pytest.approx(3.0)
    json.dumps(m, allow_nan=False)
    assert m['q_tilde_1_max_rad_transient'] == pytest.approx(0.01)
    assert m['tau_1_hf_frac'] is None          # non-finite torque: undefined, not a crash
    # out-of-bound (but finite) tracking error is unstable too
    run2 = synthetic_run(duration=3.0)
    run2.q[2000:, 0] += 4.0
    assert metrics.compute(run2)['stable'] is False


def test_slow_sampling_has_no_hf_figure():
    m = metrics.compute(synthetic_run(duration=3.0, rate=80.0))
    assert m['tau_1_hf_frac'] is None and m['rate_hz'] == pytest.approx(80.0)


def test_bad_input_is_a_clear_error(run):
    empty = synthetic_run(duration=0.0)
    empty.t = empty.t[:0]
    with pytest.raises(ValueError, match='no samples'):
        metrics.compute(empty)
    with pytest.raises(ValueError, match='rho1'):
        metrics.compute(run, rho1=0.0)
    with pytest.raises(ValueError, match='gamma'):
        metrics.compute(run, gamma=(0.1, -1.0))
    bad = synthetic_run(duration=1.0)
    bad.tau = bad.tau[:-1]
    with pytest.raises(ValueError, match='tau has shape'):
        metrics.compute(bad)


def test_params_give_the_paper_radius():
    from adaptive_control.config.files import merged_params
    kw = metrics.compute_kwargs_from_params(merged_params(None, 'adaptive_controller'))
    assert metrics.residual_radius(**kw) == pytest.approx(0.008)


def test_table_and_writers(tmp_path, m):
    m2 = dict(m, law='other', tau_1_peak_Nm=None, stable=True)
    by_law = {'a': m, 'b': m2}
    md = metrics.table(by_law, keys=['stable', 'tau_1_peak_Nm', 'no_such_key'])
    lines = md.strip().splitlines()
    assert lines[0] == '| metric | a | b |'
    assert lines[2] == '| `stable` | no | yes |'
    assert lines[3].startswith('| `tau_1_peak_Nm` | ') and lines[3].endswith(' | - |')
    assert len(lines) == 4
    assert len(metrics.table(by_law).splitlines()) == len(m) + 1   # all keys but 'law'

    doc = json.loads(metrics.write_json(by_law, tmp_path / 'm.json').read_text())
    assert doc['b']['tau_1_peak_Nm'] is None
    assert doc['a']['theta_tilde_norm_1s'] == m['theta_tilde_norm_1s']
    with open(metrics.write_csv(by_law, tmp_path / 'm.csv')) as f:
        rows = list(csv.DictReader(f))
    assert [r['run'] for r in rows] == ['a', 'b']
    assert float(rows[0]['theta_tilde_norm_1s']) == m['theta_tilde_norm_1s']   # lossless
    assert rows[1]['tau_1_peak_Nm'] == ''


# --- any number of joints and parameters ---------------------------------------------------

@pytest.fixture(scope='module')
def m7():
    return metrics.compute(synthetic_run_n(n=7, p=40, duration=10.0))


def test_per_joint_keys_for_seven_joints(m7):
    deg = 180.0 / math.pi
    for j in range(1, 8):
        assert m7[f'q_tilde_{j}_max_deg_transient'] == pytest.approx(0.01 * j * deg, rel=1e-12)
        assert m7[f'q_tilde_{j}_max_rad_after'] == pytest.approx(0.001 * j, rel=1e-9)
        assert m7[f'tau_{j}_peak_Nm'] == pytest.approx(9.0 + j)
        assert m7[f'tau_applied_{j}_peak_Nm'] == pytest.approx(min(9.0 + j, 15.0))
    assert 'q_tilde_8_max_deg_transient' not in m7 and 'tau_8_peak_Nm' not in m7
    # |(9 + j) sin(2 pi t)| >= 15: never for j <= 5; a fraction 1 - (2/pi) asin(15/16) for j = 7
    for j in range(1, 6):
        assert m7[f'tau_{j}_sat_time_s'] == 0.0
    frac = 1 - 2 / math.pi * math.asin(15 / 16)
    assert m7['tau_7_sat_time_s'] == pytest.approx(10 * frac, abs=5e-3)
    # all joints in phase: any joint saturated <=> the largest one is
    assert m7['tau_sat_time_s'] == pytest.approx(m7['tau_7_sat_time_s'], abs=1e-12)


def test_total_saturation_is_the_union_over_joints(m):
    # the two-link synthetic run: only joint 2 ever saturates
    assert m['tau_sat_time_s'] == pytest.approx(m['tau_2_sat_time_s'], abs=1e-12)
    run = synthetic_run(duration=2.0)
    run.tau[:, 0] = np.where(run.t < 0.5, 200.0, 0.0)          # joint 1 saturated on [0, 0.5)
    run.tau[:, 1] = np.where(run.t >= 1.5, -20.0, 0.0)         # joint 2 on [1.5, 2]
    got = metrics.compute(run)
    assert got['tau_1_sat_time_s'] == pytest.approx(0.5, abs=1e-9)
    assert got['tau_2_sat_time_s'] == pytest.approx(0.501, abs=1e-9)   # last sample holds 1 ms
    assert got['tau_sat_time_s'] == pytest.approx(1.001, abs=1e-9)
    run.tau[:, 1] = np.where(run.t < 0.25, -20.0, 0.0)         # overlapping: counted once
    assert metrics.compute(run)['tau_sat_time_s'] == pytest.approx(0.5, abs=1e-9)


def test_relative_parameter_error(m, m7):
    norm = float(np.linalg.norm(THETA))
    assert m['theta_norm'] == pytest.approx(norm)
    for T in (1, 2, 5, 10):
        assert m[f'theta_tilde_rel_{T}s'] == pytest.approx(THETA_TILDE0 * math.exp(-T) / norm,
                                                           rel=1e-12)
    assert m['theta_tilde_rel_0s'] == pytest.approx(THETA_TILDE0 / norm)
    theta7 = np.append(1.0 + np.arange(1, 40), 0.0)
    assert m7['theta_tilde_rel_2s'] == pytest.approx(
        THETA_TILDE0 * math.exp(-2) / np.linalg.norm(theta7), rel=1e-12)
    short = metrics.compute(synthetic_run(duration=3.0))
    assert short['theta_tilde_rel_5s'] is None               # after the end: undefined
    zero = synthetic_run(duration=1.0)
    zero.theta = np.zeros(9)
    assert metrics.compute(zero)['theta_tilde_rel_1s'] is None


def test_summary_keys_and_joint_table(m7):
    assert metrics.summary_keys(2) == metrics.SUMMARY_KEYS
    keys = metrics.summary_keys(7)
    assert 'theta_tilde_rel_10s' in keys and 'tau_sat_time_s' in keys
    assert not any('_1_' in k for k in keys)                  # nothing per joint
    assert set(keys) - {k for k in keys if k.startswith('timing_')} <= set(m7)
    names = [f'J{j}' for j in range(1, 8)]
    md = metrics.joint_table({'a': m7, 'b': {}}, 'tau_{j}_peak_Nm', names)
    lines = md.strip().splitlines()
    assert lines[0] == '| run | ' + ' | '.join(f'{j}: J{j}' for j in range(1, 8)) + ' |'
    assert lines[2] == '| a | ' + ' | '.join(f'{9 + j:.4g}' for j in range(1, 8)) + ' |'
    assert lines[3] == '| b | ' + ' | '.join(['-'] * 7) + ' |'
    md = metrics.joint_table({'a': m7}, 'tau_{j}_sat_time_s', names, 'tau_sat_time_s')
    head, _, row = md.strip().splitlines()
    assert head.endswith('| total |') and row.endswith(f'| {m7["tau_sat_time_s"]:.4g} |')
    for template, _, total in metrics.JOINT_FAMILIES:      # every family names real keys
        assert template.format(j=7) in m7 and (total is None or total in m7)
