arm:
  urdf: package://navtrack/panda_arm.urdf
  end_effector_frame: end_effector
  joint_limits: true
  collision_spheres:
    - {frame: panda_link1, offset: [0.0, 0.0, -0.13], radius: 0.06}
    - {frame: panda_link1, offset: [0.0, 0.0, -0.16], radius: 0.06}
    - {frame: panda_link1, offset: [0.0, 0.0, -0.19], radius: 0.06}
    - {frame: panda_link1, offset: [0.0, -0.04, -0.06], radius: 0.06}
    - {frame: panda_link1, offset: [0.0, -0.075, 0.0], radius: 0.06}
    - {frame: panda_link1, offset: [0.0, -0.035, 0.0], radius: 0.06}
    - {frame: panda_link2, offset: [0.0, 0.0, 0.0], radius: 0.06}
    - {frame: panda_link2, offset: [0.0, 0.0, 0.035], radius: 0.06}
    - {frame: panda_link2, offset: [0.0, 0.0, 0.075], radius: 0.06}
    - {frame: panda_link2, offset: [0.0, -0.171, 0.0], radius: 0.06}
    - {frame: panda_link2, offset: [0.0, -0.136, 0.0], radius: 0.06}
    - {frame: panda_link2, offset: [0.0, -0.07, 0.04], radius: 0.06}
    - {frame: panda_link3, offset: [0.0, 0.0, -0.11], radius: 0.06}
    - {frame: panda_link3, offset: [0.0, 0.0, -0.07], radius: 0.06}
    - {frame: panda_link3, offset: [0.0825, 0.03, 0.0], radius: 0.06}
    - {frame: panda_link3, offset: [0.0825, 0.06, 0.0], radius: 0.06}
    - {frame: panda_link3, offset: [0.04, 0.03, -0.03], radius: 0.06}
    - {frame: panda_link4, offset: [0.0, 0.0, 0.06], radius: 0.06}
    - {frame: panda_link4, offset: [0.0, 0.0, 0.03], radius: 0.06}
    - {frame: panda_link4, offset: [-0.035, 0.03, 0.04], radius: 0.05}
    - {frame: panda_link4, offset: [-0.05, 0.04, 0.01], radius: 0.055}
    - {frame: panda_link4, offset: [0.0, 0.0, 0.0], radius: 0.06}
    - {frame: panda_link4, offset: [-0.0825, 0.064, 0.0], radius: 0.06}
    - {frame: panda_link4, offset: [-0.0825, 0.104, 0.0], radius: 0.06}
    - {frame: panda_link5, offset: [0.0, 0.0, -0.24], radius: 0.06}
    - {frame: panda_link5, offset: [0.0, 0.0, -0.21], radius: 0.06}
    - {frame: panda_link5, offset: [0.0, 0.09, -0.055], radius: 0.035}
    - {frame: panda_link5, offset: [0.0, 0.085, -0.08], radius: 0.035}
    - {frame: panda_link5, offset: [0.0, 0.085, -0.11], radius: 0.035}
    - {frame: panda_link5, offset: [0.0, 0.08, -0.13], radius: 0.035}
    - {frame: panda_link5, offset: [0.0, 0.08, -0.15], radius: 0.035}
    - {frame: panda_link5, offset: [0.0, 0.07, -0.16], radius: 0.04}
    - {frame: panda_link5, offset: [0.0, 0.08, -0.02], radius: 0.05}
    - {frame: panda_link5, offset: [0.0, 0.08, 0.0], radius: 0.055}
    - {frame: panda_link5, offset: [0.0, 0.05, -0.2], radius: 0.055}
    - {frame: panda_link5, offset: [0.0, 0.07, 0.0], radius: 0.06}
    - {frame: panda_link6, offset: [0.08, 0.03, 0.0], radius: 0.06}
    - {frame: panda_link6, offset: [0.04, 0.01, 0.0], radius: 0.06}
    - {frame: panda_link6, offset: [0.04, 0.0, 0.0], radius: 0.06}
    - {frame: panda_link6, offset: [0.0, 0.0, 0.01], radius: 0.06}
    - {frame: panda_link6, offset: [0.0, 0.0, -0.03], radius: 0.05}
    - {frame: panda_link7, offset: [0.0, 0.0, 0.06], radius: 0.06}
    - {frame: panda_link7, offset: [0.0, 0.0, 0.01], radius: 0.05}
    - {frame: panda_link8, offset: [0.042, 0.042, -0.02], radius: 0.04}
workspace:
  boundary: {center: [0.5, 0.0, 0.4], radius: 0.6}
  obstacles:
    - {center: [0.5, 0.0, 0.17], semi_axes: [0.2, 0.25, 0.1], exponent: 8}
    - {center: [0.349, -0.286, 0.55], radius: 0.04}
    - {center: [0.255, 0.288, 0.523], radius: 0.04}
path:
  circle: {center: [0.5, 0.0, 0.45], radius: 0.12, normal: [1.0, 0.0, 0.0]}
  direction: counterclockwise
  speed: 0.2
  speed_law: task
  rest_posture: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]
initial: {joints: [-0.824, -0.06, -0.39, -2.215, 0.705, 1.643, 0.785], r0: nearest}
controller: {law: proposed, kappa: 8, start_potential: 4.0, influence_distance: 0.05, k: 10.0,
             D1: [15.0, 15.0, 8.0, 8.0, 3.0, 3.0, 3.0], D2: [7.5, 7.5, 4.0, 4.0, 1.5, 1.5, 1.5],
             gamma1: 1.0, gamma2: 10.0, gamma3: 0.8, gamma4: 5.0}
implementation: {filter_time_constant: 0.0, sample_period: 0.0}
simulation: {duration: 20.0}
