"""Robot models behind one interface (:class:`RobotModel`), and :func:`load`.

- ``reyes_kelly`` -- the paper's two-link arm in closed form (:mod:`.reyes_kelly`);
- ``panda`` -- the Franka Emika Panda (7 joints), an inertial-only URDF shipped in
  ``robots/data/`` and modelled through Pinocchio (:mod:`.urdf`);
- any URDF file by path (or URDF text, the ``robot_description`` convention).

``load(name_or_path)`` returns the model; keyword options go to the model's constructor
(for a URDF: :class:`~adaptive_control.robots.urdf.UrdfModel`).
Which model a set of node parameters, a ``robot_description`` or a bag means (the paper's
arm in closed form, or a URDF model) is decided in one place above this package:
:mod:`adaptive_control.config.robot`.
"""
from __future__ import annotations

import os
from pathlib import Path

from .base import JointLimits, RobotModel, sgn_c
from .reyes_kelly import ReyesKelly

DATA_DIR = Path(__file__).resolve().parent / 'data'
#: shipped URDF arms, by name (files in ``robots/data/``)
SHIPPED_URDFS = ('reyes_kelly', 'panda')
#: names :func:`load` accepts besides a path
ROBOT_NAMES = ('reyes_kelly', 'panda')


def shipped_urdf(name: str) -> Path:
    """Path of the shipped URDF ``name`` (``robots/data/<name>.urdf``)."""
    if name not in SHIPPED_URDFS:
        raise ValueError(f'no shipped URDF named {name!r}; shipped: {", ".join(SHIPPED_URDFS)}')
    return DATA_DIR / f'{name}.urdf'


def load(name_or_path: str | os.PathLike, **options) -> RobotModel:
    """Return the robot model ``name_or_path``.

    That is a name of :data:`ROBOT_NAMES`, a URDF file, or URDF text (starting with ``<``).

    Raises
    ------
    ValueError
        If the name is empty or names nothing (no such robot, no such file, a directory), or
        the file is not a URDF or an invalid one; the message names the file and the element.
    """
    text = str(name_or_path)
    if not text.strip():
        raise ValueError(f'empty robot name: choose one of {", ".join(ROBOT_NAMES)} or give '
                         'the path of a .urdf file')
    if text == 'reyes_kelly':
        return ReyesKelly(**options)
    from .urdf import UrdfModel  # (lazy: Pinocchio, for a URDF only)
    if text.lstrip().startswith('<'):
        return UrdfModel.from_string(text, **options)
    if text in SHIPPED_URDFS:
        return UrdfModel.from_file(shipped_urdf(text), **options)
    path = Path(text).expanduser()
    if path.suffix.lower() in ('.urdf', '.xml') or path.exists():
        if path.is_dir():
            raise ValueError(f'robot {text!r}: is a directory, not a URDF file '
                             f'({path.resolve()})')
        if not path.is_file():
            raise ValueError(f'robot {text!r}: no such URDF file ({path.resolve()})')
        return UrdfModel.from_file(path, **options)
    raise ValueError(f'robot {text!r} names nothing: choose one of {", ".join(ROBOT_NAMES)} '
                     'or give the path of a .urdf file')


def is_shipped_reyes_kelly(text: str) -> bool:
    """Return True if ``text`` is the shipped Reyes-Kelly URDF (surrounding whitespace aside)."""
    return str(text).strip() == shipped_urdf('reyes_kelly').read_text().strip()


__all__ = ['JointLimits', 'RobotModel', 'ROBOT_NAMES', 'is_shipped_reyes_kelly', 'load',
           'sgn_c', 'shipped_urdf']
