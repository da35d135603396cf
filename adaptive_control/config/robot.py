"""Which robot a node runs, and the complete parameter set of a node for that robot (ROS-free).

A node's robot comes from one of three parameters (the ``/**`` section, read-only):

- ``robot_description`` -- the URDF text, as robot_state_publisher takes it;
- ``urdf`` -- the path of a URDF file;
- ``robot`` -- a shipped robot (:data:`adaptive_control.robots.ROBOT_NAMES`), default
  ``reyes_kelly``, the paper's two-link arm in closed form.

At most one of ``robot_description`` and ``urdf`` may be set, and with either ``robot`` must
keep its default (:func:`robot_source`).

Deployment data (joints, true parameters, limits, gains, trajectory, initial state) default to
a shipped params file: ``config/paper.yaml`` for the paper's arm (as before), and for any other
robot ``config/arm.yaml`` *expanded* for the model by :func:`complete_params`: joint names,
nominal ``theta``, effort limits and bounds from the model, ``K_p`` from the bandwidths, every
scalar of a per-joint or per-parameter array repeated to its length, the trajectory from
:meth:`~adaptive_control.trajectory.Trajectory.default_for`, ``q0 = q_d(0)``. A node's
parameters are then full vectors (ROS declares each with one type), and
``adaptive-control params --robot NAME`` prints that file for a robot, to edit.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .. import robots
from ..laws.base import CommonGains
from ..robots.reyes_kelly import ReyesKelly
from ..trajectory import Trajectory
from .files import load_params, merged_params

#: the parameters naming a node's robot, in order of precedence
SOURCE_PARAMS = ('robot_description', 'urdf', 'robot')
DEFAULT_ROBOT = 'reyes_kelly'


@dataclass(frozen=True)
class RobotSource:
    """Where a node's robot comes from: ``kind`` is ``robot``, ``urdf`` or ``robot_description``."""

    kind: str
    value: str

    @property
    def closed_form(self) -> bool:
        """The paper's arm in closed form (its parameters come from ``model.theta``).

        ``robot: reyes_kelly``, or the shipped ``reyes_kelly.urdf`` given as ``urdf`` or as
        ``robot_description``: the one paper-arm check, which the nodes, the offline tools and
        ``compare`` (the ``/robot_description`` of a bag, :func:`model_from_description`)
        share.
        """
        if self.kind == 'robot':
            return self.value == DEFAULT_ROBOT
        return _is_paper_arm(self.kind, self.value)

    def describe(self) -> str:
        if self.kind == 'robot_description':
            return f'robot_description ({len(self.value)} characters of URDF)'
        return f'{self.kind} {self.value!r}'


def robot_arguments(robot: str | None, empty_ok: bool = False) -> dict:
    """Return the source parameter naming ``robot`` on a command line or launch argument.

    ``{'robot': name}`` for a shipped robot (:data:`adaptive_control.robots.ROBOT_NAMES`),
    ``{'urdf': absolute path}`` for a URDF file (``~`` expanded), ``{}`` for None (not
    given); ``empty_ok``: also for an empty string (a launch argument's default).

    Raises
    ------
    ValueError
        An empty name (unless ``empty_ok``), a directory, or neither a shipped robot nor a
        file (the message lists the shipped robots).
    """
    if robot is None:
        return {}
    text = str(robot).strip()
    if not text:
        if empty_ok:
            return {}
        raise ValueError('empty robot name: give a shipped robot '
                         f"({', '.join(robots.ROBOT_NAMES)}) or the path of a URDF file")
    if text in robots.ROBOT_NAMES:
        return {'robot': text}
    path = Path(text).expanduser()
    if path.is_dir():
        raise ValueError(f'{robot}: is a directory, not a URDF file')
    if not path.is_file():
        raise ValueError(f"neither a shipped robot ({', '.join(robots.ROBOT_NAMES)}) nor a URDF "
                         f'file: {robot}')
    return {'urdf': str(path.resolve())}


def torque_labels(joint_names) -> list[str]:
    """``dim[0]`` labels of a torque message: ``tau_<joint>`` for each joint, in order."""
    return [f'tau_{j}' for j in joint_names]


def robot_source(values: Mapping[str, Any]) -> RobotSource:
    """Return the robot that the flat parameters ``values`` name.

    Raises
    ------
    ValueError
        Two sources set at once, or a value that is not a string (naming the parameters).
    """
    given = {}
    for name in SOURCE_PARAMS:
        v = values.get(name, DEFAULT_ROBOT if name == 'robot' else '')
        if not isinstance(v, str):
            raise ValueError(f'parameter {name!r}: expected a string, got {v!r}')
        given[name] = v.strip() if name != 'robot_description' else v
    set_ = [n for n in ('robot_description', 'urdf') if given[n].strip()]
    if len(set_) > 1:
        raise ValueError("parameters 'robot_description' and 'urdf' are both set: give the "
                         'robot one way')
    if set_ and given['robot'] != DEFAULT_ROBOT:
        raise ValueError(f"parameters {set_[0]!r} and 'robot' ({given['robot']!r}) are both "
                         'set: give the robot one way')
    if set_:
        return RobotSource(set_[0], given[set_[0]])
    if not given['robot']:
        raise ValueError("parameter 'robot': empty; give a robot name, or set 'urdf' or "
                         "'robot_description'")
    return RobotSource('robot', given['robot'])


