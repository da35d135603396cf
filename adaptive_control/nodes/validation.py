"""Checks of incoming ``sensor_msgs/JointState`` samples before they reach a law (ROS-free).

The controller must never turn bad data into torque. :class:`JointStateValidator` maps a
sample's joints by name onto the configured order and rejects, with a reason naming the
problem, and a counter per kind of rejection (published in the diagnostics):

- ``names``      -- missing or duplicated joint names;
- ``length``     -- position/velocity/effort lengths that do not match ``name``;
- ``non_finite`` -- NaN or Inf in position, velocity or effort;
- ``limits``     -- absolute values beyond the configured :class:`InputLimits`, and stamps
  out of range (negative, or ``nanosec >= 1e9``: the trajectory is not defined before t = 0);
- ``duplicate``  -- the stamp of the last accepted sample again;
- ``stamp_order``-- a stamp older than the last accepted sample, or one that jumps ahead by
  more than ``input_limits.max_stamp_gap`` (a single bad stamp must not make every later
  good sample look old, nor be integrated over by the law).

The stamp checks compare with the last accepted sample of the current *stream*. A source
that was restarted (its stamps begin again at 0) or whose clock jumped would be rejected
forever; so while the controller's watchdog is not armed or has tripped it passes
``allow_restart=True``: an out-of-order stamp is still rejected, but remembered, and if the
next sample continues it (a later stamp, at most ``max_stamp_gap`` ahead) a new stream starts
there (``Sample.restarted``). Two consistent samples are needed, so a single replayed or
bogus stamp never restarts anything. In lock-step, where a restarted plant publishes its
sample 0 and waits for the answer, the controller passes ``restart_immediately=True`` once
its watchdog has tripped: the first valid sample starts the new stream.

Joints the controller does not control (a ``joint_state_broadcaster`` names every joint of
the robot: fingers, other arms) are not an error: their values are ignored (not checked) and
the samples that carried them are counted (``with_extra_joints``, the names in
``extra_joints``). The names may come in any order.

It works on plain sequences (``msg.name``, ``msg.position``, ...) so it is tested without ROS.
"""
from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..config.safety import InputLimits

_array = array
_np_array = np.array
_isfinite = math.isfinite


def _in_bounds(vals, bound: float) -> bool:
    """Whether the numbers ``vals`` (not empty) are all finite and within ``[-bound, bound]``.

    The fast check: a finite sum has finite terms, and finite terms within the bounds have
    their min and max there. False does not mean a problem: a sum of finite numbers may
    overflow to inf; the element-by-element checks decide then.
    """
    return _isfinite(sum(vals)) and -bound <= min(vals) and max(vals) <= bound


REJECT_KINDS = ('names', 'length', 'non_finite', 'limits', 'duplicate', 'stamp_order')


