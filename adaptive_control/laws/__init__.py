"""The three adaptive laws, one module each, behind one interface (:class:`AdaptiveLaw`).

- ``arteaga_tang`` -- Arteaga & Tang 2002, eq. (3), (6)-(12) (the paper's contribution);
- ``yao_tomizuka`` -- Yao & Tomizuka 1994, paper eq. (27)-(29);
- ``tomei`` -- Tomei 1999, paper eq. (30)-(31).

``make_law(name, params)`` builds a law from flat ROS-style parameters (as returned by
:func:`adaptive_control.params.merged_params`); it raises ``ValueError`` naming the parameter
when a value is invalid, which is also how the controller node validates parameter changes.
"""
from __future__ import annotations

import importlib

from .base import AdaptiveLaw, CommonGains, sliding_variable

LAW_NAMES = ('arteaga_tang', 'yao_tomizuka', 'tomei')
_CLASSES = {'arteaga_tang': 'ArteagaTang', 'yao_tomizuka': 'YaoTomizuka', 'tomei': 'Tomei'}


def law_class(name: str) -> type[AdaptiveLaw]:
    """The class implementing law ``name``: its compiled form when the module has one and
    the kernels are compiled in this process (:mod:`adaptive_control.jit`; same results)."""
    if name not in _CLASSES:
        raise ValueError(f"parameter 'law': unknown law {name!r}; choose one of "
                         + ', '.join(LAW_NAMES))
    module = importlib.import_module(f'{__name__}.{name}')
    compiled = getattr(module, 'compiled_class', None)
    fast = compiled() if compiled is not None else None
    return fast if fast is not None else getattr(module, _CLASSES[name])


def make_law(name: str, params: dict) -> AdaptiveLaw:
    """Build law ``name`` from flat parameters (``K_p``, ``Lambda``, ``<name>.*``, ...)."""
    return law_class(name).from_params(params)


__all__ = ['AdaptiveLaw', 'CommonGains', 'LAW_NAMES', 'law_class', 'make_law',
           'sliding_variable']
