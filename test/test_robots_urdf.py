"""UrdfModel (robots/urdf.py) on multi-joint, non-planar arms.

The regressors against Pinocchio's own dynamics, the reduction to base parameters,
alignment, and bad input.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from adaptive_control import robots
from adaptive_control.robots import load
from adaptive_control.robots.base import JointLimits, RobotModel, sgn_c
from adaptive_control.robots.urdf import UrdfModel


# --- test arms --------------------------------------------------------------------------------

def _inertial(rng, mass, com):
    """Return an ``<inertial>`` of a box of random size in a randomly rotated frame.

    Its principal moments satisfy the triangle inequality; the rotation gives non-zero
    products of inertia.
    """
    a, b, c = rng.uniform(0.04, 0.3, 3)
    ixx, iyy, izz = (mass / 12 * (b * b + c * c), mass / 12 * (a * a + c * c),
                     mass / 12 * (a * a + b * b))
    rpy = rng.uniform(-1, 1, 3)
    R = Rotation.from_euler('xyz', rng.uniform(-1, 1, 3)).as_matrix()
    J = (R @ np.diag([ixx, iyy, izz]) @ R.T).tolist()
    return (f'<inertial><origin xyz="{com[0]:.6f} {com[1]:.6f} {com[2]:.6f}" '
            f'rpy="{rpy[0]:.4f} {rpy[1]:.4f} {rpy[2]:.4f}"/><mass value="{mass:.6f}"/>'
            f'<inertia ixx="{J[0][0]!r}" iyy="{J[1][1]!r}" izz="{J[2][2]!r}" '
            f'ixy="{J[0][1]!r}" ixz="{J[0][2]!r}" iyz="{J[1][2]!r}"/></inertial>')


def arm_urdf(types=('revolute', 'revolute', 'prismatic', 'continuous'),
             axes=('0 0 1', '0 1 0', '0.6 0 0.8', '1 0 0'), seed=3, tool=True,
             name='test_arm', friction=True, tilt=True):
    """Return a serial, non-planar arm: joint ``i`` of type ``types[i]`` about ``axes[i]``.

    (Along ``axes[i]`` for a prismatic joint.) Links with random masses, centres of mass and
    full inertia tensors, a tool link on a fixed joint (merged into the last body by
    Pinocchio), friction in ``<dynamics>``.
    """
    rng = np.random.default_rng(seed)
    parts = [f'<robot name="{name}">', '<link name="world"/>']
    parent = 'world'
    for i, (jtype, axis) in enumerate(zip(types, axes)):
        link = f'link{i + 1}'
        off = rng.uniform(-0.1, 0.1, 3) + np.array([0, 0, 0.25 if i else 0.1])
        limit = {'revolute': '<limit lower="-2.6" upper="2.2" effort="80" velocity="2.5"/>',
                 'prismatic': '<limit lower="-0.2" upper="0.3" effort="300" velocity="0.5"/>',
                 'continuous': '<limit effort="0" velocity="3"/>'}[jtype]
        dyn = (f'<dynamics damping="{rng.uniform(0.1, 2):.4f}" '
               f'friction="{rng.uniform(0.1, 3):.4f}"/>') if friction else ''
        parts.append(f'<joint name="j{i + 1}" type="{jtype}"><parent link="{parent}"/>'
                     f'<child link="{link}"/><origin xyz="{off[0]:.5f} {off[1]:.5f} '
                     f'{off[2]:.5f}" rpy="{rng.uniform(-0.5, 0.5) if tilt else 0:.4f} 0 0"/>'
                     f'<axis xyz="{axis}"/>{limit}{dyn}</joint>')
        com = rng.uniform(-0.05, 0.05, 3) + np.array([0, 0, 0.12])
        parts.append(f'<link name="{link}">{_inertial(rng, rng.uniform(1, 5), com)}</link>')
        parent = link
    if tool:
        parts.append(f'<joint name="tool_fixed" type="fixed"><parent link="{parent}"/>'
                     '<child link="tool"/><origin xyz="0.03 0 0.1" rpy="0 0.3 0"/></joint>')
        parts.append(f'<link name="tool">{_inertial(rng, 0.7, (0.01, 0.02, 0.05))}</link>')
    parts.append('</robot>')
    return '\n'.join(parts)


def seven_joint_urdf(seed=7):
    """Return a 7-joint revolute arm with Panda-like alternating axes (for timing and accuracy)."""
    return arm_urdf(types=('revolute',) * 7,
                    axes=('0 0 1', '0 1 0', '0 0 1', '0 -1 0', '0 0 1', '0 -1 0', '0 0 1'),
                    seed=seed, name='seven')


ARM = arm_urdf()


@pytest.fixture(scope='module')
def arm():
    return UrdfModel.from_string(ARM)


def states(model, count=50, seed=11):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-2.5, 2.0, model.n), rng.uniform(-3, 3, model.n),
               rng.uniform(-3, 3, model.n), rng.uniform(-10, 10, model.n))


def pin_q(model, q):
    """Pinocchio configuration, built independently of UrdfModel.pin_configuration."""
    out = []
    for i, t in enumerate(model.joint_types):
        out += [math.cos(q[i]), math.sin(q[i])] if t == 'continuous' else [q[i]]
    return np.array(out)


def friction(model, w, v):
    return model.damping * w + model.coulomb * sgn_c(v, model.v_c)


def close(a, b, rel):
    np.testing.assert_allclose(a, b, rtol=0, atol=rel * max(1.0, np.abs(b).max()))


# --- the regressors against Pinocchio's dynamics ------------------------------------------

def test_joint_order_limits_and_friction_from_the_urdf(arm):
    assert arm.joint_names == ('j1', 'j2', 'j3', 'j4')
    assert arm.joint_types == ('revolute', 'revolute', 'prismatic', 'continuous')
    assert arm.name == 'test_arm' and arm.urdf == ARM and arm.source == '<string>'
    np.testing.assert_array_equal(arm.limits.lower, [-2.6, -2.6, -0.2, -np.inf])
    np.testing.assert_array_equal(arm.limits.upper, [2.2, 2.2, 0.3, np.inf])
    # effort="0" on the continuous joint means "not given": no limit
    np.testing.assert_array_equal(arm.limits.effort, [80, 80, 300, np.inf])
    np.testing.assert_array_equal(arm.limits.velocity, [2.5, 2.5, 0.5, 3])
    np.testing.assert_allclose(arm.damping, arm.pin_model.damping)
    np.testing.assert_allclose(arm.coulomb, arm.pin_model.friction)
    assert arm.param_units[arm.param_names.index('j3.f_v')] == 'N s/m'
    assert arm.param_units[arm.param_names.index('j3.f_c')] == 'N'
    assert arm.param_units[arm.param_names.index('j4.f_c')] == 'N m'
    assert arm.p == len(arm.theta) == len(arm.m) == len(arm.M)


def test_Y_a_with_q_r_equal_q_is_rnea(arm):  # noqa: N802 (paper symbols)
    for q, v, _, a in states(arm):
        tau = pin.rnea(arm.pin_model, arm.pin_model.createData(), pin_q(arm, q), v, a)
        close(arm.Y_a(q, v, v, a) @ arm.theta, tau + friction(arm, v, v), 1e-12)
        close(arm.inverse_dynamics(q, v, a), tau + friction(arm, v, v), 1e-12)


def test_Y_1_is_the_momentum(arm):  # noqa: N802 (paper symbols)
    d = arm.pin_model.createData()
    for q, v, _, _ in states(arm):
        Hq = pin.crba(arm.pin_model, d, pin_q(arm, q))
        Hq = np.triu(Hq) + np.triu(Hq, 1).T
        close(arm.Y_1(q, v) @ arm.theta, Hq @ v, 1e-12)
        close(arm.H(q), Hq, 1e-12)
        assert np.linalg.eigvalsh(arm.H(q)).min() > 0


def _pin_C(model, q, v):  # noqa: N802 (the paper's C)
    d = model.pin_model.createData()
    return pin.computeCoriolisMatrix(model.pin_model, d, pin_q(model, q), v).copy()


def test_Y_a_uses_the_christoffel_C(arm):  # noqa: N802 (paper symbols)
    """C(q, v) w from Y_a is bilinear and symmetric in (v, w), and Pinocchio's C v at v = w.

    That makes it the Christoffel form; H_dot - 2 C is then skew.
    """
    z = np.zeros(arm.n)
    th = arm.theta
    for q, v, w, _ in states(arm, 30):
        g = arm.g(q)

        def Cw(v_, w_):  # noqa: N802 (C(q, v_) w_ from Y_a, gravity and friction taken out)
            return arm.Y_a(q, v_, w_, z) @ th - g - friction(arm, w_, v_)
        close(Cw(v, w), Cw(w, v), 1e-11)
        close(Cw(v, v), _pin_C(arm, q, v) @ v, 1e-11)
        close(Cw(v, 2.0 * w - 0.5 * v), 2.0 * Cw(v, w) - 0.5 * Cw(v, v), 1e-11)
        # skew property: H_dot from a central difference of H(q + e v)
        e = 1e-6
        H_dot = (arm.H(q + e * v) - arm.H(q - e * v)) / (2 * e)
        Cm = np.column_stack([Cw(v, ek) for ek in np.eye(arm.n)])  # noqa: N806 (a matrix C)
        N = H_dot - 2.0 * Cm
        np.testing.assert_allclose(N, -N.T, atol=1e-7 * np.abs(H_dot).max())
        assert abs(w @ N @ w) <= 1e-7 * np.abs(H_dot).max() * (w @ w)


@pytest.mark.parametrize('y2', ['fd', 'exact'])
def test_Y_2_is_minus_C_transpose_v_plus_g(y2):  # noqa: N802 (paper symbols)
    model = UrdfModel.from_string(ARM, y2=y2)
    rel = 1e-9 if y2 == 'fd' else 1e-12
    for q, v, _, _ in states(model, 30):
        Cp = _pin_C(model, q, v)  # noqa: N806 (a matrix C)
        want = -Cp.T @ v + model.g(q) + friction(model, v, v)
        close(model.Y_2(q, v) @ model.theta, want, rel)
    # at rest Y_2 is gravity and Coulomb only
    q = np.full(model.n, 0.3)
    close(model.Y_2(q, np.zeros(model.n)) @ model.theta,
          pin.computeGeneralizedGravity(model.pin_model, model.pin_model.createData(),
                                        pin_q(model, q)), 1e-12)


def test_Y_2_fd_against_exact_entrywise():  # noqa: N802 (paper symbols)
    fd = UrdfModel.from_string(ARM)
    ex = UrdfModel.from_string(ARM, y2='exact')
    assert fd.param_names == ex.param_names
    for q, v, _, _ in states(fd, 30):
        a, b = fd.Y_2(q, v), ex.Y_2(q, v)
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max()


def test_torque_is_d_dt_Y_1_theta_plus_Y_2_theta_along_a_motion():  # noqa: N802 (paper symbols)
    """SPEC 4's split along a simulated motion of the URDF arm (forward_dynamics).

    A wide v_c keeps the Coulomb term smooth enough for the integrator and the difference.
    """
    arm = UrdfModel.from_string(ARM, v_c=0.1)
    th = arm.theta

    def tau(t):
        return np.array([8 * math.sin(2 * t), 5 * math.cos(3 * t), 20 * math.sin(t), 0.5])

    def f(t, x):
        q, v = x[:arm.n], x[arm.n:]
        return np.concatenate([v, arm.forward_dynamics(q, v, tau(t))])

    x0 = np.concatenate([[0.2, -0.4, 0.05, 1.0], [0.5, -0.3, 0.1, 2.0]])
    sol = solve_ivp(f, (0, 1.0), x0, method='DOP853', rtol=1e-12, atol=1e-12,
                    dense_output=True)
    h = 1e-5
    for t in np.linspace(0.1, 0.9, 9):
        p_plus, p_minus = (arm.Y_1(sol.sol(s)[:arm.n], sol.sol(s)[arm.n:]) @ th
                           for s in (t + h, t - h))
        x = sol.sol(t)
        lhs = (p_plus - p_minus) / (2 * h) + arm.Y_2(x[:arm.n], x[arm.n:]) @ th
        close(lhs, tau(t), 1e-6)


def test_forward_dynamics_inverts_Y_a(arm):  # noqa: N802 (paper symbols)
    for q, v, _, a in states(arm):
        tau = arm.Y_a(q, v, v, a) @ arm.theta
        close(arm.forward_dynamics(q, v, tau), a, 1e-9)


def test_pin_configuration_maps_continuous_joints(arm):
    q = np.array([0.1, -0.2, 0.05, 2.5])
    np.testing.assert_array_equal(arm.pin_configuration(q), pin_q(arm, q))
    assert arm.pin_configuration(q).shape == (arm.pin_model.nq,) == (5,)


# --- base parameters ------------------------------------------------------------------------

def _full_rank(model, count=300, seed=5):
    """Numerical rank of the stacked full regressor by SVD (independent of the QR)."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(count):
        q = rng.uniform(-2.5, 2.0, model.n)
        v, a = rng.standard_normal(model.n), rng.standard_normal(model.n)
        rb = pin.computeJointTorqueRegressor(model.pin_model, model.pin_model.createData(),
                                             pin_q(model, q), v, a)
        rows.append(np.hstack([rb, np.diag(v), np.diag(sgn_c(v, model.v_c))]))
    W = np.vstack(rows)
    W = W / np.maximum(np.linalg.norm(W, axis=0), 1e-300)
    s = np.linalg.svd(W, compute_uv=False)
    return int(np.sum(s > 1e-9 * s[0])), W.shape[1]


