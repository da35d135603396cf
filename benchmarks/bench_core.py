"""Speed of the ROS-free numerical core.

The plant, trajectory, offline simulator and comparison metrics.

Every figure has a baseline measured in the same run, on the same inputs, because the machine
is shared and its speed moves with the load (recorded before and after):

- ``plant``: one :meth:`TwoLinkPlant.step <adaptive_control.plants.two_link.TwoLinkPlant.step>`
  (10 RK4 sub-steps at
  1 kHz), p50/p99/max us over the torques and states of an Arteaga-Tang closed loop. Floor:
  the reference formulation of the same RK4 -- one :func:`~adaptive_control.robots.closed_form.
  forward_dynamics` call per stage, tuples in between, ``np.clip`` saturation -- on the same
  inputs; the two must agree bit for bit (``identical``). ``Plant.step`` runs the
  numba-compiled integrator when :func:`adaptive_control.jit.enabled` (the default with numba
  installed; ``ADAPTIVE_CONTROL_JIT=0`` for the Python one); the bare compiled integrator is
  timed too, with its compile time and the same bit-for-bit check.
- ``trajectory``: one :meth:`Trajectory.evaluate <adaptive_control.trajectory.Trajectory.
  evaluate>` over the run's sample times; floor: the per-joint loop form of the same formulas
  (module docstring of :mod:`adaptive_control.trajectory`), bit-for-bit check.
- ``simulator``: :func:`adaptive_control.simulate.simulate` of each law, 1 kHz, sampled mode,
  in x real time (simulated seconds per wall second of the whole call, after a short
  warm-up run; target 20x). Floor: the same loop
  (``simulate._sampled``) with a law that does no maths (zero torque): what the plant,
  trajectory and bookkeeping alone cost, i.e. the best any law could reach. A law whose run
  diverges (non-finite torque) is marked: its speed then covers only the samples before.
  Besides the wall-clock figure, ``x_real_time_cpu`` divides by the process CPU time: on a
  machine loaded above its core count the wall clock also counts the time the process waited
  for a core, the CPU time does not (``cpu`` column of the table).
- ``compare``: :func:`adaptive_control.compare.metrics.compute` on the Arteaga-Tang run, in
  x real time.

Usage::

    python benchmarks/bench_core.py [--quick] [--duration S] [--steps N] [--json FILE]

or ``from bench_core import run; results = run()`` (``benchmarks/run_all.py``). The garbage
collector stays enabled, as in a running node.
"""
from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

try:
    import adaptive_control  # noqa: F401  (installed package)
except ImportError:  # run from a source checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from adaptive_control import jit
from adaptive_control import simulate as simulate_mod
from adaptive_control.laws import LAW_NAMES
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.robots.closed_form import forward_dynamics, rk4_hold
from adaptive_control.plants.two_link import TwoLinkPlant as Plant
from adaptive_control.trajectory import Reference, Trajectory

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import fmt, load_average  # noqa: E402

#: targets of the numerical core
TARGETS = {'simulator_x_real_time': 20.0}


# --- reference formulations (the floors) ---------------------------------------------------

def reference_plant_step(theta, v_c, tau_max, saturate, substeps, q, q_dot, tau, dt):
    """Step one period of the plant in its reference form; return ``(q, q_dot, tau_applied)``.

    ``np.clip``, then RK4 with one :func:`forward_dynamics` call per stage.
    """
    tau_a = np.clip(np.asarray(tau, dtype=float), -tau_max, tau_max) if saturate \
        else np.asarray(tau, dtype=float).copy()
    tau_t = (float(tau_a[0]), float(tau_a[1]))
    h = dt / substeps
    q1, q2 = float(q[0]), float(q[1])
    v1, v2 = float(q_dot[0]), float(q_dot[1])
    for _ in range(substeps):
        a1 = forward_dynamics(theta, (q1, q2), (v1, v2), tau_t, v_c)
        b_q = (q1 + 0.5 * h * v1, q2 + 0.5 * h * v2)
        b_v = (v1 + 0.5 * h * a1[0], v2 + 0.5 * h * a1[1])
        a2 = forward_dynamics(theta, b_q, b_v, tau_t, v_c)
        c_q = (q1 + 0.5 * h * b_v[0], q2 + 0.5 * h * b_v[1])
        c_v = (v1 + 0.5 * h * a2[0], v2 + 0.5 * h * a2[1])
        a3 = forward_dynamics(theta, c_q, c_v, tau_t, v_c)
        d_q = (q1 + h * c_v[0], q2 + h * c_v[1])
        d_v = (v1 + h * a3[0], v2 + h * a3[1])
        a4 = forward_dynamics(theta, d_q, d_v, tau_t, v_c)
        q1 += h / 6.0 * (v1 + 2.0 * b_v[0] + 2.0 * c_v[0] + d_v[0])
        q2 += h / 6.0 * (v2 + 2.0 * b_v[1] + 2.0 * c_v[1] + d_v[1])
        v1 += h / 6.0 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
        v2 += h / 6.0 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
    return np.array([q1, q2]), np.array([v1, v2]), tau_a


