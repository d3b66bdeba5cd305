"""Circles, periodic splines and Drake trajectories as curves x(r)."""

import math
import re

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import BsplineBasis, KnotVectorType
from pydrake.trajectories import (
    BezierCurve,
    BsplineTrajectory,
    PiecewisePolynomial,
    Trajectory,
)

from systems.reference_path import CirclePath, TwoLinkKinematics
from systems.task_curves import (
    CircleCurve,
    PeriodicSplineCurve,
    TrajectoryCurve,
)

TWO_PI = 2.0 * math.pi
# Central differences of f with h = 1e-5 err by the truncation h^2/6 |f'''|
# plus the rounding eps |f| / h. f is x, x' or x'', so f''' reaches x^(5):
# with |x| below 5 and every derivative up to the fifth below 100 for the
# curves here, that is at most 1.7e-9 + 1e-10, and 1e-8 bounds it.
STEP = 1e-5
FD_TOLERANCE = 1e-8

WAYPOINTS = np.array(
    [
        [0.0, 0.0, 0.1],
        [1.0, 0.2, 0.0],
        [1.3, 1.0, -0.2],
        [0.4, 1.4, 0.3],
        [-0.5, 0.6, 0.0],
    ]
)
OBLIQUE_NORMALS = [
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -2.0],
    [1.0, 2.0, 3.0],
    [-0.3, 0.9, -0.1],
    [0.0, 1.0, 0.0],
]


def central_difference(function, r, h=STEP):
    return (np.asarray(function(r + h)) - np.asarray(function(r - h))) / (2.0 * h)


def check_derivatives_by_finite_differences(dut, parameters):
    """x', x'' and x''' of dut against central differences of x, x', x''."""
    for r in parameters:
        _, dx, ddx = dut.evaluate(r)
        np.testing.assert_allclose(
            dx, central_difference(lambda s: dut.evaluate(s)[0], r), atol=FD_TOLERANCE
        )
        np.testing.assert_allclose(
            ddx,
            central_difference(lambda s: dut.evaluate(s)[1], r),
            atol=FD_TOLERANCE,
        )
        np.testing.assert_allclose(
            dut.third_derivative(r),
            central_difference(lambda s: dut.evaluate(s)[2], r),
            atol=FD_TOLERANCE,
        )


def make_open_piecewise_polynomial():
    breaks = [0.0, 0.7, 1.5, 2.4, 3.0]
    samples = np.array(
        [
            [0.0, 0.5, 1.2, 0.8, 0.1],
            [0.0, 0.4, -0.3, 0.2, 1.0],
            [1.0, 0.0, 0.5, 0.3, 0.2],
        ]
    )
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(breaks, samples)


def make_bezier():
    control_points = np.array(
        [
            [0.0, 0.4, 1.0, 1.3, 0.9, 0.2],
            [0.0, 0.8, 0.9, 0.1, -0.4, 0.3],
            [0.5, 0.0, -0.6, 0.2, 0.7, 1.0],
        ]
    )
    return BezierCurve(0.5, 2.5, control_points)


def make_clamped_bspline():
    points = [np.array([[k * 0.3], [math.sin(k)], [0.05 * k * k]]) for k in range(8)]
    return BsplineTrajectory(
        BsplineBasis(4, 8, KnotVectorType.kClampedUniform, 0.0, 4.0), points
    )


def make_periodic_bspline():
    """A closed cubic B-spline: uniform knots, the last 3 control points = the first 3.

    The uniform basis is shift-invariant, so x, x' and x'' agree at the ends.
    """
    loop = [
        np.array([[math.cos(a)], [0.5 * math.sin(a)], [0.2 * math.cos(2 * a)]])
        for a in np.linspace(0.0, TWO_PI, 7, endpoint=False)
    ]
    points = loop + loop[:3]
    return BsplineTrajectory(
        BsplineBasis(4, 10, KnotVectorType.kUniform, 0.0, 3.0), points
    )


