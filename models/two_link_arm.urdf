<?xml version="1.0"?>
<!--
  The two-link manipulator of Sakurama & Nakano, Example 1 and Section 5.

  Frames: the world origin is the fixed axis S1; both joints turn about +z, so
  the arm moves in the horizontal X-Y plane z = 0 and gravity (-z) does no work.
  theta_1 is the angle from +X to link 1, theta_2 the angle from link 1 to
  link 2, both counterclockwise seen from +z. Each link frame sits on its joint
  axis with +x along the link.

  Parameters (paper, Section 5): m1 = 12 kg, m2 = 2.2 kg, l1 = l2 = 0.5 m,
  I1 = 1.0 and I2 = 0.15 kg m^2 about the joint axes, s2 = 0.21 m,
  d1 = 0.75 and d2 = 0.058 kg m^2/s. URDF inertias are about the centre of
  mass: link 2 has Izz = I2 - m2 s2^2 = 0.05298 kg m^2 at x = 0.21 m. The paper
  gives no s1; m1 does not enter M, so s1 = 0.25 m with Izz = I1 - m1 s1^2 =
  0.25 kg m^2 gives the paper's dynamics. Ixx and Iyy do not enter the planar
  dynamics; they are chosen to make each inertia physically valid.

  The base carries an inertia: a massless base link welded to the world breaks
  symbolic evaluation on newer Drake releases.
-->
<robot name="two_link_arm">
  <link name="base">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.04"/>
      <geometry><cylinder radius="0.05" length="0.05"/></geometry>
      <material name="base_grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>
  <joint name="base_weld" type="fixed">
    <parent link="world"/>
    <child link="base"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="12.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.25" iyz="0" izz="0.25"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0"/>
      <geometry><box size="0.5 0.05 0.03"/></geometry>
      <material name="link1_blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
    <visual>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>
      <material name="joint_dark"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000" velocity="100"/>
    <dynamics damping="0.75"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.21 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.05298" iyz="0" izz="0.05298"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0.03"/>
      <geometry><box size="0.5 0.04 0.03"/></geometry>
      <material name="link2_orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.03"/>
      <geometry><cylinder radius="0.03" length="0.04"/></geometry>
      <material name="joint_dark"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <visual>
      <!-- The stick on the hand (Fig. 1); its axis is the end effector E. -->
      <origin xyz="0.5 0 0.0"/>
      <geometry><cylinder radius="0.01" length="0.1"/></geometry>
      <material name="stick_black"><color rgba="0.05 0.05 0.05 1"/></material>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000" velocity="100"/>
    <dynamics damping="0.058"/>
  </joint>

  <!-- The end effector E: the tip of link 2, on the stick's axis. -->
  <frame name="end_effector" link="link2" xyz="0.5 0 0" rpy="0 0 0"/>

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
</robot>
