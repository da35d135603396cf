"""The numba-compiled kernels give the Python code's results bit for bit (adaptive_control.jit).

The compiled Arteaga-Tang step (:class:`ArteagaTangCompiled`) and the Python form
(:class:`ArteagaTangTwoLink`) are driven side by side with the same inputs, over closed loops that
exercise every branch of the step: the paper's run, estimates starting in the ramps of f_b, a
time-varying Gamma, the discontinuous sign, gain changes, a reset, varying periods and held
torques that are not the commanded ones. ``tau``, ``theta_hat``, ``Z``, ``r``, ``Y_f`` and
``tau_f`` must be identical; the signals too, except ``eps_norm`` and ``h_norm`` (to round-off).
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from adaptive_control import jit
from adaptive_control.robots import closed_form as model
from adaptive_control.laws import law_class, make_law
from adaptive_control.laws.arteaga_tang_two_link import ArteagaTangTwoLink as ArteagaTang
from adaptive_control.robots.reyes_kelly import ReyesKelly
from adaptive_control.config.files import merged_params
from adaptive_control.plants.two_link import TwoLinkPlant as Plant
from adaptive_control.trajectory import Trajectory

pytestmark = pytest.mark.skipif(not jit.enabled(), reason='numba not installed or disabled')

ROUND_OFF_SIGNALS = ('eps_norm', 'h_norm')


def _compiled_class():
    from adaptive_control.laws.arteaga_tang_two_link import ArteagaTangCompiled
    return ArteagaTangCompiled


def _assert_same(py, fast, k, tau_py, tau_fast):
    where = f'sample {k}'
    np.testing.assert_array_equal(tau_fast, tau_py, err_msg=f'tau at {where}')
    np.testing.assert_array_equal(fast.theta_hat, py.theta_hat, err_msg=f'theta_hat at {where}')
    np.testing.assert_array_equal(fast.Z, py.Z, err_msg=f'Z at {where}')
    np.testing.assert_array_equal(fast.r, py.r, err_msg=f'r at {where}')
    np.testing.assert_array_equal(fast.Y_f, py.Y_f, err_msg=f'Y_f at {where}')
    np.testing.assert_array_equal(fast.tau_f, py.tau_f, err_msg=f'tau_f at {where}')
    for name, a, b in zip(py.signal_names, py.signals(), fast.signals()):
        if name in ROUND_OFF_SIGNALS:
            assert b == pytest.approx(a, rel=1e-8, abs=1e-12), f'{name} at {where}'
        else:
            assert b == a or (a != a and b != b), f'{name} at {where}: {a!r} != {b!r}'


def _side_by_side(p, duration, rate=1000.0, hook=None, jitter=False):
    """Both forms on one closed loop (the plant driven by the Python form's torque)."""
    py = ArteagaTang.from_params(p)
    fast = _compiled_class().from_params(p)
    assert type(fast) is not type(py)
    arm = ReyesKelly.from_params(p)
    traj = Trajectory.from_params(p)
    plant = Plant(arm, saturate=True)
    rng = np.random.default_rng(3)
    for law in (py, fast):
        law.reset(plant.q, plant.q_dot)
    t, dt = 0.0, 0.0
    stats = {'bounded_steps': 0, 'samples': 0}
    for k in range(int(round(duration * rate)) + 1):
        ref = traj.evaluate(t)
        q, q_dot = plant.q.copy(), plant.q_dot.copy()
        held = plant.tau_applied
        if hook is not None:
            hook(k, py, fast, q, q_dot)
        tau_py = py.update(t, q, q_dot, ref, dt, held)
        tau_fast = fast.update(t, q, q_dot, ref, dt, held)
        _assert_same(py, fast, k, tau_py, tau_fast)
        stats['samples'] += 1
        stats['bounded_steps'] += int(not py._inside)
        dt = 1.0 / rate * (rng.uniform(0.5, 2.0) if jitter else 1.0)
        plant.step(tau_py, dt)
        t += dt
    return stats


def test_make_law_builds_the_compiled_form():
    p = merged_params()
    assert law_class('arteaga_tang') is _compiled_class()
    assert isinstance(make_law('arteaga_tang', p), _compiled_class())


def test_paper_run_is_bit_identical():
    """3 s of the paper's run: the transient, where the estimates leave the lower bound."""
    stats = _side_by_side(merged_params(), 3.0)
    assert stats['bounded_steps'] > 100          # the f_b branch ran, not only the fast path


def test_bit_identical_from_the_ramps_with_varying_gamma_and_periods():
    p = merged_params()
    common_m = np.array(p['bounds.m'], float)
    common_M = np.array(p['bounds.M'], float)  # noqa: N806 (the paper's M)
    start = (common_m + common_M) / 2.0
    start[[0, 3, 5]] = common_M[[0, 3, 5]] + 0.9     # upper ramp (u, U)
    start[[1, 6]] = common_m[[1, 6]] - 0.5           # lower ramp (L, l)
    start[8] = common_m[8] - 1.0                     # on L
    p = {**p, 'theta_hat0': start.tolist(), 'arteaga_tang.a': [0.5] * 9,
         'gamma0': [0.2] * 9, 'model.v_c': 0.0}
    stats = _side_by_side(p, 1.0, jitter=True)
    assert stats['bounded_steps'] > 10


def test_bit_identical_across_gain_changes_and_a_reset():
    p = merged_params()
    changed = {**p, 'arteaga_tang.rho1': 5.0, 'arteaga_tang.lambda_f': 2.0,
               'arteaga_tang.lambda': 0.01, 'K_p': [120.0, 40.0]}

    def hook(k, py, fast, q, q_dot):
        if k == 300:
            py.configure(changed)
            fast.configure(changed)
        if k == 600:                                 # a restart that keeps theta_hat
            theta = py.theta_hat
            py.reset(q, q_dot, theta_hat=theta)
            fast.reset(q, q_dot, theta_hat=theta)

    _side_by_side(p, 1.0, hook=hook)


def test_sequences_and_bad_shapes_behave_as_the_python_form():
    p = merged_params()
    py, fast = ArteagaTang.from_params(p), _compiled_class().from_params(p)
    traj = Trajectory.from_params(p)
    q, q_dot = [0.1, 0.2], [0.0, 0.0]
    for law in (py, fast):
        law.reset(q, q_dot)
        law.update(0.0, q, q_dot, traj.evaluate(0.0), 0.0)
    ref = traj.evaluate(1e-3)
    # plain sequences and an integer array are accepted, with the same result
    a = py.update(1e-3, q, np.array([0, 0]), ref, 1e-3, [1.0, 2.0])
    b = fast.update(1e-3, q, np.array([0, 0]), ref, 1e-3, [1.0, 2.0])
    np.testing.assert_array_equal(a, b)
    # a wrong length is an error, never a read past the end of an array
    for law in (py, fast):
        with pytest.raises(ValueError):
            law.update(2e-3, [0.1, 0.2, 0.3], q_dot, ref, 1e-3)


def test_non_finite_state_gives_the_same_outcome():
    p = merged_params()
    py, fast = ArteagaTang.from_params(p), _compiled_class().from_params(p)
    traj = Trajectory.from_params(p)
    q = np.array([0.1, 0.2])
    outcomes = []
    for law in (py, fast):
        law.reset(q, np.zeros(2))
        law.update(0.0, q, np.zeros(2), traj.evaluate(0.0), 0.0)
        try:
            outcomes.append(('ok', law.update(1e-3, np.array([np.nan, 0.2]), np.zeros(2),
                                              traj.evaluate(1e-3), 1e-3).tolist()))
        except Exception as exc:  # noqa: BLE001 (the outcome is what is compared)
            outcomes.append((type(exc).__name__, str(exc)))
    assert outcomes[0][0] == outcomes[1][0]
    if outcomes[0][0] == 'ok':
        np.testing.assert_array_equal(outcomes[0][1], outcomes[1][1])


def test_compiled_plant_integrator_is_bit_identical():
    from adaptive_control.plants.two_link import integrator

    compiled = integrator()
    assert compiled is not model.rk4_hold
    arm = ReyesKelly.from_params(merged_params())
    theta = tuple(np.asarray(arm.theta, float).tolist())
    rng = np.random.default_rng(7)
    for v_c in (float(arm.v_c), 0.0):
        for _ in range(200):
            q1, q2, v1, v2 = rng.uniform(-3, 3, 4).tolist()
            tau = tuple(rng.uniform(-40, 40, 2).tolist())
            args = (theta, v_c, tau, 1e-4, 10, q1, q2, v1, v2)
            assert compiled(*args) == model.rk4_hold(*args)


@pytest.mark.parametrize('value, compiled', [('0', False), ('1', True), ('auto', True)])
def test_switch(value, compiled):
    """``ADAPTIVE_CONTROL_JIT`` selects the form; ``0`` gives the Python one."""
    code = ('from adaptive_control import jit; from adaptive_control.laws import law_class; '
            'print(jit.enabled(), law_class("arteaga_tang").__name__)')
    env = {**os.environ, jit.JIT_ENV: value}
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out == ([str(compiled), 'ArteagaTangCompiled' if compiled else 'ArteagaTangTwoLink'])
