"""The bag format: rosbag2-compatible MCAP written by BagWriter, read back by independent readers.

Real rclpy serialization, real files; the independent readers are the ``mcap`` library's
SeekingReader (uses the summary section and chunk indexes) and ``mcap_ros2``'s decoder (uses
only the message definitions stored in the bag).
"""
from __future__ import annotations

import yaml
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message

from adaptive_control.bag import qos
from adaptive_control.bag.definitions import (DELIMITER, message_definition, share_dir,
                                              type_hash)
from adaptive_control.bag.drops import StampGaps, header_stamp_ns
from adaptive_control.bag.metadata import read_metadata
from adaptive_control.bag.reader import BagReader, check_metadata
from adaptive_control.bag.writer import BagError, BagExistsError, BagWriter

from test_bag_support import joint_state, torque, write_bag


# --- message definitions -----------------------------------------------------------------------

def test_joint_state_definition_is_rosbag2_ros2msg():
    d = message_definition('sensor_msgs/msg/JointState')
    assert d.encoding == 'ros2msg'
    own = (share_dir('sensor_msgs') / 'msg' / 'JointState.msg').read_text()
    assert d.text.startswith(own)
    blocks = d.text.split(DELIMITER)
    # JointState, then its dependencies (sorted, depth first), each exactly once
    assert [b.splitlines()[0] for b in blocks[1:]] == ['MSG: std_msgs/Header',
                                                       'MSG: builtin_interfaces/Time']
    assert d.text.count('MSG: builtin_interfaces/Time') == 1


def test_nested_definitions_are_complete():
    d = message_definition('diagnostic_msgs/msg/DiagnosticArray')
    for dep in ('std_msgs/Header', 'builtin_interfaces/Time', 'diagnostic_msgs/DiagnosticStatus',
                'diagnostic_msgs/KeyValue'):
        assert f'MSG: {dep}\n' in d.text
    d = message_definition('rcl_interfaces/msg/ParameterEvent')
    for dep in ('rcl_interfaces/Parameter', 'rcl_interfaces/ParameterValue'):
        assert f'MSG: {dep}\n' in d.text


@pytest.mark.parametrize('type_name,msg', [
    ('sensor_msgs/msg/JointState', joint_state(12345)),
    ('std_msgs/msg/Float64MultiArray', torque(7)),
])
def test_stored_definition_decodes_rclpy_bytes(type_name, msg):
    """mcap_ros2 builds a decoder from our definition text alone and reads rclpy's CDR."""
    from mcap.records import Schema
    d = message_definition(type_name)
    schema = Schema(id=1, name=type_name, encoding=d.encoding, data=d.data)
    decode = DecoderFactory().decoder_for('cdr', schema)
    out = decode(serialize_message(msg))
    if type_name.endswith('JointState'):
        assert list(out.position) == list(msg.position)
        assert out.header.stamp.nanosec == msg.header.stamp.nanosec
        assert list(out.name) == list(msg.name)
    else:
        assert list(out.data) == list(msg.data)
        assert out.layout.dim[0].label == 'tau_1,tau_2'


def test_unknown_type_has_unknown_encoding():
    d = message_definition('no_such_msgs/msg/Thing')
    assert (d.encoding, d.text) == ('unknown', '')
    assert type_hash('no_such_msgs/msg/Thing') == ''


def test_type_hash_is_rihs01_of_the_installed_type():
    h = type_hash('sensor_msgs/msg/JointState')
    assert h.startswith('RIHS01_') and len(h) == 7 + 64
    assert type_hash('sensor_msgs/JointState') == h
    assert type_hash('std_msgs/msg/Header') != h


@pytest.mark.ros
def test_type_hash_equals_what_the_middleware_announces(ros_node):
    from sensor_msgs.msg import JointState
    ros_node.create_publisher(JointState, '/hash_probe', 10)
    infos = ros_node.get_publishers_info_by_topic('/hash_probe')
    assert str(infos[0].topic_type_hash) == type_hash('sensor_msgs/msg/JointState')


# --- QoS ---------------------------------------------------------------------------------------

