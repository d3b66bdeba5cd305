"""The path-tracking controller with obstacle avoidance of Sakurama & Nakano.

K. Sakurama and K. Nakano, "Path Tracking Control of Lagrange Systems with
Obstacle Avoidance", International Journal of Control, Automation, and
Systems. The paper is in ``../shared/paper``; PAPER_NOTES.md lists the
misprints corrected here.

The mathematics is in pure functions (:func:`beta`, :func:`path_rate`,
:func:`path_acceleration`, :func:`control_law`, :func:`generalized_force`)
that tests call without a diagram; the LeafSystem only reads its ports,
evaluates the plant model and calls them.

They run at every integrator stage on vectors of a few elements, where
numpy's fixed cost per operation dominates: they use ``a.dot(b)``, which
costs about half of ``a @ b`` on such arrays, and the LeafSystem computes
what one context needs once (see its docstring).
"""

import copy
import math
import sys
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from systems import float_kernel, stage_kernel
from systems.chain_model import _floats
from systems.coulomb_friction import coulomb_friction_force
from systems.kinematics import RobotPoints
from systems.navigation_function import (
    ShapeWorld,
    SphereWorld,
    navigation_value_and_gradients,
    quadratic_value_and_gradients,
    shape_navigation_value_and_gradients,
)
from systems.reference_path import CirclePath, PathPoint, ReferencePath, TaskSpacePath

LAWS = ("proposed", "naive", "quadratic")
"""proposed: (33); naive: rdot = v(r) with the navigation function (Section
4.1, the dashed curve of Fig. 3); quadratic: rdot = v(r) with U = ||qbar||^2,
the free-space tracking controller of Section 3.2."""

LOGGED_OUTPUTS = (
    "navigation_value",
    "path_parameter",
    "path_speed",
    "reference_state",
    "g",
)
"""The outputs that the port ``logged_outputs`` joins, in this order: one
Python output for a logger, where five would cost five calls into Python
per step (the diagram splits it with Drake's Demultiplexer)."""


def logged_output_sizes(nq: int, nv: int) -> tuple[int, ...]:
    """The sizes of LOGGED_OUTPUTS, in order: the parts of ``logged_outputs``."""
    return (1, 2, 1, nq + nv, 1)


@dataclass(frozen=True)
class ControllerParameters:
    """Design parameters of the controller (Section 5, eq. (35)).

    Attributes:
        law: one of :data:`LAWS`.
        kappa: exponent of the navigation function (26).
        lam: lambda, the scale of Psi.
        k: potential gain of Corollary 1 (W = k U).
        D1: damping gain of (19), shape (n, n).
        D2: the matrix of (28), with D + D1 > D2 > 0.
        gamma1, gamma2, gamma3, gamma4: the constants of (33)-(35).
        friction_coefficients: Coulomb friction per joint [N m] that the
            controller compensates (zero: no compensation).
        friction_smoothing_velocity: velocity scale of the smooth sign
            tanh(v / scale) [rad/s].
        continue_outside_F: where (26) is undefined (an integrator stage
            beyond the boundary of F, in the step that crosses it), use the
            boundary value W = k with no potential force instead of raising
            ValueError. For diagrams whose FreeSpaceMonitor's witness
            function localises the crossing, where (26) is defined (float
            only).
        chain_model: where the kinematics and the dynamics terms come
            from. ``"auto"``: the compiled model of the chain
            (systems.chain_model, equal to the plant's to about 1e-15) where
            it covers the model (float, a tree of revolute, prismatic and
            weld joints), else the plant's calls; True: the chain, or
            ValueError; False: the plant. AutoDiffXd always uses the plant.
    """

    law: str = "proposed"
    kappa: int = 8
    lam: float = 256.0
    k: float = 10.0
    D1: np.ndarray = field(default_factory=lambda: np.diag([60.0, 12.0]))
    D2: np.ndarray = field(default_factory=lambda: np.diag([30.0, 6.0]))
    gamma1: float = 1.0
    gamma2: float = 10.0
    gamma3: float = 0.8
    gamma4: float = 5.0
    friction_coefficients: np.ndarray = field(default_factory=lambda: np.zeros(2))
    friction_smoothing_velocity: float = 0.01
    continue_outside_F: bool = False
    chain_model: bool | str = "auto"

    def __post_init__(self):
        if self.law not in LAWS:
            raise ValueError(f"law must be one of {LAWS}, got {self.law!r}")
        if not any(self.chain_model is x for x in (True, False, "auto")) and not (
            self.chain_model == "auto"
        ):
            raise ValueError(
                f"chain_model must be True, False or 'auto', got {self.chain_model!r}"
            )

    @cached_property
    def compensates_friction(self) -> bool:
        """Whether any friction coefficient is non-zero."""
        return bool(np.any(self.friction_coefficients != 0.0))


class ControllerInputs(NamedTuple):
    """What the controller reads from a context.

    Attributes:
        t: time [s].
        q, v: the estimated joint positions and velocities, shape (n,).
        g, r: the continuous state.
        values: (t, g, r, q, v) as one tuple of floats, to recognise unchanged
            inputs; None for AutoDiffXd (it would miss the derivatives).
    """

    t: object
    q: np.ndarray
    v: np.ndarray
    g: object
    r: object
    values: tuple | None


_NO_INPUTS = ControllerInputs(None, None, None, None, None, None)


@dataclass
class ControlTerms:
    """Everything the controller computes at one context.

    Attributes:
        W: k U(qbar, phi(r)), the scaled potential.
        dW_dqbar, dW_dphi: its gradients, shape (n,).
        qbar, qbar_dot: tracking error q - phi(r) and its rate.
        rdot, rddot: the path parameter's rate and acceleration.
        gdot: the right-hand side of (28) (scaled by k, Corollary 1).
        phi, phi_dot, phi_ddot: the reference and its time derivatives.
        u: the generalized force (19).
        point: the path at the state r.
        inputs: the ControllerInputs these terms were computed from.
        factors: the factors of (33) (proposed law), kept for rddot.
    """

    W: object = 0.0
    dW_dqbar: np.ndarray = None
    dW_dphi: np.ndarray = None
    qbar: np.ndarray = None
    qbar_dot: np.ndarray = None
    rdot: object = 0.0
    rddot: object = 0.0
    gdot: object = 0.0
    phi: np.ndarray = None
    phi_dot: np.ndarray = None
    phi_ddot: np.ndarray = None
    u: np.ndarray = None
    point: PathPoint = None
    inputs: ControllerInputs = _NO_INPUTS
    factors: object = None