class InvalidSample(ValueError):
    """A rejected sample; ``kind`` is one of :data:`REJECT_KINDS`."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


@dataclass
class Sample:
    """An accepted sample in the configured joint order."""

    ns: int
    q: np.ndarray
    q_dot: np.ndarray
    effort: np.ndarray | None  # None when the message carried no effort
    restarted: bool = False    # the first sample of a new stream (see the module docstring)


@dataclass
class JointStateValidator:
    """Validates samples in arrival order and counts rejections per kind.

    Parameters
    ----------
    joint_names : sequence of str
        The controller's joints, in the order the law expects.
    limits : InputLimits
        Plausibility limits.
    """

    joint_names: Sequence[str]
    limits: InputLimits = field(default_factory=InputLimits)
    last_ns: int | None = None
    counts: dict = field(default_factory=lambda: dict.fromkeys(REJECT_KINDS, 0))
    accepted: int = 0
    #: accepted samples that named joints besides ours (ignored)
    with_extra_joints: int = 0
    #: the names of those joints, in order of first appearance
    extra_joints: list = field(default_factory=list)

    def __post_init__(self):
        self.joint_names = tuple(self.joint_names)
        self._index = None
        self._index_key = None
        self._extra = []           # the joints besides ours in the names of _index_key
        self._identity = False     # the message's order is the configured one
        self._candidate_ns = None  # an out-of-order stamp that may start a new stream

    def reset(self) -> None:
        """Forget the last stamp (e.g. after a restart of the plant)."""
        self.last_ns = None
        self._candidate_ns = None

    @property
    def rejected(self) -> int:
        return sum(self.counts.values())

    def _order(self, names: Sequence[str]) -> list[int]:
        key = tuple(names)
        if key == self._index_key:
            return self._index
        if len(set(key)) != len(key):
            raise InvalidSample('names', f'duplicated joint names {list(key)}')
        missing = [j for j in self.joint_names if j not in key]
        if missing:
            raise InvalidSample('names', f'missing joint(s) {missing} in {list(key)} '
                                         f'(expected {list(self.joint_names)})')
        self._extra = [n for n in key if n not in self.joint_names]
        index = [key.index(j) for j in self.joint_names]
        self._index_key, self._index = key, index
        self._identity = index == list(range(len(index)))
        return index

    def _check(self, names, position, velocity, effort, ns: int, nanosec: int | None,
               allow_restart: bool, extra_gap_ns: int, immediately: bool) -> Sample:
        n = len(names)
        if n == 0:
            raise InvalidSample('names', 'no joint names')
        if len(position) != n or len(velocity) != n or len(effort) not in (0, n):
            raise InvalidSample('length', f'{n} names but {len(position)} positions, '
                                          f'{len(velocity)} velocities, {len(effort)} efforts')
        index = self._order(names)
        lim = self.limits
        if self._identity and position.__class__ is _array and velocity.__class__ is _array \
                and effort.__class__ is _array and position.typecode == velocity.typecode \
                == effort.typecode == 'd':
            # the ROS message's own order and type (float64[] fields are array('d')): checked
            # on those arrays, copied once into the sample's (the numbers are the same floats)
            if not (_in_bounds(position, lim.position) and _in_bounds(velocity, lim.velocity)
                    and (not len(effort) or _in_bounds(effort, lim.effort))):
                self._limit_problem(position.tolist(), velocity.tolist(),
                                    effort.tolist() if len(effort) else None, lim)
            q, q_dot = _np_array(position), _np_array(velocity)
            e = _np_array(effort) if len(effort) else None
        else:
            # plain floats: for two joints this is several times faster than numpy calls
            if self._identity:
                q = list(map(float, position))
                q_dot = list(map(float, velocity))
                e = list(map(float, effort)) if len(effort) else None
            else:
                q = [float(position[i]) for i in index]
                q_dot = [float(velocity[i]) for i in index]
                e = [float(effort[i]) for i in index] if len(effort) else None
            if not (_in_bounds(q, lim.position) and _in_bounds(q_dot, lim.velocity)
                    and (e is None or _in_bounds(e, lim.effort))):
                self._limit_problem(q, q_dot, e, lim)
            q, q_dot = _np_array(q), _np_array(q_dot)
            e = None if e is None else _np_array(e)
        if ns < 0 or (nanosec is not None and not 0 <= nanosec < 1_000_000_000):
            raise InvalidSample('limits', f'stamp {ns} ns (nanosec {nanosec}) out of range: '
                                          'stamps are >= 0 with nanosec < 1e9')
        restarted = False
        if self.last_ns is not None:
            if ns == self.last_ns:
                raise InvalidSample('duplicate', f'duplicate stamp {ns} ns')
            gap_ns = self.limits.max_gap_ns
            if gap_ns is not None:
                gap_ns += max(0, int(extra_gap_ns))
            problem = None
            if ns < self.last_ns:
                problem = f'stamp {ns} ns older than the last accepted {self.last_ns} ns'
            elif gap_ns is not None and ns - self.last_ns > gap_ns:
                problem = (f'stamp {ns} ns jumps ahead of the last accepted {self.last_ns} ns '
                           f'by {(ns - self.last_ns) * 1e-9:.6g} s, more than '
                           f'input_limits.max_stamp_gap = {self.limits.max_stamp_gap:g} s'
                           + (f' (+ {extra_gap_ns * 1e-9:g} s of states skipped)'
                              if extra_gap_ns else ''))
            if problem is not None:
                cand = self._candidate_ns
                if allow_restart and (immediately or cand is not None and cand < ns and (
                        gap_ns is None or ns - cand <= gap_ns)):
                    restarted = True   # two consistent samples: a new stream starts here
                else:
                    self._candidate_ns = ns if allow_restart else None
                    raise InvalidSample('stamp_order', problem)
        return Sample(ns, q, q_dot, e, restarted)

    @staticmethod
    def _limit_problem(q, q_dot, e, lim: InputLimits) -> None:
        """Raise the :class:`InvalidSample` of the first group not finite or beyond its bound.

        Called when a fast check (:func:`_in_bounds`) failed; the groups in order position,
        velocity, effort, each first for non-finite values, then for the bound. Returns
        without raising only when nothing is wrong (a finite sum that overflowed).
        """
        for label, vals, bound in (('position', q, lim.position),
                                   ('velocity', q_dot, lim.velocity),
                                   ('effort', e, lim.effort)):
            if vals is None:
                continue
            for v in vals:
                if not math.isfinite(v):
                    raise InvalidSample('non_finite', f'non-finite {label} {vals}')
            for v in vals:
                if abs(v) > bound:
                    raise InvalidSample('limits', f'{label} {vals} beyond the limit {bound:g} '
                                                  f'(input_limits.{label})')

    def check(self, names, position, velocity, effort, ns: int, nanosec: int | None = None,
              allow_restart: bool = False, extra_gap_ns: int = 0,
              restart_immediately: bool = False) -> Sample:
        """Return the accepted :class:`Sample`, or raise :class:`InvalidSample` (counted).

        ``nanosec``: the stamp's ``nanosec`` field (range-checked when given);
        ``allow_restart``: an out-of-order stamp continued by the next sample starts a new
        stream (see the module docstring); ``extra_gap_ns``: allowance added to
        ``max_stamp_gap`` (the states the caller skipped on purpose);
        ``restart_immediately``: with ``allow_restart``, the first out-of-order sample
        already starts the new stream.
        """
        try:
            sample = self._check(names, position, velocity, effort, int(ns), nanosec,
                                 allow_restart, extra_gap_ns, restart_immediately)
        except InvalidSample as exc:
            self.counts[exc.kind] += 1
            raise
        self.last_ns = sample.ns
        self._candidate_ns = None
        self.accepted += 1
        if self._extra:
            self.with_extra_joints += 1
            self.extra_joints.extend(n for n in self._extra if n not in self.extra_joints)
        return sample
