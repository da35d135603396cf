"""The Foxglove bridge: schemas, kinematics, parameter values, and the node with a real client.

The process-level tests run ``foxglove_bridge`` beside the real controller (and plant) on an
isolated domain and talk to it as Foxglove does: a WebSocket client (``websockets``, or a bare
socket for the misbehaving clients) speaking the protocol subset itself -- subprotocol
``foxglove.sdk.v1``, JSON text ops (``advertise``, ``subscribe``, ``getParameters``,
``setParameters``, ``status``, ...) and binary frames (message data ``0x01``, service call
request ``0x02`` / response ``0x03``).
"""
from __future__ import annotations

import base64
import json
import math
import os
import re
import socket
import struct
import threading
import time

import numpy as np
import pytest

from adaptive_control.foxglove import kinematics, parameters, schemas
from adaptive_control.testing import harness

SUBPROTOCOL = 'foxglove.sdk.v1'
OP_MESSAGE_DATA, OP_SERVICE_RESPONSE = 0x01, 0x03
OP_SERVICE_REQUEST = 0x02
CONTROL_TOPICS = ('/joint_states', '/joint_torques', '/adaptive_controller/theta_hat',
                  '/adaptive_controller/reference', '/adaptive_controller/internals',
                  '/diagnostics')


# --- ROS-free parts ----------------------------------------------------------------------------

def test_channel_schema_is_the_bag_definition():
    from adaptive_control.bag.definitions import message_definition
    s = schemas.channel_schema('sensor_msgs/msg/JointState')
    assert s.name == 'sensor_msgs/msg/JointState' and s.encoding == 'ros2msg'
    assert s.data == message_definition('sensor_msgs/msg/JointState').data
    text = s.data.decode()
    assert text.startswith('# This is a message that holds data')
    assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
    assert 'MSG: builtin_interfaces/Time' in text
    # short form and unknown types
    assert schemas.channel_schema('std_msgs/String').name == 'std_msgs/msg/String'
    assert schemas.channel_schema('no_such_pkg/msg/X').encoding == ''


def test_service_definition_halves():
    d = schemas.service_definition('std_srvs/srv/Trigger')
    assert d.request == '' and d.request_name == 'std_srvs/srv/Trigger_Request'
    assert 'bool success' in d.response and 'string message' in d.response
    d = schemas.service_definition('rcl_interfaces/srv/SetParameters')
    assert d.request.startswith('# A list of parameters to set.')
    assert 'MSG: rcl_interfaces/Parameter\n' in d.request
    assert 'MSG: rcl_interfaces/ParameterValue\n' in d.request
    assert d.request.count('MSG: rcl_interfaces/ParameterValue\n') == 1    # each type once
    assert 'MSG: rcl_interfaces/SetParametersResult\n' in d.response
    assert 'SetParametersResult' not in d.request
    assert schemas.service_definition('std_msgs/msg/String') is None
    assert schemas.service_definition('no_pkg/srv/X') is None


