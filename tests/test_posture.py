"""The posture rule of a redundant arm (systems/posture.py) and the path it
gives (systems/reference_path.py, PostureTaskPath), each against an
independent computation: the KKT conditions evaluated directly, a
minimisation by another method (random feasible perturbations, a closed-form
parametrisation of the self-motion), finite differences, and, for nq = d,
today's inverse kinematics.

Models: Drake's Panda (models/panda_arm.urdf, nq = 7 against d = 3), the
planar three-link arm of tests/three_link_planar.urdf (nq = 3 against d = 2,
whose self-motion has a closed form) and the square spatial arm
(models/spatial_arm.urdf, nq = d = 3).
"""

from pathlib import Path

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from diagrams.robot import load_plant
from systems.kinematics import IKError, PlantKinematics
from systems.posture import PostureRule, PostureSolver
from systems.reference_path import PostureTaskPath, TaskSpacePath
from systems.task_curves import CircleCurve

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""A Panda pose inside its limits; the flange at about (0.307, 0, 0.590) m."""

PANDA_CIRCLE = dict(center=[0.45, 0.0, 0.45], radius=0.1, normal=[1.0, 0.0, 0.0])
"""A vertical circle in front of the Panda, turning about +X."""

THREE_LINK_URDF = str(Path(__file__).resolve().parent / "three_link_planar.urdf")
LINKS = np.array([0.4, 0.35, 0.25])
"""The three-link arm's link lengths [m] (tests/three_link_planar.urdf)."""

THREE_LINK_REST = np.array([0.3, 0.8, 0.6])
THREE_LINK_X = np.array([0.55, 0.35])
"""A point well inside the three-link arm's reach (|x| = 0.65 m of 1 m)."""

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def panda():
    return PlantKinematics(
        load_plant("package://navtrack/panda_arm.urdf"), "end_effector", 3
    )


@pytest.fixture(scope="module")
def three_link():
    return PlantKinematics(load_plant(THREE_LINK_URDF), "end_effector", 2)


@pytest.fixture(scope="module")
def panda_path(panda):
    """The posture path of the vertical circle from the ready pose (rest =
    the ready pose, unit weights): tabulated once, a few seconds."""
    return PostureTaskPath(
        curve=CircleCurve(**PANDA_CIRCLE),
        kinematics=panda,
        guess=READY,
        rule=PostureRule.make(READY),
        speed=0.2,
    )


def three_link_forward(q):
    """x = f(q) of the three-link arm in closed form."""
    angles = np.cumsum(q)
    return np.array([LINKS @ np.cos(angles), LINKS @ np.sin(angles)])


def three_link_self_motion(x, psi, elbow, rest):
    """The posture reaching x with the last link at angle psi (from +X) on
    the elbow branch (+1 or -1), each angle taken within pi of `rest` (f is
    2 pi periodic in every joint, so this is the copy nearest the rest
    posture); None where the wrist is out of reach."""
    wrist = x - LINKS[2] * np.array([np.cos(psi), np.sin(psi)])
    c2 = (wrist @ wrist - LINKS[0] ** 2 - LINKS[1] ** 2) / (2 * LINKS[0] * LINKS[1])
    if abs(c2) > 1.0:
        return None
    t2 = elbow * np.arccos(c2)
    t1 = np.arctan2(wrist[1], wrist[0]) - np.arctan2(
        LINKS[1] * np.sin(t2), LINKS[0] + LINKS[1] * np.cos(t2)
    )
    q = np.array([t1, t2, psi - t1 - t2])
    return rest + (q - rest + np.pi) % (2 * np.pi) - np.pi


def objective(q, rule):
    return 0.5 * float(np.sum(rule.weights * (q - rule.rest) ** 2))


def polished(solver, x, guess):
    """The rule's solution at x, Newton-polished two steps beyond solve's
    stopping test, so that it is exact to rounding (quadratic convergence
    from solve's residual of at most 1e-12)."""
    q, mu = solver.solve(x, guess)
    n = q.size
    for _ in range(2):
        K = solver.kkt_matrix(q, mu)[0]
        step = np.linalg.solve(K, -solver.kkt_residual(q, mu, x))
        q, mu = q + step[:n], mu + step[n:]
    return q


# The test model.


