"""Obstacle shapes: spheres and superellipsoids in 2-D and 3-D.

The navigation function is a product of obstacle functions, each positive
outside its shape (or inside the workspace wall) and zero on its surface. With
centre c, semi-axes a, even exponent p >= 2 and rotation R (world from shape),
a superellipsoid is {x : n(y) <= 1} with

    y = R^T (x - c),   S(y) = sum_j (y_j / a_j)^p,   n(y)^2 = S(y)^(2/p),

and its functions are O(x) = a_min^2 (n(y)^2 - 1) (obstacle) and
O(x) = a_min^2 (1 - n(y)^2) (wall), a_min = min_j a_j; a sphere keeps
O(x) = +-(||x - c||^2 - rho^2). n is a norm of y / a, so the p = 2, equal-axes
superellipsoid function is the sphere one.

The Euclidean geometry (signed distances, separations, containment margins)
goes through the support function h(u) = max_{x in K} u . x, which for a
superellipsoid is u . c + ||a * (R^T u)||_q with q = p / (p - 1):

* outside a superellipsoid the closest point is the root of a monotone 1-D
  equation in the optimality conditions' multiplier (the distance is a convex
  problem), solved to machine precision;
* inside, the distance to the surface is min_{|u|=1} (h(u) - u . x), the
  distance to the nearest supporting plane, which has several local minima: a
  dense sampling of directions picks the basins, and a bracketed search (or in
  3-D, first, Newton's method on the closest point) refines each;
* separations and containment margins are the max / min over directions of
  support-function differences, found the same way.

A ball of radius r centred at x is clear of a superellipsoid K when x is
outside c + (1 + r / a_min)(K - c) (inflated_for_sphere); adding r to every
semi-axis instead is not enough.
"""

import math
from dataclasses import dataclass
from functools import cached_property
from numbers import Integral, Real

import numpy as np
from pydrake.math import RollPitchYaw

from systems.float_kernel import compiled


@dataclass(frozen=True)
class Sphere:
    """A ball (a disc in 2-D).

    Attributes:
        center: centre c, shape (d,).
        radius: radius rho > 0.
    """

    center: np.ndarray
    radius: float

    @staticmethod
    def make(center, radius) -> "Sphere":
        """Builds a Sphere from plain numbers, checking them.

        Raises:
            ValueError: the centre is not a finite vector or the radius is not a
                finite positive number.
        """
        return Sphere(
            _finite_vector(center, "sphere center", (2, 3)),
            _positive_number(radius, "sphere radius"),
        )

    @property
    def dimension(self) -> int:
        """The dimension d of the space the sphere lives in."""
        return self.center.size


@dataclass(frozen=True)
class Superellipsoid:
    """{x : sum_j ((R^T (x - c))_j / a_j)^p <= 1}, p even.

    Attributes:
        center: centre c, shape (d,), d = 2 or 3.
        semi_axes: semi-axes a > 0, shape (d,).
        exponent: p, an even integer >= 2 (2 is an ellipse / ellipsoid, large p
            tends to a box).
        rotation: R, shape (d, d), world from shape.
    """

    center: np.ndarray
    semi_axes: np.ndarray
    exponent: int
    rotation: np.ndarray

    @staticmethod
    def make(center, semi_axes, exponent=2, rotation=None) -> "Superellipsoid":
        """Builds a Superellipsoid from plain numbers, checking them.

        Args:
            center: centre, length 2 or 3.
            semi_axes: semi-axes, as many as the centre has coordinates.
            exponent: an even integer >= 2.
            rotation: None (axis-aligned), in 2-D the angle [theta] (or theta)
                [rad], in 3-D [roll, pitch, yaw] [rad].

        Raises:
            ValueError: one sentence naming the bad argument.
        """
        c = _finite_vector(center, "superellipsoid center", (2, 3))
        d = c.size
        a = _finite_vector(semi_axes, "superellipsoid semi_axes", (d,))
        if np.any(a <= 0.0):
            raise ValueError(
                f"superellipsoid semi_axes must all be positive, got {a.tolist()}."
            )
        return Superellipsoid(
            c, a, _even_exponent(exponent), _rotation_matrix(rotation, d)
        )

    @property
    def a_min(self) -> float:
        """The smallest semi-axis, the scale of the obstacle function."""
        return self._a_min

    @property
    def dimension(self) -> int:
        """The dimension d of the space the superellipsoid lives in."""
        return self.center.size

    # Derived values are computed once (the shape is frozen).

    @cached_property
    def _a_min(self) -> float:
        return float(np.min(self.semi_axes))

    @cached_property
    def _a_min_squared(self) -> float:
        return self._a_min**2

    @cached_property
    def _dual_exponent(self) -> float:
        return self.exponent / (self.exponent - 1.0)


Shape = Sphere | Superellipsoid


def shape_from_config(
    center, radius=None, semi_axes=None, exponent=None, rotation=None
) -> Shape:
    """The shape a scenario file describes: a Sphere or a Superellipsoid.

    Args:
        center: centre, length 2 or 3.
        radius: a sphere's radius (then no semi_axes, exponent or rotation).
        semi_axes: a superellipsoid's semi-axes.
        exponent: the superellipsoid's even exponent (default 2).
        rotation: the superellipsoid's [theta] (2-D) or [roll, pitch, yaw]
            (3-D) [rad], default axis-aligned.

    Raises:
        ValueError: one sentence naming what is wrong.
    """
    if (radius is None) == (semi_axes is None):
        given = "both" if radius is not None else "neither"
        raise ValueError(
            "a shape needs exactly one of radius (a sphere) or semi_axes "
            f"(a superellipsoid), got {given}."
        )
    if radius is not None:
        if exponent is not None or rotation is not None:
            raise ValueError(
                "a sphere (radius) takes no exponent or rotation; give semi_axes "
                "for a superellipsoid."
            )
        return Sphere.make(center, radius)
    return Superellipsoid.make(
        center, semi_axes, 2 if exponent is None else exponent, rotation
    )


