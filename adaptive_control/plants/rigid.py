"""A plant integrating a model's own forward dynamics: the **Pinocchio plant**.

For a URDF model this is ``pinocchio.aba`` plus the model's viscous and smooth Coulomb friction
(:meth:`~adaptive_control.robots.urdf.UrdfModel.forward_dynamics`)::

    H(q) q_ddot = tau - n(q, q_dot) - phi(q_dot),   phi_j(v) = D_j v + f_c,j tanh(v / v_c)

For the closed-form two-link arm, :class:`~adaptive_control.plants.two_link.TwoLinkPlant` is
what :func:`~adaptive_control.plants.make_plant` picks.

**Why not plain RK4.** The friction is stiff: near ``v = 0`` its slope is ``f_c / v_c`` (``v_c
= 1e-3`` rad/s), so the arm has eigenvalues down to ``-lambda``, ``lambda ~ (f_c / v_c + D) /
H_min`` with ``H_min`` the smallest eigenvalue of ``H(q)``. Explicit RK4 is stable only for
``h lambda <= 2.78``; at the default ``h = 0.1`` ms the Panda has ``h lambda ~ 200`` (the
largest friction over the smallest eigenvalue of ``H``), arms with light wrists 300-700 (Unitree
Z1, xArm7): the integration then rings around ``v = 0`` and the arm drifts (4e-4 rad in 0.2 s on
the Panda, 0.03 rad in 0.5 s on the Z1). Sub-steps chosen from ``lambda`` instead would cost
100-350 times the work.

**What this plant does** (``integrator='imex'``, the default for a model with friction): the
IMEX Runge-Kutta method ARS(2,2,2) (Ascher, Ruuth & Spiteri 1997, section 2.6): the rigid-body
part ``a_rb = H^-1 (tau - n)`` (``pinocchio.aba`` without friction) and ``q_dot = v`` explicit,
the friction ``-H^-1 phi(v)`` implicit by an L-stable SDIRK, ``gamma = 1 - 1/sqrt(2)``,
``delta = 1 - 1 / (2 gamma)``. One step of ``h`` from ``(q0, v0)``::

    a1 = a_rb(q0, v0)
    q2 = q0 + gamma h v0
    v2 : H(q2) (v2 - w2) + gamma h phi(v2) = 0,           w2 = v0 + gamma h a1
    g2 = (v2 - w2) / (gamma h)                            # = -H(q2)^-1 phi(v2)
    a2 = a_rb(q2, v2)
    q3 = q0 + h (delta v0 + (1 - delta) v2)
    v3 : H(q3) (v3 - w3) + gamma h phi(v3) = 0,
         w3 = v0 + h (delta a1 + (1 - delta) a2 + (1 - gamma) g2)
    (q1, v1) = (q3, v3)

Second order, stable for any ``h lambda`` (the friction's modes are damped, never amplified:
the friction part is L-stable and the last stage is the solution), so ``substeps`` only sets the
accuracy of the smooth rigid-body motion. Each implicit stage is the minimum of the strictly
convex ``1/2 (v - w)^T H (v - w) + gamma h sum_j (D_j v_j^2 / 2 + f_c,j v_c log cosh(v_j /
v_c))``, found by Newton's method with a backtracking line search (:func:`friction_solve`,
compiled by numba when available), to ``1e-12 (v_c + |v_j|)``. Cost per step: two
``pinocchio.aba``, two ``pinocchio.crba`` and two solves, against RK4's four ``aba``.

``integrator='rk4'`` is the classical RK4 of ``model.forward_dynamics`` (the former default,
bit for bit), the only one for a model without a Pinocchio model, the default for an arm without
friction (no stiffness: fourth order), and for ``v_c = 0`` (the exact sign is discontinuous:
the implicit step needs the smooth one).
"""
from __future__ import annotations

import math

import numpy as np

from .. import jit
from .base import Plant

#: names accepted by ``integrator=``
INTEGRATORS = ('imex', 'rk4')
#: ARS(2,2,2)
GAMMA = 1.0 - math.sqrt(0.5)
DELTA = 1.0 - 1.0 / (2.0 * GAMMA)
#: Newton's stopping rule: last step below ``FRICTION_TOL * (v_c + |V_j|)`` in every joint
FRICTION_TOL = 1e-12
#: Newton iterations at most (never reached on a finite state: the problem is strictly convex)
FRICTION_MAXITER = 100
LOG2 = math.log(2.0)


