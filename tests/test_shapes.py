"""Spheres and superellipsoids: obstacle functions, inflation and distances."""

import math
from decimal import Decimal, localcontext

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from systems import shapes
from systems.navigation_function import SphereWorld, obstacle_functions
from systems.shapes import (
    Sphere,
    Superellipsoid,
    containment_margin,
    inflated_for_sphere,
    separation,
    shape_from_config,
    shape_function,
    signed_distance,
    support,
)

EPS = np.finfo(float).eps
ROTATIONS = {2: [0.7], 3: [0.3, -0.5, 1.1]}


def random_superellipsoid(rng, d, p=None, scale=1.0, center=None):
    """Semi-axes 0.2..0.6 times `scale`, a random rotation, p from {2, 4, 8}."""
    return Superellipsoid.make(
        rng.uniform(-1.0, 1.0, d) if center is None else center,
        rng.uniform(0.2, 0.6, d) * scale,
        int(rng.choice([2, 4, 8])) if p is None else p,
        rng.uniform(-math.pi, math.pi, 1 if d == 2 else 3),
    )


# Brute-force geometry, independent of the module's solvers: the surface is
# parametrised radially (direction w, point a * w / ||w||_p in the shape frame),
# sampled densely, and the best sample is refined by shrinking grids around it.
# In 3-D w runs over the six faces of a cube (w ~ n + s e1 + t e2), a chart
# without a singular point.

CUBE = np.array(
    [
        [sign * np.eye(3)[k], np.eye(3)[(k + 1) % 3], np.eye(3)[(k + 2) % 3]]
        for k in range(3)
        for sign in (1.0, -1.0)
    ]
)


def surface_points(shape, face, s, t=None):
    """World points of the surface; 2-D: angle s; 3-D: cube face and (s, t)."""
    if shape.center.size == 2:
        w = np.stack([np.cos(s), np.sin(s)], axis=-1)
    else:
        w = CUBE[face, 0] + s[..., None] * CUBE[face, 1] + t[..., None] * CUBE[face, 2]
    if isinstance(shape, Sphere):
        return shape.center + shape.radius * w / np.linalg.norm(w, axis=-1)[..., None]
    p = shape.exponent
    local = shape.semi_axes * w / (np.sum(w**p, axis=-1) ** (1.0 / p))[..., None]
    return shape.center + local @ shape.rotation.T


def dense_surface(shape, n):
    """(points, parameters): n angles (2-D) or 6 n^2 cube-face samples (3-D)."""
    if shape.center.size == 2:
        s = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        return surface_points(shape, None, s), [(None, si, None) for si in s]
    grid = np.linspace(-1.0, 1.0, n)
    s, t = (g.ravel() for g in np.meshgrid(grid, grid, indexing="ij"))
    points = np.concatenate([surface_points(shape, f, s, t) for f in range(6)])
    parameters = [(f, si, ti) for f in range(6) for si, ti in zip(s, t, strict=True)]
    return points, parameters


def refined_minimum(distance, start, width, tolerance=1e-15):
    """Minimises distance(params) (params shape (..., k)) from `start` by grids
    of 9 points a side spanning +-width around the best point so far; the width
    halves when the best point is well inside the grid, so that a minimum
    further off (a long valley) is followed rather than cut off."""
    centre = np.array(start, dtype=float)
    line = np.linspace(-1.0, 1.0, 9)
    for _ in range(400):
        axes = [c + width * line for c in centre]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        values = distance(grid.reshape(-1, len(centre)))
        best = np.unravel_index(np.argmin(values), grid.shape[:-1])
        centre = grid[best]
        if all(2 <= index <= 6 for index in best):
            width *= 0.5
            if width < tolerance:
                break
    return float(np.min(values))


def brute_force_distance(shape, x):
    """Unsigned distance from x to the surface."""
    d = shape.center.size
    n = 4000 if d == 2 else 60
    points, parameters = dense_surface(shape, n)
    best = int(np.argmin(np.linalg.norm(points - x, axis=1)))
    face, s, t = parameters[best]
    if d == 2:
        return refined_minimum(
            lambda g: np.linalg.norm(surface_points(shape, None, g[:, 0]) - x, axis=1),
            [s],
            2.0 * (2.0 * math.pi / n),
        )
    return refined_minimum(
        lambda g: np.linalg.norm(
            surface_points(shape, face, g[:, 0], g[:, 1]) - x, axis=1
        ),
        [s, t],
        2.0 * (2.0 / (n - 1)),
    )


def brute_force_signed_distance(shape, x):
    sign = 1.0 if shape_function(shape, x, wall=False)[0] > 0.0 else -1.0
    return sign * brute_force_distance(shape, x)