def make_periodic_piecewise_polynomial():
    """A periodic cubic spline on [1, 4], a domain that does not start at 0."""
    breaks = [1.0, 1.8, 2.5, 3.3, 4.0]
    samples = np.array([[0.0, 1.0, 0.5, -0.5, 0.0], [1.0, 0.0, -1.0, 0.2, 1.0]])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        breaks, samples, periodic_end_condition=True
    )


def independent_periodic_spline(points, r):
    """The periodic cubic spline through points at r_k = 2 pi k / N, by hand.

    With uniform spacing h the second derivatives M_k at the breaks solve the
    cyclic system M_{k-1} + 4 M_k + M_{k+1} = 6 (y_{k-1} - 2 y_k + y_{k+1}) / h^2,
    and on [r_k, r_k+1], with t = r - r_k,
      S   = M_k (h-t)^3/(6h) + M_k+1 t^3/(6h) + A (h-t) + B t,
      S'  = -M_k (h-t)^2/(2h) + M_k+1 t^2/(2h) - A + B,
      S'' = M_k (h-t)/h + M_k+1 t/h,
    with A = y_k/h - M_k h/6 and B = y_k+1/h - M_k+1 h/6.
    """
    count = len(points)
    h = TWO_PI / count
    system = 4.0 * np.eye(count)
    for k in range(count):
        system[k, (k - 1) % count] += 1.0
        system[k, (k + 1) % count] += 1.0
    curvature = np.roll(points, 1, axis=0) - 2 * points + np.roll(points, -1, axis=0)
    moments = np.linalg.solve(system, 6.0 * curvature / h**2)
    r = r % TWO_PI
    k = min(int(r // h), count - 1)
    t = r - k * h
    m0, m1 = moments[k], moments[(k + 1) % count]
    y0, y1 = points[k], points[(k + 1) % count]
    a, b = y0 / h - m0 * h / 6.0, y1 / h - m1 * h / 6.0
    value = m0 * (h - t) ** 3 / (6 * h) + m1 * t**3 / (6 * h) + a * (h - t) + b * t
    slope = -m0 * (h - t) ** 2 / (2 * h) + m1 * t**2 / (2 * h) - a + b
    bend = m0 * (h - t) / h + m1 * t / h
    return value, slope, bend


def values_and_gradients(adx):
    """The values and the derivative matrix of an array of AutoDiffXd."""
    return (
        np.array([entry.value() for entry in adx]),
        np.array([entry.derivatives() for entry in adx]),
    )


# --- CircleCurve ---------------------------------------------------------------


@pytest.mark.parametrize("direction", ["counterclockwise", "clockwise"])
def test_circle_2d_matches_circle_path_task_space(direction):
    center, radius = np.array([0.5, -0.1]), 0.3
    dut = CircleCurve(center=center, radius=radius, direction=direction)
    circle_path = CirclePath(
        center=center,
        radius=radius,
        kinematics=TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2)),
        direction=direction,
    )
    s = 1.0 if direction == "counterclockwise" else -1.0
    assert dut.dimension == 2 and dut.normal is None and dut.sense == s
    assert dut.period == TWO_PI and dut.domain == (0.0, TWO_PI)
    for r in np.linspace(-1.0, 8.0, 23):
        x, dx, ddx = dut.evaluate(r)
        # Closed form: c + R [cos r, s sin r] and its derivatives.
        c, n = math.cos(r), math.sin(r)
        # One rounding per term of quantities below 1: 1e-15.
        np.testing.assert_allclose(
            x, center + radius * np.array([c, s * n]), atol=1e-15
        )
        np.testing.assert_allclose(dx, radius * np.array([-n, s * c]), atol=1e-15)
        np.testing.assert_allclose(ddx, radius * np.array([-c, -s * n]), atol=1e-15)
        np.testing.assert_allclose(
            dut.third_derivative(r), radius * np.array([n, -s * c]), atol=1e-15
        )
        for mine, theirs in zip((x, dx, ddx), circle_path.task_space(r), strict=True):
            np.testing.assert_allclose(mine, theirs, atol=1e-15)


