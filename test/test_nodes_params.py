"""Laws and gains by ROS parameter through the real parameter services.

- a runtime law swap (rcl_interfaces/SetParameters) takes effect at the next sample, carries
  theta_hat over and gives exactly the torque the new law implies at that state;
- invalid values are rejected with a reason the caller sees, and nothing changes;
- atomic multi-parameter updates apply whole or not at all;
- a bad params file fails at start-up naming the parameter and the file (exit code 2).
"""
from __future__ import annotations

import signal

import numpy as np
import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]

CTRL = '/adaptive_controller'


def _param(name, value):
    from rclpy.parameter import Parameter
    return Parameter(name, value=value).to_parameter_msg()


def set_params(node, params: dict, atomically=False):
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically
    msgs = [_param(k, v) for k, v in params.items()]
    if atomically:
        res = harness.call_service(node, SetParametersAtomically,
                                   f'{CTRL}/set_parameters_atomically',
                                   SetParametersAtomically.Request(parameters=msgs))
        return [res.result]
    res = harness.call_service(node, SetParameters, f'{CTRL}/set_parameters',
                               SetParameters.Request(parameters=msgs))
    return list(res.results)


def get_params(node, names):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    res = harness.call_service(node, GetParameters, f'{CTRL}/get_parameters',
                               GetParameters.Request(names=list(names)))
    return [parameter_value_to_python(v) for v in res.values]


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.slow
def test_runtime_law_swap_and_rejected_values(launch, ros_node):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.laws import make_law
    from adaptive_control.nodes.common import labels_of
    from adaptive_control.config.files import merged_params
    from adaptive_control.timebase import seconds
    from adaptive_control.trajectory import Trajectory

    # samples matched by index over a lock-step run: readers that lose none while the test
    # process does not spin, and the service calls from a node of their own
    deep = harness.observe_qos(depth=50000)
    theta = harness.collect(ros_node, Float64MultiArray, f'{CTRL}/theta_hat', qos=deep)
    internals = harness.collect(ros_node, Float64MultiArray, f'{CTRL}/internals', qos=deep)
    torques = harness.collect(ros_node, Float64MultiArray, '/joint_torques', qos=deep)
    states = harness.collect(ros_node, JointState, '/joint_states', qos=deep)
    services = harness.service_node(ros_node)
    ctrl = launch('controller', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'min_subscribers:=2',
                   name='sim_plant')
    assert harness.spin_until(ros_node, lambda: len(theta) > 150, 60), \
        (plant.output(), ctrl.output())

    # --- rejected values: the reason names the problem; nothing changes ----------------------
    bad = [
        ({'law': 'no_such_law'}, 'unknown law'),
        ({'arteaga_tang.rho1': 2.0}, 'rho1'),                # range allows 2.0; the law: > 2
        ({'arteaga_tang.rho1': 1.0}, 'rho1'),                # the descriptor range
        ({'bounds.m': [0.0, 0.0, 0.0]}, 'bounds.m'),
        ({'K_p': [-1.0, 50.0]}, 'K_p'),
        ({'trajectory.k_e': [0.0, 1.8]}, 'trajectory.k_e'),
        ({'arteaga_tang.lambda': 'fast'}, 'type'),
        ({'tomei.k_s': float('nan')}, 'k_s'),
    ]
    for values, needle in bad:
        (res,) = set_params(services, values)
        assert not res.successful, values
        assert needle in res.reason, (values, res.reason)
    # atomic: one bad value rejects the whole set
    (res,) = set_params(services, {'K_p': [100.0, 40.0], 'Lambda': [0.0, 1.0]}, atomically=True)
    assert not res.successful and 'Lambda' in res.reason
    assert get_params(services, ['law', 'K_p']) == ['arteaga_tang', [150.0, 50.0]]

    # --- the swap -----------------------------------------------------------------------------
    (res,) = set_params(services, {'law': 'tomei'})
    assert res.successful, res.reason
    assert get_params(services, ['law']) == ['tomei']
    p = merged_params(None, 'adaptive_controller')
    tomei_labels = list(make_law('tomei', p).signal_names)
    n_before = len(internals)
    assert harness.spin_until(
        ros_node, lambda: any(labels_of(m.layout)[:len(tomei_labels)] == tomei_labels
                              for m in internals[n_before:]) and len(theta) > len(internals) - 5
        and len(internals) > n_before + 50, 30), plant.output()
    # a gain of the new law, changed atomically with a common gain
    (res,) = set_params(services, {'tomei.k_s': 10.0, 'K_p': [140.0, 45.0]}, atomically=True)
    assert res.successful, res.reason
    assert get_params(services, ['tomei.k_s', 'K_p']) == [10.0, [140.0, 45.0]]
    harness.spin_for(ros_node, 0.3)
    assert plant.stop(signal.SIGINT) == 0, plant.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    assert 'law swaps 1' in ctrl.output()

    # the sample of the swap: first internals message with the new law's labels
    j = next(i for i, m in enumerate(internals)
             if labels_of(m.layout)[:len(tomei_labels)] == tomei_labels)
    assert j > 100
    i_stamp = labels_of(internals[j].layout).index('stamp')
    stamps = [round(m.data[labels_of(m.layout).index('stamp')] * 1e9) for m in internals]
    assert stamps == [k * 1_000_000 for k in range(len(stamps))]  # none lost, in order
    theta_hat = np.array([m.data for m in theta[:len(internals)]])
    # theta_hat carries over: the new law starts from the old estimate
    np.testing.assert_allclose(theta_hat[j], theta_hat[j - 1], rtol=0, atol=1e-12)
    assert np.linalg.norm(theta_hat[j - 1]) > 1e-3
    # the torque at the swap is exactly the new law's, reset at that state
    ns_j = round(internals[j].data[i_stamp] * 1e9)
    state = next(m for m in states if _stamp_ns(m) == ns_j)
    law = make_law('tomei', p)
    q, q_dot = np.array(state.position), np.array(state.velocity)
    law.reset(q, q_dot, theta_hat=theta_hat[j - 1])
    t = seconds(ns_j)
    tau = law.update(t, q, q_dot, Trajectory.from_params(p).evaluate(t), 0.0,
                     tau_applied=np.array(state.effort))
    np.testing.assert_allclose(np.array(torques[j].data), tau, rtol=0, atol=1e-9)


