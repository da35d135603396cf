"""The 1 kHz ROS loop and lock-step, against a bare echo node measured in the same run.

The plant (``sim_plant``), the controller (``controller``) and the echo node
(``benchmarks/echo_node.py``: JointState in, Float64MultiArray out, no maths) run as real
processes on an isolated localhost domain (the environment of
``adaptive_control.testing.harness.ros_env``). Each benchmark is run twice in a row, once with
the echo node where the controller stands (the *floor*: what rclpy and Fast DDS cost) and once
with the controller, and reported with the controller's difference and ratio to the floor; the
machine is shared and noisy, so only these comparisons mean much, and the load average is
stored with them.

Real time (``sim_plant mode:=realtime``, 1 kHz wall timer, ``warmup + seconds`` simulated
seconds, the first ``warmup`` seconds not counted). A probe node in this process subscribes
the states, the torques and (controller runs) the controller's ``~/reference``; it has no
executor and no callbacks: every 10 ms it takes what is waiting with ``take_message`` and the
DDS message info, whose *send* time (``source_timestamp``, the publisher's clock) and *receive*
time (``received_timestamp``, stamped by the probe's DDS receive thread on arrival) do not
depend on when the probe's Python code runs. Only the needed fields are read from the raw
CDR bytes, into preallocated arrays; everything is computed after the run:

- *input period*: time between the arrivals of consecutive states at the probe (p50 / p99 /
  max); the controller's own figure (its run summary) is reported too;
- *state-to-torque latency*: state sent (plant) -> its torque received (at the probe, a
  reader in another process like the plant); ``latency_send_us`` is state sent -> torque
  sent. Which state a torque answers: the echo node's torques encode the stamp they answer,
  and the controller publishes its ``~/reference`` (stamped like the state) right after each
  torque, so the ``i``-th reference names the state of the ``i``-th torque (or, when the
  probe lost one, the reference sent between two torques), also when the controller skipped
  or lost states. The plant's own figure (state published -> torque received, matched in
  arrival order by the plant, so only right while no state is skipped or lost) is reported
  as well;
- *deadline misses*: the ``effort`` of state ``k + 1`` is the torque the plant applied over
  ``[k, k + 1]``; matching it to the torques received says which state that torque answered,
  ``j``. The torque is ``k + 1 - j`` periods old when it is integrated; a *miss* is a torque
  older than two periods (``k - j >= 2``), or none of the recent torques (zero torque after a
  timeout); one period late (``j = k - 1``) is counted apart as ``late_1``;
- *lost messages*: torques not received by the plant (torques the node sent - torques the
  plant received, from their summaries) and states the node never got (the controller's
  ``states lost``; for the echo, states published - states answered) are the loop's losses;
  states the controller skipped on purpose (stale, ``skip_stale``) are counted apart, and
  states missing at the probe (stamp gaps) only say whether the probe kept up;
- *CPU per node*: ``psutil`` CPU time over the measured window / wall time (100 % = one
  core); ``probe`` is this process (its DDS threads included);
- *RSS per node*: sampled every ``sample_period`` s; with ``long=True`` the real-time runs last
  at least 62 s and the RSS at 10 s and 60 s after sample 0 is compared (growth in %).

Lock-step (``mode:=lockstep``, ``lockstep_steps`` steps): steps per second from the send
times of the plant's ``/clock`` (one small message per step, the probe's only 1 kHz
subscription; the node is started once the probe is matched with the plant), and the
plant's own summary figure (``steps_per_s_plant``).

Lock-step also runs plant and controller composed in one process (``composed``, the
``composed`` executable): the same nodes and messages with no process boundary in the loop,
read against the one-process ping-pong floor below.

Transport floor (``transport_floor``, run right before the lock-step phases): the bare
rclpy ping-pong of ``benchmarks/pingpong.py`` -- a plant-like JointState out, a
Float64MultiArray back, the nodes' QoS, executor and ``spin_once`` loops, no maths, no
plant -- ``pingpong_round_trips`` timed round trips (default: as many as lock-step steps)
with the two nodes in two processes (``cross_process``: what a lock-step step costs at
least, since plant and node are two processes) and in one process on one executor
(``one_process``). The lock-step target row says which of these floors the 3000 steps/s
target lies above (``vs_floor.lockstep_target_above``).

``--no-probe`` (``probe_loop=False``): real-time runs without the probe on the 1 kHz topics,
described by the nodes' own summaries only; compare to see what the probe costs the loop.

Usage::

    python benchmarks/bench_ros.py [--seconds 30] [--warmup 2] [--lockstep-steps 5000]
                                   [--pingpong N] [--phases realtime,floor,lockstep]
                                   [--long] [--no-probe] [--domain N] [--json FILE]
                                   [--keep-logs DIR]

or ``from bench_ros import run; results = run(seconds=30)`` (``benchmarks/run_all.py``).
Targets: controller latency over the echo floor <= 0.2 ms p50, deadline
misses <= 1 %, 0 lost messages, lock-step >= 3000 steps/s, RSS 10 s -> 60 s within 5 %.
"""
from __future__ import annotations

import argparse
import fcntl
import json
import math
import os
import platform
import re
import shutil
import signal
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pingpong  # noqa: E402
from common import fmt, load_average, work_dir  # noqa: E402

from adaptive_control import programs  # noqa: E402
from adaptive_control.launch_config import bringup_processes  # noqa: E402
from adaptive_control.programs import venv_prefix  # noqa: E402
from adaptive_control.testing.harness import RosProcess, ros_env  # noqa: E402,F401

HERE = Path(__file__).resolve().parent
ECHO_SCRIPT = HERE / 'echo_node.py'
PACKAGE = 'adaptive_control'
#: default ROS domain when neither ``domain`` nor ``ROS_DOMAIN_ID`` is given (run.sh's default)
DEFAULT_DOMAIN = 42
_LOCK_DIR = Path(tempfile.gettempdir()) / 'adaptive_control_test_domains'
#: the controller's reference topic (stamped like the state each torque answers)
ANSWERS_TOPIC = '/adaptive_controller/reference'

#: targets of the 1 kHz loop and of lock-step
TARGETS = {
    'latency_p50_over_floor_ms': 0.2,
    'deadline_miss_percent': 1.0,
    'lost_messages': 0,
    'lockstep_steps_per_s': 3000.0,
    'rss_growth_percent': 5.0,
}


# --- environment and processes (also used by bench_recorder.py) ---------------------------

def share_dir() -> Path:
    """``<prefix>/share/adaptive_control`` of the installed package."""
    return venv_prefix() / 'share' / PACKAGE


#: the params file of the runs when not the shipped ``paper.yaml`` (set by :func:`run` for a
#: ``robot``: the complete file of ``adaptive-control params``, with the plant's ``engine``)
PARAMS_FILE: str | None = None


def robot_params_file(robot: str | None, engine: str | None, directory: Path) -> str:
    """Write the complete params file of ``robot`` (and ``engine``) into ``directory``."""
    import yaml

    from adaptive_control.config.nodes import params_file_text
    from adaptive_control.config.robot import robot_arguments
    doc = yaml.safe_load(params_file_text(robot_arguments(robot)))
    if engine:
        doc['sim_plant']['ros__parameters']['engine'] = engine
    path = Path(directory) / f"{Path(robot).stem if robot else 'reyes_kelly'}_params.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return str(path)


def params_file() -> str:
    """Return the params file of the runs: :data:`PARAMS_FILE`, else the installed ``paper.yaml``.

    Raises
    ------
    FileNotFoundError
        If the package is not installed in this interpreter's prefix.
    """
    if PARAMS_FILE is not None:
        return PARAMS_FILE
    path = share_dir() / 'config' / 'paper.yaml'
    if not path.is_file():
        raise FileNotFoundError(f'{path} is missing: install the package first '
                                '(bash run.sh bench does)')
    return str(path)


def executable(name: str) -> str:
    """Path of the installed console script ``name`` (:func:`adaptive_control.programs.executable`).

    Waited for up to :data:`~adaptive_control.programs.REINSTALL_WAIT` s (another ``run.sh``
    may be reinstalling the shared venv).

    Raises
    ------
    FileNotFoundError
        If it is still missing then.
    """
    return programs.executable(name, wait=programs.REINSTALL_WAIT,
                               hint='install the package first (bash run.sh bench does)')