@pytest.mark.parametrize("normal", OBLIQUE_NORMALS)
@pytest.mark.parametrize("direction", ["counterclockwise", "clockwise"])
def test_circle_3d_lies_in_its_plane_and_turns_about_the_normal(normal, direction):
    center, radius = np.array([0.2, -0.4, 0.9]), 0.7
    dut = CircleCurve(center=center, radius=radius, normal=normal, direction=direction)
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    s = 1.0 if direction == "counterclockwise" else -1.0
    # Frame: e1, e2, n orthonormal and right-handed, to rounding (1e-15).
    np.testing.assert_allclose(dut.normal, n, atol=1e-15)
    frame = np.column_stack([dut.e1, dut.e2, dut.normal])
    np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(frame), 1.0, atol=1e-15)
    for r in np.linspace(0.0, TWO_PI, 13):
        x, dx, _ = dut.evaluate(r)
        # |x - c| = R, (x - c).n = 0 and (x - c) x x' = s R^2 n, each from
        # rounding of terms of size about 1: 1e-15.
        np.testing.assert_allclose(np.linalg.norm(x - center), radius, atol=1e-15)
        np.testing.assert_allclose((x - center) @ n, 0.0, atol=1e-15)
        np.testing.assert_allclose(
            np.cross(x - center, dx), s * radius**2 * n, atol=1e-15
        )
    # x(0) = c + R e1 with e1 the unit projection of X onto the plane.
    projected = np.array([1.0, 0.0, 0.0]) - n[0] * n
    np.testing.assert_allclose(
        dut.e1, projected / np.linalg.norm(projected), atol=1e-15
    )
    np.testing.assert_allclose(dut.e2, np.cross(n, dut.e1), atol=1e-15)


@pytest.mark.parametrize(
    "normal, e1, e2",
    [
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        ([-3.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]),
    ],
)
def test_circle_3d_normal_along_x_uses_y(normal, e1, e2):
    # n = +-X: e1 = unit(Y - (Y.n) n) = Y and e2 = n x Y = +-Z, exactly.
    dut = CircleCurve(center=[0.0, 0.0, 0.0], radius=1.0, normal=normal)
    np.testing.assert_array_equal(dut.e1, e1)
    np.testing.assert_array_equal(dut.e2, e2)


def test_circle_3d_normal_nearly_along_x_uses_y():
    # |X x n| = 1e-8 / |n| < 1e-6: Y takes X's place. Y - (Y.n) n, written out
    # for n = (1, 1e-8, 0)/|n|, is (-1e-8, 1, 0)/(1 + 1e-16), so e1 = (-1e-8, 1, 0)
    # normalised; its entries are exact to rounding (1e-15).
    dut = CircleCurve(center=[0.0, 0.0, 0.0], radius=1.0, normal=[1.0, 1e-8, 0.0])
    expected = np.array([-1e-8, 1.0, 0.0]) / math.hypot(1e-8, 1.0)
    np.testing.assert_allclose(dut.e1, expected, atol=1e-15)
    assert abs(dut.e1 @ dut.normal) < 1e-15


@pytest.mark.parametrize("normal", [None, [1.0, 2.0, 3.0]])
def test_circle_derivatives_match_finite_differences(normal):
    center = [0.3, 1.0] if normal is None else [0.3, 1.0, -0.5]
    dut = CircleCurve(center=center, radius=0.8, normal=normal, direction="clockwise")
    check_derivatives_by_finite_differences(dut, np.linspace(-2.0, 7.0, 11))


@pytest.mark.parametrize("normal", [None, [1.0, 2.0, 3.0]])
def test_circle_float_path_agrees_with_general_path(normal):
    # The general path is the one an AutoDiffXd r takes; both evaluate the
    # same sums, so they agree to rounding (the brief's 1e-12).
    center = [0.3, 1.0] if normal is None else [0.3, 1.0, -0.5]
    dut = CircleCurve(center=center, radius=0.8, normal=normal)
    for r in np.linspace(-3.0, 9.0, 17):
        general = dut.evaluate(AutoDiffXd(float(r), np.array([1.0])))
        for fast, slow in zip(dut.evaluate(float(r)), general, strict=True):
            assert fast.dtype == np.float64
            np.testing.assert_allclose(fast, values_and_gradients(slow)[0], atol=1e-12)
    np.testing.assert_allclose(
        dut.evaluate(2)[0], dut.evaluate(np.float32(2.0))[0], atol=1e-12
    )


