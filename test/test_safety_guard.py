"""Divergence guard, ``~/reset`` and the controller's torque limit, with real processes."""
from __future__ import annotations

import signal

import numpy as np
import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]

CTRL = '/adaptive_controller'
MS = 1_000_000


_spin_until = harness.spin_until


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _safety(diags):
    out = []
    for arr in diags:
        for st in arr.status:
            if st.name == 'adaptive_controller: safety':
                out.append((st.level, st.message, {kv.key: kv.value for kv in st.values}))
    return out


def _set(node, values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                            for k, v in values.items()])
    res = harness.call_service(node, SetParameters, f'{CTRL}/set_parameters', req)
    assert all(r.successful for r in res.results), [r.reason for r in res.results]


def _reset(node):
    from std_srvs.srv import Trigger
    return harness.call_service(node, Trigger, f'{CTRL}/reset', Trigger.Request())


@pytest.mark.slow
def test_runaway_latches_fault_reset_restarts_the_law(launch, ros_node):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.laws import make_law
    from adaptive_control.nodes.common import labels_of
    from adaptive_control.config.files import merged_params
    from adaptive_control.timebase import seconds
    from adaptive_control.trajectory import Trajectory

    safe = [1.0, 0.2]
    # the samples are matched by their index on four topics, over some 20 000 lock-step
    # steps: a reader's queue deep enough for seconds of a test process that does not spin
    deep = harness.observe_qos(depth=50000)
    torques = harness.collect(ros_node, Float64MultiArray, '/joint_torques', qos=deep)
    theta = harness.collect(ros_node, Float64MultiArray, f'{CTRL}/theta_hat', qos=deep)
    internals = harness.collect(ros_node, Float64MultiArray, f'{CTRL}/internals', qos=deep)
    states = harness.collect(ros_node, JointState, '/joint_states', qos=deep)
    services = harness.service_node(ros_node)     # answers not queued behind the samples
    diags = harness.collect(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    ctrl = launch('controller', '--ros-args', '-p', f'safe_torque:={safe}', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'min_subscribers:=2',
                   name='sim_plant')
    assert _spin_until(ros_node, lambda: len(internals) > 300, 60), plant.output()
    res = _reset(services)
    assert res.success and 'nothing to reset' in res.message

    # a runaway s (a limit below |s|): FAULT, safe torque, the lock-step plant keeps stepping
    _set(services, {'guard.s_max': 1e-9})
    assert _spin_until(ros_node, lambda: any(m.startswith('FAULT') for _, m, _ in
                                             _safety(diags)), 10), ctrl.output()
    level, message, values = next(x for x in _safety(diags) if x[1].startswith('FAULT'))
    assert level == DiagnosticStatus.ERROR
    assert values['fault_signal'] in ('s_1', 's_2'), values
    assert abs(float(values['fault_value'])) > 1e-9 and 'guard.s_max' in message
    n = len(internals)
    # the torques and estimates of those samples too (they may reach this node after the
    # internals of the same samples)
    assert _spin_until(ros_node, lambda: min(len(internals), len(theta), len(torques)) > n + 200,
                       10), (len(internals), len(theta), len(torques))
    labels = labels_of(internals[0].layout)
    i_fault, i_stamp, i_dt = labels.index('fault'), labels.index('stamp'), labels.index('dt')
    f0 = next(i for i, m in enumerate(internals) if m.data[i_fault] == 1.0)
    assert all(list(t.data) == safe for t in torques[f0:n + 200])
    np.testing.assert_array_equal(theta[f0].data, theta[n + 199].data)   # frozen

    # reset while the limit still holds: cleared, restarted, latched again at once
    res = _reset(services)
    assert res.success and 'FAULT cleared' in res.message, res.message
    assert _spin_until(ros_node, lambda: (_safety(diags) or [(0, '', {})])[-1][2].get(
        'faults') == '2', 10), _safety(diags)[-1]

    # the limit back, reset: the law restarts at the next state with theta_hat kept
    _set(services, {'guard.s_max': 1000.0})
    res = _reset(services)
    assert res.success and 'theta_hat kept' in res.message, res.message
    n = len(internals)
    assert _spin_until(ros_node, lambda: len(internals) > n + 100 and
                       internals[-1].data[i_fault] == 0.0, 10)
    assert plant.stop(signal.SIGINT) == 0, plant.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    assert _spin_until(ros_node, lambda: min(len(theta), len(torques)) >= len(internals), 10), \
        (len(internals), len(theta), len(torques))
    out = ctrl.output()
    assert 'FAULT: s_' in out and 'Traceback' not in out
    j = max(i for i, m in enumerate(internals) if m.data[i_fault] == 1.0) + 1
    assert internals[j].data[i_dt] == 0.0
    np.testing.assert_array_equal(theta[j].data, theta[j - 1].data)
    assert list(torques[j].data) != safe
    # exactly the torque of a fresh law at that state, from the kept estimate
    p = merged_params(None, 'adaptive_controller')
    ns = round(internals[j].data[i_stamp] * 1e9)
    state = next(m for m in states if _stamp_ns(m) == ns)
    law = make_law('arteaga_tang', p)
    q, q_dot = np.array(state.position), np.array(state.velocity)
    law.reset(q, q_dot, theta_hat=np.array(theta[j - 1].data))
    t = seconds(ns)
    tau = law.update(t, q, q_dot, Trajectory.from_params(p).evaluate(t), 0.0,
                     tau_applied=np.array(state.effort))
    np.testing.assert_allclose(torques[j].data, tau, rtol=0, atol=1e-9)


def test_clip_torque_limits_what_is_published(launch, ros_node):
    """Tomei with the paper's gains demands more than tau_max.

    With ``clip_torque`` the controller publishes the saturated torque (what the plant
    applies), the demand is in the internals, and nothing faults.
    """
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labels_of

    torques = harness.collect(ros_node, Float64MultiArray, '/joint_torques')
    internals = harness.collect(ros_node, Float64MultiArray, f'{CTRL}/internals')
    states = harness.collect(ros_node, JointState, '/joint_states')
    ctrl = launch('controller', '--ros-args', '-p', 'law:=tomei', '-p', 'clip_torque:=true',
                  name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.2',
                   '-p', 'min_subscribers:=2', name='sim_plant')
    assert _spin_until(ros_node, lambda: plant.returncode is not None and len(internals) >= 201
                       and len(states) >= 201, 60), plant.output()
    assert plant.returncode == 0
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    tau = np.array([m.data for m in torques[:201]])
    labels = labels_of(internals[0].layout)
    demand = np.array([[m.data[labels.index('tau_cmd_1')], m.data[labels.index('tau_cmd_2')]]
                       for m in internals[:201]])
    tau_max = np.array([150.0, 15.0])
    assert np.abs(demand[:, 1]).max() > tau_max[1], 'tomei demands more than tau_max'
    np.testing.assert_array_equal(tau, np.clip(demand, -tau_max, tau_max))
    effort = np.array([m.effort for m in states[1:201]])
    np.testing.assert_array_equal(effort, tau[:200])      # the plant applied exactly that
    assert all(m.data[labels.index('fault')] == 0.0 for m in internals)
    assert 'torques clipped 0' not in ctrl.output()
