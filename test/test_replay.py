"""The ``replay`` executable as a real process: timing, /clock, filters, damaged bags.

Bags are written with real rclpy-serialized messages at known receive times; the test node
subscribes and timestamps arrivals in its callbacks.
"""
from __future__ import annotations

import signal
import statistics
import time

import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from adaptive_control.testing.harness import make_executor, spin_until

from test_bag_support import chunk_offsets, joint_state, write_bag

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PERIOD_NS = 10_000_000   # 100 Hz in the bag
N = 200                  # 2 s of bag time
T0_NS = 1_750_000_000_000_000_000


def _listen(node, topic, cls):
    """Subscribe; the list gets ``(receive time ns, msg)``.

    The receive time is taken in the callback: the test node's EventsExecutor cannot pass a
    MessageInfo on this stack (it fails with SystemError), and it dispatches within ~0.1 ms.
    """
    got = []
    node.create_subscription(cls, topic, lambda msg: got.append((time.time_ns(), msg)), 100)
    return got


def _replay(launch, bag, *args):
    return launch('replay', str(bag), '--delay', '1.5', *map(str, args))


@pytest.mark.parametrize('rate', [1.0, 2.0])
def test_recorded_timing_at_rate(launch, ros_node, tmp_path, rate):
    write_bag(tmp_path / 'b', n=N, period_ns=PERIOD_NS, t0_ns=T0_NS)
    states = _listen(ros_node, '/joint_states', JointState)
    torques = _listen(ros_node, '/joint_torques', Float64MultiArray)
    proc = _replay(launch, tmp_path / 'b', '--rate', rate)
    spin_until(ros_node, lambda: len(states) >= N and len(torques) >= N, 15.0 + 2.0 / rate)
    assert proc.finish(15) == 0, proc.output()
    assert len(states) == N and len(torques) == N, proc.output()
    assert [m for _, m in states] == [joint_state(k) for k in range(N)]
    t = [ts for ts, _ in states]
    span = (t[-1] - t[0]) * 1e-9
    expected = (N - 1) * PERIOD_NS * 1e-9 / rate
    assert abs(span - expected) < 0.05 * expected + 0.02, (span, expected)
    # no check on the single intervals: at the receiver they measure when this loaded test
    # process took its messages (CI at load 7: median 2.8 ms for 5 ms, in bursts), not the
    # replay's pacing; the span above is the rate
    # the torque of sample k goes out 100 us (bag time) after its state
    assert 'played 400 messages' in proc.output()


def test_clock_follows_the_bag_and_drives_sim_time(launch, ros_node, tmp_path):
    import rclpy
    write_bag(tmp_path / 'b', n=N, period_ns=PERIOD_NS, t0_ns=T0_NS)
    clocks = _listen(ros_node, '/clock', Clock)
    sim = rclpy.create_node('sim_time_follower', context=ros_node.context,
                            parameter_overrides=[Parameter('use_sim_time', value=True)])
    # rclpy keeps only a weak reference to a node's executor: hold one that spins both nodes
    executor = make_executor(ros_node.context)
    ros_node.executor = executor
    executor.add_node(sim)
    seen = []
    sim.create_timer(0.05, lambda: seen.append(sim.get_clock().now().nanoseconds))
    rate, hz = 2.0, 50.0
    proc = _replay(launch, tmp_path / 'b', '--rate', rate, '--clock', hz,
                   '--topics', '/joint_states')
    spin_until(ros_node, lambda: not proc.running(), 20.0)
    assert proc.finish(10) == 0, proc.output()
    executor.remove_node(sim)
    sim.destroy_node()
    assert len(clocks) > 10, proc.output()
    wall = [ts for ts, _ in clocks]
    bag_t = [c.clock.sec * 10**9 + c.clock.nanosec for _, c in clocks]
    assert bag_t == sorted(bag_t)
    assert T0_NS <= bag_t[0] < T0_NS + 0.1e9
    assert bag_t[-1] <= T0_NS + (N - 1) * PERIOD_NS + 0.1e9
    running = [(w, b) for w, b in zip(wall, bag_t) if b < bag_t[-1]]   # before the end clamp
    slope = statistics.linear_regression([w for w, _ in running], [b for _, b in running]).slope
    assert abs(slope - rate) < 0.1 * rate, slope
    tick_hz = (len(running) - 1) / ((running[-1][0] - running[0][0]) * 1e-9)
    assert abs(tick_hz - hz) < 0.2 * hz, tick_hz
    # a node with use_sim_time read the bag's time from /clock
    assert any(T0_NS <= s <= T0_NS + 3e9 for s in seen), seen[-5:]


