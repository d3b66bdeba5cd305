<?xml version="1.0"?>
<!--
  A holonomic planar mobile robot whose configuration is its position,
  q = (x, y) in m: the case in which obstacles are literally spheres in q.

  Frames: the world origin lies on the floor plane z = 0, +z points up. Joint
  x slides the invisible `slider` along world +x, and joint y slides `base`
  along +y of the slider, whose axes stay parallel to the world's; the base
  never rotates. The frame `center` is the origin of `base`, at (x, y, 0)
  in the world, on the floor at the middle of the disk. At q = 0 the robot
  sits at the world origin.

  Both joints are horizontal, so gravity (-z) does no work: the gravity
  generalized force is zero, and the dynamics are M qddot + D qdot = u with the
  constant M = diag(21, 20) kg (the slider's 1 kg moves only with x) and
  D = diag(5, 5) N s/m.

  Parameters: slider 1.0 kg with inertia 0.01 I kg m^2 (it needs an inertia to
  be a valid body but is not drawn); base 20.0 kg with inertia
  diag(0.5, 0.5, 0.8) kg m^2 about its origin. Both joints are actuated and
  carry no position, velocity or effort limits, so nothing clips.
-->
<robot name="mobile_base">
  <link name="slider">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="x" type="prismatic">
    <parent link="world"/>
    <child link="slider"/>
    <axis xyz="1 0 0"/>
    <dynamics damping="5.0"/>
  </joint>

  <link name="base">
    <inertial>
      <mass value="20.0"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.8"/>
    </inertial>
    <visual>
      <!-- A disk of radius 0.2 m standing on the floor. -->
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.2" length="0.1"/></geometry>
      <material name="base_blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
    <visual>
      <!-- A bar along +x on top of the disk, to show the axes. -->
      <origin xyz="0.09 0 0.105"/>
      <geometry><box size="0.18 0.03 0.01"/></geometry>
      <material name="marker_dark"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
  </link>
  <joint name="y" type="prismatic">
    <parent link="slider"/>
    <child link="base"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="5.0"/>
  </joint>

  <!-- The point that the controller steers: the middle of the disk. -->
  <frame name="center" link="base" xyz="0 0 0" rpy="0 0 0"/>

  <transmission name="x_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="x">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="x_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="y_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="y">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="y_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>
