<?xml version="1.0"?>
<!--
  A two-link planar arm with a long upper arm and a short forearm, the model
  of the documentation's tutorial "Your own robot" (no shipped scenario uses
  it).

  Frames: the world origin is the shoulder axis; both joints turn about +z,
  so the arm moves in the horizontal X-Y plane z = 0 and gravity (-z) does no
  work. q1 is the angle from +X to the upper arm, q2 the angle from the upper
  arm to the forearm, both counterclockwise seen from +z. Each link frame sits
  on its joint axis with +x along the link.

  Parameters: upper arm 0.4 m, 3 kg, centre of mass at 0.2 m; forearm 0.3 m,
  1.5 kg, centre of mass at 0.15 m; both uniform rods (Izz = m l^2 / 12 about
  the centre of mass); joint damping 0.2 and 0.05 N m s/rad.
-->
<robot name="long_arm">
  <link name="base">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.04"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
    </visual>
  </link>
  <joint name="base_weld" type="fixed">
    <parent link="world"/>
    <child link="base"/>
  </joint>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0"/>
      <geometry><box size="0.4 0.04 0.03"/></geometry>
    </visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper_arm"/>
    <axis xyz="0 0 1"/>
    <limit effort="200" velocity="20"/>
    <dynamics damping="0.2"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.15 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.01125" iyz="0" izz="0.01125"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0.03"/>
      <geometry><box size="0.3 0.03 0.03"/></geometry>
    </visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.4 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="200" velocity="20"/>
    <dynamics damping="0.05"/>
  </joint>

  <!-- The end effector: the tip of the forearm. -->
  <frame name="end_effector" link="forearm" xyz="0.3 0 0" rpy="0 0 0"/>

  <transmission name="shoulder_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="shoulder_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="elbow_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>
