"""sim_plant as a stand-in for a ros2_control robot (``interface: ros2_control``).

What a controller of a ros2_control arm sees from joint_state_broadcaster and an effort
JointGroupEffortController (forward_command_controller): a JointState with every joint of the
robot (here one unactuated extra joint too) in the hardware's order, stamped with a clock that
does not start at 0, maybe without efforts; effort commands as a plain Float64MultiArray on
``/effort_controller/commands`` in the order of the controller's joints, a command of the wrong
size refused with an error log and not applied.

The test node plays the controller (an rclpy node answering each state); the plant is the real
``sim_plant`` process. What the plant integrates is checked against the offline plant
(:func:`adaptive_control.plants.make_plant`) stepping the same torques.
"""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from adaptive_control.testing import harness

COMMANDS = '/effort_controller/commands'
EPOCH_NS = 1_700_000_000 * 10**9
FINGER = 'reyes_kelly_finger_joint'


def _stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _standin_controller(node, answer):
    """Answer the k-th state with ``answer(k)`` on :data:`COMMANDS` (None: no answer).

    Returns the list of the states received.
    """
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    pub = node.create_publisher(Float64MultiArray, COMMANDS, harness.observe_qos())
    states: list = []

    def on_state(msg):
        data = answer(len(states))
        states.append(msg)
        if data is not None:
            pub.publish(Float64MultiArray(data=[float(v) for v in data]))
    node.create_subscription(JointState, '/joint_states', on_state, harness.observe_qos())
    return states


