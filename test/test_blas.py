"""One BLAS thread per process (:mod:`adaptive_control.blas`).

The Panda's closed loop with one OpenBLAS thread and with two differs by about 5e-8 N m
after 0.2 s, so a process that imported numpy first (with as many threads as cores) would
not equal the nodes (which import the package first) or another process that ran a Dask
cluster before (``OMP_NUM_THREADS=1``). Importing the package sets one thread either way.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from adaptive_control import blas

RUN = '''
import sys
{first}
import numpy as np
from adaptive_control.config.nodes import node_params
from adaptive_control.config.robot import load_model
from adaptive_control.simulate import simulate
p_ctrl = node_params({{'robot': 'panda'}}, 'adaptive_controller')
p_plant = node_params({{'robot': 'panda'}}, 'sim_plant')
run = simulate(p_ctrl['law'], p_ctrl, 0.2, 1000.0, robot=load_model(p_plant), plant='mujoco',
               saturate=bool(p_plant['saturate']), plant_params=p_plant)
np.save(sys.argv[1], run.tau)
'''


def _tau(tmp_path, name, first='', **env):
    out = tmp_path / f'{name}.npy'
    clean = {k: v for k, v in os.environ.items() if k not in (blas.ENV, 'OMP_NUM_THREADS')}
    subprocess.run([sys.executable, '-c', RUN.format(first=first), str(out)],
                   env={**clean, **env}, check=True, timeout=300)
    return np.load(out)


def test_a_process_that_imported_numpy_first_runs_with_one_thread(tmp_path):
    one = _tau(tmp_path, 'one', **{blas.ENV: '1'})
    numpy_first = _tau(tmp_path, 'numpy_first', first='import numpy, scipy.linalg')
    np.testing.assert_array_equal(numpy_first, one)


def test_the_users_choice_is_kept():
    code = ('import os, adaptive_control.blas as b; '
            f'print(os.environ["{blas.ENV}"], b.single_threaded())')
    env = {**os.environ, blas.ENV: '3'}
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, check=True, timeout=60).stdout.split()
    assert out == ['3', '[]']


GET = """
import numpy, scipy.linalg, ctypes
import adaptive_control.blas as b
for path in b.loaded_openblas():
    lib = ctypes.CDLL(path)
    get = next(getattr(lib, n) for n in ('scipy_openblas_get_num_threads64_',
               'scipy_openblas_get_num_threads', 'openblas_get_num_threads64_',
               'openblas_get_num_threads') if hasattr(lib, n))
    print(get())
"""


def test_every_loaded_openblas_runs_one_thread():
    """Every OpenBLAS loaded before the package (numpy's and SciPy's) runs one thread."""
    env = {k: v for k, v in os.environ.items() if k not in (blas.ENV, 'OMP_NUM_THREADS')}
    out = subprocess.run([sys.executable, '-c', GET], env=env, capture_output=True,
                         text=True, check=True, timeout=60).stdout.split()
    assert out and set(out) == {'1'}, out
