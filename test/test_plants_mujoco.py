"""The MuJoCo plant against Pinocchio, and the shipped Panda URDF (real engines, no mocks).

Tolerances: forward dynamics agree to ``1e-8 * max(1, |aba|_inf)`` (relative to the
acceleration's size, absolute below 1 rad/s^2; measured: 1.2e-13 on the Panda, 8e-15 on the
planar arm). The 1 s open-loop run agrees with RK4 of ``pinocchio.aba`` to 1e-13 rad in q
(measured: 9.5e-15 rad; both are the classical RK4 with the same 0.1 ms step, so only
rounding differs).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET  # noqa: N817 (the stdlib docs' alias)

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from adaptive_control.plants.mujoco import MujocoPlant, urdf_for_mujoco
from adaptive_control.plants.rigid import RigidPlant
from adaptive_control.robots import DATA_DIR
from adaptive_control.robots.base import JointLimits, RobotModel

PANDA = DATA_DIR / 'panda.urdf'
PANDA_JOINTS = tuple(f'panda_joint{i}' for i in range(1, 8))

#: a planar 2R arm in the x-z plane (joint axes y), full inertia tensors, both frictions
PLANAR = """<?xml version="1.0"?>
<robot name="planar2">
  <link name="base"/>
  <link name="upper">
    <visual><geometry><mesh filename="package://nowhere/upper.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://nowhere/upper.stl"/></geometry></collision>
    <inertial>
      <origin xyz="0.21 0.01 -0.02" rpy="0.1 -0.2 0.3"/>
      <mass value="3.2"/>
      <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.11" iyz="0.0005" izz="0.105"/>
    </inertial>
  </link>
  <link name="fore">
    <inertial>
      <origin xyz="0.15 0 0.01" rpy="0 0 0"/>
      <mass value="1.1"/>
      <inertia ixx="0.004" ixy="0" ixz="0.0003" iyy="0.03" iyz="0" izz="0.029"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <parent link="base"/> <child link="upper"/> <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="5" effort="50"/>
    <dynamics damping="0.7" friction="0.4"/>
  </joint>
  <joint name="joint2" type="revolute">
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
    <parent link="upper"/> <child link="fore"/> <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="5" effort="10"/>
    <dynamics damping="0.3" friction="0.15"/>
  </joint>