def test_circle_sample_excludes_the_end_of_the_period():
    dut = CircleCurve(center=[1.0, 2.0], radius=0.5)
    expected = [[1.5, 2.0], [1.0, 2.5], [0.5, 2.0], [1.0, 1.5]]  # r = k pi/2
    np.testing.assert_allclose(dut.sample(4), expected, atol=1e-15)


# --- PeriodicSplineCurve -------------------------------------------------------


def test_spline_passes_through_every_waypoint_at_its_break():
    dut = PeriodicSplineCurve(WAYPOINTS)
    count = len(WAYPOINTS)
    assert dut.dimension == 3 and dut.period == TWO_PI
    assert dut.domain == (0.0, TWO_PI)
    assert isinstance(dut.trajectory, PiecewisePolynomial)
    np.testing.assert_array_equal(dut.points, WAYPOINTS)
    for k in range(count + 1):
        # The cubic at its own break returns its sample, to rounding (1e-14).
        np.testing.assert_allclose(
            dut.evaluate(TWO_PI * k / count)[0], WAYPOINTS[k % count], atol=1e-14
        )


def test_spline_is_c2_at_every_break_including_the_closing_one():
    # One-sided limits from the polynomial pieces (local time t - r_k):
    # segment k-1 at its end and segment k at its start; the closing break
    # compares the last segment's end with segment 0's start.
    dut = PeriodicSplineCurve(WAYPOINTS)
    spline = dut.trajectory
    segments = spline.get_number_of_segments()
    assert segments == len(WAYPOINTS)
    for k in range(segments):
        before = (k - 1) % segments
        duration = spline.end_time(before) - spline.start_time(before)
        for row in range(dut.dimension):
            left = spline.getPolynomial(before, row, 0)
            right = spline.getPolynomial(k, row, 0)
            for order in range(3):
                np.testing.assert_allclose(
                    left.EvaluateUnivariate(duration, order),
                    right.EvaluateUnivariate(0.0, order),
                    atol=1e-9,
                )
    for order in range(3):
        np.testing.assert_allclose(
            spline.EvalDerivative(0.0, order),
            spline.EvalDerivative(TWO_PI, order),
            atol=1e-9,
        )


def test_spline_equals_the_hand_derived_periodic_spline():
    # The periodic cubic interpolant is unique; the independent solve is
    # accurate to rounding times the cyclic system's condition number (3).
    dut = PeriodicSplineCurve(WAYPOINTS)
    for r in np.linspace(-1.0, 7.0, 41):
        for mine, theirs in zip(
            dut.evaluate(r), independent_periodic_spline(WAYPOINTS, r), strict=True
        ):
            np.testing.assert_allclose(mine, theirs, atol=1e-12)


def test_spline_derivatives_match_finite_differences():
    # Midpoints of the segments: x'' has kinks at the breaks, so the central
    # difference for x''' must not straddle one.
    dut = PeriodicSplineCurve(WAYPOINTS)
    count = len(WAYPOINTS)
    midpoints = TWO_PI * (np.arange(count) + 0.5) / count
    check_derivatives_by_finite_differences(dut, midpoints)


def test_spline_is_evaluated_modulo_two_pi():
    # r + 2 pi and r - 4 pi land on r to a few ulps of 4 pi (1e-14), times
    # |x'| < 10.
    dut = PeriodicSplineCurve(WAYPOINTS)
    for r in np.linspace(0.0, TWO_PI, 9, endpoint=False) + 0.1:
        reference = dut.evaluate(r)
        for shifted in (r + TWO_PI, r - 2.0 * TWO_PI):
            for mine, theirs in zip(dut.evaluate(shifted), reference, strict=True):
                np.testing.assert_allclose(mine, theirs, atol=1e-12)


