<?xml version="1.0"?>
<!--
  A small 6-joint hobby arm of the SO-100 / SO-101 scale, inertial only, written for the tests
  (not the vendor's URDF): base yaw, shoulder pitch, elbow pitch, wrist pitch, wrist roll and
  a gripper jaw, driven by ~2 N m hobby servos. Link masses 0.03 - 0.2 kg (a servo of the
  STS3215 class is ~55 g), lengths 0.05 - 0.13 m; inertias of solid boxes of those sizes about
  their centres of mass. The wrist roll and jaw are the light, small-inertia end of the chain
  where a gain scaled for the arm's heavier joints chatters.
-->
<robot name="small_arm">
  <link name="base"/>
  <joint name="shoulder_pan" type="revolute">
    <parent link="base"/><child link="shoulder"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="2.9" velocity="4.7"/>
    <dynamics damping="0.02" friction="0.02"/>
  </joint>
  <link name="shoulder">
    <inertial><origin xyz="0 0 0.02" rpy="0 0 0"/><mass value="0.2"/>
      <inertia ixx="1.1e-4" iyy="1.1e-4" izz="6.0e-5" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder"/><child link="upper_arm"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" effort="2.9" velocity="4.7"/>
    <dynamics damping="0.02" friction="0.02"/>
  </joint>
  <link name="upper_arm">
    <inertial><origin xyz="0.0 0 0.056" rpy="0 0 0"/><mass value="0.13"/>
      <inertia ixx="1.5e-4" iyy="1.5e-4" izz="1.6e-5" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="elbow_flex" type="revolute">
    <parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="0.0 0 0.113" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="1.6" effort="2.9" velocity="4.7"/>
    <dynamics damping="0.02" friction="0.02"/>
  </joint>
  <link name="forearm">
    <inertial><origin xyz="0.0 0 0.065" rpy="0 0 0"/><mass value="0.11"/>
      <inertia ixx="1.7e-4" iyy="1.7e-4" izz="1.2e-5" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wrist_flex" type="revolute">
    <parent link="forearm"/><child link="wrist"/>
    <origin xyz="0.0 0 0.135" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.7" upper="1.7" effort="2.9" velocity="4.7"/>
    <dynamics damping="0.02" friction="0.02"/>
  </joint>
  <link name="wrist">
    <inertial><origin xyz="0.0 0 0.025" rpy="0 0 0"/><mass value="0.07"/>
      <inertia ixx="2.0e-5" iyy="2.0e-5" izz="8.0e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wrist_roll" type="revolute">
    <parent link="wrist"/><child link="gripper"/>
    <origin xyz="0.0 0 0.05" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.7" upper="2.7" effort="2.9" velocity="4.7"/>
    <dynamics damping="0.02" friction="0.02"/>
  </joint>
  <link name="gripper">
    <inertial><origin xyz="0.008 0 0.03" rpy="0 0 0"/><mass value="0.06"/>
      <inertia ixx="1.5e-5" iyy="1.5e-5" izz="6.0e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="gripper_jaw" type="revolute">
    <parent link="gripper"/><child link="jaw"/>
    <origin xyz="0.015 0 0.03" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="1.7" effort="2.9" velocity="4.7"/>
    <dynamics damping="0.02" friction="0.02"/>
  </joint>
  <link name="jaw">
    <inertial><origin xyz="0.0 0 0.025" rpy="0 0 0"/><mass value="0.03"/>
      <inertia ixx="6.0e-6" iyy="6.0e-6" izz="1.0e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
</robot>
