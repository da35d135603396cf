"""Watchdog and process faults with the real processes.

- silence on ``/joint_states`` -> the safe torque and an ERROR diagnostic within the timeout;
  the law resumes without integrating over the gap (estimate kept, dt = 0, exactly the
  torque of a fresh law at that state);
- kill the plant (real time) -> the controller's watchdog fires (reaction time measured);
- kill the controller mid-run -> the plant applies zero torque (its torque timeout); a new
  controller process -> tracking resumes;
- kill the plant in lock-step -> no torque unasked, an ERROR after the lock-step timeout; a
  restarted plant (stamps from 0 again) is answered at once.
"""
from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]

CTRL = '/adaptive_controller'
J = ['joint1', 'joint2']
MS = 1_000_000


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


spin_until = harness.spin_until


spin_for = harness.spin_for


def _timed(node, msg_type, topic, qos=None):
    """Collect ``(monotonic receive time, msg)`` pairs."""
    out: list = []
    node.create_subscription(msg_type, topic, lambda m: out.append((time.monotonic(), m)),
                             harness.observe_qos() if qos is None else qos)
    return out


def _safety(diags):
    """Return every ``adaptive_controller: safety`` status received, oldest first.

    As ``(receive time, level, message, values)``.
    """
    out = []
    for t, arr in diags:
        for st in arr.status:
            if st.name == 'adaptive_controller: safety':
                out.append((t, st.level, st.message, {kv.key: kv.value for kv in st.values}))
    return out


def _matched(node, timeout=30.0):
    subs = [s for s in node.subscriptions if s.topic_name != '/parameter_events']
    pubs = list(node.publishers)
    return spin_until(node, lambda: all(s.get_publisher_count() > 0 for s in subs) and
                      all(p.get_subscription_count() > 0 for p in pubs
                          if p.topic_name == '/joint_states'), timeout, period=0.05)


#: the first state after the silence (stamp in ms): 501 ms after the last one before it
RESUME = 860


