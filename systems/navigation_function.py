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
For float arrays in the interior of F, navigation_value_and_gradients takes a
shorter path with the same formulas (the tests check that both agree to
1e-12): the controller evaluates it at every integrator stage.
"""

import math
from dataclasses import dataclass
from functools import cached_property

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
    if qbar.dtype == p_WE.dtype == J_WE.dtype == np.float64:
        result = _interior_value_and_gradients(qbar, p_WE, J_WE, world, kappa, lam, k)
        if result is not None:
            return result
    return _value_and_gradients(qbar, p_WE, J_WE, world, kappa, lam, k)


def _interior_value_and_gradients(qbar, p_WE, J_WE, world, kappa, lam, k):
    """The float path of navigation_value_and_gradients, or None.

    It applies where every O_i > 0 (the interior of F) and qbar != 0, which
    is where the controller spends its time. There log |Psi_{-i}| = log Psi -
    log O_i needs no prefix and suffix sums, no sign bookkeeping, and the
    scalars are Python floats; the formulas are those of the general path.
    """
    offsets = p_WE - world.centers
    values = world.signs * ((offsets * offsets).sum(axis=1) - world._squared_radii)
    s = float(qbar.dot(qbar))
    # min() and sum() of a short list cost less than numpy's reductions.
    lowest = min(values.tolist())
    if not (lowest > 0.0 and s > 0.0):
        return None
    # Inside F every ||p - p_i|| < 3 rho_1, so rho_i^2 + ||p - p_i||^2 <
    # 10 rho_1^2: far from every circle the exact test can be skipped.
    if lowest < 10.0 * _NEAR_BOUNDARY * world.boundary_radius**2:
        values = _refine_near_boundary(values, p_WE, offsets, world)
        if not min(values.tolist()) > 0.0:
            return None
    log_values = np.log(values)
    log_psi = math.log(lam) + sum(log_values.tolist())
    log_a = _log_sum_exp2(kappa * math.log(s), log_psi)
    inv_root = math.exp(-log_a / kappa)  # A^(-1/kappa)
    u = s * inv_root
    weights = np.exp((log_psi - log_a) - log_values)  # Psi_{-i} / A
    grad_psi_over_a = (weights * world._twice_signs).dot(offsets)  # grad_x Psi / A
    dW_dphi = (-k * u / kappa) * grad_psi_over_a.dot(J_WE)
    psi_over_a = math.exp(log_psi - log_a)
    return k * u, (2.0 * k * inv_root * psi_over_a) * qbar + dW_dphi, dW_dphi


def _value_and_gradients(qbar, p_WE, J_WE, world, kappa, lam, k):
    """navigation_value_and_gradients for float or AutoDiffXd, anywhere."""
    values, gradients = obstacle_functions(p_WE, world)
    signs = np.where(values < 0.0, -1.0, 1.0)
    magnitudes = values * signs
    with np.errstate(divide="ignore"):
        log_magnitudes = np.log(magnitudes)
    # log |Psi_{-i}| = log lambda + sum_{j != i} log |O_j|, from a prefix and a
    # suffix sum so that a vanishing O_i only affects its own term.
    log_lam = np.log(lam)
    prefix = np.concatenate([[0.0], np.cumsum(log_magnitudes)[:-1]])
    suffix = np.concatenate([np.cumsum(log_magnitudes[::-1])[::-1][1:], [0.0]])
    log_psi_without = log_lam + prefix + suffix
    log_psi = log_psi_without[0] + log_magnitudes[0]
    psi_sign = np.prod(signs)

    s = qbar @ qbar
    if s > 0.0:
        log_s_kappa = kappa * np.log(s)
        if psi_sign > 0.0:
            log_a = _log_sum_exp2(log_s_kappa, log_psi)
        elif log_s_kappa > log_psi:
            log_a = _log_diff_exp2(log_s_kappa, log_psi)
        else:
            raise ValueError(
                "the navigation function is undefined here: the end effector is "
                "outside F and s^kappa + Psi <= 0"
            )
    else:
        # d(s^kappa)/dqbar = 0 at qbar = 0, so dropping s^kappa keeps first
        # derivatives exact there (AutoDiffXd linearisation at the target).
        if not psi_sign > 0.0:
            raise ValueError("the target of the navigation function is outside F")
        log_a = log_psi

    inv_root = np.exp(-log_a / kappa)  # A^(-1/kappa)
    u = s * inv_root
    psi_over_a = psi_sign * np.exp(log_psi - log_a)
    weights = psi_sign * signs * np.exp(log_psi_without - log_a)  # Psi_{-i}/A
    grad_psi_over_a = weights @ gradients  # grad_x Psi / A, shape (d,)
    dphi_term = -(u / kappa) * (J_WE.T @ grad_psi_over_a)
    dqbar = 2.0 * inv_root * psi_over_a * qbar + dphi_term
    return k * u, k * dqbar, k * dphi_term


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
