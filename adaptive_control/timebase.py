"""The time base of the nodes and the simulator: integer nanoseconds, as in ``header.stamp``.

Every node and the offline simulator convert with these functions only, so that a lock-step
run through ROS and an offline run see the very same sample times.
"""
from __future__ import annotations

NS_PER_S = 1_000_000_000


def period_ns(rate_hz: float) -> int:
    """Return the sampling period in integer nanoseconds."""
    if not rate_hz > 0.0:
        raise ValueError(f'rate must be > 0, got {rate_hz}')
    return int(round(NS_PER_S / rate_hz))


def seconds(ns: int) -> float:
    """Nanoseconds to seconds: the one conversion every node and the simulator use."""
    return ns * 1e-9


def stamp_ns(sec: int, nanosec: int) -> int:
    """``builtin_interfaces/Time`` fields to integer nanoseconds."""
    return int(sec) * NS_PER_S + int(nanosec)
