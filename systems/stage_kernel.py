"""A controller stage in one compiled call: path, kinematics, law and force.

With the compiled chain model (the default, ``implementation.chain_model:
auto``, wherever it covers the model) every quantity of a stage is
compiled: the two-link circle's closed form (systems/reference_path.py),
the points' positions and Jacobians and M, the bias term and gravity
(systems/chain_model.py), the potential and the law
(systems/float_kernel.py). Called one by one from Python they cost a
dispatch each (about 0.1 us per argument), a boxed array per result (about
0.5 us) and the Python that joins them; joined here they cost one dispatch
and write into one array the caller allocates.

The functions below call the same compiled functions, on the same numbers
and in the same order, as the controller's step-by-step chain path, so the
two agree bit for bit (tests/test_stage_kernel.py). Where a function
declines (a path point out of reach, the kernel outside the interior of F,
at qbar = 0 or near a circle) it returns a non-zero code and the caller
takes the step-by-step path, which raises or serves with the general code.

The rate terms' array (see :func:`rate_layout`) holds, in order,
W, rdot, gdot, rddot, v(r), v'(r), then the blocks phi, phi', phi'', qbar,
dW/dqbar, dW/dphi, qbar_dot, phi_dot, phi_ddot of n = nq values each.
"""

import numpy as np

from systems.chain_model import barrier_dynamics_into, dynamics_into, points_into
from systems.float_kernel import (
    _pair_factor_into,
    _shape_coordinate,
    compiled,
    force,
    pairs_rate_and_acceleration,
    rate_and_acceleration,
)
from systems.reference_path import _two_link_circle_point, table_point

SCALARS = 6
"""W, rdot, gdot, rddot, v(r), v'(r): the rate terms' array's first entries."""

BLOCKS = 9
"""phi, phi', phi'', qbar, dW/dqbar, dW/dphi, qbar_dot, phi_dot, phi_ddot."""

OK, PATH_DECLINED, KERNEL_DECLINED, UNCHANGED, NOT_FINITE = 0, 1, 2, 3, 4
"""The stage functions' return codes: computed; declined (the path point out
of reach; the kernel outside the interior of F, at qbar = 0 or near a
circle); the inputs equal those of the last call (nothing written); an input
not finite (nothing written)."""

GIVEN_POINT, TWO_LINK_CIRCLE, TABLE = 0, 1, 2
"""path_kind: the caller evaluated the path (phi, dphi, ddphi, v, dv are
given), the two-link circle's closed form at r from path_constants, or a
tabulated path (reference_path.table_point) from path_constants."""


def rate_layout(n: int) -> int:
    """The length of the rate terms' array for n joints."""
    return SCALARS + BLOCKS * n


def memory_layout(n: int) -> int:
    """The length of a context's input memory for n joints: valid, t, g, r
    and the estimated state (q, v)."""
    return 4 + 2 * n


@compiled
def remember_inputs(t, x, state, memory):
    """UNCHANGED if (t, (g, r), x) equal the memory's (memory[0] = 1 when it
    holds any); NOT_FINITE, forgetting, if any is not finite; else OK, with
    the memory holding them. Equality as Python's floats' (-0 = 0, NaN never
    equal)."""
    m = x.size
    if (
        memory[0] == 1.0
        and memory[1] == t
        and memory[2] == state[0]
        and memory[3] == state[1]
    ):
        same = True
        for i in range(m):
            if memory[4 + i] != x[i]:
                same = False
                break
        if same:
            return UNCHANGED
    finite = np.isfinite(t) and np.isfinite(state[0]) and np.isfinite(state[1])
    for i in range(m):
        finite = finite and np.isfinite(x[i])
    if not finite:
        memory[0] = 0.0
        return NOT_FINITE
    memory[0], memory[1], memory[2], memory[3] = 1.0, t, state[0], state[1]
    for i in range(m):
        memory[4 + i] = x[i]
    return OK


@compiled
def points_at(q, kept_q, P, Jp, topology, geometry, point_bodies, point_offsets):
    """The chain's points and Jacobians at q into P and Jp, unless kept_q
    (valid flag, then q) says they hold them already. Returns whether it
    computed them (a kinematics update)."""
    n = q.size
    if kept_q[0] == 1.0:
        same = True
        for i in range(n):
            if kept_q[1 + i] != q[i]:
                same = False
                break
        if same:
            return False
    points_into(q, topology, geometry, point_bodies, point_offsets, P, Jp)
    kept_q[0] = 1.0
    for i in range(n):
        kept_q[1 + i] = q[i]
    return True


