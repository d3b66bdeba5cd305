"""Sphere-world navigation function (26) for a path, scaled by k (Corollary 1).

The obstacles live in task space (the end-effector position ``p_WE``), the
navigation function in joint space through the forward kinematics
``p_WE = f(q)``:

    O_1(x) = rho_1^2 - ||x - p_1||^2          (14), the wall around F
    O_i(x) = ||x - p_i||^2 - rho_i^2           (15), i = 2..l (the paper's
                                               (15) prints rho_1 for rho_i)
    Psi(q) = lambda * prod_i O_i(f(q))
    U(qbar, phi) = s / (s^kappa + Psi(qbar + phi))^(1/kappa),  s = ||qbar||^2

and the controller uses W = k U. With A = s^kappa + Psi the gradients are

    dU/dqbar = 2 qbar A^(-1/kappa) (Psi / A) - (U / kappa) J^T grad_x Psi / A
    dU/dphi  =                              - (U / kappa) J^T grad_x Psi / A

where J = df/dq is the task-space Jacobian at q = qbar + phi, and
grad_x Psi / A = sum_i (Psi_{-i} / A) grad_x O_i with Psi_{-i} = lambda
prod_{j != i} O_j, so no term divides by an O_i that may vanish.

Everything is evaluated in the log domain (log A = logaddexp(kappa log s,
log Psi)): s^kappa overflows and Psi underflows long before U itself leaves
[0, 1] when kappa is large. The functions take numpy arrays of float or of
AutoDiffXd, so one code path serves the controller and its scalar conversions.
The controller's float evaluations in the interior of F take the same formulas
compiled (systems/float_kernel.py, held to these to 1e-12 by the tests).
"""

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class SphereWorld:
    """A workspace bounded by a circle (sphere) with circular (spherical) holes.

    Attributes:
        boundary_center: centre p_1 of the wall O_1, shape (d,).
        boundary_radius: radius rho_1 of the wall.
        obstacle_centers: centres p_2..p_l, shape (l - 1, d).
        obstacle_radii: radii rho_2..rho_l, shape (l - 1,).
    """

    boundary_center: np.ndarray
    boundary_radius: float
    obstacle_centers: np.ndarray
    obstacle_radii: np.ndarray

    @staticmethod
    def make(boundary_center, boundary_radius, obstacle_centers, obstacle_radii):
        """Builds a SphereWorld from plain sequences."""
        center = np.asarray(boundary_center, dtype=float)
        centers = np.asarray(obstacle_centers, dtype=float).reshape(-1, center.size)
        radii = np.asarray(obstacle_radii, dtype=float).reshape(-1)
        return SphereWorld(center, float(boundary_radius), centers, radii)

    # The derived arrays are computed once (the world is frozen) and read-only.

    @cached_property
    def centers(self) -> np.ndarray:
        """All centres p_1..p_l, the wall first, shape (l, d)."""
        return _read_only(
            np.vstack([self.boundary_center[np.newaxis, :], self.obstacle_centers])
        )

    @cached_property
    def radii(self) -> np.ndarray:
        """All radii rho_1..rho_l, the wall first, shape (l,)."""
        return _read_only(np.concatenate([[self.boundary_radius], self.obstacle_radii]))

    @cached_property
    def signs(self) -> np.ndarray:
        """-1 for the wall (14), +1 for the obstacles (15), shape (l,)."""
        signs = np.ones(1 + self.obstacle_radii.size)
        signs[0] = -1.0
        return _read_only(signs)

    @cached_property
    def _squared_radii(self) -> np.ndarray:
        return _read_only(self.radii**2)

    @cached_property
    def _twice_signs(self) -> np.ndarray:
        return _read_only(2.0 * self.signs)


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def obstacle_functions(p, world: SphereWorld):
    """Evaluates O_i(p) of (14)-(15) and their gradients in task space.

    Args:
        p: task-space point, shape (d,), float or AutoDiffXd.
        world: the sphere world.

    Returns:
        (O, dO_dp): values, shape (l,), and gradients, shape (l, d).
        O_i > 0 for every i exactly when p is in the interior of F.
    """
    offsets = p[np.newaxis, :] - world.centers
    squared_distances = np.sum(offsets * offsets, axis=1)
    signs = world.signs
    values = signs * (squared_distances - world._squared_radii)
    if values.dtype == np.float64:
        values = _refine_near_boundary(values, p, offsets, world)
    gradients = 2.0 * signs[:, np.newaxis] * offsets
    return values, gradients


