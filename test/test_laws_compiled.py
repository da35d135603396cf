"""The compiled Arteaga-Tang step (any n, p) equals the canonical form at every sample.

:class:`~adaptive_control.laws.arteaga_tang_compiled.ArteagaTangCompiledStep` (the sampled step
as one numba kernel) and :class:`~adaptive_control.laws.arteaga_tang.ArteagaTang` (the
canonical matrix form) are fed the identical input stream: at each sample the same ``q``,
``q_dot``, reference and held torque, taken from one closed loop that the canonical form drives.
(Two independent closed loops cannot be compared: the saturated 7-joint loop is chaotic, a
1e-13 difference grows to percents within 0.1 s.) ``tau``, ``Z``, ``r`` and the signals must
agree to 1e-9 of their size at every sample, on the Panda (57 parameters: ``lambda_min(P)`` by
the tracker) and on the paper's two-link arm (9 parameters: by ``dsyevr``), with the actuators
saturating, the estimates in the ramps of ``f_b`` (11)-(12) and ``Gamma(t)`` (10) varying.
``theta_hat`` must agree to 1e-9 or to ten times the canonical form's own sensitivity to one
ulp of ``q``, whichever is larger: where ``rho`` reaches 1e6 and ``P`` is nearly singular the
implicit step amplifies the last bit of its inputs (a BLAS sum against a plain one) to ~1e-9
of ``theta_hat`` (on the saturated Panda run: 1e-9 here, 4e-9 between the canonical form and
itself fed one ulp more in ``q``); signals computed from ``theta_hat`` or ``lambda_min(P)``
carry their inputs' tolerances through their formulas (:func:`_signal_tolerances`).
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from adaptive_control import jit
from adaptive_control.laws import law_class
from adaptive_control.laws.arteaga_tang import ArteagaTang, LambdaMinTracker
from adaptive_control.config.files import merged_params
from adaptive_control.plants import make_plant
from adaptive_control.config.nodes import node_params
from adaptive_control.config.robot import load_model
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.trajectory import Trajectory

pytestmark = pytest.mark.skipif(not jit.enabled(), reason='numba not installed or disabled')

TOL = 1e-9
#: the actuators saturate at this fraction of the arm's effort limits (weaker than the arm's, so
#: that the limits act often along a short run)
SATURATION = 0.25


def _compiled():
    from adaptive_control.laws.arteaga_tang_compiled import compiled_class
    cls = compiled_class()
    assert cls is not None
    return cls


@pytest.fixture(scope='module')
def panda():
    p = node_params({'robot': 'panda'}, 'adaptive_controller')
    pp = node_params({'robot': 'panda'}, 'sim_plant')
    return p, pp, load_model(pp)


@pytest.fixture(scope='module')
def two_link():
    p = merged_params(None, 'adaptive_controller')
    return p, merged_params(None, 'sim_plant'), ReyesKelly.from_params(p)


def _hard(p: dict, model) -> dict:
    """``p`` with the estimates starting in the lower ramp of f_b and a time-varying Gamma."""
    q = dict(p)
    m = np.asarray(p.get('bounds.m', model.m), dtype=float)
    q['theta_hat0'] = (m - 0.05).tolist()      # in [L, l] = [m - 1, m - 0.001]
    q['gamma0'] = [0.2] * model.p
    q['arteaga_tang.gamma_d'] = [0.1] * model.p
    q['arteaga_tang.a'] = [0.5] * model.p      # gamma_i(t) = 0.1 exp(-0.5 t) + 0.1
    return q


def _worst(a, b) -> float:
    """``max |a - b|`` relative to ``max(1, max |a|)``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b))) / max(1.0, float(np.max(np.abs(a))))


