"""The controller's safety and input-limit parameters and their validated values (ROS-free).

:data:`INPUT_LIMITS` and :data:`SAFETY` are the tables of the ``input_limits.*`` and of the
``watchdog.*``, ``guard.*``, ``safe_torque``, ``clip_torque`` parameters;
:class:`InputLimits` and :class:`SafetyConfig` resolve their values through them
(:func:`adaptive_control.config.schema.resolve`). What uses them, the validator of joint
states and the watchdog and divergence guard, is in :mod:`adaptive_control.nodes.validation`
and :mod:`adaptive_control.nodes.safety`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .schema import SHARED, Derived, Param, gt, one_of, resolve, size_of

WATCHDOG_MODES = ('auto', 'realtime', 'lockstep')

_JOINT = size_of('joints', 'one per joint')
TAU_MAX = next(p for p in SHARED if p.name == 'tau_max')

#: the ``input_limits.*`` parameters (joint-state validation)
INPUT_LIMITS = (
    Param('input_limits.position', 'double', 'reject joint states with |q| above this', 'rad',
          default=50.0, range=(0.0, 1.0e9), validators=(gt(0.0),), group='input_limits'),
    Param('input_limits.velocity', 'double', 'reject joint states with |q_dot| above this',
          'rad/s', default=500.0, range=(0.0, 1.0e9), validators=(gt(0.0),),
          group='input_limits'),
    Param('input_limits.effort', 'double', 'reject joint states with |effort| above this', 'N m',
          default=1.0e4, range=(0.0, 1.0e12), validators=(gt(0.0),), group='input_limits'),
    Param('input_limits.max_stamp_gap', 'double', 'reject a joint state whose stamp jumps more '
          'than this ahead of the last accepted one (at least 2 / rate); the law never '
          'integrates over more', 's', default=0.1, range=(0.0, 1.0e9), validators=(gt(0.0),),
          group='input_limits'),
)

#: the safety parameters: watchdog, safe torque, clipping, divergence guard
SAFETY = (
    Param('watchdog.timeout', 'double', 'real time: no valid joint state for this long (wall '
          'clock) -> publish safe_torque and an ERROR diagnostic', 's', default=0.005,
          range=(1.0e-4, 3600.0), validators=(gt(0.0),), group='safety'),
    Param('watchdog.lockstep_timeout', 'double', 'lock-step: no joint state for this long -> '
          'ERROR diagnostic only (the plant waits for us; no torque is sent unasked)', 's',
          default=1.0, range=(1.0e-3, 3600.0), validators=(gt(0.0),), group='safety'),
    Param('watchdog.mode', 'string', 'auto: lock-step if the state source publishes /clock; '
          'realtime; lockstep', default='auto',
          validators=(one_of(*WATCHDOG_MODES),), group='safety'),
    Param('safe_torque', 'double_array', 'torque published by the watchdog and in FAULT '
          '(|safe_torque_j| <= tau_max_j)', 'N m',
          default=Derived(lambda d: [0.0] * len(d['joints']), 'zero, one per joint'),
          validators=(_JOINT,), group='safety'),
    Param('clip_torque', 'bool', "clip the published torque to [-tau_max, tau_max] (the law's "
          'demand is in the internals tau_cmd_*)', default=False, group='safety'),
    Param('guard.theta_hat_max', 'double', 'divergence guard: FAULT if max |theta_hat_i| '
          'exceeds this', default=1.0e4, range=(0.0, 1.0e300), validators=(gt(0.0),),
          group='safety'),
    Param('guard.s_max', 'double', 'divergence guard: FAULT if |s_i| exceeds this', 'rad/s',
          default=1.0e3, range=(0.0, 1.0e300), validators=(gt(0.0),), group='safety'),
    Param('guard.rho_max', 'double', 'divergence guard: FAULT if the robust gain rho '
          '(Arteaga-Tang, eq. (9)) exceeds this', default=1.0e13, range=(0.0, 1.0e300),
          validators=(gt(0.0),), group='safety'),
)


@dataclass(frozen=True)
class InputLimits:
    """Largest plausible absolute position (rad), velocity (rad/s), effort (N m), stamp step.

    The stamp step: the largest forward step between two stamps of a stream (s).
    """

    position: float = math.inf
    velocity: float = math.inf
    effort: float = math.inf
    max_stamp_gap: float = math.inf

    def __post_init__(self):
        for name in ('position', 'velocity', 'effort', 'max_stamp_gap'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"parameter 'input_limits.{name}': expected a number, "
                                 f'got {value!r}')
            v = float(value)
            if not v > 0.0:  # also rejects NaN
                raise ValueError(f"parameter 'input_limits.{name}': must be > 0, got {v}")
            object.__setattr__(self, name, v)
        gap = self.max_stamp_gap
        object.__setattr__(self, '_max_gap_ns', None if math.isinf(gap) else round(gap * 1e9))

    @property
    def max_gap_ns(self) -> int | None:
        """``max_stamp_gap`` in ns (None: unlimited)."""
        return self._max_gap_ns

    #: the parameters, in the order of the fields
    PARAMETERS = ('input_limits.position', 'input_limits.velocity', 'input_limits.effort',
                  'input_limits.max_stamp_gap')

    @classmethod
    def from_params(cls, p: dict) -> 'InputLimits':
        """Build the limits from the ``input_limits.*`` parameters (:data:`INPUT_LIMITS`).

        From ``input_limits.position``, ``.velocity``, ``.effort``, ``.max_stamp_gap``;
        missing ones take the table's defaults.
        """
        v = resolve(INPUT_LIMITS, p)
        return cls(*(v[n] for n in cls.PARAMETERS))


@dataclass(frozen=True)
class SafetyConfig:
    """Validated safety parameters (``ValueError`` names the parameter).

    Parameters
    ----------
    timeout, lockstep_timeout : float
        Watchdog timeouts (s, wall clock) in real time and in lock-step.
    mode : str
        ``auto`` (lock-step when the state source also publishes ``/clock``), ``realtime``
        or ``lockstep``.
    safe_torque : tuple of float
        Torque published by the watchdog and in FAULT (N m), ``|safe_torque_j| <= tau_max_j``.
    clip_torque : bool
        Limit the published torque to ``[-tau_max, tau_max]`` (the project records
        ``/joint_torques`` as the law's commanded torque, the plant saturates).
    theta_hat_max, s_max, rho_max : float
        Divergence guard limits.
    tau_max : tuple of float
        Actuator limits (``tau_max`` of the ``/**`` section).

    The defaults, types and simple checks of the parameters are those of :data:`SAFETY`.
    """

    timeout: float
    lockstep_timeout: float
    mode: str
    safe_torque: tuple
    clip_torque: bool
    theta_hat_max: float
    s_max: float
    rho_max: float
    tau_max: tuple

    #: the parameters, in the order of the fields
    PARAMETERS = ('watchdog.timeout', 'watchdog.lockstep_timeout', 'watchdog.mode',
                  'safe_torque', 'clip_torque', 'guard.theta_hat_max', 'guard.s_max',
                  'guard.rho_max', 'tau_max')

    @classmethod
    def from_params(cls, p: dict) -> 'SafetyConfig':
        """Build the configuration from flat parameters (missing ones: the table's defaults).

        The checks of :data:`SAFETY`, then the cross-field one ``|safe_torque_j| <= tau_max_j``.
        """
        v = resolve((*SAFETY, TAU_MAX), p)
        safe, tau_max = v['safe_torque'], v['tau_max']   # as many: one per joint each
        for j, (s, lim) in enumerate(zip(safe, tau_max)):
            if abs(s) > lim:
                raise ValueError(f"parameter 'safe_torque': |safe_torque[{j}]| = {abs(s)} "
                                 f'exceeds tau_max[{j}] = {lim}')
        return cls(*(tuple(float(x) for x in v[n]) if n in ('safe_torque', 'tau_max')
                     else v[n] for n in cls.PARAMETERS))
