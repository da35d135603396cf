"""``ros2msg`` schemas of ROS 2 topic and service types for Foxglove channels and services.

A Foxglove channel of a ROS 2 topic carries the CDR bytes as they are on the wire (message
encoding ``cdr``) and, as its schema, the type's complete message definition (schema encoding
``ros2msg``): the ``.msg`` text followed by the definitions of the types it uses, each after an
80 ``=`` delimiter and ``MSG: pkg/Type`` -- the text rosbag2 stores in an MCAP ``Schema``
record, so a channel served live and a topic in a bag have the same schema.
:func:`adaptive_control.bag.definitions.message_definition` builds that text; this module adds
what a Foxglove server needs besides: the schema of a topic as ``(name, encoding, data)`` and
the request and response definitions of a ``.srv`` service type (the two halves of the
``.srv`` file, each with the definitions of the types it uses).

Nothing here imports rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from ..bag import definitions
from ..bag.definitions import DELIMITER, ENCODING_MSG, ENCODING_UNKNOWN

#: message encoding of every ROS 2 channel (the serialized bytes of rmw)
MESSAGE_ENCODING = 'cdr'
#: the separator of the request and response halves of a ``.srv`` file
SRV_SEPARATOR = '---'


@dataclass(frozen=True)
class ChannelSchema:
    """Schema of one Foxglove channel.

    Attributes
    ----------
    name : str
        The ROS type, ``pkg/msg/Type`` (the channel's ``schemaName``).
    encoding : str
        ``ros2msg`` (or ``ros2idl``); ``''`` when no definition was found (a schemaless
        channel: Foxglove lists the topic but cannot decode it).
    data : bytes
        The concatenated definition.
    """

    name: str
    encoding: str
    data: bytes


def channel_schema(type_name: str) -> ChannelSchema:
    """Return the schema of a topic of ROS type ``type_name`` (``pkg/msg/Type``)."""
    d = definitions.message_definition(type_name)
    if d.encoding == ENCODING_UNKNOWN:
        return ChannelSchema(d.type_name, '', b'')
    return ChannelSchema(d.type_name, d.encoding, d.data)


def _with_dependencies(text: str, package: str) -> str:
    """``text`` (a ``.msg`` body) followed by the definitions of the types it uses, each once.

    The same layout as :func:`adaptive_control.bag.definitions.message_definition`.
    """
    seen: set[str] = set()

    def append(body: str, pkg: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError('service definition nests too deep')
        out = body
        for dep in definitions._msg_dependencies(body, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, ns, name = definitions.split_type(dep)
            dep_text = definitions._read_interface(dpkg, ns, name, '.msg')
            out += '\n' + DELIMITER + 'MSG: ' + dep + '\n' + append(dep_text, dpkg, depth - 1)
        return out

    return append(text, package, 50)


@dataclass(frozen=True)
class ServiceDefinition:
    """The request and response definitions of a ``.srv`` type (``ros2msg``).

    Attributes
    ----------
    type_name : str
        ``pkg/srv/Type``.
    request, response : str
        The two halves of the ``.srv`` file, each followed by its dependencies.
    """

    type_name: str
    request: str
    response: str

    @property
    def request_name(self) -> str:
        """Schema name of the request, ``pkg/srv/Type_Request``."""
        return self.type_name + '_Request'

    @property
    def response_name(self) -> str:
        """Schema name of the response, ``pkg/srv/Type_Response``."""
        return self.type_name + '_Response'


@lru_cache(maxsize=None)
def service_definition(type_name: str) -> ServiceDefinition | None:
    """Return the definitions of service type ``type_name`` (``pkg/srv/Type``), or None.

    None when the type is not a well-formed service name or its ``.srv`` file is not installed.
    """
    try:
        pkg, ns, name = definitions.split_type(type_name)
    except ValueError:
        return None
    if ns != 'srv':
        return None
    try:
        text = definitions._read_interface(pkg, ns, name, '.srv')
    except definitions.DefinitionNotFound:
        return None
    lines = text.splitlines(keepends=True)
    cut = next((i for i, line in enumerate(lines) if line.strip() == SRV_SEPARATOR), None)
    if cut is None:
        return None
    request = ''.join(lines[:cut])
    response = ''.join(lines[cut + 1:])
    try:
        return ServiceDefinition(f'{pkg}/{ns}/{name}', _with_dependencies(request, pkg),
                                 _with_dependencies(response, pkg))
    except definitions.DefinitionNotFound:
        return None


__all__ = ['ChannelSchema', 'ENCODING_MSG', 'MESSAGE_ENCODING', 'ServiceDefinition',
           'channel_schema', 'service_definition']