def _signal_tolerances(law, dt: float, tol_th: float) -> dict:
    """Absolute tolerance of each signal of ``law`` (the canonical form) at this sample.

    ``TOL`` of the signal's size, plus what the tolerances of its inputs give through its
    formula: ``tol_th`` (relative) on ``theta_hat`` for ``eps_norm = ||Y_f theta_hat - tau_f||``,
    ``h_norm = ||Z theta_hat - r||``, ``f_b_norm = ||Gamma (theta_hat+ - nominal)|| / T`` and
    ``sigma_i`` (slope ``1 / (l - L)``); for ``lambda_min_P`` and ``rho`` (9), the tolerance of
    ``lambda_min(P)``: the tracker's certificate, ``1e-12 (1 + max(1, max_i P_ii))``, twice
    (each form is within it of the exact value).
    """
    g = law.gains
    sig = law.signal_dict()
    th = max(1.0, float(np.max(np.abs(law.theta_hat)))) * tol_th
    P = law.Z + law._YtY
    lam_tol = 2e-12 * (1.0 + max(1.0, float(P.diagonal().max())))
    ramp = float(min(np.min(g.l - g.L), np.min(g.U - g.u)))
    gamma_max = float(np.max(law.gamma(law._elapsed)))
    out = {name: TOL * max(1.0, abs(value)) for name, value in sig.items()}
    out['eps_norm'] += np.linalg.norm(law.Y_f) * th
    out['h_norm'] += np.linalg.norm(law.Z) * th
    out['f_b_norm'] += 2.0 * gamma_max * th * np.sqrt(law.p) / dt if dt > 0.0 else 0.0
    out['lambda_min_P'] += lam_tol
    out['rho'] += abs(sig['rho'] - g.rho2) * lam_tol / (sig['lambda_min_P'] + g.eps2)
    out['bound_clips'] = 0.0
    for i in range(law.p):
        out[f'sigma_{i + 1}'] += th / ramp
    return out


def _lockstep(p, pp, model, plant_kind, duration, jitter=False, hook=None):
    """Drive the plant with the canonical law; feed the compiled one the same samples.

    Returns the worst differences (relative to the tolerances) and counts of what the run
    exercised. ``theta_hat`` must agree to ``TOL`` or to 10 times the canonical form's own
    sensitivity, whichever is larger: the difference between the canonical form and a twin fed
    ``q`` one ulp larger (the implicit step solves with ``Gamma + T rho P``, ``rho`` up to 1e6
    and ``P`` nearly singular: it amplifies a change of the last bit of an input, or a BLAS
    sum against a plain one, to 1e-9 of ``theta_hat`` and more; ``tau`` much less).
    """
    canonical = ArteagaTang.from_params(p, model)
    twin = ArteagaTang.from_params(p, model)
    compiled = _compiled().from_params(p, model)
    assert type(compiled) is not ArteagaTang and isinstance(compiled, ArteagaTang)
    assert compiled.signal_names == canonical.signal_names
    traj = (Trajectory.from_params(p, model.n) if model.name == 'reyes_kelly'
            else Trajectory.default_for(model))
    plant = make_plant(plant_kind, model, traj.evaluate(0.0).q_d, np.zeros(model.n),
                       substeps=int(pp.get('substeps', 10)), saturate=True)
    for law in (canonical, twin, compiled):
        law.reset(plant.q, plant.q_dot)
    names = canonical.signal_names
    limit = SATURATION * np.asarray(model.tau_max, dtype=float)
    worst = {'tau': 0.0, 'theta_hat': 0.0, 'signals': 0.0, 'Z': 0.0, 'r': 0.0,
             'sensitivity': 0.0}
    seen = {'f_b': 0, 'saturated': 0, 'gamma': set()}
    rng = np.random.default_rng(5)
    t, dt = 0.0, 0.0
    for k in range(int(round(duration * 1000)) + 1):
        ref = traj.evaluate(t)
        q, q_dot, held = plant.q.copy(), plant.q_dot.copy(), plant.tau_applied.copy()
        if hook is not None:
            hook(k, canonical, compiled, twin)
        tau_c = canonical.update(t, q, q_dot, ref, dt, held)
        tau_j = compiled.update(t, q, q_dot, ref, dt, held)
        twin.update(t, np.nextafter(q, np.inf), q_dot, ref, dt, held)
        worst['sensitivity'] = max(worst['sensitivity'],
                                   _worst(canonical.theta_hat, twin.theta_hat))
        tol_th = max(TOL, 10.0 * worst['sensitivity'])
        where = f'sample {k} (t = {t:.4f} s)'
        for name, a, b, tol in (('tau', tau_c, tau_j, TOL),
                                ('theta_hat', canonical.theta_hat, compiled.theta_hat, tol_th),
                                ('Z', canonical.Z, compiled.Z, TOL),
                                ('r', canonical.r, compiled.r, TOL)):
            err = _worst(a, b)
            assert err <= tol, f'{name} at {where}: relative difference {err:.3g} > {tol:.3g}'
            worst[name] = max(worst[name], err / tol)
        tols = _signal_tolerances(canonical, dt, tol_th)
        for name, a, b in zip(names, canonical.signals(), compiled.signals()):
            assert abs(a - b) <= tols[name], \
                f'signal {name} at {where}: {a!r} != {b!r} (tolerance {tols[name]:.3g})'
            if tols[name] > 0.0:
                worst['signals'] = max(worst['signals'], abs(a - b) / tols[name])
        sig = canonical.signal_dict()
        seen['f_b'] += int(sig['f_b_norm'] > 0.0)
        seen['gamma'].add(sig['gamma_min'])
        dt = 1e-3 * (rng.uniform(0.5, 1.5) if jitter else 1.0)
        applied = plant.step(np.clip(tau_c, -limit, limit), dt)
        seen['saturated'] += int(np.any(applied != tau_c))
        t += dt
    return worst, seen, canonical, compiled


