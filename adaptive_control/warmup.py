"""Compile every numba kernel into its on-disk cache (``run.sh`` calls :func:`warm_up`).

This sits above the kernels' modules (the two-link plant's integrator, the Pinocchio plant's
implicit friction step, the two-link Arteaga-Tang kernel, the generic Arteaga-Tang step) so
that :mod:`adaptive_control.jit`, which they all use, imports none of them.
"""
from __future__ import annotations

from . import jit
from .laws import arteaga_tang_compiled, arteaga_tang_two_link
from .plants import rigid
from .plants.two_link import integrator


def warm_up() -> str:
    """Compile every kernel (or load it from the disk cache) and return :func:`jit.backend`.

    ``run.sh`` calls this after installing the package, so that the first node process does
    not spend seconds compiling.
    """
    if jit.enabled():
        integrator()
        rigid.kernels()
        arteaga_tang_two_link.compiled_class()
        arteaga_tang_compiled.compiled_class()
    return jit.backend()
