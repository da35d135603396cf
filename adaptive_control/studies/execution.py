"""Run many :class:`~.engine.RunConfig` at once: cache, local processes or Dask, progress.

:func:`run_configs` looks every configuration up in the cache (:class:`~.cache.Cache`),
computes only the missing ones, and stores each result as soon as it arrives, so an
interrupted study (Ctrl-C, a killed worker, a run budget) resumes where it stopped. Backends:

- ``jobs == 1``: in this process;
- ``jobs > 1`` (default: the number of cores): a pool of local processes (``fork``);
- ``dask='ADDRESS'``: the scheduler of a ``dask.distributed`` cluster; the workers need this
  package installed; results come back to this process, which writes the cache. An address
  that does not answer within :data:`DASK_TIMEOUT_S` is one :class:`StudyError`.

Runs are submitted longest first (cost ~ ``duration * rate``) to balance the workers. Progress
goes to stderr: on a terminal one line redrawn in place (runs done of all, cached, elapsed
time); otherwise one line per finished run (its label and verdict), so a log shows every run
as it ends. No time estimate is given: run times differ by orders of magnitude (a diverging run
stops at its divergence), so any estimate from the runs done so far is wrong.
A run that raises is reported in its result (``error``) and not cached.
"""
from __future__ import annotations

import asyncio
import concurrent.futures as cf
import multiprocessing
import os
import re
import signal
import socket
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
    """Progress of a set of runs on a text stream (plain text, no dependency).

    On a terminal: one line redrawn in place (at most every 0.2 s), ``[####....] k/N runs
    (c cached) mm:ss elapsed``. Otherwise (a log, a pipe): a first line with the counts, then one
    line per finished run, ``[k/N] label: verdict (wall s)``.
    """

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
        if self.enabled and not self.tty:
            self._write(f'{n_total} runs: {n_cached} cached, {n_total - n_cached} to compute')
        else:
            self.show(force=True)

    def advance(self, c: float, text: str | None = None) -> None:
        """Count one finished run of cost ``c``; ``text`` describes it (its line in a log)."""
        self.n_done += 1
        self.done_cost += c
        if self.enabled and not self.tty:
            width = len(str(self.n_total))
            self._write(f'[{self.n_done:{width}d}/{self.n_total}] {text or "run done"}; '
                        f'{_clock(time.monotonic() - self.t0)} elapsed')
        else:
            self.show(force=self.n_done == self.n_total)

    def _write(self, line: str) -> None:
        self.stream.write(line + '\n')
        self.stream.flush()

    def show(self, force: bool = False) -> None:
        """Redraw the terminal line (at most every 0.2 s unless ``force``)."""
        if not self.enabled or not self.tty:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        frac = self.n_done / self.n_total if self.n_total else 1.0
        width = 30
        bar = '#' * int(round(width * frac)) + '.' * (width - int(round(width * frac)))
        line = (f'[{bar}] {self.n_done}/{self.n_total} runs ({self.n_cached} cached) '
                f'{_clock(now - self.t0)} elapsed')
        self.stream.write('\r' + line)
        if self.n_done == self.n_total:
            self.stream.write('\n')
        self.stream.flush()


def _clock(s: float) -> str:
    s = int(round(s))
    return f'{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}' if s >= 3600 else \
        f'{s // 60:02d}:{s % 60:02d}'


def describe(result: dict) -> str:
    """Return ``label: verdict`` of a finished run (its progress line)."""
    from .engine import config_from_dict
    from .report import status

    try:
        label = config_from_dict(result['config']).label()
    except (KeyError, TypeError, ValueError):
        label = result.get('key', '?')
    if 'error' in result:
        return f"{label}: error: {result['error']}"
    wall = (result.get('meta') or {}).get('wall_s')
    return f'{label}: {status(result)}' + ('' if wall is None else f'; took {wall:.1f} s')