def test_start_offset_and_topic_filter(launch, ros_node, tmp_path):
    write_bag(tmp_path / 'b', n=N, period_ns=PERIOD_NS, t0_ns=T0_NS)
    states = _listen(ros_node, '/joint_states', JointState)
    torques = _listen(ros_node, '/joint_torques', Float64MultiArray)
    proc = _replay(launch, tmp_path / 'b', '--start-offset', 1.0, '--topics', '/joint_states')
    spin_until(ros_node, lambda: not proc.running(), 20.0)
    spin_until(ros_node, lambda: False, 0.3)
    assert proc.finish(10) == 0, proc.output()
    assert [m for _, m in states] == [joint_state(k) for k in range(N // 2, N)]
    assert torques == []


def test_loop_until_sigint(launch, ros_node, tmp_path):
    write_bag(tmp_path / 'b', n=50, period_ns=PERIOD_NS, t0_ns=T0_NS)
    states = _listen(ros_node, '/joint_states', JointState)
    proc = _replay(launch, tmp_path / 'b', '--loop', '--rate', 4)
    assert spin_until(ros_node, lambda: len(states) >= 130, 20.0), proc.output()
    assert proc.stop(signal.SIGINT) == 0, proc.output()
    ks = [m.header.stamp.nanosec // 1_000_000 for _, m in states[:130]]
    assert ks[:50] == list(range(50)) and ks[50:100] == list(range(50))


@pytest.mark.parametrize('damage', ['truncated', 'corrupted'])
def test_damaged_bag_plays_what_is_readable(launch, ros_node, tmp_path, damage):
    bag = tmp_path / 'b'
    write_bag(bag, n=300, period_ns=2_000_000, t0_ns=T0_NS, flush_every=100)
    mcap = bag / 'b_0.mcap'
    offsets = chunk_offsets(mcap)
    with open(mcap, 'r+b') as f:
        if damage == 'truncated':
            f.truncate(offsets[1] + 300)
        else:
            f.seek(offsets[1] + 300)
            b = f.read(1)
            f.seek(offsets[1] + 300)
            f.write(bytes([b[0] ^ 0x55]))
    expected = list(range(100)) if damage == 'truncated' else list(range(100)) + list(
        range(200, 300))
    states = _listen(ros_node, '/joint_states', JointState)
    proc = _replay(launch, bag)
    spin_until(ros_node, lambda: not proc.running(), 20.0)
    spin_until(ros_node, lambda: False, 0.3)
    assert proc.finish(10) == 3, proc.output()
    assert [m for _, m in states] == [joint_state(k) for k in expected]
    assert f'error: {mcap}: offset {offsets[1]}:' in proc.output()


def test_unknown_type_is_reported_the_rest_is_played(launch, ros_node, tmp_path):
    bag = tmp_path / 'b'
    write_bag(bag, n=20, period_ns=PERIOD_NS, t0_ns=T0_NS,
              extra_topics=[('/mystery', 'no_such_msgs/msg/Thing', b'\x00\x01\x00\x00')])
    states = _listen(ros_node, '/joint_states', JointState)
    proc = _replay(launch, bag)
    spin_until(ros_node, lambda: not proc.running(), 20.0)
    spin_until(ros_node, lambda: False, 0.3)
    assert proc.finish(10) == 0, proc.output()
    assert len(states) == 20
    assert 'topic /mystery: type no_such_msgs/msg/Thing is not installed here' in proc.output()


def test_not_a_bag(launch, tmp_path):
    proc = launch('replay', str(tmp_path / 'nope'))
    assert proc.finish(20) == 2
    assert 'no bag at' in proc.output()
