"""The Pinocchio plant with stiff Coulomb friction, against a tight-tolerance reference.

The smooth Coulomb term ``f_c tanh(v / v_c)`` (``v_c = 1e-3`` rad/s) has slope ``f_c / v_c``
at ``v = 0``: with a light link the arm's fastest mode is ``lambda ~ f_c / (v_c h_min)``, and
explicit RK4 at the default 10 sub-steps per 1 ms (``h = 0.1`` ms) is unstable once ``h lambda
> 2.78``. The reference here is the same ODE (``model.forward_dynamics``, the torque held over
each 1 ms period) integrated by scipy's Radau (implicit, order 5) with its exact Jacobian at
``rtol = 1e-8``, ``atol = 1e-10`` (within 3e-12 rad of ``rtol = 1e-10`` on the light wrist):
independent of the plant's own integrators.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from adaptive_control.plants import make_plant
from adaptive_control.plants.rigid import RigidPlant, friction_kernel, friction_solve
from adaptive_control.robots import DATA_DIR
from adaptive_control.robots.urdf import UrdfModel

#: planar 2R arm in the x-z plane, a light distal link (H_22 ~ 3.5e-4 kg m^2) with large
#: Coulomb friction: h lambda ~ 0.5 / (1e-3 * 3.5e-4) * 1e-4 ~ 140 at 10 sub-steps per ms
LIGHT_WRIST = """<?xml version="1.0"?>
<robot name="light_wrist">
  <link name="base"/>
  <link name="upper">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <link name="wrist">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <parent link="base"/> <child link="upper"/> <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="5" effort="50"/>
    <dynamics damping="0.2" friction="1.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <parent link="upper"/> <child link="wrist"/> <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="5" effort="10"/>
    <dynamics damping="0.01" friction="0.5"/>
  </joint>
