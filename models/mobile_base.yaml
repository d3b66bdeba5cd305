# A holonomic mobile base (models/mobile_base.urdf) in a circular arena.
# q = (x, y) is the base's position in the world X-Y plane, in m: the
# obstacles are literally spheres (discs) in q, f is the identity.
# Three pillars stand in the arena; the path is a closed spline through six
# waypoints around the middle pillar. The gains follow the README's scaling
# rule for a workspace 5 times the paper's and a mass of about 20 kg.
arm: {urdf: package://navtrack/mobile_base.urdf, end_effector_frame: center}
workspace:
  boundary: {center: [0.0, 0.0], radius: 2.5}
  obstacles:
    - {center: [0.0, 0.0], radius: 0.45}
    - {center: [1.6, 0.9], radius: 0.3}
    - {center: [-1.3, -1.2], radius: 0.3}
path:
  waypoints: [[1.5, 0.0], [0.8, 1.3], [-0.8, 1.3], [-1.5, 0.0], [-0.8, -1.1], [0.8, -1.3]]
  speed: 0.5
  speed_law: task
initial: {end_effector: [1.9, -1.2], joint_guess: [1.9, -1.2], r0: nearest}
controller: {law: proposed, kappa: 8, lambda: 256.0, k: 10.0, D1: [60.0, 60.0], D2: [30.0, 30.0],
             gamma1: 1.0, gamma2: 10.0, gamma3: 0.8, gamma4: 5.0}
implementation: {filter_time_constant: 0.0, sample_period: 0.0}
simulation: {duration: 30.0}
