"""Build the compiled regressors of robots ahead of time (``run.sh`` calls :func:`build_shipped`).

Above both :mod:`~adaptive_control.robots.urdf` (the models) and
:mod:`~adaptive_control.robots.compiled` (the generated code), so that neither imports the
other's user: the model asks :mod:`.compiled` for its library, and this module makes models.
"""
from __future__ import annotations

import argparse
import sys

from . import SHIPPED_URDFS, load, shipped_urdf
from .urdf import UrdfModel


def build_shipped(names=None) -> dict:
    """Build (or load from the cache) the compiled regressors of the shipped URDF arms.

    ``run.sh`` calls this after installing the package, as it warms the numba kernels, so no
    node compiles while a 1 kHz loop waits. Returns ``{name: 'compiled' | 'pinocchio'}``.
    """
    out = {}
    for name in names or SHIPPED_URDFS:
        model = UrdfModel.from_file(shipped_urdf(name), regressors='compiled')
        out[name] = model.regressors
    return out


def main(argv=None) -> int:
    """Build (or find in the cache) the compiled regressors of robots; print where they are.

    ``python -m adaptive_control.robots.build_regressors [ROBOT ...]``: shipped names or URDF files
    (default: the shipped arms), with :class:`~.urdf.UrdfModel`'s default options, the ones a
    node's model has (then ``regressors='auto'`` finds them cached). Exit code 1 if one of
    them could not be compiled, 2 for a robot that names nothing or a bad URDF.
    """
    ap = argparse.ArgumentParser(prog='python -m adaptive_control.robots.build_regressors',
                                 description=main.__doc__.split('\n')[0])
    ap.add_argument('robots', nargs='*', help='shipped names or URDF files (default: the '
                    f'shipped arms: {", ".join(SHIPPED_URDFS)})')
    args = ap.parse_args(argv)
    status = 0
    for robot in args.robots or SHIPPED_URDFS:
        # a shipped name as its file (load('reyes_kelly') is the closed form, not a URDF model)
        target = str(shipped_urdf(robot)) if robot in SHIPPED_URDFS else robot
        try:
            model = load(target, regressors='compiled')
        except ValueError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        c = model.compiled
        print(f'{robot}: {model.regressors}' + (f' ({c.path})' if c is not None else ''))
        status |= c is None
    return status


if __name__ == '__main__':
    sys.exit(main())
