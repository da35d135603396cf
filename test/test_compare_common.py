"""Shared helpers of the test_compare_* tests: an analytic synthetic Run and a real bag writer.

``synthetic_run`` builds a :class:`Run` from known sinusoids and an exponential parameter
error, so every metric has a closed-form value. ``write_bag`` writes a rosbag2-style
directory (one real MCAP file, real CDR via ``mcap_ros2.writer.Writer``, schemas built from
the installed .msg files) in the topic layout that :mod:`adaptive_control.compare.from_bag`
reads, following the nodes' protocol: JointState k carries in ``effort`` the torque applied
over the period that ended at its stamp (zeros at k = 0).

The tests at the bottom check the helpers themselves against the plain ``mcap`` reader.
"""
from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np

from adaptive_control.run import Run

THETA = np.array([2.351, 0.084, 0.102, 38.465, 1.825, 2.288, 0.175, 7.6095, 1.734])
TAU_MAX = np.array([150.0, 15.0])
THETA_TILDE0 = 39.4   # ||theta_tilde(0)||


def direction() -> np.ndarray:
    d = np.arange(1.0, 10.0)
    return d / np.linalg.norm(d)


def synthetic_run(duration: float = 10.0, rate: float = 1000.0, law: str = 'synthetic',
                  a=(0.01, 0.02), decay: float = 1.0) -> Run:
    """Return a run with closed-form metrics.

    - ``q_tilde_j = a_j sin(2 pi t)`` on [0, 2], ``0.1 a_j sin(2 pi t)`` after;
      ``q_d = (0.5 sin t, 0.3 cos t)``.
    - ``theta_tilde = 39.4 exp(-decay t) d`` with a fixed unit vector ``d``.
    - ``tau_1 = 20 sin(2 pi 5 t) + 2 sin(2 pi 200 t)``, ``tau_2 = 16 sin(2 pi t)``
      (above the 15 N m limit: applied = clipped).
    - ``signals``: ``rho = 1 + t``.
    """
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    a = np.asarray(a, dtype=float)
    env = np.where(t <= 2.0, 1.0, 0.1)
    sin, cos = np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)
    q_tilde = np.outer(env * sin, a)
    q_tilde_dot = np.outer(env * 2 * np.pi * cos, a)
    q_d = np.column_stack([0.5 * np.sin(t), 0.3 * np.cos(t)])
    q_d_dot = np.column_stack([0.5 * np.cos(t), -0.3 * np.sin(t)])
    theta_hat = THETA + np.outer(THETA_TILDE0 * np.exp(-decay * t), direction())
    tau = np.column_stack([20 * np.sin(2 * np.pi * 5 * t) + 2 * np.sin(2 * np.pi * 200 * t),
                           16 * sin])
    tau_applied = np.clip(tau, -TAU_MAX, TAU_MAX)
    return Run(law=law, t=t, q=q_d + q_tilde, q_dot=q_d_dot + q_tilde_dot, q_d=q_d,
               q_d_dot=q_d_dot, tau=tau, tau_applied=tau_applied, theta_hat=theta_hat,
               theta=THETA.copy(), tau_max=TAU_MAX.copy(), signals={'rho': 1.0 + t},
               meta={})


def synthetic_run_n(n: int = 7, p: int = 40, duration: float = 10.0, rate: float = 1000.0,
                    law: str = 'synthetic', decay: float = 1.0, tau_max: float = 15.0) -> Run:
    """Return a run of an ``n``-joint, ``p``-parameter arm with closed-form metrics.

    - ``q_tilde_j = a_j sin(2 pi t)`` on [0, 2], ``0.1 a_j sin(2 pi t)`` after, with
      ``a_j = 0.01 j`` (j = 1 .. n); ``q_d_j = 0.5 sin(t + j)``.
    - ``tau_j = (9 + j) sin(2 pi t)``, ``tau_max_j = tau_max``: joints with ``9 + j >
      tau_max`` saturate, all in phase, so the time with any joint saturated is that of the
      largest amplitude ``9 + n``.
    - ``theta_j = 1 + j`` (j = 1 .. p) except ``theta_p = 0``; ``theta_tilde = 39.4
      exp(-decay t) d`` with a fixed unit vector ``d``.
    - names ``J1 .. Jn`` and ``th_1 .. th_p``.
    """
    N = int(round(duration * rate)) + 1
    t = np.arange(N) / rate
    j = np.arange(1, n + 1)
    env = np.where(t <= 2.0, 1.0, 0.1)
    sin, cos = np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)
    a = 0.01 * j
    q_tilde = np.outer(env * sin, a)
    q_tilde_dot = np.outer(env * 2 * np.pi * cos, a)
    q_d = 0.5 * np.sin(t[:, None] + j)
    q_d_dot = 0.5 * np.cos(t[:, None] + j)
    theta = 1.0 + np.arange(1, p + 1, dtype=float)
    theta[-1] = 0.0
    d = np.cos(np.arange(p) + 0.5)
    d /= np.linalg.norm(d)
    theta_hat = theta + np.outer(THETA_TILDE0 * np.exp(-decay * t), d)
    tau = np.outer(sin, 9.0 + j)
    limits = np.full(n, float(tau_max))
    return Run(law=law, t=t, q=q_d + q_tilde, q_dot=q_d_dot + q_tilde_dot, q_d=q_d,
               q_d_dot=q_d_dot, tau=tau, tau_applied=np.clip(tau, -limits, limits),
               theta_hat=theta_hat, theta=theta, tau_max=limits, signals={'rho': 1.0 + t},
               meta={}, joint_names=tuple(f'J{i}' for i in j),
               param_names=tuple(f'th_{k + 1}' for k in range(p)))


