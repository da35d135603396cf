"""``adaptive-control bringup``: start sim_plant + controller (+ recorder) in one go.

``ros2 launch`` is not on PyPI, so this is the small launcher of the PyPI install (a
``launch/bringup.launch.py`` ships for full ROS installs)::

    adaptive-control bringup [--mode lockstep|realtime] [--law NAME] [--robot NAME|URDF]
                             [--plant builtin|pinocchio|mujoco] [--params FILE]
                             [--duration S] [--record DIR [--overwrite]] [--domain-id N]
                             [--log-dir DIR] [--quiet] [--keystore DIR] [--composed]
                             [--discovery localhost|subnet|server[:ADDR:PORT]]
                             [--foxglove [PORT]]

The children run with an isolated environment: ``ROS_DOMAIN_ID`` (``--domain-id``, else
``$ROS_DOMAIN_ID``, else the project's default 42), discovery restricted to localhost
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set; ``--discovery subnet`` or
``server[:ADDR:PORT]`` for nodes on several machines, :func:`discovery_env`) and the
project's Fast DDS profile (fast initial announcements). Each child is in its own process
group (a Ctrl-C reaches only this command, which then stops the children in order) and
writes to ``<log-dir>/<name>.log``.
The controller is told the mode (``watchdog.mode``: its watchdog publishes no torque unasked
in lock-step, see :mod:`adaptive_control.nodes.controller`).

``--keystore DIR`` runs every node in its SROS2 enclave ``/adaptive_control/<node>``
(``ROS_SECURITY_KEYSTORE=DIR``, ``ROS_SECURITY_ENABLE=true``, ``ROS_SECURITY_STRATEGY=Enforce``
unless set, ``--ros-args --enclave ...``); the enclaves must exist (``ros2 security
create_enclave DIR /adaptive_control/<node>``), else it stops before starting anything. This
needs an RMW built with DDS Security, i.e. a full ROS install: see ``docs/security.md``.

Order: recorder (with ``--record``), controller, plant; the plant waits until the controller
(and the recorder) subscribe before sample 0. Progress (simulated time, steps/s) is read from
the plant's ``/diagnostics``. When the plant has run ``--duration`` simulated seconds it exits;
then the controller and the recorder get SIGINT (the recorder closes the bag). With
``--duration 0`` it runs until Ctrl-C / SIGTERM. Exit code 0 only if every child exited 0;
1 if one failed (its log tail is printed); 2 for bad arguments.

``--composed`` runs plant and controller as one process (the ``composed`` executable,
:mod:`adaptive_control.nodes.composed`): the same nodes and topics, no process boundary in
the control loop (faster lock-step; ``benchmarks/bench_ros.py`` measures it). The per-node
overrides (mode, duration, law) then go in a params file in the log directory, because a
``-p`` override would reach both nodes.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from . import programs
from .laws import LAW_NAMES
from .config.files import config_dir, load_params
from .plants import PLANT_KINDS
from .config.robot import robot_arguments
from .launch_config import DEFAULT_SERVER, bringup_processes, discovery_env

DEFAULT_DOMAIN_ID = 42
#: SROS2 enclave of each node (and of this command's own progress node) with ``--keystore``
ENCLAVES = {'sim_plant': '/adaptive_control/sim_plant',
            'controller': '/adaptive_control/adaptive_controller',
            'recorder': '/adaptive_control/recorder',
            'bringup': '/adaptive_control/bringup'}
STOP_TIMEOUT = 15.0
#: controller outputs the recorder must subscribe before the plant starts
RECORDED_BEFORE_START = ('/joint_torques', '/adaptive_controller/theta_hat',
                         '/adaptive_controller/reference', '/adaptive_controller/internals')
MODULES = {'sim_plant': 'sim_plant.node', 'controller': 'adaptive_control.nodes.controller',
           'recorder': 'adaptive_control.nodes.recorder',
           'composed': 'adaptive_control.nodes.composed',
           'foxglove_bridge': 'adaptive_control.nodes.foxglove_bridge'}


def executable(name: str) -> list[str]:
    """Command prefix running the installed executable ``name`` of this package.

    Looked up in this interpreter's ``bin/``, ``lib/adaptive_control`` of the ament prefix
    (colcon install), ``PATH`` (:func:`adaptive_control.programs.executable`); else
    ``python -m <module>``.
    """
    also = []
    try:
        from ament_index_python.packages import get_package_prefix
        also.append(Path(get_package_prefix('adaptive_control')) / 'lib' / 'adaptive_control')
    except Exception:  # not on an ament prefix path
        pass
    try:
        return [programs.executable(name, also=also)]
    except FileNotFoundError:
        return [sys.executable, '-m', MODULES[name]]


def graph_env(domain_id: int, log_dir: Path, base: dict | None = None,
              keystore: str | None = None, discovery: str | None = None) -> dict:
    """Environment of the isolated graph (see the module docstring).

    ``discovery`` (:func:`discovery_env`) replaces the discovery variables of ``base``;
    ``None`` keeps them (``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST``).
    """
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    if discovery is not None:
        env.pop('ROS_DISCOVERY_SERVER', None)
        env.pop('ROS_SUPER_CLIENT', None)
        env.update(discovery_env(discovery))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if keystore:
        env['ROS_SECURITY_KEYSTORE'] = str(Path(keystore).resolve())
        env['ROS_SECURITY_ENABLE'] = 'true'
        env.setdefault('ROS_SECURITY_STRATEGY', 'Enforce')
    profile = config_dir() / 'fastdds_profile.xml'
    if profile.is_file():
        env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(profile))
    ament = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in ament:
        ament.append(sys.prefix)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(ament)
    env.setdefault('ROS_LOG_DIR', str(log_dir / 'ros'))
    env['PYTHONUNBUFFERED'] = '1'
    return env


class Child:
    """A node process: own process group, output to ``<log_dir>/<name>.log``."""

    def __init__(self, name: str, cmd: list[str], env: dict, log_dir: Path):
        self.name = name
        self.cmd = cmd
        self.log_path = log_dir / f'{name}.log'
        self._log = open(self.log_path, 'wb')
        self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True)

    @property
    def returncode(self):
        return self.proc.poll()

    def stop(self, timeout: float = STOP_TIMEOUT) -> int:
        """SIGINT, wait, then SIGKILL the group; return the exit code."""
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                print(f'[bringup] {self.name} did not stop within {timeout:g} s: killing it',
                      file=sys.stderr)
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def tail(self, lines: int = 15) -> str:
        return '\n'.join(self.output().splitlines()[-lines:])


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='adaptive-control bringup',
                                 description='Start sim_plant + controller (+ recorder), run, '
                                             'stop cleanly.')
    ap.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    ap.add_argument('--law', choices=LAW_NAMES, default=None,
                    help='adaptive law (default: the params file\'s, arteaga_tang)')
    ap.add_argument('--robot', default=None,
                    help='the robot of both nodes: a shipped name (reyes_kelly, panda) or a '
                         'URDF path (default: the params file\'s, reyes_kelly)')
    ap.add_argument('--plant', choices=PLANT_KINDS, default=None,
                    help="sim_plant's engine (default: the params file's, builtin)")
    ap.add_argument('--params', help='ROS 2 params file for both nodes (over the defaults)')
    ap.add_argument('--duration', type=float, default=10.0,
                    help='simulated seconds (0 = until Ctrl-C; default 10)')
    ap.add_argument('--record', metavar='DIR', help='record a bag into DIR (recorder node)')
    ap.add_argument('--overwrite', action='store_true', help='replace an existing bag DIR')
    ap.add_argument('--domain-id', type=int, default=None,
                    help=f'ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or {DEFAULT_DOMAIN_ID})')
    ap.add_argument('--discovery', metavar='localhost|subnet|server[:ADDR:PORT]',
                    help='how the nodes find each other: this machine only (localhost, the '
                         'default), multicast on the LAN (subnet), or a Fast DDS discovery '
                         f'server (default {DEFAULT_SERVER}); docs/multi-host.md')
    ap.add_argument('--log-dir', help='where the nodes\' logs go (default: a new temp dir)')
    ap.add_argument('--quiet', action='store_true', help='no progress lines')
    ap.add_argument('--composed', action='store_true',
                    help='sim_plant and controller in one process (the `composed` executable: '
                         'faster lock-step)')
    ap.add_argument('--keystore', metavar='DIR',
                    help='SROS2 keystore: run each node in its enclave /adaptive_control/<node> '
                         '(needs a ROS install with DDS Security; docs/security.md)')
    ap.add_argument('--foxglove', nargs='?', type=int, const=8765, default=None, metavar='PORT',
                    help='also run foxglove_bridge: the live graph on ws://127.0.0.1:PORT '
                         '(default 8765) for Foxglove (config/foxglove/adaptive_control.json)')
    return ap.parse_args(argv)


def missing_enclaves(keystore: str, names) -> list[str]:
    """Enclaves of ``names`` (keys of :data:`ENCLAVES`) that ``keystore`` lacks."""
    root = Path(keystore) / 'enclaves'
    return [ENCLAVES[n] for n in names
            if not (root / ENCLAVES[n].lstrip('/')).is_dir()]


def _check(args) -> str | None:
    """Argument errors that argparse cannot see (None if fine)."""
    if args.duration < 0:
        return f'--duration must be >= 0, got {args.duration:g}'
    if args.discovery is not None:
        try:
            discovery_env(args.discovery)
        except ValueError as exc:
            return f'--{exc}'
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        return f'--domain-id must be in 0..232, got {args.domain_id}'
    if args.params:
        for node in ('sim_plant', 'adaptive_controller'):
            try:
                load_params(args.params, node)
            except FileNotFoundError as exc:
                return str(exc)
            except ValueError as exc:
                if 'no parameters for node' not in str(exc):
                    return str(exc)
    try:
        robot_arguments(args.robot)
    except ValueError as exc:
        return f'--robot: {exc}'
    if args.record and Path(args.record).exists() and not args.overwrite:
        return f'{args.record} exists (use --overwrite to replace it)'
    if args.keystore and args.composed:
        return ('--composed runs two nodes in one process, i.e. in one SROS2 enclave: use '
                'separate processes with --keystore')
    if args.keystore:
        if not Path(args.keystore).is_dir():
            return f'--keystore {args.keystore}: no such directory'
        nodes = ['sim_plant', 'controller', 'bringup'] + (['recorder'] if args.record else [])
        missing = missing_enclaves(args.keystore, nodes)
        if missing:
            return (f'--keystore {args.keystore}: missing enclave(s) {", ".join(missing)} '
                    f'(create them with: ros2 security create_enclave {args.keystore} '
                    f'<enclave>)')
    return None


class Progress:
    """Reads the plant's ``/diagnostics`` to show simulated time and speed (optional)."""

    def __init__(self, domain_id: int, enclave: str | None = None):
        self.sim_time = None
        self.steps_per_s = None
        self.node = None
        try:
            import rclpy
            from diagnostic_msgs.msg import DiagnosticArray
            from rclpy.context import Context
            from rclpy.signals import SignalHandlerOptions

            self.context = Context()
            rclpy.init(args=['bringup', '--ros-args', '--enclave', enclave] if enclave else None,
                       context=self.context, domain_id=domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node = rclpy.create_node('bringup_progress', context=self.context)
            self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor(context=self.context)
            self.executor.add_node(self.node)
        except Exception as exc:  # progress is a convenience: never fail the run for it
            print(f'[bringup] (no progress display: {exc})', file=sys.stderr)
            self.node = None

    def wait_for_subscriber(self, node_name: str, topics, timeout: float, alive) -> bool:
        """Wait until node ``node_name`` subscribes every topic of ``topics``."""
        if self.node is None:
            time.sleep(min(timeout, 3.0))
            return True
        end = time.monotonic() + timeout
        while time.monotonic() < end and alive():
            if all(any(i.node_name == node_name
                       for i in self.node.get_subscriptions_info_by_topic(t)) for t in topics):
                return True
            self.spin(0.1)
        return False

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            if st.name.endswith(': simulation'):
                values = {kv.key: kv.value for kv in st.values}
                try:
                    self.sim_time = float(values.get('sim_time', 'nan'))
                    self.steps_per_s = float(values.get('steps_per_s', 'nan'))
                except ValueError:
                    pass

    def spin(self, timeout: float) -> None:
        if self.node is None:
            time.sleep(timeout)
            return
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, end - time.monotonic()))

    def close(self) -> None:
        if self.node is not None:
            self.executor.remove_node(self.node)
            self.node.destroy_node()
            self.context.try_shutdown()
            self.node = None


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    problem = _check(args)
    if problem:
        print(f'adaptive-control bringup: error: {problem}', file=sys.stderr)
        return 2
    domain = args.domain_id
    if domain is None:
        domain = int(os.environ.get('ROS_DOMAIN_ID', DEFAULT_DOMAIN_ID) or DEFAULT_DOMAIN_ID)
    log_dir = Path(args.log_dir) if args.log_dir else Path(
        tempfile.mkdtemp(prefix='adaptive_control_bringup_'))
    log_dir.mkdir(parents=True, exist_ok=True)
    env = graph_env(domain, log_dir, keystore=args.keystore, discovery=args.discovery)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'AMENT_PREFIX_PATH', 'ROS_LOG_DIR')})
    for key in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_SECURITY_KEYSTORE',
                'ROS_SECURITY_ENABLE', 'ROS_SECURITY_STRATEGY'):
        if key in env:
            os.environ[key] = env[key]
    for key in ('ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT'):   # this process's progress node
        os.environ.pop(key, None)
        if key in env:
            os.environ[key] = env[key]

    # the process graph: the one of the launch file (launch_config.bringup_processes)
    try:
        graph = bringup_processes(
            mode=args.mode, law=args.law or '', robot=args.robot or '', plant=args.plant or '',
            duration=args.duration, params_file=args.params or '', record=args.record or '',
            overwrite=args.overwrite, composed=args.composed, discovery=args.discovery,
            foxglove='' if args.foxglove is None else args.foxglove)
    except ValueError as exc:
        print(f'adaptive-control bringup: error: {exc}', file=sys.stderr)
        return 2

    def command(process) -> list[str]:
        return process.command(executable(process.executable),
                               ENCLAVES.get(process.executable) if args.keystore else None)
    children: list[Child] = []
    stop_requested = []

    def on_signal(signum, _frame):
        stop_requested.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    print(f'[bringup] {args.mode}, law {args.law or "(params file)"}, robot '
          f'{args.robot or "(params file)"}, plant {args.plant or "(params file)"}, duration '
          f'{args.duration:g} s, ROS_DOMAIN_ID={domain}, discovery '
          f'{env["ROS_AUTOMATIC_DISCOVERY_RANGE"]}'
          + (f' (server {env["ROS_DISCOVERY_SERVER"]})' if 'ROS_DISCOVERY_SERVER' in env else '')
          + (f', SROS2 keystore {env["ROS_SECURITY_KEYSTORE"]} '
             f'({env["ROS_SECURITY_STRATEGY"]})' if args.keystore else '')
          + f'; logs in {log_dir}', flush=True)
    progress = None
    failed: list[str] = []
    try:
        plant_process = graph[-1]
        for process in graph[:-1]:
            children.append(Child(process.executable, command(process), env, log_dir))
            if process.executable == 'foxglove_bridge':
                port = process.overrides[process.nodes[0]]['port']
                print(f'[bringup] Foxglove: open ws://127.0.0.1:{port} '
                      '(layout config/foxglove/adaptive_control.json)', flush=True)
        progress = Progress(domain, ENCLAVES['bringup'] if args.keystore else None)
        if args.record:
            # the recorder picks topics up from the graph: let it subscribe the controller's
            # outputs before the plant starts sample 0, so the bag holds the whole run
            ok = progress.wait_for_subscriber(
                'recorder', RECORDED_BEFORE_START, 30.0,
                alive=lambda: all(c.returncode is None for c in children) and
                not stop_requested)
            if not ok and all(c.returncode is None for c in children) and not stop_requested:
                print('[bringup] warning: the recorder has not subscribed '
                      f'{", ".join(RECORDED_BEFORE_START)} after 30 s', file=sys.stderr)
        children.append(Child(plant_process.executable, command(plant_process), env, log_dir))
        plant = children[-1]
        last_print = 0.0
        last_shown = None
        while not stop_requested:
            progress.spin(0.1)
            if plant.returncode is not None:
                break
            early = [c for c in children if c is not plant and c.returncode is not None]
            if early:
                failed.extend(c.name for c in early)
                print(f'[bringup] {early[0].name} exited early (code {early[0].returncode})',
                      file=sys.stderr)
                break
            now = time.monotonic()
            if not args.quiet and progress.sim_time is not None and \
                    progress.sim_time != last_shown and now - last_print >= 1:
                last_print, last_shown = now, progress.sim_time
                total = f' / {args.duration:g}' if args.duration > 0 else ''
                print(f'[bringup] t = {progress.sim_time:.2f}{total} s '
                      f'({progress.steps_per_s:.0f} steps/s)', flush=True)
    finally:
        if progress is not None:
            progress.close()
        # plant first (if still running), then controller, recorder last (closes the bag)
        codes = {}
        for child in sorted(children, key=lambda c: ('composed', 'sim_plant', 'controller',
                                                     'foxglove_bridge',
                                                     'recorder').index(c.name)):
            codes[child.name] = child.stop()
        for s, h in old.items():
            signal.signal(s, h)
    for name, code in codes.items():
        if code != 0 and name not in failed:
            failed.append(name)
    for child in children:
        for line in child.output().splitlines():
            if any(k in line for k in ('duration reached', 'run summary', 'stopped:',
                                       'bag closed', 'recorded')):
                print(f'[bringup] {child.name}: {line.strip()}')
    summary = ', '.join(f'{n} {c}' for n, c in codes.items())
    if failed:
        for child in children:
            if child.name in failed:
                print(f'[bringup] --- last lines of {child.log_path} ---\n{child.tail()}',
                      file=sys.stderr)
        print(f'[bringup] FAILED: exit codes {summary}', file=sys.stderr)
        return 1
    print(f'[bringup] done: exit codes {summary}' +
          (f'; bag in {args.record}' if args.record else ''), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
