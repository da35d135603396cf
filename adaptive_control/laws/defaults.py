"""Default gains for an arm from the arm itself and the controller's sample rate (ROS-free).

``config/arm.yaml`` gives every arm but the paper's bandwidths and the paper's adaptation
gain; :func:`derive` turns them into gains that fit this arm *at this sample period* ``T``.
The two places where a sampled loop breaks down are each kept a fixed distance from its
limit (docs/theory.md, "Default gains of a new arm"):

Feedback, ``-K_p s`` (paper (3)).
    ``K_p,i = bandwidth.K_p / (H(home)^-1)_ii`` (the inertia joint ``i`` sees with the other
    joints free). Held over one period, ``-K_p s`` changes ``s`` by ``-T H^-1 K_p s``: a mode
    of ``H^-1 K_p`` with eigenvalue ``lambda`` decays by ``1 - T lambda`` per sample, flips
    sign every sample once ``T lambda > 1`` and diverges beyond 2. The largest ``lambda`` over
    the trajectory (the smallest effective inertia against its gain, :func:`feedback_step`)
    is kept at ``T lambda <=`` :data:`FEEDBACK_STEP` (0.5) by scaling ``K_p`` down where
    needed; likewise ``T Lambda_i <= 0.5``. At 1 kHz this is 500 rad/s: the shipped arms
    (``T lambda`` 0.13 - 0.14) keep their ``K_p``; at 100 Hz it binds.
Adaptation, ``theta_hat_dot = -Gamma^-1 Y_a^T s`` (paper (6)).
    Through ``tau = Y_a theta_hat`` the estimate closes a second loop: linearised,
    ``H s_dot = -K_p s - Y_a theta_tilde``, ``theta_tilde_dot = -Gamma^-1 Y_a^T s``, a mass on
    a spring of stiffness ``Y_a Gamma^-1 Y_a^T``, i.e. a mode at ``omega_theta =
    sqrt(lambda_max(H^-1 Y_a Gamma^-1 Y_a^T))``. ``Gamma^-1`` is in parameter units, so the
    same ``gamma = 0.1`` gives the paper's arm (links of kg, Y_a of order 1) ``omega_theta ~
    150`` rad/s and a hobby arm (links of 0.1 kg: ``H`` 1e-5 kg m^2 at the wrist, 1e4 times
    smaller) ``~1e4`` rad/s, far beyond the Nyquist frequency ``pi / T``: the torque flips sign
    every sample. :func:`adaptation_frequency` measures ``omega_theta`` on the arm's
    trajectory (median over :data:`SAMPLES` points of ``q_d``, ``q_d_dot``, ``q_d_ddot``, the
    regressor's magnitude where the arm runs); ``gamma`` is multiplied by ``(omega_theta T /
    c)^2`` when ``omega_theta T > c`` (a larger ``gamma`` is a slower adaptation; it scales
    ``omega_theta^2`` by ``1 / gamma``), with ``c =`` :data:`ADAPTATION_NYQUIST_FRACTION`
    ``pi`` (0.7 of the Nyquist frequency). Measured on a 6-joint hobby arm at 1 kHz (Pinocchio
    plant, 3 s): chatter from ``omega_theta T ~ 3.1`` up (``gamma = 0.5``), not below
    (``gamma = 1``: 0.8 % of the wrist torque's power above 50 Hz); the Panda runs at
    ``omega_theta T = 2.15`` with 0.24 %, so the factor 0.7 leaves it, and every arm of that
    kind, at the paper's ``gamma``.

The paper's arm keeps ``config/paper.yaml`` (explicit gains, none derived).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..trajectory import Trajectory

#: largest ``T lambda_max(H^-1 K_p)`` and ``T Lambda_i`` of the defaults
FEEDBACK_STEP = 0.5
#: largest ``omega_theta T / pi`` of the defaults (the adaptive mode against Nyquist)
ADAPTATION_NYQUIST_FRACTION = 0.7
#: trajectory points over which the arm is measured (evenly over ``[0, DURATION]``)
SAMPLES = 101
#: seconds of trajectory measured (the start-up and several periods of every joint)
DURATION = 10.0


@dataclass(frozen=True)
class DerivedGains:
    """Gains of :func:`derive` and the numbers behind them.

    Attributes
    ----------
    K_p, Lambda : (n,) arrays
        Feedback gains.
    gamma0 : (p,) array
        Adaptation gains ``gamma_i(0)`` (every entry the same: one factor on the given one).
    feedback_step : float
        ``T lambda_max(H^-1 K_p)`` over the trajectory, after the cap.
    omega_theta : float
        Adaptive mode (rad/s) with the *given* gamma, and ``omega_theta_final`` with the
        derived one.
    gamma_factor, K_p_factor : float
        What the rule multiplied the given ``gamma`` and the bandwidth ``K_p`` by (1: kept).
    """

    K_p: np.ndarray
    Lambda: np.ndarray
    gamma0: np.ndarray
    feedback_step: float
    omega_theta: float
    omega_theta_final: float
    gamma_factor: float
    K_p_factor: float


def _states(model, trajectory, samples: int = SAMPLES, duration: float = DURATION):
    """``(q_d, q_d_dot, q_d_ddot)`` at ``samples`` times of ``trajectory``."""
    out = []
    for t in np.linspace(0.0, duration, samples):
        r = trajectory.evaluate(float(t))
        out.append((np.asarray(r.q_d, float), np.asarray(r.q_d_dot, float),
                    np.asarray(r.q_d_ddot, float)))
    return out


def _inv_sqrt(H):
    """``L^-1`` of the Cholesky factor ``H = L L^T``."""
    return np.linalg.inv(np.linalg.cholesky(H))


def feedback_step(model, K_p, states, period: float) -> float:
    """Return ``T max lambda_max(H(q_d)^-1 K_p)`` over the trajectory ``states``."""
    worst = 0.0
    for q, _, _ in states:
        Li = _inv_sqrt(model.H(q))  # noqa: N806 (L^-1)
        worst = max(worst, float(np.linalg.eigvalsh(Li @ (np.asarray(K_p)[:, None] * Li.T))
                                 .max()))
    return period * worst


def adaptation_frequency(model, gamma, states) -> float:
    """Return ``omega_theta`` (rad/s): median of ``sqrt(lambda_max(H^-1 Y_a G^-1 Y_a^T))``.

    ``Y_a`` at ``(q_d, q_d_dot, q_d_dot, q_d_ddot)`` (the control regressor where the arm
    tracks), ``G = diag(gamma)``.
    """
    g_inv = 1.0 / np.asarray(gamma, dtype=float)
    vals = []
    for q, v, a in states:
        Li = _inv_sqrt(model.H(q))  # noqa: N806 (L^-1)
        B = Li @ model.Y_a(q, v, v, a)                    # noqa: N806 (a matrix)
        vals.append(float(np.linalg.eigvalsh((B * g_inv) @ B.T).max()))
    return math.sqrt(max(float(np.median(vals)), 0.0))


def derive(model, rate: float, *, bandwidth_K_p: float, bandwidth_Lambda, gamma0,  # noqa: N803
           trajectory=None, K_p=None, Lambda=None) -> DerivedGains:
    """Return the default gains of ``model`` at the controller rate ``rate`` (Hz).

    Parameters
    ----------
    model : RobotModel
        The arm.
    rate : float
        Controller rate (Hz), ``T = 1 / rate``.
    bandwidth_K_p : float
        ``K_p,i = bandwidth_K_p / (H(home)^-1)_ii`` before the sampling cap (rad/s).
    bandwidth_Lambda : float or (n,) array
        ``Lambda`` before the sampling cap (rad/s).
    gamma0 : float or (p,) array
        The adaptation gain to start from (``config/arm.yaml``: the paper's 0.1).
    trajectory : Trajectory, optional
        Where the arm runs (default :meth:`Trajectory.default_for` the model).
    K_p, Lambda : arrays, optional
        Given gains: kept as they are (only the others are derived).

    Raises
    ------
    ValueError
        A rate or gain that is not finite and positive.
    """
    rate = float(rate)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"parameter 'rate': must be a finite number > 0, got {rate}")
    T = 1.0 / rate
    n, p = model.n, model.p
    traj = trajectory if trajectory is not None else Trajectory.default_for(model)
    states = _states(model, traj)
    k_factor = 1.0
    if K_p is None:
        K_p = float(bandwidth_K_p) / np.diag(np.linalg.inv(model.H(model.home)))
        step = feedback_step(model, K_p, states, T)
        if step > FEEDBACK_STEP:
            k_factor = FEEDBACK_STEP / step
            K_p = K_p * k_factor
    K_p = np.asarray(K_p, dtype=float)
    step = feedback_step(model, K_p, states, T)
    if Lambda is None:
        Lambda = np.minimum(np.broadcast_to(np.asarray(bandwidth_Lambda, float), (n,)),
                            FEEDBACK_STEP / T)
    gamma = np.broadcast_to(np.asarray(gamma0, dtype=float), (p,)).copy()
    omega = adaptation_frequency(model, gamma, states)
    limit = ADAPTATION_NYQUIST_FRACTION * math.pi / T
    g_factor = (omega / limit) ** 2 if omega > limit else 1.0
    gamma = gamma * g_factor
    return DerivedGains(K_p=K_p, Lambda=np.asarray(Lambda, dtype=float).copy(), gamma0=gamma,
                        feedback_step=step, omega_theta=omega,
                        omega_theta_final=omega / math.sqrt(g_factor), gamma_factor=g_factor,
                        K_p_factor=k_factor)


__all__ = ['ADAPTATION_NYQUIST_FRACTION', 'DerivedGains', 'FEEDBACK_STEP', 'adaptation_frequency',
           'derive', 'feedback_step']