def test_spline_accepts_two_dimensional_points_as_lists():
    dut = PeriodicSplineCurve([[0.0, 0.0], [1.0, 0.0], [0.5, 1.0]])
    assert dut.dimension == 2
    np.testing.assert_allclose(dut.sample(3), [[0, 0], [1, 0], [0.5, 1]], atol=1e-14)


# --- TrajectoryCurve -----------------------------------------------------------


@pytest.mark.parametrize(
    "make, interior",
    [
        # Points off the breaks / knots, where x''' is continuous.
        (make_open_piecewise_polynomial, [0.3, 1.1, 2.0, 2.7]),
        (make_bezier, [0.5 + 1e-4, 1.0, 1.7, 2.3]),
        (make_clamped_bspline, [0.2, 1.1, 2.0, 3.7]),  # knots at 0.8 k
    ],
)
def test_trajectory_derivatives_match_finite_differences(make, interior):
    trajectory = make()
    dut = TrajectoryCurve(trajectory, periodic=False)
    assert dut.dimension == 3 and dut.period is None
    assert dut.domain == (trajectory.start_time(), trajectory.end_time())
    for r in interior:
        np.testing.assert_array_equal(dut.evaluate(r)[0], trajectory.value(r)[:, 0])
    check_derivatives_by_finite_differences(dut, interior)


def test_bezier_sample_includes_both_ends():
    # A Bezier curve starts and ends at its first and last control points; its
    # midpoint is de Casteljau's construction at 1/2 (rounding: 1e-15).
    trajectory = make_bezier()
    control = trajectory.control_points()
    dut = TrajectoryCurve(trajectory, periodic=False)
    points = dut.sample(3)
    casteljau = control.copy()
    while casteljau.shape[1] > 1:
        casteljau = 0.5 * (casteljau[:, :-1] + casteljau[:, 1:])
    np.testing.assert_allclose(points[0], control[:, 0], atol=1e-15)
    np.testing.assert_allclose(points[1], casteljau[:, 0], atol=1e-15)
    np.testing.assert_allclose(points[2], control[:, -1], atol=1e-15)


@pytest.mark.parametrize(
    "make", [make_periodic_bspline, make_periodic_piecewise_polynomial]
)
def test_periodic_trajectory_maps_r_into_one_period(make):
    trajectory = make()
    start, end = trajectory.start_time(), trajectory.end_time()
    dut = TrajectoryCurve(trajectory, periodic=True)
    assert dut.period == end - start and dut.domain == (start, end)
    for t in np.linspace(start, end, 7, endpoint=False) + 0.05:
        expected = [trajectory.EvalDerivative(t, order)[:, 0] for order in range(3)]
        for shift in (-3, -1, 0, 1, 2):
            # r = t + shift P lands back on t to a few ulps of |r| < 15
            # (1e-14), times |x'| and |x''| < 10.
            for mine, theirs in zip(
                dut.evaluate(t + shift * (end - start)), expected, strict=True
            ):
                np.testing.assert_allclose(mine, theirs, atol=1e-12)
    assert dut.sample(5).shape == (5, trajectory.rows())
    np.testing.assert_allclose(dut.sample(5)[0], trajectory.value(start)[:, 0])


def test_open_trajectory_rejects_r_outside_its_domain():
    dut = TrajectoryCurve(make_bezier(), periodic=False)
    dut.evaluate(0.5)
    dut.evaluate(2.5)
    message = "r = 2.75 is outside the curve's domain [0.5, 2.5]"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        dut.evaluate(2.75)
    with pytest.raises(ValueError, match=r"^r = 0.25 is outside"):
        dut.evaluate(AutoDiffXd(0.25, np.array([1.0])))


