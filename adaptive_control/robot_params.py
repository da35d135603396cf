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
robot ``config/arm.yaml`` *expanded* for the model by :func:`node_params`: joint names,
nominal ``theta``, effort limits and bounds from the model, ``K_p`` from the bandwidths, every
scalar of a per-joint or per-parameter array repeated to its length, the trajectory from
:meth:`~adaptive_control.trajectory.Trajectory.default_for`, ``q0 = q_d(0)``. A node's
parameters are then full vectors (ROS declares each with one type), and
``adaptive-control params --robot NAME`` prints that file for a robot, to edit.
"""
from __future__ import annotations

import argparse
import functools
import sys
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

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
        ``robot_description``: the rule of
        :func:`adaptive_control.robots.model_from_description`, which ``compare`` applies to
        the ``/robot_description`` of a bag.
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
    from pathlib import Path

    from .robots import ROBOT_NAMES
    if robot is None:
        return {}
    text = str(robot).strip()
    if not text:
        if empty_ok:
            return {}
        raise ValueError(f"empty robot name: give a shipped robot ({', '.join(ROBOT_NAMES)}) "
                         'or the path of a URDF file')
    if text in ROBOT_NAMES:
        return {'robot': text}
    path = Path(text).expanduser()
    if path.is_dir():
        raise ValueError(f'{robot}: is a directory, not a URDF file')
    if not path.is_file():
        raise ValueError(f"neither a shipped robot ({', '.join(ROBOT_NAMES)}) nor a URDF "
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
    from . import robots
    from pathlib import Path
    if kind == 'urdf':
        path = Path(value).expanduser()
        try:
            return path.is_file() and robots.is_shipped_reyes_kelly(path.read_text())
        except (OSError, UnicodeDecodeError):
            return False
    return robots.is_shipped_reyes_kelly(value)


@functools.lru_cache(maxsize=8)
def _urdf_model(kind: str, value: str, v_c: float):
    from . import robots
    try:
        return robots.load(value, v_c=v_c)
    except ValueError as exc:
        raise ValueError(f'parameter {kind!r}: {exc}') from None


def load_model(values: Mapping[str, Any]):
    """Return the robot model of the flat parameters ``values`` (see the module docstring).

    The paper's arm is built from ``model.theta``, ``model.v_c``, ``tau_max`` and
    ``joint_names`` (cheap, rebuilt at every call); a URDF model is loaded once per source and
    ``model.v_c`` (cached: parsing and the base-parameter reduction take seconds).
    """
    source = robot_source(values)
    if source.closed_form:
        from .robots.reyes_kelly import ReyesKelly
        return ReyesKelly.from_params(values)
    return _urdf_model(source.kind, source.value, float(values.get('model.v_c', 1e-3)))


def check_model_params(values: Mapping[str, Any], model) -> None:
    """Check ``joint_names`` and ``model.theta`` in ``values`` against a URDF ``model``.

    A URDF robot's joints and parameters are its URDF's: a different value would make the
    node's labels, or the plant, contradict the model. (The paper's arm is built from them.)

    Raises
    ------
    ValueError
        Naming the parameter, the robot and what was expected.
    """
    if robot_source(values).closed_form:
        return
    names = list(values.get('joint_names', model.joint_names))
    if names != list(model.joint_names):
        missing = [j for j in model.joint_names if j not in names]
        extra = [j for j in names if j not in model.joint_names]
        raise ValueError(f"parameter 'joint_names': robot {model.name!r} has the joints "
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
    from .params import merged_params
    return merged_params(None, node, None if source.closed_form else 'arm.yaml')


def node_params(values: Mapping[str, Any], node: str, params_file=None) -> dict:
    """Return the complete flat parameters of ``node`` for the robot ``values`` name.

    The shipped params file for the robot, overlaid with ``params_file`` (which may set only
    some parameters, and may name the robot), expanded for the model (module docstring), with
    the robot's source parameters of ``values`` set. For the paper's arm without a file,
    exactly ``config/paper.yaml``.
    """
    from .params import load_params
    user = load_params(params_file, node, required=False) if params_file else {}
    source = robot_source({**user, **values})
    p = shipped_params(source, node)
    p.update(user)
    p.update({k: values[k] for k in SOURCE_PARAMS if k in values})
    if source.closed_form:
        return p
    return expand(p, load_model(p), node)


def schema_defaults(schema, values: Mapping[str, Any]) -> dict:
    """Return the defaults of every parameter of a node's ``schema`` for the robot ``values`` names.

    The schema's own defaults, deployment data from :func:`node_params`, and the robot's
    source parameters as given.
    """
    out = schema.defaults(node_params(values, schema.node))
    out.update({k: values[k] for k in SOURCE_PARAMS if k in values and k in schema})
    return out


def expand(p: Mapping[str, Any], model, node: str) -> dict:
    """Return the sparse flat parameters ``p`` of ``node`` completed for ``model``.

    See the module docstring; what ``p`` gives (a full vector) is kept, a number given for an
    array is repeated.
    """
    from .laws.base import CommonGains
    from .nodes.schema import all_schemas
    from .trajectory import Trajectory

    schema = {s.node: s for s in all_schemas()}[node]
    out = dict(p)
    out.setdefault('joint_names', list(model.joint_names))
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
    sizes = {'joint_names': model.n, 'model.theta': model.p}
    for param in schema:
        per = schema.size_source(param.name)
        value = out.get(param.name)
        if per in sizes and isinstance(value, (int, float)) and not isinstance(value, bool):
            out[param.name] = [float(value)] * sizes[per]
    return out


def params_file_text(values: Mapping[str, Any]) -> str:
    """Return a complete ROS params file (YAML) of both nodes for the robot ``values`` name."""
    import yaml

    from .nodes.schema import SHARED, all_schemas

    shared_names = [p.name for p in SHARED]
    sections: dict[str, dict] = {'/**': {}}
    for schema in all_schemas():
        full = node_params(values, schema.node)
        mine = {}
        for name in schema.names:
            if name not in full:
                continue
            v = full[name]
            v = [float(x) if isinstance(x, (np.floating, float)) else x for x in v] \
                if isinstance(v, (list, tuple, np.ndarray)) else v
            (sections['/**'] if name in shared_names else mine)[name] = v
        sections[schema.node] = mine

    def nest(flat):
        tree: dict = {}
        for key, v in flat.items():
            *head, last = key.split('.')
            node = tree
            for h in head:
                node = node.setdefault(h, {})
            node[last] = v
        return tree

    doc = {name: {'ros__parameters': nest(flat)} for name, flat in sections.items()}
    return yaml.safe_dump(doc, sort_keys=False, width=100, default_flow_style=None)


def main(argv=None) -> int:
    """``adaptive-control params``: print the complete params file of a robot."""
    ap = argparse.ArgumentParser(
        prog='adaptive-control params',
        description='Print the complete parameters of sim_plant and adaptive_controller for a '
                    'robot (a ROS params file to edit and pass with --params-file).')
    ap.add_argument('--robot', default=DEFAULT_ROBOT,
                    help='a shipped robot name or a URDF path (default: reyes_kelly)')
    ap.add_argument('--out', help='write to this file instead of stdout')
    args = ap.parse_args(argv)
    try:
        text = params_file_text(robot_arguments(args.robot))
    except ValueError as exc:
        print(f'adaptive-control params: {exc}', file=sys.stderr)
        return 2
    header = (f'# Complete parameters for robot {args.robot!r}, written by '
              '`adaptive-control params`.\n')
    if args.out:
        with open(args.out, 'w') as f:
            f.write(header + text)
    else:
        sys.stdout.write(header + text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
