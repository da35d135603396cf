"""Baseline: Slotine & Li's composite adaptive control (1989), the paper's reference [13].

J.-J. E. Slotine and W. Li, "Composite adaptive control of robot manipulators", Automatica
25(4), 1989; Slotine & Li, *Applied Nonlinear Control* (1991), Ch. 8 (composite adaptation)
and Ch. 9 (robots). The parameters are driven by the tracking error ``s`` *and* by a
prediction error of the filtered torque model.

Filtered model (SPEC 4, the filter of Arteaga-Tang's ``Y_f``: ``W(s) = lambda_f / (s +
lambda_f)``, :class:`~adaptive_control.filters.FilteredRegressor`, with the *applied*
torque)::

    Y_f theta = tau_f,       eps = Y_f theta_hat - tau_f   (= Y_f theta_tilde)

Control and adaptation, with ``s = q_tilde_dot + Lambda q_tilde`` and ``Y_a`` of (27)::

    tau           = Y_a theta_hat - K_p s
    pi            = -Gamma^-1 (Y_a^T s + R Y_f^T eps),      Gamma = diag(gamma0), R >= 0
    theta_hat_dot = pi, except 0 where theta_hat_i is at a bound and pi_i points outward

Form implemented: the **constant-gain** composite law (the adaptation gain ``P = Gamma^-1``
fixed, the prediction-error weight ``R(t) = R I`` a constant scalar): the book's composite
law with ``P`` constant, not its bounded-gain-forgetting least-squares gain update. With the
same ``Gamma`` as Slotine-Li (:mod:`.slotine_li`; ``R = 0`` *is* Slotine-Li), the Lyapunov
function of Slotine-Li gets one more negative term::

    V     = 1/2 s^T H s + 1/2 theta_tilde^T Gamma theta_tilde
    V_dot = -s^T (K_p + D) s - R ||eps||^2     (+ a term <= 0 while the projection acts)

so ``eps`` is square-integrable and tends to zero, and under persistent excitation of ``Y_f``
``theta_tilde`` converges exponentially, at a rate that grows with ``R``. The projection is
law B's (29): the box ``[m, M]`` (:func:`.slotine_li.box_rate`).

Discretisation (the controller, :meth:`Composite.update`), over the period ``T`` ending at
this sample:

1. filters ``w_1``, ``w_2`` (first-order hold) and ``tau_f`` (zero-order hold of the applied
   torque), :class:`~adaptive_control.filters.FilteredRegressor`;
2. ``theta_hat``: the prediction term ``R Gamma^-1 Y_f^T Y_f`` is stiff for large ``R``, so it
   is taken implicitly (as law A's step 3), with ``Y_a^T s``, ``Y_f``, ``tau_f`` of the new
   sample::

       (Gamma + T R Y_f^T Y_f) theta_hat+ = Gamma theta_hat - T (Y_a^T s - R Y_f^T tau_f)

   (solved as an n x n system by the Woodbury identity, :meth:`Composite.implicit_step`; a
   contraction of the prediction part for every ``R``, the explicit Euler step of Slotine-Li
   for ``R = 0``), then ``theta_hat+ = clip(theta_hat+, m, M)``, so
   ``m <= theta_hat <= M`` holds exactly at every sample. A diverged loop (``Y_f`` not
   finite) gives a NaN estimate, so the divergence shows in the run as for the other laws;
3. ``tau`` with ``theta_hat+``.

Continuous time (:meth:`Composite.ct_rhs`): state ``x = [theta_hat | w_1 | w_2 | tau_f]``.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.linalg import LinAlgError

from ..filters import FilteredOutputs, FilteredRegressor
from ..checks import as_scalar
from ..trajectory import Reference
from ..config.schema import Param, ge, gt
from .base import AdaptiveLaw, CommonGains, default_model, law_values, per_joint, sliding_variable
from .slotine_li import box_rate, clip_box, n_at_bound


#: the law's gains (its section of the controller's schema)
PARAMETERS = (
    Param('composite.lambda_f', 'double', 'composite (Slotine-Li 1989): pole of the torque '
          'filter W(s) = lambda_f / (s + lambda_f)', '1/s', range=(0.0, 1.0e6),
          validators=(gt(0.0),), group='gains'),
    Param('composite.R', 'double', 'composite: weight R of the prediction error, theta_hat_dot '
          '= -Gamma^-1 (Y_a^T s + R Y_f^T eps)', range=(0.0, 1.0e12), validators=(ge(0.0),),
          group='gains'),
)


class Composite(FilteredOutputs, AdaptiveLaw):
    """Constant-gain composite adaptive law with box projection (module docstring).

    Signals: ``s_1 .. s_n``; ``eps_1 .. eps_n`` (prediction error); ``eps_norm``;
    ``n_at_bound``.

    Parameters
    ----------
    common : CommonGains
        ``K_p``, ``Lambda``, ``Gamma = diag(gamma0)``, ``theta_hat0`` and the bounds ``m, M``.
    model : RobotModel
        The arm (``Y_a``, ``Y_1``, ``Y_2``).
    lambda_f : float
        Pole of the torque filter ``W(s)`` (> 0, rad/s).
    R : float
        Weight of the prediction error (>= 0; 0 gives Slotine-Li).
    """

    name = 'composite'

    @staticmethod
    def _signal_names(n: int, p: int) -> tuple[str, ...]:
        return per_joint('s', n) + per_joint('eps', n) + ('eps_norm', 'n_at_bound')

    def __init__(self, common: CommonGains, model, lambda_f: float = 1.0, R: float = 1.0):
        super().__init__(common, model)
        self.filt = FilteredRegressor(model, lambda_f)
        self._set_gains(common, self.filt.lambda_f, as_scalar('composite.R', R,
                                                              nonnegative=True))
        clip_box(self._theta_hat, common.m, common.M)

    # --- parameters ------------------------------------------------------------------------
    @staticmethod
    def _validate(p: dict, model) -> tuple[CommonGains, float, float]:
        common = CommonGains.from_params(p, model)
        v = law_values(PARAMETERS, p, common)
        lambda_f, R = float(v['composite.lambda_f']), float(v['composite.R'])
        return common, lambda_f, R

    @classmethod
    def from_params(cls, p: dict, model=None) -> 'Composite':
        """Build from flat parameters: the common gains, ``composite.lambda_f`` and ``.R``."""
        model = default_model(p) if model is None else model
        common, lambda_f, R = cls._validate(p, model)
        return cls(common, model, lambda_f, R)

    def configure(self, p: dict) -> None:
        """Set new gains; ``theta_hat`` (projected onto the box) and the filters are kept."""
        self._set_gains(*self._validate(p, self.model))
        clip_box(self._theta_hat, self.common.m, self.common.M)

    def _set_gains(self, common: CommonGains, lambda_f: float, R: float) -> None:
        self.common = common
        self.filt.lambda_f = lambda_f
        self.R = R
        self._gamma_inv = 1.0 / common.gamma0

    # --- state -----------------------------------------------------------------------------
    def _reset_states(self, q: np.ndarray, q_dot: np.ndarray) -> None:
        self.filt.reset(q, q_dot)
        clip_box(self._theta_hat, self.common.m, self.common.M)

    def _sample(self, q, q_dot, ref: Reference):
        """``(s, Y_a)`` at a measurement."""
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(self.common, q, q_dot, ref)
        return s, self.model.Y_a(q, q_dot, q_r_dot, q_r_ddot)

    def _signal_values(self, s, eps, theta_hat, out: np.ndarray) -> np.ndarray:
        n = self.n
        out[:n] = s
        out[n:2 * n] = eps
        out[2 * n] = float(np.linalg.norm(eps))
        out[2 * n + 1] = n_at_bound(theta_hat, self.common.m, self.common.M)
        return out

    # --- discrete time ---------------------------------------------------------------------
    def implicit_step(self, Y_f: np.ndarray, rhs: np.ndarray, dt: float) -> np.ndarray:
        """Solve ``(Gamma + T R Y_f^T Y_f) x = rhs`` (step 2) through an n x n system.

        ``Gamma`` is diagonal and ``T R Y_f^T Y_f`` has rank n, so by the Woodbury identity
        ``x = u - Gamma^-1 Y_f^T (I / (T R) + Y_f Gamma^-1 Y_f^T)^-1 Y_f u`` with
        ``u = Gamma^-1 rhs``: an n x n solve instead of p x p (2 x 2 instead of 9 x 9 on the
        paper's arm, 7 x 7 instead of 57 x 57 on the Panda). ``R = 0``: ``x = u``. A system
        that is not finite (a diverged loop) gives NaN.
        """
        u = rhs * self._gamma_inv
        if self.R == 0.0:
            return u
        y_g = Y_f * self._gamma_inv                        # Y_f Gamma^-1
        S = y_g @ Y_f.T
        S[np.diag_indices_from(S)] += 1.0 / (dt * self.R)
        try:
            return u - y_g.T @ np.linalg.solve(S, Y_f @ u)
        except LinAlgError:                               # Y_f no longer finite
            return np.full(self.p, np.nan)

    def update(self, t: float, q, q_dot, ref: Reference, dt: float,
               tau_applied=None) -> np.ndarray:
        """Advance filters and ``theta_hat`` over ``dt`` (module docstring), return ``tau``."""
        q, q_dot = np.asarray(q, dtype=float), np.asarray(q_dot, dtype=float)
        s, Y_a = self._sample(q, q_dot, ref)
        th = self._theta_hat
        if dt > 0.0:
            Y_f = self.filt.update(dt, q, q_dot, self._held_torque(tau_applied))
            rhs = self.common.gamma0 * th - dt * (Y_a.T @ s - self.R * (Y_f.T @ self.filt.tau_f))
            th = self.implicit_step(Y_f, rhs, dt)
            self._theta_hat = th = clip_box(th, self.common.m, self.common.M)
        self._tau = tau = Y_a @ th - self.common.K_p * s
        eps = self.filt.Y_f @ th - self.filt.tau_f
        self._signal_values(s, eps, th, self._signals)
        return tau.copy()

    # --- continuous time -------------------------------------------------------------------
    def _split(self, x: np.ndarray):
        n, p = self.n, self.p
        th = x[:p]
        w_1 = x[p:p + n * p].reshape(n, p)
        w_2 = x[p + n * p:p + 2 * n * p].reshape(n, p)
        tau_f = x[p + 2 * n * p:]
        return th, w_1, w_2, tau_f

    def ct_initial(self, q, q_dot) -> np.ndarray:
        """``[theta_hat (projected), w_1 = Y_1(q, q_dot), w_2 = 0, tau_f = 0]``."""
        n, p = self.n, self.p
        x = np.zeros(p + 2 * n * p + n)
        x[:p] = clip_box(self._theta_hat.copy(), self.common.m, self.common.M)
        x[p:p + n * p] = self.model.Y_1(np.asarray(q, float), np.asarray(q_dot, float)).ravel()
        return x

    def ct_rhs(self, t: float, x: np.ndarray, q, q_dot, ref: Reference,
               apply: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(tau_applied, x_dot)`` at the state ``x = [theta_hat | w_1 | w_2 | tau_f]``."""
        th, w_1, w_2, tau_f = self._split(x)
        s, Y_a = self._sample(q, q_dot, ref)
        tau_a = apply(Y_a @ th - self.common.K_p * s)
        w1_dot, w2_dot, tauf_dot, Y_f = self.filt.derivatives(q, q_dot, w_1, w_2, tau_f, tau_a)
        pi = -(Y_a.T @ s + self.R * (Y_f.T @ (Y_f @ th - tau_f))) * self._gamma_inv
        x_dot = np.concatenate([box_rate(th, pi, self.common.m, self.common.M),
                                w1_dot.ravel(), w2_dot.ravel(), tauf_dot])
        return tau_a, x_dot

    def ct_signals(self, t: float, x: np.ndarray, q, q_dot, ref: Reference) -> np.ndarray:
        """Signals (as :meth:`signals`) at a continuous-time state."""
        th, w_1, w_2, tau_f = self._split(x)
        s, _ = self._sample(q, q_dot, ref)
        Y_f = self.filt.derivatives(q, q_dot, w_1, w_2, tau_f, np.zeros(self.n))[3]
        return self._signal_values(s, Y_f @ th - tau_f, th, np.empty(len(self.signal_names)))
