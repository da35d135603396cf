"""Parameter files: one ROS 2 style YAML configures both the ROS graph and the offline tools.

A file has the layout ``node_name: {ros__parameters: {...}}`` with the wildcard section ``/**``
applying to every node, exactly as ``--ros-args --params-file`` reads it. Nested mappings are
flattened to dotted names (``arteaga_tang.rho1``), which is how ROS 2 names them too.

The shipped files live in ``config/`` (installed to ``share/adaptive_control/config``);
:func:`default_params_file` finds them in a colcon install, a pip install or the source tree.
"""
from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path
from typing import Any, Mapping

import yaml

PACKAGE = 'adaptive_control'
DEFAULT_FILE = 'paper.yaml'
NODES = ('sim_plant', 'adaptive_controller')
#: deprecated parameter names -> the name that replaced them (users' params files may still
#: write the old one: it is read as the new one, with one warning)
DEPRECATED_NAMES = {'joint_names': 'joints'}


def config_dir() -> Path:
    """Directory holding the shipped parameter files.

    Looked up in order: ``$ADAPTIVE_CONTROL_CONFIG_DIR``; the ament index (colcon install);
    ``<sys.prefix>/share/adaptive_control/config`` (pip install); the source tree.
    """
    candidates = []
    env = os.environ.get('ADAPTIVE_CONTROL_CONFIG_DIR')
    if env:
        candidates.append(Path(env))
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config')
    except Exception:  # not on an ament prefix path: fall through to the next candidate
        pass
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    candidates.append(Path(__file__).resolve().parents[2] / 'config')
    for c in candidates:
        if (c / DEFAULT_FILE).is_file():
            return c
    raise FileNotFoundError(
        f'cannot find the {PACKAGE} config directory (looked in: '
        + ', '.join(str(c) for c in candidates) + '); set ADAPTIVE_CONTROL_CONFIG_DIR')


def default_params_file() -> Path:
    """Return the shipped file with the paper's Section IV values."""
    return config_dir() / DEFAULT_FILE


def read_yaml(path) -> Any:
    """Return the YAML document of the file ``path``.

    Raises
    ------
    FileNotFoundError
        No such file (the message names it).
    ValueError
        Not valid YAML (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'parameter file not found: {path}')
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: not valid YAML: {exc}') from exc


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict[str, Any]) -> None:
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(name, value, out)
        else:
            out[name] = value


def rename_deprecated(values: dict[str, Any]) -> list[tuple[str, str]]:
    """Rename the :data:`DEPRECATED_NAMES` of the flat ``values`` in place.

    Returns
    -------
    list of (old, new)
        The names renamed (for the caller's one warning each, :func:`deprecation_message`).

    Raises
    ------
    ValueError
        Both names given, with different values (naming the deprecated one).
    """
    renamed = []
    for old, new in DEPRECATED_NAMES.items():
        if old not in values:
            continue
        value = values.pop(old)
        if new in values and values[new] != value:
            raise ValueError(f'parameter {old!r} (a deprecated name of {new!r}) is {value!r} '
                             f'but {new!r} is {values[new]!r}: give {new!r} only')
        values[new] = value
        renamed.append((old, new))
    return renamed


def deprecation_message(old: str, new: str, where: str = '') -> str:
    """Return the warning for a deprecated parameter name ``old`` read as ``new``."""
    at = f' ({where})' if where else ''
    return (f'parameter {old!r}{at} is deprecated: it is read as {new!r} (the name '
            f'ros2_controllers uses); write {new!r}')


def load_params(path: str | os.PathLike | None = None, node: str = 'adaptive_controller',
                required: bool = True) -> dict[str, Any]:
    """Read a ROS 2 parameter file and return ``node``'s parameters as a flat dict.

    The wildcard section ``/**`` is applied first, then the node's own section, so a node
    section overrides shared values, as in ROS 2. With ``required=False`` a file with no
    section for ``node`` gives an empty dict (a file that configures only the other node).
    A deprecated name (:data:`DEPRECATED_NAMES`) is read as its new one, with a warning
    (``FutureWarning``); both given with different values is an error.

    Raises
    ------
    FileNotFoundError, ValueError
        If the file is missing, is not valid YAML, or has no ``ros__parameters`` for ``node``;
        the message names the file.
    """
    path = Path(path) if path is not None else default_params_file()
    doc = read_yaml(path)
    if not isinstance(doc, Mapping):
        raise ValueError(f'{path}: expected a mapping of node names to ros__parameters')
    out: dict[str, Any] = {}
    found = False
    for section in ('/**', node, '/' + node):
        body = doc.get(section)
        if body is None:
            continue
        if not isinstance(body, Mapping) or not isinstance(body.get('ros__parameters'), Mapping):
            raise ValueError(f'{path}: section {section!r} has no ros__parameters mapping')
        _flatten('', body['ros__parameters'], out)
        found = True
    if not found and required:
        raise ValueError(f'{path}: no parameters for node {node!r} (nor a /** section)')
    try:
        renamed = rename_deprecated(out)
    except ValueError as exc:
        raise ValueError(f'{path}: {exc}') from None
    for old, new in renamed:
        warnings.warn(deprecation_message(old, new, f'params file: {path}'), FutureWarning,
                      stacklevel=2)
    return out


def merged_params(path: str | os.PathLike | None = None, node: str = 'adaptive_controller',
                  defaults: str | None = None) -> dict[str, Any]:
    """Shipped defaults overlaid with ``path`` (which may set only some parameters).

    ``defaults`` names the shipped file of defaults in :func:`config_dir` (default:
    ``paper.yaml``, the paper's arm; ``arm.yaml`` holds gains for any arm).
    """
    params = load_params(None if defaults is None else config_dir() / defaults, node)
    if path is not None:
        params.update(load_params(path, node, required=False))
    return params
