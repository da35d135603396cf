"""The control laws, one module each, behind one interface (:class:`AdaptiveLaw`).

The paper's three (:data:`PAPER_LAWS`, what the demo and the paper comparison run):

- ``arteaga_tang`` -- Arteaga & Tang 2002, eq. (3), (6)-(12) (the paper's contribution);
- ``yao_tomizuka`` -- Yao & Tomizuka 1994, paper eq. (27)-(29);
- ``tomei`` -- Tomei 1999, paper eq. (30)-(31).

Four classical baselines (:data:`BASELINE_LAWS`):

- ``slotine_li`` -- Slotine & Li 1987, with law B's bound projection;
- ``composite`` -- Slotine & Li 1989, composite adaptation (tracking and prediction error);
- ``pd_gravity`` -- PD plus gravity compensation with nominal parameters (not adaptive);
- ``computed_torque`` -- computed torque with the true parameters, the oracle (not adaptive).

:data:`LAW_NAMES` is every law (what the ``law`` parameter accepts). A non-adaptive law keeps
a constant ``theta_hat`` (the parameters it uses), so every downstream tool works unchanged.

Each module holds the canonical form of its law, in matrix form for any arm (n joints, p
parameters). ``make_law(name, params, model)`` builds a law from flat ROS-style parameters (as
returned by :func:`adaptive_control.config.files.merged_params`) for a
:class:`~adaptive_control.robots.RobotModel`; it raises ``ValueError`` naming the parameter when
a value is invalid, which is also how the controller node validates parameter changes.

Fast paths: for the closed-form two-link arm, ``arteaga_tang`` runs as unrolled scalar code
(:mod:`.arteaga_tang_two_link`), compiled by numba when available; for every other arm its
sampled step runs as one numba kernel when numba is available (:mod:`.arteaga_tang_compiled`).
Same law, tested against the canonical form.
"""
from __future__ import annotations

import importlib

from .base import COMMON_PARAMETERS, AdaptiveLaw, CommonGains, default_model, sliding_variable
from ..robots.reyes_kelly import ReyesKelly
from . import arteaga_tang_two_link as fast

#: the three laws of the paper (Arteaga & Tang 2002, Section IV)
PAPER_LAWS = ('arteaga_tang', 'yao_tomizuka', 'tomei')
#: the classical baselines
BASELINE_LAWS = ('slotine_li', 'composite', 'pd_gravity', 'computed_torque')
#: every law: the values of the ``law`` parameter
LAW_NAMES = PAPER_LAWS + BASELINE_LAWS
_CLASSES = {'arteaga_tang': 'ArteagaTang', 'yao_tomizuka': 'YaoTomizuka', 'tomei': 'Tomei',
            'slotine_li': 'SlotineLi', 'composite': 'Composite', 'pd_gravity': 'PDGravity',
            'computed_torque': 'ComputedTorque'}


def parameters() -> tuple:
    """Return the gains of every law (each module's ``PARAMETERS`` table), in law order.

    The common gains first (:data:`~adaptive_control.laws.base.COMMON_PARAMETERS`), then each
    law's own; the controller's schema composes them.
    """
    tables = [COMMON_PARAMETERS]
    for name in LAW_NAMES:
        tables.append(getattr(importlib.import_module(f'{__name__}.{name}'), 'PARAMETERS', ()))
    return tuple(p for t in tables for p in t)


def law_class(name: str, model=None) -> type[AdaptiveLaw]:
    """Return the class implementing law ``name`` for ``model``.

    The canonical form, or the law's fast path for this model where there is one (the two-link
    Arteaga-Tang step; compiled when the kernels are, :mod:`adaptive_control.jit`).
    """
    if name not in _CLASSES:
        raise ValueError(f"parameter 'law': unknown law {name!r}; choose one of "
                         + ', '.join(LAW_NAMES))
    module = importlib.import_module(f'{__name__}.{name}')
    if name == 'arteaga_tang' and _is_two_link(model):
        return fast.compiled_class() or fast.ArteagaTangTwoLink
    if name == 'arteaga_tang':
        from .arteaga_tang_compiled import compiled_class
        return compiled_class() or module.ArteagaTang
    return getattr(module, _CLASSES[name])


def _is_two_link(model) -> bool:
    return model is None or isinstance(model, ReyesKelly)


def make_law(name: str, params: dict, model=None) -> AdaptiveLaw:
    """Build law ``name`` for ``model`` from flat parameters (``K_p``, ``Lambda``, ``<name>.*``).

    ``model`` defaults to the closed-form two-link arm of ``params``' ``model.*``.
    """
    model = default_model(params) if model is None else model
    return law_class(name, model).from_params(params, model)


__all__ = ['AdaptiveLaw', 'BASELINE_LAWS', 'CommonGains', 'LAW_NAMES', 'PAPER_LAWS', 'law_class',
           'make_law', 'sliding_variable']