def shape_function(shape: Shape, x, *, wall: bool):
    """The obstacle (or wall) function and its gradient at x.

    One code path serves float and AutoDiffXd: only numpy operations that
    numpy object arrays forward to the elements are used.

    Args:
        shape: the shape.
        x: a point, shape (d,), float or numpy object array of AutoDiffXd.
        wall: False for an obstacle (positive outside the shape), True for the
            workspace wall (positive inside).

    Returns:
        (O, dO_dx): O a scalar, dO_dx shape (d,), of x's scalar type.
    """
    sign = -1.0 if wall else 1.0
    if isinstance(shape, Sphere):
        offset = x - shape.center
        # The expression of systems/navigation_function.py, so that spheres
        # given either way produce bit-identical numbers (offset * offset is
        # offset**2 to the bit, and spares AutoDiffXd a pow).
        value = sign * (np.sum(offset * offset) - shape.radius**2)
        return value, 2.0 * sign * offset
    a = shape.semi_axes
    p = shape.exponent
    w = (shape.rotation.T @ (x - shape.center)) / a
    if p == 2:
        n2 = np.sum(w * w)
        dn2_dy = 2.0 * w / a
    else:
        largest = float(np.max(np.abs(_float_values(w))))
        if largest == 0.0:
            # At the centre the gradient formula is 0 * inf; n^2 is C^1 there
            # with gradient 0 (it is homogeneous of degree 2).
            n2 = np.sum(w * w)
            dn2_dy = 0.0 * w
        else:
            # S = s^p sum_j (w_j / s)^p with s a power of two (exact scaling)
            # near max_j |w_j|: S itself overflows or underflows for large p.
            s = math.ldexp(1.0, math.frexp(largest)[1])
            v = w / s
            # Newer Drake's AutoDiffXd pow evaluates log|v| for the exponent's
            # (zero) derivative, raising floating-point flags that numpy
            # reports for object arrays; the results are right.
            with np.errstate(divide="ignore", invalid="ignore"):
                v_pm1 = v ** (p - 1)
            t = np.sum(v_pm1 * v)
            n2 = (s * s) * t ** (2.0 / p)
            dn2_dy = (2.0 * s * t ** (2.0 / p - 1.0)) * v_pm1 / a
    scale = sign * shape._a_min_squared
    return scale * (n2 - 1.0), shape.rotation @ (scale * dn2_dy)


def inflated_for_sphere(shape: Shape, radius: float, *, wall: bool) -> Shape:
    """A shape whose function is conservative for a ball of `radius` at x.

    Obstacle: every x with O_inflated(x) > 0 has B(x, radius) outside the
    shape. Wall: every x with O_deflated(x) > 0 has B(x, radius) inside it.
    A sphere's radius grows (shrinks) by `radius`, which is exact. A
    superellipsoid K is scaled about its centre, by 1 + t (obstacle) or 1 - t
    (wall) with t = radius / a_min: K - c is convex and contains B(0, a_min), so
    K + B(r) lies in c + (1 + t)(K - c), and c + (1 - t)(K - c) + B(r) lies in
    K. Adding r to every semi-axis instead is not conservative.

    Args:
        shape: the obstacle or wall.
        radius: the ball's radius r >= 0.
        wall: True when the shape is the workspace wall.

    Returns:
        The inflated (deflated) shape; the shape itself when radius == 0.

    Raises:
        ValueError: radius negative or not finite, or a wall no larger than the
            ball (r >= rho, r >= a_min).
    """
    r = float(radius)
    if not (math.isfinite(r) and r >= 0.0):
        raise ValueError(f"the ball radius must be finite and >= 0, got {radius}.")
    if r == 0.0:
        return shape
    if isinstance(shape, Sphere):
        if wall and r >= shape.radius:
            raise ValueError(
                f"a ball of radius {r} does not fit in a wall of radius {shape.radius}."
            )
        return Sphere(shape.center, shape.radius - r if wall else shape.radius + r)
    t = r / shape.a_min
    if wall and t >= 1.0:
        raise ValueError(
            f"a ball of radius {r} does not fit in a wall whose smallest "
            f"semi-axis is {shape.a_min}."
        )
    factor = 1.0 - t if wall else 1.0 + t
    semi_axes = _read_only(shape.semi_axes * factor)
    return Superellipsoid(shape.center, semi_axes, shape.exponent, shape.rotation)


def support(shape: Shape, u) -> float | np.ndarray:
    """The support function h(u) = max_{x in shape} u . x.

    Args:
        shape: the shape.
        u: a unit vector, shape (d,), or unit vectors, shape (m, d).

    Returns:
        h(u), a float, or shape (m,). h is positively homogeneous, so a vector
        that is not unit gives |u| h(u / |u|).
    """
    directions = np.asarray(u, dtype=float)
    values = _support(shape, np.atleast_2d(directions))
    return float(values[0]) if directions.ndim == 1 else values


def signed_distance(shape: Shape, x) -> float | np.ndarray:
    """The Euclidean distance from x to the shape's surface, negative inside.

    Outside a superellipsoid the closest point solves a monotone 1-D equation
    (machine precision); inside, the distance min_{|u|=1} (h(u) - u . x) to the
    nearest supporting plane is searched over directions (dense sampling, then
    a refinement of every basin that may hold the minimum), to about 1e-12
    times the shape's size. About 0.02 ms a point in 2-D, 0.1 ms in 3-D.

    Args:
        shape: the shape.
        x: a point, shape (d,), or points, shape (m, d).

    Returns:
        A float, or shape (m,); nan for a point that is not finite.
    """
    points = np.asarray(x, dtype=float)
    rows = np.atleast_2d(points)
    if rows.ndim != 2 or rows.shape[1] != shape.center.size:
        raise ValueError(
            f"points must have shape ({shape.center.size},) or "
            f"(m, {shape.center.size}), got {points.shape}."
        )
    if isinstance(shape, Sphere):
        distances = np.sqrt(np.sum((rows - shape.center) ** 2, axis=1)) - shape.radius
    else:
        distances = _superellipsoid_signed_distance(shape, rows)
    return float(distances[0]) if points.ndim == 1 else distances