def brute_force_pair_distance(a, b):
    """min over surface points p of a, q of b of |p - q|: the separation of
    disjoint shapes, or the containment margin of a inside b."""
    d = a.center.size
    n = 1500 if d == 2 else 20
    points_a, parameters_a = dense_surface(a, n)
    points_b, parameters_b = dense_surface(b, n)
    best = (np.inf, 0, 0)
    for start in range(0, len(points_a), 500):
        block = np.linalg.norm(points_a[start : start + 500, None] - points_b, axis=2)
        i, j = np.unravel_index(np.argmin(block), block.shape)
        if block[i, j] < best[0]:
            best = (block[i, j], start + i, j)
    face_a, s_a, t_a = parameters_a[best[1]]
    face_b, s_b, t_b = parameters_b[best[2]]
    if d == 2:
        return refined_minimum(
            lambda g: np.linalg.norm(
                surface_points(a, None, g[:, 0]) - surface_points(b, None, g[:, 1]),
                axis=1,
            ),
            [s_a, s_b],
            2.0 * (2.0 * math.pi / n),
        )
    return refined_minimum(
        lambda g: np.linalg.norm(
            surface_points(a, face_a, g[:, 0], g[:, 1])
            - surface_points(b, face_b, g[:, 2], g[:, 3]),
            axis=1,
        ),
        [s_a, t_a, s_b, t_b],
        2.0 * (2.0 / (n - 1)),
        tolerance=1e-13,
    )


# shape_function


def decimal_reference(shape, x, wall):
    """O and dO/dx with 50 significant digits, the float inputs taken as exact."""
    with localcontext() as context:
        context.prec = 50
        d = len(x)
        p = shape.exponent
        R = [[Decimal(float(v)) for v in row] for row in shape.rotation]
        offset = [
            Decimal(float(x[i])) - Decimal(float(shape.center[i])) for i in range(d)
        ]
        y = [sum(R[i][j] * offset[i] for i in range(d)) for j in range(d)]
        a = [Decimal(float(v)) for v in shape.semi_axes]
        w = [y[j] / a[j] for j in range(d)]
        S = sum(wj**p for wj in w)
        n2 = (S.ln() * 2 / p).exp()
        scale = min(a) ** 2 * (-1 if wall else 1)
        dn2_dy = [
            2 * (S.ln() * (Decimal(2) / p - 1)).exp() * w[j] ** (p - 1) / a[j]
            for j in range(d)
        ]
        gradient = [
            scale * sum(R[i][j] * dn2_dy[j] for j in range(d)) for i in range(d)
        ]
        return scale * (n2 - 1), n2, gradient


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("p", [2, 4, 8])
@pytest.mark.parametrize("wall", [False, True])
def test_gradient_matches_central_differences(d, p, wall):
    rng = np.random.default_rng(10 * d + p)
    dut = Superellipsoid.make(
        rng.uniform(-1, 1, d), rng.uniform(0.2, 0.6, d), p, ROTATIONS[d]
    )
    for _ in range(20):
        x = dut.center + rng.normal(size=d) * 0.5
        _, gradient = shape_function(dut, x, wall=wall)
        h = 1e-6
        numeric = np.array(
            [
                (
                    shape_function(dut, x + h * e, wall=wall)[0]
                    - shape_function(dut, x - h * e, wall=wall)[0]
                )
                / (2.0 * h)
                for e in np.eye(d)
            ]
        )
        # Central differences with h = 1e-6: truncation h^2 |O'''| / 6 ~ 1e-12
        # and rounding eps |O| / h ~ 1e-10 for |O| ~ 1; 1e-8 leaves a factor
        # 100 (|grad| ~ 1).
        np.testing.assert_allclose(
            numeric, gradient, rtol=0, atol=1e-8 * (1 + np.linalg.norm(gradient))
        )


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("p", [2, 4, 8])
def test_autodiff_matches_the_float_gradient_and_its_differences(d, p):
    rng = np.random.default_rng(100 + 10 * d + p)
    dut = Superellipsoid.make(
        rng.uniform(-1, 1, d), rng.uniform(0.2, 0.6, d), p, ROTATIONS[d]
    )
    for _ in range(10):
        x = dut.center + rng.normal(size=d) * 0.5
        value, gradient = shape_function(dut, x, wall=False)
        ad_value, ad_gradient = shape_function(
            dut, InitializeAutoDiff(x).reshape(-1), wall=False
        )
        scale = np.linalg.norm(gradient)
        # The same operations on the values: equal up to a few roundings.
        assert ad_value.value() == pytest.approx(value, rel=4 * EPS)
        np.testing.assert_allclose(
            ExtractValue(ad_gradient).ravel(), gradient, atol=4 * EPS * scale
        )
        # The derivative of the computed O against the explicit gradient
        # formula: independent roundings of ~10 operations.
        np.testing.assert_allclose(ad_value.derivatives(), gradient, atol=1e-14 * scale)
        # Second derivatives: central differences of the float gradient (as
        # above, one derivative higher, so a factor 10 more for the larger
        # third derivatives of p = 8).
        hessian = ExtractGradient(ad_gradient)
        h = 1e-6
        numeric = np.array(
            [
                (
                    shape_function(dut, x + h * e, wall=False)[1]
                    - shape_function(dut, x - h * e, wall=False)[1]
                )
                / (2.0 * h)
                for e in np.eye(d)
            ]
        ).T
        np.testing.assert_allclose(
            hessian, numeric, atol=1e-7 * (1 + np.abs(hessian).max())
        )


