"""The solvers of the cbf_qp law's QP (systems.cbf_qp_controller.SafetyFilterQp).

Every backend solves the same problem on the rows the filter passes it,
which it has normalised to unit length (tolerances and the penalty are then
in N m):

    u = argmin ||u - u_nom||^2   s.t.  A u >= b,  |u_j| <= limit (when set)

and, when that QP is infeasible (or its solver fails), the least-violation
problem

    min ||u - u_nom||^2 + slack_penalty sum_i s_i
    s.t. A u + s >= b,  s >= 0,  |u_j| <= limit,

whose solution counts as feasible when its largest violation of a row is at
most FEASIBILITY_TOLERANCE. A backend returns u, the multipliers of the rows
(>= 0; for the least-violation problem, those of A u + s >= b) and of the
limits (positive where u_j = -limit, negative where u_j = +limit), so that
2 (u - u_nom) = A^T duals + limit_duals.

Backends (``solver`` of SafetyFilterQp, or the environment variable
NAVTRACK_QP_SOLVER; the argument wins):

- ``mathematicalprogram``: the reference, always available. Drake's
  MathematicalProgram with OSQP (OSQP_OPTIONS below),
  warm-started from the previous solution, and the least-violation problem
  by OSQP, then Clarabel when OSQP reaches max_iter on it.
- ``daqp``: DAQP (Arnstrom, Bemporad & Axehill 2022, a dual active-set
  method for dense QPs; MIT licence, no dependencies; ``pip install
  navtrack[qp]``), one workspace updated in place, warm-started from the
  working set of its previous solve. ``auto`` (the default) is ``daqp``
  when the package imports, else ``mathematicalprogram``.

DAQP solves the QP itself; a QP it does not solve to optimality (it reports
it infeasible, or fails) goes, unchanged, to the reference, which decides it
as it does alone (OSQP on the QP, then the least-violation problem): an
infeasible QP gets the reference's least-violation force, and the backend's
``delegations`` counts these solves. The least-violation problem has a
singular Hessian (the slacks enter linearly); DAQP's proximal iterations
met its KKT conditions only to 1e-6 on the recorded QPs, hence the
reference for it.

diagrams/qp_study.py chose DAQP after measuring it beside ProxSuite's dense
ProxQP and quadprog (its own backends, built on DelegatingBackend) on QPs
recorded from paper-scenario runs; tests/test_qp_solvers.py checks the
backends against the KKT conditions and the reference.
"""

import importlib
import os
from typing import NamedTuple

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    OsqpSolver,
    SolverOptions,
)

OSQP_OPTIONS = {
    "eps_abs": 1e-10,
    "eps_rel": 1e-10,
    "eps_prim_inf": 1e-10,
    "eps_dual_inf": 1e-10,
    "max_iter": 20000,
    "polishing": 1,
    "rho": 1.0,
}
"""OSQP settings of every solve, by the names drake's OsqpSolver takes (it
bundles OSQP 1.0 and rejects unknown names: the 0.6 names ``polish`` and
``warm_start`` are refused). With OSQP's default eps_abs = eps_rel = 1e-3
and no polishing, the force of the paper scenario's first 2 s (continuous)
differs from this setting's by up to 0.016 N m and the joint path by 1.1e-5
rad. At 1e-10 with polishing (an equality-constrained solve on the active
set that ADMM found) the solutions meet primal feasibility to 1e-13 N m on
the normalised rows, and the KKT tests of tests/test_cbf_qp_controller.py
at 1e-8. The infeasibility tolerances are as tight, so that OSQP does not
call a QP at the edge of feasibility infeasible. rho = 1 (OSQP's default is 0.1): on
30958 QPs recorded from runs of the paper scenario (alpha from 1 to 1000,
torque limits none, 1, 3, 10 N m), the default reached max_iter on 4 and
failed on one; rho = 1 solved all, in at most 2500 iterations (median 75).
max_iter is the safety net: a QP that reaches it goes to the least-violation
problem (SafetyFilterQp)."""

