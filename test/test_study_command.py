"""``adaptive-control study KIND``: a tiny study of each kind end to end, resume, bad input."""
import csv
import re
import time

import pytest

from adaptive_control.studies.command import main

FAST = ['--duration', '1', '--jobs', '1', '--quiet']
LAWS = ['--laws', 'arteaga_tang,tomei']


def _outputs(out, pngs):
    text = (out / 'report.md').read_text()
    rows = list(csv.DictReader((out / 'runs.csv').open()))
    # every kind: a summary first, a verdict per run, and no run called "stable" in a table
    assert text.index('## Summary') < text.index('Command:')
    assert all(r['verdict'] in ('diverged', 'chattering', 'saturated', 'tracking')
               for r in rows)
    assert '| stable |' not in text
    for name in pngs:
        data = (out / name).read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 10_000, name
        assert f'({name})' in text
    return text, rows


def test_rate(tmp_path):
    """Rate: stable AT, diverging Tomei without saturation, the boundary table."""
    out = tmp_path / 'rate'
    assert main(['rate', '--out', str(out), '--rates', '1000,2000', '--no-continuous']
                + LAWS + FAST) == 0
    text, rows = _outputs(out, ['stability.png', 'tracking_vs_rate.png'])
    assert len(rows) == 2 * 2 * 2
    at = [r for r in rows if r['law'] == 'arteaga_tang']
    assert all(r['diverged_at_s'] == '' for r in at)
    tomei_free = [r for r in rows if r['law'] == 'tomei' and r['saturate'] == 'False'
                  and r['rate'] == '1000.0']
    assert float(tomei_free[0]['diverged_at_s']) < 1.0
    # 1 kHz is the slowest rate swept: no boundary found, the law tracks at every rate swept
    assert '| arteaga_tang | at every rate swept (1000 Hz and faster' in text
    assert 'T <= 1 ms (1000 Hz and faster)' not in text
    assert 'diverged at' in text


def test_gains(tmp_path):
    """Gains: both grids, a best setting per law, the equal-torque table."""
    out = tmp_path / 'gains'
    assert main(['gains', '--out', str(out), '--delta', '0.01', '--eps', '250',
                 '--k-s', '15', '--k-y', '0.01,15', '--kp-scales', '1',
                 '--laws', 'arteaga_tang,yao_tomizuka,tomei'] + FAST + ['--duration', '2.2']) == 0
    text, rows = _outputs(out, ['gains_sweep.png', 'equal_torque.png'])
    assert len(rows) == 3 + 3
    assert 'Stage 2: all laws at the same torque' in text
    assert 'k_y = 0.01' in text or 'k_y = 15' in text
    tuned = [r for r in rows if r['law'] == 'tomei' and 'K_p_scale' in r['gains']]
    assert tuned and all('tomei.k_y' in r['gains'] for r in tuned)


def test_noise_payload_mismatch(tmp_path):
    """Noise (2 seeds), payload (re-identification table) and mismatch (4 plants)."""
    out = tmp_path / 'noise'
    assert main(['noise', '--out', str(out), '--levels', '0,1e-4', '--seeds', '2']
                + LAWS + FAST) == 0
    text, rows = _outputs(out, ['noise.png'])
    assert len(rows) == 2 * (1 + 2)
    assert {r['seed'] for r in rows if r['sigma_q'] == '0.0001'} == {'0', '1'}
    out = tmp_path / 'payload'
    assert main(['payload', '--out', str(out), '--payload-time', '0.5', '--laws',
                 'arteaga_tang'] + FAST) == 0
    text, rows = _outputs(out, ['payload.png'])
    assert 'Re-identification' in text and rows[0]['reid_theta_tol'] == '0.05'
    out = tmp_path / 'mismatch'
    assert main(['mismatch', '--out', str(out), '--laws', 'arteaga_tang'] + FAST) == 0
    text, rows = _outputs(out, ['mismatch.png'])
    assert {r['plant'] for r in rows} == {'builtin', 'mujoco'}
    assert {r['delay'] for r in rows} == {'0', '1'}