@pytest.mark.parametrize(
    "d, p, offset",
    [
        (2, 2, [0.3, -0.4]),
        (2, 4, [0.05, 0.5]),
        (2, 8, [-0.7, 0.2]),
        (3, 4, [0.3, -0.2, 0.4]),
        (3, 8, [-0.1, 0.25, 0.6]),
        # Far from and near the centre with a large exponent, where sum_j
        # (y_j / a_j)^p overflows (underflows) a double.
        (2, 100, [300.0, -200.0]),
        (3, 100, [1e-3, -2e-3, 4e-4]),
    ],
)
def test_value_and_gradient_match_a_decimal_reference(d, p, offset):
    center = np.array([0.1, -0.2, 0.3][:d])
    dut = Superellipsoid.make(center, [0.5, 0.3, 0.4][:d], p, ROTATIONS[d])
    x = center + np.array(offset)
    for wall in (False, True):
        value, gradient = shape_function(dut, x, wall=wall)
        reference, n2, reference_gradient = decimal_reference(dut, x, wall)
        # y = R^T (x - c) rounds ~d times (relative eps |x - c|), and every
        # following operation once more, ~10 in all; n^2 has the relative error
        # of y times 2: 20 eps of a_min^2 (n^2 + 1).
        scale = dut.a_min**2 * (float(n2) + 1.0)
        assert abs(value - float(reference)) <= 20 * EPS * scale
        gradient_scale = float(
            np.linalg.norm(np.array(reference_gradient, dtype=float))
        )
        np.testing.assert_allclose(
            gradient,
            np.array(reference_gradient, dtype=float),
            atol=20 * EPS * gradient_scale,
        )


def test_sphere_function_with_autodiff():
    dut = Sphere.make([0.1, -0.2, 0.3], 0.4)
    for x in (np.array([0.5, 0.1, -0.2]), dut.center.copy()):
        for wall in (False, True):
            value, gradient = shape_function(dut, x, wall=wall)
            ad_value, ad_gradient = shape_function(
                dut, InitializeAutoDiff(x).reshape(-1), wall=wall
            )
            # Products and sums of the same numbers: equal to the bit.
            assert ad_value.value() == value
            np.testing.assert_array_equal(ad_value.derivatives(), gradient)
            np.testing.assert_array_equal(
                ExtractGradient(ad_gradient), 2.0 * (-1.0 if wall else 1.0) * np.eye(3)
            )


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("p", [4, 8, 100])
def test_the_gradient_at_the_centre_is_its_limit_zero(d, p):
    dut = Superellipsoid.make(np.full(d, 0.2), [0.5, 0.3, 0.4][:d], p, ROTATIONS[d])
    for wall in (False, True):
        value, gradient = shape_function(dut, dut.center.copy(), wall=wall)
        assert value == (1.0 if wall else -1.0) * dut.a_min**2
        np.testing.assert_array_equal(gradient, np.zeros(d))
        ad_value, ad_gradient = shape_function(
            dut, InitializeAutoDiff(dut.center.copy()).reshape(-1), wall=wall
        )
        np.testing.assert_array_equal(ad_value.derivatives(), np.zeros(d))
        assert np.all(np.isfinite(ExtractGradient(ad_gradient)))


