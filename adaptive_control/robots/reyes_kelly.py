"""The Reyes-Kelly two-link direct-drive arm (SPEC 2) as a :class:`RobotModel`, closed form.

The equations, the 2 x 9 regressors and the compiled integrator live in
:mod:`adaptive_control.robots.closed_form` (scalar code, written out for speed); this class puts
them
behind the common interface. The paper's run uses it with the unrolled two-link laws
(:func:`adaptive_control.laws.make_law` picks them for this model), which are tested against
the generic matrix-form laws.

The same arm as a URDF, from the CICESE physical data, is ``robots/data/reyes_kelly.urdf``
(:attr:`ReyesKelly.urdf`), so the Pinocchio and MuJoCo plants can run it too; its parameters
agree with the nominal ``theta`` to 0.2 % (SPEC 2), not exactly.
"""
from __future__ import annotations

import numpy as np

from . import closed_form
from ..checks import as_scalar, as_vector
from .base import JointLimits, RobotModel
from pathlib import Path

NAME = 'reyes_kelly'
#: the paper's nominal parameters (SPEC 2); config/paper.yaml holds the same numbers
THETA = (2.351, 0.084, 0.102, 38.465, 1.825, 2.288, 0.175, 7.6095, 1.734)
TAU_MAX = (150.0, 15.0)


class ReyesKelly(RobotModel):
    """Closed-form two-link arm, ``theta = [t1 .. t9]`` (SPEC 2).

    Parameters
    ----------
    theta : 9 floats
        Parameters (default: the paper's nominal values).
    v_c : float
        Coulomb sign regularisation (rad/s).
    tau_max : 2 floats
        Actuator limits (N m).
    joint_names : 2 str
    """

    def __init__(self, theta=THETA, v_c: float = 1e-3, tau_max=TAU_MAX,
                 joint_names=('joint1', 'joint2')):
        self.name = NAME
        self.theta = np.array(as_vector('model.theta', theta, closed_form.N_PARAMS))
        self.v_c = as_scalar('model.v_c', v_c, nonnegative=True)
        names = tuple(str(n) for n in joint_names)
        if len(names) != 2 or len(set(names)) != 2 or not all(names):
            raise ValueError(f"parameter 'joints': expected 2 distinct names, got {names}")
        self.joint_names = names
        self.param_names = closed_form.PARAM_NAMES
        self.param_units = closed_form.PARAM_UNITS
        # the paper's bounds (SPEC 8): m = 0, M = 10 theta
        self.m = np.zeros(closed_form.N_PARAMS)
        self.M = 10.0 * self.theta
        inf = np.full(2, np.inf)
        self.limits = JointLimits(lower=-inf, upper=inf, velocity=inf.copy(),
                                  effort=np.array(as_vector('tau_max', tau_max, 2,
                                                            positive=True)))

    @classmethod
    def from_params(cls, p: dict) -> 'ReyesKelly':
        """Build from flat parameters ``model.theta``, ``model.v_c``, ``tau_max``, ``joints``.

        These are the ``/**`` section of ``config/paper.yaml``; absent ones take the defaults.
        """
        return cls(p.get('model.theta', THETA), p.get('model.v_c', 1e-3),
                   p.get('tau_max', TAU_MAX), p.get('joints', ('joint1', 'joint2')))

    @property
    def urdf(self) -> str:
        """The shipped URDF of this arm (CICESE physical data)."""
        return (Path(__file__).resolve().parent / 'data' / f'{NAME}.urdf').read_text()

    def Y_a(self, q, q_dot, q_r_dot, q_r_ddot) -> np.ndarray:
        return closed_form.Y(q, q_dot, q_r_dot, q_r_ddot, self.v_c)

    def Y_1(self, q, q_dot) -> np.ndarray:
        return closed_form.Y_1(q, q_dot)

    def Y_2(self, q, q_dot) -> np.ndarray:
        return closed_form.Y_2(q, q_dot, self.v_c)

    def forward_dynamics(self, q, q_dot, tau) -> np.ndarray:
        return np.array(closed_form.forward_dynamics(tuple(self.theta), q, q_dot, tau,
                                                     self.v_c))

    def H(self, q, theta=None) -> np.ndarray:
        return closed_form.H(self.theta if theta is None else theta, q)

    def g(self, q, theta=None) -> np.ndarray:
        return closed_form.g(self.theta if theta is None else theta, q)
