<?xml version="1.0"?>
<!--
  Franka Emika Panda (FER), 7 revolute joints: an inertial-only URDF (no visual, no collision,
  no meshes, no xacro) for the adaptive_control models and plants (Pinocchio, MuJoCo).

  Sources (every number below comes from one of these; each group says which):
  [FD]  Franka's own description package, github.com/frankaemika/franka_description,
        commit b299b39d9692bfae795184df32a98ce7778d56af (2025-03-21), files
          robots/fer/kinematics.yaml    joint origins (xyz, rpy)
          robots/fer/inertials.yaml     link masses, centres of mass, inertia tensors
          robots/fer/joint_limits.yaml  position, velocity and effort limits
        and robots/common/franka_arm.xacro (joint axes: all "0 0 1"; link8 = flange,
        fixed 0.107 m along z of link7). The inertia tensors are about the centre of mass,
        in the link frame (inertial rpy = 0 in [FD]). The limits are those of Franka's
        datasheet for the Panda arm (joints 1-4: 87 N m, 2.175 rad/s; joints 5-7: 12 N m,
        2.61 rad/s).
  [GAZ] C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic
        Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters
        Using Penalty-Based Optimization", IEEE RA-L 4(4), 2019; Supplementary material
        (revised version, October 15th 2019), Table III, rows f_v,j and f_c,j of the friction
        model tau_f,j = f_v,j q_dot_j + f_c,j sign(q_dot_j) + f_o,j, column pi_OSI (one-step
        identification). The PDF is pdf/RA-L_2019_PandaDynIdent_SUPPLEMENTARY_MATERIAL.pdf in
        github.com/marcocognetti/FrankaEmikaPandaDynModel, commit
        24d85ce4e648e2e894c832bfeee9b16711eb1a1a.
        <dynamics damping> = f_v,j (N m s/rad), <dynamics friction> = f_c,j (N m). The offsets
        f_o,j have no URDF element and are left out. The pi_OSI column is used, not pi_CLS,
        because pi_CLS has a negative viscous coefficient for joint 6 (f_v,6 = -0.0132);
        pi_OSI's f_v,6 = 1.6128e-4 is kept as published. (Franka's [FD] dynamics.yaml only has
        Gazebo settings, damping 0.003 and friction 0.2 on every joint, not identified values.)

  Correction: the [FD] tensor of link4 violates the triangle inequality of its principal
  moments (eigenvalues 0.00367994, 0.00795554, 0.01273661 kg m^2: 0.00368 + 0.00796 - 0.01274 =
  -0.00110 < 0, i.e. a negative second moment of mass along the third principal axis, which no
  body has; MuJoCo rejects it). It is replaced by the nearest tensor in the Frobenius norm with
  the same principal axes and I1 + I2 - I3 = 1.0e-5 kg m^2: each principal moment moves by
  3.7038e-4 kg m^2 (I1, I2 up, I3 down; eigenvalues 0.00405032, 0.00832592, 0.01236623; a
  change of 4 % of the tensor's norm). Every other tensor, link0 included, is as published and
  positive definite with the triangle inequality met (smallest margin I1 + I2 - I3:
  link7, 1.75e-4 kg m^2; checked with numpy eigenvalues).

  Structure: panda_link0 is the fixed base (its inertial is kept, it moves nothing);
  panda_joint1..7 revolute about z; panda_link8 is the flange frame, a massless link on a
  fixed joint (the Franka Hand is not included: no end effector, no payload).
-->
<robot name="panda">

  <!-- [FD] inertials.yaml, link0 -->
  <link name="panda_link0">
    <inertial>
      <origin xyz="-0.0172 0.0004 0.0745" rpy="0 0 0"/>
      <mass value="2.3966"/>
      <inertia ixx="0.0090" ixy="0.0000" ixz="0.0020" iyy="0.0115" iyz="0.0000" izz="0.0085"/>
    </inertial>
  </link>

  <!-- [FD] inertials.yaml, link1 -->
  <link name="panda_link1">
    <inertial>
      <origin xyz="0.00033 -0.02204 -0.04762" rpy="0 0 0"/>
      <mass value="2.7907"/>
      <inertia ixx="0.01564782655" ixy="0.00000531236" ixz="-0.00003676721"
               iyy="0.01439883526" iyz="-0.00248480843" izz="0.00500443991"/>
    </inertial>
  </link>

  <!-- origin: [FD] kinematics.yaml joint1; limit: [FD] joint_limits.yaml joint1;
       dynamics: [GAZ] Table III pi_OSI f_v,1, f_c,1 -->
  <joint name="panda_joint1" type="revolute">
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.1750" effort="87.0"/>
    <dynamics damping="0.0628" friction="0.2549"/>
  </joint>

  <!-- [FD] inertials.yaml, link2 -->
  <link name="panda_link2">
    <inertial>
      <origin xyz="0.00038 -0.09211 0.01908" rpy="0 0 0"/>
      <mass value="2.5420"/>
      <inertia ixx="0.01662427728" ixy="0.00003086077" ixz="0.00000835940"
               iyy="0.00462501261" iyz="0.00355899830" izz="0.01545124526"/>
    </inertial>
  </link>

  <!-- origin: [FD] kinematics.yaml joint2; limit: [FD] joint_limits.yaml joint2;
       dynamics: [GAZ] Table III pi_OSI f_v,2, f_c,2 -->
  <joint name="panda_joint2" type="revolute">
    <origin xyz="0 0 0" rpy="-1.570796326794897 0 0"/>
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.1750" effort="87.0"/>
    <dynamics damping="0.2088" friction="0.1413"/>
  </joint>

  <!-- [FD] inertials.yaml, link3 -->
  <link name="panda_link3">
    <inertial>
      <origin xyz="0.05152 0.01696 -0.02971" rpy="0 0 0"/>
      <mass value="2.2513"/>
      <inertia ixx="0.00631741992" ixy="0.00097309955" ixz="0.00292525834"
               iyy="0.00866285493" iyz="0.00093469224" izz="0.00657804051"/>
    </inertial>
  </link>

  <!-- origin: [FD] kinematics.yaml joint3; limit: [FD] joint_limits.yaml joint3;
       dynamics: [GAZ] Table III pi_OSI f_v,3, f_c,3 -->
  <joint name="panda_joint3" type="revolute">
    <origin xyz="0 -0.316 0" rpy="1.570796326794897 0 0"/>
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.1750" effort="87.0"/>
    <dynamics damping="0.0361" friction="0.1879"/>
  </joint>

  <!-- [FD] inertials.yaml, link4: origin and mass as published; inertia CORRECTED (see the
       header): published ixx=0.00784585566 ixy=-0.00339591957 ixz=0.00158704074
       iyy=0.00649543136 iyz=-0.00181477884 izz=0.01003079917 -->
  <link name="panda_link4">
    <inertial>
      <origin xyz="-0.05113 0.05825 0.01698" rpy="0 0 0"/>
      <mass value="2.2037"/>
      <inertia ixx="0.00798367719" ixy="-0.00318945356" ixz="0.00131216247"
               iyy="0.00668250959" iyz="-0.00157074079" izz="0.01007627901"/>
    </inertial>
  </link>

  <!-- origin: [FD] kinematics.yaml joint4; limit: [FD] joint_limits.yaml joint4;
       dynamics: [GAZ] Table III pi_OSI f_v,4, f_c,4 -->
  <joint name="panda_joint4" type="revolute">
    <origin xyz="0.0825 0 0" rpy="1.570796326794897 0 0"/>
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.1750" effort="87.0"/>
    <dynamics damping="0.2174" friction="0.3625"/>
  </joint>

  <!-- [FD] inertials.yaml, link5 -->
  <link name="panda_link5">
    <inertial>
      <origin xyz="-0.00005 0.03730 -0.09280" rpy="0 0 0"/>
      <mass value="2.2855"/>
      <inertia ixx="0.02297014781" ixy="-0.00000949345" ixz="-0.00002063156"
               iyy="0.02095060919" iyz="0.00382345782" izz="0.00430606551"/>
    </inertial>
  </link>

  <!-- origin: [FD] kinematics.yaml joint5; limit: [FD] joint_limits.yaml joint5;
       dynamics: [GAZ] Table III pi_OSI f_v,5, f_c,5 -->
  <joint name="panda_joint5" type="revolute">
    <origin xyz="-0.0825 0.384 0" rpy="-1.570796326794897 0 0"/>
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.6100" effort="12.0"/>
    <dynamics damping="0.1021" friction="0.2728"/>
  </joint>

  <!-- [FD] inertials.yaml, link6 -->
  <link name="panda_link6">
    <inertial>
      <origin xyz="0.06572 -0.00371 0.00153" rpy="0 0 0"/>
      <mass value="1.353"/>
      <inertia ixx="0.00087964522" ixy="-0.00021487814" ixz="-0.00011911662"
               iyy="0.00277796968" iyz="0.00001274322" izz="0.00286701969"/>
    </inertial>
  </link>

  <!-- origin: [FD] kinematics.yaml joint6; limit: [FD] joint_limits.yaml joint6;
       dynamics: [GAZ] Table III pi_OSI f_v,6, f_c,6 -->
  <joint name="panda_joint6" type="revolute">
    <origin xyz="0 0 0" rpy="1.570796326794897 0 0"/>
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.6100" effort="12.0"/>
    <dynamics damping="0.00016128" friction="0.1529"/>
  </joint>

  <!-- [FD] inertials.yaml, link7 (the arm's last link, without hand) -->
  <link name="panda_link7">
    <inertial>
      <origin xyz="0.00089 -0.00044 0.05491" rpy="0 0 0"/>
      <mass value="0.35973"/>
      <inertia ixx="0.00019541063" ixy="0.00000165231" ixz="0.00000148826"
               iyy="0.00019210361" iyz="-0.00000131132" izz="0.00017936256"/>
    </inertial>
  </link>

  <!-- origin: [FD] kinematics.yaml joint7; limit: [FD] joint_limits.yaml joint7;
       dynamics: [GAZ] Table III pi_OSI f_v,7, f_c,7 -->
  <joint name="panda_joint7" type="revolute">
    <origin xyz="0.088 0 0" rpy="1.570796326794897 0 0"/>
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.6100" effort="12.0"/>
    <dynamics damping="0.0632" friction="0.2097"/>
  </joint>

  <!-- the flange frame: [FD] kinematics.yaml joint8 ("joint to tool origin"), massless -->
  <link name="panda_link8"/>

  <joint name="panda_joint8" type="fixed">
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
  </joint>

</robot>