@pytest.mark.parametrize('arm', ['panda', 'two_link'])
def test_compiled_step_equals_canonical_at_every_sample(arm, request):
    """3 s at 1 kHz: saturation, f_b acting, Gamma(t) varying; 1e-9 at every sample."""
    p, pp, model = request.getfixturevalue(arm)
    plant = 'pinocchio' if arm == 'panda' else 'builtin'
    worst, seen, canonical, compiled = _lockstep(_hard(p, model), pp, model, plant, 3.0)
    assert seen['f_b'] > 100, seen                 # the bounding term really acted
    assert seen['saturated'] > 10, seen            # so did the actuator limits
    assert len(seen['gamma']) > 1000, len(seen['gamma'])      # and Gamma(t) varied
    assert compiled.signal_dict()['bound_clips'] == canonical.signal_dict()['bound_clips']
    if arm == 'panda':
        tracker = compiled._lambda_min
        assert isinstance(tracker, LambdaMinTracker)
        # both branches of the tracker ran: certified steps and dsyevr fallbacks
        assert 0 < tracker.fallbacks < tracker.calls == 3001
        assert tracker.calls == canonical._lambda_min.calls


def test_shipped_panda_run_with_varying_periods(panda):
    """The shipped gains (theta_hat(0) = m, constant Gamma) and a jittered period."""
    p, pp, model = panda
    _lockstep(p, pp, model, 'pinocchio', 0.5, jitter=True)


def test_gain_change_and_reset_mid_run(panda):
    p, pp, model = panda
    q = _hard(p, model)
    changed = {**q, 'arteaga_tang.rho1': 4.0, 'arteaga_tang.kappa': 1.5, 'K_p': 30.0,
               'arteaga_tang.lambda_f': 2.0}

    def hook(k, canonical, compiled, twin):
        if k == 150:
            for law in (canonical, compiled, twin):
                law.configure(changed)
        if k == 300:
            theta_hat = canonical.theta_hat
            for law in (canonical, compiled, twin):
                law.reset(law.model.home, np.zeros(law.n), theta_hat)

    _lockstep(q, pp, model, 'pinocchio', 0.45, hook=hook)


def test_make_law_picks_the_compiled_step_for_a_urdf_arm(panda, two_link):
    _, _, model = panda
    assert law_class('arteaga_tang', model) is _compiled()
    # the two-link arm keeps its own fast path; the other laws are unchanged
    assert law_class('arteaga_tang', two_link[2]).__module__.endswith('arteaga_tang_two_link')
    assert law_class('tomei', model).__module__.endswith('tomei')


