"""The nodes' schemas together: complete params files, the ``params`` command, the reference.

The top of the configuration layer: it composes :mod:`~adaptive_control.config.plant`,
:mod:`~adaptive_control.config.controller` and :mod:`~adaptive_control.config.bridge`.

- :func:`all_schemas` -- the node schemas;
- :func:`node_params` -- the complete flat parameters of a node, by name, for a robot;
- :func:`params_file_text` -- a complete ROS params file of both nodes for a robot
  (``adaptive-control params --robot NAME``, :func:`main`);
- :func:`reference` -- ``docs/parameters.md`` (``python -m adaptive_control.config``).
"""
from __future__ import annotations

import argparse
import sys
from typing import Any, Mapping

import numpy as np
import yaml

from . import bridge, controller, plant
from .robot import DEFAULT_ROBOT, complete_params, robot_arguments
from .schema import SHARED, Schema, markdown


def all_schemas(viewer: bool = False) -> list[Schema]:
    """Return the schemas of the simulated loop's nodes (plant, controller).

    ``viewer``: the Foxglove bridge's too.
    """
    out = [plant.SCHEMA, controller.SCHEMA]
    return out + [bridge.SCHEMA] if viewer else out


def schema_of(node: str) -> Schema:
    """Return the schema of the node named ``node`` (ValueError naming the known ones)."""
    schemas = {s.node: s for s in all_schemas(viewer=True)}
    if node not in schemas:
        raise ValueError(f'unknown node {node!r}; the nodes are ' + ', '.join(schemas))
    return schemas[node]


def node_params(values: Mapping[str, Any], node: str, params_file=None) -> dict:
    """Return the complete flat parameters of ``node`` for the robot ``values`` name.

    :func:`adaptive_control.config.robot.complete_params` with the node's schema.
    """
    return complete_params(values, schema_of(node), params_file)


def params_file_text(values: Mapping[str, Any]) -> str:
    """Return a complete ROS params file (YAML) of both nodes for the robot ``values`` name."""
    shared_names = [p.name for p in SHARED]
    sections: dict[str, dict] = {'/**': {}}
    for schema in all_schemas():
        full = complete_params(values, schema)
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


def reference() -> str:
    """Return the parameter reference of every node (``docs/parameters.md``)."""
    return markdown(all_schemas(viewer=True))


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
