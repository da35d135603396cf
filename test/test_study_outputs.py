"""What a study writes and refuses: verdicts, report form, file modes, bad input, progress.

Tiny sweeps (0.5 s runs, two rates, one process): each test checks one promise of
``adaptive-control study`` that a user reads in its output.
"""
import csv
import io
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

from adaptive_control.studies import rate as rate_mod
from adaptive_control.studies.command import main
from adaptive_control.studies.engine import RunConfig
from adaptive_control.studies.execution import Progress, run_configs

FAST = ['--duration', '0.5', '--jobs', '1', '--quiet']


@pytest.fixture(scope='module')
def rate_study(tmp_path_factory):
    """Run a rate study of Tomei and PD + gravity at 250 and 1000 Hz, keeping its figures.

    Tomei sits at a limit at 250 Hz with saturation; PD + gravity has fixed parameters. The
    figures are kept to look at their legends.
    """
    import matplotlib.figure

    out = tmp_path_factory.mktemp('rate')
    figures = {}
    save = matplotlib.figure.Figure.savefig

    def keep(fig, path, *a, **kw):
        figures[os.path.basename(str(path))] = fig
        return save(fig, path, *a, **kw)

    old_mask = os.umask(0o022)
    matplotlib.figure.Figure.savefig = keep
    try:
        assert main(['rate', '--out', str(out), '--rates', '250,1000', '--no-continuous',
                     '--laws', 'tomei,pd_gravity'] + FAST) == 0
    finally:
        matplotlib.figure.Figure.savefig = save
        os.umask(old_mask)
    text = (out / 'report.md').read_text()
    with (out / 'runs.csv').open() as f:
        header = next(csv.reader(f))
    rows = list(csv.DictReader((out / 'runs.csv').open()))
    return out, text, header, rows, figures


def _row(text, *cells):
    """Return the Markdown table row starting with ``cells``."""
    start = '| ' + ' | '.join(cells) + ' |'
    found = [line for line in text.splitlines() if line.startswith(start)]
    assert len(found) == 1, (start, text)
    return found[0]


def test_a_law_at_a_limit_is_not_stable(rate_study):
    """Tomei with saturation at 250 Hz commands a limit nearly all the time: not 'stable'.

    (Saturated with the studies' stand-in verdict; the shared one calls it chattering first:
    either way the verdict, not "stable", and the cell says which.)
    """
    _, text, _, rows, _ = rate_study
    sat = [r for r in rows if r['law'] == 'tomei' and r['saturate'] == 'True'
           and r['rate'] == '250.0']
    assert float(sat[0]['tau_sat_time_s']) > 0.4
    assert sat[0]['verdict'] in ('saturated', 'chattering')
    row = _row(text, 'tomei', 'yes', '250')
    assert f"| {sat[0]['verdict']} (" in row and 'stable' not in row
    # no verdict of the report says "stable" of a run that is not tracking
    for r in rows:
        if r['verdict'] != 'tracking':
            label = 'yes' if r['saturate'] == 'True' else 'no'
            cell = _row(text, r['law'], label, f"{float(r['rate']):g}")
            assert '| stable |' not in cell


def test_fixed_laws_have_no_parameter_error(rate_study):
    """PD + gravity does not estimate theta: its parameter error is n/a, not 0."""
    _, text, _, _, _ = rate_study
    row = _row(text, 'pd_gravity', 'yes', '1000')
    assert row.split(' | ')[5] == 'n/a'
    tomei = _row(text, 'tomei', 'yes', '1000')
    assert tomei.split(' | ')[5] not in ('n/a', '-')


def test_report_starts_with_a_summary_and_states_the_substep_rule(rate_study):
    """A summary per law comes first; the plant integration rule is said."""
    _, text, _, _, _ = rate_study
    assert text.index('## Summary') < text.index('Command:')
    summary = text.split('## Summary', 1)[1].split('Command:', 1)[0]
    assert '`tomei`' in summary and '`pd_gravity`' in summary
    tomei = [line for line in summary.splitlines() if line.startswith('- `tomei`')][0]
    verdict = [r['verdict'] for r in rate_study[3] if r['law'] == 'tomei'
               and r['saturate'] == 'True' and r['rate'] == '250.0'][0]
    assert f'with saturation: {verdict} at' in tomei
    assert 'RK4 steps of at most 0.1 ms' in text and 'ceil(T / 0.1 ms)' in text


