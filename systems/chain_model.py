"""A compiled model of a tree of revolute and prismatic joints, read once
from a MultibodyPlant: kinematics and dynamics without a plant call.

At every integrator stage the controller needs the task points f(q) and
their Jacobians, and for its force M(q), the bias term C(q, v) v and the
gravity forces tau_g(q). Through the plant each is a Python call into
Drake, about 11.7 us per stage before any arithmetic. This module reads the
model's parameters from the finalized plant once and evaluates the same
quantities on plain float arrays in numba-compiled functions
(systems.float_kernel.compiled).

Which models (:func:`unsupported_reason`): every body hangs from the world
through a tree of revolute, prismatic and weld (URDF "fixed") joints: every
model navtrack ships, and any such URDF. Not covered, so the plant path
serves: a floating base (a free body, which Drake joins to the world by a
floating joint), any other joint type (ball, planar, universal, ...),
constraints (closed loops, couplers). Branches are covered (the algorithms
run on a parent array), not only serial chains.

What is read, for the body B of every joint (parent body P, joint frames F
on P and M on B, all from the plant and its default context):
    X_PF, X_BM: the joint's fixed frame offsets (a weld's X_FM joins X_PF);
    the axis in F (revolute_axis() or translation_axis());
    the spatial inertia of B (mass, centre of mass, rotational inertia);
    the reflected rotor inertia rotor_inertia * gear_ratio^2 of the joint's
        actuator, which Drake adds to the diagonal of M (and nowhere else);
    whether gravity acts on B's model instance, and the gravity vector;
    the joint damping (not part of M or the bias term; kept for the caller).

The formulas (Featherstone, "Rigid Body Dynamics Algorithms", 2008), with
every spatial vector expressed in the world frame W about its origin O (a
twist (w, u): angular velocity w and the velocity u of the body point at
O; a wrench (n, f): moment about O and force), so that no transform is
needed between bodies:
    joint k of body B, axis a and origin o (of F) in W: its motion subspace
        S_k = (a, o x a) (revolute) or (0, a) (prismatic);
    twists V_B = V_P + S_k v_k, bias accelerations (vdot = 0)
        A_B = A_P + V_B x S_k v_k;
    body B of mass m, first moment h = m c and rotational inertia J_O about
        O: I V = (J_O w + h x u, m u - h x w);
    M(q), composite rigid body: M_kj = S_j . (I^c_B S_k) for every joint j
        on the path from B to the world, I^c_B the inertia of B's subtree;
        plus the reflected rotor inertia on the diagonal;
    the bias term C(q, v) v (Drake's CalcBiasTerm: M vdot + C(q, v) v =
        tau_g + tau_app), recursive Newton-Euler at vdot = 0 without gravity:
        F_B = I_B A_B + V_B x* I_B V_B, tau_k = S_k . (F_B + the children's);
    the gravity forces tau_g(q) (Drake's CalcGravityGeneralizedForces, the
        generalized force gravity exerts): tau_k = S_k . (the subtree's
        weight wrench), a . (m^c (c^c - o) x g) for a revolute joint;
    a point p fixed in B: its velocity Jacobian column k is a x (p - o)
        (revolute) or a (prismatic) for every joint k on B's path, and its
        bias acceleration Jdot v (Drake's CalcBiasTranslationalAcceleration)
        is A_u + A_w x p + w x (u + w x p).

The bias term as a matrix: b(v) = C(q, v) v is a quadratic form in v, and
the controller uses its symmetric bilinear form B(v, w) =
(b(v + w) - b(v - w)) / 4 (the polarization identity,
systems/path_tracking_controller.py). :meth:`ChainModel.coriolis_product`
evaluates B(v, w) in one recursive pass (the products of the pass
symmetrized), and :meth:`ChainModel.coriolis_matrix` the matrix C_s(q, v)
with C_s w = B(v, w) (one pass per column), so that C_s v = b(v).

The compiled functions write into arrays the caller allocates (numba's
boxing of an array it returns costs about 0.7 us, np.empty in Python a few
tenths); the methods allocate them, or reuse an earlier result (`out`).

Measured (2 shared cores): the paper arm's points and Jacobians 2.6 us
against 5.9 us through the plant, a whole controller stage (+ M, the bias
term's polarization, tau_g) 5.5-7 us against 19.6 us; the Panda with its 44
collision spheres 4.3 us against 62 us, and 8-10 us against 93 us.
"""

import math
from typing import NamedTuple

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from systems.float_kernel import compiled

WELD, REVOLUTE, PRISMATIC = 0, 1, 2
"""The joint kinds of the topology array."""

_KINDS = {"weld": WELD, "revolute": REVOLUTE, "prismatic": PRISMATIC}

# The columns of a body's row of the geometry array.
_R_PF = 0  # X_PF's rotation, row-major (9); a weld's X_FM included
_P_PF = 9  # X_PF's translation (3)
_AXIS = 12  # the joint axis in F, a unit vector (3)
_R_MB = 15  # X_MB = X_BM^-1, rotation row-major (9)
_P_MB = 24  # X_MB's translation (3)
_MASS = 27  # m (1)
_COM = 28  # the centre of mass in B (3)
_I_COM = 31  # the rotational inertia about the centre of mass, in B (9)
_GRAVITY = 40  # 1.0 where gravity acts on the body, else 0.0 (1)
_WIDTH = 41


class UnsupportedModel(ValueError):
    """The plant is not a tree of revolute, prismatic and weld joints; its
    message is one sentence saying why."""


