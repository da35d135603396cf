"""The filtered regressor ``Y_f = W(s) Y`` and torque ``tau_f = W(s) tau`` for any model (SPEC 4).

``W(s) = lambda_f / (s + lambda_f)``. Writing ``tau = d/dt(Y_1 theta) + Y_2 theta``
(:class:`~adaptive_control.robots.RobotModel`), the filtered regressor needs no
acceleration::

    Y_f = lambda_f (Y_1 - w_1) + w_2,     w_1 = W(s) Y_1,  w_1(0) = Y_1(q(0), q_dot(0)),
                                          w_2 = W(s) Y_2,  w_2(0) = 0
    tau_f = W(s) tau,                     tau_f(0) = 0

and ``Y_f theta = tau_f`` holds for every torque history. ``tau`` is the torque actually
applied (after saturation), else the prediction error is biased whenever an actuator
saturates.

Discretisation (exact first-order steps): the plant holds the torque over a period, so
``tau_f`` takes the exact zero-order-hold step ``x+ = e x + (1 - e) tau`` with
``e = exp(-lambda_f T)``; ``Y_1`` and ``Y_2`` vary continuously between samples, so ``w_1``
and ``w_2`` take the exact first-order-hold step (:func:`~.robots.closed_form.hold_weights`),
which keeps ``Y_f theta = tau_f`` to O(T^2) instead of O(T).

This is the matrix form, for any n and p; the two-link arm has a scalar form with the same
arithmetic in :class:`adaptive_control.robots.closed_form.FilteredRegressor`.
"""
from __future__ import annotations

import numpy as np

from .robots.closed_form import hold_weights
from .checks import as_scalar


class FilteredRegressor:
    """``Y_f`` and ``tau_f`` of a model, sampled (SPEC 4; module docstring).

    Parameters
    ----------
    model : RobotModel
        Supplies ``Y_1``, ``Y_2`` and the shapes (n x p).
    lambda_f : float
        Filter bandwidth (rad/s), > 0.

    Attributes
    ----------
    Y_f : (n, p) array
        Filtered regressor at the last sample.
    w_1, w_2 : (n, p) arrays
        Filter states.
    tau_f : (n,) array
        Filtered applied torque.
    """

    def __init__(self, model, lambda_f: float):
        self.model = model
        self.lambda_f = as_scalar('lambda_f', lambda_f, positive=True)
        n, p = model.n, model.p
        self.Y_f = np.zeros((n, p))
        self.w_1 = np.zeros((n, p))
        self.w_2 = np.zeros((n, p))
        self.tau_f = np.zeros(n)
        self._Y_1 = np.zeros((n, p))
        self._Y_2 = np.zeros((n, p))

    def reset(self, q, q_dot) -> np.ndarray:
        """Set the initial conditions at a first sample; return ``Y_f`` (zero) there."""
        self._Y_1 = self.model.Y_1(q, q_dot)
        self._Y_2 = self.model.Y_2(q, q_dot)
        self.w_1 = self._Y_1.copy()
        self.w_2 = np.zeros_like(self._Y_2)
        self.tau_f = np.zeros(self.model.n)
        self.Y_f = self.lambda_f * (self._Y_1 - self.w_1) + self.w_2
        return self.Y_f

    def update(self, dt: float, q, q_dot, tau_applied) -> np.ndarray:
        """Advance over the last period ``dt`` to the new sample ``(q, q_dot)``.

        ``tau_applied`` is the torque that acted during that period. Returns ``Y_f``.
        """
        Y_1, Y_2 = self.model.Y_1(q, q_dot), self.model.Y_2(q, q_dot)
        lf = self.lambda_f
        if dt > 0.0:
            e, w0, w1 = hold_weights(lf, dt)
            self.w_1 = e * self.w_1 + (lf * w0) * self._Y_1 + (lf * w1) * Y_1
            self.w_2 = e * self.w_2 + (lf * w0) * self._Y_2 + (lf * w1) * Y_2
            self.tau_f = e * self.tau_f + (1.0 - e) * np.asarray(tau_applied, dtype=float)
        self._Y_1, self._Y_2 = Y_1, Y_2
        self.Y_f = lf * (Y_1 - self.w_1) + self.w_2
        return self.Y_f

    def derivatives(self, q, q_dot, w_1, w_2, tau_f, tau_applied):
        """Continuous time: ``(w_1_dot, w_2_dot, tau_f_dot, Y_f)`` at given filter states."""
        Y_1, Y_2 = self.model.Y_1(q, q_dot), self.model.Y_2(q, q_dot)
        lf = self.lambda_f
        return (lf * (Y_1 - w_1), lf * (Y_2 - w_2),
                lf * (np.asarray(tau_applied, dtype=float) - tau_f), lf * (Y_1 - w_1) + w_2)


class FilteredOutputs:
    """Mixin of a law that filters with a :class:`FilteredRegressor` held as ``self.filt``.

    Gives the filtered regressor and torque of the last sample, as copies.
    """

    filt: FilteredRegressor

    @property
    def Y_f(self) -> np.ndarray:
        """Filtered regressor at the last sample (a copy)."""
        return self.filt.Y_f.copy()

    @property
    def tau_f(self) -> np.ndarray:
        """Filtered applied torque at the last sample (a copy)."""
        return self.filt.tau_f.copy()
