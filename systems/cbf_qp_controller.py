"""The ``cbf_qp`` law: the free-space tracker filtered by an exponential-CBF QP.

The modern alternative to Sakurama & Nakano's closed form: track the path
with the free-space controller (19) and its quadratic potential (law
``quadratic``: W = k ||qbar||^2, rdot = v(r)), and let a quadratic program
change that nominal force u_nom as little as it must to keep the end
effector in F,

    u = argmin ||u - u_nom||^2
        subject to  hdd_i + 2 alpha hd_i + alpha^2 h_i >= 0   for every O_i
                    |u_j| <= torque_limit                      (when set)

with the barrier h_i(q) = O_i(f(q)) of (14)-(15) in m^2 (the wall and each
obstacle, systems/navigation_function.py). h_i has relative degree two in
u, and the condition is the exponential control barrier function of Nguyen
& Sreenath with both poles at -alpha: with x = f(q), xdot = J qdot,

    hd_i  = grad_x O_i . xdot
    hdd_i = xdot^T Hess_x O_i xdot + grad_x O_i . (Jdot qdot) + grad_x O_i . J qdd
    qdd   = M^-1 (u + tau_g + tau_f - C(q, qdot) qdot - D qdot)

(Drake: M vdot + CalcBiasTerm = tau_g + u - D v; tau_g from
CalcGravityGeneralizedForces, D the joint damping, tau_f the Coulomb
friction when the controller compensates it). Hess_x O_i = 2 s_i I with
s_i = -1 for the wall, +1 for an obstacle, so each condition is affine in u:
a_i . u >= b_i (:func:`barrier_rows`). If h_i > 0 and hd_i + alpha h_i >= 0
at the start (at rest: hd_i = 0), the condition keeps h_i > 0 for all time,
as long as the QP is feasible and the model is the plant.

For a ShapeWorld (collision spheres on the links, shapes other than
spheres; systems/navigation_function.py), the barriers are the factors of
the proposed law's Psi, so that both laws guard the same set: one barrier
per (point, shape) pair m of ShapeWorld.pairs, h_m(q) = O_m(p_j(q)) with
p_j the pair's point (the end effector, or collision sphere j - 1's centre),
J_j its translational Jacobian and O_m the pair's shape function (the shape
inflated by the sphere's radius, deflated for the wall; with an influence
distance, Psi's factor is the saturated h(O_m), of the same sign and zero
set, and the barrier stays O_m):

    hd_m  = grad_x O_m . (J_j qdot)
    hdd_m = (J_j qdot)^T Hess_x O_m (J_j qdot) + grad_x O_m . (Jdot_j qdot)
            + grad_x O_m . J_j qdd

with qdd as above, so each row is again affine in u
(:func:`pair_barrier_rows`). Hess_x O_m is 2 s I for a sphere and the closed
form of :func:`shape_hessian` for a superellipsoid; Jdot_j qdot comes from
MultibodyPlant.CalcBiasTranslationalAcceleration, one call per frame. A
ShapeWorld that is a SphereWorld (spheres only, no collision spheres, no
influence distance: ShapeWorld.sphere_world) is used as that SphereWorld:
the rows and numbers above.

The mathematics is in pure functions and a small solver class that tests
call without a diagram: :func:`barrier_rows` and :func:`pair_barrier_rows`
(a_i, b_i), :func:`shape_hessian`, :class:`SafetyFilterQp` (the QP),
:class:`QpStatistics`.
"""

import dataclasses
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.symbolic import Expression
from pydrake.systems.framework import SystemScalarConverter

from systems import float_kernel, stage_kernel
from systems.chain_model import _floats
from systems.coulomb_friction import coulomb_friction_force
from systems.kinematics import RobotPoints
from systems.navigation_function import (
    _NEAR_BOUNDARY,
    ShapeWorld,
    SphereWorld,
    obstacle_functions,
)
from systems.path_tracking_controller import (
    LAWS,
    ControllerParameters,
    ControlTerms,
    PathTrackingController_,
    has_gravity_forces,
    joint_damping,
)
from systems.qp_solvers import make_backend
from systems.reference_path import ReferencePath

if TYPE_CHECKING:
    from systems.shapes import Shape

CBF_QP = "cbf_qp"
"""The law's name (``controller.law: cbf_qp``)."""

CONTROLLER_LAWS = (*LAWS, CBF_QP)
"""Every law a scenario can name: the path-tracking controller's and cbf_qp."""

NOMINAL_LAW = "quadratic"
"""The law whose force the QP filters: (19) with W = k ||qbar||^2, rdot = v(r)."""

