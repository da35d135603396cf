"""The reference simulator's command line and its output files."""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from adaptive_control.run import Run
from adaptive_control.simulate import load_setup, main, simulate

REQUIRED = (['t', 'q_1', 'q_2', 'q_d_1', 'q_d_2', 'q_tilde_1', 'q_tilde_2', 'q_tilde_dot_1',
             'q_tilde_dot_2', 'tau_1', 'tau_2'] + [f'theta_hat_{i}' for i in range(1, 10)])


def test_cli_writes_timeseries_summary_and_figure(tmp_path):
    out = tmp_path / 'sim'
    assert main(['--law', 'arteaga_tang', '--duration', '0.5', '--out', str(out)]) == 0
    with open(out / 'timeseries.csv') as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert set(REQUIRED) <= set(header)
    assert body.shape[0] == 501
    col = {name: body[:, i] for i, name in enumerate(header)}
    np.testing.assert_allclose(col['q_tilde_1'], col['q_1'] - col['q_d_1'], atol=1e-15)
    np.testing.assert_allclose(np.diff(col['t']), 1e-3, rtol=1e-9)
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['meta']['law'] == 'arteaga_tang'
    assert summary['metrics']['theta_tilde_norm_0s'] == pytest.approx(39.4285, abs=1e-3)
    assert (out / 'fig1.png').stat().st_size > 10_000
    run = Run.load_npz(out / 'run.npz')
    np.testing.assert_array_equal(run.tau[:, 0], col['tau_1'])


def test_cli_rejects_bad_input(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('adaptive_controller:\n  ros__parameters:\n    arteaga_tang:\n      rho1: 1.5\n')
    assert main(['--params', str(bad), '--duration', '0.1', '--out', str(tmp_path / 'o')]) == 2
    assert 'rho1' in capsys.readouterr().err
    assert main(['--params', str(tmp_path / 'missing.yaml'), '--out', str(tmp_path / 'o')]) == 2
    with pytest.raises(SystemExit):
        main(['--law', 'pid', '--out', str(tmp_path / 'o')])


def test_params_file_overrides_only_what_it_sets(tmp_path):
    f = tmp_path / 'k.yaml'
    f.write_text('adaptive_controller:\n  ros__parameters:\n    K_p: [300.0, 50.0]\n')
    p, pp = load_setup(f)
    assert p['K_p'] == [300.0, 50.0] and p['Lambda'] == [13.34, 66.66]
    assert pp['model.theta'][7] == 7.6095


def test_divergence_is_a_result_not_a_crash():
    p, pp = load_setup()
    run = simulate('tomei', p, 0.5, 1000.0, plant_params=pp, saturate=False)
    assert run.meta['diverged_at'] is not None and run.meta['diverged_at'] < 0.5
    assert np.isnan(run.tau[-1]).all()


def test_module_entry_point_runs_without_ros(tmp_path):
    """The maths imports and runs without rclpy on the path."""
    code = ('import sys; sys.modules["rclpy"] = None\n'
            'from adaptive_control.simulate import simulate\n'
            'r = simulate("yao_tomizuka", duration=0.05, saturate=True)\n'
            'print(r.t.size)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == '51'