def test_base_parameter_count_is_the_rank(arm):
    rank, n_full = _full_rank(arm)
    assert arm.p == arm.reduction['rank'] == rank
    assert n_full == len(arm.full_names) == 10 * 4 + 2 * 4
    assert arm.p < n_full
    kept, dropped = arm.reduction['gap']
    assert kept > 1e-6 and dropped < 1e-12


@pytest.mark.parametrize('axis, expected', [('0 0 1', 1), ('0 1 0', 3)])
def test_base_parameters_of_one_joint(axis, expected):
    """One revolute joint: 1 base parameter about the vertical, 3 about a horizontal axis.

    About the vertical only ``Izz`` acts (1); about a horizontal axis ``Iyy`` and the two
    first moments across the axis (3). Plus 2 friction.
    """
    model = UrdfModel.from_string(arm_urdf(types=('revolute',), axes=(axis,), tool=False,
                                           tilt=False))
    assert model.p == expected + 2
    assert ('link1.Izz' if expected == 1 else 'link1.Iyy') in model.param_names


def test_base_regressor_identities(arm):
    """Y_full theta_full = Y_b theta_b, and Y_full[:, dep] = Y_full[:, ind] K.

    At fresh states, for all three regressors.
    """
    for q, v, w, a in states(arm, 20, seed=99):
        # Y_2's finite difference has rounding noise of its own in each column (~1e-11)
        for full, base, rel in ((arm._full_Y_a(q, v, w, a), arm.Y_a(q, v, w, a), 1e-11),
                                (arm._full_Y_1(q, v), arm.Y_1(q, v), 1e-11),
                                (arm._full_Y_2(q, v), arm.Y_2(q, v), 1e-9)):
            close(full @ arm.theta_full, base @ arm.theta_b, rel)
            np.testing.assert_array_equal(full[:, arm.ind], base)
            close(full[:, arm.dep], full[:, arm.ind] @ arm.K, rel)
    assert sorted(np.concatenate([arm.ind, arm.dep])) == list(range(len(arm.full_names)))
    for i, name in enumerate(arm.param_names):
        assert arm.base_expression(i).split(' ')[0] == name