def test_trajectory_curve_keeps_its_own_copy():
    trajectory = make_open_piecewise_polynomial()
    before = trajectory.value(1.0)[:, 0]
    dut = TrajectoryCurve(trajectory, periodic=False)
    trajectory.shiftRight(0.5)
    np.testing.assert_array_equal(dut.evaluate(1.0)[0], before)


# --- AutoDiffXd ----------------------------------------------------------------


AUTODIFF_CASES = {
    "circle 2-D": (lambda: CircleCurve(center=[0.1, 0.2], radius=0.4), [0.3, 4.0]),
    "circle 3-D": (
        lambda: CircleCurve(center=[0.1, 0.2, 0.3], radius=0.4, normal=[1, -1, 2]),
        [0.3, 4.0],
    ),
    "spline": (lambda: PeriodicSplineCurve(WAYPOINTS), [0.3, 4.0, -2.0]),
    "piecewise polynomial": (
        lambda: TrajectoryCurve(make_open_piecewise_polynomial(), periodic=False),
        [0.3, 2.0],
    ),
    "bezier": (lambda: TrajectoryCurve(make_bezier(), periodic=False), [1.0, 2.3]),
    "bspline": (
        lambda: TrajectoryCurve(make_periodic_bspline(), periodic=True),
        [0.2, 2.0, 7.1],
    ),
}


@pytest.mark.parametrize("case", AUTODIFF_CASES)
def test_autodiff_derivatives_follow_the_chain_rule(case):
    # r = r0 + z . (1, -0.5): d/dz x = x'(r0) (1, -0.5), and so on, against
    # central differences of the float evaluation (tolerance above).
    make, parameters = AUTODIFF_CASES[case]
    dut = make()
    seed = np.array([1.0, -0.5])
    for r0 in parameters:
        r0 = float(r0)  # away from breaks and knots, so x''' is continuous
        result = dut.evaluate(AutoDiffXd(r0, seed))
        floats = dut.evaluate(r0)
        for order in range(3):
            value, gradient = values_and_gradients(result[order])
            np.testing.assert_allclose(value, floats[order], atol=1e-12)
            rate = central_difference(lambda s, k=order: dut.evaluate(s)[k], r0)
            np.testing.assert_allclose(
                gradient, np.outer(rate, seed), atol=FD_TOLERANCE
            )


# --- bad input -----------------------------------------------------------------


class _TrajectoryWithoutDerivatives(Trajectory):
    def __init__(self):
        Trajectory.__init__(self)

    def rows(self):
        return 1

    def cols(self):
        return 1

    def start_time(self):
        return 0.0

    def end_time(self):
        return 1.0

    def do_value(self, t):
        return np.array([[t]])

    def do_has_derivative(self):
        return False


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            dict(center=[0, 0], radius=1.0, direction="up"),
            "direction must be counterclockwise or clockwise, got 'up'",
        ),
        (
            dict(center=[0, 0, 0, 0], radius=1.0),
            r"center must have 2 or 3 coordinates, got shape \(4,\)",
        ),
        (dict(center=[0, math.nan], radius=1.0), "center must be finite"),
        (
            dict(center=[0, 0], radius=0.0),
            "radius must be positive and finite, got 0.0",
        ),
        (dict(center=[0, 0], radius=-1.0), "radius must be positive and finite"),
        (dict(center=[0, 0], radius=math.inf), "radius must be positive and finite"),
        (
            dict(center=[0, 0], radius=1.0, normal=[0, 0, 1]),
            "a 2-D circle takes no normal",
        ),
        (dict(center=[0, 0, 0], radius=1.0), "a 3-D circle needs a normal, got None"),
        (
            dict(center=[0, 0, 0], radius=1.0, normal=[0, 1]),
            r"normal must have 3 coordinates, got shape \(2,\)",
        ),
        (
            dict(center=[0, 0, 0], radius=1.0, normal=[0, 0, 0]),
            "normal must be nonzero and finite",
        ),
    ],
)
def test_circle_rejects_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        CircleCurve(**kwargs)