def _compose(transforms, root, leaf):
    """Pose of ``leaf`` in ``root`` from parent -> child transforms (4x4)."""
    import pinocchio as pin
    by_child = {t.child: t for t in transforms}
    chain = []
    frame = leaf
    while frame != root:
        t = by_child[frame]
        chain.append(t)
        frame = t.parent
    out = np.eye(4)
    for t in reversed(chain):
        x, y, z, w = t.rotation
        m = np.eye(4)
        m[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
        m[:3, 3] = t.translation
        out = out @ m
    return out


def test_forward_kinematics_two_link_closed_form():
    fk = kinematics.ForwardKinematics(kinematics.urdf_text('reyes_kelly'))
    assert fk.joint_names == ['joint1', 'joint2'] and fk.root == 'base_link'
    assert fk.edges == [('base_link', 'link1'), ('link1', 'link2')]
    rng = np.random.default_rng(3)
    for q1, q2 in rng.uniform(-math.pi, math.pi, (20, 2)):
        tfs = fk.at({'joint1': q1, 'joint2': q2})
        # joint 2 at l1 = 0.45 m along link 1, which hangs along -z turned about +y by q1
        pose = _compose(tfs, 'base_link', 'link2')
        np.testing.assert_allclose(pose[:3, 3], [-0.45 * math.sin(q1), 0.0,
                                                 -0.45 * math.cos(q1)], atol=1e-12)
        # link 2 turned by q1 + q2 about +y
        c, s = math.cos(q1 + q2), math.sin(q1 + q2)
        np.testing.assert_allclose(pose[:3, :3], [[c, 0, s], [0, 1, 0], [-s, 0, c]],
                                   atol=1e-12)


def test_forward_kinematics_prefix_and_panda_chain():
    import pinocchio as pin
    urdf = kinematics.urdf_text('panda')
    fk = kinematics.ForwardKinematics(urdf)
    assert len(fk.joint_names) == 7
    q = np.linspace(-1.0, 1.0, 7)
    tfs = fk.at(dict(zip(fk.joint_names, q)), prefix='desired/')
    assert tfs[0].parent == fk.root and tfs[0].child == 'desired/' + fk.root
    assert tfs[0].translation == (0.0, 0.0, 0.0) and tfs[0].rotation == (0.0, 0.0, 0.0, 1.0)
    assert all(t.child.startswith('desired/') for t in tfs)
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    qp = pin.neutral(model)
    for name, v in zip(fk.joint_names, q):
        qp[model.joints[model.getJointId(name)].idx_q] = v
    pin.framesForwardKinematics(model, data, qp)
    leaf = fk.edges[-1][1]
    pose = _compose(tfs, 'desired/' + fk.root, 'desired/' + leaf)
    ref = data.oMf[model.getFrameId(leaf)]
    np.testing.assert_allclose(pose[:3, 3], ref.translation, atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], ref.rotation, atol=1e-12)
    # unknown names and non-finite values are ignored
    assert fk.set_positions(['nope', fk.joint_names[0]], [1.0, float('nan')]) == 0


def test_with_visuals_draws_each_link_towards_its_child():
    import xml.etree.ElementTree as ET  # noqa: N817 (the stdlib docs' alias)
    import pinocchio as pin
    text = kinematics.with_visuals(kinematics.urdf_text('reyes_kelly'))
    root = ET.fromstring(text)
    links = {link.get('name'): link for link in root.findall('link')}
    cylinders = links['link1'].findall('visual/geometry/cylinder')
    assert len(cylinders) == 1 and float(cylinders[0].get('length')) == pytest.approx(0.45)
    visual = [v for v in links['link1'].findall('visual') if v.find('geometry/cylinder')
              is not None][0]
    rpy = [float(v) for v in visual.find('origin').get('rpy').split()]
    axis = pin.rpy.rpyToMatrix(*rpy) @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(axis, [0.0, 0.0, -1.0], atol=1e-9)   # towards joint2
    np.testing.assert_allclose([float(v) for v in visual.find('origin').get('xyz').split()],
                               [0.0, 0.0, -0.225], atol=1e-12)
    # leaf link: twice the centre of mass, at least LEAF_LENGTH
    leaf = links['link2'].findall('visual/geometry/cylinder')
    assert float(leaf[0].get('length')) == pytest.approx(kinematics.LEAF_LENGTH)
    # the dynamics are unchanged: same masses through Pinocchio
    a = pin.buildModelFromXML(kinematics.urdf_text('reyes_kelly'))
    b = pin.buildModelFromXML(text)
    assert [i.mass for i in a.inertias] == [i.mass for i in b.inertias]
    # a link that has a visual keeps it alone
    again = kinematics.with_visuals(text)
    assert again.count('<visual>') == text.count('<visual>')
    with pytest.raises(ValueError, match='not well-formed'):
        kinematics.with_visuals('<robot>')


def test_urdf_text_errors():
    assert kinematics.urdf_text('<robot name="x"/>') == '<robot name="x"/>'
    with pytest.raises(ValueError, match="robot 'nope'"):
        kinematics.urdf_text('nope')