def beta(W, gamma4: float):
    """beta of (35) with Corollary 1 (W = kU), and its derivative.

    beta(W) = (W - gamma4)^2 / gamma4^2 for W < gamma4, else 0; it is C^1.

    Returns:
        (beta, dbeta/dW).
    """
    if W < gamma4:
        return (W - gamma4) ** 2 / gamma4**2, 2.0 * (W - gamma4) / gamma4**2
    return 0.0 * W, 0.0 * W


def path_rate(
    *, t, v, g, point: PathPoint, W, dW_dqbar, dW_dphi, qbar, params
) -> ControlTerms:
    """The path parameter's rate (33) and the g-dynamics (28).

    These are all the controller's time derivatives need; the input (19)
    also needs :func:`path_acceleration`. Corollary 1 is applied throughout:
    W = kU replaces U, k - g replaces 1 - g, and beta vanishes on [gamma4, k].

    proposed (33):
        rdot = v(r) beta(W) (1 - exp(-gamma1 t)) (k - g) / ((k - g) + gamma2 W^gamma3)
    naive and quadratic:
        rdot = v(r)
    g-dynamics (28):
        gdot = -qbar_dot^T D2 qbar_dot + dW/dphi . phi'(r) rdot

    Args:
        t: time [s].
        v: joint velocities qdot, shape (n,).
        g, point: the controller state g and the path at the state r.
        W, dW_dqbar, dW_dphi: the potential and its gradients at
            (qbar, phi(r)).
        qbar: q - phi(r).
        params: ControllerParameters.

    Returns:
        ControlTerms without rddot, phi_ddot and u.
    """
    p = params
    factors = None
    if p.law == "proposed":
        factors = _rate_factors(t=t, g=g, W=W, params=p)
        rdot = point.v * factors.b * factors.e * factors.h
    else:
        rdot = point.v
    phi_dot = point.dphi * rdot
    qbar_dot = v - phi_dot
    gdot = -qbar_dot.dot(p.D2.dot(qbar_dot)) + dW_dphi.dot(point.dphi) * rdot
    return ControlTerms(
        W=W,
        dW_dqbar=dW_dqbar,
        dW_dphi=dW_dphi,
        qbar=qbar,
        qbar_dot=qbar_dot,
        rdot=rdot,
        gdot=gdot,
        phi=point.phi,
        phi_dot=phi_dot,
        point=point,
        factors=factors,
    )


class _RateFactors(NamedTuple):
    """rdot = v(r) b e h of (33), and the slopes its time derivative needs.

    b = beta(W), e = 1 - exp(-gamma1 t), h = n / den with n = k - g and
    den = n + gamma2 W^gamma3; db = dbeta/dW, de = de/dt, w_pow = W^gamma3
    and w_pow_slope = d(W^gamma3)/dW.
    """

    b: object
    db: object
    e: object
    de: object
    n: object
    den: object
    h: object
    w_pow: object
    w_pow_slope: object


def _rate_factors(*, t, g, W, params) -> _RateFactors:
    p = params
    b, db = beta(W, p.gamma4)
    decay = math.exp(-p.gamma1 * t) if isinstance(t, float) else np.exp(-p.gamma1 * t)
    n = p.k - g
    if W > 0.0:
        w_pow = W**p.gamma3
        w_pow_slope = p.gamma3 * W ** (p.gamma3 - 1.0)
    else:
        # W^gamma3 ~ ||qbar||^(2 gamma3) has zero slope at qbar = 0 for
        # gamma3 > 1/2, and Wdot = 0 there.
        w_pow, w_pow_slope = 0.0 * W, 0.0 * W
    den = n + p.gamma2 * w_pow
    return _RateFactors(
        b=b,
        db=db,
        e=1.0 - decay,
        de=p.gamma1 * decay,
        n=n,
        den=den,
        h=n / den if den > 0.0 else 0.0 * den,
        w_pow=w_pow,
        w_pow_slope=w_pow_slope,
    )


def path_acceleration(*, t, g, point: PathPoint, terms: ControlTerms, params):
    """rddot, the exact time derivative of rdot along solutions.

    (33) depends on (q, r, g, t) only, and gdot and Wdot on qbar_dot = qdot -
    phi' rdot, so rddot is a function of the state (no algebraic loop;
    PAPER_NOTES.md):

        Wdot = dW/dqbar . qbar_dot + dW/dphi . phi' rdot
        rddot = v' rdot b e h + v b' Wdot e h + v b e' h + v b e h'

    with the factors of :func:`path_rate`, and rddot = v'(r) rdot for the
    naive and quadratic laws.

    Args:
        t, g, point: time, the state g and the path at the state r.
        terms: the result of :func:`path_rate` at this state.
        params: ControllerParameters.
    """
    p = params
    rdot = terms.rdot
    if p.law != "proposed":
        return point.dv * rdot
    f = terms.factors or _rate_factors(t=t, g=g, W=terms.W, params=p)
    a, da = point.v, point.dv
    W_dot = terms.dW_dqbar.dot(terms.qbar_dot) + terms.dW_dphi.dot(point.dphi) * rdot
    if f.den > 0.0:
        n_dot = -terms.gdot
        P_dot = p.gamma2 * f.w_pow_slope * W_dot
        h_dot = (n_dot * p.gamma2 * f.w_pow - f.n * P_dot) / f.den**2
    else:
        h_dot = 0.0 * f.den
    return (
        da * rdot * f.b * f.e * f.h
        + a * f.db * W_dot * f.e * f.h
        + a * f.b * f.de * f.h
        + a * f.b * f.e * h_dot
    )


def control_law(
    *, t, v, g, point: PathPoint, W, dW_dqbar, dW_dphi, qbar, params
) -> ControlTerms:
    """The path-parameter law and the g-dynamics, without the plant terms.

    :func:`path_rate` (rdot (33), gdot (28)) followed by
    :func:`path_acceleration` (rddot) and the reference's acceleration

        phi_ddot = phi''(r) rdot^2 + phi'(r) rddot

    Args:
        t: time [s].
        v: joint velocities qdot, shape (n,).
        g, point: the controller state g and the path at the state r.
        W, dW_dqbar, dW_dphi: the potential and its gradients at
            (qbar, phi(r)).
        qbar: q - phi(r).
        params: ControllerParameters.

    Returns:
        ControlTerms with every field but u.
    """
    terms = path_rate(
        t=t,
        v=v,
        g=g,
        point=point,
        W=W,
        dW_dqbar=dW_dqbar,
        dW_dphi=dW_dphi,
        qbar=qbar,
        params=params,
    )
    return _with_acceleration(t=t, g=g, point=point, terms=terms, params=params)


