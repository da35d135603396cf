"""Safety state machines of the controller (ROS-free): watchdog, divergence guard, limits.

The ``adaptive_controller`` node is a thin wrapper: it feeds these objects with monotonic
times (ns) and the law's outputs, and publishes what they decide.

:class:`Watchdog`
    ``WAITING`` (not armed) -> ``OK`` (armed) when two valid states arrive within the
    timeout of each other (a stream at the control rate); ``OK -> STALE`` when no valid state
    has been fed for the timeout; ``STALE -> WAITING`` on the next valid state
    (:meth:`Watchdog.feed` returns True: "resumed"), re-armed by the one after. Each trip
    records its reaction time (trip time minus the last feed), the quantity the tests
    measure.

:class:`DivergenceGuard`
    Checks every update of the law: a non-finite torque, ``theta_hat`` or law signal, or a
    runaway one (``max |theta_hat_i| > guard.theta_hat_max``, ``|s_i| > guard.s_max``,
    ``rho > guard.rho_max``), or an exception raised by the law, latches a :class:`Fault`
    naming the signal and its value. Only :meth:`DivergenceGuard.clear` (the node's
    ``~/reset`` service) unlatches it.

:class:`SafetyConfig`
    The validated ``watchdog.*``, ``guard.*``, ``safe_torque``, ``clip_torque`` parameters,
    with the cross-constraint ``|safe_torque_j| <= tau_max_j``.

:class:`RateLimiter`
    At most one message per key (e.g. per kind of rejected input) per period, with the
    number suppressed in between.

The defaults leave the paper-gains runs alone: with the paper's gains Yao-Tomizuka and Tomei
command up to ~1e4 N m at 1 kHz (SPEC 9, a result of the comparison): that torque is never a
fault; it is saturated to ``tau_max`` by the plant, and by the controller too with
``clip_torque: true``. Measured (10 s runs, saturated plant): ``|s_i| <= 1.6``,
``max |theta_hat_i| <= 38.5``, Arteaga-Tang's ``rho`` up to 3.6e4; a law restarted far from
the trajectory (the arm fell for 0.5-4.5 s with zero torque) has ``|s_i|`` up to ~200 and
``rho`` up to 3.2e9 (``lambda_min(P) = 0`` after a reset, eq. (9)) and recovers, while
Yao-Tomizuka restarted there diverges (``|s_i| > 1e4``, the arm spins). Defaults:
``guard.s_max`` 1e3, ``guard.theta_hat_max`` 1e4 (the bounds M_i are <= 385),
``guard.rho_max`` 1e13 (rho is algebraic in s, Y_a and P: beyond this only a numerical
runaway).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from ..config.safety import WATCHDOG_MODES, SafetyConfig  # noqa: F401 (the node's API)

WAITING, OK, STALE, FAULT = 'WAITING', 'OK', 'STALE', 'FAULT'


# --- watchdog ---------------------------------------------------------------------------------

class Watchdog:
    """Stale-input watchdog on a monotonic clock in ns (see the module docstring).

    Parameters
    ----------
    timeout_ns : int
        No feed for longer than this -> :meth:`overdue`.
    """

    def __init__(self, timeout_ns: int):
        self.timeout_ns = int(timeout_ns)
        self.state = WAITING
        self.last_feed_ns: int | None = None
        self.stale_since_ns: int | None = None
        self.trips = 0
        self.reactions_ns: list[int] = []   # trip time - last feed, per trip

    def feed(self, now_ns: int, arm_within_ns: int | None = None) -> bool:
        """Note that a valid state arrived; return True if it ends a STALE period.

        The watchdog *arms* (``WAITING -> OK``) when a valid state follows the previous one
        within ``arm_within_ns`` (default: the timeout): it supervises a stream that runs at
        the control rate. A source slower than that (a person or a test publishing states by
        hand) never arms it, and would otherwise trip it between every two states. After a
        trip the next state ends STALE (``WAITING``); one more within the limit re-arms.
        """
        now = int(now_ns)
        limit = self.timeout_ns if arm_within_ns is None else int(arm_within_ns)
        resumed = self.state == STALE
        if self.state == WAITING and self.last_feed_ns is not None and \
                now - self.last_feed_ns <= limit:
            self.state = OK
        elif self.state == STALE:
            self.state = WAITING
        self.last_feed_ns = now
        self.stale_since_ns = None
        return resumed

    def age_ns(self, now_ns: int) -> int | None:
        """Time since the last feed (None before the first)."""
        return None if self.last_feed_ns is None else int(now_ns) - self.last_feed_ns

    def overdue(self, now_ns: int, timeout_ns: int | None = None) -> bool:
        """Armed (``OK``) and not fed for more than ``timeout_ns`` (default: the own)."""
        limit = self.timeout_ns if timeout_ns is None else timeout_ns
        return self.state == OK and int(now_ns) - self.last_feed_ns > limit

    def trip(self, now_ns: int) -> int:
        """``OK -> STALE``; returns the reaction time (ns since the last feed)."""
        reaction = int(now_ns) - self.last_feed_ns
        self.state = STALE
        self.stale_since_ns = int(now_ns)
        self.trips += 1
        self.reactions_ns.append(reaction)
        if len(self.reactions_ns) > 10_000:
            del self.reactions_ns[:5_000]
        return reaction

    def disarm(self) -> None:
        """Back to ``WAITING`` (not armed until the next feed)."""
        self.state = WAITING
        self.stale_since_ns = None


# --- divergence guard -------------------------------------------------------------------------

@dataclass(frozen=True)
class Fault:
    """A latched fault: which signal, its value, why, at which sample time."""

    signal: str
    value: float | str  # the exception text for a fault raised by the law
    reason: str
    t: float

    def describe(self) -> str:
        value = self.value if isinstance(self.value, str) else f'{self.value:.6g}'
        return f'{self.signal} = {value} ({self.reason}) at t = {self.t:.6f} s'


@dataclass
class DivergenceGuard:
    """Latches a :class:`Fault` on a non-finite or runaway internal state of the law.

    Parameters
    ----------
    theta_hat_max, s_max, rho_max : float
        Limits on ``max |theta_hat_i|``, ``|s_i|`` (signals named ``s_*``) and ``|rho|``
        (signal ``rho``, Arteaga-Tang).
    """

    theta_hat_max: float
    s_max: float
    rho_max: float
    fault: Fault | None = None
    faults: int = 0
    _index_key: tuple = field(default=(), repr=False)
    _s_index: tuple = field(default=(), repr=False)
    _rho_index: int | None = field(default=None, repr=False)

    @classmethod
    def from_config(cls, cfg: SafetyConfig) -> 'DivergenceGuard':
        """Return a guard with the limits of ``cfg``."""
        return cls(cfg.theta_hat_max, cfg.s_max, cfg.rho_max)

    @property
    def latched(self) -> bool:
        return self.fault is not None

    def set_limits(self, theta_hat_max: float, s_max: float, rho_max: float) -> None:
        self.theta_hat_max, self.s_max, self.rho_max = theta_hat_max, s_max, rho_max

    def _indices(self, names: Sequence[str]):
        key = tuple(names)
        if key != self._index_key:
            self._index_key = key
            self._s_index = tuple(i for i, n in enumerate(key) if n.startswith('s_'))
            self._rho_index = key.index('rho') if 'rho' in key else None
        return self._s_index, self._rho_index

    def find(self, tau: Sequence[float], theta_hat: Sequence[float], names: Sequence[str],
             signals: Sequence[float], t: float) -> Fault | None:
        """Return the first problem in one update, or None (does not latch)."""
        # fast path: a sum of finite numbers is finite (an overflow to inf is caught below)
        if not (math.isfinite(sum(tau)) and math.isfinite(sum(theta_hat))
                and math.isfinite(sum(signals))):
            for label, values, labels in (('tau', tau, None), ('theta_hat', theta_hat, None),
                                          ('signal', signals, names)):
                for i, v in enumerate(values):
                    if not math.isfinite(v):
                        name = labels[i] if labels else f'{label}_{i + 1}'
                        return Fault(name, float(v), 'non-finite', t)
        th_max = max(max(theta_hat), -min(theta_hat)) if len(theta_hat) else 0.0
        if th_max > self.theta_hat_max:
            i = max(range(len(theta_hat)), key=lambda k: abs(theta_hat[k]))
            return Fault(f'theta_hat_{i + 1}', float(theta_hat[i]),
                         f'beyond guard.theta_hat_max = {self.theta_hat_max:g}', t)
        s_index, rho_index = self._indices(names)
        for i in s_index:
            if abs(signals[i]) > self.s_max:
                return Fault(names[i], float(signals[i]),
                             f'beyond guard.s_max = {self.s_max:g}', t)
        if rho_index is not None and abs(signals[rho_index]) > self.rho_max:
            return Fault('rho', float(signals[rho_index]),
                         f'beyond guard.rho_max = {self.rho_max:g}', t)
        return None

    def check(self, tau, theta_hat, names, signals, t: float) -> Fault | None:
        """:meth:`find`, latching the fault found (returns it; None if the update is fine)."""
        fault = self.find(tau, theta_hat, names, signals, t)
        if fault is not None:
            self.latch(fault)
        return fault

    def latch_exception(self, exc: BaseException, t: float) -> Fault:
        """Latch a fault for an exception raised by the law."""
        fault = Fault('exception', f'{type(exc).__name__}: {exc}', 'raised by the law', t)
        self.latch(fault)
        return fault

    def latch(self, fault: Fault) -> None:
        if self.fault is None:
            self.fault = fault
            self.faults += 1

    def clear(self) -> Fault | None:
        """Unlatch; returns the fault that was latched (None if there was none)."""
        fault, self.fault = self.fault, None
        return fault

    def restart_theta_hat(self, theta_hat: Sequence[float]) -> list[float] | None:
        """Return the estimate a restarted law keeps.

        ``theta_hat`` if finite and within ``theta_hat_max``, else None (meaning: start from
        ``theta_hat0``).
        """
        values = [float(v) for v in theta_hat]
        if all(math.isfinite(v) and abs(v) <= self.theta_hat_max for v in values):
            return values
        return None


# --- torque limits ----------------------------------------------------------------------------

def clip_torque(tau: Sequence[float], tau_max: Sequence[float]) -> tuple[list[float], bool]:
    """``tau`` limited to ``[-tau_max, tau_max]`` per joint; second item: whether it clipped."""
    out, clipped = [], False
    for v, lim in zip(tau, tau_max):
        if v > lim:
            v, clipped = lim, True
        elif v < -lim:
            v, clipped = -lim, True
        out.append(float(v))
    return out, clipped


# --- rate-limited reporting -------------------------------------------------------------------

class RateLimiter:
    """At most one report per key per ``period_ns``; counts what it suppressed.

    ``allow(key, now_ns)`` returns ``None`` (suppress) or the number of reports suppressed
    for that key since the last allowed one.
    """

    def __init__(self, period_ns: int):
        self.period_ns = int(period_ns)
        self._last: dict = {}
        self._suppressed: dict = {}

    def allow(self, key, now_ns: int) -> int | None:
        last = self._last.get(key)
        if last is not None and int(now_ns) - last < self.period_ns:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        self._last[key] = int(now_ns)
        return self._suppressed.pop(key, 0)