def test_the_three_link_arm_is_the_closed_form(three_link):
    # The URDF written for these tests against its comment's formula: the
    # same sums of cosines and sines, to rounding (1e-15 m).
    rng = np.random.default_rng(0)
    for q in rng.uniform(-np.pi, np.pi, (20, 3)):
        np.testing.assert_allclose(
            three_link.forward(q), three_link_forward(q), rtol=0, atol=1e-15
        )
    assert three_link.num_positions == 3 and three_link.dimension == 2


# 1. The KKT conditions along the path, and the table's deviation.


def test_the_posture_path_satisfies_the_kkt_conditions(panda_path, panda):
    # At table points, midpoints and random r over three laps: the
    # stationarity residual ||W (phi - q_rest) - J^T mu_ls|| and the task
    # residual ||f(phi) - x||, with mu_ls the least-squares multipliers and
    # J, H from the plant, evaluated here (not through the solver). The
    # table may deviate from the rule's solution q* by 1e-7 rad per joint
    # (TABLE_DEVIATION), so |phi - q*| <= sqrt(n) 1e-7 and, to first order,
    #   ||f(phi) - x|| <= ||J||_2 sqrt(n) 1e-7,
    #   stationarity <= (max w + sum_k |mu_k| ||H_k||_2) sqrt(n) 1e-7
    # (mu_ls minimises the residual, so it is at most the residual with mu*).
    # The bounds are computed at each point; the measured residuals are
    # about 1e-14, far below.
    rule = panda_path.solver.rule
    curve = panda_path.curve
    r_table = panda_path.table[0]
    step = r_table[1] - r_table[0]
    rng = np.random.default_rng(1)
    rs = np.concatenate(
        [
            r_table[::20],
            r_table[:-1:20] + 0.5 * step,
            rng.uniform(-2 * np.pi, 4 * np.pi, 60),
        ]
    )
    deviation = np.sqrt(panda.num_positions) * PostureTaskPath.TABLE_DEVIATION
    for r in rs:
        phi = panda_path.evaluate(float(r)).phi
        x = curve.evaluate(float(r))[0]
        J = panda.jacobian(phi)
        gradient = rule.weights * (phi - rule.rest)
        mu = np.linalg.lstsq(J.T, gradient, rcond=None)[0]
        H = panda.hessians(phi)
        curvature = sum(
            abs(m) * np.linalg.norm(Hk, 2) for m, Hk in zip(mu, H, strict=True)
        )
        stationarity_bound = (np.max(rule.weights) + curvature) * deviation
        task_bound = np.linalg.norm(J, 2) * deviation
        assert np.linalg.norm(gradient - J.T @ mu) <= stationarity_bound
        assert np.linalg.norm(panda.forward(phi) - x) <= task_bound


def test_the_table_is_within_1e6_rad_of_the_rule(panda_path):
    # The contract: the table deviates from the KKT solution by at
    # most 1e-6 rad. The path's own measure, and independently: at random r
    # and at midpoints (where the interpolation error peaks), the rule
    # solved afresh from phi(r) + 1e-3 rad noise (PostureSolver.solve,
    # tolerance 1e-12) against the interpolated phi(r). Measured: 5e-14 rad
    # by the path's measure, 9e-13 rad afresh (solve's own 1e-12 tolerance).
    assert panda_path.max_joint_deviation <= PostureTaskPath.TABLE_DEVIATION
    assert panda_path.max_joint_deviation <= 1e-6
    solver, curve = panda_path.solver, panda_path.curve
    r_table = panda_path.table[0]
    rng = np.random.default_rng(2)
    midpoints = r_table[:-1:15] + 0.5 * (r_table[1] - r_table[0])
    for r in np.concatenate([rng.uniform(0.0, 2 * np.pi, 40), midpoints]):
        phi = panda_path.evaluate(float(r)).phi
        start = phi + rng.normal(0.0, 1e-3, phi.size)
        q, _ = solver.solve(curve.evaluate(float(r))[0], start)
        assert np.max(np.abs(q - phi)) <= 1e-6