def reference_evaluate(traj: Trajectory, t: float) -> Reference:
    """:meth:`Trajectory.evaluate` in its per-joint loop form (the module docstring's formulas)."""
    q_d, q_d_dot, q_d_ddot = np.zeros(2), np.zeros(2), np.zeros(2)
    if t <= 0.0:
        return Reference(q_d, q_d_dot, q_d_ddot)
    t2 = t * t
    for i in range(2):
        k1, k2, w, ke = traj.k1[i], traj.k2[i], traj.w[i], traj.k_e[i]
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


class NullLaw:
    """A "law" without maths (zero torque): the simulator loop's floor."""

    name = 'null'
    signal_names = ('zero',)

    def __init__(self, model=None):
        from adaptive_control.robots.reyes_kelly import ReyesKelly
        self.model = ReyesKelly() if model is None else model   # the run's names and theta
        self.n, self.p = self.model.n, self.model.p
        self._theta_hat = np.zeros(self.p)
        self._signals = np.zeros(1)

    def reset(self, q, q_dot, theta_hat=None):
        pass

    def update(self, t, q, q_dot, ref, dt, tau_applied=None):
        return np.zeros(self.n)

    @property
    def theta_hat(self):
        return self._theta_hat.copy()

    def signals(self):
        return self._signals.copy()


# --- timing helpers -----------------------------------------------------------------------

def stats_us(ns) -> dict:
    """p50 / p99 / max / mean of durations in ns, in microseconds."""
    us = np.asarray(ns, dtype=float) * 1e-3
    return {'p50_us': float(np.percentile(us, 50)), 'p99_us': float(np.percentile(us, 99)),
            'max_us': float(us.max()), 'mean_us': float(us.mean()), 'n': int(us.size)}


def _setup():
    p_ctrl, p_plant = simulate_mod.load_setup()
    return p_ctrl, p_plant, ReyesKelly.from_params(p_plant), Trajectory.from_params(p_ctrl)


# --- the measurements ----------------------------------------------------------------------

def bench_simulator(duration: float, laws, p_ctrl, p_plant, rate: float = 1000.0) -> dict:
    """Measure x real time of :func:`simulate` per law, and of the loop with :class:`NullLaw`."""
    out = {}
    n = int(round(duration * rate)) + 1
    traj = Trajectory.from_params(p_ctrl)
    q0 = np.array(p_plant.get('q0', [0.0, 0.0]), dtype=float)
    q_dot0 = np.array(p_plant.get('q_dot0', [0.0, 0.0]), dtype=float)
    sub = int(p_plant.get('substeps', 10))
    from adaptive_control.plants import make_plant
    from adaptive_control.robots.reyes_kelly import ReyesKelly

    model = ReyesKelly.from_params(p_plant)

    def plant():
        return make_plant('builtin', model, q0, q_dot0, substeps=sub, saturate=False)
    try:
        simulate_mod._sampled(NullLaw(), plant(), traj, 51, rate)
        gc.collect()
        cpu = time.process_time()
        wall = time.perf_counter()
        simulate_mod._sampled(NullLaw(), plant(), traj, n, rate)
        wall = time.perf_counter() - wall
        cpu = time.process_time() - cpu
        out['floor'] = {'x_real_time': duration / wall, 'x_real_time_cpu': duration / cpu,
                        'us_per_sample': wall / n * 1e6}
    except Exception as exc:  # the private loop changed: report, keep the laws
        out['floor'] = {'error': f'{type(exc).__name__}: {exc}'}
    runs = {}
    for name in laws:
        try:
            # warm-up (first-call imports and caches), then the timed run
            simulate_mod.simulate(name, p_ctrl, 0.05, rate, plant_params=p_plant)
            gc.collect()
            cpu = time.process_time()
            wall = time.perf_counter()
            run = simulate_mod.simulate(name, p_ctrl, duration, rate, plant_params=p_plant)
            wall = time.perf_counter() - wall
            cpu = time.process_time() - cpu
        except Exception as exc:  # a law under construction: report, keep the others
            out[name] = {'error': f'{type(exc).__name__}: {exc}'}
            continue
        finite = np.isfinite(run.tau).all(axis=1)
        done = int(finite.sum()) if not finite.all() else n
        sim_s = done / rate
        r = {'x_real_time': sim_s / wall, 'x_real_time_cpu': sim_s / cpu,
             'us_per_sample': wall / max(done, 1) * 1e6, 'wall_s': wall, 'cpu_s': cpu,
             'samples': done}
        if done < n:
            r['diverged_at_s'] = float(run.t[done]) if done < len(run.t) else None
        floor = out['floor'].get('us_per_sample')
        if floor:
            r['law_us_per_sample'] = r['us_per_sample'] - floor
        runs[name] = run
        out[name] = r
    out['_runs'] = runs
    return out