def test_sphere_function_is_the_navigation_function_expression():
    rng = np.random.default_rng(3)
    world = SphereWorld.make([0.5, 0.0], 0.5, [[0.5, 0.0], [0.9, -0.08]], [0.09, 0.025])
    wall = Sphere(world.boundary_center, world.boundary_radius)
    obstacles = [
        Sphere(c, r)
        for c, r in zip(world.obstacle_centers, world.obstacle_radii, strict=True)
    ]
    for _ in range(200):
        x = rng.uniform([0.0, -0.5], [1.0, 0.5])
        values, gradients = obstacle_functions(x, world)
        ours = [shape_function(wall, x, wall=True)] + [
            shape_function(o, x, wall=False) for o in obstacles
        ]
        scales = world.radii**2 + np.sum((x - world.centers) ** 2, axis=1)
        for i, (value, gradient) in enumerate(ours):
            sign = -1.0 if i == 0 else 1.0
            c, rho = world.centers[i], world.radii[i]
            assert value == sign * (np.sum((x - c) ** 2) - rho**2)
            np.testing.assert_array_equal(gradient, gradients[i])
            # navigation_function recomputes values within 1e-6 of a circle
            # with error-free transformations; elsewhere the numbers agree bit
            # for bit.
            if abs(values[i]) > 1e-6 * scales[i]:
                assert value == values[i]


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("rotated", [False, True])
def test_radius_and_equal_semi_axes_agree(d, rotated):
    rng = np.random.default_rng(7 + d)
    for _ in range(300):
        center, radius = rng.uniform(-1, 1, d), rng.uniform(0.01, 1.0)
        sphere = shape_from_config(center, radius=radius)
        dut = shape_from_config(
            center, semi_axes=[radius] * d, rotation=ROTATIONS[d] if rotated else None
        )
        x = center + rng.normal(size=d) * rng.choice([0.01, 0.5, 1.0, 3.0]) * radius
        offset = np.linalg.norm(x - center)
        for wall in (False, True):
            value, gradient = shape_function(sphere, x, wall=wall)
            dut_value, dut_gradient = shape_function(dut, x, wall=wall)
            # Relative to the size of the terms, rho^2 + ||x - c||^2 (for the
            # gradient its derivative's, 2 (rho + ||x - c||)).
            assert abs(dut_value - value) <= 1e-15 * (radius**2 + offset**2)
            np.testing.assert_allclose(
                dut_gradient, gradient, rtol=0, atol=1e-15 * 2 * (radius + offset)
            )


# signed_distance


def test_signed_distance_closed_forms():
    rng = np.random.default_rng(11)
    for d in (2, 3):
        center, radius = rng.uniform(-1, 1, d), 0.4
        x = center + rng.normal(size=(50, d))
        exact = np.linalg.norm(x - center, axis=1) - radius
        np.testing.assert_allclose(
            signed_distance(Sphere.make(center, radius), x), exact, atol=1e-15
        )
        # A superellipsoid with p = 2 and equal semi-axes takes the general
        # solvers (Newton outside, direction search inside).
        dut = Superellipsoid.make(center, [radius] * d, 2, ROTATIONS[d])
        np.testing.assert_allclose(signed_distance(dut, x), exact, atol=1e-13)

    a, b = 0.035, 0.015
    dut = Superellipsoid.make([0.0, 0.0], [a, b])
    # On the major axis beyond the vertex, and inside near it (within the
    # evolute, |x| > a - b^2 / a = 0.0286): the vertex is closest.
    assert signed_distance(dut, [0.05, 0.0]) == pytest.approx(0.05 - a, abs=1e-15)
    assert signed_distance(dut, [-0.03, 0.0]) == pytest.approx(0.03 - a, abs=1e-15)
    # On the minor axis, inside and out: the co-vertex is closest.
    assert signed_distance(dut, [0.0, -0.04]) == pytest.approx(0.04 - b, abs=1e-15)
    assert signed_distance(dut, [0.0, 0.006]) == pytest.approx(0.006 - b, abs=1e-15)
    # Inside on the major axis within the evolute, the closest points leave the
    # axis: d = b sqrt(1 - x^2 / (a^2 - b^2)).
    for x0 in (0.0, 0.01, 0.02, 0.028):
        exact = b * math.sqrt(1.0 - x0**2 / (a**2 - b**2))
        assert signed_distance(dut, [x0, 0.0]) == pytest.approx(-exact, abs=1e-14)

    # A box-like shape facing the middle of a face, from inside and outside.
    box = Superellipsoid.make([0.1, 0.2, 0.3], [0.5, 0.2, 0.3], 100, [0.4, 0.1, -0.3])
    normal = box.rotation[:, 2]
    for depth in (-0.15, -0.01, 1e-9, 0.2, 3.0):
        x = box.center + (0.3 + depth) * normal
        assert signed_distance(box, x) == pytest.approx(depth, abs=1e-14)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("p", [2, 4, 8, 50])
def test_signed_distance_matches_brute_force(d, p):
    rng = np.random.default_rng(20 * d + p)
    dut = Superellipsoid.make(np.full(d, 0.1), [0.5, 0.2, 0.3][:d], p, ROTATIONS[d])
    # Random points inside and out, and points 1e-9..1e-3 off the surface.
    near = surface_points(dut, *_random_parameters(rng, d, 10))
    outward = near - dut.center
    steps = rng.choice([-1e-3, -1e-6, -1e-9, 1e-9, 1e-6, 1e-3], size=(10, 1))
    x = np.vstack(
        [rng.uniform(-0.8, 0.8, size=(40 if d == 2 else 24, d)), near + steps * outward]
    )
    distances = signed_distance(dut, x)
    reference = np.array([brute_force_signed_distance(dut, xi) for xi in x])
    # The refined brute force is exact to ~1e-15; the module claims 1e-12 of
    # the size (inside) and machine precision (outside).
    np.testing.assert_allclose(distances, reference, atol=1e-12)
    assert np.any(distances < 0) and np.any(distances > 0)


