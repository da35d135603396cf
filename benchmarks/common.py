"""Helpers every benchmark script shares: the machine's load, number formatting, work dirs."""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path


def load_average() -> dict:
    """``uptime``'s load averages and the core count, stored with every number."""
    one, five, fifteen = os.getloadavg()
    return {'1min': round(one, 2), '5min': round(five, 2), '15min': round(fifteen, 2),
            'cpus': os.cpu_count()}


def fmt(v, spec: str = '{:.1f}') -> str:
    """``spec.format(v)`` for a finite number, ``-`` for anything else (None, NaN, text)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return '-'
    return spec.format(v) if math.isfinite(v) else '-'


def work_dir(keep, prefix: str) -> tuple[Path, str | None]:
    """Return where a benchmark writes its logs and bags, and the temporary directory if any.

    ``keep`` (created) if given, else a new temporary directory. Returns ``(path,
    temporary)``; ``temporary`` (None when ``keep`` was given) is for the caller to remove at
    the end.
    """
    if keep:
        path = Path(keep)
        path.mkdir(parents=True, exist_ok=True)
        return path, None
    tmp = tempfile.mkdtemp(prefix=prefix)
    return Path(tmp), tmp