def test_qos_yaml_round_trip_and_legacy_integers():
    p = qos.profile(depth=7, reliability='best_effort', durability='transient_local')
    text = qos.dump([p])
    assert 'reliability: best_effort' in text and 'history: keep_last' in text
    assert qos.load(text) == [p]
    legacy = {'history': 3, 'depth': 0, 'reliability': 1, 'durability': 2,
              'deadline': {'sec': 9223372036, 'nsec': 854775807},
              'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 1,
              'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
              'avoid_ros_namespace_conventions': False}
    (n,) = qos.load(yaml.safe_dump([legacy]))
    assert (n['history'], n['reliability'], n['durability'], n['liveliness']) == \
        ('unknown', 'reliable', 'volatile', 'automatic')


def test_qos_rclpy_conversions():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    src = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    p = qos.from_rclpy(src)
    assert (p['reliability'], p['durability'], p['depth']) == ('best_effort', 'transient_local', 5)
    back = qos.to_rclpy(p, min_depth=100)
    assert back.reliability == ReliabilityPolicy.BEST_EFFORT
    assert back.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert back.history == HistoryPolicy.KEEP_LAST and back.depth == 100
    # what discovery reports for a remote publisher: history unknown, depth 0
    unknown = qos.to_rclpy(qos.profile(history='unknown', depth=0, reliability='unknown'))
    assert unknown.reliability == ReliabilityPolicy.RELIABLE and unknown.depth == 100


# --- writer -> independent readers -------------------------------------------------------------