def test_stacked_base_regressor_is_positive_definite(arm):
    rows = [arm.Y_a(q, v, w, a) for q, v, w, a in states(arm, 100, seed=3)]
    Yb = np.vstack(rows)  # noqa: N806 (stacked Y)
    Yb = Yb / np.linalg.norm(Yb, axis=0)  # noqa: N806 (stacked Y)
    ev = np.linalg.eigvalsh(Yb.T @ Yb)
    assert ev.min() > 1e-8 * ev.max()
    full = np.vstack([arm._full_Y_a(q, v, w, a) for q, v, w, a in states(arm, 100, seed=3)])
    assert np.linalg.matrix_rank(full) < full.shape[1]


def test_reduction_is_deterministic_and_seed_independent():
    a = UrdfModel.from_string(ARM)
    b = UrdfModel.from_string(ARM)
    c = UrdfModel.from_string(ARM, seed=12345, n_samples=150)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.K, b.K)
    assert a.param_names == c.param_names
    np.testing.assert_allclose(a.theta, c.theta, rtol=1e-10, atol=1e-12)


def test_default_bounds_contain_theta_and_zero():
    model = UrdfModel.from_string(ARM, bounds_scale=2.0, bounds_floor=0.5)
    w = np.maximum(2.0 * np.abs(model.theta), 0.5)
    np.testing.assert_allclose(model.m, model.theta - w)
    np.testing.assert_allclose(model.M, model.theta + w)
    assert np.all(model.m <= 0) and np.all(model.M >= 0)
    assert np.all(model.m < model.theta) and np.all(model.theta < model.M)


