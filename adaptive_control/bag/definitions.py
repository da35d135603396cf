"""Message definitions and type hashes of ROS 2 interface types, from the installed share/ files.

rosbag2 stores, per topic type, the *complete* message definition in the bag so that a reader
that does not have the packages can still decode the messages. The ``ros2msg`` encoding
(rosbag2 ``docs/message_definition_encoding.md``) is the type's ``.msg`` text followed, for each
type it references (recursively, each once), by a two-line delimiter -- 80 ``=`` and
``MSG: <type as written in the referencing file>`` -- and that type's ``.msg`` text. This module
builds the same text from ``share/<pkg>/msg/*.msg`` the way rosbag2's
``LocalMessageDefinitionSource`` does (same field-type scan, same sorted dependency order), and
falls back to ``ros2idl`` (``IDL: pkg/msg/Type`` blocks from the ``.idl`` files) when a type has
no ``.msg`` file.

The type hash (``RIHS01_<sha256>``, REP 2011) is the one ``rosidl_generator_type_description``
computed at build time; it is read from ``share/<pkg>/msg/<Type>.json`` (``type_hashes``).

Nothing here imports rclpy: the share directories are found through ``ament_index_python``
when it is available, else ``$AMENT_PREFIX_PATH`` and ``sys.prefix``.
"""
from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

#: schema encodings as rosbag2 names them
ENCODING_MSG = 'ros2msg'
ENCODING_IDL = 'ros2idl'
ENCODING_UNKNOWN = 'unknown'

DELIMITER = '=' * 80 + '\n'

# Field types of a .msg definition: the first word of a line ("pkg/Type" in "pkg/Type[] x").
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
# Included types of an .idl definition (#include "pkg/msg/Type.idl").
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_2 = re.compile(rf'^({_NAME})/({_NAME})$')
_TYPE_3 = re.compile(rf'^({_NAME})/({_NAME})/({_NAME})$')


class DefinitionNotFound(LookupError):
    """No ``.msg`` / ``.idl`` file for a type in any share directory searched."""


@dataclass(frozen=True)
class MessageDefinition:
    """The complete definition of one topic type, as stored in an MCAP Schema record.

    Attributes
    ----------
    type_name : str
        ``pkg/msg/Type``.
    encoding : str
        ``ros2msg``, ``ros2idl`` or ``unknown`` (no definition found; ``text`` is empty).
    text : str
        The concatenated definition.
    """

    type_name: str
    encoding: str
    text: str

    @property
    def data(self) -> bytes:
        """``text`` as the Schema record's bytes."""
        return self.text.encode()


def split_type(type_name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, 'msg', Type)``; ValueError otherwise."""
    m = _TYPE_3.match(type_name)
    if m:
        return m.group(1), m.group(2), m.group(3)
    m = _TYPE_2.match(type_name)
    if m:
        return m.group(1), 'msg', m.group(2)
    raise ValueError(f'not a ROS interface type name: {type_name!r} (expected pkg/msg/Type)')


def normalize_type(type_name: str) -> str:
    """``pkg/Type`` -> ``pkg/msg/Type`` (a full name is returned unchanged)."""
    pkg, ns, name = split_type(type_name)
    return f'{pkg}/{ns}/{name}'


def _share_roots() -> list[Path]:
    roots = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            roots.append(Path(prefix) / 'share')
    roots.append(Path(sys.prefix) / 'share')
    return roots


@lru_cache(maxsize=None)
def share_dir(package: str) -> Path | None:
    """``share/<package>`` of an installed package, or ``None``."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(package))
    except Exception:  # not on the ament index (or ament_index_python missing): search prefixes
        pass
    for root in _share_roots():
        if (root / package).is_dir():
            return root / package
    return None


def _read_interface(pkg: str, ns: str, name: str, ext: str) -> str:
    share = share_dir(pkg)
    path = share / ns / f'{name}{ext}' if share is not None else None
    if path is None or not path.is_file():
        raise DefinitionNotFound(f'{pkg}/{ns}/{name}{ext}')
    return path.read_text()


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _MSG_FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)


def _idl_dependencies(text: str) -> list[str]:
    return sorted(set(m.group(1) for m in _IDL_INCLUDE.finditer(text)))


def _full_text(root: str, fmt: str) -> str:
    ext = '.msg' if fmt == ENCODING_MSG else '.idl'
    tag = 'MSG: ' if fmt == ENCODING_MSG else 'IDL: '
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f'definition of {root} nests too deep')
        pkg, ns, name = split_type(type_name)
        text = _read_interface(pkg, ns, name, ext)
        deps = (_msg_dependencies(text, pkg) if fmt == ENCODING_MSG
                else _idl_dependencies(text))
        out = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                out += '\n' + DELIMITER + tag + dep + '\n' + append(dep, depth - 1)
        return out

    if fmt == ENCODING_MSG:
        return append(root, 50)
    return DELIMITER + tag + root + '\n' + append(root, 50)


@lru_cache(maxsize=None)
def message_definition(type_name: str) -> MessageDefinition:
    """Return the full definition of ``type_name`` (``ros2msg``, else ``ros2idl``, else unknown).

    Never raises for a missing package: an unknown type gets encoding ``unknown`` and an empty
    text, as rosbag2 stores it (the bag stays writable, readers report it undecodable).
    """
    try:
        full = normalize_type(type_name)
    except ValueError:
        return MessageDefinition(type_name, ENCODING_UNKNOWN, '')
    for fmt in (ENCODING_MSG, ENCODING_IDL):
        try:
            return MessageDefinition(full, fmt, _full_text(full, fmt))
        except DefinitionNotFound:
            continue
    return MessageDefinition(full, ENCODING_UNKNOWN, '')


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """Return the ``RIHS01_...`` hash of ``type_name`` from its type description JSON, or ``''``."""
    try:
        pkg, ns, name = split_type(type_name)
    except ValueError:
        return ''
    share = share_dir(pkg)
    path = share / ns / f'{name}.json' if share is not None else None
    if path is None or not path.is_file():
        return ''
    try:
        doc = json.loads(path.read_text())
        full = f'{pkg}/{ns}/{name}'
        for entry in doc.get('type_hashes', []):
            if entry.get('type_name') == full:
                return str(entry.get('hash_string', ''))
    except (ValueError, AttributeError):
        pass
    return ''


__all__ = ['DefinitionNotFound', 'ENCODING_IDL', 'ENCODING_MSG', 'ENCODING_UNKNOWN',
           'MessageDefinition', 'message_definition', 'normalize_type', 'share_dir',
           'split_type', 'type_hash']
