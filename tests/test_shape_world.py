"""Psi over (point, shape) pairs: the whole robot among spheres and
superellipsoids (systems/navigation_function.py, ShapeWorld)."""

from decimal import Decimal, getcontext

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from diagrams.robot import load_plant
from systems import float_kernel
from systems.kinematics import RobotPoints
from systems.navigation_function import (
    CollisionSphere,
    ShapeWorld,
    SphereWorld,
    factor_levels,
    factor_values,
    navigation_value_and_gradients,
    shape_navigation_value_and_gradients,
)
from systems.shapes import Sphere, Superellipsoid

K, KAPPA = 10.0, 8

# The spatial arm (models/spatial_arm.urdf) with four collision spheres on its
# links among a sphere wall, a sphere, an ellipsoid and a rounded box.
SPHERES = (
    CollisionSphere("upper_arm", np.array([0.3, 0.0, 0.0]), 0.05),
    CollisionSphere("upper_arm", np.array([0.45, 0.0, 0.0]), 0.05),
    CollisionSphere("forearm", np.array([0.2, 0.0, 0.0]), 0.04, inside_boundary=True),
    CollisionSphere("forearm", np.array([0.35, 0.0, 0.0]), 0.04),
)
WALL = Sphere.make([0.55, 0.0, 0.3], 0.6)
OBSTACLES = (
    Sphere.make([0.55, 0.0, 0.3], 0.06),
    Superellipsoid.make([0.75, 0.1, 0.25], [0.05, 0.03, 0.04], 2, [0.3, -0.2, 0.5]),
    Superellipsoid.make([0.45, -0.2, 0.2], [0.04, 0.06, 0.03], 8, [0.0, 0.4, 0.1]),
)
WORLD = ShapeWorld(boundary=WALL, obstacles=OBSTACLES, spheres=SPHERES)
Q = np.array([0.2, -0.5, 1.3])  # every point clear of every shape


@pytest.fixture(scope="module")
def arm():
    plant = load_plant("package://navtrack/spatial_arm.urdf")
    return plant, plant.CreateDefaultContext()


def points_at(arm, q, spheres=SPHERES):
    plant, context = arm
    plant.SetPositions(context, q)
    return RobotPoints(plant, "end_effector", spheres, 3).positions_and_jacobians(
        context
    )


def dut(arm, qbar, phi, world=WORLD, lam=1e6):
    points, jacobians = points_at(arm, qbar + phi, world.spheres)
    return shape_navigation_value_and_gradients(
        qbar, points, jacobians, world, kappa=KAPPA, lam=lam, k=K
    )


def test_pairs_are_the_end_effector_and_every_sphere_against_every_shape():
    # The end effector against the wall and the 3 obstacles; each sphere
    # against the 3 obstacles, and the wall where inside_boundary is true.
    assert [(p.point, p.shape) for p in WORLD.pairs] == (
        [(0, i) for i in range(4)]
        + [(1, i) for i in (1, 2, 3)]
        + [(2, i) for i in (1, 2, 3)]
        + [(3, i) for i in (0, 1, 2, 3)]
        + [(4, i) for i in (1, 2, 3)]
    )
    # A sphere-only world without collision spheres is the paper's.
    assert WORLD.sphere_world is None
    plain = ShapeWorld(boundary=WALL, obstacles=(OBSTACLES[0],))
    assert isinstance(plain.sphere_world, SphereWorld)


def test_robot_points_match_the_plant(arm):
    # Each point's position and Jacobian against the plant's own single-point
    # calls (exact: the same computation, grouped or not).
    from pydrake.multibody.tree import JacobianWrtVariable

    plant, context = arm
    points, jacobians = points_at(arm, Q)
    for j, sphere in enumerate(SPHERES):
        frame = plant.GetFrameByName(sphere.frame)
        p = plant.CalcPointsPositions(
            context, frame, sphere.offset.reshape(3, 1), plant.world_frame()
        )[:, 0]
        J = plant.CalcJacobianTranslationalVelocity(
            context,
            JacobianWrtVariable.kV,
            frame,
            sphere.offset,
            plant.world_frame(),
            plant.world_frame(),
        )
        np.testing.assert_allclose(points[j + 1], p, rtol=0, atol=1e-15)
        np.testing.assert_allclose(jacobians[j + 1], J, rtol=0, atol=1e-15)