def _offline(engine: str, torques) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step the offline plant of the shipped sim_plant parameters with ``torques`` (model order).

    Returns (q, q_dot, applied): q, q_dot at samples 0 .. len(torques), applied per step.
    """
    from adaptive_control.config.plant import PlantConfig, plant_defaults
    from adaptive_control.plants import make_plant
    from adaptive_control.timebase import seconds

    cfg = PlantConfig({**plant_defaults(), 'engine': engine})
    plant = make_plant(engine, cfg.model, cfg.q0, cfg.q_dot0, substeps=cfg.substeps,
                       saturate=cfg.saturate)
    plant.set_effort_limits(cfg.tau_max)
    dt = seconds(cfg.period_ns)
    q, q_dot, applied = [plant.q.copy()], [plant.q_dot.copy()], []
    for tau in torques:
        applied.append(np.array(plant.step(np.asarray(tau, dtype=float), dt)))
        q.append(plant.q.copy())
        q_dot.append(plant.q_dot.copy())
    return np.array(q), np.array(q_dot), np.array(applied)


def _run_lockstep(launch, ros_node, answer, duration, *extra):
    """Run sim_plant (ros2_control, lock-step) against ``answer``; return (states, clock, plant).

    The plant must reach its duration and exit 0.
    """
    from rosgraph_msgs.msg import Clock
    states = _standin_controller(ros_node, answer)
    clock = harness.collect(ros_node, Clock, '/clock')
    args = ['-p', 'interface:=ros2_control', '-p', 'mode:=lockstep', '-p',
            f'duration:={duration}', *extra]
    plant = launch('sim_plant', '--ros-args', *args, name='sim_plant')
    n = int(round(duration * 1000.0)) + 1
    assert harness.spin_until(ros_node, lambda: plant.returncode is not None
                              and len(states) >= n and len(clock) >= n, 90), \
        (len(states), len(clock), plant.output()[-3000:])
    assert plant.returncode == 0, plant.output()
    assert harness.summary(plant.ros_log_dir, 'sim_plant')['end'] == 'duration'
    assert len(states) == n, 'one state per sample, none repeated'
    return states, clock, plant


# --- configuration (no ROS) ------------------------------------------------------------------

def _config(**over):
    from adaptive_control.config.plant import PlantConfig, plant_defaults
    return PlantConfig({**plant_defaults(), 'interface': 'ros2_control', **over})


def test_config_joint_state_order_and_command_mapping():
    cfg = _config()
    assert cfg.state_joint_names == [FINGER, 'joint2', 'joint1']
    assert cfg.state_order == [2, 1, 0]
    assert cfg.command_joints == ['joint1', 'joint2'] and cfg.command_index == [0, 1]
    assert cfg.epoch_ns == EPOCH_NS and cfg.command_topic == COMMANDS
    cfg = _config(**{'ros2_control.joint_order': 'model',
                     'ros2_control.extra_joints': ['grip_a', '<robot>_b'],
                     'ros2_control.command_joints': ['joint2'],
                     'ros2_control.epoch': 1.25})
    assert cfg.state_joint_names == ['joint1', 'joint2', 'grip_a', 'reyes_kelly_b']
    assert cfg.command_index == [1]
    assert cfg.epoch_ns == 1_250_000_000
    # a URDF robot: <robot> is its name
    from adaptive_control.config.plant import PlantConfig, plant_defaults
    panda = PlantConfig({**plant_defaults({'robot': 'panda'}), 'robot': 'panda',
                         'interface': 'ros2_control'})
    assert panda.state_joint_names == ['panda_finger_joint'] + [f'panda_joint{i}'
                                                                for i in range(7, 0, -1)]
    assert panda.command_index == list(range(7))
    # the native interface: the model's joints, in order, from t = 0
    native = PlantConfig(plant_defaults())
    assert native.interface == 'native' and native.state_joint_names == ['joint1', 'joint2']
    assert native.state_order is None


@pytest.mark.parametrize('over, needles', [
    ({'interface': 'ros2'}, ["'interface'", 'unknown interface', 'ros2_control']),
    ({'ros2_control.command_joints': ['joint1', 'elbow']},
     ["'ros2_control.command_joints'", "['elbow']", 'not joints of the model']),
    ({'ros2_control.command_joints': ['joint1', FINGER]},
     ["'ros2_control.command_joints'", 'unactuated', FINGER]),
    ({'ros2_control.command_joints': ['joint1', 'joint1']},
     ["'ros2_control.command_joints'", 'distinct']),
    ({'ros2_control.extra_joints': ['joint2']},
     ["'ros2_control.extra_joints'", 'joints of the model']),
    ({'ros2_control.joint_order': 'sorted'}, ["'ros2_control.joint_order'", 'reversed']),
    ({'ros2_control.command_topic': ''}, ["'ros2_control.command_topic'", 'empty']),
])
def test_config_rejects_bad_values(over, needles):
    with pytest.raises(ValueError) as err:
        _config(**over)
    for needle in needles:
        assert needle in str(err.value), str(err.value)


# --- the node ----------------------------------------------------------------------------------

@pytest.mark.ros
def test_unknown_command_joint_fails_at_start_up(launch):
    plant = launch('sim_plant', '--ros-args', '-p', 'interface:=ros2_control', '-p',
                   'ros2_control.command_joints:=[joint1, wrist]', name='sim_plant')
    assert plant.wait(30) == 2, plant.output()
    out = plant.output()
    assert 'ros2_control.command_joints' in out and "['wrist']" in out, out
    assert 'Traceback' not in out, out


@pytest.mark.ros
@pytest.mark.parametrize('engine', ['builtin', 'pinocchio', 'mujoco'])
def test_lockstep_joint_states_and_applied_commands(launch, ros_node, engine):
    """The JointState is like joint_state_broadcaster's; a command in command_joints order applies.

    command_joints is [joint2, joint1]: the command (4.0, 40.0) is tau = (40.0, 4.0) in the model
    order, and the states follow the offline plant stepping that torque. The plant runs to its
    duration against the test's minimal controller, with /clock on the epoch.
    """
    if engine == 'mujoco':
        pytest.importorskip('mujoco')
    if engine == 'pinocchio':
        pytest.importorskip('pinocchio')
    from adaptive_control.timebase import period_ns

    effort_on = engine != 'pinocchio'       # one run without the effort field
    states, clock, plant = _run_lockstep(
        launch, ros_node, lambda k: (4.0, 40.0), 0.05, '-p', f'engine:={engine}',
        '-p', 'ros2_control.command_joints:=[joint2, joint1]',
        '-p', f'ros2_control.publish_effort:={str(effort_on).lower()}')
    T = period_ns(1000.0)
    n = len(states)
    assert [_stamp_ns(m.header.stamp) for m in states] == [EPOCH_NS + k * T for k in range(n)]
    assert [_stamp_ns(c.clock) for c in clock] == [EPOCH_NS + k * T for k in range(n)]
    for m in states:
        assert list(m.name) == [FINGER, 'joint2', 'joint1']
        assert len(m.position) == len(m.velocity) == 3
        assert m.position[0] == 0.0 and m.velocity[0] == 0.0
        assert len(m.effort) == (3 if effort_on else 0)
    # model order is the message reversed
    q = np.array([m.position[:0:-1] for m in states])
    q_dot = np.array([m.velocity[:0:-1] for m in states])
    q_ref, q_dot_ref, applied = _offline(engine, [(40.0, 4.0)] * (n - 1))
    np.testing.assert_allclose(q, q_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q_dot, q_dot_ref, rtol=0, atol=1e-9)
    assert np.abs(q[-1] - q[0]).max() > 1e-4, 'the arm moved'
    if effort_on:
        effort = np.array([m.effort for m in states])
        np.testing.assert_array_equal(effort[0], 0.0)
        np.testing.assert_array_equal(effort[1:, 0], 0.0)
        np.testing.assert_allclose(effort[1:, :0:-1], applied, rtol=0, atol=1e-12)
    # the other mapping (the command taken in the model order) moves the arm elsewhere
    q_swapped, _, _ = _offline(engine, [(4.0, 40.0)] * (n - 1))
    assert np.abs(q_swapped[-1] - q[-1]).max() > 1e-6
    assert 'refused' not in plant.output()


@pytest.mark.ros
def test_lockstep_refused_commands_hold_the_previous_torque(launch, ros_node):
    """Wrong-size and non-finite commands: refused with an error log, the previous torque held.

    Samples 0-19 are answered with (40.0, 4.0), 20-34 with three values, 35-44 with a NaN,
    45-60 with (-30.0, 2.0): the plant applies (40.0, 4.0) over steps 0-44 and (-30.0, 2.0)
    after.
    """
    def answer(k):
        if k < 20:
            return (40.0, 4.0)
        if k < 35:
            return (-20.0, -20.0, -20.0)
        if k < 45:
            return (math.nan, 1.0)
        return (-30.0, 2.0)

    states, _, plant = _run_lockstep(launch, ros_node, answer, 0.06)
    n = len(states)
    out = plant.output()
    assert 'command size (3) does not match number of interfaces (2' in out, out
    assert 'non-finite value' in out, out
    assert harness.summary(plant.ros_log_dir, 'sim_plant')['torques_rejected'] == 25
    torques = [(40.0, 4.0)] * 45 + [(-30.0, 2.0)] * (n - 1 - 45)
    q_ref, _, applied = _offline('builtin', torques)
    q = np.array([m.position[:0:-1] for m in states])
    np.testing.assert_allclose(q, q_ref, rtol=0, atol=1e-9)
    effort = np.array([m.effort[:0:-1] for m in states])
    np.testing.assert_allclose(effort[1:], applied, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(effort[21:46], [[40.0, 4.0]] * 25)
    assert np.abs(q[-1] - q[0]).max() > 1e-3, 'the arm moved'


@pytest.mark.ros
def test_realtime_commands_then_refused_commands(launch, ros_node):
    """Real time: commands applied, then refused ones: held, then zero after torque_timeout.

    Stamps on the epoch, no /clock publisher (a real-time robot has none).
    """
    from adaptive_control.timebase import period_ns

    switch = 200
    states = _standin_controller(ros_node, lambda k: (5.0, 0.5) if k < switch else (1.0,))
    plant = launch('sim_plant', '--ros-args', '-p', 'interface:=ros2_control', '-p',
                   'mode:=realtime', '-p', 'duration:=0.8', '-p', 'torque_timeout:=0.02',
                   '-p', 'ros2_control.joint_order:=model', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: plant.returncode is not None, 60), \
        plant.output()
    harness.spin_for(ros_node, 0.2)
    assert plant.returncode == 0, plant.output()
    assert ros_node.count_publishers('/clock') == 0
    assert len(states) == 801, len(states)
    T = period_ns(1000.0)
    assert [_stamp_ns(m.header.stamp) for m in states] == [EPOCH_NS + k * T
                                                           for k in range(801)]
    assert list(states[0].name) == ['joint1', 'joint2', FINGER]
    effort = np.array([m.effort for m in states])
    np.testing.assert_array_equal(effort[:, 2], 0.0)
    held = np.all(effort[:, :2] == [5.0, 0.5], axis=1)
    zero = np.all(effort[:, :2] == 0.0, axis=1)
    assert held[:switch].sum() > switch // 2, 'the commands were applied'
    # every sample has the command or zero (the refused (1.0,) never), zero for good at the end
    assert np.all(held | zero)
    last = int(np.nonzero(held)[0][-1])
    assert last >= switch - 1 and np.all(zero[last + 1:]) and len(states) - last > 100
    out = plant.output()
    assert 'command size (1) does not match number of interfaces (2' in out, out
    assert 'no torque for more than 20 ms: applying zero torque' in out, out
    assert plant.stop(signal.SIGINT) == 0