class ChainTerms(NamedTuple):
    """What one controller stage needs, from :meth:`ChainModel.stage`.

    Attributes:
        points: the points' positions, shape (count, d): the end effector,
            then every collision sphere's centre.
        jacobians: their translational Jacobians with respect to v, shape
            (count, d, nv).
        M: the mass matrix, shape (nv, nv), with the reflected rotor inertia.
        C: the matrix C_s(q, v) of the bias term's symmetric bilinear form:
            C v = CalcBiasTerm, C w = (b(v + w) - b(v - w)) / 4.
        tau_g: the gravity generalized forces, shape (nv,).
    """

    points: np.ndarray
    jacobians: np.ndarray
    M: np.ndarray
    C: np.ndarray
    tau_g: np.ndarray


# --------------------------------------------------------------------------
# The compiled functions. Arrays: topology (nb, 3) int64 of (parent body or
# -1 for the world, kind, velocity index or -1), bodies in an order with every
# parent before its children; geometry (nb, _WIDTH) float; per call the
# kinematics R_WB (nb, 3, 3), p_WB (nb, 3), axis_W (nb, 3), origin_W (nb, 3)
# and the motion subspaces S (nb, 6) of _kinematics.


@compiled
def _kinematics(q, topology, geometry, R_WB, p_WB, axis_W, origin_W, S):
    """Forward kinematics: every body's pose and its joint's axis, origin and
    motion subspace in W (S = 0 for a weld)."""
    nb = topology.shape[0]
    R_WF = np.empty((3, 3))
    R_FM = np.empty((3, 3))
    R_WM = np.empty((3, 3))
    p_WF = np.empty(3)
    p_WM = np.empty(3)
    for b in range(nb):
        parent = topology[b, 0]
        kind = topology[b, 1]
        g = geometry[b]
        # X_WF = X_WP X_PF
        for i in range(3):
            if parent < 0:
                for j in range(3):
                    R_WF[i, j] = g[_R_PF + 3 * i + j]
                p_WF[i] = g[_P_PF + i]
            else:
                for j in range(3):
                    s = 0.0
                    for m in range(3):
                        s += R_WB[parent, i, m] * g[_R_PF + 3 * m + j]
                    R_WF[i, j] = s
                s = p_WB[parent, i]
                for m in range(3):
                    s += R_WB[parent, i, m] * g[_P_PF + m]
                p_WF[i] = s
        for i in range(3):
            s = 0.0
            for m in range(3):
                s += R_WF[i, m] * g[_AXIS + m]
            axis_W[b, i] = s
            origin_W[b, i] = p_WF[i]
        # X_WM = X_WF X_FM(q)
        if kind == REVOLUTE:
            angle = q[topology[b, 2]]
            x, y, z = g[_AXIS], g[_AXIS + 1], g[_AXIS + 2]
            c, s_ = math.cos(angle), math.sin(angle)
            t = 1.0 - c
            R_FM[0, 0] = c + t * x * x
            R_FM[0, 1] = t * x * y - s_ * z
            R_FM[0, 2] = t * x * z + s_ * y
            R_FM[1, 0] = t * x * y + s_ * z
            R_FM[1, 1] = c + t * y * y
            R_FM[1, 2] = t * y * z - s_ * x
            R_FM[2, 0] = t * x * z - s_ * y
            R_FM[2, 1] = t * y * z + s_ * x
            R_FM[2, 2] = c + t * z * z
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for m in range(3):
                        s += R_WF[i, m] * R_FM[m, j]
                    R_WM[i, j] = s
                p_WM[i] = p_WF[i]
        else:
            shift = q[topology[b, 2]] if kind == PRISMATIC else 0.0
            for i in range(3):
                for j in range(3):
                    R_WM[i, j] = R_WF[i, j]
                p_WM[i] = p_WF[i] + axis_W[b, i] * shift
        # X_WB = X_WM X_MB
        for i in range(3):
            for j in range(3):
                s = 0.0
                for m in range(3):
                    s += R_WM[i, m] * g[_R_MB + 3 * m + j]
                R_WB[b, i, j] = s
            s = p_WM[i]
            for m in range(3):
                s += R_WM[i, m] * g[_P_MB + m]
            p_WB[b, i] = s
        # S = (a, o x a) or (0, a)
        ax, ay, az = axis_W[b, 0], axis_W[b, 1], axis_W[b, 2]
        if kind == REVOLUTE:
            ox, oy, oz = p_WF[0], p_WF[1], p_WF[2]
            S[b, 0], S[b, 1], S[b, 2] = ax, ay, az
            S[b, 3] = oy * az - oz * ay
            S[b, 4] = oz * ax - ox * az
            S[b, 5] = ox * ay - oy * ax
        elif kind == PRISMATIC:
            S[b, 0], S[b, 1], S[b, 2] = 0.0, 0.0, 0.0
            S[b, 3], S[b, 4], S[b, 5] = ax, ay, az
        else:
            for i in range(6):
                S[b, i] = 0.0


@compiled
def _inertias(geometry, R_WB, p_WB, mass, h, J):
    """Every body's m, first moment h = m c and rotational inertia J_O about
    W's origin, in W."""
    nb = geometry.shape[0]
    c = np.empty(3)
    RI = np.empty((3, 3))
    for b in range(nb):
        g = geometry[b]
        m = g[_MASS]
        mass[b] = m
        for i in range(3):
            s = p_WB[b, i]
            for k in range(3):
                s += R_WB[b, i, k] * g[_COM + k]
            c[i] = s
            h[b, i] = m * s
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += R_WB[b, i, k] * g[_I_COM + 3 * k + j]
                RI[i, j] = s
        c2 = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += RI[i, k] * R_WB[b, j, k]
                s -= m * c[i] * c[j]
                if i == j:
                    s += m * c2
                J[b, i, j] = s


