"""The paper's desired trajectory (Section IV, SPEC 3) with analytic derivatives.

``q_d_i(t) = (k_i1 + k_i2 sin(w_i t)) (1 - exp(-k_ei t^3))``, i = 1, 2.

With ``a = k1 + k2 sin(w t)`` and ``b = 1 - e``, ``e = exp(-k_e t^3)``:
``b' = 3 k_e t^2 e``, ``b'' = (6 k_e t - 9 k_e^2 t^4) e``, so
``q_d = a b``, ``q_d_dot = a' b + a b'``, ``q_d_ddot = a'' b + 2 a' b' + a b''``;
all three vanish at t = 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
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
    _c: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ('k1', 'k2', 'w'):
            object.__setattr__(self, name, tuple(as_vector(f'trajectory.{name}',
                                                           getattr(self, name), 2)))
        object.__setattr__(self, 'k_e', tuple(as_vector('trajectory.k_e', self.k_e, 2,
                                                        positive=True)))
        (k11, k12), (k21, k22), (w1, w2), (ke1, ke2) = self.k1, self.k2, self.w, self.k_e
        # constant prefixes of the products in evaluate(), per joint (see there)
        object.__setattr__(self, '_c', (
            k11, k12, k21, k22, w1, w2, k21 * w1, k22 * w2, -k21 * w1 * w1, -k22 * w2 * w2,
            ke1, ke2, -ke1, -ke2, 3.0 * ke1, 3.0 * ke2, 6.0 * ke1, 6.0 * ke2,
            9.0 * ke1 * ke1, 9.0 * ke2 * ke2))

    @classmethod
    def from_params(cls, p: dict, n: int | None = None) -> 'Trajectory':
        """From flat parameters ``trajectory.k1_deg``, ``k2_deg`` (degrees), ``w``, ``k_e``."""
        k1 = as_vector('trajectory.k1_deg', p['trajectory.k1_deg'], 2)
        k2 = as_vector('trajectory.k2_deg', p['trajectory.k2_deg'], 2)
        return cls(k1=tuple(math.radians(v) for v in k1), k2=tuple(math.radians(v) for v in k2),
                   w=p['trajectory.w'], k_e=p['trajectory.k_e'])

    def evaluate(self, t: float) -> Reference:
        """``q_d, q_d_dot, q_d_ddot`` at time ``t`` (s); constant ``q_d(0) = 0`` for t < 0.

        The three arrays are views of one buffer of six numbers, new at every call.
        """
        out = _empty(6)
        if t <= 0.0:
            out.fill(0.0)
            return Reference(out[0:2], out[2:4], out[4:6])
        # both joints written out; the constant factors are the left-to-right prefixes of
        # the products in the module docstring's formulas, so the rounding is unchanged
        (k11, k12, k21, k22, w1, w2, kw1, kw2, kww1, kww2, ke1, ke2, nke1, nke2, ke3_1, ke3_2,
         ke6_1, ke6_2, ke9_1, ke9_2) = self._c
        t2 = t * t
        # joint 1
        sw = _sin(w1 * t)
        a = k11 + k21 * sw
        a1 = kw1 * _cos(w1 * t)         # k2 w cos(w t)
        a2 = kww1 * sw                  # -k2 w^2 sin(w t)
        x = nke1 * t2 * t               # -k_e t^3
        e = _exp(x)
        b = -_expm1(x)
        b1 = ke3_1 * t2 * e
        b2 = (ke6_1 * t - ke9_1 * t2 * t2) * e
        out[0] = a * b
        out[2] = a1 * b + a * b1
        out[4] = a2 * b + 2.0 * a1 * b1 + a * b2
        # joint 2
        sw = _sin(w2 * t)
        a = k12 + k22 * sw
        a1 = kw2 * _cos(w2 * t)
        a2 = kww2 * sw
        x = nke2 * t2 * t
        e = _exp(x)
        b = -_expm1(x)
        b1 = ke3_2 * t2 * e
        b2 = (ke6_2 * t - ke9_2 * t2 * t2) * e
        out[1] = a * b
        out[3] = a1 * b + a * b1
        out[5] = a2 * b + 2.0 * a1 * b1 + a * b2
        return Reference(out[0:2], out[2:4], out[4:6])


_empty = np.empty
_sin, _cos, _exp, _expm1 = math.sin, math.cos, math.exp, math.expm1