def test_parameter_descriptors(launch, ros_node):
    """Every parameter of the schema is declared with its descriptor.

    Type, description with the unit, ROS range, the validators in ``additional_constraints``.
    """
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters, ListParameters

    from adaptive_control.laws import LAW_NAMES
    from adaptive_control.config.controller import SCHEMA
    from adaptive_control.config.files import merged_params

    ctrl = launch('controller', name='controller')
    assert harness.wait_for_node(ros_node, 'adaptive_controller', 20), ctrl.output()
    names = harness.call_service(ros_node, ListParameters, f'{CTRL}/list_parameters',
                                 ListParameters.Request()).result.names
    expected = set(merged_params(None, 'adaptive_controller'))
    assert expected <= set(SCHEMA.names) <= set(names), set(SCHEMA.names) - set(names)
    asked = ['arteaga_tang.rho1', 'law', 'K_p', 'watchdog.timeout', 'noise.seed']
    res = harness.call_service(ros_node, DescribeParameters, f'{CTRL}/describe_parameters',
                               DescribeParameters.Request(names=asked[:4]))
    rho1, law, k_p, timeout = res.descriptors
    assert 'rho' in rho1.description and rho1.floating_point_range
    assert rho1.floating_point_range[0].from_value == 2.0
    assert rho1.additional_constraints == 'in [2, 1e+09]; > 2'
    assert law.type == ParameterType.PARAMETER_STRING
    assert law.additional_constraints == 'one of ' + ', '.join(LAW_NAMES)    # all 7 laws
    assert k_p.type == ParameterType.PARAMETER_DOUBLE_ARRAY and k_p.description
    assert k_p.additional_constraints == 'one per joint; > 0'
    assert timeout.description.endswith('[s]') and not timeout.read_only
    assert timeout.floating_point_range[0].from_value == 1.0e-4
    assert ctrl.stop(signal.SIGINT) == 0


