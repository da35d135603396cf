"""The ``recorder`` executable as a real process on an isolated ROS graph.

Messages are published at 1 kHz from the test process with the nodes' QoS and read back from
the bag files; faults are real (a file as the parent directory, a full tmpfs or a file size
limit, SIGTERM, SIGKILL, a message package missing from the recorder's environment).
"""
from __future__ import annotations

import signal
import time

import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from adaptive_control.bag.metadata import read_metadata
from adaptive_control.bag.reader import BagReader, check_metadata
from adaptive_control.testing.harness import spin_until, summary as run_summary

from test_bag_support import (Tmpfs, can_mount_tmpfs, control_publishers, joint_state,
                              publish_at, run_cli, torque, wait_recorder_subscribed)

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _recorder(launch, bag, *params, topics=('/joint_states', '/joint_torques'), env=None):
    cmd = ['recorder', '--ros-args', '-p', f'output:={bag}',
           '-p', 'topics:=[' + ','.join(topics) + ']']
    for p in params:
        cmd += ['-p', p]
    return launch(*cmd, env=env)


def _decoded(bag, topic, cls):
    return [deserialize_message(m.data, cls) for m in BagReader(bag).messages([topic])]


def test_round_trip_at_1khz_and_a_late_topic(launch, ros_node, tmp_path):
    """Every message, bit for bit.

    The publishers keep 1000 samples for repairs: with the nodes' depth 10 a loaded machine
    loses samples before the recorder ever sees them (the recorder then reports them, see the
    next test).
    """
    bag = tmp_path / 'bag'
    rec = _recorder(launch, bag, topics=('/joint_states', '/joint_torques', '/late'))
    pubs = control_publishers(ros_node, depth=1000)
    assert wait_recorder_subscribed(ros_node, pubs), rec.output()
    n = 3000
    stats = publish_at(pubs, n, 1000.0)
    # a topic that appears only now is picked up by the recorder's graph polling
    late = ros_node.create_publisher(String, '/late', 10)
    assert wait_recorder_subscribed(ros_node, [late], 10.0), rec.output()
    for i in range(5):
        late.publish(String(data=f'late {i}'))
    spin_until(ros_node, lambda: False, 1.0)
    assert rec.stop(signal.SIGINT) == 0, rec.output()

    reader = BagReader(bag)
    summary = reader.scan()
    assert summary.ok, summary.problems
    assert summary.counts() == {'/joint_states': n, '/joint_torques': n, '/late': 5}, (
        stats, rec.output())
    assert _decoded(bag, '/joint_states', JointState) == [joint_state(k) for k in range(n)]
    assert _decoded(bag, '/joint_torques', Float64MultiArray) == [torque(k) for k in range(n)]
    assert [m.data for m in _decoded(bag, '/late', String)] == [f'late {i}' for i in range(5)]
    meta = read_metadata(bag)
    assert check_metadata(summary, meta) == []
    assert meta.custom_data['dropped_stamp_gaps'] == '0'
    js = summary.topics['/joint_states']
    assert js.offered_qos_profiles[0]['reliability'] == 'reliable'
    assert js.type_description_hash.startswith('RIHS01_')
    done = run_summary(rec.ros_log_dir, 'recorder')
    assert done['end'] == 'stopped' and done['write_error'] is None, done
    assert done['messages'] == 2 * n + 5 == meta.message_count
    assert {t: (e['received'], e['written']) for t, e in done['topics'].items()} == {
        '/joint_states': (n, n), '/joint_torques': (n, n), '/late': (5, 5)}, done
    assert done['topics']['/joint_states']['stamp_gaps']['missing'] == 0
    assert done['dropped_stamp_gaps'] == 0 and done['dropped_message_lost_events'] is None
    # the files and bytes of the bag directory as they are on disk
    assert done['files'] == {f.name: f.stat().st_size for f in bag.iterdir()}
    assert set(done['files']) == {'metadata.yaml', *meta.relative_file_paths}
    assert done['bytes'] == sum(done['files'].values())
    print(f'\n1 kHz round trip: {n} samples x 2 topics in {stats["seconds"]:.3f} s '
          f'({stats["late"]} sent late), 0 lost; bag {sum(f.stat().st_size for f in summary.files)}'
          f' bytes')


