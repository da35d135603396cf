"""The controller's outgoing per-sample messages, laid out once and refilled (ROS messages only).

Per sample, building a message and handing it to rclpy costs about as much as the DDS write:
rclpy converts the Python message to a C one (every label string and joint name again) and
the middleware serialises it. But of these messages only the numbers (and the reference's
stamp) change from one sample to the next. So each message here is built once, with its
layout (labels and dimensions) or its joint names, and serialised once (CDR, as rclpy would):
per sample only the bytes of the numbers are put between the constant bytes around them, and
the result is published as a serialised message (``Publisher.publish(bytes)``). The bytes are
checked against ``rclpy.serialization.serialize_message`` of a message with the same contents
when the builder is made (two sets of values): the same bytes, or (the serialiser leaves
alignment padding as it finds it in its buffer, so two serialisations of one message may
differ there) the same length and the same message read back. If not (another middleware's
encoding), the builder publishes the message object instead, refilled from an ``array('d')``
(a ``float64[]`` setter stores ``array.array('d', value)`` whatever it is given; with
``ROS_PYTHON_CHECK_FIELDS=1`` it checks a list element by element, an ``array('d')`` not).
Either way: no per-sample list of ``p`` floats, no new message.

The contents are those of the messages the node published before (labels, order, values):
``test/test_nodes_messages.py`` compares the bytes with those of a message built as before,
``test/test_nodes_lockstep.py`` every sample with the offline simulator.
``benchmarks/bench_node.py`` measures the node's per-sample work.

:class:`Decimator` says which samples publish the ``~/internals`` and ``~/theta_hat`` streams
(``publish.internals_every``, ``publish.theta_hat_every``: every N-th answered state, the
first one included).
"""
from __future__ import annotations

import struct
from array import array
from typing import Sequence

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .common import labelled_layout

_STAMP = struct.Struct('<iI')
_ndarray = np.ndarray
_F64 = np.dtype(np.float64)


def float64s(values) -> array:
    """Return ``values`` as an ``array('d')`` (what rclpy stores for a ``float64[]`` field).

    A float64 numpy array is copied as bytes (one ``memcpy``); any other sequence of numbers
    is converted in C by ``array('d', values)``.
    """
    if isinstance(values, np.ndarray):
        if values.dtype == np.float64:
            return array('d', values.tobytes())
        return array('d', values.astype(np.float64).tobytes())
    return array('d', values)


def _same_message(ser: bytes, reference: bytes, msg_type) -> bool:
    """Whether the serialised ``ser`` is ``reference`` (``serialize_message``'s) but for padding.

    The CDR serialiser leaves the alignment padding (after a string, before the next 4- or
    8-byte field) as it finds it in a fresh buffer: two serialisations of one message may
    differ there, in bytes no reader looks at. So: as long, and the same message read back.
    """
    if ser == reference:
        return True
    return (len(ser) == len(reference)
            and deserialize_message(ser, msg_type) == deserialize_message(reference, msg_type))


def _markers(n: int, k: int) -> list[float]:
    """``n`` distinct numbers (set ``k``), found again by their bytes in a serialised message."""
    return [float(1000 * k + i) + 0.125 * (k + 1) for i in range(n)]


