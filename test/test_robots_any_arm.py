"""URDFs as public arms write them: point masses, rounded right angles, and what is not a URDF.

Each test is a case a real URDF hit (SO-101, TALOS' arm and Baxter write links as point
masses; xArm7 writes ``rpy="-1.5708"``), or an input that must be refused with its real cause.
Real engines throughout (Pinocchio, MuJoCo); no mocks.
"""
from __future__ import annotations

import re

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from adaptive_control import robots
from adaptive_control.plants.mujoco import MujocoPlant
from adaptive_control.config.robot import robot_arguments
from adaptive_control.robots.urdf import UrdfModel

ZERO6 = 'ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"'


def _joint(name, parent, child, xyz, axis, rpy='0 0 0', effort=5):
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
            f'<limit lower="-2" upper="2" effort="{effort}" velocity="5"/></joint>')


def _link(name, mass, com, inertia=ZERO6):
    return (f'<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{mass}"/>'
            f'<inertia {inertia}/></inertial></link>')


#: a 3-joint arm whose last two links are point masses (mass, zero inertia tensor)
POINT_MASS_ARM = ('<robot name="pointy"><link name="base"/>'
                  + _joint('j1', 'base', 'l1', '0 0 0.1', '0 0 1')
                  + _link('l1', 0.3, '0 0 0.03', 'ixx="2e-4" iyy="2e-4" izz="1e-4" ixy="0" '
                          'ixz="0" iyz="0"')
                  + _joint('j2', 'l1', 'l2', '0 0 0.05', '0 1 0')
                  + _link('l2', 0.2, '0.15 0 0')
                  + _joint('j3', 'l2', 'l3', '0.2 0 0', '0 1 0', effort=2)
                  + _link('l3', 0.1, '0.1 0 0.02') + '</robot>')


def _states(n, count, seed):
    rng = np.random.default_rng(seed)
    return [tuple(rng.uniform(-1.5, 1.5, n) for _ in range(4)) for _ in range(count)]


# --- point masses ----------------------------------------------------------------------------

def test_point_masses_are_accepted_and_match_rnea():
    model = UrdfModel.from_string(POINT_MASS_ARM)
    assert model.n == 3
    data = model.pin_model.createData()
    for q, v, _, a in _states(3, 20, 1):
        tau = pin.rnea(model.pin_model, data, q, v, a)
        np.testing.assert_allclose(model.Y_a(q, v, v, a) @ model.theta, tau, rtol=1e-10,
                                   atol=1e-12)


def test_mujoco_simulates_the_point_masses_as_pinocchio_does():
    model = UrdfModel.from_string(POINT_MASS_ARM)
    plant = MujocoPlant(model, friction=False)
    m, d = plant.mjmodel, plant.mjdata
    data = model.pin_model.createData()
    for q, v, tau, _ in _states(3, 10, 2):
        d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q, v, tau
        mujoco.mj_forward(m, d)
        aba = pin.aba(model.pin_model, data, q, v, tau)
        # MuJoCo's inertia floor (1e-12 kg m^2 per point mass) is 1e-8 of these links'
        np.testing.assert_allclose(d.qacc, aba, rtol=1e-6, atol=1e-6 * np.abs(aba).max())


def test_a_point_mass_on_the_joint_axis_moves_no_mass():
    text = ('<robot name="x"><link name="a"/>' + _joint('j', 'a', 'b', '0 0 0', '0 0 1')
            + _link('b', 1.0, '0 0 0.3') + '</robot>')
    with pytest.raises(ValueError, match=r'joint\(s\) j move no mass'):
        UrdfModel.from_string(text)


@pytest.mark.parametrize('inertia, pattern', [
    ('ixx="1" iyy="1" izz="1" ixy="2" ixz="0" iyz="0"', 'not positive semi-definite'),
    ('ixx="-1e-3" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"', 'not positive semi-definite'),
    ('ixx="1" iyy="1" izz="2.5" ixy="0" ixz="0" iyz="0"', 'triangle inequality'),
])
def test_impossible_inertias_are_still_refused(inertia, pattern):
    text = POINT_MASS_ARM.replace(f'<mass value="0.2"/><inertia {ZERO6}/>',
                                  f'<mass value="0.2"/><inertia {inertia}/>')
    assert text != POINT_MASS_ARM
    with pytest.raises(ValueError, match=f"link 'l2': inertia .*{pattern}"):
        UrdfModel.from_string(text)