def bench_plant(steps: int, arm: ReyesKelly, torques: np.ndarray, states: np.ndarray,
                dt: float = 1e-3, substeps: int = 10) -> dict:
    """Plant step cost over recorded ``(state, torque)`` pairs, against the reference form."""
    theta = tuple(float(v) for v in arm.theta)
    tau_max = np.asarray(arm.tau_max, dtype=float)
    m = min(steps, len(torques))
    plant = Plant(arm, substeps=substeps, saturate=True)
    fast = np.empty(m, dtype=np.int64)
    ref = np.empty(m, dtype=np.int64)
    identical = True
    clock = time.perf_counter_ns
    gc.collect()
    for k in range(m):
        q, q_dot = states[k, :2].copy(), states[k, 2:].copy()
        tau = torques[k]
        plant.q, plant.q_dot = q, q_dot
        a = clock()
        applied = plant.step(tau, dt)
        b = clock()
        rq, rv, rt = reference_plant_step(theta, arm.v_c, tau_max, True, substeps, q, q_dot,
                                          tau, dt)
        c = clock()
        fast[k] = b - a
        ref[k] = c - b
        if identical and not (np.array_equal(plant.q, rq) and np.array_equal(plant.q_dot, rv)
                              and np.array_equal(applied, rt)):
            identical = False
    out = {'step': stats_us(fast), 'floor_reference_form': stats_us(ref),
           'identical_to_reference': identical}
    out['speedup_p50'] = out['floor_reference_form']['p50_us'] / out['step']['p50_us']
    out['jit'] = _bench_plant_jit(theta, arm.v_c, substeps, dt, torques[:m], states[:m])
    return out


def _bench_plant_jit(theta, v_c, substeps, dt, torques, states) -> dict:
    """Time the numba-compiled integrator (:mod:`adaptive_control.jit`), if numba is importable."""
    try:
        t0 = time.perf_counter()
        import numba
    except ImportError:
        return {'available': False, 'note': 'numba not installed (optional)'}
    t1 = time.perf_counter()
    kernel = numba.njit(cache=False, nogil=True)(rk4_hold)
    h = dt / substeps
    kernel(theta, float(v_c), (0.0, 0.0), h, substeps, 0.0, 0.0, 0.0, 0.0)
    t2 = time.perf_counter()
    times = np.empty(len(torques), dtype=np.int64)
    identical = True
    clock = time.perf_counter_ns
    for k in range(len(torques)):
        tau = (float(torques[k, 0]), float(torques[k, 1]))
        x = tuple(float(v) for v in states[k])
        a = clock()
        got = kernel(theta, float(v_c), tau, h, substeps, *x)
        times[k] = clock() - a
        if identical and got != rk4_hold(theta, float(v_c), tau, h, substeps, *x):
            identical = False
    return {'available': True, 'numba': numba.__version__, 'import_s': t1 - t0,
            'compile_s': t2 - t1, 'integrate': stats_us(times), 'identical_to_python': identical}


def bench_trajectory(traj: Trajectory, times: np.ndarray) -> dict:
    """``Trajectory.evaluate`` cost against the loop form, same sample times."""
    fast = np.empty(len(times), dtype=np.int64)
    ref = np.empty(len(times), dtype=np.int64)
    identical = True
    clock = time.perf_counter_ns
    gc.collect()
    for k, t in enumerate(times.tolist()):
        a = clock()
        got = traj.evaluate(t)
        b = clock()
        want = reference_evaluate(traj, t)
        c = clock()
        fast[k] = b - a
        ref[k] = c - b
        if identical and not all(np.array_equal(x, y) for x, y in zip(got, want)):
            identical = False
    out = {'evaluate': stats_us(fast), 'floor_loop_form': stats_us(ref),
           'identical_to_loop_form': identical}
    out['speedup_p50'] = out['floor_loop_form']['p50_us'] / out['evaluate']['p50_us']
    return out