class LabelledArray:
    """A ``std_msgs/Float64MultiArray`` of fixed size with its labelled layout built once.

    :meth:`fill` returns what to publish: the serialised message (``bytes``; see the module
    docstring), or :attr:`msg` refilled when the serialisation could not be verified
    (:attr:`raw` is False then).

    Parameters
    ----------
    labels : sequence of str
        The entries' names (:func:`~adaptive_control.nodes.common.labelled_layout`).
    mark : str, optional
        The label of a second, empty layout dimension (e.g. the watchdog's safe torque).
    """

    def __init__(self, labels: Sequence[str], mark: str | None = None):
        self.labels = tuple(labels)
        self.size = len(self.labels)
        layout = labelled_layout(self.labels)
        if mark is not None:
            layout.dim.append(MultiArrayDimension(label=mark, size=0, stride=0))
        self.msg = Float64MultiArray(layout=layout)
        self._prefix = None
        self.raw = self._verify_raw()

    def _verify_raw(self) -> bool:
        """Find the constant bytes before the data; check them on two sets of values."""
        n = self.size
        if n == 0:
            return False
        probe = Float64MultiArray(layout=self.msg.layout)
        probe.data = array('d', _markers(n, 0))
        ser = serialize_message(probe)
        data = probe.data.tobytes()
        if not ser.endswith(data):
            return False
        self._prefix = ser[:-len(data)]
        probe = Float64MultiArray(layout=self.msg.layout)   # a new message, a new buffer
        probe.data = array('d', _markers(n, 1))
        if not _same_message(self._prefix + probe.data.tobytes(), serialize_message(probe),
                             Float64MultiArray):
            self._prefix = None
            return False
        return True

    def _check_size(self, data: array) -> None:
        if len(data) != self.size:
            raise ValueError(f'{len(data)} values for the {self.size} labels '
                             f'{self._shown()} of this message')

    def _out(self, data: array):
        if self.raw:
            return self._prefix + data.tobytes()
        self.msg.data = data
        return self.msg

    def fill(self, values):
        """Return the message with data ``values`` (as many as labels), to publish.

        Raises
        ------
        ValueError
            If the number of values differs from the number of labels (the layout would
            mislabel them); nothing is changed.
        """
        data = float64s(values)
        self._check_size(data)
        return self._out(data)

    def _shown(self) -> str:
        labels = list(self.labels)
        return str(labels) if len(labels) <= 8 else f'[{labels[0]!r} .. {labels[-1]!r}]'


class InternalsMessage(LabelledArray):
    """``~/internals``: the law's signals, then ``stamp, dt, compute_time, tau_cmd_1 .. n, fault``.

    Parameters
    ----------
    signal_names : sequence of str
        ``law.signal_names``.
    n_joints : int
        The number of entries of the law's demand ``tau_cmd``.
    """

    TAIL = ('stamp', 'dt', 'compute_time')

    def __init__(self, signal_names: Sequence[str], n_joints: int):
        super().__init__(tuple(signal_names) + self.TAIL
                         + tuple(f'tau_cmd_{i + 1}' for i in range(n_joints)) + ('fault',))
        self.signal_names = tuple(signal_names)
        self.n_joints = int(n_joints)

    def fill_sample(self, signals, t: float, dt: float, compute_s: float, tau_cmd,
                    fault: bool):
        """Return the message of one sample, to publish (see :meth:`LabelledArray.fill`)."""
        data = float64s(signals)
        data.append(t)
        data.append(dt)
        data.append(compute_s)
        data.extend(float64s(tau_cmd))
        data.append(1.0 if fault else 0.0)
        if len(data) != self.size:
            raise ValueError(f'{len(data) - 4 - len(tau_cmd)} signals and '
                             f'{len(tau_cmd)} demands for the internals of '
                             f'{len(self.signal_names)} signals and {self.n_joints} joints')
        return self._out(data)