def choose_domain(domain: int | None = None) -> tuple[int, object | None]:
    """Return the domain id to use and, when free, a ``flock`` lease on it (the harness's lock).

    ``domain``, else ``ROS_DOMAIN_ID``, else :data:`DEFAULT_DOMAIN`. The lease keeps the test
    harness from handing the same id to a test meanwhile; an id already locked (e.g. by the
    pytest process that started this benchmark) is used without a lease.
    """
    if domain is None:
        env = os.environ.get('ROS_DOMAIN_ID', '').strip()
        domain = int(env) if env else DEFAULT_DOMAIN
    if not 0 <= int(domain) <= 232:
        raise ValueError(f'ROS domain id must be in 0..232, got {domain}')
    try:
        _LOCK_DIR.mkdir(exist_ok=True)
        handle = open(_LOCK_DIR / f'{int(domain)}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            handle = None
    except OSError:
        handle = None
    return int(domain), handle


def release_domain(handle) -> None:
    if handle is not None:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


class Proc(RosProcess):
    """A node process, sampled with psutil.

    The test harness's :class:`RosProcess`: own process group, output to a log file, SIGINT
    then SIGKILL of the group on stop.
    """

    def __init__(self, name: str, cmd: list[str], env: dict, log_dir: Path):
        super().__init__(cmd, env=env, log_path=Path(log_dir) / f'{name}.log', name=name)
        self.ps = psutil.Process(self.popen.pid)
        self.samples: list[tuple[int, float, int]] = []   # (monotonic ns, cpu s, rss bytes)

    def running(self) -> bool:
        return self.popen.poll() is None

    def sample(self) -> tuple[int, float, int] | None:
        """Record ``(monotonic ns, user + system CPU s, RSS bytes)`` now (None if gone)."""
        try:
            with self.ps.oneshot():
                cpu = self.ps.cpu_times()
                rss = self.ps.memory_info().rss
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            return None
        s = (time.monotonic_ns(), cpu.user + cpu.system, rss)
        self.samples.append(s)
        return s

    def tail(self, n: int = 15) -> str:
        return '\n'.join(self.output().splitlines()[-n:])


def cpu_percent(proc: Proc, t0_ns: int, t1_ns: int) -> float:
    """CPU use (%, 100 = one core) of ``proc`` between its samples nearest ``t0``/``t1``."""
    s = [x for x in proc.samples if t0_ns <= x[0] <= t1_ns]
    if len(s) < 2 or s[-1][0] <= s[0][0]:
        return math.nan
    return 100.0 * (s[-1][1] - s[0][1]) / ((s[-1][0] - s[0][0]) * 1e-9)


def rss_at(proc: Proc, t_ns: int) -> float:
    """RSS (MB) of ``proc`` in the sample nearest ``t_ns`` (NaN without samples)."""
    if not proc.samples:
        return math.nan
    best = min(proc.samples, key=lambda x: abs(x[0] - t_ns))
    return best[2] / 2**20


def pct_us(values_ns) -> dict:
    """p50 / p99 / max / n of durations in ns, in microseconds (NaN when empty)."""
    a = np.asarray(values_ns, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan, 'n': 0}
    us = a * 1e-3
    p50, p99 = np.percentile(us, [50, 99])
    return {'p50': float(p50), 'p99': float(p99), 'max': float(us.max()), 'n': int(us.size)}


# --- what the nodes say about themselves -----------------------------------------------------

#: the run summary keys (adaptive_control.nodes.common.write_summary) under this
#: benchmark's names; the other keys keep theirs
_PLANT_KEYS = {'states_published': 'published', 'sim_time': 'sim_time_s', 'wall_time': 'wall_s'}
_CONTROLLER_KEYS = {'samples_published': 'samples', 'compute_time_p50_us': 'compute_p50_us',
                    'compute_time_p99_us': 'compute_p99_us',
                    'compute_time_max_us': 'compute_max_us',
                    'deadline_misses': 'compute_over_period',
                    'deadline_miss_percent': 'compute_over_period_percent'}


def _run_summary(proc: RosProcess, node: str, keys: dict) -> dict:
    """Return the run summary that ``node`` of the process ``proc`` wrote (empty if none).

    ``<ROS_LOG_DIR>/summaries/<node>.<pid>.json``: the nodes' machine-readable end-of-run
    summary, read instead of their log text.
    """
    path = Path(proc.ros_log_dir or '.') / 'summaries' / f'{node}.{proc.pid}.json'
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return {keys.get(k, k): v for k, v in doc.items()
            if k not in ('schema', 'node', 'pid', 'end') and v is not None}


def parse_plant_summary(proc: RosProcess) -> dict:
    """Return the figures of ``sim_plant``'s run summary (empty if it wrote none)."""
    return _run_summary(proc, 'sim_plant', _PLANT_KEYS)


def parse_controller_summary(proc: RosProcess) -> dict:
    """Return the figures of the controller's run summary (empty if it wrote none)."""
    return _run_summary(proc, 'adaptive_controller', _CONTROLLER_KEYS)


# --- the probe ---------------------------------------------------------------------------------

def _align(offset: int, n: int) -> int:
    return (offset + n - 1) & ~(n - 1)


def cdr_joint_state(data: bytes) -> tuple[int, tuple]:
    """``(header.stamp in ns, effort[:2])`` of a serialized sensor_msgs/JointState.

    Reads the CDR bytes directly (a few us, against ~60 us for ``deserialize_message``), so
    the probe disturbs the loop less. ``effort`` is ``()`` when it has fewer than two entries.
    """
    end = '<' if data[1] & 1 else '>'
    unpack = struct.unpack_from
    p = 4                                          # encapsulation header
    sec, nanosec = unpack(end + 'iI', data, p)
    o = 8
    (n,) = unpack(end + 'I', data, p + o)          # header.frame_id
    o += 4 + n
    o = _align(o, 4)
    (count,) = unpack(end + 'I', data, p + o)      # name[]
    o += 4
    for _ in range(count):
        o = _align(o, 4)
        (n,) = unpack(end + 'I', data, p + o)
        o += 4 + n
    for _ in range(2):                             # position[], velocity[]
        o = _align(o, 4)
        (count,) = unpack(end + 'I', data, p + o)
        o += 4
        if count:
            o = _align(o, 8) + 8 * count
    o = _align(o, 4)
    (count,) = unpack(end + 'I', data, p + o)      # effort[]
    o += 4
    effort = unpack(end + '2d', data, p + _align(o, 8)) if count >= 2 else ()
    return sec * 1_000_000_000 + nanosec, effort


def cdr_float64_array(data: bytes) -> tuple:
    """``data[:2]`` of a serialized std_msgs/Float64MultiArray (``()`` if shorter)."""
    end = '<' if data[1] & 1 else '>'
    unpack = struct.unpack_from
    p, o = 4, 0
    (count,) = unpack(end + 'I', data, p)          # layout.dim[]
    o += 4
    for _ in range(count):
        o = _align(o, 4)
        (n,) = unpack(end + 'I', data, p + o)      # label
        o += 4 + n
        o = _align(o, 4) + 8                       # size, stride
    o = _align(o, 4) + 4                           # data_offset
    (count,) = unpack(end + 'I', data, p + o)
    o += 4
    return unpack(end + '2d', data, p + _align(o, 8)) if count >= 2 else ()


def cdr_stamp(data: bytes) -> int:
    """``header.stamp`` (ns) of a serialized message that starts with a std_msgs/Header."""
    sec, nanosec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


class Probe:
    """An rclpy node in this process that stores what it receives, nothing else.

    It has no executor and no callback: :meth:`poll` takes every waiting message with
    ``take_message`` and its DDS message info, whose ``source_timestamp`` (the sender's clock
    at publish) and ``received_timestamp`` (set by this process's DDS receive thread on
    arrival) do not depend on when this Python process gets the CPU. The 1 kHz topics are
    taken raw and only the needed fields are read from the CDR bytes; arrays are preallocated
    for ``capacity`` messages. All times are stored as ``time.monotonic_ns`` values (the DDS
    times, system clock, are shifted by the offset measured at start), to compare with the
    psutil samples.

    Stored: states (send and receive time, stamp, effort, sequence number), torques (send and
    receive time, data, sequence number), answers = the controller's references (send time,
    stamp), ``/clock`` (send time), diagnostics (receive time, status name, values).
    """

    def __init__(self, domain_id: int, capacity: int, states: bool = True,
                 diagnostics: bool = True, answers_topic: str | None = None,
                 clock: bool = False):
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(domain_id),
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('bench_probe', context=self.context)
        observe = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        self.offset_ns = time.time_ns() - time.monotonic_ns()   # system -> monotonic
        n = int(capacity)
        z = lambda *shape, dt=np.int64: np.zeros(shape, dtype=dt)  # noqa: E731
        self.s_src, self.s_rcv, self.s_seq, self.s_stamp = z(n), z(n), z(n), z(n)
        self.s_eff = z(n, 2, dt=float)
        self.t_src, self.t_rcv, self.t_seq = z(n), z(n), z(n)
        self.t_data = z(n, 2, dt=float)
        self.r_src, self.r_stamp = z(n), z(n)
        self.c_src = z(n if clock else 1)
        self.ns = self.nt = self.nr = self.nc = 0
        self.overflow = 0
        self.first_state_ns: int | None = None
        self.diagnostics: list[tuple[int, str, dict]] = []
        self._takes: list[tuple] = []     # (subscription, message type, raw, handler)

        def sub(msg_type, topic, handler, raw=True, qos=observe):
            s = self.node.create_subscription(msg_type, topic, lambda _m: None, qos, raw=raw)
            self._takes.append((s, msg_type, raw, handler))

        if states:
            from sensor_msgs.msg import JointState
            from std_msgs.msg import Float64MultiArray
            sub(JointState, 'joint_states', self._on_state)
            sub(Float64MultiArray, 'joint_torques', self._on_torque)
        if answers_topic:
            from sensor_msgs.msg import JointState
            sub(JointState, answers_topic, self._on_answer)
        if clock:
            from rosgraph_msgs.msg import Clock
            sub(Clock, 'clock', self._on_clock)
        if diagnostics:
            from diagnostic_msgs.msg import DiagnosticArray
            sub(DiagnosticArray, 'diagnostics', self._on_diag, raw=False, qos=100)

    # handlers: (message or CDR bytes, DDS message info)
    def _on_state(self, data: bytes, info: dict) -> None:
        i = self.ns
        if i >= self.s_src.size:
            self.overflow += 1
            return
        stamp, eff = cdr_joint_state(data)
        self.s_src[i] = info['source_timestamp'] - self.offset_ns
        self.s_rcv[i] = info['received_timestamp'] - self.offset_ns
        self.s_seq[i] = info.get('publication_sequence_number') or 0
        self.s_stamp[i] = stamp
        if eff:
            self.s_eff[i, 0] = eff[0]
            self.s_eff[i, 1] = eff[1]
        self.ns = i + 1
        if self.first_state_ns is None:
            self.first_state_ns = int(self.s_src[i])

    def _on_torque(self, data: bytes, info: dict) -> None:
        i = self.nt
        if i >= self.t_src.size:
            self.overflow += 1
            return
        d = cdr_float64_array(data)
        self.t_src[i] = info['source_timestamp'] - self.offset_ns
        self.t_rcv[i] = info['received_timestamp'] - self.offset_ns
        self.t_seq[i] = info.get('publication_sequence_number') or 0
        if d:
            self.t_data[i, 0] = d[0]
            self.t_data[i, 1] = d[1]
        self.nt = i + 1

    def _on_answer(self, data: bytes, info: dict) -> None:
        i = self.nr
        if i >= self.r_src.size:
            self.overflow += 1
            return
        self.r_src[i] = info['source_timestamp'] - self.offset_ns
        self.r_stamp[i] = cdr_stamp(data)
        self.nr = i + 1

    def _on_clock(self, data: bytes, info: dict) -> None:
        i = self.nc
        if i < self.c_src.size:
            self.c_src[i] = info['source_timestamp'] - self.offset_ns
            self.nc = i + 1

    def _on_diag(self, msg, info: dict) -> None:
        t = info['received_timestamp'] - self.offset_ns
        for status in msg.status:
            self.diagnostics.append((t, status.name, {kv.key: kv.value
                                                      for kv in status.values}))

    def poll(self) -> int:
        """Take every message waiting on every subscription; the number taken."""
        n = 0
        for subscription, msg_type, raw, handler in self._takes:
            with subscription.handle:
                take = subscription.handle.take_message
                while True:
                    got = take(msg_type, raw)
                    if got is None:
                        break
                    handler(got[0], got[1])
                    n += 1
        return n

    def spin_once(self, timeout: float) -> None:
        """:meth:`poll`, then sleep ``timeout`` s (the readers keep up to 1000 messages)."""
        self.poll()
        time.sleep(timeout)

    def diag_values(self, name_part: str) -> list[dict]:
        """Values of every received status whose name contains ``name_part``."""
        return [v for _, name, v in self.diagnostics if name_part in name]

    def states(self) -> dict:
        """Return the stored arrays, for :func:`analyze_realtime`."""
        n, m, r = self.ns, self.nt, self.nr
        return {'t': self.s_src[:n].copy(), 't_rcv': self.s_rcv[:n].copy(),
                'seq': self.s_seq[:n].copy(), 'stamp': self.s_stamp[:n].copy(),
                'effort': self.s_eff[:n].copy(), 'torque_t': self.t_rcv[:m].copy(),
                'torque_src': self.t_src[:m].copy(), 'torque_seq': self.t_seq[:m].copy(),
                'torque': self.t_data[:m].copy(),
                'answer_stamp': self.r_stamp[:r].copy() if r else None,
                'answer_t': self.r_src[:r].copy() if r else None}

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


# --- analysis (pure functions of the probe's arrays) ----------------------------------------

def decode_echo(torque: np.ndarray) -> np.ndarray:
    """Stamps (ns) encoded by the echo node's torques (see ``echo_node.encode_stamp``)."""
    nanosec = np.rint(torque[:, 0] * 1e9).astype(np.int64)
    sec = np.rint(torque[:, 1] * 1e3).astype(np.int64)
    return sec * 1_000_000_000 + nanosec


def pair_by_time(torque_t: np.ndarray, answer_t: np.ndarray) -> np.ndarray:
    """Index of the answer paired with each torque (-1: none), by send time.

    The controller publishes each reference right after its torque, in the same thread, so
    the send time of the reference of torque ``i`` lies after that of torque ``i`` and before
    that of torque ``i + 1``; a torque without such a reference (the probe lost it) or a
    reference without a torque before it (its torque was lost) stays unpaired.
    """
    m, n = torque_t.size, answer_t.size
    out = np.full(m, -1, dtype=np.int64)
    i = r = 0
    while i < m and r < n:
        if answer_t[r] < torque_t[i]:
            r += 1
        elif i + 1 < m and torque_t[i + 1] <= answer_t[r]:
            i += 1
        else:
            out[i] = r
            i += 1
            r += 1
    return out


def torque_answers(data: dict, period_ns: int, echo: bool) -> tuple[np.ndarray, str]:
    """Sample index ``k`` of the state each received torque answers, and how it is known.

    The echo node's torques encode the stamp (exact); the controller publishes its
    ``~/reference`` (stamped like the state it answers) right after each torque, so, when
    the probe received as many references as torques, the ``i``-th reference names the state
    of the ``i``-th torque (exact, also when the controller skipped or lost states); when the
    counts differ (the probe lost some), torques and references are paired by send time
    (:func:`pair_by_time`); without references torque ``i`` is taken to answer sample ``i``.
    """
    torque = data['torque']
    m = torque.shape[0]
    if echo:
        return decode_echo(torque) // period_ns, 'echo stamp'
    ref = data.get('answer_stamp')
    if ref is not None and ref.size:
        if ref.size == m:
            return ref // period_ns, 'reference stamp'
        idx = pair_by_time(data.get('torque_src', data['torque_t']), data['answer_t'])
        k = np.where(idx >= 0, ref[np.maximum(idx, 0)] // period_ns, -1)
        return k, f'reference stamp, paired by send time ({ref.size} references, {m} torques)'
    return np.arange(m, dtype=np.int64), 'order'


def analyze_realtime(data: dict, period_ns: int, warmup_ns: int, end_ns: int,
                     tau_max=(150.0, 15.0), saturate: bool = True, echo: bool = False,
                     max_age: int = 20) -> dict:
    """Loop statistics from the probe's arrays (see the module docstring for definitions).

    Parameters
    ----------
    data : dict
        :meth:`Probe.states`, in arrival order: states ``t`` (send time), ``t_rcv`` (receive
        time at the probe, optional), ``stamp``, ``effort``; torques ``torque_t`` (receive
        time at the probe), ``torque_src`` (send time, optional), ``torque`` (values),
        ``torque_seq`` (writer sequence numbers, optional); optionally ``answer_stamp`` and
        ``answer_t`` (stamps and send times of the controller's references).
    period_ns : int
        Sampling period of the plant.
    warmup_ns, end_ns : int
        Only states with ``warmup_ns <= stamp <= end_ns`` are counted.
    tau_max, saturate
        The plant's torque limits (the effort is the saturated torque).
    echo : bool
        The torques come from the echo node (they encode the stamp they answer).
    max_age : int
        Torques older than this many periods are not searched for (counted as unmatched).
    """
    stamps = data['stamp']
    if stamps.size == 0:
        return {'states_received': 0, 'torques_received': int(data['torque_t'].size),
                'error': 'the probe received no state'}
    k_all = stamps // period_ns
    n_k = int(k_all.max()) + 1
    s_t = np.full(n_k, -1, dtype=np.int64)
    eff = np.full((n_k, 2), np.nan)
    s_t[k_all] = data['t']
    eff[k_all] = data['effort']
    have = s_t >= 0
    k0 = int(math.ceil(warmup_ns / period_ns))
    k1 = min(int(end_ns // period_ns), n_k - 1)
    window = np.zeros(n_k, dtype=bool)
    window[k0:k1 + 1] = True
    torque_t, torque = data['torque_t'], data['torque']
    out: dict = {'states_received': int(stamps.size), 'torques_received': int(torque_t.size),
                 'window_states': int(k1 - k0 + 1)}
    out['states_missing_at_probe'] = int(np.count_nonzero(~have[window]))
    out['states_repeated_at_probe'] = int(stamps.size - np.unique(stamps).size)
    # input period: receive times of consecutive samples at the probe
    r_t = s_t
    if data.get('t_rcv') is not None:
        r_t = np.full(n_k, -1, dtype=np.int64)
        r_t[k_all] = data['t_rcv']
    pair = have[:-1] & have[1:] & window[1:]
    out['input_period_us'] = pct_us((r_t[1:] - r_t[:-1])[pair])
    out['send_period_us'] = pct_us((s_t[1:] - s_t[:-1])[pair])
    seq = data.get('torque_seq')
    if seq is not None and seq.size and seq.max() > 0:
        out['torques_missing_at_probe'] = int(seq.max() - seq.min() + 1 - np.unique(seq).size)
    # which state each torque answers -> first answer per state
    k_tq, method = torque_answers(data, period_ns, echo)
    out['matching'] = method
    valid = (k_tq >= 0) & (k_tq < n_k)
    out['torques_unmatched'] = int(np.count_nonzero(~valid))
    applied = np.clip(torque, -np.asarray(tau_max), np.asarray(tau_max)) if saturate \
        else torque
    tq_t_by_k = np.full(n_k, -1, dtype=np.int64)
    tq_by_k = np.full((n_k, 2), np.nan)
    idx = np.nonzero(valid)[0][::-1]              # reversed: the first answer is written last
    tq_t_by_k[k_tq[idx]] = torque_t[idx]
    tq_by_k[k_tq[idx]] = applied[idx]
    answered = tq_t_by_k >= 0
    out['states_unanswered'] = int(np.count_nonzero(window & have & ~answered))
    out['torques_repeated'] = int(np.count_nonzero(valid) - np.count_nonzero(answered))
    lat = np.where(have & answered, tq_t_by_k - s_t, np.iinfo(np.int64).min)
    out['latency_us'] = pct_us(lat[window & have & answered])
    if data.get('torque_src') is not None:
        tq_src_by_k = np.full(n_k, -1, dtype=np.int64)
        tq_src_by_k[k_tq[idx]] = data['torque_src'][idx]
        lat_send = np.where(have & answered, tq_src_by_k - s_t, 0)
        out['latency_send_us'] = pct_us(lat_send[window & have & answered])
    # age of the torque integrated over [k, k + 1]: effort of state k + 1 vs answers to k - d
    age = np.full(n_k, -1, dtype=np.int64)        # -1: unknown (state k + 1 not received)
    ks = np.arange(n_k - 1)
    target = eff[ks + 1]
    known = np.isfinite(target[:, 0])
    found = np.zeros(n_k - 1, dtype=bool)
    for d in range(max_age + 1):
        j = ks - d
        ok = known & ~found & (j >= 0)
        jj = np.where(ok, j, 0)
        hit = ok & np.all(tq_by_k[jj] == target, axis=1)
        age[:-1][hit] = d
        found |= hit
    age[:-1][known & ~found] = max_age + 1
    sel = window.copy()
    sel[-1] = False                                # no state k + 1 after the last one
    ages = age[sel & (age >= 0)]
    n = int(ages.size)
    misses = int(np.count_nonzero(ages >= 2))
    late = int(np.count_nonzero(ages == 1))
    out['deadline'] = {
        'n': n, 'on_time': int(np.count_nonzero(ages == 0)), 'late_1': late,
        'misses': misses, 'unmatched': int(np.count_nonzero(ages > max_age)),
        'miss_percent': 100.0 * misses / n if n else math.nan,
        'late_1_percent': 100.0 * late / n if n else math.nan,
        'max_age_periods': int(ages.max()) + 1 if n else None,
    }
    return out


# --- one phase of the benchmark -------------------------------------------------------------

def _graph(mode: str, law: str, pfile: str, duration: float = 0.0, min_subscribers: int = 1,
           composed: bool = False) -> dict:
    """Return the processes of the graph by executable, as ``bringup`` and the launch file.

    Built by :func:`adaptive_control.launch_config.bringup_processes`: the law and the other
    overrides are node-specific rules after the params file, so they beat its node sections
    (a plain ``-p law:=X`` loses to ``paper.yaml``'s ``adaptive_controller: law:``).
    """
    graph = bringup_processes(mode=mode, law=law, duration=duration, params_file=pfile,
                              composed=composed,
                              overrides={'sim_plant': {'min_subscribers': int(min_subscribers)}})
    return {p.executable: p for p in graph}


def _target_cmd(target: str, law: str, pfile: str, mode: str = 'realtime') -> list[str]:
    if target == 'echo':
        return [sys.executable, str(ECHO_SCRIPT)]
    return _graph(mode, law, pfile)['controller'].command([executable('controller')])


def _plant_cmd(pfile: str, mode: str, duration: float, min_subscribers: int) -> list[str]:
    return _graph(mode, '', pfile, duration, min_subscribers)['sim_plant'].command(
        [executable('sim_plant')])


def _composed_cmd(pfile: str, law: str, duration: float) -> list[str]:
    """Return the command of the ``composed`` executable in lock-step (node-specific rules)."""
    return _graph('lockstep', law, pfile, duration, 1, composed=True)['composed'].command(
        [executable('composed')])


def _stop_all(procs) -> dict:
    codes = {}
    for p in reversed(procs):
        if p.running():
            try:
                os.kill(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    for p in reversed(procs):
        codes[p.name] = p.stop(timeout=10.0)
    return codes


def _sample0_from_diagnostics(probe: Probe) -> int | None:
    """Monotonic time of the plant's sample 0, from its diagnostics (``sample`` k at time t)."""
    for t, name, values in probe.diagnostics:
        if 'simulation' in name and values.get('sample', '0') not in ('0', ''):
            try:
                return t - int(values['sample']) * 1_000_000
            except ValueError:
                continue
    return None


def realtime_phase(target: str, seconds: float, warmup: float, domain: int, log_dir: Path,
                   law: str = 'arteaga_tang', sample_period: float = 0.5,
                   rss_times=(10.0, 60.0), probe_loop: bool = True) -> dict:
    """One real-time run of ``warmup + seconds`` s with ``target`` (``echo``/``controller``).

    ``probe_loop=False``: the probe subscribes only ``/diagnostics``; the loop is then
    described by the nodes' own summaries (plant latency, ticks without a new torque), which
    shows what the probe costs the loop.
    """
    pfile = params_file()
    env = ros_env(domain, log_dir / 'ros_log')
    duration = float(warmup + seconds)
    period_ns = 1_000_000
    probe = Probe(domain, capacity=int((duration + 5.0) * 1000 * 1.2) + 1000 if probe_loop
                  else 1, states=probe_loop,
                  answers_topic=ANSWERS_TOPIC if target == 'controller' and probe_loop
                  else None)
    procs: list[Proc] = []
    res: dict = {'target': target, 'load_start': load_average()}
    try:
        tgt = Proc(target, _target_cmd(target, law, pfile), env, log_dir)
        procs.append(tgt)
        plant = Proc('sim_plant', _plant_cmd(pfile, 'realtime', duration,
                                             2 if probe_loop else 1), env, log_dir)
        procs.append(plant)
        limit = time.monotonic() + duration + 60.0
        next_sample = 0.0
        while plant.running() and time.monotonic() < limit:
            probe.spin_once(0.01)
            now = time.monotonic()
            if now >= next_sample:
                next_sample = now + sample_period
                for p in procs:
                    p.sample()
                probe_cpu = time.process_time()
                res.setdefault('_probe_cpu', []).append((time.monotonic_ns(), probe_cpu))
            if not tgt.running():
                break
        for p in procs:
            p.sample()
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            probe.spin_once(0.01)
        timed_out = plant.running()
        res['load_end'] = load_average()
        codes = _stop_all(procs)
        res['exit_codes'] = codes
        if timed_out:
            res['error'] = f'the plant did not finish within {duration + 60:.0f} s'
        res['plant'] = parse_plant_summary(plant)
        if target == 'controller':
            res['controller'] = parse_controller_summary(tgt)
            timing = probe.diag_values('timing')
            if timing:
                last = timing[-1]
                res['controller_diagnostics'] = {k: last.get(k) for k in (
                    'samples', 'deadline_misses', 'deadline_miss_percent', 'states_lost')}
        res['probe_loop'] = probe_loop
        data = probe.states()
        start = probe.first_state_ns if probe_loop else _sample0_from_diagnostics(probe)
        if start is None:
            res['error'] = res.get('error', 'no state reached the probe' if probe_loop else
                                   'no plant diagnostics reached the probe')
            res['logs'] = {'sim_plant': plant.tail(), target: tgt.tail()}
            return res
        if probe_loop:
            tau_max = (150.0, 15.0)
            try:
                from adaptive_control.config.files import load_params
                # the probe reads the first two entries of each torque and effort
                tau_max = tuple(float(v) for v in
                                load_params(pfile, 'sim_plant')['tau_max'])[:2]
            except Exception:
                pass
            stats = analyze_realtime(data, period_ns, int(warmup * 1e9), int(duration * 1e9),
                                     tau_max=tau_max, echo=(target == 'echo'))
            res.update(stats)
        # CPU over the measured window (from sample 0 + warmup to the last state)
        t0 = start + int(warmup * 1e9)
        if probe_loop and data['t'].size:
            t1 = int(data['t'][-1])
        else:
            t1 = min(start + int(duration * 1e9),
                     plant.samples[-1][0] if plant.samples else t0)
        res['cpu_percent'] = {p.name: cpu_percent(p, t0, t1) for p in procs}
        pc = [x for x in res.pop('_probe_cpu', []) if t0 <= x[0] <= t1]
        res['cpu_percent']['probe'] = (100.0 * (pc[-1][1] - pc[0][1]) / ((pc[-1][0] - pc[0][0])
                                                                         * 1e-9)
                                       if len(pc) >= 2 and pc[-1][0] > pc[0][0] else math.nan)
        rss = {}
        for p in procs:
            r = {f'{t:g}s': rss_at(p, start + int(t * 1e9)) for t in rss_times
                 if t <= duration}
            r['end'] = rss_at(p, t1)
            if len(rss_times) >= 2 and all(f'{t:g}s' in r for t in rss_times[:2]):
                a, b = r[f'{rss_times[0]:g}s'], r[f'{rss_times[1]:g}s']
                r['growth_percent'] = 100.0 * (b - a) / a if a else math.nan
            rss[p.name] = r
        res['rss_mb'] = rss
        # the loop's losses: states the target never got, torques the plant never got
        plant_published = res['plant'].get('published')
        plant_torques = res['plant'].get('torques_received')
        lost = {'states_at_probe': res['states_missing_at_probe']} if probe_loop else {}
        answered = None
        if target == 'controller':
            answered = res.get('controller', {}).get('samples')
            sl = res.get('controller', {}).get('states_lost')
            if sl is None:
                sl = res.get('controller_diagnostics', {}).get('states_lost')
            if sl is not None:
                lost['states_at_controller'] = int(sl)
            skipped = res.get('controller', {}).get('states_skipped')
            if skipped is not None:
                res['states_skipped_by_controller'] = int(skipped)
        else:
            m = re.search(r'answered (\d+) states', tgt.output())
            if m:
                answered = int(m.group(1))
                if plant_published is not None:
                    lost['states_at_echo'] = int(plant_published - answered)
        res['torques_sent'] = answered
        if answered is not None and plant_torques is not None:
            lost['torques_at_plant'] = int(answered - plant_torques)
        res['lost_messages'] = lost
        if probe.overflow:
            res['probe_overflow'] = probe.overflow
        bad = {k: v for k, v in codes.items() if v != 0}
        if bad:
            res['error'] = res.get('error', f'non-zero exit codes {bad}')
            res['logs'] = {p.name: p.tail() for p in procs if p.name in bad}
        return res
    finally:
        for p in procs:
            if p.running():
                p.kill()
        probe.close()


def lockstep_phase(target: str, steps: int, domain: int, log_dir: Path,
                   law: str = 'arteaga_tang') -> dict:
    """One lock-step run of ``steps`` steps with ``target``; steps per second.

    The probe only takes the plant's ``/clock`` (one small message per step, raw): steps/s is
    ``(n - 1) / (t_last - t_first)`` over their arrival times. The plant's summary figure
    (``steps_per_s_plant``) is kept too; it divides by the wall time up to its summary line,
    which also counts what the plant does after the last step.
    """
    pfile = params_file()
    env = ros_env(domain, log_dir / 'ros_log')
    duration = steps / 1000.0
    procs: list[Proc] = []
    res: dict = {'target': target, 'steps': int(steps), 'load_start': load_average()}
    probe = Probe(domain, capacity=int(steps) + 1000, states=False, diagnostics=False,
                  clock=True)
    try:
        # The plant first, and the node only once the probe's /clock reader is matched with
        # the plant's writer (the plant waits for the node, not for the probe; discovery of
        # the probe can otherwise take longer than a short run).
        if target == 'composed':
            # plant and controller in one process; it starts at once (its controller is
            # there), so the probe may miss the first steps: steps/s is over those it got
            plant = tgt = Proc('composed', _composed_cmd(pfile, law, duration), env,
                               log_dir)
            procs.append(plant)
        else:
            plant = Proc('sim_plant', _plant_cmd(pfile, 'lockstep', duration, 1), env, log_dir)
            procs.append(plant)
        clock_sub = probe._takes[0][0]
        end = time.monotonic() + 25.0
        while time.monotonic() < end and plant.running() and clock_sub.get_publisher_count() < 1:
            probe.spin_once(0.02)
        res['probe_matched'] = clock_sub.get_publisher_count() > 0
        if target != 'composed':
            tgt = Proc(target, _target_cmd(target, law, pfile, 'lockstep'), env, log_dir)
            procs.append(tgt)
        limit = time.monotonic() + 120.0 + duration
        next_sample = 0.0
        while plant.running() and tgt.running() and time.monotonic() < limit:
            probe.spin_once(0.01)
            now = time.monotonic()
            if now >= next_sample:
                next_sample = now + 0.25
                for p in procs:
                    p.sample()
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            probe.spin_once(0.01)
        res['load_end'] = load_average()
        timed_out = plant.running()
        codes = _stop_all(procs)
        res['exit_codes'] = codes
        summary = parse_plant_summary(plant)
        res['plant'] = summary
        res['steps_per_s_plant'] = summary.get('steps_per_s', math.nan)
        n = probe.nc
        res['clock_received'] = int(n)
        c = probe.c_src
        if n >= max(2, steps // 2) and c[n - 1] > c[0]:
            wall = (c[n - 1] - c[0]) * 1e-9
            res['wall_s'] = wall
            res['steps_per_s'] = (n - 1) / wall
            res['steps_per_s_source'] = 'send times of /clock'
            t0, t1 = int(c[0]), int(c[n - 1])
            res['cpu_percent'] = {p.name: cpu_percent(p, t0, t1) for p in procs}
        else:   # the probe joined late: the plant's own figure (an underestimate)
            res['steps_per_s'] = res['steps_per_s_plant']
            res['steps_per_s_source'] = 'plant summary'
        if summary.get('latency_p50_us') is not None:
            res['latency_plant_us'] = {'p50': summary['latency_p50_us'],
                                       'p99': summary['latency_p99_us'],
                                       'max': summary['latency_max_us']}
        if timed_out:
            res['error'] = 'the plant did not finish in time'
        elif not summary:
            res['error'] = 'no summary line from the plant'
        elif n < 2:
            res['error'] = 'the probe received no /clock'
        bad = {k: v for k, v in codes.items() if v != 0}
        if bad or 'error' in res:
            res.setdefault('error', f'non-zero exit codes {bad}')
            res['logs'] = {p.name: p.tail() for p in procs}
        return res
    finally:
        for p in procs:
            if p.running():
                p.kill()
        probe.close()


def transport_floor_phase(round_trips: int, domain: int, log_dir: Path,
                          warmup: int | None = None) -> dict:
    """Return the bare ping-pong of ``pingpong.py``, cross-process and in one process.

    ``{'cross_process': {...}, 'one_process': {...}}``, each with ``round_trips_per_s``,
    ``rtt_us`` (p50/p99/max/n), ``exit_codes``, ``load_start``/``load_end``; ``error`` (the
    first set-up's) when one failed.
    """
    if warmup is None:
        warmup = max(50, min(500, int(round_trips) // 10))
    res = pingpong.run(int(round_trips), int(warmup), domain=domain, log_dir=log_dir)
    errors = [f'{k}: {v["error"]}' for k, v in res.items() if v.get('error')]
    if errors:
        res['error'] = '; '.join(errors)
    return res


# --- the whole benchmark ---------------------------------------------------------------------

#: the phases of :func:`run`, in the order they run
PHASES = ('realtime', 'floor', 'lockstep')
#: what runs against the plant in lock-step: the echo floor, the controller (two processes),
#: plant and controller composed in one process
LOCKSTEP_TARGETS = ('echo', 'controller', 'composed')


def _get(d: dict, *path, default=math.nan):
    for key in path:
        if not isinstance(d, dict) or key not in d or d[key] is None:
            return default
        d = d[key]
    return d


def _ratio(a, b):
    try:
        return float(a) / float(b) if float(b) else math.nan
    except (TypeError, ValueError):
        return math.nan


def compare(rt: dict, ls: dict, floor: dict | None = None, targets=None) -> dict:
    """Compare the controller with the echo floor (and lock-step with the ping-pong floors).

    Differences, ratios, targets (default :data:`TARGETS`).
    """
    T = TARGETS if targets is None else targets
    e, c = rt.get('echo', {}), rt.get('controller', {})
    out: dict = {}
    for src, key in (('probe', 'latency_us'), ('plant', 'latency_plant_us'),
                     ('send', 'latency_send_us')):
        for q in ('p50', 'p99', 'max'):
            a, b = _get(c, key, q), _get(e, key, q)
            out[f'latency_{src}_{q}_over_floor_ms'] = (a - b) * 1e-3
            out[f'latency_{src}_{q}_ratio'] = _ratio(a, b)
    out['cpu_plant_ratio'] = _ratio(_get(c, 'cpu_percent', 'sim_plant'),
                                    _get(e, 'cpu_percent', 'sim_plant'))
    out['cpu_node_ratio'] = _ratio(_get(c, 'cpu_percent', 'controller'),
                                   _get(e, 'cpu_percent', 'echo'))
    out['deadline_miss_percent_over_floor'] = (_get(c, 'deadline', 'miss_percent')
                                               - _get(e, 'deadline', 'miss_percent'))
    lc, le = ls.get('controller', {}), ls.get('echo', {})
    lcomp = ls.get('composed', {})
    out['lockstep_ratio'] = _ratio(lc.get('steps_per_s'), le.get('steps_per_s'))
    out['lockstep_composed_vs_pingpong_one_process_ratio'] = _ratio(
        lcomp.get('steps_per_s'), _get(floor or {}, 'one_process', 'round_trips_per_s',
                                       default=None))
    # the lock-step target against every floor measured in this run (steps or round trips
    # per second): the floors it lies above cannot be reached by any node in that set-up
    floors = {'echo': le.get('steps_per_s')}
    for key in ('cross_process', 'one_process'):
        floors[f'pingpong_{key}'] = _get(floor or {}, key, 'round_trips_per_s', default=None)
        out[f'lockstep_vs_pingpong_{key}_ratio'] = _ratio(lc.get('steps_per_s'),
                                                          floors[f'pingpong_{key}'])
        out[f'lockstep_echo_vs_pingpong_{key}_ratio'] = _ratio(le.get('steps_per_s'),
                                                               floors[f'pingpong_{key}'])
    known = {k: float(v) for k, v in floors.items()
             if isinstance(v, (int, float)) and math.isfinite(v)}
    out['lockstep_floors_per_s'] = known
    out['lockstep_target_above'] = sorted(
        (k for k, v in known.items() if T['lockstep_steps_per_s'] > v),
        key=lambda k: known[k])
    # targets: the probe's stamp-matched latency (the plant matches torques to states in
    # order, which is wrong as soon as the controller loses a state); else the plant's
    lat_key = ('latency_probe_p50_over_floor_ms'
               if math.isfinite(out['latency_probe_p50_over_floor_ms'])
               else 'latency_plant_p50_over_floor_ms')
    lm = c.get('lost_messages') or {}
    loop_lost = [lm[k] for k in ('torques_at_plant', 'states_at_controller') if k in lm]
    if 'states_at_controller' not in lm or 'torques_at_plant' not in lm:
        loop_lost = []                      # not known: no verdict
    lost = sum(loop_lost) if loop_lost else None
    meets = {
        'latency_p50_over_floor_ms': _le(out[lat_key], T['latency_p50_over_floor_ms']),
        'deadline_miss_percent': _le(_get(c, 'deadline', 'miss_percent'),
                                     T['deadline_miss_percent']),
        'lost_messages': None if lost is None else lost <= T['lost_messages'],
        'lockstep_steps_per_s': _le(T['lockstep_steps_per_s'],
                                    lc.get('steps_per_s', math.nan)),
        'lockstep_composed_steps_per_s': _le(T['lockstep_steps_per_s'],
                                             lcomp.get('steps_per_s', math.nan)),
    }
    growth = [_get(c, 'rss_mb', n, 'growth_percent') for n in ('sim_plant', 'controller')]
    growth += [_get(e, 'rss_mb', n, 'growth_percent') for n in ('sim_plant', 'echo')]
    out['rss_growth_percent_max'] = max(growth) if all(math.isfinite(g) for g in growth) \
        else math.nan
    if all(math.isfinite(g) for g in growth):
        meets['rss_growth_percent'] = all(abs(g) <= T['rss_growth_percent']
                                          for g in growth)
    out['latency_target_source'] = lat_key
    out['meets_targets'] = meets
    return out


def _le(a, b):
    try:
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(a) and math.isfinite(b)):
        return None
    return a <= b


def _add_plant_latency(res: dict) -> None:
    p = res.get('plant', {})
    if p.get('latency_p50_us') is not None:
        res['latency_plant_us'] = {'p50': p['latency_p50_us'], 'p99': p['latency_p99_us'],
                                   'max': p['latency_max_us']}


def _attempt(phase, tries: int = 2) -> dict:
    """Run ``phase()``; once more if it fails.

    A node may crash, e.g. while another user of the shared venv reinstalled the package. The
    first failure is kept as ``first_error``.
    """
    first = None
    for _ in range(tries):
        try:
            r = phase()
        except Exception as exc:  # report, go on with the other phases
            r = {'error': f'{type(exc).__name__}: {exc}'}
        if not r.get('error'):
            if first is not None:
                r['first_error'] = first
            return r
        first = r['error'] if first is None else first
    if tries > 1:
        r['first_error'] = first
    return r


def run(seconds: float = 30.0, *, warmup: float = 2.0, lockstep_steps: int = 5000,
        long: bool = False, law: str = 'arteaga_tang', domain: int | None = None,
        keep_logs=None, verbose: bool = True, quick: bool = False,
        probe_loop: bool = True, pingpong_round_trips: int | None = None,
        phases=PHASES, robot: str | None = None, engine: str | None = None,
        targets=None) -> dict:
    """Measure the real-time loop and lock-step, and the ping-pong floor; print a table.

    The real-time loop and lock-step with the echo node and the controller, and the bare
    ping-pong transport floor.

    Parameters
    ----------
    seconds : float
        Measured real-time seconds per run (after ``warmup``).
    long : bool
        Real-time runs of at least 62 s, RSS at 10 s vs 60 s reported.
    quick : bool
        A smoke run: 3 s real time, 500 lock-step steps and ping-pong round trips (overrides
        ``seconds``, ``lockstep_steps`` and ``pingpong_round_trips``).
    domain : int, optional
        ROS domain id (default ``ROS_DOMAIN_ID``, else 42).
    keep_logs : path, optional
        Directory that keeps the nodes' logs (default: a temporary directory, removed).
    probe_loop : bool
        False: no probe on the 1 kHz topics (only the nodes' own figures; shows what the
        probe costs the loop).
    pingpong_round_trips : int, optional
        Timed round trips of each ping-pong set-up (default ``lockstep_steps``).
    phases : sequence of str
        Which of :data:`PHASES` to run (``realtime``, ``floor``, ``lockstep``); default all.
    robot, engine : str, optional
        Another robot than the paper's arm (a shipped name or a URDF path) and the plant's
        engine (``builtin``, ``pinocchio``, ``mujoco``): the runs use its complete params file
        (:func:`robot_params_file`).
    targets : dict, optional
        Instead of :data:`TARGETS` (e.g. those of the 7-joint arm, ``bench_ros_arm.py``).

    Returns
    -------
    dict
        ``{'realtime': {'echo': {...}, 'controller': {...}}, 'transport_floor':
        {'cross_process': {...}, 'one_process': {...}}, 'lockstep': {'echo', 'controller'},
        'vs_floor': {...}, 'targets', 'load_start', 'load_end', 'domain', 'seconds', ...}``.
        A phase that fails has an ``'error'`` entry (and its nodes' log tails).
    """
    if quick:
        seconds, lockstep_steps, warmup = 1.5, 300, 0.5
        pingpong_round_trips = 300
    if long:
        seconds = max(float(seconds), 62.0 - warmup)
    if pingpong_round_trips is None:
        pingpong_round_trips = lockstep_steps
    phases = tuple(phases)
    unknown = [p for p in phases if p not in PHASES]
    if unknown:
        raise ValueError(f'unknown phase(s) {unknown}: expected some of {", ".join(PHASES)}')
    if seconds <= 0 or lockstep_steps < 1 or pingpong_round_trips < 1:
        raise ValueError('seconds, lockstep_steps and pingpong_round_trips must be positive')
    global PARAMS_FILE
    domain_id, lease = choose_domain(domain)
    log_root, tmp = work_dir(keep_logs, 'bench_ros_')
    PARAMS_FILE = robot_params_file(robot, engine, log_root) if robot or engine else None
    out: dict = {'seconds': float(seconds), 'warmup': float(warmup),
                 'lockstep_steps': int(lockstep_steps), 'law': law, 'long': bool(long),
                 'probe_loop': bool(probe_loop), 'phases': list(phases),
                 'pingpong_round_trips': int(pingpong_round_trips),
                 'domain': domain_id, 'domain_lease': lease is not None,
                 'robot': robot or 'reyes_kelly', 'engine': engine or 'builtin',
                 'load_start': load_average(), 'python': platform.python_version(),
                 'targets': dict(TARGETS if targets is None else targets), 'realtime': {},
                 'transport_floor': {}, 'lockstep': {}}
    rss_times = (10.0, 60.0)
    try:
        for target in ('echo', 'controller') if 'realtime' in phases else ():
            d = log_root / f'realtime_{target}'
            d.mkdir(parents=True, exist_ok=True)
            r = _attempt(lambda: realtime_phase(target, seconds, warmup, domain_id, d, law=law,
                                                rss_times=rss_times, probe_loop=probe_loop))
            _add_plant_latency(r)
            out['realtime'][target] = r
        if 'floor' in phases:   # right before lock-step: the floors of the same minutes
            d = log_root / 'transport_floor'
            d.mkdir(parents=True, exist_ok=True)
            out['transport_floor'] = _attempt(
                lambda: transport_floor_phase(pingpong_round_trips, domain_id, d))
        for target in LOCKSTEP_TARGETS if 'lockstep' in phases else ():
            d = log_root / f'lockstep_{target}'
            d.mkdir(parents=True, exist_ok=True)
            out['lockstep'][target] = _attempt(
                lambda: lockstep_phase(target, lockstep_steps, domain_id, d, law=law))
    finally:
        PARAMS_FILE = None
        release_domain(lease)
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    out['load_end'] = load_average()
    out['vs_floor'] = compare(out['realtime'], out['lockstep'], out['transport_floor'],
                              out['targets'])
    if keep_logs:
        out['logs'] = str(log_root)
    if verbose:
        print(format_table(out))
    return out


def _f(v, spec='{:.1f}'):
    return fmt(v, spec)


def table_rows(res: dict) -> list[tuple[str, str, str, str, str]]:
    """``(metric, controller, echo floor, controller vs floor, target)`` rows of :func:`run`."""
    T = res.get('targets') or TARGETS
    e = res.get('realtime', {}).get('echo', {})
    c = res.get('realtime', {}).get('controller', {})
    v = res.get('vs_floor', {})
    meets = v.get('meets_targets', {})
    if not (e or c):                # the real-time phase was not run
        return lockstep_rows(res)

    def ok(key):
        m = meets.get(key)
        return '' if m is None else (' ok' if m else ' MISSED')

    rows = []
    for label, key in (('input period (probe)', 'input_period_us'),):
        rows.append((f'{label} p50/p99 us',
                     f"{_f(_get(c, key, 'p50'))} / {_f(_get(c, key, 'p99'))}",
                     f"{_f(_get(e, key, 'p50'))} / {_f(_get(e, key, 'p99'))}", '', ''))
    cc = c.get('controller', {})
    if cc:
        rows.append(('input period (controller) p50/p99 us',
                     f"{_f(cc.get('input_period_p50_us'))} / "
                     f"{_f(cc.get('input_period_p99_us'))}", '', '', ''))
        rows.append(('controller compute p50/p99 us',
                     f"{_f(cc.get('compute_p50_us'))} / {_f(cc.get('compute_p99_us'))}",
                     '', '', ''))
    for src, key in (('plant', 'latency_plant_us'), ('probe', 'latency_us'),
                     ('send', 'latency_send_us')):
        for q in ('p50', 'p99', 'max'):
            target = ''
            if q == 'p50' and v.get('latency_target_source') == \
                    f'latency_{src}_p50_over_floor_ms':
                target = f"<= +{T['latency_p50_over_floor_ms']} ms" + \
                    ok('latency_p50_over_floor_ms')
            rows.append((f'latency ({src}) {q} us', _f(_get(c, key, q)), _f(_get(e, key, q)),
                         f"{_f(v.get(f'latency_{src}_{q}_over_floor_ms'), '{:+.3f}')} ms "
                         f"(x{_f(v.get(f'latency_{src}_{q}_ratio'), '{:.2f}')})", target))
    rows.append(('deadline misses (age > 2 periods) %',
                 _f(_get(c, 'deadline', 'miss_percent'), '{:.3f}'),
                 _f(_get(e, 'deadline', 'miss_percent'), '{:.3f}'),
                 _f(v.get('deadline_miss_percent_over_floor'), '{:+.3f}'),
                 f"<= {T['deadline_miss_percent']} %" + ok('deadline_miss_percent')))
    rows.append(('one period late %', _f(_get(c, 'deadline', 'late_1_percent'), '{:.2f}'),
                 _f(_get(e, 'deadline', 'late_1_percent'), '{:.2f}'), '', ''))
    rows.append(('plant ticks without a new torque',
                 _f(_get(c, 'plant', 'ticks_without_torque'), '{:.0f}'),
                 _f(_get(e, 'plant', 'ticks_without_torque'), '{:.0f}'), '', ''))

    def lost(d):
        lm = d.get('lost_messages')
        if not lm:
            return '-'
        node = lm.get('states_at_controller', lm.get('states_at_echo', '-'))
        return '/'.join(str(x) for x in (lm.get('states_at_probe', '-'),
                                         lm.get('torques_at_plant', '-'), node))
    rows.append(('lost: states@probe/torques@plant/states@node', lost(c), lost(e), '',
                 '0' + ok('lost_messages')))
    rows.append(('states without an answer (probe)', _f(c.get('states_unanswered'), '{:.0f}'),
                 _f(e.get('states_unanswered'), '{:.0f}'), '', ''))
    if c.get('states_skipped_by_controller') is not None:
        rows.append(('states skipped (stale) by the controller',
                     str(c['states_skipped_by_controller']), '', '', ''))
    for name, ename in (('sim_plant', 'sim_plant'), ('controller', 'echo'), ('probe', 'probe')):
        label = 'controller|echo' if name == 'controller' else name
        rows.append((f'CPU {label} %', _f(_get(c, 'cpu_percent', name)),
                     _f(_get(e, 'cpu_percent', ename)),
                     'x' + _f(_ratio(_get(c, 'cpu_percent', name),
                                     _get(e, 'cpu_percent', ename)), '{:.2f}'),
                     ''))
    for name, ename in (('sim_plant', 'sim_plant'), ('controller', 'echo')):
        label = 'controller|echo' if name == 'controller' else name
        rc, re_ = _get(c, 'rss_mb', name, default={}), _get(e, 'rss_mb', ename, default={})
        if isinstance(rc, dict) and 'growth_percent' in rc:
            rows.append((f'RSS {label} 10s -> 60s MB',
                         f"{_f(rc.get('10s'))} -> {_f(rc.get('60s'))} "
                         f"({_f(rc.get('growth_percent'), '{:+.1f}')} %)",
                         f"{_f(re_.get('10s'))} -> {_f(re_.get('60s'))} "
                         f"({_f(re_.get('growth_percent'), '{:+.1f}')} %)", '',
                         f"<= {T['rss_growth_percent']} %" + ok('rss_growth_percent')))
        elif isinstance(rc, dict):
            rows.append((f'RSS {label} at end MB', _f(rc.get('end')),
                         _f(re_.get('end') if isinstance(re_, dict) else None), '', ''))
    rows += lockstep_rows(res)
    return rows


#: names of the lock-step floors in the table
_FLOOR_NAMES = {'echo': 'echo', 'pingpong_cross_process': 'bare ping-pong (cross-process)',
                'pingpong_one_process': 'bare ping-pong (one process)'}


def lockstep_rows(res: dict) -> list[tuple[str, str, str, str, str]]:
    """Return the lock-step rows: controller, echo, and the bare ping-pong floors of the same run.

    The controller's row carries the target and the floors of this run it lies above (no
    node can beat the bare round trip of its own set-up).
    """
    v = res.get('vs_floor', {})
    meets = v.get('meets_targets', {})
    lc = res.get('lockstep', {}).get('controller', {})
    le = res.get('lockstep', {}).get('echo', {})
    fl = res.get('transport_floor', {}) or {}
    T = res.get('targets') or TARGETS
    goal = T['lockstep_steps_per_s']
    m = meets.get('lockstep_steps_per_s') if math.isfinite(goal) else None
    target = (f'>= {goal:.0f}' if math.isfinite(goal) else 'no target') + (
        '' if m is None else (' ok' if m else ' MISSED'))
    above = v.get('lockstep_target_above')
    floors = v.get('lockstep_floors_per_s', {})
    if above:
        target += '; target above the ' + ', '.join(
            f'{_FLOOR_NAMES.get(k, k)} floor ({_f(floors.get(k), "{:.0f}")}/s)' for k in above)
    elif above is not None and floors:
        target += '; below every floor of this run'
    rows = [('lock-step steps/s: controller', _f(lc.get('steps_per_s'), '{:.0f}'), '',
             f"x{_f(v.get('lockstep_ratio'), '{:.2f}')} of echo", target),
            ('lock-step steps/s: echo', '', _f(le.get('steps_per_s'), '{:.0f}'), '', '')]
    lcomp = res.get('lockstep', {}).get('composed', {})
    if lcomp:
        mc = meets.get('lockstep_composed_steps_per_s')
        rows.append(('lock-step steps/s: composed (one process)',
                     _f(lcomp.get('steps_per_s'), '{:.0f}'), '',
                     f"x{_f(v.get('lockstep_composed_vs_pingpong_one_process_ratio'), '{:.2f}')}"
                     ' of one-process ping-pong',
                     (f'>= {goal:.0f}' if math.isfinite(goal) else '') +
                     ('' if mc is None or not math.isfinite(goal) else
                      (' ok' if mc else ' MISSED'))))
    for key, label in (('cross_process', 'cross-process'), ('one_process', 'one process')):
        f = fl.get(key) or {}
        rtt = f.get('rtt_us') or {}
        vs = (f"lock-step x{_f(v.get(f'lockstep_vs_pingpong_{key}_ratio'), '{:.2f}')}"
              f" (echo x{_f(v.get(f'lockstep_echo_vs_pingpong_{key}_ratio'), '{:.2f}')})")
        rows.append((f'bare ping-pong ({label}) round trips/s', '',
                     _f(f.get('round_trips_per_s'), '{:.0f}'), vs if f else '', ''))
        rows.append((f'bare ping-pong ({label}) RTT p50/p99 us', '',
                     f"{_f(rtt.get('p50'))} / {_f(rtt.get('p99'))}", '', ''))
    return rows


def format_table(res: dict) -> str:
    """Return the result of :func:`run` as a text table."""
    ls, le = res.get('load_start', {}), res.get('load_end', {})
    lines = [f"ROS loop: {res.get('seconds', 0):g} s real time at 1 kHz (+{res.get('warmup', 0):g}"
             f" s warm-up), {res.get('lockstep_steps')} lock-step steps and "
             f"{res.get('pingpong_round_trips')} ping-pong round trips, law "
             f"{res.get('law')}, domain {res.get('domain')}; load "
             f"{ls.get('1min')} -> {le.get('1min')} on {ls.get('cpus')} cores"]
    rows = [('metric', 'controller', 'echo floor', 'vs floor', 'target')] + table_rows(res)
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    for r in rows:
        lines.append('  '.join(s.ljust(w) for s, w in zip(r, widths)).rstrip())
    for kind in ('realtime', 'transport_floor', 'lockstep'):
        for target, r in (res.get(kind) or {}).items():
            if isinstance(r, dict) and r.get('error'):
                lines.append(f"{kind} {target}: ERROR {r['error']}")
                for name, tail in (r.get('logs') or {}).items():
                    lines.append(f'  --- {name} log (tail) ---\n' + tail)
    return '\n'.join(lines)


def _clean(obj):
    """JSON-safe copy (NaN -> None, numpy scalars -> Python)."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=30.0, help='measured real-time seconds')
    ap.add_argument('--warmup', type=float, default=2.0, help='uncounted first seconds')
    ap.add_argument('--lockstep-steps', type=int, default=5000)
    ap.add_argument('--pingpong', type=int, metavar='N',
                    help='bare ping-pong round trips per set-up (default: --lockstep-steps)')
    ap.add_argument('--phases', default=','.join(PHASES),
                    help=f'comma-separated subset of {",".join(PHASES)} (default all)')
    ap.add_argument('--long', action='store_true', help='>= 62 s runs, RSS at 10 s vs 60 s')
    ap.add_argument('--quick', action='store_true', help='smoke run (1.5 s, 300 steps)')
    ap.add_argument('--law', default='arteaga_tang')
    ap.add_argument('--domain', type=int, help='ROS domain id (default ROS_DOMAIN_ID or 42)')
    ap.add_argument('--keep-logs', help='keep the nodes\' logs in this directory')
    ap.add_argument('--no-probe', action='store_true',
                    help='no probe on the 1 kHz topics: the nodes\' own figures only')
    ap.add_argument('--json', help='also write the results to this JSON file')
    ap.add_argument('--robot', help='another arm: panda or a URDF path (default: the paper\'s)')
    ap.add_argument('--engine', choices=('builtin', 'pinocchio', 'mujoco'),
                    help="the plant's engine (default builtin)")
    args = ap.parse_args(argv)
    res = run(args.seconds, warmup=args.warmup, lockstep_steps=args.lockstep_steps,
              long=args.long, law=args.law, domain=args.domain, keep_logs=args.keep_logs,
              quick=args.quick, probe_loop=not args.no_probe,
              pingpong_round_trips=args.pingpong,
              phases=[p.strip() for p in args.phases.split(',') if p.strip()],
              robot=args.robot, engine=args.engine)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(_clean(res), indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
