"""sim_plant + adaptive_controller (+ recorder) on a full ROS 2 install.

    ros2 launch adaptive_control bringup.launch.py                      # lock-step, 10 s, exits
    ros2 launch adaptive_control bringup.launch.py mode:=realtime duration:=0   # until Ctrl-C
    ros2 launch adaptive_control bringup.launch.py law:=tomei record:=/tmp/bag composed:=true
    ros2 launch adaptive_control bringup.launch.py robot:=panda plant:=mujoco
    ros2 launch adaptive_control bringup.launch.py discovery:=subnet    # see docs/multi-host.md
    ros2 launch adaptive_control bringup.launch.py foxglove:=8765       # + the Foxglove bridge

The same graph as ``adaptive-control bringup`` (the PyPI install has no ``ros2 launch``).
``ros2 launch adaptive_control bringup.launch.py --show-args`` lists the arguments. When the
plant has run ``duration`` simulated seconds it exits and the launch shuts down (SIGINT to the
other nodes; the recorder closes its bag).

This file only turns :func:`adaptive_control.launch_config.bringup_processes` into ``Node``
actions: which processes run, with which params file and which per-node overrides, is
decided (and tested) there. Its ROS arguments carry the params file *and* the overrides
(``-p node:name:=value`` after the file), so pass no ``parameters=`` here: launch_ros would
write them under ``/**`` after the ROS arguments, where the node's own section of the file
wins (``law:=tomei`` was once silently ignored that way).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from adaptive_control.launch_config import LAUNCH_ARGUMENTS, PACKAGE, bringup_processes


def _processes(context):
    """Node actions for the launch arguments' values (run at launch time)."""
    values = {a.name: LaunchConfiguration(a.name).perform(context) for a in LAUNCH_ARGUMENTS}
    actions = []
    for process in bringup_processes(**values):
        node = Node(package=PACKAGE, executable=process.executable, name=process.name,
                    output='screen', ros_arguments=process.ros_arguments,
                    additional_env=dict(process.env))
        actions.append(node)
        if process.ends_launch:
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=node,
                on_exit=[EmitEvent(event=Shutdown(reason=f'{process.executable} finished'))])))
    return actions


def generate_launch_description():
    """Declare the launch arguments; the nodes follow from their values."""
    return LaunchDescription(
        [DeclareLaunchArgument(a.name, default_value=a.default, description=a.description)
         for a in LAUNCH_ARGUMENTS]
        + [OpaqueFunction(function=_processes)])
