# The experiment of Sakurama & Nakano, Section 5 (see PAPER_NOTES.md).
# Task-space coordinates are the X-Y plane of the arm, origin at joint 1 (S1).
# O_3's radius is printed 0.25 m, which is impossible (x(0) would lie inside
# it); 0.025 m is used. r0 is not printed; pi/3 reproduces the naive crash.
arm: {urdf: package://navtrack/two_link_arm.urdf, end_effector_frame: end_effector}
workspace:
  boundary: {center: [0.5, 0.0], radius: 0.5}
  obstacles:
    - {center: [0.5, 0.0], radius: 0.09}
    - {center: [0.9, -0.08], radius: 0.025}
path:
  circle: {center: [0.5, 0.0], radius: 0.3}
  direction: counterclockwise
  speed: 0.5
  speed_law: task
initial: {end_effector: [0.92, -0.21], elbow: positive, r0: 1.0471975511965976}
controller: {law: proposed, kappa: 8, lambda: 256.0, k: 10.0, D1: [60.0, 12.0], D2: [30.0, 6.0],
             gamma1: 1.0, gamma2: 10.0, gamma3: 0.8, gamma4: 5.0}
implementation: {filter_time_constant: 0.005, sample_period: 0.001, coulomb_friction: [0.0, 0.0], friction_compensation: false}
simulation: {duration: 20.0}
