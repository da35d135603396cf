"""Decode a recorded bag into a :class:`~adaptive_control.run.Run` for the comparison.

Reads the rosbag2 directory (or one ``.mcap`` file) directly with the ``mcap`` and
``mcap_ros2`` libraries (``mcap_ros2.reader.read_ros2_messages``), independently of the
recorder's own reader, so the comparison also checks the bag format.

Topic contract (names can be remapped with ``topics=``):

- ``/joint_states`` -- sensor_msgs/JointState from the plant: stamp = simulated time,
  position q, velocity q_dot, effort = torque *applied* during the period that ended at this
  stamp;
- ``/adaptive_controller/reference`` -- JointState per controller sample: q_d, q_d_dot,
  q_d_ddot (in effort); stamp = the state it answers;
- ``/joint_torques`` -- Float64MultiArray, commanded tau, one per sample, in sample order;
- ``/adaptive_controller/theta_hat`` -- Float64MultiArray, ``p`` entries, one per sample, in
  order; torques and estimates (``n`` and ``p`` entries: the robot's joints and parameters)
  are decoded by position; their ``dim[0].label``, when present, must be the model's names
  (``tau_<joint>``, the model's ``param_names``) or the positional ``tau_1 .. tau_n`` /
  ``theta_1 .. theta_p`` of older bags, else :class:`BagError` names both;
- ``/adaptive_controller/internals`` -- Float64MultiArray, ``dim[0].label`` = comma-separated
  names; ``t`` (or ``stamp``, the controller's name for it) = sample time in seconds; the
  other entries become ``run.signals``;
- optional: ``/diagnostics`` (controller timing, the law's name), ``/parameter_events``
  (the controller's ``law`` parameter), ``/robot_description`` (std_msgs/String, the URDF
  text the plant published, latched).

The robot. The model (joint names, n, p, the true theta and tau_max) is rebuilt from the bag's
``/robot_description`` with :func:`adaptive_control.config.robot.model_from_description` (the
shipped two-link URDF: the closed form with its parameters from ``params``, as the nodes do;
any other URDF: its own model), so no URDF file is needed. Without that message, a
``metadata.yaml`` ``robot_description_sha256`` of a shipped URDF gives its text; a bag with
neither (older bags) is the paper's two-link arm of ``params``, as before. ``meta['robot']``
and ``meta['robot_source']`` say which.

Alignment. The controller samples are the reference messages (one per state the controller
answered). Per sample with stamp ``s_k``: ``q, q_dot`` from the JointState stamped ``s_k``;
``tau_applied`` = effort of the next JointState (the torque held over ``[s_k, s_k+1)``, which
is what :func:`adaptive_control.simulate.simulate` stores), NaN for the last sample when the
bag has no later state (in lock-step the plant stops after stepping it; counted in
``meta['tau_applied_unknown_at_end']``, a warning only if more than one sample lacks it);
internals by their time entry; torque and theta_hat messages by order. Torques repeated for
a re-published (lock-step retry) state are removed (the first torque received after the
repeated state, if it equals the one before). If an ordered topic then has more or fewer
messages than there are samples, the mismatch is reported and a missing head or tail is
located with the receive times. Samples without a state, a torque or (if that topic was
recorded) a theta_hat are dropped and counted. Everything found is in ``run.meta``:
``warnings`` (human-readable), ``counts`` (messages read per topic), ``dropped_samples``,
``repeated_states``, ``law_source``, ``law_changes`` (``[stamp s, law]`` of each ``law``
parameter event; the controller's clock, wall time unless it uses sim time), ``timing``
(controller diagnostics), ``recorder`` (``metadata.yaml`` ``custom_data``, e.g. the
recorder's drop counts).

A truncated file (recorder killed) is read up to the damage; the warning names the file and
where reading stopped.

The law name comes from, in order: the ``law`` argument; an MCAP metadata record or
``metadata.yaml`` ``custom_data`` entry ``law``; the ``law`` value in the controller's
diagnostics; a ``law`` parameter event of the controller; the bag directory's name if it is a
law name (``DIR/bags/<law>/``). The true theta and tau_max are the robot model's (above).
"""
from __future__ import annotations

