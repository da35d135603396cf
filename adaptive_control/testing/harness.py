"""Process-level ROS 2 test harness (a small launch_testing substitute).

``launch_testing`` and ``ros2 launch`` are not on PyPI, so the tests start the real installed
executables as subprocesses with this module, on an isolated ``ROS_DOMAIN_ID`` with discovery
restricted to localhost and the project's Fast DDS profile (fast initial announcements), and
talk to them from an rclpy node inside the test process.

It is installed with the package (``adaptive_control.testing.harness``) so that the tests and
the benchmarks share it; it imports no pytest (the fixtures built on it are in the
repository's ``test/conftest.py``).

Stable API (used by every process-level test and by ``benchmarks/bench_ros.py``):

- :func:`ros_env` -- environment of an isolated ROS graph;
- :class:`RosProcess` -- one child process, own process group, output to a log file;
- :func:`spin_until`, :func:`wait_for_topic` -- spin a test node until something holds;
- :func:`executable` -- path of an installed console script (:mod:`adaptive_control.programs`);
- :func:`allocate_domain` -- a domain id no other pytest process on this machine holds.
"""
from __future__ import annotations

import fcntl
import itertools
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

from ..programs import REINSTALL_WAIT, executable, venv_prefix

PACKAGE = 'adaptive_control'
#: seconds a process that would not stop has, after its SIGABRT, to print its stacks
ABORT_WAIT = 3.0
#: ROS_DOMAIN_IDs people use by hand (run.sh's default 42; the engineers' manual ranges):
#: a test on one of these could see a stray node (seen: a foreign subscriber let the plant
#: start before the test's own reader had matched)
MANUAL_DOMAIN_IDS = frozenset([42, *range(10, 60)])
#: domain ids handed to tests: 1..200 without the manual ones (150 ids). A test's domain
#: comes round again only after 149 other tests, so what a killed participant left on that
#: graph (its endpoints stay until its lease expires) has most likely expired by then.
DOMAIN_IDS = tuple(d for d in range(1, 201) if d not in MANUAL_DOMAIN_IDS)
_counter = itertools.count()
_LOCK_DIR = Path(tempfile.gettempdir()) / 'adaptive_control_test_domains'


def fastdds_profile() -> str:
    """Return the installed Fast DDS profile.

    That is ``share/adaptive_control/config/fastdds_profile.xml``.
    """
    path = venv_prefix() / 'share' / PACKAGE / 'config' / 'fastdds_profile.xml'
    if not path.is_file():
        raise FileNotFoundError(f'{path} is missing: the package is not installed in {sys.prefix}')
    return str(path)


def ros_env(domain_id: int, log_dir) -> dict:
    """``os.environ`` copy for a process of an isolated ROS graph on ``domain_id``.

    Sets ``ROS_DOMAIN_ID``, ``ROS_LOG_DIR`` (created), ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
    ``FASTRTPS_DEFAULT_PROFILES_FILE`` (the installed profile), ``AMENT_PREFIX_PATH`` (the
    venv first), ``PYTHONUNBUFFERED=1`` and ``PYTHONFAULTHANDLER=1`` (a process that
    :meth:`RosProcess.finish` has to kill first prints its threads' Python stacks).
    """
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    prefix = str(venv_prefix())
    ament = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if prefix not in ament:
        ament.insert(0, prefix)
    env.update({
        'ROS_DOMAIN_ID': str(int(domain_id)),
        'ROS_LOG_DIR': str(log_dir),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'FASTRTPS_DEFAULT_PROFILES_FILE': fastdds_profile(),
        'AMENT_PREFIX_PATH': os.pathsep.join(ament),
        'PYTHONUNBUFFERED': '1',
        'PYTHONFAULTHANDLER': '1',
    })
    env.pop('ROS_STATIC_PEERS', None)
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; the range above replaces it
    return env


class DomainLease:
    """A ROS domain id held exclusively (``flock``) by this process until :meth:`release`."""

    def __init__(self, domain_id: int, handle):
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None


