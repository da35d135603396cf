"""One study run: its frozen configuration, its hash key, and its result.

A :class:`RunConfig` names everything a run depends on (law, robot, plant, rate or continuous
time, saturation, duration, noise and its seed, payload, delay, friction, gain overrides).
:func:`execute` runs it through :func:`adaptive_control.simulate.simulate` and returns a
JSON-able result::

    {'key': ..., 'config': {...}, 'metrics': {...}, 'series': {...}, 'meta': {...}}

- ``metrics``: :func:`adaptive_control.compare.metrics.compute` of the run (true states when
  the sensor is noisy), plus ``diverged_at_s`` (= ``unstable_at_s``: first time the state is
  non-finite or ``|q_tilde| >= pi``; ``None`` if stable), the time-weighted RMS torques
  ``tau_j_rms_Nm`` and their normalised forms (below), and, for a payload step,
  :func:`reidentification` times;
- ``series``: a few signals downsampled to at most :data:`SERIES_POINTS` samples (``t``,
  ``q_tilde_deg`` per joint, ``theta_rel`` = ``||theta_hat - theta|| / ||theta||`` against the
  true parameters of that moment, ``tau`` per joint) for the plots;
- ``meta``: wall time and the simulator's meta (not part of what is compared between
  executions: everything else is deterministic).

Normalised torque: ``tau_rms_norm = sqrt(mean_j (rms(tau_j) / tau_max_j)^2)`` and
``tau_peak_norm = max_j peak|tau_j| / tau_max_j`` of the commanded torque (the ``applied``
forms after saturation): one number per run with which to compare laws "at the same torque".

Sampled runs integrate the plant with RK4 steps of at most 0.1 ms, by the rule of
:func:`adaptive_control.simulate.plant_substeps` (``substeps = ceil(10000 Hz / rate)``: 10 at
1 kHz as the paper's set-up, 1 at 10 kHz and above), the same as ``adaptive-control
simulate``, so a run of a study and the same run simulated alone are the same numbers.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

#: Bumped whenever a change of code changes results: it is part of every key.
ENGINE_VERSION = 2
#: Maximum number of samples of each downsampled series.
SERIES_POINTS = 400
#: Relative parameter error (||theta_hat - theta_new|| / ||theta_new||) counted as re-identified
#: (and a looser one, also reported).
REID_THETA_TOL = 0.05
REID_THETA_TOL_LOOSE = 0.2
#: Tracking recovery: max |q_tilde_j| back within this factor of its level over [t_c - 1, t_c).
REID_TRACK_FACTOR = 2.0


@dataclass(frozen=True)
class RunConfig:
    """Everything one run depends on (its hash is the cache key).

    Attributes
    ----------
    law : str
        A law of :data:`adaptive_control.laws.LAW_NAMES`.
    robot, plant : str
        Robot name or URDF path; plant kind (``builtin``, ``pinocchio``, ``mujoco``).
    rate : float
        Controller rate (Hz); in continuous time the output sampling rate.
    continuous : bool
        Plant and law in one ODE solve (no perturbation possible).
    saturate : bool
        Actuator limits on.
    duration : float
        Simulated seconds.
    seed, sigma_q, sigma_q_dot : int, float, float
        Measurement noise (rad, rad/s standard deviations) and its seed.
    payload_mass, payload_r, payload_time : float
        Point mass (kg) on the last link at ``r`` (m) from its joint, from ``payload_time`` (s).
    delay : int
        Actuator delay (samples).
    stribeck : float
        Unmodelled Stribeck friction peak as a fraction of the effort limits.
    gains : tuple of (str, value)
        Overrides of the controller parameters (flat names, e.g. ``yao_tomizuka.delta``),
        sorted by name; ``K_p_scale`` multiplies ``K_p``.
    """

    law: str
    robot: str = 'reyes_kelly'
    plant: str = 'builtin'
    rate: float = 1000.0
    continuous: bool = False
    saturate: bool = True
    duration: float = 10.0
    seed: int = 0
    sigma_q: float = 0.0
    sigma_q_dot: float = 0.0
    payload_mass: float = 0.0
    payload_r: float = 0.1
    payload_time: float = 5.0
    delay: int = 0
    stribeck: float = 0.0
    gains: tuple = field(default=())

    def __post_init__(self):
        """Check the values (one error naming the field) and normalise ``gains``."""
        from ..laws import LAW_NAMES

        if self.law not in LAW_NAMES:
            raise ValueError(f"unknown law {self.law!r}; choose from {', '.join(LAW_NAMES)}")
        for name in ('rate', 'duration'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {v!r}')
        for name in ('sigma_q', 'sigma_q_dot', 'payload_mass', 'payload_r', 'stribeck',
                     'payload_time'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {v!r}')
        if int(self.delay) != self.delay or self.delay < 0:
            raise ValueError(f'delay must be a whole number of samples >= 0, got {self.delay}')
        if self.continuous and self.perturbed:
            raise ValueError('continuous time takes no noise, payload, delay or friction')
        gains = tuple(sorted((str(k), _frozen(v)) for k, v in dict(self.gains).items()))
        object.__setattr__(self, 'gains', gains)

    @property
    def perturbed(self) -> bool:
        """Whether the plant is wrapped (noise, payload, delay or friction)."""
        return bool(self.sigma_q or self.sigma_q_dot or self.payload_mass or self.delay
                    or self.stribeck)

    def as_dict(self) -> dict:
        """Return the fields as a JSON-able dict (``gains`` as a dict)."""
        d = dataclasses.asdict(self)
        d['gains'] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.gains}
        return d

    def key(self) -> str:
        """Return the hash key: SHA-256 of the fields, the default parameters and the version.

        The default parameters are those :func:`adaptive_control.simulate.load_setup` gives for
        the robot (``config/paper.yaml`` or ``config/arm.yaml``), so an edited config file
        changes every key; so does a change of the metrics' definitions
        (:func:`metrics_digest`: a cached result never lacks a metric the code now computes,
        e.g. the verdict); any other change of code that changes results must bump
        :data:`ENGINE_VERSION`.
        """
        doc = json.dumps({'engine': ENGINE_VERSION, 'defaults': defaults_digest(self.robot),
                          'metrics': metrics_digest(), **self.as_dict()}, sort_keys=True,
                         separators=(',', ':'))
        return hashlib.sha256(doc.encode()).hexdigest()[:24]

    def label(self) -> str:
        """Return a short human-readable description."""
        mode = 'continuous' if self.continuous else f'{self.rate:g} Hz'
        parts = [self.law, mode, 'sat' if self.saturate else 'no sat']
        if self.plant != 'builtin':
            parts.append(self.plant)
        if self.sigma_q or self.sigma_q_dot:
            parts.append(f'noise {self.sigma_q:g}/{self.sigma_q_dot:g} seed {self.seed}')
        if self.payload_mass:
            parts.append(f'payload {self.payload_mass:g} kg')
        if self.delay:
            parts.append(f'delay {self.delay}')
        if self.stribeck:
            parts.append(f'stribeck {self.stribeck:g}')
        parts += [f'{k}={v}' for k, v in self.gains]
        return ', '.join(parts)


_DIGESTS: dict = {}


def defaults_digest(robot: str) -> str:
    """Return a hash of the default controller and plant parameters of ``robot``."""
    if robot not in _DIGESTS:
        from ..simulate import load_setup

        doc = json.dumps(load_setup(None, robot), sort_keys=True, default=str)
        _DIGESTS[robot] = hashlib.sha256(doc.encode()).hexdigest()[:16]
    return _DIGESTS[robot]


def metrics_digest() -> str:
    """Return a hash of the metrics' definitions, ``compare.metrics.METRIC_NOTES``.

    The notes name every family of metrics :func:`~adaptive_control.compare.metrics.compute`
    gives and say how it is defined, so a metric added or redefined there changes every key.
    """
    from ..compare.metrics import METRIC_NOTES

    doc = json.dumps(sorted(METRIC_NOTES.items()))
    return hashlib.sha256(doc.encode()).hexdigest()[:16]


def config_from_dict(d: dict) -> RunConfig:
    """Inverse of :meth:`RunConfig.as_dict`."""
    return RunConfig(**{**d, 'gains': tuple(dict(d.get('gains', {})).items())})


def _frozen(v):
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(float(x) for x in v)
    return float(v)


def _controller_params(cfg: RunConfig, p_ctrl: dict) -> dict:
    params = dict(p_ctrl)
    for name, value in cfg.gains:
        if name == 'K_p_scale':
            params['K_p'] = [float(v) * float(value) for v in params['K_p']]
            continue
        if name not in params:
            raise ValueError(f'gain override {name!r}: no such controller parameter')
        params[name] = list(value) if isinstance(value, tuple) else value
    return params


def execute(cfg: RunConfig) -> dict:
    """Run ``cfg`` and return its result (module docstring); deterministic but for ``meta``."""
    from ..compare import metrics as metrics_mod
    from ..timebase import period_ns, seconds
    from ..plants import make_plant
    from ..config.robot import robot_model
    from ..simulate import load_setup, plant_substeps, simulate
    from ..trajectory import Trajectory
    from .perturb import StudyPlant, payload_theta

    wall = time.perf_counter()
    robot = cfg.robot
    p_ctrl, p_plant = load_setup(None, robot)
    params = _controller_params(cfg, p_ctrl)
    model = robot_model(robot, p_plant)
    if 'trajectory.k1_deg' in params or model.name == 'reyes_kelly':
        traj = Trajectory.from_params(params, model.n)
    else:
        traj = Trajectory.default_for(model)
    theta0 = np.array(model.theta, dtype=float)
    theta_after = None
    if cfg.continuous:
        plant = 'builtin'
        wrapper = None
    else:
        sub = plant_substeps(cfg.rate, p_plant)
        inner = make_plant(cfg.plant, model, None, None, substeps=sub, saturate=cfg.saturate)
        payload = None
        if cfg.payload_mass:
            theta_after = payload_theta(theta0, cfg.payload_mass, cfg.payload_r)
            payload = (cfg.payload_time, theta_after)
        wrapper = StudyPlant(inner, traj, seconds(period_ns(cfg.rate)), delay=cfg.delay,
                             stribeck=cfg.stribeck, payload=payload, sigma_q=cfg.sigma_q,
                             sigma_q_dot=cfg.sigma_q_dot, seed=cfg.seed)
        plant = wrapper
    run = simulate(cfg.law, params, cfg.duration, cfg.rate, saturate=cfg.saturate,
                   continuous=cfg.continuous, plant_params=p_plant, robot=model, plant=plant,
                   trajectory=traj)
    if wrapper is not None and (cfg.sigma_q or cfg.sigma_q_dot):
        q, v = wrapper.true_states(run.t.size)
        lost = ~np.isfinite(run.q)
        q[lost], v[lost] = np.nan, np.nan
        run.q, run.q_dot = q, v
    # (config/arm.yaml gives gamma0 as one number for every parameter; the metrics' helper
    # wants lists)
    gains = {k: np.atleast_1d(params[k]).tolist() for k in ('gamma0', 'arteaga_tang.gamma_d')
             if k in params}
    m = metrics_mod.compute(run, **metrics_mod.compute_kwargs_from_params({**params, **gains}))
    m.update(torque_metrics(run))
    m['diverged_at_s'] = m['unstable_at_s']
    theta_t = np.broadcast_to(theta0, run.theta_hat.shape).copy()
    if theta_after is not None:
        theta_t[run.t >= cfg.payload_time - 1e-12] = theta_after
        m.update(reidentification(run, theta_t, cfg.payload_time))
    series = _series(run, theta_t)
    meta = {k: v for k, v in run.meta.items() if isinstance(v, (str, int, float, bool))
            or v is None}
    meta['wall_s'] = time.perf_counter() - wall
    return {'key': cfg.key(), 'config': cfg.as_dict(), 'metrics': _clean(m), 'series': series,
            'meta': _clean(meta)}


def torque_metrics(run) -> dict:
    """RMS torques (time-weighted, zero-order hold) per joint and the normalised forms."""
    t = np.asarray(run.t, dtype=float)
    w = np.append(np.diff(t), np.median(np.diff(t))) if t.size > 1 else np.ones(1)
    tau_max = np.asarray(run.tau_max, dtype=float)
    out = {}
    for kind, arr in (('', run.tau), ('applied_', run.tau_applied)):
        arr = np.asarray(arr, dtype=float)
        ok = np.all(np.isfinite(arr), axis=1)
        rms = []
        peak = []
        for j in range(arr.shape[1]):
            x = arr[ok, j]
            r = math.sqrt(float(np.sum(w[ok] * x * x) / np.sum(w[ok]))) if x.size else None
            out[f'tau_{kind}{j + 1}_rms_Nm'] = r
            rms.append(np.nan if r is None else r / tau_max[j])
            peak.append(np.max(np.abs(x)) / tau_max[j] if x.size else np.nan)
        out[f'tau_{kind}rms_norm'] = float(math.sqrt(np.mean(np.square(rms))))
        out[f'tau_{kind}peak_norm'] = float(np.max(peak))
    return out


def reidentification(run, theta_t: np.ndarray, t_change: float) -> dict:
    """Re-identification after a payload step at ``t_change`` (module constants as tolerances).

    ``reid_theta_s``: time after the change until ``||theta_hat - theta_new|| / ||theta_new||``
    is at most :data:`REID_THETA_TOL` and stays so to the end (``None``: never),
    ``reid_theta_loose_s`` the same for :data:`REID_THETA_TOL_LOOSE`;
    ``reid_track_s``: time after the change until every ``|q_tilde_j|`` is within
    :data:`REID_TRACK_FACTOR` times its maximum over ``[t_change - 1, t_change)`` (at least
    0.01 deg) and stays so; ``theta_rel_before`` (at the change, against the old theta) and
    ``theta_rel_end`` (against the new one).
    """
    t = np.asarray(run.t, dtype=float)
    rel = np.linalg.norm(run.theta_hat - theta_t, axis=1) / np.linalg.norm(theta_t, axis=1)
    after = t >= t_change - 1e-12
    before = (t >= t_change - 1.0) & ~after
    qt = np.abs(np.asarray(run.q_tilde, dtype=float))
    level = np.maximum(np.nanmax(qt[before], axis=0) if before.any() else 0.0,
                       math.radians(0.01))
    out = {'reid_theta_tol': REID_THETA_TOL, 'reid_track_factor': REID_TRACK_FACTOR,
           'theta_rel_before': _at(rel, before, -1), 'theta_rel_end': _at(rel, after, -1)}
    with np.errstate(invalid='ignore'):
        out['reid_theta_s'] = _settle(t, rel <= REID_THETA_TOL, after, t_change)
        out['reid_theta_loose_s'] = _settle(t, rel <= REID_THETA_TOL_LOOSE, after, t_change)
        ok = np.all(qt <= REID_TRACK_FACTOR * level, axis=1)
    out['reid_track_s'] = _settle(t, ok, after, t_change)
    return out


def _at(x, mask, i):
    sel = x[mask]
    return float(sel[i]) if sel.size and np.isfinite(sel[i]) else None


def _settle(t, ok, after, t_change):
    """First time (after ``t_change``) from which ``ok`` holds to the end, minus ``t_change``."""
    idx = np.nonzero(after)[0]
    if idx.size == 0 or not ok[idx[-1]]:
        return None
    bad = idx[~ok[idx]]
    first = idx[0] if bad.size == 0 else bad[-1] + 1
    return float(t[first] - t_change)


def _series(run, theta_t) -> dict:
    t = np.asarray(run.t, dtype=float)
    step = max(1, int(math.ceil(t.size / SERIES_POINTS)))
    sel = slice(0, t.size, step)
    rel = np.linalg.norm(run.theta_hat - theta_t, axis=1) / np.linalg.norm(theta_t, axis=1)
    return {'t': _list(t[sel]), 'q_tilde_deg': _list(np.degrees(run.q_tilde[sel])),
            'theta_rel': _list(rel[sel]), 'tau': _list(np.asarray(run.tau)[sel])}


def _list(a):
    a = np.asarray(a, dtype=float)
    out = np.where(np.isfinite(a), a, np.nan).round(8).tolist()
    return _clean(out)


def _clean(v):
    """Non-finite floats to None, numpy scalars to Python (strict JSON)."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