def test_parameter_values_both_ways():
    p = parameters
    assert p.split_name('/adaptive_controller.arteaga_tang.rho1') == \
        ('/adaptive_controller', 'arteaga_tang.rho1')
    for bad in ('law', '/node', '/.x', 'node.law'):
        with pytest.raises(ValueError, match='/node.parameter'):
            p.split_name(bad)
    assert p.to_protocol(p.DOUBLE, 1.0) == (1.0, 'float64')
    assert p.to_protocol(p.DOUBLE_ARRAY, [1.0, 2.0]) == ([1.0, 2.0], 'float64_array')
    assert p.to_protocol(p.BYTE_ARRAY, [b'\x01', b'\xff']) == \
        (base64.b64encode(b'\x01\xff').decode(), 'byte_array')
    assert p.to_protocol(p.INTEGER, 3) == (3, None)
    assert p.to_protocol(p.STRING, 'tomei') == ('tomei', None)
    assert p.to_protocol(p.NOT_SET, None) == (None, None)
    # a whole number for a double is a double; otherwise the client's type goes to ROS
    assert p.from_protocol('x', 3, current=p.DOUBLE) == (p.DOUBLE, 3.0)
    assert p.from_protocol('x', 3, hint='float64') == (p.DOUBLE, 3.0)
    assert p.from_protocol('x', 3) == (p.INTEGER, 3)
    assert p.from_protocol('x', 'a', current=p.DOUBLE) == (p.STRING, 'a')
    assert p.from_protocol('x', True, current=p.DOUBLE) == (p.BOOL, True)
    assert p.from_protocol('x', [1, 2], current=p.DOUBLE_ARRAY) == (p.DOUBLE_ARRAY, [1.0, 2.0])
    assert p.from_protocol('x', [1, 2.5]) == (p.DOUBLE_ARRAY, [1.0, 2.5])
    assert p.from_protocol('x', ['a']) == (p.STRING_ARRAY, ['a'])
    assert p.from_protocol('x', 2.0, current=p.INTEGER) == (p.INTEGER, 2)
    assert p.from_protocol('x', None) == (p.NOT_SET, None)
    assert p.from_protocol('x', 'AQI=', hint='byte_array') == (p.BYTE_ARRAY, [1, 2])
    with pytest.raises(ValueError, match="parameter 'x': an array must hold one type"):
        p.from_protocol('x', [1, 'a'])
    with pytest.raises(ValueError, match="parameter 'x': a dict value"):
        p.from_protocol('x', {'a': 1})


# --- a protocol client ----------------------------------------------------------------------

class Client:
    """A Foxglove WebSocket client: a reader thread stores every op and binary frame."""

    def __init__(self, port: int, timeout: float = 10.0):
        from websockets.sync.client import connect
        self.ws = connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                          open_timeout=timeout, max_size=None)
        self.ops: list[dict] = []
        self.data: dict[int, list[tuple[int, bytes]]] = {}     # subscription -> frames
        self.service_responses: list[tuple[int, int, str, bytes]] = []
        self.binary_other: list[bytes] = []
        self.lock = threading.Lock()
        self.closed = False
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        try:
            for m in self.ws:
                with self.lock:
                    if isinstance(m, str):
                        self.ops.append(json.loads(m))
                    elif m[0] == OP_MESSAGE_DATA:
                        sub, t = struct.unpack_from('<IQ', m, 1)
                        self.data.setdefault(sub, []).append((t, bytes(m[13:])))
                    elif m[0] == OP_SERVICE_RESPONSE:
                        sid, cid, n = struct.unpack_from('<III', m, 1)
                        self.service_responses.append(
                            (sid, cid, m[13:13 + n].decode(), bytes(m[13 + n:])))
                    else:
                        self.binary_other.append(bytes(m))
        except Exception:  # closed
            pass
        self.closed = True

    def send(self, op: str, **fields):
        self.ws.send(json.dumps({'op': op, **fields}))

    def wait(self, predicate, timeout: float = 10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                found = predicate(self)
            if found:
                return found
            time.sleep(0.02)
        with self.lock:
            return predicate(self)

    def find_op(self, op: str, **match):
        for o in self.ops:
            if o.get('op') == op and all(o.get(k) == v for k, v in match.items()):
                return o
        return None

    def channels(self) -> dict[str, dict]:
        out = {}
        for o in self.ops:
            if o.get('op') == 'advertise':
                for c in o['channels']:
                    out[c['topic']] = c
        return out

    def services(self) -> dict[str, dict]:
        out = {}
        for o in self.ops:
            if o.get('op') == 'advertiseServices':
                for s in o['services']:
                    out[s['name']] = s
        return out

    def close(self):
        self.ws.close()


class RawClient:
    """A bare TCP WebSocket client, for clients that misbehave (never read, vanish)."""

    def __init__(self, port: int):
        self.sock = socket.create_connection(('127.0.0.1', port), timeout=10)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                           f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                           f'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUBPROTOCOL}'
                           '\r\n\r\n').encode())
        head = b''
        while b'\r\n\r\n' not in head:
            head += self.sock.recv(1)
        assert b' 101 ' in head.split(b'\r\n')[0], head

    def send_text(self, text: str) -> None:
        payload = text.encode()
        mask = os.urandom(4)
        n = len(payload)
        header = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else
                                  bytes([0x80 | 126]) + struct.pack('>H', n))
        body = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(header + mask + body)

    def abort(self) -> None:
        """Close with a TCP reset, no close frame (a killed viewer)."""
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))
        self.sock.close()