@pytest.mark.parametrize('lost_events', [False, True], ids=['stamp-gaps', 'with-lost-events'])
def test_lost_messages_are_counted(launch, ros_node, tmp_path, lost_events):
    """Freeze the recorder (SIGSTOP) for 1.5 s while depth-10 publishers go on at 1 kHz.

    The samples it misses are gone for good; the bag and the recorder's report account for
    them. The middleware's message-lost events are counted only when asked for
    (``count_lost_events``); otherwise the metadata says so instead of a 0.
    """
    bag = tmp_path / 'bag'
    rec = _recorder(launch, bag, f'count_lost_events:={str(lost_events).lower()}')
    pubs = control_publishers(ros_node)            # QOS_CONTROL: KEEP_LAST 10
    assert wait_recorder_subscribed(ros_node, pubs), rec.output()
    n = 4000

    def freeze(k):
        if k == 1000:
            rec.send_signal(signal.SIGSTOP)
        elif k == 2500:
            rec.send_signal(signal.SIGCONT)
        return False

    publish_at(pubs, n, 1000.0, stop=freeze)
    spin_until(ros_node, lambda: False, 1.0)
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    got = [m.header.stamp.sec * 1000 + m.header.stamp.nanosec // 1_000_000
           for m in _decoded(bag, '/joint_states', JointState)]
    assert got == sorted(got) and got[0] == 0 and got[-1] == n - 1
    lost = n - len(got)
    assert lost > 0, 'the freeze lost nothing: the test did not test anything'
    meta = read_metadata(bag)
    assert meta.custom_data['dropped_stamp_gaps'] == str(lost)
    done = run_summary(rec.ros_log_dir, 'recorder')
    assert done['dropped_stamp_gaps'] == lost
    assert done['topics']['/joint_states']['stamp_gaps']['missing'] == lost, done
    events = meta.custom_data['dropped_message_lost_events']
    if lost_events:
        assert events.isdigit(), events
        assert done['dropped_message_lost_events'] == int(events)
        assert done['dropped_message_lost_events'] == sum(
            e['message_lost'] for e in done['topics'].values())
    else:
        assert events == 'not counted'
        assert done['dropped_message_lost_events'] is None
        assert all(e['message_lost'] is None for e in done['topics'].values()), done
    print(f'\nrecorder frozen 1.5 s at 1 kHz: {lost} states lost, all {lost} counted by stamp '
          f"gaps; message-lost events: {meta.custom_data['dropped_message_lost_events']}")


def test_sigterm_while_messages_keep_coming_closes_the_bag(launch, ros_node, tmp_path):
    bag = tmp_path / 'bag'
    rec = _recorder(launch, bag)
    pubs = control_publishers(ros_node)
    assert wait_recorder_subscribed(ros_node, pubs), rec.output()
    sent = {}

    def stop(k):
        if k == 1000:
            rec.send_signal(signal.SIGTERM)
            sent['t'] = time.monotonic()
        return k > 1000 and (k % 50 == 0) and not rec.running()

    publish_at(pubs, 15_000, 1000.0, stop=stop)   # goes on until the recorder has exited
    assert rec.finish(10) == 0, rec.output()
    assert time.monotonic() - sent['t'] < 5.0, 'the recorder took too long to stop'
    reader = BagReader(bag)
    summary = reader.scan()
    assert summary.ok and all(summary.finished.values()), summary.problems
    assert check_metadata(summary, reader.metadata) == []
    got = _decoded(bag, '/joint_states', JointState)
    assert len(got) >= 1000 and got == [joint_state(k) for k in range(len(got))]


