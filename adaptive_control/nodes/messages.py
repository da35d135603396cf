"""The controller's outgoing per-sample messages, laid out once and refilled (ROS messages only).

Building a message costs about as much as publishing it, and so does handing rclpy a Python
list: a ``float64[]`` field's setter stores ``array.array('d', value)`` whatever it is given
(and with ``ROS_PYTHON_CHECK_FIELDS=1`` first checks every element of a list in Python, but
takes an ``array('d')`` as it is), and the publish copies an ``array('d')`` with one
``memcpy``. So each message here is built once with its layout (labels and dimensions) or its
joint names, and per sample only its numbers are set, as an ``array('d')`` made in C from the
values (:func:`float64s`): no per-sample list of ``p`` floats, no new message.
``benchmarks/bench_node.py`` measures the node's per-sample work with them.

The contents are those of the messages the node published before (labels, order, values):
``test/test_nodes_lockstep.py`` compares every sample with the offline simulator.

:class:`Decimator` says which samples publish the ``~/internals`` and ``~/theta_hat`` streams
(``publish.internals_every``, ``publish.theta_hat_every``: every N-th answered state, the
first one included).
"""
from __future__ import annotations

from array import array
from typing import Sequence

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .common import labelled_layout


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


class LabelledArray:
    """A ``std_msgs/Float64MultiArray`` with its labelled layout built once.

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

    def fill(self, values) -> Float64MultiArray:
        """Set the data to ``values`` (as many as labels) and return the message.

        Raises
        ------
        ValueError
            If the number of values differs from the number of labels (the layout would
            mislabel them); the message keeps its previous data.
        """
        data = float64s(values)
        if len(data) != self.size:
            raise ValueError(f'{len(data)} values for the {self.size} labels '
                             f'{self._shown()} of this message')
        self.msg.data = data
        return self.msg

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
                    fault: bool) -> Float64MultiArray:
        """Set the data of one sample and return the message (see :meth:`LabelledArray.fill`)."""
        data = float64s(signals)
        data.append(t)
        data.append(dt)
        data.append(compute_s)
        data.extend(float64s(tau_cmd))
        data.append(1.0 if fault else 0.0)
        if len(data) != self.size:
            raise ValueError(f'{len(data) - 4 - self.n_joints} signals and '
                             f'{len(tau_cmd)} demands for the internals of '
                             f'{len(self.signal_names)} signals and {self.n_joints} joints')
        self.msg.data = data
        return self.msg


class ReferenceMessage:
    """``~/reference`` (sensor_msgs/JointState): position = q_d, velocity = q_d_dot,
    effort = q_d_ddot, at the stamp of the state it answers; the names set once.
    """

    def __init__(self, joint_names: Sequence[str]):
        self.msg = JointState()
        self.set_joint_names(joint_names)

    def set_joint_names(self, joint_names: Sequence[str]) -> None:
        self.joint_names = [str(n) for n in joint_names]
        self.msg.name = self.joint_names

    def fill(self, stamp, q_d, q_d_dot, q_d_ddot) -> JointState:
        """Set the stamp (a ``builtin_interfaces/Time``) and the reference; return the message.

        Raises
        ------
        ValueError
            If an array's length differs from the number of joints (nothing is changed).
        """
        n = len(self.joint_names)
        pos, vel, acc = float64s(q_d), float64s(q_d_dot), float64s(q_d_ddot)
        if not len(pos) == len(vel) == len(acc) == n:
            raise ValueError(f'reference of {len(pos)}, {len(vel)}, {len(acc)} values for the '
                             f'{n} joints {self.joint_names}')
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