def bench_compare(run) -> dict:
    """Measure x real time of the comparison metrics on one run."""
    from adaptive_control.compare import metrics
    gc.collect()
    wall = time.perf_counter()
    metrics.compute(run)
    wall = time.perf_counter() - wall
    return {'x_real_time': float(run.t[-1]) / wall, 'wall_s': wall}


def run(quick: bool = False, duration: float | None = None, steps: int | None = None,
        laws=LAW_NAMES, verbose: bool = True) -> dict:
    """All core benchmarks; print a table (``verbose``) and return the numbers.

    Parameters
    ----------
    quick : bool
        Smoke run: 1 s simulations, 1000 timed plant steps and trajectory calls.
    duration : float, optional
        Simulated seconds per law (default 10, quick 1).
    steps : int, optional
        Timed plant steps and trajectory calls (default 10 000, quick 1000).
    laws : sequence of str
        Laws to simulate.

    Returns
    -------
    dict
        ``{'simulator': {law: {'x_real_time', 'us_per_sample', ...}, 'floor': {...}},
        'plant': {...}, 'trajectory': {...}, 'compare': {...}, 'targets', 'meets_targets',
        'load_start', 'load_end', 'python', 'numpy', 'machine', 'jit_env', 'backend'}``; a part that
        fails has ``{'error': message}``.
    """
    duration = float(duration if duration is not None else (1.0 if quick else 10.0))
    steps = int(steps if steps is not None else (1000 if quick else 10000))
    if duration <= 0 or steps < 1:
        raise ValueError(f'duration must be > 0 and steps >= 1, got {duration}, {steps}')
    res = {'load_start': load_average(), 'python': platform.python_version(),
           'numpy': np.__version__, 'machine': platform.machine(), 'duration_s': duration,
           'steps': steps, 'jit_env': os.environ.get(jit.JIT_ENV, ''),
           'backend': jit.backend()}
    p_ctrl, p_plant, arm, traj = _setup()
    sim = bench_simulator(duration, laws, p_ctrl, p_plant)
    runs = sim.pop('_runs')
    res['simulator'] = sim
    source = runs.get('arteaga_tang')
    if source is None:
        source = simulate_mod.simulate('arteaga_tang', p_ctrl, max(duration, steps / 1000.0),
                                       1000.0, plant_params=p_plant)
    elif len(source.t) < steps:
        source = simulate_mod.simulate('arteaga_tang', p_ctrl, steps / 1000.0, 1000.0,
                                       plant_params=p_plant)
    ok = np.isfinite(source.tau).all(axis=1)
    states = np.column_stack([source.q, source.q_dot])[ok]
    for key, fn in (('plant', lambda: bench_plant(steps, arm, source.tau[ok], states)),
                    ('trajectory', lambda: bench_trajectory(traj, source.t[:steps])),
                    ('compare', lambda: bench_compare(source))):
        try:
            res[key] = fn()
        except Exception as exc:  # report, run the others
            res[key] = {'error': f'{type(exc).__name__}: {exc}'}
    res['load_end'] = load_average()
    res['targets'] = TARGETS
    res['meets_targets'] = {
        f'simulator_{name}': bool(r.get('x_real_time', 0.0) >= TARGETS['simulator_x_real_time']
                                  and 'diverged_at_s' not in r)
        for name, r in sim.items() if name != 'floor' and 'error' not in r}
    if verbose:
        print(format_table(res))
    return res


# --- output ---------------------------------------------------------------------------------


def _f(v, spec='{:.1f}'):
    return fmt(v, spec)


