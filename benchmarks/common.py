"""Helpers every benchmark script shares: the machine's load and number formatting."""
from __future__ import annotations

import math
import os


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
