"""Docstring style over the package's Python files, the check ``ament_pep257`` makes.

ament_pep257 is not on PyPI, so this runs pydocstyle (pinned in ``requirements.txt``) with
ament_pep257's defaults: the pep257 convention without D100-D107 (missing docstrings), D203,
D212 and D404. The configuration is the ``[pydocstyle]`` section of ``setup.cfg``; it covers
every ``.py`` file, the tests and the launch file included (pydocstyle's default skips
``test_*.py``). A failure prints every violation as ``file:line: code message``.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'setup.cfg'
#: the same files as test_flake8.py
PATHS = ('adaptive_control', 'sim_plant', 'launch', 'test', 'benchmarks', 'setup.py')

#: one violation in pydocstyle's output: "file:line in <definition>:\n    Dnnn: message"
VIOLATION = re.compile(r'^(?P<file>\S[^\n]*?):(?P<line>\d+) (?P<where>[^\n]*):\n'
                       r'[ \t]+(?P<code>D\d{3}): (?P<message>[^\n]*)$', re.MULTILINE)


def _pydocstyle(*paths: str, cwd: Path = ROOT) -> tuple[list[str], subprocess.CompletedProcess]:
    """Run pydocstyle with setup.cfg's settings; the violations as ``file:line: code message``."""
    proc = subprocess.run([sys.executable, '-m', 'pydocstyle', f'--config={CONFIG}', *paths],
                          cwd=cwd, capture_output=True, text=True, timeout=240)
    found = [f"{m['file']}:{m['line']}: {m['code']} {m['message']} ({m['where']})"
             for m in VIOLATION.finditer(proc.stdout)]
    # every location line of the output was understood (else the raw output is shown)
    located = re.findall(r'^\S[^\n]*:\d+ ', proc.stdout, re.MULTILINE)
    assert len(located) == len(found), f'unparsed pydocstyle output:\n{proc.stdout}'
    # pydocstyle logs a file it cannot parse (and then skips it) on stderr
    assert proc.returncode in (0, 1) and not proc.stderr.strip(), (
        f'pydocstyle failed (exit {proc.returncode}):\n{proc.stderr}')
    return found, proc


def _location(violation: str) -> tuple[str, int]:
    path, line = violation.split(':')[:2]
    return path, int(line)


def test_pep257():
    missing = [p for p in PATHS if not (ROOT / p).exists()]
    assert not missing, f'not in the source tree {ROOT}: {missing}'
    found, proc = _pydocstyle(*PATHS)
    if proc.returncode or found:
        pytest.fail(f'{len(found)} pydocstyle violation(s) (configuration: setup.cfg '
                    '[pydocstyle]):\n' + '\n'.join(sorted(found, key=_location)),
                    pytrace=False)


def test_pep257_configuration_is_in_effect(tmp_path):
    """setup.cfg's selection applies, to test files too.

    The sample's summary has no period (D400) and says "Returns" (D401); a missing module
    docstring (D100) and a missing function docstring (D103) are ament_pep257's ignores.
    """
    sample = tmp_path / 'test_sample.py'
    sample.write_text('def f():\n    """Returns nothing"""\n\n\ndef g():\n    return 1\n')
    found, proc = _pydocstyle(sample.name, cwd=tmp_path)
    assert proc.returncode == 1
    assert sorted(v.split(' ')[1] for v in found) == ['D400', 'D401'], found
    assert all(v.startswith('test_sample.py:2: ') for v in found), found