_OSQP_SOLVED = 1  # OsqpSolverDetails.status_val of an accurate solution

CLARABEL_OPTIONS = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12}
"""Clarabel's tolerances for the least-violation problem when OSQP does not
solve it within max_iter. The problem is always feasible (the slacks absorb
any violation), but with the penalty 1e4 against a cost of order 1 it is
badly scaled for ADMM: in Monte Carlo runs with alpha = 1 OSQP reached
max_iter on it; an interior-point method does not depend on that scaling
(it ships with drake but takes no initial guess, so it is the fallback,
not the first choice). At 1e-10 its solution of the test problem was off
by 1.6e-7 N m (the penalty makes the cost 1e5); at 1e-12 it meets the
1e-8 of the KKT tests."""

FEASIBILITY_TOLERANCE = 1e-8
"""The largest violation of a normalised row (N m) that still counts as met."""


class QpDidNotConverge(RuntimeError):
    """OSQP ended without an accurate solution (not an infeasible QP)."""


SOLVER_VARIABLE = "NAVTRACK_QP_SOLVER"
"""The environment variable that names the backend when ``solver`` is not
given (empty or unset: ``auto``)."""

AUTO = "auto"
REFERENCE = "mathematicalprogram"
FAST = "daqp"
"""The backend ``auto`` picks when its package is importable."""

PACKAGES = {"daqp": "daqp"}
"""The Python package each fast backend imports."""

SOLVERS = (AUTO, "daqp", REFERENCE)
"""Every name ``solver`` takes."""

DAQP_SETTINGS = {"primal_tol": 1e-10, "iter_limit": 1000}
"""DAQP's settings. primal_tol (DAQP's default 1e-6) is the violation of a
normalised row (N m) that DAQP still accepts, well inside the 1e-8 of the
KKT tests; the other tolerances are DAQP's (dual_tol 1e-12, zero_tol
1e-11). iter_limit: the QPs recorded by diagrams/qp_study.py took at most
5 iterations cold (6 warm; 88 rows of the Panda: 2)."""


class BackendSolution(NamedTuple):
    """One solve by a backend, on the rows as passed to it.

    Attributes:
        u: the solution, shape (n,).
        duals: the multipliers of the rows (>= 0), shape (m,); for an
            infeasible QP those of the least-violation problem's rows.
        limit_duals: the multipliers of the torque limits, shape (n,),
            zero without a limit.
        feasible: whether the QP was solved (False: u is the least-violation
            solution, whose violation exceeds FEASIBILITY_TOLERANCE).
        iterations: the solver's iterations, at least 1 (with the
            reference's, when it solved the QP).
        fallback: whether Clarabel solved the least-violation problem.
        delegated: whether the reference solved this QP for a fast backend.
    """

    u: np.ndarray
    duals: np.ndarray
    limit_duals: np.ndarray
    feasible: bool
    iterations: int
    fallback: bool = False
    delegated: bool = False


def importable(solver: str) -> bool:
    """Whether the backend's package imports (always True for the reference)."""
    package = PACKAGES.get(solver)
    if package is None:
        return solver == REFERENCE
    try:
        importlib.import_module(package)
    except ImportError:
        return False
    return True


def available_solvers() -> list[str]:
    """The backends whose packages import, the reference last."""
    return [name for name in SOLVERS[1:] if importable(name)]