def test_writer_output_read_by_mcap_seeking_reader_and_mcap_ros2(tmp_path):
    n = 250
    write_bag(tmp_path / 'run', n=n, flush_every=100)
    mcap_file = tmp_path / 'run' / 'run_0.mcap'
    with open(mcap_file, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == 2 * n
        assert len(summary.chunk_indexes) == 3
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas['sensor_msgs/msg/JointState'].encoding == 'ros2msg'
        channels = {c.topic: c for c in summary.channels.values()}
        js = channels['/joint_states']
        assert js.message_encoding == 'cdr'
        assert js.metadata['topic_type_hash'] == type_hash('sensor_msgs/msg/JointState')
        (offer,) = yaml.safe_load(js.metadata['offered_qos_profiles'])
        assert offer['reliability'] == 'reliable' and offer['depth'] == 10
        metas = list(reader.iter_metadata())
        assert metas[0].name == 'rosbag2' and metas[0].metadata['ROS_DISTRO']
        states = [msg for _, ch, _, msg in reader.iter_decoded_messages(['/joint_states'])]
    assert len(states) == n
    for k, msg in enumerate(states):
        expected = joint_state(k)
        assert list(msg.position) == list(expected.position)
        assert list(msg.effort) == list(expected.effort)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == k * 10**6


def test_our_reader_returns_bytes_rclpy_deserializes_to_the_sent_messages(tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    write_bag(tmp_path / 'b', n=120)
    reader = BagReader(tmp_path / 'b')
    got = {'/joint_states': [], '/joint_torques': []}
    for m in reader.messages():
        cls = JointState if m.topic == '/joint_states' else Float64MultiArray
        got[m.topic].append(deserialize_message(m.data, cls))
    assert got['/joint_states'] == [joint_state(k) for k in range(120)]
    assert got['/joint_torques'] == [torque(k) for k in range(120)]
    assert reader.problems == []
    # and the rclpy backend of decoded_messages gives the same objects
    decoded = [d for _, d in reader.decoded_messages(['/joint_states'], backend='rclpy')]
    assert decoded == got['/joint_states']


def test_metadata_yaml_is_version_9_and_consistent_with_the_file(tmp_path):
    t0 = 1_700_000_000_000_000_000
    write_bag(tmp_path / 'b', n=50, period_ns=1_000_000, t0_ns=t0)
    raw = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())
    info = raw['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['b_0.mcap']
    assert info['starting_time']['nanoseconds_since_epoch'] == t0
    assert info['duration']['nanoseconds'] == 49 * 1_000_000 + 100_000
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    js = topics['/joint_states']
    assert js['message_count'] == 50
    assert js['topic_metadata']['type'] == 'sensor_msgs/msg/JointState'
    assert js['topic_metadata']['serialization_format'] == 'cdr'
    assert js['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    assert js['topic_metadata']['offered_qos_profiles'][0]['history'] == 'keep_last'
    assert info['files'][0]['message_count'] == 100
    meta = read_metadata(tmp_path / 'b')
    summary = BagReader(tmp_path / 'b').scan()
    assert summary.ok, summary.problems
    assert check_metadata(summary, meta) == []


def test_check_metadata_sees_a_stale_file(tmp_path):
    write_bag(tmp_path / 'b', n=30)
    path = tmp_path / 'b' / 'metadata.yaml'
    path.write_text(path.read_text().replace('message_count: 30', 'message_count: 29', 1))
    reader = BagReader(tmp_path / 'b')
    issues = check_metadata(reader.scan(), reader.metadata)
    assert any('/joint_states' in i or '29' in i for i in issues)


# --- chunking: what a crash may lose --------------------------------------------------------------

def test_chunks_close_after_chunk_duration(tmp_path):
    import time
    w = BagWriter(tmp_path / 'b', chunk_duration=0.2)
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    start = w.committed_bytes
    w.write('/joint_states', serialize_message(joint_state(0)), time.time_ns())
    assert w.committed_bytes == start            # still in the open chunk
    assert not w.maybe_flush(now=time.monotonic() + 0.1)
    assert w.maybe_flush(now=time.monotonic() + 0.25)
    assert w.committed_bytes > start
    # what is committed is readable now, by a reader of the still-open file
    summary = BagReader(tmp_path / 'b').scan()
    assert summary.counts() == {'/joint_states': 1}
    assert [p.kind for p in summary.problems] == ['truncated']   # no footer yet
    w.close()
    assert BagReader(tmp_path / 'b').scan().ok


@pytest.mark.parametrize('bad', [0.0, -1.0, 1.5])
def test_chunk_duration_is_bounded(tmp_path, bad):
    with pytest.raises(ValueError, match='chunk_duration'):
        BagWriter(tmp_path / 'b', chunk_duration=bad)
    assert not (tmp_path / 'b').exists()


# --- output directory ---------------------------------------------------------------------------

def test_existing_directory_is_refused_and_left_alone(tmp_path):
    write_bag(tmp_path / 'b', n=5)
    before = sorted(p.name for p in (tmp_path / 'b').iterdir())
    with pytest.raises(BagExistsError, match='already exists'):
        BagWriter(tmp_path / 'b')
    assert sorted(p.name for p in (tmp_path / 'b').iterdir()) == before
    assert BagReader(tmp_path / 'b').scan().message_count == 10
    BagWriter(tmp_path / 'b', overwrite=True).close()
    assert BagReader(tmp_path / 'b').scan().message_count == 0


def test_overwrite_never_deletes_a_non_bag_directory(tmp_path):
    (tmp_path / 'data').mkdir()
    (tmp_path / 'data' / 'thesis.tex').write_text('precious')
    with pytest.raises(BagExistsError, match='not a bag directory'):
        BagWriter(tmp_path / 'data', overwrite=True)
    assert (tmp_path / 'data' / 'thesis.tex').read_text() == 'precious'


def test_unwritable_output_is_a_clear_error(tmp_path):
    (tmp_path / 'file').write_text('x')
    with pytest.raises(BagError, match='cannot create bag directory .*file/bag'):
        BagWriter(tmp_path / 'file' / 'bag')
    with pytest.raises(BagError, match='/proc'):
        BagWriter('/proc/adaptive_control_bag')


def test_missing_parents_are_created(tmp_path):
    BagWriter(tmp_path / 'a' / 'b' / 'run').close()
    assert (tmp_path / 'a' / 'b' / 'run' / 'metadata.yaml').is_file()


# --- drop counting -----------------------------------------------------------------------------

def test_stamp_gaps_count_missing_repeated_and_backwards_samples():
    g = StampGaps()
    stamps = list(range(0, 100))
    del stamps[60:63]                 # 3 lost
    stamps.insert(80, stamps[79])     # 1 repeated
    stamps.insert(90, 10)             # 1 backwards
    for s in stamps:
        g.add(s * 1_000_000)
    d = g.as_dict()
    assert (d['missing'], d['gaps'], d['repeated'], d['backwards']) == (3, 1, 1, 1)
    assert d['period_ns'] == 1_000_000


def test_header_stamp_from_cdr_bytes():
    assert header_stamp_ns(serialize_message(joint_state(1234))) == 1234 * 1_000_000
    assert header_stamp_ns(b'\x00\x01') is None
