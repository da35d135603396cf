"""A bare rclpy echo node: the floor the controller's loop cost is measured against.

It stands where ``adaptive_controller`` stands in the graph -- subscribes ``joint_states``
(sensor_msgs/JointState), publishes ``joint_torques`` (std_msgs/Float64MultiArray, one value
per joint of the state, labelled ``tau_<joint>`` as the controller labels them) once per state
-- with the controller's QoS (reader :data:`QOS_CONTROL`,
reliable KEEP_LAST 10; writer ``QOS_PUBLISH``, reliable KEEP_LAST 1000) and executor
(EventsExecutor driven by the same ``spin_once`` loop,
:func:`adaptive_control.nodes.common.run_node_with_loop`), and no maths: no law, no
trajectory, no validation, no extra topics. What the 1 kHz loop costs with it is what rclpy
and Fast DDS cost; the controller's numbers minus these are what the control code adds.

The torque it sends back encodes the stamp of the state it answers, so that a probe can tell
from the plant's ``effort`` (the torque applied) exactly which answer the plant integrated::

    tau[0] = stamp.nanosec * 1e-9      (in [0, 1) N m)
    tau[1] = stamp.sec * 1e-3          (0.001 N m per simulated second)
    tau[2:] = 0

Both are far inside the actuator limits, so saturation keeps them distinct.

Usage (not an installed executable: run it with the package's interpreter)::

    python benchmarks/echo_node.py [--ros-args -r joint_states:=... -r __node:=...]
"""
from __future__ import annotations

import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from adaptive_control.nodes import common
from adaptive_control.nodes.common import QOS_CONTROL, labelled_layout, run_node_with_loop

#: the controller's writer QoS (``QOS_PUBLISH`` where the package defines it)
QOS_TORQUE = getattr(common, 'QOS_PUBLISH', QOS_CONTROL)

NODE_NAME = 'echo'


def encode_stamp(sec: int, nanosec: int) -> tuple[float, float]:
    """Return the torque the echo node answers a state stamped ``(sec, nanosec)`` with."""
    return (nanosec * 1e-9, sec * 1e-3)


class EchoNode(Node):
    """JointState in, Float64MultiArray out, nothing in between (see the module docstring)."""

    def __init__(self):
        super().__init__(NODE_NAME)
        self.torque_pub = self.create_publisher(Float64MultiArray, 'joint_torques', QOS_TORQUE)
        self.state_sub = self.create_subscription(JointState, 'joint_states', self._on_state,
                                                  QOS_CONTROL)
        self._names = None
        self._layout = None
        self._zeros: list[float] = []
        self.answered = 0

    def _on_state(self, msg: JointState) -> None:
        if msg.name != self._names:       # the first state (or another arm): its joints
            self._names = list(msg.name)
            self._layout = labelled_layout([f'tau_{j}' for j in self._names])
            self._zeros = [0.0] * max(0, len(self._names) - 2)
        stamp = msg.header.stamp
        self.torque_pub.publish(Float64MultiArray(
            layout=self._layout, data=[stamp.nanosec * 1e-9, stamp.sec * 1e-3, *self._zeros]))
        self.answered += 1

    def close(self) -> None:
        # print, not the ROS logger: after SIGINT the context (and /rosout) is already gone
        print(f'[echo] answered {self.answered} states', flush=True)


def main(args=None) -> int:
    """Entry point: ``python benchmarks/echo_node.py [--ros-args ...]``."""
    return run_node_with_loop(EchoNode, args, node_name=NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