def _with_acceleration(*, t, g, point, terms, params) -> ControlTerms:
    """A copy of `terms` (from path_rate) with rddot and phi_ddot filled in."""
    rddot = path_acceleration(t=t, g=g, point=point, terms=terms, params=params)
    result = copy.copy(terms)
    result.rddot = rddot
    result.phi_ddot = point.ddphi * terms.rdot**2 + point.dphi * rddot
    return result


def generalized_force(*, M, C_phi_dot, D, v, terms: ControlTerms, params, tau_g=None):
    """The input (19), with the sign of the D term corrected, plus gravity and
    friction compensation.

        u = M(q) phi_ddot + C(qdot, q) phi_dot + D phi_dot
            - dW/dqbar^T - D1 qbar_dot - tau_g(q) + c tanh(qdot / v_s)

    The paper prints "- D phi_dot"; only "+ D phi_dot" turns (1) into the
    error system (20) (PAPER_NOTES.md). (1) has no gravity term, "because it
    can be cancelled by a suitable additional input": that input is -tau_g(q),
    with tau_g the plant's generalized gravity force (zero for the paper's
    horizontal arm). The last term compensates Coulomb friction (Section 5)
    and is zero unless coefficients are given.
    """
    if M.dtype == np.float64:
        u = float_kernel.force(
            M,
            C_phi_dot,
            D,
            params.D1,
            terms.phi_dot,
            terms.phi_ddot,
            terms.dW_dqbar,
            terms.qbar_dot,
        )
    else:
        u = (
            M.dot(terms.phi_ddot)
            + C_phi_dot
            + D.dot(terms.phi_dot)
            - terms.dW_dqbar
            - params.D1.dot(terms.qbar_dot)
        )
    if tau_g is not None:
        u = u - tau_g
    if params.compensates_friction:
        u = u - coulomb_friction_force(
            v, params.friction_coefficients, params.friction_smoothing_velocity
        )
    return u


def joint_damping(plant: MultibodyPlant) -> np.ndarray:
    """The diagonal damping matrix D of (1), read from the plant's joints."""
    damping = np.zeros(plant.num_velocities())
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities() > 0:
            start = joint.velocity_start()
            damping[start : start + joint.num_velocities()] = (
                joint.default_damping_vector()
            )
    return np.diag(damping)


def has_gravity_forces(plant: MultibodyPlant, samples: int = 8) -> bool:
    """Whether gravity does work on the model (tau_g(q) != 0 somewhere).

    Checked at q = 0 and at seeded random configurations: a planar arm in the
    horizontal plane and a mobile base have tau_g = 0 identically, and the
    controller then skips the call.
    """
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for i in range(samples):
        q = (
            np.zeros(plant.num_positions())
            if i == 0
            else rng.uniform(-np.pi, np.pi, plant.num_positions())
        )
        plant.SetPositions(context, q)
        if np.any(plant.CalcGravityGeneralizedForces(context) != 0.0):
            return True
    return False


