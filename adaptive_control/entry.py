"""The executables' entry points: a stop request while Python imports the node is a clean stop.

A node's start-up begins with seconds of imports on a loaded machine (numpy, SciPy, Pinocchio,
MuJoCo, rclpy) before its own signal handlers are installed
(:func:`adaptive_control.nodes.common.run_node_with_loop`). A SIGINT in that time raises
``KeyboardInterrupt`` inside whatever module is loading, and some turn it into another error
(numpy's ``ImportError`` "importing the numpy C-extensions failed"), which would end the
process with a traceback and exit code 1. Each entry point here imports its node's module
and, when that import was interrupted, exits 0 without a traceback; this module itself
imports nothing heavy.
"""
from __future__ import annotations

import importlib
import signal
import sys

#: set by the first SIGINT after :func:`run` began (see :func:`requested`)
_requested = []


def interrupted(exc: BaseException | None) -> bool:
    """Return whether ``exc`` is, or was caused by, a ``KeyboardInterrupt``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def requested() -> bool:
    """Return whether a SIGINT came since :func:`run` began.

    Also when the ``KeyboardInterrupt`` it raised was swallowed on the way: a library that
    turns it into an ``ImportError`` and a caller that takes that for an optional dependency
    that is absent would otherwise lose the stop request, and the node would run on.
    """
    return bool(_requested)


def _interrupt(signum, _frame):
    """SIGINT until the node installs its own handlers: remember it, then interrupt."""
    _requested.append(signum)
    raise KeyboardInterrupt


def run(module: str, function: str = 'main'):
    """Import ``module`` and return ``module.function()``; exit 0 if a stop interrupted it.

    A SIGINT before the node's own handlers are installed stops the process with exit code 0,
    also when the interrupt was swallowed by an import (:func:`requested`).
    """
    signal.signal(signal.SIGINT, _interrupt)
    try:
        main = getattr(importlib.import_module(module), function)
    except BaseException as exc:
        if requested() or interrupted(exc):
            sys.exit(0)
        raise
    if requested():
        sys.exit(0)
    try:
        return main()
    except KeyboardInterrupt:
        if requested():
            sys.exit(0)
        raise


def controller():
    """Run the ``controller`` executable (:mod:`adaptive_control.nodes.controller`)."""
    return run('adaptive_control.nodes.controller')


def sim_plant():
    """Run the ``sim_plant`` executable (:mod:`sim_plant.node`)."""
    return run('sim_plant.node')


def composed():
    """Run the ``composed`` executable (:mod:`adaptive_control.nodes.composed`)."""
    return run('adaptive_control.nodes.composed')


def recorder():
    """Run the ``recorder`` executable (:mod:`adaptive_control.nodes.recorder`)."""
    return run('adaptive_control.nodes.recorder')


def replay():
    """Run the ``replay`` executable (:mod:`adaptive_control.nodes.replay`)."""
    return run('adaptive_control.nodes.replay')


def foxglove_bridge():
    """Run the ``foxglove_bridge`` executable (:mod:`adaptive_control.nodes.foxglove_bridge`)."""
    return run('adaptive_control.nodes.foxglove_bridge')
