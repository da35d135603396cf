"""compare.report: the report directory and the `adaptive-control compare` command."""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from adaptive_control.compare import metrics, report
from adaptive_control.simulate import simulate
from test_compare_common import synthetic_run, write_bag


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
    summary = md.split('## Summary')[1].split('## Figures')[0]
    assert '`q_tilde_1_max_deg_transient`' in summary and '`tau_1_tv_Nm`' in summary


def test_duplicate_laws_unstable_runs_and_bad_extra(tmp_path):
    a, b = synthetic_run(duration=1.0, law='tomei'), synthetic_run(duration=1.0, law='tomei')
    b.q[500:] = np.nan
    md = report.write_report([a, b], tmp_path / 'r').read_text()
    assert list(json.loads((tmp_path / 'r' / 'metrics.json').read_text())) == ['tomei',
                                                                              'tomei_2']
    assert '`tomei_2` is unstable' in md and 't = 0.5 s' in md
    assert '`tomei` is unstable' not in md
    with pytest.raises(ValueError, match='unknown runs'):
        report.write_report([a], tmp_path / 'r2', {'metrics': {'nope': {}}})
    assert not (tmp_path / 'r2').exists()                   # refused before writing anything
    with pytest.raises(ValueError, match='no runs'):
        report.write_report([], tmp_path / 'r3')


def _cli(*args):
    return subprocess.run([sys.executable, '-m', 'adaptive_control.cli', 'compare', *args],
                          capture_output=True, text=True, timeout=300)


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


def test_compare_command_params_file_sets_S(tmp_path):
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