def resolve_solver(solver: str | None = None) -> str:
    """The backend's name: `solver`, else NAVTRACK_QP_SOLVER, else ``auto``;
    ``auto`` is ``daqp`` when DAQP imports, else ``mathematicalprogram``.

    Raises:
        ValueError: an unknown name, or a backend whose package is missing
            (one sentence, naming where the name came from).
    """
    source = "solver"
    if solver is None:
        solver = os.environ.get(SOLVER_VARIABLE, "")
        source = SOLVER_VARIABLE
        if not solver.strip():
            solver = AUTO
    name = str(solver).strip().lower()
    if name not in SOLVERS:
        raise ValueError(
            f"{source}: unknown QP solver {solver!r}; expected one of "
            + ", ".join(SOLVERS)
        )
    if name == AUTO:
        return FAST if importable(FAST) else REFERENCE
    if not importable(name):
        raise ValueError(
            f"{source}: the QP solver {name!r} needs the Python package "
            f"{PACKAGES[name]}, which is not installed (pip install "
            f"{PACKAGES[name]}, or choose auto or {REFERENCE})"
        )
    return name


def make_backend(
    solver: str | None,
    num_inputs: int,
    num_rows: int,
    *,
    torque_limit: float | None = None,
    slack_penalty: float = 1e4,
):
    """The backend `solver` names (resolve_solver) for n = num_inputs
    variables and m = num_rows rows."""
    name = resolve_solver(solver)
    backend = BACKENDS[name]
    return backend(
        num_inputs, num_rows, torque_limit=torque_limit, slack_penalty=slack_penalty
    )