def test_without_friction():
    model = UrdfModel.from_string(ARM, friction=False)
    full = UrdfModel.from_string(ARM)
    assert model.p == full.p - 2 * model.n
    assert not any(n.endswith(('.f_v', '.f_c')) for n in model.param_names)
    q, v = np.full(4, 0.3), np.full(4, 1.0)
    tau = model.Y_a(q, v, v, np.zeros(4)) @ model.theta
    close(model.forward_dynamics(q, v, tau), np.zeros(4), 1e-10)
    np.testing.assert_array_equal(model.damping, 0)


def test_split_gravity_and_zero_params():
    split = UrdfModel.from_string(ARM, split_gravity=True)
    plain = UrdfModel.from_string(ARM)
    assert split.p > plain.p
    assert any(n.endswith('_g') for n in split.param_names)
    for q, v, w, a in states(split, 10):
        close(split.Y_a(q, v, w, a) @ split.theta, plain.Y_a(q, v, w, a) @ plain.theta, 1e-11)
        close(split.Y_2(q, v) @ split.theta, plain.Y_2(q, v) @ plain.theta, 1e-10)
        close(split.Y_1(q, v) @ split.theta, plain.Y_1(q, v) @ plain.theta, 1e-12)
    with pytest.raises(ValueError, match=r"<string>: zero_params: link1\.mx is .* not zero"):
        UrdfModel.from_string(ARM, zero_params=('link1.mx',))
    with pytest.raises(ValueError, match="zero_params: 'link9.mx' is not a standard"):
        UrdfModel.from_string(ARM, zero_params=('link9.mx',))