@functools.lru_cache(maxsize=8)
def _is_paper_arm(kind: str, value: str) -> bool:
    if kind == 'urdf':
        path = Path(value).expanduser()
        try:
            return path.is_file() and robots.is_shipped_reyes_kelly(path.read_text())
        except (OSError, UnicodeDecodeError):
            return False
    return robots.is_shipped_reyes_kelly(value)


@functools.lru_cache(maxsize=8)
def _urdf_model(kind: str, value: str, v_c: float):
    try:
        return robots.load(value, v_c=v_c)
    except ValueError as exc:
        raise ValueError(f'parameter {kind!r}: {exc}') from None


def load_model(values: Mapping[str, Any]):
    """Return the robot model of the flat parameters ``values`` (see the module docstring).

    The paper's arm is built from ``model.theta``, ``model.v_c``, ``tau_max`` and
    ``joints`` (cheap, rebuilt at every call); a URDF model is loaded once per source and
    ``model.v_c`` (cached: parsing and the base-parameter reduction take seconds).
    """
    source = robot_source(values)
    if source.closed_form:
        return ReyesKelly.from_params(values)
    return _urdf_model(source.kind, source.value, float(values.get('model.v_c', 1e-3)))


def _classified(text: str, raw) -> RobotSource:
    """Return the source a non-empty, stripped robot string ``text`` means (not checked)."""
    if text in robots.ROBOT_NAMES:
        return RobotSource('robot', text)
    if text.startswith('<'):
        return RobotSource('robot_description', str(raw))
    return RobotSource('urdf', str(Path(text).expanduser()))


def source_of(robot: str) -> RobotSource:
    """Return the source a robot given as one string means (an API or command-line value).

    A shipped name (:data:`adaptive_control.robots.ROBOT_NAMES`) is ``robot``; URDF text
    (starting with ``<``) is ``robot_description``; anything else is the path of a URDF file
    (``urdf``).

    Raises
    ------
    ValueError
        An empty value, or a path to nothing.
    """
    text = str(robot).strip()
    if not text:
        raise ValueError('empty robot name: give a shipped name '
                         f"({', '.join(robots.ROBOT_NAMES)}), a URDF path or URDF text")
    source = _classified(text, robot)
    path = Path(source.value)
    if source.kind == 'urdf' and not path.exists():
        if path.suffix.lower() in ('.urdf', '.xml'):
            raise ValueError(f'robot {text!r}: no such URDF file ({path.resolve()})')
        raise ValueError(f"robot {text!r} names nothing: choose one of "
                         f"{', '.join(robots.ROBOT_NAMES)} or give the path of a .urdf file")
    return source


def is_paper_arm(robot) -> bool:
    """Return True if ``robot`` (a model, a :class:`RobotSource` or a string) is the paper's arm.

    The closed-form model, or a source whose :attr:`RobotSource.closed_form` is true; a string
    that names nothing is not the paper's arm (no error: :func:`source_of` checks).
    """
    if isinstance(robot, robots.RobotModel):
        return isinstance(robot, ReyesKelly)
    if isinstance(robot, RobotSource):
        return robot.closed_form
    text = str(robot).strip()
    return bool(text) and _classified(text, robot).closed_form


def robot_model(robot, params: Mapping[str, Any] | None = None):
    """Return the model of ``robot`` with the parameters ``params``: the one robot resolver.

    ``robot`` is a :class:`~adaptive_control.robots.RobotModel` (returned as it is), a
    :class:`RobotSource`, or a string (:func:`source_of`): a shipped name, a URDF path or URDF
    text. The paper's arm (:attr:`RobotSource.closed_form`) is built in closed form from
    ``params`` (``model.theta``, ``model.v_c``, ``tau_max``, ``joints``); any other robot
    is its URDF model (cached), with ``model.v_c`` from ``params``.

    Raises
    ------
    ValueError
        Naming the source: an unknown name, a missing or invalid file, invalid URDF.
    """
    if isinstance(robot, robots.RobotModel):
        return robot
    source = robot if isinstance(robot, RobotSource) else source_of(robot)
    values = {k: v for k, v in (params or {}).items() if k not in SOURCE_PARAMS}
    values[source.kind] = source.value
    return load_model(values)


def model_from_description(text: str, params: Mapping[str, Any] | None = None):
    """Return the model for the ``robot_description`` URDF text ``text``.

    The rule every consumer of a ``robot_description`` shares (controller, ``compare``,
    ``replay --rerun-law``): :func:`robot_model` of the text, so the shipped
    ``robots/data/reyes_kelly.urdf`` is the paper's arm in closed form (its 9 parameters from
    ``params``, as without a description) and any other text its URDF model.

    Raises
    ------
    ValueError
        Empty text, or a URDF the model cannot be built from (the message says why).
    """
    text = str(text)
    if not text.strip():
        raise ValueError('robot_description: empty URDF text')
    if not text.lstrip().startswith('<'):
        raise ValueError(f'robot_description: not URDF XML (starts with {text.strip()[:40]!r})')
    return robot_model(RobotSource('robot_description', text), params)