@compiled
def _mass_matrix_into(topology, S, mass, h, J, reflected, M):
    """M(q) by the composite-rigid-body algorithm (`mass`, `h`, `J` become
    the composite inertias), plus the reflected rotor inertia."""
    nb = topology.shape[0]
    for b in range(nb - 1, -1, -1):
        parent = topology[b, 0]
        if parent >= 0:
            mass[parent] += mass[b]
            for i in range(3):
                h[parent, i] += h[b, i]
                for j in range(3):
                    J[parent, i, j] += J[b, i, j]
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            M[i, j] = 0.0
    for b in range(nb):
        k = topology[b, 2]
        if k < 0:
            continue
        w0, w1, w2 = S[b, 0], S[b, 1], S[b, 2]
        u0, u1, u2 = S[b, 3], S[b, 4], S[b, 5]
        hx, hy, hz = h[b, 0], h[b, 1], h[b, 2]
        m = mass[b]
        # F = I^c S: n = J w + h x u, f = m u - h x w
        n0 = J[b, 0, 0] * w0 + J[b, 0, 1] * w1 + J[b, 0, 2] * w2 + hy * u2 - hz * u1
        n1 = J[b, 1, 0] * w0 + J[b, 1, 1] * w1 + J[b, 1, 2] * w2 + hz * u0 - hx * u2
        n2 = J[b, 2, 0] * w0 + J[b, 2, 1] * w1 + J[b, 2, 2] * w2 + hx * u1 - hy * u0
        f0 = m * u0 - (hy * w2 - hz * w1)
        f1 = m * u1 - (hz * w0 - hx * w2)
        f2 = m * u2 - (hx * w1 - hy * w0)
        a = b
        while a >= 0:
            j = topology[a, 2]
            if j >= 0:
                value = (
                    S[a, 0] * n0
                    + S[a, 1] * n1
                    + S[a, 2] * n2
                    + S[a, 3] * f0
                    + S[a, 4] * f1
                    + S[a, 5] * f2
                )
                M[k, j] = value
                M[j, k] = value
            a = topology[a, 0]
        M[k, k] += reflected[k]


@compiled
def _gravity_into(topology, geometry, axis_W, origin_W, R_WB, p_WB, gravity, tau):
    """tau_g(q): tau_k = S_k . (the weight wrench of B's subtree about O),
    written a . (m^c (c^c - o) x g) for a revolute joint (fewer cancelling
    terms than with moments about O)."""
    nb = topology.shape[0]
    weight = np.zeros(nb)  # m^c of the bodies gravity acts on
    moment = np.zeros((nb, 3))  # their first moment m^c c^c
    for b in range(nb):
        g = geometry[b]
        m = g[_MASS] * g[_GRAVITY]
        weight[b] = m
        for i in range(3):
            s = p_WB[b, i]
            for k in range(3):
                s += R_WB[b, i, k] * g[_COM + k]
            moment[b, i] = m * s
    for b in range(nb - 1, -1, -1):
        parent = topology[b, 0]
        if parent >= 0:
            weight[parent] += weight[b]
            for i in range(3):
                moment[parent, i] += moment[b, i]
    for b in range(nb):
        k = topology[b, 2]
        if k < 0:
            continue
        ax, ay, az = axis_W[b, 0], axis_W[b, 1], axis_W[b, 2]
        if topology[b, 1] == REVOLUTE:
            m = weight[b]
            rx = moment[b, 0] - m * origin_W[b, 0]
            ry = moment[b, 1] - m * origin_W[b, 1]
            rz = moment[b, 2] - m * origin_W[b, 2]
            tau[k] = (
                ax * (ry * gravity[2] - rz * gravity[1])
                + ay * (rz * gravity[0] - rx * gravity[2])
                + az * (rx * gravity[1] - ry * gravity[0])
            )
        else:
            tau[k] = weight[b] * (ax * gravity[0] + ay * gravity[1] + az * gravity[2])


@compiled
def _motion_cross(V, s, scale, out):
    """out += scale (V x s) for twists (w, u): (w x s_w, w x s_u + u x s_w)."""
    out[0] += scale * (V[1] * s[2] - V[2] * s[1])
    out[1] += scale * (V[2] * s[0] - V[0] * s[2])
    out[2] += scale * (V[0] * s[1] - V[1] * s[0])
    out[3] += scale * (V[1] * s[5] - V[2] * s[4] + V[4] * s[2] - V[5] * s[1])
    out[4] += scale * (V[2] * s[3] - V[0] * s[5] + V[5] * s[0] - V[3] * s[2])
    out[5] += scale * (V[0] * s[4] - V[1] * s[3] + V[3] * s[1] - V[4] * s[0])


@compiled
def _force_cross(V, F, scale, out):
    """out += scale (V x* F) for a twist V and a wrench F = (n, f):
    (w x n + u x f, w x f)."""
    out[0] += scale * (V[1] * F[2] - V[2] * F[1] + V[4] * F[5] - V[5] * F[4])
    out[1] += scale * (V[2] * F[0] - V[0] * F[2] + V[5] * F[3] - V[3] * F[5])
    out[2] += scale * (V[0] * F[1] - V[1] * F[0] + V[3] * F[4] - V[4] * F[3])
    out[3] += scale * (V[1] * F[5] - V[2] * F[4])
    out[4] += scale * (V[2] * F[3] - V[0] * F[5])
    out[5] += scale * (V[0] * F[4] - V[1] * F[3])


@compiled
def _inertia_times(m, h, J, V, out):
    """out = I V = (J w + h x u, m u - h x w) for one body's m, h, J."""
    for i in range(3):
        out[i] = J[i, 0] * V[0] + J[i, 1] * V[1] + J[i, 2] * V[2]
    out[0] += h[1] * V[5] - h[2] * V[4]
    out[1] += h[2] * V[3] - h[0] * V[5]
    out[2] += h[0] * V[4] - h[1] * V[3]
    out[3] = m * V[3] - (h[1] * V[2] - h[2] * V[1])
    out[4] = m * V[4] - (h[2] * V[0] - h[0] * V[2])
    out[5] = m * V[5] - (h[0] * V[1] - h[1] * V[0])


