"""The shipped Reyes-Kelly URDF through Pinocchio against the closed form (SPEC 2).

``theta_phys`` are SPEC 2's physical formulas evaluated on the CICESE data the URDF holds, so
the two models describe the same arm exactly (the paper's nominal theta agrees to 0.2 %).

Base parameters. A URDF body has first moments across its link as well as along it, so the
generic reduction finds 6 rigid-body base parameters for this arm: ``link1.mx``, ``link2.mx``
(first moments across the links: ``cos q1``, ``cos(q1 + q2)`` in gravity and ``sin q2`` in
``H``), ``link1.mz`` (t4 / g), ``link1.Iyy`` (t1), ``link2.mz`` (one parameter for both t2 and
t5: t2 = l1 m2 lc2 and t5 = g m2 lc2), ``link2.Iyy`` (t3); 10 with friction. The closed form
has 5 (9 with friction) because it assumes the centres of mass on the link lines and treats
its gravity coefficients t4, t5 as parameters independent of t1..t3. The URDF model in those
coordinates is ``split_gravity=True, zero_params=('link1.mx', 'link2.mx')``: exactly 9 base
parameters, and :meth:`UrdfModel.aligned_to` maps it onto the closed form.
"""
from __future__ import annotations

import numpy as np
import pytest

from adaptive_control.robots import load, shipped_urdf
from adaptive_control.robots.reyes_kelly import ReyesKelly, THETA
from adaptive_control.robots.urdf import UrdfModel

M1, L1, LC1, I1, M2, LC2, I2, G = 23.902, 0.45, 0.091, 1.266, 3.880, 0.048, 0.093, 9.81
THETA_PHYS = np.array([M1 * LC1 ** 2 + M2 * (L1 ** 2 + LC2 ** 2) + I1 + I2, M2 * L1 * LC2,
                       M2 * LC2 ** 2 + I2, G * (M1 * LC1 + M2 * L1), G * M2 * LC2,
                       2.288, 0.175, 7.6095, 1.734])
PATH = shipped_urdf('reyes_kelly')
CLOSED_FORM_COORDINATES = {'split_gravity': True, 'zero_params': ('link1.mx', 'link2.mx')}


@pytest.fixture(scope='module')
def urdf():
    return UrdfModel.from_file(PATH)


@pytest.fixture(scope='module')
def closed():
    return ReyesKelly(theta=THETA_PHYS)


@pytest.fixture(scope='module')
def aligned(closed):
    return UrdfModel.from_file(PATH, **CLOSED_FORM_COORDINATES).aligned_to(closed)


def states(count=200, seed=2002):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2),
               rng.uniform(-50, 50, 2))


def rel_close(a, b, rel):
    np.testing.assert_allclose(a, b, rtol=0, atol=rel * max(1.0, np.abs(b).max()))


def test_the_physical_data_are_the_papers_theta_to_about_0_2_percent():
    # t2 = 0.083808 against the printed 0.084 (three decimals) is the largest, 0.23 %
    np.testing.assert_allclose(THETA_PHYS, THETA, rtol=2.5e-3)


def test_the_urdf_file(urdf):
    text = PATH.read_text()
    assert '<visual' not in text and '<collision' not in text
    assert urdf.name == 'reyes_kelly' and urdf.joint_names == ('joint1', 'joint2')
    assert urdf.joint_types == ('continuous', 'continuous')
    np.testing.assert_array_equal(urdf.limits.effort, [150.0, 15.0])
    np.testing.assert_array_equal(urdf.limits.lower, [-np.inf, -np.inf])
    np.testing.assert_array_equal(urdf.limits.upper, [np.inf, np.inf])
    np.testing.assert_array_equal(urdf.limits.velocity, [np.inf, np.inf])
    np.testing.assert_array_equal(urdf.damping, THETA_PHYS[5:7])
    np.testing.assert_array_equal(urdf.coulomb, THETA_PHYS[7:9])
    # the closed-form model points at the same file
    assert ReyesKelly().urdf == text
    assert isinstance(load(str(PATH)), UrdfModel)
    assert isinstance(load('reyes_kelly'), ReyesKelly)


def test_dynamics_equal_the_closed_form(urdf, closed):
    for q, v, w, a in states():
        rel_close(urdf.Y_a(q, v, w, a) @ urdf.theta, closed.Y_a(q, v, w, a) @ THETA_PHYS, 1e-10)
        rel_close(urdf.Y_1(q, v) @ urdf.theta, closed.Y_1(q, v) @ THETA_PHYS, 1e-10)
        rel_close(urdf.Y_2(q, v) @ urdf.theta, closed.Y_2(q, v) @ THETA_PHYS, 1e-10)


def test_forward_dynamics_equal_the_closed_form(urdf, closed, aligned):
    for q, v, tau, _ in states(100):
        tau = 10 * tau
        want = closed.forward_dynamics(q, v, tau)
        rel_close(urdf.forward_dynamics(q, v, tau), want, 1e-10)
        rel_close(aligned.forward_dynamics(q, v, tau), want, 1e-10)