def least_signed_distance(shape: Shape, points, offset=0.0) -> tuple:
    """min over the rows of signed_distance(shape, points) - offset, and the
    first row where it is reached, as numpy's min and argmin of the whole
    column give them; the exact distance is evaluated only at the rows that
    can hold the least.

    A superellipsoid lies in its box |y_j| <= a_j (y = R^T (x - c)), so the
    distance of a row outside the box to the box is a lower bound of its
    distance to the shape. The rows inside the box (no bound: they may be
    inside the shape) are all evaluated; the others in order of their bound
    (less the row's offset),
    LEAST_DISTANCE_BLOCK at a time, until the bound of the next one exceeds
    the least found by more than 1e-9 times the shape's size (the bound and
    the computed distance differ by rounding). Every row whose computed
    distance can be the final least is evaluated, so ties keep the first
    row.

    Args:
        shape: the shape.
        points: shape (m, d), m >= 1.
        offset: subtracted from every distance (a collision sphere's
            radius), or shape (m,): one per row.

    Returns:
        (least value, its row); every row is evaluated where any is not
        finite (the least is then nan, as numpy's).
    """
    rows = np.atleast_2d(np.asarray(points, dtype=float))
    if isinstance(shape, Sphere) or rows.size == 0 or not np.all(np.isfinite(rows)):
        values = signed_distance(shape, rows) - offset
        index = int(np.argmin(values))
        return float(values[index]), index
    y = _shape_frame(shape, rows)
    box = np.sqrt(np.sum(np.maximum(y - shape.semi_axes, 0.0) ** 2, axis=1))
    offset = np.broadcast_to(np.asarray(offset, dtype=float), rows.shape[:1])
    bound = box - offset
    outside = np.flatnonzero(box > 0.0)
    outside = outside[np.argsort(bound[outside], kind="stable")]
    least, least_row = math.inf, -1

    def evaluate(block):
        nonlocal least, least_row
        # from the whole set's y (see _shape_frame); the rows inside the box
        # come in one batch, which holds every row inside the shape, as the
        # whole column's evaluation does
        values = _distance_in_shape_frame(shape, y[block]) - offset[block]
        for row, value in zip(block.tolist(), values.tolist(), strict=True):
            if value < least or (value == least and row < least_row):
                least, least_row = value, row

    inside_box = np.flatnonzero(box == 0.0)  # no bound: all of them
    if inside_box.size:
        evaluate(inside_box)
    # The bound and the computed distance round differently (a row beyond a
    # tip has them equal to within ulps): a row is skipped only when its
    # bound exceeds the least by far more than that.
    size = float(np.max(shape.semi_axes))
    for start in range(0, outside.size, LEAST_DISTANCE_BLOCK):
        block = outside[start : start + LEAST_DISTANCE_BLOCK]
        block = block[bound[block] <= least + 1e-9 * (abs(least) + size)]
        if block.size == 0:
            break
        evaluate(block)
    return float(least), int(least_row)


LEAST_DISTANCE_BLOCK = 64
"""Rows least_signed_distance evaluates at once."""


def separation(a: Shape, b: Shape) -> float:
    """The Euclidean distance between two convex shapes, <= 0 when they overlap.

    d(A, B) = max_{|u|=1} (-h_A(-u) - h_B(u)), the widest gap between parallel
    supporting planes. For disjoint shapes the objective is quasi-concave where
    it is positive (the problem is convex), so the refinement of the best
    sampled direction finds the maximum; for overlapping shapes every direction
    gives a value <= 0 and the result approximates minus the penetration depth.
    A sphere and another shape reduce to the signed distance of the centre.

    Returns:
        The distance (accurate to about 1e-12 times the shapes' size when
        positive), or a value <= 0.
    """
    _check_same_dimension(a, b)
    if isinstance(a, Sphere) and isinstance(b, Sphere):
        return float(np.linalg.norm(a.center - b.center) - a.radius - b.radius)
    if isinstance(a, Sphere):
        return signed_distance(b, a.center) - a.radius
    if isinstance(b, Sphere):
        return signed_distance(a, b.center) - b.radius
    return _extremum_on_sphere(
        lambda u: -_support(a, -u) - _support(b, u), a.center.size, maximize=True
    )


def containment_margin(inner: Shape, outer: Shape) -> float:
    """How far inside `outer` the convex `inner` lies: min_{|u|=1} (h_o - h_i).

    Positive: the distance from `inner` to the boundary of `outer` (inner plus
    a ball of that radius fits in outer). <= 0: inner is not inside outer. The
    objective is a difference of support functions with several local minima,
    so it is sampled densely over directions and every promising basin is
    refined. A sphere inside another shape reduces to the signed distance of
    its centre.

    Returns:
        The margin, accurate to about 1e-12 times the shapes' size.
    """
    _check_same_dimension(inner, outer)
    if isinstance(inner, Sphere):
        if isinstance(outer, Sphere):
            offset = np.linalg.norm(inner.center - outer.center)
            return float(outer.radius - offset - inner.radius)
        return -signed_distance(outer, inner.center) - inner.radius
    return _extremum_on_sphere(
        lambda u: _support(outer, u) - _support(inner, u),
        inner.center.size,
        maximize=False,
    )


# Input checking.


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _finite_vector(value, name: str, sizes: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a list of numbers, got {value!r}.") from None
    if array.ndim != 1 or array.size not in sizes:
        wanted = " or ".join(str(size) for size in sizes)
        raise ValueError(f"{name} must have {wanted} entries, got {value!r}.")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}.")
    return _read_only(array)