@pytest.mark.parametrize('value, name', [('0', 'ArteagaTang'), ('auto', 'ArteagaTangCompiledStep')])
def test_switch_selects_the_canonical_form_without_numba(value, name):
    """``ADAPTIVE_CONTROL_JIT=0``: a URDF arm gets the canonical form, else the compiled step."""
    code = ('from adaptive_control.laws import law_class; from adaptive_control.robots import '
            'load; print(law_class("arteaga_tang", load("panda")).__name__)')
    env = {**os.environ, jit.JIT_ENV: value}
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    assert out == [name]


def _started(p, model):
    law = _compiled().from_params(p, model)
    traj = Trajectory.default_for(model)
    law.reset(model.home, np.zeros(model.n))
    law.update(0.0, model.home, np.zeros(model.n), traj.evaluate(0.0), 0.0, np.zeros(model.n))
    law.update(1e-3, model.home, np.zeros(model.n), traj.evaluate(1e-3), 1e-3,
               np.ones(model.n))
    return law, traj


def _state(law):
    return [law.theta_hat, law.Z, law.r, law.Y_f, law.tau_f, law.filt.w_1.copy(),
            law.filt.w_2.copy(), law.signals(), law.tau]


@pytest.mark.parametrize('bad', ['q', 'q_dot', 'tau_applied'])
def test_bad_shape_is_refused_and_loses_nothing(panda, bad):
    p, _, model = panda
    law, traj = _started(p, model)
    before = _state(law)
    args = {'q': model.home, 'q_dot': np.zeros(model.n), 'tau_applied': np.zeros(model.n)}
    args[bad] = np.zeros(model.n - 1)
    with pytest.raises(ValueError, match=bad):
        law.update(2e-3, args['q'], args['q_dot'], traj.evaluate(2e-3), 1e-3,
                   args['tau_applied'])
    for a, b in zip(before, _state(law)):
        np.testing.assert_array_equal(a, b)


def test_bad_regressor_shape_is_refused_and_loses_nothing(panda):
    """``step_arrays`` (regressors computed elsewhere) checks every shape before the kernel."""
    p, _, model = panda
    law, _ = _started(p, model)
    before = _state(law)
    n, n_p = model.n, model.p
    good = [np.zeros(n), np.zeros((n, n_p)), np.zeros((n, n_p)), np.zeros((n, n_p)),
            np.zeros(n)]
    for i, bad in ((0, np.zeros(n + 1)), (1, np.zeros((n, n_p - 1))), (2, np.zeros((n_p, n))),
                   (3, np.zeros(n * n_p)), (4, np.zeros(n - 1))):
        args = list(good)
        args[i] = bad
        with pytest.raises(ValueError, match='shape'):
            law.step_arrays(1e-3, *args)
    with pytest.raises(ValueError, match='period'):
        law.step_arrays(0.0, *good)
    for a, b in zip(before, _state(law)):
        np.testing.assert_array_equal(a, b)


def test_bad_reset_estimate_is_refused_and_loses_nothing(panda):
    p, _, model = panda
    law, _ = _started(p, model)
    before = _state(law)
    for theta_hat in (np.zeros(model.p - 1), np.full(model.p, np.nan)):
        with pytest.raises(ValueError, match='theta_hat'):
            law.reset(model.home, np.zeros(model.n), theta_hat)
    for a, b in zip(before, _state(law)):
        np.testing.assert_array_equal(a, b)