NO_AUTODIFF = (
    "the cbf_qp law (CbfQpController) is float only: its force is the solution "
    "of a Drake MathematicalProgram, which does not run in AutoDiffXd (nor in "
    "symbolic form), so the law has no AutoDiffXd form to linearise or "
    "differentiate"
)
"""The one error every scalar conversion of a CbfQpController raises."""


@dataclass(frozen=True)
class CbfParameters:
    """The safety filter's parameters (``controller.cbf``).

    Attributes:
        alpha: the double pole of the exponential CBF [1/s], > 0.
        torque_limit: the bound on every |u_j| (N m or N), or None.
        slack_penalty: the price per unit of violation (N m, on rows
            normalised to unit length) in the least-violation problem of an
            infeasible QP. Larger than 2 ||u - u_nom|| can be, it makes
            the violation smallest before the force is closest to u_nom.
    """

    alpha: float = 10.0
    torque_limit: float | None = None
    slack_penalty: float = 1e4

    def __post_init__(self):
        if not self.alpha > 0.0:
            raise ValueError(f"alpha must be > 0, got {self.alpha}")
        if self.torque_limit is not None and not self.torque_limit > 0.0:
            raise ValueError(
                f"torque_limit must be > 0 or None, got {self.torque_limit}"
            )


class BarrierRows(NamedTuple):
    """The CBF conditions a_i . u >= b_i at one state, one row per O_i (per
    (point, shape) pair of a ShapeWorld, in the order of its pairs).

    Attributes:
        A: the rows a_i = grad_x O_i^T J M^-1, shape (l, n).
        b: b_i = -(hdd_i at u = 0 + 2 alpha hd_i + alpha^2 h_i), shape (l,).
        h: h_i = O_i(f(q)), shape (l,) (the wall first).
        h_dot: hd_i, shape (l,).
        h_ddot_free: hdd_i at u = 0, shape (l,): hdd_i = a_i . u + h_ddot_free_i.
    """

    A: np.ndarray
    b: np.ndarray
    h: np.ndarray
    h_dot: np.ndarray
    h_ddot_free: np.ndarray


def barrier_rows(
    *,
    p_WE: np.ndarray,
    J: np.ndarray,
    Jdot_v: np.ndarray,
    v: np.ndarray,
    M: np.ndarray,
    drift: np.ndarray,
    world: SphereWorld,
    alpha: float,
) -> BarrierRows:
    """The exponential-CBF conditions for every O_i, affine in u.

    Args:
        p_WE: x = f(q), shape (d,).
        J: df/dq at q, shape (d, n).
        Jdot_v: Jdot(q, qdot) qdot, shape (d,).
        v: qdot, shape (n,).
        M: the mass matrix M(q), shape (n, n).
        drift: the generalized force besides u, tau_g + tau_f - C(q, qdot)
            qdot - D qdot, so that qdd = M^-1 (u + drift); shape (n,).
        world: the workspace F.
        alpha: the CBF's double pole [1/s].

    Returns:
        The BarrierRows.
    """
    h, grad = obstacle_functions(p_WE, world)  # grad_x O_i, shape (l, d)
    xdot = J.dot(v)
    h_dot = grad.dot(xdot)
    A = np.linalg.solve(M, grad.dot(J).T).T  # grad^T J M^-1 (M is symmetric)
    # Hess_x O_i = 2 s_i I.
    h_ddot_free = 2.0 * world.signs * xdot.dot(xdot) + grad.dot(Jdot_v) + A.dot(drift)
    b = -(h_ddot_free + 2.0 * alpha * h_dot + alpha**2 * h)
    return BarrierRows(A=A, b=b, h=h, h_dot=h_dot, h_ddot_free=h_ddot_free)


