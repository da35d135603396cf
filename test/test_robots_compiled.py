"""Compiled regressors (robots/compiled.py) against UrdfModel's Pinocchio path.

The shipped Panda uses the cache ``run.sh`` fills at set-up; the small arm of these tests is
built in a cache directory of the test session (``NUMBA_CACHE_DIR``), so the cache, the
fallback and the damage tests never touch the shared one.
"""
from __future__ import annotations

import copy
import ctypes
import logging
import pickle
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest

from adaptive_control import jit
from adaptive_control.robots import build_regressors, compiled, load
from adaptive_control.robots.urdf import UrdfModel
from test_robots_urdf import Reparameterised, arm_urdf

pytest.importorskip('casadi')

#: a revolute joint, a prismatic one along an axis off the frame's axes, a continuous one
SMALL = arm_urdf(types=('revolute', 'prismatic', 'continuous'),
                 axes=('0 0 1', '0.6 0 0.8', '1 0 0'), seed=5, name='small_arm')
LOGGER = 'adaptive_control.robots.compiled'
REL = 1e-9


def states(model, count=200, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-2.5, 2.0, model.n), rng.uniform(-3, 3, model.n),
               rng.uniform(-3, 3, model.n), rng.uniform(-10, 10, model.n))


def max_rel_error(model, ref, count=200):
    """Largest ``max|Y - Y_ref| / max|Y_ref|`` of ``Y_a``, ``Y_1``, ``Y_2`` over the states."""
    worst = 0.0
    for q, v, w, a in states(model, count):
        for got, want in ((model.Y_a(q, v, w, a), ref.Y_a(q, v, w, a)),
                          (model.Y_1(q, v), ref.Y_1(q, v)),
                          (model.Y_2(q, v), ref.Y_2(q, v))):
            assert got.shape == want.shape
            worst = max(worst, float(np.abs(got - want).max() / np.abs(want).max()))
    return worst


def build_lines(caplog):
    return [r.getMessage() for r in caplog.records
            if r.name == LOGGER and r.getMessage().startswith('compiling regressors for')]


@pytest.fixture(scope='module')
def small_cache(tmp_path_factory):
    """Return a cache directory holding the small arm's library (built once per module)."""
    root = tmp_path_factory.mktemp('numba_cache')
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv('NUMBA_CACHE_DIR', str(root))
        mp.setattr(compiled, '_LOADED', {})
        model = UrdfModel.from_string(SMALL, regressors='compiled')
        assert model.regressors == 'compiled'
        return root, model.compiled.key


@pytest.fixture
def cache(small_cache, tmp_path, monkeypatch):
    """Return a fresh cache directory of this test with a copy of the small arm's library."""
    src, key = small_cache
    dst = tmp_path / 'numba_cache'
    shutil.copytree(src, dst)
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(dst))
    monkeypatch.setattr(compiled, '_LOADED', {})
    return compiled.cache_dir(), key


# --- the same matrices -------------------------------------------------------------------------

def test_panda_equals_the_pinocchio_path_at_200_states():
    model = load('panda', regressors='compiled')
    assert model.regressors == 'compiled'
    assert (model.n, model.p) == (7, 57)
    ref = load('panda', regressors='pinocchio', y2='exact')
    assert ref.regressors == 'pinocchio'
    assert max_rel_error(model, ref) <= REL


def test_the_shipped_panda_is_compiled_by_default():
    assert load('panda').regressors == 'compiled'


@pytest.mark.slow
@pytest.mark.parametrize('options', [{}, {'friction': False}, {'split_gravity': True},
                                     {'v_c': 0.0, 'gravity': (1.0, -2.0, -9.0)}],
                         ids=['default', 'no friction', 'split gravity', 'sign, gravity'])
def test_small_arm_equals_the_pinocchio_path_at_200_states(options, cache):
    model = UrdfModel.from_string(SMALL, regressors='compiled', **options)
    assert model.regressors == 'compiled'
    ref = UrdfModel.from_string(SMALL, regressors='pinocchio', y2='exact', **options)
    assert max_rel_error(model, ref) <= REL


def test_an_aligned_model_keeps_the_compiled_regressors(cache):
    model = UrdfModel.from_string(SMALL, regressors='compiled')
    ref = UrdfModel.from_string(SMALL, regressors='pinocchio', y2='exact')
    rng = np.random.default_rng(2)
    S = np.eye(model.p) + 0.3 * rng.standard_normal((model.p, model.p))  # noqa: N806
    target = Reparameterised(ref, S)
    aligned = model.aligned_to(target)
    assert aligned.regressors == 'compiled' and aligned.compiled is not model.compiled
    assert max_rel_error(aligned, target, count=20) <= 1e-8
    # compiled code may call the C functions in place of the model's methods only where they
    # alone give them: not for the aligned model (T^-1 applied after the call)
    assert model.regressor_functions is model.compiled
    assert aligned.regressor_functions is None


