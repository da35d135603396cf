"""Cost of one sampled Arteaga-Tang step: the canonical form against the compiled ones.

For each arm (``panda``: 7 joints, 57 parameters; ``reyes_kelly``: the paper's two-link arm,
9 parameters) one closed loop of the canonical law is recorded first (1 kHz, saturated plant:
Pinocchio for the Panda, the builtin model for the two-link arm), then every variant replays
the same samples ``(t, q, q_dot, reference, held torque)`` at the same period, its states
adapting along them, and each ``update`` is timed (``time.perf_counter_ns`` around the call,
after ``warmup`` untimed calls; the garbage collector stays enabled, as in a node):

- ``canonical``: :class:`~adaptive_control.laws.arteaga_tang.ArteagaTang` (numpy, the
  reference);
- ``compiled``: :class:`~adaptive_control.laws.arteaga_tang_compiled.ArteagaTangCompiledStep`
  (the generic numba step; what :func:`~adaptive_control.laws.make_law` builds for a URDF arm);
- two-link only: ``two_link`` (:class:`~adaptive_control.laws.arteaga_tang_two_link.
  ArteagaTangTwoLink`, unrolled scalar Python) and ``two_link_kernel``
  (:class:`~adaptive_control.laws.arteaga_tang_two_link.ArteagaTangCompiled`, its unrolled
  numba kernel: what ``make_law`` builds for the paper's arm today).

Each variant is timed twice: ``incl``: the whole ``update``, the model's regressors included
(``Y_a``, ``Y_1``, ``Y_2`` by the model's current code; the two-link fast paths compute theirs
inline); ``excl``: the regressors precomputed, so the law's own work only (the canonical form
and the generic step get a model stand-in that returns this sample's precomputed arrays; the
compiled step is also timed through :meth:`step_arrays` directly, ``kernel``). The model's
regressor cost alone is timed too (``regressors``). When the model has compiled regressors
(a URDF arm whose C library is built), the compiled step's ``incl`` calls them inside its
kernel (one Python call: sliding variable, regressors, law); ``incl_py`` is the same step with
the regressors through the model's methods (``kernel_regressors = False``). Besides the wall
clock, the CPU time of each call (``time.thread_time_ns``) is recorded: on a machine loaded
above its core count the wall clock also counts the time the process waited for a core. The
load average is recorded before and after.

Usage::

    python benchmarks/bench_step.py [--steps 3000] [--warmup 300] [--arms panda reyes_kelly]
        [--json FILE]

Target (7 joints, step including regressors, once the compiled regressors land): p50 <= 60 us,
p99 <= 150 us.
"""
from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

import numpy as np

try:
    import adaptive_control  # noqa: F401  (installed package)
except ImportError:  # run from a source checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import fmt, load_average  # noqa: E402

from adaptive_control import jit  # noqa: E402
from adaptive_control.laws.arteaga_tang import ArteagaTang  # noqa: E402
from adaptive_control.laws.base import sliding_variable  # noqa: E402
from adaptive_control.config.files import merged_params  # noqa: E402
from adaptive_control.plants import make_plant  # noqa: E402
from adaptive_control.trajectory import Reference, Trajectory  # noqa: E402

TARGET_7 = {'p50_us': 60.0, 'p99_us': 150.0}


def setup(arm: str):
    """``(params, plant_params, model, trajectory, plant kind)`` of ``arm``."""
    if arm == 'reyes_kelly':
        from adaptive_control.robots.reyes_kelly import ReyesKelly
        p = merged_params(None, 'adaptive_controller')
        model = ReyesKelly.from_params(p)
        return p, merged_params(None, 'sim_plant'), model, Trajectory.from_params(p), 'builtin'
    from adaptive_control.config.nodes import node_params
    from adaptive_control.config.robot import load_model
    p = node_params({'robot': arm}, 'adaptive_controller')
    pp = node_params({'robot': arm}, 'sim_plant')
    model = load_model(pp)
    return p, pp, model, Trajectory.default_for(model), 'pinocchio'


def record(p, pp, model, traj, kind, n: int, rate: float) -> list[tuple]:
    """Record the samples ``(t, q, q_dot, ref, held)`` of a canonical closed loop (saturated)."""
    law = ArteagaTang.from_params(p, model)
    plant = make_plant(kind, model, traj.evaluate(0.0).q_d, np.zeros(model.n),
                       substeps=int(pp.get('substeps', 10)), saturate=True)
    law.reset(plant.q, plant.q_dot)
    dt = 1.0 / rate
    out = []
    for k in range(n):
        t = k * dt
        ref = traj.evaluate(t)
        q, q_dot, held = plant.q.copy(), plant.q_dot.copy(), plant.tau_applied.copy()
        tau = law.update(t, q, q_dot, ref, dt if k else 0.0, held)
        if not np.all(np.isfinite(tau)):
            raise RuntimeError(f'the recorded closed loop diverged at t = {t:.3f} s')
        out.append((t, q, q_dot, Reference(*(a.copy() for a in ref)), held))
        plant.step(tau, dt)
    return out