@compiled
def _twists(topology, S, v, V, IV, mass, h, J):
    """Every body's twist V_B = V_P + S_k v_k, and I_B V_B."""
    nb = topology.shape[0]
    for b in range(nb):
        parent = topology[b, 0]
        k = topology[b, 2]
        rate = v[k] if k >= 0 else 0.0
        for i in range(6):
            V[b, i] = (V[parent, i] if parent >= 0 else 0.0) + S[b, i] * rate
        _inertia_times(mass[b], h[b], J[b], V[b], IV[b])


@compiled
def _bilinear_into(topology, S, mass, h, J, v, Vv, IVv, w, Vw, IVw, A, F, tau):
    """tau = B(v, w), the symmetric bilinear form of the bias term
    (B(v, v) = C(q, v) v), by recursive Newton-Euler at vdot = 0 without
    gravity with its products symmetrized; Vv, IVv are _twists at v.

    A_B = A_P + (V^v_B x S_k w_k + V^w_B x S_k v_k) / 2,
    F_B = I_B A_B + (V^v_B x* I_B V^w_B + V^w_B x* I_B V^v_B) / 2.
    """
    nb = topology.shape[0]
    _twists(topology, S, w, Vw, IVw, mass, h, J)
    for b in range(nb):
        parent = topology[b, 0]
        k = topology[b, 2]
        for i in range(6):
            A[b, i] = A[parent, i] if parent >= 0 else 0.0
        if k >= 0:
            _motion_cross(Vv[b], S[b], 0.5 * w[k], A[b])
            _motion_cross(Vw[b], S[b], 0.5 * v[k], A[b])
        _inertia_times(mass[b], h[b], J[b], A[b], F[b])
        _force_cross(Vv[b], IVw[b], 0.5, F[b])
        _force_cross(Vw[b], IVv[b], 0.5, F[b])
    for b in range(nb - 1, -1, -1):
        parent = topology[b, 0]
        k = topology[b, 2]
        if k >= 0:
            s = 0.0
            for i in range(6):
                s += S[b, i] * F[b, i]
            tau[k] = s
        if parent >= 0:
            for i in range(6):
                F[parent, i] += F[b, i]


@compiled
def _bias_into(topology, S, mass, h, J, v, Vv, IVv, A, F, tau):
    """tau = C(q, v) v (Drake's CalcBiasTerm), and A the bias accelerations
    (vdot = 0) of every body; Vv, IVv are _twists at v."""
    nb = topology.shape[0]
    for b in range(nb):
        parent = topology[b, 0]
        k = topology[b, 2]
        for i in range(6):
            A[b, i] = A[parent, i] if parent >= 0 else 0.0
        if k >= 0:
            _motion_cross(Vv[b], S[b], v[k], A[b])
        _inertia_times(mass[b], h[b], J[b], A[b], F[b])
        _force_cross(Vv[b], IVv[b], 1.0, F[b])
    for b in range(nb - 1, -1, -1):
        parent = topology[b, 0]
        k = topology[b, 2]
        if k >= 0:
            s = 0.0
            for i in range(6):
                s += S[b, i] * F[b, i]
            tau[k] = s
        if parent >= 0:
            for i in range(6):
                F[parent, i] += F[b, i]


@compiled
def _coriolis_matrix_into(topology, S, mass, h, J, v, Vv, IVv, C):
    """C[:, k] = B(v, e_k), so that C w = B(v, w) and C v = C(q, v) v.

    _bilinear_into at w = e_k, on the subtree of joint k's body alone: the
    twist V^w and the acceleration A vanish outside it, and so do the
    forces but for those the subtree passes to its ancestors.
    """
    nb = topology.shape[0]
    inside = np.zeros(nb, dtype=np.bool_)
    Vw = np.zeros((nb, 6))
    IVw = np.zeros((nb, 6))
    A = np.zeros((nb, 6))
    F = np.zeros((nb, 6))
    for column in range(nb):
        k = topology[column, 2]
        if k < 0:
            continue
        for b in range(nb):
            parent = topology[b, 0]
            inside[b] = b == column or (parent >= 0 and inside[parent])
            for i in range(6):
                F[b, i] = 0.0
            if not inside[b]:
                continue
            for i in range(6):
                Vw[b, i] = S[column, i]
                A[b, i] = A[parent, i] if b != column else 0.0
            _inertia_times(mass[b], h[b], J[b], Vw[b], IVw[b])
            if b == column:
                _motion_cross(Vv[b], S[b], 0.5, A[b])
            j = topology[b, 2]
            if j >= 0:
                _motion_cross(Vw[b], S[b], 0.5 * v[j], A[b])
            _inertia_times(mass[b], h[b], J[b], A[b], F[b])
            _force_cross(Vv[b], IVw[b], 0.5, F[b])
            _force_cross(Vw[b], IVv[b], 0.5, F[b])
        for b in range(nb - 1, -1, -1):
            parent = topology[b, 0]
            j = topology[b, 2]
            if j >= 0:
                s = 0.0
                for i in range(6):
                    s += S[b, i] * F[b, i]
                C[j, k] = s
            if parent >= 0:
                for i in range(6):
                    F[parent, i] += F[b, i]


