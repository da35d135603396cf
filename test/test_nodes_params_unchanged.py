"""Setting controller parameters to the values they have is a no-op: no law restart, no log.

``ros2 param load FILE`` sets every parameter of the file (one ``SetParameters`` call, not
atomic). With the values the controller already has -- here those of the shipped params file,
which it started with -- nothing may change: no law swap at the next sample, no "gains
changed" or "law :=" line; a value that does change still applies and logs once.
"""
from __future__ import annotations

import signal

import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]

CTRL = '/adaptive_controller'


def _set(node, params: dict):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    msgs = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
    res = harness.call_service(node, SetParameters, f'{CTRL}/set_parameters',
                               SetParameters.Request(parameters=msgs))
    return list(res.results)


def _applied(output: str) -> list[str]:
    return [line for line in output.splitlines()
            if 'gains changed' in line or 'law :=' in line]


@pytest.mark.slow
def test_unchanged_values_are_a_no_op(launch, ros_node):
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.config.files import merged_params

    theta = harness.collect(ros_node, Float64MultiArray, f'{CTRL}/theta_hat')
    ctrl = launch('controller', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: len(theta) > 100, 60), \
        (plant.output()[-2000:], ctrl.output()[-2000:])
    # what `ros2 param load` of the shipped file does: every parameter, its current value
    shipped = merged_params(None, 'adaptive_controller')
    results = _set(ros_node, shipped)
    assert len(results) == len(shipped) > 20
    assert all(r.successful for r in results), [r.reason for r in results if not r.successful]
    # and single ones, the law among them
    for name in ('law', 'K_p', 'arteaga_tang.rho1', 'Lambda'):
        (r,) = _set(ros_node, {name: shipped[name]})
        assert r.successful, (name, r.reason)
    n = len(theta)
    assert harness.spin_until(ros_node, lambda: len(theta) > n + 100, 30)
    assert _applied(ctrl.output()) == [], _applied(ctrl.output())
    # a changed value applies, and is the one line
    k_p = [v * 0.9 for v in shipped['K_p']]
    (r,) = _set(ros_node, {'K_p': k_p})
    assert r.successful, r.reason
    assert harness.spin_until(ros_node, lambda: len(_applied(ctrl.output())) >= 1, 10)
    harness.spin_for(ros_node, 0.3)
    assert _applied(ctrl.output()) == [_applied(ctrl.output())[0]]
    assert "gains changed: ['K_p']" in _applied(ctrl.output())[0]
    assert plant.stop(signal.SIGINT) == 0, plant.output()[-2000:]
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()[-2000:]
    # no law swap, no restart of the law's stream
    assert 'law swaps 0' in ctrl.output() and 'law restarts 0' in ctrl.output(), \
        ctrl.output()[-2000:]
