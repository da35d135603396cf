"""Smoke test of the benchmark suite: ``benchmarks/run_all.py --quick`` runs and writes JSON.

The run starts the real nodes (plant, controller, echo node, recorder) on this test's isolated
domain. Only structure is asserted -- keys, exit codes, message counts, the matching method --
never a timing number: those belong to the benchmark's report, not to a test on a shared
machine. The probe's CDR readers are checked against rclpy's own serialization.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / 'benchmarks'
MODULES = {'laws': 'bench_laws', 'core': 'bench_core', 'arm': 'bench_arm', 'ros': 'bench_ros',
           'ros_arm': 'bench_ros_arm', 'recorder': 'bench_recorder',
           'multihost': 'bench_multihost', 'foxglove': 'bench_foxglove', 'study': 'bench_study'}


def _bench_ros():
    sys.path.insert(0, str(BENCH))
    import bench_ros
    return bench_ros


@pytest.mark.parametrize('seed', range(3))
def test_probe_reads_cdr_like_rclpy(seed):
    """The probe's direct CDR readers return what ``deserialize_message`` would."""
    import random

    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    br = _bench_ros()
    rng = random.Random(seed)
    for _ in range(300):
        m = JointState()
        m.header.stamp.sec = rng.randint(0, 10**6)
        m.header.stamp.nanosec = rng.randint(0, 999_999_999)
        m.header.frame_id = 'f' * rng.randint(0, 6)
        m.name = ['j' * rng.randint(1, 7) for _ in range(rng.randint(0, 3))]
        m.position = [rng.random() for _ in range(rng.randint(0, 3))]
        m.velocity = [rng.random() for _ in range(rng.randint(0, 3))]
        m.effort = [rng.uniform(-200, 200) for _ in range(rng.choice((0, 1, 2, 3)))]
        data = serialize_message(m)
        stamp, effort = br.cdr_joint_state(data)
        assert stamp == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert br.cdr_stamp(data) == stamp
        assert effort == (tuple(m.effort[:2]) if len(m.effort) >= 2 else ())
        a = Float64MultiArray(data=[rng.uniform(-200, 200) for _ in range(rng.choice((0, 2, 5)))])
        a.layout.dim = [MultiArrayDimension(label='l' * rng.randint(0, 9), size=2, stride=2)
                        for _ in range(rng.randint(0, 2))]
        a.layout.data_offset = rng.randint(0, 3)
        got = br.cdr_float64_array(serialize_message(a))
        assert got == (tuple(a.data[:2]) if len(a.data) >= 2 else ())


def _no_error(d: dict, where: str) -> None:
    assert not d.get('error'), f"{where}: {d.get('error')}\n{d.get('logs', '')}"


@pytest.fixture(scope='module')
def quick_results(tmp_path_factory):
    """Run ``run_all.py --quick`` once on an isolated domain; the parsed JSON."""
    from adaptive_control.testing import harness

    lease = harness.allocate_domain()
    tmp = tmp_path_factory.mktemp('bench')
    out = tmp / 'results.json'
    try:
        env = harness.ros_env(lease.domain_id, tmp / 'ros_log')
        proc = subprocess.run([sys.executable, str(BENCH / 'run_all.py'), '--quick',
                               '--json', str(out)], env=env, cwd=str(tmp),
                              capture_output=True, text=True, timeout=550)
    finally:
        lease.release()
    assert proc.returncode == 0, (proc.stdout[-4000:], proc.stderr[-4000:])
    assert out.is_file(), 'run_all.py wrote no JSON file'
    return json.loads(out.read_text()), proc.stdout


@pytest.mark.timeout(600)
@pytest.mark.ros
@pytest.mark.slow
def test_run_all_quick_writes_every_module(quick_results):
    doc, stdout = quick_results
    meta = doc['meta']
    assert meta['quick'] is True
    for key in ('load_start', 'load_end'):
        assert {'1min', '5min', '15min', 'cpus'} <= set(meta[key])
    results = doc['results']
    assert set(results) == set(MODULES)
    for key, name in MODULES.items():
        expected = 'ok' if (BENCH / f'{name}.py').is_file() else 'skipped'
        if key == 'multihost':
            from adaptive_control.testing import netns
            expected = 'skipped' if netns.unavailable() else expected
        assert results[key]['status'] == expected, results[key].get('error')
    # one table, printed and stored
    assert doc['table'] and doc['table'][0].startswith('benchmarks ')
    assert all(line in stdout for line in doc['table'])


