"""What ``launch/bringup.launch.py`` starts: per process, its executable and ROS arguments.

The launch file is a thin shell over :func:`bringup_processes`: it reads its launch arguments
(:data:`LAUNCH_ARGUMENTS`), calls the function and turns each :class:`ProcessLaunch` into a
``launch_ros.actions.Node``. This module needs neither ``launch`` nor ``rclpy`` (``launch`` is
not on PyPI), so the tests check its output by starting the real executables with it.

Why the overrides are node-specific ``-p`` rules after the params file
----------------------------------------------------------------------
rcl gives a node the parameters of the ``/**`` sections first and of its own section
(``adaptive_controller:``) after them, whatever the order of the files; within one section
the last value given wins. ``config/paper.yaml`` sets ``adaptive_controller: law:``, so an
override written under ``/**`` loses:

- a dict in ``Node(parameters=[...])`` is written by launch_ros under ``/**`` (the node has
  no namespace): ``law:=tomei`` was silently ignored;
- a plain ``-p law:=tomei`` also goes to ``/**`` and loses the same way;
- ``-p adaptive_controller:law:=tomei`` goes to the node's own section; placed after
  ``--params-file`` it wins. launch_ros puts ``parameters=`` files *after* the
  ``ros_arguments``, so the params file goes into the ROS arguments too, before the
  overrides, and the launch file passes no ``parameters=``.

A ``-p node:name:=value`` rule reaches only the node of that name, which also serves the
``composed`` process (plant and controller in one process): each node gets its own overrides
on one command line.
"""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .laws import LAW_NAMES
from .config.robot import robot_arguments
from .plants import PLANT_KINDS

PACKAGE = 'adaptive_control'
#: node names (as the executables name them; ``config/paper.yaml``'s sections)
CONTROLLER = 'adaptive_controller'
PLANT = 'sim_plant'
RECORDER = 'recorder'
BRIDGE = 'foxglove_bridge'
#: ``foxglove:=true``: the port of ``bringup --foxglove`` without a number
FOXGLOVE_DEFAULT_PORT = 8765
MODES = ('lockstep', 'realtime')
_TRUE = ('true', '1', 'yes', 'on')
_FALSE = ('false', '0', 'no', 'off', '')
_WORD = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
#: plain words YAML (1.1, as rcl and PyYAML read it) takes for booleans or null
_YAML_WORDS = frozenset(['true', 'false', 'yes', 'no', 'on', 'off', 'y', 'n', 'null', 'nan',
                         'inf'])


@dataclass(frozen=True)
class LaunchArgument:
    """One launch argument: ``name:=value`` on the ``ros2 launch`` command line."""

    name: str
    default: str
    description: str


#: the launch arguments, in the order ``ros2 launch --show-args`` lists them; the names are
#: the keyword arguments of :func:`bringup_processes`
LAUNCH_ARGUMENTS = (
    LaunchArgument('mode', 'lockstep',
                   'lockstep (the plant waits for each torque; exits after duration) | '
                   'realtime (1 kHz wall clock)'),
    LaunchArgument('law', '', ' | '.join(LAW_NAMES) + " (empty = the params file's law; "
                              'paper.yaml: arteaga_tang)'),
    LaunchArgument('robot', '', 'the robot of both nodes: reyes_kelly | panda | a URDF path '
                                "(empty = the params file's; paper.yaml: reyes_kelly)"),
    LaunchArgument('plant', '', "sim_plant's engine: builtin | pinocchio | mujoco (empty = "
                                "the params file's; builtin)"),
    LaunchArgument('duration', '10.0', 'simulated seconds, then the launch stops '
                                       '(0 = run until Ctrl-C)'),
    LaunchArgument('params_file', '', "ROS 2 params file for the nodes (empty = the robot's "
                                      'defaults: config/paper.yaml for the paper\'s arm, '
                                      'config/arm.yaml expanded for any other)'),
    LaunchArgument('record', '', 'bag directory to record into (empty = no recorder)'),
    LaunchArgument('overwrite', 'false', 'replace an existing bag directory (with record)'),
    LaunchArgument('composed', 'false', 'true: plant and controller in one process (the '
                                        '`composed` executable)'),
    LaunchArgument('discovery', 'localhost',
                   'localhost (this machine only) | subnet (multicast on the LAN) | '
                   'server[:ADDR:PORT] (a Fast DDS discovery server, default '
                   '127.0.0.1:11811); docs/multi-host.md'),
    LaunchArgument('foxglove', '', 'PORT: also run foxglove_bridge, the live graph on '
                                   'ws://127.0.0.1:PORT for Foxglove (true = 8765; empty = '
                                   'none), as `adaptive-control bringup --foxglove PORT`'),
)


