"""Optional numba compilation of the 1 kHz kernels (the plant's integrator, the Arteaga-Tang step).

The kernels are plain scalar Python that numba compiles to machine code. numba is optional:
without it every kernel runs as Python (or the law's numpy form runs), with bit-identical
results, because the compiled code does the same IEEE operations in the same order (numba
compiles without fast-math, so no reassociation and no fused multiply-add), calls the same libm
and, for LAPACK, the very routines ``scipy.linalg.lapack`` wraps (through the function pointers
``scipy.linalg.cython_lapack`` exports). ``test/test_jit.py`` checks the identity.

Switch: the environment variable ``ADAPTIVE_CONTROL_JIT``

- unset or ``auto``: compile when numba is importable (the default);
- ``1``: compile; a warning when numba is missing, then the Python code;
- ``0``: never compile.

The decision is taken once per process (:func:`enabled`). Compiled kernels are cached on disk
(numba's ``cache=True``: next to the installed module, or under ``NUMBA_CACHE_DIR``), so only
the first process after an install pays the compile (a few seconds); later ones load the cache.
"""
from __future__ import annotations

import ctypes
import os
import warnings
from typing import Callable

from .entry import interrupted

#: environment variable that selects the compiled kernels (``auto`` | ``1`` | ``0``)
JIT_ENV = 'ADAPTIVE_CONTROL_JIT'

_state: dict = {}


def _numba():
    """Return the numba module if it should be used (decided once per process), else ``None``."""
    if 'numba' not in _state:
        choice = os.environ.get(JIT_ENV, 'auto').strip().lower() or 'auto'
        if choice not in ('auto', '0', '1'):
            warnings.warn(f'{JIT_ENV}={choice!r} is not one of auto, 1, 0: taken as auto',
                          RuntimeWarning, stacklevel=3)
            choice = 'auto'
        module = None
        if choice != '0':
            try:
                import numba as module
            except ImportError as exc:
                if interrupted(exc):    # a stop request (SIGINT) during the import, not absence
                    raise
                if choice == '1':
                    warnings.warn(f'{JIT_ENV}=1 but numba is not installed: the Python code '
                                  'runs (same results, slower)', RuntimeWarning, stacklevel=3)
        _state['numba'] = module
    return _state['numba']


def enabled() -> bool:
    """Whether the kernels are compiled in this process."""
    return _numba() is not None


def backend() -> str:
    """``'numba <version>'`` or ``'python'``: which code runs the kernels (for reports)."""
    nb = _numba()
    return f'numba {nb.__version__}' if nb is not None else 'python'


def compile_kernel(fn):
    """``fn`` compiled by numba (``nopython``, cached, no GIL), or ``None`` when disabled."""
    return njit(fn) if enabled() else None


# --- for kernel modules that exist only compiled (imported only when :func:`enabled`) -----------

def njit(fn):
    """Compile ``fn`` with numba (``nopython``, cached on disk, no GIL); a decorator."""
    import numba
    return numba.njit(cache=True, nogil=True)(fn)


def _capsule_address(name: str, library: str = 'lapack') -> int:
    """Address of routine ``name`` in ``scipy.linalg.cython_<library>`` (lapack or blas)."""
    from scipy.linalg import cython_blas, cython_lapack

    module = cython_lapack if library == 'lapack' else cython_blas
    capsule = module.__pyx_capi__[name]
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype = ctypes.c_char_p
    get_name.argtypes = [ctypes.py_object]
    get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
    get_pointer.restype = ctypes.c_void_p
    get_pointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    return get_pointer(capsule, get_name(capsule))


def lapack_symbol(name: str, n_args: int):
    """LAPACK routine ``name`` of scipy as an external function compiled code can call.

    The routine is the one behind ``scipy.linalg.lapack.<name>`` (the function pointer that
    ``scipy.linalg.cython_lapack`` exports), registered under a symbol name so that the
    compiled caller can be cached on disk. Every argument is a pointer (the Fortran
    convention: characters as ``char *``, integers as ``int *``): pass ``pointer(array, i)``.
    """
    return _external(name, n_args, 'lapack')


def blas_symbol(name: str, n_args: int):
    """BLAS routine ``name`` of scipy (``scipy.linalg.cython_blas``), as :func:`lapack_symbol`.

    The routine behind ``scipy.linalg.blas.<name>``; every argument a pointer.
    """
    return _external(name, n_args, 'blas')


def _external(name: str, n_args: int, library: str):
    import llvmlite.binding as llvm
    from numba import types

    symbol = f'adaptive_control_{library}_{name}'
    llvm.add_symbol(symbol, _capsule_address(name, library))
    return types.ExternalFunction(symbol, types.void(*([types.voidptr] * n_args)))


def _make_pointer():
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def pointer(typingctx, array, index):
        """``void *`` to element ``index`` of a contiguous ``array`` (compiled code only)."""
        if not isinstance(array, types.Array) or not isinstance(index, types.Integer):
            return None

        def codegen(context, builder, signature, args):
            ary = context.make_array(signature.args[0])(context, builder, args[0])
            ptr = cgutils.gep(builder, ary.data, args[1])
            return builder.bitcast(ptr, cgutils.voidptr_t)

        return types.voidptr(array, index), codegen

    return pointer


def _make_call_address():
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def call_address(typingctx, address, args):
        """Call the C function ``void f(void *, ...)`` at ``address`` with the tuple ``args``.

        ``address`` an integer (e.g. an element of an int64 array), ``args`` a tuple of
        ``void *`` (:func:`pointer`). The address is data, not a constant of the compiled
        code, so a kernel that calls it can be cached on disk and called with another
        library's functions. Compiled code only; nothing is checked: the function must have
        exactly that many pointer arguments and no result.
        """
        if not isinstance(address, types.Integer) or not isinstance(args, types.BaseTuple):
            return None
        if not all(a == types.voidptr for a in args):
            return None
        count = len(args)

        def codegen(context, builder, signature, llargs):
            fnty = ir.FunctionType(ir.VoidType(), [cgutils.voidptr_t] * count)
            fn = builder.inttoptr(llargs[0], fnty.as_pointer())
            builder.call(fn, [builder.extract_value(llargs[1], i) for i in range(count)])
            return context.get_dummy_value()

        return types.none(address, args), codegen

    return call_address


_BUILDERS = {'pointer': _make_pointer, 'call_address': _make_call_address}


def __getattr__(name):
    # ``pointer`` and ``call_address`` are built on first use, so that importing this module
    # never imports numba
    if name in _BUILDERS:
        if name not in _state:
            _state[name] = _BUILDERS[name]()
        return _state[name]
    raise AttributeError(name)


def compiled_once(cache: dict, compile_now: Callable[[], None], cls, what: str,
                  fallback: str):
    """Return ``cls`` once ``compile_now()`` has run in this process, else ``None``.

    The first call compiles (or loads numba's disk cache); ``None`` without compilation
    (:func:`enabled` false), or after a failure, which warns once that ``what`` is unavailable
    and ``fallback`` is used (same results, slower). ``cache`` keeps the outcome.
    """
    if not enabled():
        return None
    if 'class' not in cache:
        try:
            compile_now()
            cache['class'] = cls
        except Exception as exc:  # numba present but unusable: keep the other form
            warnings.warn(f'{what} is unavailable ({exc}); using {fallback} (same results, '
                          'slower)', RuntimeWarning, stacklevel=3)
            cache['class'] = None
    return cache['class']