def shape_hessian(shape: "Shape", x: np.ndarray, *, wall: bool) -> np.ndarray:
    """Hess_x O of a shape's function (systems.shapes.shape_function), float.

    A sphere's O = +-(||x - c||^2 - rho^2) has Hess_x O = 2 s I (s = -1 for
    the wall, +1 for an obstacle). A superellipsoid's O = s a_min^2 (n^2 - 1)
    with y = R^T (x - c), w = y / a, S = sum_j w_j^p and n^2 = S^(2/p) has

        d n^2 / dw_j        = 2 S^(2/p - 1) w_j^(p-1)
        d^2 n^2 / dw_j dw_k = 2 (2 - p) S^(2/p - 2) w_j^(p-1) w_k^(p-1)
                              + 2 (p - 1) S^(2/p - 1) w_j^(p-2) delta_jk.

    n^2 is homogeneous of degree 2 in w, so its Hessian is homogeneous of
    degree 0: with t = max_j |w_j|, v = w / t and T = sum_j v_j^p (in [1, d])
    the powers of t cancel,

        Hess_w n^2 = 2 T^(2/p - 2) [(2 - p) v^(p-1) (v^(p-1))^T
                                    + (p - 1) T diag(v^(p-2))],

    where no power can overflow (|v_j| <= 1, T >= 1; v_j^(p-2) may underflow
    to its limit 0), whatever p and however far x is. Then

        Hess_x O = s a_min^2 R diag(1/a) Hess_w n^2 diag(1/a) R^T.

    For p = 2, Hess_w n^2 = 2 I everywhere. At y = 0 (the centre) with
    p > 2, n^2 is C^1 but not C^2: its Hessian is bounded but depends on the
    direction of approach (2 e_1 e_1^T along an axis), so it has no limit
    there, and 0 is returned (the second derivative of S = n^p, which
    vanishes there). Only a point exactly at the centre gets that value.

    Args:
        shape: a systems.shapes Sphere or Superellipsoid.
        x: the point, shape (d,), float.
        wall: True for the wall's function (positive inside).

    Returns:
        Hess_x O, shape (d, d), symmetric.
    """
    # Imported here, as systems/navigation_function.py does: a world of
    # spheres never reads systems/shapes.py.
    from systems.shapes import Sphere

    sign = -1.0 if wall else 1.0
    d = x.size
    if isinstance(shape, Sphere):
        return (2.0 * sign) * np.eye(d)
    a, p, R = shape.semi_axes, shape.exponent, shape.rotation
    if p == 2:
        hessian_w = 2.0 * np.eye(d)
    else:
        w = R.T.dot(x - shape.center) / a
        t = float(np.max(np.abs(w)))
        if t == 0.0:
            return np.zeros((d, d))
        v = w / t
        v_pm2 = v ** (p - 2)
        v_pm1 = v_pm2 * v
        T = float(v_pm1.dot(v))
        hessian_w = (2.0 * T ** (2.0 / p - 2.0)) * (
            (2.0 - p) * np.outer(v_pm1, v_pm1) + ((p - 1.0) * T) * np.diag(v_pm2)
        )
    hessian_y = hessian_w / np.outer(a, a)
    return (sign * shape.a_min**2) * R.dot(hessian_y).dot(R.T)


def pair_barrier_rows(
    *,
    q: np.ndarray | None = None,
    points: np.ndarray,
    jacobians: np.ndarray,
    bias_accelerations: np.ndarray,
    v: np.ndarray,
    M: np.ndarray,
    drift: np.ndarray,
    world: ShapeWorld,
    alpha: float,
) -> BarrierRows:
    """The exponential-CBF conditions for every (point, shape) pair of a
    ShapeWorld, affine in u: one row per factor of Psi, h_m = O_m(p_j).

    With xdot_j = J_j qdot,

        hd_m  = grad_x O_m . xdot_j
        hdd_m = xdot_j^T Hess_x O_m xdot_j + grad_x O_m . (Jdot_j qdot)
                + a_m . (u + drift),   a_m = grad_x O_m^T J_j M^-1.

    O_m is the pair's shape function itself (systems.shapes.shape_function
    of FactorPair.function), also when the world has an influence distance:
    Psi's saturated factor h(O_m) has the same sign and zero set, so the
    barriers guard the same set, and O_m keeps its gradient away from the
    shape, where h(O_m) = 1 would leave the row empty.

    A joint limit of the world adds the row of h = L(q), its factor
    (navigation_function.JointLimit), after the pairs' rows.

    Args:
        q: the joint positions, needed when the world has joint limits.
        points: the points p_j(q), the end effector first, shape
            (world.num_points, d).
        jacobians: their translational Jacobians dp_j/dq, shape
            (world.num_points, d, n).
        bias_accelerations: Jdot_j(q, qdot) qdot of every point, shape
            (world.num_points, d).
        v: qdot, shape (n,).
        M: the mass matrix M(q), shape (n, n).
        drift: the generalized force besides u, as for barrier_rows.
        world: the ShapeWorld.
        alpha: the CBF's double pole [1/s].

    Returns:
        The BarrierRows, one row per pair in the order of world.pairs.
    """
    from systems.shapes import shape_function

    pairs = len(world.pairs)
    count = pairs + len(world.joint_limits)
    h, h_dot = np.empty(count), np.empty(count)
    grad_q = np.empty((count, v.size))  # grad_x O_m^T J_j
    motion = np.empty(count)  # xdot_j^T Hess_x O_m xdot_j + grad_x O_m . Jdot_j v
    xdot = jacobians.dot(v)  # every point's velocity, shape (num_points, d)
    for m, pair in enumerate(world.pairs):
        j, x = pair.point, points[pair.point]
        value, gradient = shape_function(pair.function, x, wall=pair.wall)
        hessian = shape_hessian(pair.function, x, wall=pair.wall)
        h[m] = value
        h_dot[m] = gradient.dot(xdot[j])
        grad_q[m] = gradient.dot(jacobians[j])
        motion[m] = xdot[j].dot(hessian.dot(xdot[j])) + gradient.dot(
            bias_accelerations[j]
        )
    # a joint limit's factor L(q) = (q_i - lower)(upper - q_i) / h^2:
    # grad L = e_i (upper + lower - 2 q_i) / h^2, Hess L = -2 e_i e_i^T / h^2
    for m, limit in enumerate(world.joint_limits, start=pairs):
        i, qi, h2 = limit.index, q[limit.index], limit.half_range**2
        h[m] = (qi - limit.lower) * (limit.upper - qi) / h2
        grad_q[m] = 0.0
        grad_q[m, i] = (limit.upper + limit.lower - 2.0 * qi) / h2
        h_dot[m] = grad_q[m, i] * v[i]
        motion[m] = -2.0 * v[i] * v[i] / h2
    A = np.linalg.solve(M, grad_q.T).T  # grad^T J_j M^-1 (M is symmetric)
    h_ddot_free = motion + A.dot(drift)
    b = -(h_ddot_free + 2.0 * alpha * h_dot + alpha**2 * h)
    return BarrierRows(A=A, b=b, h=h, h_dot=h_dot, h_ddot_free=h_ddot_free)


