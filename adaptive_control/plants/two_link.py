"""The simulated two-link arm (closed form, compiled): the ``builtin`` plant of the paper's arm.

:class:`TwoLinkPlant` implements the plant interface every arm shares
(:class:`adaptive_control.plants.Plant`) with the closed-form Reyes-Kelly dynamics.
Shared by the reference simulator and the ``sim_plant`` node, so a lock-step run through ROS
and an offline run integrate the very same numbers.

Speed: one 1 kHz period is 10 RK4 sub-steps, i.e. 40 evaluations of the dynamics, done by
:func:`~adaptive_control.robots.closed_form.rk4_hold`, plain scalar code: about 75 us per period
as Python,
about 15 us compiled by numba (:mod:`adaptive_control.jit`: the default when numba is
installed; ``ADAPTIVE_CONTROL_JIT=0`` turns it off), with bit-identical results (IEEE
arithmetic, no fast-math, the same libm). One difference: on a diverged state (``inf``) the
compiled ``math.cos`` returns NaN where Python raises ``ValueError``; the simulator treats both
as divergence.
"""
from __future__ import annotations

import numpy as np

from .. import jit
from ..robots.closed_form import rk4_hold
from ..robots.reyes_kelly import ReyesKelly
from .base import Plant

_kernel = None


def integrator():
    """Return the function that integrates one period.

    That is :func:`~adaptive_control.robots.closed_form.rk4_hold`, numba-compiled when
    :func:`adaptive_control.jit.enabled` (decided once per process).
    """
    global _kernel
    if _kernel is None:
        kernel = jit.compile_kernel(rk4_hold) or rk4_hold
        if kernel is not rk4_hold:
            # compile now (or load the cache), not inside the first period
            kernel((2.0, 0.0, 1.0) + (0.0,) * 6, 1e-3, (0.0, 0.0), 1e-4, 1,
                   0.0, 0.0, 0.0, 0.0)
        _kernel = kernel
    return _kernel


class TwoLinkPlant(Plant):
    """Two-link arm with actuator saturation, integrated by fixed-step RK4.

    Parameters
    ----------
    model : ReyesKelly
        The arm (``theta``, ``v_c``, ``tau_max``).
    q0, q_dot0 : (2,) arrays
        Initial state.
    substeps : int
        RK4 steps per call of :meth:`step`. The smooth Coulomb term ``tanh(v / v_c)`` makes
        the model stiff near ``v = 0`` (eigenvalue ~ t9 / (v_c * H_min) ~ 2e4 1/s for
        ``v_c = 1e-3``); RK4 needs ``h * 2e4 < 2.78``, hence 10 sub-steps at 1 kHz.
    saturate : bool
        Clip the commanded torque to ``[-tau_max, tau_max]``.
    """

    kind = 'builtin'

    def __init__(self, model: ReyesKelly, q0=(0.0, 0.0), q_dot0=(0.0, 0.0), substeps: int = 10,
                 saturate: bool = True):
        if not isinstance(model, ReyesKelly):
            raise TypeError(f'TwoLinkPlant needs the closed-form ReyesKelly model, got {model!r}')
        self.v_c = float(model.v_c)
        self.theta = tuple(float(v) for v in model.theta)
        self._kernel = integrator()
        super().__init__(model, q0, q_dot0, substeps, saturate)
        self._tau_max = tuple(float(v) for v in model.tau_max)

    def set_theta(self, theta) -> None:
        """Change the true parameters (e.g. a payload step) from now on."""
        theta = tuple(float(v) for v in theta)
        if len(theta) != 9 or not all(np.isfinite(theta)):
            raise ValueError(f'theta must be 9 finite numbers, got {theta}')
        self.theta = theta

    def set_effort_limits(self, tau_max) -> None:
        super().set_effort_limits(tau_max)
        self._tau_max = tuple(float(v) for v in self._tau_max)

    def apply(self, tau) -> np.ndarray:
        """Return the torque that reaches the joints for a commanded ``tau`` (saturation)."""
        t1, t2 = self._saturated(tau)
        return np.array([t1, t2])

    def _saturated(self, tau) -> tuple[float, float]:
        """``apply`` as two Python floats (``np.clip`` semantics, NaN passes through)."""
        if tau.__class__ is np.ndarray and tau.shape == (2,):
            t1, t2 = tau.tolist()             # (the usual case: the cheapest conversion)
            t1, t2 = float(t1), float(t2)
        else:
            t1, t2 = tau
            t1, t2 = float(t1), float(t2)
        if self.saturate:
            m1, m2 = self._tau_max
            # np.clip(x, -m, m) = minimum(maximum(x, -m), m); NaN stays NaN
            t1 = min(max(t1, -m1), m1) if t1 == t1 else t1
            t2 = min(max(t2, -m2), m2) if t2 == t2 else t2
        return t1, t2

    def step(self, tau, dt: float) -> np.ndarray:
        """Hold ``tau`` (after saturation) for ``dt`` seconds; return the applied torque.

        As :meth:`Plant.step <adaptive_control.plants.base.Plant.step>`, with the saturation
        in scalar code (:meth:`_saturated`, the cheapest form for two joints).
        """
        tau_t = self._saturated(tau)
        tau_a = np.array(tau_t)
        self.tau_applied = tau_a
        self._integrate(tau_t, dt)
        return tau_a

    def _integrate(self, tau, dt: float) -> None:
        """Integrate the period by the RK4 of :func:`~adaptive_control.robots.closed_form.rk4_hold`.

        Scalar code with exactly the arithmetic of
        :func:`~adaptive_control.robots.closed_form.forward_dynamics`; ``tau`` is the saturated
        torque as
        two floats.
        """
        q1, q2 = self.q.tolist()
        v1, v2 = self.q_dot.tolist()
        q1, q2, v1, v2 = float(q1), float(q2), float(v1), float(v2)   # (q may be set as ints)
        q1, q2, v1, v2 = self._kernel(self.theta, self.v_c, tau,
                                      dt / self.substeps, self.substeps, q1, q2, v1, v2)
        self.q = np.array([q1, q2])
        self.q_dot = np.array([v1, v2])
