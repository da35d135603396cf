"""The interface every adaptive law implements, and the gains the three laws share.

A law is a discrete-time controller object driven once per sample::

    law.reset(q0, q_dot0)                         # at t = 0, or at a law swap
    tau = law.update(t, q, q_dot, ref, dt, tau_applied)

``update`` first advances the law's internal states over the last period ``dt`` (``dt = 0``
on the first call) using the signals of this sample, then returns the commanded torque for
this sample. ``tau_applied`` is the torque that acted on the arm during the last period (after
saturation); ``None`` means "the torque I commanded last time". ``theta_hat`` and the named
``signals()`` are read-only views of the law's state, for publishing and for carrying
``theta_hat`` over when the law is swapped.

A law works for any arm: it takes a :class:`~adaptive_control.robots.RobotModel` (n joints,
p parameters) and uses only its regressors. ``signal_names`` depend on n and p, so they are
an attribute of the law object.

Each law also has a continuous-time form (:meth:`AdaptiveLaw.ct_initial` and
:meth:`AdaptiveLaw.ct_rhs`) so the reference simulator can integrate plant and law together
with ``scipy.integrate.solve_ivp``, as the paper's simulation did.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

from ..checks import as_scalar, as_vector, require
from ..config.schema import PER_JOINT, PER_PARAMETER, Param, gt, resolve
from .defaults import derive
from ..trajectory import Reference, Trajectory
from ..robots.reyes_kelly import ReyesKelly


def default_model(p: dict):
    """Return the arm a law is built for when none is given: the paper's two-link arm.

    Its ``model.theta``, ``model.v_c`` and ``tau_max`` come from ``p`` (SPEC 2).
    """
    return ReyesKelly.from_params(p)


def per_joint(prefix: str, n: int) -> tuple[str, ...]:
    """``prefix_1 .. prefix_n`` (labels of per-joint or per-parameter signals)."""
    return tuple(f'{prefix}_{i + 1}' for i in range(n))


def vector(p: dict, name: str, length: int, default=None, **checks) -> np.ndarray:
    """Return parameter ``name`` as a checked float vector of ``length``.

    A number (not a list) is repeated (``K_p: 100.0`` means 100 on every joint); ``default``
    (an array) when it is absent, else a ValueError naming the missing parameter.
    """
    if name not in p and default is not None:
        value = default
    else:
        value = require(p, name)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * length
    return np.array(as_vector(name, value, length, **checks))


def law_values(table, p: dict, common: 'CommonGains | None' = None, *, n: int | None = None,
               n_p: int | None = None) -> dict:
    """Return the values of a law's parameter ``table`` in ``p``, checked once by the table.

    Sizes (one per joint, one per parameter) are those of ``common`` (the law's model), or
    ``n`` joints and ``n_p`` parameters; a number given for such an array is repeated; a
    missing value is an error.
    """
    if common is not None:
        n, n_p = len(common.K_p), len(common.gamma0)
    sized = {**p, 'joints': [f'joint{i}' for i in range(n)],
             'model.theta': [0.0] * n_p}
    return resolve(table, sized, defaults=False)


#: the gains and bounds common to the laws (SPEC 8), in the controller's schema
COMMON_PARAMETERS = (
    Param('K_p', 'double_array', 'diagonal of K_p, control law (3)',
          validators=(PER_JOINT, gt(0.0)),
          group='gains'),
    Param('Lambda', 'double_array', 'diagonal of Lambda: s = q_tilde_dot + Lambda q_tilde',
          '1/s', validators=(PER_JOINT, gt(0.0)), group='gains'),
    Param('gamma0', 'double_array', 'gamma_i(0): Gamma(0) = diag(gamma0), eq. (10)',
          validators=(PER_PARAMETER, gt(0.0)), group='gains'),
    Param('theta_hat0', 'double_array', 'initial estimate theta_hat(0), applied at start and at '
          'a reset only', validators=(PER_PARAMETER,), group='initial'),
    Param('bounds.m', 'double_array', 'known lower bounds m_i <= theta_i (<= M_i)',
          validators=(PER_PARAMETER,), group='gains'),
    Param('bounds.M', 'double_array', 'known upper bounds theta_i <= M_i',
          validators=(PER_PARAMETER,),
          group='gains'),
)


@dataclass(frozen=True)
class CommonGains:
    """Gains and bounds shared by the three laws (SPEC 8).

    Parameters
    ----------
    K_p : (n,) array
        Diagonal of ``K_p`` (> 0).
    Lambda : (n,) array
        Diagonal of ``Lambda`` (> 0).
    gamma0 : (p,) array
        ``gamma_i(0)``: ``Gamma(0) = diag(gamma0)`` (> 0).
    theta_hat0 : (p,) array
        Initial estimate ``theta_hat(0)``.
    m, M : (p,) arrays
        Known bounds ``m_i <= theta_i <= M_i`` (``m_i <= M_i``).
    """

    K_p: np.ndarray
    Lambda: np.ndarray
    gamma0: np.ndarray
    theta_hat0: np.ndarray
    m: np.ndarray
    M: np.ndarray

    @classmethod
    def from_params(cls, p: dict, model=None) -> 'CommonGains':
        """Build the common gains for ``model`` from flat parameters.

        The parameters: ``K_p``, ``Lambda`` (n values or one), ``gamma0`` (p or one),
        ``theta_hat0``, ``bounds.m``, ``bounds.M`` (p values).

        Defaults where a parameter is absent: the model's bounds ``model.m``, ``model.M`` and
        ``theta_hat0 = 0`` clipped into them (the paper starts at ``m = 0``). Without ``K_p``,
        ``K_p,i = bandwidth.K_p / (H(model.home)^-1)_ii`` (``bandwidth.K_p`` in rad/s): joint
        i's inertia as seen with the other joints free, so that every mode of
        ``H s_dot = -K_p s`` has its pole at most ``n bandwidth.K_p`` (the eigenvalues of
        ``H^-1 K_p`` add up to ``n bandwidth.K_p``), also for nearly aligned joint axes, where
        scaling by ``H_ii`` would give an internal mode of small inertia a gain a 1 kHz
        zero-order hold does not survive. Without ``Lambda``, ``Lambda = bandwidth.Lambda`` on
        every joint; the ``bandwidth.*`` parameters are then required. Without ``gamma0``,
        ``bandwidth.gamma0`` raised where the adaptive loop would be too fast for the sample
        period ``1 / rate``; ``K_p`` and ``Lambda`` from the bandwidths are capped for it too
        (:func:`adaptive_control.laws.defaults.derive`, on the params' trajectory or the
        model's default one).

        Raises
        ------
        ValueError
            Naming the parameter: a value given is checked by its entry of
            :data:`COMMON_PARAMETERS` (the message the controller's schema gives: a list of
            finite numbers, one per joint or per model parameter, gains > 0), then
            ``bounds.m <= bounds.M``; a gain neither given nor derivable from ``bandwidth.*``.
        """
        model = default_model(p) if model is None else model
        n, n_p = model.n, model.p
        for name in ('K_p', 'Lambda', 'gamma0'):
            if name not in p and f'bandwidth.{name}' not in p:
                raise ValueError(f'parameter {name!r}: missing (neither {name} nor '
                                 f'bandwidth.{name} is set)')
        # the values given, checked once by their table (COMMON_PARAMETERS) for this model
        v = {k: np.array(x, dtype=float) for k, x in law_values(
            [q for q in COMMON_PARAMETERS if q.name in p], p, n=n, n_p=n_p).items()}
        m = v.get('bounds.m', np.asarray(model.m, dtype=float))
        M = v.get('bounds.M', np.asarray(model.M, dtype=float))
        K_p, Lambda, gamma0 = v.get('K_p'), v.get('Lambda'), v.get('gamma0')
        if K_p is None or Lambda is None or gamma0 is None:
            traj = (Trajectory.from_params(p, n) if 'trajectory.k1_deg' in p
                    else Trajectory.default_for(model))
            d = derive(model, as_scalar('rate', p.get('rate', 1000.0), positive=True),
                       bandwidth_K_p=(None if K_p is not None else as_scalar(
                           'bandwidth.K_p', p['bandwidth.K_p'], positive=True)),
                       bandwidth_Lambda=(None if Lambda is not None else vector(
                           p, 'bandwidth.Lambda', n, positive=True)),
                       gamma0=(gamma0 if gamma0 is not None else vector(
                           p, 'bandwidth.gamma0', n_p, positive=True)),
                       trajectory=traj, K_p=K_p, Lambda=Lambda)
            K_p, Lambda = d.K_p, d.Lambda
            gamma0 = gamma0 if gamma0 is not None else d.gamma0
        out = cls(
            K_p=K_p,
            Lambda=Lambda,
            gamma0=gamma0,
            theta_hat0=v.get('theta_hat0', np.clip(np.zeros(n_p), m, np.maximum(m, M))),
            m=m, M=M,
        )
        bad = np.nonzero(out.m > out.M)[0]
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"parameter 'bounds.m': m[{i}] = {out.m[i]} > M[{i}] = {out.M[i]}")
        return out

    @property
    def theta_M(self) -> float:
        """``theta_M = ||M - m||`` (used by laws B and C)."""
        return float(np.linalg.norm(self.M - self.m))


class AdaptiveLaw(ABC):
    """Base class of the three laws; see the module docstring for the calling protocol."""

    #: registry name used by the ``law`` parameter
    name: ClassVar[str]
    #: names of the entries of :meth:`signals`, in order (set per object: they follow n, p)
    signal_names: tuple[str, ...]

    def __init__(self, common: CommonGains, model):
        self.common = common
        self.model = model
        self.v_c = float(model.v_c)
        self.n, self.p = model.n, model.p
        self.signal_names = self._signal_names(self.n, self.p)
        self._theta_hat = common.theta_hat0.astype(float).copy()
        self._tau = np.zeros(self.n)
        self._signals = np.zeros(len(self.signal_names))

    @staticmethod
    @abstractmethod
    def _signal_names(n: int, p: int) -> tuple[str, ...]:
        """Names of the law's signals for an arm of n joints and p parameters."""

    # --- construction from parameters -----------------------------------------------------
    @classmethod
    @abstractmethod
    def from_params(cls, p: dict, model=None) -> 'AdaptiveLaw':
        """Build from flat ROS-style parameters for ``model`` (default: :func:`default_model`).

        A ``ValueError`` names a bad parameter.
        """

    @abstractmethod
    def configure(self, p: dict) -> None:
        """Apply new gains from flat parameters, keeping every internal state.

        Atomic: the whole set is validated first; on ``ValueError`` nothing changes.
        ``theta_hat0`` is not applied (it is an initial condition, see :meth:`reset`).
        """

    # --- state access --------------------------------------------------------------------
    @property
    def theta_hat(self) -> np.ndarray:
        """Current parameter estimate (a copy)."""
        return self._theta_hat.copy()

    @property
    def tau(self) -> np.ndarray:
        """Last commanded torque (a copy)."""
        return self._tau.copy()

    def signals(self) -> np.ndarray:
        """Return a copy of the last update's internal signals, ordered as :attr:`signal_names`."""
        return self._signals.copy()

    def signal_dict(self) -> dict[str, float]:
        """:meth:`signals` as a name -> value mapping."""
        return dict(zip(self.signal_names, self._signals.tolist()))

    # --- discrete time -------------------------------------------------------------------
    def reset(self, q, q_dot, theta_hat=None) -> None:
        """Restart the law at the state ``(q, q_dot)``.

        ``theta_hat`` (default ``common.theta_hat0``) is the estimate to start from; a law swap
        passes the previous law's estimate. Every other internal state takes its initial value.
        """
        self._theta_hat = np.array(self.common.theta_hat0 if theta_hat is None else theta_hat,
                                   dtype=float)
        if self._theta_hat.shape != (self.p,) or not np.all(np.isfinite(self._theta_hat)):
            raise ValueError(f'theta_hat must be {self.p} finite numbers, got {self._theta_hat}')
        self._tau = np.zeros(self.n)
        self._signals.fill(0.0)
        self._reset_states(np.asarray(q, dtype=float), np.asarray(q_dot, dtype=float))

    @abstractmethod
    def _reset_states(self, q: np.ndarray, q_dot: np.ndarray) -> None:
        """Set the law's own internal states to their initial values."""

    @abstractmethod
    def update(self, t: float, q, q_dot, ref: Reference, dt: float,
               tau_applied=None) -> np.ndarray:
        """Advance the internal states over ``dt`` and return the torque at this sample."""

    # --- continuous time (reference simulator) ----------------------------------------------
    @abstractmethod
    def ct_initial(self, q, q_dot) -> np.ndarray:
        """Return the initial continuous-time state (``theta_hat`` first, then the law's own)."""

    @abstractmethod
    def ct_rhs(self, t: float, x: np.ndarray, q, q_dot, ref: Reference,
               apply: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Continuous-time law: ``(tau_applied, x_dot)``.

        ``apply`` maps the commanded torque to the applied one (saturation or identity); laws
        that filter the torque need the applied torque inside their own dynamics.
        """

    def ct_theta_hat(self, x: np.ndarray) -> np.ndarray:
        """``theta_hat`` part of a continuous-time state vector."""
        return x[:self.p]

    def ct_signals(self, t: float, x: np.ndarray, q, q_dot, ref: Reference) -> np.ndarray:
        """Signals (as :meth:`signals`) at a continuous-time state; default: zeros."""
        return np.zeros(len(self.signal_names))

    # --- shared helpers ----------------------------------------------------------------------
    def _held_torque(self, tau_applied) -> np.ndarray:
        if tau_applied is None:
            return self._tau
        return np.asarray(tau_applied, dtype=float)


def sliding_variable(common: CommonGains, q, q_dot, ref: Reference):
    """``q_tilde, q_tilde_dot, q_r_dot, q_r_ddot, s`` for ``q_r_dot = q_d_dot - Lambda q_tilde``.

    ``s = q_dot - q_r_dot = q_tilde_dot + Lambda q_tilde`` (paper Section III).
    """
    q_tilde = q - ref.q_d
    q_tilde_dot = q_dot - ref.q_d_dot
    q_r_dot = ref.q_d_dot - common.Lambda * q_tilde
    q_r_ddot = ref.q_d_ddot - common.Lambda * q_tilde_dot
    s = q_dot - q_r_dot
    return q_tilde, q_tilde_dot, q_r_dot, q_r_ddot, s