def check_model_params(values: Mapping[str, Any], model) -> None:
    """Check ``joints`` and ``model.theta`` in ``values`` against a URDF ``model``.

    A URDF robot's joints and parameters are its URDF's: a different value would make the
    node's labels, or the plant, contradict the model. (The paper's arm is built from them.)

    Raises
    ------
    ValueError
        Naming the parameter, the robot and what was expected.
    """
    if robot_source(values).closed_form:
        return
    names = list(values.get('joints', model.joint_names))
    if names != list(model.joint_names):
        missing = [j for j in model.joint_names if j not in names]
        extra = [j for j in names if j not in model.joint_names]
        raise ValueError(f"parameter 'joints': robot {model.name!r} has the joints "
                         f'{list(model.joint_names)}, got {names}'
                         + (f'; missing {missing}' if missing else '')
                         + (f'; not in the robot {extra}' if extra else ''))
    theta = np.asarray(values.get('model.theta', model.theta), dtype=float)
    ref = np.asarray(model.theta, dtype=float)
    if theta.shape != ref.shape:
        raise ValueError(f"parameter 'model.theta': robot {model.name!r} has {ref.size} base "
                         f'parameters, got {theta.size} values')
    bad = np.nonzero(np.abs(theta - ref) > 1e-9 * np.maximum(1.0, np.abs(ref)))[0]
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"parameter 'model.theta': the parameters of robot {model.name!r} "
                         f'come from its URDF; {model.param_names[i]} = {ref[i]:.12g} there, '
                         f'got {theta[i]:.12g} (change the URDF instead)')


def shipped_params(source: RobotSource, node: str) -> dict:
    """Return the flat values of the shipped params file for ``node`` and this robot.

    ``config/paper.yaml`` for the paper's arm; ``config/arm.yaml`` otherwise (not expanded).
    """
    return merged_params(None, node, None if source.closed_form else 'arm.yaml')


def complete_params(values: Mapping[str, Any], schema, params_file=None) -> dict:
    """Return the complete flat parameters of the node of ``schema`` for the robot ``values`` name.

    The shipped params file for the robot, overlaid with ``params_file`` (which may set only
    some parameters, and may name the robot), expanded for the model (module docstring), with
    the robot's source parameters of ``values`` set. For the paper's arm without a file,
    exactly ``config/paper.yaml``.
    """
    user = load_params(params_file, schema.node, required=False) if params_file else {}
    source = robot_source({**user, **values})
    p = shipped_params(source, schema.node)
    p.update(user)
    p.update({k: values[k] for k in SOURCE_PARAMS if k in values})
    if source.closed_form:
        return p
    return expand(p, load_model(p), schema)


def schema_defaults(schema, values: Mapping[str, Any]) -> dict:
    """Return the defaults of every parameter of a node's ``schema`` for the robot ``values`` names.

    The schema's own defaults, deployment data from :func:`complete_params`, and the robot's
    source parameters as given. A default derived from another parameter (``command_joints``
    from ``joints``) is derived from its value in ``values`` when given there.
    """
    given = {k: v for k, v in values.items() if k in schema}
    out = schema.defaults({**complete_params(values, schema), **given})
    out.update({k: values[k] for k in SOURCE_PARAMS if k in values and k in schema})
    return out


def expand(p: Mapping[str, Any], model, schema) -> dict:
    """Return the sparse flat parameters ``p`` of the node of ``schema`` completed for ``model``.

    See the module docstring; what ``p`` gives (a full vector) is kept, a number given for an
    array is repeated.
    """
    out = dict(p)
    out.setdefault('joints', list(model.joint_names))
    out.setdefault('model.theta', [float(v) for v in model.theta])
    out.setdefault('tau_max', [float(v) for v in model.tau_max])
    traj = Trajectory.default_for(model)
    for k, v in traj.to_params().items():
        out.setdefault(k, v)
    if 'K_p' in schema:
        common = CommonGains.from_params(out, model)
        for name, value in (('K_p', common.K_p), ('Lambda', common.Lambda),
                            ('gamma0', common.gamma0), ('theta_hat0', common.theta_hat0),
                            ('bounds.m', common.m), ('bounds.M', common.M)):
            out[name] = [float(v) for v in value]
        for name in [k for k in out if k.startswith('bandwidth.')]:
            out.pop(name)
    if 'q0' in schema:
        out.setdefault('q0', [float(v) for v in traj.evaluate(0.0).q_d])
        out.setdefault('q_dot0', [0.0] * model.n)
    sizes = {'joints': model.n, 'model.theta': model.p}
    for param in schema:
        per = schema.size_source(param.name)
        value = out.get(param.name)
        if per in sizes and isinstance(value, (int, float)) and not isinstance(value, bool):
            out[param.name] = [float(value)] * sizes[per]
    return out
