"""The process-level harness itself: isolated domains, real processes, real topics, clean stop."""
from __future__ import annotations

import os
import signal
import subprocess
import time
import sys
from pathlib import Path

import pytest

from adaptive_control.testing import harness

pytestmark = pytest.mark.ros

TALKER = r'''
import sys
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('talker')
pub = node.create_publisher(String, 'chatter', 10)
count = [0]
def tick():
    count[0] += 1
    pub.publish(String(data=f'hello {count[0]}'))
node.create_timer(0.02, tick)
print('talker up', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
print('talker stopped cleanly', flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


def test_harness_is_installed_and_imports_without_pytest(tmp_path):
    """The benchmarks import the harness from the installed package, where pytest may be absent."""
    code = ('import sys; sys.modules["pytest"] = None\n'
            'from adaptive_control.testing import harness\n'
            'print(harness.__file__)')
    res = subprocess.run([sys.executable, '-c', code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert Path(res.stdout.strip()).is_relative_to(sys.prefix), res.stdout


def test_domain_ids_are_unique_and_valid():
    leases = [harness.allocate_domain() for _ in range(5)]
    try:
        ids = [lease.domain_id for lease in leases]
        assert len(set(ids)) == 5
        assert all(1 <= d <= 200 and d not in harness.MANUAL_DOMAIN_IDS for d in ids)
        assert 42 not in harness.DOMAIN_IDS and 17 not in harness.DOMAIN_IDS
    finally:
        for lease in leases:
            lease.release()


def test_ros_env(tmp_path):
    env = harness.ros_env(17, tmp_path / 'log')
    assert env['ROS_DOMAIN_ID'] == '17'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith(
        'share/adaptive_control/config/fastdds_profile.xml')
    assert os.path.isfile(env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert env['AMENT_PREFIX_PATH'].split(os.pathsep)[0] == sys.prefix
    assert env['PYTHONUNBUFFERED'] == '1'
    assert env['PYTHONFAULTHANDLER'] == '1'
    assert (tmp_path / 'log').is_dir()


def test_executable_resolves_installed_scripts():
    for name in ('controller', 'sim_plant', 'adaptive-control'):
        path = harness.executable(name)
        assert os.access(path, os.X_OK)
    with pytest.raises(FileNotFoundError):
        harness.executable('no_such_script_here')


def test_process_talks_on_the_isolated_domain_and_stops_cleanly(launch, ros_node, ros_domain):
    from std_msgs.msg import String
    talker = launch(sys.executable, '-c', TALKER, name='talker')
    assert harness.wait_for_topic(ros_node, '/chatter', 15), talker.output()
    received = harness.collect(ros_node, String, '/chatter')
    assert harness.spin_until(ros_node, lambda: len(received) >= 5, 10), talker.output()
    assert received[0].data.startswith('hello ')
    assert talker.stop(signal.SIGINT) == 0
    assert 'talker stopped cleanly' in talker.output()


def test_other_domain_is_invisible(launch, ros_node, ros_domain, ros_log_dir):
    """A talker on another domain is not seen by this test's node (isolation works)."""
    other = harness.allocate_domain()
    try:
        launch(sys.executable, '-c', TALKER, name='talker_elsewhere',
               env=harness.ros_env(other.domain_id, ros_log_dir))
        seen = harness.wait_for_topic(ros_node, '/chatter', 3)
        assert not seen
    finally:
        other.release()


def test_kill_takes_the_whole_group(launch):
    proc = launch('sh', '-c', 'sleep 60 & sleep 60; true', name='group')
    assert proc.running()
    proc.kill()
    assert proc.returncode == -signal.SIGKILL
    # the group's other member (the background sleep) is reaped by init: allow it a moment
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.02)
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)


HANGS = r'''
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
def stuck_in_here():
    print('hanging', flush=True)
    time.sleep(600)
stuck_in_here()
'''


def test_a_process_that_does_not_stop_prints_where_it_hangs(launch):
    """``finish`` aborts a hung process first: its output then says where it was (-6)."""
    proc = launch(sys.executable, '-c', HANGS, name='hangs')
    assert proc.wait_for_output('hanging', 20), proc.output()
    assert proc.stop(signal.SIGINT, timeout=0.5) == -signal.SIGABRT
    out = proc.output()
    assert 'Fatal Python error: Aborted' in out, out
    assert 'in stuck_in_here' in out, out