def test_a_sphere_world_gives_the_papers_numbers(arm):
    # EE only among spheres: the pair product is the paper's Psi; the two
    # codes sum the same logarithms in the same order, so they agree to a few
    # rounding errors (1e-13 relative covers the exp/log chain).
    world = ShapeWorld(boundary=WALL, obstacles=(OBSTACLES[0],))
    sphere_world = world.sphere_world
    phi = np.array([0.1, -0.4, 1.2])
    qbar = np.array([0.05, -0.1, 0.08])
    points, jacobians = points_at(arm, qbar + phi, ())
    got = shape_navigation_value_and_gradients(
        qbar, points, jacobians, world, kappa=KAPPA, lam=256.0, k=K
    )
    want = navigation_value_and_gradients(
        qbar, points[0], jacobians[0], sphere_world, kappa=KAPPA, lam=256.0, k=K
    )
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-15)


def test_gradients_against_central_differences(arm):
    # dW/dqbar (q moves with qbar) and dW/dphi (q moves with phi, s fixed)
    # against central differences with h = 1e-6: truncation ~h^2 |W'''|
    # and rounding ~eps |W| / h, both below 1e-8 here for |W| <= 10.
    rng = np.random.default_rng(3)
    for _ in range(5):
        phi = Q + rng.uniform(-0.05, 0.05, 3)
        qbar = rng.uniform(-0.2, 0.2, 3)
        W, dW_dqbar, dW_dphi = dut(arm, qbar, phi)
        h = 1e-6
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            dq = (dut(arm, qbar + e, phi)[0] - dut(arm, qbar - e, phi)[0]) / (2 * h)
            dp = (dut(arm, qbar, phi + e)[0] - dut(arm, qbar, phi - e)[0]) / (2 * h)
            assert abs(dq - dW_dqbar[i]) <= 1e-7 * max(1.0, abs(dq)), (i, dq)
            assert abs(dp - dW_dphi[i]) <= 1e-7 * max(1.0, abs(dp)), (i, dp)


def test_gradients_in_autodiff(arm):
    # The same code in AutoDiffXd (the controller's scalar conversion): the
    # value equals the float one and the derivatives of W with respect to
    # qbar equal dW/dqbar (AutoDiffXd is exact up to rounding: 1e-12).
    from pydrake.autodiffutils import AutoDiffXd

    plant = load_plant("package://navtrack/spatial_arm.urdf").ToAutoDiffXd()
    context = plant.CreateDefaultContext()
    phi = np.array([0.1, -0.45, 1.25])
    qbar = np.array([0.07, -0.05, 0.06])
    qbar_ad = InitializeAutoDiff(qbar).reshape(-1)
    plant.SetPositions(context, qbar_ad + phi.astype(object) * AutoDiffXd(1.0))
    points, jacobians = RobotPoints(
        plant, "end_effector", SPHERES, 3
    ).positions_and_jacobians(context)
    W, _, _ = shape_navigation_value_and_gradients(
        qbar_ad, points, jacobians, WORLD, kappa=KAPPA, lam=1e6, k=K
    )
    want = dut(arm, qbar, phi)
    assert abs(ExtractValue(np.array([W]))[0, 0] - want[0]) <= 1e-12 * abs(want[0])
    np.testing.assert_allclose(
        ExtractGradient(np.array([W]))[0], want[1], rtol=1e-10, atol=1e-12
    )


def test_factor_levels_have_the_factors_sign_and_zero_set(arm):
    points, _ = points_at(arm, Q)
    values, _ = factor_values(points, WORLD)
    levels = factor_levels(points, WORLD)
    assert np.all(np.sign(levels) == np.sign(values)) and np.all(levels > 0)
    # A sphere's level near its surface is the distance to it, to first
    # order: 1 mm outside the inflated end-effector-vs-obstacle sphere.
    shifted = points.copy()
    center, radius = OBSTACLES[0].center, OBSTACLES[0].radius
    shifted[0] = center + (radius + 1e-3) * np.array([0.0, 0.0, 1.0])
    level = factor_levels(shifted, WORLD)[1]
    assert abs(level - 1e-3) < 1e-5  # (d^2 + 2 rho d) / (2 rho) - d = d^2 / 2 rho


