"""sim_plant + adaptive_controller (+ recorder) on a full ROS 2 install.

    ros2 launch adaptive_control bringup.launch.py mode:=lockstep law:=arteaga_tang \\
        duration:=10.0 params_file:=/path/to/paper.yaml record:=/path/to/bag

The same graph as ``adaptive-control bringup`` (the PyPI install has no ``ros2 launch``).
When the plant has run ``duration`` simulated seconds it exits and the launch shuts down
(SIGINT to the other nodes; the recorder closes its bag). ``record`` empty = no recorder.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('adaptive_control'), 'config',
                                  'paper.yaml')
    mode = LaunchConfiguration('mode')
    law = LaunchConfiguration('law')
    duration = LaunchConfiguration('duration')
    params_file = LaunchConfiguration('params_file')
    record = LaunchConfiguration('record')
    recording = PythonExpression(["'", record, "' != ''"])

    plant = Node(
        package='adaptive_control', executable='sim_plant', name='sim_plant', output='screen',
        parameters=[params_file, {
            'mode': mode,
            'duration': ParameterValue(duration, value_type=float),
            # controller + recorder on /joint_states before sample 0 when recording
            'min_subscribers': ParameterValue(
                PythonExpression(['2 if ', recording, ' else 1']), value_type=int),
        }])
    controller = Node(
        package='adaptive_control', executable='controller', name='adaptive_controller',
        output='screen', parameters=[params_file, {'law': law, 'watchdog.mode': mode}])
    recorder = Node(
        package='adaptive_control', executable='recorder', name='recorder', output='screen',
        parameters=[{'output': record}], condition=IfCondition(recording))

    return LaunchDescription([
        DeclareLaunchArgument('mode', default_value='lockstep',
                              description='realtime | lockstep'),
        DeclareLaunchArgument('law', default_value='arteaga_tang',
                              description='arteaga_tang | yao_tomizuka | tomei'),
        DeclareLaunchArgument('duration', default_value='10.0',
                              description='simulated seconds (0 = forever)'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 params file for both nodes'),
        DeclareLaunchArgument('record', default_value='',
                              description='bag directory to record into (empty = none)'),
        recorder,
        controller,
        plant,
        RegisterEventHandler(OnProcessExit(target_action=plant,
                                           on_exit=[EmitEvent(event=Shutdown(
                                               reason='sim_plant finished'))])),
    ])