def test_base_parameters_generic(urdf):
    assert urdf.p == 10
    assert urdf.param_names == ('link1.mx', 'link1.mz', 'link1.Iyy', 'link2.mx', 'link2.mz',
                                'link2.Iyy', 'joint1.f_v', 'joint2.f_v', 'joint1.f_c',
                                'joint2.f_c')
    th = dict(zip(urdf.param_names, urdf.theta))
    assert th['link1.mx'] == 0.0 and th['link2.mx'] == 0.0
    # link1.Iyy absorbs l1^2 link2.m, link1.mz absorbs -l1 link2.m (z points down the link)
    assert urdf.base_expression(2) == 'link1.Iyy + 0.2025 link2.m'
    assert urdf.base_expression(1) == 'link1.mz - 0.45 link2.m'
    assert th['link1.Iyy'] + th['link2.Iyy'] == pytest.approx(THETA_PHYS[0], rel=1e-12)
    assert -L1 * th['link2.mz'] == pytest.approx(THETA_PHYS[1], rel=1e-12)
    assert th['link2.Iyy'] == pytest.approx(THETA_PHYS[2], rel=1e-12)
    assert -G * th['link1.mz'] == pytest.approx(THETA_PHYS[3], rel=1e-12)
    assert urdf.param_units[:3] == ('kg m', 'kg m', 'kg m^2')


def test_nine_base_parameters_in_the_closed_forms_coordinates():
    model = UrdfModel.from_file(PATH, **CLOSED_FORM_COORDINATES)
    assert model.p == 9
    assert sum(not n.endswith(('.f_v', '.f_c')) for n in model.param_names) == 5


def test_aligned_to_the_closed_form(aligned, closed):
    assert aligned.param_names == closed.param_names
    assert aligned.param_units == closed.param_units
    np.testing.assert_array_equal(aligned.m, closed.m)
    np.testing.assert_array_equal(aligned.M, closed.M)
    np.testing.assert_allclose(aligned.theta, THETA_PHYS, rtol=1e-9, atol=0)
    for q, v, w, a in states():
        rel_close(aligned.Y_a(q, v, w, a), closed.Y_a(q, v, w, a), 1e-10)
        rel_close(aligned.Y_1(q, v), closed.Y_1(q, v), 1e-10)
        rel_close(aligned.Y_2(q, v), closed.Y_2(q, v), 1e-9)


def test_generic_model_cannot_be_aligned_to_the_closed_form(urdf, closed):
    with pytest.raises(ValueError, match='do not describe the same identifiable parameters'
                       ) as err:
        urdf.aligned_to(closed)
    msg = str(err.value)
    assert str(PATH) in msg
    assert 'not expressible by the reference: link1.mx, link2.mx' in msg
    assert 'not expressible by this model: theta_2, theta_5' in msg


def test_alignment_needs_the_same_v_c(closed):
    model = UrdfModel.from_file(PATH, v_c=0.0, **CLOSED_FORM_COORDINATES)
    with pytest.raises(ValueError, match='v_c = 0.001 there, 0.0 here'):
        model.aligned_to(closed)


@pytest.mark.slow
def test_ten_second_arteaga_tang_run_through_the_urdf_path_equals_the_closed_form(aligned,
                                                                                  closed):
    """The URDF path and the closed form agree within 1e-6 in q and tau.

    The paper's law and gains for 10 s at 1 kHz, once through the URDF path (regressors from
    Pinocchio in the closed form's coordinates, the canonical law, the Pinocchio plant: ABA
    plus the URDF's friction) and once through the closed form (the unrolled two-link law, the
    compiled closed-form plant).
    """
    from adaptive_control.laws.arteaga_tang import ArteagaTang
    from adaptive_control.config.files import merged_params
    from adaptive_control.simulate import simulate

    p_ctrl = merged_params(None, 'adaptive_controller')
    p_plant = merged_params(None, 'sim_plant')
    ref = simulate('arteaga_tang', p_ctrl, 10.0, robot=closed, plant_params=p_plant)
    law = ArteagaTang.from_params(p_ctrl, aligned)
    assert type(ref.meta) is dict and ref.meta['plant'] == 'builtin'
    # the Pinocchio plant with the closed-form plant's integrator (RK4, 10 sub-steps): the two
    # paths then differ by their models only (the default, implicit-friction plant differs
    # from RK4 by its integration error, 1.3e-6 rad over these 10 s)
    from adaptive_control.plants.rigid import RigidPlant
    plant = RigidPlant(aligned, substeps=10, saturate=False, integrator='rk4')
    run = simulate(law, p_ctrl, 10.0, plant_params=p_plant, plant=plant)
    assert run.meta['robot'] == 'reyes_kelly' and run.meta['plant'] == 'pinocchio'
    assert np.all(np.isfinite(run.q)) and np.all(np.isfinite(run.tau))
    assert np.max(np.abs(run.q - ref.q)) <= 1e-6
    assert np.max(np.abs(run.tau - ref.tau)) <= 1e-6
    # the same parameter estimates too (same coordinates), and the law did identify them
    assert np.max(np.abs(run.theta_hat - ref.theta_hat)) <= 1e-5
    assert run.theta_tilde_norm[-1] < 0.01 * np.linalg.norm(THETA_PHYS)
