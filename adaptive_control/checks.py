"""Checks of single values handed to a constructor: a finite number, a finite vector (ROS-free).

For values that come in outside a parameter table (a model's own arguments, a filter pole, a
template's ``bandwidth.*``); a node parameter is checked by its table
(:mod:`adaptive_control.config.schema`). Each raises one ``ValueError`` naming the value as
``parameter '<name>'``. Imports nothing of the package: the lowest modules (``robots/``) use it.
"""
from __future__ import annotations

import math
from typing import Any, Mapping


def require(p: Mapping[str, Any], name: str) -> Any:
    """``p[name]``, or a ValueError naming the missing parameter."""
    try:
        return p[name]
    except KeyError:
        raise ValueError(f'parameter {name!r}: missing') from None


def as_vector(name: str, value: Any, length: int | None = None, *, positive: bool = False,
              nonnegative: bool = False) -> list[float]:
    """Check ``value`` is a finite real vector (of ``length``); raise ValueError naming it."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]
    try:
        vec = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ValueError(f'parameter {name!r}: expected a list of numbers, got {value!r}') from None
    if any(isinstance(v, bool) for v in value):
        raise ValueError(f'parameter {name!r}: expected numbers, got a boolean')
    if length is not None and len(vec) != length:
        raise ValueError(f'parameter {name!r}: expected {length} values, got {len(vec)}')
    for v in vec:
        _check_sign(name, v, positive, nonnegative)
    return vec


def _check_sign(name: str, v: float, positive: bool, nonnegative: bool) -> None:
    if not math.isfinite(v):
        raise ValueError(f'parameter {name!r}: value {v} is not finite')
    if positive and v <= 0.0:
        raise ValueError(f'parameter {name!r}: must be > 0, got {v}')
    if nonnegative and v < 0.0:
        raise ValueError(f'parameter {name!r}: must be >= 0, got {v}')


def as_scalar(name: str, value: Any, *, positive: bool = False, nonnegative: bool = False,
              greater_than: float | None = None) -> float:
    """Check ``value`` is a finite real number; raise ValueError naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'parameter {name!r}: expected a number, got {value!r}')
    v = float(value)
    _check_sign(name, v, positive, nonnegative)
    if greater_than is not None and v <= greater_than:
        raise ValueError(f'parameter {name!r}: must be > {greater_than}, got {v}')
    return v


__all__ = ['as_scalar', 'as_vector', 'require']