class _Precomputed:
    """Stand-in for a model: this sample's ``Y_a``, ``Y_1``, ``Y_2``, computed beforehand."""

    #: no C functions for the compiled step to call: it takes these methods' arrays
    regressor_functions = None

    def __init__(self, model, regressors):
        self._model, self._regs, self.k = model, regressors, 0

    def __getattr__(self, name):
        return getattr(self._model, name)

    def Y_a(self, q, q_dot, q_r_dot, q_r_ddot):  # noqa: N802 (the paper's Y_a)
        return self._regs[self.k][1]

    def Y_1(self, q, q_dot):  # noqa: N802 (the paper's Y_1)
        return self._regs[self.k][2]

    def Y_2(self, q, q_dot):  # noqa: N802 (the paper's Y_2)
        return self._regs[self.k][3]


def regressors(law, samples) -> list[tuple]:
    """``(s, Y_a, Y_1, Y_2)`` of every sample, by the model's code."""
    out = []
    for t, q, q_dot, ref, _ in samples:
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(law.common, q, q_dot, ref)
        m = law.model
        out.append((s, m.Y_a(q, q_dot, q_r_dot, q_r_ddot), m.Y_1(q, q_dot), m.Y_2(q, q_dot)))
    return out


def _timed(call, samples, warmup: int, stand_in=None) -> dict:
    """Time ``call(k, sample)`` over ``samples`` after ``warmup`` calls; wall and CPU in ns."""
    wall = np.empty(len(samples) - warmup, dtype=np.int64)
    cpu = np.empty_like(wall)
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    gc.collect()
    for k, sample in enumerate(samples):
        if stand_in is not None:
            stand_in.k = k
        c0 = cpu_clock()
        w0 = clock()
        call(k, sample)
        w1 = clock()
        c1 = cpu_clock()
        if k >= warmup:
            wall[k - warmup] = w1 - w0
            cpu[k - warmup] = c1 - c0
    us, cus = wall * 1e-3, cpu * 1e-3
    return {'p50_us': float(np.percentile(us, 50)), 'p99_us': float(np.percentile(us, 99)),
            'max_us': float(us.max()), 'cpu_p50_us': float(np.percentile(cus, 50)),
            'cpu_p99_us': float(np.percentile(cus, 99)), 'n': int(us.size)}


def time_law(law, samples, rate: float, warmup: int, stand_in=None) -> dict:
    """Time ``law.update`` replayed over ``samples`` (``stand_in``: precomputed regressors)."""
    if stand_in is not None:
        law.model = stand_in
        if hasattr(law, 'filt'):
            law.filt.model = stand_in
    t0, q0, qd0, _, _ = samples[0]
    law.reset(q0, qd0)
    dt = 1.0 / rate
    update = law.update

    def call(k, sample):
        t, q, q_dot, ref, held = sample
        update(t, q, q_dot, ref, dt if k else 0.0, held)

    return _timed(call, samples, warmup, stand_in)


def time_kernel(law, samples, regs, rate: float, warmup: int) -> dict:
    """Time :meth:`ArteagaTangCompiledStep.step_arrays` on precomputed regressors."""
    t0, q0, qd0, ref0, held0 = samples[0]
    law.reset(q0, qd0)
    law.update(t0, q0, qd0, ref0, 0.0, held0)
    dt = 1.0 / rate
    step = law.step_arrays

    def call(k, sample):
        s, Y_a, Y_1, Y_2 = regs[k + 1]
        step(dt, s, Y_a, Y_1, Y_2, sample[4])

    return _timed(call, samples[1:], warmup)


def time_regressors(law, samples, warmup: int) -> dict:
    """Time the sliding variable and the model's three regressors of one sample."""
    m, c = law.model, law.common

    def call(k, sample):
        t, q, q_dot, ref, _ = sample
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(c, q, q_dot, ref)
        m.Y_a(q, q_dot, q_r_dot, q_r_ddot)
        m.Y_1(q, q_dot)
        m.Y_2(q, q_dot)

    return _timed(call, samples, warmup)


def agreement(law_a, law_b, samples, rate: float) -> dict:
    """Largest relative difference of ``tau`` and ``theta_hat`` over a replay of both laws."""
    dt = 1.0 / rate
    for law in (law_a, law_b):
        law.reset(samples[0][1], samples[0][2])
    worst = {'tau': 0.0, 'theta_hat': 0.0}
    for k, (t, q, q_dot, ref, held) in enumerate(samples):
        ta = law_a.update(t, q, q_dot, ref, dt if k else 0.0, held)
        tb = law_b.update(t, q, q_dot, ref, dt if k else 0.0, held)
        for name, a, b in (('tau', ta, tb), ('theta_hat', law_a.theta_hat, law_b.theta_hat)):
            worst[name] = max(worst[name], float(np.max(np.abs(a - b)))
                              / max(1.0, float(np.max(np.abs(a)))))
    return worst


BASELINES = ('yao_tomizuka', 'tomei', 'slotine_li', 'composite')