BAD_FILES = [
    # (node, yaml text, strings the error must contain)
    ('controller', 'adaptive_controller:\n  ros__parameters:\n    arteaga_tang:\n'
                   '      rho1: 1.5\n', ['arteaga_tang.rho1']),
    ('controller', 'adaptive_controller:\n  ros__parameters:\n    arteaga_tang:\n'
                   '      rho1: 2.0\n', ['arteaga_tang.rho1', '> 2']),
    ('controller', 'adaptive_controller:\n  ros__parameters:\n    law: pid\n', ["'law'", 'pid']),
    ('controller', 'adaptive_controller:\n  ros__parameters:\n    K_p: [1.0, 2.0, 3.0]\n',
     ['K_p']),
    ('controller', 'adaptive_controller:\n  ros__parameters:\n    rate: 1000\n', ['rate']),
    ('controller', 'adaptive_controller:\n  ros__parameters:\n    law: [unclosed\n', []),
    ('sim_plant', 'sim_plant:\n  ros__parameters:\n    mode: turbo\n', ["'mode'", 'turbo']),
    ('sim_plant', 'sim_plant:\n  ros__parameters:\n    q0: [0.0]\n', ["'q0'"]),
    ('sim_plant', '/**:\n  ros__parameters:\n    tau_max: [150.0, -1.0]\n', ['tau_max']),
]


@pytest.mark.parametrize('exe,text,needles', BAD_FILES,
                         ids=[f'{e}-{i}' for i, (e, _, _) in enumerate(BAD_FILES)])
def test_bad_params_file_fails_at_startup(launch, tmp_path, exe, text, needles):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    harness.assert_params_file_rejected(launch, exe, path, needles)


def test_the_arm_template_as_a_params_file_names_the_params_command(launch):
    """``config/arm.yaml`` is a template: given as a params file, the error says what to do."""
    from adaptive_control.config.files import config_dir
    harness.assert_params_file_rejected(launch, 'controller', config_dir() / 'arm.yaml',
                                        ['bandwidth.K_p', 'adaptive-control params --robot'])


def test_missing_params_file(launch, tmp_path):
    path = tmp_path / 'nowhere.yaml'
    proc = launch('controller', '--ros-args', '--params-file', str(path), name='controller')
    assert proc.wait(30) == 2
    assert str(path) in proc.output() and 'Traceback' not in proc.output()


def test_bad_override_names_its_source(launch, tmp_path):
    """A bad ``-p`` value is reported as the command line's, a bad file value as the file's.

    Even when both are given.
    """
    from adaptive_control.config.files import default_params_file

    shipped = str(default_params_file())
    cases = [
        # (arguments after --ros-args, the start of the error: it names the source)
        (['--params-file', shipped, '-p', 'output:=x'],
         "invalid parameter (command line: -p output:=x): unknown parameter 'output'"),
        (['--params-file', shipped, '-p', 'adaptive_controller:arteaga_tang.rho1:=1.5'],
         'invalid parameter (command line: -p adaptive_controller:arteaga_tang.rho1:=1.5): '
         "parameter 'arteaga_tang.rho1'"),
        (['--params-file', shipped, '-p', 'K_p:=[150, 50]'], None),   # see below
        (['--params-file', shipped, '-p', 'watchdog.mode:=maybe'],
         "invalid parameter (command line: -p watchdog.mode:=maybe): parameter 'watchdog.mode'"),
    ]
    bad = tmp_path / 'bad.yaml'
    bad.write_text('adaptive_controller:\n  ros__parameters:\n    watchdog:\n'
                   '      timeout: -1.0\n')
    cases.append((['--params-file', shipped, '--params-file', str(bad), '-p', 'law:=tomei'],
                  f"invalid parameter (params file: {bad}): parameter 'watchdog.timeout'"))
    for args, needle in cases:
        proc = launch('controller', '--ros-args', *args, name='controller')
        if needle is None:
            # a plain -p is a /** entry: the file's own adaptive_controller section wins in
            # ROS; the controller says so and starts with the file's value
            assert proc.wait_for_output('has no effect', 30), proc.output()
            assert "write -p adaptive_controller:K_p:=..." in proc.output()
            assert proc.stop(signal.SIGINT) == 0, proc.output()
            continue
        assert proc.wait(30) == 2, proc.output()
        out = proc.output()
        assert needle in out, (needle, out)
        assert 'Traceback' not in out
        if 'command line' in needle:
            assert 'params file' not in out, out
