<?xml version="1.0"?>
<!--
  The Franka Emika Panda arm: seven revolute joints panda_joint1..7 between
  the links panda_link0..7, and the flange panda_link8 welded 0.107 m along
  panda_link7's z. panda_link0 is welded to the world at its origin; +z up,
  gravity along -z (Drake's default).

  Source of the numbers: Drake's own Panda model,
    RobotLocomotion/drake, manipulation/models/franka_description/urdf/panda_arm.urdf
    at commit 31eae0b156a77763822a5aeb4fc1633471984755 (June 2023, the last
    version of that path: Drake moved it to RobotLocomotion/models in 4ea4b97),
  whose numbers are unchanged in RobotLocomotion/models (drake_models),
  franka_description/urdf/panda_arm.urdf at 4723170e1c8ee8bc59c342bb5c491ab8f263f1fb
  (only its visual meshes differ). Taken from it, value for value: the joint
  origins (xyz, rpy; the rpy angles are the source's 1.57079632679, not pi/2),
  axes, position, velocity, effort and acceleration (drake:acceleration)
  limits; the link masses, centres of mass and inertia tensors (about the
  centre of mass, in the link frame); the gear ratios and rotor inertias of
  the actuators (drake:gear_ratio 100 and drake:rotor_inertia; Drake adds the
  reflected inertia rotor_inertia * gear_ratio^2, 0.606, 0.606, 0.462, 0.462,
  0.206, 0.206, 0.206 kg m^2, to the mass matrix's diagonal); the collision
  spheres (every <collision> here, centre and radius in the link frame,
  including the 14 on panda_link0 and the one on panda_link8); and the
  collision filter groups (panda_link5 with panda_link7, panda_link6 with
  panda_link8). The source sets no joint damping or friction, and neither
  does this file. panda_link8 carries no inertia, as in the source.

  What differs from the source: the visuals are primitive cylinders and
  spheres roughly following the collision spheres (the source's meshes are
  not shipped here), for the eye only; there is no hand; panda_link0 is welded
  to the world; the transmissions declare effort interfaces, as the other
  navtrack arms do (Drake reads the actuators, their effort limits, gear
  ratios and rotor inertias; the interface name changes nothing); the frame
  end_effector is added at the flange (panda_link8's origin).

  Note: panda_joint4's range is [-3.0718, -0.0698] rad, so q = 0 is outside
  the joint limits; panda_joint6's is [-0.0175, 3.7525] rad.
-->
<robot name="panda" xmlns:drake="http://drake.mit.edu">
  <link name="panda_link0">
    <inertial>
      <origin xyz="-0.025566 -2.88e-05 0.057332" rpy="0 0 0"/>
      <mass value="2.92"/>
      <inertia ixx="0.00782229414331" ixy="-1.56191622996e-05" ixz="-0.00126005738123" iyy="0.0109027971813" iyz="1.08233858202e-05" izz="0.0102355503949"/>
    </inertial>
    <visual name="panda_link0_visual_0">
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.14"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link0_visual_1">
      <origin xyz="-0.06 0 0.055" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link0_visual_2">
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.01"/></geometry>
      <material name="panda_grey"><color rgba="0.55 0.55 0.57 1"/></material>
    </visual>
    <collision name="panda_link0_sphere_0">
      <origin xyz="0.02 0 0.04" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_1">
      <origin xyz="0.01 0.05 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_2">
      <origin xyz="0.01 -0.05 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_3">
      <origin xyz="-0.06 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_4">
      <origin xyz="-0.06 0.05 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_5">
      <origin xyz="-0.03 0.05 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_6">
      <origin xyz="-0.03 -0.05 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_7">
      <origin xyz="-0.06 -0.05 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_8">
      <origin xyz="-0.09 -0.05 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_9">
      <origin xyz="-0.09 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_10">
      <origin xyz="-0.09 0.05 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_11">
      <origin xyz="-0.12 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_12">
      <origin xyz="0 0 0.113" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link0_sphere_13">
      <origin xyz="0 0 0.083" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="panda_weld" type="fixed">
    <parent link="world"/>
    <child link="panda_link0"/>
  </joint>

  <link name="panda_link1">
    <inertial>
      <origin xyz="0 -0.0324958 -0.0675818" rpy="0 0 0"/>
      <mass value="2.74"/>
      <inertia ixx="0.0180416958283" ixy="0" ixz="0" iyy="0.0159136071891" iyz="0.0046758424612" izz="0.00620690827127"/>
    </inertial>
    <visual name="panda_link1_visual_0">
      <origin xyz="0 0 -0.12" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.16"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link1_visual_1">
      <origin xyz="0 -0.03 -0.04" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link1_visual_2">
      <origin xyz="0 -0.055 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.11"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <collision name="panda_link1_sphere_0">
      <origin xyz="0 0 -0.13" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link1_sphere_1">
      <origin xyz="0 0 -0.16" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link1_sphere_2">
      <origin xyz="0 0 -0.19" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link1_sphere_3">
      <origin xyz="0 -0.04 -0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link1_sphere_4">
      <origin xyz="0 -0.075 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link1_sphere_5">
      <origin xyz="0 -0.035 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87" drake:acceleration="15"/>
  </joint>

  <link name="panda_link2">
    <inertial>
      <origin xyz="0 -0.06861 0.0322285" rpy="0 0 0"/>
      <mass value="2.74"/>
      <inertia ixx="0.0182856182281" ixy="0" ixz="0" iyy="0.00621358421175" iyz="-0.00472844221905" izz="0.0161514346309"/>
    </inertial>
    <visual name="panda_link2_visual_0">
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.11"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link2_visual_1">
      <origin xyz="0 -0.11 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link2_visual_2">
      <origin xyz="0 -0.06 0.03" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <collision name="panda_link2_sphere_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link2_sphere_1">
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link2_sphere_2">
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link2_sphere_3">
      <origin xyz="0 -0.171 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link2_sphere_4">
      <origin xyz="0 -0.136 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link2_sphere_5">
      <origin xyz="0 -0.07 0.04" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87" drake:acceleration="7.5"/>
  </joint>

  <link name="panda_link3">
    <inertial>
      <origin xyz="0.0469893 0.0316374 -0.031704" rpy="0 0 0"/>
      <mass value="2.38"/>
      <inertia ixx="0.00771376630908" ixy="-0.00248490625138" ixz="-0.00332147581033" iyy="0.00989108008727" iyz="-0.00217796151484" izz="0.00811723558464"/>
    </inertial>
    <visual name="panda_link3_visual_0">
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.15"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link3_visual_1">
      <origin xyz="0.04 0.03 -0.03" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link3_visual_2">
      <origin xyz="0.0825 0.045 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link3_visual_3">
      <origin xyz="0.0825 0.1 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.062" length="0.012"/></geometry>
      <material name="panda_dark"><color rgba="0.12 0.12 0.12 1"/></material>
    </visual>
    <collision name="panda_link3_sphere_0">
      <origin xyz="0 0 -0.11" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link3_sphere_1">
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link3_sphere_2">
      <origin xyz="0.0825 0.03 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link3_sphere_3">
      <origin xyz="0.0825 0.06 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link3_sphere_4">
      <origin xyz="0.04 0.03 -0.03" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87" drake:acceleration="10"/>
  </joint>

  <link name="panda_link4">
    <inertial>
      <origin xyz="-0.0360446 0.0336853 0.031882" rpy="0 0 0"/>
      <mass value="2.38"/>
      <inertia ixx="0.00799663881132" ixy="0.00347095570217" ixz="-0.00241222942995" iyy="0.00825390705278" iyz="0.00235774044121" izz="0.0102515004345"/>
    </inertial>
    <visual name="panda_link4_visual_0">
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link4_visual_1">
      <origin xyz="-0.045 0.035 0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link4_visual_2">
      <origin xyz="-0.0825 0.09 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.11"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <collision name="panda_link4_sphere_0">
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link4_sphere_1">
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link4_sphere_2">
      <origin xyz="-0.035 0.03 0.04" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
    <collision name="panda_link4_sphere_3">
      <origin xyz="-0.05 0.04 0.01" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
    <collision name="panda_link4_sphere_4">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link4_sphere_5">
      <origin xyz="-0.0825 0.064 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link4_sphere_6">
      <origin xyz="-0.0825 0.104 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87" drake:acceleration="12.5"/>
  </joint>

  <link name="panda_link5">
    <inertial>
      <origin xyz="0 0.0610427 -0.104176" rpy="0 0 0"/>
      <mass value="2.74"/>
      <inertia ixx="0.030371374513" ixy="6.50283587108e-07" ixz="-1.05129179916e-05" iyy="0.0288752887402" iyz="-0.00775653445787" izz="0.00444134056164"/>
    </inertial>
    <visual name="panda_link5_visual_0">
      <origin xyz="0 0 -0.225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link5_visual_1">
      <origin xyz="0 0.05 -0.195" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link5_visual_2">
      <origin xyz="0 0.08 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.16"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link5_visual_3">
      <origin xyz="0 0.075 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.09"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <collision name="panda_link5_sphere_0">
      <origin xyz="0 0 -0.24" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_1">
      <origin xyz="0 0 -0.21" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_2">
      <origin xyz="0 0.09 -0.055" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_3">
      <origin xyz="0 0.085 -0.08" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_4">
      <origin xyz="0 0.085 -0.11" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_5">
      <origin xyz="0 0.08 -0.13" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_6">
      <origin xyz="0 0.08 -0.15" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_7">
      <origin xyz="0 0.07 -0.16" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_8">
      <origin xyz="0 0.08 -0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_9">
      <origin xyz="0 0.08 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_10">
      <origin xyz="0 0.05 -0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
    <collision name="panda_link5_sphere_11">
      <origin xyz="0 0.07 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12" drake:acceleration="15"/>
  </joint>

  <link name="panda_link6">
    <inertial>
      <origin xyz="0.0510509 0.009108 0.0106343" rpy="0 0 0"/>
      <mass value="1.55"/>
      <inertia ixx="0.00303336450376" ixy="-0.000437276865508" ixz="0.000629257294877" iyy="0.00404479911567" iyz="0.000130472021025" izz="0.00558234286039"/>
    </inertial>
    <visual name="panda_link6_visual_0">
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link6_visual_1">
      <origin xyz="0.045 0.01 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.09"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link6_visual_2">
      <origin xyz="0.088 0.03 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.058" length="0.08"/></geometry>
      <material name="panda_dark"><color rgba="0.12 0.12 0.12 1"/></material>
    </visual>
    <collision name="panda_link6_sphere_0">
      <origin xyz="0.08 0.03 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link6_sphere_1">
      <origin xyz="0.04 0.01 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link6_sphere_2">
      <origin xyz="0.04 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link6_sphere_3">
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link6_sphere_4">
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12" drake:acceleration="20"/>
  </joint>

  <link name="panda_link7">
    <inertial>
      <origin xyz="0.0109695 0.0107965 0.0650411" rpy="0 0 0"/>
      <mass value="0.54"/>
      <inertia ixx="0.000888868887021" ixy="-0.00012239074652" ixz="3.98699829666e-05" iyy="0.000888001373233" iyz="-9.33825115206e-05" izz="0.0007176834609"/>
    </inertial>
    <visual name="panda_link7_visual_0">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.09"/></geometry>
      <material name="panda_white"><color rgba="0.93 0.93 0.93 1"/></material>
    </visual>
    <visual name="panda_link7_visual_1">
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.01"/></geometry>
      <material name="panda_dark"><color rgba="0.12 0.12 0.12 1"/></material>
    </visual>
    <collision name="panda_link7_sphere_0">
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link7_sphere_1">
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12" drake:acceleration="20"/>
  </joint>

  <link name="panda_link8">
    <!-- No inertial element: massless in the source as well. -->
    <visual name="panda_link8_visual_0">
      <origin xyz="0 0 -0.0035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.007"/></geometry>
      <material name="panda_grey"><color rgba="0.55 0.55 0.57 1"/></material>
    </visual>
    <visual name="panda_link8_visual_1">
      <origin xyz="0.042 0.042 -0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="panda_dark"><color rgba="0.12 0.12 0.12 1"/></material>
    </visual>
    <collision name="panda_link8_sphere_0">
      <origin xyz="0.042 0.042 -0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>

  <!-- The flange: panda_link8's origin, 0.107 m along panda_link7's z. -->
  <frame name="end_effector" link="panda_link8" xyz="0 0 0" rpy="0 0 0"/>

  <transmission name="panda_joint1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="panda_joint1_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:gear_ratio value="100"/>
      <drake:rotor_inertia value="6.05721456e-05"/>
    </actuator>
  </transmission>
  <transmission name="panda_joint2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint2">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="panda_joint2_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:gear_ratio value="100"/>
      <drake:rotor_inertia value="6.05721456e-05"/>
    </actuator>
  </transmission>
  <transmission name="panda_joint3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint3">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="panda_joint3_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:gear_ratio value="100"/>
      <drake:rotor_inertia value="4.62474144e-05"/>
    </actuator>
  </transmission>
  <transmission name="panda_joint4_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint4">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="panda_joint4_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:gear_ratio value="100"/>
      <drake:rotor_inertia value="4.62474144e-05"/>
    </actuator>
  </transmission>
  <transmission name="panda_joint5_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint5">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="panda_joint5_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:gear_ratio value="100"/>
      <drake:rotor_inertia value="2.05544064e-05"/>
    </actuator>
  </transmission>
  <transmission name="panda_joint6_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint6">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="panda_joint6_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:gear_ratio value="100"/>
      <drake:rotor_inertia value="2.05544064e-05"/>
    </actuator>
  </transmission>
  <transmission name="panda_joint7_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint7">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="panda_joint7_motor">
      <mechanicalReduction>1</mechanicalReduction>
      <drake:gear_ratio value="100"/>
      <drake:rotor_inertia value="2.05544064e-05"/>
    </actuator>
  </transmission>

  <drake:collision_filter_group name="group_link57">
    <drake:member link="panda_link5"/>
    <drake:member link="panda_link7"/>
    <drake:ignored_collision_filter_group name="group_link57"/>
  </drake:collision_filter_group>
  <drake:collision_filter_group name="group_link68">
    <drake:member link="panda_link6"/>
    <drake:member link="panda_link8"/>
    <drake:ignored_collision_filter_group name="group_link68"/>
  </drake:collision_filter_group>
</robot>