@pytest.mark.parametrize("p", [2, 8, 50])
def test_the_nested_search_alone_matches_brute_force(p, monkeypatch):
    # In 3-D Newton's method settles nearly every inside point; the nested
    # golden-section search that takes the rest, with Newton switched off.
    monkeypatch.setattr(
        shapes,
        "_inside_newton",
        lambda y, *_: (np.full(len(y), np.inf), np.zeros(len(y), dtype=bool)),
    )
    rng = np.random.default_rng(90 + p)
    dut = Superellipsoid.make(np.full(3, 0.1), [0.5, 0.2, 0.3], p, ROTATIONS[3])
    near = surface_points(dut, *_random_parameters(rng, 3, 6))
    x = np.vstack(
        [
            dut.center
            + (near - dut.center) * (1.0 - 10.0 ** rng.uniform(-9, -1, (6, 1))),
            dut.center + rng.uniform(-0.15, 0.15, (6, 3)),
        ]
    )
    distances = signed_distance(dut, x)
    assert np.all(distances < 0.0)
    reference = np.array([brute_force_signed_distance(dut, xi) for xi in x])
    # As test_signed_distance_matches_brute_force.
    np.testing.assert_allclose(distances, reference, atol=1e-12)


def _random_parameters(rng, d, n):
    if d == 2:
        return None, rng.uniform(0, 2 * math.pi, n)
    return rng.integers(0, 6, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)


@pytest.mark.parametrize("d", [2, 3])
def test_signed_distance_on_a_trajectory_of_points(d):
    # A wall's trajectory, every point inside and some near the surface, in
    # one vectorised call (its speed is the benchmark's business, not a
    # test's): every distance is negative and the points within 1e-3 of the
    # surface match a one-point-at-a-time evaluation to 1e-12.
    dut = Superellipsoid.make(np.zeros(d), [1.0, 0.6, 0.8][:d], 4, ROTATIONS[d])
    rng = np.random.default_rng(5)
    x = rng.uniform(-1.0, 1.0, size=(20000, d))
    inside = np.sum(np.abs((x @ dut.rotation) / dut.semi_axes) ** 4, axis=1) < 1.0
    x = x[inside][:2000]
    distances = signed_distance(dut, x)
    assert np.all(distances < 0)
    for i in range(0, len(x), 97):
        assert abs(signed_distance(dut, x[i]) - distances[i]) <= 1e-12


# inflated_for_sphere


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("p", [2, 4, 8])
@pytest.mark.parametrize("wall", [False, True])
def test_inflated_shapes_keep_the_ball_clear(d, p, wall):
    rng = np.random.default_rng(30 * d + p + (7 if wall else 0))
    slacks = []
    for _ in range(4):
        shape = random_superellipsoid(rng, d, p, scale=2.0 if wall else 1.0)
        radius = rng.uniform(0.05, 0.9) * shape.a_min
        dut = inflated_for_sphere(shape, radius, wall=wall)
        # Points just on the positive side of the inflated (deflated) surface,
        # where the bound is tightest, and random points around the shape.
        surface = surface_points(dut, *_random_parameters(rng, d, 200))
        towards_free = (surface - dut.center) * (-1e-9 if wall else 1e-9)
        x = np.vstack(
            [surface + towards_free, dut.center + rng.uniform(-1.5, 1.5, (200, d))]
        )
        values = np.array([shape_function(dut, xi, wall=wall)[0] for xi in x])
        x = x[values > 0.0]
        clearance = -signed_distance(shape, x) if wall else signed_distance(shape, x)
        # signed_distance is exact to ~1e-15 outside and ~1e-12 of the size
        # inside (test_signed_distance_matches_brute_force).
        assert np.all(clearance >= radius - 1e-12)
        slacks.append(np.min(clearance - radius) / radius)
    # The bound is nearly reached (at the ends of the shortest axis).
    assert min(slacks) < 0.05


