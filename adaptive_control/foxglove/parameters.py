"""ROS 2 parameter values to and from the values of Foxglove's WebSocket protocol.

A Foxglove parameter is named ``<node>.<parameter>`` with the node's full name, as the ROS 2
``foxglove_bridge`` names them: ``/adaptive_controller.law``,
``/adaptive_controller.arteaga_tang.rho1`` (a node name has no ``.``, so the first ``.`` ends
it). Values are JSON: a bool, number, string, or a list of these; a double that is a whole
number carries the protocol's type hint ``float64`` (``float64_array`` for a double array) so
that it stays a double, a byte array is base64 with the hint ``byte_array``.

Towards ROS a value keeps the type the client sent, as ``ros2 param set`` does, so that the
node's own checks answer (a string for a double: rclpy's "Wrong parameter type" reason); the
one conversion is a whole number for a parameter that is a double (JSON has one number type,
and the hint is optional): it is sent as that double.

Type codes are those of ``rcl_interfaces/msg/ParameterType``; nothing here imports rclpy.
"""
from __future__ import annotations

import base64
import math
from typing import Any

NOT_SET, BOOL, INTEGER, DOUBLE, STRING = 0, 1, 2, 3, 4
BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = 5, 6, 7, 8, 9
#: protocol type hints
HINT_FLOAT64, HINT_FLOAT64_ARRAY, HINT_BYTE_ARRAY = 'float64', 'float64_array', 'byte_array'
#: the field of ``rcl_interfaces/msg/ParameterValue`` holding each type
FIELDS = {BOOL: 'bool_value', INTEGER: 'integer_value', DOUBLE: 'double_value',
          STRING: 'string_value', BYTE_ARRAY: 'byte_array_value',
          BOOL_ARRAY: 'bool_array_value', INTEGER_ARRAY: 'integer_array_value',
          DOUBLE_ARRAY: 'double_array_value', STRING_ARRAY: 'string_array_value'}
SEPARATOR = '.'


def split_name(full: str) -> tuple[str, str]:
    """``/node.param.sub`` -> ``('/node', 'param.sub')``.

    Raises
    ------
    ValueError
        If ``full`` has no node part or no parameter part.
    """
    node, sep, name = str(full).partition(SEPARATOR)
    if not sep or not node.startswith('/') or len(node) < 2 or not name:
        raise ValueError(f'parameter name {full!r}: expected "/node.parameter"')
    return node, name


def join_name(node: str, name: str) -> str:
    """``('/node', 'param')`` -> ``/node.param``."""
    return f'{node}{SEPARATOR}{name}'


def to_protocol(type_code: int, value: Any) -> tuple[Any, str | None]:
    """Return ``(JSON-able value, type hint)`` of a ROS value of ``type_code``.

    ``value`` is the content of the matching ``ParameterValue`` field; NOT_SET gives
    ``(None, None)`` (the parameter is left out of replies).
    """
    if type_code == NOT_SET:
        return None, None
    if type_code == DOUBLE:
        return float(value), HINT_FLOAT64
    if type_code == DOUBLE_ARRAY:
        return [float(v) for v in value], HINT_FLOAT64_ARRAY
    if type_code == BYTE_ARRAY:
        raw = bytes(b if isinstance(b, int) else ord(b) for b in value)
        return base64.b64encode(raw).decode('ascii'), HINT_BYTE_ARRAY
    if type_code in (BOOL_ARRAY, INTEGER_ARRAY, STRING_ARRAY):
        return list(value), None
    if type_code == INTEGER:
        return int(value), None
    if type_code == BOOL:
        return bool(value), None
    if type_code == STRING:
        return str(value), None
    raise ValueError(f'unknown ROS parameter type {type_code}')


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _array_type(values: list, name: str) -> int:
    if all(isinstance(v, bool) for v in values):
        return BOOL_ARRAY
    if all(_is_int(v) for v in values):
        return INTEGER_ARRAY
    if all(_is_int(v) or isinstance(v, float) for v in values):
        return DOUBLE_ARRAY
    if all(isinstance(v, str) for v in values):
        return STRING_ARRAY
    raise ValueError(f'parameter {name!r}: an array must hold one type (bools, integers, '
                     'numbers or strings)')


def from_protocol(name: str, value: Any, hint: str | None = None,
                  current: int | None = None) -> tuple[int, Any]:
    """Return ``(type code, value)`` to send to ROS for a client's ``value``.

    Parameters
    ----------
    name : str
        The parameter (for messages).
    value : JSON value
        What the client sent (``None``: unset the parameter, NOT_SET).
    hint : str, optional
        The protocol's type hint.
    current : int, optional
        The type code the parameter has now (a whole number for a double becomes a double).

    Raises
    ------
    ValueError
        A value no ROS parameter can hold (a dict, a mixed array), naming the parameter.
    """
    if value is None:
        return NOT_SET, None
    if hint == HINT_BYTE_ARRAY:
        try:
            return BYTE_ARRAY, list(base64.b64decode(str(value), validate=True))
        except ValueError:
            raise ValueError(f'parameter {name!r}: byte_array value is not base64') from None
    if isinstance(value, bool):
        return BOOL, value
    if _is_int(value):
        if hint == HINT_FLOAT64 or current == DOUBLE:
            return DOUBLE, float(value)
        return INTEGER, value
    if isinstance(value, float):
        if math.isfinite(value) and value.is_integer() and current == INTEGER and \
                hint != HINT_FLOAT64:
            return INTEGER, int(value)
        return DOUBLE, value
    if isinstance(value, str):
        return STRING, value
    if isinstance(value, (list, tuple)):
        values = list(value)
        if not values:
            return (current if current in (BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY,
                                           STRING_ARRAY) else STRING_ARRAY), []
        t = _array_type(values, name)
        if t == INTEGER_ARRAY and (hint == HINT_FLOAT64_ARRAY or current == DOUBLE_ARRAY):
            t = DOUBLE_ARRAY
        if t == DOUBLE_ARRAY:
            values = [float(v) for v in values]
        return t, values
    raise ValueError(f'parameter {name!r}: a {type(value).__name__} value has no ROS '
                     'parameter type')


__all__ = ['BOOL', 'BOOL_ARRAY', 'BYTE_ARRAY', 'DOUBLE', 'DOUBLE_ARRAY', 'FIELDS', 'INTEGER',
           'INTEGER_ARRAY', 'NOT_SET', 'STRING', 'STRING_ARRAY', 'from_protocol', 'join_name',
           'split_name', 'to_protocol']