class MathematicalProgramBackend:
    """The reference: Drake's MathematicalProgram with OSQP, Clarabel for the
    least-violation problem when OSQP reaches max_iter on it.

    Two MathematicalPrograms are built once and their coefficients updated
    at each solve: the QP and the least-violation problem. OSQP starts from
    the guess (drake passes it to OSQP's primal warm start; drake sets OSQP
    up afresh at each solve, so the dual iterate starts at zero), or from
    u_nom without one. This is the code SafetyFilterQp ran before the
    backends existed, operation for operation, so its numbers are those.
    """

    name = REFERENCE

    def __init__(
        self,
        num_inputs: int,
        num_rows: int,
        *,
        torque_limit: float | None = None,
        slack_penalty: float = 1e4,
    ):
        n, m = num_inputs, num_rows
        self._n, self._m = n, m
        self.delegations = 0
        self._solver = OsqpSolver()
        self.options = SolverOptions()
        for name, value in OSQP_OPTIONS.items():
            self.options.SetOption(OsqpSolver.id(), name, value)
        self._fallback = ClarabelSolver()
        self._fallback_options = SolverOptions()
        for name, value in CLARABEL_OPTIONS.items():
            self._fallback_options.SetOption(ClarabelSolver.id(), name, value)
        infinite = np.full(m, np.inf)

        self._prog = MathematicalProgram()
        u = self._prog.NewContinuousVariables(n, "u")
        self._cost = self._prog.AddQuadraticCost(
            2.0 * np.eye(n), np.zeros(n), 0.0, u, is_convex=True
        )
        self._rows = self._prog.AddLinearConstraint(
            np.ones((m, n)), -infinite, infinite, u
        )
        self._limits = None
        if torque_limit is not None:
            self._limits = self._prog.AddBoundingBoxConstraint(
                -torque_limit, torque_limit, u
            )

        self._slack_prog = MathematicalProgram()
        us = self._slack_prog.NewContinuousVariables(n, "u")
        s = self._slack_prog.NewContinuousVariables(m, "s")
        self._slack_cost = self._slack_prog.AddQuadraticCost(
            2.0 * np.eye(n), np.zeros(n), 0.0, us, is_convex=True
        )
        self._slack_prog.AddLinearCost(slack_penalty * np.ones(m), 0.0, s)
        self._slack_rows = self._slack_prog.AddLinearConstraint(
            np.ones((m, n + m)), -infinite, infinite, np.concatenate([us, s])
        )
        self._slack_prog.AddBoundingBoxConstraint(0.0, np.inf, s)
        self._slack_limits = None
        if torque_limit is not None:
            self._slack_limits = self._slack_prog.AddBoundingBoxConstraint(
                -torque_limit, torque_limit, us
            )

    def reset(self) -> None:
        """Nothing to forget: the guess is the caller's."""

    def solve(self, u_nom, A_hat, b_hat, guess=None) -> BackendSolution:
        """Solves the QP (or the least-violation problem), from `guess`
        (u_nom when None).

        Raises:
            QpDidNotConverge: OSQP stopped without an accurate solution of
                the least-violation problem, and so did Clarabel.
        """
        n, m = self._n, self._m
        # ||u - u_nom||^2 = u^T u - 2 u_nom^T u + ||u_nom||^2.
        cost_b, cost_c = -2.0 * u_nom, float(u_nom.dot(u_nom))
        Q = 2.0 * np.eye(n)
        self._cost.evaluator().UpdateCoefficients(Q, cost_b, cost_c, is_convex=True)
        self._rows.evaluator().UpdateCoefficients(A_hat, b_hat, np.full(m, np.inf))
        guess = u_nom if guess is None else guess
        result = self._solver.Solve(self._prog, guess, self.options)
        details = result.get_solver_details()
        iterations = details.iter
        if result.is_success() and details.status_val == _OSQP_SOLVED:
            return BackendSolution(
                u=result.GetSolution(self._prog.decision_variables()),
                duals=result.GetDualSolution(self._rows),
                limit_duals=self._limit_duals(result, self._limits),
                feasible=True,
                iterations=iterations,
            )
        # Infeasible, or at the edge of feasibility where OSQP finds neither
        # a solution nor a certificate within max_iter: the least-violation
        # problem decides.
        u, duals, limit_duals, more, fallback = self._least_violation(
            Q, cost_b, cost_c, A_hat, b_hat, guess
        )
        feasible = bool(np.max(b_hat - A_hat.dot(u)) <= FEASIBILITY_TOLERANCE)
        return BackendSolution(
            u=u,
            duals=duals,
            limit_duals=limit_duals,
            feasible=feasible,
            iterations=iterations + more,
            fallback=fallback,
        )

    def _least_violation(self, Q, cost_b, cost_c, A_hat, b_hat, guess):
        n, m = self._n, self._m
        self._slack_cost.evaluator().UpdateCoefficients(
            Q, cost_b, cost_c, is_convex=True
        )
        self._slack_rows.evaluator().UpdateCoefficients(
            np.hstack([A_hat, np.eye(m)]), b_hat, np.full(m, np.inf)
        )
        start = np.concatenate([guess, np.maximum(b_hat - A_hat.dot(guess), 0.0)])
        result = self._solver.Solve(self._slack_prog, start, self.options)
        details = result.get_solver_details()
        fallback = not (result.is_success() and details.status_val == _OSQP_SOLVED)
        if fallback:
            osqp_result = result
            result = self._fallback.Solve(
                self._slack_prog, None, self._fallback_options
            )
            if not result.is_success():
                raise QpDidNotConverge(
                    "neither OSQP nor Clarabel solved the cbf_qp least-violation "
                    f"problem: OSQP {osqp_result.get_solution_result()} (status "
                    f"{details.status_val}) after {details.iter} iterations, "
                    f"Clarabel {result.get_solution_result()}"
                )
        x = result.GetSolution(self._slack_prog.decision_variables())
        duals = result.GetDualSolution(self._slack_rows)
        limit_duals = self._limit_duals(result, self._slack_limits)
        return x[:n], duals, limit_duals, details.iter, fallback

    def _limit_duals(self, result, limits) -> np.ndarray:
        if limits is None:
            return np.zeros(self._n)
        return result.GetDualSolution(limits)


