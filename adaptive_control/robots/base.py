"""The one interface every robot model implements (laws, plants, simulator, comparison use it).

A model describes an arm whose dynamics are linear in a parameter vector ``theta`` (p
entries)::

    H(q) q_ddot + C(q, q_dot) q_dot + D q_dot + f_c(q_dot) + g(q) = tau        (1)

with ``C`` Christoffel-consistent (``H_dot - 2 C`` skew-symmetric), ``D`` diagonal viscous
friction and ``f_c`` Coulomb friction ``f_ci sgn_c(q_dot_i)``. What the laws need from it:

- ``Y_a(q, q_dot, q_r_dot, q_r_ddot)`` (n x p), the control regressor of (27)::

      Y_a theta = H(q) q_r_ddot + C(q, q_dot) q_r_dot + D q_r_dot + f_c(q_dot) + g(q)

- the two pieces of the filtered regressor (SPEC 4), ``Y_1(q, q_dot) theta = H(q) q_dot`` and
  ``Y_2(q, q_dot) theta = -C(q, q_dot)^T q_dot + D q_dot + f_c(q_dot) + g(q)``, so that
  ``tau = d/dt(Y_1 theta) + Y_2 theta`` along any motion (from ``H_dot = C + C^T``);

and what plants need: :meth:`RobotModel.forward_dynamics` of the model's true arm.

Conventions: SI units, radians; arrays are float64 numpy arrays; ``n`` joints in the order of
:attr:`RobotModel.joint_names`; parameters in the order of :attr:`RobotModel.param_names`.
The Coulomb sign is one function for every model and plant, :func:`sgn_c`.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


#: gravity of a model unless it is given (m/s^2, in the base frame)
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)


def sgn_c(v, v_c: float) -> np.ndarray:
    """Coulomb sign, element-wise: ``tanh(v / v_c)``, or the exact sign when ``v_c == 0``.

    ``v_c`` (rad/s) is the regularisation of SPEC 2 (default ``1e-3`` for every shipped
    model); ``sgn(0) = 0``.
    """
    v = np.asarray(v, dtype=float)
    if v_c > 0.0:
        return np.tanh(v / v_c)
    return np.sign(v)


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits (``inf`` where a limit is not given).

    Parameters
    ----------
    lower, upper : (n,) arrays
        Position limits (rad).
    velocity : (n,) array
        Velocity limits (rad/s).
    effort : (n,) array
        Actuator torque limits ``tau_max`` (N m); plants saturate at them.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class RobotModel(ABC):
    """An arm linear in its parameters; see the module docstring for the equations.

    Subclasses set the attributes below in ``__init__`` and implement :meth:`Y_a`,
    :meth:`Y_1`, :meth:`Y_2` and :meth:`forward_dynamics`.

    Attributes
    ----------
    name : str
        Short name (``reyes_kelly``, ``panda``, or the URDF's robot name).
    joint_names : tuple of str
        The ``n`` joint names, in order (the ``name[]`` of a JointState).
    param_names, param_units : tuple of str
        Name and SI unit of each of the ``p`` parameters.
    theta : (p,) array
        Nominal parameters: the values of the arm the model describes.
    m, M : (p,) arrays
        Default known bounds ``m <= theta <= M`` of the laws (a params file may override
        them).
    limits : JointLimits
        Position, velocity and effort limits.
    v_c : float
        Coulomb sign regularisation used by the regressors and the plants (:func:`sgn_c`).
    urdf : str or None
        The URDF (XML text) this model was built from or corresponds to, for plants that load
        it (Pinocchio, MuJoCo); ``None`` if there is none.
    """

    name: str
    joint_names: tuple[str, ...]
    param_names: tuple[str, ...]
    param_units: tuple[str, ...]
    theta: np.ndarray
    m: np.ndarray
    M: np.ndarray
    limits: JointLimits
    v_c: float
    urdf: str | None = None

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def p(self) -> int:
        """Number of parameters."""
        return len(self.param_names)

    @property
    def home(self) -> np.ndarray:
        """A reference posture: the middle of each joint's range.

        0 where a limit is infinite. The default trajectory moves around it; default gains are
        scaled by the inertia there.
        """
        lo, hi = self.limits.lower, self.limits.upper
        finite = np.isfinite(lo) & np.isfinite(hi)
        return np.where(finite, 0.5 * (np.where(finite, lo, 0.0) + np.where(finite, hi, 0.0)),
                        0.0)

    @property
    def tau_max(self) -> np.ndarray:
        """Effort limits (N m), ``limits.effort``."""
        return self.limits.effort

    # --- regressors ------------------------------------------------------------------------
    @abstractmethod
    def Y_a(self, q, q_dot, q_r_dot, q_r_ddot) -> np.ndarray:
        """Control regressor (27), n x p.

        ``Y_a theta = H q_r_ddot + C(q, q_dot) q_r_dot + D q_r_dot + f_c(q_dot) + g(q)``.
        Coulomb friction uses the measured ``q_dot``.
        """

    @abstractmethod
    def Y_1(self, q, q_dot) -> np.ndarray:
        """Momentum regressor, n x p: ``Y_1 theta = H(q) q_dot``."""

    @abstractmethod
    def Y_2(self, q, q_dot) -> np.ndarray:
        """Acceleration-free remainder, n x p.

        ``Y_2 theta = -C(q, q_dot)^T q_dot + D q_dot + f_c(q_dot) + g(q)``.
        """

    # --- dynamics of the model's own arm ---------------------------------------------------
    @abstractmethod
    def forward_dynamics(self, q, q_dot, tau) -> np.ndarray:
        """Return the joint accelerations under the applied torque ``tau``.

        Of the arm the model describes (nominal ``theta``); no saturation here: plants
        saturate.
        """

    def inverse_dynamics(self, q, q_dot, q_ddot, theta=None) -> np.ndarray:
        """Return ``tau = H q_ddot + C q_dot + D q_dot + f_c(q_dot) + g(q)`` for ``theta``.

        That is ``Y_a`` with ``q_r = q``; ``theta`` defaults to the nominal one.
        """
        th = self.theta if theta is None else np.asarray(theta, dtype=float)
        return self.Y_a(q, q_dot, q_dot, q_ddot) @ th

    def H(self, q, theta=None) -> np.ndarray:
        """Inertia matrix ``H`` at ``q`` from :meth:`Y_1` (column j is ``Y_1(q, e_j) theta``)."""
        th = self.theta if theta is None else np.asarray(theta, dtype=float)
        eye = np.eye(self.n)
        return np.column_stack([self.Y_1(q, eye[j]) @ th for j in range(self.n)])

    def g(self, q, theta=None) -> np.ndarray:
        """Gravity torques ``g`` at ``q`` (``Y_2`` at rest)."""
        th = self.theta if theta is None else np.asarray(theta, dtype=float)
        return self.Y_2(q, np.zeros(self.n)) @ th

    # --- checks shared by every model --------------------------------------------------------
    def check_state(self, name: str, x) -> np.ndarray:
        """``x`` as a finite float array of shape ``(n,)``, or a ValueError naming it."""
        a = np.asarray(x, dtype=float)
        if a.shape != (self.n,):
            raise ValueError(f'{name}: expected {self.n} values (joints '
                             f'{", ".join(self.joint_names)}), got shape {a.shape}')
        if not np.all(np.isfinite(a)):
            raise ValueError(f'{name}: not finite: {a.tolist()}')
        return a

    def __repr__(self) -> str:
        return f'<{type(self).__name__} {self.name!r}: n = {self.n}, p = {self.p}>'