class QpSolution(NamedTuple):
    """One solve of the safety filter.

    Attributes:
        u: the filtered force, shape (n,).
        feasible: whether the QP was feasible (False: u is the least-violation
            solution).
        slack: the violation b_i - a_i . u where positive, else 0, of the
            rows as given, shape (l,).
        duals: the multipliers of the rows a_i . u >= b_i as given (>= 0),
            shape (l,); for an infeasible QP, those of the least-violation
            problem's rows a_i . u + s_i >= b_i.
        limit_duals: the multipliers of the torque limits (positive where
            u_j = -limit, negative where u_j = +limit), shape (n,); zero
            without a limit. Stationarity: 2 (u - u_nom) = A^T duals +
            limit_duals.
        solve_time_s: the wall time of the call (coefficient updates, OSQP,
            and for an infeasible QP both solves) [s].
        iterations: OSQP's iterations (both solves' for an infeasible QP);
            0 when u_nom met every condition and OSQP did not run.
        fallback: whether Clarabel solved the least-violation problem
            (OSQP reached max_iter on it).
    """

    u: np.ndarray
    feasible: bool
    slack: np.ndarray
    duals: np.ndarray
    limit_duals: np.ndarray
    solve_time_s: float
    iterations: int
    fallback: bool = False


class SafetyFilterQp:
    """u = argmin ||u - u_nom||^2 s.t. A u >= b (and |u_j| <= limit).

    When u_nom meets every row and limit it is the solution (the
    unconstrained minimiser is feasible), and no solver runs. Otherwise the
    rows are normalised to unit length (the solution is the same; the duals
    are given for the rows as passed), so that the tolerances and the
    penalty are in N m, and a backend of systems.qp_solvers solves the QP,
    warm-started from the previous solve. An infeasible QP (torque limits)
    gets the solution of the least-violation problem

        min ||u - u_nom||^2 + slack_penalty sum_i s_i
        s.t. A u + s >= b,  s >= 0,  |u_j| <= limit,

    counted infeasible when it violates a normalised row by more than
    qp_solvers.FEASIBILITY_TOLERANCE.

    The backend (``solver``, else the environment variable
    NAVTRACK_QP_SOLVER, else ``auto``; systems.qp_solvers.resolve_solver):
    ``mathematicalprogram``, the reference, is Drake's MathematicalProgram
    with OSQP (two programs built once, their coefficients updated at each
    solve; OSQP starts from the previous solution: drake passes the initial
    guess to OSQP's primal warm start, and sets OSQP up afresh at each
    solve, so the dual iterate starts at zero), Clarabel for the
    least-violation problem when OSQP reaches max_iter on it. Measured on
    6154 QPs of paper-scenario runs: 142 iterations on average (median 75)
    from the previous solution, 181 (median 100) from u_nom. ``daqp`` (the
    ``auto`` choice when the package imports; ``pip install navtrack[qp]``)
    solves the QP by a dual active-set method (about 10 us a solve on the
    paper scenario's QPs, against OSQP's 100, to the KKT conditions within
    1e-13), warm-started from its previous working set, and hands a QP it
    finds infeasible to the reference, which decides it as above (OSQP,
    then the least-violation problem). diagrams/qp_study.py compares the
    two with ProxSuite's ProxQP and quadprog on recorded QPs.
    """

    def __init__(
        self,
        num_inputs: int,
        num_rows: int,
        *,
        torque_limit: float | None = None,
        slack_penalty: float = 1e4,
        solver: str | None = None,
    ):
        """
        Args:
            num_inputs: n, the length of u.
            num_rows: m, the number of rows of A.
            torque_limit: the bound on every |u_j|, or None.
            slack_penalty: the least-violation problem's price per N m of
                violation.
            solver: the backend's name (systems.qp_solvers.SOLVERS), or
                None for NAVTRACK_QP_SOLVER, else ``auto``.

        Raises:
            ValueError: an unknown solver, or one whose package is missing.
        """
        n, m = num_inputs, num_rows
        self._n, self._m = n, m
        self._torque_limit = torque_limit
        # the zero slack and duals of every solve that u_nom passes, shared
        self._zero_rows, self._zero_limits = _read_only_zeros(m), _read_only_zeros(n)
        self._backend = make_backend(
            solver, n, m, torque_limit=torque_limit, slack_penalty=slack_penalty
        )
        self._guess = None

    @property
    def solver(self) -> str:
        """The backend's name (systems.qp_solvers.SOLVERS, not ``auto``)."""
        return self._backend.name

    @property
    def backend(self):
        """The systems.qp_solvers backend (its ``delegations``: the QPs a
        fast backend handed to the reference)."""
        return self._backend

    @property
    def _options(self):
        """The reference's OSQP SolverOptions (with a fast backend, those of
        the QPs it hands to the reference)."""
        return self._backend.options

    def reset(self) -> None:
        """Forgets the warm start (the next solve starts cold)."""
        self._guess = None
        self._backend.reset()

    def solve(self, u_nom: np.ndarray, A: np.ndarray, b: np.ndarray) -> QpSolution:
        """Filters u_nom through the rows A u >= b (and the torque limits).

        Raises:
            qp_solvers.QpDidNotConverge: neither OSQP nor Clarabel solved the
                least-violation problem.
        """
        start = time.perf_counter()
        if self._admits(u_nom, A, b):
            # The unconstrained minimiser is feasible, hence the solution.
            self._guess = u_nom
            return QpSolution(
                u=u_nom,
                feasible=True,
                slack=self._zero_rows,
                duals=self._zero_rows,
                limit_duals=self._zero_limits,
                solve_time_s=time.perf_counter() - start,
                iterations=0,
            )
        norms = np.sqrt((A * A).sum(axis=1))
        scale = np.where(norms > 0.0, norms, 1.0)
        A_hat, b_hat = A / scale[:, None], b / scale
        solution = self._backend.solve(u_nom, A_hat, b_hat, self._guess)
        u, feasible = solution.u, solution.feasible
        self._guess = u
        slack = np.maximum(b - A.dot(u), 0.0)
        return QpSolution(
            u=u,
            feasible=feasible,
            slack=slack,
            duals=solution.duals / scale,
            limit_duals=solution.limit_duals,
            solve_time_s=time.perf_counter() - start,
            iterations=solution.iterations,
            fallback=not feasible and solution.fallback,
        )

    def _admits(self, u_nom, A, b) -> bool:
        """Whether u_nom meets every row and the torque limits."""
        if self._torque_limit is not None and np.abs(u_nom).max() > self._torque_limit:
            return False
        return bool((A.dot(u_nom) >= b).all())


