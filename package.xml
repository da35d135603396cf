<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>adaptive_control</name>
  <version>0.1.0</version>
  <description>
    Adaptive tracking control of robot arms: the Arteaga-Tang (2002) law and the Yao-Tomizuka
    (1994) and Tomei (1999) laws it is compared with, on the Reyes-Kelly two-link direct-drive
    arm; a simulated plant, a 1 kHz controller node, MCAP recording, replay and comparison.
  </description>
  <maintainer email="adaptive-control@example.org">adaptive_control developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every run-time dependency, by rosdep key (rosdep install: see the README).
       A package without a rosdep key is named in a comment that starts with "pip:" instead;
       test/test_packaging.py checks that every import of the package is declared here. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <!-- goals: ~/joint_trajectory (trajectory_msgs) and ~/follow_joint_trajectory
       (control_msgs; a pip install builds it into the venv: tools/build_interfaces.sh) -->
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <!-- the controller is a managed (lifecycle) node: rclpy.lifecycle's services and states -->
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/bringup.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- MCAP (rosbag2) bags: the recorder, replay, `bag` and `compare`. The key installs the
       pip package mcap-ros2-support, which depends on mcap. -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- pip: mcap (imported directly; no rosdep key; comes with mcap-ros2-support) -->
  <!-- Robot models from a URDF: Pinocchio (ros-jazzy-pinocchio, Python module pinocchio)
       and MuJoCo (the key installs the pip package mujoco). -->
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <!-- optional: the compiled regressors of a URDF arm (CasADi generates C; the key installs
       the pip package casadi; without it, or without a C compiler, Pinocchio runs them) -->
  <exec_depend>casadi-pip</exec_depend>
  <!-- optional: compiles the 1 kHz kernels (same results without it, slower) -->
  <exec_depend>python3-numba</exec_depend>
  <!-- the studies on a dask.distributed cluster (adaptive-control study, option dask) -->
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <!-- llvmlite (imported with numba in adaptive_control/jit.py): no rosdep key; a
       dependency of numba, installed with python3-numba -->
  <!-- pip: foxglove-sdk (the WebSocket server of the foxglove_bridge node, Python module
       foxglove; no rosdep key) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-psutil</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <!-- test/test_trajectory_server.py: the action goal states -->
  <test_depend>action_msgs</test_depend>
  <!-- the WebSocket client of test/test_foxglove_bridge.py -->
  <test_depend>python3-websockets</test_depend>
  <!-- the style checks ROS packages run (ament_flake8 / ament_pep257), as plain pytest tests -->
  <test_depend>python3-flake8</test_depend>
  <test_depend>pydocstyle</test_depend>
  <!-- pip: pep8-naming (the naming checks of test/test_flake8.py, a flake8 plugin run through
       python -m flake8; no rosdep key) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
