# A holonomic mobile base (models/mobile_base.urdf) in a circular arena.
# q = (x, y) is the base's position in the world X-Y plane, in m: the
# obstacles are literally spheres (discs) in q, f is the identity.
# Three pillars stand in the arena; the path is a closed spline through six
# waypoints around the middle pillar.
#
# The gains are the paper's (tuned for its arm) carried over by the scaling
# rule of diagrams/scaling_study.py, with L = 1.9606 (the square root of the
# ratio of the areas of F in q: 18.45 m^2 here, 4.800 rad^2 for the arm),
# mu = 13.530 (M_xx = 21 kg against the arm's M_11 = 1.5522 kg m^2 averaged
# along its path) and no change of time scale: k = mu L^2 10,
# gamma4 = mu L^2 5, gamma2 = 10 (mu L^2)^0.2, D2 = mu 30 and
# D1 = mu (0.75 + 60) - 5 (the arm's joint-1 gains and damping, the base's
# damping of 5 N s/m), kappa, gamma1 and gamma3 unchanged, and lambda =
# 256 L^16 P_arm / P_base = 386.20, which gives Psi^(1/kappa) along the path
# L^2 times the arm's (P: the mean of prod_i O_i along each path).
# `python -m diagrams.scaling_study` recomputes them. The paper's gains
# unchanged leave the base far too soft (kU(0) = 1.26 of k = 10): after 30 s
# it is still 5 cm from its reference, and it passes 0.5 mm from a pillar.
# With these it is within 1e-3 m from 17.1 s on.
#
# path.speed is 0.2 m/s: the path passes 14 mm from the pillar at
# (1.6, 0.9), and at 0.5 m/s the base, still 10 cm behind its reference
# there, passes 1.5 mm from it (7.9 mm at 0.2 m/s).
arm: {urdf: package://navtrack/mobile_base.urdf, end_effector_frame: center}
workspace:
  boundary: {center: [0.0, 0.0], radius: 2.5}
  obstacles:
    - {center: [0.0, 0.0], radius: 0.45}
    - {center: [1.6, 0.9], radius: 0.3}
    - {center: [-1.3, -1.2], radius: 0.3}
path:
  waypoints: [[1.5, 0.0], [0.8, 1.3], [-0.8, 1.3], [-1.5, 0.0], [-0.8, -1.1], [0.8, -1.3]]
  speed: 0.2
  speed_law: task
initial: {end_effector: [1.9, -1.2], joint_guess: [1.9, -1.2], r0: nearest}
controller: {law: proposed, kappa: 8, lambda: 386.203, k: 520.062, D1: [816.919, 816.919],
             D2: [405.886, 405.886], gamma1: 1.0, gamma2: 22.0400, gamma3: 0.8, gamma4: 260.031}
implementation: {filter_time_constant: 0.0, sample_period: 0.0}
simulation: {duration: 30.0}
