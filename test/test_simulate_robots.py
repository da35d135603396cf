"""``adaptive-control simulate`` on any arm.

The shipped Panda through both URDF plants, the files it writes, and clear errors for robots
and URDFs that are not usable.
"""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from adaptive_control import robots, simulate


def _header(path):
    with open(path, newline='') as f:
        return next(csv.reader(f))


@pytest.mark.slow
@pytest.mark.parametrize('plant', ['mujoco', 'pinocchio'])
def test_simulate_the_shipped_panda(tmp_path, plant, capsys):
    out = tmp_path / plant
    code = simulate.main(['--robot', 'panda', '--plant', plant, '--law', 'arteaga_tang',
                          '--duration', '1.0', '--saturate', '--out', str(out)])
    assert code == 0, capsys.readouterr().err
    cols = _header(out / 'timeseries.csv')
    for j in range(1, 8):
        assert {f'q_{j}', f'q_tilde_{j}', f'tau_{j}'} <= set(cols)
    assert 'q_8' not in cols
    assert 'theta_hat_57' in cols and 'theta_hat_58' not in cols
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['meta']['robot'] == 'panda' and summary['meta']['plant'] == plant
    assert summary['meta']['joint_names'] == [f'panda_joint{i}' for i in range(1, 8)]
    assert summary['meta']['param_names'][-1] == 'panda_joint7.f_c'
    m = summary['metrics']
    assert m['theta_tilde_norm_1s'] < m['theta_norm']          # it identified something
    assert m['stable']
    assert (out / 'fig1.png').stat().st_size > 10_000


def test_robots_load_the_shipped_panda():
    model = robots.load('panda')
    assert (model.n, model.p) == (7, 57)
    assert model.joint_names == tuple(f'panda_joint{i}' for i in range(1, 8))
    np.testing.assert_array_equal(model.tau_max, [87, 87, 87, 87, 12, 12, 12])


def test_a_robot_that_names_nothing(tmp_path, capsys):
    code = simulate.main(['--robot', 'no_such_arm', '--duration', '0.01', '--out',
                          str(tmp_path)])
    assert code == 2
    assert "robot 'no_such_arm' names nothing" in capsys.readouterr().err


@pytest.mark.parametrize('text, message', [
    ('<robot name="x"><link name="a"/>', 'not a URDF: not valid XML'),
    ('<robot name="x"><link name="a"/></robot>', 'no movable joint'),
])
def test_a_bad_urdf_file_is_named(tmp_path, capsys, text, message):
    path = tmp_path / 'arm.urdf'
    path.write_text(text)
    code = simulate.main(['--robot', str(path), '--duration', '0.01', '--out',
                          str(tmp_path / 'out')])
    err = capsys.readouterr().err
    assert code == 2
    assert str(path) in err and message in err, err


def test_a_missing_urdf_file(tmp_path, capsys):
    code = simulate.main(['--robot', str(tmp_path / 'missing.urdf'), '--duration', '0.01',
                          '--out', str(tmp_path / 'out')])
    assert code == 2
    assert 'no such URDF file' in capsys.readouterr().err