class DelegatingBackend:
    """A fast backend's common part: the reference, for the QPs it does not
    solve (_delegate), and the count of those solves (``delegations``).

    A subclass sets ``name`` and implements solve(u_nom, A_hat, b_hat,
    guess) -> BackendSolution and reset()."""

    name = None

    def __init__(self, num_inputs, num_rows, *, torque_limit, slack_penalty):
        self._n, self._m = num_inputs, num_rows
        self._torque_limit = torque_limit
        self._reference = MathematicalProgramBackend(
            num_inputs,
            num_rows,
            torque_limit=torque_limit,
            slack_penalty=slack_penalty,
        )
        self.delegations = 0

    @property
    def options(self):
        """The reference's OSQP SolverOptions (for the QPs it is given)."""
        return self._reference.options

    def _delegate(self, u_nom, A_hat, b_hat, guess, iterations) -> BackendSolution:
        self.delegations += 1
        solution = self._reference.solve(u_nom, A_hat, b_hat, guess)
        return solution._replace(
            iterations=iterations + solution.iterations, delegated=True
        )


class DaqpBackend(DelegatingBackend):
    """DAQP, one workspace (daqp.Model) set up once and updated in place.

    The limits are DAQP's simple bounds, the rows its general constraints
    b <= A u <= inf. Warm start: DAQP keeps the working set of its previous
    solve, and an update that leaves the sense flags alone starts from it;
    without a guess (the first solve after reset) the flags are cleared,
    which is a cold start. A warm start that fails is retried cold, a cold
    one that fails (an infeasible QP: DAQP's exit flag -1) goes to the
    reference. DAQP's multipliers are negative on an active lower bound.
    """

    name = "daqp"

    def __init__(
        self,
        num_inputs: int,
        num_rows: int,
        *,
        torque_limit: float | None = None,
        slack_penalty: float = 1e4,
    ):
        super().__init__(
            num_inputs,
            num_rows,
            torque_limit=torque_limit,
            slack_penalty=slack_penalty,
        )
        import daqp

        n, m = num_inputs, num_rows
        bounds = 0 if torque_limit is None else n
        self._bounds = bounds
        self._upper = np.full(bounds + m, np.inf)
        self._lower = np.full(bounds + m, -np.inf)
        if bounds:
            self._upper[:n] = torque_limit
            self._lower[:n] = -torque_limit
        self._f = np.zeros(n)
        self._sense = np.zeros(bounds + m, dtype=np.intc)
        self._model = daqp.Model()
        self._model.setup(
            2.0 * np.eye(n), self._f, np.zeros((m, n)), self._upper, self._lower
        )
        self._model.settings = DAQP_SETTINGS
        self._no_limits = np.zeros(n)
        self._warm = False

    def reset(self) -> None:
        """Forgets the working set: the next solve starts cold."""
        self._warm = False

    def _run(self, u_nom, A_hat, b_hat, cold: bool):
        np.multiply(u_nom, -2.0, out=self._f)
        self._lower[self._bounds :] = b_hat
        if cold:
            # DAQP writes its working set into the flags it is given.
            self._sense.fill(0)
            self._model.update(
                f=self._f, A=A_hat, blower=self._lower, sense=self._sense
            )
        else:
            self._model.update(f=self._f, A=A_hat, blower=self._lower)
        return self._model.solve()

    def solve(self, u_nom, A_hat, b_hat, guess=None) -> BackendSolution:
        """Solves the QP; an infeasible one goes to the reference."""
        cold = guess is None or not self._warm
        u, _, flag, info = self._run(u_nom, A_hat, b_hat, cold)
        iterations = info["iterations"]
        if flag != 1 and not cold:
            u, _, flag, info = self._run(u_nom, A_hat, b_hat, True)
            iterations += info["iterations"]
        self._warm = flag == 1
        if not self._warm:
            return self._delegate(u_nom, A_hat, b_hat, guess, iterations)
        multipliers = 0.0 - info["lam"]
        bounds = self._bounds
        return BackendSolution(
            u=u,
            duals=multipliers[bounds:],
            limit_duals=multipliers[:bounds] if bounds else self._no_limits.copy(),
            feasible=True,
            iterations=max(iterations, 1),
        )


BACKENDS = {"daqp": DaqpBackend, REFERENCE: MathematicalProgramBackend}
"""The backend class of each name."""
