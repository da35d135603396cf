"""``launch/bringup.launch.py``'s logic: :mod:`adaptive_control.launch_config`.

``launch`` / ``launch_ros`` are not on PyPI, so ``ros2 launch`` cannot run here. The launch
file is a thin shell that turns :func:`bringup_processes` into ``Node(executable, name,
ros_arguments)`` actions; these tests start the real installed executables with the command
line launch_ros builds from such a ``Node`` (:func:`node_command`) and ask the nodes over ROS
(``GetParameters``) what they got:

- ``law:=tomei`` with the shipped ``config/paper.yaml`` (which sets ``adaptive_controller:
  law: arteaga_tang``) runs tomei; the old launch form (the params file, then launch_ros'
  ``/**`` file of the overrides) runs arteaga_tang, so the test catches that bug;
- every launch argument beats a params file that sets the same parameter in the node's own
  section; the ``composed`` process gets each node's overrides.
"""
from __future__ import annotations

import inspect
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from adaptive_control.testing import harness
from adaptive_control import launch_config as lc
from adaptive_control.config.files import default_params_file

PAPER = str(default_params_file())


# --- the launch function (no ROS) ----------------------------------------------------------

def _overrides(ros_arguments) -> list[str]:
    return [ros_arguments[i + 1] for i, a in enumerate(ros_arguments) if a == '-p']


def test_launch_arguments_are_the_function_arguments():
    params = {name: p for name, p in inspect.signature(lc.bringup_processes).parameters.items()
              if p.kind is not p.KEYWORD_ONLY}   # the keyword-only overrides: for the benchmarks
    assert [a.name for a in lc.LAUNCH_ARGUMENTS] == list(params)
    # the declared defaults are the function's defaults (one default per argument)
    for a in lc.LAUNCH_ARGUMENTS:
        assert str(params[a.name].default) == a.default, a.name


def test_default_launch_is_lockstep_10_s_controller_then_plant():
    procs = lc.bringup_processes(**{a.name: a.default for a in lc.LAUNCH_ARGUMENTS})
    assert [(p.executable, p.name) for p in procs] == [
        ('controller', 'adaptive_controller'), ('sim_plant', 'sim_plant')]
    assert [p.ends_launch for p in procs] == [False, True]
    ctrl, plant = procs
    # no params file: each node takes its robot's defaults (paper.yaml for the paper's arm)
    assert ctrl.params_files == plant.params_files == ()
    assert ctrl.overrides == {'adaptive_controller': {'watchdog.mode': 'lockstep'}}  # no law
    assert plant.overrides == {'sim_plant': {'mode': 'lockstep', 'duration': 10.0,
                                             'min_subscribers': 1}}
    assert plant.ros_arguments == [
        '-p', 'sim_plant:mode:=lockstep',
        '-p', 'sim_plant:duration:=10.0', '-p', 'sim_plant:min_subscribers:=1']


@pytest.mark.parametrize('composed', [False, True])
def test_overrides_are_node_specific_and_follow_the_params_file(composed, tmp_path):
    procs = lc.bringup_processes(mode='realtime', law='tomei', duration='0', params_file=PAPER,
                                 record=str(tmp_path / 'bag'), overwrite='true',
                                 composed=str(composed).lower())
    for p in procs:
        args = p.ros_arguments
        last_file = max(i for i, a in enumerate(args) if a == '--params-file')
        first_p = min(i for i, a in enumerate(args) if a == '-p')
        assert last_file < first_p, args       # the overrides come after every params file
        rules = _overrides(args)
        assert rules and all(r.split(':', 1)[0] in p.nodes for r in rules), rules
    flat = {r.rsplit(':=', 1)[0]: r.rsplit(':=', 1)[1]
            for p in procs for r in _overrides(p.ros_arguments)}
    assert flat == {
        'recorder:output': f'"{tmp_path / "bag"}"', 'recorder:overwrite': 'true',
        'adaptive_controller:watchdog.mode': 'realtime', 'adaptive_controller:law': 'tomei',
        'sim_plant:mode': 'realtime', 'sim_plant:duration': '0.0',
        'sim_plant:min_subscribers': '2'}
    assert procs[0].executable == 'recorder'   # first: subscribed before sample 0
    if composed:
        assert [p.executable for p in procs] == ['recorder', 'composed']
        # no __node remap for the composed process: it would rename both of its nodes
        assert procs[1].name is None and procs[1].ends_launch
        assert set(procs[1].nodes) == {'adaptive_controller', 'sim_plant'}
    else:
        assert [p.executable for p in procs] == ['recorder', 'controller', 'sim_plant']