def test_adding_the_radius_to_the_semi_axes_is_not_conservative():
    ellipse = Superellipsoid.make([0.0, 0.0], [0.035, 0.015])
    radius = 0.01
    naive = Superellipsoid.make([0.0, 0.0], ellipse.semi_axes + radius)
    x = surface_points(naive, None, np.linspace(0.0, 0.5 * math.pi, 2001)) * (1 + 1e-9)
    assert all(shape_function(naive, xi, wall=False)[0] > 0.0 for xi in x)
    clearance = signed_distance(ellipse, x)
    # Near (0.0352, 0.0155) a ball of radius 0.01 reaches 0.0094 from the
    # ellipse, inside it.
    assert np.min(clearance) < radius - 5e-4
    # Scaling by 1 + r / a_min keeps it clear.
    dut = inflated_for_sphere(ellipse, radius, wall=False)
    np.testing.assert_allclose(dut.semi_axes, ellipse.semi_axes * (1 + radius / 0.015))
    x = surface_points(dut, None, np.linspace(0.0, 0.5 * math.pi, 2001)) * (1 + 1e-9)
    assert np.min(signed_distance(ellipse, x)) >= radius - 1e-15


def test_inflating_spheres_and_by_zero():
    sphere = Sphere.make([0.1, 0.2], 0.5)
    assert inflated_for_sphere(sphere, 0.1, wall=False).radius == pytest.approx(0.6)
    assert inflated_for_sphere(sphere, 0.1, wall=True).radius == pytest.approx(0.4)
    shape = Superellipsoid.make([0.0, 0.0], [0.3, 0.2], 4)
    for dut in (sphere, shape):
        for wall in (False, True):
            assert inflated_for_sphere(dut, 0.0, wall=wall) is dut
    with pytest.raises(
        ValueError, match=r"does not fit in a wall whose smallest semi-axis is 0\.2\.$"
    ):
        inflated_for_sphere(shape, 0.2, wall=True)
    with pytest.raises(ValueError, match=r"does not fit in a wall of radius 0\.5\.$"):
        inflated_for_sphere(sphere, 0.5, wall=True)
    with pytest.raises(
        ValueError, match=r"^the ball radius must be finite and >= 0, got -0\.1\.$"
    ):
        inflated_for_sphere(sphere, -0.1, wall=False)


# support, separation, containment_margin


@pytest.mark.parametrize("d", [2, 3])
def test_support_is_the_surface_maximum(d):
    rng = np.random.default_rng(40 + d)
    for p in (2, 4, 8):
        dut = random_superellipsoid(rng, d, p)
        points, _ = dense_surface(dut, 20000 if d == 2 else 80)
        u = rng.normal(size=(20, d))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        exact = support(dut, u)
        sampled = np.max(u @ points.T, axis=1)
        # The samples lie on the surface, so they bound h from below; their
        # spacing (~1e-4 2-D, ~3e-2 3-D) costs at most its square times the
        # curvature.
        assert np.all(sampled <= exact + 1e-15)
        np.testing.assert_allclose(sampled, exact, atol=1e-6 if d == 2 else 3e-3)
        assert support(dut, u[0]) == pytest.approx(exact[0], abs=1e-15)
    sphere = Sphere.make(np.ones(d), 0.3)
    assert support(sphere, np.eye(d)[0]) == pytest.approx(1.3)


def test_separation_and_containment_closed_forms():
    rng = np.random.default_rng(50)
    for d in (2, 3):
        for _ in range(5):
            c1, c2 = rng.uniform(-1, 1, d), rng.uniform(-1, 1, d)
            r1, r2 = rng.uniform(0.05, 0.3, 2)
            gap = np.linalg.norm(c1 - c2) - r1 - r2
            spheres = Sphere.make(c1, r1), Sphere.make(c2, r2)
            # Spheres given as superellipsoids take the direction searches.
            ellipsoids = (
                Superellipsoid.make(c1, [r1] * d, 2, ROTATIONS[d]),
                Superellipsoid.make(c2, [r2] * d),
            )
            for a, b in [spheres, ellipsoids, (spheres[0], ellipsoids[1])]:
                dut = separation(a, b)
                if gap > 0:
                    assert dut == pytest.approx(gap, abs=1e-13)
                else:
                    assert dut <= 0.0
            # Sphere inside sphere: R - ||c1 - c2|| - r.
            big = 1.5
            margin = big - np.linalg.norm(c1 - c2) - r1
            for inner, outer in [
                (Sphere.make(c1, r1), Sphere.make(c2, big)),
                (
                    Superellipsoid.make(c1, [r1] * d),
                    Superellipsoid.make(c2, [big] * d, 2, ROTATIONS[d]),
                ),
                (Superellipsoid.make(c1, [r1] * d), Sphere.make(c2, big)),
                (Sphere.make(c1, r1), Superellipsoid.make(c2, [big] * d)),
            ]:
                assert containment_margin(inner, outer) == pytest.approx(
                    margin, abs=1e-13
                )


