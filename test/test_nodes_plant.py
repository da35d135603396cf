"""sim_plant features: seeded measurement noise, payload change, torque timeout.

The test node plays the controller where the real one is not needed (it subscribes the
states and publishes torques, which is what the plant waits for before sample 0).
"""
from __future__ import annotations

import signal

import numpy as np
import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _fake_controller(node, tau=(0.0, 0.0)):
    """Answer every state with ``tau``; returns (states, torque publisher, enabled flag)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labelled_array
    pub = node.create_publisher(Float64MultiArray, '/joint_torques', harness.observe_qos())
    states: list = []
    enabled = [True]

    def on_state(msg):
        states.append(msg)
        if enabled[0]:
            pub.publish(labelled_array(['tau_joint1', 'tau_joint2'], tau))
    node.create_subscription(JointState, '/joint_states', on_state, harness.observe_qos())
    return states, pub, enabled


def test_seeded_measurement_noise(launch, ros_node):
    """At rest with zero torque the arm stays at q = 0: what is published is the noise.

    And it is exactly numpy's default_rng(seed) sequence.
    """
    states, _, _ = _fake_controller(ros_node)
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.3',
                   '-p', 'noise.seed:=7', '-p', 'noise.position_std:=0.01', '-p',
                   'noise.velocity_std:=0.1', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: plant.returncode is not None, 60), \
        plant.output()
    assert plant.returncode == 0, plant.output()
    assert len(states) == 301
    q = np.array([m.position for m in states])
    q_dot = np.array([m.velocity for m in states])
    rng = np.random.default_rng(7)
    expected_q, expected_v = [], []
    for _ in range(301):
        expected_q.append(rng.normal(0.0, 0.01, 2))
        expected_v.append(rng.normal(0.0, 0.1, 2))
    np.testing.assert_array_equal(q, np.array(expected_q))
    np.testing.assert_array_equal(q_dot, np.array(expected_v))
    assert 0.008 < q.std() < 0.012 and 0.08 < q_dot.std() < 0.12


def test_payload_change_equals_offline_loop(launch, ros_node):
    """A payload step at t = 0.1 s (Plant.set_theta) through ROS equals the same offline loop.

    The offline loop: Plant + make_law + Trajectory, the simulator's protocol.
    """
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.laws import make_law
    from adaptive_control.robots.reyes_kelly import ReyesKelly
    from adaptive_control.config.files import merged_params
    from adaptive_control.plants.two_link import TwoLinkPlant as Plant
    from adaptive_control.timebase import period_ns, seconds
    from adaptive_control.trajectory import Trajectory

    p_ctrl = merged_params(None, 'adaptive_controller')
    p_plant = merged_params(None, 'sim_plant')
    heavy = list(np.array(p_plant['model.theta']) * [1.3, 1.3, 1.3, 1.5, 1.5, 1, 1, 1, 1])
    torques = harness.collect(ros_node, Float64MultiArray, '/joint_torques')
    ctrl = launch('controller', name='controller')
    assert harness.spin_until(ros_node, lambda: ros_node.count_publishers('/joint_torques') > 0
                              and all(s.get_publisher_count() > 0
                                      for s in ros_node.subscriptions), 30), ctrl.output()
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.2',
                   '-p', 'payload.time:=0.1', '-p',
                   'payload.theta:=[' + ','.join(repr(float(v)) for v in heavy) + ']',
                   name='sim_plant')
    assert harness.spin_until(ros_node, lambda: plant.returncode is not None
                              and len(torques) >= 201, 60), plant.output()
    assert plant.returncode == 0, plant.output()
    assert 'payload change at t = 0.100000 s' in plant.output()
    assert ctrl.stop(signal.SIGINT) == 0

    law, traj = make_law(p_ctrl['law'], p_ctrl), Trajectory.from_params(p_ctrl)
    arm = ReyesKelly.from_params(p_plant)
    plant_sim = Plant(arm, p_plant['q0'], p_plant['q_dot0'], substeps=p_plant['substeps'],
                      saturate=p_plant['saturate'])
    T = period_ns(1000.0)
    effort, expected = np.zeros(2), []
    for k in range(201):
        t = seconds(k * T)
        q, q_dot = plant_sim.q.copy(), plant_sim.q_dot.copy()
        if k == 0:
            law.reset(q, q_dot)
        tau = law.update(t, q, q_dot, traj.evaluate(t), seconds(T) if k else 0.0,
                         tau_applied=effort)
        expected.append(tau)
        if t >= 0.1 and plant_sim.theta != tuple(heavy):
            plant_sim.set_theta(heavy)
        effort = plant_sim.step(tau, seconds(T))
    got = np.array([m.data for m in torques[:201]])
    np.testing.assert_allclose(got, np.array(expected), rtol=0, atol=1e-9)
    # and the payload made a difference after 0.1 s (the test can fail)
    law2, plant2 = make_law(p_ctrl['law'], p_ctrl), Plant(arm, substeps=p_plant['substeps'],
                                                          saturate=p_plant['saturate'])
    effort, nominal = np.zeros(2), []
    for k in range(201):
        t = seconds(k * T)
        if k == 0:
            law2.reset(plant2.q, plant2.q_dot)
        tau = law2.update(t, plant2.q.copy(), plant2.q_dot.copy(), traj.evaluate(t),
                          seconds(T) if k else 0.0, tau_applied=effort)
        nominal.append(tau)
        effort = plant2.step(tau, seconds(T))
    assert np.abs(got[150:] - np.array(nominal)[150:]).max() > 1e-6


@pytest.mark.slow
def test_realtime_torque_timeout_applies_zero_torque(launch, ros_node):
    states, _, enabled = _fake_controller(ros_node, tau=(5.0, 0.5))
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=realtime', '-p',
                   'torque_timeout:=0.02', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: len(states) > 300, 30), plant.output()
    n_on = len(states)
    enabled[0] = False              # the "controller" goes silent
    assert harness.spin_until(ros_node, lambda: len(states) > n_on + 300, 30)
    assert plant.stop(signal.SIGINT) == 0
    efforts = np.array([m.effort for m in states])
    held = np.all(efforts == [5.0, 0.5], axis=1)
    assert held[:n_on].sum() > 100, 'the held torque was applied'
    # after the last torque arrived the plant holds it for 20 ms (~20 samples; more only if
    # the machine stalls the plant), then applies zero torque for good
    last = int(np.nonzero(held)[0][-1])
    assert len(efforts) - last > 200
    np.testing.assert_array_equal(efforts[last + 1:], 0.0)
    out = plant.output()
    assert 'no torque for more than 20 ms: applying zero torque' in out
    assert 'torque timeouts 0' not in out


def test_a_state_published_again_and_answered_twice_keeps_the_pairing(launch, ros_node):
    """Lock-step: a late answer, the state published again, both copies answered.

    The test node answers state ``k`` with ``(k, -k) / 10`` (below tau_max), but holds its
    answer to state 3 until the plant has published it again, then answers both copies (as
    the controller does: the same torque for a repeated stamp). Each state's effort is the
    torque applied over the period before it, so state ``k + 1`` must carry state ``k``'s
    answer for every ``k``: the second answer to state 3 is not the answer to state 4.
    """
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labelled_array
    pub = ros_node.create_publisher(Float64MultiArray, '/joint_torques', harness.observe_qos())
    states: list = []
    held: list = []

    def answer(msg):
        k = round(_stamp_ns(msg) / 1e6)
        pub.publish(labelled_array(['tau_joint1', 'tau_joint2'], [k / 10, -k / 10]))

    def on_state(msg):
        states.append(msg)
        if round(_stamp_ns(msg) / 1e6) == 3 and len(held) < 2:
            held.append(msg)              # the first copy waits for the second
            if len(held) == 2:
                for m in held:
                    answer(m)
            return
        answer(msg)
    ros_node.create_subscription(JointState, '/joint_states', on_state, harness.observe_qos())
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.02',
                   '-p', 'lockstep_retry:=0.05', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: plant.returncode is not None, 60), \
        plant.output()
    assert plant.returncode == 0, plant.output()
    stamps = [round(_stamp_ns(m) / 1e6) for m in states]
    assert stamps == [0, 1, 2, 3, 3] + list(range(4, 21)), stamps
    efforts = {k: list(m.effort) for k, m in zip(stamps, states)}
    for k in range(20):
        assert efforts[k + 1] == [k / 10, -k / 10], (k, efforts)
    done = harness.summary(plant.ros_log_dir, 'sim_plant')
    assert done['lockstep_retries'] == 1 and done['lockstep_late_answers'] == 1, done
    assert done['torques_received'] == 21, done