# --- the node with a real graph -----------------------------------------------------------------

def _start_bridge(launch, *extra):
    bridge = launch('foxglove_bridge', '--ros-args', '-p', 'port:=0', '-p',
                    'discovery_period:=0.2', *extra, name='foxglove_bridge')
    assert bridge.wait_for_output('Foxglove WebSocket server on ws://', 60.0), bridge.output()
    m = re.search(r'ws://127\.0\.0\.1:(\d+)', bridge.output())
    return bridge, int(m.group(1))


def _deserialize(data: bytes, msg_type):
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, msg_type)


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.ros
@pytest.mark.slow
def test_bridge_serves_the_graph_and_messages_equal_the_topics(launch, ros_node):
    """Advertise lists every topic with its ros2msg schema; decoded data equal the ROS topics.

    Lock-step run with a client subscribed to everything: each JointState, torque, estimate
    and diagnostics message the client decodes equals the one the test node received on the
    ROS topic with the same stamp; /robot_description and the transforms arrive too.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    bridge, port = _start_bridge(launch)
    states = harness.collect(ros_node, JointState, '/joint_states')
    torques = harness.collect(ros_node, Float64MultiArray, '/joint_torques')
    from adaptive_control.nodes.common import QOS_LATCHED
    descriptions = harness.collect(ros_node, String, '/robot_description', QOS_LATCHED)
    ctrl = launch('controller', '--ros-args', '-p', 'watchdog.mode:=lockstep',
                  name='controller')
    client = Client(port)
    assert harness.wait_for_node(ros_node, 'adaptive_controller', 30.0)
    # the controller's outputs are advertised (the bridge finds them within its period)
    assert client.wait(lambda c: all(t in c.channels() for t in CONTROL_TOPICS[1:5]), 30.0), \
        (sorted(client.channels()), bridge.output())
    # the plant: 3 readers of /joint_states (controller, test node, bridge) before sample 0
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=3.0',
                   '-p', 'min_subscribers:=3', name='sim_plant')
    assert client.wait(lambda c: all(t in c.channels() for t in (
        *CONTROL_TOPICS, '/robot_description')), 30.0), sorted(client.channels())
    info = client.find_op('serverInfo')
    assert info and 'parameters' in info['capabilities'] and 'services' in info['capabilities']
    chans = client.channels()
    for topic in (*CONTROL_TOPICS, '/robot_description', '/rosout', '/parameter_events'):
        c = chans[topic]
        assert c['encoding'] == 'cdr' and c['schemaEncoding'] == 'ros2msg', c
        assert c['schemaName'] == harness_type(ros_node, topic), c
        assert c['schema'] == schemas.channel_schema(c['schemaName']).data.decode()
    assert chans['/foxglove/robot_description']['schemaName'] == 'std_msgs/msg/String'
    assert chans['/tf']['schemaName'] == 'foxglove.FrameTransforms'
    assert chans['/tf']['encoding'] == 'protobuf'
    client.send('subscribe', subscriptions=[{'id': 100 + i, 'channelId': c['id']}
                                            for i, c in enumerate(chans.values())])
    sub_of = {c['topic']: 100 + i for i, c in enumerate(chans.values())}
    code = None
    assert harness.spin_until(ros_node, lambda: plant.returncode is not None, 120.0), \
        plant.output()[-2000:]
    code = plant.wait(5)
    assert code == 0, plant.output()[-2000:]
    harness.spin_for(ros_node, 1.0)
    time.sleep(0.5)
    with client.lock:
        got = {t: list(client.data.get(sub_of[t], [])) for t in sub_of}
    # JointState: equal to the ROS message of the same stamp. The test node's reader may lose
    # messages on a loaded machine (it does not pace the lock-step loop): compare the stamps
    # both received, and require most of them.
    by_stamp = {_stamp(m): m for m in states}
    decoded = [_deserialize(d, JointState) for _, d in got['/joint_states']]
    assert len(decoded) > 500, {t: len(v) for t, v in got.items()}
    both = [m for m in decoded if _stamp(m) in by_stamp]
    assert len(both) > 300, (len(decoded), len(states), len(both))
    for m in both:
        ref = by_stamp[_stamp(m)]
        assert list(m.name) == list(ref.name)
        assert list(m.position) == list(ref.position)
        assert list(m.velocity) == list(ref.velocity)
        assert list(m.effort) == list(ref.effort)
    # torques: the client's sequence, where the test node also has it, is in the ROS order
    ros_t = [tuple(m.data) for m in torques]
    fg_t = [tuple(_deserialize(d, Float64MultiArray).data) for _, d in got['/joint_torques']]
    assert len(fg_t) > 500
    pos = {v: i for i, v in enumerate(ros_t)}
    idx = [pos[v] for v in fg_t if v in pos]
    assert len(idx) > 300, (len(fg_t), len(ros_t), len(idx))
    assert idx == sorted(idx)
    layout = _deserialize(got['/joint_torques'][0][1], Float64MultiArray).layout
    assert layout.dim[0].label == torques[0].layout.dim[0].label   # the labels come along
    diag = [_deserialize(d, DiagnosticArray) for _, d in got['/diagnostics']]
    assert diag and all(s.name for m in diag for s in m.status)
    # the plant's URDF as published, and the bridge's copy with visuals
    assert descriptions and descriptions[0].data.lstrip().startswith('<')
    urdf = [_deserialize(d, String).data for _, d in got['/robot_description']]
    assert urdf and urdf[0] == descriptions[0].data
    visual = [_deserialize(d, String).data for _, d in got['/foxglove/robot_description']]
    assert visual and visual[-1] == kinematics.with_visuals(descriptions[0].data)
    assert '<cylinder' in visual[-1]
    tf = got['/tf']
    assert tf, 'no transforms'
    text = b''.join(d for _, d in tf)     # protobuf: the frame ids are plain bytes in it
    assert b'desired/link1' in text and b'link2' in text
    ctrl.stop()
    assert bridge.running(), bridge.output()[-2000:]
    assert bridge.stop() == 0, bridge.output()[-2000:]
    assert 'forwarded' in bridge.output()
    client.close()


def harness_type(node, topic: str) -> str:
    """ROS type of ``topic`` in the graph ``node`` sees."""
    for name, types in node.get_topic_names_and_types():
        if name == topic:
            return types[0]
    return ''


def _set_direct(ros_node, name: str, value):
    """Call the controller's set_parameters from the test node (as ``ros2 param set`` does)."""
    from rcl_interfaces.msg import Parameter, ParameterValue
    from rcl_interfaces.srv import SetParameters
    code, v = parameters.from_protocol(name, value)
    pv = ParameterValue(type=code)
    setattr(pv, parameters.FIELDS[code], v)
    req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
    return harness.call_service(ros_node, SetParameters, '/adaptive_controller/set_parameters',
                                req).results[0]