def test_runs_csv_columns_are_unique_and_carry_the_verdict(rate_study):
    """One ``law`` column, and a ``verdict`` column."""
    _, _, header, rows, _ = rate_study
    assert len(header) == len(set(header)), [h for h in header if header.count(h) > 1]
    assert {r['verdict'] for r in rows} <= {'diverged', 'chattering', 'saturated', 'tracking'}


def test_outputs_are_ordinary_files(rate_study):
    """report.md, runs.csv and the PNGs all get 0666 less the umask (0644 here)."""
    out = rate_study[0]
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir() if p.is_file()}
    assert set(modes) == {'report.md', 'runs.csv', 'stability.png', 'tracking_vs_rate.png'}
    assert set(modes.values()) == {0o644}, modes
    cached = next((out / 'cache').rglob('*.json'))
    assert stat.S_IMODE(cached.stat().st_mode) == 0o644


def test_legends_match_what_is_plotted(rate_study):
    """Every legend entry names something drawn; every verdict drawn is in the legend."""
    figures = rate_study[4]
    fig = figures['tracking_vs_rate.png']
    for ax in fig.axes:
        legend = ax.get_legend()
        labels = [t.get_text() for t in legend.get_texts()] if legend else []
        drawn = [ln.get_label() for ln in ax.get_lines()
                 if not ln.get_label().startswith('_') and len(ln.get_xdata())]
        assert labels == drawn
    # pd_gravity has no parameter error: it is in no parameter-error panel
    for ax in fig.axes:
        if 'theta' in ax.get_ylabel() and ax.get_legend():
            assert 'pd_gravity' not in [t.get_text() for t in ax.get_legend().get_texts()]
    fig = figures['stability.png']
    labels = {t.get_text().split(' ')[0] for lg in fig.legends for t in lg.get_texts()}
    assert labels == {r['verdict'] for r in rate_study[3]}
    colours = {tuple(np.round(c.get_facecolor()[0], 3)) for ax in fig.axes
               for c in ax.collections}
    assert len(colours) == len(labels)       # one colour per verdict drawn, each in the legend
    assert not any('CT' in ax.get_xlabel() for ax in fig.axes)     # no continuous-time column


def test_boundary_at_the_slowest_rate_is_no_boundary():
    """Tracking down to the slowest rate swept is "at every rate swept", not "T <= 4 ms"."""
    every = rate_mod.boundary_text({250.0: 'tracking', 1000.0: 'tracking'})
    assert every.startswith('at every rate swept')
    some = rate_mod.boundary_text({250.0: 'diverged', 500.0: 'saturated', 1000.0: 'tracking'})
    assert some == 'T <= 1 ms (1000 Hz and faster); slower: diverged at 250 Hz, saturated at 500 Hz'
    none = rate_mod.boundary_text({250.0: 'tracking', 1000.0: 'chattering'})
    assert none == 'none in the sweep: tracking at 250 Hz, chattering at 1000 Hz'


# --- bad input: refused before any run -------------------------------------------------------

def _refused(capsys, args, message, out=None, fast=True):
    code = None
    try:
        code = main(args + (FAST if fast else ['--quiet']))
    except SystemExit as exc:       # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err
    assert 'Traceback' not in err
    if out is not None:
        assert not list(out.rglob('*.json'))        # nothing computed
    return err


def test_out_naming_a_file_is_refused_before_any_run(tmp_path, capsys):
    """``--out FILE``: exit 2 at once, the file untouched."""
    f = tmp_path / 'file.txt'
    f.write_text('keep me')
    _refused(capsys, ['rate', '--out', str(f), '--rates', '1000', '--no-continuous',
                      '--laws', 'pd_gravity'], 'is not a directory')
    assert f.read_text() == 'keep me'
    (tmp_path / 'd').mkdir()
    (tmp_path / 'd' / 'cache').write_text('')
    _refused(capsys, ['rate', '--out', str(tmp_path / 'd'), '--rates', '1000',
                      '--no-continuous', '--laws', 'pd_gravity'], 'is not a directory')


def test_out_that_cannot_be_created_is_refused(capsys):
    """``--out /proc/x``: one error line, exit 2."""
    err = _refused(capsys, ['rate', '--out', '/proc/adaptive_control_study', '--rates', '1000',
                            '--no-continuous', '--laws', 'pd_gravity'], 'cannot create')
    assert len(err.strip().splitlines()) == 1


