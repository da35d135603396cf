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