def _read_only_zeros(size: int) -> np.ndarray:
    zeros = np.zeros(size)
    zeros.flags.writeable = False
    return zeros


@dataclass
class QpStatistics:
    """What the safety filter did in one run (summary.json ``qp``).

    Attributes:
        solves: QP solves (one per evaluation of the force at a new state).
        osqp_solves: those in which u_nom broke a condition, so OSQP ran.
        max_iterations: the most OSQP iterations of one solve.
        infeasible: solves whose QP was infeasible (least-violation force).
        first_infeasible_time: the context time of the first of them [s]
            (an integrator stage, possibly of a step then shortened), or None.
        fallback_solves: infeasible solves whose least-violation problem
            Clarabel solved (OSQP reached max_iter on it).
        total_solve_s, max_solve_s: wall time of the solves [s].
        total_osqp_s: wall time of the solves in which OSQP ran [s].
    """

    solves: int = 0
    osqp_solves: int = 0
    max_iterations: int = 0
    infeasible: int = 0
    first_infeasible_time: float | None = None
    fallback_solves: int = 0
    total_solve_s: float = 0.0
    max_solve_s: float = 0.0
    total_osqp_s: float = 0.0

    def record(self, t: float, solution: QpSolution) -> None:
        """Counts one solve at time t."""
        self.solves += 1
        self.total_solve_s += solution.solve_time_s
        self.max_solve_s = max(self.max_solve_s, solution.solve_time_s)
        if solution.iterations > 0:
            self.osqp_solves += 1
            self.total_osqp_s += solution.solve_time_s
            self.max_iterations = max(self.max_iterations, solution.iterations)
        self.fallback_solves += bool(solution.fallback)
        if not solution.feasible:
            self.infeasible += 1
            if self.first_infeasible_time is None:
                self.first_infeasible_time = float(t)

    def summary(self) -> dict:
        """{solves, infeasible, first_infeasible_time, mean_solve_us,
        max_solve_us, osqp_solves, mean_osqp_solve_us, max_iterations,
        fallback_solves}; the
        times are wall times of one solve [us] (null before any solve)."""
        mean = self.total_solve_s / self.solves if self.solves else None
        osqp = self.total_osqp_s / self.osqp_solves if self.osqp_solves else None
        return {
            "solves": self.solves,
            "infeasible": self.infeasible,
            "first_infeasible_time": self.first_infeasible_time,
            "mean_solve_us": None if mean is None else 1e6 * mean,
            "max_solve_us": 1e6 * self.max_solve_s if self.solves else None,
            "osqp_solves": self.osqp_solves,
            "mean_osqp_solve_us": None if osqp is None else 1e6 * osqp,
            "max_iterations": self.max_iterations,
            "fallback_solves": self.fallback_solves,
        }


