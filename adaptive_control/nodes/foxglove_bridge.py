"""``foxglove_bridge``: the live ROS graph on Foxglove's WebSocket protocol.

The node serves, with the ``foxglove-sdk`` WebSocket server (subprotocol ``foxglove.sdk.v1``,
``ws://host:port``, default ``127.0.0.1:8765``):

- **every topic of the graph** (discovered every ``discovery_period`` s; ``topics.include`` /
  ``topics.exclude`` regular expressions): one channel per topic, schema = the type's complete
  ``ros2msg`` definition (:mod:`adaptive_control.foxglove.schemas`), messages = the CDR bytes
  as received (a ``raw=True`` subscription: nothing is decoded or encoded on the way);
- **parameters** of every node with parameter services, named ``/node.parameter``: get and
  set through the protocol are ``GetParameters`` / ``SetParameters`` calls to the node, so
  the node's own checks answer (those of ``ros2 param set``); a rejected value is answered
  with the parameter's actual value and an error status carrying the node's reason; changes
  (``/parameter_events``) are pushed to clients that subscribed to them;
- **services** of the graph (the parameter and type-description services left out by
  ``services.exclude``), e.g. ``/adaptive_controller/reset`` (std_srvs/Trigger): a call is
  decoded, made with an rclpy client and the response returned as CDR;
- **the arm in 3D**: the robot's URDF -- the one the graph publishes on ``/robot_description``
  (sim_plant does, transient local), or ``robot`` -- with stick-figure visuals added
  (:func:`adaptive_control.foxglove.kinematics.with_visuals`) on the bridge channel
  ``/foxglove/robot_description`` (std_msgs/String; the raw ``/robot_description`` is
  forwarded as it is), and the per-joint transforms of ``joint_states_topic`` and, prefixed
  ``desired/``, of ``reference_topic`` (the controller's ``~/reference``), at most
  ``tf_rate`` Hz, by forward kinematics with Pinocchio. tf2_msgs is not a dependency of the
  package (not in the PyPI install), so the transforms go on a bridge channel ``tf_topic``
  (default ``/tf``) as Foxglove's own ``foxglove.FrameTransforms`` (protobuf), which the 3D
  panel reads like ``tf2_msgs/TFMessage``.

Not in the control loop, and never slowing it down: the bridge only reads. Its readers are
best effort (``reliability``, default ``best_effort``; transient-local topics get a reliable
transient-local reader), so a publisher never waits for the bridge or resends to it. The
readers belong to a node of their own that no executor spins: each round of the main loop
takes what waits in their queues in one batch (``take_message``, raw bytes), and every
thread of the bridge runs at niceness ``nice`` (default 10), so that on a busy machine the
loop's nodes get the CPU first. A message is handed to the WebSocket server with one
non-blocking ``log`` call; each client
has its own queue of ``backlog`` messages in the server, and a slow client loses its oldest
data messages there (the server drops, rclpy never blocks). A client that disconnects is
gone, with one log line (the server's first error for it; the errors of the messages still
queued for it are counted, not logged: :mod:`adaptive_control.foxglove.logs`). A malformed
client frame is answered with an error status by the server.

Threads: rclpy runs on the main thread (EventsExecutor, ``spin_once`` loop). The server calls
the parameter and service handlers on its own threads; they hand each ROS call to the main
thread (a queue) and wait for the answer (``call_timeout`` s).

Known limit of foxglove-sdk 0.30.3: the server queues a channel's ``advertise`` to a client
before it registers the channel for that client, so a ``subscribe`` sent back at once can be
answered ``Unknown channel ID`` (seen under heavy load); such a client subscribes again
(``benchmarks/bench_foxglove.py``'s client does).

Parameters: :data:`SCHEMA` (all read-only). Run it with ``ros2 run adaptive_control
foxglove_bridge`` or ``adaptive-control bringup --foxglove [PORT]``.
"""
from __future__ import annotations

