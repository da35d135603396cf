"""Find an installed program: this environment's ``bin/`` first, else ``PATH``.

``pip install`` puts the package's console scripts (``controller``, ``sim_plant``,
``adaptive-control``, ...) and the programs of its wheels (Fast DDS' ``fast-discovery-server``)
into the ``bin/`` of the interpreter's environment, which is not on ``PATH`` unless the venv is
activated; on a ROS install they are on ``PATH``. The one search of both, for the
``discovery-server`` command, the test harness and the benchmarks. ROS-free; imports nothing
of the package.
"""
from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path
from typing import Sequence

#: how long a missing program is waited for by the harness and the benchmarks (s): another
#: ``run.sh`` on the same venv may be reinstalling the package (``pip --force-reinstall``
#: removes the scripts for a few seconds)
REINSTALL_WAIT = 20.0
#: what the error message advises when ``hint`` is not given
INSTALL_HINT = 'install the package and its pinned requirements: bash run.sh does'


def venv_prefix() -> Path:
    """Prefix of the running interpreter's environment (the venv the package is installed in)."""
    return Path(sys.prefix)


def _runnable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


def executable(name: str, *, wait: float = 0.0, hint: str = INSTALL_HINT,
               prefix: Path | None = None, also: Sequence[Path] = ()) -> str:
    """Return the path of program ``name``: ``<prefix>/bin/<name>``, else ``name`` on ``PATH``.

    Parameters
    ----------
    name : str
        The program's file name (a console script or a wheel's program).
    wait : float
        Seconds to keep looking (every 0.5 s) while it is missing (:data:`REINSTALL_WAIT`
        rides out a concurrent reinstall); 0 looks once.
    hint : str
        What to do about a missing program: the end of the error message.
    prefix : Path, optional
        The environment to look in first (default :func:`venv_prefix`).
    also : sequence of Path
        Folders to look in after ``<prefix>/bin`` and before ``PATH`` (a colcon install's
        ``lib/<package>``, where ``ros2 run`` finds the executables).

    Raises
    ------
    FileNotFoundError
        If it is neither there nor on ``PATH`` (after ``wait``); the message names both places
        and ends with ``hint``.
    """
    candidate = Path(venv_prefix() if prefix is None else prefix) / 'bin' / name
    candidates = [candidate, *(Path(d) / name for d in also)]
    deadline = time.monotonic() + max(0.0, float(wait))
    while True:
        for c in candidates:
            if _runnable(c):
                return str(c)
        found = shutil.which(name)
        if found:
            return found
        if time.monotonic() >= deadline:
            raise FileNotFoundError(f'{name!r} is not installed in {candidate.parent} nor on '
                                    f'PATH: {hint}')
        time.sleep(0.5)


__all__ = ['INSTALL_HINT', 'REINSTALL_WAIT', 'executable', 'venv_prefix']
