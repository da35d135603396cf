"""control_msgs on the pip path: tools/build_interfaces.sh builds FollowJointTrajectory in the venv.

On a pip venv run.sh builds it at set-up; on a ROS install it comes from the distribution. The
build is impossible only without cmake or a C++ compiler (then the test is skipped, saying so);
anything else that leaves control_msgs missing fails here with the end of the build log.
"""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _import_or_explain():
    try:
        from control_msgs.action import FollowJointTrajectory
        return FollowJointTrajectory
    except ImportError as exc:
        if shutil.which('cmake') is None:
            pytest.skip(f'control_msgs cannot be built here: no cmake ({exc})')
        if shutil.which('c++') is None and shutil.which('g++') is None:
            pytest.skip(f'control_msgs cannot be built here: no C++ compiler ({exc})')
        log = Path(sys.prefix) / '.build' / 'control_msgs.log'
        tail = log.read_text()[-3000:] if log.exists() else '(no build log)'
        pytest.fail(f'control_msgs does not import ({exc}); {log}:\n{tail}')


def test_follow_joint_trajectory_imports_with_its_fields():
    action = _import_or_explain()
    from control_msgs.msg import JointTolerance
    goal = action.Goal()
    goal.path_tolerance = [JointTolerance(name='j1', position=0.1, velocity=-1.0)]
    goal.trajectory.joint_names = ['j1']
    assert goal.path_tolerance[0].velocity == -1.0
    assert goal.goal_time_tolerance.sec == 0
    res = action.Result
    assert (res.SUCCESSFUL, res.INVALID_GOAL, res.INVALID_JOINTS, res.OLD_HEADER_TIMESTAMP,
            res.PATH_TOLERANCE_VIOLATED, res.GOAL_TOLERANCE_VIOLATED) == (0, -1, -2, -3, -4, -5)
    fb = action.Feedback()
    fb.joint_names = ['j1']
    fb.desired.positions = [0.5]
    assert list(fb.desired.positions) == [0.5]


def test_result_codes_of_the_ros_free_module_are_the_actions():
    action = _import_or_explain()
    from adaptive_control import joint_trajectory as jt
    for name in ('SUCCESSFUL', 'INVALID_GOAL', 'INVALID_JOINTS', 'OLD_HEADER_TIMESTAMP',
                 'PATH_TOLERANCE_VIOLATED', 'GOAL_TOLERANCE_VIOLATED'):
        assert getattr(jt, name) == getattr(action.Result, name), name


def test_a_second_build_call_is_a_cache_hit():
    """With control_msgs built from the same sources, the script would not build again."""
    _import_or_explain()
    if not (Path(sys.prefix) / 'share' / 'control_msgs' /
            '.adaptive_control_source.sha256').exists():
        pytest.skip('control_msgs comes from a ROS install, not from tools/build_interfaces.sh')
    out = subprocess.run(['bash', str(ROOT / 'tools' / 'build_interfaces.sh'), '--check',
                          sys.prefix], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, 'a build is due although control_msgs was built: ' + out.stderr
    assert out.stderr == '', out.stderr