def test_sigkill_loses_at_most_the_last_chunk(launch, ros_node, tmp_path):
    bag = tmp_path / 'bag'
    rec = _recorder(launch, bag, 'chunk_duration:=0.5')
    pubs = control_publishers(ros_node)
    assert wait_recorder_subscribed(ros_node, pubs), rec.output()
    kill_at = 2500
    killed = {}

    def stop(k):
        if k == kill_at:
            rec.kill()
            killed['k'] = k
        return k >= kill_at + 200

    publish_at(pubs, 10_000, 1000.0, stop=stop)
    assert rec.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    summary = BagReader(bag).scan()
    assert [p.kind for p in summary.problems] == ['truncated']
    got = _decoded(bag, '/joint_states', JointState)
    assert got == [joint_state(k) for k in range(len(got))]   # a clean prefix, no holes
    lost_ms = killed['k'] - len(got)                         # samples published, not in bag
    assert 0 <= lost_ms <= 1000, lost_ms
    print(f'\nSIGKILL at sample {kill_at}: {len(got)} states readable, {lost_ms} lost '
          f'({lost_ms} ms of data; chunk_duration 0.5 s)')
    rx = run_cli('bag', 'reindex', bag)
    assert rx.returncode == 0, rx.stderr
    reader = BagReader(bag)
    assert check_metadata(reader.scan(), reader.metadata) == []
    assert reader.metadata.topic_counts()['/joint_states'] == len(got)