def paper_params() -> dict:
    """Flat sim_plant parameters of the shipped config (true theta, tau_max)."""
    from adaptive_control.config.files import merged_params
    return merged_params(None, 'sim_plant')


# --- real bags ------------------------------------------------------------------------------

def _share() -> Path:
    return Path(sys.prefix) / 'share'


PRIMITIVES = ('bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring')


def msgdef(datatype: str) -> str:
    """rosbag2's concatenated definition of ``pkg/msg/Name`` (``===`` / ``MSG:`` blocks)."""
    done: list[str] = []
    blocks: list[str] = []

    def text_of(full: str) -> str:
        pkg, _, name = full.split('/')
        return (_share() / pkg / 'msg' / f'{name}.msg').read_text()

    def deps(full: str, text: str) -> list[str]:
        pkg = full.split('/')[0]
        out = []
        for line in text.splitlines():
            fields = line.split('#')[0].split()
            if len(fields) < 2 or '=' in fields[1]:   # blank, comment or constant
                continue
            ftype = re.sub(r'\[.*\]$', '', fields[0])
            if ftype in PRIMITIVES or ftype.startswith(('string<', 'wstring<')):
                continue
            parts = ftype.split('/')
            out.append(f'{parts[0]}/msg/{parts[-1]}' if len(parts) > 1 else f'{pkg}/msg/{ftype}')
        return out

    def visit(full: str, top: bool) -> None:
        if full in done:
            return
        done.append(full)
        text = text_of(full)
        if not top:
            pkg, _, name = full.split('/')
            blocks.append('=' * 80 + f'\nMSG: {pkg}/{name}\n' + text)
        for d in deps(full, text):
            visit(d, False)

    main = text_of(datatype)
    done.append(datatype)
    for d in deps(datatype, main):
        visit(d, False)
    return main + ''.join('\n' + b for b in blocks)


