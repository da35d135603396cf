"""The ``recorder`` process records the latched ``/robot_description`` and names the robot.

The plant publishes its URDF once at start-up (std_msgs/String, reliable, TRANSIENT_LOCAL,
depth 1). Here the test process is that publisher, and it publishes *before* the recorder
starts: only a TRANSIENT_LOCAL subscription gets the message then.
"""
from __future__ import annotations

import signal

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from adaptive_control import robots
from adaptive_control.bag import robot as robot_mod
from adaptive_control.bag.metadata import read_metadata
from adaptive_control.bag.reader import BagReader
from adaptive_control.compare.from_bag import run_from_bag
from adaptive_control.testing.harness import spin_until, summary as run_summary

from test_bag_support import control_publishers, publish_at, wait_recorder_subscribed

pytestmark = [pytest.mark.ros, pytest.mark.slow]

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_recorder_gets_the_description_published_before_it_started(launch, ros_node, tmp_path):
    text = robots.shipped_urdf('panda').read_text()
    description = ros_node.create_publisher(String, robot_mod.TOPIC, LATCHED)
    description.publish(String(data=text))
    spin_until(ros_node, lambda: False, 0.2)
    pubs = control_publishers(ros_node, depth=100)
    bag = tmp_path / 'bag'
    # the default topic list: /robot_description is in it
    rec = launch('recorder', '--ros-args', '-p', f'output:={bag}')
    assert wait_recorder_subscribed(ros_node, [description, *pubs]), rec.output()
    publish_at(pubs, 50, 1000.0)
    assert spin_until(ros_node, lambda: 'robot panda' in rec.output(), 10.0), rec.output()
    spin_until(ros_node, lambda: False, 0.5)
    assert rec.stop(signal.SIGINT) == 0, rec.output()

    reader = BagReader(bag)
    summary = reader.scan()
    assert summary.ok, summary.problems
    assert summary.counts()[robot_mod.TOPIC] == 1
    info = summary.topics[robot_mod.TOPIC]
    assert info.type == robot_mod.TYPE
    assert info.offered_qos_profiles[0]['durability'] == 'transient_local'
    (msg,) = [deserialize_message(m.data, String) for m in reader.messages([robot_mod.TOPIC])]
    assert msg.data == text
    custom = read_metadata(bag).custom_data
    assert custom[robot_mod.NAME_KEY] == 'panda'
    assert custom[robot_mod.SHA_KEY] == robot_mod.sha256(text)
    assert custom[robot_mod.BYTES_KEY] == str(len(text.encode('utf-8')))
    done = run_summary(rec.ros_log_dir, 'recorder')
    assert (done['robot_name'], done['robot_description_sha256']) == (
        'panda', robot_mod.sha256(text))
    assert done['robot_description_changed'] is False


def test_recorder_without_a_description_names_no_robot(launch, ros_node, tmp_path):
    pubs = control_publishers(ros_node, depth=100)
    bag = tmp_path / 'bag'
    rec = launch('recorder', '--ros-args', '-p', f'output:={bag}')
    assert wait_recorder_subscribed(ros_node, pubs), rec.output()
    publish_at(pubs, 20, 1000.0)
    spin_until(ros_node, lambda: False, 0.5)
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    custom = read_metadata(bag).custom_data
    assert robot_mod.SHA_KEY not in custom and robot_mod.NAME_KEY not in custom
    assert robot_mod.TOPIC not in BagReader(bag).scan().counts()
    done = run_summary(rec.ros_log_dir, 'recorder')
    assert done['robot_name'] is None and done['robot_description_sha256'] is None


