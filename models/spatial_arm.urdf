<?xml version="1.0"?>
<!--
  A three-joint spatial arm: yaw, then shoulder pitch, then elbow pitch.

  Frames: the world origin is the foot of the yaw axis, +z points up and
  gravity acts along -z (Drake's default, 9.81 m/s^2). The yaw joint turns the
  turret about +z at the origin; the shoulder sits 0.3 m above it, and both
  pitch joints turn about the +y axis of the link they are mounted on. Each arm
  link frame sits on its joint axis with +x along the link.

  At q = 0 the arm is stretched along +x at height 0.3 m: the shoulder is at
  (0, 0, 0.3), the elbow at (0.5, 0, 0.3) and the end effector at
  (0.95, 0, 0.3). A positive yaw angle swings the arm counterclockwise seen
  from +z (from +x towards +y). Because the pitch axes are +y, a positive
  shoulder or elbow angle turns +x towards -z: the arm goes DOWN. With
  r = 0.5 cos(q2) + 0.45 cos(q2 + q3) and h = 0.5 sin(q2) + 0.45 sin(q2 + q3),
  the end effector is at (r cos(q1), r sin(q1), 0.3 - h).

  Parameters (masses in kg, lengths in m, inertias about the centre of mass in
  the link frame in kg m^2, damping in N m s):
    turret:    4.0, COM (0, 0, 0.15), diag(0.04, 0.04, 0.02),   yaw damping 0.6
    upper_arm: 3.0, COM (0.25, 0, 0), diag(0.002, 0.065, 0.065), shoulder 0.5
    forearm:   1.5, COM (0.2, 0, 0),  diag(0.001, 0.025, 0.025), elbow 0.2
  All three joints are continuous (no position limits) and actuated; no effort
  or velocity limits are set, so nothing clips the commanded torque.

  The base carries an inertia: a massless base link welded to the world breaks
  symbolic evaluation on newer Drake releases.

  Collision geometry (the proximity role) repeats every visual shape at the
  same pose, one <collision> per <visual>: cylinders for the base, the turret
  and the two joint axes, boxes for the two links, a sphere for the hand. It
  feeds diagrams/collision_spheres.py (the spheres that cover it) and distance
  queries, not a contact model: the simulation filters every collision pair,
  so it adds no force and the dynamics above are unchanged.
-->
<robot name="spatial_arm">
  <link name="base">
    <inertial>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.025"/>
      <geometry><cylinder radius="0.12" length="0.05"/></geometry>
      <material name="base_grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
    <collision name="base_collision">
      <origin xyz="0 0 -0.025"/>
      <geometry><cylinder radius="0.12" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="base_weld" type="fixed">
    <parent link="world"/>
    <child link="base"/>
  </joint>

  <link name="turret">
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="4.0"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
      <material name="turret_grey"><color rgba="0.55 0.55 0.55 1"/></material>
    </visual>
    <visual>
      <!-- The shoulder axis: a cylinder along +y at the top of the turret. -->
      <origin xyz="0 0 0.3" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="joint_dark"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <collision name="turret_collision">
      <origin xyz="0 0 0.15"/>
      <geometry><cylinder radius="0.06" length="0.3"/></geometry>
    </collision>
    <collision name="shoulder_axis_collision">
      <origin xyz="0 0 0.3" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="yaw" type="continuous">
    <parent link="base"/>
    <child link="turret"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.6"/>
  </joint>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.065" iyz="0" izz="0.065"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0"/>
      <geometry><box size="0.5 0.06 0.06"/></geometry>
      <material name="upper_arm_blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
    <visual>
      <!-- The elbow axis: a cylinder along +y at the end of the upper arm. -->
      <origin xyz="0.5 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
      <material name="joint_dark"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <collision name="upper_arm_collision">
      <origin xyz="0.25 0 0"/>
      <geometry><box size="0.5 0.06 0.06"/></geometry>
    </collision>
    <collision name="elbow_axis_collision">
      <origin xyz="0.5 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
    </collision>
  </link>
  <joint name="shoulder" type="continuous">
    <parent link="turret"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0.5"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.025" iyz="0" izz="0.025"/>
    </inertial>
    <visual>
      <origin xyz="0.225 0 0"/>
      <geometry><box size="0.45 0.05 0.05"/></geometry>
      <material name="forearm_orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
    <visual>
      <!-- The hand: a small ball centred on the end effector E. -->
      <origin xyz="0.45 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="hand_black"><color rgba="0.05 0.05 0.05 1"/></material>
    </visual>
    <collision name="forearm_collision">
      <origin xyz="0.225 0 0"/>
      <geometry><box size="0.45 0.05 0.05"/></geometry>
    </collision>
    <collision name="hand_collision">
      <origin xyz="0.45 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>
  <joint name="elbow" type="continuous">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.5 0 0"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0.2"/>
  </joint>

  <!-- The end effector E: the tip of the forearm. -->
  <frame name="end_effector" link="forearm" xyz="0.45 0 0" rpy="0 0 0"/>

  <transmission name="yaw_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="yaw">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="yaw_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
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
