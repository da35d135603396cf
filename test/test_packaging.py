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

import harness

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


LAUNCH_FILE = ROOT / 'launch' / 'bringup.launch.py'
#: what a ROS 2 install has for a launch file (exec_depend launch, launch_ros) and the package
LAUNCH_IMPORTS = {'launch', 'launch_ros', 'adaptive_control'}


def _imported_modules(tree) -> set[str]:
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            out |= {a.name for a in n.names}
        elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
            out.add(n.module)
    return out


def test_launch_file_compiles_and_imports_only_what_ros_has(tmp_path):
    import py_compile
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / 'bringup.pyc'), doraise=True)
    tree = ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in names
    for module in _imported_modules(tree):
        top = module.split('.')[0]
        assert top in LAUNCH_IMPORTS or top in sys.stdlib_module_names, module
    # and the package module it uses imports here (without launch: see test_launch_config)
    for module in _imported_modules(tree):
        if module.startswith('adaptive_control'):
            importlib.import_module(module)


def test_launch_file_is_a_shell_over_bringup_processes():
    """The processes, params files and overrides come from launch_config (tested there);
    no ``parameters=`` on a Node: launch_ros would write them under ``/**``, after the ROS
    arguments, where the node's own section of the params file beats them (issue 11)."""
    tree = ast.parse(LAUNCH_FILE.read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    called = {getattr(c.func, 'id', getattr(c.func, 'attr', None)) for c in calls}
    assert {'bringup_processes', 'Node', 'DeclareLaunchArgument', 'OpaqueFunction'} <= called
    nodes = [c for c in calls if getattr(c.func, 'id', None) == 'Node']
    assert len(nodes) == 1
    keywords = {k.arg for k in nodes[0].keywords}
    assert 'ros_arguments' in keywords and 'parameters' not in keywords, keywords
    assert "executable='" not in LAUNCH_FILE.read_text()  # no process is hard-coded here


def test_setup_declares_the_executables():
    text = (ROOT / 'setup.py').read_text()
    for entry in ('controller = adaptive_control.nodes.controller:main',
                  'sim_plant = sim_plant.node:main'):
        assert entry in text
    cfg = (ROOT / 'setup.cfg').read_text()
    assert 'install_scripts=$base/lib/adaptive_control' in cfg
