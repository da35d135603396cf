"""The controller's per-sample session (ROS-free).

Exactly the simulator's protocol, resume, restarts, law swap, gaps, divergence guard,
clipping, watchdog decisions, and the rate-limited messages after watchdog trips.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from adaptive_control.laws import make_law
from adaptive_control.config.controller import ControllerConfig, controller_defaults
from adaptive_control.config.plant import PlantConfig, plant_defaults
from adaptive_control.nodes.safety import OK, STALE, WAITING, SafetyConfig
from adaptive_control.nodes.session import MESSAGE_PERIOD_NS, ControlSession
from adaptive_control.nodes.validation import InvalidSample
from adaptive_control.timebase import seconds

MS = 1_000_000
J = ['joint1', 'joint2']


def _session(**overrides) -> tuple[ControlSession, dict]:
    p = controller_defaults()
    p.update(overrides)
    cfg = ControllerConfig(p)
    return ControlSession(cfg.law, cfg.trajectory, cfg.period_ns, J, cfg.limits,
                          cfg.safety), p


class Loop:
    """A session closed around the plant, one sample per ms of stamp and of wall time."""

    def __init__(self, session):
        self.s = session
        self.plant = PlantConfig(plant_defaults()).make_plant()
        self.effort = np.zeros(2)
        self.k = 0

    def state(self, k=None):
        k = self.k if k is None else k
        ns = k * MS
        return (J, self.plant.q.tolist(), self.plant.q_dot.tolist(), self.effort.tolist(), ns,
                ns % 1_000_000_000)

    def step(self, k=None, wall_ns=None, advance=True):
        """Answer sample ``k`` (default: the next) at ``wall_ns`` (default: its stamp)."""
        k = self.k if k is None else k
        sample = self.s.check(*self.state(k))
        a = self.s.step(sample, k * MS if wall_ns is None else wall_ns)
        if advance:
            self.effort = self.plant.step(np.array(a.tau), 1e-3)
        self.k = k + 1
        return a


def test_lockstep_loop_equals_the_simulator():
    """The session in a loop with the plant gives the simulator's torques bit for bit."""
    from adaptive_control.simulate import load_setup, simulate

    p_ctrl, p_plant = load_setup()
    run = simulate('arteaga_tang', p_ctrl, 0.3, 1000.0, saturate=True, plant_params=p_plant)
    s, _ = _session()
    loop = Loop(s)
    answers = [loop.step() for _ in range(len(run.t))]
    np.testing.assert_array_equal(np.array([a.tau for a in answers]), run.tau)
    np.testing.assert_array_equal(np.array([a.theta_hat for a in answers]), run.theta_hat)
    assert answers[0].dt == 0.0 and answers[1].dt == 1e-3
    assert [a.t for a in answers[:3]] == [0.0, 1e-3, 2e-3]
    assert s.states_lost == 0 and s.stream_restarts == 0 and s.take_messages() == []


def _fresh_torque(p, law_name, sample, theta_hat, traj):
    law = make_law(law_name, p)
    law.reset(sample.q, sample.q_dot, theta_hat=theta_hat)
    t = seconds(sample.ns)
    return law.update(t, sample.q, sample.q_dot, traj.evaluate(t), 0.0,
                      tau_applied=sample.effort)


def test_resume_after_a_trip_restarts_the_law_without_integrating_the_gap():
    s, p = _session(**{'watchdog.mode': 'realtime'})
    loop = Loop(s)
    for _ in range(50):
        loop.step()
    assert s.watchdog.state == OK
    theta = np.array(s.law.theta_hat)
    action = s.check_watchdog(49 * MS + 6 * MS)         # 6 ms of silence (timeout 5 ms)
    assert action.publish_safe and action.safety_changed and s.watchdog.state == STALE
    assert s.safe_torque_now(55 * MS) == [0.0, 0.0]
    (level, text), = s.take_messages()
    assert level == 'error' and text.startswith('watchdog: no valid joint state for 6.00 ms')
    sample = s.check(*loop.state(120))                   # 70 stamps later
    a = s.step(sample, 120 * MS)
    assert a.dt == 0.0 and a.safety_changed and s.stream_restarts == 1
    np.testing.assert_array_equal(a.theta_hat, theta)    # estimate kept
    np.testing.assert_allclose(a.tau, _fresh_torque(p, 'arteaga_tang', sample, theta,
                                                    s.trajectory), rtol=0, atol=1e-12)
    texts = [t for _, t in s.take_messages()]
    assert texts == ['joint states resumed at stamp 0.120000 s',
                     'law arteaga_tang restarted at the current state (joint states resumed '
                     'after a watchdog trip); theta_hat kept']
    assert s.watchdog.state == WAITING


