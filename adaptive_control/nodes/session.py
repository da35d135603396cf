"""The controller's per-sample session logic, free of ROS.

The ``pid`` of control_toolbox's ``pid`` / ``pid_ros`` split; the node in
:mod:`adaptive_control.nodes.controller` is the ``pid_ros``: topics, parameters, timers,
diagnostics.

A :class:`ControlSession` is fed validated samples (:meth:`ControlSession.check` runs the
:class:`~adaptive_control.nodes.validation.JointStateValidator` with the flags the watchdog
state implies) and the wall time of their arrival (monotonic ns); :meth:`ControlSession.step`
returns an :class:`Answer`: the torque to publish, the law's demand, ``theta_hat``, the law's
signals, ``t``, ``dt``, the reference, and whether the safety state changed. Per accepted
sample ``k`` (stamp ``ns_k``; the state's stamp, never the wall time)::

    t_k = seconds(ns_k - ns_a)                      # ns_a: the stamp at activation
    ref = reference.evaluate(t_k)                   # the controller owns the reference
    first sample or law swap:  law.reset(q, q_dot[, theta_hat=old.theta_hat]);  dt = 0
    otherwise:                 dt = seconds(ns_k - ns_{k-1})
    tau = law.update(t_k, q, q_dot, ref, dt, tau_applied)

exactly the protocol of :func:`adaptive_control.simulate.simulate` (whose plant starts at
stamp 0, so that ``t_k = seconds(ns_k)`` there). ``tau_applied`` is the effort of this
JointState, or (``applied_torque: commanded``, or a JointState without efforts) the torque
this session last published, clipped at ``tau_max`` (zero before the first one).

*Activation*: the first accepted state of the session, and the first state of a new stream
(stamps began again, ``Sample.restarted``), activate the session: its stamp ``ns_a`` is the
time origin (integer nanoseconds, so any epoch works: ROS time ~1.7e9 s, ``/clock``, 0) and
its posture ``q_a`` is measured. :meth:`ControlSession.activate` makes the next accepted
state an activation again (the lifecycle's activate). A resume after a watchdog trip and
``~/reset`` of a FAULT keep the time origin. The reference at activation
(:func:`activation_reference`, ``reference`` and ``trajectory.start``):

- ``builtin``, ``trajectory.start: reference``: the built-in trajectory as configured,
  ``q_d(0) = trajectory.q0`` (the paper's run);
- ``builtin``, ``trajectory.start: measured``: the same trajectory with ``q0 := q_a``, i.e.
  ``q_d(t) = q_a + (k1 + k2 sin(w t)) (1 - exp(-k_e t^3))`` (SPEC 3 about the measured
  posture), so that ``q_d(0) = q_a`` and the motion is the configured one, shifted;
- ``hold``: :class:`Hold` ``q_a`` (``q_d = q_a``, ``q_d_dot = q_d_ddot = 0``);
- ``trajectory``: :class:`Hold` ``q_a`` until a goal replaces :attr:`ControlSession.trajectory`
  (the node's trajectory goals); a new activation holds again.

Around it:

- *Resume*: the first valid state after a watchdog trip ends it. If its stamp is exactly one
  period after the last answered one, nothing was lost (both sides stalled) and the law goes
  on with that dt; otherwise, and for the first sample of a new stream (stamps began again,
  ``Sample.restarted``), the law is re-initialised there: ``law.reset(q, q_dot, theta_hat)``
  with the current estimate kept (if finite and within ``guard.theta_hat_max``, else
  ``theta_hat0``), ``dt = 0``. The same restart happens when, with the watchdog quiet, more
  than ``input_limits.max_stamp_gap`` of stamps lie between two answered states.
- *Law swap*: a pending law (:meth:`ControlSession.swap_law`) replaces the current one at the
  next sample, reset there with the old ``theta_hat``.
- *Divergence guard*: a non-finite or runaway update, or an exception of the law, latches a
  FAULT: every state is then answered with ``safe_torque``, the law is frozen;
  :meth:`ControlSession.reset_fault` clears it and the law restarts at the next state.
- *Torque limit*: with ``clip_torque`` the published torque is clipped to ``tau_max``.
- *Watchdog*: :meth:`ControlSession.check_watchdog` (called by the node's loop) trips it and
  says whether to publish the safe torque (see the node's docstring for the modes). In
  lock-step, states that stop because no node publishes them any more (the plant removes its
  state publisher when its run is over) are the end of the run: an ``info`` message, the
  watchdog disarmed (``WAITING``), no trip (``streams_ended`` counts them).

What the node should log comes out of :meth:`ControlSession.take_messages` as ``(level,
text)`` pairs, rate-limited per kind (at most one per second, with the number suppressed in
between): rejected inputs, watchdog trips, resumes, law restarts. Every event is also counted
(the counters below), and the counts are in the node's diagnostics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np

from ..config.controller import APPLIED_TORQUE_MODES, REFERENCE_MODES, START_MODES
from ..timebase import seconds
from ..trajectory import Reference, Trajectory
from .safety import (FAULT, OK, STALE, DivergenceGuard, Fault, RateLimiter, SafetyConfig,
                     Watchdog, clip_torque)
from .validation import InputLimits, InvalidSample, JointStateValidator, Sample

#: period of the rate-limited messages (per kind of rejected input, watchdog, resume, restart)
MESSAGE_PERIOD_NS = 1_000_000_000

_F64 = np.dtype(np.float64)


class Hold:
    """A constant reference: ``q_d = q``, ``q_d_dot = q_d_ddot = 0`` at every ``t``.

    Parameters
    ----------
    q : (n,) array_like
        The posture held (rad).
    """

    def __init__(self, q):
        q = np.array(q, dtype=float)
        q.setflags(write=False)
        zero = np.zeros_like(q)
        zero.setflags(write=False)
        self.q = q
        self._ref = Reference(q, zero, zero)

    def evaluate(self, t: float) -> Reference:
        """Return the held posture (the same arrays at every call; they are read-only)."""
        return self._ref


def activation_reference(mode: str, start: str, trajectory: Trajectory, q_a):
    """Return the reference a session follows from its activation (see the module docstring).

    Parameters
    ----------
    mode : {'builtin', 'hold', 'trajectory'}
        The ``reference`` parameter.
    start : {'reference', 'measured'}
        ``trajectory.start`` (``builtin`` only).
    trajectory : Trajectory
        The configured built-in trajectory (SPEC 3).
    q_a : (n,) array_like
        The posture measured at activation.
    """
    if mode == 'builtin':
        if start == 'measured':
            return replace(trajectory, q0=tuple(float(v) for v in q_a))
        return trajectory
    return Hold(q_a)


@dataclass
class Answer:
    """What one accepted sample gives (see :meth:`ControlSession.step`)."""

    tau: list            #: the torque to publish (the law's, clipped, or the safe torque)
    tau_cmd: list        #: the law's demand (NaN while a FAULT is latched)
    theta_hat: list
    signals: list        #: the law's internal signals (``law.signal_names``)
    t: float             #: the law's time: seconds(stamp - stamp at activation)
    dt: float
    ref: object          #: the reference (``Trajectory.evaluate(t)``)
    period_in: int | None  #: wall time since the previous accepted sample (ns)
    safety_changed: bool   #: resumed, new stream or FAULT: publish the safety status now
    law_swapped: bool      #: a new law: its signal names may differ
    stamp: float = 0.0     #: seconds(stamp), the state's own stamp


@dataclass
class WatchdogAction:
    """What :meth:`ControlSession.check_watchdog` asks of the node."""

    publish_safe: bool = False   #: publish the safe torque, unasked (marked)
    safety_changed: bool = False  #: publish the safety status now


class ControlSession:
    """One controller session: law, reference, validator, watchdog, guard (ROS-free).

    Parameters
    ----------
    law : AdaptiveLaw
        The law in force (reset at the first sample).
    trajectory : Trajectory
        The built-in trajectory (SPEC 3).
    period_ns : int
        The control period (``period_ns(rate)``).
    joint_names : sequence of str
        The joints, in the law's order.
    limits : InputLimits
        Plausibility limits of the inputs.
    safety : SafetyConfig
        Watchdog, guard, safe torque, clipping.
    reset_name : str
        How the messages name the reset service.
    reference : {'builtin', 'hold', 'trajectory'}
        What the law follows from activation (module docstring).
    start : {'reference', 'measured'}
        Where the built-in trajectory starts (module docstring).
    applied_torque : {'effort', 'commanded'}
        The law's ``tau_applied``: the state's effort, or the torque last published.

    Attributes
    ----------
    trajectory : object with ``evaluate(t) -> Reference``
        The reference followed now (set at activation; a trajectory goal replaces it).
    """

    def __init__(self, law, trajectory, period_ns: int, joint_names: Sequence[str],
                 limits: InputLimits, safety: SafetyConfig, reset_name: str = '~/reset',
                 reference: str = 'builtin', start: str = 'reference',
                 applied_torque: str = 'effort'):
        if reference not in REFERENCE_MODES:
            raise ValueError(f"parameter 'reference': one of {list(REFERENCE_MODES)}, got "
                             f'{reference!r}')
        if start not in START_MODES:
            raise ValueError(f"parameter 'trajectory.start': one of {list(START_MODES)}, got "
                             f'{start!r}')
        self.law = law
        self.builtin = trajectory
        self.trajectory = trajectory
        self.reference_mode = reference
        self.start = start
        self.applied_torque = applied_torque
        self.activation_ns: int | None = None  # stamp at activation; None: the next state
        self.activation_q = None               # posture at activation
        self.activations = 0
        self.period_ns = int(period_ns)
        self.validator = JointStateValidator(joint_names, limits)
        self.safety = safety
        self.watchdog = Watchdog(int(round(safety.timeout * 1e9)))
        self.guard = DivergenceGuard.from_config(safety)
        self.lockstep = safety.mode == 'lockstep'
        self.reset_name = reset_name
        self.pending_law = None
        self._limiter = RateLimiter(MESSAGE_PERIOD_NS)
        self._messages: list[tuple[str, str]] = []
        self._needs_reset = True          # the first sample resets the law
        self._restart_pending = False     # reset_fault(): restart the law at the next state
        self._last_ns: int | None = None  # stamp of the last answered state
        self._last_arrival_ns: int | None = None
        self._last_tau: tuple | None = None
        self.last_t = 0.0
        self.last_safe_ns = 0
        # counters (the node's diagnostics and run summary)
        self.states_lost = 0              # stamps missing beyond the states skipped on purpose
        self.swaps = 0
        self.non_finite_torques = 0
        self.stream_restarts = 0          # law re-initialised after a gap
        self.safe_torques = 0             # safe torques published (watchdog and FAULT)
        self.torques_clipped = 0
        self.resets = 0
        self.repeated_answers = 0         # duplicate states answered again (lock-step retry)
        self.watchdog_torques = 0         # safe torques published by the watchdog
        self.streams_ended = 0            # lock-step: the state source left the graph
        self.stream_ended = False         # ... and no state has come since
        self.callback_errors = 0

    # --- configuration ------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.validator.joint_names)

    def swap_law(self, law) -> None:
        """``law`` takes over at the next sample, reset there with the current estimate."""
        self.pending_law = law

    def set_trajectory(self, trajectory: Trajectory) -> None:
        """Take new built-in trajectory parameters (followed at once in ``builtin`` mode).

        With ``trajectory.start: measured`` the new trajectory starts from the posture
        measured at the activation, as the old one did.
        """
        self.builtin = trajectory
        if self.reference_mode == 'builtin':
            self.trajectory = (trajectory if self.activation_q is None else
                               activation_reference('builtin', self.start, trajectory,
                                                    self.activation_q))

    def set_applied_torque(self, mode: str) -> None:
        if mode not in APPLIED_TORQUE_MODES:
            raise ValueError(f"parameter 'applied_torque': one of {list(APPLIED_TORQUE_MODES)}"
                             f', got {mode!r}')
        self.applied_torque = mode

    def activate(self) -> None:
        """Make the next accepted state the activation (time origin, posture, reference).

        As at the first state: the law is reset there (``theta_hat0``), the stream of stamps
        begins anew there (whatever came before is no reference for its stamp) and the
        watchdog arms again from it (the lifecycle's activate).
        """
        self.activation_ns = None
        self._needs_reset = True
        self._last_ns = None
        self._last_arrival_ns = None
        self.validator.reset()
        self.watchdog.disarm()

    def _activate_at(self, ns: int, q) -> None:
        self.activation_ns = int(ns)
        self.activation_q = np.array(q, dtype=float)
        self.activations += 1
        self.trajectory = activation_reference(self.reference_mode, self.start, self.builtin,
                                               self.activation_q)

    def configure_gains(self, p: dict, make: Callable[[], object]) -> None:
        """Apply new gains: ``law.configure(p)``, or a pending law rebuilt with ``make()``."""
        if self.pending_law is not None:
            self.pending_law = make()
        else:
            self.law.configure(p)

    def set_joint_names(self, joint_names: Sequence[str]) -> None:
        """Apply new joint names (stream and counts are kept)."""
        v = self.validator
        self.validator = JointStateValidator(joint_names, v.limits, last_ns=v.last_ns,
                                             counts=v.counts, accepted=v.accepted,
                                             with_extra_joints=v.with_extra_joints,
                                             extra_joints=v.extra_joints)

    def set_limits(self, limits: InputLimits) -> None:
        self.validator.limits = limits

    def set_safety(self, safety: SafetyConfig) -> None:
        self.safety = safety
        self.watchdog.timeout_ns = int(round(safety.timeout * 1e9))
        self.guard.set_limits(safety.theta_hat_max, safety.s_max, safety.rho_max)
        if safety.mode != 'auto':
            self.lockstep = safety.mode == 'lockstep'

    # --- messages -----------------------------------------------------------------------
    def _report(self, level: str, key, text: str, now_ns: int, what: str) -> None:
        """Queue ``text`` unless one of ``key`` went out less than a second ago."""
        suppressed = self._limiter.allow(key, now_ns)
        if suppressed is None:
            return
        if suppressed:
            text += f' ({suppressed} more {what} since the last such message)'
        self._messages.append((level, text))

    @property
    def has_messages(self) -> bool:
        """Messages are queued (:meth:`take_messages`)."""
        return bool(self._messages)

    def take_messages(self) -> list[tuple[str, str]]:
        """Return the queued ``(level, text)`` messages (levels ``info``, ``warn``, ``error``)."""
        out, self._messages = self._messages, []
        return out

    # --- input --------------------------------------------------------------------------
    def watchdog_limit_ns(self) -> int:
        """Return the watchdog timeout in force: lock-step or real time."""
        if self.lockstep:
            return int(round(self.safety.lockstep_timeout * 1e9))
        return self.watchdog.timeout_ns

    def check(self, names, position, velocity, effort, ns: int, nanosec: int | None = None,
              skipped: int = 0) -> Sample:
        """Validate one JointState; raises :class:`InvalidSample`.

        ``skipped``: states the node skipped before it, their stamps are allowed in the gap.
        """
        state = self.watchdog.state
        # positional: allow_restart, extra_gap_ns, restart_immediately
        return self.validator.check(names, position, velocity, effort, ns, nanosec,
                                    state != OK, skipped * self.period_ns,
                                    self.lockstep and state == STALE)

    def rejected(self, exc: InvalidSample, now_ns: int) -> list | None:
        """Handle a sample :meth:`check` rejected.

        Returns the torque to publish again for a repeated state (lock-step retry), else None
        (a rate-limited warning is queued).
        """
        if exc.kind == 'duplicate' and self._last_tau is not None:
            self.repeated_answers += 1
            self.watchdog.feed(now_ns, self.watchdog_limit_ns())
            return list(self._last_tau)
        self._report('warn', ('input', exc.kind), f'rejected joint state ({exc.kind}): {exc}',
                     now_ns, f'{exc.kind} rejections')
        return None

    # --- one sample ---------------------------------------------------------------------
    def _restart_law(self, q, q_dot, why: str, kind: str, now_ns: int) -> None:
        """Re-initialise the law at this state, keeping a usable estimate."""
        keep = self.guard.restart_theta_hat(self.law.theta_hat)
        self.law.reset(q, q_dot, theta_hat=keep)
        self.stream_restarts += 1
        self._report('info', ('restart', kind),
                     f'law {self.law.name} restarted at the current state ({why}); '
                     + ('theta_hat kept' if keep is not None else
                        'theta_hat := theta_hat0 (the estimate was unusable)'),
                     now_ns, 'restarts')

    def step(self, sample: Sample, now_ns: int, skipped: int = 0,
             clock_published: Callable[[], bool] | None = None) -> Answer:
        """Answer one validated sample that arrived at wall time ``now_ns``.

        ``skipped``: states the node skipped before it (not lost); ``clock_published()``:
        whether the state source publishes ``/clock`` (``watchdog.mode: auto``: lock-step).
        """
        wd = self.watchdog
        if wd.state != OK and self.safety.mode == 'auto' and clock_published is not None:
            self.lockstep = clock_published()
        resumed = wd.feed(now_ns, self.watchdog_limit_ns())
        self.stream_ended = False
        period_in = None if (self._last_arrival_ns is None or resumed) \
            else now_ns - self._last_arrival_ns
        self._last_arrival_ns = now_ns
        ns, q, q_dot = sample.ns, sample.q, sample.q_dot
        dt = None
        safety_changed = False
        law_swapped = False
        if resumed or sample.restarted:
            contiguous = (not sample.restarted and self._last_ns is not None
                          and ns - self._last_ns == self.period_ns)
            if resumed:
                self._report('info', 'resume', f'joint states resumed at stamp {ns * 1e-9:.6f} s'
                             + (' (the next one: the law goes on)' if contiguous else ''),
                             now_ns, 'resumes')
            if not contiguous and not self._needs_reset and self.pending_law is None:
                if resumed:
                    self._restart_law(q, q_dot, 'joint states resumed after a watchdog trip',
                                      'resume', now_ns)
                else:
                    self._restart_law(q, q_dot, 'a new stream of joint states (stamps began '
                                      'again)', 'new_stream', now_ns)
                dt = 0.0
            safety_changed = True
        if self._restart_pending:
            self._restart_pending = False
            if self.pending_law is None and not self._needs_reset and dt is None:
                self._restart_law(q, q_dot, self.reset_name, 'reset', now_ns)
                dt = 0.0
        if self.pending_law is not None:
            old, self.law = self.law, self.pending_law
            self.pending_law = None
            self.law.reset(q, q_dot, theta_hat=self.guard.restart_theta_hat(old.theta_hat))
            self.swaps += 1
            law_swapped = True
            dt = 0.0
        elif self._needs_reset:
            self.law.reset(q, q_dot)
            self._needs_reset = False
            dt = 0.0
        elif dt is None:
            gap = ns - self._last_ns
            if gap > self.period_ns:  # stamps missing beyond the ones skipped on purpose
                missing = int(round(gap / self.period_ns)) - 1
                self.states_lost += max(0, missing - skipped)
            max_gap = self.validator.limits.max_gap_ns
            if max_gap is not None and gap > max_gap and not self.guard.latched:
                # a gap made of skipped states, longer than the law may integrate over
                self._restart_law(q, q_dot, f'{gap * 1e-6:.1f} ms since the last answered '
                                  'state (more than input_limits.max_stamp_gap)', 'gap', now_ns)
                dt = 0.0
            else:
                dt = seconds(gap)
        self._last_ns = ns
        if self.activation_ns is None or sample.restarted:
            self._activate_at(ns, q)
        t = seconds(ns - self.activation_ns)
        self.last_t = t
        ref = self.trajectory.evaluate(t)
        tau_applied = sample.effort
        if tau_applied is None or self.applied_torque == 'commanded':
            tau_applied = self._applied_estimate()
        law = self.law
        guard = self.guard
        tau_cmd = [math.nan] * self.n_joints
        if not guard.latched:
            try:
                tau = law.update(t, q, q_dot, ref, dt, tau_applied=tau_applied)
                # plain floats: a float64 vector's tolist gives the same numbers as a float()
                # per entry, in one call
                tau_cmd = (tau.tolist() if tau.__class__ is np.ndarray and tau.dtype is _F64
                           and tau.ndim == 1 else [float(v) for v in tau])
                theta = law.theta_hat.tolist()
                signals = law.signals().tolist()
                fault = guard.check(tau_cmd, theta, law.signal_names, signals, t)
            except Exception as exc:  # the law must never take the node down
                fault = guard.latch_exception(exc, t)
                theta, signals = law.theta_hat.tolist(), law.signals().tolist()
            if fault is not None:
                if not all(math.isfinite(v) for v in tau_cmd):
                    self.non_finite_torques += 1
                self._messages.append((
                    'error', f'FAULT: {fault.describe()}: law {law.name} frozen, publishing the '
                    f'safe torque {list(self.safety.safe_torque)} until {self.reset_name} is '
                    'called'))
                safety_changed = True
        else:
            theta, signals = law.theta_hat.tolist(), law.signals().tolist()
        if guard.latched:
            out = list(self.safety.safe_torque)
            self.safe_torques += 1
        elif self.safety.clip_torque:
            out, clipped = clip_torque(tau_cmd, self.safety.tau_max)
            self.torques_clipped += clipped
        else:
            out = tau_cmd
        self._last_tau = tuple(out)
        return Answer(out, tau_cmd, theta, signals, t, dt, ref, period_in, safety_changed,
                      law_swapped, seconds(ns))

    def _applied_estimate(self) -> np.ndarray:
        """Return the torque last published, clipped at ``tau_max`` (zero before the first one).

        What the actuators were asked to apply since the previous state: the law's
        ``tau_applied`` when the JointState carries no effort (or ``applied_torque:
        commanded``).
        """
        if self._last_tau is None:
            return np.zeros(self.n_joints)
        tau_max = np.asarray(self.safety.tau_max, dtype=float)
        return np.clip(np.array(self._last_tau, dtype=float), -tau_max, tau_max)

    # --- faults -------------------------------------------------------------------------
    @property
    def state(self) -> str:
        """Return ``FAULT``, else the watchdog's state: ``WAITING``, ``OK`` or ``STALE``."""
        return FAULT if self.guard.latched else self.watchdog.state

    @property
    def fault(self) -> Fault | None:
        return self.guard.fault

    def safe_torque_now(self, now_ns: int) -> list:
        """Return the safe torque, to be published unasked now (counted)."""
        self.safe_torques += 1
        self.last_safe_ns = int(now_ns)
        return list(self.safety.safe_torque)

    def callback_error(self, exc: BaseException, now_ns: int) -> list:
        """Latch a FAULT after an exception in the node's state callback.

        Returns the safe torque to publish.
        """
        self.callback_errors += 1
        self.guard.latch_exception(exc, self.last_t)
        return self.safe_torque_now(now_ns)

    def reset_fault(self) -> tuple[bool, str]:
        """Clear a latched FAULT (the law restarts at the next state): ``(cleared, text)``."""
        fault = self.guard.clear()
        if fault is None:
            return False, 'no FAULT latched: nothing to reset'
        self.resets += 1
        self._restart_pending = True
        keep = self.guard.restart_theta_hat(self.law.theta_hat)
        return True, (f'FAULT cleared ({fault.describe()}); law {self.law.name} restarts at the '
                      'next joint state with theta_hat '
                      + ('kept' if keep is not None else ':= theta_hat0'))

    # --- watchdog -----------------------------------------------------------------------
    def poll_timeout(self) -> float:
        """Return how long the node's loop may wait (s).

        Fine-grained only while the real-time watchdog is armed, or a non-zero safe torque is
        to be kept alive.
        """
        wd = self.watchdog
        if (wd.state == OK and not self.lockstep) or (
                wd.state == STALE and any(self.safety.safe_torque)):
            return min(0.01, wd.timeout_ns * 0.2e-9)
        return 0.01

    def check_watchdog(self, now_ns: int,
                       clock_published: Callable[[], bool] | None = None,
                       source_present: Callable[[], bool] | None = None) -> WatchdogAction:
        """Trip the watchdog when no valid state came for the timeout.

        See the module docstring; ``clock_published()`` as for :meth:`step`;
        ``source_present()``: whether some node still publishes the states (lock-step: if
        none does, the run ended and the watchdog is disarmed instead of tripped).
        """
        wd = self.watchdog
        now = int(now_ns)
        if wd.state == STALE:
            if not self.lockstep and any(self.safety.safe_torque) and \
                    now - self.last_safe_ns >= wd.timeout_ns:
                self.watchdog_torques += 1   # keep a non-zero safe torque alive
                return WatchdogAction(publish_safe=True)
            return WatchdogAction()
        if wd.state != OK or not wd.overdue(now, self.watchdog_limit_ns()):
            return WatchdogAction()
        if not self.lockstep and self.safety.mode == 'auto' and clock_published is not None \
                and clock_published():
            self.lockstep = True      # lock-step after all: wait for the longer timeout
            return WatchdogAction()
        if self.lockstep and source_present is not None and not source_present():
            silence = wd.age_ns(now) or 0
            wd.disarm()
            self.streams_ended += 1
            self.stream_ended = True
            self._messages.append((
                'info', f'joint states ended {silence * 1e-6:.0f} ms ago and no node publishes '
                'them any more: the plant finished its run (or was stopped); waiting for a '
                'new stream'))
            return WatchdogAction(safety_changed=True)
        reaction = wd.trip(now)
        safe = list(self.safety.safe_torque)
        if self.lockstep:
            text = (f'watchdog: no valid joint state for {reaction * 1e-6:.1f} ms in lock-step '
                    f'(watchdog.lockstep_timeout {self.safety.lockstep_timeout:g} s): the plant '
                    'is stopped or gone; no torque published (in lock-step it would be taken '
                    'as the answer to the next state)')
        else:
            self.watchdog_torques += 1
            text = (f'watchdog: no valid joint state for {reaction * 1e-6:.2f} ms '
                    f'(watchdog.timeout {wd.timeout_ns * 1e-6:g} ms): safe torque {safe} '
                    'published')
        self._report('error', 'watchdog', text, now, 'watchdog trips')
        return WatchdogAction(publish_safe=not self.lockstep, safety_changed=True)
