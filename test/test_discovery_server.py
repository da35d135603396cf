"""``adaptive-control discovery-server``: the Fast DDS discovery server runs from a shell.

The wheel's ``fast-discovery-server`` alone fails outside the venv's Python (its libraries
are not on the loader's path); the subcommand starts it, and two nodes that know only the
server (no multicast) find each other through it and run a lock-step exchange.
"""
from __future__ import annotations

import os
import socket
import subprocess

import pytest

from adaptive_control import discovery_server as ds
from adaptive_control.bringup import discovery_env
from adaptive_control.testing import harness


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _shell_env(env: dict) -> dict:
    """``env`` as a shell gives it: no loader path set up by anyone."""
    env = dict(env)
    env.pop('LD_LIBRARY_PATH', None)
    return env


def test_wheel_program_alone_misses_its_libraries():
    """Why the wrapper exists (if this starts passing, the wheel was fixed)."""
    res = subprocess.run([ds.program(), '-h'], capture_output=True, text=True, timeout=30,
                         env=_shell_env(os.environ))
    assert res.returncode != 0 and 'libfastrtps' in res.stderr, (res.returncode, res.stderr)


def test_environment_puts_the_libraries_first():
    env = ds.environment({'LD_LIBRARY_PATH': '/opt/x'})
    dirs = env['LD_LIBRARY_PATH'].split(os.pathsep)
    assert dirs[-1] == '/opt/x' and len(dirs) >= 2
    for name in ds.LIBRARIES:
        assert any(os.path.exists(os.path.join(d, name)) for d in dirs), (name, dirs)
    assert ds.command([]) == [ds.program(), *ds.DEFAULT_ARGS]
    assert ds.command(['-i', '1'])[1:] == ['-i', '1']


@pytest.mark.ros
def test_discovery_server_subcommand_starts_and_connects_two_nodes(launch, ros_env_dict):
    port = _free_udp_port()
    server = launch(harness.executable('adaptive-control'), 'discovery-server', '-i', '0', '-l',
                    '127.0.0.1', '-p', str(port), name='discovery_server',
                    env=_shell_env(ros_env_dict))
    assert server.wait_for_output('Server is running', 30), server.output()
    assert f'127.0.0.1]:{port}' in server.output(), server.output()
    env = dict(ros_env_dict)
    env.update(discovery_env(f'server:127.0.0.1:{port}'))
    ctrl = launch('controller', '--ros-args', '-p', 'watchdog.mode:=lockstep', name='controller',
                  env=env)
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.1',
                   '-p', 'wait_for_controller:=60.0', name='sim_plant', env=env)
    # the plant starts sample 0 only once it has matched the controller: through the server
    assert plant.wait(120) == 0, (plant.output()[-3000:], server.output()[-2000:])
    assert '101 states' in plant.output(), plant.output()[-3000:]
    assert ctrl.stop() == 0, ctrl.output()[-3000:]
    server.stop()
    assert 'Server shut down' in server.output(), server.output()


@pytest.mark.ros
@pytest.mark.slow
def test_stopped_server_loop_goes_on_and_a_new_node_finds_nothing(launch, ros_env_dict):
    """The server is needed for discovery only.

    Stopped once the first torque came, the lock-step loop (which needs every torque) runs to
    its end; a node started afterwards finds no controller.
    """
    port = _free_udp_port()
    server = launch(harness.executable('adaptive-control'), 'discovery-server', '-i', '0', '-l',
                    '127.0.0.1', '-p', str(port), name='discovery_server',
                    env=_shell_env(ros_env_dict))
    assert server.wait_for_output('Server is running', 30), server.output()
    env = dict(ros_env_dict)
    env.update(discovery_env(f'server:127.0.0.1:{port}'))
    ctrl = launch('controller', '--ros-args', '-p', 'watchdog.mode:=lockstep', name='controller',
                  env=env)
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=1.5',
                   '-p', 'wait_for_controller:=60.0', name='sim_plant', env=env)
    # discovery is over once the loop runs: the plant's view of the graph can be complete
    # before the controller has matched the plant's writer
    assert plant.wait_for_output('first torque', 60), plant.output()[-3000:]
    server.stop()
    assert not server.running()
    assert plant.wait(180) == 0, plant.output()[-3000:]
    assert '1501 states' in plant.output(), plant.output()[-3000:]
    late = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.1',
                  '-p', 'wait_for_controller:=3.0', name='late_plant', env=env)
    assert late.wait(60) == 1, late.output()[-3000:]
    assert 'no controller' in late.output(), late.output()[-3000:]
    assert ctrl.running()
    assert ctrl.stop() == 0, ctrl.output()[-3000:]
