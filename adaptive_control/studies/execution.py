"""Run many :class:`~.engine.RunConfig` at once: cache, local processes or Dask, progress.

:func:`run_configs` looks every configuration up in the cache (:class:`~.cache.Cache`),
computes only the missing ones, and stores each result as soon as it arrives, so an
interrupted study (Ctrl-C, a killed worker, a run budget) resumes where it stopped. Backends:

- ``jobs == 1``: in this process;
- ``jobs > 1`` (default: the number of cores): a pool of local processes (``fork``);
- ``dask='ADDRESS'``: the scheduler of a ``dask.distributed`` cluster; the workers need this
  package installed; results come back to this process, which writes the cache. An address
  that does not answer within :data:`DASK_TIMEOUT_S` is one :class:`StudyError`.

Runs are submitted longest first (cost ~ ``duration * rate``) to balance the workers. A
progress bar with the elapsed time and an ETA (from the cost of what is left) goes to stderr.
A run that raises is reported in its result (``error``) and not cached.
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import sys
import time
import warnings

import numpy as np

from .cache import Cache
from .engine import RunConfig, execute

#: Seconds to wait for a Dask scheduler.
DASK_TIMEOUT_S = 5.0


class StudyError(Exception):
    """A bad request or an unusable backend: one message for the user (exit 2)."""


class Incomplete(Exception):
    """Not every run is done (run budget reached); what is done is cached."""

    def __init__(self, done: int, total: int):
        super().__init__(f'{done} of {total} runs done; rerun the same command to resume')
        self.done, self.total = done, total


def safe_execute(cfg: RunConfig) -> dict:
    """Return :func:`~.engine.execute` of ``cfg``, or a result holding the error it raised.

    Floating-point warnings are silenced: a diverging run overflows by design, and its
    divergence is in its metrics.
    """
    try:
        with warnings.catch_warnings(), np.errstate(all='ignore'):
            warnings.simplefilter('ignore', RuntimeWarning)   # overflow in a diverging run
            return execute(cfg)
    except Exception as exc:       # a run's failure is a result of the study, not a crash
        return {'key': cfg.key(), 'config': cfg.as_dict(),
                'error': f'{type(exc).__name__}: {exc}'}


def cost(cfg: RunConfig) -> float:
    """Rough relative cost of a run (samples; continuous time counts as 20 kHz)."""
    return cfg.duration * (20000.0 if cfg.continuous else cfg.rate)


class Progress:
    """A one-line progress bar with ETA on a text stream (plain text, no dependency)."""

    def __init__(self, total_cost: float, n_total: int, n_cached: int, stream=None,
                 enabled: bool = True):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.total_cost, self.done_cost = total_cost, 0.0
        self.n_total, self.n_done = n_total, n_cached
        self.n_cached = n_cached
        self.t0 = time.monotonic()
        self._last = 0.0
        self.tty = hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.show(force=True)

    def advance(self, c: float) -> None:
        """Count one finished run of cost ``c``."""
        self.n_done += 1
        self.done_cost += c
        self.show(force=self.n_done == self.n_total)

    def show(self, force: bool = False) -> None:
        """Print the bar (at most every 0.2 s on a terminal, every 5 s otherwise)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        elapsed = now - self.t0
        frac = self.done_cost / self.total_cost if self.total_cost > 0 else 1.0
        if self.done_cost > 0 and frac < 1:
            eta = _clock(elapsed * (1 - frac) / frac)
        else:
            eta = '--:--' if frac < 1 else '00:00'
        width = 30
        bar = '#' * int(round(width * frac)) + '.' * (width - int(round(width * frac)))
        line = (f'[{bar}] {self.n_done}/{self.n_total} runs ({self.n_cached} cached) '
                f'{_clock(elapsed)} elapsed, ETA {eta}')
        self.stream.write(('\r' + line) if self.tty else line + '\n')
        if self.tty and self.n_done == self.n_total:
            self.stream.write('\n')
        self.stream.flush()


def _clock(s: float) -> str:
    s = int(round(s))
    return f'{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}' if s >= 3600 else \
        f'{s // 60:02d}:{s % 60:02d}'