def test_non_finite_measurement_gives_the_canonical_outcome(panda):
    """A NaN in q: the same exception as the canonical form, or the same NaN torque."""
    p, _, model = panda
    outcomes = []
    for law in (ArteagaTang.from_params(p, model), _compiled().from_params(p, model)):
        traj = Trajectory.default_for(model)
        law.reset(model.home, np.zeros(model.n))
        law.update(0.0, model.home, np.zeros(model.n), traj.evaluate(0.0), 0.0)
        q = model.home.copy()
        q[2] = np.nan
        try:
            tau = law.update(1e-3, q, np.zeros(model.n), traj.evaluate(1e-3), 1e-3)
            outcomes.append(('tau', np.isnan(tau).tolist()))
        except Exception as exc:  # noqa: B902 (whatever the canonical form raises)
            outcomes.append((type(exc).__name__, None))
    assert outcomes[0] == outcomes[1]


def test_compiled_tracker_follows_the_canonical_one_through_a_jump(panda):
    """The kernel's lambda_min(P) tracker: same values, same fallbacks, through two jumps.

    A matrix (dsyevr), a small change (certified, no fallback), a new smallest eigenvalue just
    below the last one in another direction (the shifted factor exists, inverse iteration from
    the old vector stays near it: only the certificate catches it), then one far below (the
    shifted factor fails).
    """
    from adaptive_control.laws import arteaga_tang_compiled_kernel as kernel

    p, _, model = panda
    law = _compiled().from_params(p, model)
    canonical = LambdaMinTracker()
    rng = np.random.default_rng(3)
    A = rng.normal(size=(model.p, model.p))
    P = A @ A.T / model.p + 0.5 * np.eye(model.p)
    p_2 = P + 1e-6 * np.eye(model.p)
    w, V = np.linalg.eigh(p_2)
    p_3 = p_2 + (w[0] * (1.0 - 5e-4) - w[1]) * np.outer(V[:, 1], V[:, 1])
    p_4 = p_3 - 0.4 * np.outer(V[:, 3], V[:, 3])
    sequence = [P, p_2, p_3, p_4]
    o_p = int(law._lay[7])
    for k, M in enumerate(sequence):
        law._fw[o_p:o_p + M.size] = M.ravel()
        value, info = kernel._tracked_lambda_min(model.p, law._scal, law._xs, law._vec,
                                                 law._fw, law._lay, law._chars, law._iw)
        assert info == 0
        want = canonical(M)
        assert value == pytest.approx(want, abs=1e-11), k
        assert law._lambda_min.fallbacks == canonical.fallbacks, k
        assert law._lambda_min.calls == canonical.calls == k + 1
        assert value == pytest.approx(np.linalg.eigvalsh(M)[0], abs=1e-11), k
    assert canonical.fallbacks == 3


def _kernel_path(model):
    if model.regressor_functions is None:
        pytest.skip(f'{model.name}: no compiled regressors on this machine (no C compiler)')


def test_regressors_in_the_kernel_equal_the_model_methods_bit_for_bit(panda):
    """The kernel's own sliding variable and C regressors: the model path's numbers exactly.

    One law computes them inside the kernel (the model's compiled C functions called by
    address), the other through the model's methods (``kernel_regressors = False``); the same
    samples, with the held torque given and not (the law's own last torque), a change of
    ``Lambda`` and ``K_p`` mid-run; every output identical at every sample.
    """
    p, pp, model = panda
    _kernel_path(model)
    inside = _compiled().from_params(p, model)
    outside = _compiled().from_params(p, model)
    outside.kernel_regressors = False
    assert (inside.regressor_path, outside.regressor_path) == ('kernel', 'model')
    traj = Trajectory.default_for(model)
    plant = make_plant('pinocchio', model, traj.evaluate(0.0).q_d, np.zeros(model.n),
                       substeps=int(pp.get('substeps', 10)), saturate=True)
    for law in (inside, outside):
        law.reset(plant.q, plant.q_dot)
    for k in range(401):
        if k == 200:
            for law in (inside, outside):
                law.configure({**p, 'Lambda': 3.0, 'K_p': 20.0})
        t = k * 1e-3
        ref = traj.evaluate(t)
        q, q_dot = plant.q.copy(), plant.q_dot.copy()
        held = plant.tau_applied.copy() if k % 3 else None
        dt = 1e-3 if k else 0.0
        tau = inside.update(t, q, q_dot, ref, dt, held)
        np.testing.assert_array_equal(tau, outside.update(t, q, q_dot, ref, dt, held))
        for a, b in zip(_state(inside), _state(outside)):
            np.testing.assert_array_equal(a, b, err_msg=f'sample {k}')
        plant.step(tau, 1e-3)
    assert inside._lambda_min.calls == outside._lambda_min.calls == 401


