"""On-disk cache of study results, one JSON file per run key (``DIR/<key[:2]>/<key>.json``).

Writes are atomic (a temporary file in the same directory, flushed and fsynced, then
``os.replace``), so a reader sees a whole entry or none; the file gets the mode of any file
the user creates (``0666`` less the umask, e.g. ``0644``), not the ``0600`` of a temporary
file. An entry is trusted only if it parses
as JSON, names the key it is stored under and the same configuration, and holds metrics; any
other file (truncated, corrupt, stale) is removed and the run recomputed.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def _umask() -> int:
    """Return this process's umask (read without changing it where Linux allows)."""
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith('Umask:'):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)          # elsewhere: set and restore
    os.umask(mask)
    return mask


def write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temp file + fsync + rename).

    The file's mode is that of ``open(path, 'w')``: ``0666`` less the umask (``mkstemp``
    creates its file ``0600``, which the rename would keep).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.tmp')
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, 'w') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


class Cache:
    """Results by key under ``root``."""

    def __init__(self, root):
        self.root = Path(root)

    def path(self, key: str) -> Path:
        """Return the file of ``key``."""
        return self.root / key[:2] / f'{key}.json'

    def get(self, key: str, config: dict) -> dict | None:
        """Return the stored result of ``key`` if it is whole and matches ``config``, else None."""
        path = self.path(key)
        try:
            result = json.loads(path.read_text())
            if (isinstance(result, dict) and result.get('key') == key
                    and result.get('config') == config
                    and isinstance(result.get('metrics'), dict)):
                return result
        except FileNotFoundError:
            return None
        except (OSError, ValueError, UnicodeDecodeError):
            pass
        try:                            # not trustworthy: recompute it
            path.unlink()
        except OSError:
            pass
        return None

    def put(self, result: dict) -> Path:
        """Store ``result`` under its own key."""
        return write_atomic(self.path(result['key']),
                            json.dumps(result, allow_nan=False, separators=(',', ':')))