def run(steps: int = 3000, warmup: int = 300, arms=('panda', 'reyes_kelly'),
        rate: float = 1000.0, verbose: bool = True, baselines: bool = False) -> dict:
    """Benchmark every variant on every arm; print a table, return the numbers.

    ``baselines``: also time the other adaptive laws' canonical steps (``update`` with the
    model's regressors, and without: :data:`BASELINES`), on the same samples.
    """
    if not jit.enabled():
        raise RuntimeError('bench_step compares compiled forms: numba is not available')
    from adaptive_control.laws.arteaga_tang_compiled import compiled_class
    from adaptive_control.laws.arteaga_tang_two_link import (ArteagaTangTwoLink,
                                                             compiled_class as two_link_kernel)
    compiled = compiled_class()
    out = {'load_before': load_average(), 'backend': jit.backend(), 'steps': steps,
           'warmup': warmup, 'rate': rate, 'arms': {}}
    for arm in arms:
        p, pp, model, traj, kind = setup(arm)
        samples = record(p, pp, model, traj, kind, steps + warmup, rate)
        res = {}
        variants = {'canonical': ArteagaTang, 'compiled': compiled}
        if arm == 'reyes_kelly':
            variants.update(two_link=ArteagaTangTwoLink, two_link_kernel=two_link_kernel())
        ref_law = ArteagaTang.from_params(p, model)
        regs = regressors(ref_law, samples)
        res['regressors'] = {'incl': time_regressors(ref_law, samples, warmup)}
        for name, cls in variants.items():
            res[name] = {'incl': time_law(cls.from_params(p, model), samples, rate, warmup)}
            if name == 'compiled':
                law = cls.from_params(p, model)
                res['regressor_path'] = law.regressor_path
                if law.regressor_path == 'kernel':
                    # the same step with the regressors through the model's methods
                    law.kernel_regressors = False
                    res[name]['incl_py'] = time_law(law, samples, rate, warmup)
            if name in ('canonical', 'compiled'):
                law = cls.from_params(p, model)
                res[name]['excl'] = time_law(law, samples, rate, warmup,
                                             _Precomputed(model, regs))
        res['compiled']['kernel'] = time_kernel(compiled.from_params(p, model), samples, regs,
                                                rate, warmup)
        if baselines:
            from adaptive_control.laws import law_class
            for name in BASELINES:
                cls = law_class(name, model)
                res[name] = {'incl': time_law(cls.from_params(p, model), samples, rate, warmup),
                             'excl': time_law(cls.from_params(p, model), samples, rate, warmup,
                                              _Precomputed(model, regs))}
        res['agreement_compiled_vs_canonical'] = agreement(
            ArteagaTang.from_params(p, model), compiled.from_params(p, model), samples, rate)
        out['arms'][arm] = res
    out['load_after'] = load_average()
    if verbose:
        print(format_table(out))
    return out


def format_table(res: dict) -> str:
    """Return the result of :func:`run` as a text table."""
    lb, la = res['load_before'], res['load_after']
    lines = [f"Arteaga-Tang step, {res['steps']} steps at {res['rate']:g} Hz replaying a "
             f"canonical saturated closed loop (us); {res['backend']}; load average "
             f"{lb['1min']} before, {la['1min']} after, {lb['cpus']} cpus",
             f"{'arm':<12} {'variant':<16} {'regressors':<10} {'p50':>7} {'p99':>7} "
             f"{'max':>8} {'cpu p50':>8} {'cpu p99':>8}"]
    for arm, r in res['arms'].items():
        for name, by in r.items():
            if name.startswith('agreement') or name == 'regressor_path':
                continue
            for mode, s in by.items():
                lines.append(f"{arm:<12} {name:<16} {mode:<10} {fmt(s['p50_us']):>7} "
                             f"{fmt(s['p99_us']):>7} {fmt(s['max_us']):>8} "
                             f"{fmt(s['cpu_p50_us']):>8} {fmt(s['cpu_p99_us']):>8}")
        if r['regressor_path'] == 'kernel':
            lines.append(f"{arm:<12} compiled incl: the C regressors called inside the kernel; "
                         "incl_py: through the model's methods")
        else:
            lines.append(f"{arm:<12} compiled: the regressors through the model's methods (no "
                         "compiled regressors to call from the kernel)")
        a = r['agreement_compiled_vs_canonical']
        lines.append(f"{arm:<12} compiled vs canonical, largest relative difference: tau "
                     f"{a['tau']:.2e}, theta_hat {a['theta_hat']:.2e}")
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--steps', type=int, default=3000, help='timed steps per variant')
    ap.add_argument('--warmup', type=int, default=300, help='untimed steps first')
    ap.add_argument('--arms', nargs='+', default=['panda', 'reyes_kelly'],
                    choices=['panda', 'reyes_kelly'])
    ap.add_argument('--baselines', action='store_true',
                    help='also time ' + ', '.join(BASELINES) + ' (canonical forms)')
    ap.add_argument('--json', help='also write the results to this JSON file')
    args = ap.parse_args(argv)
    res = run(args.steps, args.warmup, tuple(args.arms), baselines=args.baselines)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
