"""pytest fixtures for process-level ROS 2 tests (see ``adaptive_control.testing.harness``).

- ``ros_domain`` -> int: a domain id for this test only (also set in ``os.environ``);
- ``ros_log_dir`` -> Path: ``ROS_LOG_DIR`` of this test;
- ``ros_env_dict`` -> dict: :func:`harness.ros_env` for this test's domain;
- ``launch`` -> ``launch(*cmd, name=None, env=None) -> RosProcess``; every process is stopped
  at teardown (SIGINT, then SIGKILL of its process group); the test asserts exit codes itself;
- ``ros_node`` -> an rclpy Node of the test process on this test's domain (own Context).
"""
from __future__ import annotations

import signal
from pathlib import Path

import pytest

from adaptive_control.testing import harness


@pytest.fixture
def ros_domain(monkeypatch):
    """Yield a ROS_DOMAIN_ID no other test (in this or another pytest process) is using."""
    lease = harness.allocate_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', harness.fastdds_profile())
    except FileNotFoundError:
        pass
    yield lease.domain_id
    lease.release()


@pytest.fixture
def ros_log_dir(tmp_path, monkeypatch):
    """ROS_LOG_DIR of this test (under its tmp_path), also set for the test process."""
    path = tmp_path / 'ros_log'
    path.mkdir(exist_ok=True)
    monkeypatch.setenv('ROS_LOG_DIR', str(path))
    return path


@pytest.fixture
def ros_env_dict(ros_domain, ros_log_dir):
    """Environment of this test's isolated graph (for processes started by hand)."""
    return harness.ros_env(ros_domain, ros_log_dir)


@pytest.fixture
def launch(ros_env_dict, tmp_path):
    """Yield a function that starts real executables and stops them at teardown.

    For example ``launch('sim_plant', '--ros-args', ..., name='plant')``. Each process gets a
    log file ``<tmp_path>/<name>.log``; at teardown every process still running gets SIGINT,
    then SIGKILL (whole group) after 10 s.
    """
    started: list[harness.RosProcess] = []
    names: dict[str, int] = {}

    def _launch(*cmd, name: str | None = None, env: dict | None = None) -> harness.RosProcess:
        if len(cmd) == 1 and isinstance(cmd[0], (list, tuple)):
            cmd = tuple(cmd[0])
        base = name or Path(str(cmd[0])).name
        names[base] = names.get(base, 0) + 1
        log_name = base if names[base] == 1 else f'{base}.{names[base]}'
        proc = harness.RosProcess(list(cmd), env=env or ros_env_dict,
                                  log_path=tmp_path / f'{log_name}.log', name=base)
        started.append(proc)
        return proc

    yield _launch
    for proc in reversed(started):
        if proc.running():
            proc.send_signal(signal.SIGINT)
    for proc in reversed(started):
        proc.finish(timeout=10)


@pytest.fixture
def ros_node(ros_domain, ros_log_dir, request):
    """Yield an rclpy Node in the test process on this test's domain (its own Context)."""
    name = 'test_' + ''.join(c if c.isalnum() else '_' for c in request.node.name)[:50]
    node = harness.make_test_node(name, ros_domain)
    yield node
    harness.destroy_test_node(node)