def _positive_number(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a number, got {value!r}.")
    number = float(value)
    if not (math.isfinite(number) and number > 0.0):
        raise ValueError(f"{name} must be finite and positive, got {value!r}.")
    return number


MAX_EVALUATED_EXPONENT = 1000
"""The largest exponent a scenario may give a superellipsoid: beyond it a
double cannot evaluate shape_function near the shape.

shape_function divides y / a by a power of two s that puts the largest
|v_j| in [1/2, 1), so S = sum_j v_j^p is at least 2^-p, and the gradient
carries the factor 2 s S^(2/p - 1), up to 2^(p - 1) s. On the surface along
an axis (|v_j| = 1/2 exactly, s = 2) S underflows to 0 above p = 1074
(measured: O there is the centre's value from p = 1076) and the gradient
overflows from p = 1024 (measured: nan there). At p = 1000 the gradient is
finite up to 2^24 (1.7e7) semi-axes from the centre."""


def _even_exponent(value) -> int:
    integral = isinstance(value, Integral) or (
        isinstance(value, Real) and math.isfinite(value) and float(value).is_integer()
    )
    if isinstance(value, bool) or not integral or value < 2 or int(value) % 2:
        raise ValueError(
            f"superellipsoid exponent must be an even integer >= 2, got {value!r}."
        )
    return int(value)


def _rotation_matrix(rotation, d: int) -> np.ndarray:
    if rotation is None:
        return _read_only(np.eye(d))
    wanted = "[theta]" if d == 2 else "[roll, pitch, yaw]"
    try:
        angles = np.array(rotation, dtype=float)
    except (TypeError, ValueError):
        angles = None
    if angles is None or angles.ndim > 1 or angles.size != (1 if d == 2 else 3):
        raise ValueError(
            f"a {d}-D superellipsoid rotation must be {wanted} in radians, got "
            f"{rotation!r}."
        )
    angles = angles.reshape(-1)
    if not np.all(np.isfinite(angles)):
        raise ValueError(
            f"superellipsoid rotation must be finite, got {angles.tolist()}."
        )
    if d == 2:
        cos, sin = math.cos(angles[0]), math.sin(angles[0])
        return _read_only(np.array([[cos, -sin], [sin, cos]]))
    return _read_only(RollPitchYaw(angles).ToRotationMatrix().matrix().copy())


def _check_same_dimension(a: Shape, b: Shape) -> None:
    if a.center.size != b.center.size:
        raise ValueError(
            f"the shapes live in different dimensions ({a.center.size} and "
            f"{b.center.size})."
        )


def _float_values(array: np.ndarray) -> np.ndarray:
    if array.dtype != object:
        return array
    return np.array([e.value() if hasattr(e, "value") else float(e) for e in array])


# Support functions and norms.


def _support(shape: Shape, directions: np.ndarray) -> np.ndarray:
    """h(u) for the rows u of `directions`, shape (..., d)."""
    if isinstance(shape, Sphere):
        return directions @ shape.center + shape.radius * np.sqrt(
            np.sum(directions * directions, axis=-1)
        )
    local = (directions @ shape.rotation) * shape.semi_axes
    return directions @ shape.center + _power_norm(local, shape._dual_exponent)


def _power_norm(rows: np.ndarray, exponent: float) -> np.ndarray:
    """(sum_j |v_j|^k)^(1/k) along the last axis, scaled against over/underflow."""
    magnitudes = np.abs(rows)
    if exponent == 2.0:
        return np.sqrt(np.sum(magnitudes * magnitudes, axis=-1))
    largest = np.max(magnitudes, axis=-1)
    safe = np.where(largest > 0.0, largest, 1.0)
    ratios = magnitudes / safe[..., np.newaxis]
    return largest * np.sum(ratios**exponent, axis=-1) ** (1.0 / exponent)


# Signed distance to a superellipsoid. The shape is symmetric about its axes,
# so the point is reflected into the positive orthant of the shape frame, where
# the closest point and the normal there also lie.


def _superellipsoid_signed_distance(shape: Superellipsoid, rows: np.ndarray):
    return _distance_in_shape_frame(shape, _shape_frame(shape, rows))


def _shape_frame(shape: Superellipsoid, rows: np.ndarray) -> np.ndarray:
    """|R^T (x - c)| of each row. The product's rounding depends on the
    number of rows (a single row takes another BLAS path), so a subset of
    rows is evaluated from the whole set's y, not from its own product."""
    return np.abs((rows - shape.center) @ shape.rotation)


def _distance_in_shape_frame(shape: Superellipsoid, y: np.ndarray):
    """The signed distances of the points whose _shape_frame is y. The inside
    distance iterates a batch until every row of it converges, so a point
    inside the shape gets the same bits only in the same batch of inside
    points."""
    a = shape.semi_axes
    norms = _power_norm(y / a, shape.exponent)
    distances = np.where(np.isfinite(norms), 0.0, np.nan)
    outside = norms > 1.0
    inside = norms < 1.0
    if np.any(outside):
        distances[outside] = _outside_distance(
            np.ascontiguousarray(y[outside]), np.ascontiguousarray(a), shape.exponent
        )
    if np.any(inside):
        distances[inside] = -_inside_distance(y[inside], a, shape.exponent)
    return distances


@compiled
def _power_norm_row(v, exponent):
    """_power_norm of one row, in a compiled loop."""
    d = v.size
    if exponent == 2.0:
        total = 0.0
        for j in range(d):
            total += v[j] * v[j]
        return math.sqrt(total)
    largest = 0.0
    for j in range(d):
        largest = max(largest, abs(v[j]))
    safe = largest if largest > 0.0 else 1.0
    total = 0.0
    for j in range(d):
        total += (abs(v[j]) / safe) ** exponent
    return largest * total ** (1.0 / exponent)


@compiled
def _outside_ratios(tau, eta, a, offsets, p, r, w):
    """r_j, the root in (0, 1] of r + kappa_j r^(p-1) = 1 with log kappa_j =
    tau + offsets_j, and w_j = kappa_j r_j^(p-1) (= 1 - r_j without the
    cancellation), into r and w."""
    d = eta.size
    mu_scale = math.exp(tau)
    for j in range(d):
        log_kappa = tau + offsets[j]
        mu = mu_scale / (a[j] * a[j])
        # Both 1 and kappa^(-1/(p-1)) bound the root from above, and Newton's
        # method on the convex increasing r + kappa r^(p-1) - 1 started above
        # the root descends to it monotonically.
        root = min(1.0, math.exp(-log_kappa / (p - 1)))
        for _ in range(60):
            value = _kappa_r_pm1(mu, eta[j], root, log_kappa, p)
            step = (root + value - 1.0) / (1.0 + (p - 1) * value / root)
            root = root - step
            if abs(step) <= 1e-16 * root:
                break
        r[j] = root
        w[j] = _kappa_r_pm1(mu, eta[j], root, log_kappa, p)


@compiled
def _kappa_r_pm1(mu, eta, r, log_kappa, p):
    """kappa r^(p-1): mu zeta^(p-2) r has the rounding of a few products;
    exp of the logarithms loses |log kappa| eps, but cannot overflow."""
    direct = mu * (eta * r) ** (p - 2) * r
    if math.isfinite(direct):
        return direct
    return math.exp(log_kappa + (p - 1) * math.log(r))


@compiled
def _outside_residual(tau, eta, a, offsets, p, r, w, zeta):
    """(n(zeta(tau)) - 1, its derivative in tau), with r and w written."""
    _outside_ratios(tau, eta, a, offsets, p, r, w)
    d = eta.size
    for j in range(d):
        zeta[j] = eta[j] * r[j]
    n = _power_norm_row(zeta, float(p))
    slope = 0.0
    for j in range(d):
        dr_dtau = -w[j] * r[j] / (r[j] + (p - 1) * w[j])
        slope += (zeta[j] / n) ** (p - 1) * eta[j] * dr_dtau
    return n - 1.0, slope


@compiled
def _outside_distance(y, a, p):
    """Distance from points y >= 0 (rows, outside) to the surface.

    The closest point z satisfies y - z = lambda grad S(z). With eta = y / a,
    zeta = z / a and t = p lambda, coordinate j solves
    eta_j - zeta_j = (t / a_j^2) zeta_j^(p-1): writing zeta_j = eta_j r_j,
    r_j + kappa_j r_j^(p-1) = 1 with kappa_j = t eta_j^(p-2) / a_j^2, one root
    in (0, 1] that decreases with t. n(zeta(t)) - 1 then decreases from
    n(eta) - 1 > 0 to -1, and its root gives the closest point. The unknown is
    tau = log t, as t spans many decades between points near and far. One
    point at a time, compiled: safeguarded Newton in tau (bisection where a
    step leaves the bracket), Newton in each r_j.
    """
    m, d = y.shape
    result = np.empty(m)
    eta, offsets = np.empty(d), np.empty(d)
    r, w, zeta = np.empty(d), np.empty(d), np.empty(d)
    smallest_a = a.min()
    for i in range(m):
        widest, norm2 = -np.inf, 0.0
        for j in range(d):
            eta[j] = y[i, j] / a[j]
            # log kappa_j = tau + offsets_j; eta_j = 0 leaves r_j = 1
            # (zeta_j = 0)
            if p > 2:
                log_eta = math.log(eta[j]) if eta[j] > 0.0 else -np.inf
                offsets[j] = (p - 2) * log_eta - 2.0 * math.log(a[j])
            else:
                offsets[j] = -2.0 * math.log(a[j])
            widest = max(widest, eta[j] * a[j] * a[j])
            norm2 += y[i, j] * y[i, j]
        # At t_hi = d^((p-1)/p) max_j(eta_j a_j^2), zeta_j^p <= 1/d for every
        # j, so the residual is <= 0; at e^-200 t_hi it is positive for every
        # point not within rounding of the surface.
        hi = ((p - 1.0) / p) * math.log(d) + math.log(widest)
        lo = hi - 200.0
        # t ~ distance * a: a first guess from the radial gap.
        gap = math.sqrt(norm2) * (1.0 - 1.0 / _power_norm_row(eta, float(p)))
        guess = gap * smallest_a
        tau = math.log(guess) if guess > 0.0 else lo
        tau = min(max(tau, lo), hi)
        for _ in range(200):
            f, df = _outside_residual(tau, eta, a, offsets, p, r, w, zeta)
            if f > 0.0:
                lo = tau
            else:
                hi = tau
            newton = tau - f / df if df != 0.0 else np.nan
            new = newton if lo <= newton <= hi else 0.5 * (lo + hi)
            if f == 0.0:
                new = tau
            done = abs(new - tau) <= 1e-13 or hi - lo <= 1e-13
            tau = new
            if done:
                break
        _outside_residual(tau, eta, a, offsets, p, r, w, zeta)
        total = 0.0
        for j in range(d):
            total += (y[i, j] * w[j]) ** 2
        result[i] = math.sqrt(total)
    return result


# The bracketed refinements. Golden-section search evaluates one point per
# step (cheap for many brackets at once); the zoom evaluates a grid per step
# (fewer Python-level steps for a few brackets). Both only need the objective
# unimodal in the bracket, not smooth: the support function of a large-p
# superellipsoid is nearly kinked at its face normals.

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
# Steps that shrink a bracket of two sample spacings (<= 0.1 rad) below 4e-12
# rad (0.618^50 = 3.5e-11, 4^-18 = 1.5e-11): the objectives are Lipschitz with
# about twice the shapes' size as constant, so the value is then within 1e-11
# times that size.
_GOLDEN_STEPS = 50
_ZOOM_STEPS = 18


def _golden_minimize(f, lo, hi):
    """Minimises f on every bracket [lo_i, hi_i]; returns (x, f(x)).

    The bracket ends are evaluated too: a minimum at an end (a face normal at
    the edge of the searched domain) is then found exactly.
    """
    ends = [lo, hi]
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(_GOLDEN_STEPS):
        left = f1 <= f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        new_x = np.where(left, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
        new_f = f(new_x)
        x1, f1, x2, f2 = (
            np.where(left, new_x, x2),
            np.where(left, new_f, f2),
            np.where(left, x1, new_x),
            np.where(left, f1, new_f),
        )
    xs = np.array([x1, x2, *ends])
    fs = np.array([f1, f2, f(ends[0]), f(ends[1])])
    best = np.argmin(fs, axis=0)
    columns = np.arange(fs.shape[1])
    return xs[best, columns], fs[best, columns]


def _zoom_minimize(f, lo, hi, points: int = 9):
    """Minimises f on every bracket by grids of `points`; returns (x, f(x)).

    f takes an (M, points) array. Each step keeps the neighbours of the best
    grid point, which hold the minimum of a unimodal function.
    """
    fractions = np.linspace(0.0, 1.0, points)
    rows = np.arange(len(lo))
    for _ in range(_ZOOM_STEPS):
        grid = lo[:, np.newaxis] + (hi - lo)[:, np.newaxis] * fractions
        values = f(grid)
        best = np.argmin(values, axis=1)
        x, fx = grid[rows, best], values[rows, best]
        lo = grid[rows, np.maximum(best - 1, 0)]
        hi = grid[rows, np.minimum(best + 1, points - 1)]
    return x, fx


def _per_element(data: np.ndarray, ndim: int) -> np.ndarray:
    """data (M, ...) shaped to broadcast against (M, k, ...) arrays of ndim."""
    return data.reshape(data.shape[:1] + (1,) * (ndim - 1) + data.shape[1:])


def _nested_minimize(f, s_lo, s_hi, t_lo, t_hi, golden: bool):
    """Minimises f(s, t) over the boxes of M elements; returns (s, t, f).

    f takes arrays whose first axis runs over the elements. min_s (min_t f): the
    partial minimum of a function unimodal on the box is unimodal, so nested
    1-D searches find the box's minimum whatever the orientation of its valleys
    and kinks.
    """
    if golden:

        def inner(s):
            return _golden_minimize(lambda t: f(s, t), t_lo, t_hi)

        s, _ = _golden_minimize(lambda s: inner(s)[1], s_lo, s_hi)
        t, value = inner(s)
        return s, t, value

    def inner_grid(s):
        m, k = s.shape

        def on_grid(t):
            t = t.reshape(m, k, -1)
            return f(np.broadcast_to(s[..., np.newaxis], t.shape), t).reshape(m * k, -1)

        t, value = _zoom_minimize(on_grid, np.repeat(t_lo, k), np.repeat(t_hi, k))
        return t.reshape(m, k), value.reshape(m, k)

    s, _ = _zoom_minimize(lambda s: inner_grid(s)[1], s_lo, s_hi)
    t, value = inner_grid(s[:, np.newaxis])
    return s, t[:, 0], value[:, 0]


def _refine_in_boxes(objective_for, s, t, half_width, domain, golden, keep=np.inf):
    """Nested searches in boxes centred at (s, t), moved (in boxes twice as
    large each time) while the result lies on an edge of its box inside the
    domain: the minimum is further on.

    Args:
        objective_for: objective_for(elements) is f(s, t) for those elements.
        s, t: the box centres, shape (M,).
        half_width: the first boxes' half width.
        domain: (s_min, s_max, t_min, t_max), the edges that are real.
        golden: golden-section (many elements) or zoom (few) searches.
        keep: an element is moved only while its value is within `keep` of the
            best of all (the sampling error: one further off cannot hold the
            minimum).

    Returns:
        The best value found for every element, shape (M,).
    """
    s_min, s_max, t_min, t_max = domain
    best = np.full(len(s), np.inf)
    active = np.arange(len(s))
    for _ in range(4):
        s_lo = np.maximum(s - half_width, s_min)
        s_hi = np.minimum(s + half_width, s_max)
        t_lo = np.maximum(t - half_width, t_min)
        t_hi = np.minimum(t + half_width, t_max)
        s, t, value = _nested_minimize(
            objective_for(active), s_lo, s_hi, t_lo, t_hi, golden
        )
        best[active] = np.minimum(best[active], value)
        edge = 1e-6 * half_width
        moved = (
            ((s - s_lo < edge) & (s_lo > s_min))
            | ((s_hi - s < edge) & (s_hi < s_max))
            | ((t - t_lo < edge) & (t_lo > t_min))
            | ((t_hi - t < edge) & (t_hi < t_max))
        ) & (value <= best.min() + keep)
        if not np.any(moved):
            break
        active, s, t = active[moved], s[moved], t[moved]
        half_width = 2.0 * half_width
    return best


def _local_minima(values: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
    """Where a sampled grid is <= all its neighbours along `axes`, diagonals
    included (a sample at the grid's edge has fewer neighbours)."""
    minima = np.ones(values.shape, dtype=bool)
    for offsets in np.ndindex(*(3,) * len(axes)):
        if all(offset == 1 for offset in offsets):
            continue
        here = [slice(None)] * values.ndim
        there = [slice(None)] * values.ndim
        for axis, offset in zip(axes, offsets, strict=True):
            n = values.shape[axis]
            shift = offset - 1
            here[axis] = slice(max(0, -shift), n - max(0, shift))
            there[axis] = slice(max(0, shift), n - max(0, -shift))
        minima[tuple(here)] &= values[tuple(here)] <= values[tuple(there)]
    return minima


def _candidates(minima_values, best, margin: float, count: int):
    """Up to `count` sampled local minima per row within `margin` of the row's
    best sample.

    Args:
        minima_values: shape (m, n), the samples at local minima, +inf
            elsewhere.
        best: shape (m,), each row's smallest sample.
        margin: the sampling error bound.
        count: the most candidates per row.

    Returns:
        (rows, columns) of the candidates.
    """
    count = min(count, minima_values.shape[1])
    columns = np.argpartition(minima_values, count - 1, axis=1)[:, :count]
    chosen = np.take_along_axis(minima_values, columns, axis=1)
    keep = chosen <= (best + margin)[:, np.newaxis]
    rows = np.broadcast_to(np.arange(len(best))[:, np.newaxis], columns.shape)
    return rows[keep], columns[keep]


def _inside_distance(y: np.ndarray, a: np.ndarray, p: int) -> np.ndarray:
    """Distance from points y >= 0 (rows, inside) to the surface.

    min over unit u >= 0 of h0(u) - u . y, h0(u) = ||a * u||_q: every value is
    the distance to a supporting plane, so every sample bounds the distance from
    above. Sampled directions locate the basins; those whose sampled minimum is
    within the sampling error of the best are refined, in 2-D by golden-section
    search, in 3-D by Newton's method on the closest point with nested
    golden-section searches where Newton does not settle.
    """
    q = p / (p - 1.0)
    # The objective's gradient is x*(u) - y with |x*(u)|, |y| <= |a|.
    lipschitz = 2.0 * float(np.linalg.norm(a))
    if y.shape[1] == 2:
        samples = 256
        spacing = 0.5 * math.pi / samples
        angles = np.linspace(0.0, 0.5 * math.pi, samples + 1)
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        sampled = _power_norm(directions * a, q) - y @ directions.T
        best = sampled.min(axis=1)
        points, k = _candidates(
            np.where(_local_minima(sampled, (1,)), sampled, np.inf),
            best,
            lipschitz * 0.5 * spacing,
            3,
        )
        yp = y[points]

        def objective(theta):
            cos, sin = np.cos(theta), np.sin(theta)
            h = ((a[0] * cos) ** q + (a[1] * sin) ** q) ** (1.0 / q)
            return h - (yp[:, 0] * cos + yp[:, 1] * sin)

        _, refined = _golden_minimize(
            objective,
            angles[np.maximum(k - 1, 0)],
            angles[np.minimum(k + 1, samples)],
        )
        np.minimum.at(best, points, refined)
        return best

    # 3-D: three gnomonic charts, u ~ e_k + s e_(k+1) + t e_(k+2) with s, t >= 0
    # (indices mod 3). With s, t <= 1 they cover the octant (a direction is in
    # the chart of its largest component); refined on s, t >= 0 they have no
    # edge but the coordinate planes, where the objective has its (near) kinks,
    # and no singular point. The grids run two spacings past 1 so that a
    # sample at 1 has all its neighbours.
    samples = 24
    spacing = 1.0 / samples
    grid = spacing * np.arange(samples + 3)
    s, t = np.meshgrid(grid, grid, indexing="ij")
    order = np.array([[k, (k + 1) % 3, (k + 2) % 3] for k in range(3)])
    charts = np.zeros((3, *s.shape, 3))
    for k in range(3):
        charts[k, ..., order[k, 0]] = 1.0
        charts[k, ..., order[k, 1]] = s
        charts[k, ..., order[k, 2]] = t
    lengths = np.linalg.norm(charts, axis=-1)
    support0 = _power_norm(charts * a, q) / lengths
    directions = charts / lengths[..., np.newaxis]
    flat_directions = directions.reshape(-1, 3).T
    past_one = (s > 1.0 + 0.5 * spacing) | (t > 1.0 + 0.5 * spacing)
    # A direction is within half a diagonal of a sample (the chart only
    # shrinks distances).
    margin = lipschitz * math.sqrt(0.5) * spacing
    best = np.empty(len(y))
    found = []
    for start in range(0, len(y), 64):
        block = y[start : start + 64]
        sampled = support0 - (block @ flat_directions).reshape(-1, *support0.shape)
        best[start : start + len(block)] = sampled.reshape(len(block), -1).min(axis=1)
        minima = _local_minima(sampled, (2, 3)) & ~past_one
        points, flat = _candidates(
            np.where(minima, sampled, np.inf).reshape(len(block), -1),
            best[start : start + len(block)],
            margin,
            3,
        )
        found.append((points + start, *np.unravel_index(flat, sampled.shape[1:])))
    points, chart, i, j = (
        np.concatenate(column) for column in zip(*found, strict=True)
    )
    # Most candidates sit in a smooth basin: Newton's method on the closest
    # point's optimality conditions settles them; the nested search takes the
    # rest.
    start_directions = directions[chart, i, j]
    sampled_at = support0[chart, i, j] - np.sum(y[points] * start_directions, axis=1)
    refined, settled = _inside_newton(
        y[points], a, p, start_directions, sampled_at, 3.0 * spacing
    )
    rest = np.flatnonzero(~settled)
    if rest.size:
        # Semi-axes and coordinates in each candidate's chart order.
        a_chart = a[order[chart[rest]]]
        y_chart = np.take_along_axis(y[points[rest]], order[chart[rest]], axis=1)

        def objective_for(elements):
            ae, ye = a_chart[elements], y_chart[elements]

            def objective(s, t):
                h = (ae[:, 0] ** q + (ae[:, 1] * s) ** q + (ae[:, 2] * t) ** q) ** (
                    1.0 / q
                )
                # h0 and u . y are homogeneous of degree 1: evaluated on the
                # chart point and divided by its length.
                return (h - (ye[:, 0] + ye[:, 1] * s + ye[:, 2] * t)) / np.sqrt(
                    1.0 + s * s + t * t
                )

            return objective

        refined[rest] = _refine_in_boxes(
            objective_for,
            grid[i[rest]],
            grid[j[rest]],
            spacing,
            (0.0, np.inf, 0.0, np.inf),
            True,
        )
    np.minimum.at(best, points, refined)
    return best


def _inside_newton(y, a, p, u, sampled, angle):
    """Newton's method for the surface point closest to inside points y >= 0.

    In scaled coordinates (zeta = z / a, eta = y / a) the closest point solves
    zeta_j - eta_j = nu zeta_j^(p-1) / a_j^2, sum_j zeta_j^p = 1, nu > 0; the
    Jacobian is diagonal with a border, solved in closed form. The start is
    the support point of the sampled direction u.

    Returns:
        (distance, settled): settled where Newton converged to a local minimum
        of the distance (second-order conditions) whose normal is within
        `angle` of u and whose distance is at most the sampled value, a minimum
        of u's basin; distance is +inf elsewhere.
    """
    eta = y / a
    a2 = a * a
    q = p / (p - 1.0)
    support_point = a * u
    zeta = (support_point / _power_norm(support_point, q)[:, np.newaxis]) ** (q - 1.0)
    b = zeta ** (p - 1) / a2
    nu = np.sum((zeta - eta) * b, axis=1) / np.sum(b * b, axis=1)
    with np.errstate(all="ignore"):
        for _ in range(40):
            power = zeta ** (p - 2)
            b = power * zeta / a2  # minus d(zeta_j equation) / d nu
            residual = zeta - eta - nu[:, np.newaxis] * b
            constraint = np.sum(power * zeta * zeta, axis=1) - 1.0
            diagonal = 1.0 - nu[:, np.newaxis] * (p - 1) * power / a2
            border = p * power * zeta  # d constraint / d zeta
            d_nu = (np.sum(border * residual / diagonal, axis=1) - constraint) / np.sum(
                border * b / diagonal, axis=1
            )
            d_zeta = (b * d_nu[:, np.newaxis] - residual) / diagonal
            zeta = zeta + d_zeta
            nu = nu + d_nu
            # Diverged rows (nan) do not hold the others up.
            if not np.any(np.abs(d_zeta) > 1e-15):
                break
        power = zeta ** (p - 2)
        b = power * zeta / a2
        residual = zeta - eta - nu[:, np.newaxis] * b
        constraint = np.sum(power * zeta * zeta, axis=1) - 1.0
        # zeta - eta = nu b: the distance without the cancellation.
        distance = nu * np.linalg.norm(a * b, axis=1)
        # Second-order conditions: the Lagrangian's Hessian diag(h) positive
        # definite on the tangent plane {v : border . v = 0}: at most one
        # negative h_j, and then border^T diag(h)^-1 border < 0.
        hessian = a2 - nu[:, np.newaxis] * (p - 1) * power
        border = p * power * zeta
        negative = np.sum(hessian <= 0.0, axis=1)
        bordered = np.sum(border * border / hessian, axis=1)
        local_minimum = (negative == 0) | ((negative == 1) & (bordered < 0.0))
        normal = b * a
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        settled = (
            np.all(np.isfinite(zeta), axis=1)
            & np.isfinite(nu)
            & (nu > 0.0)
            & np.all(zeta >= 0.0, axis=1)
            & (np.max(np.abs(residual), axis=1) <= 1e-13)
            & (np.abs(constraint) <= 1e-13)
            & local_minimum
            & (np.sum(normal * u, axis=1) >= math.cos(angle))
            & (distance <= sampled + 1e-12 * float(np.max(a)))
        )
    return np.where(settled, distance, np.inf), settled


# Extremum over all unit directions (separation, containment margin).


def _extremum_on_sphere(f, d: int, *, maximize: bool) -> float:
    """max or min of f(u) over unit u; f takes directions of shape (..., d).

    The best eight local extrema of a dense sampling (2048 directions in 2-D,
    6 x 51^2 in 3-D) are refined by bracketed searches.
    """
    sign = -1.0 if maximize else 1.0

    def g(u):
        return sign * f(u)

    if d == 2:
        samples = 2048
        spacing = 2.0 * math.pi / samples
        angles = spacing * np.arange(samples)
        sampled = g(np.stack([np.cos(angles), np.sin(angles)], axis=1))
        # The circle closes: neighbours wrap around.
        minima = (sampled <= np.roll(sampled, 1)) & (sampled <= np.roll(sampled, -1))
        order = np.flatnonzero(minima)
        start = angles[order[np.argsort(sampled[order])][:8]]
        _, refined = _golden_minimize(
            lambda theta: g(np.stack([np.cos(theta), np.sin(theta)], axis=-1)),
            start - spacing,
            start + spacing,
        )
        return sign * float(min(refined.min(), sampled.min()))

    # 3-D: the six faces of a cube, each a gnomonic chart u ~ n + s e1 + t e2
    # sampled on |s|, |t| <= 1.25, so that the charts overlap and a direction
    # near the edge of one face is inside another.
    samples = 50
    extent = 1.25
    spacing = 2.0 * extent / samples
    grid = np.linspace(-extent, extent, samples + 1)
    s, t = np.meshgrid(grid, grid, indexing="ij")
    frames = np.array(
        [
            [
                direction * np.eye(3)[axis],
                np.eye(3)[(axis + 1) % 3],
                np.eye(3)[(axis + 2) % 3],
            ]
            for axis in range(3)
            for direction in (1.0, -1.0)
        ]
    )  # (6, 3, 3): normal, e1, e2

    def on_charts(frame, s, t):
        v = frame[..., 0, :] + s[..., np.newaxis] * frame[..., 1, :]
        v = v + t[..., np.newaxis] * frame[..., 2, :]
        return g(v / np.linalg.norm(v, axis=-1, keepdims=True))

    sampled = on_charts(frames[:, np.newaxis, np.newaxis], s, t)  # (6, n+1, n+1)
    minima = _local_minima(sampled, (1, 2))
    # The outer ring of a face is interior to a neighbouring face.
    minima[:, 0, :] = minima[:, -1, :] = minima[:, :, 0] = minima[:, :, -1] = False
    flat = np.flatnonzero(minima)
    flat = flat[np.argsort(sampled.reshape(-1)[flat])][:8]
    face, i, j = np.unravel_index(flat, sampled.shape)

    def objective_for(elements):
        chosen = frames[face[elements]]

        def objective(s, t):
            return on_charts(_per_element(chosen, s.ndim), s, t)

        return objective

    # The largest step between neighbouring samples bounds the sampling error.
    keep = max(
        np.max(np.abs(np.diff(sampled, axis=1))),
        np.max(np.abs(np.diff(sampled, axis=2))),
    )
    unbounded = (-np.inf, np.inf, -np.inf, np.inf)
    refined = _refine_in_boxes(
        objective_for, grid[i], grid[j], spacing, unbounded, False, keep
    )
    return sign * float(min(refined.min(initial=np.inf), sampled.min()))