def test_a_subclass_with_its_own_regressor_has_no_regressor_functions(cache):
    """Compiled code must not call the C functions in place of an overridden method.

    (An override that changes the numbers already loses the compiled regressors: the load's
    self-check compares them with the model's methods. This one only counts its calls.)
    """
    class Counted(UrdfModel):
        calls = 0

        def Y_1(self, q, q_dot):  # noqa: N802 (the paper's Y_1)
            Counted.calls += 1
            return super().Y_1(q, q_dot)

    model = Counted.from_string(SMALL, regressors='compiled')
    assert model.compiled is not None and model.regressor_functions is None
    assert UrdfModel.from_string(SMALL, regressors='compiled').regressor_functions is not None


def test_results_are_fresh_arrays_and_copies_have_their_own_buffers(cache):
    model = UrdfModel.from_string(SMALL)          # auto: cached here
    assert model.regressors == 'compiled'
    twin = copy.copy(model)
    assert twin.compiled is not model.compiled and twin.compiled._ptr != model.compiled._ptr
    q, v, w, a = next(states(model))
    first = model.Y_a(q, v, w, a)
    kept = first.copy()
    twin.Y_a(q + 1.0, v, w, a)
    model.Y_a(q - 1.0, v, w, a)
    np.testing.assert_array_equal(first, kept)
    np.testing.assert_array_equal(model.Y_a(q, v, w, a), kept)
    again = pickle.loads(pickle.dumps(model))
    assert again.regressors == 'compiled'
    np.testing.assert_array_equal(again.Y_2(q, v), model.Y_2(q, v))


@pytest.mark.skipif(not jit.enabled(), reason='numba is not installed or disabled')
def test_numba_calls_the_raw_function_pointers(cache):
    import numba

    model = UrdfModel.from_string(SMALL)
    y_a = model.compiled.ctypes_functions['Y_a']
    pointer = jit.pointer

    @numba.njit
    def kernel(q, v, w, a, out):
        y_a(pointer(q, 0), pointer(v, 0), pointer(w, 0), pointer(a, 0), pointer(out, 0))

    q, v, w, a = next(states(model))
    out = np.zeros((model.n, model.p))
    kernel(q, v, w, a, out)
    np.testing.assert_array_equal(out, model.Y_a(q, v, w, a))
    assert model.compiled.addresses['Y_a'] == ctypes.cast(y_a, ctypes.c_void_p).value


# --- the cache -----------------------------------------------------------------------------------

def test_a_second_construction_loads_the_cache(cache, caplog):
    root, key = cache
    so = root / f'{key}.so'
    stamp = so.stat().st_mtime_ns
    caplog.set_level(logging.INFO, logger=LOGGER)
    model = UrdfModel.from_string(SMALL, regressors='compiled')
    assert model.regressors == 'compiled' and model.compiled.key == key
    assert model.compiled.build is None
    assert build_lines(caplog) == []
    assert so.stat().st_mtime_ns == stamp


def test_auto_does_not_build_for_a_new_urdf(cache, caplog):
    caplog.set_level(logging.INFO, logger=LOGGER)
    other = arm_urdf(types=('revolute', 'revolute'), axes=('0 0 1', '0 1 0'), seed=9)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        model = UrdfModel.from_string(other)
    assert model.regressors == 'pinocchio' and model.compiled is None
    assert build_lines(caplog) == []
    assert list(cache[0].glob('*.so')) == [cache[0] / f'{cache[1]}.so']