def high_precision_gradient(qbar, values, gradients_q, lam):
    """dU/dqbar = A^(-1/kappa - 1) (2 qbar Psi - (s/kappa) grad Psi) in
    50-digit decimal arithmetic, from the same float inputs (converted
    exactly), with Psi and grad Psi formed as plain products and sums."""
    getcontext().prec = 50
    qbar = [Decimal(float(x)) for x in qbar]
    values = [Decimal(float(v)) for v in values]
    gradients_q = [[Decimal(float(g)) for g in row] for row in gradients_q]
    psi = Decimal(lam)
    for v in values:
        psi *= v
    grad = [Decimal(0)] * len(qbar)
    for m, row in enumerate(gradients_q):
        others = Decimal(lam)
        for n, v in enumerate(values):
            if n != m:
                others *= v
        grad = [g + others * r for g, r in zip(grad, row, strict=True)]
    s = sum(x * x for x in qbar)
    a = s**KAPPA + psi
    kappa = Decimal(KAPPA)
    root = (a.ln() * (-1 / kappa - 1)).exp()  # A^(-1/kappa - 1)
    u = s * (a.ln() * (-1 / kappa)).exp()
    gradient = [
        root * (2 * x * psi - (s / kappa) * g) for x, g in zip(qbar, grad, strict=True)
    ]
    return float(u), [float(g) for g in gradient]


def test_the_plateau_keeps_its_digits(arm):
    # Six spheres, lambda = 1e4: 1 - U is 9.5e-11 at this error. The
    # gradient, evaluated through Psi / A and grad Psi / A (no 1 - U is
    # formed), matches a 50-digit evaluation to 1e-10 relative: the float
    # chain's rounding (a few hundred eps through exp and log of numbers of
    # size ~50) and no cancellation; a form through 1 - U would keep about 6
    # digits here.
    spheres = (
        *SPHERES,
        CollisionSphere("forearm", np.array([0.1, 0.0, 0.0]), 0.04),
        CollisionSphere("upper_arm", np.array([0.15, 0.0, 0.0]), 0.05),
    )
    world = ShapeWorld(boundary=WALL, obstacles=OBSTACLES, spheres=spheres)
    phi = Q
    qbar = np.array([0.08, -0.06, 0.1])
    points, jacobians = points_at(arm, qbar + phi, spheres)
    W, dW_dqbar, _ = shape_navigation_value_and_gradients(
        qbar, points, jacobians, world, kappa=KAPPA, lam=1e4, k=K
    )
    values, gradients = factor_values(points, world)
    gradients_q = np.array(
        [gradients[m] @ jacobians[pair.point] for m, pair in enumerate(world.pairs)]
    )
    u, gradient = high_precision_gradient(qbar, values, gradients_q, 1e4)
    assert 1e-12 < 1.0 - u < 1e-8, 1.0 - u  # on the plateau
    assert abs(W / K - u) <= 1e-15
    np.testing.assert_allclose(dW_dqbar / K, gradient, rtol=1e-10, atol=0)


def test_the_compiled_pair_kernel_matches_the_numpy_code(arm):
    # Same formulas, other order of operations: 1e-12 relative.
    arrays = float_kernel.pair_arrays(WORLD)
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(20):
        phi = Q + rng.uniform(-0.05, 0.05, 3)
        qbar = rng.uniform(-0.3, 0.3, 3)
        points, jacobians = points_at(arm, qbar + phi)
        ok, W, dW_dqbar, dW_dphi = float_kernel.pairs_interior(
            qbar,
            points,
            jacobians,
            *arrays,
            qbar + phi,
            *float_kernel.limit_arrays(WORLD),
            float(KAPPA),
            1e6,
            K,
        )
        values, _ = factor_values(points, WORLD)
        # it declines exactly where a factor is not positive
        assert ok == bool(np.all(values > 0.0))
        if not ok:
            continue
        checked += 1
        want = dut(arm, qbar, phi)
        np.testing.assert_allclose(W, want[0], rtol=1e-12)
        np.testing.assert_allclose(dW_dqbar, want[1], rtol=1e-11, atol=1e-14)
        np.testing.assert_allclose(dW_dphi, want[2], rtol=1e-11, atol=1e-14)
        # its factors are those of systems.shapes
        values, gradients = factor_values(points, WORLD)
        for m, pair in enumerate(WORLD.pairs):
            value, gradient = float_kernel.pair_factor(
                points[pair.point], *[a[m] for a in arrays[1:-1]]
            )
            np.testing.assert_allclose(value, values[m], rtol=1e-13, atol=1e-17)
            np.testing.assert_allclose(gradient, gradients[m], rtol=1e-12, atol=1e-15)
    assert checked >= 5, checked


def test_the_compiled_witness_is_the_least_factor_level(arm):
    # The monitor's witness: the same level as factor_levels (1e-13
    # relative: the same formulas in another order), and the same pair.
    arrays = float_kernel.pair_arrays(WORLD)
    for q in (Q, Q + 0.03, Q - 0.05):
        points, _ = points_at(arm, q)
        levels = factor_levels(points, WORLD)
        least, index = float_kernel.least_pair_level(points, *arrays[:-1])
        assert index == int(np.argmin(levels))
        np.testing.assert_allclose(least, levels.min(), rtol=1e-13, atol=1e-17)


