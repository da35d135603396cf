"""``adaptive-control demo --scenario trajectory``: its options and its report (ROS-free).

The scenario's run itself (real nodes, an action client) is what test_ros2_control_e2e checks
for one goal; here: the default demo keeps the paper's laws only, the report's table.
"""
import pytest

from adaptive_control import demo, demo_trajectory


def test_default_demo_refuses_a_baseline_law(capsys, tmp_path):
    with pytest.raises(SystemExit) as err:
        demo.main(['--laws', 'pd_gravity', '--out', str(tmp_path)])
    assert err.value.code == 2
    assert 'without --scenario' in capsys.readouterr().err


def test_report_table(tmp_path):
    ok = {'law': 'arteaga_tang', 'error_code': 0, 'error_string': '', 'path_error': 0.0123,
          'goal_error': 0.0045, 'time_to_tol': 1.25, 'peak_torque': 28.15, 'samples': 3200,
          'wall_s': 9.9}
    aborted = dict(ok, law='pd_gravity', error_code=-4,
                   error_string='path tolerance violated: joint 5')
    path = tmp_path / 'report.md'
    demo_trajectory.write_report([ok, aborted, {'law': 'computed_torque', 'failed': 'no state'}],
                                 path, 'panda', 'mujoco')
    rows = [r for r in path.read_text().splitlines() if r.startswith('| ')]
    assert rows[0].startswith('| law | result | path error max (rad) | goal error (rad)')
    assert rows[1] == ('| arteaga_tang | SUCCESSFUL | 0.0123 | 0.0045 | 1.250 | 28.1 | 3200 | '
                       '9.9 |')
    assert rows[2].startswith('| pd_gravity | -4 (path tolerance violated: joint 5) |')
    assert rows[3].startswith('| computed_torque | run failed: no state |')


def test_scenario_gains_are_three_times_the_default_bandwidths():
    """The Panda's wrist K_p is too soft for the payload: every law runs with 3x K_p, Lambda.

    Through the rule of the defaults and its sampling cap, which does not bind at 1 kHz (so K_p
    is exactly three times the default); the paper's arm keeps its shipped gains.
    """
    import numpy as np

    from adaptive_control.config.controller import controller_defaults
    p = controller_defaults({'robot': 'panda'})
    g = demo_trajectory.scenario_gains('panda')
    assert set(g) == {'K_p', 'Lambda'}
    np.testing.assert_allclose(g['K_p'], 3.0 * np.array(p['K_p']), rtol=1e-12)
    np.testing.assert_allclose(g['Lambda'], 3.0 * np.array(p['Lambda']), rtol=1e-12)
    assert g['K_p'][5] > 0.9          # joint 6: 0.307 by default
    assert demo_trajectory.scenario_gains('reyes_kelly') == {}


def test_gains_reach_the_controller_and_the_report(tmp_path):
    args = demo_trajectory._overrides({'K_p': [1.5, 2.0], 'Lambda': (30.0, 30.0)})
    assert args == ['-p', 'K_p:=[1.5, 2.0]', '-p', 'Lambda:=[30.0, 30.0]']
    path = tmp_path / 'report.md'
    m = {'law': 'arteaga_tang', 'error_code': 0, 'error_string': '', 'path_error': 0.04,
         'goal_error': 0.01, 'time_to_tol': 3.15, 'peak_torque': 69.3, 'samples': 5000,
         'wall_s': 20.0}
    demo_trajectory.write_report([m], path, 'panda', 'mujoco',
                                 {'K_p': [1.77, 0.92], 'Lambda': [30.0, 30.0]})
    assert 'Every law with K_p = [1.77, 0.92] and Lambda = [30, 30]' in path.read_text()