@pytest.mark.slow
@pytest.mark.parametrize('damage', ['truncated', 'corrupted'])
def test_a_damaged_library_is_rebuilt(damage, cache, caplog):
    root, key = cache
    so = root / f'{key}.so'
    data = bytearray(so.read_bytes())
    if damage == 'truncated':
        data = data[:len(data) // 3]
    else:
        mid = len(data) // 2
        data[mid:mid + 64] = bytes(b ^ 0xFF for b in data[mid:mid + 64])
    so.write_bytes(bytes(data))
    caplog.set_level(logging.INFO, logger=LOGGER)
    model = UrdfModel.from_string(SMALL, regressors='compiled')
    assert model.regressors == 'compiled' and model.compiled.build is not None
    lines = build_lines(caplog)
    assert len(lines) == 1 and 'small_arm' in lines[0], lines
    assert compiled._sha256_file(so) == (root / f'{key}.sha256').read_text().strip()
    ref = UrdfModel.from_string(SMALL, regressors='pinocchio', y2='exact')
    assert max_rel_error(model, ref, count=10) <= REL


@pytest.mark.parametrize('cc', ['/bin/false', '/nonexistent/cc'])
def test_without_a_compiler_the_pinocchio_path_runs_and_says_so_once(cc, tmp_path,
                                                                     monkeypatch, caplog):
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path))
    monkeypatch.setattr(compiled, '_LOADED', {})
    monkeypatch.setenv('CC', cc)
    caplog.set_level(logging.INFO, logger=LOGGER)
    with pytest.warns(RuntimeWarning) as record:
        model = UrdfModel.from_string(SMALL, regressors='compiled')
    ours = [r for r in record if 'compiled regressors' in str(r.message)]
    assert len(ours) == 1
    message = str(ours[0].message)
    assert cc in message and 'Pinocchio path' in message and '\n' not in message
    assert model.regressors == 'pinocchio' and model.compiled is None
    ref = UrdfModel.from_string(SMALL, regressors='pinocchio')
    for q, v, w, a in states(model, 5):
        np.testing.assert_array_equal(model.Y_a(q, v, w, a), ref.Y_a(q, v, w, a))
        np.testing.assert_array_equal(model.Y_2(q, v), ref.Y_2(q, v))
    assert not list(tmp_path.rglob('*.so'))
    assert not [p for p in tmp_path.rglob('*') if p.is_dir() and p.name.startswith('.')]


def test_a_bad_regressors_option_is_refused(monkeypatch):
    with pytest.raises(ValueError, match=r"option regressors must be one of auto, compiled, "
                                         r"pinocchio .*got 'fast'"):
        UrdfModel.from_string(SMALL, regressors='fast')
    monkeypatch.setenv('ADAPTIVE_CONTROL_REGRESSORS', 'quick')
    with pytest.raises(ValueError, match=r"ADAPTIVE_CONTROL_REGRESSORS.*got 'quick'"):
        UrdfModel.from_string(SMALL)


@pytest.mark.slow
def test_two_processes_building_at_once_build_once(tmp_path):
    urdf = tmp_path / 'arm.urdf'
    urdf.write_text(arm_urdf(types=('revolute', 'revolute'), axes=('0 0 1', '0 1 0'), seed=4,
                             name='twice'))
    env = {**__import__('os').environ, 'NUMBA_CACHE_DIR': str(tmp_path / 'cache')}
    code = ('import sys; from adaptive_control.robots.urdf import UrdfModel; '
            'm = UrdfModel.from_file(sys.argv[1], regressors="compiled"); print(m.regressors)')
    procs = [subprocess.Popen([sys.executable, '-c', code, str(urdf)], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    outs = [p.communicate(timeout=240) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert [out.strip() for out, _ in outs] == ['compiled', 'compiled'], outs
    lines = [line for _, err in outs for line in err.splitlines()
             if 'compiling regressors for twice' in line]
    assert len(lines) == 1, outs
    left = sorted(p.name for p in (tmp_path / 'cache').rglob('*') if p.is_file())
    assert len(left) == 3 and [n.rsplit('.', 1)[1] for n in left] == ['lock', 'sha256', 'so']


def test_the_command_builds_or_finds_a_urdf_and_refuses_a_missing_one(cache, tmp_path, capsys):
    root, key = cache
    path = tmp_path / 'small.urdf'
    path.write_text(SMALL)
    assert build_regressors.main([str(path)]) == 0
    assert capsys.readouterr().out == f'{path}: compiled ({root / key}.so)\n'
    assert build_regressors.main([str(tmp_path / 'missing.urdf')]) == 2
    assert 'no such URDF file' in capsys.readouterr().err


def test_without_casadi_compiled_warns_once_and_auto_is_silent(cache, monkeypatch):
    monkeypatch.setattr(compiled, '_casadi_version', lambda: None)
    with pytest.warns(RuntimeWarning, match=r'casadi is not installed.*Pinocchio path'):
        model = UrdfModel.from_string(SMALL, regressors='compiled')
    assert model.regressors == 'pinocchio'
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert UrdfModel.from_string(SMALL).regressors == 'pinocchio'
