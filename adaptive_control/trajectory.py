"""The paper's desired trajectory (Section IV, SPEC 3) with analytic derivatives.

``q_d_i(t) = (k_i1 + k_i2 sin(w_i t)) (1 - exp(-k_ei t^3))``, i = 1, 2.

With ``a = k1 + k2 sin(w t)`` and ``b = 1 - e``, ``e = exp(-k_e t^3)``:
``b' = 3 k_e t^2 e``, ``b'' = (6 k_e t - 9 k_e^2 t^4) e``, so
``q_d = a b``, ``q_d_dot = a' b + a b'``, ``q_d_ddot = a'' b + 2 a' b' + a b''``;
all three vanish at t = 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .params import as_vector


class Reference(NamedTuple):
    """Desired position, velocity and acceleration at one instant (each shape (2,))."""

    q_d: np.ndarray
    q_d_dot: np.ndarray
    q_d_ddot: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """Desired trajectory of SPEC 3.

    Parameters
    ----------
    k1, k2 : sequence of float
        Offsets ``k_i1`` and amplitudes ``k_i2`` in radians.
    w : sequence of float
        Angular frequencies ``w_i`` (rad/s).
    k_e : sequence of float
        Start-up rates ``k_ei`` (s^-3), > 0.
    """

    k1: tuple[float, float]
    k2: tuple[float, float]
    w: tuple[float, float]
    k_e: tuple[float, float]

    def __post_init__(self):
        for name in ('k1', 'k2', 'w'):
            object.__setattr__(self, name, tuple(as_vector(f'trajectory.{name}',
                                                           getattr(self, name), 2)))
        object.__setattr__(self, 'k_e', tuple(as_vector('trajectory.k_e', self.k_e, 2,
                                                        positive=True)))

    @classmethod
    def from_params(cls, p: dict) -> 'Trajectory':
        """From flat parameters ``trajectory.k1_deg``, ``k2_deg`` (degrees), ``w``, ``k_e``."""
        k1 = as_vector('trajectory.k1_deg', p['trajectory.k1_deg'], 2)
        k2 = as_vector('trajectory.k2_deg', p['trajectory.k2_deg'], 2)
        return cls(k1=tuple(math.radians(v) for v in k1), k2=tuple(math.radians(v) for v in k2),
                   w=p['trajectory.w'], k_e=p['trajectory.k_e'])

    def evaluate(self, t: float) -> Reference:
        """``q_d, q_d_dot, q_d_ddot`` at time ``t`` (s); constant ``q_d(0) = 0`` for t < 0."""
        q_d = np.zeros(2)
        q_d_dot = np.zeros(2)
        q_d_ddot = np.zeros(2)
        if t <= 0.0:
            return Reference(q_d, q_d_dot, q_d_ddot)
        t2 = t * t
        for i in range(2):
            k1, k2, w, ke = self.k1[i], self.k2[i], self.w[i], self.k_e[i]
            sw, cw = math.sin(w * t), math.cos(w * t)
            a = k1 + k2 * sw
            a1 = k2 * w * cw
            a2 = -k2 * w * w * sw
            e = math.exp(-ke * t2 * t)
            b = -math.expm1(-ke * t2 * t)
            b1 = 3.0 * ke * t2 * e
            b2 = (6.0 * ke * t - 9.0 * ke * ke * t2 * t2) * e
            q_d[i] = a * b
            q_d_dot[i] = a1 * b + a * b1
            q_d_ddot[i] = a2 * b + 2.0 * a1 * b1 + a * b2
        return Reference(q_d, q_d_dot, q_d_ddot)