def test_budget_interrupts_and_rerun_resumes(tmp_path, capsys):
    """--max-runs stops with exit 3 and no report; the same command then finishes from cache."""
    out = tmp_path / 's'
    args = ['rate', '--out', str(out), '--rates', '1000,2000', '--no-continuous',
            '--laws', 'pd_gravity'] + FAST
    assert main(args + ['--max-runs', '1']) == 3
    assert 'rerun' in capsys.readouterr().err
    assert not (out / 'report.md').exists()
    assert len(list((out / 'cache').rglob('*.json'))) == 1
    assert main(args) == 0
    assert (out / 'report.md').exists()
    assert len(list((out / 'cache').rglob('*.json'))) == 4


@pytest.mark.parametrize('args, message', [
    (['rate', '--laws', 'nope'], "unknown law 'nope'"),
    (['rate', '--rates', ''], 'empty sweep'),
    (['rate', '--rates', '1000,-5'], 'every rate must be > 0'),
    (['gains', '--eps', ','], 'empty sweep'),
    (['noise', '--rate', '0'], '--rate must be > 0'),
    (['payload', '--robot', 'panda', '--laws', 'arteaga_tang'], 'closed-form two-link'),
])
def test_bad_input(tmp_path, capsys, args, message):
    """One clear error, exit 2, and no report."""
    out = tmp_path / 'bad'
    with pytest.raises(SystemExit) as info:
        code = main(args + ['--out', str(out), '--quiet'])
        raise SystemExit(code)
    assert info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (out / 'report.md').exists()


def test_unknown_kind(capsys, tmp_path):
    """An unknown kind is an argument error naming the choices."""
    with pytest.raises(SystemExit) as info:
        main(['speed', '--out', str(tmp_path)])
    assert info.value.code == 2
    assert "invalid choice: 'speed'" in capsys.readouterr().err


def test_dead_dask_address(tmp_path, capsys):
    """A Dask address that does not answer: exit 2 in seconds, nothing written."""
    t0 = time.monotonic()
    out = tmp_path / 'd'
    assert main(['rate', '--out', str(out), '--dask', 'tcp://127.0.0.1:9', '--quiet']) == 2
    assert time.monotonic() - t0 < 15
    assert 'does not answer' in capsys.readouterr().err
    assert not (out / 'report.md').exists()


def test_stale_report_is_removed(tmp_path):
    """A report.md of an earlier study does not survive a failed one."""
    out = tmp_path / 's'
    out.mkdir()
    (out / 'report.md').write_text('old')
    assert main(['rate', '--out', str(out), '--rates', '1000', '--no-continuous',
                 '--laws', 'pd_gravity', '--max-runs', '0'] + FAST) == 3
    assert not (out / 'report.md').exists()


def test_sigterm_mid_study_then_resume(tmp_path):
    """A study killed mid-way (SIGTERM) exits 130 promptly with no report; a rerun resumes."""
    import signal
    import subprocess
    import sys

    out = tmp_path / 'k'
    cmd = [sys.executable, '-m', 'adaptive_control.studies.command', 'rate', '--out', str(out),
           '--rates', '500,1000,1500,2000,2500,3000', '--no-continuous', '--laws', 'pd_gravity',
           '--duration', '1', '--jobs', '2']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list((out / 'cache').rglob('*.json')) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert 'rerun to resume' in err
    assert not (out / 'report.md').exists()
    done = len(list((out / 'cache').rglob('*.json')))
    assert 1 <= done < 12
    said = re.search(r'interrupted after (\d+) of 12 runs', err)
    assert said, err
    assert int(said[1]) <= done           # (a run may finish while the parent stops)
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f'12 runs: {done} cached, {12 - done} to compute' in rerun.stderr
    assert (out / 'report.md').exists()
