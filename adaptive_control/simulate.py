"""Reference closed-loop simulator of an arm and one adaptive law, without ROS.

The arm is any :class:`~adaptive_control.robots.RobotModel`. Two modes:

- **sampled** (default, the controller at ``rate`` Hz): exactly the protocol of the ROS graph
  in lock-step -- at sample ``k`` (stamp ``k * period_ns``) the law sees ``(q, q_dot)`` and the
  torque applied during the previous period, returns ``tau``; the plant holds ``tau`` (after
  saturation) for one period, integrated by the plant (for the paper's arm by default the
  compiled closed form, :class:`~adaptive_control.plants.two_link.TwoLinkPlant`). A lock-step
  run through ROS reproduces these numbers to round-off.
- **continuous**: plant and law states in one ``scipy.integrate.solve_ivp`` (the paper's
  simulation as published); the output is sampled at ``rate``. The plant is the model's own
  forward dynamics.

The plant of the sampled mode is one of :data:`~adaptive_control.plants.PLANT_KINDS`
(``builtin``: the model's own dynamics; ``pinocchio``; ``mujoco``), saturating at the arm's
effort limits when ``saturate`` is set.

Command line (also ``adaptive-control simulate``)::

    python -m adaptive_control.simulate --robot reyes_kelly --plant builtin --law arteaga_tang
        --duration 10 --rate 1000 --out DIR [--continuous] [--saturate] [--params FILE.yaml]

writes ``DIR/timeseries.csv``, ``DIR/summary.json`` (metrics) and ``DIR/fig1.png``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from .checks import as_vector
from .config.files import merged_params
from .config.robot import is_paper_arm, robot_model
from .laws import LAW_NAMES, AdaptiveLaw, make_law
from .plants import PLANT_KINDS, PLANT_STEP_S, make_plant, plant_substeps  # noqa: F401
from .plants import saturate as saturated
from .robots import ROBOT_NAMES
from .run import Run
from .timebase import period_ns, seconds
from .trajectory import Trajectory


def load_setup(params_file=None, robot: str = 'reyes_kelly'):
    """Return the controller and plant parameters (flat dicts): a params file over the defaults.

    The defaults are ``config/paper.yaml`` for the paper's arm and ``config/arm.yaml`` (gains
    for any arm; bounds, trajectory and initial state from the model) for every other robot.
    """
    default = None if is_paper_arm(robot) else 'arm.yaml'
    return (merged_params(params_file, 'adaptive_controller', default),
            merged_params(params_file, 'sim_plant', default))


def simulate(law_name, params: dict | None = None, duration: float = 10.0,
             rate: float = 1000.0, *, saturate: bool = False, continuous: bool = False,
             plant_params: dict | None = None, substeps: int | None = None,
             robot='reyes_kelly', plant: str = 'builtin', trajectory: Trajectory | None = None,
             observe=None, rtol: float = 1e-7, atol: float = 1e-9, method: str = 'BDF',
             max_step: float = np.inf) -> Run:
    """Run law ``law_name`` in closed loop with the arm for ``duration`` seconds.

    Parameters
    ----------
    law_name : str or AdaptiveLaw
        One of :data:`~adaptive_control.laws.LAW_NAMES`, or a law object already built for
        the model (e.g. the canonical form where a fast path exists).
    params, plant_params : dict, optional
        Flat controller / plant parameters (default: :func:`load_setup` for ``robot``).
    robot : str or RobotModel
        ``reyes_kelly`` (default), a shipped robot name, a URDF path, or a model.
    plant : str or Plant
        ``builtin``, ``pinocchio`` or ``mujoco`` (sampled mode;
        :func:`~adaptive_control.plants.make_plant`), or a plant object already built for the
        model (e.g. one wrapped by :mod:`adaptive_control.studies.perturb`); it is reset to the
        initial state, and ``substeps`` and ``saturate`` are its own.
    trajectory : Trajectory, optional
        Desired trajectory (default: the params' ``trajectory.*``, or for a robot other than
        the paper's arm without them, :meth:`Trajectory.default_for` the model).
    observe : callable, optional
        Sampled mode: ``observe(k, t, law)`` after the law's update at every sample (to read
        internal states the run does not record, e.g. ``law.Z``).
    duration : float
        Simulated time (s); samples at ``t = k / rate`` for ``k = 0 .. round(duration rate)``.
    rate : float
        Controller rate (Hz); in continuous mode, the output sampling rate.
    saturate : bool
        Apply the actuator limits ``tau_max``.
    continuous : bool
        Integrate plant and law together with ``solve_ivp`` instead of sampling the law.
    substeps : int, optional
        Plant RK4 sub-steps per period (default: :func:`plant_substeps`, a plant step fixed
        in seconds, 0.1 ms: 10 at 1 kHz).
    rtol, atol, method, max_step
        ``solve_ivp`` settings of the continuous mode. The closed loops are stiff (Arteaga-Tang's
        ``rho`` reaches 1e4, Yao-Tomizuka's ``tau_a`` is a gain ~1e4 on ``s``): the implicit
        BDF finishes 10 s of any law in well under a minute, LSODA did not finish
        Yao-Tomizuka in 20 minutes.
    """
    if not isinstance(law_name, AdaptiveLaw) and law_name not in LAW_NAMES:
        raise ValueError(f"unknown law {law_name!r}; choose one of {', '.join(LAW_NAMES)}")
    robot_name = robot if isinstance(robot, str) else getattr(robot, 'name', '')
    if params is None or plant_params is None:
        p_ctrl, p_plant = load_setup(None, robot_name)
        params = params if params is not None else p_ctrl
        plant_params = plant_params if plant_params is not None else p_plant
    if isinstance(law_name, AdaptiveLaw):
        law = law_name
        model = law.model
    else:
        model = robot_model(robot, plant_params)
        law = make_law(law_name, params, model)
    if trajectory is not None:
        traj = trajectory
    elif 'trajectory.k1_deg' in params or model.name == 'reyes_kelly':
        traj = Trajectory.from_params(params, model.n)
    else:
        traj = Trajectory.default_for(model)
    ref0 = traj.evaluate(0.0).q_d
    q0 = np.array(as_vector('q0', plant_params['q0'], model.n)) if 'q0' in plant_params \
        else ref0.copy()
    q_dot0 = np.array(as_vector('q_dot0', plant_params.get('q_dot0', [0.0] * model.n),
                                model.n))
    n = int(round(duration * rate)) + 1
    wall = time.perf_counter()
    if continuous:
        run = _continuous(law, model, traj, q0, q_dot0, n, rate, saturate, rtol, atol, method,
                          max_step)
    else:
        if isinstance(plant, str):
            sub = int(substeps if substeps is not None else plant_substeps(rate, plant_params))
            sim = make_plant(plant, model, q0, q_dot0, substeps=sub, saturate=saturate)
        else:
            sim = plant
            sim.reset(q0, q_dot0)
        run = _sampled(law, sim, traj, n, rate, observe)
        if isinstance(plant, str):
            run.meta['substeps'] = sub
    run.meta.update(law=law.name, rate=rate, duration=duration, saturate=saturate,
                    mode='continuous' if continuous else 'sampled', robot=model.name,
                    plant='model' if continuous else plant if isinstance(plant, str)
                    else plant.kind,
                    wall_time_s=time.perf_counter() - wall)
    return run


def _empty(n, law):
    return {k: np.zeros((n, law.n)) for k in ('q', 'q_dot', 'q_d', 'q_d_dot', 'tau',
                                              'tau_applied')
            } | {'theta_hat': np.zeros((n, law.p)), 'signals': np.zeros((n, len(law.signal_names)))}


def _make_run(law, model, t, rows) -> Run:
    return Run(law=law.name, t=t, q=rows['q'], q_dot=rows['q_dot'], q_d=rows['q_d'],
               q_d_dot=rows['q_d_dot'], tau=rows['tau'], tau_applied=rows['tau_applied'],
               theta_hat=rows['theta_hat'], theta=np.array(model.theta, dtype=float),
               tau_max=np.array(model.tau_max, dtype=float),
               signals={name: rows['signals'][:, i] for i, name in enumerate(law.signal_names)},
               joint_names=model.joint_names, param_names=model.param_names,
               param_units=model.param_units)


def _sampled(law, plant, traj, n, rate, observe=None) -> Run:
    T_ns = period_ns(rate)
    rows = _empty(n, law)
    t = np.zeros(n)
    effort = np.zeros(law.n)
    prev_ns = 0
    # the rows as locals (this loop runs 1000 times per simulated second)
    r_q, r_q_dot, r_q_d, r_q_d_dot = rows['q'], rows['q_dot'], rows['q_d'], rows['q_d_dot']
    r_tau, r_theta, r_sig, r_applied = (rows['tau'], rows['theta_hat'], rows['signals'],
                                        rows['tau_applied'])
    update, evaluate, isfinite = law.update, traj.evaluate, math.isfinite
    finite = np.isfinite
    two = law.n == 2
    T = seconds(T_ns)
    for k in range(n):
        ns = k * T_ns
        tk = seconds(ns)
        q, q_dot = plant.q.copy(), plant.q_dot.copy()
        if k == 0:
            law.reset(q, q_dot)
            dt = 0.0
        else:
            dt = seconds(ns - prev_ns)
        prev_ns = ns
        ref = evaluate(tk)
        tau = update(tk, q, q_dot, ref, dt, tau_applied=effort)
        if observe is not None:
            observe(k, tk, law)
        t[k] = tk
        r_q[k] = q
        r_q_dot[k] = q_dot
        r_q_d[k] = ref.q_d
        r_q_d_dot[k] = ref.q_d_dot
        r_tau[k] = tau
        r_theta[k] = law._theta_hat       # (copied into the row: no need for the copy)
        r_sig[k] = law._signals
        if two:                           # (scalar checks: the two-link loop's hot path)
            t1, t2 = tau.tolist()
            q1, q2 = q.tolist()
            diverged = not (isfinite(t1) and isfinite(t2) and isfinite(q1) and isfinite(q2))
        else:
            diverged = not (finite(tau).all() and finite(q).all())
        if not diverged:
            try:
                effort = plant.step(tau, T)
                if two:
                    q1, q2 = plant.q.tolist()
                    v1, v2 = plant.q_dot.tolist()
                    diverged = not (isfinite(q1) and isfinite(q2) and isfinite(v1)
                                    and isfinite(v2))
                else:
                    diverged = not (finite(plant.q).all() and finite(plant.q_dot).all())
            except (ValueError, OverflowError, ZeroDivisionError):  # math domain error on inf
                diverged = True
        if diverged:
            # keep what was computed, mark the rest NaN: divergence is a result, not a crash
            for key in rows:
                rows[key][k + 1:] = np.nan
            rows['tau_applied'][k:] = np.nan
            t[k + 1:] = seconds(T_ns) * np.arange(k + 1, n)
            diverged_at = tk
            break
        r_applied[k] = effort
    else:
        diverged_at = None
    # theta, names and limits of the law's model: the parameters theta_hat estimates (for the
    # paper's arm on a URDF plant, the nominal theta, 0.2 % from the CICESE data it simulates)
    run = _make_run(law, law.model, t, rows)
    run.meta['diverged_at'] = diverged_at
    return run


def _continuous(law, model, traj, q0, q_dot0, n, rate, saturate, rtol, atol, method,
                max_step) -> Run:
    from scipy.integrate import solve_ivp  # (lazy: the continuous mode only)

    law.reset(q0, q_dot0)
    x_law0 = law.ct_initial(q0, q_dot0)
    tau_max = np.asarray(model.tau_max, dtype=float)
    nj = model.n

    def apply(tau):
        return saturated(tau, tau_max) if saturate else tau

    def rhs(t, x):
        q, q_dot = x[0:nj], x[nj:2 * nj]
        ref = traj.evaluate(t)
        tau_a, x_dot_law = law.ct_rhs(t, x[2 * nj:], q, q_dot, ref, apply)
        out = np.empty_like(x)
        out[0:nj] = q_dot
        out[nj:2 * nj] = model.forward_dynamics(q, q_dot, tau_a)
        out[2 * nj:] = x_dot_law
        return out

    T = 1.0 / rate
    t_eval = np.arange(n) * T
    x0 = np.concatenate([q0, q_dot0, x_law0])
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), x0, method=method, t_eval=t_eval, rtol=rtol,
                    atol=atol, max_step=max_step)
    rows = _empty(n, law)
    for key in rows:
        rows[key][:] = np.nan
    m = sol.y.shape[1]
    for k in range(m):
        x = sol.y[:, k]
        tk = sol.t[k]
        q, q_dot, x_law = x[0:nj], x[nj:2 * nj], x[2 * nj:]
        ref = traj.evaluate(tk)
        tau_a, _ = law.ct_rhs(tk, x_law, q, q_dot, ref, apply)
        tau_cmd, _ = law.ct_rhs(tk, x_law, q, q_dot, ref, lambda v: v)
        rows['q'][k], rows['q_dot'][k] = q, q_dot
        rows['q_d'][k], rows['q_d_dot'][k] = ref.q_d, ref.q_d_dot
        rows['tau'][k], rows['tau_applied'][k] = tau_cmd, tau_a
        rows['theta_hat'][k] = law.ct_theta_hat(x_law)
        rows['signals'][k] = law.ct_signals(tk, x_law, q, q_dot, ref)
    run = _make_run(law, model, t_eval, rows)
    run.meta.update(solver=method, rtol=rtol, atol=atol, nfev=int(sol.nfev),
                    solver_status=int(sol.status), solver_message=str(sol.message))
    return run


def save(run: Run, out_dir, plots: bool = True) -> dict:
    """Write ``timeseries.csv``, ``run.npz``, ``summary.json`` and ``fig1.png`` to ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run.to_csv(out / 'timeseries.csv')
    run.save_npz(out / 'run.npz')
    summary = {'meta': run.meta}
    try:
        from .compare import metrics as metrics_mod  # (lazy: simulate is below compare)
        summary['metrics'] = metrics_mod.compute(run)
    except ImportError:  # the comparison package is optional for the simulator
        summary['metrics'] = {}
    (out / 'summary.json').write_text(json.dumps(summary, indent=2, default=_json_default))
    if plots:
        from .compare import plots as plots_mod  # (lazy: matplotlib, with plots only)
        plots_mod.fig1([run], out / 'fig1.png')
    return summary


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='adaptive-control simulate',
                                 description='Offline closed-loop simulation of one law.')
    ap.add_argument('--robot', default='reyes_kelly', metavar='{%s,PATH.urdf}'
                    % ','.join(ROBOT_NAMES),
                    help='the arm: a shipped name or the path of a URDF file '
                         '(default reyes_kelly, the paper\'s arm)')
    ap.add_argument('--plant', choices=PLANT_KINDS, default='builtin',
                    help="the simulated arm: 'builtin' = the model's own dynamics "
                         '(closed form, or Pinocchio for a URDF), pinocchio, mujoco')
    ap.add_argument('--law', choices=LAW_NAMES, default='arteaga_tang')
    ap.add_argument('--duration', type=float, default=10.0, help='simulated seconds')
    g = ap.add_mutually_exclusive_group()
    g.add_argument('--rate', type=float, default=1000.0, help='controller rate (Hz)')
    g.add_argument('--continuous', action='store_true',
                   help='plant and law in one solve_ivp (output sampled at 1 kHz)')
    ap.add_argument('--params', help='ROS 2 params YAML (same file as for the nodes)')
    ap.add_argument('--saturate', action='store_true',
                    help="saturate the torque at the arm's effort limits in the plant")
    ap.add_argument('--out', required=True, help='output directory')
    args = ap.parse_args(argv)
    try:
        p_ctrl, p_plant = load_setup(args.params, args.robot)
        run = simulate(args.law, p_ctrl, args.duration, args.rate, saturate=args.saturate,
                       continuous=args.continuous, plant_params=p_plant, robot=args.robot,
                       plant=args.plant)
    except (ValueError, FileNotFoundError, KeyError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    summary = save(run, args.out)
    m = summary.get('metrics', {})
    print(f"{args.law} on {run.meta['robot']} ({run.meta['plant']} plant): {run.meta['mode']} "
          f"{args.duration:g} s in {run.meta['wall_time_s']:.1f} s"
          f" wall; ||theta_tilde(end)|| = {run.theta_tilde_norm[-1]:.4g}; wrote {args.out}")
    if m:
        print(json.dumps(m, indent=1, default=_json_default)[:2000])
    return 0


if __name__ == '__main__':
    sys.exit(main())