def coarse_weighted_path(panda):
    """A tilted circle with heavy weights on the first three joints, from 8
    table points per lap: the refinement stops at 32, where the midpoint
    deviation is largest on panda_joint5 (index 4)."""
    return PostureTaskPath(
        curve=CircleCurve(center=[0.4, 0.1, 0.5], radius=0.12, normal=[1, 1, 1]),
        kinematics=panda,
        guess=READY,
        rule=PostureRule.make(READY, [10, 10, 10, 1, 1, 1, 1]),
        speed=0.2,
        samples=8,
    )


def test_the_table_deviation_bounds_every_joint(panda):
    # The table's refinement must hold every joint within TABLE_DEVIATION at
    # the midpoints, as its docstring says (max over the joints). Checked by
    # solving the rule afresh at every midpoint from a perturbed start; the
    # Newton solution is exact to 1e-12, far below the 1e-7 tested.
    dut = coarse_weighted_path(panda)
    r_table = dut.table[0]
    rng = np.random.default_rng(3)
    worst = 0.0
    for r in r_table[:-1] + 0.5 * (r_table[1] - r_table[0]):
        phi = dut.evaluate(float(r)).phi
        q, _ = dut.solver.solve(
            dut.curve.evaluate(float(r))[0], phi + rng.normal(0.0, 1e-3, 7)
        )
        worst = max(worst, float(np.max(np.abs(q - phi))))
    assert worst <= PostureTaskPath.TABLE_DEVIATION, worst
    assert dut.max_joint_deviation >= 0.99 * worst


def test_a_posture_path_has_one_coordinate_per_joint(panda_path):
    assert panda_path.num_positions == 7
    assert panda_path.evaluate(1.0).phi.size == 7


# 2. The solution is a minimum.


def test_the_solution_is_a_local_minimum_on_the_constraint_manifold(panda):
    # 200 random feasible postures near the solution q*: q* + Z dz (Z an
    # orthonormal basis of J's null space, |dz| from 1e-3 to 0.1 rad),
    # projected back onto f(q) = x by least-norm Gauss-Newton
    # (PlantKinematics.inverse, to 1e-12 m). None has a lower objective.
    # Slack: a projected posture misses f(q) = x by up to 1e-12 m, which can
    # lower the objective by |mu| 1e-12 (mu is its sensitivity to x, |mu| ~
    # 3 here); the least increase measured, 5e-7 at |dz| = 1e-3, is far
    # above.
    rule = PostureRule.make(READY, [1.0, 2.0, 1.0, 1.0, 0.5, 1.0, 3.0])
    dut = PostureSolver(panda, rule)
    x = np.array([0.45, 0.07, 0.52])
    q, mu = dut.solve(x, READY)
    best = objective(q, rule)
    slack = 1e-12 * (1.0 + np.linalg.norm(mu))
    _, _, vt = np.linalg.svd(panda.jacobian(q))
    Z = vt[3:].T
    rng = np.random.default_rng(4)
    for _ in range(200):
        dz = rng.normal(size=Z.shape[1])
        dz *= rng.uniform(1e-3, 0.1) / np.linalg.norm(dz)
        other = panda.inverse(x, q + Z @ dz)
        assert np.linalg.norm(panda.forward(other) - x) <= 1e-12
        assert objective(other, rule) > best - slack


def golden_section(function, lo, hi, iterations=80):
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(iterations):
        a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
        if function(a) < function(b):
            hi = b
        else:
            lo = a
    return 0.5 * (lo + hi)


def test_the_three_link_solution_is_the_closed_form_minimum(three_link):
    # The self-motion of the three-link arm at x is a closed curve,
    # parametrised by the last link's angle psi on two elbow branches
    # (closed form, no Drake, no KKT system). Its minimum of the objective,
    # over a 4001-point grid and then refined by golden-section search, is
    # the solver's solution. Golden section finds psi to about sqrt(eps)
    # (~1e-8, the objective being flat to rounding closer in), and dq/dpsi
    # is of order 1 here: 1e-6 on q (measured 3e-9).
    rule = PostureRule.make(THREE_LINK_REST, [1.0, 0.5, 2.0])
    x = THREE_LINK_X
    q, _ = PostureSolver(three_link, rule).solve(x, THREE_LINK_REST)

    def value(psi, elbow):
        posture = three_link_self_motion(x, psi, elbow, rule.rest)
        return np.inf if posture is None else objective(posture, rule)

    grid = np.linspace(-np.pi, np.pi, 4001)
    candidates = [(value(p, e), p, e) for e in (1, -1) for p in grid]
    least, psi, elbow = min(candidates)
    spacing = grid[1] - grid[0]
    psi = golden_section(lambda p: value(p, elbow), psi - spacing, psi + spacing)
    want = three_link_self_motion(x, psi, elbow, rule.rest)
    np.testing.assert_allclose(three_link_forward(want), x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q, want, rtol=0, atol=1e-6)
    assert objective(q, rule) <= least