def test_node_names_are_the_executables_and_params_files():
    from adaptive_control.nodes.composed import NODE_NAMES
    from adaptive_control.config.files import NODES
    assert set(NODE_NAMES) == set(NODES) == {lc.CONTROLLER, lc.PLANT}
    doc = yaml.safe_load(Path(PAPER).read_text())
    assert {lc.CONTROLLER, lc.PLANT} <= set(doc)


@pytest.mark.parametrize('kwargs, needle', [
    ({'mode': 'fast'}, "'mode'"),
    ({'law': 'pid'}, "'law': unknown law 'pid'"),
    ({'duration': '-1'}, "'duration'"),
    ({'duration': 'ten'}, "'duration'"),
    ({'duration': 'inf'}, "'duration'"),
    ({'params_file': '/nonexistent/p.yaml'}, '/nonexistent/p.yaml'),
    ({'composed': 'maybe'}, "'composed'"),
    ({'record': '/tmp/x', 'overwrite': 'perhaps'}, "'overwrite'"),
    ({'discovery': 'lan'}, "'discovery'"),
    ({'discovery': 'server:10.0.0.1'}, "'discovery': discovery 'server:10.0.0.1'"),
    ({'discovery': 'server:10.0.0.1:99999'}, 'server:ADDR:PORT'),
    ({'discovery': 'subnet:10.0.0.1:1'}, "'discovery'"),
    ({'robot': 'nothing'}, "'robot': neither a shipped robot (reyes_kelly, panda)"),
    ({'plant': 'bullet'}, "'plant': unknown engine 'bullet'"),
    ({'foxglove': 'yes please'}, "'foxglove': expected a TCP port"),
    ({'foxglove': '70000'}, "'foxglove': expected a TCP port"),
    ({'foxglove': '-1'}, "'foxglove'"),
])
def test_bad_launch_argument_is_named(kwargs, needle):
    with pytest.raises(ValueError, match='launch argument') as info:
        lc.bringup_processes(**kwargs)
    assert needle in str(info.value)


@pytest.mark.parametrize('composed', [False, True])
def test_robot_and_plant_reach_the_nodes_that_take_them(composed, tmp_path):
    """The robot goes to both nodes, the engine to the plant only.

    A shipped name as ``robot``, a file as ``urdf`` (absolute); ``plant`` as ``engine``.
    """
    urdf = tmp_path / 'arm.urdf'
    urdf.write_text('<robot name="arm"/>')
    for robot, expected in (('panda', {'robot': 'panda'}), (str(urdf), {'urdf': str(urdf)})):
        procs = lc.bringup_processes(robot=robot, plant='mujoco', composed=composed)
        over = {node: values for p in procs for node, values in p.overrides.items()}
        for node in (lc.CONTROLLER, lc.PLANT):
            assert {k: over[node][k] for k in expected} == expected, node
        assert over[lc.PLANT]['engine'] == 'mujoco' and 'engine' not in over[lc.CONTROLLER]
    procs = lc.bringup_processes(composed=composed)
    assert not any({'robot', 'urdf', 'engine'} & set(v) for p in procs
                   for v in p.overrides.values())


@pytest.mark.parametrize('composed', [False, True])
def test_foxglove_argument_adds_the_bridge_on_its_port(composed, tmp_path):
    """``foxglove:=PORT`` (as ``bringup --foxglove PORT``) adds foxglove_bridge before the plant."""
    plain = lc.bringup_processes(composed=composed, record=str(tmp_path / 'bag'))
    assert 'foxglove_bridge' not in [p.executable for p in plain]
    for value, port in (('9001', 9001), (9002, 9002), ('true', 8765)):
        procs = lc.bringup_processes(composed=composed, record=str(tmp_path / 'bag'),
                                     discovery='subnet', foxglove=value)
        names = [p.executable for p in procs]
        assert names == (['recorder', 'foxglove_bridge', 'composed'] if composed else
                         ['recorder', 'controller', 'foxglove_bridge', 'sim_plant']), names
        bridge = _by_executable(procs)['foxglove_bridge']
        assert bridge.name == 'foxglove_bridge' and not bridge.ends_launch
        assert bridge.overrides == {'foxglove_bridge': {'port': port}}
        assert '-p' in bridge.ros_arguments and \
            f'foxglove_bridge:port:={port}' in bridge.ros_arguments
        assert bridge.env == procs[0].env     # the same discovery as every process
    for off in ('', 'false', None):
        assert len(lc.bringup_processes(foxglove=off)) == 2


