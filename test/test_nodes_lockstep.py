"""Lock-step through the real ROS graph equals the reference simulator.

sim_plant (lockstep) and the controller run as processes on an isolated domain; the test node
records every torque, estimate, state, reference and clock message and compares them with
:func:`adaptive_control.simulate.simulate` at the same rate (same law, gains, trajectory and
initial state): equal to 1e-9 (in practice bit for bit).
"""
from __future__ import annotations

import signal

import numpy as np
import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DURATION = 0.4          # simulated seconds: N + 1 = 401 samples
RATE = 1000.0


def _subscribe_all(node):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    return {
        'torques': harness.collect(node, Float64MultiArray, '/joint_torques'),
        'theta_hat': harness.collect(node, Float64MultiArray, '/adaptive_controller/theta_hat'),
        'states': harness.collect(node, JointState, '/joint_states'),
        'reference': harness.collect(node, JointState, '/adaptive_controller/reference'),
        'internals': harness.collect(node, Float64MultiArray, '/adaptive_controller/internals'),
        'clock': harness.collect(node, Clock, '/clock'),
    }


def _wait_matched(node, timeout=20.0):
    """Every subscription of the test node is matched with its publisher."""
    subs = [s for s in node.subscriptions if s.topic_name not in ('/parameter_events',)]
    return harness.spin_until(node, lambda: all(s.get_publisher_count() > 0 for s in subs),
                              timeout, period=0.05)


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def run_lockstep(launch, ros_node, law: str, duration: float, composed_params=None):
    """Start controller + plant in lock-step, collect everything; return (data, procs).

    ``composed_params``: a path for a params file; then both nodes run as one process (the
    ``composed`` executable) and the returned ``ctrl`` is that process too.
    """
    data = _subscribe_all(ros_node)
    if composed_params is not None:
        # one process: per-node values in a params file (a -p override reaches both nodes)
        composed_params.write_text(
            'sim_plant:\n  ros__parameters:\n    mode: lockstep\n'
            f'    duration: {float(duration)}\n    min_subscribers: 2\n'
            f'adaptive_controller:\n  ros__parameters:\n    law: {law}\n')
        plant = launch('composed', '--ros-args', '--params-file', str(composed_params),
                       name='composed')
        ctrl = plant
    else:
        ctrl = launch('controller', '--ros-args', '-p', f'law:={law}', name='controller')
        # the test node observes /joint_states too: the plant waits for 2 matched readers
        plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p',
                       f'duration:={duration}', '-p', 'min_subscribers:=2', name='sim_plant')
    assert _wait_matched(ros_node), (ctrl.output(), plant.output())
    code = None
    n = int(round(duration * RATE)) + 1
    ok = harness.spin_until(ros_node, lambda: plant.returncode is not None and all(
        len(data[k]) >= n for k in ('torques', 'theta_hat', 'states', 'reference', 'clock')),
        90.0)
    code = plant.wait(5)
    first = {k: (_stamp_ns(v[0]) if v and hasattr(v[0], 'header') else None)
             for k, v in data.items()}
    assert ok, ({k: len(v) for k, v in data.items()}, first, plant.output()[-3000:],
                ctrl.output()[-3000:])
    return data, ctrl, plant, code


def test_lockstep_equals_reference_simulator(launch, ros_node):
    data, ctrl, plant, code = run_lockstep(launch, ros_node, 'arteaga_tang', DURATION)
    assert code == 0, plant.output()
    assert harness.summary(plant.ros_log_dir, 'sim_plant')['end'] == 'duration'
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    _assert_equals_simulator(data)


def test_composed_lockstep_equals_reference_simulator(launch, ros_node, tmp_path):
    """The same run with plant and controller in one process (``composed``).

    It exits 0 by itself when the plant's duration is reached.
    """
    data, _, proc, code = run_lockstep(launch, ros_node, 'arteaga_tang', DURATION,
                                       composed_params=tmp_path / 'composed.yaml')
    assert code == 0, proc.output()
    # one process, two run summaries
    assert harness.summary(proc.ros_log_dir, 'sim_plant')['end'] == 'duration'
    assert harness.summary(proc.ros_log_dir, 'adaptive_controller')['samples_published'] > 0
    _assert_equals_simulator(data)


def _assert_equals_simulator(data):
    from adaptive_control.robots.closed_form import PARAM_NAMES
    from adaptive_control.nodes.common import labels_of
    from adaptive_control.config.files import merged_params
    from adaptive_control.simulate import simulate

    p_ctrl = merged_params(None, 'adaptive_controller')
    p_plant = merged_params(None, 'sim_plant')
    run = simulate('arteaga_tang', p_ctrl, DURATION, RATE, saturate=bool(p_plant['saturate']),
                   plant_params=p_plant)
    n = len(run.t)
    assert n == int(round(DURATION * RATE)) + 1
    # exactly one answer per sample, in order
    assert len(data['torques']) == n and len(data['theta_hat']) == n
    assert labels_of(data['torques'][0].layout) == ['tau_joint1', 'tau_joint2']
    assert labels_of(data['theta_hat'][0].layout) == list(PARAM_NAMES)
    tau = np.array([m.data for m in data['torques']])
    theta_hat = np.array([m.data for m in data['theta_hat']])
    np.testing.assert_allclose(tau, run.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(theta_hat, run.theta_hat, rtol=0, atol=1e-9)
    # the estimate moved (the comparison is not between two constant vectors)
    assert np.ptp(theta_hat, axis=0).max() > 1e-3

    states = data['states'][:n]
    q = np.array([m.position for m in states])
    np.testing.assert_allclose(q, run.q, rtol=0, atol=1e-9)
    effort = np.array([m.effort for m in states])
    np.testing.assert_array_equal(effort[0], [0.0, 0.0])
    np.testing.assert_allclose(effort[1:], run.tau_applied[:-1], rtol=0, atol=1e-9)
    ref = data['reference'][:n]
    np.testing.assert_allclose(np.array([m.position for m in ref]), run.q_d, rtol=0, atol=1e-12)
    internals = data['internals'][0]
    assert labels_of(internals.layout)[:len(run.signals)] == list(run.signals)


def test_joint_state_contents_stamps_and_clock(launch, ros_node):
    from adaptive_control.timebase import period_ns

    data, ctrl, plant, code = run_lockstep(launch, ros_node, 'arteaga_tang', 0.1)
    assert code == 0, plant.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    T = period_ns(RATE)
    states = data['states']
    assert len(states) == 101
    for k, m in enumerate(states):
        assert list(m.name) == ['joint1', 'joint2']
        assert len(m.position) == len(m.velocity) == len(m.effort) == 2
        assert _stamp_ns(m) == k * T
        assert all(np.isfinite(m.position)) and all(np.isfinite(m.velocity))
    # /clock runs in lock-step with the states; the reference answers each state's stamp
    assert [c.clock.sec * 10**9 + c.clock.nanosec for c in data['clock']] == \
        [k * T for k in range(101)]
    assert [_stamp_ns(m) for m in data['reference']] == [k * T for k in range(101)]
    assert list(data['reference'][0].name) == ['joint1', 'joint2']
    # internals carry the stamp of the state they answer
    from adaptive_control.nodes.common import labels_of
    labels = labels_of(data['internals'][0].layout)
    i_stamp = labels.index('stamp')
    assert [m.data[i_stamp] for m in data['internals'][:101]] == \
        pytest.approx([k * T * 1e-9 for k in range(101)], abs=1e-12)