# --- alignment -------------------------------------------------------------------------------

class Reparameterised(RobotModel):
    """A model whose regressors are another model's times a fixed matrix ``S``.

    ``Y_ref = Y S``, ``theta_ref = S^-1 theta`` (another choice of coordinates).
    """

    def __init__(self, model, S, drop=None):
        keep = [k for k in range(S.shape[1]) if k != drop]
        self._model, self._S = model, S[:, keep]
        self.name, self.joint_names, self.v_c = 'reparam', model.joint_names, model.v_c
        self.theta = np.linalg.solve(S, model.theta)[keep]
        self.param_names = tuple(f'c{k}' for k in keep)
        self.param_units = ('-',) * len(keep)
        self.m, self.M = self.theta - 1.0, self.theta + 1.0
        self.limits = model.limits

    def Y_a(self, q, q_dot, q_r_dot, q_r_ddot):
        return self._model.Y_a(q, q_dot, q_r_dot, q_r_ddot) @ self._S

    def Y_1(self, q, q_dot):
        return self._model.Y_1(q, q_dot) @ self._S

    def Y_2(self, q, q_dot):
        return self._model.Y_2(q, q_dot) @ self._S

    def forward_dynamics(self, q, q_dot, tau):
        return self._model.forward_dynamics(q, q_dot, tau)