@compiled
def _points_into(topology, p_WB, R_WB, axis_W, origin_W, bodies, offsets, P, Jp):
    """The points' first d world coordinates P (count, d) and Jacobians Jp
    (count, d, nv); point i is offsets[i] in body bodies[i] (-1: the world)."""
    count, d = P.shape
    nv = Jp.shape[2]
    p = np.empty(3)
    for i in range(count):
        b = bodies[i]
        for r in range(3):
            s = offsets[i, r]
            if b >= 0:
                s = p_WB[b, r]
                for m in range(3):
                    s += R_WB[b, r, m] * offsets[i, m]
            p[r] = s
        for r in range(d):
            P[i, r] = p[r]
            for k in range(nv):
                Jp[i, r, k] = 0.0
        a = b
        while a >= 0:
            k = topology[a, 2]
            if k >= 0:
                ax, ay, az = axis_W[a, 0], axis_W[a, 1], axis_W[a, 2]
                if topology[a, 1] == REVOLUTE:
                    x = p[0] - origin_W[a, 0]
                    y = p[1] - origin_W[a, 1]
                    z = p[2] - origin_W[a, 2]
                    column = (ay * z - az * y, az * x - ax * z, ax * y - ay * x)
                else:
                    column = (ax, ay, az)
                for r in range(d):
                    Jp[i, r, k] = column[r]
            a = topology[a, 0]


@compiled
def _point_accelerations_into(p_WB, R_WB, V, A, bodies, offsets, out):
    """Every point's Jdot v = A_u + A_w x p + w x (u + w x p), (count, d)."""
    count, d = out.shape
    p = np.empty(3)
    vp = np.empty(3)
    ap = np.empty(3)
    for i in range(count):
        b = bodies[i]
        if b < 0:
            for r in range(d):
                out[i, r] = 0.0
            continue
        for r in range(3):
            s = p_WB[b, r]
            for m in range(3):
                s += R_WB[b, r, m] * offsets[i, m]
            p[r] = s
        w = V[b]
        alpha = A[b]
        vp[0] = w[3] + w[1] * p[2] - w[2] * p[1]
        vp[1] = w[4] + w[2] * p[0] - w[0] * p[2]
        vp[2] = w[5] + w[0] * p[1] - w[1] * p[0]
        ap[0] = alpha[3] + alpha[1] * p[2] - alpha[2] * p[1]
        ap[1] = alpha[4] + alpha[2] * p[0] - alpha[0] * p[2]
        ap[2] = alpha[5] + alpha[0] * p[1] - alpha[1] * p[0]
        ap[0] += w[1] * vp[2] - w[2] * vp[1]
        ap[1] += w[2] * vp[0] - w[0] * vp[2]
        ap[2] += w[0] * vp[1] - w[1] * vp[0]
        for r in range(d):
            out[i, r] = ap[r]


# The entry points: one compiled call each, into the caller's arrays.


@compiled
def body_poses_into(q, topology, geometry, R_WB, p_WB):
    """Every body's pose X_WB (R_WB (nb, 3, 3), p_WB (nb, 3)) at q."""
    nb = topology.shape[0]
    _kinematics(
        q,
        topology,
        geometry,
        R_WB,
        p_WB,
        np.empty((nb, 3)),
        np.empty((nb, 3)),
        np.empty((nb, 6)),
    )


@compiled
def points_into(q, topology, geometry, bodies, offsets, P, Jp):
    """The points' positions P (count, d) and Jacobians Jp (count, d, nv)."""
    nb = topology.shape[0]
    R_WB, p_WB = np.empty((nb, 3, 3)), np.empty((nb, 3))
    axis_W, origin_W, S = np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 6))
    _kinematics(q, topology, geometry, R_WB, p_WB, axis_W, origin_W, S)
    _points_into(topology, p_WB, R_WB, axis_W, origin_W, bodies, offsets, P, Jp)


@compiled
def dynamics_into(q, v, w, topology, geometry, reflected, gravity, M, Cw, tau_g):
    """M(q), B(v, w) (= C(q, v) v for w = v) and tau_g(q)."""
    nb = topology.shape[0]
    R_WB, p_WB = np.empty((nb, 3, 3)), np.empty((nb, 3))
    axis_W, origin_W, S = np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 6))
    _kinematics(q, topology, geometry, R_WB, p_WB, axis_W, origin_W, S)
    _gravity_into(topology, geometry, axis_W, origin_W, R_WB, p_WB, gravity, tau_g)
    mass, h, J = np.empty(nb), np.empty((nb, 3)), np.empty((nb, 3, 3))
    _inertias(geometry, R_WB, p_WB, mass, h, J)
    Vv, IVv = np.empty((nb, 6)), np.empty((nb, 6))
    _twists(topology, S, v, Vv, IVv, mass, h, J)
    A, F = np.empty((nb, 6)), np.empty((nb, 6))
    _bilinear_into(
        topology,
        S,
        mass,
        h,
        J,
        v,
        Vv,
        IVv,
        w,
        np.empty((nb, 6)),
        np.empty((nb, 6)),
        A,
        F,
        Cw,
    )
    # the composite inertias overwrite the bodies': last
    _mass_matrix_into(topology, S, mass, h, J, reflected, M)


@compiled
def gravity_into(q, topology, geometry, gravity, tau_g):
    """tau_g(q) alone (dynamics_into's, with its kinematics)."""
    nb = topology.shape[0]
    R_WB, p_WB = np.empty((nb, 3, 3)), np.empty((nb, 3))
    axis_W, origin_W, S = np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 6))
    _kinematics(q, topology, geometry, R_WB, p_WB, axis_W, origin_W, S)
    _gravity_into(topology, geometry, axis_W, origin_W, R_WB, p_WB, gravity, tau_g)


