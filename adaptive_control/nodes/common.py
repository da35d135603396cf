"""Small pieces every node shares: QoS, labelled array layouts, the spin loop, clean exit.

Facts measured on the PyPI rclpy 7.1 / Fast DDS 2.14 stack that shape this module:
``EventsExecutor.spin()`` hangs, while a ``spin_once`` loop on it holds 1 kHz with ~0.5 ms
round trips; KEEP_LAST depth 1 drops messages at 1 kHz, so every control topic uses depth 10.
"""
from __future__ import annotations

import sys
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

#: QoS of the 1 kHz control topics (joint states, torques, estimates): reliable, depth 10.
QOS_CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

LABEL_SEPARATOR = ','


def labelled_layout(labels: Sequence[str]) -> MultiArrayLayout:
    """A one-dimensional layout whose ``dim[0].label`` lists the entries' names.

    ``dim[0].label = "tau_1,tau_2"``, ``size = stride = len(labels)``; :func:`labels_of`
    reads it back. (std_msgs has no per-entry label, this is the documented convention.)
    """
    n = len(labels)
    return MultiArrayLayout(dim=[MultiArrayDimension(label=LABEL_SEPARATOR.join(labels),
                                                     size=n, stride=n)], data_offset=0)


def labels_of(layout: MultiArrayLayout) -> list[str]:
    """Entry names of a layout made by :func:`labelled_layout` (empty list if none)."""
    if not layout.dim or not layout.dim[0].label:
        return []
    return layout.dim[0].label.split(LABEL_SEPARATOR)


def labelled_array(labels: Sequence[str], values) -> Float64MultiArray:
    """A Float64MultiArray with a :func:`labelled_layout`."""
    msg = Float64MultiArray(layout=labelled_layout(labels))
    msg.data = [float(v) for v in values]
    return msg


def make_executor():
    """The executor every node spins on (EventsExecutor, driven by :func:`spin`)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def spin(node: Node, executor=None, timeout_sec: float = 0.1,
         until: Callable[[], bool] | None = None) -> None:
    """Spin ``node`` with a ``spin_once`` loop until shutdown (or ``until()`` is true)."""
    executor = executor or make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not (until and until()):
            executor.spin_once(timeout_sec=timeout_sec)
    finally:
        executor.remove_node(node)


def run_node(factory: Callable[[], Node], args=None) -> int:
    """``main()`` body of a node: init, build, spin, clean shutdown; exit code 0 on SIGINT.

    ``factory`` may raise ``ValueError`` (bad parameters): the message is printed and the
    exit code is 2.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return code