def test_contiguous_resume_goes_on():
    """Both sides stalled: the next stamp after a trip is one period on, the law goes on."""
    s, _ = _session(**{'watchdog.mode': 'realtime'})
    loop = Loop(s)
    for _ in range(20):
        loop.step()
    s.check_watchdog(19 * MS + 10 * MS)
    a = loop.step(20, wall_ns=40 * MS)
    assert a.dt == 1e-3 and s.stream_restarts == 0
    assert s.take_messages()[-1] == ('info', 'joint states resumed at stamp 0.020000 s (the '
                                             'next one: the law goes on)')


def test_law_swap_keeps_theta_hat_and_resets_there():
    s, p = _session()
    loop = Loop(s)
    for _ in range(30):
        loop.step()
    theta = np.array(s.law.theta_hat)
    s.swap_law(make_law('tomei', p))
    sample = s.check(*loop.state())
    a = s.step(sample, 30 * MS)
    assert a.law_swapped and a.dt == 0.0 and s.law.name == 'tomei' and s.swaps == 1
    np.testing.assert_allclose(a.tau, _fresh_torque(p, 'tomei', sample, theta, s.trajectory),
                               rtol=0, atol=1e-12)


def test_gap_beyond_max_stamp_gap_restarts_and_lost_states_are_counted():
    s, _ = _session()
    loop = Loop(s)
    for _ in range(10):
        loop.step()
    a = loop.step(12)                     # 2 states lost: integrated over (dt = 3 ms)
    assert a.dt == pytest.approx(3e-3) and s.states_lost == 2 and s.stream_restarts == 0
    # 150 states skipped by the node on purpose: allowed by the validator, lost = 0, but the
    # law is not integrated over 150 ms (> input_limits.max_stamp_gap = 0.1 s)
    sample = s.check(*loop.state(163), skipped=150)
    a = s.step(sample, 163 * MS, skipped=150)
    assert a.dt == 0.0 and s.states_lost == 2 and s.stream_restarts == 1
    assert 'more than input_limits.max_stamp_gap' in s.take_messages()[-1][1]


def test_fault_answers_the_safe_torque_until_reset():
    s, _ = _session(**{'guard.theta_hat_max': 1e-3, 'safe_torque': [1.0, -0.5]})
    loop = Loop(s)
    a = loop.step()
    a = loop.step()                       # theta_hat moves off 0: beyond 1e-3 soon
    while not s.guard.latched:
        a = loop.step()
    assert a.safety_changed and a.tau == [1.0, -0.5] and s.state == 'FAULT'
    level, text = s.take_messages()[-1]
    assert level == 'error' and text.startswith('FAULT: theta_hat_') and 'frozen' in text
    frozen = list(s.law.theta_hat)
    b = loop.step()
    assert b.tau == [1.0, -0.5] and all(math.isnan(v) for v in b.tau_cmd)
    assert b.theta_hat == frozen
    cleared, text = s.reset_fault()
    assert cleared and 'theta_hat := theta_hat0' in text   # the estimate is beyond the limit
    s.guard.set_limits(1e4, 1e3, 1e13)
    c = loop.step()
    assert c.dt == 0.0 and all(math.isfinite(v) for v in c.tau) and s.resets == 1
    assert s.reset_fault() == (False, 'no FAULT latched: nothing to reset')


def test_clip_torque_and_repeated_states():
    s, _ = _session(**{'clip_torque': True, 'tau_max': [0.01, 0.001]})
    loop = Loop(s)
    for _ in range(5):
        a = loop.step()
    assert [abs(v) for v in a.tau] == [0.01, 0.001] and s.torques_clipped > 0
    assert abs(a.tau_cmd[0]) > 0.01 and abs(a.tau_cmd[1]) > 0.001
    # the same state again (a lock-step retry): the same torque, once more
    with pytest.raises(InvalidSample) as err:
        s.check(*loop.state(4))
    assert s.rejected(err.value, 10 * MS) == a.tau and s.repeated_answers == 1