def test_aligned_to_another_parameterisation(arm):
    rng = np.random.default_rng(4)
    S = np.eye(arm.p) + 0.3 * rng.standard_normal((arm.p, arm.p))
    ref = Reparameterised(arm, S)
    al = arm.aligned_to(ref)
    assert isinstance(al, UrdfModel) and al is not arm and arm.T is None
    assert al.param_names == ref.param_names and al.param_units == ref.param_units
    np.testing.assert_array_equal(al.m, ref.m)
    close(al.theta, ref.theta, 1e-9)
    for q, v, w, a in states(arm, 10):
        close(al.Y_a(q, v, w, a), ref.Y_a(q, v, w, a), 1e-9)
        close(al.Y_1(q, v), ref.Y_1(q, v), 1e-9)
        close(al.Y_2(q, v), ref.Y_2(q, v), 1e-9)
        close(al.forward_dynamics(q, v, w), arm.forward_dynamics(q, v, w), 1e-12)
    # the original is untouched
    assert arm.param_names[0] != 'c0' and arm._T_inv is None


def test_aligned_to_a_smaller_space_is_refused(arm):
    ref = Reparameterised(arm, np.eye(arm.p), drop=2)
    with pytest.raises(ValueError, match='do not describe the same identifiable parameters'
                       ) as err:
        arm.aligned_to(ref)
    assert arm.param_names[2] in str(err.value) and '<string>' in str(err.value)


# --- loading and bad input -------------------------------------------------------------------

def test_load_by_string_and_by_path(tmp_path):
    path = tmp_path / 'arm.urdf'
    path.write_text(ARM)
    by_path = load(str(path))
    by_string = load(ARM)
    assert isinstance(by_path, UrdfModel) and by_path.source == str(path)
    assert by_string.source == '<string>'
    assert by_path.param_names == by_string.param_names
    np.testing.assert_array_equal(by_path.theta, by_string.theta)
    assert load(path, v_c=0.0).v_c == 0.0
    assert isinstance(by_path.limits, JointLimits)


def _with(old, new, text=ARM):
    assert old in text
    return text.replace(old, new, 1)