# 3. phi' and phi'' against finite differences.


def test_the_derivatives_match_differences_of_exact_solutions(panda_path, panda):
    # phi' and phi'' from the differentiated KKT system at the rule's exact
    # solution q(r), against central differences of exact solutions at
    # r +- h (polished to rounding, |q| <= 2.4 rad).
    #   phi':  h = 1e-4, truncation h^2 |q'''| / 6 and rounding
    #          eps |q| / h = 5e-12: 1e-8 (measured 2.3e-10);
    #   phi'': h = 1e-3, truncation h^2 |q''''| / 12 and rounding
    #          4 eps |q| / h^2 = 2e-9: 1e-7 (measured 1.4e-8).
    solver, curve = panda_path.solver, panda_path.curve
    rng = np.random.default_rng(5)
    for r in rng.uniform(0.0, 2 * np.pi, 6):
        guess = panda_path.evaluate(float(r)).phi

        def exact(s, guess=guess):
            return polished(solver, curve.evaluate(float(s))[0], guess)

        q = exact(r)
        _, dx, ddx = curve.evaluate(float(r))
        dq, _, ddq, _ = solver.derivatives(q, dx, ddx)
        h = 1e-4
        np.testing.assert_allclose(
            dq, (exact(r + h) - exact(r - h)) / (2 * h), rtol=0, atol=1e-8
        )
        h = 1e-3
        np.testing.assert_allclose(
            ddq, (exact(r + h) - 2 * q + exact(r - h)) / h**2, rtol=0, atol=1e-7
        )
        # and the interpolated path carries these derivatives (1e-6: the
        # table's 1e-7 deviation from q times the derivatives' sensitivity
        # to q, below 10 here; measured 8e-14 and 3e-11)
        point = panda_path.evaluate(float(r))
        np.testing.assert_allclose(point.dphi, dq, rtol=0, atol=1e-6)
        np.testing.assert_allclose(point.ddphi, ddq, rtol=0, atol=1e-6)


def test_the_interpolated_path_is_differentiated_exactly(panda_path):
    # The quintic Hermite's phi' and phi'' are its own derivatives: central
    # differences of evaluate with h = 1e-4 (truncation h^2 |phi'''| / 6 <
    # 1e-9; rounding of the interpolation, about 100 eps |phi| / step = 7e-12
    # in phi' and 100 eps |phi| / step^2 = 1e-9 in phi'' with step = 2 pi /
    # 720, divided by h): 1e-8 for phi', 1e-7 for phi'' (measured 2.3e-10
    # and 8e-10). The AutoDiffXd evaluation in r gives the same phi' to
    # rounding (1e-12, the same polynomial differentiated by the chain rule;
    # measured 1.3e-13).
    rng = np.random.default_rng(6)
    h = 1e-4
    for r in rng.uniform(-2 * np.pi, 4 * np.pi, 40):
        point = panda_path.evaluate(float(r))
        plus = panda_path.evaluate(float(r + h))
        minus = panda_path.evaluate(float(r - h))
        np.testing.assert_allclose(
            point.dphi, (plus.phi - minus.phi) / (2 * h), rtol=0, atol=1e-8
        )
        np.testing.assert_allclose(
            point.ddphi, (plus.dphi - minus.dphi) / (2 * h), rtol=0, atol=1e-7
        )
        ad = panda_path.evaluate(AutoDiffXd(float(r), np.array([1.0])))
        slope = np.array([entry.derivatives()[0] for entry in ad.phi])
        np.testing.assert_allclose(slope, point.dphi, rtol=0, atol=1e-12)


# 4. The kinematics' higher derivatives.