import math
import warnings as _warnings
from collections import defaultdict
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory

with _warnings.catch_warnings():  # the module warns about mcap_ros1's reader on import
    _warnings.simplefilter('ignore', DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

from ..bag import robot as robot_mod
from ..laws import LAW_NAMES
from ..timebase import seconds, stamp_ns
from ..run import Run
from ..config.files import merged_params

#: Default topic names by role.
TOPICS = {
    'joint_states': '/joint_states',
    'reference': '/adaptive_controller/reference',
    'torques': '/joint_torques',
    'theta_hat': '/adaptive_controller/theta_hat',
    'internals': '/adaptive_controller/internals',
    'diagnostics': '/diagnostics',
    'parameter_events': '/parameter_events',
    'robot_description': robot_mod.TOPIC,
}
#: Labels of the internals entry holding the sample time in seconds.
TIME_LABELS = ('t', 'stamp')
CONTROLLER_NODE = 'adaptive_controller'


class BagError(ValueError):
    """The bag cannot be turned into a run (the message says why and names the bag)."""


# --- files ------------------------------------------------------------------------------------

def bag_files(bag: str | Path) -> list[Path]:
    """Return the ``.mcap`` file(s) of a bag directory (``metadata.yaml`` order), or ``[bag]``."""
    bag = Path(bag)
    if bag.is_file():
        return [bag]
    if not bag.is_dir():
        raise FileNotFoundError(f'bag not found: {bag}')
    meta = read_metadata_yaml(bag)
    listed = [bag / p for p in (meta or {}).get('relative_file_paths') or []]
    files = [p for p in listed if p.is_file()]
    if not files:
        files = sorted(bag.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f'no .mcap file in bag directory {bag}')
    return files


def read_metadata_yaml(bag: Path) -> dict | None:
    """``rosbag2_bagfile_information`` of ``bag/metadata.yaml`` (None if absent/unreadable)."""
    path = Path(bag) / 'metadata.yaml'
    if not path.is_file():
        return None
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    return info if isinstance(info, dict) else None


def _read(path: Path, topics: list[str], notes: list[str]) -> tuple[dict[str, list], bool]:
    """Return ``{topic: [(log ns, message), ...]}`` in file order, and whether all was read.

    Damage (truncation, an undecodable message) ends the reading with a note.
    """
    out: dict[str, list] = defaultdict(list)
    with open(path, 'rb') as f:
        try:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            reader.get_summary()
            source = reader
        except Exception as exc:  # no footer / summary: a truncated or unfinished file
            f.seek(0)
            source = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            notes.append(f'{path}: no readable summary ({type(exc).__name__}: {exc}); '
                         'reading it linearly (truncated file?)')
        n = 0
        try:
            for m in read_ros2_messages(source, topics=topics, log_time_order=False):
                out[m.channel.topic].append((m.log_time_ns, m.ros_msg))
                n += 1
        except Exception as exc:
            notes.append(f'{path}: stopped reading {", ".join(topics)} after {n} messages, '
                         f'near byte {f.tell()} of {path.stat().st_size}: '
                         f'{type(exc).__name__}: {exc}')
            return out, False
    return out, True


def _metadata_records(path: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    try:
        with open(path, 'rb') as f:
            for record in make_reader(f).iter_metadata():
                out.update({str(k): str(v) for k, v in record.metadata.items()})
    except Exception:  # metadata records are optional; a damaged file has none we can trust
        pass
    return out


# --- decoding helpers ---------------------------------------------------------------------------

def _ns(header) -> int:
    return stamp_ns(header.stamp.sec, header.stamp.nanosec)


def _vec(values, n: int) -> np.ndarray:
    a = np.asarray(list(values), dtype=float)
    if a.size == n:
        return a
    out = np.full(n, np.nan)
    out[:min(n, a.size)] = a[:n]
    return out


def _labels(msg) -> list[str]:
    dims = getattr(msg.layout, 'dim', None) or []
    return dims[0].label.split(',') if dims and dims[0].label else []


class _JointMap:
    """Index of the configured joints in a JointState's ``name`` list."""

    def __init__(self, names: tuple[str, ...], source: str = 'the parameters'):
        self.names = names
        self.source = source
        self.index: list[int] | None = None

    def __call__(self, msg, topic: str) -> list[int]:
        if self.index is None:
            got = list(msg.name)
            if not got:
                self.index = list(range(len(self.names)))
            elif all(n in got for n in self.names):
                self.index = [got.index(n) for n in self.names]
            else:
                raise BagError(f'{topic}: joint names {got} do not contain the joints '
                               f'{list(self.names)} of the robot ({self.source})')
        return self.index


def _pick(values, index: list[int]) -> np.ndarray:
    values = list(values)
    if not values:
        return np.full(len(index), np.nan)
    return np.array([values[i] if i < len(values) else np.nan for i in index], dtype=float)


def _align_ordered(name: str, items: list, ref_log: np.ndarray, log: np.ndarray,
                   notes: list[str], repeat_logs: list[int] = (), same=None) -> np.ndarray:
    """Index into ``items`` for each controller sample (-1: none), for an order-only topic.

    ``repeat_logs`` are the receive times of re-published states: the controller answers each
    with its last torque again, so the first message after one that equals its predecessor
    (``same``) is a repeat and is removed.
    """
    n_ref, n = len(ref_log), len(items)
    idx = np.arange(n)
    if len(repeat_logs) and same is not None and n > 1:
        drop = set()
        for L in repeat_logs:
            i = int(np.searchsorted(log, L, side='right'))
            if 0 < i < n and i not in drop and same(items[i], items[i - 1]):
                drop.add(i)
        if drop:
            idx = np.array([i for i in range(n) if i not in drop], dtype=int)
            notes.append(f'{name}: removed {len(drop)} repeated messages answering '
                         f'{len(repeat_logs)} re-published joint states')
        n = idx.size
    out = np.full(n_ref, -1, dtype=int)
    if n == n_ref:
        out[:] = idx
        return out
    m = min(n, n_ref)
    if m == 0:
        notes.append(f'{name}: {n} messages for {n_ref} controller samples: none usable')
        return out
    # Missing head or tail? Pick the offset whose receive times match the samples best.
    costs = {}
    for label, (a, b) in {'tail': (0, 0), 'head': (n - m, n_ref - m)}.items():
        costs[label] = float(np.median(np.abs(log[idx[a:a + m]] - ref_log[b:b + m])))
    where = min(costs, key=costs.get)
    a, b = (0, 0) if where == 'tail' else (n - m, n_ref - m)
    out[b:b + m] = idx[a:a + m]
    notes.append(f'{name}: {n} messages for {n_ref} controller samples; aligned by order '
                 f'assuming the {abs(n - n_ref)} unmatched ones are at the {where} '
                 f'(receive times fit best); samples without one are dropped')
    return out


def _numeric(v: str) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _diagnostics(msgs: list, notes: list[str]) -> tuple[dict, str | None]:
    """Return the controller timing and law from ``diagnostic_msgs/DiagnosticArray`` messages.

    Statuses whose name or hardware id contains ``controller``; numeric key-values only.
    Counters (e.g. ``deadline_misses``) take the last message's value; per-window statistics
    are summarised over the windows: ``*_p99_us`` / ``*_max_us`` -> ``*_worst`` (largest
    window value), ``*_p50_us`` -> ``*_median`` (median of the windows); keys naming a window
    are skipped; ``rejected_*`` counts are summed into ``rejected_inputs``.
    """
    last: dict[str, float] = {}
    windows: dict[str, list[float]] = defaultdict(list)
    law = None
    for _, msg in msgs:
        for status in msg.status:
            if 'controller' not in f'{status.name} {status.hardware_id}':
                continue
            rejected = 0.0
            has_rejected = False
            for kv in status.values:
                key = str(kv.key).strip().replace(' ', '_')
                if key == 'law':
                    law = str(kv.value)
                    continue
                x = _numeric(kv.value)
                if x is None or 'window' in key:
                    continue
                if key.startswith('rejected_'):
                    rejected += x
                    has_rejected = True
                elif key.endswith(('_p50_us', '_p99_us', '_max_us')):
                    windows[key].append(x)
                else:
                    last[key] = x
            if has_rejected:
                last['rejected_inputs'] = rejected
    timing = {f'diag_{k}': v for k, v in last.items()}
    for key, values in windows.items():
        if key.endswith('_p50_us'):
            timing[f'diag_{key}_median'] = float(np.median(values))
        else:
            timing[f'diag_{key}_worst'] = float(np.max(values))
    return timing, law


def _param_event_laws(msgs: list) -> list[tuple[int, str]]:
    """``(stamp ns, law)`` for each ``law`` parameter set/changed on the controller node."""
    out = []
    for _, msg in msgs:
        if CONTROLLER_NODE not in str(msg.node):
            continue
        for p in list(msg.new_parameters) + list(msg.changed_parameters):
            if p.name == 'law' and p.value.string_value:
                out.append((_ns(msg), str(p.value.string_value)))
    return out


# --- the robot ----------------------------------------------------------------------------------

def _robot_model(bag: Path, msgs: list, custom: Mapping[str, str], params: dict, topic: str,
                 notes: list[str]):
    """Return ``(model, source)``: the robot of the bag (:func:`robot.resolve_model`)."""
    try:
        model, source, found = robot_mod.resolve_model(
            robot_mod.texts_of(m for _, m in msgs), custom, params, topic)
    except ValueError as exc:
        raise BagError(f'{bag}: {exc}') from None
    notes.extend(found)
    return model, source


def _short(names: list[str], k: int = 8) -> str:
    """``names`` comma-separated, the first ``k`` of them if there are more."""
    names = [str(x) for x in names]
    if len(names) <= k:
        return ', '.join(names)
    return ', '.join(names[:k]) + f', ... ({len(names)} in all)'


def _check_arrays(bag: Path, topic: str, msgs: list, expected: list[str], prefix: str,
                  what: str, model, source: str) -> None:
    """Raise :class:`BagError` if a message of ``topic`` does not fit the robot's ``expected``.

    Every message must hold ``len(expected)`` entries; a ``dim[0].label`` present must be
    ``expected`` (the model's names) or the positional ``prefix_1 .. prefix_n`` (older bags).
    """
    n = len(expected)
    positional = [f'{prefix}_{i + 1}' for i in range(n)]
    accepted = {','.join(expected), ','.join(positional)}
    robot = f'the robot {model.name!r} ({source})'
    checked = None
    for i, (_, msg) in enumerate(msgs):
        size = len(msg.data)
        if size != n:
            raise BagError(f'{bag}: {topic}: message {i} has {size} entries, {robot} has {n} '
                           f'{what}: {_short(expected)}')
        dims = getattr(msg.layout, 'dim', None) or []
        label = dims[0].label if dims else ''
        if not label or label == checked:
            continue
        if label not in accepted:
            got = label.split(',')
            k = next((j for j, (a, b) in enumerate(zip(got, expected)) if a != b),
                     min(len(got), n))
            first = (f'entry {k + 1} is {got[k]!r}, the model names it {expected[k]!r}'
                     if k < min(len(got), n) else f'{len(got)} labels for {n} {what}')
            raise BagError(f'{bag}: {topic}: labels [{_short(got)}] do not match the {what} '
                           f'of {robot}: [{_short(expected)}] (or {positional[0]} .. '
                           f'{positional[-1]}); {first}')
        checked = label


# --- the run ----------------------------------------------------------------------------------

def run_from_bag(bag_dir: str | Path, params: Mapping[str, Any] | None = None, *,
                 law: str | None = None, topics: Mapping[str, str] | None = None) -> Run:
    """Decode bag ``bag_dir`` (directory or ``.mcap`` file) into a :class:`Run`.

    Parameters
    ----------
    bag_dir : path
        A rosbag2 directory with ``.mcap`` file(s) (and normally ``metadata.yaml``), or a
        ``.mcap`` file.
    params : dict, optional
        Flat plant parameters, ``merged_params(path, 'sim_plant')``: for the two-link arm
        (its shipped URDF as ``/robot_description``, or no description) ``model.theta`` (the
        true theta), ``tau_max``, ``joints``; for any URDF ``model.v_c``. Default: the
        shipped configuration.
    law : str, optional
        Law name; default: found in the bag (see the module docstring).
    topics : dict, optional
        Topic names by role, overriding :data:`TOPICS`.

    Returns
    -------
    Run
        One row per complete controller sample; see the module docstring for ``meta``.

    Raises
    ------
    FileNotFoundError
        No bag / no ``.mcap`` file.
    BagError (a ValueError)
        A required topic (joint states, reference, torques) is missing or unusable; the
        message names the bag and lists what it holds. Torques or estimates that do not fit
        the robot (entry count, labels); the message names both.
    """
    if params is None:
        params = merged_params(None, 'sim_plant')
    params = dict(params)
    names = {**TOPICS, **(dict(topics) if topics else {})}
    bag = Path(bag_dir)
    files = bag_files(bag)
    notes: list[str] = []
    info = read_metadata_yaml(bag) if bag.is_dir() else None

    roles = ('joint_states', 'reference', 'torques', 'theta_hat', 'internals')
    by_topic = {names[r]: r for r in roles}
    got: dict[str, list] = defaultdict(list)
    optional: dict[str, list] = defaultdict(list)
    records: dict[str, str] = {}
    all_topics: set[str] = set()
    essential = list(by_topic)
    optional_roles = ('diagnostics', 'parameter_events', 'robot_description')
    extra_topics = [names[r] for r in optional_roles]
    for path in files:
        records.update(_metadata_records(path))
        # One pass for every topic; if it breaks off (damage, or an optional topic that does
        # not decode) read the required topics again on their own and keep the longer result.
        msgs, complete = _read(path, essential + extra_topics, notes)
        if not complete:
            retry_notes: list[str] = []
            again, _ = _read(path, essential, retry_notes)
            if sum(map(len, again.values())) > sum(len(msgs[t]) for t in essential):
                notes.append(f'{path}: read the required topics again without '
                             f'{", ".join(extra_topics)}')
                notes.extend(retry_notes)
                msgs.update(again)
        for topic in essential:
            got[by_topic[topic]].extend(msgs.get(topic, []))
        for role in optional_roles:
            optional[role].extend(msgs.get(names[role], []))
        all_topics |= _topics_in(path)
    counts = {names[r]: len(got[r]) for r in roles}
    counts.update({names[r]: len(optional[r]) for r in optional})

    missing = [names[r] for r in ('joint_states', 'reference', 'torques') if not got[r]]
    if missing:
        raise BagError(f'{bag}: no messages on {", ".join(missing)} (needed for the '
                       f'comparison); the bag has: {", ".join(sorted(all_topics)) or "nothing"}'
                       + ('' if not notes else '; ' + '; '.join(notes)))
    for role in ('theta_hat', 'internals'):
        if not got[role]:
            notes.append(f'{names[role]}: not in the bag; '
                         + ('theta_hat is NaN' if role == 'theta_hat' else 'no law signals'))
    if info:
        for entry in info.get('topics_with_message_count') or []:
            try:
                topic = entry['topic_metadata']['name']
                expected = int(entry['message_count'])
            except (KeyError, TypeError, ValueError):
                continue
            if topic in counts and counts[topic] < expected:
                notes.append(f'{topic}: metadata.yaml lists {expected} messages, '
                             f'{counts[topic]} were readable')

    custom = {str(k): str(v) for k, v in ((info or {}).get('custom_data') or {}).items()}
    model, robot_source = _robot_model(bag, optional['robot_description'], custom, params,
                                       names['robot_description'], notes)
    n_j, n_p = model.n, model.p
    jmap = _JointMap(tuple(model.joint_names), robot_source)
    # Joint states by stamp (first occurrence), and the stamps in order.
    state_of: dict[int, tuple] = {}
    repeat_logs: list[int] = []
    for log_ns, msg in got['joint_states']:
        idx = jmap(msg, names['joint_states'])
        ns = _ns(msg.header)
        if ns in state_of:
            repeat_logs.append(log_ns)
            continue
        state_of[ns] = (_pick(msg.position, idx), _pick(msg.velocity, idx),
                        _pick(msg.effort, idx))
    repeated = len(repeat_logs)
    if repeated:
        notes.append(f'{names["joint_states"]}: {repeated} re-published states (same stamp) '
                     'ignored')
    stamps = np.array(sorted(state_of), dtype=np.int64)

    ref = got['reference']
    ref_ns = np.array([_ns(m.header) for _, m in ref], dtype=np.int64)
    ref_log = np.array([lt for lt, _ in ref], dtype=np.int64)
    if ref_ns.size > 1 and np.any(np.diff(ref_ns) <= 0):
        notes.append(f'{names["reference"]}: stamps not strictly increasing')
    n_ref = ref_ns.size

    def same_tau(a, b):
        return list(a[1].data) == list(b[1].data)

    # Torques the controller's watchdog published on its own (no state answered; marked by a
    # second layout dimension) are not samples: drop them before pairing by order.
    n_before = len(got['torques'])
    got['torques'] = [(lt, m) for lt, m in got['torques']
                      if not any(d.label == 'watchdog_safe_torque' for d in m.layout.dim[1:])]
    if len(got['torques']) != n_before:
        notes.append(f"{names['torques']}: {n_before - len(got['torques'])} watchdog safe "
                     'torque(s) left out')
    _check_arrays(bag, names['torques'], got['torques'],
                  [f'tau_{j}' for j in model.joint_names], 'tau', 'joints', model, robot_source)
    _check_arrays(bag, names['theta_hat'], got['theta_hat'], list(model.param_names), 'theta',
                  'parameters', model, robot_source)
    tau_idx = _align_ordered(names['torques'], got['torques'], ref_log,
                             np.array([lt for lt, _ in got['torques']], dtype=np.int64),
                             notes, repeat_logs, same_tau)
    has_theta = bool(got['theta_hat'])
    th_idx = (_align_ordered(names['theta_hat'], got['theta_hat'], ref_log,
                             np.array([lt for lt, _ in got['theta_hat']], dtype=np.int64),
                             notes) if has_theta else np.full(n_ref, -1))

    # Internals: by their time entry where present, else by order.
    internals = got['internals']
    signal_names: list[str] = []
    int_rows: list[dict[str, float]] = []
    int_ns: list[int | None] = []
    for _, msg in internals:
        labels = _labels(msg)
        data = list(msg.data)
        row = dict(zip(labels, data)) if labels else {f'signal_{i}': v for i, v in
                                                      enumerate(data)}
        t_key = next((k for k in TIME_LABELS if k in row), None)
        int_ns.append(int(round(row[t_key] * 1e9)) if t_key is not None
                      and math.isfinite(row[t_key]) else None)
        for k in row:
            if k not in signal_names and k not in TIME_LABELS:
                signal_names.append(k)
        int_rows.append(row)
    if internals and all(v is not None for v in int_ns):
        pos = {ns: i for i, ns in enumerate(int_ns)}
        int_idx = np.array([pos.get(int(s), -1) for s in ref_ns], dtype=int)
        unmatched = int(np.sum(int_idx < 0))
        if unmatched:
            notes.append(f'{names["internals"]}: no message for {unmatched} samples (NaN)')
    elif internals:
        notes.append(f'{names["internals"]}: no {"/".join(TIME_LABELS)} entry; aligned by order')
        int_idx = _align_ordered(names['internals'], internals, ref_log,
                                 np.array([lt for lt, _ in internals], dtype=np.int64), notes)
    else:
        int_idx = np.full(n_ref, -1)

    # Assemble the complete samples.
    keep: list[int] = []
    no_state = no_tau = no_theta = 0
    for k in range(n_ref):
        if int(ref_ns[k]) not in state_of:
            no_state += 1
        elif tau_idx[k] < 0:
            no_tau += 1
        elif has_theta and th_idx[k] < 0:
            no_theta += 1
        else:
            keep.append(k)
    for count, what in ((no_state, f'no {names["joint_states"]} message with its stamp'),
                        (no_tau, f'no {names["torques"]} message'),
                        (no_theta, f'no {names["theta_hat"]} message')):
        if count:
            notes.append(f'dropped {count} controller samples with {what}')
    if not keep:
        raise BagError(f'{bag}: no complete controller sample (state + reference + torque); '
                       + '; '.join(notes))
    n = len(keep)
    t = np.empty(n)
    q, q_dot, q_d, q_d_dot = (np.empty((n, n_j)) for _ in range(4))
    tau, tau_applied = np.empty((n, n_j)), np.full((n, n_j), np.nan)
    theta_hat = np.full((n, n_p), np.nan)
    sig = {name: np.full(n, np.nan) for name in signal_names}
    no_next = 0
    for row, k in enumerate(keep):
        s = int(ref_ns[k])
        t[row] = seconds(s)
        q[row], q_dot[row], _ = state_of[s]
        msg = ref[k][1]
        idx = jmap(msg, names['reference'])
        q_d[row], q_d_dot[row] = _pick(msg.position, idx), _pick(msg.velocity, idx)
        tau[row] = _vec(got['torques'][tau_idx[k]][1].data, n_j)
        j = int(np.searchsorted(stamps, s, side='right'))
        if j < stamps.size:
            tau_applied[row] = state_of[int(stamps[j])][2]
        else:
            no_next += 1
        if has_theta:
            theta_hat[row] = _vec(got['theta_hat'][th_idx[k]][1].data, n_p)
        if int_idx[k] >= 0:
            for name, value in int_rows[int_idx[k]].items():
                if name in sig:
                    sig[name][row] = value
    if no_next > 1:
        notes.append(f'applied torque of the last {no_next} samples unknown (no later '
                     f'{names["joint_states"]} message): NaN')

    # Law name, timing, recorder information.
    timing, diag_law = _diagnostics(optional['diagnostics'], notes)
    event_laws = _param_event_laws(optional['parameter_events'])
    law_name, law_source = law, 'argument'
    candidates = [(records.get('law'), 'MCAP metadata record'),
                  (custom.get('law'), 'metadata.yaml custom_data'),
                  (diag_law, names['diagnostics']),
                  (event_laws[0][1] if event_laws else None, names['parameter_events']),
                  (bag.name if bag.is_dir() and bag.name in LAW_NAMES else None,
                   'bag directory name')]
    for value, source in candidates:
        if law_name:
            break
        law_name, law_source = value, source
    if not law_name:
        law_name, law_source = 'unknown', 'not found'
        notes.append('law name not found in the bag (pass law=...)')
    distinct = list(dict.fromkeys(v for _, v in event_laws))
    if len(distinct) > 1:
        notes.append(f'the law changed during the recording: {" -> ".join(distinct)}')

    meta = {'source': str(bag), 'files': [str(p) for p in files], 'law_source': law_source,
            'counts': counts, 'repeated_states': repeated,
            'dropped_samples': no_state + no_tau + no_theta, 'warnings': notes,
            'tau_applied_unknown_at_end': no_next,
            'timing': timing, 'recorder': custom,
            'law_changes': [[seconds(ns), v] for ns, v in event_laws],
            'robot': model.name, 'robot_source': robot_source}
    return Run(law=str(law_name), t=t, q=q, q_dot=q_dot, q_d=q_d, q_d_dot=q_d_dot, tau=tau,
               tau_applied=tau_applied, theta_hat=theta_hat,
               theta=np.array(model.theta, dtype=float),
               tau_max=np.array(model.tau_max, dtype=float), signals=sig, meta=meta,
               joint_names=model.joint_names, param_names=model.param_names,
               param_units=model.param_units)


def _topics_in(path: Path) -> set[str]:
    try:
        with open(path, 'rb') as f:
            summary = make_reader(f).get_summary()
        return {c.topic for c in summary.channels.values()} if summary else set()
    except Exception:  # damaged file: the topics are reported from what was decoded
        return set()


__all__ = ['BagError', 'TOPICS', 'bag_files', 'read_metadata_yaml', 'run_from_bag']