def allocate_domain() -> DomainLease:
    """Return a domain id unique per test: derived from the pid and a counter, locked machine-wide.

    The first candidate is ``DOMAIN_IDS[(pid * 37 + counter) % len]``; a candidate another
    pytest process holds (a ``flock`` on a file under the temp dir) is skipped.
    """
    _LOCK_DIR.mkdir(exist_ok=True)
    n = len(DOMAIN_IDS)
    start = os.getpid() * 37 + next(_counter)
    for k in range(n):
        domain = DOMAIN_IDS[(start + k) % n]
        handle = open(_LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainLease(domain, handle)
    raise RuntimeError(f'no free ROS domain id among {len(DOMAIN_IDS)} (all held by other '
                       'test processes)')


class RosProcess:
    """A child process in its own process group, stdout and stderr to a log file.

    Parameters
    ----------
    cmd : list of str
        The command; ``cmd[0]`` without a ``/`` is resolved with :func:`executable`.
    env : dict, optional
        Environment (usually :func:`ros_env`).
    log_path : path
        File receiving stdout and stderr.
    cwd : path, optional
        Working directory.
    """

    def __init__(self, cmd: Sequence[str], *, env: dict | None = None, log_path,
                 cwd=None, name: str | None = None):
        cmd = [str(c) for c in cmd]
        if cmd and os.sep not in cmd[0]:
            cmd[0] = self._resolve(cmd[0])
        self.cmd = cmd
        self.name = name or Path(cmd[0]).name
        #: ROS_LOG_DIR of the process (where its run summary goes), if its env sets one
        self.ros_log_dir = (env or os.environ).get('ROS_LOG_DIR')
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, 'wb')
        self.started = time.monotonic()
        self.popen = subprocess.Popen(cmd, env=env, cwd=cwd, stdin=subprocess.DEVNULL,
                                      stdout=self._log, stderr=subprocess.STDOUT,
                                      start_new_session=True)
        try:   # no core file from the SIGABRT of finish()
            resource.prlimit(self.popen.pid, resource.RLIMIT_CORE, (0, 0))
        except (OSError, ValueError, AttributeError):
            pass

    @staticmethod
    def _resolve(name: str) -> str:
        # Another session's `run.sh` may be reinstalling the package this very moment (its
        # scripts vanish for a few seconds): wait for them rather than fail.
        try:
            return executable(name, wait=REINSTALL_WAIT)
        except FileNotFoundError:
            return name  # Popen reports it

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        """Exit code (negative: killed by that signal), ``None`` while running."""
        return self.popen.poll()

    def running(self) -> bool:
        return self.popen.poll() is None

    def wait(self, timeout: float | None = None) -> int | None:
        """Wait for exit; return the exit code, or ``None`` on timeout."""
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def send_signal(self, sig: int) -> None:
        if self.popen.poll() is None:
            try:
                os.kill(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig`` to the process and wait; SIGKILL the group after ``timeout``.

        Returns the exit code (negative if it had to be killed, see :meth:`finish`).
        """
        self.send_signal(sig)
        return self.finish(timeout)

    def finish(self, timeout: float = 10.0) -> int:
        """Wait up to ``timeout`` s for exit, then kill; return the exit code.

        A process still running after ``timeout`` gets SIGABRT first: with
        ``PYTHONFAULTHANDLER=1`` (:func:`ros_env`) it prints the Python stack of every thread
        into its output (where it hung) and dies (-6); after :data:`ABORT_WAIT` s more, the
        group is killed (-9).
        """
        code = self.wait(timeout)
        if code is None:
            self.send_signal(signal.SIGABRT)
            code = self.wait(ABORT_WAIT)
        if code is None:
            self.kill()
            code = self.popen.wait()
        self._reap_group()
        return code

    def kill(self) -> None:
        """SIGKILL the whole process group (the process and anything it started)."""
        try:
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.popen.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
        self._close_log()

    def _reap_group(self) -> None:
        # Nothing started by the process may outlive it (e.g. bringup's children).
        try:
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self._close_log()

    def _close_log(self) -> None:
        if not self._log.closed:
            self._log.flush()
            self._log.close()

    def output(self) -> str:
        """Everything the process wrote so far (stdout and stderr interleaved)."""
        if not self._log.closed:
            self._log.flush()
        try:
            return self.log_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''

    def wait_for_output(self, text: str, timeout: float) -> bool:
        """Wait until ``text`` appears in :meth:`output` (or the process exits)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.running():
                return text in self.output()
            time.sleep(0.05)
        return False

    def __repr__(self) -> str:
        return f'RosProcess({self.name!r}, pid={self.pid}, returncode={self.returncode})'


# --- the test process's own node ---------------------------------------------------------

def make_executor(context):
    """Return the test node's executor: EventsExecutor, else SingleThreadedExecutor.

    EventsExecutor keeps up with 1 kHz topics (its ``spin_once`` works, ``spin()`` hangs on
    this stack).
    """
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)