</robot>
"""


class PinocchioArm(RobotModel):
    """A RobotModel of a URDF as far as plants need it (names, limits, ``urdf``).

    ``forward_dynamics`` = ``pinocchio.aba`` (no friction); no regressors.
    """

    def __init__(self, urdf: str, urdf_path: str | None = None, joint_names=None):
        self.pin = pin.buildModelFromXML(urdf)
        self.pin_data = self.pin.createData()
        self.urdf = urdf
        self.urdf_path = urdf_path
        self.name = self.pin.name
        self.joint_names = tuple(joint_names or self.pin.names[1:])
        self.param_names = self.param_units = ()
        self.theta = self.m = self.M = np.zeros(0)
        self.v_c = 1e-3
        self.limits = JointLimits(self.pin.lowerPositionLimit.copy(),
                                  self.pin.upperPositionLimit.copy(),
                                  self.pin.velocityLimit.copy(), self.pin.effortLimit.copy())

    def Y_a(self, q, q_dot, q_r_dot, q_r_ddot):
        raise NotImplementedError

    def Y_1(self, q, q_dot):
        raise NotImplementedError

    def Y_2(self, q, q_dot):
        raise NotImplementedError

    def forward_dynamics(self, q, q_dot, tau):
        return pin.aba(self.pin, self.pin_data, q, q_dot, tau)


def _arm(which: str) -> PinocchioArm:
    if which == 'panda':
        return PinocchioArm(PANDA.read_text(), str(PANDA))
    return PinocchioArm(PLANAR, 'planar2.urdf')


def _forward(plant: MujocoPlant, q, v, tau) -> np.ndarray:
    """Return MuJoCo's ``qacc`` at ``(q, v)`` with ``qfrc_applied = tau``.

    MuJoCo's joint order is the model's order for these URDFs.
    """
    m, d = plant.mjmodel, plant.mjdata
    d.qpos[:] = q
    d.qvel[:] = v
    d.qfrc_applied[:] = tau
    mujoco.mj_forward(m, d)
    return d.qacc.copy()


# --- Task A: the shipped Panda URDF --------------------------------------------------------

def test_panda_urdf_is_plain_inertial_only_with_seven_joints():
    text = PANDA.read_text()
    root = ET.fromstring(text)
    for tag in ('visual', 'collision', 'mesh', 'geometry'):
        assert root.find(f'.//{tag}') is None, tag
    assert 'xacro:' not in text and '$(' not in text and '${' not in text
    revolute = [j.get('name') for j in root.iter('joint') if j.get('type') == 'revolute']
    assert tuple(revolute) == PANDA_JOINTS
    model = pin.buildModelFromXML(text)
    assert (model.nq, model.nv) == (7, 7)
    assert tuple(model.names[1:]) == PANDA_JOINTS
    # the datasheet limits, as franka_description writes them
    np.testing.assert_array_equal(model.effortLimit, [87.0] * 4 + [12.0] * 3)
    np.testing.assert_array_equal(model.velocityLimit, [2.175] * 4 + [2.61] * 3)
    assert model.lowerPositionLimit[3] == -3.0718 and model.upperPositionLimit[5] == 3.7525
    assert np.all(model.damping > 0) and np.all(model.friction > 0)
    # every link but the massless flange carries a mass; 7 moving links of 13.8 kg in all
    masses = [float(i.find('mass').get('value')) for i in root.iter('inertial')]
    assert len(masses) == 8 and all(m > 0 for m in masses)
    assert sum(masses[1:]) == pytest.approx(13.78593, abs=1e-12)


def test_panda_inertias_are_positive_definite_and_meet_the_triangle_inequality():
    root = ET.fromstring(PANDA.read_text())
    for link in root.iter('link'):
        inertial = link.find('inertial')
        if inertial is None:
            assert link.get('name') == 'panda_link8'
            continue
        a = {k: float(v) for k, v in inertial.find('inertia').attrib.items()}
        tensor = np.array([[a['ixx'], a['ixy'], a['ixz']],
                           [a['ixy'], a['iyy'], a['iyz']],
                           [a['ixz'], a['iyz'], a['izz']]])
        e = np.sort(np.linalg.eigvalsh(tensor))
        assert e[0] > 0, link.get('name')
        assert e[0] + e[1] - e[2] >= 1e-5 - 1e-12, link.get('name')


def test_panda_loads_in_mujoco_with_its_friction():
    plant = MujocoPlant(_arm('panda'))
    m = plant.mjmodel
    assert (m.nq, m.nv, m.nu) == (7, 7, 0)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert tuple(names) == PANDA_JOINTS
    # [GAZ] Table III, pi_OSI: f_v and f_c
    np.testing.assert_array_equal(m.dof_damping,
                                  [0.0628, 0.2088, 0.0361, 0.2174, 0.1021, 1.6128e-4, 0.0632])
    np.testing.assert_array_equal(m.dof_frictionloss,
                                  [0.2549, 0.1413, 0.1879, 0.3625, 0.2728, 0.1529, 0.2097])
    # the URDF's masses of the moving links, unchanged (no balancing, nothing from geometry;
    # the fixed base link0 is fused into MuJoCo's world body)
    assert m.body_mass.sum() == pytest.approx(13.78593, abs=1e-12)


# --- forward dynamics and integration against Pinocchio --------------------------------------

@pytest.mark.parametrize('which', ['panda', 'planar'])
def test_forward_dynamics_equals_pinocchio_aba_without_friction(which):
    arm = _arm(which)
    plant = MujocoPlant(arm, friction=False)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        # positions inside and outside the URDF's range: MuJoCo's limits are off
        q = rng.uniform(-4.0, 4.0, arm.n)
        v = rng.uniform(-2.0, 2.0, arm.n)
        tau = rng.uniform(-1.0, 1.0, arm.n) * arm.tau_max
        ref = pin.aba(arm.pin, arm.pin_data, q, v, tau)
        err = np.max(np.abs(_forward(plant, q, v, tau) - ref)) / max(1.0, np.max(np.abs(ref)))
        worst = max(worst, err)
    assert worst <= 1e-8


def test_damping_from_the_urdf_enters_the_dynamics_as_d_q_dot():
    """URDF friction 0, damping kept: MuJoCo's qacc = aba(q, v, tau - D v)."""
    urdf = PLANAR.replace('friction="0.4"', 'friction="0"').replace('friction="0.15"',
                                                                    'friction="0"')
    arm = PinocchioArm(urdf, 'planar2.urdf')
    plant = MujocoPlant(arm)
    np.testing.assert_array_equal(plant.mjmodel.dof_damping, [0.7, 0.3])
    np.testing.assert_array_equal(plant.mjmodel.dof_frictionloss, [0.0, 0.0])
    rng = np.random.default_rng(2)
    for _ in range(20):
        q, v, tau = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-10, 10, 2)
        ref = pin.aba(arm.pin, arm.pin_data, q, v, tau - np.array([0.7, 0.3]) * v)
        np.testing.assert_allclose(_forward(plant, q, v, tau), ref, rtol=0, atol=1e-9)


