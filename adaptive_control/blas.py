"""One BLAS thread per process, so that a run's numbers do not depend on the machine's cores.

numpy's and SciPy's OpenBLAS split a matrix product over as many threads as there are cores,
and the split changes the rounding: on the Panda (p = 57) the same closed-loop run with one
thread and with two differs by 5e-8 N m after 0.2 s (the saturated loop grows any difference).
A lock-step run through ROS equals the offline run bit for bit only if both processes use the
same count, whatever else ran before: a Dask ``LocalCluster`` sets ``OMP_NUM_THREADS=1`` and
``OPENBLAS_NUM_THREADS=1`` in its process's environment, so the nodes that process starts
afterwards run one thread while its own OpenBLAS, loaded before, keeps one per core. The
law's and the plants' matrices are small (at most p x p, once per sample), where threads only
cost: worker threads that wake and spin beside a 1 kHz loop on a machine the plant shares.

:func:`single_threaded` runs when :mod:`adaptive_control` is imported. It sets
``OPENBLAS_NUM_THREADS=1`` (read by an OpenBLAS loaded later, and inherited by the nodes and
the study workers this process starts) and sets one thread in every OpenBLAS already loaded.
An ``OPENBLAS_NUM_THREADS`` that is already set is the user's choice: then nothing changes.
"""
from __future__ import annotations

import ctypes
import os

#: the environment variable OpenBLAS reads at start-up
ENV = 'OPENBLAS_NUM_THREADS'

#: the thread-count setters of the OpenBLAS builds numpy and SciPy ship, and of plain ones
_SETTERS = ('scipy_openblas_set_num_threads64_', 'scipy_openblas_set_num_threads',
            'openblas_set_num_threads64_', 'openblas_set_num_threads')


def loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries loaded in this process (Linux; elsewhere ``[]``)."""
    try:
        with open('/proc/self/maps') as f:
            lines = f.read().splitlines()
    except OSError:
        return []
    paths = {line.split()[-1] for line in lines if 'openblas' in line.lower()}
    return sorted(p for p in paths if p.startswith('/'))


def single_threaded() -> list[str]:
    """Use one BLAS thread (see the module docstring); return the libraries it set."""
    if ENV in os.environ:
        return []
    os.environ[ENV] = '1'
    done = []
    for path in loaded_openblas():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(lib, name, None)
            if setter is not None:
                setter.argtypes, setter.restype = [ctypes.c_int], None
                setter(1)
                done.append(path)
                break
    return done