@pytest.mark.parametrize("model", ["panda", "three_link"])
def test_hessians_and_third_derivatives_match_differences(model, request):
    # hessians(q)[k, i, m] against central differences of J in q_m, and
    # third_derivative_times(q, v)[k, m] against central differences of
    # Jdot(q, v) v in q_m (v fixed). h = 1e-5: truncation h^2 |f''''| / 6 ~
    # 2e-11 (derivatives of order 1 for a 1 m arm), rounding eps |J| / h ~
    # 2e-11: 1e-9 (measured 2e-11 and 3e-11). The Hessians are symmetric to
    # rounding.
    kinematics = request.getfixturevalue(model)
    n = kinematics.num_positions
    rng = np.random.default_rng(7)
    h = 1e-5
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, n)
        v = rng.uniform(-1.0, 1.0, n)
        H = kinematics.hessians(q)
        T = kinematics.third_derivative_times(q, v)
        assert H.shape == (kinematics.dimension, n, n)
        assert T.shape == (kinematics.dimension, n)
        dJ = np.stack(
            [
                (kinematics.jacobian(q + h * e) - kinematics.jacobian(q - h * e))
                / (2 * h)
                for e in np.eye(n)
            ],
            axis=-1,
        )
        dbias = np.stack(
            [
                (
                    kinematics.jacobian_dot_times(q + h * e, v)
                    - kinematics.jacobian_dot_times(q - h * e, v)
                )
                / (2 * h)
                for e in np.eye(n)
            ],
            axis=-1,
        )
        np.testing.assert_allclose(H, dJ, rtol=0, atol=1e-9)
        np.testing.assert_allclose(T, dbias, rtol=0, atol=1e-9)
        np.testing.assert_allclose(H, np.swapaxes(H, 1, 2), rtol=0, atol=1e-14)


# 5. nq = d: the posture rule is the inverse kinematics.


def test_for_a_square_arm_the_rule_is_the_inverse_kinematics():
    # The spatial arm (nq = d = 3) with the circle of models/spatial_arm.yaml:
    # f(q) = x fixes q, so neither the rest posture nor the weights matter
    # (deliberately odd ones here). The Newton iterates in q are the same
    # (the KKT step's q part is J^-1 (x - f(q)) when J is square), both stop
    # at ||f(q) - x|| <= 1e-12 m, and sigma_min(J) >= 0.28 on the path, so
    # the tables agree to 2 * 1e-12 / 0.28 = 7e-12 rad: 1e-11. phi' and
    # phi'' solve the same square systems (J q' = x', J q'' = x'' - Jdot q')
    # inside a 6 x 6 one, and depend on q with gains below 10: 1e-10.
    # Measured: 0 on r, 1e-15 on the rest.
    kinematics = PlantKinematics(
        load_plant("package://navtrack/spatial_arm.urdf"), "end_effector", 3
    )
    curve = CircleCurve(center=[0.55, 0.0, 0.3], radius=0.16, normal=[0.0, 0.5, 1.0])
    guess = np.array([0.0, -0.6, 1.4])
    rule = PostureRule.make([2.0, -1.0, 0.5], [3.0, 1.0, 0.2])
    inverse = TaskSpacePath(curve=curve, kinematics=kinematics, guess=guess, speed=0.3)
    dut = PostureTaskPath(
        curve=curve, kinematics=kinematics, guess=guess, rule=rule, speed=0.3
    )
    (r_a, phi_a, dphi_a, ddphi_a) = inverse.table
    (r_b, phi_b, dphi_b, ddphi_b) = dut.table
    np.testing.assert_array_equal(r_a, r_b)
    np.testing.assert_allclose(phi_b, phi_a, rtol=0, atol=1e-11)
    np.testing.assert_allclose(dphi_b, dphi_a, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ddphi_b, ddphi_a, rtol=0, atol=1e-10)
    # PostureSolver.solve is kinematics.inverse from the same start (1e-11 as
    # above; measured 1e-17).
    solver = PostureSolver(kinematics, rule)
    rng = np.random.default_rng(8)
    for r in rng.uniform(0.0, 2 * np.pi, 10):
        x = curve.evaluate(float(r))[0]
        start = inverse.phi(float(r)) + rng.normal(0.0, 1e-2, 3)
        np.testing.assert_allclose(
            solver.solve(x, start)[0],
            kinematics.inverse(x, start),
            rtol=0,
            atol=1e-11,
        )


