"""Helpers shared by the bag, recorder and replay tests (plus checks of the helpers themselves).

Messages are real ROS messages serialized by rclpy; bags are real files written by
:class:`adaptive_control.bag.writer.BagWriter`.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

PERIOD_NS = 1_000_000   # 1 kHz


def joint_state(k: int, period_ns: int = PERIOD_NS):
    """Return the JointState sample ``k``: stamp ``k * period``, values that identify ``k``."""
    from sensor_msgs.msg import JointState
    m = JointState()
    ns = k * period_ns
    m.header.stamp.sec, m.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    m.name = ['joint1', 'joint2']
    m.position = [k * 1e-3, -k * 2e-3]
    m.velocity = [0.5 + k, 1.5]
    m.effort = [float(k % 7), -1.0]
    return m


def torque(k: int):
    from std_msgs.msg import Float64MultiArray
    from adaptive_control.nodes.common import labelled_layout
    return Float64MultiArray(layout=labelled_layout(['tau_1', 'tau_2']),
                             data=[float(k), -0.5 * k])


def write_bag(path, n: int = 1000, *, period_ns: int = 10_000_000, t0_ns: int | None = None,
              chunk_duration: float = 0.5, extra_topics=(), close: bool = True,
              flush_every: int | None = None):
    """Return a bag with ``n`` JointStates on /joint_states and ``n`` torques on /joint_torques.

    Receive times are ``t0 + k * period_ns`` (torques 100 us later). ``flush_every``: close
    a chunk every that many samples (several chunks in a short bag). ``extra_topics``:
    ``(topic, type_name, payload_bytes)`` written once per sample, e.g. unknown types.
    Returns the (closed or open) writer.
    """
    from rclpy.serialization import serialize_message
    from adaptive_control.bag import qos
    from adaptive_control.bag.writer import BagWriter
    t0_ns = time.time_ns() if t0_ns is None else t0_ns
    w = BagWriter(path, chunk_duration=chunk_duration)
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos.profile(depth=10)])
    w.add_topic('/joint_torques', 'std_msgs/msg/Float64MultiArray', [qos.profile(depth=10)])
    for topic, type_name, _ in extra_topics:
        w.add_topic(topic, type_name, [qos.profile()])
    for k in range(n):
        t = t0_ns + k * period_ns
        w.write('/joint_states', serialize_message(joint_state(k, PERIOD_NS)), t)
        w.write('/joint_torques', serialize_message(torque(k)), t + 100_000)
        for topic, _, payload in extra_topics:
            w.write(topic, payload, t + 200_000)
        if flush_every and (k + 1) % flush_every == 0:
            w.flush()
    if close:
        w.close()
    return w


def chunk_offsets(mcap_file) -> list[int]:
    """Start offsets of the chunks of a finished file, from its summary (mcap SeekingReader)."""
    from mcap.reader import make_reader
    with open(mcap_file, 'rb') as f:
        summary = make_reader(f).get_summary()
    return sorted(ci.chunk_start_offset for ci in summary.chunk_indexes)


def run_cli(*args, env=None, timeout=60) -> subprocess.CompletedProcess:
    """``adaptive-control ARGS`` as a subprocess of the installed package."""
    from adaptive_control.testing.harness import executable
    return subprocess.run([executable('adaptive-control'), *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=timeout)


def can_mount_tmpfs(where: Path) -> bool:
    """Return True if this process may mount a tmpfs (root in a permissive container)."""
    if os.geteuid() != 0:
        return False
    where.mkdir(parents=True, exist_ok=True)
    ok = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=64k', 'tmpfs', str(where)],
                        capture_output=True).returncode == 0
    if ok:
        subprocess.run(['umount', str(where)], capture_output=True)
    return ok


class Tmpfs:
    """A size-limited tmpfs mounted for a test (``with Tmpfs(dir, '256k') as root: ...``)."""

    def __init__(self, where: Path, size: str, read_only: bool = False):
        self.where = Path(where)
        self.size = size
        self.read_only = read_only

    def __enter__(self) -> Path:
        self.where.mkdir(parents=True, exist_ok=True)
        opts = f'size={self.size}' + (',ro' if self.read_only else '')
        subprocess.run(['mount', '-t', 'tmpfs', '-o', opts, 'tmpfs', str(self.where)],
                       check=True, capture_output=True)
        return self.where

    def __exit__(self, *exc) -> None:
        subprocess.run(['umount', '-l', str(self.where)], capture_output=True)


# --- process tests: publishing from the test node --------------------------------------------

def control_publishers(node, depth: int | None = None):
    """Create publishers of /joint_states and /joint_torques with the nodes' QoS (QOS_CONTROL)."""
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from adaptive_control.nodes.common import QOS_CONTROL
    qos = QOS_CONTROL if depth is None else QoSProfile(
        history=QOS_CONTROL.history, depth=depth, reliability=QOS_CONTROL.reliability,
        durability=QOS_CONTROL.durability)
    return (node.create_publisher(JointState, '/joint_states', qos),
            node.create_publisher(Float64MultiArray, '/joint_torques', qos))


def wait_recorder_subscribed(node, publishers, timeout: float = 15.0) -> bool:
    """Wait until every publisher is matched with a subscription (the recorder's)."""
    from adaptive_control.testing.harness import spin_until
    ok = spin_until(node, lambda: all(p.get_subscription_count() > 0 for p in publishers),
                    timeout, period=0.05)
    if ok:
        spin_until(node, lambda: False, 0.3)   # let the reliable readers settle
    return ok


def publish_at(publishers, n: int, rate: float = 1000.0, stop=None, start: int = 0) -> dict:
    """Publish samples ``start .. start+n-1`` (state + torque) at ``rate`` Hz, busy-waiting.

    ``stop(k)`` returning true ends early. Returns ``{'published': count, 'seconds': wall,
    'late': samples sent > 1 ms behind schedule}``.
    """
    import time as _time
    state_pub, torque_pub = publishers
    period = 1.0 / rate
    t0 = _time.perf_counter()
    late = 0
    k = start
    for i in range(n):
        if stop is not None and stop(k):
            break
        state_pub.publish(joint_state(k))
        torque_pub.publish(torque(k))
        k += 1
        target = t0 + (i + 1) * period
        now = _time.perf_counter()
        if now - target > 1e-3:
            late += 1
        while _time.perf_counter() < target:
            pass
    return {'published': k - start, 'seconds': _time.perf_counter() - t0, 'late': late}


# --- checks of the helpers ---------------------------------------------------------------------

def test_write_bag_helper_makes_several_chunks(tmp_path):
    write_bag(tmp_path / 'b', n=300, flush_every=100)
    offsets = chunk_offsets(tmp_path / 'b' / 'b_0.mcap')
    assert len(offsets) == 3
    assert offsets == sorted(set(offsets))


def test_joint_state_helper_identifies_the_sample():
    a, b = joint_state(1), joint_state(2)
    assert a.position != b.position
    assert b.header.stamp.nanosec == 2 * PERIOD_NS


if __name__ == '__main__':
    sys.exit(pytest.main([__file__]))
