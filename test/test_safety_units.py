"""The ROS-free safety pieces.

Watchdog, divergence guard, safety parameters, stream restarts of the validator, and the
guard's defaults on the paper runs.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from adaptive_control.config.controller import SCHEMA
from adaptive_control.nodes.safety import (OK, STALE, WAITING, DivergenceGuard, RateLimiter,
                                           SafetyConfig, Watchdog, clip_torque)
from adaptive_control.nodes.validation import InputLimits, InvalidSample, JointStateValidator

MS = 1_000_000
J = ('joint1', 'joint2')


# --- watchdog ---------------------------------------------------------------------------------

def test_watchdog_arms_trips_and_resumes():
    wd = Watchdog(5 * MS)
    assert wd.state == WAITING and not wd.overdue(10**12)
    wd.feed(0)
    assert wd.state == WAITING                      # one state is not a stream yet
    assert not wd.overdue(100 * MS)
    wd.feed(1 * MS)
    assert wd.state == OK                           # two within the timeout: armed
    assert not wd.overdue(6 * MS)                   # 5 ms since the last feed: not yet
    assert wd.overdue(6 * MS + 1)
    assert wd.trip(7 * MS) == 6 * MS and wd.state == STALE and wd.trips == 1
    assert not wd.overdue(100 * MS)                 # a stale watchdog does not trip again
    assert wd.feed(50 * MS) is True and wd.state == WAITING   # resumed, not re-armed yet
    assert wd.feed(51 * MS) is False and wd.state == OK
    assert wd.reactions_ns == [6 * MS]


def test_watchdog_slow_source_never_arms():
    """A source slower than the timeout (states by hand, 10 Hz) never arms it."""
    wd = Watchdog(5 * MS)
    for k in range(10):
        wd.feed(k * 100 * MS)
        assert wd.state == WAITING and not wd.overdue(k * 100 * MS + 99 * MS)


def test_watchdog_arming_limit_follows_the_mode():
    wd = Watchdog(5 * MS)
    wd.feed(0)
    wd.feed(20 * MS, arm_within_ns=1000 * MS)       # lock-step: 1 s
    assert wd.state == OK
    assert not wd.overdue(500 * MS, 1000 * MS) and wd.overdue(1021 * MS, 1000 * MS)


# --- divergence guard -------------------------------------------------------------------------

NAMES = ('s_1', 's_2', 'rho', 'other')


def _guard(**limits):
    """Return a guard with the schema's default limits (``guard.*``), some replaced."""
    cfg = SafetyConfig.from_params({})
    return DivergenceGuard(limits.get('theta_hat_max', cfg.theta_hat_max),
                           limits.get('s_max', cfg.s_max), limits.get('rho_max', cfg.rho_max))


def _fine():
    return [1.0, -2.0], [0.5] * 9, [0.1, -0.2, 3.0e4, 7.0]


@pytest.mark.parametrize('where,index,value,signal,reason', [
    ('tau', 1, math.nan, 'tau_2', 'non-finite'),
    ('tau', 0, math.inf, 'tau_1', 'non-finite'),
    ('theta', 3, math.nan, 'theta_hat_4', 'non-finite'),
    ('theta', 8, -math.inf, 'theta_hat_9', 'non-finite'),
    ('signals', 3, math.nan, 'other', 'non-finite'),
    ('signals', 2, math.inf, 'rho', 'non-finite'),
    ('theta', 2, 2.0e4, 'theta_hat_3', 'guard.theta_hat_max'),
    ('theta', 5, -1.5e4, 'theta_hat_6', 'guard.theta_hat_max'),
    ('signals', 0, 1.5e3, 's_1', 'guard.s_max'),
    ('signals', 1, -2.0e3, 's_2', 'guard.s_max'),
    ('signals', 2, 2.0e13, 'rho', 'guard.rho_max'),
    ('theta', 0, 1.0e308, 'theta_hat_1', 'guard.theta_hat_max'),   # the sum overflows
])
def test_guard_names_signal_and_value(where, index, value, signal, reason):
    tau, theta, signals = _fine()
    {'tau': tau, 'theta': theta, 'signals': signals}[where][index] = value
    guard = _guard()
    assert _guard().check(*_fine()[:2], NAMES, _fine()[2], 0.0) is None
    fault = guard.check(tau, theta, NAMES, signals, 1.25)
    assert fault is not None and guard.latched and guard.faults == 1
    assert fault.signal == signal and reason in fault.reason
    assert (math.isnan(fault.value) if math.isnan(value) else fault.value == value)
    text = fault.describe()
    assert signal in text and 't = 1.250000 s' in text
    # latched: a fine update does not clear it, only clear() does
    assert guard.check(*_fine()[:2], NAMES, _fine()[2], 2.0) is None and guard.latched
    assert guard.clear() is fault and not guard.latched


def test_guard_exception_and_restart_estimate():
    guard = _guard(theta_hat_max=10.0)
    fault = guard.latch_exception(np.linalg.LinAlgError('singular matrix'), 0.5)
    assert fault.signal == 'exception' and 'LinAlgError: singular matrix' in fault.describe()
    assert guard.restart_theta_hat([1.0, 2.0]) == [1.0, 2.0]
    assert guard.restart_theta_hat([1.0, math.nan]) is None      # -> theta_hat0
    assert guard.restart_theta_hat([1.0, 11.0]) is None          # beyond the limit


def test_clip_torque():
    assert clip_torque([200.0, -20.0], [150.0, 15.0]) == ([150.0, -15.0], True)
    assert clip_torque([1.0, -2.0], [150.0, 15.0]) == ([1.0, -2.0], False)