# Near a circle, O_i = +-(||p - p_i||^2 - rho_i^2) is the difference of two
# nearly equal numbers: computed plainly, the rounding of p - p_i and of the
# squares costs a relative error of eps (rho_i^2 + ||p - p_i||^2) / |O_i|,
# which reaches 1e-8 at 1e-9 m from an obstacle. There the values are
# recomputed with error-free transformations (TwoSum and Dekker's TwoProduct),
# exact up to the final rounding.
_NEAR_BOUNDARY = 1e-6  # |O_i| / (rho_i^2 + ||p - p_i||^2) below this
_SPLIT = 134217729.0  # 2^27 + 1, Dekker's splitter for doubles


def _two_sum(a, b):
    total = a + b
    virtual = total - a
    return total, (a - (total - virtual)) + (b - virtual)


def _two_square(a):
    product = a * a
    c = _SPLIT * a
    high = c - (c - a)
    low = a - high
    return product, ((high * high - product) + 2.0 * high * low) + low * low


def _accurate_obstacle_values(p: np.ndarray, world: SphereWorld) -> np.ndarray:
    """O_i(p) for a float p, correctly rounded up to a few units in the last place."""
    difference, difference_error = _two_sum(p[np.newaxis, :], -world.centers)
    square, square_error = _two_square(difference)
    # (d + e)^2 = d^2 + 2 d e + e^2, d^2 split into square + square_error.
    small = square_error + 2.0 * difference * difference_error + difference_error**2
    radius_square, radius_error = _two_square(world.radii)
    total, error = square[:, 0], small[:, 0]
    for j in range(1, square.shape[1]):
        total, rounding = _two_sum(total, square[:, j])
        error = error + rounding + small[:, j]
    total, rounding = _two_sum(total, -radius_square)
    error = error + rounding - radius_error
    return world.signs * (total + error)


def _refine_near_boundary(values, p, offsets, world):
    """`values` with entries near a circle recomputed accurately (floats only)."""
    scale = world._squared_radii + (offsets * offsets).sum(axis=1)
    if np.all(np.abs(values) > _NEAR_BOUNDARY * scale):
        return values
    return _accurate_obstacle_values(p, world)


def clearances(p, world: SphereWorld) -> np.ndarray:
    """Euclidean distance of p to each circle, negative inside an obstacle.

    Args:
        p: task-space point(s), shape (d,) or (n, d).
        world: the sphere world.

    Returns:
        Shape (l,) or (n, l): the wall first (rho_1 - ||p - p_1||), then
        ||p - p_i|| - rho_i for each obstacle.
    """
    p = np.asarray(p, dtype=float)
    distances = np.linalg.norm(p[..., np.newaxis, :] - world.centers, axis=-1)
    return world.signs * (distances - world.radii)


def _log_sum_exp2(a, b):
    """log(exp(a) + exp(b)) without overflow, for float or AutoDiffXd."""
    if a > b:
        return a + np.log(1.0 + np.exp(b - a))
    return b + np.log(1.0 + np.exp(a - b))


def _log_diff_exp2(a, b):
    """log(exp(a) - exp(b)) for a > b, without overflow."""
    return a + np.log(1.0 - np.exp(b - a))


