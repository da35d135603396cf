"""Damaged bags: truncated, corrupted, stale or missing metadata, disk full, unknown types.

Every case is a real file damaged the way it happens (cut at an arbitrary byte, a flipped
byte, a file size limit reached while writing); the expectation is always the same: what is
readable is returned, what is not is reported with the file and the byte offset.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from adaptive_control.bag.reader import BagReader, check_metadata
from adaptive_control.bag.reindex import reindex

from test_bag_support import Tmpfs, can_mount_tmpfs, chunk_offsets, run_cli, write_bag

N = 300          # samples per bag, 3 chunks of 100 samples (200 messages) each


@pytest.fixture
def bag(tmp_path):
    path = tmp_path / 'b'
    write_bag(path, n=N, flush_every=100)
    return path


def _mcap(bag):
    return bag / f'{bag.name}_0.mcap'


# --- truncation -------------------------------------------------------------------------------

@pytest.mark.parametrize('where', ['inside second chunk', 'inside third chunk', 'after data end'])
def test_truncated_file_reads_up_to_the_broken_record(bag, where):
    mcap = _mcap(bag)
    offsets = chunk_offsets(mcap)
    size = mcap.stat().st_size
    cut, readable, broken_at = {
        'inside second chunk': (offsets[1] + 500, 200, offsets[1]),
        'inside third chunk': (offsets[2] + 9 + 3, 400, offsets[2]),
        'after data end': (size - 40, 600, None),
    }[where]
    with open(mcap, 'r+b') as f:
        f.truncate(cut)
    summary = BagReader(bag).scan()
    assert summary.message_count == readable
    assert summary.counts() == {'/joint_states': readable // 2, '/joint_torques': readable // 2}
    (problem,) = summary.problems
    assert problem.kind == 'truncated'
    assert problem.file == str(mcap)
    if broken_at is not None:
        assert problem.offset == broken_at
        assert 'truncated CHUNK record' in problem.reason
    stale = check_metadata(summary, BagReader(bag).metadata)
    assert bool(stale) == (readable < 2 * N)   # metadata.yaml now counts messages that are gone


def test_file_cut_at_a_chunk_boundary_is_a_crashed_recording(bag):
    mcap = _mcap(bag)
    offsets = chunk_offsets(mcap)
    with open(mcap, 'r+b') as f:   # cut just before chunk 3 (its message indexes stay)
        f.truncate(offsets[2])
    summary = BagReader(bag).scan()
    assert summary.message_count == 400
    (problem,) = summary.problems
    assert problem.kind == 'truncated' and problem.offset == offsets[2]
    assert 'did not finish' in problem.reason
    assert summary.finished == {mcap.name: False}


# --- corruption -------------------------------------------------------------------------------

def test_corrupted_chunk_is_skipped_and_reported(bag):
    mcap = _mcap(bag)
    offsets = chunk_offsets(mcap)
    with open(mcap, 'r+b') as f:   # one byte inside the payload of chunk 2
        f.seek(offsets[1] + 200)
        b = f.read(1)
        f.seek(offsets[1] + 200)
        f.write(bytes([b[0] ^ 0xFF]))
    reader = BagReader(bag)
    summary = reader.scan()
    assert summary.message_count == 400           # chunks 1 and 3
    kinds = {p.kind for p in summary.problems}
    assert 'corrupt' in kinds
    crc = [p for p in summary.problems if 'CRC' in p.reason]
    assert crc and crc[0].offset == offsets[1] and crc[0].file == str(mcap)
    stamps = [m.log_time for m in reader.messages(['/joint_states'])]
    assert len(stamps) == 200 and stamps == sorted(stamps)


def test_garbage_record_header_stops_reading_there(bag):
    mcap = _mcap(bag)
    offsets = chunk_offsets(mcap)
    with open(mcap, 'r+b') as f:
        f.seek(offsets[2])
        f.write(b'\x00')                          # opcode 0 is not a record
    summary = BagReader(bag).scan()
    assert summary.message_count == 400
    (problem,) = [p for p in summary.problems if p.offset == offsets[2]]
    assert problem.kind == 'corrupt' and 'unreadable record header' in problem.reason


def test_not_an_mcap_file(tmp_path):
    d = tmp_path / 'junk'
    d.mkdir()
    (d / 'junk_0.mcap').write_bytes(b'hello world, not a bag' * 10)
    summary = BagReader(d).scan()
    assert summary.message_count == 0
    assert summary.problems[0].offset == 0 and 'magic' in summary.problems[0].reason


# --- reindex ------------------------------------------------------------------------------------

def test_reindex_rebuilds_missing_metadata(bag):
    mcap = _mcap(bag)
    offsets = chunk_offsets(mcap)
    with open(mcap, 'r+b') as f:
        f.truncate(offsets[2] + 100)
    (bag / 'metadata.yaml').unlink()
    meta, summary = reindex(bag)
    assert meta.message_count == 400
    reader = BagReader(bag)
    assert check_metadata(reader.scan(), reader.metadata) == []
    assert reader.metadata.custom_data['reindexed'] == 'true'
    assert reader.metadata.topic_counts() == {'/joint_states': 200, '/joint_torques': 200}


@pytest.mark.parametrize('damage', ['truncated', 'corrupted'])
def test_reindex_repair_writes_a_finished_file_and_keeps_the_original(bag, damage):
    from mcap.reader import make_reader
    mcap = _mcap(bag)
    offsets = chunk_offsets(mcap)
    with open(mcap, 'r+b') as f:
        if damage == 'truncated':
            f.truncate(offsets[2] + 100)
        else:
            f.seek(offsets[1] + 200)
            b = f.read(1)
            f.seek(offsets[1] + 200)
            f.write(bytes([b[0] ^ 0xFF]))
    original = mcap.read_bytes()
    meta, damaged_scan = reindex(bag, repair=True)
    assert damaged_scan.problems                      # what was wrong is still reported
    assert (bag / 'b_0.mcap.damaged').read_bytes() == original
    with open(mcap, 'rb') as f:                       # a strict reader: summary and indexes
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count == 400
        assert sum(1 for _ in reader.iter_messages()) == 400
    fresh = BagReader(bag)
    summary = fresh.scan()
    assert summary.ok, summary.problems
    assert check_metadata(summary, fresh.metadata) == []
    assert fresh.metadata.custom_data['repaired'] == 'b_0.mcap'
    assert summary.topics['/joint_states'].type_description_hash.startswith('RIHS01_')


def test_bag_cli_info_and_reindex(bag):
    mcap = _mcap(bag)
    offsets = chunk_offsets(mcap)
    ok = run_cli('bag', 'info', bag)
    assert ok.returncode == 0, ok.stderr
    assert 'Messages:          600' in ok.stdout and 'sensor_msgs/msg/JointState' in ok.stdout
    with open(mcap, 'r+b') as f:
        f.truncate(offsets[1] + 50)
    info = run_cli('bag', 'info', bag)
    assert info.returncode == 3
    assert f'{mcap}: offset {offsets[1]}' in info.stdout
    assert 'bag reindex' in info.stdout            # metadata.yaml is stale: says how to fix
    rx = run_cli('bag', 'reindex', bag)
    assert rx.returncode == 0, rx.stderr
    assert f'offset {offsets[1]}' in rx.stderr     # the damage is still reported
    js = run_cli('bag', 'info', '--json', bag)
    doc = json.loads(js.stdout)
    assert doc['message_count'] == 200 and doc['metadata_issues'] == []
    assert run_cli('bag', 'info', bag.parent / 'nothing').returncode == 2


# --- unknown types -------------------------------------------------------------------------------

def test_unknown_type_is_reported_not_fatal(tmp_path):
    path = tmp_path / 'b'
    write_bag(path, n=20, extra_topics=[('/mystery', 'no_such_msgs/msg/Thing', b'\x00\x01\x00\x00'
                                         b'\x07\x00\x00\x00')])
    reader = BagReader(path)
    summary = reader.scan()
    assert summary.counts()['/mystery'] == 20
    (p,) = summary.problems
    assert p.kind == 'undecodable' and 'no_such_msgs/msg/Thing' in p.reason
    decoded = list(reader.decoded_messages())
    assert {m.topic for m, _ in decoded} == {'/joint_states', '/joint_torques'}
    assert any('/mystery' in str(q) for q in reader.problems)
    info = run_cli('bag', 'info', path)
    assert info.returncode == 0 and 'no_such_msgs/msg/Thing' in info.stdout


# --- disk full ------------------------------------------------------------------------------------

WRITER_CHILD = textwrap.dedent('''
    import resource, sys
    from rclpy.serialization import serialize_message
    from adaptive_control.bag.writer import BagWriter, BagWriteError
    sys.path.insert(0, sys.argv[3])
    from test_bag_support import joint_state
    limit = int(sys.argv[2])
    if limit:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    w = BagWriter(sys.argv[1], chunk_duration=0.5)
    w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    k = 0
    try:
        while k < 10**6:
            w.write('/joint_states', serialize_message(joint_state(k)), 10**18 + k * 10**6)
            k += 1
            if k % 50 == 0:
                w.flush()
    except BagWriteError as exc:
        print('WRITE-ERROR', exc, flush=True)
    w.close()
    print('written', k, 'kept', w.metadata().message_count, flush=True)
''')


def _disk_full_child(bag, limit: int, tmp_path):
    script = tmp_path / 'child.py'
    script.write_text(WRITER_CHILD)
    test_dir = os.path.dirname(os.path.abspath(__file__))
    return subprocess.run([sys.executable, str(script), str(bag), str(limit), test_dir],
                          capture_output=True, text=True, timeout=120)


def _check_disk_full_bag(bag, out):
    assert 'WRITE-ERROR' in out.stdout, out.stdout + out.stderr
    reason = out.stdout.split('WRITE-ERROR', 1)[1].splitlines()[0]
    assert 'write failed at offset' in reason and str(_mcap(bag)) in reason
    kept = int(out.stdout.split('kept')[1].split()[0])
    assert kept > 0
    reader = BagReader(bag)
    summary = reader.scan()
    assert summary.message_count == kept
    assert [p.kind for p in summary.problems] == ['truncated']
    assert 'did not finish' in summary.problems[0].reason    # cut at a chunk boundary
    assert check_metadata(summary, reader.metadata) == []


def test_file_size_limit_while_writing(tmp_path):
    """RLIMIT_FSIZE in a child process: write(2) fails with EFBIG like on a full disk."""
    bag = tmp_path / 'b'
    out = _disk_full_child(bag, 200_000, tmp_path)
    assert 'File too large' in out.stdout
    _check_disk_full_bag(bag, out)
    assert _mcap(bag).stat().st_size <= 200_000


def test_full_tmpfs_while_writing(tmp_path):
    if not can_mount_tmpfs(tmp_path / 'probe'):
        pytest.skip('cannot mount a tmpfs here (not root): covered by the RLIMIT_FSIZE test')
    with Tmpfs(tmp_path / 'small', '256k') as root:
        bag = root / 'b'
        out = _disk_full_child(bag, 0, tmp_path)
        assert 'No space left on device' in out.stdout
        _check_disk_full_bag(bag, out)
        shutil.rmtree(bag)


def test_a_disk_filled_to_the_last_byte_still_gets_the_metadata(tmp_path):
    """Nothing left when the bag is closed: the room kept for ``metadata.yaml`` is used.

    Another file takes every free byte after 100 samples are committed; the next chunk
    fails, the ``.mcap`` is cut back to its last complete chunk (which frees nothing here), and
    ``metadata.yaml`` is still written, describing what the file holds.
    """
    from rclpy.serialization import serialize_message

    from adaptive_control.bag.writer import RESERVE_NAME, BagWriter, BagWriteError
    from test_bag_support import joint_state
    if not can_mount_tmpfs(tmp_path / 'probe'):
        pytest.skip('cannot mount a tmpfs here (not root)')
    with Tmpfs(tmp_path / 'small', '256k') as root:
        w = BagWriter(root / 'b', chunk_duration=0.5)
        w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        for k in range(100):
            w.write('/joint_states', serialize_message(joint_state(k)), 10**18 + k * 10**6)
        w.flush()
        assert (root / 'b' / RESERVE_NAME).is_file()
        fd = os.open(root / 'filler', os.O_WRONLY | os.O_CREAT)
        for size in (65536, 4096, 1):                # every byte that is left
            try:
                while True:
                    os.write(fd, bytes(size))
            except OSError:
                pass
        os.close(fd)
        with pytest.raises(BagWriteError, match='write failed at offset'):
            for k in range(100, 10_000):
                w.write('/joint_states', serialize_message(joint_state(k)), 10**18 + k * 10**6)
                if k % 50 == 0:
                    w.flush()
        w.close()
        reader = BagReader(root / 'b')
        summary = reader.scan()
        assert summary.message_count >= 100     # a small chunk may fit in the file's last page
        assert check_metadata(summary, reader.metadata) == []
        assert sorted(p.name for p in (root / 'b').iterdir()) == ['b_0.mcap', 'metadata.yaml']