def default_jobs() -> int:
    """Return the number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:          # not on Linux
        return max(1, os.cpu_count() or 1)


#: Address forms ``--dask`` takes: ``[tcp|tls|ws|wss|ucx://]HOST:PORT`` (HOST a name, an IPv4
#: address or ``[IPv6]``).
_DASK_ADDRESS = re.compile(r'^(?:(?P<scheme>tcp|tls|ws|wss|ucx)://)?'
                           r'(?P<host>\[[0-9A-Fa-f:.]+\]'
                           r'|[A-Za-z0-9_](?:[A-Za-z0-9_.-]*[A-Za-z0-9_])?)'
                           r':(?P<port>[0-9]{1,5})$')


def check_dask_address(address: str) -> str:
    """Return ``address`` as ``scheme://host:port`` (tcp by default), or raise StudyError.

    Only the form is checked (no connection): ``foo``, a missing port or a port out of
    1..65535 are refused with the expected form in the message.
    """
    m = _DASK_ADDRESS.match(str(address).strip())
    if m is None or not 1 <= int(m['port']) <= 65535:
        raise StudyError(f'--dask: {address!r} is not a scheduler address; expected '
                         'tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786 (what `dask scheduler` '
                         'prints as "Scheduler at")')
    return f"{m['scheme'] or 'tcp'}://{m['host']}:{int(m['port'])}"


def _probe_scheduler(address: str, timeout: float) -> dict:
    """Return the scheduler's identity, or raise StudyError (one line; within ``timeout``)."""
    m = _DASK_ADDRESS.match(address)
    host, port = m['host'].strip('[]'), int(m['port'])
    if m['scheme'] != 'ucx':
        try:                    # a plain TCP connection first: a refusal is immediate
            socket.create_connection((host, port), timeout=timeout).close()
        except OSError as exc:
            reason = 'no answer' if isinstance(exc, TimeoutError) else (exc.strerror or exc)
            raise StudyError(f'dask scheduler {address} does not answer within {timeout:g} s '
                             f'({reason})') from None
    from distributed.comm import connect

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({'op': 'identity', 'reply': True})
            return await comm.read()
        finally:
            await comm.close()

    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            info = asyncio.run(asyncio.wait_for(identity(), timeout))
    except Exception as exc:       # (MemoryError too: a non-Dask peer's bytes as a frame size)
        detail = f'{type(exc).__name__}: {exc}'.rstrip(': ')
        raise StudyError(f'{address} accepts a connection but does not answer as a Dask '
                         f'scheduler within {timeout:g} s ({detail[:80]})') from None
    if not isinstance(info, dict) or info.get('type') != 'Scheduler':
        raise StudyError(f'{address} answers but is not a Dask scheduler')
    return info


def _worker_versions():
    """On a worker: the package version and engine version it runs (runs on the workers)."""
    import adaptive_control

    from .engine import ENGINE_VERSION

    return f'{adaptive_control.__version__} (engine {ENGINE_VERSION})'


def dask_client(address: str, timeout: float = DASK_TIMEOUT_S, stream=None):
    """Connect to the Dask scheduler at ``address``, or raise one :class:`StudyError`.

    The address form is checked first (:func:`check_dask_address`), then the scheduler is asked
    who it is (a bounded TCP connection and one message, so an unreachable address is one line
    within ``timeout``), then the client connects; every worker must run the same
    ``adaptive_control`` (package and engine version) as this process. A scheduler without
    workers is reported on ``stream`` (default stderr): runs wait until workers join.
    """
    try:
        from distributed import Client
    except ImportError as exc:
        raise StudyError('--dask needs the dask.distributed package (requirements.txt)') \
            from exc
    address = check_dask_address(address)
    info = _probe_scheduler(address, timeout)
    try:
        client = Client(address, timeout=f'{timeout}s', set_as_default=False)
    except Exception as exc:
        raise StudyError(f'dask scheduler {address} does not answer within {timeout:g} s '
                         f'({type(exc).__name__}: {exc})') from None
    try:
        mine = _worker_versions()
        theirs = client.run(_worker_versions) if info.get('n_workers') else {}
    except Exception as exc:
        client.close()
        raise StudyError(f'dask workers of {address} cannot run adaptive_control '
                         f'({type(exc).__name__}: {exc}); install the same version on every '
                         'worker') from None
    other = {w: v for w, v in theirs.items() if v != mine}
    if other:
        client.close()
        raise StudyError(f'dask workers run another adaptive_control than this one ({mine}): '
                         + ', '.join(f'{w}: {v}' for w, v in sorted(other.items()))
                         + '; install the same version on every worker')
    if not info.get('n_workers'):
        (sys.stderr if stream is None else stream).write(
            f'adaptive-control study: note: dask scheduler {address} has no worker yet; the '
            'runs wait until one joins (dask worker ' + address + ')\n')
    return client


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
        Address of a Dask scheduler (then ``jobs`` must be None: the workers' threads set how
        many runs go at once).
    budget : int, optional
        Compute at most this many runs, then raise :class:`Incomplete` (for tests and for
        splitting a long study into sessions).
    progress : bool
        Show the progress bar on ``stream`` (default stderr).
    stats : dict, optional
        Counters ``total`` (distinct runs), ``cached`` and ``computed`` are added to it (also
        when the call is interrupted).
    """
    configs = list(configs)
    if not configs:
        raise StudyError('empty sweep: no run to do')
    if dask is not None and jobs is not None:
        raise StudyError('--jobs is for local processes and cannot go with --dask: on a Dask '
                         'cluster each worker runs as many runs at once as it has threads '
                         '(dask worker --nthreads N)')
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
    stats['total'] = stats.get('total', 0) + len(by_key)

    def done(result):
        if result.get('key') not in by_key:      # another engine or config on a worker
            raise StudyError(f"a worker returned a run this study did not ask for (key "
                             f"{result.get('key')!r}): it runs another adaptive_control or "
                             'other config files; install the same version on every worker')
        if 'error' not in result:
            cache.put(result)
        stats['computed'] = stats.get('computed', 0) + 1      # (once stored: the count is safe)
        results[result['key']] = result
        bar.advance(cost(by_key[result['key']]), describe(result))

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