def navigation_value_and_gradients(
    qbar, p_WE, J_WE, world: SphereWorld, *, kappa: int, lam: float, k: float
):
    """The scaled navigation function W = k U of (26) and its gradients.

    Args:
        qbar: tracking error q - phi(r), shape (n,).
        p_WE: end-effector position f(q) at q = qbar + phi, shape (d,).
        J_WE: its Jacobian df/dq at q, shape (d, n).
        world: the sphere world F.
        kappa: the navigation function's exponent (a positive integer).
        lam: the scale lambda of Psi.
        k: the gain of Corollary 1.

    Returns:
        (W, dW_dqbar, dW_dphi): k U, and k dU/dqbar and k dU/dphi, each of
        shape (n,). On the boundary of F, W = k. Outside F the formula is
        continued while s^kappa + Psi > 0 (an integrator stage that has
        just crossed the boundary); beyond that it raises ValueError.
    """
    return _value_and_gradients(qbar, p_WE, J_WE, world, kappa, lam, k)


def _value_and_gradients(qbar, p_WE, J_WE, world, kappa, lam, k):
    """navigation_value_and_gradients for float or AutoDiffXd, anywhere: the
    product potential of the sphere world's O_i, grad_q O_i = grad_x O_i J."""
    values, gradients = obstacle_functions(p_WE, world)
    return product_potential(
        qbar,
        values,
        gradients.dot(J_WE),
        kappa=kappa,
        lam=lam,
        k=k,
        outside="the end effector is outside F",
    )


def quadratic_value_and_gradients(qbar, *, k: float):
    """The free-space potential W = k ||qbar||^2 of Section 3.2, as (18).

    Returns:
        (W, dW_dqbar, dW_dphi) with dW_dphi = 0.
    """
    return k * (qbar @ qbar), 2.0 * k * qbar, 0.0 * qbar


