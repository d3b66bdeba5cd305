# The spatial arm of models/spatial_arm.yaml with its links guarded: 21
# collision spheres on the upper arm and the forearm, printed by
#   python -m diagrams.collision_spheres --urdf models/spatial_arm.urdf
# (the spheres of the base and the turret, which stay at least 0.2 m from
# every obstacle, left out). They cover the links' collision geometry (boxes
# and the elbow's cylinder) and overestimate it by at most 23 mm.
#
# Frames and task coordinates are those of models/spatial_arm.yaml: world X,
# Y, Z in m, the yaw axis is world Z through the origin, the shoulder 0.3 m
# up. The start is low in F (x(0) = (0.453, 0.014, 0.13)) and the reference
# starts across the circle (r(0) = 0.633): in the transient the forearm swings
# up past the obstacles. With only the end effector guarded
# (arm.guard_collision_spheres: false, or run_scenario --end-effector-only)
# the forearm passes through obstacle 0; with the spheres guarded, no link
# touches one. Obstacle 0 is 0.045 m here, not models/spatial_arm.yaml's
# 0.06 m: that one the reference path itself drives the forearm into (the
# validation refuses it, 0.46 mm deep).
#
# Many factors make Psi tiny near the path (88 here: the end effector's 4 and
# 21 spheres against 3 obstacles), so with the paper's factors U sits near 1
# (the arm waits) or, for a lambda large enough to move it, the barriers
# turn thin and stiff. controller.influence_distance (5 cm) makes each factor
# 1 beyond 5 cm of its shape, so only the shapes near a point enter Psi;
# lambda is stated as controller.potential_width, 0.6541 rad, the value of
# models/spatial_arm.yaml's lambda = 256 (the geometric mean of
# Psi^(1/kappa) along the path is its square; summary.json reports the
# resolved lambda).
arm:
  urdf: package://navtrack/spatial_arm.urdf
  end_effector_frame: end_effector
  collision_spheres:
    - {frame: upper_arm, offset: [0.027778, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.083333, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.138889, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.194444, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.25, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.305556, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.361111, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.416667, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.472222, 0.0, 0.0], radius: 0.050712}
    - {frame: upper_arm, offset: [0.5, 0.0225, 0.0], radius: 0.045894}
    - {frame: upper_arm, offset: [0.5, -0.0225, 0.0], radius: 0.045894}
    - {frame: forearm, offset: [0.025, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.075, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.125, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.175, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.225, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.275, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.325, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.375, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.425, 0.0, 0.0], radius: 0.043302}
    - {frame: forearm, offset: [0.45, 0.0, 0.0], radius: 0.03}
workspace:
  boundary: {center: [0.55, 0.0, 0.3], radius: 0.3}
  obstacles:
    - {center: [0.55, 0.0, 0.3], radius: 0.045}
    - {center: [0.79, 0.0, 0.3], radius: 0.03}
    - {center: [0.55, 0.17, 0.14], radius: 0.04}
path:
  circle: {center: [0.55, 0.0, 0.3], radius: 0.16, normal: [0.0, 0.5, 1.0]}
  direction: counterclockwise
  speed: 0.3
  speed_law: task
initial: {end_effector: [0.453, 0.014, 0.13], joint_guess: [0.0, -0.6, 1.4], r0: 0.633}
controller: {law: proposed, kappa: 8, potential_width: 0.6541, influence_distance: 0.05, k: 10.0, D1: [40.0, 40.0, 12.0],
             D2: [20.0, 20.0, 6.0], gamma1: 1.0, gamma2: 10.0, gamma3: 0.8, gamma4: 5.0}
implementation: {filter_time_constant: 0.0, sample_period: 0.0}
simulation: {duration: 20.0}