def _stamp(ns: int) -> dict:
    return {'sec': int(ns // 1_000_000_000), 'nanosec': int(ns % 1_000_000_000)}


def _joint_state(ns, position, velocity, effort, names=('joint1', 'joint2')):
    return {'header': {'stamp': _stamp(ns), 'frame_id': ''}, 'name': list(names),
            'position': [float(v) for v in position], 'velocity': [float(v) for v in velocity],
            'effort': [float(v) for v in effort]}


def _array(labels, values):
    label = ','.join(labels)
    return {'layout': {'dim': [{'label': label, 'size': len(values), 'stride': len(values)}],
                       'data_offset': 0}, 'data': [float(v) for v in values]}


def write_bag(run: Run, bag_dir: Path, *, law_in_metadata: bool = True,
              drop: dict | None = None, final_state: bool = True,
              q_d_ddot: np.ndarray | None = None, time_label: str | None = 't',
              repeat_states: tuple = (), extra: list | None = None,
              broken_topic: str | None = None, robot_description: str | None = None,
              tau_labels: list | None = None, theta_labels: list | None = None) -> Path:
    """Write ``run`` as a bag directory ``bag_dir`` (``bag_dir/<name>_0.mcap``).

    Sample k of the run is JointState k (stamp ``round(t_k * 1e9)``, effort =
    ``tau_applied[k-1]``, zeros at k = 0), then reference k, torque k, theta_hat k and
    internals k (with a ``time_label`` entry, None: none), as the controller answers it.
    With ``final_state`` a last JointState after the run carries the torque applied over the
    last period. ``drop`` maps a topic to sample indices to leave out; for each index in
    ``repeat_states`` state k is published again after the answer and answered with the same
    torque (the lock-step retry). ``extra``: ``(topic, datatype, message dict)`` written at the
    end. ``broken_topic``: a DiagnosticArray channel with one message of 3 bytes (not valid
    CDR) in the middle of the file. JointStates name the run's ``joint_names``;
    ``robot_description``: URDF text written first on ``/robot_description`` (std_msgs/String,
    as the plant latches it). ``tau_labels`` / ``theta_labels``: the labels of the torque and
    estimate arrays (default: the positional ``tau_1 ..``, ``theta_1 ..`` of older bags).
    """
    from mcap_ros2.writer import Writer

    drop = drop or {}
    bag_dir = Path(bag_dir)
    bag_dir.mkdir(parents=True)
    path = bag_dir / f'{bag_dir.name}_0.mcap'
    n = run.t.size
    ns = np.round(run.t * 1e9).astype(np.int64)
    period = int(np.median(np.diff(ns)))
    qdd = np.zeros_like(run.q_d) if q_d_ddot is None else q_d_ddot
    labels = ([time_label] if time_label else []) + list(run.signals)
    names = list(run.joint_names)
    tau_labels = tau_labels or [f'tau_{j + 1}' for j in range(run.n)]
    theta_labels = theta_labels or [f'theta_{i + 1}' for i in range(run.p)]
    sig = np.column_stack(([run.t] if time_label else [])
                          + [np.asarray(v) for v in run.signals.values()])
    with open(path, 'wb') as f:
        w = Writer(f, chunk_size=64 * 1024)
        js = w.register_msgdef('sensor_msgs/msg/JointState', msgdef('sensor_msgs/msg/JointState'))
        fa = w.register_msgdef('std_msgs/msg/Float64MultiArray',
                               msgdef('std_msgs/msg/Float64MultiArray'))
        if law_in_metadata:
            w.add_metadata('adaptive_control', {'law': run.law})
        t0 = 1_700_000_000_000_000_000  # receive times: wall clock, unrelated to stamps
        if robot_description is not None:
            st = w.register_msgdef('std_msgs/msg/String', msgdef('std_msgs/msg/String'))
            w.write_message('/robot_description', st, {'data': robot_description},
                            log_time=t0 - 1, publish_time=t0 - 1)

        def put(topic, schema, msg, k, extra=0):
            if k in drop.get(topic, ()):
                return
            log = t0 + int(ns[k] if k < n else ns[-1] + period) + extra
            w.write_message(topic, schema, msg, log_time=log, publish_time=log)

        for k in range(n):
            effort = np.zeros(run.n) if k == 0 else run.tau_applied[k - 1]
            put('/joint_states', js,
                _joint_state(ns[k], run.q[k], run.q_dot[k], effort, names), k)
            put('/adaptive_controller/reference', js,
                _joint_state(ns[k], run.q_d[k], run.q_d_dot[k], qdd[k], names), k, 1000)
            put('/joint_torques', fa, _array(tau_labels, run.tau[k]), k, 2000)
            put('/adaptive_controller/theta_hat', fa, _array(theta_labels, run.theta_hat[k]),
                k, 3000)
            put('/adaptive_controller/internals', fa, _array(labels, sig[k]), k, 4000)
            if broken_topic and k == n // 2:
                raw = w._writer  # the plain mcap Writer underneath: write bytes as they are
                sid = raw.register_schema('diagnostic_msgs/msg/DiagnosticArray', 'ros2msg',
                                          msgdef('diagnostic_msgs/msg/DiagnosticArray').encode())
                cid = raw.register_channel(broken_topic, 'cdr', sid)
                log = t0 + int(ns[k]) + 4500
                raw.add_message(cid, log_time=log, publish_time=log, data=b'\x00\x01\x00',
                                sequence=0)
            if k in repeat_states:
                put('/joint_states', js,
                    _joint_state(ns[k], run.q[k], run.q_dot[k], effort, names), k, 5000)
                put('/joint_torques', fa, _array(tau_labels, run.tau[k]), k, 6000)
        if final_state:
            put('/joint_states', js, _joint_state(ns[-1] + period, run.q[-1], run.q_dot[-1],
                                                  run.tau_applied[-1], names), n)
        schemas = {}
        for i, (topic, datatype, msg) in enumerate(extra or []):
            if datatype not in schemas:
                schemas[datatype] = w.register_msgdef(datatype, msgdef(datatype))
            log = t0 + int(ns[-1]) + 10_000 + i
            w.write_message(topic, schemas[datatype], msg, log_time=log, publish_time=log)
        w.finish()
    return bag_dir


# --- tests of the helpers -------------------------------------------------------------------

def test_synthetic_run_is_consistent():
    run = synthetic_run(duration=3.0)
    assert run.t.size == 3001
    assert np.allclose(run.theta_tilde_norm, THETA_TILDE0 * np.exp(-run.t))
    assert math.isclose(np.max(np.abs(run.q_tilde[:, 1])), 0.02, rel_tol=1e-12)


def test_write_bag_is_a_real_mcap(tmp_path):
    from mcap.reader import make_reader
    run = synthetic_run(duration=0.05)
    bag = write_bag(run, tmp_path / 'bag')
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = {summary.channels[c].topic: k
                  for c, k in summary.statistics.channel_message_counts.items()}
        schemas = {s.name: s for s in summary.schemas.values()}
    n = run.t.size
    assert counts == {'/joint_states': n + 1, '/adaptive_controller/reference': n,
                      '/joint_torques': n, '/adaptive_controller/theta_hat': n,
                      '/adaptive_controller/internals': n}
    js = schemas['sensor_msgs/msg/JointState']
    assert js.encoding == 'ros2msg'
    assert b'MSG: std_msgs/Header' in js.data and b'MSG: builtin_interfaces/Time' in js.data


# --- the Run container ----------------------------------------------------------------------

TWO_LINK_COLUMNS = (['t'] + [f'{b}_{j}' for b in ('q', 'q_dot', 'q_d', 'q_d_dot', 'q_tilde',
                                                  'q_tilde_dot', 'tau', 'tau_applied')
                             for j in (1, 2)]
                    + [f'theta_hat_{k}' for k in range(1, 10)] + ['theta_tilde_norm', 'rho'])


def test_run_two_link_columns_and_default_names(tmp_path):
    run = synthetic_run(duration=0.01)
    assert run.joint_names == ('joint1', 'joint2') and run.n == 2
    assert run.param_names == tuple(f'theta_{k}' for k in range(1, 10)) and run.p == 9
    assert run.meta['joint_names'] == ['joint1', 'joint2']
    assert list(run.columns()) == TWO_LINK_COLUMNS          # timeseries.csv as before
    run.to_csv(tmp_path / 'ts.csv')
    assert (tmp_path / 'ts.csv').read_text().splitlines()[0] == ','.join(TWO_LINK_COLUMNS)


def test_run_any_n_names_round_trip(tmp_path):
    run = synthetic_run_n(n=7, p=40, duration=0.05)
    cols = list(run.columns())
    assert cols[1:8] == [f'q_{j}' for j in range(1, 8)]
    assert [c for c in cols if c.startswith('q_tilde_') and 'dot' not in c] == \
        [f'q_tilde_{j}' for j in range(1, 8)]
    assert [c for c in cols if c.startswith('tau_') and 'applied' not in c] == \
        [f'tau_{j}' for j in range(1, 8)]
    assert [c for c in cols if c.startswith('theta_hat_')] == \
        [f'theta_hat_{k}' for k in range(1, 41)]
    run.param_units = ('kg',) * 40
    run.save_npz(tmp_path / 'r.npz')
    back = Run.load_npz(tmp_path / 'r.npz')
    assert back.joint_names == tuple(f'J{j}' for j in range(1, 8))
    assert back.param_names == run.param_names and back.param_units == ('kg',) * 40
    assert back.meta['joint_names'] == list(back.joint_names)
    np.testing.assert_array_equal(back.theta_hat, run.theta_hat)


def test_run_npz_without_names_gets_the_defaults(tmp_path):
    run = synthetic_run_n(n=3, p=5, duration=0.01)
    z = {k: getattr(run, k) for k in ('t', 'q', 'q_dot', 'q_d', 'q_d_dot', 'tau',
                                      'tau_applied', 'theta_hat', 'theta', 'tau_max')}
    np.savez(tmp_path / 'old.npz', law='x', meta='{}', **z)   # as written before names
    back = Run.load_npz(tmp_path / 'old.npz')
    assert back.joint_names == ('joint1', 'joint2', 'joint3')
    assert back.param_names == tuple(f'theta_{k}' for k in range(1, 6))
    assert back.param_units is None


def test_run_rejects_bad_names():
    import pytest
    run = synthetic_run_n(n=3, p=5, duration=0.01)
    kw = {k: getattr(run, k) for k in ('law', 't', 'q', 'q_dot', 'q_d', 'q_d_dot', 'tau',
                                       'tau_applied', 'theta_hat', 'theta', 'tau_max')}
    with pytest.raises(ValueError, match='joint_names: 2 names for 3 columns'):
        Run(**kw, joint_names=('a', 'b'))
    with pytest.raises(ValueError, match='param_names: names must be distinct'):
        Run(**kw, param_names=('a', 'a', 'b', 'c', 'd'))
    with pytest.raises(ValueError, match='param_units has 1 entries for 5'):
        Run(**kw, param_units=('kg',))


def test_synthetic_run_n_is_consistent():
    run = synthetic_run_n(n=7, p=40, duration=3.0)
    assert run.q.shape == (3001, 7) and run.theta_hat.shape == (3001, 40)
    assert np.allclose(run.theta_tilde_norm, THETA_TILDE0 * np.exp(-run.t))
    assert math.isclose(np.max(np.abs(run.q_tilde[:, 6])), 0.07, rel_tol=1e-12)
