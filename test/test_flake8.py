"""flake8 over the package's Python files, the check ``ament_flake8`` makes in a ROS package.

ament_flake8 is not on PyPI, so this runs flake8 itself with what applies here: pycodestyle,
pyflakes and pep8-naming (all pinned in ``requirements.txt``). The configuration is the
``[flake8]`` section of ``setup.cfg``: line length 100, and pep8-naming's ``ignore-names``,
the allow-list of the paper's symbols (``Y_a``, ``H``, ``K_p``, ``Lambda``, ...). A failure
prints every violation as ``file:line:col: code message``.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'setup.cfg'
#: everything Python in the package: the code, the plant, the launch file, tests, benchmarks
PATHS = ('adaptive_control', 'sim_plant', 'launch', 'test', 'benchmarks', 'setup.py')


def _flake8(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'flake8', '--config', str(CONFIG), *args],
                          cwd=ROOT, input=stdin, capture_output=True, text=True, timeout=240)


def test_flake8():
    missing = [p for p in PATHS if not (ROOT / p).exists()]
    assert not missing, f'not in the source tree {ROOT}: {missing}'
    proc = _flake8(*PATHS)
    found = proc.stdout.splitlines()
    assert not proc.stderr.strip(), f'flake8 failed to run:\n{proc.stderr}'
    if proc.returncode or found:
        pytest.fail(f'{len(found)} flake8 violation(s) (configuration: setup.cfg [flake8]):\n'
                    + '\n'.join(found), pytrace=False)


def test_flake8_configuration_is_in_effect():
    """The checks this file relies on run, with setup.cfg's settings (not flake8's defaults).

    A sample with one violation of each kind: a line of 101 characters (100 pass), an unused
    import, a non-paper upper-case local; the paper's ``Y_a`` and ``K_p`` pass.
    """
    ok_line = 'x = ' + '1' * 96
    long_line = 'y = ' + '1' * 97
    sample = '\n'.join([
        'import os', '', '',
        'def f(q):',
        '    Y_a = q',
        '    K_p = 2.0',
        '    Gains = 3.0',
        '    return Y_a * K_p * Gains', '', '',
        ok_line, long_line, ''])
    assert (len(ok_line), len(long_line)) == (100, 101)
    proc = _flake8('--stdin-display-name', 'sample.py', '-', stdin=sample)
    assert not proc.stderr.strip(), proc.stderr
    codes = sorted(line.split(' ')[1] for line in proc.stdout.splitlines())
    assert codes == ['E501', 'F401', 'N806'], proc.stdout
    assert "'Gains'" in proc.stdout and 'sample.py:12:' in proc.stdout, proc.stdout
