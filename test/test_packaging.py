"""The ament_python layout: ``colcon build`` installs what ``ros2 run`` / ``ros2 launch`` need.

colcon-core alone identifies only Python packages whose ``setup()`` takes no arguments; the
``ament_python`` build type (package.xml) comes with ``colcon-ros``, so this test needs it.
The source is copied to a temp dir first (colcon writes build files into the source tree).
"""
from __future__ import annotations

import ast
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from adaptive_control.testing import harness

ROOT = Path(__file__).resolve().parent.parent
PKG = 'adaptive_control'
EXECUTABLES = ('controller', 'sim_plant', 'composed', 'recorder', 'replay', 'adaptive-control')
IGNORE = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', 'out', '*.egg-info',
                                '__pycache__', '.pytest_cache', '*.pyc')

needs_colcon_ros = pytest.mark.skipif(
    importlib.util.find_spec('colcon_ros') is None,
    reason='colcon-ros is needed for the ament_python build type (pip install colcon-ros)')


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """``colcon build`` of a copy of the repository; returns the install base."""
    base = tmp_path_factory.mktemp('colcon')
    src = base / 'src' / PKG
    shutil.copytree(ROOT, src, ignore=IGNORE)
    cmd = [harness.executable('colcon'), '--log-base', str(base / 'log'), 'build',
           '--base-paths', str(base / 'src'), '--build-base', str(base / 'build'),
           '--install-base', str(base / 'install')]
    res = subprocess.run(cmd, cwd=base, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    return base / 'install'


@needs_colcon_ros
def test_colcon_installs_executables_and_ament_index(colcon_install):
    prefix = colcon_install / PKG
    for name in EXECUTABLES:
        exe = prefix / 'lib' / PKG / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
        # the interpreter colcon ran with (the one that has rclpy)
        assert exe.read_text().splitlines()[0] == f'#!{sys.executable}'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG).is_file()
    share = prefix / 'share' / PKG
    for rel in ('package.xml', 'config/paper.yaml', 'config/fastdds_profile.xml',
                'launch/bringup.launch.py'):
        assert (share / rel).is_file(), rel


@needs_colcon_ros
def test_executable_resolves_through_ament_index(colcon_install, monkeypatch):
    from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                             get_packages_with_prefixes)
    prefix = colcon_install / PKG
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert get_packages_with_prefixes() == {PKG: str(prefix)}
    assert Path(get_package_prefix(PKG)) == prefix
    assert Path(get_package_share_directory(PKG)) == prefix / 'share' / PKG
    # what `ros2 run adaptive_control controller` executes
    exe = Path(get_package_prefix(PKG)) / 'lib' / PKG / 'controller'
    assert exe.is_file()


@needs_colcon_ros
def test_colcon_installed_controller_runs(colcon_install, launch, ros_node, ros_env_dict):
    """The colcon install runs as a sourced workspace would: its own code and config."""
    prefix = colcon_install / PKG
    site = next(prefix.glob('lib/python3*/site-packages'))
    env = dict(ros_env_dict)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(prefix), sys.prefix])
    env['PYTHONPATH'] = os.pathsep.join([str(site), env.get('PYTHONPATH', '')]).rstrip(
        os.pathsep)
    probe = subprocess.run(
        [sys.executable, '-c', 'import adaptive_control, adaptive_control.params as p; '
                               'print(adaptive_control.__file__); print(p.config_dir())'],
        env=env, capture_output=True, text=True, timeout=60, cwd=colcon_install)
    assert probe.returncode == 0, probe.stderr
    module_file, config = probe.stdout.split()
    assert module_file.startswith(str(site))
    assert config == str(prefix / 'share' / PKG / 'config')
    ctrl = launch(str(prefix / 'lib' / PKG / 'controller'), name='colcon_controller', env=env)
    assert harness.wait_for_node(ros_node, 'adaptive_controller', 30), ctrl.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()


def test_launch_file_is_valid_python_with_generate_launch_description():
    path = ROOT / 'launch' / 'bringup.launch.py'
    tree = ast.parse(path.read_text(), filename=str(path))
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in names
    text = path.read_text()
    for needle in ("executable='sim_plant'", "executable='controller'",
                   "name='adaptive_controller'", "executable='recorder'"):
        assert needle in text


def test_setup_declares_the_executables():
    text = (ROOT / 'setup.py').read_text()
    for entry in ('controller = adaptive_control.nodes.controller:main',
                  'sim_plant = sim_plant.node:main'):
        assert entry in text
    cfg = (ROOT / 'setup.cfg').read_text()
    assert 'install_scripts=$base/lib/adaptive_control' in cfg