def _rk4_aba(arm, q, v, tau, dt, substeps):
    """Return the state after one period of the Pinocchio plant's RK4 of ``pinocchio.aba``."""
    plant = RigidPlant(arm, q, v, substeps=substeps, saturate=False)
    plant.step(tau, dt)
    return plant.q, plant.q_dot


def test_one_second_open_loop_run_matches_rk4_of_pinocchio_aba():
    """Gravity compensation at the sampled state plus small sinusoids, 1 kHz, 10 substeps.

    From the middle of the joint ranges; measured max |q_mujoco - q_rk4| = 9.5e-15 rad.
    """
    arm = _arm('panda')
    q0 = 0.5 * (arm.limits.lower + arm.limits.upper)
    amp = np.array([1.0, 1.0, 0.5, 0.5, 0.1, 0.1, 0.01])
    freq = np.array([0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 1.7])

    def torque(q, t):
        return pin.computeGeneralizedGravity(arm.pin, arm.pin_data, q) + \
            amp * np.sin(2.0 * np.pi * freq * t)

    dt = 1e-3
    plant = MujocoPlant(arm, q0, friction=False, substeps=10, integrator='RK4')
    default = MujocoPlant(arm, q0, friction=False, substeps=10)     # implicitfast
    q, v = q0.copy(), np.zeros(7)
    worst = worst_default = 0.0
    for k in range(1000):
        plant.step(torque(plant.q, k * dt), dt)
        default.step(torque(default.q, k * dt), dt)
        q, v = _rk4_aba(arm, q, v, torque(q, k * dt), dt, 10)
        worst = max(worst, np.max(np.abs(plant.q - q)))
        worst_default = max(worst_default, np.max(np.abs(default.q - q)))
    assert np.max(np.abs(q - q0)) > 0.5          # the arm really moved
    assert worst <= 1e-13
    # the default integrator (implicitfast, first order in the step) agrees to its accuracy:
    # measured 2.8e-3 rad over this 1 s (the arm moving 0.5 rad and more)
    assert worst_default <= 5e-3


# --- saturation, friction, energy ------------------------------------------------------------

def test_apply_saturates_at_the_effort_limits_and_step_applies_that():
    arm = _arm('planar')                               # tau_max = (50, 10)
    plant = MujocoPlant(arm, friction=False)
    np.testing.assert_array_equal(plant.apply([80.0, -30.0]), [50.0, -10.0])
    np.testing.assert_array_equal(plant.apply([-7.0, 3.0]), [-7.0, 3.0])
    out = plant.apply([np.nan, 11.0])
    assert np.isnan(out[0]) and out[1] == 10.0
    assert plant.step([80.0, -30.0], 1e-3).tolist() == [50.0, -10.0]
    assert plant.tau_applied.tolist() == [50.0, -10.0]
    clipped = MujocoPlant(arm, friction=False)
    clipped.step([50.0, -10.0], 1e-3)
    np.testing.assert_array_equal(plant.q, clipped.q)
    np.testing.assert_array_equal(plant.q_dot, clipped.q_dot)
    free = MujocoPlant(arm, friction=False, saturate=False)
    assert free.step([80.0, -30.0], 1e-3).tolist() == [80.0, -30.0]
    assert not np.array_equal(free.q_dot, plant.q_dot)
    with pytest.raises(ValueError, match='expected 2 values'):
        plant.apply([1.0, 2.0, 3.0])