</robot>
"""

DT = 1e-3


def _reference(model, q0, torque, periods):
    """Return q (periods + 1, n) of the ODE by Radau, torque held over each period.

    The Jacobian is exact: ``pinocchio.computeABADerivatives`` and the friction's slope.
    """
    n = model.n
    data = model.pin_model.createData()
    y = np.concatenate([q0, np.zeros(n)])
    out = [y[:n].copy()]
    for k in range(periods):
        tau = torque(k * DT, y[:n])

        def rhs(_t, s, tau=tau):
            return np.concatenate([s[n:], model.forward_dynamics(s[:n], s[n:], tau)])

        def jac(_t, s, tau=tau):
            q, v = s[:n], s[n:]
            t = np.tanh(v / model.v_c)
            phi = model.damping * v + model.coulomb * t
            slope = model.damping + model.coulomb / model.v_c * (1.0 - t * t)
            # (derivatives in the tangent space: d/dq of the angle, continuous joints too)
            pin.computeABADerivatives(model.pin_model, data, model.pin_configuration(q), v,
                                      tau - phi)
            m_inv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
            J = np.zeros((2 * n, 2 * n))
            J[:n, n:] = np.eye(n)
            J[n:, :n] = data.ddq_dq
            J[n:, n:] = data.ddq_dv - m_inv * slope
            return J

        sol = solve_ivp(rhs, (0.0, DT), y, method='Radau', rtol=1e-8, atol=1e-10, jac=jac)
        assert sol.success
        y = sol.y[:, -1]
        out.append(y[:n].copy())
    return np.array(out)


def _run(plant, torque, periods):
    out = [plant.q.copy()]
    for k in range(periods):
        plant.step(torque(k * DT, plant.q), DT)
        out.append(plant.q.copy())
    return np.array(out)


def _light_wrist_case():
    model = UrdfModel.from_string(LIGHT_WRIST, regressors='pinocchio')
    q0 = np.array([0.3, -0.2])

    def torque(t, q):
        # gravity plus sinusoids around the friction levels: both joints stick and slip
        g = pin.computeGeneralizedGravity(model.pin_model, model.pin_model.createData(), q)
        return g + np.array([1.5 * np.sin(2 * np.pi * 4 * t), 0.8 * np.sin(2 * np.pi * 6 * t)])
    return model, q0, torque


@pytest.fixture(scope='module')
def light_wrist():
    model, q0, torque = _light_wrist_case()
    periods = 300
    return model, q0, torque, periods, _reference(model, q0, torque, periods)


def test_the_light_wrist_is_stiff_beyond_rk4s_limit(light_wrist):
    """At 10 sub-steps per ms ``h lambda``, ``lambda = (f_c / v_c + D) / H_min``, is >> 2.78."""
    model, q0, *_ = light_wrist
    upper = pin.crba(model.pin_model, model.pin_model.createData(), q0)
    h_min = np.linalg.eigvalsh(np.triu(upper) + np.triu(upper, 1).T).min()
    lam = np.max(model.coulomb / model.v_c + model.damping) / h_min
    assert 1e-4 * lam > 50.0


def test_default_pinocchio_plant_tracks_the_reference_with_stiff_friction(light_wrist):
    """The default plant (10 sub-steps per ms) stays within 3e-5 rad of the reference.

    Measured: 8.3e-6 rad (7.8e-8 at 100 sub-steps: second order); the explicit RK4 at the same
    step (the former default) is off by 2.0e-3 rad.
    """
    model, q0, torque, periods, ref = light_wrist
    assert np.ptp(ref[:, 1]) > 0.1                  # the wrist really moves (and sticks)
    plant = make_plant('pinocchio', model, q0, saturate=False)
    assert plant.integrator == 'imex'
    err = np.max(np.abs(_run(plant, torque, periods) - ref))
    assert err <= 3e-5, err
    rk4 = RigidPlant(model, q0, saturate=False, integrator='rk4')
    err_rk4 = np.max(np.abs(_run(rk4, torque, periods) - ref))
    assert err_rk4 > 1e-3, err_rk4


def test_implicit_friction_is_stable_at_one_substep_per_period(light_wrist):
    """One step per ms (``h lambda ~ 1400``) stays bounded and near the reference (1e-3 rad)."""
    model, q0, torque, periods, ref = light_wrist
    plant = RigidPlant(model, q0, substeps=1, saturate=False)
    out = _run(plant, torque, periods)
    assert np.all(np.isfinite(out))
    assert np.max(np.abs(out - ref)) <= 1e-3


@pytest.mark.parametrize('which', ['panda', 'reyes_kelly'])
def test_shipped_arms_through_the_pinocchio_plant_match_the_reference(which):
    """The Panda and the paper's arm (URDF), default plant, 0.2 s: within 1e-5 rad.

    Torques beyond the friction levels, so the joints slip and stick (0.07-0.4 rad of motion on
    the Panda). Measured: 1.7e-6 rad on the Panda (RK4 at the same step, ``h lambda ~ 200``
    there: 4.3e-4), 2.5e-6 on the paper's arm (RK4: 1.9e-6).
    """
    model = UrdfModel.from_file(DATA_DIR / f'{which}.urdf', regressors='pinocchio')
    data = model.pin_model.createData()
    n = model.n
    q0 = 0.5 * (np.maximum(model.limits.lower, -2.0) + np.minimum(model.limits.upper, 2.0))
    amp = 2.0 * model.coulomb + 0.02 * model.tau_max   # beyond friction: the joints slip
    freq = np.linspace(2.0, 5.0, n)

    def torque(t, q):
        return pin.computeGeneralizedGravity(model.pin_model, data, model.pin_configuration(q)) \
            + amp * np.sin(2 * np.pi * freq * t)

    periods = 200
    ref = _reference(model, q0, torque, periods)
    plant = make_plant('pinocchio', model, q0, saturate=False)
    assert plant.integrator == 'imex'
    err = np.max(np.abs(_run(plant, torque, periods) - ref))
    assert err <= 1e-5, err


def test_friction_solve_compiled_and_python_agree_and_solve_the_stage():
    """The kernel solves M (x - vhat) + c phi(x) = 0; numba and Python give the same bits."""
    rng = np.random.default_rng(3)
    kernel = friction_kernel()
    for _ in range(50):
        A = rng.normal(size=(3, 3))
        M = A @ A.T + 1e-4 * np.eye(3)
        vhat = rng.normal(scale=rng.choice([1e-4, 1e-2, 1.0]), size=3)
        damping, coulomb = rng.uniform(0, 1, 3), rng.uniform(0, 2, 3)
        c, v_c = 1e-4 * rng.uniform(0.1, 1.0), 1e-3
        x, y = np.zeros(3), np.zeros(3)
        kernel(np.triu(M), vhat, c, damping, coulomb, v_c, x)
        friction_solve(np.triu(M), vhat, c, damping, coulomb, v_c, y)
        np.testing.assert_array_equal(x, y)
        res = M @ (x - vhat) + c * (damping * x + coulomb * np.tanh(x / v_c))
        assert np.max(np.abs(res)) <= 1e-12 * max(1.0, np.max(np.abs(M @ vhat)))


def test_friction_solve_passes_nan_through():
    x = np.zeros(2)
    friction_kernel()(np.eye(2), np.array([np.nan, 0.0]), 1e-4, np.ones(2), np.ones(2), 1e-3, x)
    assert np.isnan(x).any()


def test_bad_integrator_is_refused():
    model = UrdfModel.from_string(LIGHT_WRIST, regressors='pinocchio')
    with pytest.raises(ValueError, match="'integrator'"):
        RigidPlant(model, integrator='euler')
    frictionless = UrdfModel.from_string(LIGHT_WRIST, regressors='pinocchio', v_c=0.0)
    assert RigidPlant(frictionless).integrator == 'rk4'
    with pytest.raises(ValueError, match='v_c > 0'):
        RigidPlant(frictionless, integrator='imex')