def test_a_recorded_two_link_description_rebuilds_the_closed_form(launch, ros_node, tmp_path):
    """Check compare on a recorded bag: the model from the recorded text, as the controller."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import QOS_CONTROL, labelled_layout
    text = robots.shipped_urdf('reyes_kelly').read_text()
    description = ros_node.create_publisher(String, robot_mod.TOPIC, LATCHED)
    description.publish(String(data=text))
    ref = ros_node.create_publisher(JointState, '/adaptive_controller/reference', QOS_CONTROL)
    pubs = control_publishers(ros_node, depth=100)
    bag = tmp_path / 'bag'
    rec = launch('recorder', '--ros-args', '-p', f'output:={bag}')
    assert wait_recorder_subscribed(ros_node, [description, ref, *pubs]), rec.output()
    for k in range(20):
        ns = k * 1_000_000
        state = JointState(name=['joint1', 'joint2'], position=[0.01 * k, 0.0],
                           velocity=[0.0, 0.0], effort=[0.0, 0.0])
        state.header.stamp.sec, state.header.stamp.nanosec = 0, ns
        pubs[0].publish(state)
        answer = JointState(name=['joint1', 'joint2'], position=[0.0, 0.0],
                            velocity=[0.0, 0.0], effort=[0.0, 0.0])
        answer.header.stamp = state.header.stamp
        ref.publish(answer)
        pubs[1].publish(Float64MultiArray(layout=labelled_layout(['tau_joint1', 'tau_joint2']),
                                          data=[float(k), 0.0]))
        spin_until(ros_node, lambda: False, 0.005)
    spin_until(ros_node, lambda: False, 0.5)
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    run = run_from_bag(bag, law='tomei')
    assert run.meta['robot'] == 'reyes_kelly'
    assert run.meta['robot_source'] == '/robot_description in the bag'
    assert run.t.size == 20 and list(run.tau[:, 0]) == [float(k) for k in range(20)]


def test_a_real_seven_joint_run_compares_and_reruns_as_the_offline_run(tmp_path):
    """Record `bringup --robot panda`: the real nodes' bag is the offline run (see below)."""
    import numpy as np

    from adaptive_control.bag.rerun import rerun_law
    from adaptive_control.simulate import simulate
    from adaptive_control.testing import harness

    from test_bag_support import run_cli
    duration = 0.3
    lease = harness.allocate_domain()
    try:
        env = harness.ros_env(lease.domain_id, tmp_path / 'ros_log')
        bag = tmp_path / 'bags' / 'arteaga_tang'
        done = run_cli('bringup', '--robot', 'panda', '--plant', 'pinocchio', '--law',
                       'arteaga_tang', '--duration', duration, '--record', bag, env=env,
                       timeout=300)
        assert done.returncode == 0, done.stdout + done.stderr
    finally:
        lease.release()
    run = run_from_bag(bag)                     # no URDF, no params: the bag alone
    assert (run.law, run.meta['robot'], run.n, run.p) == ('arteaga_tang', 'panda', 7, 57)
    src = simulate('arteaga_tang', robot='panda', plant='pinocchio', duration=duration,
                   saturate=True)
    # Bit for bit in most runs; in about one run of three on a loaded machine the node's
    # torque at sample 1 differs from the offline one in the last bit (same inputs, same
    # estimate: not understood; the compiled step's LAPACK/BLAS calls are the suspects), and
    # the saturated 7-joint loop grows that to ~3e-7 N m in 0.3 s. So: exact where the
    # loop's own inputs are (time, reference, true parameters), close for the rest.
    for name in ('t', 'q_d', 'theta', 'tau_max'):
        np.testing.assert_array_equal(getattr(run, name), getattr(src, name), err_msg=name)
    for name, atol in (('q', 1e-8), ('q_dot', 1e-6), ('tau', 1e-5), ('theta_hat', 1e-5)):
        np.testing.assert_allclose(getattr(run, name), getattr(src, name), rtol=0, atol=atol,
                                   err_msg=name)
    # lock-step: the plant stops after the last step, its applied torque is not in the bag
    np.testing.assert_allclose(run.tau_applied[:-1], src.tau_applied[:-1], rtol=0, atol=1e-5)
    result = rerun_law(bag, 'arteaga_tang')
    assert result.compared == src.t.size and float(result.max_abs.max()) <= 1e-5