def table_rows(res: dict) -> list[tuple]:
    """``(metric, value, floor, vs floor, target)`` rows for ``run_all.py``'s table."""
    rows = []
    sim = res.get('simulator', {})
    floor = sim.get('floor', {})
    fx = floor.get('x_real_time')
    tgt = TARGETS['simulator_x_real_time']
    for name, r in sim.items():
        if name == 'floor':
            continue
        if 'error' in r:
            rows.append((f'simulate {name} 1 kHz', 'error: ' + r['error'][:80], '', '', ''))
            continue
        note = f" (diverged at {_f(r.get('diverged_at_s'), '{:.3f}')} s)" \
            if 'diverged_at_s' in r else ''
        ok = res.get('meets_targets', {}).get(f'simulator_{name}')
        fc = floor.get('x_real_time_cpu')
        rows.append((f'simulate {name} 1 kHz (x real time; cpu){note}',
                     f"{_f(r['x_real_time'])}; {_f(r['x_real_time_cpu'])}",
                     f"{_f(fx)}; {_f(fc)}", _f(r['x_real_time'] / fx, '{:.2f}') if fx else '-',
                     f">= {tgt:g} " + ('ok' if ok else 'MISSED')))
    if 'error' in floor:
        rows.append(('simulate floor (null law)', 'error: ' + floor['error'][:80], '', '', ''))
    elif fx:
        rows.append(('simulate floor: null law (x real time; cpu)',
                     f"{_f(fx)}; {_f(floor['x_real_time_cpu'])}", '', '', ''))
    p = res.get('plant', {})
    if 'step' in p:
        s, f = p['step'], p['floor_reference_form']
        rows.append(('plant step p50 / p99 (us)', f"{_f(s['p50_us'])} / {_f(s['p99_us'])}",
                     f"{_f(f['p50_us'])} / {_f(f['p99_us'])}", _f(p['speedup_p50'], '{:.2f}x'),
                     'identical' if p['identical_to_reference'] else 'DIFFERS'))
        j = p.get('jit', {})
        if j.get('available'):
            rows.append(('plant integrator numba p50 (us) [optional]',
                         _f(j['integrate']['p50_us'], '{:.2f}'), _f(s['p50_us']),
                         _f(s['p50_us'] / j['integrate']['p50_us'], '{:.1f}x'),
                         ('identical' if j['identical_to_python'] else 'DIFFERS')
                         + f" (compile {_f(j['compile_s'], '{:.1f}')} s)"))
        else:
            rows.append(('plant integrator numba [optional]', 'not installed', '', '', ''))
    elif 'error' in p:
        rows.append(('plant', 'error: ' + p['error'][:80], '', '', ''))
    tr = res.get('trajectory', {})
    if 'evaluate' in tr:
        e, f = tr['evaluate'], tr['floor_loop_form']
        rows.append(('trajectory evaluate p50 / p99 (us)',
                     f"{_f(e['p50_us'], '{:.2f}')} / {_f(e['p99_us'], '{:.2f}')}",
                     f"{_f(f['p50_us'], '{:.2f}')} / {_f(f['p99_us'], '{:.2f}')}",
                     _f(tr['speedup_p50'], '{:.2f}x'),
                     'identical' if tr['identical_to_loop_form'] else 'DIFFERS'))
    elif 'error' in tr:
        rows.append(('trajectory', 'error: ' + tr['error'][:80], '', '', ''))
    c = res.get('compare', {})
    if 'x_real_time' in c:
        rows.append(('compare metrics (x real time)', _f(c['x_real_time'], '{:.0f}'), '', '',
                     ''))
    elif 'error' in c:
        rows.append(('compare', 'error: ' + c['error'][:80], '', '', ''))
    return rows


def format_table(res: dict) -> str:
    """Return the result of :func:`run` as a text table."""
    header = ('metric', 'value', 'floor', 'vs floor', 'target / check')
    rows = [header] + [tuple(str(x) for x in r) for r in table_rows(res)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    ls, le = res['load_start'], res['load_end']
    lines = [f"core benchmarks: {res['duration_s']:g} s simulations, {res['steps']} timed steps;"
             f" python {res['python']}, numpy {res['numpy']}; load {ls['1min']} -> "
             f"{le['1min']} ({ls['cpus']} cores); kernels: {res.get('backend', '?')}"]
    lines += ['  '.join(s.ljust(w) for s, w in zip(r, widths)).rstrip() for r in rows]
    return '\n'.join(lines)


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items() if not str(k).startswith('_')}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true', help='smoke run (1 s simulations)')
    ap.add_argument('--duration', type=float, help='simulated seconds per law (default 10)')
    ap.add_argument('--steps', type=int, help='timed plant steps / trajectory calls')
    ap.add_argument('--laws', default=','.join(LAW_NAMES), help='comma-separated laws')
    ap.add_argument('--json', help='also write the results to this JSON file')
    args = ap.parse_args(argv)
    laws = [s.strip() for s in args.laws.split(',') if s.strip()]
    unknown = set(laws) - set(LAW_NAMES)
    if unknown:
        ap.error(f"--laws: unknown law(s) {', '.join(sorted(unknown))}")
    res = run(quick=args.quick, duration=args.duration, steps=args.steps, laws=laws)
    if args.json:
        Path(args.json).write_text(json.dumps(_clean(res), indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
