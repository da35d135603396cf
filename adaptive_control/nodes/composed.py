r"""``sim_plant`` and ``adaptive_controller`` composed in one process, on one executor.

The same two nodes, topics, parameters and messages as the two executables, but in one
process (ROS 2 composition; in rclpy, several nodes on one executor, as in ros2/examples'
``examples_rclpy_executors/composed.py``). A message between them then crosses no process
boundary: Fast DDS delivers it inside the process, with no socket and no context switch.
Between two processes the bare round trip alone (2 cores, rclpy 7.1 wheels) caps lock-step
below 3000 steps/s with no work at all (``benchmarks/pingpong.py`` measures both). Other
nodes (a recorder, a probe) still see every message on the graph.

The plant drives the loop (its ``run``); the controller's callbacks run inside the plant's
``spin_once`` calls, and when the plant waits for a torque in vain it calls the controller's
:meth:`~adaptive_control.nodes.controller.AdaptiveControllerNode.idle` (states the
EventsExecutor missed are taken, the watchdog is checked). When the plant is
done (``duration``) the process exits with the plant's code; SIGINT/SIGTERM stop both nodes
cleanly (exit 0).

Usage (parameters as for the two nodes: a params file's node sections apply to each node,
``/**`` to both; a ``-p`` override applies to both nodes, so give node-specific values in a
params file)::

    ros2 run adaptive_control composed --ros-args --params-file config/paper.yaml \
        --params-file my_plant.yaml          # e.g. sim_plant: {ros__parameters: {mode: lockstep}}
"""
from __future__ import annotations

import sys

from .common import run_node_with_loop

NODE_NAMES = ('adaptive_controller', 'sim_plant')


def main(args=None) -> int:
    """Entry point of the ``composed`` executable."""
    from sim_plant.node import SimPlantNode

    from .controller import AdaptiveControllerNode

    nodes: dict = {}

    def controller():
        nodes['controller'] = AdaptiveControllerNode()
        return nodes['controller']

    def plant():
        node = SimPlantNode()
        node.idle_hooks.append(nodes['controller'].idle)
        return node

    return run_node_with_loop([controller, plant], args, node_name=NODE_NAMES, graceful=True)


if __name__ == '__main__':
    sys.exit(main())