def test_frictionloss_acts_as_coulomb_friction_when_moving():
    """With the plant's solver setting, a joint moving alone at 1 rad/s feels -f_c."""
    arm = _arm('panda')
    plant = MujocoPlant(arm, friction=True)
    plant.step(np.zeros(7), 1e-3)                      # sets the timestep (and solref)
    q = 0.5 * (arm.limits.lower + arm.limits.upper)
    g = pin.computeGeneralizedGravity(arm.pin, arm.pin_data, q)
    f_c = plant.mjmodel.dof_frictionloss
    for j in range(7):
        for sign in (1.0, -1.0):
            v = np.zeros(7)
            v[j] = sign
            _forward(plant, q, v, g)
            assert plant.mjdata.qfrc_constraint[j] == pytest.approx(-sign * f_c[j], rel=1e-6)


def _energy(arm, q, v):
    return pin.computeKineticEnergy(arm.pin, arm.pin_data, q, v) + \
        pin.computePotentialEnergy(arm.pin, arm.pin_data, q)


@pytest.mark.parametrize('friction', [True, False])
def test_energy_decays_with_friction_and_is_kept_without(friction):
    arm = _arm('panda')
    q0 = 0.5 * (arm.limits.lower + arm.limits.upper)
    plant = MujocoPlant(arm, q0, np.full(7, 0.5), friction=friction, integrator='RK4')
    energy = [_energy(arm, plant.q, plant.q_dot)]
    for _ in range(1000):
        plant.step(np.zeros(7), 1e-3)
        energy.append(_energy(arm, plant.q, plant.q_dot))
    energy = np.array(energy)
    if friction:
        assert np.all(np.diff(energy) < 0.0)
        assert energy[-1] < 0.7 * energy[0]            # measured: 77 J -> 40 J
    else:
        assert np.max(np.abs(energy - energy[0])) < 1e-8 * abs(energy[0])


def test_friction_off_zeroes_damping_and_frictionloss():
    plant = MujocoPlant(_arm('planar'), friction=False)
    assert plant.mjmodel.dof_damping.tolist() == [0.0, 0.0]
    assert plant.mjmodel.dof_frictionloss.tolist() == [0.0, 0.0]
    on = MujocoPlant(_arm('planar'))
    assert on.mjmodel.dof_damping.tolist() == [0.7, 0.3]
    assert on.mjmodel.dof_frictionloss.tolist() == [0.4, 0.15]


# --- mapping, state handling -----------------------------------------------------------------

def test_joints_are_mapped_by_name_not_position():
    arm = PinocchioArm(PLANAR, 'planar2.urdf', joint_names=('joint2', 'joint1'))
    arm.limits = JointLimits(*(x[::-1].copy() for x in (
        arm.limits.lower, arm.limits.upper, arm.limits.velocity, arm.limits.effort)))
    plant = MujocoPlant(arm, q0=[0.3, -0.2], q_dot0=[0.0, 1.0], friction=False,
                        integrator='RK4')
    ref = PinocchioArm(PLANAR)
    q, v = _rk4_aba(ref, np.array([-0.2, 0.3]), np.array([1.0, 0.0]),
                    np.array([5.0, 2.0]), 1e-3, 10)
    plant.step([2.0, 5.0], 1e-3)                       # (joint2, joint1)
    np.testing.assert_allclose(plant.q, q[::-1], rtol=0, atol=1e-14)
    np.testing.assert_allclose(plant.q_dot, v[::-1], rtol=0, atol=1e-12)


def test_timestep_follows_dt_and_reset_sets_the_state():
    plant = MujocoPlant(_arm('planar'), substeps=4)
    plant.step([0.0, 0.0], 2e-3)
    assert plant.mjmodel.opt.timestep == 5e-4
    plant.step([0.0, 0.0], 1e-3)
    assert plant.mjmodel.opt.timestep == 2.5e-4
    plant.reset([0.1, 0.2], [0.0, -1.0])
    assert plant.q.tolist() == [0.1, 0.2] and plant.q_dot.tolist() == [0.0, -1.0]
    assert plant.tau_applied.tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match='q0'):
        plant.reset([0.1], [0.0, 0.0])
    with pytest.raises(ValueError, match='dt'):
        plant.step([0.0, 0.0], 0.0)


