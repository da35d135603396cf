"""The robot of a node and its complete parameters (ROS-free).

- ``robot`` / ``urdf`` / ``robot_description``: one source, conflicts and bad values refused
  naming the parameter;
- the defaults of a URDF robot are ``config/arm.yaml`` expanded to the model's lengths, and
  both node configurations accept them; the paper's arm keeps ``config/paper.yaml``;
- per-joint and per-parameter arrays of the wrong length, joint names or ``model.theta``
  that contradict the URDF: refused naming the expected values;
- ``adaptive-control params`` writes a file the nodes' defaults equal;
- a payload (a mass on a link) changes the plant as the physics says, on every engine.
"""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from adaptive_control.config import nodes
from adaptive_control.config import robot as rp
from adaptive_control.config.controller import ControllerConfig, controller_defaults
from adaptive_control.config.plant import PlantConfig, plant_defaults


@pytest.fixture(scope='module')
def panda_ctrl():
    return controller_defaults({'robot': 'panda'})


@pytest.fixture(scope='module')
def panda_plant():
    return plant_defaults({'robot': 'panda'})


def test_one_robot_source():
    assert rp.robot_source({}).closed_form
    assert rp.robot_source({'robot': 'panda'}) == rp.RobotSource('robot', 'panda')
    assert rp.robot_source({'urdf': ' /x.urdf '}) == rp.RobotSource('urdf', '/x.urdf')
    text = '<robot name="a"/>'
    assert rp.robot_source({'robot_description': text}).value == text
    for bad, needle in (({'urdf': 'a.urdf', 'robot_description': text}, 'both set'),
                        ({'robot': 'panda', 'urdf': 'a.urdf'}, "'urdf' and 'robot'"),
                        ({'robot': ''}, "'robot': empty"),
                        ({'robot': 3}, 'expected a string')):
        with pytest.raises(ValueError, match=needle):
            rp.robot_source(bad)


def test_paper_arm_defaults_are_paper_yaml():
    from adaptive_control.config.files import merged_params
    assert nodes.node_params({}, 'adaptive_controller') == merged_params(
        None, 'adaptive_controller')


def test_the_shipped_two_link_urdf_is_the_closed_form_however_given():
    """As ``compare`` reads a bag's /robot_description (config.robot.model_from_description)."""
    from adaptive_control.robots import shipped_urdf
    from adaptive_control.robots.reyes_kelly import ReyesKelly
    path = shipped_urdf('reyes_kelly')
    for values in ({'urdf': str(path)}, {'robot_description': path.read_text()}):
        assert rp.robot_source(values).closed_form
        assert isinstance(rp.load_model(values), ReyesKelly)
        p = nodes.node_params(values, 'adaptive_controller')
        assert len(p['K_p']) == 2 and len(p['gamma0']) == 9


def test_urdf_robot_defaults_have_the_model_lengths(panda_ctrl, panda_plant):
    cfg = ControllerConfig(panda_ctrl)
    model = cfg.model
    assert (model.n, model.p) == (7, 57)
    assert panda_ctrl['joints'] == list(model.joint_names)
    for name in ('K_p', 'Lambda', 'tau_max', 'safe_torque', 'trajectory.k1_deg',
                 'trajectory.q0_deg'):
        assert len(panda_ctrl[name]) == 7, name
    for name in ('gamma0', 'theta_hat0', 'bounds.m', 'bounds.M', 'model.theta',
                 'arteaga_tang.gamma_d', 'arteaga_tang.kappa', 'arteaga_tang.a'):
        assert len(panda_ctrl[name]) == 57, name
    assert 'bandwidth.K_p' not in panda_ctrl
    assert cfg.law.theta_hat.shape == (57,)
    plant = PlantConfig(panda_plant)
    np.testing.assert_allclose(plant.q0, cfg.trajectory.evaluate(0.0).q_d, atol=1e-12)
    assert plant.make_plant().n == 7


@pytest.mark.parametrize('name, length', [('K_p', 2), ('Lambda', 8), ('trajectory.w', 6),
                                          ('gamma0', 9), ('tau_max', 3)])
def test_wrong_lengths_name_the_expected_length(panda_ctrl, name, length):
    p = dict(panda_ctrl, **{name: [1.0] * length})
    expected = '7 values' if len(panda_ctrl[name]) == 7 else '57 values'
    with pytest.raises(ValueError, match=f"'{name}'.*expected {expected}"):
        ControllerConfig(p)


def test_joints_and_theta_must_be_the_urdfs(panda_ctrl, panda_plant):
    names = list(panda_ctrl['joints'])
    with pytest.raises(ValueError, match=r"missing \['panda_joint7'\].*not in the robot "
                                         r"\['wrist'\]"):
        ControllerConfig(dict(panda_ctrl, joints=names[:6] + ['wrist']))
    theta = list(panda_ctrl['model.theta'])
    theta[3] *= 1.5
    with pytest.raises(ValueError, match="'model.theta'.*come from its URDF"):
        PlantConfig(dict(panda_plant, **{'model.theta': theta}))