@pytest.mark.ros
def test_foxglove_bridge_starts_with_what_the_launch_passes_it(launch, ros_node):
    """The bridge accepts what the launch passes it and listens on ``foxglove:=PORT``."""
    import socket
    with socket.socket() as s:      # a free port
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    bridge = _by_executable(lc.bringup_processes(foxglove=str(port)))['foxglove_bridge']
    proc = launch(*node_command(bridge), name='foxglove_bridge')
    assert get_params(ros_node, 'foxglove_bridge', ['port']) == {'port': port}, proc.output()
    import time
    end = time.monotonic() + 30.0
    while True:     # the websocket server may come up just after the node
        try:
            with socket.create_connection(('127.0.0.1', port), timeout=5):
                break
        except OSError:
            assert time.monotonic() < end and proc.running(), proc.output()
            time.sleep(0.2)
    assert proc.stop(signal.SIGINT) == 0, proc.output()


@pytest.mark.parametrize('discovery, expected', [
    ('localhost', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}),
    ('', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}),
    ('subnet', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}),
    ('SUBNET', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}),
    ('server', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                'ROS_DISCOVERY_SERVER': '127.0.0.1:11811', 'ROS_SUPER_CLIENT': 'TRUE'}),
    ('server:169.254.1.2:11888', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                                  'ROS_DISCOVERY_SERVER': '169.254.1.2:11888',
                                  'ROS_SUPER_CLIENT': 'TRUE'}),
])
@pytest.mark.parametrize('composed', [False, True])
def test_discovery_argument_sets_every_process_environment(discovery, expected, composed,
                                                           tmp_path):
    """Every process (recorder included) gets the discovery variables, and only those."""
    procs = lc.bringup_processes(discovery=discovery, record=str(tmp_path / 'bag'),
                                 composed=composed)
    assert len(procs) == (2 if composed else 3)
    for p in procs:
        assert dict(p.env) == expected, p.executable
        assert not any('ROS_' in a for a in p.ros_arguments)   # the environment, not -p


def test_bringup_discovery_env_replaces_the_callers_discovery(tmp_path):
    """``bringup --discovery`` overrides the caller's range and drops a stale server."""
    from adaptive_control.bringup import graph_env, parse_args, _check
    base = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DISCOVERY_SERVER': '1.2.3.4:5',
            'ROS_SUPER_CLIENT': 'TRUE'}
    assert graph_env(7, tmp_path, base)['ROS_DISCOVERY_SERVER'] == '1.2.3.4:5'   # kept
    env = graph_env(7, tmp_path, base, discovery='localhost')
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_DISCOVERY_SERVER' not in env and 'ROS_SUPER_CLIENT' not in env
    env = graph_env(7, tmp_path, {}, discovery='server:169.254.1.9:11811')
    assert env['ROS_DISCOVERY_SERVER'] == '169.254.1.9:11811'
    assert graph_env(7, tmp_path, {})['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    problem = _check(parse_args(['--discovery', 'server:nowhere']))
    assert problem.startswith("--discovery 'server:nowhere'"), problem


@pytest.mark.parametrize('value, text', [
    ('tomei', 'tomei'), ('true', '"true"'), ('/tmp/2024 bag', '"/tmp/2024 bag"'), ('', '""'),
    ('Off', '"Off"'), (True, 'true'), (2, '2'), (10.0, '10.0'), (1e-5, '1.0e-05'),
    (2e20, '2.0e+20'),
])
def test_ros_value(value, text):
    assert lc.ros_value(value) == text
    # what rcl reads back: the same value and type (YAML)
    assert yaml.safe_load(text) == value and type(yaml.safe_load(text)) is type(value)


def test_ros_value_refuses_non_finite():
    with pytest.raises(ValueError, match='non-finite'):
        lc.ros_value(float('nan'))


def test_imports_without_launch_or_rclpy():
    """What the launch file imports from the package needs neither launch nor rclpy."""
    code = (
        'import sys\n'
        'class Block:\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        "        if name.split('.')[0] in ('launch', 'launch_ros', 'rclpy'):\n"
        "            raise ImportError('blocked: ' + name)\n"
        'sys.meta_path.insert(0, Block())\n'
        'from adaptive_control.launch_config import LAUNCH_ARGUMENTS, bringup_processes\n'
        "print(len(bringup_processes(law='tomei')))\n")
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == '2', res.stderr


# --- the real executables with what the launch file passes them ---------------------------

def node_command(process: lc.ProcessLaunch) -> list[str]:
    """Return the command launch_ros' ``Node(executable=..., name=..., ros_arguments=...)`` runs.

    As in launch_ros (Jazzy) ``actions/node.py``: the executable, ``--ros-args`` and the
    ``ros_arguments``, then its own ``--ros-args`` with ``-r __node:=<name>`` (when a name is
    given) followed by the ``--params-file`` of each ``parameters=`` entry (none here).
    """
    cmd = [process.executable, '--ros-args', *process.ros_arguments, '--ros-args']
    if process.name is not None:
        cmd += ['-r', f'__node:={process.name}']
    return cmd


def old_launch_command(tmp_path, params_file: str, overrides: dict) -> list[str]:
    """Return what the old launch file ran for the controller.

    That was ``Node(name='adaptive_controller', parameters=[params_file, {'law': law, ...}])``;
    launch_ros writes the dict to a temp file under ``/**`` (the node has no namespace) and
    passes both files after the name.
    """
    wildcard = tmp_path / 'launch_params_old.yaml'
    wildcard.write_text(yaml.safe_dump({'/**': {'ros__parameters': overrides}}))
    return ['controller', '--ros-args', '-r', '__node:=adaptive_controller',
            '--params-file', params_file, '--params-file', str(wildcard)]


def get_params(node, node_name: str, names) -> dict:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    res = harness.call_service(node, GetParameters, f'/{node_name}/get_parameters',
                               GetParameters.Request(names=list(names)), timeout=30)
    return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}