def test_rate_limiter_counts_suppressed():
    lim = RateLimiter(1000 * MS)
    assert lim.allow('names', 0) == 0
    assert lim.allow('names', 10 * MS) is None and lim.allow('names', 20 * MS) is None
    assert lim.allow('length', 30 * MS) == 0        # per key
    assert lim.allow('names', 1001 * MS) == 2


# --- safety parameters ------------------------------------------------------------------------

def test_safety_config_defaults_and_errors():
    cfg = SafetyConfig.from_params({'tau_max': [150.0, 15.0]})
    assert cfg.timeout == 0.005 and cfg.safe_torque == (0.0, 0.0) and cfg.mode == 'auto'
    # the defaults are the schema's (defined there once)
    assert cfg.rho_max == SCHEMA['guard.rho_max'].default == 1.0e13
    assert SafetyConfig.from_params({}).tau_max == (150.0, 15.0)   # paper.yaml's tau_max
    bad = [
        ({'watchdog.timeout': 0.0}, "'watchdog.timeout'"),
        ({'watchdog.timeout': math.nan}, "'watchdog.timeout'"),
        ({'watchdog.mode': 'sometimes'}, "'watchdog.mode'"),
        ({'safe_torque': [0.0, 16.0]}, 'exceeds tau_max[1]'),
        ({'safe_torque': [0.0]}, "'safe_torque'"),
        ({'clip_torque': 1}, "'clip_torque'"),
        ({'guard.s_max': -1.0}, "'guard.s_max'"),
        ({'guard.rho_max': 'big'}, "'guard.rho_max'"),
    ]
    for values, needle in bad:
        with pytest.raises(ValueError, match=None) as err:
            SafetyConfig.from_params({'tau_max': [150.0, 15.0], **values})
        assert needle in str(err.value), (values, str(err.value))


# --- validator: stamps, gaps and new streams --------------------------------------------------

def _check(v, ns, **kw):
    return v.check(list(J), [0.0, 0.0], [0.0, 0.0], [], ns, **kw)


def test_malformed_stamps_are_rejected():
    v = JointStateValidator(J, InputLimits())
    for ns, nanosec in ((-1, None), (5, 1_000_000_000)):
        with pytest.raises(InvalidSample) as err:
            _check(v, ns, nanosec=nanosec)
        assert err.value.kind == 'limits' and 'stamp' in str(err.value)


def test_stamp_jump_rejected_unless_explained_by_skipped_states():
    v = JointStateValidator(J, InputLimits(max_stamp_gap=0.1))
    _check(v, 0)
    with pytest.raises(InvalidSample, match='max_stamp_gap'):
        _check(v, 200 * MS)                      # one bogus future stamp: rejected
    assert _check(v, 1 * MS).ns == 1 * MS        # ... and the stream goes on
    assert _check(v, 201 * MS, extra_gap_ns=150 * MS).ns == 201 * MS   # 150 states skipped


def test_new_stream_needs_two_consistent_samples():
    v = JointStateValidator(J, InputLimits(max_stamp_gap=0.1))
    _check(v, 3000 * MS)
    # live stream (watchdog armed): older stamps are rejected, whatever follows
    for ns in (0, 1 * MS):
        with pytest.raises(InvalidSample):
            _check(v, ns)
    # watchdog not armed / tripped: a restarted source (stamps from 0) is taken up on its
    # second sample; a single old stamp is not
    with pytest.raises(InvalidSample):
        _check(v, 2 * MS, allow_restart=True)
    s = _check(v, 3 * MS, allow_restart=True)
    assert s.restarted and v.last_ns == 3 * MS
    assert not _check(v, 4 * MS, allow_restart=True).restarted
    # a replayed old stamp followed by the live stream: no restart
    with pytest.raises(InvalidSample):
        _check(v, 1 * MS, allow_restart=True)
    assert not _check(v, 5 * MS, allow_restart=True).restarted
    assert v.counts['stamp_order'] == 4


def test_input_limits_types():
    with pytest.raises(ValueError, match='input_limits.max_stamp_gap'):
        InputLimits(max_stamp_gap=0.0)
    with pytest.raises(ValueError, match="'input_limits.position': expected a number"):
        InputLimits.from_params({'input_limits.position': 'far'})


# --- the guard's defaults never fault the paper-gains runs ------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize('law', ['arteaga_tang', 'yao_tomizuka', 'tomei'])
def test_default_guard_passes_paper_runs(law):
    """No sample of the paper runs would latch a FAULT with the default limits.

    10 s of each law with the paper's gains and the saturated plant (the comparison's setup),
    although B and C demand up to ~1e4 N m (clipped by the plant, never a fault).
    """
    from adaptive_control.laws import make_law
    from adaptive_control.simulate import load_setup, simulate

    p_ctrl, p_plant = load_setup()
    run = simulate(law, p_ctrl, 10.0, 1000.0, saturate=True, plant_params=p_plant)
    cfg = SafetyConfig.from_params(p_ctrl)
    guard = DivergenceGuard.from_config(cfg)
    names = list(make_law(law, p_ctrl).signal_names)
    sig = np.column_stack([run.signals[n] for n in names])
    for k in range(len(run.t)):
        fault = guard.find(run.tau[k].tolist(), run.theta_hat[k].tolist(), names,
                           sig[k].tolist(), float(run.t[k]))
        assert fault is None, fault.describe()
    if law != 'arteaga_tang':
        assert np.abs(run.tau).max() > 1e3          # the demand the comparison documents
