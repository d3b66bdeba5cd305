# The holonomic mobile base (models/mobile_base.urdf) as a disk of radius
# 0.2 m in a room with rounded corners, among pillars of mixed shapes.
# q = (x, y) is the base's position in the world X-Y plane, in m; the frame
# `center` is the middle of the disk, and the task point (the end effector of
# the other examples) is that centre.
#
# The whole disk is guarded: one collision sphere of radius 0.2 m at
# `center`, under the wall too (inside_boundary: true). The room is a
# superellipse of semi-axes 2.5 x 1.6 m and exponent 8 (a rounded
# rectangle); the pillars are a circle, an ellipse rotated by 0.5 rad and a
# rounded box (exponent 8). For the disk the shapes are inflated by 0.2 m
# (the pillars scaled by 1 + 0.2 / a_min about their centres, the room by
# 1 - 0.2 / 1.6), which keeps every point within 0.2 m of the centre clear.
#
# The gains are models/mobile_base.yaml's (the scaling rule of
# diagrams/scaling_study.py); lambda is stated as controller.potential_width,
# the 1.8895 m that the base's lambda = 386.2 gives there.
arm:
  urdf: package://navtrack/mobile_base.urdf
  end_effector_frame: center
  collision_spheres:
    - {frame: center, offset: [0.0, 0.0, 0.0], radius: 0.2, inside_boundary: true}
workspace:
  boundary: {center: [0.0, 0.0], semi_axes: [2.5, 1.6], exponent: 8}
  obstacles:
    - {center: [1.0, 0.5], radius: 0.2}
    - {center: [-0.8, 0.3], semi_axes: [0.35, 0.15], exponent: 2, rotation: [0.5]}
    - {center: [0.2, -0.9], semi_axes: [0.3, 0.2], exponent: 8}
path:
  waypoints: [[1.8, 0.0], [1.4, 1.0], [0.0, 1.05], [-1.5, 1.0], [-1.9, 0.0], [-1.5, -1.0], [-0.7, -0.5], [0.8, -0.45]]
  speed: 0.2
  speed_law: task
initial: {end_effector: [1.9, -1.0], joint_guess: [1.9, -1.0], r0: nearest}
controller: {law: proposed, kappa: 8, potential_width: 1.8895, k: 520.062, D1: [816.919, 816.919],
             D2: [405.886, 405.886], gamma1: 1.0, gamma2: 22.0400, gamma3: 0.8, gamma4: 260.031}
implementation: {filter_time_constant: 0.0, sample_period: 0.0}
simulation: {duration: 70.0}