def test_a_non_finite_torque_diverges_instead_of_mujoco_resetting():
    plant = MujocoPlant(_arm('planar'), q0=[0.5, 0.5], saturate=False)
    plant.step([np.inf, 0.0], 1e-3)
    assert np.all(np.isnan(plant.q)) and np.all(np.isnan(plant.q_dot))
    plant.step([0.0, 0.0], 1e-3)                       # stays diverged
    assert np.all(np.isnan(plant.q))
    plant.reset([0.5, 0.5], [0.0, 0.0])                # and recovers on reset
    plant.step([0.0, 0.0], 1e-3)
    assert np.all(np.isfinite(plant.q))


# --- bad input ---------------------------------------------------------------------------------

def test_an_inertia_breaking_the_triangle_inequality_is_a_clear_error():
    # fore: principal moments 0.004, 0.03, 0.04: 0.004 + 0.03 < 0.04
    bad = PLANAR.replace('izz="0.029"', 'izz="0.04"')
    assert np.linalg.eigvalsh(np.diag([0.004, 0.03, 0.04])).min() > 0   # yet positive definite
    with pytest.raises(ValueError) as err:
        MujocoPlant(PinocchioArm(bad, '/some/dir/planar2.urdf'))
    msg = str(err.value)
    assert '/some/dir/planar2.urdf' in msg and "'fore'" in msg and 'A + B >= C' in msg


def test_a_non_positive_definite_inertia_is_a_clear_error():
    bad = PLANAR.replace('ixx="0.004"', 'ixx="-0.004"')
    with pytest.raises(ValueError, match=r"planar2\.urdf: MuJoCo rejects the URDF: .*'fore'"):
        MujocoPlant(PinocchioArm(bad, 'planar2.urdf'))


def test_a_joint_missing_from_the_mujoco_model_is_a_clear_error():
    arm = PinocchioArm(PLANAR, 'planar2.urdf', joint_names=('joint1', 'elbow'))
    with pytest.raises(ValueError, match=r"planar2\.urdf: joint 'elbow' of the model is not in "
                                         r"the MuJoCo model \(its joints: joint1, joint2\)"):
        MujocoPlant(arm)


def test_a_mujoco_joint_the_model_does_not_name_is_a_clear_error():
    arm = PinocchioArm(PLANAR, 'planar2.urdf', joint_names=('joint1',))
    with pytest.raises(ValueError, match=r'2 degrees of freedom, the model names 1 joints '
                                         r'\(not in the model: joint2\)'):
        MujocoPlant(arm)


def test_bad_urdf_text_and_missing_urdf_are_clear_errors():
    arm = _arm('planar')
    arm.urdf = PLANAR.replace('</robot>', '')
    with pytest.raises(ValueError, match=r'planar2\.urdf: not a valid URDF \(XML\)'):
        MujocoPlant(arm)
    arm.urdf = '<mujoco/>'
    with pytest.raises(ValueError, match='root element is <mujoco>'):
        MujocoPlant(arm)
    arm.urdf = None
    with pytest.raises(ValueError, match="robot 'planar2' has no URDF"):
        MujocoPlant(arm)
    with pytest.raises(ValueError, match="'integrator'"):
        MujocoPlant(_arm('planar'), integrator='rk45')


def test_the_compiler_element_is_injected_in_memory_only():
    text = PLANAR.replace('<link name="base"/>', '<link name="base"/><mujoco><compiler '
                          'balanceinertia="true" strippath="false"/></mujoco>')
    out = ET.fromstring(urdf_for_mujoco(text))
    compiler = out.find('mujoco/compiler')
    assert compiler.get('balanceinertia') == 'false'          # ours wins
    assert compiler.get('inertiafromgeom') == 'false'
    assert compiler.get('strippath') == 'false'               # the user's other settings stay
    assert len(out.findall('mujoco')) == 1
    assert out.find('.//visual') is None and out.find('.//collision') is None
    assert '<visual>' in PLANAR                                # (the text itself is untouched)