class ReferenceMessage:
    """``~/reference`` (sensor_msgs/JointState) with the joint names set once.

    position = q_d, velocity = q_d_dot, effort = q_d_ddot, at the stamp of the state it
    answers.

    :meth:`fill` returns the serialised message (``bytes``), or :attr:`msg` refilled when the
    serialisation could not be verified (:attr:`raw` False; see the module docstring).
    """

    def __init__(self, joint_names: Sequence[str]):
        self.msg = JointState()
        self.set_joint_names(joint_names)

    def set_joint_names(self, joint_names: Sequence[str]) -> None:
        """Set the names (the message's constant bytes are found again)."""
        self.joint_names = [str(n) for n in joint_names]
        self.msg.name = self.joint_names
        self._parts = None
        self.raw = self._verify_raw()

    def _serialize(self, sec, nanosec, pos, vel, acc) -> bytes:
        head, mid1, mid2, mid3 = self._parts
        return b''.join((head, _STAMP.pack(sec, nanosec), mid1, pos.tobytes(), mid2,
                         vel.tobytes(), mid3, acc.tobytes()))

    def _verify_raw(self) -> bool:
        """Find the constant bytes around stamp and arrays; check them on two samples."""
        n = len(self.joint_names)
        if n == 0:
            return False
        probe = JointState(name=self.joint_names)
        probe.header.stamp.sec, probe.header.stamp.nanosec = 0x01020304, 0x05060708
        arrays = [array('d', _markers(n, k)) for k in (0, 1, 2)]
        probe.position, probe.velocity, probe.effort = arrays
        ser = serialize_message(probe)
        stamp = _STAMP.pack(probe.header.stamp.sec, probe.header.stamp.nanosec)
        at = [ser.find(stamp)] + [ser.find(a.tobytes()) for a in arrays]
        if min(at) < 0 or at != sorted(at):
            return False
        ends = [at[0] + len(stamp)] + [i + 8 * n for i in at[1:]]
        if ends[-1] != len(ser):
            return False
        self._parts = (ser[:at[0]], ser[ends[0]:at[1]], ser[ends[1]:at[2]],
                       ser[ends[2]:at[3]])
        probe = JointState(name=self.joint_names)        # a new message, a new buffer
        probe.header.stamp.sec, probe.header.stamp.nanosec = 7, 999_999_999
        probe.position, probe.velocity, probe.effort = (
            array('d', _markers(n, k)) for k in (3, 4, 5))
        if not _same_message(self._serialize(7, 999_999_999, probe.position, probe.velocity,
                                             probe.effort), serialize_message(probe),
                             JointState):
            self._parts = None
            return False
        return True

    def fill(self, stamp, q_d, q_d_dot, q_d_ddot):
        """Return the message with the stamp (``builtin_interfaces/Time``) and the reference.

        Raises
        ------
        ValueError
            If an array's length differs from the number of joints (nothing is changed).
        """
        n = len(self.joint_names)
        if self.raw and q_d.__class__ is q_d_dot.__class__ is q_d_ddot.__class__ is _ndarray \
                and q_d.dtype is q_d_dot.dtype is q_d_ddot.dtype is _F64 \
                and q_d.shape == q_d_dot.shape == q_d_ddot.shape == (n,):
            # float64 vectors (the trajectories' references): their bytes as they are
            return self._serialize(stamp.sec, stamp.nanosec, q_d, q_d_dot, q_d_ddot)
        pos, vel, acc = float64s(q_d), float64s(q_d_dot), float64s(q_d_ddot)
        if not len(pos) == len(vel) == len(acc) == n:
            raise ValueError(f'reference of {len(pos)}, {len(vel)}, {len(acc)} values for the '
                             f'{n} joints {self.joint_names}')
        if self.raw:
            return self._serialize(stamp.sec, stamp.nanosec, pos, vel, acc)
        msg = self.msg
        msg.header.stamp = stamp
        msg.position = pos
        msg.velocity = vel
        msg.effort = acc
        return msg


class Decimator:
    """Say which calls are due: the first, then every ``every``-th (``every >= 1``)."""

    def __init__(self, every: int = 1):
        self._left = 1
        self.every = 1
        self.set_every(every)

    def set_every(self, every: int) -> None:
        """Change the period; the next due call comes at most ``every`` calls later."""
        every = int(every)
        if every < 1:
            raise ValueError(f'decimation must be a positive integer, got {every}')
        self.every = every
        self._left = min(self._left, every)

    def due(self) -> bool:
        """Count one call; return whether it is due."""
        self._left -= 1
        if self._left <= 0:
            self._left = self.every
            return True
        return False