def test_silence_trips_watchdog_and_resume_does_not_integrate_the_gap(launch, ros_node):
    """The test node plays a 1 kHz plant, falls silent for 0.5 s, then goes on.

    The silence is long against the 5 ms watchdog, so that a controller descheduled for a
    while on a loaded machine still sees it before the next state (a 60 ms silence was once
    answered as one long step); ``input_limits.max_stamp_gap`` admits the 0.5 s jump.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.laws import make_law
    from adaptive_control.nodes.common import labels_of
    from adaptive_control.config.files import merged_params
    from adaptive_control.timebase import seconds
    from adaptive_control.trajectory import Trajectory

    safe = [2.0, 0.5]
    torques = _timed(ros_node, Float64MultiArray, '/joint_torques')
    theta = harness.collect(ros_node, Float64MultiArray, f'{CTRL}/theta_hat')
    internals = harness.collect(ros_node, Float64MultiArray, f'{CTRL}/internals')
    diags = _timed(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    pub = ros_node.create_publisher(JointState, '/joint_states', harness.observe_qos())
    ctrl = launch('controller', '--ros-args', '-p', 'skip_stale:=false', '-p',
                  'watchdog.mode:=realtime', '-p', f'safe_torque:={safe}', '-p',
                  'diagnostics_period:=0.2', '-p', 'input_limits.max_stamp_gap:=1.0',
                  name='controller')
    assert _matched(ros_node), ctrl.output()
    spin_for(ros_node, 0.3)

    p = merged_params(None, 'adaptive_controller')
    traj = Trajectory.from_params(p)
    sent = {}

    def send(k):
        t = k * 1e-3
        ref = traj.evaluate(t)
        msg = JointState(name=J, position=(ref.q_d + 0.02).tolist(),
                         velocity=(ref.q_d_dot - 0.1).tolist(), effort=[1.0, 0.1])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * MS, 1_000_000_000)
        pub.publish(msg)
        sent[k * MS] = msg
        return time.monotonic()

    for k in range(300, 360):                        # 60 states, ~1 kHz
        t_last = send(k)
        spin_for(ros_node, 0.001)
    spin_for(ros_node, 0.5)                  # silence: 0.5 s
    for k in range(RESUME, RESUME + 20):             # stamps 501 ms ahead: states were missed
        send(k)
        spin_for(ros_node, 0.001)
    assert spin_until(ros_node, lambda: len(internals) >= 80, 10), ' '.join(
        str(round(m.data[labels_of(m.layout).index('stamp')] * 1e3)) for m in internals) \
        + '\n' + ctrl.output()
    spin_for(ros_node, 0.3)
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    out = ctrl.output()
    assert 'Traceback' not in out, out

    # the safe torque came within the timeout after the last state, and was kept alive
    after = [(t, list(m.data)) for t, m in torques if t > t_last]
    safe_times = [t for t, d in after if d == safe]
    assert safe_times, (after[:5], out)
    reaction_ms = (safe_times[0] - t_last) * 1e3
    assert 5.0 <= reaction_ms < 500.0, reaction_ms
    assert len(safe_times) >= 3, 'a non-zero safe torque is re-published while stale'
    # marked as answering no state (a second, empty layout dimension); answers are not
    for _, m in torques:
        marks = [d.label for d in m.layout.dim[1:]]
        assert marks == (['watchdog_safe_torque'] if list(m.data) == safe else []), marks
    # the ERROR diagnostic, at once
    stale = [s for s in _safety(diags) if s[2].startswith('STALE')]
    assert stale and stale[0][1] == DiagnosticStatus.ERROR, _safety(diags)
    own_ms = float(stale[0][3]['watchdog_reaction_last_ms'])
    assert 5.0 <= own_ms < 500.0
    print(f'\nwatchdog (5 ms): safe torque received {reaction_ms:.1f} ms after the last state '
          f'was published; the controller measured {own_ms:.2f} ms since its last valid state')
    # resumed: a status that is not STALE follows (not necessarily the next one: a periodic
    # report may fall inside the 60 ms silence and say STALE once more before the resume)
    later = [x for x in _safety(diags) if x[0] > stale[0][0]]
    assert any(x[3]['state'] != 'STALE' for x in later), later

    # the first answer after the gap: estimate kept, dt = 0, the torque of a fresh law there
    labels = labels_of(internals[0].layout)
    i_stamp, i_dt = labels.index('stamp'), labels.index('dt')
    j = next(i for i, m in enumerate(internals) if round(m.data[i_stamp] * 1e9) == RESUME * MS)
    assert internals[j].data[i_dt] == 0.0
    assert round(internals[j - 1].data[i_stamp] * 1e9) == 359 * MS
    theta_hat = np.array([m.data for m in theta])
    np.testing.assert_array_equal(theta_hat[j], theta_hat[j - 1])
    assert np.abs(theta_hat[j - 1] - theta_hat[0]).max() > 1e-6   # it had been adapting
    state = sent[RESUME * MS]
    law = make_law('arteaga_tang', p)
    q, q_dot = np.array(state.position), np.array(state.velocity)
    law.reset(q, q_dot, theta_hat=theta_hat[j - 1])
    t = seconds(RESUME * MS - 300 * MS)   # the controller's time counts from its first state
    tau = law.update(t, q, q_dot, traj.evaluate(t), 0.0, tau_applied=np.array(state.effort))
    resumed = [d for tm, d in after if d != safe and tm > safe_times[0]]
    np.testing.assert_allclose(resumed[0], tau, rtol=0, atol=1e-9)
    assert 'law arteaga_tang restarted at the current state' in out


@pytest.mark.slow
def test_kill_plant_realtime_watchdog_fires(launch, ros_node):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    states = _timed(ros_node, JointState, '/joint_states')
    torques = _timed(ros_node, Float64MultiArray, '/joint_torques')
    diags = _timed(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    ctrl = launch('controller', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=realtime', '-p', 'min_subscribers:=2',
                   name='sim_plant')
    assert spin_until(ros_node, lambda: len(states) > 1000, 60), plant.output()
    plant.kill()                                      # SIGKILL: no goodbye
    assert plant.returncode == -signal.SIGKILL
    assert spin_until(ros_node, lambda: any(
        s[2].startswith('STALE') for s in _safety(diags)), 10), ctrl.output()
    spin_for(ros_node, 0.2)
    t_last = states[-1][0]
    zero = [t for t, m in torques if t > t_last and list(m.data) == [0.0, 0.0]]
    assert zero, 'the safe torque (zero) after the plant died'
    stale = next(s for s in _safety(diags) if s[2].startswith('STALE'))
    assert stale[1] == DiagnosticStatus.ERROR and stale[3]['watchdog_mode'] == 'realtime'
    own_ms = float(stale[3]['watchdog_reaction_last_ms'])
    seen_ms = (zero[0] - t_last) * 1e3
    assert 5.0 <= own_ms < 500.0 and seen_ms < 500.0, (own_ms, seen_ms)
    assert ctrl.running(), 'the controller survives its plant'
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    assert 'watchdog: no valid joint state' in ctrl.output()
    print(f'\nplant SIGKILLed: the controller published the safe torque {own_ms:.2f} ms after '
          f'its last state (observer: zero torque {seen_ms:.1f} ms after the last state)')


def _tracking_error_deg(states, refs):
    by_stamp = {_stamp_ns(m): m for _, m in states}
    out = []
    for t, r in refs:
        s = by_stamp.get(_stamp_ns(r))
        if s is not None:
            out.append((t, _stamp_ns(r), float(np.degrees(np.abs(
                np.array(s.position) - np.array(r.position))).max())))
    return out


@pytest.mark.slow
def test_kill_controller_plant_holds_zero_torque_restart_resumes(launch, ros_node):
    from sensor_msgs.msg import JointState

    states = _timed(ros_node, JointState, '/joint_states')
    refs = _timed(ros_node, JointState, f'{CTRL}/reference')
    ctrl = launch('controller', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=realtime', '-p', 'min_subscribers:=2',
                   name='sim_plant')
    assert spin_until(ros_node, lambda: len(states) > 1200, 60), plant.output()
    ctrl.kill()                                       # SIGKILL mid-run
    t_kill = time.monotonic()
    # the plant's torque timeout (20 ms): zero torque applied from then on (waited for as a
    # count of states: a loaded plant falls behind the wall clock, and this process may take
    # states published before the timeout a while after the kill)

    def zero(m):
        return list(m.effort) == [0.0, 0.0]

    def after_kill():
        return [m for t, m in states if t > t_kill + 0.1]
    assert spin_until(ros_node, lambda: sum(map(zero, after_kill())) > 100, 20), \
        len(after_kill())
    late = after_kill()
    first_zero = next(i for i, m in enumerate(late) if zero(m))
    # once zero, zero for good (no controller answers); before it only a short backlog
    torqued = [list(m.effort) for m in late[first_zero:] if not zero(m)]
    assert not torqued, torqued[:3]
    assert first_zero < 100, [list(m.effort) for m in late[:3]]
    assert 'no torque for more than 20 ms: applying zero torque' in plant.output()
    # a new controller process: a fresh law at the current state, tracking resumes
    n_refs = len(refs)
    ctrl2 = launch('controller', name='controller')
    assert spin_until(ros_node, lambda: len(refs) > n_refs + 2500, 60), ctrl2.output()
    assert plant.stop(signal.SIGINT) == 0, plant.output()
    assert ctrl2.stop(signal.SIGINT) == 0, ctrl2.output()
    err = _tracking_error_deg(states, refs[n_refs:])
    assert len(err) > 2000
    first = err[0][2]
    t_end = err[-1][0]
    final = max(e for t, _, e in err if t > t_end - 0.3)
    # the arm fell under zero torque: at the restart it is away from where it was at the kill
    # (the new controller's time counts from its own first state: its reference starts at
    # q_d(0) again, so the error at the restart says nothing about the fall)
    q_kill = np.array(next(m for t, m in reversed(states) if t <= t_kill).position)
    by_stamp = {_stamp_ns(m): m for _, m in states}
    q_restart = np.array(by_stamp[err[0][1]].position)
    fall = float(np.degrees(np.abs(q_restart - q_kill)).max())
    assert fall > 5.0, f'the arm had fallen away from its posture at the kill ({fall:.1f} deg)'
    assert final < 1.0, f'tracking resumed: |q - q_d| {first:.1f} -> {final:.3f} deg'
    # torque applied again: the states of the last 0.3 s of the run by their stamps (not by
    # when this process took them: at load 8 it may take a backlog of old states late)
    last = err[-1][1]
    efforts = [m for ns, m in by_stamp.items() if last - 300_000_000 < ns <= last]
    assert len(efforts) > 100 and any(abs(m.effort[0]) > 1.0 for m in efforts), \
        [list(m.effort) for m in efforts[-3:]]
    print(f'\ncontroller SIGKILLed: zero torque from the plant after its 20 ms timeout; '
          f'restarted controller: max |q - q_d| {first:.1f} deg at restart -> {final:.3f} deg '
          f'{err[-1][0] - err[0][0]:.1f} s later')


@pytest.mark.slow
def test_kill_plant_lockstep_no_torque_unasked_restart_answered(launch, ros_node):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    states = _timed(ros_node, JointState, '/joint_states')
    torques = _timed(ros_node, Float64MultiArray, '/joint_torques')
    diags = _timed(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    ctrl = launch('controller', '--ros-args', '-p', 'watchdog.lockstep_timeout:=0.3',
                  name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'min_subscribers:=2',
                   name='sim_plant')
    assert spin_until(ros_node, lambda: len(states) > 500, 60), plant.output()
    plant.kill()
    t_kill = time.monotonic()
    assert spin_until(ros_node, lambda: any(
        s[2].startswith('STALE') for s in _safety(diags)), 10), ctrl.output()
    stale = next(s for s in _safety(diags) if s[2].startswith('STALE'))
    assert stale[3]['watchdog_mode'] == 'lockstep' and 'no torque' in stale[2], stale
    assert 0.3 <= float(stale[3]['watchdog_reaction_last_ms']) * 1e-3 < 5.0
    spin_for(ros_node, 0.3)
    # one torque per state, none unasked (an extra torque would desynchronise lock-step)
    assert len([1 for t, _ in torques if t > t_kill + 0.05]) == 0
    # (the last state may have reached this observer but not the controller)
    assert len(states) - 1 <= len(torques) <= len(states), (len(torques), len(states))
    # a new lock-step plant counts from sample 0 again: answered at once, runs to its end
    n0 = len(states)
    plant2 = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.3',
                    '-p', 'min_subscribers:=2', '-p', 'lockstep_retry:=0.3', name='sim_plant')
    assert spin_until(ros_node, lambda: plant2.returncode is not None, 60), plant2.output()
    assert plant2.returncode == 0, plant2.output()
    spin_for(ros_node, 0.3)
    # (its first state may be published again: the controller's torque writer can still be
    # matching the new plant's reader when sample 0 goes out; the plant's retry covers that)
    stamps = [_stamp_ns(m) for _, m in states[n0:]]
    assert sorted(set(stamps)) == [k * MS for k in range(301)], stamps[:5]
    done = harness.summary(plant2.ros_log_dir, 'sim_plant')
    assert (done['end'], done['states_published']) == ('duration', 301), done
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    out = ctrl.output()
    assert 'in lock-step' in out and 'restarted at the current state' in out, out
    assert not math.isnan(float(stale[3]['watchdog_reaction_last_ms']))