@compiled
def _kept(q, kept_q, reads_points):
    """Whether P and Jp hold the points at q already (see points_at)."""
    if not reads_points or kept_q[0] != 1.0:
        return False
    for i in range(q.size):
        if kept_q[1 + i] != q[i]:
            return False
    return True


@compiled
def _finish(code, q, v, state, out, u, xdot, path_parameter, reference, friction):
    """After a rate stage: the time derivatives (gdot, rdot), the outputs
    (r, rdot) and (phi, phi_dot), and the friction the law compensates
    (friction = (c, v_s, compensates): u += c tanh(v / v_s), as
    coulomb_friction.coulomb_friction_force with the opposite sign)."""
    if code != OK:
        return
    n = q.size
    xdot[0], xdot[1] = out[2], out[1]
    path_parameter[0], path_parameter[1] = state[1], out[1]
    phi, phi_dot = SCALARS, SCALARS + 7 * n
    for i in range(n):
        reference[i] = out[phi + i]
        reference[n + i] = out[phi_dot + i]
    coefficients, smoothing, compensates = friction
    if compensates:
        for i in range(n):
            u[i] += coefficients[i] * np.tanh(v[i] / smoothing)


@compiled
def _path_point(r, path_kind, path_constants, phi, dphi, ddphi, path_v, path_dv):
    """(ok, phi, phi', phi'', v, v') at r: given, or the circle's closed form."""
    if path_kind == TWO_LINK_CIRCLE:
        c = path_constants
        return _two_link_circle_point(
            r,
            c[0],
            c[1],
            c[2],
            c[3],
            c[4],
            c[5],
            c[6],
            c[7],
            c[8],
            c[9],
            c[10] != 0.0,
            c[11],
        )
    if path_kind == TABLE:
        return table_point(r, path_constants)
    return True, phi, dphi, ddphi, path_v, path_dv


@compiled
def _put(out, start, block):
    """block into out[start:], returning the index after it."""
    for j in range(block.size):
        out[start + j] = block[j]
    return start + block.size


@compiled
def _write(out, results, phi, dphi, ddphi, path_v, path_dv):
    """The kernel's (ok, W, rdot, gdot, rddot, qbar, ...) tuple into out."""
    (
        _,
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
    ) = results
    out[0], out[1], out[2], out[3], out[4], out[5] = (
        W,
        rdot,
        gdot,
        rddot,
        path_v,
        path_dv,
    )
    start = SCALARS
    start = _put(out, start, phi)
    start = _put(out, start, dphi)
    start = _put(out, start, ddphi)
    start = _put(out, start, qbar)
    start = _put(out, start, dW_dqbar)
    start = _put(out, start, dW_dphi)
    start = _put(out, start, qbar_dot)
    start = _put(out, start, phi_dot)
    _put(out, start, phi_ddot)


@compiled
def sphere_rate_stage(
    t,
    q,
    v,
    g,
    r,
    path_kind,
    path_constants,
    given_phi,
    given_dphi,
    given_ddphi,
    given_v,
    given_dv,
    topology,
    geometry,
    point_bodies,
    point_offsets,
    dimension,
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
    P,
    Jp,
    kinematics_given,
    out,
    force_arguments,
    with_force,
    u,
):
    """The rate terms of a SphereWorld (the end effector among spheres):
    the path point, f(q) and df/dq from the chain (none for the quadratic
    law), then float_kernel.rate_and_acceleration; with `with_force`, also
    the force (force_stage's, from the same terms) into u. With
    `kinematics_given`, P and Jp hold the points' positions and Jacobians at
    q already (points_into's, kept from the free-space monitor's witness).
    Returns a code."""
    ok, phi, dphi, ddphi, path_v, path_dv = _path_point(
        r,
        path_kind,
        path_constants,
        given_phi,
        given_dphi,
        given_ddphi,
        given_v,
        given_dv,
    )
    if not ok:
        return PATH_DECLINED
    if law == 2:  # the quadratic law has no use for f(q) and df/dq
        P[:] = 0.0
        Jp[:] = 0.0
    elif not kinematics_given:
        points_into(q, topology, geometry, point_bodies, point_offsets, P, Jp)
    results = rate_and_acceleration(
        t,
        q,
        v,
        g,
        phi,
        dphi,
        ddphi,
        path_v,
        path_dv,
        P[0],
        Jp[0],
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
    )
    if not results[0]:
        return KERNEL_DECLINED
    _write(out, results, phi, dphi, ddphi, path_v, path_dv)
    if with_force:
        # phi_dot, phi_ddot, dW/dqbar, qbar_dot of the kernel's tuple
        force_stage(
            q,
            v,
            results[9],
            results[10],
            results[6],
            results[8],
            topology,
            geometry,
            force_arguments,
            u,
        )
    return OK