@pytest.mark.parametrize("d", [2, 3])
def test_separation_matches_brute_force(d):
    rng = np.random.default_rng(60 + d)
    compared = 0
    while compared < (8 if d == 2 else 3):
        a, b = random_superellipsoid(rng, d), random_superellipsoid(rng, d)
        dut = separation(a, b)
        if dut <= 0.0:
            # Overlapping: a point of each lies inside the other's support
            # planes; the result is at most 0.
            continue
        # The refined brute force is exact to ~1e-15 (tested on spheres
        # above); the module claims 1e-9 m and reaches ~1e-15.
        assert dut == pytest.approx(brute_force_pair_distance(a, b), abs=1e-11)
        compared += 1


@pytest.mark.parametrize("d", [2, 3])
def test_overlapping_shapes_have_a_non_positive_separation(d):
    rng = np.random.default_rng(70 + d)
    for _ in range(5):
        a = random_superellipsoid(rng, d)
        # b's centre inside a: they overlap.
        b = random_superellipsoid(
            rng, d, center=a.center + 0.1 * a.a_min * rng.normal(size=d)
        )
        assert separation(a, b) <= 0.0
        assert separation(b, a) <= 0.0
        assert separation(a, a) == pytest.approx(-2 * a.a_min, abs=1e-12)


@pytest.mark.parametrize("d", [2, 3])
def test_containment_margin_matches_brute_force(d):
    rng = np.random.default_rng(80 + d)
    for _ in range(6 if d == 2 else 3):
        outer = random_superellipsoid(rng, d, scale=2.5, center=np.zeros(d))
        inner = random_superellipsoid(
            rng, d, scale=0.4, center=rng.uniform(-0.3, 0.3, d)
        )
        dut = containment_margin(inner, outer)
        assert dut > 0.0
        assert dut == pytest.approx(brute_force_pair_distance(inner, outer), abs=1e-11)
        # Not inside: the margin is negative.
        assert containment_margin(outer, inner) < 0.0
        sticking_out = Superellipsoid(
            outer.center + outer.rotation[:, 0] * outer.semi_axes[0],
            inner.semi_axes,
            inner.exponent,
            inner.rotation,
        )
        assert containment_margin(sticking_out, outer) < 0.0


# Input checking


@pytest.mark.parametrize(
    "build, message",
    [
        (
            lambda: Superellipsoid.make([0, 0], [1, 2], 3),
            "exponent must be an even integer >= 2, got 3",
        ),
        (
            lambda: Superellipsoid.make([0, 0], [1, 2], 0),
            "exponent must be an even integer >= 2, got 0",
        ),
        (
            lambda: Superellipsoid.make([0, 0], [1, 2], 2.5),
            "exponent must be an even integer >= 2, got 2.5",
        ),
        (
            lambda: Superellipsoid.make([0, 0], [1, 2], True),
            "exponent must be an even integer >= 2, got True",
        ),
        (
            lambda: Superellipsoid.make([0, 0], [1, 2], "4"),
            "exponent must be an even integer >= 2, got '4'",
        ),
        (
            lambda: Superellipsoid.make([0, 0], [1, -2]),
            "semi_axes must all be positive",
        ),
        (lambda: Superellipsoid.make([0, 0], [1, 0]), "semi_axes must all be positive"),
        (
            lambda: Superellipsoid.make([0, 0], [1, 2, 3]),
            "semi_axes must have 2 entries",
        ),
        (lambda: Superellipsoid.make([0, 0], [1, np.inf]), "semi_axes must be finite"),
        (lambda: Superellipsoid.make([0], [1]), "center must have 2 or 3 entries"),
        (lambda: Superellipsoid.make([0, np.nan], [1, 1]), "center must be finite"),
        (
            lambda: Superellipsoid.make([0, 0], ["a", 1]),
            "semi_axes must be a list of numbers",
        ),
        (
            lambda: Superellipsoid.make([0, 0], [1, 1], 2, [0.1, 0.2]),
            r"2-D superellipsoid rotation must be \[theta\]",
        ),
        (
            lambda: Superellipsoid.make([0, 0, 0], [1, 1, 1], 2, [0.1]),
            r"3-D superellipsoid rotation must be \[roll, pitch, yaw\]",
        ),
        (
            lambda: Superellipsoid.make([0, 0, 0], [1, 1, 1], 2, [0, 0, np.inf]),
            "rotation must be finite",
        ),
        (
            lambda: shape_from_config([0, 0]),
            "exactly one of radius .* or semi_axes .*, got neither",
        ),
        (
            lambda: shape_from_config([0, 0], radius=1, semi_axes=[1, 1]),
            "exactly one of radius .* or semi_axes .*, got both",
        ),
        (
            lambda: shape_from_config([0, 0], radius=1, exponent=4),
            "a sphere .* takes no exponent or rotation",
        ),
        (
            lambda: shape_from_config([0, 0], radius=-1),
            "sphere radius must be finite and positive, got -1",
        ),
        (
            lambda: shape_from_config([0, 0], radius="1"),
            "sphere radius must be a number, got '1'",
        ),
        (
            lambda: shape_from_config([0, 0, 0, 0], radius=1),
            "sphere center must have 2 or 3 entries",
        ),
        (
            lambda: separation(Sphere.make([0, 0], 1), Sphere.make([0, 0, 0], 1)),
            r"different dimensions \(2 and 3\)",
        ),
    ],
)
def test_bad_input_is_named_in_one_sentence(build, message):
    with pytest.raises(ValueError, match=message) as error:
        build()
    text = str(error.value)
    assert "\n" not in text and text.endswith(".") and text.count(". ") == 0