@compiled
def bias_into(q, v, topology, geometry, bodies, offsets, tau, accelerations):
    """C(q, v) v (tau, nv) and the points' Jdot v (accelerations, (count, d))."""
    nb = topology.shape[0]
    R_WB, p_WB = np.empty((nb, 3, 3)), np.empty((nb, 3))
    axis_W, origin_W, S = np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 6))
    _kinematics(q, topology, geometry, R_WB, p_WB, axis_W, origin_W, S)
    mass, h, J = np.empty(nb), np.empty((nb, 3)), np.empty((nb, 3, 3))
    _inertias(geometry, R_WB, p_WB, mass, h, J)
    Vv, IVv = np.empty((nb, 6)), np.empty((nb, 6))
    _twists(topology, S, v, Vv, IVv, mass, h, J)
    A, F = np.empty((nb, 6)), np.empty((nb, 6))
    _bias_into(topology, S, mass, h, J, v, Vv, IVv, A, F, tau)
    _point_accelerations_into(p_WB, R_WB, Vv, A, bodies, offsets, accelerations)


@compiled
def barrier_dynamics_into(
    q,
    v,
    topology,
    geometry,
    reflected,
    gravity,
    bodies,
    offsets,
    P,
    Jp,
    M,
    bias,
    tau_g,
    accelerations,
):
    """What the cbf_qp law's rows need, from one kinematics pass: the points'
    positions and Jacobians, M(q), C(q, v) v, tau_g(q) and the points'
    Jdot v (points_into's, dynamics_into's and bias_into's numbers)."""
    nb = topology.shape[0]
    R_WB, p_WB = np.empty((nb, 3, 3)), np.empty((nb, 3))
    axis_W, origin_W, S = np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 6))
    _kinematics(q, topology, geometry, R_WB, p_WB, axis_W, origin_W, S)
    _points_into(topology, p_WB, R_WB, axis_W, origin_W, bodies, offsets, P, Jp)
    _gravity_into(topology, geometry, axis_W, origin_W, R_WB, p_WB, gravity, tau_g)
    mass, h, J = np.empty(nb), np.empty((nb, 3)), np.empty((nb, 3, 3))
    _inertias(geometry, R_WB, p_WB, mass, h, J)
    Vv, IVv = np.empty((nb, 6)), np.empty((nb, 6))
    _twists(topology, S, v, Vv, IVv, mass, h, J)
    A, F = np.empty((nb, 6)), np.empty((nb, 6))
    _bias_into(topology, S, mass, h, J, v, Vv, IVv, A, F, bias)
    _point_accelerations_into(p_WB, R_WB, Vv, A, bodies, offsets, accelerations)
    # the composite inertias overwrite the bodies': last
    _mass_matrix_into(topology, S, mass, h, J, reflected, M)


@compiled
def stage_into(
    q, v, topology, geometry, reflected, gravity, bodies, offsets, P, Jp, M, C, tau_g
):
    """Everything of a controller stage in one call: the points' positions
    and Jacobians, M(q), the matrix C_s(q, v) (C_s w = B(v, w)) and tau_g."""
    nb = topology.shape[0]
    R_WB, p_WB = np.empty((nb, 3, 3)), np.empty((nb, 3))
    axis_W, origin_W, S = np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 6))
    _kinematics(q, topology, geometry, R_WB, p_WB, axis_W, origin_W, S)
    _points_into(topology, p_WB, R_WB, axis_W, origin_W, bodies, offsets, P, Jp)
    _gravity_into(topology, geometry, axis_W, origin_W, R_WB, p_WB, gravity, tau_g)
    mass, h, J = np.empty(nb), np.empty((nb, 3)), np.empty((nb, 3, 3))
    _inertias(geometry, R_WB, p_WB, mass, h, J)
    Vv, IVv = np.empty((nb, 6)), np.empty((nb, 6))
    _twists(topology, S, v, Vv, IVv, mass, h, J)
    _coriolis_matrix_into(topology, S, mass, h, J, v, Vv, IVv, C)
    _mass_matrix_into(topology, S, mass, h, J, reflected, M)


# --------------------------------------------------------------------------
# Reading the plant.


def _tree(plant: MultibodyPlant):
    """(reason, joints): why the plant is not covered (None if it is), and
    its joints in an order with every parent body before its child."""
    if not plant.is_finalized():
        raise ValueError("the plant must be finalized")
    if plant.num_constraints() > 0:
        return (
            f"the model has {plant.num_constraints()} constraint(s) (a closed "
            "loop or a coupler), which the chain model does not cover",
            None,
        )
    world = plant.world_body().index()
    inboard = {}
    children: dict = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        kind = joint.type_name()
        child = joint.child_body()
        if kind not in _KINDS:
            if joint.parent_body().index() == world and "floating" in kind:
                return (
                    f"body {child.name()!r} is free (Drake joins it to the world "
                    f"by a {kind} joint): a floating base is not covered",
                    None,
                )
            return (
                f"joint {joint.name()!r} is a {kind} joint; the chain model "
                "covers revolute, prismatic and fixed joints only",
                None,
            )
        if child.index() in inboard:
            return (
                f"body {child.name()!r} is the child of two joints (a closed "
                "loop), which the chain model does not cover",
                None,
            )
        inboard[child.index()] = joint
        children.setdefault(joint.parent_body().index(), []).append(joint)
    order, frontier = [], [world]
    while frontier:
        body = frontier.pop()
        for joint in children.get(body, ()):
            order.append(joint)
            frontier.append(joint.child_body().index())
    if len(order) != plant.num_bodies() - 1:
        return (
            "some bodies are not reached from the world through parent-to-child "
            "joints, which the chain model does not cover",
            None,
        )
    return None, order


def unsupported_reason(plant: MultibodyPlant) -> str | None:
    """Why :meth:`ChainModel.from_plant` refuses `plant` (one sentence), or
    None when the chain model covers it."""
    return _tree(plant)[0]


