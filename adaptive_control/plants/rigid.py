"""A plant integrating a model's own forward dynamics by fixed-step RK4.

For a URDF model this is the **Pinocchio plant**: ``pinocchio.aba`` plus the model's viscous
and Coulomb friction (:meth:`~adaptive_control.robots.urdf.UrdfModel.forward_dynamics`). For the
closed-form two-link arm, :class:`~adaptive_control.plants.two_link.TwoLinkPlant` does the same
arithmetic as compiled scalar code and is what :func:`~adaptive_control.plants.make_plant` picks.
"""
from __future__ import annotations

import numpy as np

from .base import Plant


class RigidPlant(Plant):
    """A plant integrated by classical RK4, ``substeps`` steps per period.

    The dynamics: ``q_ddot = model.forward_dynamics(q, q_dot, tau)``.

    The smooth Coulomb term ``tanh(v / v_c)`` makes the arm stiff near ``v = 0``
    (eigenvalue about ``f_c / (v_c H_min)``); RK4 needs ``h`` times that below 2.78, hence the
    default of 10 sub-steps at 1 kHz. The integrator is explicit: raise ``substeps`` for arms
    with large Coulomb friction and small inertias.
    """

    kind = 'pinocchio'

    def _integrate(self, tau: np.ndarray, dt: float) -> None:
        f = self.model.forward_dynamics
        h = dt / self.substeps
        q, v = self.q, self.q_dot
        for _ in range(self.substeps):
            k1q, k1v = v, f(q, v, tau)
            k2q = v + 0.5 * h * k1v
            k2v = f(q + 0.5 * h * k1q, k2q, tau)
            k3q = v + 0.5 * h * k2v
            k3v = f(q + 0.5 * h * k2q, k3q, tau)
            k4q = v + h * k3v
            k4v = f(q + h * k3q, k4q, tau)
            q = q + (h / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            v = v + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        self.q, self.q_dot = q, v
