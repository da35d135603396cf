"""``adaptive-control discovery-server``: the Fast DDS discovery server of this install.

    adaptive-control discovery-server                      # -i 0 -l 0.0.0.0 -p 11811
    adaptive-control discovery-server -i 0 -l 192.168.1.30 -p 11811

The PyPI wheel of Fast DDS ships ``fast-discovery-server`` in the venv's ``bin/``, but the
program finds its libraries (``libfastrtps.so.2.14``, ``libfastcdr.so.2`` in the venv's
``lib/``; tinyxml2, OpenSSL in ``site-packages/ros_fastrtps.libs``) only when they are on
``LD_LIBRARY_PATH``: run from a shell it fails with ``error while loading shared libraries:
libfastrtps.so.2.14``. This command puts the directories that hold them first on
``LD_LIBRARY_PATH`` and replaces itself with the program (``exec``: signals, output and the
exit code are the server's). The arguments are the server's (``-i`` server id, ``-l`` listening
address, ``-p`` UDP port; ``--help`` lists them); without any, ``-i 0 -l 0.0.0.0 -p 11811``
(the address and port ``bringup --discovery server`` and ``discovery:=server`` default to are
``127.0.0.1:11811``). On a ROS install the same program is ``fastdds discovery -i 0 ...``.
See ``docs/multi-host.md``.
"""
from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path

from .programs import executable, venv_prefix

PROGRAM = 'fast-discovery-server'
#: the server's arguments when none are given: server id 0, every interface, the default port
DEFAULT_ARGS = ('-i', '0', '-l', '0.0.0.0', '-p', '11811')
#: shared libraries the program needs from the Fast DDS wheels
LIBRARIES = ('libfastrtps.so.2.14', 'libfastcdr.so.2')


def program() -> str:
    """Return the path of ``fast-discovery-server``: this environment's ``bin/``, else ``PATH``.

    Raises
    ------
    FileNotFoundError
        If it is nowhere (the Fast DDS wheel is not installed).
    """
    return executable(PROGRAM, hint='install the pinned requirements (bash run.sh ...), or on '
                      'a ROS install run `fastdds discovery -i 0 ...`')


def library_dirs() -> list[str]:
    """Directories of this environment that hold the server's shared libraries (may be empty).

    The environment's ``lib/`` (``libfastrtps``, ``libfastcdr``) and the wheels' bundled
    ``*.libs`` directories in ``site-packages`` (tinyxml2, OpenSSL).
    """
    dirs = []
    lib = venv_prefix() / 'lib'
    if any((lib / name).exists() for name in LIBRARIES):
        dirs.append(str(lib))
    site = Path(sysconfig.get_paths()['purelib'])
    for name in ('ros_fastrtps.libs', 'ros_fastcdr.libs'):
        if (site / name).is_dir():
            dirs.append(str(site / name))
    return dirs


def environment(base: dict | None = None) -> dict:
    """Return ``base`` (default ``os.environ``), :func:`library_dirs` first in its loader path.

    That is ``LD_LIBRARY_PATH``; the directories already there follow.
    """
    env = dict(os.environ if base is None else base)
    old = [p for p in env.get('LD_LIBRARY_PATH', '').split(os.pathsep) if p]
    dirs = library_dirs()
    env['LD_LIBRARY_PATH'] = os.pathsep.join(dirs + [p for p in old if p not in dirs])
    return env


def command(argv=None) -> list[str]:
    """Return the server's command line for ``argv`` (default :data:`DEFAULT_ARGS`)."""
    args = list(DEFAULT_ARGS if not argv else argv)
    return [program(), *args]


def main(argv=None) -> int:
    """Entry point of ``adaptive-control discovery-server``: exec the server (no return)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        cmd = command(argv)
    except FileNotFoundError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(cmd[0], cmd, environment())
    return 0  # not reached
