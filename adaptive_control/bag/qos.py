"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``), without rclpy.

A profile is a plain dict in rosbag2's metadata version 9 form::

    {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
     'deadline': {'sec': 9223372036, 'nsec': 854775807}, 'lifespan': {...},
     'liveliness': 'automatic', 'liveliness_lease_duration': {...},
     'avoid_ros_namespace_conventions': False}

Policy names are those of ``rmw_qos_*_policy_to_str`` (``unknown`` for the UNKNOWN value);
durations are ``{sec, nsec}`` with RMW_DURATION_INFINITE = 9223372036 s 854775807 ns. In
``metadata.yaml`` (version 9) the profiles are a YAML sequence; in the MCAP channel metadata
``offered_qos_profiles`` they are that sequence dumped to a YAML string (rosbag2's
``serialize_rclcpp_qos_vector``). :func:`from_rclpy` / :func:`to_rclpy` convert to and from
``rclpy.qos.QoSProfile`` (rclpy imported lazily).
"""
from __future__ import annotations

from typing import Any, Iterable

import yaml

INFINITE_NS = 2 ** 63 - 1
INFINITE = {'sec': INFINITE_NS // 1_000_000_000, 'nsec': INFINITE_NS % 1_000_000_000}

HISTORY = ('system_default', 'keep_last', 'keep_all')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_topic', 'best_available')
_POLICIES = {'history': HISTORY, 'reliability': RELIABILITY, 'durability': DURABILITY,
             'liveliness': LIVELINESS}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
# rmw enum values of metadata versions <= 8 (integers) -> names
_LEGACY = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                   5: 'best_available'},
}


def duration(ns: int) -> dict:
    """Nanoseconds -> ``{sec, nsec}``."""
    ns = int(ns)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def duration_ns(d: dict) -> int:
    """``{sec, nsec}`` -> nanoseconds (saturating at RMW_DURATION_INFINITE)."""
    ns = int(d.get('sec', 0)) * 1_000_000_000 + int(d.get('nsec', 0))
    return min(ns, INFINITE_NS)


def profile(history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
            durability: str = 'volatile', liveliness: str = 'automatic',
            deadline_ns: int = INFINITE_NS, lifespan_ns: int = INFINITE_NS,
            liveliness_lease_ns: int = INFINITE_NS,
            avoid_ros_namespace_conventions: bool = False) -> dict:
    """Return a profile dict in rosbag2's field order."""
    return {
        'history': history, 'depth': int(depth), 'reliability': reliability,
        'durability': durability, 'deadline': duration(deadline_ns),
        'lifespan': duration(lifespan_ns), 'liveliness': liveliness,
        'liveliness_lease_duration': duration(liveliness_lease_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def normalize(p: dict) -> dict:
    """Return a profile from metadata of any version in version 9 form.

    The metadata's policies may be integers or strings.
    """
    out = profile()
    for key, names in _POLICIES.items():
        value = p.get(key, out[key])
        if isinstance(value, int) and not isinstance(value, bool):
            value = _LEGACY[key].get(value, 'unknown')
        out[key] = str(value)
    out['depth'] = int(p.get('depth', 0))
    for key in _DURATIONS:
        out[key] = duration(duration_ns(p.get(key) or INFINITE))
    out['avoid_ros_namespace_conventions'] = bool(p.get('avoid_ros_namespace_conventions',
                                                        False))
    return out


def dump(profiles: Iterable[dict]) -> str:
    """Return the MCAP channel metadata string: the profiles as a YAML sequence."""
    profiles = [normalize(p) for p in profiles]
    if not profiles:
        return ''
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False)


def load(text: Any) -> list[dict]:
    """Profiles from a channel metadata string or a metadata.yaml value (any version)."""
    if text in (None, ''):
        return []
    doc = yaml.safe_load(text) if isinstance(text, str) else text
    if not isinstance(doc, list):
        raise ValueError('offered_qos_profiles: expected a YAML sequence, got '
                         f'{type(doc).__name__}')
    return [normalize(p) for p in doc if isinstance(p, dict)]


# --- rclpy conversions ---------------------------------------------------------------------

def _policy_name(value) -> str:
    name = getattr(value, 'name', str(value)).lower()
    return 'manual_by_topic' if name == 'manual_by_node' else name


def from_rclpy(qos) -> dict:
    """``rclpy.qos.QoSProfile`` (e.g. a publisher's offered QoS) -> profile dict."""
    return profile(
        history=_policy_name(qos.history), depth=qos.depth,
        reliability=_policy_name(qos.reliability), durability=_policy_name(qos.durability),
        liveliness=_policy_name(qos.liveliness),
        deadline_ns=qos.deadline.nanoseconds, lifespan_ns=qos.lifespan.nanoseconds,
        liveliness_lease_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def to_rclpy(p: dict, min_depth: int = 100):
    """Return a publisher QoS offering what ``p`` recorded (history KEEP_LAST >= ``min_depth``).

    History does not affect compatibility, so it is always KEEP_LAST (rosbag2 does the same);
    unknown policies fall back to the ROS defaults (reliable, volatile, automatic).
    """
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)
    p = normalize(p)

    def pick(enum, name, default):
        try:
            return enum[name.upper()]
        except KeyError:
            return default

    kwargs = dict(
        history=HistoryPolicy.KEEP_LAST, depth=max(int(p['depth']), int(min_depth)),
        reliability=pick(ReliabilityPolicy, p['reliability'], ReliabilityPolicy.RELIABLE),
        durability=pick(DurabilityPolicy, p['durability'], DurabilityPolicy.VOLATILE),
        liveliness=pick(LivelinessPolicy, p['liveliness'], LivelinessPolicy.AUTOMATIC),
        avoid_ros_namespace_conventions=p['avoid_ros_namespace_conventions'])
    for key in _DURATIONS:
        ns = duration_ns(p[key])
        if ns < INFINITE_NS:
            kwargs[key] = Duration(nanoseconds=ns)
    for key, value in (('reliability', ReliabilityPolicy.UNKNOWN),
                       ('durability', DurabilityPolicy.UNKNOWN),
                       ('liveliness', LivelinessPolicy.UNKNOWN)):
        if kwargs[key] == value:
            kwargs[key] = {'reliability': ReliabilityPolicy.RELIABLE,
                           'durability': DurabilityPolicy.VOLATILE,
                           'liveliness': LivelinessPolicy.AUTOMATIC}[key]
    return QoSProfile(**kwargs)


def adapt_offer(profiles: list[dict]) -> dict | None:
    """One profile to replay a topic with, from the recorded offers (rosbag2's rule).

    All offers equal in reliability and durability -> that one; mixed -> ``None`` (the caller
    uses the defaults, as ``ros2 bag play`` does).
    """
    profiles = [normalize(p) for p in profiles]
    if not profiles:
        return None
    first = profiles[0]
    if all(p['reliability'] == first['reliability'] and p['durability'] == first['durability']
           for p in profiles[1:]):
        return first
    return None


__all__ = ['INFINITE', 'INFINITE_NS', 'adapt_offer', 'dump', 'duration', 'duration_ns',
           'from_rclpy', 'load', 'normalize', 'profile', 'to_rclpy']
