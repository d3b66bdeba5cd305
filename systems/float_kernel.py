"""The controller's float arithmetic in one compiled kernel (numba).

At every integrator stage the controller evaluates the navigation function
(26), the path-parameter law (33), the g-dynamics (28) and the time
derivative of (33) on vectors of two or three elements. In numpy each of
the few dozen operations costs about 0.4 us of fixed overhead, whatever
the size; compiled, the whole of it costs about 1 us. The formulas are
those of systems/navigation_function.py and
systems/path_tracking_controller.py, where they are derived; here they are
written out on float arrays, and the tests check both against each other.

numba is a dependency: every float evaluation takes these functions, and
the generic code of those modules (which serves AutoDiffXd, and where a
function here declines) is the reference the tests hold them against. A
function's plain Python stays reachable as ``function.py_func``. numba's
on-disk cache (``cache=True``) compiles them once per installation: about
2 s the first time, about 0.2 s to load in every later process.

numba keys a function's cache on its own source file only, so a kernel
that calls a function of another kernel module would keep the old version
of that function after the other module changed. One digest of all the
kernel modules' sources is therefore kept beside the caches
(drop_stale_caches), and the caches of every kernel module are removed
when it no longer matches, before any function is loaded.
"""

import hashlib
import math
import os
from pathlib import Path

import numba
import numpy as np

LAW_CODES = {"proposed": 0, "naive": 1, "quadratic": 2}
"""The controller's law names as the integers the kernel takes."""


def compiled(function):
    """numba.njit(cache=True): compiled at its first call, cached on disk."""
    return numba.njit(cache=True)(function)


@compiled
def _dot(a, b):
    total = 0.0
    for i in range(a.size):
        total += a[i] * b[i]
    return total


KERNEL_MODULES = (
    "float_kernel",
    "shapes",
    "reference_path",
    "chain_model",
    "stage_kernel",
)
"""The modules of systems/ whose functions are compiled() and call each
other's."""

CACHE_DIGEST_FILE = "navtrack_kernels.digest"
"""The kernel sources' digest, in numba's cache folder of systems/."""


def kernel_digest() -> str:
    """A digest of every kernel module's source (KERNEL_MODULES)."""
    folder = Path(__file__).parent
    digest = hashlib.sha256()
    for name in KERNEL_MODULES:
        digest.update((folder / f"{name}.py").read_bytes())
    return digest.hexdigest()


def drop_stale_caches(cache_folder: Path) -> bool:
    """Removes the kernel modules' numba caches from `cache_folder` unless
    they were compiled from today's sources (their digest is the stored one),
    then stores today's digest. Called once, at import, before any compiled
    function is loaded; a folder that cannot be written is left as it is
    (numba then compiles in memory).

    Returns:
        Whether caches were removed.
    """
    cache_folder = Path(cache_folder)
    digest = kernel_digest()
    stamp = cache_folder / CACHE_DIGEST_FILE
    try:
        if stamp.read_text() == digest:
            return False
    except (OSError, ValueError):  # missing, unreadable or not text
        pass
    try:
        cache_folder.mkdir(parents=True, exist_ok=True)
        removed = False
        for name in KERNEL_MODULES:
            for path in cache_folder.glob(f"{name}.*.nb[ic]"):
                path.unlink(missing_ok=True)
                removed = True
        temporary = stamp.with_name(f"{stamp.name}.{os.getpid()}")
        temporary.write_text(digest)
        os.replace(temporary, stamp)
    except OSError:
        return False
    return removed


if hasattr(_dot, "stats"):  # not under NUMBA_DISABLE_JIT (plain functions)
    drop_stale_caches(_dot.stats.cache_path)


@compiled
def _matvec(A, x):
    """A x (numba's np.dot on arrays would need SciPy's BLAS)."""
    rows, columns = A.shape
    y = np.zeros(rows)
    for i in range(rows):
        for j in range(columns):
            y[i] += A[i, j] * x[j]
    return y


