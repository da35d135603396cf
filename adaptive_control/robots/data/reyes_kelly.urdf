<?xml version="1.0"?>
<!--
  The Reyes-Kelly two-link direct-drive arm of CICESE (F. Reyes and R. Kelly, 2001), the plant of
  Arteaga & Tang (IEEE TAC 47(7), 2002), as an inertial-only URDF (no visual, no collision).

  Sources (SPEC.md section 2, "physical meaning"): the CICESE arm's data
    m1 = 23.902 kg, l1 = 0.45 m, lc1 = 0.091 m, I1 = 1.266 kg m^2,
    m2 = 3.880 kg,              lc2 = 0.048 m, I2 = 0.093 kg m^2,
  with I1, I2 the moments of inertia of the links about their centres of mass, about the joint
  axis. Through t1 = m1 lc1^2 + m2 (l1^2 + lc2^2) + I1 + I2, t2 = m2 l1 lc2, t3 = m2 lc2^2 + I2,
  t4 = g (m1 lc1 + m2 l1), t5 = g m2 lc2 (g = 9.81) they give the paper's nominal t1..t5 to 0.2 %.

  Geometry: angles from the downward vertical. At q = 0 both links hang along -z; both joints
  turn about +y, so the arm moves in the x-z plane and gravity (-z) lies in that plane.
  Joints are continuous (no position limit), as the closed-form model has none.

  Inertia about the centre of mass: iyy (the joint axis) = I1, I2. The other two principal
  moments do not act on motion in the plane; they are chosen rod-like so that the triangle
  inequality of the principal moments holds (MuJoCo requires it): ixx = iyy = I (the two axes
  across the link), izz = I / 10 (about the link's own axis); any 0 < izz <= 2 I would do.

  Friction, <dynamics damping friction> (viscous N m s/rad, Coulomb N m): SPEC 2's
  theta_6, theta_7 (damping 2.288, 0.175) and theta_8, theta_9 (friction 7.6095, 1.734);
  theta_8 = 7.6095 is fixed by the paper (M_8 = 10 theta_8 = 76.095), theta_6, theta_7, theta_9
  are reconstructions (SPEC 9).

  Limits: effort = actuator torque limits of the real arm, 150 N m (joint 1) and 15 N m
  (joint 2) (SPEC 2). velocity = "0": not known; URDF requires the attribute, and
  adaptive_control reads 0 as "no limit given" (inf).
-->
<robot name="reyes_kelly">
  <link name="base_link"/>

  <joint name="joint1" type="continuous">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="150" velocity="0"/>
    <dynamics damping="2.288" friction="7.6095"/>
  </joint>

  <link name="link1">
    <inertial>
      <!-- centre of mass lc1 = 0.091 m down the link; m1 = 23.902 kg; I1 = 1.266 kg m^2 -->
      <origin xyz="0 0 -0.091" rpy="0 0 0"/>
      <mass value="23.902"/>
      <inertia ixx="1.266" iyy="1.266" izz="0.1266" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <!-- l1 = 0.45 m: joint 2 at the end of link 1 -->
    <origin xyz="0 0 -0.45" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="15" velocity="0"/>
    <dynamics damping="0.175" friction="1.734"/>
  </joint>

  <link name="link2">
    <inertial>
      <!-- centre of mass lc2 = 0.048 m down the link; m2 = 3.880 kg; I2 = 0.093 kg m^2 -->
      <origin xyz="0 0 -0.048" rpy="0 0 0"/>
      <mass value="3.880"/>
      <inertia ixx="0.093" iyy="0.093" izz="0.0093" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
</robot>
