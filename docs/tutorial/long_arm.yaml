# The tutorial's scenario: the long arm (long_arm.urdf, beside this file) in
# a round workspace with two obstacles, tracking a circle at 0.2 m/s. Task
# coordinates: the X-Y plane of the arm, origin at the shoulder.
arm: {urdf: long_arm.urdf, end_effector_frame: end_effector}
workspace:
  boundary: {center: [0.3, 0.0], radius: 0.3}        # the wall
  obstacles:
    - {center: [0.32, 0.0], radius: 0.05}            # inside the path
    - {center: [0.52, -0.08], radius: 0.02}          # outside it
path:
  circle: {center: [0.32, 0.0], radius: 0.15}
  speed: 0.2
initial: {end_effector: [0.45, -0.2], joint_guess: [-0.2, 1.2], r0: nearest}
controller: {k: 10.0, D1: [8.0, 2.0], D2: [4.0, 1.0], start_potential: 3.0}
simulation: {duration: 10.0}