def _row_major(R) -> np.ndarray:
    return np.asarray(R.matrix(), dtype=float).reshape(9)


class ChainModel:
    """The compiled kinematics and dynamics of a plant's joint tree, and its
    points (the end effector and the collision spheres' centres).

    Build with :meth:`from_plant`. Every method takes float arrays q (and v,
    w) of the plant's order and returns new arrays (or, given `out`, writes
    into an earlier result); the numbers agree with the plant's to rounding
    (tests/test_chain_model.py). A model holds no state: copies of a system
    may share one.

    Attributes:
        body_names: the moving and welded bodies, in the order of
            :meth:`body_poses` (parents first; the world is not one).
        nv: the number of velocities (= positions).
        count: the number of points (1 + the spheres).
        dimension: d, the world coordinates the points keep.
        damping: the joints' viscous damping, shape (nv,) (not part of M or
            of the bias term).
        topology, geometry, reflected_inertia, gravity, point_bodies,
            point_offsets: the arrays the compiled functions take.
        barrier_arguments: those and dimension, as the barrier stages of
            systems/stage_kernel.py take them.
    """

    def __init__(
        self,
        *,
        body_names,
        topology,
        geometry,
        reflected_inertia,
        gravity,
        damping,
        point_bodies,
        point_offsets,
        dimension: int = 3,
    ):
        self.body_names = tuple(body_names)
        self.topology = np.ascontiguousarray(topology, dtype=np.int64)
        self.geometry = np.ascontiguousarray(geometry, dtype=float)
        self.reflected_inertia = np.ascontiguousarray(reflected_inertia, dtype=float)
        self.gravity = np.ascontiguousarray(gravity, dtype=float)
        self.damping = np.asarray(damping, dtype=float)
        self.point_bodies = np.ascontiguousarray(point_bodies, dtype=np.int64)
        self.point_offsets = np.ascontiguousarray(point_offsets, dtype=float)
        self.nv = self.reflected_inertia.size
        self.count = self.point_bodies.size
        self.dimension = int(dimension)
        if not 1 <= self.dimension <= 3:
            raise ValueError(f"dimension must be 1, 2 or 3, got {dimension}")
        # the barrier stages' chain arguments (stage_kernel), in their order;
        # stage_into takes them without the dimension
        self.barrier_arguments = (
            self.topology,
            self.geometry,
            self.reflected_inertia,
            self.gravity,
            self.point_bodies,
            self.point_offsets,
            self.dimension,
        )

    @classmethod
    def from_plant(
        cls,
        plant: MultibodyPlant,
        end_effector_frame: str,
        spheres=(),
        dimension: int = 3,
    ) -> "ChainModel":
        """The chain model of a finalized float plant.

        Args:
            plant: a finalized MultibodyPlant (float).
            end_effector_frame: the name of the frame whose origin is point 0.
            spheres: objects with ``.frame`` (a frame's name) and ``.offset``
                (a 3-vector in that frame), as navigation_function.
                CollisionSphere: points 1, 2, ...
            dimension: d, the world coordinates of the points to keep (the
                task space's; 3 keeps them all).

        Raises:
            UnsupportedModel: the plant is not a tree of revolute, prismatic
                and weld joints (see :func:`unsupported_reason`).
            ValueError: a point names a frame the plant does not have.
        """
        reason, joints = _tree(plant)
        if reason is not None:
            raise UnsupportedModel(reason)
        context = plant.CreateDefaultContext()
        world = plant.world_body().index()
        position = {}  # BodyIndex -> row
        topology = np.empty((len(joints), 3), dtype=np.int64)
        geometry = np.zeros((len(joints), _WIDTH))
        nv = plant.num_velocities()
        damping = np.zeros(nv)
        gravity_field = plant.gravity_field()
        for row, joint in enumerate(joints):
            parent = joint.parent_body().index()
            body = joint.child_body()
            position[body.index()] = row
            kind = _KINDS[joint.type_name()]
            X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
            X_BM = joint.frame_on_child().GetFixedPoseInBodyFrame()
            if kind == WELD:
                X_PF = X_PF.multiply(joint.X_FM())
                axis = np.zeros(3)
            elif kind == REVOLUTE:
                axis = joint.revolute_axis()
            else:
                axis = joint.translation_axis()
            X_MB = X_BM.inverse()
            dof = joint.velocity_start() if kind != WELD else -1
            if kind != WELD:
                if joint.position_start() != dof:
                    raise UnsupportedModel(
                        f"joint {joint.name()!r} has position index "
                        f"{joint.position_start()} but velocity index {dof}, "
                        "which the chain model does not cover"
                    )
                damping[dof] = joint.default_damping_vector()[0]
            topology[row] = (-1 if parent == world else position[parent], kind, dof)
            inertia = body.CalcSpatialInertiaInBodyFrame(context)
            com = inertia.get_com()
            central = inertia.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()
            g = geometry[row]
            g[_R_PF : _R_PF + 9] = _row_major(X_PF.rotation())
            g[_P_PF : _P_PF + 3] = X_PF.translation()
            g[_AXIS : _AXIS + 3] = axis
            g[_R_MB : _R_MB + 9] = _row_major(X_MB.rotation())
            g[_P_MB : _P_MB + 3] = X_MB.translation()
            g[_MASS] = inertia.get_mass()
            g[_COM : _COM + 3] = com
            g[_I_COM : _I_COM + 9] = central.reshape(9)
            g[_GRAVITY] = float(gravity_field.is_enabled(body.model_instance()))
        # Drake adds rotor_inertia * gear_ratio^2 to M's diagonal
        reflected = np.zeros(nv)
        for index in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(index)
            joint = actuator.joint()
            if joint.num_velocities() == 1:
                reflected[joint.velocity_start()] += actuator.calc_reflected_inertia(
                    context
                )
        bodies, offsets = [], []
        frames = [(end_effector_frame, np.zeros(3), "the end effector")]
        frames += [
            (sphere.frame, sphere.offset, f"collision sphere {j}")
            for j, sphere in enumerate(spheres)
        ]
        for name, offset, what in frames:
            if not plant.HasFrameNamed(name):
                raise ValueError(f"{what}: the model has no frame named {name!r}")
            frame = plant.GetFrameByName(name)
            X_BF = frame.GetFixedPoseInBodyFrame()
            offset = np.asarray(offset, dtype=float).reshape(3)
            bodies.append(position.get(frame.body().index(), -1))
            offsets.append(X_BF.multiply(offset))
        return cls(
            body_names=[plant.get_body(index).name() for index in position],
            topology=topology,
            geometry=geometry,
            reflected_inertia=reflected,
            gravity=gravity_field.gravity_vector(),
            damping=damping,
            point_bodies=np.array(bodies, dtype=np.int64),
            point_offsets=np.array(offsets).reshape(-1, 3),
            dimension=dimension,
        )

    # ----------------------------------------------------------------------

    def body_poses(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(R_WB, shape (nb, 3, 3); p_WB, shape (nb, 3)) of every body in
        :attr:`body_names` order."""
        nb = len(self.body_names)
        R_WB, p_WB = np.empty((nb, 3, 3)), np.empty((nb, 3))
        body_poses_into(_floats(q), self.topology, self.geometry, R_WB, p_WB)
        return R_WB, p_WB

    def positions_and_jacobians(self, q, out=None) -> tuple[np.ndarray, np.ndarray]:
        """(positions, shape (count, d); Jacobians, shape (count, d, nv)), as
        systems.kinematics.RobotPoints.positions_and_jacobians.

        `out`: an earlier result to write into (and return) instead of new
        arrays, which saves about 0.3 us a call; the earlier values are lost.
        """
        if out is None:
            P = np.empty((self.count, self.dimension))
            Jp = np.empty((self.count, self.dimension, self.nv))
        else:
            P, Jp = out
        points_into(
            _floats(q),
            self.topology,
            self.geometry,
            self.point_bodies,
            self.point_offsets,
            P,
            Jp,
        )
        return P, Jp

    def positions(self, q) -> np.ndarray:
        """The points' positions, shape (count, d)."""
        return self.positions_and_jacobians(q)[0]

    def dynamics(
        self, q, v, w=None, out=None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M(q), B(v, w), tau_g(q)) in one call; B(v, v) = C(q, v) v is the
        bias term (w = None), B(v, w) = (b(v + w) - b(v - w)) / 4. `out`: as
        for :meth:`positions_and_jacobians`."""
        nv = self.nv
        q, v = _floats(q), _floats(v)
        w = v if w is None else _floats(w)
        if out is None:
            M, Cw, tau_g = np.empty((nv, nv)), np.empty(nv), np.empty(nv)
        else:
            M, Cw, tau_g = out
        dynamics_into(
            q,
            v,
            w,
            self.topology,
            self.geometry,
            self.reflected_inertia,
            self.gravity,
            M,
            Cw,
            tau_g,
        )
        return M, Cw, tau_g

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), shape (nv, nv), as MultibodyPlant.CalcMassMatrix."""
        zero = np.zeros(self.nv)
        return self.dynamics(q, zero, zero)[0]

    def gravity_forces(self, q) -> np.ndarray:
        """tau_g(q), as MultibodyPlant.CalcGravityGeneralizedForces."""
        tau_g = np.empty(self.nv)
        gravity_into(_floats(q), self.topology, self.geometry, self.gravity, tau_g)
        return tau_g

    def coriolis_product(self, q, v, w) -> np.ndarray:
        """B(v, w) = (b(v + w) - b(v - w)) / 4 with b = CalcBiasTerm."""
        return self.dynamics(q, v, w)[1]

    def bias_term(self, q, v) -> np.ndarray:
        """C(q, v) v, as MultibodyPlant.CalcBiasTerm."""
        return self.bias_term_and_accelerations(q, v)[0]

    def bias_accelerations(self, q, v) -> np.ndarray:
        """Every point's Jdot v, shape (count, d), as RobotPoints.
        bias_accelerations (CalcBiasTranslationalAcceleration)."""
        return self.bias_term_and_accelerations(q, v)[1]

    def bias_term_and_accelerations(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """(C(q, v) v, shape (nv,); the points' Jdot v, shape (count, d))."""
        tau = np.empty(self.nv)
        accelerations = np.empty((self.count, self.dimension))
        bias_into(
            _floats(q),
            _floats(v),
            self.topology,
            self.geometry,
            self.point_bodies,
            self.point_offsets,
            tau,
            accelerations,
        )
        return tau, accelerations

    def coriolis_matrix(self, q, v) -> np.ndarray:
        """C_s(q, v), shape (nv, nv): C_s w = B(v, w), C_s v = C(q, v) v."""
        return self.stage(q, v).C

    def stage(self, q, v, out: ChainTerms | None = None) -> ChainTerms:
        """Points, Jacobians, M, C_s and tau_g at (q, v) in one compiled call.
        `out`: as for :meth:`positions_and_jacobians`."""
        nv, count, d = self.nv, self.count, self.dimension
        terms = out or ChainTerms(
            np.empty((count, d)),
            np.empty((count, d, nv)),
            np.empty((nv, nv)),
            np.empty((nv, nv)),
            np.empty(nv),
        )
        stage_into(_floats(q), _floats(v), *self.barrier_arguments[:-1], *terms)
        return terms


def _floats(x) -> np.ndarray:
    """x as a contiguous float64 array (no copy when it is one)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64)