def ros_value(value: Any) -> str:
    """``value`` as the right-hand side of a ``-p name:=value`` rule (rcl reads it as YAML).

    Floats always carry a ``.`` (``10`` would be an integer, which a double parameter
    rejects; ``1e-05`` a string in YAML 1.1); a string is written bare if it is a plain word
    (``tomei``), else double-quoted, so that a path such as ``/tmp/2024``, or ``true``, stays
    a string.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f'cannot pass the non-finite value {value!r} as a parameter')
        text = repr(value)
        if '.' not in text and 'e' in text:  # 1e-05 -> 1.0e-05 (YAML 1.1 floats need a dot)
            mantissa, exponent = text.split('e')
            text = f'{mantissa}.0e{exponent}'
        return text
    if isinstance(value, str):
        if _WORD.fullmatch(value) and value.lower() not in _YAML_WORDS:
            return value
        return json.dumps(value)
    raise TypeError(f'unsupported parameter value {value!r} ({type(value).__name__})')


@dataclass(frozen=True)
class ProcessLaunch:
    """One process of the launch.

    Attributes
    ----------
    executable : str
        Executable of the package (``ros2 run adaptive_control <executable>``).
    name : str or None
        Node name to give it (``-r __node:=name``, launch_ros' ``Node(name=...)``); ``None``
        for the ``composed`` process, whose two nodes name themselves (a ``__node`` remap
        would rename both).
    nodes : tuple of str
        The ROS nodes the process runs.
    params_files : tuple of str
        ``--params-file`` arguments, in order.
    overrides : dict
        ``{node: {parameter: value}}``: passed as ``-p node:parameter:=value`` after the
        params files, so they beat every entry of the files.
    ends_launch : bool
        When this process exits, the launch shuts down (the plant: ``duration`` reached).
    env : dict
        Environment variables to add (launch_ros' ``Node(additional_env=...)``): the
        discovery choice (:func:`discovery_env`).
    """

    executable: str
    name: str | None
    nodes: tuple[str, ...]
    params_files: tuple[str, ...] = ()
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    ends_launch: bool = False
    env: Mapping[str, str] = field(default_factory=dict)

    def command(self, executable: list[str], enclave: str | None = None) -> list[str]:
        """Return the command line: ``executable``, then the ROS arguments.

        ``executable`` is the program's argv prefix; an SROS2 ``--enclave`` comes first among
        the ROS arguments, if given.
        """
        return [*executable, '--ros-args', *(['--enclave', enclave] if enclave else []),
                *self.ros_arguments]

    @property
    def ros_arguments(self) -> list[str]:
        """ROS arguments (what follows ``--ros-args``): the params files, then the overrides."""
        args: list[str] = []
        for path in self.params_files:
            args += ['--params-file', path]
        for node, values in self.overrides.items():
            for name, value in values.items():
                args += ['-p', f'{node}:{name}:={ros_value(value)}']
        return args


#: ``--discovery`` choices (``server`` takes ``:ADDR:PORT``, default :data:`DEFAULT_SERVER`)
DISCOVERY_MODES = ('localhost', 'subnet', 'server')
DEFAULT_SERVER = '127.0.0.1:11811'


def discovery_env(discovery: str) -> dict:
    """Environment variables of a discovery choice (``--discovery``, ``discovery:=``).

    - ``localhost`` (the default): ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, only the
      processes of this machine;
    - ``subnet``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, multicast discovery on every
      interface's subnet (plant, controller and recorder on several machines of one LAN);
    - ``server[:ADDR:PORT]``: a Fast DDS discovery server (``fast-discovery-server -i 0 -l
      ADDR -p PORT`` on one machine) at ``ADDR:PORT`` (default ``127.0.0.1:11811``):
      ``ROS_DISCOVERY_SERVER=ADDR:PORT`` (server id 0), the range ``SUBNET`` (with
      ``LOCALHOST`` rmw_fastrtps would keep the data on the loopback interface) and
      ``ROS_SUPER_CLIENT=TRUE``: a plain client learns only of the endpoints matching its own,
      so the recorder (which subscribes what it finds in the graph) and bringup's start-up
      check would see no controller topic; a super client sees the whole graph.

    Returns
    -------
    dict
        ``ROS_AUTOMATIC_DISCOVERY_RANGE`` and, for a server, ``ROS_DISCOVERY_SERVER`` and
        ``ROS_SUPER_CLIENT``.

    Raises
    ------
    ValueError
        For anything else, naming the choices.
    """
    text = str(discovery).strip()
    mode, _, rest = text.partition(':')
    mode = mode.lower()
    if mode == 'localhost' and not rest:
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    if mode == 'subnet' and not rest:
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    if mode == 'server':
        addr, _, port = (rest or DEFAULT_SERVER).rpartition(':')
        ok = bool(addr) and port.isdigit() and 0 < int(port) < 65536 and \
            all(c.isalnum() or c in '.-' for c in addr)
        if ok:
            return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                    'ROS_DISCOVERY_SERVER': f'{addr}:{int(port)}', 'ROS_SUPER_CLIENT': 'TRUE'}
        raise ValueError(f'discovery {text!r}: the server must be given as server:ADDR:PORT '
                         f'(e.g. server:{DEFAULT_SERVER})')
    raise ValueError(f'discovery {text!r}: expected localhost, subnet or server[:ADDR:PORT]')


def _flag(name: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raise ValueError(f"launch argument {name!r}: expected true or false, got {value!r}")


def _duration(value: Any) -> float:
    try:
        duration = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"launch argument 'duration': expected a number of seconds, got "
                         f'{value!r}') from None
    if not math.isfinite(duration) or duration < 0.0:
        raise ValueError(f"launch argument 'duration': must be >= 0 (0 = until Ctrl-C), got "
                         f'{value!r}')
    return duration


def _params_files(value: Any) -> tuple[str, ...]:
    """Return the params file of every process: none for an empty value (the robot's defaults).

    Without a file each node takes the defaults of its robot (``config/paper.yaml`` for the
    paper's arm, ``config/arm.yaml`` expanded for any other), so that ``robot:=panda`` needs
    no file: passing paper.yaml for another robot would give it the paper's two-joint values.
    """
    if value is None or str(value) == '':
        return ()
    path = Path(os.path.expanduser(str(value)))
    if path.is_dir():
        raise ValueError(f"launch argument 'params_file': is a directory: {value}")
    if not path.is_file():
        raise ValueError(f"launch argument 'params_file': no such file: {value}")
    return (str(path.resolve()),)


def _discovery(value: Any) -> dict:
    try:
        return discovery_env('localhost' if value in (None, '') else str(value))
    except ValueError as exc:
        raise ValueError(f"launch argument 'discovery': {exc}") from None


def _foxglove(value: Any) -> int | None:
    """Return the port of the ``foxglove`` launch argument (None: no bridge)."""
    text = '' if value is None else str(value).strip().lower()
    if text in _FALSE:
        return None
    if text in _TRUE:
        return FOXGLOVE_DEFAULT_PORT
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 1 <= port <= 65535:
        raise ValueError(f"launch argument 'foxglove': expected a TCP port 1-65535 (or true "
                         f'for {FOXGLOVE_DEFAULT_PORT}, empty for none), got {value!r}')
    return port


def _robot(value: Any) -> dict:
    """Return the parameters naming the robot ``value`` (a shipped name or a URDF path)."""
    try:
        return robot_arguments(value, empty_ok=True)       # '' = the argument's default
    except ValueError as exc:
        raise ValueError(f"launch argument 'robot': {exc}") from None


def _plant(value: Any) -> dict:
    text = '' if value is None else str(value).strip()
    if text and text not in PLANT_KINDS:
        raise ValueError(f"launch argument 'plant': unknown engine {text!r}; choose one of "
                         + ', '.join(PLANT_KINDS))
    return {'engine': text} if text else {}


def bringup_processes(mode: str = 'lockstep', law: str = '', robot: Any = '', plant: Any = '',
                      duration: Any = '10.0', params_file: Any = '', record: Any = '',
                      overwrite: Any = 'false', composed: Any = 'false',
                      discovery: Any = 'localhost', foxglove: Any = '', *,
                      overrides: Mapping[str, Mapping[str, Any]] | None = None
                      ) -> list[ProcessLaunch]:
    """Return the processes of ``ros2 launch adaptive_control bringup.launch.py``, in order.

    The arguments are the launch arguments (:data:`LAUNCH_ARGUMENTS`), as strings or as
    Python values. The graph is the one of ``adaptive-control bringup``: the recorder (with
    ``record``), the controller, then the plant, which starts sample 0 when the controller
    (and the recorder) subscribe; or the recorder and the ``composed`` process.

    Per node, the overrides are: the plant's ``mode``, ``duration``, ``min_subscribers``
    (2 with a recorder) and ``engine`` (= ``plant``, if given); the controller's
    ``watchdog.mode`` (= ``mode``: in lock-step the watchdog sends no torque unasked) and
    ``law`` (if given); for both, the robot (``robot`` for a shipped name, ``urdf`` for a
    path, if given); the recorder's ``output`` and
    ``overwrite``; ``overrides`` (``{node: {name: value}}``) adds to or replaces any of them
    (the benchmarks' ``min_subscribers``). Every process reads the params file, if one is
    given (a ``recorder:`` section may set the recorder's ``topics``); without one each node
    takes its robot's defaults. Every process gets the environment of ``discovery``
    (``localhost``, ``subnet`` or ``server[:ADDR:PORT]``, as ``adaptive-control bringup
    --discovery``): :attr:`ProcessLaunch.env`. ``foxglove`` (a port, ``true`` for 8765)
    adds ``foxglove_bridge`` with that ``port`` before the plant, as ``adaptive-control
    bringup --foxglove PORT`` (a reader of the graph, not in the loop).

    Returns
    -------
    list of ProcessLaunch

    Raises
    ------
    ValueError
        For a bad launch argument, naming it.
    """
    if mode not in MODES:
        raise ValueError(f"launch argument 'mode': expected {' or '.join(MODES)}, got {mode!r}")
    law = '' if law is None else str(law)
    if law and law not in LAW_NAMES:
        raise ValueError(f"launch argument 'law': unknown law {law!r}; choose one of "
                         + ', '.join(LAW_NAMES))
    seconds = _duration(duration)
    params = _params_files(params_file)
    record = '' if record is None else str(record)
    recording = record != ''
    replace = _flag('overwrite', overwrite)
    one_process = _flag('composed', composed)
    env = _discovery(discovery)
    foxglove_port = _foxglove(foxglove)
    # the live view: a reader of the graph, not in the loop (see foxglove_bridge); it reads
    # its own parameters only (no params file: it follows the plant's robot)
    bridge = ([ProcessLaunch(BRIDGE, BRIDGE, (BRIDGE,), (), {BRIDGE: {'port': foxglove_port}},
                             env=env)]
              if foxglove_port is not None else [])

    arm, engine = _robot(robot), _plant(plant)
    plant = {'mode': mode, 'duration': seconds, 'min_subscribers': 2 if recording else 1,
             **arm, **engine}
    controller = {'watchdog.mode': mode, **({'law': law} if law else {}), **arm}
    extra = {node: dict(values) for node, values in (overrides or {}).items()}
    unknown = set(extra) - {PLANT, CONTROLLER, RECORDER}
    if unknown:
        raise ValueError(f'overrides for unknown nodes: {sorted(unknown)}')
    plant.update(extra.get(PLANT, {}))
    controller.update(extra.get(CONTROLLER, {}))
    out: list[ProcessLaunch] = []
    if recording:
        bag = str(Path(os.path.expanduser(record)).resolve())
        out.append(ProcessLaunch('recorder', RECORDER, (RECORDER,), params,
                                 {RECORDER: {'output': bag, 'overwrite': replace,
                                             **extra.get(RECORDER, {})}}, env=env))
    if one_process:
        out += bridge
        out.append(ProcessLaunch('composed', None, (CONTROLLER, PLANT), params,
                                 {CONTROLLER: controller, PLANT: plant}, ends_launch=True,
                                 env=env))
    else:
        out.append(ProcessLaunch('controller', CONTROLLER, (CONTROLLER,), params,
                                 {CONTROLLER: controller}, env=env))
        out += bridge
        out.append(ProcessLaunch('sim_plant', PLANT, (PLANT,), params, {PLANT: plant},
                                 ends_launch=True, env=env))
    return out