@pytest.mark.parametrize(
    "points, message",
    [
        ([[0, 0], [1, 0]], "a periodic spline needs at least 3 points, got 2"),
        (
            [[0, 0], [1, 0, 0], [1, 1]],
            r"all points must have the same number of coordinates, got \[2, 3\]",
        ),
        (
            [[0, 0], [1, 0], [1, 0], [0, 1]],
            "points 1 and 2 are equal, and consecutive points of the spline must "
            "differ$",
        ),
        (
            [[0, 0], [1, 0], [0, 1], [0, 0]],
            r"points 3 and 0 are equal, .* \(give each point once: the spline "
            r"closes by itself\)$",
        ),
        ([1.0, 2.0, 3.0], "each point must be a non-empty row of coordinates"),
        ([[0, 0], [1, math.inf], [0, 1]], "points must be finite"),
        ([["a", 0], [1, 0], [0, 1]], "points must be rows of numbers"),
    ],
)
def test_spline_rejects_bad_input(points, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        PeriodicSplineCurve(points)


@pytest.mark.parametrize(
    "make, periodic, message",
    [
        (
            lambda: np.zeros((3, 4)),
            False,
            "trajectory must be a pydrake.trajectories.Trajectory, got ndarray",
        ),
        (
            lambda: PiecewisePolynomial.FirstOrderHold(
                [0.0, 1.0], [np.eye(2), 2 * np.eye(2)]
            ),
            False,
            r"trajectory must have a column-vector value \(rows\(\) >= 1, cols\(\) "
            r"== 1\), got 2 x 2",
        ),
        (
            lambda: PiecewisePolynomial(np.ones((2, 1))),
            False,
            "trajectory must have a finite time span start_time < end_time, got "
            r"\[-inf, inf\]",
        ),
        (make_bezier, 1, "periodic must be True or False, got 1"),
        (
            _TrajectoryWithoutDerivatives,
            False,
            r"trajectory \(_TrajectoryWithoutDerivatives\) must support "
            r"derivatives, but has_derivative\(\) is False",
        ),
        (
            make_bezier,
            True,
            "the periodic trajectory does not close: its value at end_time differs",
        ),
        (
            # Closes in value (0 at both ends) and x' (1 at both ends), not in x'':
            # the Hermite cubics give x''(0) = 6 - 4 = 2 and x''(2) = 6 + 4 = 10.
            lambda: PiecewisePolynomial.CubicHermite(
                [0.0, 1.0, 2.0],
                np.array([[0.0, 1.0, 0.0]]),
                np.array([[1.0, 0.0, 1.0]]),
            ),
            True,
            "the periodic trajectory does not close: its second derivative at "
            "end_time differs from that at start_time by 8, more than 1e-09 of its "
            "largest magnitude 10$",
        ),
    ],
)
def test_trajectory_curve_rejects_bad_input(make, periodic, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        TrajectoryCurve(make(), periodic=periodic)


def test_periodic_check_names_the_first_derivative_that_fails():
    # Closes in value, but x'(0) = 1 and x'(2) = 2.
    trajectory = PiecewisePolynomial.CubicHermite(
        [0.0, 1.0, 2.0], np.array([[0.0, 1.0, 0.0]]), np.array([[1.0, 0.0, 2.0]])
    )
    with pytest.raises(
        ValueError, match="^the periodic trajectory does not close: its first"
    ):
        TrajectoryCurve(trajectory, periodic=True)


@pytest.mark.parametrize(
    "count, message",
    [
        (0, "count must be at least 1, got 0"),
        (2.5, "count must be an integer, got 2.5"),
    ],
)
def test_sample_rejects_bad_count(count, message):
    dut = CircleCurve(center=[0.0, 0.0], radius=1.0)
    with pytest.raises(ValueError, match=f"^{message}$"):
        dut.sample(count)


def test_trajectory_curve_rejects_a_non_number_r():
    dut = PeriodicSplineCurve(WAYPOINTS)
    with pytest.raises(
        ValueError, match="^r must be a float or an AutoDiffXd, got str$"
    ):
        dut.evaluate("1.0")