def test_params_file_is_what_the_nodes_default_to(tmp_path, panda_ctrl, panda_plant):
    out = tmp_path / 'panda.yaml'
    assert nodes.main(['--robot', 'panda', '--out', str(out)]) == 0
    doc = yaml.safe_load(out.read_text())
    assert set(doc) == {'/**', 'sim_plant', 'adaptive_controller'}
    from adaptive_control.config.files import load_params
    for node, full in (('adaptive_controller', panda_ctrl), ('sim_plant', panda_plant)):
        got = load_params(out, node)
        for k, v in got.items():
            assert v == full[k], k
    assert nodes.main(['--robot', '/no/such.urdf']) == 2


def test_builtin_payload_matches_the_closed_form_physics():
    """A mass on link 2 at d down its line: delta theta of SPEC 2's physical meaning."""
    from adaptive_control.plants import make_plant, payload_change
    from adaptive_control.robots.reyes_kelly import ReyesKelly
    from adaptive_control.robots.urdf import PAYLOAD_RADIUS

    model = ReyesKelly()
    plant = make_plant('builtin', model)
    mp, d, l1, g = 2.0, 0.3, 0.45, 9.81
    i_s = 0.4 * mp * PAYLOAD_RADIUS ** 2
    plant = payload_change('builtin', model, mp, 'link2', (0.0, 0.0, -d))(plant)
    expected = np.array([mp * (l1 ** 2 + d ** 2) + i_s, mp * l1 * d, mp * d ** 2 + i_s,
                         g * mp * l1, g * mp * d, 0, 0, 0, 0])
    np.testing.assert_allclose(np.array(plant.theta) - model.theta, expected, atol=1e-9)
    with pytest.raises(ValueError, match='line of its link'):
        payload_change('builtin', model, mp, 'link2', (0.1, 0.0, -d))


@pytest.mark.parametrize('engine', ['pinocchio', 'mujoco'])
def test_urdf_payload_adds_the_mass_on_every_engine(engine):
    """The plant after the change is a new plant of the URDF with the mass: it moves otherwise."""
    from adaptive_control.plants import make_plant, payload_change
    from adaptive_control.robots import load

    model = load('panda')
    q = np.asarray(model.home, dtype=float)
    plant = make_plant(engine, model, q, np.zeros(7), saturate=False)
    heavier = payload_change(engine, model, 3.0, None, (0.0, 0.0, 0.1),
                             saturate=False)(plant)
    assert heavier is not plant and heavier.n == 7
    np.testing.assert_array_equal(heavier.q, q)
    # one step from rest with zero torque: the payload falls faster (larger |q_ddot| sum)
    a = plant.step(np.zeros(7), 1e-3)
    b = heavier.step(np.zeros(7), 1e-3)
    assert np.all(a == 0.0) and np.all(b == 0.0)
    assert not np.allclose(heavier.q, plant.q, atol=1e-9)
    with pytest.raises(ValueError, match="no link 'nope'"):
        payload_change(engine, model, 1.0, 'nope')


def test_robot_arguments_of_a_command_line(tmp_path):
    """``--robot`` / ``robot:=``: a shipped name, or a file as an absolute ``urdf`` path."""
    urdf = tmp_path / 'arm.urdf'
    urdf.write_text('<robot name="arm"/>')
    assert rp.robot_arguments(None) == {} and rp.robot_arguments(' ', empty_ok=True) == {}
    with pytest.raises(ValueError, match='empty robot name'):
        rp.robot_arguments(' ')
    with pytest.raises(ValueError, match='is a directory'):
        rp.robot_arguments(str(tmp_path))
    assert rp.robot_arguments('panda') == {'robot': 'panda'}
    assert rp.robot_arguments(str(urdf)) == {'urdf': str(urdf.resolve())}
    with pytest.raises(ValueError, match=r'neither a shipped robot \(reyes_kelly, panda\)'):
        rp.robot_arguments(str(tmp_path / 'missing.urdf'))


def test_payload_theta_is_for_the_closed_form_plant_only(panda_plant):
    """``payload.theta`` needs a plant that takes theta: the closed form on ``builtin``."""
    p = plant_defaults()
    theta = list(p['model.theta'])
    theta[0] *= 1.1
    for engine in ('builtin', 'pinocchio'):
        values = dict(p, engine=engine, **{'payload.time': 1.0, 'payload.theta': theta})
        if engine == 'builtin':
            assert PlantConfig(values).make_payload_change() is not None
        else:
            with pytest.raises(ValueError, match="'payload.theta': only for the paper's arm"):
                PlantConfig(values)
    with pytest.raises(ValueError, match='give the payload one way'):
        PlantConfig(dict(p, **{'payload.theta': theta, 'payload.mass': 1.0}))