def test_existing_bag_is_refused_without_overwrite(launch, tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('keep me')
    rec = _recorder(launch, bag)
    assert rec.finish(20) == 2
    assert 'already exists' in rec.output() and str(bag) in rec.output()
    assert (bag / 'metadata.yaml').read_text() == 'keep me'
    rec = _recorder(launch, bag, 'overwrite:=true')
    assert rec.wait_for_output('recording to', 20), rec.output()
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    assert read_metadata(bag).message_count == 0


def test_sigint_as_start_up_ends_closes_the_bag(launch, tmp_path):
    """SIGINT right after 'recording to' (the node's last start-up steps) still closes the bag.

    The signal often lands before the node reaches its loop; without the close in the
    constructor the process exited 0 with no ``metadata.yaml`` (1 of 12 starts here).
    """
    for i in range(10):
        bag = tmp_path / f'bag{i}'
        rec = _recorder(launch, bag, topics=('/a', '/b'))
        assert rec.wait_for_output('recording to', 20), rec.output()
        assert rec.stop(signal.SIGINT) == 0, rec.output()
        meta = read_metadata(bag)
        assert meta is not None and meta.message_count == 0, (i, rec.output())


def test_missing_output_parameter(launch):
    rec = launch('recorder')
    assert rec.finish(20) == 2
    assert "parameter 'output' is required" in rec.output()


def test_unwritable_output(launch, tmp_path):
    (tmp_path / 'plain_file').write_text('x')
    rec = _recorder(launch, tmp_path / 'plain_file' / 'bag')
    assert rec.finish(20) == 2
    assert 'cannot create bag directory' in rec.output()
    assert str(tmp_path / 'plain_file' / 'bag') in rec.output()
    if can_mount_tmpfs(tmp_path / 'probe'):
        with Tmpfs(tmp_path / 'ro', '64k', read_only=True) as ro:
            rec = _recorder(launch, ro / 'bag')
            assert rec.finish(20) == 2
            assert 'Read-only file system' in rec.output(), rec.output()


def test_disk_full_stops_cleanly_and_keeps_the_data(launch, ros_node, ros_env_dict, tmp_path):
    limit = 400_000
    use_tmpfs = can_mount_tmpfs(tmp_path / 'probe')
    mount = Tmpfs(tmp_path / 'small', '400k') if use_tmpfs else None
    root = mount.__enter__() if mount else tmp_path
    try:
        bag = root / 'bag'
        if use_tmpfs:
            rec = _recorder(launch, bag)
        else:   # a file size limit: write(2) fails with EFBIG (Python ignores SIGXFSZ)
            rec = launch('prlimit', f'--fsize={limit}', 'recorder', '--ros-args', '-p',
                         f'output:={bag}', '-p', 'topics:=[/joint_states,/joint_torques]')
        pubs = control_publishers(ros_node)
        assert wait_recorder_subscribed(ros_node, pubs), rec.output()
        publish_at(pubs, 20_000, 1000.0, stop=lambda k: k % 100 == 0 and not rec.running())
        assert rec.finish(20) == 1, rec.output()
        out = rec.output()
        assert 'recording stopped' in out and 'write failed at offset' in out
        assert ('No space left on device' in out) or ('File too large' in out)
        reader = BagReader(bag)
        summary = reader.scan()
        assert summary.message_count > 0
        assert [p.kind for p in summary.problems] == ['truncated']
        assert check_metadata(summary, reader.metadata) == []
        assert 'write_error' in reader.metadata.custom_data
        done = run_summary(rec.ros_log_dir, 'recorder')
        assert done['end'] == 'write_error', done
        assert done['write_error'] == reader.metadata.custom_data['write_error']
        assert done['messages'] == summary.message_count
        got = _decoded(bag, '/joint_states', JointState)
        assert got == [joint_state(k) for k in range(len(got))]
    finally:
        if mount:
            mount.__exit__(None, None, None)


def test_unknown_type_is_reported_and_skipped(launch, ros_node, ros_env_dict, tmp_path):
    """geometry_msgs is hidden from the recorder's Python path: its Twist type is unknown there."""
    from geometry_msgs.msg import Twist
    shadow = tmp_path / 'shadow' / 'geometry_msgs'
    shadow.mkdir(parents=True)
    (shadow / '__init__.py').write_text('# no msg module here\n')
    env = dict(ros_env_dict, PYTHONPATH=str(tmp_path / 'shadow'))
    bag = tmp_path / 'bag'
    rec = _recorder(launch, bag, topics=('/cmd_vel', '/joint_states', '/joint_torques'), env=env)
    twist = ros_node.create_publisher(Twist, '/cmd_vel', 10)
    pubs = control_publishers(ros_node)
    assert wait_recorder_subscribed(ros_node, pubs), rec.output()
    assert rec.wait_for_output('/cmd_vel: type geometry_msgs/msg/Twist is not installed', 10), \
        rec.output()
    for _ in range(10):
        twist.publish(Twist())
    publish_at(pubs, 100, 1000.0)
    spin_until(ros_node, lambda: False, 0.5)
    assert ros_node.count_subscribers('/cmd_vel') == 0      # not subscribed, not crashed
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    assert BagReader(bag).scan().counts() == {'/joint_states': 100, '/joint_torques': 100}


def test_only_gap_topics_count_as_drops(launch, ros_node, tmp_path):
    """A JointState stream with gaps on purpose is reported per topic, not as drops.

    A controller skipping stale states publishes its reference only for the states it
    answers.
    """
    from adaptive_control.nodes.common import QOS_STREAM
    bag = tmp_path / 'bag'
    rec = _recorder(launch, bag, topics=('/joint_states', '/joint_torques', '/reference'))
    pubs = control_publishers(ros_node, depth=1000)
    ref = ros_node.create_publisher(JointState, '/reference', QOS_STREAM)
    assert wait_recorder_subscribed(ros_node, list(pubs) + [ref]), rec.output()
    skipped = 0
    for k in range(200):
        pubs[0].publish(joint_state(k))
        pubs[1].publish(torque(k))
        if k % 10 == 5:
            skipped += 1
        else:
            ref.publish(joint_state(k))
        spin_until(ros_node, lambda: False, 0.002)
    spin_until(ros_node, lambda: False, 1.0)
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    meta = read_metadata(bag)
    assert meta.custom_data['dropped_stamp_gaps'] == '0', meta.custom_data
    assert f'missing={skipped}' in meta.custom_data['stamp_gaps/reference']
    done = run_summary(rec.ros_log_dir, 'recorder')
    assert done['dropped_stamp_gaps'] == 0
    assert done['topics']['/reference']['stamp_gaps']['missing'] == skipped, done