@pytest.mark.ros
@pytest.mark.slow
def test_parameters_services_and_malformed_frames(launch, ros_node):
    """Get and set the controller's parameters, call ~/reset, survive malformed frames."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.serialization import serialize_message
    from std_srvs.srv import Trigger

    bridge, port = _start_bridge(launch)
    launch('controller', '--ros-args', '-p', 'watchdog.mode:=lockstep', name='controller')
    client = Client(port)
    assert client.wait(lambda c: '/adaptive_controller/reset' in c.services(), 30.0), \
        (client.services(), bridge.output())
    svc = client.services()['/adaptive_controller/reset']
    assert svc['type'] == 'std_srvs/srv/Trigger'
    assert svc['response']['schemaName'] == 'std_srvs/srv/Trigger_Response'
    assert 'bool success' in svc['response']['schema']
    assert not any(n.endswith('_parameters') for n in client.services())

    # get: one parameter, and all of a node
    client.send('getParameters', parameterNames=['/adaptive_controller.law'], id='g1')
    reply = client.wait(lambda c: c.find_op('parameterValues', id='g1'), 20.0)
    assert reply['parameters'] == [{'name': '/adaptive_controller.law',
                                    'value': 'arteaga_tang'}], reply
    client.send('getParameters', parameterNames=[], id='g2')
    reply = client.wait(lambda c: c.find_op('parameterValues', id='g2'), 20.0)
    names = {p['name']: p for p in reply['parameters']}
    assert '/adaptive_controller.arteaga_tang.rho1' in names, sorted(names)[:20]
    rho = names['/adaptive_controller.arteaga_tang.rho1']
    assert rho['type'] == 'float64' and isinstance(rho['value'], float)
    assert names['/adaptive_controller.joints']['value'] == ['joint1', 'joint2']

    # set: accepted (the law swaps), as ROS sees it
    client.send('setParameters', parameters=[{'name': '/adaptive_controller.law',
                                              'value': 'tomei'}], id='s1')
    reply = client.wait(lambda c: c.find_op('parameterValues', id='s1'), 20.0)
    assert reply['parameters'] == [{'name': '/adaptive_controller.law', 'value': 'tomei'}]
    got = harness.call_service(ros_node, GetParameters, '/adaptive_controller/get_parameters',
                               GetParameters.Request(names=['law']))
    assert got.values[0].string_value == 'tomei'
    # a whole number for a double parameter is that double
    client.send('setParameters', parameters=[{
        'name': '/adaptive_controller.watchdog.lockstep_timeout', 'value': 2}], id='s2')
    reply = client.wait(lambda c: c.find_op('parameterValues', id='s2'), 20.0)
    assert reply['parameters'][0]['value'] == 2.0, reply

    # rejected: the answer holds the old value, the status the node's reason -- the reason
    # the same SetParameters call gets directly (ros2 param set)
    for k, (name, value) in enumerate([('law', 'bogus'), ('law', 3),
                                       ('watchdog.lockstep_timeout', -1.0)]):
        full = f'/adaptive_controller.{name}'
        client.send('setParameters', parameters=[{'name': full, 'value': value}], id=f'r{k}')
        reply = client.wait(lambda c: c.find_op('parameterValues', id=f'r{k}'), 20.0)
        assert reply, client.ops[-5:]
        old = 'tomei' if name == 'law' else 2.0
        assert reply['parameters'] == [{'name': full, 'value': old,
                                        **({'type': 'float64'} if name != 'law' else {})}]
        direct = _set_direct(ros_node, name, value)
        assert not direct.successful and direct.reason
        status = client.wait(lambda c: [o for o in c.ops if o.get('op') == 'status' and
                                        full in o.get('message', '') and
                                        direct.reason in o.get('message', '')], 10.0)
        assert status and status[0]['level'] == 2, (direct.reason, client.ops[-5:])
    client.send('setParameters', parameters=[{'name': '/no_such_node.x', 'value': 1}], id='u')
    assert client.wait(lambda c: [o for o in c.ops if o.get('op') == 'status' and
                                  'no node /no_such_node' in o.get('message', '')], 10.0)

    # the reset service: the same answer as a direct call
    direct = harness.call_service(ros_node, Trigger, '/adaptive_controller/reset',
                                  Trigger.Request())
    payload = serialize_message(Trigger.Request())
    client.ws.send(bytes([OP_SERVICE_REQUEST]) + struct.pack('<III', svc['id'], 7, 3) + b'cdr' +
                   payload)
    assert client.wait(lambda c: c.service_responses, 20.0), client.ops[-5:]
    sid, cid, enc, data = client.service_responses[0]
    assert (sid, cid, enc) == (svc['id'], 7, 'cdr')
    answer = _deserialize(data, Trigger.Response)
    assert (answer.success, answer.message) == (direct.success, direct.message)
    assert 'no FAULT latched' in answer.message
    # a request that does not decode: a failure message, no crash
    client.ws.send(bytes([OP_SERVICE_REQUEST]) + struct.pack('<III', svc['id'], 8, 3) + b'cdr' +
                   b'\x00')
    fail = client.wait(lambda c: c.find_op('serviceCallFailure', callId=8), 20.0)
    assert fail, client.ops[-5:]

    # malformed frames: an error status each, the connection and the bridge stay
    n_status = len([o for o in client.ops if o.get('op') == 'status'])
    client.ws.send('not json {')
    client.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': 'x'}))
    client.ws.send(b'\x77garbage')
    client.ws.send(json.dumps({'op': 'noSuchOp'}))
    assert client.wait(lambda c: len([o for o in c.ops if o.get('op') == 'status' and
                                      o.get('level') == 2]) >= n_status + 4, 10.0), \
        client.ops[-6:]
    client.send('getParameters', parameterNames=['/adaptive_controller.law'], id='g3')
    assert client.wait(lambda c: c.find_op('parameterValues', id='g3'), 20.0)
    assert bridge.running() and not client.closed
    client.close()
    assert bridge.stop() == 0, bridge.output()[-2000:]
    assert 'Traceback' not in bridge.output(), bridge.output()[-3000:]


@pytest.mark.ros
@pytest.mark.slow
def test_slow_and_vanishing_clients_cost_the_loop_nothing(launch, ros_node):
    """A client that never reads and one that vanishes mid-run: the loop loses nothing.

    Lock-step: the plant waits for every torque, so a bridge that blocked the graph would stop
    the run. Both misbehaving clients subscribe to every channel; the run completes with every
    state answered and every torque received, and the bridge then serves a new client.
    """
    bridge, port = _start_bridge(launch, '-p', 'backlog:=64')
    ctrl = launch('controller', '--ros-args', '-p', 'watchdog.mode:=lockstep',
                  name='controller')
    probe = Client(port)
    assert probe.wait(lambda c: '/joint_torques' in c.channels(), 30.0), bridge.output()
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=4.0',
                   '-p', 'min_subscribers:=2', name='sim_plant')
    assert probe.wait(lambda c: all(t in c.channels() for t in CONTROL_TOPICS), 30.0)
    ids = [c['id'] for c in probe.channels().values()]
    probe.close()
    slow, gone = RawClient(port), RawClient(port)
    for raw in (slow, gone):
        raw.send_text(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': i, 'channelId': i} for i in ids]}))
    time.sleep(0.5)
    gone.abort()                       # mid-run, without a close frame
    code = plant.wait(120)
    assert code == 0, plant.output()[-2000:]
    done = harness.summary(plant.ros_log_dir, 'sim_plant')
    steps, torques = done['states_published'], done['torques_received']
    assert steps == 4001 and torques == steps, plant.output()[-1500:]
    ctrl.stop()
    out = ctrl.output()
    assert harness.summary(ctrl.ros_log_dir, 'adaptive_controller')['states_lost'] == 0, \
        out[-1500:]
    # the bridge survived both and serves a new client
    assert bridge.running(), bridge.output()[-2000:]
    fresh = Client(port)
    assert fresh.wait(lambda c: c.find_op('serverInfo'), 10.0)
    fresh.send('getParameters', parameterNames=['/foxglove_bridge.port'], id='p')
    reply = fresh.wait(lambda c: c.find_op('parameterValues', id='p'), 20.0)
    assert reply and reply['parameters'][0]['value'] == 0
    fresh.close()
    slow.abort()
    assert bridge.stop() == 0, bridge.output()[-2000:]
    # each dropped client is one log line, not one per message still queued for it
    errors = re.findall(r'Error (?:sending message to|receiving from) client (\S+): ',
                        bridge.output())
    per_client = {a: errors.count(a) for a in errors}
    assert per_client and set(per_client.values()) == {1}, (per_client, bridge.output()[-3000:])
    assert re.search(r'; \d+ repeated client errors not logged', bridge.output())


@pytest.mark.ros
def test_bad_parameter_stops_start_up_naming_it(launch):
    bridge = launch('foxglove_bridge', '--ros-args', '-p', 'robot:=no_such_arm',
                    '-p', 'port:=0', name='foxglove_bridge')
    assert bridge.wait(60) == 2, bridge.output()
    assert "parameter 'robot'" in bridge.output() and 'Traceback' not in bridge.output()
    bridge = launch('foxglove_bridge', '--ros-args', '-p', 'topics.exclude:=["("]',
                    '-p', 'port:=0', name='foxglove_bridge')
    assert bridge.wait(60) == 2, bridge.output()
    assert "parameter 'topics.exclude'" in bridge.output(), bridge.output()


# --- the shipped layout -------------------------------------------------------------------------

def test_shipped_layout_is_the_generated_one_and_reads_served_topics():
    from pathlib import Path

    from adaptive_control.foxglove import layout
    from adaptive_control.config.files import load_params
    shipped = Path(__file__).resolve().parents[1] / 'config' / 'foxglove' / \
        'adaptive_control.json'
    doc = json.loads(shipped.read_text())
    values = load_params(None, 'adaptive_controller')
    assert doc == json.loads(json.dumps(layout.build(values['model.theta'],
                                                     len(values['joints'])))), \
        'regenerate: python -m adaptive_control.foxglove.layout > ' + str(shipped)
    config = doc['configById']
    ids = layout.panel_ids(doc['layout'])
    assert sorted(ids) == sorted(config)
    kinds = {i.split('!')[0] for i in ids}
    assert {'Plot', '3D', 'StateTransitions', 'DiagnosticSummary', 'Parameters',
            'CallService', 'RawMessages'} <= kinds
    served = {*CONTROL_TOPICS, '/rosout', '/parameter_events', '/robot_description', '/tf',
              layout.Q_TILDE_TOPIC, layout.VISUAL_DESCRIPTION}
    theta = [float(v) for v in values['model.theta']]
    constants = []
    for key, panel in config.items():
        for path in panel.get('paths', []):
            value = path['value']
            try:
                constants.append(float(value))
                continue
            except ValueError:
                pass
            topic = re.match(r'(/[A-Za-z0-9_/]+)', value).group(1)
            assert topic in served, (key, value)
    assert sorted(constants) == sorted(theta)
    q = [p['value'] for p in config['Plot!q_tilde']['paths']]
    assert q == [f'{layout.Q_TILDE_TOPIC}.q_tilde_deg[{i}]' for i in range(2)]
    # rho is the Arteaga-Tang signal right after s_1 .. s_n
    from adaptive_control.laws.arteaga_tang import ArteagaTang
    names = ArteagaTang._signal_names(2, 9)
    assert config['Plot!rho']['paths'][0]['value'].endswith(f'data[{names.index("rho")}]')
    layers = config['3D!arm']['layers']
    assert {la['framePrefix'] for la in layers.values() if la['layerId'] == 'foxglove.Urdf'} \
        == {'', 'desired/'}
    assert all(la['topic'] == layout.VISUAL_DESCRIPTION for la in layers.values()
               if la['layerId'] == 'foxglove.Urdf')
    script = doc['userNodes']['q_tilde']['sourceCode']
    assert '"/joint_states", "/adaptive_controller/reference"' in script
    assert f'export const output = "{layout.Q_TILDE_TOPIC}"' in script
    status = config['StateTransitions!safety']['paths'][0]['value']
    assert layout.SAFETY_STATUS in status and '{key=="state"}' in status


@pytest.mark.ros
@pytest.mark.slow
def test_bringup_runs_the_bridge_beside_the_nodes(launch, tmp_path):
    """``adaptive-control bringup --foxglove PORT``: the bridge serves the run, all exit 0."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    logs = tmp_path / 'bringup_logs'
    proc = launch('adaptive-control', 'bringup', '--mode', 'lockstep', '--duration', '2.0',
                  '--foxglove', str(port), '--log-dir', str(logs), '--quiet', name='bringup')
    code = proc.wait(120)
    out = proc.output()
    assert code == 0, out[-3000:]
    assert f'ws://127.0.0.1:{port}' in out and 'foxglove_bridge 0' in out, out[-2000:]
    bridge = (logs / 'foxglove_bridge.log').read_text()
    assert f'ws://127.0.0.1:{port}' in bridge
    assert '/joint_states: serving sensor_msgs/msg/JointState' in bridge, bridge[-2000:]
    assert 'robot from /robot_description: joints joint1, joint2' in bridge, bridge[-2000:]
    assert re.search(r'forwarded [1-9]\d* messages', bridge), bridge[-2000:]