def _terms_from_kernel(results, point) -> ControlTerms | None:
    """ControlTerms from float_kernel's (ok, W, rdot, ...) tuple, or None."""
    (
        ok,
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
    if not ok:
        return None
    return ControlTerms(
        W=W,
        dW_dqbar=dW_dqbar,
        dW_dphi=dW_dphi,
        qbar=qbar,
        qbar_dot=qbar_dot,
        rdot=rdot,
        rddot=rddot,
        gdot=gdot,
        phi=point.phi,
        phi_dot=phi_dot,
        phi_ddot=phi_ddot,
        point=point,
    )


_NO_SPHERES = SphereWorld.make([0.0, 0.0], 1.0, np.zeros((0, 2)), [])
"""A world without obstacles, for the kernel's arguments where no factor is read."""


def _kernel_arguments(world: SphereWorld, params: ControllerParameters) -> tuple:
    """The arguments of float_kernel.rate_and_acceleration after p and J."""
    from systems.navigation_function import _NEAR_BOUNDARY

    p = params
    return (
        np.ascontiguousarray(world.centers),
        np.ascontiguousarray(world.signs),
        np.ascontiguousarray(world.radii**2),
        # below this the O_i are evaluated exactly, by the general code
        # (navigation_function._refine_near_boundary)
        10.0 * _NEAR_BOUNDARY * world.boundary_radius**2,
        float_kernel.LAW_CODES[p.law],
        float(p.kappa),
        float(p.lam),
        float(p.k),
        float(p.gamma1),
        float(p.gamma2),
        float(p.gamma3),
        float(p.gamma4),
        np.ascontiguousarray(p.D2, dtype=float),
    )


class _StageArguments(NamedTuple):
    """What the controller passes to a systems/stage_kernel.py function."""

    function: object  # sphere_stage or pairs_stage
    path_kind: int
    path_constants: np.ndarray
    no_point: tuple  # the given point's arguments when the kernel computes it
    arguments: tuple  # the chain's and the world's, after the point
    size: int  # stage_kernel.rate_layout(n)
    points_shape: tuple  # (the chain's points, d)
    jacobians_shape: tuple  # (the chain's points, d, n)
    force_arguments: tuple  # reflected inertia, gravity, D, D1, with_gravity
    friction: tuple  # coefficients, smoothing velocity, whether compensated


def _stage_arguments(
    path, chain, kernel_arguments, pair_arguments, D, D1, with_gravity, params
) -> _StageArguments:
    """The stage kernel's arguments for this path, chain and world."""
    n = chain.nv
    table = path.table_constants() if isinstance(path, TaskSpacePath) else None
    if type(path) is CirclePath:
        kind = stage_kernel.TWO_LINK_CIRCLE
        constants = np.array([float(c) for c in path._point_constants])
    elif table is not None:
        kind, constants = stage_kernel.TABLE, table
    else:
        kind, constants = stage_kernel.GIVEN_POINT, np.zeros(0)
    chain_arguments = (
        chain.topology,
        chain.geometry,
        chain.point_bodies,
        chain.point_offsets,
        chain.dimension,
    )
    if pair_arguments is not None:
        function, world_arguments = stage_kernel.pairs_stage, pair_arguments
    else:
        function, world_arguments = stage_kernel.sphere_stage, kernel_arguments
    return _StageArguments(
        function=function,
        path_kind=kind,
        path_constants=constants,
        no_point=(np.zeros(n), np.zeros(n), np.zeros(n), 0.0, 0.0),
        arguments=(*chain_arguments, *world_arguments),
        size=stage_kernel.rate_layout(n),
        points_shape=(chain.count, chain.dimension),
        jacobians_shape=(chain.count, chain.dimension, n),
        force_arguments=(chain.reflected_inertia, chain.gravity, D, D1, with_gravity),
        friction=(
            _floats(params.friction_coefficients),
            float(params.friction_smoothing_velocity),
            bool(params.compensates_friction),
        ),
    )


class _StageValues:
    """A context's terms for T = float, in arrays the compiled stage writes.

    One array holds, in order, the rate terms (stage_kernel.rate_layout), u,
    the time derivatives (gdot, rdot), the output path_parameter (r, rdot)
    and the output reference_state (phi, phi_dot); the attributes are views
    of it, made once, so that an evaluation slices nothing. `memory` holds
    the inputs they were computed from (stage_kernel.remember_inputs).
    Where the plant path computed the rate terms, u waits for the first
    reader (`pending`): behind a zero-order hold the force is read once per
    sample period, the derivatives at every stage.
    """

    def __init__(self, n: int):
        self.n = n
        size = stage_kernel.rate_layout(n)
        self.array = np.zeros(size + 3 * n + 4)
        self.memory = np.zeros(stage_kernel.memory_layout(n))
        a, ends = self.array, np.cumsum([size, n, 2, 2, 2 * n])
        self.rate, self.u = a[: ends[0]], a[ends[0] : ends[1]]
        self.derivatives = a[ends[1] : ends[2]]
        self.path_parameter = a[ends[2] : ends[3]]
        self.reference_state = a[ends[3] : ends[4]]
        self.navigation_value = a[0:1]
        self.path_speed = a[4:5]
        self.pending = None  # (ControlTerms, q, v) whose u is not computed
        self.terms = None  # EvalControlTerms' result, until the next inputs
        self.filtered = None  # a subclass's filtered force, likewise
        self.compiled = False  # the compiled stage computed them to the end

    def __deepcopy__(self, memo):
        # a context's clone: new views of a copied array
        other = _StageValues(self.n)
        other.array[:] = self.array
        other.memory[:] = self.memory
        other.pending, other.terms = self.pending, self.terms
        other.filtered, other.compiled = self.filtered, self.compiled
        return other

    def write(self, terms: "ControlTerms", r) -> None:
        """terms (the plant path's: every field but u) into the arrays."""
        a, n = self.rate, self.n
        point = terms.point
        a[: stage_kernel.SCALARS] = (
            terms.W,
            terms.rdot,
            terms.gdot,
            terms.rddot,
            point.v,
            point.dv,
        )
        blocks = a[stage_kernel.SCALARS :].reshape(stage_kernel.BLOCKS, n)
        for i, block in enumerate(
            (
                point.phi,
                point.dphi,
                point.ddphi,
                terms.qbar,
                terms.dW_dqbar,
                terms.dW_dphi,
                terms.qbar_dot,
                terms.phi_dot,
                terms.phi_ddot,
            )
        ):
            blocks[i] = block
        self.derivatives[:] = (terms.gdot, terms.rdot)
        self.path_parameter[:] = (r, terms.rdot)
        self.reference_state[:n] = point.phi
        self.reference_state[n:] = terms.phi_dot

    def control_terms(self) -> "ControlTerms":
        """The terms as a ControlTerms of copies (u computed)."""
        n, memory = self.n, self.memory
        a = self.rate
        W, rdot, gdot, rddot, path_v, path_dv = a[: stage_kernel.SCALARS].tolist()
        blocks = a[stage_kernel.SCALARS :].reshape(stage_kernel.BLOCKS, n).copy()
        point = PathPoint(
            phi=blocks[0], dphi=blocks[1], ddphi=blocks[2], v=path_v, dv=path_dv
        )
        t, g, r = memory[1:4].tolist()
        x = memory[4:].copy()
        return ControlTerms(
            W=W,
            dW_dqbar=blocks[4],
            dW_dphi=blocks[5],
            qbar=blocks[3],
            qbar_dot=blocks[6],
            rdot=rdot,
            rddot=rddot,
            gdot=gdot,
            phi=point.phi,
            phi_dot=blocks[7],
            phi_ddot=blocks[8],
            u=self.u.copy(),
            point=point,
            inputs=ControllerInputs(t, x[:n], x[n:], g, r, (t, g, r, *x.tolist())),
        )


# The scope given: otherwise pydrake finds this module with inspect.stack(),
# which reads every frame's source (about 13 ms at import).
@TemplateSystem.define(
    "PathTrackingController_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__]
)
def PathTrackingController_(T):
    class Impl(LeafSystem_[T]):
        """Path tracking with obstacle avoidance (Sakurama & Nakano, Theorem 1).

        K. Sakurama and K. Nakano, "Path Tracking Control of Lagrange Systems
        with Obstacle Avoidance", International Journal of Control,
        Automation, and Systems.

        .. pydrake_system::

            name: PathTrackingController
            input_ports:
            - estimated_state
            output_ports:
            - generalized_force
            - navigation_value
            - path_parameter
            - path_speed
            - reference_state
            - g
            - logged_outputs

        The continuous state is exactly (g, r). With qbar = q - phi(r) and
        W = k U(qbar, phi(r)) the navigation function (26) scaled by k
        (Corollary 1), the output is the input (19), sign corrected, plus the
        gravity compensation -tau_g(q) that (1) presumes:

            u = M(q) phi_ddot + C(qdot, q) phi_dot + D phi_dot
                - dW/dqbar^T - D1 qbar_dot - tau_g(q)               (19)
            phi_dot = phi'(r) rdot,  phi_ddot = phi''(r) rdot^2 + phi'(r) rddot
            gdot = -qbar_dot^T D2 qbar_dot + dW/dphi phi'(r) rdot   (28)
            rdot = v(r) beta(W) (1 - e^(-gamma1 t)) (k - g)
                   / ((k - g) + gamma2 W^gamma3)                    (33)
            beta(W) = (W - gamma4)^2 / gamma4^2 for W < gamma4, else 0   (35)

        with g(0) = W(0) and rddot the exact time derivative of (33). The
        ``naive`` law replaces (33) by rdot = v(r) (Section 4.1), the
        ``quadratic`` law also replaces U by ||qbar||^2 (Section 3.2). A path
        with v = 0 gives the point-to-point controller (12).

        M(q) and C(qdot, q) phi_dot come from the controller's own copy of
        the plant: C(q, v) w = (b(v + w) - b(v - w)) / 4 with b(v) =
        CalcBiasTerm at velocity v (the polarization identity; b is a
        quadratic form in v). D is read from the plant's joint damping.

        Two cache entries, both depending on time, the input and the state,
        hold what one context needs. The rate terms (:func:`path_rate`: the
        navigation function and its gradients, rdot, gdot) serve the time
        derivatives and every output but generalized_force. The control
        terms add what only the force needs (M, the bias terms, rddot, u):
        behind a zero-order hold they are computed once per sample period,
        not at every integrator stage. For T = float both keep their value
        when the inputs are unchanged in value (see _calc_rate_terms).

        Ports:
            estimated_state: (q, qdot), nq + nv.
            generalized_force: u of (1), nv.
            navigation_value: W = k U, 1.
            path_parameter: (r, rdot), 2.
            path_speed: v(r), the assigned path rate at the state r, 1.
            reference_state: (phi(r), phi'(r) rdot), nq + nv.
            g: the state g of (28), 1.
        """

        def _construct(
            self,
            plant: MultibodyPlant,
            end_effector_frame: str,
            path: ReferencePath,
            world: SphereWorld | ShapeWorld,
            params: ControllerParameters,
            default_state=None,
            converter=None,
        ):
            """
            Args:
                plant: the finalized plant of the arm (double); the controller
                    keeps its own copy at scalar type T.
                end_effector_frame: name of the frame whose origin is E.
                path: the reference path.
                world: the workspace F, in the task-space plane (X, Y, ...):
                    a SphereWorld (the end effector among spheres), or a
                    ShapeWorld (collision spheres on the links, shapes other
                    than spheres), whose Psi has a factor for every (point,
                    shape) pair. A ShapeWorld that is a SphereWorld is used
                    as one, with the same numbers.
                params: the controller's design parameters.
                default_state: (g, r) of the default context (a scenario's
                    start, so that tools beginning from CreateDefaultContext
                    start where a simulation does); default (0, 0).
            """
            LeafSystem_[T].__init__(self, converter)
            nq, nv = plant.num_positions(), plant.num_velocities()
            if nq != nv:
                raise ValueError(
                    "the controller needs qdot = v (revolute or prismatic joints)"
                )
            self._init_args = (
                plant,
                end_effector_frame,
                path,
                world,
                params,
                default_state,
            )
            self._plant = plant.Clone() if T is float else plant.ToScalarType[T]()
            self._plant_context = self._plant.CreateDefaultContext()
            self._plant_positions = None  # q in _plant_context, see _set_positions
            # Counts, for tests and the benchmark: q written into _plant_context
            # (each a kinematics update), and rate terms computed afresh.
            self.kinematics_updates = 0
            self.rate_term_computations = 0
            self._end_effector = self._plant.GetFrameByName(end_effector_frame)
            self._origin = np.zeros(3)  # E is the frame's origin
            self._world_frame = self._plant.world_frame()
            self._path = path
            self._points = None  # RobotPoints of a ShapeWorld, see _potential_at
            self._points_memo = (None, None)  # see _points_and_jacobians
            if isinstance(world, ShapeWorld):
                if world.sphere_world is not None:
                    world = world.sphere_world
                else:
                    self._points = RobotPoints(
                        self._plant, end_effector_frame, world.spheres, world.dimension
                    )
            self._world = world
            self._params = params
            self._nq = nq
            self._dimension = world.boundary_center.size
            self._D = joint_damping(plant)
            self._D1 = _floats(params.D1)
            self._has_gravity = has_gravity_forces(plant)
            kernel = T is float
            self._chain = None
            if kernel and params.chain_model in (True, "auto"):
                from systems.chain_model import ChainModel, UnsupportedModel

                try:
                    self._chain = ChainModel.from_plant(
                        self._plant,
                        end_effector_frame,
                        world.spheres if self._points is not None else (),
                        self._dimension,
                    )
                except UnsupportedModel as error:
                    if params.chain_model is True:
                        raise ValueError(
                            "chain_model is True, but the compiled chain model "
                            f"does not cover this model: {error}"
                        ) from None
                    self._chain = None  # the plant serves
            self._kernel_arguments = None
            self._pair_kernel_arguments = None
            if kernel and self._points is None:
                self._kernel_arguments = _kernel_arguments(world, params)
            elif kernel and params.law != "quadratic":
                self._pair_kernel_arguments = (
                    *float_kernel.pair_arrays(world),
                    *float_kernel.limit_arrays(world),
                    *_kernel_arguments(_NO_SPHERES, params)[4:],
                )
            elif kernel:
                # the quadratic law reads no factor: an empty world serves
                self._kernel_arguments = _kernel_arguments(_NO_SPHERES, params)
            # potential() through the compiled kernels (the generic code
            # serves where they decline, and AutoDiffXd)
            self._potential_arguments = None
            if kernel and self._points is not None:
                self._potential_arguments = (
                    float_kernel.pair_arrays(world),
                    float_kernel.limit_arrays(world),
                )

            # With the chain model a stage is one compiled call
            # (systems/stage_kernel.py), bit for bit the step-by-step chain
            # path below, which serves where it declines.
            self._stage = None
            # the chain's points and Jacobians at q = _kept_q[1:] (when
            # _kept_q[0] = 1), shared by the stages and robot_points
            self._kept_q = np.zeros(1 + nq)
            if self._chain is not None:
                self._stage = _stage_arguments(
                    path,
                    self._chain,
                    self._kernel_arguments,
                    self._pair_kernel_arguments,
                    self._D,
                    self._D1,
                    self._has_gravity,
                    params,
                )
                self._P = np.empty(self._stage.points_shape)
                self._Jp = np.empty(self._stage.jacobians_shape)
            # the quadratic law has no use for f(q) and df/dq
            self._no_kinematics = (
                np.zeros(self._dimension),
                np.zeros((self._dimension, nq)),
            )
            self._state_port = self.DeclareVectorInputPort("estimated_state", nq + nv)
            # (g, r)
            if default_state is None:
                self.DeclareContinuousState(2)
            else:
                values = [T(float(x)) for x in default_state]
                self.DeclareContinuousState(BasicVector_[T](values), 0, 0, 2)
            inputs = {self.time_ticket(), self._state_port.ticket(), self.xc_ticket()}
            if T is float:
                # one cache entry: every term, in arrays (see _StageValues)
                self._values = self.DeclareCacheEntry(
                    description="controller terms",
                    value_producer=ValueProducer(
                        allocate=lambda: AbstractValue.Make(_StageValues(nq)),
                        calc=self._calc_values,
                    ),
                    prerequisites_of_calc=inputs,
                )
                tickets = {self._values.ticket()}
                self.DeclareVectorOutputPort(
                    "generalized_force", nv, self._float_force, tickets
                )
                for name, size in (
                    ("navigation_value", 1),
                    ("path_parameter", 2),
                    ("path_speed", 1),
                    ("reference_state", nq + nv),
                ):
                    self.DeclareVectorOutputPort(
                        name, size, self._float_output(name), tickets
                    )
                self.DeclareVectorOutputPort("g", 1, self._calc_g, {self.xc_ticket()})
                self.DeclareVectorOutputPort(
                    "logged_outputs",
                    sum(logged_output_sizes(nq, nv)),
                    self._calc_float_logged,
                    tickets | {self.xc_ticket()},
                )
                return
            self._rate_terms = self.DeclareCacheEntry(
                description="path rate terms",
                value_producer=ValueProducer(
                    allocate=lambda: AbstractValue.Make(ControlTerms()),
                    calc=self._calc_rate_terms,
                ),
                prerequisites_of_calc=inputs,
            )
            self._terms = self.DeclareCacheEntry(
                description="control terms",
                value_producer=ValueProducer(
                    allocate=lambda: AbstractValue.Make(ControlTerms()),
                    calc=self._calc_terms,
                ),
                prerequisites_of_calc=inputs | {self._rate_terms.ticket()},
            )
            rate_ticket = {self._rate_terms.ticket()}
            self.DeclareVectorOutputPort(
                "generalized_force", nv, self._calc_force, {self._terms.ticket()}
            )
            self.DeclareVectorOutputPort(
                "navigation_value", 1, self._calc_navigation_value, rate_ticket
            )
            self.DeclareVectorOutputPort(
                "path_parameter", 2, self._calc_path_parameter, rate_ticket
            )
            self.DeclareVectorOutputPort(
                "path_speed", 1, self._calc_path_speed, rate_ticket
            )
            self.DeclareVectorOutputPort(
                "reference_state", nq + nv, self._calc_reference_state, rate_ticket
            )
            self.DeclareVectorOutputPort("g", 1, self._calc_g, {self.xc_ticket()})
            self.DeclareVectorOutputPort(
                "logged_outputs",
                sum(logged_output_sizes(nq, nv)),
                self._calc_logged,
                rate_ticket | {self.xc_ticket()},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init_args, converter=converter)

        @property
        def path(self) -> ReferencePath:
            return self._path

        @property
        def world(self) -> SphereWorld | ShapeWorld:
            return self._world

        @property
        def params(self) -> ControllerParameters:
            return self._params

        @property
        def uses_chain_model(self) -> bool:
            """Whether the terms come from the compiled chain model (else
            from the plant's calls)."""
            return self._chain is not None

        def EvalControlTerms(self, context) -> ControlTerms:
            """The ControlTerms (rddot, gdot, qbar, ..., u) at `context`: the
            same object while the inputs keep their values."""
            if T is not float:
                return self._terms.Eval(context)
            values = self._values.Eval(context)
            if values.terms is None:
                self._complete_force(values)
                values.terms = values.control_terms()
            return values.terms

        def potential(self, q, r):
            """(W, dW/dqbar, dW/dphi, point) at joint position q and path r."""
            q = np.asarray(q)
            point = self._path.evaluate(r)
            return (*self._potential_at(q, q - point.phi), point)

        def _potential_at(self, q, qbar):
            """(W, dW/dqbar, dW/dphi) at q, with qbar = q - phi(r)."""
            p = self._params
            if p.law == "quadratic":
                return quadratic_value_and_gradients(qbar, k=p.k)
            try:
                if self._points is not None:
                    points, jacobians = self._points_and_jacobians(q)
                    if self._potential_arguments is not None:
                        pairs, limits = self._potential_arguments
                        ok, W, dW_dqbar, dW_dphi = float_kernel.pairs_interior(
                            qbar,
                            points,
                            jacobians,
                            *pairs,
                            q,
                            *limits,
                            float(p.kappa),
                            p.lam,
                            p.k,
                        )
                        if ok:
                            return W, dW_dqbar, dW_dphi
                    return shape_navigation_value_and_gradients(
                        qbar,
                        points,
                        jacobians,
                        self._world,
                        kappa=p.kappa,
                        lam=p.lam,
                        k=p.k,
                        q=q,
                    )
                p_WE, J_WE = self._task_kinematics(q)
                if self._kernel_arguments is not None:
                    centers, signs, squared_radii, near = self._kernel_arguments[:4]
                    ok, W, dW_dqbar, dW_dphi = float_kernel.navigation_interior(
                        _floats(qbar),
                        _floats(p_WE),
                        np.ascontiguousarray(J_WE, dtype=float),
                        centers,
                        signs,
                        squared_radii,
                        float(p.kappa),
                        p.lam,
                        p.k,
                        near,
                    )
                    if ok:
                        return W, dW_dqbar, dW_dphi
                return navigation_value_and_gradients(
                    qbar, p_WE, J_WE, self._world, kappa=p.kappa, lam=p.lam, k=p.k
                )
            except ValueError:
                if T is not float or not p.continue_outside_F:
                    raise
                zero = np.zeros_like(qbar)
                return p.k, zero, zero.copy()

        def _points_and_jacobians(self, q):
            """The guarded points at q and their Jacobians (ShapeWorld), from
            the plant; the same arrays again while q stays (T = float: a
            search over r at one q, as the start's, computes them once)."""
            self._set_positions(q)
            key = self._plant_positions  # a new list whenever q changes
            if T is float and self._points_memo[0] is key is not None:
                return self._points_memo[1]
            result = self._points.positions_and_jacobians(self._plant_context)
            self._points_memo = (key, result)
            return result

        def _task_kinematics(self, q):
            """(p_WE, J_WE): the task point f(q), shape (d,), and df/dq, (d, n),
            from the plant."""
            plant, context = self._plant, self._plant_context
            self._set_positions(q)
            world_frame, origin, d = self._world_frame, self._origin, self._dimension
            p_WE = plant.CalcPointsPositions(
                context, self._end_effector, origin, world_frame
            )[:d, 0]
            J_WE = plant.CalcJacobianTranslationalVelocity(
                context,
                JacobianWrtVariable.kV,
                self._end_effector,
                origin,
                world_frame,
                world_frame,
            )[:d]
            return p_WE, J_WE

        def _kernel_rate_terms(self, t, q, v, g, point) -> ControlTerms | None:
            """The rate terms, with rddot and phi_ddot, from the compiled kernel.

            None where the kernel declines (outside the interior of F, at
            qbar = 0, near a circle): the general code serves there.
            """
            if self._pair_kernel_arguments is not None:
                points, jacobians = self._points_and_jacobians(q)
                results = float_kernel.pairs_rate_and_acceleration(
                    t,
                    q,
                    v,
                    g,
                    point.phi,
                    point.dphi,
                    point.ddphi,
                    float(point.v),
                    float(point.dv),
                    points,
                    jacobians,
                    *self._pair_kernel_arguments,
                )
                return _terms_from_kernel(results, point)
            if self._params.law == "quadratic":
                p_WE, J_WE = self._no_kinematics
            else:
                p_WE, J_WE = self._task_kinematics(q)
            results = float_kernel.rate_and_acceleration(
                t,
                q,
                v,
                g,
                point.phi,
                point.dphi,
                point.ddphi,
                float(point.v),
                float(point.dv),
                p_WE,
                J_WE,
                *self._kernel_arguments,
            )
            return _terms_from_kernel(results, point)

        def _calc_values(self, context, abstract_value):
            """T = float: the stage's one compiled call (the chain), or the
            plant path where it declines or the chain does not serve."""
            values = abstract_value.get_value()
            t = context.get_time()
            x = self._state_port.Eval(context)
            state = context.get_continuous_state_vector().CopyToVector()
            stage = self._stage
            if stage is None or stage.path_kind == stage_kernel.GIVEN_POINT:
                # the path is evaluated in Python: first whether it must be
                code = stage_kernel.remember_inputs(t, x, state, values.memory)
                if code == stage_kernel.UNCHANGED:
                    return
                if code == stage_kernel.NOT_FINITE:
                    self._refuse_inputs(t, x, state)
            if stage is not None:
                if stage.path_kind == stage_kernel.GIVEN_POINT:
                    point = self._path.evaluate(float(state[1]))
                    given = (
                        _floats(point.phi),
                        _floats(point.dphi),
                        _floats(point.ddphi),
                        float(point.v),
                        float(point.dv),
                    )
                    check = False
                else:
                    given, check = stage.no_point, True
                code, computed = stage.function(
                    t,
                    x,
                    state,
                    values.memory,
                    check,
                    self._kept_q,
                    stage.path_kind,
                    stage.path_constants,
                    *given,
                    *stage.arguments,
                    self._P,
                    self._Jp,
                    values.rate,
                    stage.force_arguments,
                    values.u,
                    values.derivatives,
                    values.path_parameter,
                    values.reference_state,
                    stage.friction,
                )
                if code == stage_kernel.UNCHANGED:
                    return
                if code == stage_kernel.NOT_FINITE:
                    self._refuse_inputs(t, x, state)
                self.kinematics_updates += computed
            self.rate_term_computations += 1
            values.terms = values.filtered = None
            values.compiled = stage is not None and code == stage_kernel.OK
            if values.compiled:
                values.pending = None
                return
            try:
                self._plant_values(values, t, x, state)
            except BaseException:
                values.memory[0] = 0.0  # nothing valid for these inputs
                raise

        def _refuse_inputs(self, t, x, state):
            # The plant model asserts (and aborts the process) on non-finite
            # positions or velocities: fail here, in Python.
            raise ValueError(
                f"non-finite controller input at t = {t:.6g} s: "
                f"estimated_state = {x.tolist()}, (g, r) = "
                f"({state[0]}, {state[1]})"
            )

        def _plant_values(self, values, t, x, state) -> None:
            """The terms on the plant path (float): the kernel on the plant's
            kinematics, or the generic code where it declines; u waits."""
            q, v = x[: self._nq], x[self._nq :]
            g, r = state.tolist()
            point = self._path.evaluate(r)
            terms = self._kernel_rate_terms(t, q, v, g, point)
            if terms is None:
                terms = _with_acceleration(
                    t=t,
                    g=g,
                    point=point,
                    terms=self._generic_rate_terms(t, q, v, g, point),
                    params=self._params,
                )
            values.write(terms, r)
            values.pending = (terms, q, v)

        def _generic_rate_terms(self, t, q, v, g, point) -> ControlTerms:
            """path_rate with the generic potential on the plant (float or
            AutoDiffXd)."""
            qbar = q - point.phi
            W, dW_dqbar, dW_dphi = self._potential_at(q, qbar)
            return path_rate(
                t=t,
                v=v,
                g=g,
                point=point,
                W=W,
                dW_dqbar=dW_dqbar,
                dW_dphi=dW_dphi,
                qbar=qbar,
                params=self._params,
            )

        def _complete_force(self, values) -> None:
            """u of the plant path's pending terms, from the plant."""
            if values.pending is None:
                return
            terms, q, v = values.pending
            values.u[:] = self._plant_force(terms, q, v)
            values.pending = None

        def _float_force(self, context, output):
            output.SetFromVector(self._force_of(self._values.Eval(context)))

        def _force_of(self, values) -> np.ndarray:
            """The force output's value of a context's _StageValues: u."""
            if values.pending is not None:
                self._complete_force(values)
            return values.u

        def _float_output(self, name):
            """The output `name`'s calc: a copy of its view (_StageValues)."""
            values = self._values

            def calc(context, output):
                output.SetFromVector(getattr(values.Eval(context), name))

            return calc

        def _calc_float_logged(self, context, output):
            """LOGGED_OUTPUTS joined: copies of the same views (_StageValues)."""
            values = self._values.Eval(context)
            row = output.get_mutable_value()
            row[0] = values.navigation_value[0]
            row[1:3] = values.path_parameter
            row[3] = values.path_speed[0]
            row[4:-1] = values.reference_state
            row[-1] = context.get_continuous_state_vector().GetAtIndex(0)

        def _set_positions(self, q) -> None:
            """Writes q into the plant context unless it holds q already.

            Writing marks the context's kinematics out of date, so the rate
            terms (p_WE, J_WE) and the force terms (M, bias) at the same q
            would each recompute them. For AutoDiffXd q is always written.
            """
            if T is float:
                positions = q.tolist()
                if positions == self._plant_positions:
                    return
                self._plant_positions = positions
                self.kinematics_updates += 1
            self._plant.SetPositions(self._plant_context, q)

        def all_factors_positive(self, context, q) -> bool:
            """True where this controller's terms at `context` (T = float)
            were computed at the positions q by the compiled stage to the
            end, which it does only where every factor of Psi (every point
            against every shape, and the joint limits) is positive: the
            free-space monitor's condition for q inside F. False where that
            is not known (the monitor must tell): always for the quadratic
            law (the cbf_qp law's nominal one), whose stage has no factors."""
            if self._params.law == "quadratic":
                return False
            values = self._values.Eval(context)
            return values.compiled and not (values.memory[4 : 4 + self._nq] != q).any()

        def gravity_forces(self, q) -> np.ndarray:
            """tau_g(q) (float), as MultibodyPlant.CalcGravityGeneralizedForces:
            from the chain model where it serves, else from the plant."""
            if self._chain is not None:
                return self._chain.gravity_forces(q)
            self._set_positions(np.asarray(q, dtype=float))
            return self._plant.CalcGravityGeneralizedForces(self._plant_context)

        def robot_points(self, q) -> np.ndarray:
            """The points the world guards at q (float): the end effector,
            shape (d,), for a SphereWorld; the end effector and the collision
            spheres, shape (num_points, d), for a ShapeWorld. From this
            controller's plant context, so a caller at the q of the latest
            stage (the free-space monitor's witness) costs no kinematics
            update, and the next stage at that q none either."""
            if self._chain is not None:
                # the latest stage's points when it was at q (kept by _kept_q)
                chain = self._chain
                self.kinematics_updates += stage_kernel.points_at(
                    _floats(q),
                    self._kept_q,
                    self._P,
                    self._Jp,
                    chain.topology,
                    chain.geometry,
                    chain.point_bodies,
                    chain.point_offsets,
                )
                points = self._P.copy()
                return points if self._points is not None else points[0]
            self._set_positions(q)
            if self._points is not None:
                return self._points.positions(self._plant_context)
            d = self._dimension
            return self._plant.CalcPointsPositions(
                self._plant_context, self._end_effector, self._origin, self._world_frame
            )[:d, 0]

        def initial_state(self, q, r) -> np.ndarray:
            """(g(0), r(0)) with g(0) = W(q(0) - phi(r(0)), phi(r(0))), as (28)."""
            W = self.potential(q, r)[0]
            return np.array([W, r])

        def SetInitialState(self, context, q, r) -> None:
            """Sets the state (g, r) of this controller's context for q(0), r(0)."""
            context.SetContinuousState(self.initial_state(q, r))

        def _calc_rate_terms(self, context, abstract_value):
            # AutoDiffXd: the generic code on the plant
            x = self._state_port.Eval(context)
            t = context.get_time()
            g, r = context.get_continuous_state_vector().CopyToVector()
            q, v = x[: self._nq], x[self._nq :]
            self.rate_term_computations += 1
            terms = self._generic_rate_terms(t, q, v, g, self._path.evaluate(r))
            terms.inputs = ControllerInputs(t, q, v, g, r, None)
            abstract_value.set_value(terms)

        def _calc_terms(self, context, abstract_value):
            rate_terms = self._rate_terms.Eval(context)
            t, q, v, g, _, _ = rate_terms.inputs
            terms = _with_acceleration(
                t=t,
                g=g,
                point=rate_terms.point,
                terms=rate_terms,
                params=self._params,
            )
            terms.u = self._plant_force(terms, q, v)
            abstract_value.set_value(terms)

        def _plant_force(self, terms, q, v) -> np.ndarray:
            """u of (19) for `terms`, with the plant's M, C phi_dot, tau_g."""
            plant, plant_context = self._plant, self._plant_context
            self._set_positions(q)
            M = plant.CalcMassMatrix(plant_context)
            w = terms.phi_dot
            plant.SetVelocities(plant_context, v + w)
            bias_plus = plant.CalcBiasTerm(plant_context)
            plant.SetVelocities(plant_context, v - w)
            bias_minus = plant.CalcBiasTerm(plant_context)
            tau_g = (
                plant.CalcGravityGeneralizedForces(plant_context)
                if self._has_gravity
                else None
            )
            return generalized_force(
                M=M,
                C_phi_dot=(bias_plus - bias_minus) / 4.0,
                D=self._D,
                v=v,
                terms=terms,
                params=self._params,
                tau_g=tau_g,
            )

        def _calc_force(self, context, output):
            output.SetFromVector(self._terms.Eval(context).u)

        def _calc_navigation_value(self, context, output):
            output.SetAtIndex(0, self._rate_terms.Eval(context).W)

        def _calc_path_speed(self, context, output):
            output.SetAtIndex(0, self._rate_terms.Eval(context).point.v)

        def _calc_path_parameter(self, context, output):
            terms = self._rate_terms.Eval(context)
            output.SetFromVector([terms.inputs.r, terms.rdot])

        def _calc_reference_state(self, context, output):
            terms = self._rate_terms.Eval(context)
            output.SetFromVector(np.concatenate([terms.phi, terms.phi_dot]))

        def _calc_g(self, context, output):
            output.SetAtIndex(0, context.get_continuous_state_vector().GetAtIndex(0))

        def _calc_logged(self, context, output):
            """LOGGED_OUTPUTS joined, each as its own port gives it."""
            terms = self._rate_terms.Eval(context)
            g = context.get_continuous_state_vector().GetAtIndex(0)
            output.SetFromVector(
                np.concatenate(
                    [
                        [terms.W, terms.inputs.r, terms.rdot, terms.point.v],
                        terms.phi,
                        terms.phi_dot,
                        [g],
                    ]
                )
            )

        def DoCalcTimeDerivatives(self, context, derivatives):
            if T is float:
                derivatives.SetFromVector(self._values.Eval(context).derivatives)
                return
            terms = self._rate_terms.Eval(context)
            derivatives.SetFromVector([terms.gdot, terms.rdot])

    return Impl


PathTrackingController = PathTrackingController_[None]