@compiled
def navigation_interior(qbar, p, J, centers, signs, squared_radii, kappa, lam, k, near):
    """W = k U of (26) and its gradients in the interior of F (qbar != 0).

    The formulas of navigation_function._interior_value_and_gradients.

    Args:
        qbar: q - phi(r), shape (n,).
        p, J: f(q), shape (d,), and df/dq, shape (d, n).
        centers, signs, squared_radii: the sphere world's p_i, the signs of
            (14)-(15) and rho_i^2, wall first.
        kappa, lam, k: the navigation function's parameters.
        near: below this smallest O_i the float rounding of O_i needs the
            exact evaluation of navigation_function; the kernel declines.

    Returns:
        (ok, W, dW_dqbar, dW_dphi); ok is False outside the interior, at
        qbar = 0 and near a circle, where the general code must serve.
    """
    count, d = centers.shape
    n = qbar.size
    dW_dqbar = np.zeros(n)
    dW_dphi = np.zeros(n)
    s = 0.0
    for j in range(n):
        s += qbar[j] * qbar[j]
    values = np.empty(count)
    log_psi = math.log(lam)
    for i in range(count):
        squared_distance = 0.0
        for j in range(d):
            offset = p[j] - centers[i, j]
            squared_distance += offset * offset
        values[i] = signs[i] * (squared_distance - squared_radii[i])
        if not values[i] > near:
            return False, 0.0, dW_dqbar, dW_dphi
        log_psi += math.log(values[i])
    if not s > 0.0:
        return False, 0.0, dW_dqbar, dW_dphi
    # log A = log(s^kappa + Psi) without overflow
    log_s_kappa = kappa * math.log(s)
    if log_s_kappa > log_psi:
        log_a = log_s_kappa + math.log(1.0 + math.exp(log_psi - log_s_kappa))
    else:
        log_a = log_psi + math.log(1.0 + math.exp(log_s_kappa - log_psi))
    inv_root = math.exp(-log_a / kappa)  # A^(-1/kappa)
    u = s * inv_root
    # grad_x Psi / A = sum_i (Psi_{-i} / A) 2 sign_i (p - p_i)
    grad = np.zeros(d)
    for i in range(count):
        weight = 2.0 * signs[i] * math.exp(log_psi - log_a - math.log(values[i]))
        for j in range(d):
            grad[j] += weight * (p[j] - centers[i, j])
    scale = -k * u / kappa
    qbar_scale = 2.0 * k * inv_root * math.exp(log_psi - log_a)
    for j in range(n):
        projection = 0.0
        for i in range(d):
            projection += grad[i] * J[i, j]
        dW_dphi[j] = scale * projection
        dW_dqbar[j] = qbar_scale * qbar[j] + dW_dphi[j]
    return True, k * u, dW_dqbar, dW_dphi


@compiled
def rate_and_acceleration(
    t,
    q,
    v,
    g,
    phi,
    dphi,
    ddphi,
    path_v,
    path_dv,
    p,
    J,
    centers,
    signs,
    squared_radii,
    near,
    law,
    kappa,
    lam,
    k,
    gamma1,
    gamma2,
    gamma3,
    gamma4,
    D2,
):
    """Everything the controller needs at one context but the plant terms.

    The potential (26) (or k ||qbar||^2 for the quadratic law), rdot of
    (33) (or v(r)), gdot of (28), rddot (path_tracking_controller.
    path_acceleration) and phi_ddot = phi'' rdot^2 + phi' rddot, with the
    same Corollary 1 scaling (W = kU, k - g, beta on [0, gamma4]).

    Args:
        t, q, v, g: time, joint positions and velocities, the state g.
        phi, dphi, ddphi, path_v, path_dv: the path at the state r.
        p, J: f(q) and df/dq (unused by the quadratic law).
        centers, signs, squared_radii, near: see navigation_interior.
        law: LAW_CODES of the law.
        kappa, lam, k, gamma1..gamma4, D2: ControllerParameters.

    Returns:
        (ok, W, rdot, gdot, rddot, qbar, dW_dqbar, dW_dphi, qbar_dot,
        phi_dot, phi_ddot); ok is False where navigation_interior declines.
    """
    n = q.size
    qbar = q - phi
    if law == 2:
        W = k * _dot(qbar, qbar)
        dW_dqbar = 2.0 * k * qbar
        dW_dphi = np.zeros(n)
    else:
        ok, W, dW_dqbar, dW_dphi = navigation_interior(
            qbar, p, J, centers, signs, squared_radii, kappa, lam, k, near
        )
        if not ok:
            zero = np.zeros(n)
            return False, 0.0, 0.0, 0.0, 0.0, qbar, zero, zero, zero, zero, zero
    return _law_terms(
        t,
        v,
        g,
        qbar,
        W,
        dW_dqbar,
        dW_dphi,
        dphi,
        ddphi,
        path_v,
        path_dv,
        law,
        k,
        gamma1,
        gamma2,
        gamma3,
        gamma4,
        D2,
    )