def default_jobs() -> int:
    """Return the number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:          # not on Linux
        return max(1, os.cpu_count() or 1)


def dask_client(address: str, timeout: float = DASK_TIMEOUT_S):
    """Connect to the Dask scheduler at ``address``, or raise one :class:`StudyError`."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise StudyError('--dask needs the dask.distributed package (requirements.txt)') \
            from exc
    try:
        return Client(address, timeout=f'{timeout}s', set_as_default=False)
    except Exception as exc:
        raise StudyError(f'dask scheduler {address!r} does not answer within {timeout:g} s '
                         f'({type(exc).__name__}: {exc})') from None


def run_configs(configs, cache_dir, *, jobs: int | None = None, dask: str | None = None,
                budget: int | None = None, progress: bool = True, stream=None,
                stats: dict | None = None) -> list[dict]:
    """Return the result of every config (in order), computing only those not in the cache.

    Parameters
    ----------
    configs : sequence of RunConfig
        The runs (duplicates are computed once).
    cache_dir : path
        The cache directory.
    jobs : int, optional
        Local worker processes (default :func:`default_jobs`; 1 = this process).
    dask : str, optional
        Address of a Dask scheduler (then ``jobs`` is ignored).
    budget : int, optional
        Compute at most this many runs, then raise :class:`Incomplete` (for tests and for
        splitting a long study into sessions).
    progress : bool
        Show the progress bar on ``stream`` (default stderr).
    stats : dict, optional
        Counters ``cached`` and ``computed`` are added to it.
    """
    configs = list(configs)
    if not configs:
        raise StudyError('empty sweep: no run to do')
    cache = Cache(cache_dir)
    by_key: dict[str, RunConfig] = {}
    for cfg in configs:
        by_key.setdefault(cfg.key(), cfg)
    results: dict[str, dict] = {}
    for key, cfg in by_key.items():
        hit = cache.get(key, cfg.as_dict())
        if hit is not None:
            results[key] = hit
    missing = sorted((k for k in by_key if k not in results), key=lambda k: -cost(by_key[k]))
    todo = missing if budget is None else missing[:max(0, int(budget))]
    bar = Progress(sum(cost(by_key[k]) for k in todo), len(by_key), len(results), stream,
                   enabled=progress)

    stats = {} if stats is None else stats
    stats['cached'] = stats.get('cached', 0) + len(results)

    def done(result):
        stats['computed'] = stats.get('computed', 0) + 1
        if 'error' not in result:
            cache.put(result)
        results[result['key']] = result
        bar.advance(cost(by_key[result['key']]))

    if todo:
        if dask is not None:
            _run_dask(dask, [by_key[k] for k in todo], done)
        elif (jobs or default_jobs()) <= 1 or len(todo) == 1:
            for key in todo:
                done(safe_execute(by_key[key]))
        else:
            _run_local([by_key[k] for k in todo], int(jobs or default_jobs()), done)
    if len(results) < len(by_key):
        raise Incomplete(len(results), len(by_key))
    return [results[cfg.key()] for cfg in configs]


def _worker_init() -> None:
    """Leave Ctrl-C and SIGTERM to the parent, which stops the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _run_local(todo, jobs, done) -> None:
    ctx = multiprocessing.get_context('fork' if sys.platform.startswith('linux') else 'spawn')
    pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=ctx,
                                  initializer=_worker_init)
    try:
        futures = [pool.submit(safe_execute, cfg) for cfg in todo]
        for fut in cf.as_completed(futures):
            done(fut.result())
    except cf.process.BrokenProcessPool:
        raise StudyError('a worker process died; the finished runs are cached: rerun the same '
                         'command to resume') from None
    except BaseException:           # Ctrl-C, SIGTERM: do not wait for the running runs
        for proc in list(getattr(pool, '_processes', {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_dask(address, todo, done) -> None:
    from distributed import as_completed

    client = dask_client(address)
    try:
        futures = [client.submit(safe_execute, cfg, pure=False) for cfg in todo]
        with client.as_current():
            for _, result in as_completed(futures, with_results=True):
                done(result)
    finally:
        client.close()