def _by_executable(procs):
    return {p.executable: p for p in procs}


@pytest.mark.ros
def test_law_argument_reaches_the_controller_and_the_old_form_did_not(launch, ros_node,
                                                                      tmp_path):
    ctrl_launch = _by_executable(lc.bringup_processes(law='tomei', params_file=PAPER))[
        'controller']
    assert ctrl_launch.params_files == (PAPER,)
    # the shipped file sets the law in the node's own section: what defeated the old form
    assert yaml.safe_load(Path(PAPER).read_text())['adaptive_controller'][
        'ros__parameters']['law'] == 'arteaga_tang'

    ctrl = launch(*node_command(ctrl_launch), name='controller')
    got = get_params(ros_node, 'adaptive_controller', ['law', 'watchdog.mode'])
    assert got == {'law': 'tomei', 'watchdog.mode': 'lockstep'}, ctrl.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    assert 'law tomei' in ctrl.output()

    old = launch(*old_launch_command(tmp_path, PAPER, {'law': 'tomei',
                                                       'watchdog.mode': 'lockstep'}),
                 name='controller_old')
    got = get_params(ros_node, 'adaptive_controller', ['law', 'watchdog.mode'])
    # the /** override lost to the file's adaptive_controller section; watchdog.mode, which
    # the file does not set per node, got through (why the bug went unseen)
    assert got == {'law': 'arteaga_tang', 'watchdog.mode': 'lockstep'}, old.output()
    assert old.stop(signal.SIGINT) == 0, old.output()
    assert 'law arteaga_tang' in old.output()


def _conflicting_params_file(tmp_path) -> Path:
    """Write paper.yaml plus a value for every overridden parameter in each node's section.

    Each value differs from what the test launches with.
    """
    doc = yaml.safe_load(Path(PAPER).read_text())
    doc['sim_plant']['ros__parameters'].update(
        {'mode': 'realtime', 'duration': 99.0, 'min_subscribers': 1})
    doc['adaptive_controller']['ros__parameters'].update(
        {'law': 'yao_tomizuka', 'watchdog': {'mode': 'realtime'}})
    doc['recorder'] = {'ros__parameters': {'output': str(tmp_path / 'not_this_bag'),
                                           'overwrite': False}}
    path = tmp_path / 'conflicting.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


ARGS = {'mode': 'lockstep', 'law': 'tomei', 'duration': '0.2', 'overwrite': 'true'}
EXPECTED = {
    'adaptive_controller': {'law': 'tomei', 'watchdog.mode': 'lockstep'},
    # min_subscribers 2: a recorder is launched
    'sim_plant': {'mode': 'lockstep', 'duration': 0.2, 'min_subscribers': 2},
}