@compiled
def _law_terms(
    t,
    v,
    g,
    qbar,
    W,
    dW_dqbar,
    dW_dphi,
    dphi,
    ddphi,
    path_v,
    path_dv,
    law,
    k,
    gamma1,
    gamma2,
    gamma3,
    gamma4,
    D2,
):
    """rdot (33), gdot (28), rddot and phi_ddot from the potential's value
    and gradients (see rate_and_acceleration)."""
    # (33): rdot = v(r) b e h, b = beta(W), e = 1 - exp(-gamma1 t),
    # h = (k - g) / ((k - g) + gamma2 W^gamma3)
    b = db = e = de = h = w_pow = w_pow_slope = den = 0.0
    remaining = k - g
    if law == 0:
        if W < gamma4:
            b = (W - gamma4) ** 2 / gamma4**2
            db = 2.0 * (W - gamma4) / gamma4**2
        decay = math.exp(-gamma1 * t)
        e = 1.0 - decay
        de = gamma1 * decay
        if W > 0.0:
            w_pow = W**gamma3
            w_pow_slope = gamma3 * W ** (gamma3 - 1.0)
        den = remaining + gamma2 * w_pow
        if den > 0.0:
            h = remaining / den
        rdot = path_v * b * e * h
    else:
        rdot = path_v
    phi_dot = dphi * rdot
    qbar_dot = v - phi_dot
    dW_dphi_along = _dot(dW_dphi, dphi)
    gdot = -_dot(qbar_dot, _matvec(D2, qbar_dot)) + dW_dphi_along * rdot  # (28)
    if law == 0:
        W_dot = _dot(dW_dqbar, qbar_dot) + dW_dphi_along * rdot
        h_dot = 0.0
        if den > 0.0:
            h_dot = (
                -gdot * gamma2 * w_pow - remaining * gamma2 * w_pow_slope * W_dot
            ) / den**2
        rddot = (
            path_dv * rdot * b * e * h
            + path_v * db * W_dot * e * h
            + path_v * b * de * h
            + path_v * b * e * h_dot
        )
    else:
        rddot = path_dv * rdot
    phi_ddot = ddphi * rdot**2 + dphi * rddot
    return (
        True,
        W,
        rdot,
        gdot,
        rddot,
        qbar,
        dW_dqbar,
        dW_dphi,
        qbar_dot,
        phi_dot,
        phi_ddot,
    )


@compiled
def pair_factor(x, kind, center, rotation, inverse_axes, exponent, size2, sign):
    """One factor O of Psi and grad_x O at the point x (shapes.shape_function).

    kind 0, a sphere: O = sign (||x - c||^2 - rho^2), size2 = rho^2.
    kind 1, a superellipsoid: with y = R^T (x - c), z = y / a, t = max |z_j|
    and sigma = sum (z_j / t)^p (in [1, d], so nothing over- or underflows),
    n^2 = t^2 sigma^(2/p), O = sign a_min^2 (n^2 - 1) with size2 = a_min^2, and
    dO/dy_j = sign a_min^2 2 t sigma^(2/p - 1) (z_j / t)^(p - 1) / a_j,
    grad_x O = R dO/dy (0 at the centre, the limit of the formula).
    """
    d = x.size
    gradient = np.zeros(d)
    if kind == 0:
        squared_distance = 0.0
        for j in range(d):
            offset = x[j] - center[j]
            squared_distance += offset * offset
            gradient[j] = 2.0 * sign * offset
        return sign * (squared_distance - size2), gradient
    y = np.zeros(d)
    for j in range(d):
        for i in range(d):
            y[j] += rotation[i, j] * (x[i] - center[i])
    t = 0.0
    for j in range(d):
        t = max(t, abs(y[j] * inverse_axes[j]))
    if t == 0.0:
        return -sign * size2, gradient
    sigma = 0.0
    for j in range(d):
        sigma += (y[j] * inverse_axes[j] / t) ** exponent
    n2 = t * t * sigma ** (2.0 / exponent)
    scale = sign * size2 * 2.0 * t * sigma ** (2.0 / exponent - 1.0)
    dy = np.zeros(d)
    for j in range(d):
        dy[j] = scale * (y[j] * inverse_axes[j] / t) ** (exponent - 1) * inverse_axes[j]
    for i in range(d):
        for j in range(d):
            gradient[i] += rotation[i, j] * dy[j]
    return sign * size2 * (n2 - 1.0), gradient