@compiled
def pairs_rate_stage(
    t,
    q,
    v,
    g,
    r,
    path_kind,
    path_constants,
    given_phi,
    given_dphi,
    given_ddphi,
    given_v,
    given_dv,
    topology,
    geometry,
    point_bodies,
    point_offsets,
    dimension,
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
    P,
    Jp,
    kinematics_given,
    out,
    force_arguments,
    with_force,
    u,
):
    """The rate terms of a ShapeWorld (every point against every shape, and
    the joint limits): the path point, every point's position and Jacobian
    from the chain (into P and Jp, unless `kinematics_given`), then
    float_kernel.pairs_rate_and_acceleration; with `with_force`, also the
    force (force_stage's) into u."""
    ok, phi, dphi, ddphi, path_v, path_dv = _path_point(
        r,
        path_kind,
        path_constants,
        given_phi,
        given_dphi,
        given_ddphi,
        given_v,
        given_dv,
    )
    if not ok:
        return PATH_DECLINED
    if not kinematics_given:
        points_into(q, topology, geometry, point_bodies, point_offsets, P, Jp)
    results = pairs_rate_and_acceleration(
        t,
        q,
        v,
        g,
        phi,
        dphi,
        ddphi,
        path_v,
        path_dv,
        P,
        Jp,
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
    )
    if not results[0]:
        return KERNEL_DECLINED
    _write(out, results, phi, dphi, ddphi, path_v, path_dv)
    if with_force:
        # phi_dot, phi_ddot, dW/dqbar, qbar_dot of the kernel's tuple
        force_stage(
            q,
            v,
            results[9],
            results[10],
            results[6],
            results[8],
            topology,
            geometry,
            force_arguments,
            u,
        )
    return OK


@compiled
def sphere_stage(
    t,
    x,
    state,
    memory,
    check_inputs,
    kept_q,
    path_kind,
    path_constants,
    given_phi,
    given_dphi,
    given_ddphi,
    given_v,
    given_dv,
    topology,
    geometry,
    point_bodies,
    point_offsets,
    dimension,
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
    P,
    Jp,
    out,
    force_arguments,
    u,
    xdot,
    path_parameter,
    reference,
    friction,
):
    """A controller evaluation of a SphereWorld in one call: the inputs
    compared with the context's memory (with `check_inputs`; UNCHANGED then
    writes nothing), sphere_rate_stage with the force, and _finish's
    outputs. P and Jp are the controller's points at kept_q (shared with
    robot_points): kept when q equals it, else computed and kept_q set.
    Returns (code, whether the points were computed)."""
    if check_inputs:
        code = remember_inputs(t, x, state, memory)
        if code != OK:
            return code, False
    n = x.size // 2
    q, v = x[:n], x[n:]
    reads_points = law != 2
    kept = _kept(q, kept_q, reads_points)
    kept_q[0] = 0.0  # P and Jp are about to change
    code = sphere_rate_stage(
        t,
        q,
        v,
        state[0],
        state[1],
        path_kind,
        path_constants,
        given_phi,
        given_dphi,
        given_ddphi,
        given_v,
        given_dv,
        topology,
        geometry,
        point_bodies,
        point_offsets,
        dimension,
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
        P,
        Jp,
        kept,
        out,
        force_arguments,
        True,
        u,
    )
    computed = reads_points and not kept and code != PATH_DECLINED
    if computed or kept:
        kept_q[0] = 1.0
        for i in range(n):
            kept_q[1 + i] = q[i]
    _finish(code, q, v, state, out, u, xdot, path_parameter, reference, friction)
    return code, computed