# 6. What the rule refuses.


def three_link_maximum(x, rule):
    """The posture of largest objective on the three-link arm's self-motion
    at x (grid over psi and both elbows): near a KKT point that is a
    maximum along the one-dimensional self-motion."""
    grid = np.linspace(-np.pi, np.pi, 4001)
    postures = [
        three_link_self_motion(x, p, e, rule.rest) for e in (1, -1) for p in grid
    ]
    postures = [q for q in postures if q is not None]
    return max(postures, key=lambda q: objective(q, rule))


def test_a_maximum_along_the_self_motion_is_reported_as_a_saddle(three_link):
    # The three-link arm's self-motion is one-dimensional: the largest
    # objective along it is a KKT point whose reduced Hessian is negative
    # (measured -0.59). Newton from the grid's largest finds that KKT point
    # and refuses it, and check_minimum refuses it directly.
    rule = PostureRule.make(THREE_LINK_REST)
    dut = PostureSolver(three_link, rule)
    worst = three_link_maximum(THREE_LINK_X, rule)
    with pytest.raises(IKError, match="is a saddle of the posture rule"):
        dut.solve(THREE_LINK_X, worst)
    with pytest.raises(IKError, match="is a saddle of the posture rule"):
        dut.check_minimum(worst, dut.multipliers(worst))
    # the minimum passes the same check
    q, mu = dut.solve(THREE_LINK_X, THREE_LINK_REST)
    dut.check_minimum(q, mu)


def test_a_path_seeded_at_a_saddle_names_r(three_link):
    rule = PostureRule.make(THREE_LINK_REST)
    worst = three_link_maximum(THREE_LINK_X, rule)
    curve = CircleCurve(center=THREE_LINK_X - [0.1, 0.0], radius=0.1)  # x(0) = x
    with pytest.raises(IKError) as raised:
        PostureTaskPath(
            curve=curve, kinematics=three_link, guess=worst, rule=rule, speed=0.2
        )
    message = str(raised.value)
    assert message.startswith("the posture rule fails at r = 0.0000 on the path")
    assert "saddle" in message


def test_a_singular_jacobian_is_reported(three_link):
    # The stretched arm (q = 0, x = (1, 0), the edge of the reach): J has
    # rank 1. With the rest posture there too, q = 0 satisfies the KKT
    # conditions exactly, and the rule refuses it for its Jacobian.
    dut = PostureSolver(three_link, PostureRule.make(np.zeros(3)))
    with pytest.raises(IKError, match="meets a singular Jacobian"):
        dut.solve([1.0, 0.0], np.zeros(3))
    with pytest.raises(IKError, match="meets a singular Jacobian"):
        dut.check_minimum(np.zeros(3), np.zeros(2))


@pytest.mark.parametrize("x", [[1.3, 0.0], [0.0, 1.05], [2.0, 2.0]])
def test_an_unreachable_point_is_refused(three_link, x):
    # Beyond the 1 m reach no posture satisfies f(q) = x: Newton stalls or
    # runs out of iterations (measured: the latter, after 50), either way an
    # IKError naming x.
    dut = PostureSolver(three_link, PostureRule.make(THREE_LINK_REST))
    with pytest.raises(IKError, match=r"stalled|did not converge") as raised:
        dut.solve(x, THREE_LINK_REST)
    assert f"for x = {np.round(x, 6).tolist()}" in str(raised.value)


def test_a_path_that_leaves_the_reach_names_r(three_link):
    # A circle of radius 0.45 m about (0.5, 0.3): it starts inside the reach
    # (|x(0)| = 0.996 m) and leaves it soon after (|x| up to 1.03 m), so the
    # rule fails a little after r = 0 and says where.
    rule = PostureRule.make(THREE_LINK_REST)
    with pytest.raises(IKError) as raised:
        PostureTaskPath(
            curve=CircleCurve(center=[0.5, 0.3], radius=0.45),
            kinematics=three_link,
            guess=THREE_LINK_REST,
            rule=rule,
            speed=0.2,
        )
    message = str(raised.value)
    assert message.startswith("the posture rule fails at r = 0.0"), message
    assert not message.startswith("the posture rule fails at r = 0.0000")


