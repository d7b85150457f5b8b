<?xml version="1.0"?>
<!-- A KUKA KR 70 R2100-class 6-axis arm with a suction cup, in primitive shapes.
     Written for pickcell: A2 at 0.80 m (on a 0.525 m pedestal), 0.10 m ahead of A1; upper arm
     1.05 m; forearm 1.05 m to the wrist (A5); flange 0.12 m past the wrist; suction cup
     0.13 m. The wrist reaches 2.2 m, so every waypoint of both pick orientations over the
     whole wall (and the conveyor drop pose) is reachable within the joint limits; flange 0.17 m past the wrist; suction cup 0.15 m.
     Joint speed limits as JOINT_MAX_SPEED_RADPS in constants.py (the primitive's
     interpolation enforces them). KUKA angle convention: A2 = A3 = 0 is the arm stretched out horizontally along +x,
     A2 = -90 deg puts the upper arm upright. Joint limits from the design notes.
     The tool frame (suction_tip) has its approach axis along +x. -->
<robot name="kr70">
  <material name="kuka_orange"><color rgba="0.96 0.45 0.05 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>

  <link name="base_link">
    <inertial><origin xyz="0 0 0.26"/><mass value="400"/>
      <inertia ixx="20" ixy="0" ixz="0" iyy="20" iyz="0" izz="20"/></inertial>
    <visual><origin xyz="0 0 0.2625"/><geometry><cylinder radius="0.35" length="0.525"/></geometry>
      <material name="dark"/></visual>
    <collision><origin xyz="0 0 0.2625"/><geometry><cylinder radius="0.35" length="0.525"/></geometry></collision>
  </link>

  <joint name="a1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0.525" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.2289" upper="3.2289" effort="20000" velocity="3.0"/>
  </joint>
  <link name="link_1">
    <inertial><origin xyz="0.15 0 0.14"/><mass value="120"/>
      <inertia ixx="4" ixy="0" ixz="0" iyy="4" iyz="0" izz="4"/></inertial>
    <visual><origin xyz="0.15 0 0.14"/><geometry><box size="0.6 0.45 0.28"/></geometry>
      <material name="kuka_orange"/></visual>
    <collision><origin xyz="0.15 0 0.14"/><geometry><box size="0.6 0.45 0.28"/></geometry></collision>
  </link>

  <joint name="a2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.1 0 0.275" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.0543" upper="1.0472" effort="20000" velocity="3.0"/>
  </joint>
  <link name="link_2">
    <inertial><origin xyz="0.525 0 0"/><mass value="80"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="6" iyz="0" izz="6"/></inertial>
    <visual><origin xyz="0.525 0 0"/><geometry><box size="1.05 0.2 0.26"/></geometry>
      <material name="kuka_orange"/></visual>
    <collision><origin xyz="0.525 0 0"/><geometry><box size="0.85 0.2 0.24"/></geometry></collision>
  </link>

  <joint name="a3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="1.05 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0943" upper="2.8798" effort="15000" velocity="3.0"/>
  </joint>
  <link name="link_3">
    <inertial><origin xyz="0.1 0 0"/><mass value="40"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><box size="0.3 0.24 0.24"/></geometry>
      <material name="kuka_orange"/></visual>
    <collision><origin xyz="0.12 0 0"/><geometry><box size="0.2 0.22 0.22"/></geometry></collision>
  </link>

  <joint name="a4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="3000" velocity="5.0"/>
  </joint>
  <link name="link_4">
    <inertial><origin xyz="0.4 0 0"/><mass value="25"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><origin xyz="0.4 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.08" length="0.8"/></geometry>
      <material name="kuka_orange"/></visual>
    <collision><origin xyz="0.375 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.07" length="0.65"/></geometry></collision>
  </link>

  <joint name="a5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0.8 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.1817" upper="2.1817" effort="3000" velocity="5.0"/>
  </joint>
  <link name="link_5">
    <inertial><origin xyz="0.06 0 0"/><mass value="8"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial>
    <visual><origin xyz="0.06 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="dark"/></visual>
  </link>

  <joint name="a6" type="revolute">
    <parent link="link_5"/><child link="flange"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.109" upper="6.109" effort="2000" velocity="6.0"/>
  </joint>
  <link name="flange">
    <inertial><origin xyz="0 0 0"/><mass value="2"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>

  <joint name="cup_mount" type="fixed">
    <parent link="flange"/><child link="suction_cup"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="suction_cup">
    <inertial><origin xyz="0.065 0 0"/><mass value="1"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
    <visual><origin xyz="0.065 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.06" length="0.13"/></geometry>
      <material name="dark"/></visual>
    <collision><origin xyz="0.065 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.06" length="0.13"/></geometry></collision>
  </link>

  <joint name="tip" type="fixed">
    <parent link="suction_cup"/><child link="suction_tip"/><origin xyz="0.13 0 0" rpy="0 0 0"/>
  </joint>
  <link name="suction_tip">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
</robot>