BAD = {
    'not xml': ('<robot name="x"><link', r'not a URDF: not valid XML'),
    'not a robot': ('<sdf version="1.6"/>', r'not a URDF: root element <sdf>'),
    'no movable joint': ('<robot name="x"><link name="a"/><link name="b"><inertial><mass '
                         'value="1"/><inertia ixx="1" iyy="1" izz="1"/></inertial></link>'
                         '<joint name="f" type="fixed"><parent link="a"/><child link="b"/>'
                         '</joint></robot>', r'no movable joint'),
    'floating': (_with('type="revolute"', 'type="floating"'), r"joint 'j1': joint type "
                 r"'floating' is not supported"),
    'planar': (_with('name="j2" type="revolute"', 'name="j2" type="planar"'),
               r"joint 'j2': joint type 'planar' is not supported"),
    'unknown type': (_with('type="prismatic"', 'type="ball"'), r"joint 'j3': unknown joint "
                     r"type 'ball'"),
    'zero mass with inertia': (_with('<mass value="', '<mass value="0" old="'),
                               r"link 'link1': mass 0 with a non-zero inertia"),
    'negative mass': (_with('<mass value="', '<mass value="-2" old="'),
                      r"link 'link1': mass must be >= 0, got -2"),
    'mimic': (_with('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="j1"/>'),
              r"joint 'j2': <mimic> joints are not supported"),
    'no limit': (_with('<limit lower="-2.6" upper="2.2" effort="80" velocity="2.5"/>', ''),
                 r"joint 'j1': a revolute joint needs a <limit>"),
    'no velocity': (_with('effort="80" velocity="2.5"', 'effort="80"'),
                    r"joint 'j1' <limit>: missing attribute 'velocity'"),
    'bad number': (_with('effort="80"', 'effort="eighty"'),
                   r"joint 'j1' <limit>: attribute effort='eighty' is not a number"),
    'unknown link': (_with('<child link="link2"/>', '<child link="linkX"/>'),
                     r"joint 'j2': child link 'linkX' is not defined"),
    # passes this module's checks, fails in urdfdom (two root links): Pinocchio's C++
    # error, wrapped
    'two roots': (_with('</robot>', '<link name="stray"/></robot>'),
                  r'Pinocchio cannot build a model from this URDF'),
}


def _inertia_urdf(ixx, iyy, izz, ixy=0.0):
    return (f'<robot name="x"><link name="a"/><link name="bar"><inertial><mass value="1"/>'
            f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="0" iyz="0"/>'
            '</inertial></link><joint name="j" type="continuous"><parent link="a"/>'
            '<child link="bar"/><axis xyz="0 0 1"/></joint></robot>')


BAD.update({
    'inertia not positive definite': (_inertia_urdf(1, 1, 1, ixy=2),
                                      r"link 'bar': inertia is not positive semi-definite"),
    # a thin rod along the joint axis, through it: a valid body that the joint does not move
    'zero principal moment': (_inertia_urdf(1, 1, 0), r"joint\(s\) j move no mass"),
    'triangle inequality': (_inertia_urdf(1, 1, 2.5), r"link 'bar': inertia breaks the "
                            r"triangle inequality"),
    'triangle inequality, full tensor': (_inertia_urdf(1, 3, 1, ixy=0.5),
                                         r"link 'bar': inertia breaks the triangle"),
    'massless moving link': (_with('</robot>', '<joint name="j5" type="continuous"><parent '
                                   'link="tool"/><child link="empty"/><axis xyz="0 0 1"/>'
                                   '</joint><link name="empty"/></robot>'),
                             r'joint\(s\) j5 move no mass'),
})


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_urdf_string(case):
    text, pattern = BAD[case]
    with pytest.raises(ValueError, match=pattern) as err:
        UrdfModel.from_string(text)
    assert str(err.value).startswith('<string>: ')


def test_bad_urdf_file_names_the_file(tmp_path):
    path = tmp_path / 'bad.urdf'
    path.write_text(_inertia_urdf(1, 1, 2.5))
    with pytest.raises(ValueError, match=r"bad\.urdf: link 'bar': inertia breaks"):
        load(str(path))
    with pytest.raises(ValueError, match=r'missing\.urdf: no such URDF file'):
        UrdfModel.from_file(tmp_path / 'missing.urdf')
    with pytest.raises(ValueError, match=r'no such URDF file'):
        load(str(tmp_path / 'missing.urdf'))


def test_the_triangle_equality_is_accepted():
    # a flat plate, A + B = C exactly (MuJoCo accepts it too)
    assert UrdfModel.from_string(_inertia_urdf(1, 1, 2)).p == 1 + 2