import importlib
import logging
import math
import os
import queue
import re
import sys
import threading
import time
from dataclasses import dataclass, field

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..foxglove import parameters as fparams
from ..foxglove.kinematics import ForwardKinematics, urdf_text, with_visuals
from ..foxglove.logs import route_sdk_logs
from ..foxglove.schemas import MESSAGE_ENCODING, channel_schema, service_definition
from .common import ParameterError, ok, run_node_with_loop, startup_error, startup_values
from ..config.bridge import DEFAULT_PORT, NODE_NAME, SCHEMA  # noqa: F401 (the node's API)


def _compile(patterns, what: str) -> list[re.Pattern]:
    out = []
    for p in patterns:
        try:
            out.append(re.compile(p))
        except re.error as exc:
            raise ValueError(f'parameter {what!r}: bad regular expression {p!r}: {exc}') \
                from None
    return out


def _validate(values: dict) -> dict:
    """Check the start-up values (schema checks, regular expressions); ValueError names one."""
    SCHEMA.check(values)
    for name in ('topics.include', 'topics.exclude', 'services.exclude'):
        try:
            _compile(values[name], name)
        except ValueError as exc:
            raise ParameterError(name, str(exc)) from None
    return values


def _ignore(_msg) -> None:
    """Do nothing: the readers' callback (never called, no executor spins them)."""


def _import_type(type_name: str):
    """``pkg/msg/Type`` -> the Python class (None if not importable)."""
    parts = type_name.split('/')
    if len(parts) != 3:
        return None
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        return None


@dataclass
class _Topic:
    name: str
    type_name: str
    subscription: object
    channel: object
    latched: bool
    msg_type: object = None
    forward: object = None
    last: bytes | None = None


@dataclass
class _Call:
    """A ROS call made on the main thread for a server thread."""

    client: object
    request: object
    done: threading.Event = field(default_factory=threading.Event)
    response: object = None
    error: str | None = None


