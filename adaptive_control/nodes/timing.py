"""Timing records of the nodes (ROS-free): per-sample durations and their percentiles."""
from __future__ import annotations

import math
from array import array

import numpy as np


def samples_ns() -> array:
    """Return a compact record of per-sample durations in ns (8 bytes each, not a list of ints).

    The nodes keep every sample of a run for their end-of-run percentiles; a Python list costs
    ~36 bytes per int and grew the plant's RSS 5.7 % between 10 s and 60 s at 1 kHz.
    """
    return array('q')


def percentiles_us(values_ns) -> tuple[float, float, float]:
    """p50, p99 and max of durations in ns, in microseconds; NaN when there are none."""
    if len(values_ns) == 0:
        return (math.nan, math.nan, math.nan)
    a = np.asarray(values_ns, dtype=float) * 1e-3
    p50, p99 = np.percentile(a, [50, 99])
    return float(p50), float(p99), float(a.max())


class TimingStats:
    """Per-sample timing records (ns): a window (reset at each report) and the whole run.

    A deadline miss is a compute time above ``deadline_ns``.
    """

    KEYS = ('compute', 'period')

    def __init__(self):
        self.window = {k: [] for k in self.KEYS}
        self.run = {k: samples_ns() for k in self.KEYS}
        self.deadline_misses = 0
        self.window_misses = 0
        self.samples = 0
        # per sample: the four records' append, looked up once (the records are only ever
        # changed in place)
        w, r = self.window, self.run
        self._append = (w['compute'].append, r['compute'].append, w['period'].append,
                        r['period'].append)

    def add(self, compute_ns: int, period_ns_: int | None, deadline_ns: int) -> None:
        """Record one sample: its compute time, the input period (None: none) and deadline."""
        self.samples += 1
        window_compute, run_compute, window_period, run_period = self._append
        window_compute(compute_ns)
        run_compute(compute_ns)
        if period_ns_ is not None:
            window_period(period_ns_)
            run_period(period_ns_)
        if compute_ns > deadline_ns:
            self.deadline_misses += 1
            self.window_misses += 1

    def take_window(self) -> dict:
        w = {k: list(v) for k, v in self.window.items()}
        w['misses'] = self.window_misses
        for v in self.window.values():
            v.clear()
        self.window_misses = 0
        if len(self.run['compute']) > 5_000_000:  # bounded memory on very long runs
            for v in self.run.values():
                del v[:len(v) // 2]
        return w

    def values(self, deadlines: bool = True) -> dict:
        """Return the run's figures (what :meth:`summary` writes), for a run summary file.

        ``deadlines``: with the deadline misses (real time; in lock-step they mean nothing).
        """
        out = {'samples': self.samples}
        for key in ('compute', 'period'):
            p50, p99, pmax = percentiles_us(self.run[key])
            name = 'compute_time' if key == 'compute' else 'input_period'
            out.update({f'{name}_p50_us': p50, f'{name}_p99_us': p99, f'{name}_max_us': pmax})
        if deadlines:
            out['deadline_misses'] = self.deadline_misses
            out['deadline_miss_percent'] = (100.0 * self.deadline_misses / self.samples
                                            if self.samples else 0.0)
        return out

    def summary(self, with_count: bool = True, deadlines: bool = True) -> str:
        """Return the run's percentiles; ``deadlines``: with the deadline misses (real time)."""
        parts = [f'{self.samples} samples'] if with_count else []
        for key, label in (('compute', 'compute time'), ('period', 'input period')):
            p50, p99, pmax = percentiles_us(self.run[key])
            parts.append(f'{label} p50 {p50:.1f} us p99 {p99:.1f} us max {pmax:.1f} us')
        if deadlines:
            pct = 100.0 * self.deadline_misses / self.samples if self.samples else 0.0
            parts.append(f'deadline misses {self.deadline_misses} ({pct:.2f} %)')
        return '; '.join(parts)