@compiled
def _shape_coordinate(x, center, rotation, j):
    """y_j = (R^T (x - c))_j, recomputed rather than stored (d <= 3)."""
    total = 0.0
    for i in range(x.size):
        total += rotation[i, j] * (x[i] - center[i])
    return total


@compiled
def _factor_into(x, kind, center, rotation, inverse_axes, exponent, size2, sign, out):
    """pair_factor's value, with grad_x O written into `out` (no allocation:
    the pair kernel calls it for every factor at every stage)."""
    d = x.size
    if kind == 0:
        squared_distance = 0.0
        for j in range(d):
            offset = x[j] - center[j]
            squared_distance += offset * offset
            out[j] = 2.0 * sign * offset
        return sign * (squared_distance - size2)
    t = 0.0
    for j in range(d):
        t = max(t, abs(_shape_coordinate(x, center, rotation, j) * inverse_axes[j]))
    for i in range(d):
        out[i] = 0.0
    if t == 0.0:
        return -sign * size2
    sigma = 0.0
    for j in range(d):
        sigma += (_shape_coordinate(x, center, rotation, j) * inverse_axes[j] / t) ** (
            exponent
        )
    n2 = t * t * sigma ** (2.0 / exponent)
    scale = sign * size2 * 2.0 * t * sigma ** (2.0 / exponent - 1.0)
    for j in range(d):
        z = _shape_coordinate(x, center, rotation, j) * inverse_axes[j] / t
        dy = scale * z ** (exponent - 1) * inverse_axes[j]
        for i in range(d):
            out[i] += rotation[i, j] * dy
    return sign * size2 * (n2 - 1.0)


@compiled
def _pair_factor_into(points, c, m, shapes, out):
    """_factor_into for pair m at point c of points; `shapes`: the pairs'
    (kinds, centers, rotations, inverse_axes, exponents, sizes2, signs)."""
    kinds, centers, rotations, inverse_axes, exponents, sizes2, signs = shapes
    return _factor_into(
        points[c],
        kinds[m],
        centers[m],
        rotations[m],
        inverse_axes[m],
        exponents[m],
        sizes2[m],
        signs[m],
        out,
    )


@compiled
def _superellipsoid_lower_bound(points, c, centers, rotations, inverse_axes, sizes2, m):
    """A lower bound of an obstacle superellipsoid's factor O (pair m, sign
    > 0) at point c without its powers: sigma >= 1 gives n^2 >= t^2
    (pair_factor's notation), so O >= a_min^2 (t^2 - 1)."""
    d = points.shape[1]
    t = 0.0
    for j in range(d):
        y = 0.0
        for i in range(d):
            y += rotations[m, i, j] * (points[c, i] - centers[m, i])
        t = max(t, abs(y * inverse_axes[m, j]))
    return sizes2[m] * (t * t - 1.0)


