"""The joints parameter is ``joints`` (ros2_controllers' name); ``joint_names`` is its old name.

A params file (offline tools and nodes) or a ``-p`` that still writes ``joint_names`` is read as
``joints`` with one warning; both names with different values are refused, naming the old one.
"""
from __future__ import annotations

import warnings

import pytest

from adaptive_control.config.controller import SCHEMA, ControllerConfig, controller_defaults
from adaptive_control.config.files import load_params, merged_params
from adaptive_control.testing import harness

CTRL = '/adaptive_controller'
OLD_FILE = ('/**:\n  ros__parameters:\n    joint_names: [shoulder, elbow]\n'
            'adaptive_controller:\n  ros__parameters:\n    law: slotine_li\n')


def test_the_parameter_is_joints():
    assert 'joints' in SCHEMA and 'joint_names' not in SCHEMA
    assert controller_defaults()['joints'] == ['joint1', 'joint2']
    assert controller_defaults({'robot': 'panda'})['joints'] == [
        f'panda_joint{i}' for i in range(1, 8)]
    # command_joints defaults to joints, also to joints given
    p = controller_defaults({'joints': ['a', 'b']})
    assert p['joints'] == p['command_joints'] == ['a', 'b']
    assert ControllerConfig(p).joint_names == ['a', 'b']


def test_old_name_in_a_params_file_is_read_as_joints(tmp_path):
    path = tmp_path / 'old.yaml'
    path.write_text(OLD_FILE)
    with pytest.warns(FutureWarning, match="'joint_names'.*deprecated.*'joints'") as caught:
        p = load_params(path)
    assert len(caught) == 1 and str(path) in str(caught[0].message)
    assert p['joints'] == ['shoulder', 'elbow'] and 'joint_names' not in p
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', FutureWarning)
        merged = merged_params(path)
    assert merged['joints'] == ['shoulder', 'elbow'] and 'joint_names' not in merged


def test_both_names_with_different_values_are_refused(tmp_path):
    path = tmp_path / 'both.yaml'
    path.write_text('/**:\n  ros__parameters:\n    joints: [a, b]\n'
                    'adaptive_controller:\n  ros__parameters:\n    joint_names: [c, d]\n')
    with pytest.raises(ValueError, match=r"both.yaml: parameter 'joint_names' .*give 'joints' "
                                         'only'):
        load_params(path)
    same = tmp_path / 'same.yaml'
    same.write_text('/**:\n  ros__parameters:\n    joints: [a, b]\n    joint_names: [a, b]\n')
    with pytest.warns(FutureWarning):
        assert load_params(same)['joints'] == ['a', 'b']


@pytest.mark.ros
def test_controller_reads_the_old_name_with_one_warning(launch, ros_node, tmp_path):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    path = tmp_path / 'old.yaml'
    path.write_text(OLD_FILE)
    ctrl = launch('controller', '--ros-args', '--params-file', str(path), name='controller')
    assert harness.wait_for_node(ros_node, 'adaptive_controller', 30), ctrl.output()
    res = harness.call_service(ros_node, GetParameters, f'{CTRL}/get_parameters',
                               GetParameters.Request(names=['joints', 'command_joints', 'law']))
    assert [parameter_value_to_python(v) for v in res.values] == [
        ['shoulder', 'elbow'], ['shoulder', 'elbow'], 'slotine_li'], ctrl.output()
    assert ctrl.output().count("'joint_names'") == 1, ctrl.output()
    assert 'deprecated' in ctrl.output()
    ctrl.stop()

    # a -p with the old name, against a file's joints of other names: refused, naming it
    proc = launch('controller', '--ros-args', '--params-file', str(path), '-p',
                  'joints:=[a, b]', name='controller')
    assert proc.wait(30) == 2, proc.output()
    assert "parameter 'joint_names'" in proc.output() and "give 'joints' only" in proc.output()
    assert 'Traceback' not in proc.output()