def test_lockstep_watchdog_publishes_nothing():
    s, _ = _session(**{'watchdog.mode': 'lockstep', 'watchdog.lockstep_timeout': 0.3})
    loop = Loop(s)
    for _ in range(3):
        loop.step()
    assert not s.check_watchdog(2 * MS + 200 * MS).safety_changed
    action = s.check_watchdog(2 * MS + 301 * MS)
    assert action.safety_changed and not action.publish_safe
    assert 'in lock-step' in s.take_messages()[0][1]
    # a restarted lock-step plant (stamps from 0): taken up at once
    loop.plant = PlantConfig(plant_defaults()).make_plant()
    a = loop.step(0, wall_ns=900 * MS)
    assert a.dt == 0.0 and s.stream_restarts == 1


def test_auto_mode_switches_to_lockstep_when_clock_is_published():
    s, _ = _session()
    loop = Loop(s)
    loop.s.step(s.check(*loop.state(0)), 0, clock_published=lambda: True)
    assert s.lockstep
    s, _ = _session()
    loop = Loop(s)
    for _ in range(3):
        loop.step()
    # armed in real time; a late /clock publisher turns the trip into a wait
    assert s.check_watchdog(2 * MS + 6 * MS, lambda: True).publish_safe is False
    assert s.lockstep and s.watchdog.state == OK


def test_messages_after_watchdog_trips_are_rate_limited():
    """A source that stalls every few ms (a loaded machine) trips the watchdog again and again.

    One 'resumed' and one 'restarted' line per second at most, the next one saying how many
    were suppressed; the counters keep every event.
    """
    s, _ = _session(**{'watchdog.mode': 'realtime'})
    loop = Loop(s)
    wall = 0
    for _ in range(3):
        loop.step(wall_ns=wall)
        wall += MS
    trips = 0
    messages = []
    for cycle in range(300):                    # 300 trips in 3 s of wall time
        wall += 8 * MS
        s.check_watchdog(wall)
        trips += 1
        loop.k += 5                             # 5 stamps missing: a restart each time
        loop.step(wall_ns=wall)
        wall += MS
        loop.step(wall_ns=wall)                 # re-armed
        wall += MS
        messages += s.take_messages()
    assert s.watchdog.trips == trips == 300 and s.stream_restarts == 300
    resumed = [t for _, t in messages if t.startswith('joint states resumed')]
    restarted = [t for _, t in messages if t.startswith('law arteaga_tang restarted')]
    tripped = [t for _, t in messages if t.startswith('watchdog: no valid joint state')]
    seconds_ = wall / 1e9
    for lines in (resumed, restarted, tripped):
        assert 1 <= len(lines) <= math.ceil(seconds_ / (MESSAGE_PERIOD_NS / 1e9)) + 1
    # every later line counts the ones suppressed before it: nothing is lost
    suppressed = [int(t.split('(')[-1].split()[0]) for t in resumed[1:]]
    assert all('more resumes since the last such message' in t for t in resumed[1:])
    assert len(resumed) + sum(suppressed) <= 300
    assert 300 - (len(resumed) + sum(suppressed)) < 300 / len(resumed)  # the last second's


def test_input_warnings_are_rate_limited_per_kind():
    s, _ = _session()
    texts = []
    for k in range(50):
        for names, position in ((['joint1'], [0.0]), (J, [0.0])):   # 'names', 'length'
            try:
                s.check(names, position, [0.0] * len(names), [], k * MS)
            except InvalidSample as exc:
                assert s.rejected(exc, k * 100 * MS) is None
        texts += [t for _, t in s.take_messages()]
    assert len(texts) == 2 * 5      # 5 s of wall time, 2 kinds
    assert s.validator.counts['names'] == s.validator.counts['length'] == 50
    assert texts[2].endswith('(9 more names rejections since the last such message)')


def test_safety_change_at_run_time():
    s, p = _session()
    p['safe_torque'] = [2.0, 0.5]
    p['watchdog.timeout'] = 0.02
    p['watchdog.mode'] = 'lockstep'
    s.set_safety(SafetyConfig.from_params(p))
    assert s.watchdog.timeout_ns == 20 * MS and s.lockstep
    assert s.safe_torque_now(0) == [2.0, 0.5] and s.safe_torques == 1