@pytest.mark.parametrize('option, value, pattern', [
    ('bounds_scale', 0.5, r'option bounds_scale must be in \[1.0, inf\]'),
    ('bounds_floor', 0.0, r'option bounds_floor must be in \(0.0, inf\]'),
    ('base_tol', 0.0, r'option base_tol'),
    ('v_c', -1.0, r'option v_c'),
    ('y2', 'euler', r"option y2 must be 'fd' or 'exact'"),
    ('gravity', (0, 0), r'option gravity must be 3 finite numbers'),
    ('n_samples', 3, r'option n_samples must be an integer >= '),
])
def test_bad_options(option, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        UrdfModel.from_string(ARM, **{option: value})


def test_rounded_right_angles_add_no_base_parameter():
    """Rounded right angles leave terms of 5e-12 that must not become base parameters.

    rpy="-1.57079632679" (-pi/2 to 11 digits) leaves structurally absent terms of 5e-12;
    column scaling would blow them up.
    """
    def two_joints(roll):
        return ('<robot name="r"><link name="base"/>'
                '<joint name="j1" type="continuous"><parent link="base"/><child link="a"/>'
                '<origin xyz="0 0 0.3"/><axis xyz="0 0 1"/></joint>'
                f'<link name="a">{_inertial(np.random.default_rng(1), 2.0, (0.01, 0.02, -0.05))}'
                '</link><joint name="j2" type="continuous"><parent link="a"/><child link="b"/>'
                f'<origin xyz="0 0 0" rpy="{roll} 0 0"/><axis xyz="0 0 1"/></joint>'
                f'<link name="b">{_inertial(np.random.default_rng(2), 1.5, (0.1, 0.02, 0.03))}'
                '</link></robot>')
    exact = UrdfModel.from_string(two_joints(repr(-math.pi / 2)))
    rounded = UrdfModel.from_string(two_joints('-1.57079632679'))
    assert rounded.param_names == exact.param_names
    assert 'b.mz' not in rounded.param_names
    np.testing.assert_allclose(rounded.theta, exact.theta, rtol=1e-9, atol=1e-10)


PANDA = Path(robots.__file__).resolve().parent / 'data' / 'panda.urdf'


@pytest.mark.skipif(not PANDA.exists(), reason='robots/data/panda.urdf not shipped')
def test_the_shipped_panda():
    """The Panda has 43 rigid-body and 14 friction base parameters; Y_a agrees with RNEA.

    43 is the classical count for the Panda's kinematics; the regressors agree with
    Pinocchio's RNEA.
    """
    model = load('panda')
    assert (model.n, model.p) == (7, 43 + 14)
    kept, dropped = model.reduction['gap']
    assert kept > 1e-3 and dropped < 1e-12
    for q, v, _, a in states(model, 10):
        q = np.clip(q, model.limits.lower, model.limits.upper)
        tau = pin.rnea(model.pin_model, model.pin_model.createData(), q, v, a)
        close(model.Y_a(q, v, v, a) @ model.theta, tau + friction(model, v, v), 1e-12)


def test_a_massless_frame_on_a_fixed_joint_is_accepted():
    """A tool frame with mass 0 and no inertia (as UR's ``ee_link``) is a frame.

    Not an inconsistent body: the model loads, with the same base parameters as without it.
    """
    from adaptive_control.robots import shipped_urdf

    text = shipped_urdf('reyes_kelly').read_text()
    tool = ('<link name="tool"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" '
            'iyy="0" iyz="0" izz="0"/></inertial></link><joint name="tool_joint" type="fixed">'
            '<parent link="link2"/><child link="tool"/><origin xyz="0 0 -0.3"/></joint>')
    with_tool = UrdfModel.from_string(text.replace('</robot>', tool + '</robot>'))
    plain = UrdfModel.from_string(text)
    assert with_tool.param_names == plain.param_names
    q, v = np.array([0.3, -0.4]), np.array([0.5, 1.0])
    np.testing.assert_allclose(with_tool.Y_a(q, v, v, v), plain.Y_a(q, v, v, v), atol=1e-12)