# --- what is wrong, said as it is -------------------------------------------------------------

def test_a_huge_mass_is_out_of_range():
    text = POINT_MASS_ARM.replace('<mass value="0.2"/>', '<mass value="1e300"/>')
    with pytest.raises(ValueError, match=r"link 'l2': mass 1e\+300 kg is out of range"):
        UrdfModel.from_string(text)


def test_a_link_with_two_parents_names_both_joints():
    text = POINT_MASS_ARM.replace('</robot>', _joint('j4', 'l1', 'l3', '0 0 0', '0 1 0')
                                  + '</robot>')
    with pytest.raises(ValueError, match=r"joint 'j4': link 'l3' already has a parent, "
                                         r"through joint 'j3'"):
        UrdfModel.from_string(text)


def test_a_kinematic_loop_names_its_joints_and_links():
    # base is the root; l1 -> l2 -> l3 -> l1 is a loop (each link has one parent)
    text = ('<robot name="loop"><link name="base"/>' + _link('l1', 1, '0.1 0 0')
            + _link('l2', 1, '0.1 0 0') + _link('l3', 1, '0.1 0 0')
            + _joint('a', 'l3', 'l1', '0 0 0', '0 1 0')
            + _joint('b', 'l1', 'l2', '0.2 0 0', '0 1 0')
            + _joint('c', 'l2', 'l3', '0.2 0 0', '0 1 0')
            + _joint('d', 'base', 'l0', '0 0 0', '0 0 1') + _link('l0', 1, '0.1 0 0')
            + '</robot>')
    with pytest.raises(ValueError, match=r"joints 'a', 'c', 'b' form a kinematic loop through "
                                         r"links 'l1', 'l3', 'l2'"):
        UrdfModel.from_string(text)
    self_loop = POINT_MASS_ARM.replace('<child link="l3"/>', '<child link="l2"/>')
    with pytest.raises(ValueError, match=r"link 'l2' (is its own parent|already has a parent)"):
        UrdfModel.from_string(self_loop)


def test_a_directory_is_a_directory(tmp_path):
    d = tmp_path / 'arm.urdf'
    d.mkdir()
    for name in (d, tmp_path):
        with pytest.raises(ValueError, match='is a directory, not a URDF file'):
            robots.load(str(name))
        with pytest.raises(ValueError, match='is a directory'):
            robot_arguments(str(name))
    with pytest.raises(ValueError, match='is a directory, not a URDF file'):
        UrdfModel.from_file(d)


def test_an_empty_robot_name_is_empty():
    for name in ('', '  '):
        with pytest.raises(ValueError, match='empty robot name'):
            robots.load(name)
        with pytest.raises(ValueError, match='empty robot name'):
            robot_arguments(name)
    assert robot_arguments('', empty_ok=True) == {}       # a launch argument left at ''


def test_simulate_says_an_empty_robot_is_empty(capsys, tmp_path):
    from adaptive_control import simulate
    assert simulate.main(['--robot', '', '--out', str(tmp_path / 'o')]) == 2
    assert 'empty robot name' in capsys.readouterr().err


@pytest.mark.parametrize('content, pattern', [
    ('foo: 1\nbar: [2]\n', r"not a URDF: not XML \(.*it starts with 'foo: 1"),
    ('<mujoco model="arm"><worldbody/></mujoco>', r'not a URDF: root element <mujoco>'),
    ('<robot name="x"><link', r'not a URDF: not valid XML'),
    (b'\x89PNG\r\n\x1a\n\x00\xff', r'not a URDF: not text'),
])
def test_a_file_that_is_not_a_urdf_says_what_it_is(tmp_path, content, pattern):
    path = tmp_path / 'thing.urdf'
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(ValueError, match=re.escape(str(path)) + ': ' + pattern):
        robots.load(str(path))


# --- rounded right angles (xArm7 writes rpy="-1.5708") ----------------------------------------