def make_test_node(name: str, domain_id: int):
    """Return an rclpy Node on its own Context (initialised on ``domain_id``), with an executor.

    Destroy it with :func:`destroy_test_node`.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, domain_id=int(domain_id),
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(name, context=context)
    # rclpy keeps only a weak reference to a node's executor: hold it, or it is collected
    node._test_executor = make_executor(context)
    node.executor = node._test_executor
    return node


def service_node(node):
    """Return a second node on ``node``'s context, for service calls (made once per node).

    A test node that reads a fast stream into deep queues has thousands of samples queued
    on its executor, which takes events in order: a service answer waits behind them (a 10 s
    timeout missed at load 8). The second node has an executor of its own, and the stream
    waits in the first node's queues meanwhile.
    """
    other = node.__dict__.get('_harness_service_node')
    if other is None:
        import rclpy
        other = rclpy.create_node(f'{node.get_name()}_services', context=node.context)
        node._harness_service_node = other
    return other


def destroy_test_node(node) -> None:
    """Destroy a node made by :func:`make_test_node` and shut its context down."""
    other = node.__dict__.pop('_harness_service_node', None)
    if other is not None:
        if other.executor is not None:
            other.executor.remove_node(other)
        other.destroy_node()
    context = node.context
    executor = node.executor
    if executor is not None:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    context.try_shutdown()


def spin_until(node, predicate: Callable[[], bool], timeout: float,
               period: float = 0.01) -> bool:
    """Spin ``node`` (``spin_once`` loop) until ``predicate()`` is true or ``timeout`` s pass.

    Each round also takes messages whose "ready" event the EventsExecutor missed (rclpy 7.1,
    see :func:`adaptive_control.nodes.common.sweep`, as the nodes do): without it the last
    messages of a burst can wait in the reader queue for good.
    Returns the final value of ``predicate()``.
    """
    from adaptive_control.nodes.common import sweep

    def ready() -> bool:
        for sub in list(node.subscriptions):
            sweep(sub, sub.callback)
        return predicate()

    executor = node.executor
    if executor is None:
        executor = make_executor(node.context)
        node._test_executor = executor
        node.executor = executor
    deadline = time.monotonic() + timeout
    while True:
        if ready():
            return True
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return bool(ready())
        executor.spin_once(timeout_sec=min(period, remaining))


def spin_for(node, seconds: float) -> None:
    """Spin ``node`` for ``seconds``."""
    spin_until(node, lambda: False, seconds)


def wait_for_topic(node, name: str, timeout: float, *, subscribers: bool = False) -> bool:
    """Wait until ``name`` has a publisher (or a subscriber) in the graph ``node`` sees."""
    count = node.count_subscribers if subscribers else node.count_publishers
    return spin_until(node, lambda: count(name) > 0, timeout, period=0.05)


def wait_for_node(node, name: str, timeout: float) -> bool:
    """Wait until a node called ``name`` (no namespace) is in the graph."""
    return spin_until(node, lambda: name in node.get_node_names(), timeout, period=0.05)


#: QoS for observing the 1 kHz topics (reliable, depth 1000: nothing lost if briefly slow)
def observe_qos(depth: int = 1000):
    """Reliable, volatile, KEEP_LAST ``depth``: the QoS of a test's readers and writers.

    A reader keeps ``depth`` messages that the test has not taken yet: at 1 kHz, one second of
    a test process that does not spin (a loaded machine). A test that must not lose one
    message of a long lock-step run (which goes faster than 1 kHz) gives a larger depth.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def collect(node, msg_type, topic: str, qos=None) -> list:
    """Subscribe ``topic`` on ``node``; return the list the messages are appended to.

    The default QoS is :func:`observe_qos`.
    """
    qos = observe_qos() if qos is None else qos
    received: list = []
    node.create_subscription(msg_type, topic, received.append, qos)
    return received


