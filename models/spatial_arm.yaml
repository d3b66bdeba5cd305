# A 3-D scenario for models/spatial_arm.urdf (yaw, shoulder pitch, elbow pitch).
# Task coordinates: the world X, Y, Z of the end_effector frame's origin, in m;
# the yaw axis is the world Z axis through the origin, the shoulder 0.3 m up.
# F is a sphere of radius 0.3 m in front of the arm with three spherical
# obstacles; the path is a circle tilted 26.6 degrees about X; gravity is
# cancelled by the controller's -tau_g(q). joint_guess picks the elbow-up
# branch (shoulder raised, elbow bent down). With r0 = pi the naive law
# (rdot = v(r)) leaves F through the wall at about 0.19 s; the proposed
# law does not.
arm: {urdf: package://navtrack/spatial_arm.urdf, end_effector_frame: end_effector}
workspace:
  boundary: {center: [0.55, 0.0, 0.3], radius: 0.3}
  obstacles:
    - {center: [0.55, 0.0, 0.3], radius: 0.06}
    - {center: [0.79, 0.0, 0.3], radius: 0.03}
    - {center: [0.55, 0.17, 0.14], radius: 0.04}
path:
  circle: {center: [0.55, 0.0, 0.3], radius: 0.16, normal: [0.0, 0.5, 1.0]}
  direction: counterclockwise
  speed: 0.3
  speed_law: task
initial: {end_effector: [0.72, -0.12, 0.42], joint_guess: [0.0, -0.6, 1.4], r0: 3.141592653589793}
controller: {law: proposed, kappa: 8, lambda: 256.0, k: 10.0, D1: [40.0, 40.0, 12.0],
             D2: [20.0, 20.0, 6.0], gamma1: 1.0, gamma2: 10.0, gamma3: 0.8, gamma4: 5.0}
implementation: {filter_time_constant: 0.0, sample_period: 0.0}
simulation: {duration: 20.0}
