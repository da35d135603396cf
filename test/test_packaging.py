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
        [sys.executable, '-c', 'import adaptive_control, adaptive_control.config.files as p; '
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
    """The processes, params files and overrides come from launch_config (tested there).

    No ``parameters=`` on a Node: launch_ros would write them under ``/**``, after the ROS
    arguments, where the node's own section of the params file beats them.
    """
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
    for entry in ('controller = adaptive_control.entry:controller',
                  'sim_plant = adaptive_control.entry:sim_plant'):
        assert entry in text
    cfg = (ROOT / 'setup.cfg').read_text()
    assert 'install_scripts=$base/lib/adaptive_control' in cfg


# --- package.xml declares every dependency ------------------------------------

#: import name -> the package.xml dependency (rosdep key) that provides it, where the two
#: differ; a ROS package's import name is its key (rclpy, sensor_msgs, ...)
PROVIDERS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'numba': 'python3-numba',
    'llvmlite': 'python3-numba',        # comes with numba
    'mcap': 'pip:mcap', 'mcap_ros2': 'mcap-ros2-support',
    'pinocchio': 'pinocchio', 'mujoco': 'python3-mujoco-pip', 'casadi': 'casadi-pip',
    'psutil': 'python3-psutil', 'pytest': 'python3-pytest',
    'flake8': 'python3-flake8', 'pydocstyle': 'pydocstyle',
    'foxglove': 'pip:foxglove-sdk', 'websockets': 'python3-websockets',
    'dask': 'python3-dask', 'distributed': 'python3-distributed',
}
#: rosdep keys that rosdep installs with pip (rosdistro's rosdep/python.yaml) -> pip name
PIP_KEYS = {'mcap-ros2-support': 'mcap-ros2-support', 'python3-mujoco-pip': 'mujoco',
            'casadi-pip': 'casadi'}
OWN = {'adaptive_control', 'sim_plant'}
#: pip-only names that only the tests need (not for the README's run-time list)
TEST_PIP = {'pep8-naming'}


def _package_xml() -> tuple[set[str], set[str], set[str]]:
    """(run-time keys, test keys, pip-only names of ``<!-- pip: NAME ... -->`` comments)."""
    import re
    import xml.etree.ElementTree as ET  # noqa: N817 (the stdlib docs' alias)
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.parse(ROOT / 'package.xml', parser=parser).getroot()
    keys = {tag: {e.text.strip() for e in root.iter(tag)}
            for tag in ('depend', 'exec_depend', 'test_depend', 'build_depend')}
    pip = {m.group(1) for e in root.iter() if e.tag is ET.Comment
           for m in [re.match(r'\s*pip: ([A-Za-z0-9_.\-]+)', e.text or '')] if m}
    return keys['depend'] | keys['exec_depend'], keys['test_depend'], pip


def _imports_of(paths) -> dict[str, set[str]]:
    """Top-level absolute imports (anywhere in a file, also inside functions) -> files."""
    out: dict[str, set[str]] = {}
    for path in paths:
        tree = ast.parse(path.read_text(), filename=str(path))
        for module in _imported_modules(tree):
            out.setdefault(module.split('.')[0], set()).add(str(path.relative_to(ROOT)))
    return out


def _undeclared(imports: dict, keys: set[str], pip: set[str], local=()) -> list[str]:
    missing = []
    for top, files in sorted(imports.items()):
        if top in sys.stdlib_module_names or top in OWN or top in local:
            continue
        need = PROVIDERS.get(top, top)
        found = need[4:] in pip if need.startswith('pip:') else need in keys
        if not found:
            missing.append(f'{top} (as {need}; imported in {", ".join(sorted(files))})')
    return missing


def test_package_xml_declares_every_import_of_the_package():
    """A static scan: every non-stdlib import of the package's code is an exec_depend.

    Also of the launch file; or a ``pip:`` comment where rosdep has no key. A new third-party
    import fails here until package.xml (and PROVIDERS, if its key is not its name) has it.
    """
    run, _, pip = _package_xml()
    code = [*(ROOT / 'adaptive_control').rglob('*.py'), *(ROOT / 'sim_plant').rglob('*.py'),
            *(ROOT / 'launch').glob('*.launch.py')]
    imports = _imports_of(code)
    assert {'rclpy', 'numpy', 'mcap', 'launch_ros'} <= set(imports)  # the scan sees them
    assert _undeclared(imports, run, pip) == []
    # the robot-model libraries (Pinocchio: rosdep key pinocchio; MuJoCo: a pip key)
    assert {'pinocchio', 'python3-mujoco-pip', 'mcap-ros2-support', 'python3-numba'} <= run


def test_package_xml_declares_every_import_of_the_tests():
    run, test, pip = _package_xml()
    files = list((ROOT / 'test').rglob('*.py'))
    # harness, conftest helpers, and the benchmark scripts some tests import
    local = {p.stem for p in files} | {p.stem for p in (ROOT / 'benchmarks').glob('*.py')}
    assert _undeclared(_imports_of(files), run | test, pip, local) == []


def test_readme_lists_the_pip_installs_of_a_ros_user():
    """The README's ROS section names every run-time dependency that is pip-only."""
    import re
    run, _, pip = _package_xml()
    text = (ROOT / 'README.md').read_text()
    section = text[text.index('## On a full ROS 2 Jazzy install'):]
    section = section[:section.index('\n## ', 1)]
    named = {w for line in re.findall(r'pip install ([^`\n]+)', section) for w in line.split()}
    needed = (pip - TEST_PIP) | {PIP_KEYS[k] for k in run if k in PIP_KEYS}
    assert needed == {'mcap', 'mcap-ros2-support', 'mujoco', 'foxglove-sdk', 'casadi'}
    assert needed <= named, needed - named
    assert 'colcon-common-extensions' in section and 'source install/setup.bash' in section
    assert 'mode:=realtime duration:=0' in section and 'composed:=true' in section


def test_package_xml_is_valid_format_3():
    """What colcon-ros and rosdep read (catkin_pkg, a dependency of colcon-ros)."""
    catkin_pkg = pytest.importorskip('catkin_pkg.package')
    package = catkin_pkg.parse_package(str(ROOT / 'package.xml'))
    package.validate()
    assert package.package_format == 3 and package.name == PKG
    run, test, _ = _package_xml()
    assert {d.name for d in package.exec_depends} == run
    assert {d.name for d in package.test_depends} == test