class FoxgloveBridge(Node):
    """The bridge node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        # the overrides checked against the schema before anything is declared: an error
        # names the parameter and where it was given (params file or -p)
        values = startup_values(self, SCHEMA, SCHEMA.defaults(shipped={}), _validate)[0]
        for p in SCHEMA:
            value = values[p.name]
            if isinstance(value, list) and not value:   # [] alone does not tell rclpy the type
                value = SCHEMA.ros_type(p.name)
            self.declare_parameter(p.name, value, SCHEMA.descriptor(p.name))
        self.cfg = values
        self._include = _compile(values['topics.include'], 'topics.include')
        self._exclude = _compile(values['topics.exclude'], 'topics.exclude')
        self._srv_exclude = _compile(values['services.exclude'], 'services.exclude')
        self._calls: queue.Queue = queue.Queue()
        self._served: dict[str, _Topic] = {}
        self._served_services: dict[str, tuple] = {}        # name -> (type, client, srv class)
        self._param_clients: dict[str, dict] = {}    # node -> {get, set, list}
        self._resend: queue.Queue = queue.Queue()    # channel ids to re-send (latched)
        self.forwarded: dict[str, int] = {}
        self._fk = None
        self._latest_pose: dict[str, bytes] = {}
        self._last_tf: dict[str, float] = {}
        self._urdf = None             # the URDF the transforms are computed from
        self._visual_last: bytes | None = None
        robot = values['robot']
        urdf = None
        if robot:
            try:
                urdf = urdf_text(robot)
                self._fk = ForwardKinematics(urdf)
            except ValueError as exc:
                raise startup_error(ParameterError('robot', f"parameter 'robot': {exc}"),
                                    NODE_NAME) from None
        # the readers of the forwarded topics: a node of their own that no executor spins
        self._readers = rclpy.create_node(f'{NODE_NAME}_readers', context=self.context,
                                          start_parameter_services=False)
        self._start_server()
        self.renice()
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        from std_msgs.msg import String
        if urdf is not None:
            self._set_robot(urdf)
            if values['publish_robot_description']:
                self.description_pub = self.create_publisher(
                    String, values['description_topic'], latched)
                self.description_pub.publish(String(data=urdf))
        else:   # the robot of the graph: the URDF its nodes publish (sim_plant does)
            self.create_subscription(String, values['description_topic'],
                                     self._on_description, latched)
        from rcl_interfaces.msg import ParameterEvent
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_param_event, 100)
        self._next_discovery = 0.0
        self.get_logger().info(
            f'Foxglove WebSocket server on ws://{values["host"]}:{self.server.port} '
            f'(subprotocol foxglove.sdk.v1); robot {robot or values["description_topic"]}; '
            'transforms on '
            f'{values["tf_topic"]} (foxglove.FrameTransforms)')

    # --- the server ----------------------------------------------------------------------

    def _start_server(self) -> None:
        import foxglove
        from foxglove.channels import FrameTransformsChannel
        from foxglove.websocket import Capability, ServerListener

        bridge = self

        class Listener(ServerListener):
            def on_subscribe(self, client, channel):
                bridge._resend.put(channel.id)

            def on_get_parameters(self, client, param_names, request_id=None):
                return bridge._get_parameters(list(param_names))

            def on_set_parameters(self, client, parameters, request_id=None):
                return bridge._set_parameters(list(parameters))

        self._foxglove = foxglove
        # the SDK's warnings and errors to this node's logger, one error per client drop
        # (not one per message still queued for the client)
        self.sdk_log_filter = route_sdk_logs(self._sdk_log)
        self.fg_context = foxglove.Context()
        self.server = foxglove.start_server(
            name='adaptive_control', host=self.cfg['host'], port=self.cfg['port'],
            capabilities=[Capability.Parameters, Capability.Services],
            server_listener=Listener(), supported_encodings=[MESSAGE_ENCODING],
            context=self.fg_context, message_backlog_size=self.cfg['backlog'])
        self.tf_channel = FrameTransformsChannel(self.cfg['tf_topic'], context=self.fg_context)
        schema = channel_schema('std_msgs/msg/String')
        self.visual_channel = foxglove.Channel(
            self.cfg['visual_description_topic'], message_encoding=MESSAGE_ENCODING,
            context=self.fg_context, schema=foxglove.Schema(
                name=schema.name, encoding=schema.encoding, data=schema.data),
            metadata={'ros_type': 'std_msgs/msg/String'})

    @property
    def port(self) -> int:
        return self.server.port

    def _sdk_log(self, level: int, text: str) -> None:
        logger = self.get_logger()
        if level >= logging.ERROR:
            logger.error(text)
        elif level >= logging.WARNING:
            logger.warning(text)
        else:
            logger.info(text)

    def close(self) -> None:
        """Stop the WebSocket server (clients are disconnected) and close the channels."""
        for t in self._served.values():
            if t is not None:
                t.channel.close()
        self._served.clear()
        server = getattr(self, 'server', None)
        if server is not None:
            server.stop()
            self.server = None
        readers = getattr(self, '_readers', None)
        if readers is not None:
            readers.destroy_node()
            self._readers = None

    # --- discovery -----------------------------------------------------------------------

    def _wanted(self, topic: str) -> bool:
        if topic in (self.cfg['tf_topic'], self.cfg['visual_description_topic']):
            return False     # the bridge's own channels
        return any(p.fullmatch(topic) for p in self._include) and \
            not any(p.fullmatch(topic) for p in self._exclude)

    def discover(self) -> None:
        """Serve new topics and services, drop vanished ones, find parameter services."""
        seen = set()
        for topic, types in self.get_topic_names_and_types():
            if not self._wanted(topic) or not types:
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue
            seen.add(topic)
            if topic not in self._served:
                self._add_topic(topic, types[0], pubs)
        for topic in [t for t in self._served if t not in seen]:
            t = self._served.pop(topic)
            self.get_logger().info(f'{topic}: no publisher left: channel closed')
            if t is not None:
                self._readers.destroy_subscription(t.subscription)
                t.channel.close()
        self._discover_services()

    def _add_topic(self, topic: str, type_name: str, pubs) -> None:
        msg_type = _import_type(type_name)
        if msg_type is None:
            self.get_logger().warning(f'{topic}: type {type_name} is not installed: not served')
            self._served[topic] = None   # not retried until the topic vanishes
            return
        latched = any(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for p in pubs)
        if latched:
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1, min(
                self.cfg['depth'], 10)), reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        else:
            rel = ReliabilityPolicy.BEST_EFFORT if self.cfg['reliability'] == 'best_effort' \
                else ReliabilityPolicy.RELIABLE
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.cfg['depth'],
                             reliability=rel, durability=DurabilityPolicy.VOLATILE)
        schema = channel_schema(type_name)
        fg = self._foxglove
        channel = fg.Channel(topic, message_encoding=MESSAGE_ENCODING, context=self.fg_context,
                             schema=fg.Schema(name=schema.name, encoding=schema.encoding,
                                              data=schema.data),
                             metadata={'ros_type': type_name})
        entry = _Topic(topic, type_name, None, channel, latched)
        log = channel.log
        pose = topic in (self.cfg['joint_states_topic'], self.cfg['reference_topic'])
        counts = self.forwarded
        counts.setdefault(topic, 0)

        if pose:
            latest = self._latest_pose

            def forward(data: bytes) -> None:
                log(data, log_time=time.time_ns())
                latest[topic] = data
                counts[topic] += 1
        elif latched:
            def forward(data: bytes) -> None:
                log(data, log_time=time.time_ns())
                entry.last = data
                counts[topic] += 1
        else:
            def forward(data: bytes) -> None:
                log(data, log_time=time.time_ns())
                counts[topic] += 1

        # on the readers' node, which no executor spins: take_messages() takes them in batches
        entry.msg_type, entry.forward = msg_type, forward
        entry.subscription = self._readers.create_subscription(msg_type, topic, _ignore, qos,
                                                               raw=True)
        self._served[topic] = entry
        self.get_logger().info(f'{topic}: serving {type_name} as channel {channel.id()} '
                               f'({"transient local" if latched else qos.reliability.name})')

    def _discover_services(self) -> None:
        names = {name: types[0] for name, types in self.get_service_names_and_types() if types}
        own = self.get_fully_qualified_name() + '/'
        # parameter services of every node: /node/get_parameters & co
        for name, type_name in names.items():
            if type_name == 'rcl_interfaces/srv/GetParameters' and \
                    name.endswith('/get_parameters'):
                node = name[:-len('/get_parameters')]
                if node not in self._param_clients and \
                        f'{node}/set_parameters' in names and f'{node}/list_parameters' in names:
                    self._param_clients[node] = self._make_param_clients(node)
        for node in [n for n in self._param_clients if f'{n}/get_parameters' not in names]:
            for c in self._param_clients.pop(node).values():
                self.destroy_client(c)
        new = []
        for name, type_name in names.items():
            if name in self._served_services or name.startswith(own) or \
                    any(p.fullmatch(name) for p in self._srv_exclude):
                continue
            service = self._make_service(name, type_name)
            if service is not None:
                new.append(service)
        if new:
            self.server.add_services(new)
        gone = [n for n in self._served_services if n not in names]
        if gone:
            self.server.remove_services(gone)
            for n in gone:
                self.destroy_client(self._served_services.pop(n)[1])

    def _make_param_clients(self, node: str) -> dict:
        from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
        return {'get': self.create_client(GetParameters, f'{node}/get_parameters'),
                'set': self.create_client(SetParameters, f'{node}/set_parameters'),
                'list': self.create_client(ListParameters, f'{node}/list_parameters')}

    def _make_service(self, name: str, type_name: str):
        fg = self._foxglove
        srv = _import_type(type_name)
        definition = service_definition(type_name)
        if srv is None or definition is None:
            self._served_services[name] = (type_name, None, None)
            return None
        client = self.create_client(srv, name)
        self._served_services[name] = (type_name, client, srv)
        schema = fg.ServiceSchema(
            type_name,
            request=fg.MessageSchema(encoding=MESSAGE_ENCODING, schema=fg.Schema(
                name=definition.request_name, encoding='ros2msg',
                data=definition.request.encode())),
            response=fg.MessageSchema(encoding=MESSAGE_ENCODING, schema=fg.Schema(
                name=definition.response_name, encoding='ros2msg',
                data=definition.response.encode())))
        return fg.Service(name, schema=schema,
                          handler=lambda req, name=name: self._call_service(name, req))

    # --- calls on the main thread for the server's threads -----------------------------

    def _call(self, client, request, timeout: float | None = None) -> _Call:
        """Queue ``client.call_async(request)`` for the main thread; wait for the answer."""
        call = _Call(client, request)
        self._calls.put(call)
        if not call.done.wait(self.cfg['call_timeout'] if timeout is None else timeout):
            call.error = f'no answer within {self.cfg["call_timeout"]:g} s'
        return call

    def _calls_async(self, pairs) -> list[_Call]:
        """Queue several calls at once; wait for all of them (one timeout)."""
        calls = [_Call(c, r) for c, r in pairs]
        for call in calls:
            self._calls.put(call)
        end = time.monotonic() + self.cfg['call_timeout']
        for call in calls:
            if not call.done.wait(max(0.0, end - time.monotonic())):
                call.error = f'no answer within {self.cfg["call_timeout"]:g} s'
        return calls

    def _run_calls(self) -> None:
        while True:
            try:
                call = self._calls.get_nowait()
            except queue.Empty:
                return
            if not call.client.service_is_ready():
                call.error = f'service {call.client.srv_name} is not available'
                call.done.set()
                continue
            future = call.client.call_async(call.request)

            def done(f, call=call):
                try:
                    call.response = f.result()
                except Exception as exc:  # the call failed in rclpy
                    call.error = str(exc)
                call.done.set()
            future.add_done_callback(done)

    def _call_service(self, name: str, request) -> bytes:
        from rclpy.serialization import deserialize_message, serialize_message
        _type, client, srv = self._served_services.get(name, (None, None, None))
        if client is None:
            raise RuntimeError(f'service {name} is not available')
        if request.encoding != MESSAGE_ENCODING:
            raise ValueError(f'service {name}: request encoding {request.encoding!r}, '
                             f'expected {MESSAGE_ENCODING!r}')
        try:
            ros_request = deserialize_message(bytes(request.payload), srv.Request)
        except Exception as exc:
            raise ValueError(f'service {name}: request does not decode as {_type}: {exc}') \
                from None
        call = self._call(client, ros_request)
        if call.error is not None or call.response is None:
            raise RuntimeError(f'service {name}: {call.error or "no response"}')
        return serialize_message(call.response)

    # --- parameters ------------------------------------------------------------------------

    def _to_foxglove(self, node: str, name: str, value_msg):
        value, hint = fparams.to_protocol(
            value_msg.type, getattr(value_msg, fparams.FIELDS.get(value_msg.type, 'type')))
        fg = self._foxglove
        types = {fparams.HINT_FLOAT64: fg.ParameterType.Float64,
                 fparams.HINT_FLOAT64_ARRAY: fg.ParameterType.Float64Array,
                 fparams.HINT_BYTE_ARRAY: fg.ParameterType.ByteArray}
        if hint == fparams.HINT_BYTE_ARRAY:
            return fg.Parameter(fparams.join_name(node, name),
                                value=fg.ParameterValue.String(value), type=types[hint])
        return fg.Parameter(fparams.join_name(node, name), value=value,
                            type=types.get(hint))

    def _get_values(self, wanted: dict[str, list[str] | None]) -> dict:
        """``{node: names or None (all)}`` -> ``{node: {name: ParameterValue msg}}``."""
        from rcl_interfaces.srv import GetParameters, ListParameters
        nodes = [n for n in wanted if n in self._param_clients]
        lists = self._calls_async([(self._param_clients[n]['list'], ListParameters.Request())
                                   for n in nodes if wanted[n] is None])
        names = {}
        it = iter(lists)
        for n in nodes:
            if wanted[n] is None:
                call = next(it)
                names[n] = list(call.response.result.names) if call.response else []
            else:
                names[n] = wanted[n]
        gets = self._calls_async([(self._param_clients[n]['get'],
                                   GetParameters.Request(names=names[n])) for n in nodes])
        out = {}
        for n, call in zip(nodes, gets):
            if call.response is not None:
                out[n] = dict(zip(names[n], call.response.values))
        return out

    def _get_parameters(self, full_names: list[str]) -> list:
        if not full_names:
            wanted = {n: None for n in self._param_clients}
        else:
            wanted = {}
            for full in full_names:
                try:
                    node, name = fparams.split_name(full)
                except ValueError:
                    continue
                wanted.setdefault(node, []).append(name)
        out = []
        for node, values in self._get_values(wanted).items():
            for name, value in values.items():
                if value.type != fparams.NOT_SET:
                    out.append(self._to_foxglove(node, name, value))
        return out

    def _set_parameters(self, parameters: list) -> list:
        from rcl_interfaces.msg import Parameter as RosParameter, ParameterValue
        from rcl_interfaces.srv import SetParameters
        by_node: dict[str, list] = {}
        errors = []
        for p in parameters:
            try:
                node, name = fparams.split_name(p.name)
            except ValueError as exc:
                errors.append(str(exc))
                continue
            if node not in self._param_clients:
                errors.append(f'{p.name}: no node {node} with parameter services')
                continue
            by_node.setdefault(node, []).append((name, p))
        current = self._get_values({n: [name for name, _ in ps] for n, ps in by_node.items()})
        requests = []
        for node, ps in by_node.items():
            msgs = []
            for name, p in ps:
                now = current.get(node, {}).get(name)
                hint = None
                if p.type is not None:
                    hint = {'Float64': fparams.HINT_FLOAT64,
                            'Float64Array': fparams.HINT_FLOAT64_ARRAY,
                            'ByteArray': fparams.HINT_BYTE_ARRAY}.get(p.type.name)
                try:
                    code, value = fparams.from_protocol(
                        p.name, p.get_value(), hint, now.type if now is not None else None)
                except ValueError as exc:
                    errors.append(str(exc))
                    continue
                pv = ParameterValue(type=code)
                if code != fparams.NOT_SET:
                    setattr(pv, fparams.FIELDS[code], value)
                msgs.append(RosParameter(name=name, value=pv))
            if msgs:
                requests.append((node, msgs))
        calls = self._calls_async([(self._param_clients[n]['set'],
                                    SetParameters.Request(parameters=m)) for n, m in requests])
        for (node, msgs), call in zip(requests, calls):
            if call.response is None:
                errors.append(f'{node}: set_parameters: {call.error}')
                continue
            for m, result in zip(msgs, call.response.results):
                if not result.successful:
                    errors.append(f'{fparams.join_name(node, m.name)}: {result.reason}')
        for text in errors:
            self.get_logger().warning(f'setParameters rejected: {text}')
            self.server.publish_status(f'setParameters rejected: {text}',
                                       self._foxglove.StatusLevel.Error)
        # answer with the values the nodes hold now (the old value of a rejected one)
        names = {n: [name for name, _ in ps] for n, ps in by_node.items()}
        out = []
        for node, values in self._get_values(names).items():
            for name, value in values.items():
                out.append(self._to_foxglove(node, name, value))
        return out

    def _on_param_event(self, event) -> None:
        if self.server is None:
            return
        params = [self._to_foxglove(event.node, p.name, p.value)
                  for p in list(event.new_parameters) + list(event.changed_parameters)]
        if params:
            self.server.publish_parameter_values(params)

    # --- transforms --------------------------------------------------------------------------

    def _publish_transforms(self) -> None:
        if self._fk is None or not self._latest_pose:
            return
        from foxglove.messages import (FrameTransform, FrameTransforms, Quaternion, Timestamp,
                                       Vector3)
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState
        now = time.monotonic()
        period = 1.0 / self.cfg['tf_rate']
        for topic in list(self._latest_pose):
            if now - self._last_tf.get(topic, -math.inf) < period:
                continue
            data = self._latest_pose.pop(topic)
            self._last_tf[topic] = now
            try:
                msg = deserialize_message(data, JointState)
            except Exception:  # not a JointState after all
                continue
            self._fk.set_positions(list(msg.name), list(msg.position))
            prefix = self.cfg['desired_prefix'] \
                if topic == self.cfg['reference_topic'] else ''
            t_ns = time.time_ns()
            stamp = Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)
            tfs = [FrameTransform(timestamp=stamp, parent_frame_id=t.parent,
                                  child_frame_id=t.child, translation=Vector3(
                                      x=t.translation[0], y=t.translation[1],
                                      z=t.translation[2]),
                                  rotation=Quaternion(x=t.rotation[0], y=t.rotation[1],
                                                      z=t.rotation[2], w=t.rotation[3]))
                   for t in self._fk.transforms(prefix)]
            self.tf_channel.log(FrameTransforms(transforms=tfs), log_time=t_ns)

    def _resend_latched(self) -> None:
        """Send a new subscriber of a transient-local topic its last message again."""
        while True:
            try:
                channel_id = self._resend.get_nowait()
            except queue.Empty:
                return
            for t in self._served.values():
                if t is not None and t.latched and t.last is not None and \
                        t.channel.id() == channel_id:
                    t.channel.log(t.last, log_time=time.time_ns())
            if self._visual_last is not None and channel_id == self.visual_channel.id():
                self.visual_channel.log(self._visual_last, log_time=time.time_ns())

    def _on_description(self, msg) -> None:
        """Follow the robot of a URDF on ``description_topic`` (its transforms from now on)."""
        if not msg.data or msg.data == self._urdf:
            return
        try:
            fk = ForwardKinematics(msg.data)
        except ValueError as exc:
            self.get_logger().error(f'{self.cfg["description_topic"]}: {exc}: no transforms '
                                    'for this robot')
            return
        self._fk = fk
        self._set_robot(msg.data)
        self.get_logger().info(f'robot from {self.cfg["description_topic"]}: joints '
                               f'{", ".join(fk.joint_names)} (root {fk.root})')

    def _set_robot(self, urdf: str) -> None:
        """Serve ``urdf`` with visuals on the bridge's visual channel (latched)."""
        from rclpy.serialization import serialize_message
        from std_msgs.msg import String
        self._urdf = urdf
        try:
            visual = with_visuals(urdf)
        except ValueError:
            visual = urdf
        self._visual_last = serialize_message(String(data=visual))
        self.visual_channel.log(self._visual_last, log_time=time.time_ns())

    # --- the loop ------------------------------------------------------------------------------

    def take_messages(self) -> int:
        """Forward every message waiting in the readers' queues; return how many.

        A batch per topic and round (``take_message`` of the raw bytes, no executor, no
        callback per message): what the 1 kHz topics cost the bridge's CPU.
        """
        n = 0
        for t in list(self._served.values()):
            if t is None:
                continue
            sub = t.subscription
            with sub.handle:
                take = sub.handle.take_message
                while True:
                    got = take(t.msg_type, True)
                    if got is None:
                        break
                    t.forward(got[0])
                    n += 1
        return n

    def renice(self) -> None:
        """Give every thread of the process (rclpy, DDS, the server) the niceness ``nice``."""
        target = self.cfg['nice']
        if target <= 0:
            return
        try:
            tids = [int(t) for t in os.listdir('/proc/self/task')]
        except OSError:   # not Linux
            return
        for tid in tids:
            try:
                if os.getpriority(os.PRIO_PROCESS, tid) < target:
                    os.setpriority(os.PRIO_PROCESS, tid, target)
            except OSError:   # the thread is gone, or not permitted
                pass

    def run(self, executor) -> int:
        """Run the main loop until stopped (driven by :func:`~.common.run_node_with_loop`)."""
        executor.add_node(self)
        try:
            while ok():
                self.step(executor)
            total = sum(self.forwarded.values())
            self.get_logger().info(
                f'forwarded {total} messages on {len(self.forwarded)} topics; '
                f'{self.sdk_log_filter.suppressed} repeated client errors not logged')
        finally:
            executor.remove_node(self)
        return 0

    def step(self, executor, timeout: float = 0.005) -> None:
        """One round of the main loop: spin, take missed messages, calls, discovery, transforms."""
        executor.spin_once(timeout_sec=timeout)
        self.take_messages()
        self._run_calls()
        self._resend_latched()
        now = time.monotonic()
        if now >= self._next_discovery:
            self._next_discovery = now + self.cfg['discovery_period']
            self.discover()
            self.renice()     # threads the server or DDS started since
        self._publish_transforms()


def main(args=None) -> int:
    """Run the bridge until SIGINT/SIGTERM; exit 2 on a bad parameter."""
    return run_node_with_loop(FoxgloveBridge, args, node_name=NODE_NAME, graceful=True)


if __name__ == '__main__':
    sys.exit(main())
