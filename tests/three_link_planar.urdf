<?xml version="1.0"?>
<!--
  A redundant planar test arm (tests/test_posture.py): three links in the
  horizontal X-Y plane, nq = 3 joints against d = 2 task coordinates.

  Frames: the world origin is the first joint's axis; all three joints turn
  about +z, so the arm moves in the plane z = 0 and gravity (-z) does no work.
  theta_i is the angle of link i from link i - 1 (from +X for link 1),
  counterclockwise seen from +z. Each link frame sits on its joint axis with
  +x along the link. Link lengths 0.4, 0.35 and 0.25 m: the end effector is at

    x = 0.4 c1 + 0.35 c12 + 0.25 c123,   y = 0.4 s1 + 0.35 s12 + 0.25 s123,

  with c12 = cos(theta_1 + theta_2) and so on, and the reach is 1 m (the arm
  stretched along +X at q = 0, a singular configuration).

  The masses and inertias (about the centre of mass, in the link frame) only
  make a valid plant; the kinematics tests do not use them. All joints are
  continuous (no position limits) and actuated.
-->
<robot name="three_link_planar">
  <link name="base">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="base_weld" type="fixed">
    <parent link="world"/>
    <child link="base"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <joint name="joint1" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.1"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.175 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.4 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.1"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.125 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/>
    </inertial>
  </link>
  <joint name="joint3" type="continuous">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.35 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.1"/>
  </joint>

  <!-- The end effector E: the tip of link 3. -->
  <frame name="end_effector" link="link3" xyz="0.25 0 0" rpy="0 0 0"/>

  <transmission name="joint1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint1_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="joint2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint2_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="joint3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint3_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>