def navigation_values(
    qbar, p_WE, world: SphereWorld, *, kappa: int, lam: float, k: float
):
    """W = k U of (26) at many points at once (float only, no gradients).

    Args:
        qbar: tracking errors, shape (m, n).
        p_WE: the end-effector positions f(qbar + phi), shape (m, d).

    Returns:
        W, shape (m,); +inf where p_WE is outside F.
    """
    offsets = p_WE[:, np.newaxis, :] - world.centers[np.newaxis, :, :]
    values = world.signs * (np.sum(offsets**2, axis=2) - world.radii**2)
    inside = np.all(values > 0.0, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_psi = np.log(lam) + np.sum(
            np.log(np.where(inside[:, None], values, 1.0)), axis=1
        )
        s = np.sum(qbar**2, axis=1)
        log_s = np.log(s)
        log_a = np.logaddexp(kappa * log_s, log_psi)
        W = k * np.exp(log_s - log_a / kappa)
    W = np.where(s > 0.0, W, 0.0)
    return np.where(inside, W, np.inf)


# --- The whole robot among shapes: Psi as a product over (point, shape) pairs.
#
# The points that must stay clear are the end effector (point 0, radius 0,
# under the wall and every obstacle, exactly as in the paper) and the
# collision spheres on the links (point j + 1 for sphere j, centre p_j(q),
# radius r_j). Each pair (point, shape) contributes one factor
#
#     O_ij(p_j(q)),   the shape's function (systems/shapes.py) for a shape
#                     inflated by r_j (obstacles) or deflated by r_j (the
#                     wall, only for spheres with inside_boundary),
#
# whose zero set is conservative for the whole ball (shapes.
# inflated_for_sphere), and
#
#     Psi(q) = lambda prod_(pairs) O_ij(p_j(q)),
#     grad_q Psi = sum_(pairs) Psi_{-ij} J_j(q)^T grad_x O_ij(p_j(q)),
#
# with J_j the translational Jacobian of point j. (26) is unchanged, and the
# avoidance argument with it (PAPER_NOTES, "The whole robot"): U < 1 along
# solutions keeps every factor positive. A world of spheres with no collision
# spheres is a SphereWorld (above), whose code and numbers are the paper's.


@dataclass(frozen=True)
class CollisionSphere:
    """A ball on a link that must stay clear of the obstacles.

    Attributes:
        frame: the name of the frame it is fixed in.
        offset: its centre in that frame, shape (3,) [m].
        radius: r_j >= 0 [m].
        inside_boundary: whether the wall applies to it (the end effector's
            workspace; the arm's base usually stands on it).
    """

    frame: str
    offset: np.ndarray
    radius: float
    inside_boundary: bool = False


class FactorPair(NamedTuple):
    """One factor of Psi: point `point` against shape `shape`.

    Attributes:
        point: 0 for the end effector, j + 1 for collision sphere j.
        shape: 0 for the wall, i + 1 for obstacle i.
        function: the shape whose function is the factor (inflated by the
            point's radius for an obstacle, deflated for the wall).
        wall: whether the factor is a wall's (positive inside).
        scale: a length of `function` (its radius, or its least semi-axis)
            that turns the factor into a level in metres near its surface.
        saturation: O_d, the value beyond which the factor is 1 when the
            world has an influence distance (inf without one).
    """

    point: int
    shape: int
    function: object
    wall: bool
    scale: float
    saturation: float = math.inf


@dataclass(frozen=True)
class JointLimit:
    """A joint's position range, kept by the factor

        L(q) = (q_i - lower)(upper - q_i) / h^2,    h = (upper - lower) / 2,

    which is 1 at mid-range, positive strictly inside the range and 0 on its
    ends: a joint-space obstacle of the paper's Sections 2 to 4, so U < 1
    keeps q_i strictly inside (PAPER_NOTES, "The whole robot").

    Attributes:
        index: i, the joint's position index in q.
        name: the joint's name.
        lower, upper: the limits, lower < upper [rad or m].
    """

    index: int
    name: str
    lower: float
    upper: float

    @property
    def half_range(self) -> float:
        """h = (upper - lower) / 2."""
        return 0.5 * (self.upper - self.lower)


def joint_limit_factors(q, limits) -> tuple[np.ndarray, np.ndarray]:
    """Each limit's factor L(q) and its gradient in q (float or AutoDiffXd).

    Returns:
        (values, gradients_q): shape (L,) and (L, n).
    """
    n = len(q)
    dtype = object if np.asarray(q).dtype == object else float
    values = np.empty(len(limits), dtype=dtype)
    gradients = np.zeros((len(limits), n), dtype=dtype)
    for m, limit in enumerate(limits):
        qi = q[limit.index]
        h2 = limit.half_range**2
        values[m] = (qi - limit.lower) * (limit.upper - qi) / h2
        gradients[m, limit.index] = (limit.upper + limit.lower - 2.0 * qi) / h2
    return values, gradients


def joint_limit_margins(q, limits) -> np.ndarray:
    """min(q_i - lower, upper - q_i) of each limit, negative outside [rad or m]."""
    q = np.asarray(q, dtype=float)
    return np.array(
        [min(q[j.index] - j.lower, j.upper - q[j.index]) for j in limits], dtype=float
    )


@dataclass(frozen=True)
class ShapeWorld:
    """The workspace F among shapes, and the points of the robot kept in it.

    Attributes:
        boundary: the wall (systems.shapes.Sphere or Superellipsoid); F is
            inside it.
        obstacles: the obstacles, each a Sphere or Superellipsoid.
        spheres: the collision spheres on the links (CollisionSphere).
        influence: None (the factors are the shapes' functions O), or a
            distance d [m] beyond which a shape does not enter Psi: each
            factor is then h(O) = 1 - (1 - O / O_d)^3 for O < O_d and 1
            above, with O_d the value O takes at distance d from a sphere of
            the factor's size (saturated_factor).
        joint_limits: JointLimit of each joint kept inside its range, whose
            factors follow the pairs' in Psi (never saturated).
    """

    boundary: object
    obstacles: tuple
    spheres: tuple = ()
    influence: float | None = None
    joint_limits: tuple = ()

    @property
    def boundary_center(self) -> np.ndarray:
        """The wall's centre, shape (d,)."""
        return self.boundary.center

    @property
    def dimension(self) -> int:
        """d, the number of task coordinates."""
        return int(self.boundary.center.size)

    @property
    def num_points(self) -> int:
        """The end effector and the collision spheres."""
        return 1 + len(self.spheres)

    @cached_property
    def shapes(self) -> tuple:
        """The wall first, then the obstacles."""
        return (self.boundary, *self.obstacles)

    @cached_property
    def pairs(self) -> tuple:
        """Every factor of Psi, as FactorPair: the end effector against the
        wall and each obstacle, then each sphere against the wall (where it
        applies) and each obstacle."""
        from systems.shapes import inflated_for_sphere

        pairs = []
        radii = [0.0] + [float(s.radius) for s in self.spheres]
        inside = [True] + [bool(s.inside_boundary) for s in self.spheres]
        for point, (radius, walled) in enumerate(zip(radii, inside, strict=True)):
            for index, shape in enumerate(self.shapes):
                wall = index == 0
                if wall and not walled:
                    continue
                function = inflated_for_sphere(shape, radius, wall=wall)
                scale = _shape_scale(function)
                pairs.append(
                    FactorPair(
                        point,
                        index,
                        function,
                        wall,
                        scale,
                        _saturation(scale, self.influence, wall),
                    )
                )
        return tuple(pairs)

    @cached_property
    def sphere_world(self) -> SphereWorld | None:
        """The same world as a SphereWorld when it is one (spheres only, no
        collision spheres), else None."""
        from systems.shapes import Sphere

        if (
            self.spheres
            or self.joint_limits
            or self.influence is not None
            or not all(isinstance(s, Sphere) for s in self.shapes)
        ):
            return None
        return SphereWorld.make(
            self.boundary.center,
            self.boundary.radius,
            [s.center for s in self.obstacles] or np.zeros((0, self.dimension)),
            [s.radius for s in self.obstacles],
        )


def _saturation(scale: float, influence: float | None, wall: bool) -> float:
    """O_d: the value of a sphere's function of radius `scale` at distance d =
    `influence` from its surface (outside an obstacle, inside a wall, where
    it is at most scale^2, its value at the centre)."""
    if influence is None:
        return math.inf
    d = float(influence)
    if wall:
        return scale * scale if d >= scale else 2.0 * scale * d - d * d
    return 2.0 * scale * d + d * d


def saturated_factor(value, gradient, saturation: float):
    """(h(O), h'(O) grad O) with h(O) = 1 - (1 - O / O_d)^3 below O_d, 1 above.

    h is C^2 (h' and h'' vanish at O_d), h(0) = 0 and h'(0) = 3 / O_d > 0, so
    the factor keeps the sign and the zero set of O: the avoidance argument
    is unchanged. A shape farther than the influence distance from a point
    then contributes exactly 1 to Psi, and Psi's range over F no longer
    shrinks with every factor added.
    """
    if not value < saturation:
        return 0.0 * value + 1.0, 0.0 * gradient
    u = 1.0 - value / saturation
    return 1.0 - u * u * u, gradient * (3.0 * u * u / saturation)


def _shape_scale(shape) -> float:
    radius = getattr(shape, "radius", None)
    return float(radius) if radius is not None else float(shape.a_min)


def factor_values(points, world: ShapeWorld):
    """Every factor O_ij(p_j) of Psi and its gradient in task space.

    Args:
        points: the points' positions, shape (world.num_points, d), float or
            AutoDiffXd.
        world: the ShapeWorld.

    Returns:
        (values, gradients): shape (K,) and (K, d), in the order of
        world.pairs.
    """
    from systems.shapes import shape_function

    values, gradients = [], []
    for pair in world.pairs:
        value, gradient = shape_function(
            pair.function, points[pair.point], wall=pair.wall
        )
        if world.influence is not None:
            value, gradient = saturated_factor(value, gradient, pair.saturation)
        values.append(value)
        gradients.append(gradient)
    dtype = object if points.dtype == object else float
    return np.array(values, dtype=dtype), np.array(gradients, dtype=dtype).reshape(
        len(values), world.dimension
    )


def factor_levels(points: np.ndarray, world: ShapeWorld) -> np.ndarray:
    """Each factor as a level in metres: O_ij / (2 a_ij), with a_ij the
    radius (or least semi-axis) of the factor's shape (float), from the
    shape's function O (never saturated).

    It has the factor's sign and zero set, and near a sphere's surface it is
    the distance to it to first order: the free-space monitor's witness.
    """
    from systems.shapes import shape_function

    values = np.array(
        [
            shape_function(pair.function, points[pair.point], wall=pair.wall)[0]
            for pair in world.pairs
        ]
    )
    scales = np.array([pair.scale for pair in world.pairs])
    return values / (2.0 * scales)


def shape_navigation_value_and_gradients(
    qbar,
    points,
    jacobians,
    world: ShapeWorld,
    *,
    kappa: int,
    lam: float,
    k: float,
    q=None,
):
    """W = k U of (26) with Psi over every (point, shape) pair, and its gradients.

    Args:
        qbar: q - phi(r), shape (n,).
        points: the points p_j(q) at q = qbar + phi (the end effector first),
            shape (world.num_points, d).
        jacobians: their translational Jacobians dp_j/dq, shape
            (world.num_points, d, n).
        world, kappa, lam, k: as navigation_value_and_gradients.
        q: the joint positions, needed when the world has joint limits.

    Returns:
        (W, dW_dqbar, dW_dphi), each gradient of shape (n,).

    The gradient is evaluated as

        dU/dqbar = A^(-1/kappa - 1) (2 qbar Psi - (s / kappa) grad Psi)

    through Psi / A and grad Psi / A = sum Psi_{-ij} / A ..., each the
    exponential of a difference of logarithms: no 1 - U is formed, so the
    plateau where 1 - U is 1e-10 (many factors, a small lambda) keeps its
    digits.
    """
    values, gradients = factor_values(points, world)
    # grad_q O_ij = J_j^T grad_x O_ij, one row per pair
    point_index = [pair.point for pair in world.pairs]
    gradients_q = np.array(
        [gradients[m].dot(jacobians[j]) for m, j in enumerate(point_index)],
        dtype=gradients.dtype,
    ).reshape(len(point_index), qbar.size)
    if world.joint_limits:
        if q is None:
            raise ValueError("a world with joint limits needs q")
        limit_values, limit_gradients = joint_limit_factors(q, world.joint_limits)
        values = np.concatenate([values, limit_values])
        gradients_q = np.concatenate([gradients_q, limit_gradients])
    return product_potential(qbar, values, gradients_q, kappa=kappa, lam=lam, k=k)


def product_potential(
    qbar,
    values,
    gradients_q,
    *,
    kappa: int,
    lam: float,
    k: float,
    outside: str = "a point of the robot is outside F",
):
    """k U of (26) for Psi = lambda prod_m values_m, with grad_q values_m the
    rows of gradients_q (float or AutoDiffXd), in the log domain; `outside`
    names what left F in the error where s^kappa + Psi <= 0.

    Returns:
        (W, dW_dqbar, dW_dphi).

    Raises:
        ValueError: s^kappa + Psi <= 0 (a point outside F), or the target
            (qbar = 0) is outside F.
    """
    signs = np.where(values < 0.0, -1.0, 1.0)
    magnitudes = values * signs
    with np.errstate(divide="ignore"):
        log_magnitudes = np.log(magnitudes)
    # log |Psi_{-m}| from a prefix and a suffix sum, so that a vanishing
    # factor affects only its own term
    log_lam = np.log(lam)
    prefix = np.concatenate([[0.0], np.cumsum(log_magnitudes)[:-1]])
    suffix = np.concatenate([np.cumsum(log_magnitudes[::-1])[::-1][1:], [0.0]])
    log_psi_without = log_lam + prefix + suffix
    log_psi = log_psi_without[0] + log_magnitudes[0]
    psi_sign = np.prod(signs)
    s = qbar.dot(qbar)
    if s > 0.0:
        log_s_kappa = kappa * np.log(s)
        if psi_sign > 0.0:
            log_a = _log_sum_exp2(log_s_kappa, log_psi)
        elif log_s_kappa > log_psi:
            log_a = _log_diff_exp2(log_s_kappa, log_psi)
        else:
            raise ValueError(
                f"the navigation function is undefined here: {outside} and "
                "s^kappa + Psi <= 0"
            )
    else:
        if not psi_sign > 0.0:
            raise ValueError("the target of the navigation function is outside F")
        log_a = log_psi
    inv_root = np.exp(-log_a / kappa)  # A^(-1/kappa)
    u = s * inv_root
    psi_over_a = psi_sign * np.exp(log_psi - log_a)
    weights = psi_sign * signs * np.exp(log_psi_without - log_a)  # Psi_{-m} / A
    grad_psi_over_a = weights.dot(gradients_q)  # grad_q Psi / A, shape (n,)
    dphi_term = -(u / kappa) * grad_psi_over_a
    dqbar = 2.0 * inv_root * psi_over_a * qbar + dphi_term
    return k * u, k * dqbar, k * dphi_term


def shape_clearances(p, world: ShapeWorld) -> np.ndarray:
    """Euclidean distance of the point(s) p to each shape's surface, negative
    inside an obstacle or outside the wall, as clearances() for a SphereWorld.

    Args:
        p: point(s), shape (d,) or (m, d).

    Returns:
        Shape (l,) or (m, l): the wall first, then each obstacle.
    """
    from systems.shapes import signed_distance

    p = np.asarray(p, dtype=float)
    points = p.reshape(-1, world.dimension)
    columns = [-np.asarray(signed_distance(world.boundary, points), dtype=float)]
    columns += [
        np.asarray(signed_distance(shape, points), dtype=float)
        for shape in world.obstacles
    ]
    result = np.stack([c.reshape(-1) for c in columns], axis=1)
    return result[0] if p.ndim == 1 else result


def sphere_clearances(points: np.ndarray, world: ShapeWorld) -> list[dict]:
    """Each collision sphere's least clearance over a run.

    Args:
        points: the robot's points at each sample, shape (m, num_points, d),
            the end effector first.

    Returns:
        One dict per collision sphere, in order: {"boundary": the least rho_0
        - r_j - ||p_j - c_0|| (Euclidean, to the wall's surface) where the
        wall applies, else None; "obstacles": the least distance from p_j to
        each obstacle's surface minus r_j, in workspace order} [m]; with the
        sample index of each least value ("boundary_index",
        "obstacle_indices").
    """
    from systems.shapes import least_signed_distance, signed_distance

    result = []
    for j, sphere in enumerate(world.spheres):
        p = points[:, j + 1]
        boundary = boundary_index = None
        if sphere.inside_boundary:
            wall = -np.asarray(signed_distance(world.boundary, p)) - sphere.radius
            boundary_index = int(wall.argmin())
            boundary = float(wall[boundary_index])
        # the least distance to each obstacle, evaluated exactly only where
        # it can be the least (shapes.least_signed_distance)
        least = [
            least_signed_distance(shape, p, sphere.radius) for shape in world.obstacles
        ]
        result.append(
            {
                "boundary": boundary,
                "obstacles": [value for value, _ in least],
                "boundary_index": boundary_index,
                "obstacle_indices": [index for _, index in least],
            }
        )
    return result