@pytest.mark.timeout(600)
@pytest.mark.ros
@pytest.mark.slow
def test_ros_loop_results_have_both_targets(quick_results):
    doc, _ = quick_results
    ros = doc['results']['ros']['result']
    for target, matching in (('echo', 'echo stamp'), ('controller', 'reference stamp')):
        r = ros['realtime'][target]
        _no_error(r, f'realtime {target}')
        assert set(r['exit_codes'].values()) == {0}
        assert r['states_received'] > 0 and r['torques_received'] > 0
        assert r['matching'].startswith(matching)   # '..., paired by send time (...)'
        assert {'p50', 'p99', 'max', 'n'} <= set(r['latency_us'])
        assert {'p50', 'p99', 'max', 'n'} <= set(r['input_period_us'])
        assert r['latency_us']['n'] > 0
        assert {'n', 'misses', 'late_1', 'miss_percent', 'unmatched'} <= set(r['deadline'])
        assert r['deadline']['n'] > 0
        assert {'torques_at_plant', 'states_at_probe'} <= set(r['lost_messages'])
        assert {'sim_plant', target, 'probe'} <= set(r['cpu_percent'])
        assert {'sim_plant', target} <= set(r['rss_mb'])
        assert {'1min', 'cpus'} <= set(r['load_start'])
    for target in ('echo', 'controller', 'composed'):
        r = ros['lockstep'][target]
        _no_error(r, f'lockstep {target}')
        assert set(r['exit_codes'].values()) == {0}
        assert r['plant']['published'] == r['steps'] + 1
        assert r['steps_per_s'] is not None
    assert {'latency_probe_p50_over_floor_ms', 'lockstep_ratio', 'meets_targets'} \
        <= set(ros['vs_floor'])


@pytest.mark.timeout(600)
@pytest.mark.ros
@pytest.mark.slow
def test_transport_floor_measured_in_the_same_run(quick_results):
    """The bare ping-pong floors (pingpong.py) ran next to lock-step, every answer matched."""
    doc, stdout = quick_results
    ros = doc['results']['ros']['result']
    floor = ros['transport_floor']
    _no_error(floor, 'transport_floor')
    for setup, procs in (('cross_process', {'ping', 'pong'}), ('one_process', {'ping'})):
        r = floor[setup]
        _no_error(r, f'transport_floor {setup}')
        assert r['exit_codes'] == dict.fromkeys(procs, 0)
        assert r['round_trips'] == ros['pingpong_round_trips'] > 0
        assert r['answers'] >= r['round_trips'] + r['warmup']
        assert r['wrong_answers'] == 0
        assert r['rtt_us']['n'] == r['round_trips']
        assert r['round_trips_per_s'] is not None
        assert {'1min', 'cpus'} <= set(r['load_start'])
    v = ros['vs_floor']
    assert {'echo', 'pingpong_cross_process', 'pingpong_one_process'} \
        <= set(v['lockstep_floors_per_s'])
    assert isinstance(v['lockstep_target_above'], list)
    for label in ('lock-step steps/s: controller', 'lock-step steps/s: echo',
                  'lock-step steps/s: composed (one process)',
                  'bare ping-pong (cross-process) round trips/s',
                  'bare ping-pong (one process) round trips/s'):
        assert label in stdout


@pytest.mark.timeout(600)
@pytest.mark.ros
@pytest.mark.slow
def test_recorder_results_account_for_every_message(quick_results):
    doc, _ = quick_results
    rec = doc['results']['recorder']['result']
    t = rec['throughput']
    _no_error(t, 'recorder throughput')
    assert t['steps']
    for st in t['steps']:
        assert st['sent'] > 0
        assert st['recorded'] + st['dropped'] == st['sent']
    b = rec['bag']
    _no_error(b, 'recorder bag')
    assert b['bag_bytes'] > 0 and b['bytes_per_sim_second'] > 0
    assert '/joint_states' in b['topics'] and '/joint_torques' in b['topics']
