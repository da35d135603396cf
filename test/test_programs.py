"""``adaptive_control.programs.executable``: the environment's ``bin/`` first, else ``PATH``."""
from __future__ import annotations

import os
import sys
import threading

import pytest

from adaptive_control import discovery_server, programs
from adaptive_control.testing import harness


def _script(path, text='#!/bin/sh\nexit 0\n', mode=0o755):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(mode)
    return path


def test_the_environment_bin_comes_before_path(tmp_path, monkeypatch):
    own = _script(tmp_path / 'venv' / 'bin' / 'tool')
    other = _script(tmp_path / 'elsewhere' / 'tool')
    monkeypatch.setenv('PATH', str(other.parent))
    assert programs.executable('tool', prefix=tmp_path / 'venv') == str(own)
    # not executable, or absent, in bin/: the one on PATH
    own.chmod(0o644)
    assert programs.executable('tool', prefix=tmp_path / 'venv') == str(other)
    assert programs.executable('tool', prefix=tmp_path / 'empty') == str(other)


def test_also_folders_come_after_bin_and_before_path(tmp_path, monkeypatch):
    """A colcon install's lib/<package> is searched after bin/ and before PATH."""
    lib = _script(tmp_path / 'install' / 'lib' / 'pkg' / 'tool')
    other = _script(tmp_path / 'elsewhere' / 'tool')
    monkeypatch.setenv('PATH', str(other.parent))
    assert programs.executable('tool', prefix=tmp_path / 'empty', also=[lib.parent]) == str(lib)
    own = _script(tmp_path / 'venv' / 'bin' / 'tool')
    assert programs.executable('tool', prefix=tmp_path / 'venv', also=[lib.parent]) == str(own)


def test_bringup_runs_a_missing_executable_as_a_module(monkeypatch, tmp_path):
    """Not in bin/, the ament prefix nor PATH: ``python -m`` of the node's module."""
    from adaptive_control import bringup
    monkeypatch.setattr(sys, 'prefix', str(tmp_path / 'none'))
    monkeypatch.setenv('PATH', str(tmp_path / 'empty'))
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'no_prefix'))
    assert bringup.executable('controller') == [sys.executable, '-m',
                                                bringup.MODULES['controller']]


def test_the_default_prefix_is_the_running_interpreter():
    assert programs.venv_prefix() == harness.venv_prefix()
    assert str(programs.venv_prefix()) == sys.prefix
    path = programs.executable('adaptive-control')
    assert path == os.path.join(sys.prefix, 'bin', 'adaptive-control')
    assert harness.executable('adaptive-control') == path
    assert discovery_server.program() == os.path.join(sys.prefix, 'bin',
                                                      discovery_server.PROGRAM)


def test_a_missing_program_names_both_places_and_the_hint(tmp_path, monkeypatch):
    monkeypatch.setenv('PATH', str(tmp_path / 'nothing'))
    with pytest.raises(FileNotFoundError) as err:
        programs.executable('no_such_tool', prefix=tmp_path / 'venv', hint='do this')
    assert str(err.value) == (f"'no_such_tool' is not installed in {tmp_path / 'venv' / 'bin'} "
                              'nor on PATH: do this')
    with pytest.raises(FileNotFoundError, match=programs.INSTALL_HINT):
        programs.executable('no_such_tool', prefix=tmp_path / 'venv', wait=0.6)


def test_a_program_that_appears_while_waiting_is_found(tmp_path, monkeypatch):
    """As after a concurrent reinstall: the script is back while the caller waits."""
    monkeypatch.setenv('PATH', str(tmp_path / 'nothing'))
    target = tmp_path / 'venv' / 'bin' / 'tool'
    timer = threading.Timer(0.7, _script, args=(target,))
    timer.start()
    try:
        assert programs.executable('tool', prefix=tmp_path / 'venv', wait=60.0) == str(target)
    finally:
        timer.cancel()
        timer.join()
