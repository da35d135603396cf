"""Any robot through the ROS graph.

The shipped 7-joint Panda, as a controller and a ``sim_plant`` on an isolated domain:

- lock-step with the Pinocchio plant and with the MuJoCo plant equals the offline simulator
  (:func:`adaptive_control.simulate.simulate` with the same complete parameters,
  :func:`adaptive_control.config.nodes.node_params`) sample for sample;
- every message carries the model's names: JointState ``name[]`` = the URDF's joints, the
  torque labels ``tau_<joint>``, the estimate labels the base-parameter names; the plant
  publishes the URDF on ``/robot_description`` (latched);
- a controller and a plant of different robots: the controller answers no state (not one
  torque) and says which joints are missing; the plant refuses torques for other joints;
- the robot parameters are read-only at run time, with the reason;
- a params file giving the robot as ``robot_description`` (URDF text) works like ``robot``.
"""
from __future__ import annotations

import signal

import numpy as np
import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DURATION = 0.2          # simulated seconds: 201 samples
RATE = 1000.0
CTRL = '/adaptive_controller'


def _collect(node):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    return {'torques': harness.collect(node, Float64MultiArray, '/joint_torques'),
            'theta_hat': harness.collect(node, Float64MultiArray, f'{CTRL}/theta_hat'),
            'states': harness.collect(node, JointState, '/joint_states')}


def _robot_description(node):
    from std_msgs.msg import String

    from adaptive_control.nodes.common import QOS_LATCHED
    got = []
    node.create_subscription(String, '/robot_description', got.append, QOS_LATCHED)
    return got


def _lockstep(launch, ros_node, engine: str, robot_args=('-p', 'robot:=panda')):
    data = _collect(ros_node)
    description = _robot_description(ros_node)
    ctrl = launch('controller', '--ros-args', *robot_args, name='controller')
    plant = launch('sim_plant', '--ros-args', *robot_args, '-p', f'engine:={engine}',
                   '-p', 'mode:=lockstep', '-p', f'duration:={DURATION}',
                   '-p', 'min_subscribers:=2', name='sim_plant')
    n = int(round(DURATION * RATE)) + 1
    ok = harness.spin_until(ros_node, lambda: plant.returncode is not None and all(
        len(data[k]) >= n for k in data) and description, 120.0)
    assert ok, ({k: len(v) for k, v in data.items()}, plant.output()[-3000:],
                ctrl.output()[-3000:])
    assert plant.wait(5) == 0, plant.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    return data, description


def _offline(engine: str):
    from adaptive_control.config.nodes import node_params
    from adaptive_control.config.robot import load_model
    from adaptive_control.simulate import simulate

    p_ctrl = node_params({'robot': 'panda'}, 'adaptive_controller')
    p_plant = node_params({'robot': 'panda'}, 'sim_plant')
    model = load_model(p_plant)
    return model, simulate(p_ctrl['law'], p_ctrl, DURATION, RATE, robot=model, plant=engine,
                           saturate=bool(p_plant['saturate']), plant_params=p_plant)


@pytest.mark.parametrize('engine', ['pinocchio', 'mujoco'])
def test_panda_lockstep_equals_offline_simulator(launch, ros_node, engine):
    from adaptive_control.nodes.common import labels_of

    data, description = _lockstep(launch, ros_node, engine)
    model, run = _offline(engine)
    n = len(run.t)
    assert len(data['torques']) == n and len(data['theta_hat']) == n
    # the model's names on every message
    assert list(data['states'][0].name) == list(model.joint_names)
    assert labels_of(data['torques'][0].layout) == [f'tau_{j}' for j in model.joint_names]
    assert labels_of(data['theta_hat'][0].layout) == list(model.param_names)
    assert description[0].data == model.urdf
    tau = np.array([m.data for m in data['torques']])
    theta_hat = np.array([m.data for m in data['theta_hat']])
    q = np.array([m.position for m in data['states'][:n]])
    assert tau.shape == (n, 7) and theta_hat.shape == (n, 57)
    np.testing.assert_allclose(q, run.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tau, run.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(theta_hat, run.theta_hat, rtol=0, atol=1e-9)
    assert np.ptp(q, axis=0).max() > 1e-3 and np.ptp(theta_hat, axis=0).max() > 1e-6


def test_robot_given_as_robot_description_text(launch, ros_node, tmp_path):
    """A params file with ``robot_description: |`` (the URDF text) runs like ``robot: panda``."""
    import yaml

    from adaptive_control.nodes.common import labels_of
    from adaptive_control.robots import shipped_urdf

    params = tmp_path / 'arm.yaml'
    params.write_text(yaml.safe_dump(
        {'/**': {'ros__parameters': {'robot_description': shipped_urdf('panda').read_text()}}}))
    data, description = _lockstep(launch, ros_node, 'pinocchio',
                                  robot_args=('--params-file', str(params)))
    assert labels_of(data['torques'][0].layout)[0] == 'tau_panda_joint1'
    assert len(data['theta_hat'][0].data) == 57
    assert 'panda_joint7' in description[0].data


def test_controller_and_plant_of_different_robots(launch, ros_node):
    """Controller: Panda; plant: the paper's arm. No torque, and both say which joints."""
    data = _collect(ros_node)
    ctrl = launch('controller', '--ros-args', '-p', 'robot:=panda', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=realtime', '-p',
                   'wait_for_controller:=0.0', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: len(data['states']) > 200, 30.0), \
        plant.output()
    harness.spin_for(ros_node, 0.5)
    assert data['torques'] == [], 'the controller answered a state of another robot'
    assert ctrl.wait_for_output('missing joint(s)', 10.0), ctrl.output()
    out = ctrl.output()
    assert 'panda_joint1' in out and 'rejected joint state (names)' in out
    # the plant refuses a torque for other joints, naming those without a torque
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labelled_array
    pub = ros_node.create_publisher(Float64MultiArray, '/joint_torques', 10)
    harness.spin_until(ros_node, lambda: pub.get_subscription_count() > 0, 10.0)
    pub.publish(labelled_array([f'tau_panda_joint{i}' for i in (1, 2)], [1.0, 2.0]))
    assert plant.wait_for_output("have no torque", 10.0), plant.output()
    assert "['joint1', 'joint2']" in plant.output()
    assert ctrl.stop(signal.SIGINT) == 0 and plant.stop(signal.SIGINT) == 0


def test_robot_parameters_are_read_only(launch, ros_node):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    ctrl = launch('controller', '--ros-args', '-p', 'robot:=panda', name='controller')
    assert harness.wait_for_node(ros_node, 'adaptive_controller', 30.0), ctrl.output()
    for name, value in (('robot', 'reyes_kelly'), ('urdf', '/tmp/other.urdf'),
                        ('robot_description', '<robot name="x"/>')):
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        res = harness.call_service(ros_node, SetParameters, f'{CTRL}/set_parameters', req)
        assert not res.results[0].successful, name
        assert 'read-only' in res.results[0].reason, res.results[0].reason
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()


def test_bad_robot_fails_at_start_naming_the_parameter(launch, tmp_path):
    bad = tmp_path / 'bad.urdf'
    bad.write_text('<robot name="broken"><link name="a"></robot>')
    for args, needle in (((f'urdf:={bad}',), "'urdf'"),
                         (('robot:=nothing',), "'robot'"),
                         (('robot:=panda', f'urdf:={bad}'), 'give the robot one way')):
        cmd = ['controller', '--ros-args']
        for a in args:
            cmd += ['-p', a]
        proc = launch(*cmd, name='controller')
        assert proc.wait(60) == 2, proc.output()
        assert needle in proc.output(), proc.output()