def test_a_pinocchio_model_keeps_the_model_path_and_the_canonical_numbers():
    """Without compiled regressors the kernel takes the model's arrays (the fallback)."""
    from adaptive_control.robots import load

    model = load('panda', regressors='pinocchio')
    assert model.regressor_functions is None
    p = node_params({'robot': 'panda'}, 'adaptive_controller')
    pp = node_params({'robot': 'panda'}, 'sim_plant')
    assert _compiled().from_params(p, model).regressor_path == 'model'
    _lockstep(_hard(p, model), pp, model, 'pinocchio', 0.3)


@pytest.mark.parametrize('bad', ['q_d', 'q_d_dot', 'q_d_ddot'])
def test_bad_reference_is_refused_and_loses_nothing(panda, bad):
    p, _, model = panda
    _kernel_path(model)
    law, traj = _started(p, model)
    before = _state(law)
    ref = traj.evaluate(2e-3)._replace(**{bad: np.zeros(model.n + 1)})
    with pytest.raises(ValueError, match=f'ref.{bad}: expected {model.n} values'):
        law.update(2e-3, model.home, np.zeros(model.n), ref, 1e-3)
    for a, b in zip(before, _state(law)):
        np.testing.assert_array_equal(a, b)


def test_lists_and_read_only_arrays_give_the_same_step(panda):
    """Inputs that are not writeable contiguous float64 arrays are converted, not refused."""
    p, _, model = panda
    _kernel_path(model)
    (a, traj), (b, _) = _started(p, model), _started(p, model)
    q = model.home + 0.01
    q_dot = np.full(model.n, 0.1)
    frozen = q_dot.copy()
    frozen.flags.writeable = False
    strided = np.repeat(q, 2)[::2]
    for t, given in ((2e-3, lambda ref: (strided, frozen, ref)),
                     (3e-3, lambda ref: (q, q_dot, ref._replace(q_d=ref.q_d.tolist())))):
        ref = traj.evaluate(t)
        tau = a.update(t, q, q_dot, ref, 1e-3)
        np.testing.assert_array_equal(tau, b.update(t, *given(ref), 1e-3))
        for x, y in zip(_state(a), _state(b)):
            np.testing.assert_array_equal(x, y)


_SIGNATURES = '''
import numpy as np
from adaptive_control.laws import arteaga_tang_compiled_kernel as kernel
from adaptive_control.laws.arteaga_tang_compiled import compiled_class
from adaptive_control.robots import load
from adaptive_control.trajectory import Trajectory
from adaptive_control.config.nodes import node_params
cls = compiled_class()
before = [str(s) for s in kernel.step_model.signatures]
model = load('panda')
law = cls.from_params(node_params({'robot': 'panda'}, 'adaptive_controller'), model)
traj = Trajectory.default_for(model)
law.reset(model.home, np.zeros(model.n))
for k in range(3):
    law.update(k * 1e-3, model.home, np.zeros(model.n), traj.evaluate(k * 1e-3), 1e-3 if k else 0.0)
print(law.regressor_path, len(before), before == [str(s) for s in kernel.step_model.signatures])
'''


def test_the_warm_up_compiles_the_signature_the_step_calls(panda):
    """A node's first sample compiles nothing: ``compiled_class`` built what update calls.

    ``step_model`` is compiled for explicit argument types (it is never called there); a
    call with other types (an int32 address array, a read-only buffer) would compile again,
    for seconds, at the first sample of a node.
    """
    _kernel_path(panda[2])
    out = subprocess.run([sys.executable, '-c', _SIGNATURES], capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    assert out == ['kernel', '1', 'True']
