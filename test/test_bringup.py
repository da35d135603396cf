"""``adaptive-control bringup``: plant + controller (+ recorder) as child processes."""
from __future__ import annotations

import importlib.util
import signal
import time

import psutil
import pytest
import yaml

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]


def bringup(launch, ros_domain, *args, name='bringup'):
    return launch('adaptive-control', 'bringup', '--domain-id', str(ros_domain), *args,
                  name=name)


def _children_gone(pids, timeout=5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE
                   for p in pids):
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_bringup_lockstep_runs_and_exits_0(launch, ros_domain, tmp_path):
    proc = bringup(launch, ros_domain, '--mode', 'lockstep', '--duration', '0.3',
                   '--law', 'tomei', '--log-dir', str(tmp_path / 'logs'))
    assert proc.wait(120) == 0, proc.output()
    out = proc.output()
    assert 'done: exit codes sim_plant 0, controller 0' in out, out
    assert '301 states' in out, out        # N + 1 samples of 0.3 s at 1 kHz
    assert (tmp_path / 'logs' / 'sim_plant.log').is_file()
    assert 'law tomei' in (tmp_path / 'logs' / 'controller.log').read_text()


@pytest.mark.slow
def test_bringup_composed_records_the_whole_run(launch, ros_domain, tmp_path):
    """``--composed``: one process for plant and controller.

    The per-node options still reach the right node (law, duration), and the recorder still
    sees every message.
    """
    bag = tmp_path / 'bag'
    proc = bringup(launch, ros_domain, '--composed', '--duration', '0.3', '--law', 'tomei',
                   '--record', str(bag), '--log-dir', str(tmp_path / 'logs'))
    assert proc.wait(120) == 0, proc.output()
    out = proc.output()
    assert 'done: exit codes composed 0, recorder 0' in out, out
    assert '301 states' in out, out
    assert 'law tomei' in (tmp_path / 'logs' / 'composed.log').read_text()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    for topic in ('/joint_states', '/joint_torques', '/adaptive_controller/theta_hat'):
        assert counts.get(topic) == 301, counts


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec('adaptive_control.nodes.recorder') is None,
                    reason='the recorder node is not installed')
def test_bringup_records_the_whole_run(launch, ros_domain, tmp_path):
    bag = tmp_path / 'bag'
    proc = bringup(launch, ros_domain, '--duration', '0.3', '--record', str(bag),
                   '--log-dir', str(tmp_path / 'logs'))
    assert proc.wait(120) == 0, proc.output()
    assert 'recorder 0' in proc.output()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    for topic in ('/joint_states', '/joint_torques', '/adaptive_controller/theta_hat',
                  '/adaptive_controller/reference', '/adaptive_controller/internals'):
        assert counts.get(topic) == 301, counts
    # an existing bag directory is refused before anything starts
    again = bringup(launch, ros_domain, '--duration', '0.3', '--record', str(bag),
                    name='bringup_again')
    assert again.wait(30) == 2
    assert 'exists' in again.output()


@pytest.mark.slow
def test_bringup_sigint_stops_everything_cleanly(launch, ros_domain, ros_node, tmp_path):
    from sensor_msgs.msg import JointState
    states = harness.collect(ros_node, JointState, '/joint_states')
    proc = bringup(launch, ros_domain, '--mode', 'realtime', '--duration', '0',
                   '--log-dir', str(tmp_path / 'logs'))
    assert harness.spin_until(ros_node, lambda: len(states) > 500, 60), proc.output()
    children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    assert len(children) >= 2
    assert proc.stop(signal.SIGINT, timeout=30) == 0, proc.output()
    assert _children_gone(children), children
    out = proc.output()
    assert 'exit codes sim_plant 0, controller 0' in out, out


def test_bringup_reports_a_failing_node(launch, ros_domain, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('adaptive_controller:\n  ros__parameters:\n    arteaga_tang:\n'
                   '      rho1: 1.5\n')
    proc = bringup(launch, ros_domain, '--params', str(bad), '--duration', '1',
                   '--log-dir', str(tmp_path / 'logs'))
    assert proc.wait(60) == 1, proc.output()
    out = proc.output()
    assert 'controller exited early' in out and 'arteaga_tang.rho1' in out, out
    assert 'FAILED' in out


@pytest.mark.parametrize('args,needle', [
    (['--law', 'pid'], 'invalid choice'),
    (['--mode', 'fast'], 'invalid choice'),
    (['--params', '/nonexistent/p.yaml'], '/nonexistent/p.yaml'),
    (['--duration', '-1'], '--duration'),
    (['--composed', '--keystore', '/tmp'], 'one SROS2 enclave'),
])
def test_bringup_bad_arguments(launch, ros_domain, args, needle):
    proc = bringup(launch, ros_domain, *args)
    assert proc.wait(30) == 2, proc.output()
    assert needle in proc.output()
