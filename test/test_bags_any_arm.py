"""Bags of any arm: the robot comes from the bag's ``/robot_description``.

Bags are written as the nodes write them (real MCAP and CDR, ``test_compare_common.write_bag``)
from runs of the offline simulator: the Panda (7 joints, 57 parameters) on the Pinocchio
plant with its URDF as ``/robot_description``, and the paper's two-link arm with and without
its description. ``compare`` must rebuild the model from the bag alone, ``replay
--rerun-law`` must run the law of that model.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from adaptive_control import robots
from adaptive_control.bag import robot as robot_mod
from adaptive_control.bag.metadata import read_metadata, write_metadata
from adaptive_control.bag.reindex import reindex
from adaptive_control.bag.rerun import rerun_law
from adaptive_control.config.robot import model_from_description
from adaptive_control.compare import metrics
from adaptive_control.compare import report as report_mod
from adaptive_control.compare.from_bag import BagError, run_from_bag
from adaptive_control.simulate import simulate
from test_bag_support import run_cli
from test_compare_common import paper_params, synthetic_run, write_bag

PANDA = robots.shipped_urdf('panda').read_text()
REYES_KELLY = robots.shipped_urdf('reyes_kelly').read_text()
ARRAYS = ('t', 'q', 'q_dot', 'q_d', 'q_d_dot', 'tau', 'tau_applied', 'theta_hat', 'theta',
          'tau_max')


def model_labels(run) -> dict:
    """Labels as the generic controller writes them: ``tau_<joint>``, the parameter names."""
    return {'tau_labels': [f'tau_{j}' for j in run.joint_names],
            'theta_labels': list(run.param_names)}


@pytest.fixture(scope='module')
def panda_run():
    return simulate('arteaga_tang', robot='panda', plant='pinocchio', duration=0.5)


@pytest.fixture(scope='module')
def panda_bag(panda_run, tmp_path_factory):
    """Return the Panda run as the nodes record it (description, model labels, stamps)."""
    bag = tmp_path_factory.mktemp('panda') / 'arteaga_tang'
    return write_bag(panda_run, bag, robot_description=PANDA, time_label='stamp',
                     **model_labels(panda_run))


def assert_same_run(run, src):
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(run, name), getattr(src, name), err_msg=name)
    assert list(run.signals) == list(src.signals)
    for name, values in src.signals.items():
        np.testing.assert_array_equal(run.signals[name], values, err_msg=name)


# --- compare ----------------------------------------------------------------------------------

def test_seven_joint_bag_gives_the_offline_run_and_metrics(panda_run, panda_bag):
    assert panda_run.n == 7 and panda_run.p == 57
    run = run_from_bag(panda_bag, paper_params())      # the two-link params: not used
    assert run.meta['robot'] == 'panda'
    assert run.meta['robot_source'] == '/robot_description in the bag'
    assert run.joint_names == panda_run.joint_names
    assert run.param_names == panda_run.param_names
    assert run.param_units == panda_run.param_units
    assert_same_run(run, panda_run)
    assert run.meta['warnings'] == []
    assert metrics.compute(run) == metrics.compute(panda_run)


def test_seven_joint_bag_with_positional_labels_decodes(panda_run, tmp_path):
    bag = write_bag(panda_run, tmp_path / 'bag', robot_description=PANDA)   # tau_1 .. tau_7
    run = run_from_bag(bag)
    assert_same_run(run, panda_run)


def test_labels_that_do_not_match_the_robot_are_a_clear_error(panda_run, tmp_path):
    labels = model_labels(panda_run)
    wrong_tau = dict(labels, tau_labels=[f'tau_joint{j}' for j in range(1, 8)])
    bag = write_bag(panda_run, tmp_path / 'tau', robot_description=PANDA, **wrong_tau)
    with pytest.raises(BagError, match=r"/joint_torques: labels \[tau_joint1, tau_joint2.* do "
                                       r"not match the joints of the robot 'panda' "
                                       r'\(/robot_description in the bag\): \[tau_panda_joint1.*'
                                       r"entry 1 is 'tau_joint1', the model names it "
                                       r"'tau_panda_joint1'"):
        run_from_bag(bag)
    theta = list(labels['theta_labels'])
    theta[3] = 'link9.m'
    bag = write_bag(panda_run, tmp_path / 'theta', robot_description=PANDA,
                    **dict(labels, theta_labels=theta))
    with pytest.raises(BagError, match=r"theta_hat: labels .* do not match the parameters of "
                                       rf"the robot 'panda'.*entry 4 is 'link9.m', the model "
                                       rf"names it '{labels['theta_labels'][3]}'"):
        run_from_bag(bag)


def test_estimates_of_another_model_are_a_clear_error(tmp_path):
    # The two-link arm through its URDF model has 10 parameters; its description makes the
    # closed form (9): the estimates cannot be those of the bag's robot.
    from adaptive_control.simulate import load_setup
    from adaptive_control.trajectory import Trajectory
    urdf_model = robots.load(REYES_KELLY)
    ctrl, plant = load_setup(None, 'a URDF arm')                  # config/arm.yaml
    src = simulate('arteaga_tang', ctrl, robot=urdf_model, plant_params=plant, duration=0.02,
                   trajectory=Trajectory.default_for(urdf_model))
    assert src.p == 10
    bag = write_bag(src, tmp_path / 'bag', robot_description=REYES_KELLY)
    with pytest.raises(BagError, match=r"theta_hat: message 0 has 10 entries, the robot "
                                       r"'reyes_kelly' \(/robot_description in the bag\) has 9 "
                                       r'parameters: theta_1'):
        run_from_bag(bag)
    # a two-link bag described as the Panda: its joint states name other joints
    bag = write_bag(synthetic_run(duration=0.02), tmp_path / 'other', robot_description=PANDA)
    with pytest.raises(BagError, match=r"joint names \['joint1', 'joint2'\] do not contain the "
                                       r"joints \['panda_joint1'.* of the robot "
                                       r'\(/robot_description in the bag\)'):
        run_from_bag(bag)


def test_two_link_bag_with_or_without_its_description(tmp_path):
    params = paper_params()
    src = synthetic_run(duration=0.2, law='tomei')
    old = run_from_bag(write_bag(src, tmp_path / 'old'), params)          # an older bag
    assert old.meta['robot'] == 'reyes_kelly'
    assert 'no /robot_description in the bag' in old.meta['robot_source']
    np.testing.assert_array_equal(old.tau, src.tau)
    np.testing.assert_array_equal(old.theta_hat, src.theta_hat)
    assert old.joint_names == ('joint1', 'joint2')
    assert old.param_names == tuple(f'theta_{i}' for i in range(1, 10))
    new = run_from_bag(write_bag(src, tmp_path / 'new', robot_description=REYES_KELLY,
                                 tau_labels=['tau_joint1', 'tau_joint2']), params)
    assert new.meta['robot_source'] == '/robot_description in the bag'
    assert_same_run(new, old)
    assert metrics.compute(new) == metrics.compute(old)
    # the closed form takes theta from the parameters, as without a description
    other = dict(params, **{'model.theta': list(2.0 * np.asarray(params['model.theta']))})
    assert np.array_equal(run_from_bag(tmp_path / 'new', other).theta, 2.0 * src.theta)


def test_robot_named_by_the_metadata_hash(panda_run, tmp_path):
    # the description message lost, metadata.yaml still names a shipped arm by its hash
    bag = write_bag(panda_run, tmp_path / 'bag', **model_labels(panda_run))
    reindex(bag)
    meta = read_metadata(bag)
    assert robot_mod.SHA_KEY not in meta.custom_data
    meta.custom_data.update(robot_mod.custom_data(PANDA))
    write_metadata(bag, meta)
    run = run_from_bag(bag)
    assert run.meta['robot'] == 'panda' and 'the shipped panda URDF' in run.meta['robot_source']
    assert any('not in the bag' in w for w in run.meta['warnings'])
    assert_same_run(run, panda_run)
    meta.custom_data[robot_mod.SHA_KEY] = '0' * 64
    write_metadata(bag, meta)
    with pytest.raises(BagError, match='names the robot panda by a robot_description_sha256 '
                                       r'\(000000000000...\) that is no shipped URDF'):
        run_from_bag(bag)


def test_reindex_names_the_robot_of_the_description(panda_bag, tmp_path):
    import shutil
    bag = tmp_path / 'copy'
    shutil.copytree(panda_bag, bag)
    meta, _ = reindex(bag)
    assert meta.custom_data[robot_mod.NAME_KEY] == 'panda'
    assert meta.custom_data[robot_mod.SHA_KEY] == robot_mod.sha256(PANDA)
    assert meta.custom_data[robot_mod.BYTES_KEY] == str(len(PANDA.encode()))
    info = run_cli('bag', 'info', bag)
    assert info.returncode == 0, info.stderr
    assert f'Robot:             panda (URDF sha256 {robot_mod.sha256(PANDA)}' in info.stdout


def test_compare_command_reports_seven_joints_from_the_bag_alone(panda_run, panda_bag, tmp_path):
    out = tmp_path / 'report'
    assert report_mod.main([str(panda_bag), '--out', str(out)]) == 0
    doc = json.loads((out / 'metrics.json').read_text())
    expected = metrics.compute(panda_run, **metrics.compute_kwargs_from_params(
        report_mod.file_params(None, 'adaptive_controller')))
    got = doc['arteaga_tang']
    keys = [k for k in expected if not k.startswith('timing_')]
    assert 'q_tilde_7_max_deg_transient' in keys and 'theta_tilde_rel_1s' in keys
    for key in keys:
        value = expected[key]
        if isinstance(value, float) and not np.isfinite(value):
            value = None                                   # metrics.json: null
        assert got[key] == (pytest.approx(value, rel=1e-12) if isinstance(value, float)
                            else value), key
    assert {k for k in got if k.startswith('tau_') and k.endswith('_peak_Nm')} >= \
        {f'tau_{j}_peak_Nm' for j in range(1, 8)}
    md = (out / 'report.md').read_text()
    assert '7 joint(s), 57 parameters of the robot `panda`' in md and '7: panda_joint7' in md
    assert 'robot panda, robot_source /robot_description in the bag' in md
    for name in report_mod.FILES:
        assert (out / name).stat().st_size > 0, name


# --- replay --rerun-law -------------------------------------------------------------------------

def test_rerun_law_on_a_seven_joint_bag_equals_the_recorded_torques(panda_run, panda_bag):
    result = rerun_law(panda_bag, 'arteaga_tang', keep_series=True)
    assert (result.robot, result.joint_names) == ('panda', panda_run.joint_names)
    assert result.pairing == 'internals stamp'
    assert result.states == panda_run.t.size + 1 and result.compared == panda_run.t.size
    assert result.unmatched_torques == 0
    np.testing.assert_array_equal(result.tau, panda_run.tau)
    assert result.max_abs.shape == (7,) and float(result.max_abs.max()) == 0.0
    assert 'panda_joint7' in result.text()
    other = rerun_law(panda_bag, 'tomei')
    assert float(other.max_abs.max()) > 1.0


def test_rerun_law_command_on_a_seven_joint_bag(panda_bag, tmp_path):
    out = tmp_path / 'rerun.json'
    done = run_cli('replay', panda_bag, '--rerun-law', 'arteaga_tang', '--tolerance', '0',
                   '--json', out, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    doc = json.loads(out.read_text())
    assert doc['robot'] == 'panda' and len(doc['max_abs']) == 7 and max(doc['max_abs']) == 0.0


def test_rerun_law_on_a_two_link_bag_without_description():
    src = synthetic_run(duration=0.01)
    # the old path: the two-link arm of the shipped parameters (joint1, joint2)
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as d:
        result = rerun_law(write_bag(src, Path(d) / 'bag', time_label='stamp'), 'arteaga_tang')
    assert result.robot == 'reyes_kelly' and result.joint_names == ('joint1', 'joint2')
    assert 'no /robot_description' in result.robot_source
    assert result.compared == src.t.size and result.max_abs.shape == (2,)


# --- the description helpers ------------------------------------------------------------------

def test_model_from_description_rule():
    two = model_from_description(REYES_KELLY, {'model.theta': [1.0] * 9})
    assert type(two).__name__ == 'ReyesKelly' and list(two.theta) == [1.0] * 9
    assert model_from_description('\n' + REYES_KELLY + '\n').p == 9
    panda = model_from_description(PANDA)
    assert (panda.name, panda.n, panda.p) == ('panda', 7, 57)
    for bad, reason in (('', 'empty URDF text'), ('panda', 'not URDF XML')):
        with pytest.raises(ValueError, match=reason):
            model_from_description(bad)
    assert robot_mod.robot_name(PANDA) == 'panda' and robot_mod.robot_name('<x/>') == ''
    assert robot_mod.shipped_text_by_sha256(robot_mod.sha256(REYES_KELLY)) == \
        ('reyes_kelly', REYES_KELLY)


def test_metric_constants_from_an_any_arm_params_file():
    # config/arm.yaml gives gamma_d as one number for every parameter, and gamma0 only as
    # bandwidth.gamma0 (the arm's gamma0 is derived from it: laws.defaults)
    from adaptive_control.config.files import merged_params
    p = merged_params(None, 'adaptive_controller', 'arm.yaml')
    assert isinstance(p['bandwidth.gamma0'], float) and 'gamma0' not in p
    kw = metrics.compute_kwargs_from_params(p)
    assert kw['gamma'] == (0.1,) and kw['eps1'] == 0.01 and kw['rho1'] == 2.5


def test_a_description_that_makes_no_model_is_a_clear_error(tmp_path):
    bag = write_bag(synthetic_run(duration=0.01), tmp_path / 'bag',
                    robot_description='<robot name="x"><link name="a"/>')
    with pytest.raises(BagError, match=r'bag: /robot_description in the bag: cannot build the '
                                       'robot model'):
        run_from_bag(bag)
    with pytest.raises(ValueError, match=r'bag: /robot_description in the bag: cannot build '
                                         'the robot model'):
        rerun_law(bag, 'arteaga_tang')


def test_relative_parameter_error_heads_the_many_parameter_figure():
    from adaptive_control.compare import plots
    from test_compare_common import synthetic_run_n
    runs = [synthetic_run_n(n=7, p=57, duration=1.0, law=law)
            for law in ('arteaga_tang', 'tomei')]
    fig = plots.make_theta_hat_panels(runs)
    maps, rel = fig.axes[:2], fig.axes[2]
    assert 'relative parameter error' in rel.get_title() and rel.get_yscale() == 'log'
    assert rel.get_position().y0 > max(ax.get_position().y1 for ax in maps)
    np.testing.assert_allclose(plots._handles(rel, 2)[0].get_ydata(),
                               runs[0].theta_tilde_norm / np.linalg.norm(runs[0].theta))
    assert maps[-1].get_xlabel() == 't (s)' and rel.get_xlabel() == ''
