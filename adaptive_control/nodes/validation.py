"""Checks of incoming ``sensor_msgs/JointState`` samples before they reach a law (ROS-free).

The controller must never turn bad data into torque. :class:`JointStateValidator` maps a
sample's joints by name onto the configured order and rejects, with a reason naming the
problem, and a counter per kind of rejection (published in the diagnostics):

- ``names``      -- missing, duplicated or unknown joint names;
- ``length``     -- position/velocity/effort lengths that do not match ``name``;
- ``non_finite`` -- NaN or Inf in position, velocity or effort;
- ``limits``     -- absolute values beyond the configured :class:`InputLimits`;
- ``duplicate``  -- the stamp of the last accepted sample again;
- ``stamp_order``-- a stamp older than the last accepted sample.

It works on plain sequences (``msg.name``, ``msg.position``, ...) so it is tested without ROS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

REJECT_KINDS = ('names', 'length', 'non_finite', 'limits', 'duplicate', 'stamp_order')


class InvalidSample(ValueError):
    """A rejected sample; ``kind`` is one of :data:`REJECT_KINDS`."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class InputLimits:
    """Largest plausible absolute position (rad), velocity (rad/s) and effort (N m)."""

    position: float = math.inf
    velocity: float = math.inf
    effort: float = math.inf

    def __post_init__(self):
        for name in ('position', 'velocity', 'effort'):
            v = float(getattr(self, name))
            if not v > 0.0:  # also rejects NaN
                raise ValueError(f"parameter 'input_limits.{name}': must be > 0, got {v}")
            object.__setattr__(self, name, v)

    @classmethod
    def from_params(cls, p: dict) -> 'InputLimits':
        """From ``input_limits.position``, ``.velocity``, ``.effort`` (missing = unlimited)."""
        return cls(position=p.get('input_limits.position', math.inf),
                   velocity=p.get('input_limits.velocity', math.inf),
                   effort=p.get('input_limits.effort', math.inf))


@dataclass
class Sample:
    """An accepted sample in the configured joint order."""

    ns: int
    q: np.ndarray
    q_dot: np.ndarray
    effort: np.ndarray | None  # None when the message carried no effort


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

    def __post_init__(self):
        self.joint_names = tuple(self.joint_names)
        self._index = None
        self._index_key = None

    def reset(self) -> None:
        """Forget the last stamp (e.g. after a restart of the plant)."""
        self.last_ns = None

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
        unknown = [n for n in key if n not in self.joint_names]
        if unknown:
            raise InvalidSample('names', f'unknown joint(s) {unknown} (expected '
                                         f'{list(self.joint_names)})')
        index = [key.index(j) for j in self.joint_names]
        self._index_key, self._index = key, index
        return index

    def _check(self, names, position, velocity, effort, ns: int) -> Sample:
        n = len(names)
        if n == 0:
            raise InvalidSample('names', 'no joint names')
        if len(position) != n or len(velocity) != n or len(effort) not in (0, n):
            raise InvalidSample('length', f'{n} names but {len(position)} positions, '
                                          f'{len(velocity)} velocities, {len(effort)} efforts')
        index = self._order(names)
        # plain floats: for two joints this is several times faster than numpy calls
        q = [float(position[i]) for i in index]
        q_dot = [float(velocity[i]) for i in index]
        e = [float(effort[i]) for i in index] if len(effort) else None
        lim = self.limits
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
        if self.last_ns is not None:
            if ns == self.last_ns:
                raise InvalidSample('duplicate', f'duplicate stamp {ns} ns')
            if ns < self.last_ns:
                raise InvalidSample('stamp_order', f'stamp {ns} ns older than the last '
                                                   f'accepted {self.last_ns} ns')
        return Sample(ns=ns, q=np.array(q), q_dot=np.array(q_dot),
                      effort=None if e is None else np.array(e))

    def check(self, names, position, velocity, effort, ns: int) -> Sample:
        """Return the accepted :class:`Sample`, or raise :class:`InvalidSample` (counted)."""
        try:
            sample = self._check(names, position, velocity, effort, int(ns))
        except InvalidSample as exc:
            self.counts[exc.kind] += 1
            raise
        self.last_ns = sample.ns
        self.accepted += 1
        return sample