@compiled
def pairs_interior(
    qbar,
    points,
    jacobians,
    pair_point,
    kinds,
    centers,
    rotations,
    inverse_axes,
    exponents,
    sizes2,
    signs,
    saturations,
    q,
    limit_index,
    limit_lower,
    limit_upper,
    kappa,
    lam,
    k,
):
    """W = k U of (26) with Psi over (point, shape) pairs and joint limits,
    and its gradients, where every factor is positive and qbar != 0
    (navigation_function.shape_navigation_value_and_gradients; the same
    formulas).

    Returns:
        (ok, W, dW_dqbar, dW_dphi); ok is False where a factor is <= 0 or
        qbar = 0, where the general code must serve.
    """
    count = pair_point.size
    n = qbar.size
    d = points.shape[1]
    dW_dqbar = np.zeros(n)
    dW_dphi = np.zeros(n)
    s = _dot(qbar, qbar)
    if not s > 0.0:
        return False, 0.0, dW_dqbar, dW_dphi
    values = np.empty(count)
    gradients = np.empty((count, d))
    active = np.zeros(count, dtype=np.bool_)  # unsaturated: a gradient
    log_psi = math.log(lam)
    # The arrays are indexed in place: a call taking them, once per pair,
    # would cost more than the pair's arithmetic.
    for m in range(count):
        c = pair_point[m]
        if kinds[m] == 0:  # a sphere, as _factor_into
            squared_distance = 0.0
            for j in range(d):
                offset = points[c, j] - centers[m, j]
                squared_distance += offset * offset
                gradients[m, j] = 2.0 * signs[m] * offset
            value = signs[m] * (squared_distance - sizes2[m])
        elif (
            signs[m] > 0.0
            and saturations[m] > 0.0
            and _superellipsoid_lower_bound(
                points, c, centers, rotations, inverse_axes, sizes2, m
            )
            >= saturations[m]
        ):
            values[m] = 1.0  # saturated: log 1 = 0 adds nothing to log Psi
            continue
        else:
            value = _pair_factor_into(
                points,
                c,
                m,
                (kinds, centers, rotations, inverse_axes, exponents, sizes2, signs),
                gradients[m],
            )
        if not value > 0.0:
            return False, 0.0, dW_dqbar, dW_dphi
        if saturations[m] < math.inf:  # navigation_function.saturated_factor
            if not value < saturations[m]:
                values[m] = 1.0  # saturated, no gradient
                continue
            u = 1.0 - value / saturations[m]
            value = 1.0 - u * u * u
            slope = 3.0 * u * u / saturations[m]
            for i in range(d):
                gradients[m, i] *= slope
        active[m] = True
        values[m] = value
        log_psi += math.log(value)
    limits = limit_index.size
    limit_values = np.empty(limits)
    for m in range(limits):  # navigation_function.joint_limit_factors
        qi = q[limit_index[m]]
        h = 0.5 * (limit_upper[m] - limit_lower[m])
        value = (qi - limit_lower[m]) * (limit_upper[m] - qi) / (h * h)
        if not value > 0.0:
            return False, 0.0, dW_dqbar, dW_dphi
        limit_values[m] = value
        log_psi += math.log(value)
    log_s_kappa = kappa * math.log(s)
    if log_s_kappa > log_psi:
        log_a = log_s_kappa + math.log(1.0 + math.exp(log_psi - log_s_kappa))
    else:
        log_a = log_psi + math.log(1.0 + math.exp(log_s_kappa - log_psi))
    inv_root = math.exp(-log_a / kappa)  # A^(-1/kappa)
    u = s * inv_root
    # grad_q Psi / A = sum_m (Psi_{-m} / A) J_(point m)^T grad_x O_m
    grad = np.zeros(n)
    for m in range(count):
        if not active[m]:
            continue
        weight = math.exp(log_psi - log_a - math.log(values[m]))
        c = pair_point[m]
        for j in range(n):
            projection = 0.0
            for i in range(d):
                projection += gradients[m, i] * jacobians[c, i, j]
            grad[j] += weight * projection
    for m in range(limits):
        weight = math.exp(log_psi - log_a - math.log(limit_values[m]))
        i = limit_index[m]
        h = 0.5 * (limit_upper[m] - limit_lower[m])
        grad[i] += weight * (limit_upper[m] + limit_lower[m] - 2.0 * q[i]) / (h * h)
    scale = -k * u / kappa
    qbar_scale = 2.0 * k * inv_root * math.exp(log_psi - log_a)
    for j in range(n):
        dW_dphi[j] = scale * grad[j]
        dW_dqbar[j] = qbar_scale * qbar[j] + dW_dphi[j]
    return True, k * u, dW_dqbar, dW_dphi


@compiled
def pairs_rate_and_acceleration(
    t,
    q,
    v,
    g,
    phi,
    dphi,
    ddphi,
    path_v,
    path_dv,
    points,
    jacobians,
    pair_point,
    kinds,
    centers,
    rotations,
    inverse_axes,
    exponents,
    sizes2,
    signs,
    saturations,
    limit_index,
    limit_lower,
    limit_upper,
    law,
    kappa,
    lam,
    k,
    gamma1,
    gamma2,
    gamma3,
    gamma4,
    D2,
):
    """rate_and_acceleration for a ShapeWorld: the potential from
    pairs_interior (the proposed and naive laws; the quadratic law has no
    factors and uses rate_and_acceleration)."""
    qbar = q - phi
    ok, W, dW_dqbar, dW_dphi = pairs_interior(
        qbar,
        points,
        jacobians,
        pair_point,
        kinds,
        centers,
        rotations,
        inverse_axes,
        exponents,
        sizes2,
        signs,
        saturations,
        q,
        limit_index,
        limit_lower,
        limit_upper,
        kappa,
        lam,
        k,
    )
    if not ok:
        zero = np.zeros(q.size)
        return False, 0.0, 0.0, 0.0, 0.0, qbar, zero, zero, zero, zero, zero
    return _law_terms(
        t,
        v,
        g,
        qbar,
        W,
        dW_dqbar,
        dW_dphi,
        dphi,
        ddphi,
        path_v,
        path_dv,
        law,
        k,
        gamma1,
        gamma2,
        gamma3,
        gamma4,
        D2,
    )


