"""Robot models behind one interface (:class:`RobotModel`), and :func:`load`.

- ``reyes_kelly`` -- the paper's two-link arm in closed form (:mod:`.reyes_kelly`);
- ``panda`` -- the Franka Emika Panda (7 joints), an inertial-only URDF shipped in
  ``robots/data/`` and modelled through Pinocchio (:mod:`.urdf`);
- any URDF file by path (or URDF text, the ``robot_description`` convention).

``load(name_or_path)`` returns the model; keyword options go to the model's constructor
(for a URDF: :class:`~adaptive_control.robots.urdf.UrdfModel`).
``model_from_description(text, params)`` is the one rule that turns a ``robot_description``
(the URDF text a plant publishes, or a bag holds) into the model the controller runs.
"""
from __future__ import annotations

import os
from pathlib import Path

from .base import JointLimits, RobotModel, sgn_c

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
        from .reyes_kelly import ReyesKelly
        return ReyesKelly(**options)
    from .urdf import UrdfModel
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


def model_from_description(text: str, params: dict | None = None) -> RobotModel:
    """Return the model for the ``robot_description`` URDF text ``text``.

    The rule every consumer of a ``robot_description`` shares (controller, ``compare``,
    ``replay --rerun-law``):

    - ``text`` is the shipped ``robots/data/reyes_kelly.urdf`` -> the paper's arm in closed
      form, ``ReyesKelly.from_params(params)`` (its 9 parameters from ``model.theta``,
      ``model.v_c``, ``tau_max``, ``joint_names``, as without a description);
    - any other text -> :func:`load` of it (a :class:`~adaptive_control.robots.urdf.UrdfModel`
      with ``v_c = params['model.v_c']``, default ``1e-3``).

    Parameters
    ----------
    text : str
        URDF XML text.
    params : dict, optional
        Flat plant parameters (``merged_params(path, 'sim_plant')``); default: none (the
        models' defaults).

    Raises
    ------
    ValueError
        Empty text, or a URDF the model cannot be built from (the message says why).
    """
    params = dict(params or {})
    text = str(text)
    if not text.strip():
        raise ValueError('robot_description: empty URDF text')
    if is_shipped_reyes_kelly(text):
        from .reyes_kelly import ReyesKelly
        return ReyesKelly.from_params(params)
    if not text.lstrip().startswith('<'):
        raise ValueError(f'robot_description: not URDF XML (starts with {text.strip()[:40]!r})')
    return load(text, v_c=float(params.get('model.v_c', 1e-3)))


__all__ = ['JointLimits', 'RobotModel', 'ROBOT_NAMES', 'is_shipped_reyes_kelly', 'load',
           'model_from_description', 'sgn_c', 'shipped_urdf']