def test_a_branch_that_does_not_close_after_a_lap_is_refused(three_link):
    # A circle about the base: joint 1 turns once per lap, but the rule's
    # objective is not periodic in q (the rest posture is one point of R^3),
    # so after a lap the continued minimum is not the start plus whole turns:
    # the other joints have moved to balance joint 1's 2 pi.
    rule = PostureRule.make(THREE_LINK_REST)
    with pytest.raises(IKError, match="branch does not close"):
        PostureTaskPath(
            curve=CircleCurve(center=[0.0, 0.0], radius=0.6),
            kinematics=three_link,
            guess=THREE_LINK_REST,
            rule=rule,
            speed=0.2,
        )


# 7. The rule's own refusals.


@pytest.mark.parametrize(
    "rest, weights, message",
    [
        ([0.0, 0.0, 0.0], [1.0, 1.0], "the posture weights have 2 entries but the "),
        ([0.0, 0.0, 0.0], [1.0, 0.0, 1.0], "every posture weight must be positive"),
        ([0.0, 0.0, 0.0], [1.0, -2.0, 1.0], "every posture weight must be positive"),
        ([0.0, np.nan, 0.0], None, "the rest posture and the weights must be finite"),
        ([0.0, np.inf, 0.0], None, "the rest posture and the weights must be finite"),
        ([0.0, 0.0], [1.0, np.inf], "the rest posture and the weights must be finite"),
        ([0.0, 0.0], [1.0, np.nan], "the rest posture and the weights must be finite"),
    ],
)
def test_the_rule_refuses_bad_numbers(rest, weights, message):
    with pytest.raises(ValueError, match=message):
        PostureRule.make(rest, weights)


def test_the_rule_is_read_only_and_defaults_to_unit_weights():
    dut = PostureRule.make([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(dut.weights, [1.0, 1.0, 1.0])
    with pytest.raises(ValueError):
        dut.rest[0] = 1.0


def test_the_solver_and_path_refuse_mismatched_sizes(three_link):
    with pytest.raises(ValueError, match="the posture rule has 7 entries"):
        PostureSolver(three_link, PostureRule.make(READY))
    with pytest.raises(ValueError, match="the curve has 3 coordinates"):
        PostureTaskPath(
            curve=CircleCurve(**PANDA_CIRCLE),
            kinematics=three_link,
            guess=THREE_LINK_REST,
            rule=PostureRule.make(THREE_LINK_REST),
            speed=0.2,
        )


def test_the_table_rows_are_the_derivatives_computed_afresh(panda_path, panda):
    # The table keeps each row's phi'' from the call that found its phi'
    # (one KKT matrix for both), and the solver keeps the last q's J and H.
    # Both are caches of pure functions of (q, r), so every row must equal,
    # bit for bit, a fresh solver's derivatives at the row (the last row of
    # a closed path is the first one a lap later, stored as such).
    fresh = PostureSolver(panda, panda_path.solver.rule)
    rows = len(panda_path._r) - (1 if panda_path.period is not None else 0)
    for j in range(rows):
        q, r = panda_path._phi[j], float(panda_path._r[j])
        _, dx, ddx = panda_path.curve.evaluate(r)
        dq, _, ddq, _ = fresh.derivatives(q, dx, ddx)
        np.testing.assert_array_equal(panda_path._dphi[j], dq)
        np.testing.assert_array_equal(panda_path._ddphi[j], ddq)
    assert not panda_path._pending_second  # nothing kept past the table


def test_the_kept_jacobians_are_those_of_the_q_asked(panda):
    # A solver asked at q1, q2, then q1 again returns for each exactly what a
    # solver that never saw the others returns, and its kept arrays cannot
    # be written through.
    rule = PostureRule.make(READY)
    dut = PostureSolver(panda, rule)
    q1, q2 = READY, READY + 0.1
    mu = np.array([0.3, -0.2, 0.1])
    for q in (q1, q2, q1, q1):
        K, J, H = dut.kkt_matrix(q, mu)
        K0, J0, H0 = PostureSolver(panda, rule).kkt_matrix(q, mu)
        for got, want in ((K, K0), (J, J0), (H, H0)):
            np.testing.assert_array_equal(got, want)
        assert not J.flags.writeable and not H.flags.writeable