def _box(mass, com, size, rpy):
    """Return a box's ``<inertial>`` in a rotated frame (full tensor, triangle inequality)."""
    from scipy.spatial.transform import Rotation
    a, b, c = size
    R = Rotation.from_euler('xyz', rpy).as_matrix()
    J = (R @ np.diag([mass / 12 * (b * b + c * c), mass / 12 * (a * a + c * c),
                      mass / 12 * (a * a + b * b)]) @ R.T).tolist()
    return (f'<origin xyz="{com}"/><mass value="{mass}"/><inertia ixx="{J[0][0]!r}" '
            f'iyy="{J[1][1]!r}" izz="{J[2][2]!r}" ixy="{J[0][1]!r}" ixz="{J[0][2]!r}" '
            f'iyz="{J[1][2]!r}"/>')


def rounded_angle_arm(r='1.5708'):
    """Return a 4-joint chain of z axes turned by rolls of +-``r`` (xArm-like offsets)."""
    rolls = ('0', f'-{r}', r, r)
    offsets = ('0 0 0.267', '0 0 0', '0 -0.293 0', '0.0525 0 0')
    bodies = ((2.4, '0.01 -0.02 0.03', (0.1, 0.12, 0.2), (0.3, -0.2, 0.1)),
              (1.8, '0.02 0.04 -0.01', (0.08, 0.25, 0.1), (-0.4, 0.5, 0.2)),
              (1.2, '-0.03 0.01 0.02', (0.09, 0.09, 0.18), (0.1, 0.2, -0.6)),
              (0.9, '0.04 -0.01 0.03', (0.07, 0.15, 0.07), (0.7, -0.1, 0.3)))
    parts, parent = ['<robot name="rounded"><link name="base"/>'], 'base'
    for i, (roll, off, body) in enumerate(zip(rolls, offsets, bodies)):
        parts.append(f'<joint name="j{i + 1}" type="revolute"><parent link="{parent}"/>'
                     f'<child link="l{i + 1}"/><origin xyz="{off}" rpy="{roll} 0 0"/>'
                     '<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" '
                     'velocity="3"/><dynamics damping="0.3" friction="0.2"/></joint>')
        parts.append(f'<link name="l{i + 1}"><inertial>{_box(*body)}</inertial></link>')
        parent = f'l{i + 1}'
    return ''.join(parts) + '</robot>'


def test_rounded_angles_keep_the_identities_on_fresh_states():
    """``Y_a theta = RNEA`` and ``tau = d/dt(Y_1 theta) + Y_2 theta`` to 1e-9 relative.

    On states never used by the reduction. Cutting ``K_s`` at ``base_tol`` (as before) left
    them off by 7e-8 here (1e-5 on an xArm7).
    """
    model = UrdfModel.from_string(rounded_angle_arm(), y2='exact')
    assert model.reduction['verify_error'] < 1e-10
    data = model.pin_model.createData()
    rng = np.random.default_rng(2024)             # not the reduction's seed-0 streams
    for _ in range(40):
        q, v, a = rng.uniform(-3, 3, 4), rng.standard_normal(4), rng.standard_normal(4)
        tau = (pin.rnea(model.pin_model, data, q, v, a) + model.damping * v
               + model.coulomb * np.tanh(v / model.v_c))
        scale = np.abs(tau).max()
        assert np.abs(model.Y_a(q, v, v, a) @ model.theta - tau).max() <= 1e-9 * scale

        def momentum(t):                          # along q(t) = q + v t + a t^2 / 2
            return model.Y_1(q + v * t + 0.5 * a * t * t, v + a * t) @ model.theta
        h = 1e-3                                  # 5-point stencil: O(h^4) = 1e-12
        d_momentum = (momentum(-2 * h) - 8 * momentum(-h) + 8 * momentum(h)
                      - momentum(2 * h)) / (12 * h)
        got = d_momentum + model.Y_2(q, v) @ model.theta
        assert np.abs(got - tau).max() <= 1e-9 * scale


def test_rounded_angles_give_the_exact_angles_base_parameters():
    exact = UrdfModel.from_string(rounded_angle_arm(repr(np.pi / 2)))
    rounded = UrdfModel.from_string(rounded_angle_arm())
    assert rounded.param_names == exact.param_names
    # the arms differ by 3.7e-6 rad per roll: so do their parameters, no more
    np.testing.assert_allclose(rounded.theta, exact.theta, rtol=1e-4, atol=1e-6)