@compiled
def least_pair_level(
    points,
    pair_point,
    kinds,
    centers,
    rotations,
    inverse_axes,
    exponents,
    sizes2,
    signs,
):
    """min over the pairs of navigation_function.factor_levels (O / (2 a),
    a the factor's radius or least semi-axis), and the pair's index: the
    free-space monitor's witness for a ShapeWorld."""
    least, index = math.inf, 0
    gradient = np.empty(points.shape[1])
    for m in range(pair_point.size):
        c = pair_point[m]
        scale = 2.0 * math.sqrt(sizes2[m])
        if kinds[m] == 0:  # a sphere, indexed in place (pairs_interior)
            squared_distance = 0.0
            for j in range(points.shape[1]):
                offset = points[c, j] - centers[m, j]
                squared_distance += offset * offset
            value = signs[m] * (squared_distance - sizes2[m])
        elif (
            signs[m] > 0.0
            and not _superellipsoid_lower_bound(
                points, c, centers, rotations, inverse_axes, sizes2, m
            )
            / scale
            < least
        ):
            continue  # its level is not below the least so far
        else:
            value = _pair_factor_into(
                points,
                c,
                m,
                (kinds, centers, rotations, inverse_axes, exponents, sizes2, signs),
                gradient,
            )
        level = value / scale
        if level < least:
            least, index = level, m
    return least, index


def pair_arrays(world) -> tuple:
    """A ShapeWorld's pairs as the arrays pairs_interior takes: (pair_point,
    kinds, centers, rotations, inverse_axes, exponents, sizes2, signs,
    saturations); least_pair_level takes all but the last. The joint limits'
    arrays are limit_arrays'."""
    pairs = world.pairs
    d = world.dimension
    count = len(pairs)
    pair_point = np.array([pair.point for pair in pairs], dtype=np.int64)
    kinds = np.zeros(count, dtype=np.int64)
    centers = np.zeros((count, d))
    rotations = np.zeros((count, d, d))
    inverse_axes = np.ones((count, d))
    exponents = np.full(count, 2, dtype=np.int64)
    sizes2 = np.zeros(count)
    signs = np.ones(count)
    for m, pair in enumerate(pairs):
        shape = pair.function
        centers[m] = shape.center
        signs[m] = -1.0 if pair.wall else 1.0
        radius = getattr(shape, "radius", None)
        if radius is not None:
            sizes2[m] = float(radius) ** 2
            rotations[m] = np.eye(d)
        else:
            kinds[m] = 1
            rotations[m] = shape.rotation
            inverse_axes[m] = 1.0 / np.asarray(shape.semi_axes, dtype=float)
            exponents[m] = int(shape.exponent)
            sizes2[m] = float(shape.a_min) ** 2
    saturations = np.array([pair.saturation for pair in pairs], dtype=float)
    return (
        pair_point,
        kinds,
        centers,
        rotations,
        inverse_axes,
        exponents,
        sizes2,
        signs,
        saturations,
    )


def limit_arrays(world) -> tuple:
    """A ShapeWorld's joint limits as the arrays pairs_interior takes after q:
    (limit_index, limit_lower, limit_upper)."""
    limits = world.joint_limits
    return (
        np.array([j.index for j in limits], dtype=np.int64),
        np.array([j.lower for j in limits], dtype=float),
        np.array([j.upper for j in limits], dtype=float),
    )


@compiled
def least_clearance(p, centers, signs, radii):
    """min_i of navigation_function.clearances(p): the wall's rho_1 - ||p -
    p_1||, each obstacle's ||p - p_i|| - rho_i [m]; and the index i."""
    count, d = centers.shape
    least, index = math.inf, 0
    for i in range(count):
        squared_distance = 0.0
        for j in range(d):
            offset = p[j] - centers[i, j]
            squared_distance += offset * offset
        clearance = signs[i] * (math.sqrt(squared_distance) - radii[i])
        if clearance < least:
            least, index = clearance, i
    return least, index


@compiled
def force(M, C_phi_dot, D, D1, phi_dot, phi_ddot, dW_dqbar, qbar_dot):
    """The input (19) without gravity and friction compensation:

    u = M phi_ddot + C phi_dot + D phi_dot - dW/dqbar - D1 qbar_dot
    """
    return (
        _matvec(M, phi_ddot)
        + C_phi_dot
        + _matvec(D, phi_dot)
        - dW_dqbar
        - _matvec(D1, qbar_dot)
    )