@dataclass
class CbfControlTerms(ControlTerms):
    """ControlTerms whose u is the filtered force.

    Attributes:
        u_nominal: the quadratic law's force (19), the QP's u_nom.
        rows: the BarrierRows at this state.
        solution: the QpSolution.
        filtered: the ControllerInputs the filter ran on (to recognise
            terms already filtered).
    """

    u_nominal: np.ndarray = None
    rows: BarrierRows = None
    solution: QpSolution = None
    filtered: object = None


_CONTROL_TERMS_FIELDS = tuple(f.name for f in dataclasses.fields(ControlTerms))
"""ControlTerms' field names, which CbfControlTerms copies at every solve."""


def _refuse_conversion(system):
    raise TypeError(NO_AUTODIFF)


class CbfQpController(PathTrackingController_[float]):
    """The free-space tracker (19) with an exponential-CBF safety filter.

    .. pydrake_system::

        name: CbfQpController
        input_ports:
        - estimated_state
        output_ports:
        - generalized_force
        - navigation_value
        - path_parameter
        - path_speed
        - reference_state
        - g

    The ports and the continuous state (g, r) are those of
    PathTrackingController, and so is everything but the force: this is a
    PathTrackingController_[float] built with the ``quadratic`` law (W = k
    ||qbar||^2, rdot = v(r), Section 3.2 of Sakurama & Nakano), whose force
    u_nom = (19) is replaced by the QP's

        u = argmin ||u - u_nom||^2
            s.t. hdd_i + 2 alpha hd_i + alpha^2 h_i >= 0,  h_i = O_i(f(q))
                 |u_j| <= torque_limit (when set)

    (the module docstring derives the rows; for a ShapeWorld there is one
    row per (point, shape) pair, h_m = O_m(p_j(q))). The subclass overrides only
    the force output's value (_force_of) and EvalControlTerms: the base
    computes the nominal terms, and the filter runs once per inputs, when
    the force is read (behind a zero-order hold, once per sample period). The barrier
    terms (M, C(q, qdot) qdot, tau_g, f(q), J, Jdot qdot; for a ShapeWorld,
    p_j, J_j and Jdot_j qdot of every point) come from the controller's own
    float copy of the plant.

    Solver: Drake's MathematicalProgram with OSQP
    (:data:`systems.qp_solvers.OSQP_OPTIONS`: eps_abs = eps_rel = 1e-10,
    polishing on, rho = 1, max_iter 20000),
    warm-started from the previous solution. OSQP, not Clarabel, because it
    takes an initial guess (Clarabel, an interior-point method, does not);
    with polishing its solutions meet the KKT conditions to 1e-8 and better.
    An infeasible QP (a torque limit) gets the least-violation force
    (:class:`SafetyFilterQp`), counted in the statistics.

    Statistics (:attr:`qp_statistics`) count the solves of this system,
    whatever the context: SetInitialState, which starts every run, resets
    them and the warm start.

    Float only: ToAutoDiffXd(), ToSymbolic() and ToScalarType[T]() raise
    TypeError(:data:`NO_AUTODIFF`), and so does the scalar conversion of a
    diagram that contains it (Linearize included); ToAutoDiffXdMaybe() and
    ToSymbolicMaybe() return None.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        end_effector_frame: str,
        path: ReferencePath,
        world: SphereWorld | ShapeWorld,
        params: ControllerParameters,
        cbf: CbfParameters,
        default_state=None,
    ):
        """
        Args:
            plant: the finalized plant of the arm (float).
            end_effector_frame: name of the frame whose origin is E.
            path: the reference path.
            world: the workspace F: a SphereWorld (one barrier per O_i, for
                the end effector), or a ShapeWorld (one barrier per (point,
                shape) pair). A ShapeWorld that is a SphereWorld is used as
                one, with the same numbers.
            params: the design parameters; the law is replaced by
                ``quadratic`` (the nominal), the rest is used as given.
            cbf: the safety filter's parameters.
            default_state: (g, r) of the default context, as for
                PathTrackingController.
        """
        # The base's TemplateSystem __init__ constructs the base class only;
        # the converter refuses every scalar type with one message.
        converter = SystemScalarConverter()
        converter._AddConstructor[AutoDiffXd, float](_refuse_conversion)
        converter._AddConstructor[Expression, float](_refuse_conversion)
        nominal = dataclasses.replace(params, law=NOMINAL_LAW)
        PathTrackingController_[float].__init__(
            self,
            plant,
            end_effector_frame,
            path,
            world,
            nominal,
            default_state,
            converter=converter,
        )
        self._cbf = cbf
        self._model = plant.Clone()
        self._model_context = self._model.CreateDefaultContext()
        self._model_frame = self._model.GetFrameByName(end_effector_frame)
        self._model_world = self._model.world_frame()
        self._model_damping = joint_damping(plant)
        self._model_gravity = has_gravity_forces(plant)
        # The base has replaced a ShapeWorld that is a SphereWorld by it.
        world = self.world
        self._model_points = None
        if isinstance(world, ShapeWorld):
            self._model_points = RobotPoints(
                self._model, end_effector_frame, world.spheres, world.dimension
            )
            num_rows = len(world.pairs) + len(world.joint_limits)
        else:
            num_rows = 1 + world.obstacle_radii.size
        self._num_rows = num_rows
        self._filter = SafetyFilterQp(
            plant.num_velocities(),
            num_rows,
            torque_limit=cbf.torque_limit,
            slack_penalty=cbf.slack_penalty,
        )
        self._statistics = QpStatistics()
        self._no_friction = _read_only_zeros(plant.num_velocities())
        if isinstance(world, ShapeWorld):
            # pairs_barrier_stage's arrays (with the chain model): the pairs'
            # (without the saturations: a row's h is O_m itself) and the
            # joint limits'
            self._barrier_pairs = (
                float_kernel.pair_arrays(world)[:-1],
                float_kernel.limit_arrays(world),
            )
        if isinstance(world, SphereWorld):
            # sphere_barrier_stage's arrays (with the chain model)
            self._barrier_centers = np.ascontiguousarray(world.centers, dtype=float)
            self._barrier_signs = np.ascontiguousarray(world.signs, dtype=float)
            self._barrier_squared_radii = np.ascontiguousarray(
                world.radii**2, dtype=float
            )

    @property
    def cbf(self) -> CbfParameters:
        return self._cbf

    @property
    def qp_statistics(self) -> QpStatistics:
        """The statistics since the last SetInitialState (or reset_qp)."""
        return self._statistics

    def reset_qp(self) -> None:
        """Clears the statistics and the warm start."""
        self._statistics = QpStatistics()
        self._filter.reset()

    def SetInitialState(self, context, q, r) -> None:
        """Sets (g(0), r(0)) as the base does, and starts a run: reset_qp()."""
        self.reset_qp()
        super().SetInitialState(context, q, r)

    def ToAutoDiffXd(self):
        raise TypeError(NO_AUTODIFF)

    def ToSymbolic(self):
        raise TypeError(NO_AUTODIFF)

    def ToAutoDiffXdMaybe(self):
        return None

    def ToSymbolicMaybe(self):
        return None

    class _RefusingTemplate:
        """ToScalarType[T]: every T refused (the base's would build a
        PathTrackingController_[T], silently dropping the filter)."""

        def __getitem__(self, scalar):
            def convert(*args, **kwargs):
                raise TypeError(NO_AUTODIFF)

            return convert

    ToScalarType = _RefusingTemplate()

    def barrier_terms(self, q: np.ndarray, v: np.ndarray) -> BarrierRows:
        """The CBF rows at joint position q and velocity v."""
        if self._chain is not None:
            rows = self._chain_barrier_terms(q, v)
            if rows is not None:
                return rows
        model, context = self._model, self._model_context
        model.SetPositions(context, q)
        model.SetVelocities(context, v)
        if self._model_points is not None:
            points, jacobians = self._model_points.positions_and_jacobians(context)
            return pair_barrier_rows(
                q=q,
                points=points,
                jacobians=jacobians,
                bias_accelerations=self._model_points.bias_accelerations(context),
                v=v,
                M=model.CalcMassMatrix(context),
                drift=self._drift(v),
                world=self.world,
                alpha=self._cbf.alpha,
            )
        origin, world, frame = np.zeros(3), self._model_world, self._model_frame
        d = self.world.boundary_center.size
        p_WE = model.CalcPointsPositions(context, frame, origin, world)[:d, 0]
        J = model.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame, origin, world, world
        )[:d]
        Jdot_v = model.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, frame, origin, world, world
        )[:d, 0]
        return barrier_rows(
            p_WE=p_WE,
            J=J,
            Jdot_v=Jdot_v,
            v=v,
            M=model.CalcMassMatrix(context),
            drift=self._drift(v),
            world=self.world,
            alpha=self._cbf.alpha,
        )

    def _chain_barrier_terms(self, q, v) -> BarrierRows | None:
        """barrier_rows (pair_barrier_rows for a ShapeWorld) from the chain
        model in one compiled call (stage_kernel.sphere_barrier_stage,
        pairs_barrier_stage), or None near a circle of a SphereWorld."""
        chain, p = self._chain, self.params
        n, rows = q.size, self._num_rows
        extra = self._no_friction
        if p.compensates_friction:
            extra = coulomb_friction_force(
                v, p.friction_coefficients, p.friction_smoothing_velocity
            )
        A, b = np.empty((rows, n)), np.empty(rows)
        h, h_dot, h_ddot_free = np.empty(rows), np.empty(rows), np.empty(rows)
        chain_arguments = chain.barrier_arguments
        if self._model_points is not None:
            stage_kernel.pairs_barrier_stage(
                _floats(q),
                _floats(v),
                *chain_arguments,
                *self._barrier_pairs,
                self._model_damping,
                self._model_gravity,
                extra,
                float(self._cbf.alpha),
                A,
                b,
                h,
                h_dot,
                h_ddot_free,
            )
            return BarrierRows(A=A, b=b, h=h, h_dot=h_dot, h_ddot_free=h_ddot_free)
        ok = stage_kernel.sphere_barrier_stage(
            q,
            v,
            *chain_arguments,
            self._barrier_centers,
            self._barrier_signs,
            self._barrier_squared_radii,
            _NEAR_BOUNDARY,
            self._model_damping,
            self._model_gravity,
            extra,
            float(self._cbf.alpha),
            A,
            b,
            h,
            h_dot,
            h_ddot_free,
        )
        if not ok:
            return None
        return BarrierRows(A=A, b=b, h=h, h_dot=h_dot, h_ddot_free=h_ddot_free)

    def _drift(self, v: np.ndarray) -> np.ndarray:
        """tau_g + tau_f - C(q, v) v - D v at the model context's (q, v)."""
        model, context = self._model, self._model_context
        drift = -model.CalcBiasTerm(context) - self._model_damping.dot(v)
        if self._model_gravity:
            drift = drift + model.CalcGravityGeneralizedForces(context)
        p = self.params
        if p.compensates_friction:
            drift = drift + coulomb_friction_force(
                v, p.friction_coefficients, p.friction_smoothing_velocity
            )
        return drift

    def _force_of(self, values) -> np.ndarray:
        """The filtered force: the QP on the nominal u, once per inputs."""
        if values.filtered is None:
            nominal = super()._force_of(values).copy()
            n = values.n
            t, x = float(values.memory[1]), values.memory[4:]
            rows = self.barrier_terms(x[:n].copy(), x[n:].copy())
            solution = self._filter.solve(nominal, rows.A, rows.b)
            self._statistics.record(t, solution)
            values.filtered = (nominal, rows, solution)
        return values.filtered[2].u

    def EvalControlTerms(self, context) -> CbfControlTerms:
        """CbfControlTerms: the base's terms with u filtered, the nominal u,
        the rows and the QP's solution."""
        values = self._values.Eval(context)
        if not isinstance(values.terms, CbfControlTerms):
            self._force_of(values)
            nominal, rows, solution = values.filtered
            terms = values.control_terms()
            fields = {name: getattr(terms, name) for name in _CONTROL_TERMS_FIELDS}
            fields["u"] = solution.u
            values.terms = CbfControlTerms(
                **fields,
                u_nominal=nominal.copy(),
                rows=rows,
                solution=solution,
                filtered=terms.inputs,
            )
        return values.terms