def friction_solve(M, vhat, c, damping, coulomb, v_c, x):
    """Solve ``M (x - vhat) + c phi(x) = 0`` for ``x`` in place; return the Newton iterations.

    ``phi_j(x) = damping_j x_j + coulomb_j tanh(x_j / v_c)`` (the joints' friction), ``M`` the
    joint-space inertia (its upper triangle is read, as ``pinocchio.crba`` fills it), ``c =
    gamma h > 0``, ``v_c > 0``; ``x`` holds the initial guess. ``x`` minimises the strictly
    convex ``1/2 (x - vhat)^T M (x - vhat) + c sum_j (damping_j x_j^2 / 2 + coulomb_j v_c log
    cosh(x_j / v_c))``, hence exists and is unique; Newton's method with backtracking (Armijo)
    converges from any guess. Stops when every step is below ``FRICTION_TOL (v_c + |x_j|)``
    (a NaN input stops it too and comes out NaN). Plain scalar loops: numba compiles it.
    """
    n = x.shape[0]
    g = np.empty(n)
    d = np.empty(n)
    L = np.empty((n, n))
    trial = np.empty(n)
    it = 0
    while it < FRICTION_MAXITER:
        it += 1
        # gradient g and Hessian (lower Cholesky factor L of M + c diag(phi'))
        for i in range(n):
            s = 0.0
            for j in range(n):
                mij = M[i, j] if i <= j else M[j, i]
                s += mij * (x[j] - vhat[j])
            t = math.tanh(x[i] / v_c)
            g[i] = s + c * (damping[i] * x[i] + coulomb[i] * t)
            d[i] = c * (damping[i] + coulomb[i] / v_c * (1.0 - t * t))
        for j in range(n):
            s = M[j, j] + d[j]
            for k in range(j):
                s -= L[j, k] * L[j, k]
            L[j, j] = math.sqrt(s)
            for i in range(j + 1, n):
                s = M[j, i]
                for k in range(j):
                    s -= L[i, k] * L[j, k]
                L[i, j] = s / L[j, j]
        # Newton step d = -(L L^T)^-1 g
        for i in range(n):
            s = -g[i]
            for k in range(i):
                s -= L[i, k] * d[k]
            d[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = d[i]
            for k in range(i + 1, n):
                s -= L[k, i] * d[k]
            d[i] = s / L[i, i]
        slope = 0.0
        for i in range(n):
            slope += g[i] * d[i]
        # backtracking on the objective; near the solution rounding hides the decrease: the
        # full Newton step is taken when the predicted decrease is below the rounding of psi
        psi0 = 0.0
        alpha = 1.0
        for ls in range(61):
            y = x if ls == 0 else trial
            # psi(y) = 1/2 (y - vhat)^T M (y - vhat) + c sum_j (D_j y_j^2/2 + f_c v_c logcosh)
            quad = 0.0
            fric = 0.0
            for i in range(n):
                s = 0.0
                for j in range(n):
                    mij = M[i, j] if i <= j else M[j, i]
                    s += mij * (y[j] - vhat[j])
                quad += (y[i] - vhat[i]) * s
                a = abs(y[i] / v_c)
                logcosh = a + math.log1p(math.exp(-2.0 * a)) - LOG2
                fric += 0.5 * damping[i] * y[i] * y[i] + coulomb[i] * v_c * logcosh
            psi = 0.5 * quad + c * fric
            if ls == 0:
                psi0 = psi
                if -slope <= 1e-13 * abs(psi0):
                    for i in range(n):
                        trial[i] = x[i] + d[i]
                    break
            elif psi <= psi0 + 1e-4 * alpha * slope:
                break
            else:
                alpha *= 0.5
            for i in range(n):
                trial[i] = x[i] + alpha * d[i]
        done = True
        for i in range(n):
            step = trial[i] - x[i]
            x[i] = trial[i]
            if not abs(step) <= FRICTION_TOL * (v_c + abs(x[i])):
                done = False
        if done or not (slope == slope):
            break
    return it


def second_stage(q, v, a1, h):
    """Return ``(q2, w2, v.copy())`` of the ARS(2,2,2) step (module docstring).

    The copy of ``v`` is Newton's initial guess of ``v2``; scalar loops (numba compiles it).
    """
    n = q.shape[0]
    q2 = np.empty(n)
    w2 = np.empty(n)
    guess = np.empty(n)
    gh = GAMMA * h
    for i in range(n):
        q2[i] = q[i] + gh * v[i]
        w2[i] = v[i] + gh * a1[i]
        guess[i] = v[i]
    return q2, w2, guess


def last_stage(q, v, v2, w2, a1, a2, h):
    """Return ``(q3, w3)`` of the ARS(2,2,2) step (module docstring), given stage 2.

    ``g2 = (v2 - w2) / (gamma h)``; scalar loops (numba compiles it).
    """
    n = q.shape[0]
    q3 = np.empty(n)
    w3 = np.empty(n)
    gh = GAMMA * h
    for i in range(n):
        g2 = (v2[i] - w2[i]) / gh
        q3[i] = q[i] + h * (DELTA * v[i] + (1.0 - DELTA) * v2[i])
        w3[i] = v[i] + h * (DELTA * a1[i] + (1.0 - DELTA) * a2[i] + (1.0 - GAMMA) * g2)
    return q3, w3


_kernels = None


def friction_kernel():
    """Return :func:`friction_solve`, numba-compiled when :func:`adaptive_control.jit.enabled`."""
    return kernels()[0]


def kernels():
    """Return ``(friction_solve, second_stage, last_stage)``, compiled when numba is enabled.

    As :func:`adaptive_control.jit.enabled` decides.

    Compiled (or loaded from numba's disk cache) on the first call, not inside a period.
    """
    global _kernels
    if _kernels is None:
        solve = jit.compile_kernel(friction_solve) or friction_solve
        second = jit.compile_kernel(second_stage) or second_stage
        last = jit.compile_kernel(last_stage) or last_stage
        if solve is not friction_solve:
            z = np.zeros(2)
            solve(np.eye(2), np.ones(2), 1e-4, np.ones(2), np.ones(2), 1e-3, np.zeros(2))
            second(z, z, z, 1e-4)
            last(z, z, z, z, z, z, 1e-4)
        _kernels = (solve, second, last)
    return _kernels


class RigidPlant(Plant):
    """The Pinocchio plant: ``substeps`` steps of IMEX ARS(2,2,2) or RK4 per period.

    The dynamics: ``q_ddot = model.forward_dynamics(q, q_dot, tau)``; the integrators and why
    the default one treats the friction implicitly are in the module docstring.

    Parameters
    ----------
    model : RobotModel
        The arm. ``'imex'`` needs a URDF model's ``pin_model``, ``pin_configuration``,
        ``damping``, ``coulomb`` and ``v_c > 0``.
    q0, q_dot0 : (n,) arrays, optional
        Initial state (default zeros).
    substeps : int
        Integration steps per period.
    saturate : bool
        Clip commanded torques at ``model.tau_max``.
    integrator : {'imex', 'rk4'} or None
        None (default): ``'imex'`` when the model has a Pinocchio model, some friction
        (damping or Coulomb > 0) and ``v_c > 0``, else ``'rk4'``.

    Raises
    ------
    ValueError
        If ``integrator`` is not one of :data:`INTEGRATORS`, or is ``'imex'`` for a model it
        cannot integrate (no Pinocchio model, or ``v_c = 0``).
    """

    kind = 'pinocchio'

    def __init__(self, model, q0=None, q_dot0=None, substeps: int = 10, saturate: bool = True,
                 integrator: str | None = None):
        pinned = all(hasattr(model, a) for a in ('pin_model', 'pin_configuration', 'damping',
                                                 'coulomb', 'v_c'))
        if integrator is None:
            stiff = pinned and (np.any(np.asarray(model.damping) > 0.0)
                                or np.any(np.asarray(model.coulomb) > 0.0))
            integrator = 'imex' if stiff and float(model.v_c) > 0.0 else 'rk4'
        if integrator not in INTEGRATORS:
            raise ValueError(f"parameter 'integrator': {integrator!r} is not one of "
                             f'{", ".join(INTEGRATORS)}')
        if integrator == 'imex':
            if not pinned:
                raise ValueError(f"parameter 'integrator': 'imex' needs a URDF model (Pinocchio),"
                                 f' robot {getattr(model, "name", "?")!r} has none')
            if not float(model.v_c) > 0.0:
                raise ValueError("parameter 'integrator': 'imex' needs v_c > 0 (a smooth "
                                 f'Coulomb sign), got v_c = {model.v_c}')
            import pinocchio as pin  # (lazy: the plant of a URDF model only)
            self._pin = pin
            self._data = model.pin_model.createData()
            self._damping = np.array(model.damping, dtype=float)
            self._coulomb = np.array(model.coulomb, dtype=float)
            self._v_c = float(model.v_c)
            self._solve, self._second_stage, self._last_stage = kernels()
        self.integrator = integrator
        super().__init__(model, q0, q_dot0, substeps, saturate)

    def _integrate(self, tau: np.ndarray, dt: float) -> None:
        if self.integrator == 'imex':
            self._integrate_imex(tau, dt)
        else:
            self._integrate_rk4(tau, dt)

    def _integrate_imex(self, tau: np.ndarray, dt: float) -> None:
        """``substeps`` ARS(2,2,2) steps (module docstring)."""
        pin, model, data = self._pin, self.model.pin_model, self._data
        cfg = self.model.pin_configuration
        solve, second_stage, last_stage = self._solve, self._second_stage, self._last_stage
        damping, coulomb, v_c = self._damping, self._coulomb, self._v_c
        h = dt / self.substeps
        gh = GAMMA * h
        tau = np.array(tau, dtype=float)
        q, v = np.array(self.q, dtype=float), np.array(self.q_dot, dtype=float)
        for _ in range(self.substeps):
            a1 = pin.aba(model, data, cfg(q), v, tau)
            q2, w2, v2 = second_stage(q, v, a1, h)          # v2: Newton's initial guess
            c2 = cfg(q2)
            solve(pin.crba(model, data, c2), w2, gh, damping, coulomb, v_c, v2)
            a2 = pin.aba(model, data, c2, v2, tau)
            q3, w3 = last_stage(q, v, v2, w2, a1, a2, h)
            v3 = v2.copy()
            solve(pin.crba(model, data, cfg(q3)), w3, gh, damping, coulomb, v_c, v3)
            q, v = q3, v3
        self.q, self.q_dot = q, v

    def _integrate_rk4(self, tau: np.ndarray, dt: float) -> None:
        """``substeps`` classical RK4 steps of ``model.forward_dynamics``."""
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
