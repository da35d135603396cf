"""Re-run an adaptive law offline on a recorded JointState stream and compare torques.

The recorded states are fed to a fresh law exactly as the controller node feeds it (the
controller protocol, :mod:`adaptive_control.nodes.controller`)::

    first state:  law.reset(q, q_dot);  dt = 0
    otherwise:    dt = seconds(ns_k - ns_{k-1})
    tau_k = law.update(t_k, q, q_dot, trajectory.evaluate(t_k), dt, tau_applied=effort_k)

with ``t_k = seconds(ns_k)`` from ``header.stamp`` and joints mapped by name
(``joint_names``). Each recorded torque is paired with the state it answered: by the
``stamp`` entry of the controller's ``internals`` message published with it when the bag has
one per torque, else with the latest state received before the torque. Repeated stamps (a
lock-step plant re-publishing a state) are fed once.

The law is built for the bag's robot, n joints, as the controller node builds it: the
recorded ``/robot_description`` is the controller's ``robot_description`` parameter
(:func:`setup_for_bag`; the shipped two-link URDF is the closed form), so its parameters are
the shipped ``config/paper.yaml`` for the two-link arm and ``config/arm.yaml`` expanded for
the model (:mod:`adaptive_control.config.robot`) for a URDF arm, overlaid with
``params_file``. A bag without a description is the robot of the parameters (by default the
paper's two-link arm, as before).

ROS-free: messages are decoded with ``mcap_ros2`` from the definitions stored in the bag.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..laws import make_law
from ..timebase import seconds, stamp_ns
from ..trajectory import Trajectory
from . import robot as robot_mod
from .reader import BagProblem, BagReader
from ..config import robot as robot_params
from ..config.nodes import node_params

STATE_TOPIC = '/joint_states'
TORQUE_TOPIC = '/joint_torques'
INTERNALS_TOPIC = '/adaptive_controller/internals'


@dataclass
class RerunResult:
    """Torques of the re-run law against the recorded ones."""

    law: str
    robot: str
    joint_names: tuple
    states: int
    compared: int
    pairing: str                          # 'internals stamp' | 'receive order'
    max_abs: np.ndarray                   # (n,) max |tau - tau_recorded| per joint
    rms: np.ndarray                       # (n,)
    max_abs_recorded: np.ndarray          # (n,) max |tau_recorded|, for scale
    worst_stamp_ns: int | None
    unmatched_torques: int
    problems: list[BagProblem] = field(default_factory=list)
    tau: np.ndarray | None = None         # (M, n) re-run torques of the compared samples
    tau_recorded: np.ndarray | None = None
    stamps_ns: np.ndarray | None = None
    robot_source: str = ''
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {'law': self.law, 'robot': self.robot, 'robot_source': self.robot_source,
                'joint_names': list(self.joint_names), 'states': self.states,
                'compared': self.compared,
                'pairing': self.pairing, 'max_abs': self.max_abs.tolist(),
                'rms': self.rms.tolist(), 'max_abs_recorded': self.max_abs_recorded.tolist(),
                'worst_stamp_ns': self.worst_stamp_ns,
                'unmatched_torques': self.unmatched_torques,
                'problems': [str(p) for p in self.problems], 'notes': list(self.notes)}

    def text(self) -> str:
        lines = [f're-ran {self.law} for the robot {self.robot} ({self.robot_source}; '
                 f'{len(self.joint_names)} joints) on {self.states} states; compared '
                 f'{self.compared} recorded torques (paired by {self.pairing}, '
                 f'{self.unmatched_torques} unmatched)']
        lines += [f'  note: {x}' for x in self.notes]
        for j in range(len(self.max_abs)):
            name = self.joint_names[j] if j < len(self.joint_names) else ''
            lines.append(f'  joint {j + 1} {name}: max |tau - tau_recorded| = '
                         f'{self.max_abs[j]:.3e} N m, rms = {self.rms[j]:.3e} N m '
                         '(max |tau_recorded| = '
                         f'{self.max_abs_recorded[j]:.3e} N m)')
        if self.worst_stamp_ns is not None:
            lines.append(f'  largest difference at t = {seconds(self.worst_stamp_ns):.6f} s')
        return '\n'.join(lines)


def _index(names, joint_names) -> list[int]:
    names = list(names)
    try:
        return [names.index(n) for n in joint_names]
    except ValueError:
        raise ValueError(f'JointState names {names} do not contain the joints '
                         f'{list(joint_names)} (parameter joint_names)') from None


def _labels(layout) -> list[str]:
    dims = getattr(layout, 'dim', None) or []
    return dims[0].label.split(',') if dims and dims[0].label else []


def setup_for_bag(texts: list[str], custom: dict, law_name: str, params_file=None,
                  where: str = 'bag'):
    """Return ``(law, trajectory, model, source, notes)`` for a bag's robot, as the controller.

    ``texts``: the bag's ``/robot_description`` texts, ``custom``: its ``custom_data``
    (:func:`adaptive_control.bag.robot.description_text`). The controller's parameters for
    that robot (:func:`adaptive_control.config.nodes.node_params` with the text as
    ``robot_description``, overlaid with ``params_file``), its model
    (:func:`~adaptive_control.config.robot.load_model`), the law and the trajectory built
    from them as the controller node builds them. A robot that cannot be rebuilt is a
    ValueError starting with ``where``.
    """
    try:
        text, source, notes = robot_mod.description_text(texts, custom)
    except ValueError as exc:
        raise ValueError(f'{where}: {exc}') from None
    values = {} if text is None else {'robot_description': text}
    try:
        p = node_params(values, 'adaptive_controller', params_file)
        model = robot_params.load_model(p)
        robot_params.check_model_params(p, model)
    except (ValueError, RuntimeError) as exc:
        raise ValueError(f'{where}: {source}: cannot build the robot model: {exc}') from None
    if text is None:
        source = f'the parameters ({robot_params.robot_source(p).describe()}), {source}'
    law = make_law(law_name, p, model)
    return law, Trajectory.from_params(p, model.n), model, source, notes


def rerun_law(bag, law_name: str, params_file=None, *, state_topic: str = STATE_TOPIC,
              torque_topic: str = TORQUE_TOPIC, internals_topic: str = INTERNALS_TOPIC,
              robot_topic: str = robot_mod.TOPIC, keep_series: bool = False) -> RerunResult:
    """Feed the bag's ``state_topic`` into law ``law_name`` and compare with ``torque_topic``.

    Parameters
    ----------
    bag : path
        Bag directory or ``.mcap`` file.
    law_name : str
        One of :data:`adaptive_control.laws.LAW_NAMES`.
    params_file : path, optional
        ROS 2 params file overlaid on the shipped defaults (``adaptive_controller`` section;
        see the module docstring).

    Raises
    ------
    ValueError
        Unknown law, bad parameters, no states in the bag, joints missing, torques with
        fewer entries than the robot has joints, a robot description that makes no model.
    """
    reader = BagReader(bag)
    texts = robot_mod.texts_of(msg for _, msg in reader.decoded_messages([robot_topic]))
    problems = list(reader.problems)
    custom = dict(reader.metadata.custom_data) if reader.metadata is not None else {}
    law, trajectory, model, source, notes = setup_for_bag(texts, custom, law_name, params_file,
                                                          str(bag))
    joint_names = list(model.joint_names)
    n_j = len(joint_names)
    states = []        # (stamp_ns, log_time, q, q_dot, effort)
    torques = []       # (log_time, tau)
    internal_stamps = []
    seen = set()
    index = None
    for m, msg in reader.decoded_messages([state_topic, torque_topic, internals_topic]):
        if m.topic == state_topic:
            ns = stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
            if ns in seen:
                continue
            seen.add(ns)
            if index is None:
                index = _index(msg.name, joint_names)
            pos = np.asarray(msg.position, float)
            vel = np.asarray(msg.velocity, float)
            eff = np.asarray(msg.effort, float) if len(msg.effort) else np.zeros(len(pos))
            states.append((ns, m.log_time, pos[index], vel[index], eff[index]))
        elif m.topic == torque_topic:
            dims = getattr(msg.layout, 'dim', None) or []
            if any(d.label == 'watchdog_safe_torque' for d in dims[1:]):
                continue      # published by the watchdog, answers no state
            if len(msg.data) < n_j:
                raise ValueError(f'{bag}: {torque_topic}: a torque with {len(msg.data)} '
                                 f'entries for the {n_j} joints of the robot {model.name} '
                                 f'({source}): {", ".join(joint_names)}')
            torques.append((m.log_time, np.asarray(msg.data, float)[:n_j]))
        else:
            labels = _labels(msg.layout)
            if 'stamp' in labels:   # t_k = seconds(ns_k) of the state it answered
                internal_stamps.append(int(round(msg.data[labels.index('stamp')] * 1e9)))
    if not states:
        raise ValueError(f'{bag}: no {state_topic} messages to re-run the law on')
    states.sort(key=lambda s: s[0])
    tau_by_stamp = {}
    prev = None
    for ns, _, q, q_dot, effort in states:
        if prev is None:
            law.reset(q, q_dot)
            dt = 0.0
        else:
            dt = seconds(ns - prev)
        t = seconds(ns)
        tau_by_stamp[ns] = np.asarray(law.update(t, q, q_dot, trajectory.evaluate(t), dt,
                                                 tau_applied=effort), float)
        prev = ns
    # pair each recorded torque with the stamp of the state it answered
    if internal_stamps and len(internal_stamps) == len(torques):
        pairing = 'internals stamp'
        pairs = [(s, tau) for s, (_, tau) in zip(internal_stamps, torques)]
    else:
        pairing = 'receive order'
        by_arrival = sorted((lt, ns) for ns, lt, *_ in states)
        pairs = []
        j = -1
        for lt, tau in torques:
            while j + 1 < len(by_arrival) and by_arrival[j + 1][0] <= lt:
                j += 1
            if j >= 0:
                pairs.append((by_arrival[j][1], tau))
    compared_ns, ours, theirs = [], [], []
    used = set()
    for ns, tau in pairs:
        if ns in tau_by_stamp and ns not in used:
            used.add(ns)
            compared_ns.append(ns)
            ours.append(tau_by_stamp[ns])
            theirs.append(tau)
    if ours:
        ours_a, theirs_a = np.vstack(ours), np.vstack(theirs)
        diff = np.abs(ours_a - theirs_a)
        max_abs, rms = diff.max(axis=0), np.sqrt((diff ** 2).mean(axis=0))
        worst = int(compared_ns[int(np.argmax(diff.max(axis=1)))])
        scale = np.abs(theirs_a).max(axis=0)
    else:
        ours_a = theirs_a = np.zeros((0, n_j))
        max_abs = rms = scale = np.full(n_j, np.nan)
        worst = None
    return RerunResult(
        law=law_name, robot=model.name, joint_names=tuple(joint_names), states=len(states),
        compared=len(ours), pairing=pairing,
        max_abs=max_abs, rms=rms, max_abs_recorded=scale, worst_stamp_ns=worst,
        unmatched_torques=len(torques) - len(ours), problems=problems + list(reader.problems),
        tau=ours_a if keep_series else None, tau_recorded=theirs_a if keep_series else None,
        stamps_ns=np.asarray(compared_ns) if keep_series else None, robot_source=source,
        notes=notes)


__all__ = ['RerunResult', 'rerun_law', 'setup_for_bag']