@pytest.mark.ros
@pytest.mark.slow
def test_every_launch_argument_beats_the_node_sections_of_the_params_file(
        launch, ros_node, tmp_path):
    params = _conflicting_params_file(tmp_path)
    bag = tmp_path / 'bag'
    bag.mkdir()  # exists: needs overwrite:=true
    procs = _by_executable(lc.bringup_processes(params_file=str(params), record=str(bag),
                                                **ARGS))
    ctrl = launch(*node_command(procs['controller']), name='controller')
    plant = launch(*node_command(procs['sim_plant']), name='sim_plant')
    for node_name, expected in EXPECTED.items():
        got = get_params(ros_node, node_name, list(expected))
        assert got == expected, (node_name, ctrl.output(), plant.output())
    # the plant waits for its second subscriber, the recorder
    assert plant.running(), plant.output()
    rec = launch(*node_command(procs['recorder']), name='recorder')
    got = get_params(ros_node, 'recorder', ['output', 'overwrite'])
    assert got == {'output': str(bag.resolve()), 'overwrite': True}, rec.output()
    # 0.2 simulated seconds, then the plant exits (what ends the launch)
    assert plant.wait(120) == 0, plant.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    assert 'law tomei' in ctrl.output()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert counts.get('/joint_states') == 201, counts   # N + 1 samples of 0.2 s at 1 kHz


@pytest.mark.ros
def test_composed_process_gets_each_nodes_overrides(launch, ros_node, tmp_path):
    params = _conflicting_params_file(tmp_path)
    # record: the plant then waits for a second subscriber (no recorder is started here),
    # so both nodes stay up to be asked
    procs = _by_executable(lc.bringup_processes(params_file=str(params), composed='true',
                                                record=str(tmp_path / 'bag'), **ARGS))
    assert set(procs) == {'recorder', 'composed'}
    proc = launch(*node_command(procs['composed']), name='composed')
    for node_name, expected in EXPECTED.items():
        got = get_params(ros_node, node_name, list(expected))
        assert got == expected, (node_name, proc.output())
    assert proc.stop(signal.SIGINT) == 0, proc.output()
    assert 'law tomei' in proc.output()


@pytest.mark.ros
@pytest.mark.slow
def test_pypi_bringup_law_beats_the_params_file(launch, ros_domain, tmp_path):
    """The same bug in ``adaptive-control bringup`` (the launcher of the PyPI install).

    With ``--params config/paper.yaml`` its ``-p law:=tomei`` lost to the file's node section.
    """
    logs = tmp_path / 'logs'
    proc = launch('adaptive-control', 'bringup', '--domain-id', str(ros_domain), '--params',
                  PAPER, '--law', 'tomei', '--duration', '0.2', '--log-dir', str(logs),
                  '--quiet', name='bringup')
    assert proc.wait(120) == 0, proc.output()
    assert 'law tomei' in (logs / 'controller.log').read_text()


@pytest.mark.ros
def test_the_benchmarks_law_beats_the_params_file(launch, ros_node):
    """``bench_ros --law X`` measures X: its commands come from the graph builder.

    It once passed a plain ``-p law:=X``, which goes to ``/**`` and loses to
    ``config/paper.yaml``'s ``adaptive_controller: law: arteaga_tang``, so every law
    measured was arteaga_tang.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'benchmarks'))
    try:
        import bench_ros
    finally:
        sys.path.pop(0)
    cmd = bench_ros._target_cmd('controller', 'tomei', PAPER)
    ctrl = launch(*cmd, name='controller')
    got = get_params(ros_node, 'adaptive_controller', ['law'])
    assert got == {'law': 'tomei'}, ctrl.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()


@pytest.mark.ros
@pytest.mark.slow
def test_readme_panda_mujoco_line_runs_on_the_default_params_file(launch, ros_node):
    """``ros2 launch adaptive_control bringup.launch.py robot:=panda plant:=mujoco`` works.

    With the shipped paper.yaml as the default params file the Panda's nodes got the paper's
    two-joint values and exited 2 ("trajectory.q0_deg: expected 2 values, got 7").
    """
    procs = _by_executable(lc.bringup_processes(robot='panda', plant='mujoco', duration='0.05'))
    ctrl = launch(*node_command(procs['controller']), name='controller')
    plant = launch(*node_command(procs['sim_plant']), name='sim_plant')
    assert plant.wait(240) == 0, (plant.output(), ctrl.output())
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    done = harness.summary(plant.ros_log_dir, 'sim_plant')
    assert done['end'] == 'duration' and done['states_published'] == 51, done
