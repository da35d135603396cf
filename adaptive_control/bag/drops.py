"""Counting lost messages from the data itself (ROS-free, works on raw CDR bytes).

The plant stamps sample ``k`` with ``k * period`` (simulated time, in both modes), so a
recorder that sees the ``header.stamp`` of a JointState stream jump by ``n`` periods has missed
``n - 1`` states. :class:`StampGaps` counts those, plus repeated and backwards stamps; the
period is learnt from the stream (median of the first steps) unless given. Samples before the
first one received (a subscription that matched late) are not counted as missing: the first
stamp is reported instead (the plant's first sample has stamp 0).
"""
from __future__ import annotations

import statistics
import struct

_LE = struct.Struct('<iI')
_BE = struct.Struct('>iI')


def header_stamp_ns(data: bytes) -> int | None:
    """``header.stamp`` (ns) of a CDR-serialized message whose first field is a std_msgs/Header.

    ``None`` if ``data`` is too short. CDR: 4-byte encapsulation header (byte 1 = 1: little
    endian), then ``int32 sec``, ``uint32 nanosec``.
    """
    if len(data) < 12:
        return None
    sec, nsec = (_LE if data[1] & 1 else _BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


class StampGaps:
    """Gaps, repeats and reversals in a stream of stamps.

    Parameters
    ----------
    period_ns : int, optional
        The nominal sampling period; learnt from the first ``learn`` steps if not given.
    learn : int
        Steps used to learn the period (their median).
    """

    def __init__(self, period_ns: int | None = None, learn: int = 50):
        self.period_ns = period_ns
        self._learn = int(learn)
        self._steps: list[int] = []
        self.last_ns: int | None = None
        self.first_ns: int | None = None
        self.count = 0
        self.missing = 0
        self.gaps = 0
        self.repeated = 0
        self.backwards = 0
        self.largest_gap_ns = 0

    def add(self, stamp_ns: int) -> None:
        """One more stamp, in arrival order."""
        self.count += 1
        if self.first_ns is None:
            self.first_ns = stamp_ns
        last, self.last_ns = self.last_ns, stamp_ns if self.last_ns is None else max(
            self.last_ns, stamp_ns)
        if last is None:
            return
        dt = stamp_ns - last
        if dt == 0:
            self.repeated += 1
            return
        if dt < 0:
            self.backwards += 1
            return
        if self.period_ns is None:
            self._steps.append(dt)
            if len(self._steps) >= self._learn:
                self.period_ns = int(statistics.median(self._steps))
                for step in self._steps:
                    self._step(step)
                self._steps = []
            return
        self._step(dt)

    def add_message(self, data: bytes) -> None:
        """One more serialized Header-first message."""
        stamp = header_stamp_ns(data)
        if stamp is not None:
            self.add(stamp)

    def _step(self, dt: int) -> None:
        if self.period_ns and dt > 1.5 * self.period_ns:
            self.gaps += 1
            self.missing += int(round(dt / self.period_ns)) - 1
            self.largest_gap_ns = max(self.largest_gap_ns, dt)

    def finish(self) -> None:
        """Account for the steps still held back while learning the period (short streams)."""
        if self._steps:
            self.period_ns = self.period_ns or int(statistics.median(self._steps))
            for step in self._steps:
                self._step(step)
            self._steps = []

    def as_dict(self) -> dict:
        self.finish()
        return {'count': self.count, 'first_ns': self.first_ns or 0, 'missing': self.missing,
                'gaps': self.gaps,
                'repeated': self.repeated, 'backwards': self.backwards,
                'period_ns': self.period_ns or 0, 'largest_gap_ns': self.largest_gap_ns}


__all__ = ['StampGaps', 'header_stamp_ns']