def call_service(node, srv_type, name: str, request, timeout: float = 10.0,
                 resend: float | None = None):
    """Call service ``name`` from ``node`` and return the response (``TimeoutError`` if none).

    A new client's request can reach the server before the server's reply writer has matched
    the client's reply reader (DDS discovery is not symmetric; rmw_fastrtps waits only briefly
    for it), and then the answer is lost. So the client is kept per node and service for the
    next calls, and an idempotent request is sent again every ``resend`` s until one answer
    comes. ``resend`` defaults to 2 s for the parameter services (``rcl_interfaces``: get,
    set, list, describe; setting a value a second time is a no-op) and to none otherwise (a
    ``~/reset`` or a lifecycle transition must not be sent twice).
    """
    if resend is None and srv_type.__module__.startswith('rcl_interfaces.'):
        resend = 2.0
    clients = node.__dict__.setdefault('_harness_clients', {})
    client = clients.get((srv_type, name))
    if client is None:
        client = clients[(srv_type, name)] = node.create_client(srv_type, name)
    if not spin_until(node, client.service_is_ready, timeout, period=0.05):
        raise TimeoutError(f'service {name} not available after {timeout} s')
    end = time.monotonic() + timeout
    futures = []
    while time.monotonic() < end:
        futures.append(client.call_async(request))
        wait = end - time.monotonic() if resend is None else min(resend, end - time.monotonic())
        if spin_until(node, lambda: any(f.done() for f in futures), max(wait, 0.0)):
            return next(f for f in futures if f.done()).result()
    raise TimeoutError(f'service {name} did not answer within {timeout} s'
                       + (f' ({len(futures)} requests)' if len(futures) > 1 else ''))


def assert_params_file_rejected(launch, exe: str, path, needles) -> None:
    """Assert that ``exe --ros-args --params-file path`` exits 2 at start-up.

    With an ``error:`` line that names the file and every one of ``needles``, and no
    traceback.
    """
    proc = launch(exe, '--ros-args', '--params-file', str(path), name=exe)
    code = proc.wait(30)
    out = proc.output()
    assert code == 2, out
    assert 'error:' in out and str(path) in out, out
    for needle in needles:
        assert needle in out, out
    assert 'Traceback' not in out, out


def summaries(log_dir, node: str) -> list[dict]:
    """Return the run summaries ``node`` wrote under ``log_dir`` (oldest first).

    The files of :func:`adaptive_control.nodes.common.write_summary`
    (``<log_dir>/summaries/<node>.<pid>.json``).
    """
    import json
    files = sorted(Path(log_dir).glob(f'summaries/{node}.*.json'),
                   key=lambda f: f.stat().st_mtime)
    return [json.loads(f.read_text()) for f in files]


def summary(log_dir, node: str) -> dict:
    """Return the newest run summary of ``node`` under ``log_dir`` (AssertionError if none)."""
    found = summaries(log_dir, node)
    assert found, f'no run summary of {node} in {Path(log_dir) / "summaries"}'
    return found[-1]
