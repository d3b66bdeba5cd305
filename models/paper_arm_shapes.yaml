# The paper's experiment (models/paper_experiment.yaml) with its two small
# obstacles replaced by shapes that are not circles: the central disc by an
# ellipse (semi-axes 0.12 x 0.06 m, turned by 0.3 rad) and O_3 by a rounded
# box (exponent 8, 0.03 x 0.02 m) at the same centres. Task space is the
# X-Y plane of the arm, origin at joint 1 (S1), as in the paper.
#
# The navigation-function property is proved for sphere worlds; behind the
# ellipse's flat sides kU has minima other than the target (the validation
# warns: see the README's count against kappa).
arm: {urdf: package://navtrack/two_link_arm.urdf, end_effector_frame: end_effector}
workspace:
  boundary: {center: [0.5, 0.0], radius: 0.5}
  obstacles:
    - {center: [0.5, 0.0], semi_axes: [0.12, 0.06], exponent: 2, rotation: [0.3]}
    - {center: [0.9, -0.08], semi_axes: [0.03, 0.02], exponent: 8}
path:
  circle: {center: [0.5, 0.0], radius: 0.3}
  direction: counterclockwise
  speed: 0.5
  speed_law: task
initial: {end_effector: [0.92, -0.21], elbow: positive, r0: 1.0471975511965976}
controller: {law: proposed, kappa: 8, lambda: 256.0, k: 10.0, D1: [60.0, 12.0], D2: [30.0, 6.0],
             gamma1: 1.0, gamma2: 10.0, gamma3: 0.8, gamma4: 5.0}
implementation: {filter_time_constant: 0.0, sample_period: 0.0}
simulation: {duration: 20.0}