def test_unknown_robot_is_refused(tmp_path, capsys):
    """An unknown ``--robot``: exit 2 naming the option, no run, no report."""
    out = tmp_path / 'r'
    _refused(capsys, ['rate', '--out', str(out), '--robot', 'no_such_arm', '--rates', '1000',
                      '--no-continuous', '--laws', 'pd_gravity'], "--robot: robot 'no_such_arm'")
    assert not (out / 'report.md').exists()


@pytest.mark.parametrize('address', ['foo', 'tcp://127.0.0.1', '127.0.0.1:99999',
                                     'http://127.0.0.1:8786'])
def test_malformed_dask_address_is_refused_without_connecting(tmp_path, capsys, address):
    """The form is checked before any connection: the message gives the expected form."""
    _refused(capsys, ['rate', '--out', str(tmp_path / 'd'), '--dask', address,
                      '--no-continuous'], 'expected tcp://HOST:PORT', fast=False)


def test_jobs_with_dask_is_refused(tmp_path, capsys):
    """``--jobs`` would be ignored on a cluster: refused, saying what sets the parallelism."""
    args = ['rate', '--out', str(tmp_path / 'd'), '--dask', 'tcp://127.0.0.1:9', '--jobs', '2']
    with pytest.raises(SystemExit) as info:
        main(args)
    assert info.value.code == 2
    assert '--nthreads' in capsys.readouterr().err
    from adaptive_control.studies.execution import StudyError
    with pytest.raises(StudyError, match='cannot go with --dask'):
        run_configs([RunConfig('pd_gravity', duration=0.1)], tmp_path / 'c',
                    jobs=2, dask='tcp://127.0.0.1:9', progress=False)


@pytest.mark.parametrize('address', ['foo', 'tcp://127.0.0.1:9'])
def test_dask_errors_are_one_line_without_traceback(tmp_path, address):
    """In a real process, to its exit: a clear error, no "Exception ignored" traceback."""
    proc = subprocess.run([sys.executable, '-m', 'adaptive_control.studies.command', 'rate',
                           '--out', str(tmp_path / 'd'), '--dask', address, '--quiet'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith('adaptive-control study: error:'), proc.stderr
    if address == 'foo':            # an argument error: argparse's usage, then the error
        assert lines[0].startswith('usage:') and 'expected tcp://HOST:PORT' in lines[-1]
    else:                           # a backend error: that one line
        assert len(lines) == 1 and 'does not answer' in lines[0], proc.stderr
    assert 'Traceback' not in proc.stderr and 'Exception ignored' not in proc.stderr
    assert not (tmp_path / 'd').exists()            # nothing written


# --- progress ------------------------------------------------------------------------------

def test_progress_in_a_log_is_a_line_per_finished_run():
    """Not a terminal: a first line, then one line per run with its label; no ETA."""
    buf = io.StringIO()
    bar = Progress(30.0, 5, 2, buf)
    for k in range(3):
        bar.advance(10.0, f'run {k}: tracking')
    lines = buf.getvalue().splitlines()
    assert lines[0] == '5 runs: 2 cached, 3 to compute'
    assert [ln.split(';')[0] for ln in lines[1:]] == ['[3/5] run 0: tracking',
                                                      '[4/5] run 1: tracking',
                                                      '[5/5] run 2: tracking']
    assert 'ETA' not in buf.getvalue()


def test_progress_lines_name_each_run_and_its_verdict(tmp_path):
    """run_configs writes one line per computed run: its label and its verdict."""
    buf = io.StringIO()
    cfgs = [RunConfig('tomei', saturate=False, duration=0.3),
            RunConfig('pd_gravity', duration=0.3)]
    run_configs(cfgs, tmp_path / 'c', jobs=1, stream=buf)
    lines = buf.getvalue().splitlines()
    assert len(lines) == 3
    assert any('tomei, 1000 Hz, no sat: diverged at' in ln for ln in lines)
    assert any('pd_gravity, 1000 Hz, sat: tracking' in ln for ln in lines)


def test_progress_on_a_terminal_is_one_line_redrawn():
    """A terminal: the line is redrawn in place, counts and elapsed time, ended at the last run."""
    class Tty(io.StringIO):
        def isatty(self):
            return True

    buf = Tty()
    bar = Progress(20.0, 2, 0, buf)
    bar.advance(10.0, 'first')
    bar.advance(10.0, 'second')
    text = buf.getvalue()
    assert text.startswith('\r[') and text.endswith('\n') and text.count('\n') == 1
    assert '2/2 runs (0 cached)' in text.rsplit('\r', 1)[1]
    assert 'ETA' not in text and 'first' not in text