INFLUENCE = ShapeWorld(
    boundary=WALL, obstacles=OBSTACLES, spheres=SPHERES, influence=0.08
)


def test_saturated_factors_keep_sign_and_zero_set_and_join_smoothly():
    from systems.navigation_function import saturated_factor

    saturation = 0.02
    for value in (-1e-3, 0.0, 1e-9, 5e-3, 0.0199999, 0.02, 0.5):
        h, g = saturated_factor(value, np.array([1.0]), saturation)
        assert np.sign(h) == np.sign(value) or (value >= saturation and h == 1.0)
    # C^2 at O_d: below it h' = 3 u^2 / O_d with u = 1 - O / O_d, so h' falls
    # as u^2 (h'' = -6 u / O_d^2 -> 0) and 1 - h = u^3: a tenth of the
    # distance to O_d gives a hundredth of the slope and a thousandth of 1 - h
    # (to rounding, 1e-9 relative at these u).
    slopes, gaps = [], []
    for u in (1e-2, 1e-3):
        h, g = saturated_factor(saturation * (1 - u), np.array([1.0]), saturation)
        slopes.append(g[0])
        gaps.append(1.0 - h)
    assert slopes[1] / slopes[0] == pytest.approx(1e-2, rel=1e-9)
    assert gaps[0] == pytest.approx(1e-6, rel=1e-9)
    assert saturated_factor(saturation, np.array([1.0]), saturation)[1][0] == 0.0
    # slope at the surface: 3 / O_d
    _, g = saturated_factor(0.0, np.array([1.0]), saturation)
    assert g[0] == pytest.approx(3.0 / saturation, rel=1e-15)
    # a point farther than the influence distance from every shape: Psi = lambda
    far = np.array([[0.55, 0.0, 0.6]] * (1 + len(SPHERES)))
    world = ShapeWorld(boundary=WALL, obstacles=OBSTACLES[:1], influence=0.01)
    values, gradients = factor_values(far[:1], world)
    assert np.all(values == 1.0) and np.all(gradients == 0.0)


def test_saturated_gradients_against_central_differences(arm):
    # As test_gradients_against_central_differences, with an influence
    # distance (h is C^2, so the same truncation bound holds).
    rng = np.random.default_rng(4)
    active = 0
    for _ in range(10):
        phi = Q + rng.uniform(-0.05, 0.05, 3)
        qbar = rng.uniform(-0.1, 0.1, 3)
        points, _ = points_at(arm, qbar + phi)
        if not np.all(factor_levels(points, INFLUENCE) > 1e-3):
            continue  # a point within 1 mm of a shape: the steps could cross
        values, _ = factor_values(points, INFLUENCE)
        active += int(np.sum((values > 0.0) & (values < 1.0)))
        W, dW_dqbar, dW_dphi = dut(arm, qbar, phi, world=INFLUENCE, lam=1.0)
        h = 1e-6
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            plus = dut(arm, qbar + e, phi, world=INFLUENCE, lam=1.0)[0]
            minus = dut(arm, qbar - e, phi, world=INFLUENCE, lam=1.0)[0]
            dq = (plus - minus) / (2 * h)
            assert abs(dq - dW_dqbar[i]) <= 1e-7 * max(1.0, abs(dq)), (i, dq)
    assert active > 0  # some factors were inside their influence distance


def test_the_compiled_kernel_saturates_as_the_numpy_code(arm):
    arrays = float_kernel.pair_arrays(INFLUENCE)
    rng = np.random.default_rng(6)
    checked = 0
    for _ in range(20):
        phi = Q + rng.uniform(-0.05, 0.05, 3)
        qbar = rng.uniform(-0.3, 0.3, 3)
        points, jacobians = points_at(arm, qbar + phi)
        ok, W, dW_dqbar, _ = float_kernel.pairs_interior(
            qbar,
            points,
            jacobians,
            *arrays,
            qbar + phi,
            *float_kernel.limit_arrays(INFLUENCE),
            float(KAPPA),
            1.0,
            K,
        )
        if not ok:
            continue
        checked += 1
        want = dut(arm, qbar, phi, world=INFLUENCE, lam=1.0)
        np.testing.assert_allclose(W, want[0], rtol=1e-12)
        np.testing.assert_allclose(dW_dqbar, want[1], rtol=1e-11, atol=1e-14)
    assert checked >= 5, checked
