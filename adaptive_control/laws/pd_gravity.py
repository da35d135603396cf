"""Baseline: PD control plus gravity compensation with nominal parameters (not adaptive).

Takegaki & Arimoto, "A new feedback method for dynamic control of manipulators", ASME J. Dyn.
Syst. Meas. Control 103, 1981 (the set-point law); Kelly, Santibanez & Loria, *Control of
Robot Manipulators in Joint Space* (2005), Ch. 7. Form used here, with the gains of the other
laws::

    tau = g(q; theta_nom) - K_p s,     s = q_tilde_dot + Lambda q_tilde
        = g(q; theta_nom) - K_p q_tilde_dot - K_p Lambda q_tilde

i.e. the textbook ``K_P q_tilde + K_D q_tilde_dot`` form (sign convention ``q_tilde = q -
q_d``) with ``K_D = K_p`` and ``K_P = K_p Lambda``. Why this form: the feedback ``-K_p s`` is
then exactly the feedback term of the adaptive laws (the paper's (3), Slotine-Li, composite),
so with the same ``K_p`` and ``Lambda`` the comparison isolates what the model-based
feedforward and the adaptation add; and the two gains keep their names and units.

``g(q; theta) = Y_2(q, 0) theta`` (:meth:`~adaptive_control.robots.RobotModel.g`), the
gravity torque of the model at the measured ``q``, with the nominal parameters
``theta_nom = pd_gravity.theta_scale * theta`` (``theta`` the model's nominal parameters;
``theta_scale = 1``: exact compensation on the model's own plant; other values model a
known-wrong payload or calibration). No friction and no inertial terms are compensated.

Steady state at a constant set point ``q_d`` (the plant at rest, ``sgn_c(0) = 0``)::

    K_p Lambda q_tilde = g(q; theta_nom) - g(q; theta)

so the set-point error is the gravity mismatch divided by the stiffness ``K_p Lambda``
(zero with exact compensation: global asymptotic stability, Takegaki-Arimoto). On a moving
reference the law has a tracking error: it has no feedforward.

``theta_hat`` is the constant ``theta_nom`` (so metrics, plots and bags work unchanged); a
law swap into this law discards the estimate passed to :meth:`~AdaptiveLaw.reset`.
There is no internal state: discrete and continuous time are the same static map.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..checks import as_scalar
from ..trajectory import Reference
from ..config.schema import Param, ge, resolve
from .base import AdaptiveLaw, CommonGains, default_model, per_joint, sliding_variable


def nominal_theta(p: dict, model) -> tuple[float, np.ndarray]:
    """``(theta_scale, theta_nom)`` from ``pd_gravity.theta_scale`` (default 1, >= 0)."""
    scale = float(resolve(PARAMETERS, {'pd_gravity.theta_scale': 1.0, **p},
                          defaults=False)['pd_gravity.theta_scale'])
    return scale, scale * np.asarray(model.theta, dtype=float)


#: the law's gain (its section of the controller's schema)
PARAMETERS = (
    Param('pd_gravity.theta_scale', 'double', 'PD + gravity: nominal parameters theta_nom = '
          'theta_scale model.theta of tau = g(q; theta_nom) - K_p s', range=(0.0, 1.0e6),
          validators=(ge(0.0),), group='gains'),
)


class PDGravity(AdaptiveLaw):
    """PD plus gravity compensation ``tau = g(q; theta_nom) - K_p s`` (module docstring).

    Signals: ``s_1 .. s_n``; ``g_1 .. g_n`` (the gravity compensation).

    Parameters
    ----------
    common : CommonGains
        ``K_p`` and ``Lambda`` (the adaptation gains and bounds are not used).
    model : RobotModel
        The arm (``g`` through ``Y_2``; nominal ``theta``).
    theta_scale : float
        ``theta_nom = theta_scale * model.theta`` (>= 0; 1 = the model's values).
    """

    name = 'pd_gravity'

    @staticmethod
    def _signal_names(n: int, p: int) -> tuple[str, ...]:
        return per_joint('s', n) + per_joint('g', n)

    def __init__(self, common: CommonGains, model, theta_scale: float = 1.0):
        super().__init__(common, model)
        self._set_gains(common, as_scalar('pd_gravity.theta_scale', theta_scale,
                                          nonnegative=True))
        self._theta_hat = self.theta_nom.copy()

    @classmethod
    def from_params(cls, p: dict, model=None) -> 'PDGravity':
        """Build from flat parameters: ``K_p``, ``Lambda`` and ``pd_gravity.theta_scale``.

        The common gains are validated as for every law (``gamma0``, bounds), so that a swap
        to an adaptive law finds them valid.
        """
        model = default_model(p) if model is None else model
        common = CommonGains.from_params(p, model)
        return cls(common, model, nominal_theta(p, model)[0])

    def configure(self, p: dict) -> None:
        """Set new gains (and ``theta_nom``) from flat parameters, validated first."""
        common = CommonGains.from_params(p, self.model)
        scale, _ = nominal_theta(p, self.model)
        self._set_gains(common, scale)
        self._theta_hat = self.theta_nom.copy()

    def _set_gains(self, common: CommonGains, theta_scale: float) -> None:
        self.common = common
        self.theta_scale = theta_scale
        #: the nominal parameters of the gravity compensation
        self.theta_nom = theta_scale * np.asarray(self.model.theta, dtype=float)

    def _reset_states(self, q: np.ndarray, q_dot: np.ndarray) -> None:
        self._theta_hat = self.theta_nom.copy()

    def _torque(self, q, q_dot, ref: Reference):
        """``(tau, s, g)`` at a measurement."""
        q = np.asarray(q, dtype=float)
        q_dot = np.asarray(q_dot, dtype=float)
        s = sliding_variable(self.common, q, q_dot, ref)[4]
        g = self.model.g(q, self.theta_nom)
        return g - self.common.K_p * s, s, g

    def update(self, t: float, q, q_dot, ref: Reference, dt: float,
               tau_applied=None) -> np.ndarray:
        """Return ``tau = g(q; theta_nom) - K_p s`` (no state; ``dt``, ``tau_applied`` unused)."""
        tau, s, g = self._torque(q, q_dot, ref)
        self._tau = tau
        self._signals[:] = np.concatenate([s, g])
        return tau.copy()

    def ct_initial(self, q, q_dot) -> np.ndarray:
        """``theta_nom`` (constant: its derivative is zero)."""
        return self.theta_nom.copy()

    def ct_rhs(self, t: float, x: np.ndarray, q, q_dot, ref: Reference,
               apply: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(tau_applied, 0)``: the static law at the state."""
        return apply(self._torque(q, q_dot, ref)[0]), np.zeros(self.p)

    def ct_signals(self, t: float, x: np.ndarray, q, q_dot, ref: Reference) -> np.ndarray:
        """Signals (as :meth:`signals`) at a continuous-time state."""
        _, s, g = self._torque(q, q_dot, ref)
        return np.concatenate([s, g])