@compiled
def pairs_stage(
    t,
    x,
    state,
    memory,
    check_inputs,
    kept_q,
    path_kind,
    path_constants,
    given_phi,
    given_dphi,
    given_ddphi,
    given_v,
    given_dv,
    topology,
    geometry,
    point_bodies,
    point_offsets,
    dimension,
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
    P,
    Jp,
    out,
    force_arguments,
    u,
    xdot,
    path_parameter,
    reference,
    friction,
):
    """sphere_stage for a ShapeWorld: pairs_rate_stage in its place."""
    if check_inputs:
        code = remember_inputs(t, x, state, memory)
        if code != OK:
            return code, False
    n = x.size // 2
    q, v = x[:n], x[n:]
    kept = _kept(q, kept_q, True)
    kept_q[0] = 0.0  # P and Jp are about to change
    code = pairs_rate_stage(
        t,
        q,
        v,
        state[0],
        state[1],
        path_kind,
        path_constants,
        given_phi,
        given_dphi,
        given_ddphi,
        given_v,
        given_dv,
        topology,
        geometry,
        point_bodies,
        point_offsets,
        dimension,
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
        P,
        Jp,
        kept,
        out,
        force_arguments,
        True,
        u,
    )
    computed = not kept and code != PATH_DECLINED
    if computed or kept:
        kept_q[0] = 1.0
        for i in range(n):
            kept_q[1 + i] = q[i]
    _finish(code, q, v, state, out, u, xdot, path_parameter, reference, friction)
    return code, computed


@compiled
def force_stage(
    q,
    v,
    phi_dot,
    phi_ddot,
    dW_dqbar,
    qbar_dot,
    topology,
    geometry,
    force_arguments,
    u,
):
    """The input (19) with gravity compensation, into u: M(q), C(q, v)
    phi_dot and tau_g(q) from the chain, then float_kernel.force (the
    controller's generalized_force without friction compensation)."""
    reflected, gravity, D, D1, with_gravity = force_arguments
    nv = v.size
    M, Cw, tau_g = np.empty((nv, nv)), np.empty(nv), np.empty(nv)
    dynamics_into(q, v, phi_dot, topology, geometry, reflected, gravity, M, Cw, tau_g)
    result = force(M, Cw, D, D1, phi_dot, phi_ddot, dW_dqbar, qbar_dot)
    for i in range(nv):
        u[i] = result[i] - tau_g[i] if with_gravity else result[i]