def test_shape_from_config():
    sphere = shape_from_config([0.0, 1.0], radius=0.5)
    assert isinstance(sphere, Sphere) and sphere.radius == 0.5
    dut = shape_from_config(
        [0.0, 1.0, 2.0], semi_axes=[0.3, 0.2, 0.1], exponent=4, rotation=[0.0, 0.0, 0.5]
    )
    assert isinstance(dut, Superellipsoid) and dut.exponent == 4 and dut.a_min == 0.1
    np.testing.assert_allclose(
        dut.rotation[:2, :2],
        [[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]],
    )
    assert shape_from_config([0.0, 0.0], semi_axes=[1.0, 2.0]).exponent == 2
    assert Superellipsoid.make([0.0, 0.0], [1.0, 2.0], 4.0, 0.3).exponent == 4


@pytest.mark.parametrize("offset", [0.0, 0.06])
def test_least_signed_distance_is_the_whole_columns_min_and_argmin(offset):
    # The pruned least (shapes.least_signed_distance) against the exact
    # distance of every row: the same value to the last bit and the same
    # first row, with points far, near, inside the box and inside the shape,
    # and a tie (a repeated row).
    rng = np.random.default_rng(3)
    shape = shapes.Superellipsoid.make(
        [0.5, 0.0, 0.17], [0.2, 0.25, 0.1], exponent=8, rotation=[0.3, -0.2, 0.5]
    )
    far = shape.center + rng.uniform(-1.0, 1.0, (300, 3))
    near = shape.center + rng.uniform(-0.3, 0.3, (150, 3))
    rows = np.concatenate([far, near, near[:1]])
    values = shapes.signed_distance(shape, rows) - offset
    assert (values < 0).any() and (values > 0.5).any()  # inside and far
    least, row = shapes.least_signed_distance(shape, rows, offset)
    assert least == values.min() and row == int(values.argmin())
    # outside the box only: the least is the near rows', most rows unevaluated
    outside = rows[values > 0.05]
    least, row = shapes.least_signed_distance(shape, outside, offset)
    expected = shapes.signed_distance(shape, outside) - offset
    assert least == expected.min() and row == int(expected.argmin())
    twice = np.concatenate([outside, outside])  # ties: the first row
    assert shapes.least_signed_distance(shape, twice, offset) == (least, row)
    with_nan = rows.copy()
    with_nan[7] = np.nan
    value, row = shapes.least_signed_distance(shape, with_nan, offset)
    assert math.isnan(value) and row == 7  # numpy's min and argmin
    # an offset per row (spheres of different radii): here the tenth of the
    # rows farthest from the box have large offsets and hold the least, past
    # the rows between in the box's order, whose bounds exceed it
    y = np.abs((outside - shape.center) @ shape.rotation)
    box = np.linalg.norm(np.maximum(y - shape.semi_axes, 0.0), axis=1)
    far = box > np.quantile(box, 0.9)
    offsets = offset + np.where(far, 2.0 * box, 0.0) + rng.uniform(0, 0.01, box.size)
    expected = shapes.signed_distance(shape, outside) - offsets
    least, row = shapes.least_signed_distance(shape, outside, offsets)
    assert least == expected.min() and row == int(expected.argmin())
    assert box[row] > np.quantile(box, 0.9)


def test_least_signed_distance_of_a_lone_row_in_the_box_is_the_columns():
    # A rotated shape: R^T (x - c) of one row rounds otherwise than the same
    # row among many (another BLAS path). A single point inside the box among
    # far ones is evaluated alone, from the whole set's product: the same
    # bits as the whole column's distances, over many such points.
    rng = np.random.default_rng(1)
    shape = shapes.Superellipsoid.make(
        [0.5, 0.0, 0.17], [0.2, 0.25, 0.1], exponent=8, rotation=[0.3, 0.5, 0.7]
    )
    far = shape.center + 1.0 + rng.uniform(0.0, 0.1, (20, 3))
    for _ in range(300):
        rows = np.vstack([far, shape.center + rng.uniform(-0.3, 0.3, 3)])
        values = shapes.signed_distance(shape, rows)
        assert shapes.least_signed_distance(shape, rows) == (
            values.min(),
            int(values.argmin()),
        )
