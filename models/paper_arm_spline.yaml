# The paper's arm, wall and obstacles (models/paper_experiment.yaml) on a
# closed spline through six waypoints instead of the circle. Task
# coordinates: the X-Y plane of the arm, origin at joint 1. The spline is
# mapped to joint space by Newton's method, started from the closed form on
# the positive elbow branch at the first waypoint.
arm: {urdf: package://navtrack/two_link_arm.urdf, end_effector_frame: end_effector}
workspace:
  boundary: {center: [0.5, 0.0], radius: 0.5}
  obstacles:
    - {center: [0.5, 0.0], radius: 0.09}
    - {center: [0.9, -0.08], radius: 0.025}
path:
  waypoints: [[0.82, 0.05], [0.68, 0.27], [0.38, 0.3], [0.2, 0.05], [0.32, -0.25], [0.62, -0.28]]
  speed: 0.5
  speed_law: task
initial: {end_effector: [0.92, -0.21], elbow: positive, r0: nearest}
controller: {law: proposed, kappa: 8, lambda: 256.0, k: 10.0, D1: [60.0, 12.0], D2: [30.0, 6.0],
             gamma1: 1.0, gamma2: 10.0, gamma3: 0.8, gamma4: 5.0}
implementation: {filter_time_constant: 0.005, sample_period: 0.001}
simulation: {duration: 20.0}