@compiled
def _cholesky_solve(M, B):
    """M^-1 B for a symmetric positive definite M (n, n) and B (n, m), by
    Cholesky (numba's np.linalg.solve would need SciPy's LAPACK)."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    X = B.copy()
    for c in range(X.shape[1]):
        for i in range(n):  # L y = b
            s = X[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):  # L^T x = y
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]
    return X


@compiled
def sphere_barrier_stage(
    q,
    v,
    topology,
    geometry,
    reflected,
    gravity,
    point_bodies,
    point_offsets,
    dimension,
    centers,
    signs,
    squared_radii,
    near_ratio,
    D,
    with_gravity,
    extra_drift,
    alpha,
    A,
    b,
    h,
    h_dot,
    h_ddot_free,
):
    """The cbf_qp law's exponential-CBF rows of a SphereWorld at (q, v), into
    A, b, h, h_dot, h_ddot_free: cbf_qp_controller.barrier_rows with f(q), J,
    Jdot v, M, the bias term and tau_g from the chain. drift = tau_g - C(q, v)
    v - D v + extra_drift (the friction compensation, from the caller).

    Returns False, writing nothing useful, where some |O_i| is below
    near_ratio (rho_i^2 + ||p - p_i||^2): there barrier_rows refines O_i
    with error-free arithmetic, and the caller's plant path serves.
    """
    n = q.size
    P, Jp, M, bias, tau_g, accelerations = _barrier_dynamics(
        q,
        v,
        topology,
        geometry,
        reflected,
        gravity,
        point_bodies,
        point_offsets,
        dimension,
    )
    p, J, Jdot_v = P[0], Jp[0], accelerations[0]
    drift = _drift(v, bias, D, extra_drift, with_gravity, tau_g)
    xdot = np.zeros(dimension)
    for r in range(dimension):
        for j in range(n):
            xdot[r] += J[r, j] * v[j]
    speed2 = 0.0
    for r in range(dimension):
        speed2 += xdot[r] * xdot[r]
    rows = centers.shape[0]
    G = np.empty((n, rows))  # (grad_x O_i^T J)^T
    for i in range(rows):
        distance2 = 0.0
        hd = 0.0
        hdd = 2.0 * signs[i] * speed2
        for r in range(dimension):
            offset = p[r] - centers[i, r]
            distance2 += offset * offset
            grad = 2.0 * signs[i] * offset
            hd += grad * xdot[r]
            hdd += grad * Jdot_v[r]
        value = signs[i] * (distance2 - squared_radii[i])
        if not abs(value) >= near_ratio * (squared_radii[i] + distance2):
            return False
        for j in range(n):
            s = 0.0
            for r in range(dimension):
                s += 2.0 * signs[i] * (p[r] - centers[i, r]) * J[r, j]
            G[j, i] = s
        h[i], h_dot[i], h_ddot_free[i] = value, hd, hdd
    _finish_rows(M, G, drift, alpha, A, b, h, h_dot, h_ddot_free)
    return True


@compiled
def _barrier_dynamics(
    q, v, topology, geometry, reflected, gravity, point_bodies, point_offsets, dimension
):
    """(P, Jp, M, C v, tau_g, Jdot v of every point): barrier_dynamics_into's,
    into new arrays."""
    n, count = q.size, point_bodies.size
    P, Jp = np.empty((count, dimension)), np.empty((count, dimension, n))
    M, bias, tau_g = np.empty((n, n)), np.empty(n), np.empty(n)
    accelerations = np.empty((count, dimension))
    barrier_dynamics_into(
        q,
        v,
        topology,
        geometry,
        reflected,
        gravity,
        point_bodies,
        point_offsets,
        P,
        Jp,
        M,
        bias,
        tau_g,
        accelerations,
    )
    return P, Jp, M, bias, tau_g, accelerations


@compiled
def _drift(v, bias, D, extra_drift, with_gravity, tau_g):
    """tau_g - C(q, v) v - D v + extra_drift: qdd = M^-1 (u + drift)."""
    n = v.size
    drift = np.empty(n)
    for j in range(n):
        drift[j] = -bias[j] - D[j, j] * v[j] + extra_drift[j]
        for k in range(n):
            if k != j:
                drift[j] -= D[j, k] * v[k]
        if with_gravity:
            drift[j] += tau_g[j]
    return drift


@compiled
def _finish_rows(M, G, drift, alpha, A, b, h, h_dot, h_ddot_free):
    """A = (M^-1 G)^T, h_ddot_free += A drift and b, from G's columns
    (grad_q h_i = J^T grad_x O_i) and the rows' h, h_dot and motion terms
    (in h_ddot_free)."""
    n, rows = G.shape
    X = _cholesky_solve(M, G)  # M^-1 J^T grad_x O_i, column i
    for i in range(rows):
        along = 0.0
        for j in range(n):
            A[i, j] = X[j, i]
            along += X[j, i] * drift[j]
        h_ddot_free[i] += along
        b[i] = -(h_ddot_free[i] + 2.0 * alpha * h_dot[i] + alpha * alpha * h[i])


@compiled
def _hessian_quadratic(x, xdot, m, shapes):
    """xdot^T Hess_x O xdot for a pair's function O (pair_factor's): 2 sign
    |xdot|^2 for a sphere; for a superellipsoid, with y = R^T (x - c),
    w = y / a, t = max |w_j|, v = w / t and T = sum v_j^p,

        Hess_w n^2 = 2 T^(2/p - 2) [(2 - p) v^(p-1) (v^(p-1))^T
                                    + (p - 1) T diag(v^(p-2))]

    (cbf_qp_controller.shape_hessian, which derives it; 2 I for p = 2, 0 at
    the centre), and xdot^T Hess_x O xdot = sign a_min^2 zd^T Hess_w n^2 zd
    with zd = (R^T xdot) / a. Pair m of `shapes` (_pair_factor_into's).
    """
    kinds, centers, rotations, axes, exponents, sizes2, signs = shapes
    kind, center, rotation, inverse_axes = kinds[m], centers[m], rotations[m], axes[m]
    exponent, size2, sign = exponents[m], sizes2[m], signs[m]
    d = x.size
    if kind == 0:
        total = 0.0
        for j in range(d):
            total += xdot[j] * xdot[j]
        return 2.0 * sign * total
    zd = np.empty(d)
    for j in range(d):
        rate = 0.0
        for i in range(d):
            rate += rotation[i, j] * xdot[i]
        zd[j] = rate * inverse_axes[j]
    if exponent == 2:
        total = 0.0
        for j in range(d):
            total += zd[j] * zd[j]
        return sign * size2 * 2.0 * total
    w = np.empty(d)
    t = 0.0
    for j in range(d):
        w[j] = _shape_coordinate(x, center, rotation, j) * inverse_axes[j]
        t = max(t, abs(w[j]))
    if t == 0.0:
        return 0.0
    T, along, diagonal = 0.0, 0.0, 0.0
    for j in range(d):
        v = w[j] / t
        v_pm2 = v ** (exponent - 2)
        T += v_pm2 * v * v
        along += v_pm2 * v * zd[j]
        diagonal += v_pm2 * zd[j] * zd[j]
    quadratic = (2.0 * T ** (2.0 / exponent - 2.0)) * (
        (2.0 - exponent) * along * along + ((exponent - 1.0) * T) * diagonal
    )
    return sign * size2 * quadratic


@compiled
def pairs_barrier_stage(
    q,
    v,
    topology,
    geometry,
    reflected,
    gravity,
    point_bodies,
    point_offsets,
    dimension,
    pairs,
    limits,
    D,
    with_gravity,
    extra_drift,
    alpha,
    A,
    b,
    h,
    h_dot,
    h_ddot_free,
):
    """The cbf_qp law's rows of a ShapeWorld at (q, v), into A, b, h, h_dot,
    h_ddot_free: cbf_qp_controller.pair_barrier_rows (one row per (point,
    shape) pair, O_m = pair_factor's, then one per joint limit) with every
    point's p_j, J_j, Jdot_j v and M, the bias term and tau_g from the chain.
    pairs: float_kernel.pair_arrays without the saturations (a row's h is
    O_m itself); limits: float_kernel.limit_arrays. drift as for
    sphere_barrier_stage."""
    pair_point, kinds, centers, rotations, inverse_axes, exponents = pairs[:6]
    sizes2, signs = pairs[6], pairs[7]
    limit_index, limit_lower, limit_upper = limits
    n = q.size
    count = point_bodies.size
    P, Jp, M, bias, tau_g, accelerations = _barrier_dynamics(
        q,
        v,
        topology,
        geometry,
        reflected,
        gravity,
        point_bodies,
        point_offsets,
        dimension,
    )
    drift = _drift(v, bias, D, extra_drift, with_gravity, tau_g)
    xdot = np.zeros((count, dimension))
    for c in range(count):
        for r in range(dimension):
            for j in range(n):
                xdot[c, r] += Jp[c, r, j] * v[j]
    count_pairs = pair_point.size
    rows = count_pairs + limit_index.size
    G = np.zeros((n, rows))  # (grad_x O_m^T J_j)^T
    gradient = np.empty(dimension)
    shapes = (kinds, centers, rotations, inverse_axes, exponents, sizes2, signs)
    for m in range(count_pairs):
        c = pair_point[m]
        if kinds[m] == 0:
            # a sphere, indexed in place (float_kernel.pairs_interior): O =
            # sign (|x - c|^2 - rho^2), xdot^T Hess O xdot = 2 sign |xdot|^2
            squared_distance, speed2 = 0.0, 0.0
            for r in range(dimension):
                offset = P[c, r] - centers[m, r]
                squared_distance += offset * offset
                gradient[r] = 2.0 * signs[m] * offset
                speed2 += xdot[c, r] * xdot[c, r]
            value = signs[m] * (squared_distance - sizes2[m])
            curvature = 2.0 * signs[m] * speed2
        else:
            value = _pair_factor_into(P, c, m, shapes, gradient)
            curvature = _hessian_quadratic(P[c], xdot[c], m, shapes)
        hd, motion = 0.0, 0.0
        for r in range(dimension):
            hd += gradient[r] * xdot[c, r]
            motion += gradient[r] * accelerations[c, r]
        motion += curvature
        for j in range(n):
            s = 0.0
            for r in range(dimension):
                s += gradient[r] * Jp[c, r, j]
            G[j, m] = s
        h[m], h_dot[m], h_ddot_free[m] = value, hd, motion
    # a joint limit's factor L(q) = (q_i - lower)(upper - q_i) / h^2:
    # grad L = e_i (upper + lower - 2 q_i) / h^2, Hess L = -2 e_i e_i^T / h^2
    for e in range(limit_index.size):
        m, i = count_pairs + e, limit_index[e]
        lower, upper = limit_lower[e], limit_upper[e]
        half = 0.5 * (upper - lower)
        h2 = half * half
        slope = (upper + lower - 2.0 * q[i]) / h2
        G[i, m] = slope
        h[m] = (q[i] - lower) * (upper - q[i]) / h2
        h_dot[m] = slope * v[i]
        h_ddot_free[m] = -2.0 * v[i] * v[i] / h2
    _finish_rows(M, G, drift, alpha, A, b, h, h_dot, h_ddot_free)
