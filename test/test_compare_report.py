"""compare.report: the report directory and the `adaptive-control compare` command."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import subprocess
import sys
import types

import numpy as np
import pytest

from adaptive_control import cli
from adaptive_control.compare import metrics, report
from adaptive_control.simulate import simulate
from test_compare_common import synthetic_run, synthetic_run_n, write_bag


@pytest.fixture(scope='module')
def sim_runs():
    return [simulate(law, duration=0.5, saturate=True)
            for law in ('arteaga_tang', 'yao_tomizuka', 'tomei')]


def test_write_report(tmp_path, sim_runs):
    extra = {'mode': 'lockstep', 'notes': ['recorded on a shared machine'],
             'metrics': {'tomei': {'recorder_drops': 0}}}
    path = report.write_report(sim_runs, tmp_path / 'rep', extra)
    out = tmp_path / 'rep'
    assert path == out / 'report.md'
    for name in report.FILES:
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / 'metrics.json').read_text())
    assert list(doc) == ['arteaga_tang', 'yao_tomizuka', 'tomei']
    for run in sim_runs:
        expected = json.loads(json.dumps(metrics.compute(run)))
        got = {k: v for k, v in doc[run.law].items() if k != 'recorder_drops'}
        assert got == expected
    assert doc['tomei']['recorder_drops'] == 0
    with open(out / 'metrics.csv') as f:
        rows = list(csv.DictReader(f))
    assert [r['run'] for r in rows] == ['arteaga_tang', 'yao_tomizuka', 'tomei']
    md = path.read_text()
    assert '| metric | arteaga_tang | yao_tomizuka | tomei |' in md
    assert '![Fig. 1' in md and '(fig1.png)' in md and '(theta_hat.png)' in md
    assert '`theta_tilde_norm_Ts`' in md                     # the notes on the metrics
    assert '- mode: lockstep' in md and 'recorded on a shared machine' in md
    summary = md.split('## Summary')[1].split('## Per joint')[0]
    # the two-link summary is the paper's comparison table, row for row
    rows = [line.split('`')[1] for line in summary.splitlines() if line.startswith('| `')]
    assert rows == [k for k in metrics.SUMMARY_KEYS if not k.startswith('timing_')]
    per_joint = md.split('## Per joint')[1].split('## Figures')[0]
    assert '| run | 1: joint1 | 2: joint2 |' in per_joint
    assert '(`tau_j_peak_Nm`)' in per_joint and '(`q_tilde_j_max_deg_transient`)' in per_joint


def test_duplicate_laws_unstable_runs_and_bad_extra(tmp_path):
    a, b = synthetic_run(duration=1.0, law='tomei'), synthetic_run(duration=1.0, law='tomei')
    b.q[500:] = np.nan
    md = report.write_report([a, b], tmp_path / 'r').read_text()
    assert (list(json.loads((tmp_path / 'r' / 'metrics.json').read_text()))
            == ['tomei', 'tomei_2'])
    assert '`tomei_2`: verdict diverged: diverged at 0.5 s' in md
    assert '`tomei`: verdict saturated' in md          # its tau_2 = 16 sin(2 pi t), limit 15
    with pytest.raises(ValueError, match='unknown runs'):
        report.write_report([a], tmp_path / 'r2', {'metrics': {'nope': {}}})
    assert not (tmp_path / 'r2').exists()                   # refused before writing anything
    with pytest.raises(ValueError, match='no runs'):
        report.write_report([], tmp_path / 'r3')


def _cli(*args):
    """Run ``adaptive-control compare ARGS`` in this process (what the command's main does)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(['compare', *map(str, args)])
        except SystemExit as exc:       # argparse's usage errors
            code = exc.code if isinstance(exc.code, int) else 2
    return types.SimpleNamespace(returncode=code, stdout=out.getvalue(),
                                 stderr=err.getvalue())


@pytest.mark.slow
def test_compare_command_runs_as_a_process(tmp_path):
    """The entry point as a process: usage and a clear error, no traceback."""
    res = subprocess.run([sys.executable, '-m', 'adaptive_control.cli', 'compare',
                          str(tmp_path / 'missing_bag'), '--out', str(tmp_path / 'r')],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode != 0 and 'Traceback' not in res.stderr, res.stderr
    assert not (tmp_path / 'r').exists()


def test_compare_command_on_bags_and_npz(tmp_path, sim_runs):
    a, b, c = sim_runs
    bag_a = write_bag(a, tmp_path / 'bags' / 'arteaga_tang', law_in_metadata=False)
    bag_b = write_bag(b, tmp_path / 'bags' / 'yao_tomizuka')
    c.save_npz(tmp_path / 'tomei.npz')
    out = tmp_path / 'report'
    res = _cli(str(bag_a), str(next(bag_b.glob('*.mcap'))), str(tmp_path / 'tomei.npz'),
               '--out', str(out))
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f'report: {(out / "report.md").resolve()}'
    doc = json.loads((out / 'metrics.json').read_text())
    assert list(doc) == ['arteaga_tang', 'yao_tomizuka', 'tomei']
    # the metrics of the bags are those of the runs they were written from
    for run in sim_runs:
        assert doc[run.law] == json.loads(json.dumps(metrics.compute(run)))
    # --law overrides, one per input
    res = _cli(str(bag_a), '--law', 'tomei', '--out', str(tmp_path / 'r2'))
    assert res.returncode == 0, res.stderr
    assert list(json.loads((tmp_path / 'r2' / 'metrics.json').read_text())) == ['tomei']


def test_compare_command_params_file_sets_S(tmp_path):  # noqa: N802 (paper symbols)
    run = synthetic_run(duration=10.0, law='arteaga_tang')
    run.save_npz(tmp_path / 'a.npz')
    yaml_file = tmp_path / 'p.yaml'
    yaml_file.write_text('adaptive_controller:\n  ros__parameters:\n    arteaga_tang:\n'
                         '      rho1: 5.0\n')
    res = _cli(str(tmp_path / 'a.npz'), '--out', str(tmp_path / 'r'), '--params',
               str(yaml_file), '--transient', '1.0')
    assert res.returncode == 0, res.stderr
    m = json.loads((tmp_path / 'r' / 'metrics.json').read_text())['arteaga_tang']
    assert m['S_radius'] == pytest.approx(0.004) and m['transient_s'] == 1.0


def test_compare_command_bad_input_loses_nothing(tmp_path):
    out = tmp_path / 'r'
    out.mkdir()
    (out / 'report.md').write_text('previous report')
    good = tmp_path / 'a.npz'
    synthetic_run(duration=0.2).save_npz(good)
    res = _cli(str(good), str(tmp_path / 'missing_bag'), '--out', str(out))
    assert res.returncode == 2
    assert 'input not found' in res.stderr and 'missing_bag' in res.stderr
    assert (out / 'report.md').read_text() == 'previous report'
    (tmp_path / 'junk.npz').write_bytes(b'not a zip')
    res = _cli(str(tmp_path / 'junk.npz'), '--out', str(out))
    assert res.returncode == 2 and 'junk.npz' in res.stderr
    res = _cli(str(good), '--law', 'a', '--law', 'b', '--out', str(out))
    assert res.returncode == 2 and '2 --law for 1 inputs' in res.stderr


def test_report_for_seven_joints(tmp_path):
    runs = [synthetic_run_n(n=7, p=40, duration=3.0, law='arteaga_tang'),
            synthetic_run_n(n=7, p=40, duration=3.0, law='tomei', decay=0.1)]
    md = report.write_report(runs, tmp_path / 'r').read_text()
    for name in report.FILES:
        assert (tmp_path / 'r' / name).stat().st_size > 0, name
    summary = md.split('## Summary')[1].split('## Per joint')[0]
    rows = [line.split('`')[1] for line in summary.splitlines() if line.startswith('| `')]
    assert rows == [k for k in metrics.SUMMARY_KEYS_ANY_N if not k.startswith('timing_')]
    per_joint = md.split('## Per joint')[1].split('## Figures')[0]
    head = '| run | ' + ' | '.join(f'{j}: J{j}' for j in range(1, 8))
    assert per_joint.count(head + ' |\n') == len(metrics.JOINT_FAMILIES) - 1
    assert per_joint.count(head + ' | total |') == 1
    m = json.loads((tmp_path / 'r' / 'metrics.json').read_text())['arteaga_tang']
    peaks = next(line for line in per_joint.splitlines()
                 if line.startswith('| arteaga_tang |') and '| 16 |' in line)
    assert peaks == '| arteaga_tang | ' + ' | '.join(
        f'{m[f"tau_{j}_peak_Nm"]:.4g}' for j in range(1, 8)) + ' |'
    assert 'Fig. 1 for 7 joints' in md and 'one map per law' in md
    assert 'joints J1, J2, J3, J4, J5, J6, J7' in md


def test_report_refuses_runs_of_different_arms(tmp_path):
    with pytest.raises(ValueError, match='different arms'):
        report.write_report([synthetic_run(duration=0.5), synthetic_run_n(n=7, duration=0.5)],
                            tmp_path / 'r')
    assert not (tmp_path / 'r').exists()


def test_compare_command_on_a_seven_joint_npz(tmp_path):
    synthetic_run_n(n=7, p=12, duration=2.0, law='tomei').save_npz(tmp_path / 'seven.npz')
    res = _cli(str(tmp_path / 'seven.npz'), '--out', str(tmp_path / 'r'))
    assert res.returncode == 0, res.stderr
    m = json.loads((tmp_path / 'r' / 'metrics.json').read_text())['tomei']
    assert m['q_tilde_7_max_rad_transient'] == pytest.approx(0.07)
    assert '| run | 1: J1 |' in (tmp_path / 'r' / 'report.md').read_text()
