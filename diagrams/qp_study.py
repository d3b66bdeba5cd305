"""The cbf_qp law's QP solvers side by side, on QPs recorded from paper runs.

Every QP the safety filter (systems.cbf_qp_controller.SafetyFilterQp) hands
to its solver in a run, that is every one whose u_nom breaks a row or a
limit, is recorded as (u_nom, A, b) with the run's torque limit and slack
penalty; the runs use the reference solver (MathematicalProgram with OSQP),
so the recorded QPs are today's. Each solver (the backends of
systems.qp_solvers, DAQP and the reference, and two more defined here,
ProxSuite's dense ProxQP and quadprog, which like DAQP hand a QP they do not
solve to the reference) then solves every recorded QP on the rows the
filter would give it (normalised to unit length), in the order of the run:

- cold: the backend reset before each QP (no guess, no working set);
- warm: as in a run, each QP started from the backend's previous solution
  (OSQP's primal guess, DAQP's working set, ProxQP's primal-dual result;
  quadprog has no warm start, so it is timed once, as cold).

For each: the time per solve (backend.solve alone, the filter's
normalisation and slack excluded; the best of --batches passes), the
iterations, the QPs a fast backend handed to the reference (infeasible
ones), the KKT residuals in the terms of tests/test_cbf_qp_controller.py
(on the normalised rows, with scale = max(1, |u_nom|_inf): stationarity
|2 (u - u_nom) - A^T duals - limit_duals| / scale, primal infeasibility
max(b - A u) and the excess over the limit, dual infeasibility -min(duals),
complementarity |duals (A u - b)| and |limit_duals gap| / scale; for an
infeasible QP those of the least-violation problem: duals in [0, penalty],
(penalty - duals) s / scale), and the agreement of u with the reference's
(max |u - u_ref| / scale, and the QPs on whose feasibility they differ).

Then the cost of one cbf_qp evaluation with each backend of
systems.qp_solvers, as ``diagrams.compare`` measures it
(timing.controller_evaluation_us on 200 logged states of the first
case's run, best of 3 batches), beside its parts on the same states: the
nominal (quadratic) law's evaluation, the barrier rows and
SafetyFilterQp.solve; and with --summaries the first case's summary over
20 s with each backend against the reference's. Times depend on the machine
and its load; nothing else does.

``qp_solver_times`` is the benchmark's version: the paper and torque-limit
cases, one timed pass, about 20 s.

Example:
    python -m diagrams.qp_study --output out/qp_study
"""

import argparse
import contextlib
import importlib.metadata
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from diagrams.atomic_files import (
    OutputFolderError,
    prepare_output_folder,
    write_bytes_atomically,
    write_json_atomically,
    write_text_atomically,
)
from diagrams.scenario import Scenario, load_scenario
from diagrams.timing import ClosedLoopRun, controller_evaluation_us
from systems import cbf_qp_controller
from systems.qp_solvers import (
    BACKENDS,
    REFERENCE,
    SOLVER_VARIABLE,
    BackendSolution,
    DelegatingBackend,
    available_solvers,
    make_backend,
)

PAPER_SCENARIO = (
    Path(__file__).resolve().parents[1] / "models" / "paper_experiment.yaml"
)

EVALUATION_SAMPLES = 200
EVALUATION_BATCHES = 3
"""As diagrams.compare: 200 logged states, the best of 3 batches."""

KKT_TOLERANCE = 1e-8
"""The accuracy the law promises (tests/test_cbf_qp_controller.py)."""


# ---------------------------------------------------------------------------
# The two solvers measured beside DAQP (not shipped: systems/qp_solvers.py
# has DAQP and the reference). Like DAQP they hand a QP they do not solve
# to the reference.

PROXQP_SETTINGS = {"eps_abs": 1e-10, "eps_rel": 0.0, "max_iter": 100}
"""ProxQP's stopping tolerances (its defaults: eps_abs 1e-5, eps_rel 0) and
iteration limit (its default 10000). ProxQP did not certify the recorded
infeasible QPs infeasible: at 10000 iterations one took 8.6 s (3.8 million
inner iterations) to reach the limit, at 100 about 1 ms; the feasible ones
take at most a few tens of iterations."""


class ProxqpBackend(DelegatingBackend):
    """ProxSuite's dense ProxQP (proxqp.dense.QP, box constraints for the
    limits), set up once, its data updated at each solve. Warm start: the
    previous solve's primal and dual result (WARM_START_WITH_PREVIOUS_RESULT);
    cold: ProxQP's equality-constrained initial guess. A status other than
    solved (PROXQP_PRIMAL_INFEASIBLE, max_iter) goes to the reference.
    ProxQP's multipliers z are positive on an active upper bound.
    """

    name = "proxqp"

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
        from proxsuite import proxqp

        n, m = num_inputs, num_rows
        self._proxqp = proxqp
        self._box = torque_limit is not None
        self._qp = proxqp.dense.QP(n, 0, m, box_constraints=self._box)
        for name, value in PROXQP_SETTINGS.items():
            setattr(self._qp.settings, name, value)
        self._qp.settings.verbose = False
        self._upper = np.full(m, np.inf)
        box = {}
        if self._box:
            box = {
                "l_box": np.full(n, -torque_limit),
                "u_box": np.full(n, float(torque_limit)),
            }
        self._qp.init(
            2.0 * np.eye(n),
            np.zeros(n),
            None,
            None,
            np.eye(m, n),
            np.zeros(m),
            self._upper,
            **box,
        )
        self._warm = False

    def reset(self) -> None:
        """Forgets the previous result: the next solve starts cold."""
        self._warm = False

    def solve(self, u_nom, A_hat, b_hat, guess=None) -> BackendSolution:
        """Solves the QP; one ProxQP does not solve goes to the reference."""
        proxqp = self._proxqp
        warm = guess is not None and self._warm
        self._qp.settings.initial_guess = (
            proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            if warm
            else proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        )
        self._qp.update(
            g=-2.0 * u_nom, C=A_hat, l=b_hat, u=self._upper, update_preconditioner=True
        )
        self._qp.solve()
        results = self._qp.results
        iterations = results.info.iter
        self._warm = results.info.status == proxqp.PROXQP_SOLVED
        if not self._warm:
            return self._delegate(u_nom, A_hat, b_hat, guess, iterations)
        z = 0.0 - results.z
        m = self._m
        return BackendSolution(
            u=results.x.copy(),
            duals=z[:m],
            limit_duals=z[m:] if self._box else np.zeros(self._n),
            feasible=True,
            iterations=max(iterations, 1),
        )


class QuadprogBackend(DelegatingBackend):
    """quadprog.solve_qp (Goldfarb-Idnani), the limits as 2 n more rows
    u_j >= -limit, -u_j >= -limit. Cost 1/2 u^T G u - a^T u with G = 2 I
    passed factorised (G^-1/2 = I / sqrt 2), a = 2 u_nom. No warm start.
    Inconsistent constraints (quadprog's ValueError) go to the reference.
    """

    name = "quadprog"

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
        import quadprog

        n, m = num_inputs, num_rows
        self._solve_qp = quadprog.solve_qp
        self._factor = np.eye(n) / np.sqrt(2.0)
        self._limits = 0 if torque_limit is None else n
        self._C = np.zeros((n, m + 2 * self._limits))
        self._b = np.zeros(m + 2 * self._limits)
        if self._limits:
            self._C[:, m : m + n] = np.eye(n)
            self._C[:, m + n :] = -np.eye(n)
            self._b[m:] = -torque_limit

    def reset(self) -> None:
        """Nothing to forget."""

    def solve(self, u_nom, A_hat, b_hat, guess=None) -> BackendSolution:
        """Solves the QP; inconsistent constraints go to the reference."""
        m, n = self._m, self._n
        self._C[:, :m] = A_hat.T
        self._b[:m] = b_hat
        try:
            u, _, _, iterations, multipliers, _ = self._solve_qp(
                self._factor, 2.0 * u_nom, self._C, self._b, 0, True
            )
        except ValueError:  # "constraints are inconsistent, no solution"
            return self._delegate(u_nom, A_hat, b_hat, guess, 0)
        if self._limits:
            limit_duals = multipliers[m : m + n] - multipliers[m + n :]
        else:
            limit_duals = np.zeros(n)
        return BackendSolution(
            u=u,
            duals=multipliers[:m],
            limit_duals=limit_duals,
            feasible=True,
            iterations=max(int(iterations[0]), 1),
        )


STUDY_BACKENDS = {"proxqp": ProxqpBackend, "quadprog": QuadprogBackend}
STUDY_PACKAGES = {"proxqp": "proxsuite", "quadprog": "quadprog"}
STUDY_SOLVERS = ("daqp", "proxqp", "quadprog", REFERENCE)
"""Every solver the study knows, in the order of its tables."""


def study_solvers() -> list[str]:
    """The solvers of STUDY_SOLVERS whose packages import."""
    shipped = available_solvers()
    found = []
    for name in STUDY_SOLVERS:
        if name in STUDY_PACKAGES:
            try:
                importlib.import_module(STUDY_PACKAGES[name])
            except ImportError:
                continue
            found.append(name)
        elif name in shipped:
            found.append(name)
    return found


def study_backend(solver, num_inputs, num_rows, *, torque_limit, slack_penalty):
    """A backend of systems.qp_solvers, or one of STUDY_BACKENDS."""
    if solver in BACKENDS:
        return make_backend(
            solver,
            num_inputs,
            num_rows,
            torque_limit=torque_limit,
            slack_penalty=slack_penalty,
        )
    return STUDY_BACKENDS[solver](
        num_inputs, num_rows, torque_limit=torque_limit, slack_penalty=slack_penalty
    )


@dataclass(frozen=True)
class Case:
    """A run whose QPs are recorded: the paper scenario with the cbf_qp law.

    Attributes:
        name: its key.
        description: one line for the tables.
        continuous: without the 5 ms filter and the 1 ms hold.
        alpha: controller.cbf.alpha [1/s].
        torque_limit: controller.cbf.torque_limit [N m], or None.
        duration: the run's length [s] (the run may end earlier, leaving F).
    """

    name: str
    description: str
    continuous: bool
    alpha: float
    torque_limit: float | None
    duration: float


CASES = (
    # All of the 20 s run's 4454 OSQP solves fall in its first 3 s.
    Case("paper", "paper scenario, continuous, alpha 10", True, 10.0, None, 3.0),
    Case(
        "paper_hold",
        "paper scenario as given (5 ms filter, 1 ms hold), alpha 10",
        False,
        10.0,
        None,
        3.0,
    ),
    Case(
        "torque_limit",
        "continuous, alpha 100, |u_j| <= 3 N m: infeasible from 0.137 s, "
        "into O_3 at 0.165 s",
        True,
        100.0,
        3.0,
        0.3,
    ),
    Case(
        "stress",
        "continuous, alpha 1, |u_j| <= 10 N m, 6 s: rows nearly parallel "
        "near the base, infeasible from 4.6 s",
        True,
        1.0,
        10.0,
        6.0,
    ),
)
CASE_NAMES = tuple(case.name for case in CASES)


@dataclass
class RecordedQps:
    """The QPs one run handed to its solver, in order.

    Attributes:
        case: the Case's name.
        u_nom: shape (N, n).
        A, b: the rows as the controller gave them, shapes (N, m, n), (N, m).
        torque_limit: the limit of every QP, or None.
        slack_penalty: the least-violation problem's penalty.
        solves: the filter's solves in the run (u_nom admitted included).
    """

    case: str
    u_nom: np.ndarray
    A: np.ndarray
    b: np.ndarray
    torque_limit: float | None
    slack_penalty: float
    solves: int

    def __len__(self) -> int:
        return len(self.u_nom)

    def save(self, filename) -> None:
        """Writes an .npz (u_nom, A, b, torque_limit: NaN for none, ...)."""
        import io

        buffer = io.BytesIO()
        np.savez_compressed(
            buffer,
            u_nom=self.u_nom,
            A=self.A,
            b=self.b,
            torque_limit=np.nan if self.torque_limit is None else self.torque_limit,
            slack_penalty=self.slack_penalty,
            solves=self.solves,
        )
        write_bytes_atomically(buffer.getvalue(), filename)

    @classmethod
    def load(cls, filename, case: str | None = None) -> "RecordedQps":
        data = np.load(filename)
        limit = float(data["torque_limit"])
        return cls(
            case=case or Path(filename).stem.removeprefix("qps_"),
            u_nom=data["u_nom"],
            A=data["A"],
            b=data["b"],
            torque_limit=None if np.isnan(limit) else limit,
            slack_penalty=float(data["slack_penalty"]),
            solves=int(data["solves"]),
        )

    def normalised(self):
        """A_hat, b_hat, scale as SafetyFilterQp.solve computes them."""
        norms = np.sqrt((self.A * self.A).sum(axis=2))
        scale = np.where(norms > 0.0, norms, 1.0)
        return self.A / scale[:, :, None], self.b / scale, scale


@contextlib.contextmanager
def solver_environment(solver: str | None):
    """NAVTRACK_QP_SOLVER = solver inside the block (unset for None)."""
    saved = os.environ.get(SOLVER_VARIABLE)
    try:
        if solver is None:
            os.environ.pop(SOLVER_VARIABLE, None)
        else:
            os.environ[SOLVER_VARIABLE] = solver
        yield
    finally:
        if saved is None:
            os.environ.pop(SOLVER_VARIABLE, None)
        else:
            os.environ[SOLVER_VARIABLE] = saved


@contextlib.contextmanager
def recording_filter():
    """Inside the block every SafetyFilterQp.solve appends to the list
    yielded, per filter: (filter, u_nom, A, b) for each QP it hands to its
    solver, and counts every solve in `calls` (a dict filter -> solves)."""
    cls = cbf_qp_controller.SafetyFilterQp
    solve = cls.solve
    records, calls = [], {}

    def recording_solve(self, u_nom, A, b):
        calls[self] = calls.get(self, 0) + 1
        if not self._admits(u_nom, A, b):
            records.append((self, u_nom.copy(), A.copy(), b.copy()))
        return solve(self, u_nom, A, b)

    cls.solve = recording_solve
    try:
        yield records, calls
    finally:
        cls.solve = solve


def case_scenario(case: Case, scenario: Scenario | None = None) -> Scenario:
    """The paper scenario (or `scenario`) set up for the case."""
    scenario = (scenario or load_scenario(PAPER_SCENARIO)).copy()
    if case.continuous:
        scenario.implementation.filter_time_constant = 0.0
        scenario.implementation.sample_period = 0.0
    scenario.controller.law = cbf_qp_controller.CBF_QP
    scenario.controller.cbf.alpha = case.alpha
    scenario.controller.cbf.torque_limit = case.torque_limit
    scenario.simulation.duration = case.duration
    return scenario


def record_qps(case: Case, scenario: Scenario | None = None):
    """Runs the case with the reference solver and records its QPs.

    Returns:
        (RecordedQps, the run's Result).
    """
    from diagrams.run_scenario import ScenarioSimulation

    scenario = case_scenario(case, scenario)
    with solver_environment(REFERENCE), recording_filter() as (records, calls):
        simulation = ScenarioSimulation(scenario)
        result = simulation.run()
    if not records:
        raise RuntimeError(f"case {case.name}: no QP reached the solver")
    owner = records[0][0]
    mine = [r for r in records if r[0] is owner]
    return (
        RecordedQps(
            case=case.name,
            u_nom=np.array([r[1] for r in mine]),
            A=np.array([r[2] for r in mine]),
            b=np.array([r[3] for r in mine]),
            torque_limit=case.torque_limit,
            slack_penalty=scenario.cbf_parameters().slack_penalty,
            solves=calls[owner],
        ),
        result,
    )


@dataclass
class Pass:
    """One backend's solves of every recorded QP."""

    u: np.ndarray
    duals: np.ndarray  # of the normalised rows
    limit_duals: np.ndarray
    feasible: np.ndarray
    delegated: np.ndarray
    iterations: np.ndarray
    times: np.ndarray  # [s] per QP, the least over the batches


def solve_all(qps: RecordedQps, solver: str, *, warm: bool, batches: int) -> Pass:
    """Every recorded QP by `solver`'s backend, cold or warm (see the module
    docstring), timed `batches` times after one untimed pass."""
    A_hat, b_hat, _ = qps.normalised()
    count, (m, n) = len(qps), A_hat.shape[1:]
    backend = study_backend(
        solver, n, m, torque_limit=qps.torque_limit, slack_penalty=qps.slack_penalty
    )
    times = np.full(count, np.inf)
    solutions = None
    clock = time.perf_counter
    for batch in range(batches + 1):  # the first pass untimed
        backend.reset()
        guess, solutions = None, []
        for k in range(count):
            u_nom, A, b = qps.u_nom[k], A_hat[k], b_hat[k]
            if not warm:
                backend.reset()
                guess = None
            start = clock()
            solution = backend.solve(u_nom, A, b, guess)
            elapsed = clock() - start
            if batch and elapsed < times[k]:
                times[k] = elapsed
            solutions.append(solution)
            guess = solution.u
    return Pass(
        u=np.array([s.u for s in solutions]),
        duals=np.array([s.duals for s in solutions]),
        limit_duals=np.array([s.limit_duals for s in solutions]),
        feasible=np.array([s.feasible for s in solutions]),
        delegated=np.array([s.delegated for s in solutions]),
        iterations=np.array([s.iterations for s in solutions]),
        times=times,
    )


def kkt_residuals(qps: RecordedQps, result: Pass) -> dict:
    """The largest KKT residuals over the feasible and the infeasible QPs
    (module docstring), each {stationarity, primal, dual, complementarity}."""
    A_hat, b_hat, _ = qps.normalised()
    u, duals, limit_duals = result.u, result.duals, result.limit_duals
    scale = np.maximum(1.0, np.abs(qps.u_nom).max(axis=1))
    gradient = (
        2.0 * (u - qps.u_nom) - np.einsum("kmn,km->kn", A_hat, duals) - limit_duals
    )
    stationarity = np.abs(gradient).max(axis=1) / scale
    residual = np.einsum("kmn,kn->km", A_hat, u) - b_hat
    slack = np.maximum(-residual, 0.0)
    penalty = qps.slack_penalty
    feasible = result.feasible
    primal = np.where(feasible, np.maximum(0.0, -residual.min(axis=1)), 0.0)
    dual = np.maximum(0.0, -duals.min(axis=1))
    dual = np.where(feasible, dual, np.maximum(dual, (duals - penalty).max(axis=1)))
    active = np.where(feasible[:, None] | (slack == 0.0), residual, 0.0)
    complementarity = np.abs(duals * active).max(axis=1)
    complementarity = np.maximum(
        complementarity,
        np.where(feasible, 0.0, np.abs((penalty - duals) * slack).max(axis=1)),
    )
    limit = qps.torque_limit
    if limit is not None:
        primal = np.maximum(primal, np.abs(u).max(axis=1) - limit)
        gap = np.where(limit_duals > 0, u + limit, limit - u)
        complementarity = np.maximum(
            complementarity, np.abs(limit_duals * gap).max(axis=1)
        )
    complementarity = complementarity / scale

    def worst(mask):
        if not mask.any():
            return None
        values = (stationarity, primal, dual, complementarity)
        names = ("stationarity", "primal", "dual", "complementarity")
        # + 0.0: a maximum of -0.0 reads 0
        return {
            n: float(v[mask].max()) + 0.0 for n, v in zip(names, values, strict=True)
        }

    return {"feasible": worst(feasible), "infeasible": worst(~feasible)}


def compare_passes(qps: RecordedQps, result: Pass, reference: Pass) -> dict:
    """The timing, the residuals and the agreement with the reference."""
    scale = np.maximum(1.0, np.abs(qps.u_nom).max(axis=1))
    difference = np.abs(result.u - reference.u).max(axis=1) / scale
    both = result.feasible & reference.feasible
    own = ~result.delegated
    kkt = kkt_residuals(qps, result)
    meets = all(
        value <= KKT_TOLERANCE
        for entry in kkt.values()
        if entry is not None
        for value in entry.values()
    )
    return {
        "qps": len(qps),
        "mean_us": 1e6 * float(result.times.mean()),
        "median_us": 1e6 * float(np.median(result.times)),
        "max_us": 1e6 * float(result.times.max()),
        "mean_own_us": 1e6 * float(result.times[own].mean()) if own.any() else None,
        "delegated": int(result.delegated.sum()),
        "infeasible": int((~result.feasible).sum()),
        "mean_iterations": float(result.iterations.mean()),
        "max_iterations": int(result.iterations.max()),
        "kkt": kkt,
        "kkt_met": meets,
        "max_u_difference": float(difference.max()),
        "max_u_difference_both_feasible": (
            float(difference[both].max()) if both.any() else None
        ),
        "feasibility_disagreements": int((result.feasible != reference.feasible).sum()),
    }


def study_case(qps: RecordedQps, solvers, batches: int) -> dict:
    """Every solver, cold and warm, against the reference warm (as in a run)."""
    reference = solve_all(qps, REFERENCE, warm=True, batches=batches)
    rows = {}
    for solver in solvers:
        rows[solver] = {}
        for start in ("cold", "warm"):
            if solver == "quadprog" and start == "warm":
                continue  # no warm start
            if solver == REFERENCE and start == "warm":
                result = reference
            else:
                result = solve_all(qps, solver, warm=start == "warm", batches=batches)
            rows[solver][start] = compare_passes(qps, result, reference)
    return rows


def _run_of(trajectory) -> ClosedLoopRun:
    return ClosedLoopRun.from_trajectory(trajectory)


def evaluation_times(scenario: Scenario, trajectory, solvers) -> dict:
    """us per cbf_qp evaluation with each solver (of systems.qp_solvers),
    as diagrams.compare times it, on the states of `trajectory` (a run of
    `scenario`), with its parts: the nominal (quadratic) law's evaluation on
    the same states, the barrier rows (CbfQpController.barrier_terms at each
    state), and the filter (SafetyFilterQp.solve on the evaluation's QPs, in
    their order, a new filter, best of EVALUATION_BATCHES).

    Returns:
        {"quadratic law alone": {us_per_evaluation}, "barrier rows":
        {us_per_evaluation}, solver: {us_per_evaluation, qp_us_per_evaluation,
        solver_runs (the fraction of the states whose QP reached the
        solver)}}.
    """
    from diagrams.run_scenario import ScenarioSimulation

    run = _run_of(trajectory)
    nominal = scenario.copy()
    nominal.controller.law = cbf_qp_controller.NOMINAL_LAW
    nominal_controller = ScenarioSimulation(nominal).handles.controller
    results = {
        "quadratic law alone": {
            "us_per_evaluation": controller_evaluation_us(
                run, nominal_controller, EVALUATION_SAMPLES, EVALUATION_BATCHES
            )
        }
    }
    for solver in solvers:
        with solver_environment(solver):
            handles = ScenarioSimulation(scenario).handles
        controller = handles.controller
        us = controller_evaluation_us(
            run, controller, EVALUATION_SAMPLES, EVALUATION_BATCHES
        )
        qps = _evaluation_qps(run, controller)
        if "barrier rows" not in results:
            nq = handles.plant.num_positions()
            results["barrier rows"] = {
                "us_per_evaluation": _barrier_rows_us(run, controller, nq)
            }
        results[solver] = {
            "us_per_evaluation": us,
            "qp_us_per_evaluation": _filter_us(qps, solver, controller),
            "solver_runs": float(
                np.mean([not _admitted(controller, *qp) for qp in qps])
            ),
        }
    return results


def _states(run: ClosedLoopRun):
    count = min(EVALUATION_SAMPLES, run.t.size)
    indices = np.linspace(0, run.t.size - 1, count).astype(int)
    return [run.x[i] for i in indices]


def _evaluation_qps(run: ClosedLoopRun, controller) -> list:
    """(u_nom, A, b) of each QP of one evaluation pass, in order."""
    cls = cbf_qp_controller.SafetyFilterQp
    solve, seen = cls.solve, []

    def recording_solve(self, u_nom, A, b):
        seen.append((u_nom, A, b))
        return solve(self, u_nom, A, b)

    cls.solve = recording_solve
    try:
        controller_evaluation_us(run, controller, EVALUATION_SAMPLES, 1)
    finally:
        cls.solve = solve
    return seen[: min(EVALUATION_SAMPLES, run.t.size)]


def _admitted(controller, u_nom, A, b) -> bool:
    limit = controller.cbf.torque_limit
    if limit is not None and np.max(np.abs(u_nom)) > limit:
        return False
    return bool(np.all(A.dot(u_nom) >= b))


def _filter_us(qps, solver, controller) -> float:
    """[us] per SafetyFilterQp.solve of `qps` in order, best of the batches."""
    m, n = qps[0][1].shape
    best = np.inf
    for _ in range(EVALUATION_BATCHES + 1):
        dut = cbf_qp_controller.SafetyFilterQp(
            n,
            m,
            torque_limit=controller.cbf.torque_limit,
            slack_penalty=controller.cbf.slack_penalty,
            solver=solver,
        )
        start = time.perf_counter()
        for u_nom, A, b in qps:
            dut.solve(u_nom, A, b)
        best = min(best, time.perf_counter() - start)
    return 1e6 * best / len(qps)


def _barrier_rows_us(run: ClosedLoopRun, controller, nq: int) -> float:
    """[us] per CbfQpController.barrier_terms at the evaluation's states."""
    states = _states(run)
    best = np.inf
    for _ in range(EVALUATION_BATCHES + 1):
        start = time.perf_counter()
        for x in states:
            controller.barrier_terms(x[:nq], x[nq:])
        best = min(best, time.perf_counter() - start)
    return 1e6 * best / len(states)


SUMMARY_FIELDS = ("max_abs_torque", "min_clearance", "final_tracking_error")


def summary_differences(scenario: Scenario, solvers) -> dict:
    """The scenario's summary with each solver: the fields of SUMMARY_FIELDS,
    the qp statistics, the wall time, and the largest difference of each
    number from the reference's."""

    from diagrams.run_scenario import ScenarioSimulation

    def numbers(value):
        if isinstance(value, dict):
            return [x for v in value.values() for x in numbers(v)]
        if isinstance(value, list | tuple):
            return [x for v in value for x in numbers(v)]
        return [float(value)]

    results, reference = {}, None
    for solver in [REFERENCE] + [s for s in solvers if s != REFERENCE]:
        with solver_environment(solver):
            summary = ScenarioSimulation(scenario).run().summary
        entry = {key: summary[key] for key in SUMMARY_FIELDS}
        entry["collided"] = summary["collided"]
        entry["qp"] = summary["qp"]
        entry["wall_time_s"] = summary["wall_time_s"]
        if reference is None:
            reference = entry
        else:
            entry["difference"] = {
                key: float(
                    np.max(
                        np.abs(
                            np.subtract(numbers(entry[key]), numbers(reference[key]))
                        )
                    )
                )
                for key in SUMMARY_FIELDS
            }
        results[solver] = entry
    return results


def versions() -> dict:
    """The packages' versions (None: not installed)."""
    found = {}
    for package in ("drake", "numpy", "daqp", "proxsuite", "quadprog"):
        try:
            found[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            found[package] = None
    found["python"] = sys.version.split()[0]
    return found


def run_study(
    *,
    cases=CASES,
    solvers=None,
    batches: int = 3,
    evaluation: bool = True,
    summaries: bool = False,
    scenario: Scenario | None = None,
    output: Path | None = None,
    progress=None,
) -> dict:
    """Records each case's QPs, solves them with every solver, and (with
    `evaluation`) times one cbf_qp evaluation per solver on the first
    case's run; with `summaries`, the first case's scenario run for 20 s
    with each solver. With `output`, the recorded QPs go to
    output/qps_<case>.npz."""
    say = progress or (lambda message: None)
    solvers = list(solvers or study_solvers())
    shipped = [s for s in solvers if s in BACKENDS]
    data = {"versions": versions(), "solvers": solvers, "batches": batches}
    data["cases"] = {}
    first = None
    for case in cases:
        say(f"{case.name}: recording ({case.duration:g} s run)")
        started = time.perf_counter()
        qps, result = record_qps(case, scenario)
        recorded_s = time.perf_counter() - started
        if output is not None:
            qps.save(output / f"qps_{case.name}.npz")
        if first is None:
            first = (case, result)
        say(f"{case.name}: {len(qps)} QPs, solving")
        started = time.perf_counter()
        data["cases"][case.name] = {
            "description": case.description,
            "qps": len(qps),
            "filter_solves": qps.solves,
            "shape": list(qps.A.shape[1:]),
            "torque_limit": case.torque_limit,
            "record_s": recorded_s,
            "solve_s": None,
            "solvers": study_case(qps, solvers, batches),
        }
        data["cases"][case.name]["solve_s"] = time.perf_counter() - started
    if evaluation and first is not None:
        case, result = first
        say(f"{case.name}: one cbf_qp evaluation per solver")
        data["evaluation"] = {
            "case": case.name,
            "times": evaluation_times(
                case_scenario(case, scenario), result.trajectory, shipped
            ),
        }
    if summaries and first is not None:
        case = first[0]
        long = case_scenario(case, scenario)
        long.simulation.duration = 20.0
        say(f"{case.name}: 20 s runs, one per solver")
        data["summaries"] = {
            "case": case.name,
            "duration": 20.0,
            "runs": summary_differences(long, shipped),
        }
    return data


def qp_solver_times(
    *, duration: float = 3.0, batches: int = 1, solvers=None, progress=None
) -> dict:
    """The benchmark's row: the solvers side by side on the QPs of the paper
    scenario (continuous, alpha 10, `duration` s: 3 s hold all 4454 of the
    20 s run) and of the torque-limited case (infeasible QPs), with one
    cbf_qp evaluation per solver. About 20 s on the 2-core machine.

    Returns:
        run_study's dict: {versions, solvers, batches, cases: {paper,
        torque_limit: {qps, solvers: {name: {cold, warm: {mean_us, ...,
        kkt, kkt_met, max_u_difference, ...}}}}}, evaluation}.
    """
    paper, limited = CASES[0], CASES[2]
    paper = Case(
        paper.name,
        paper.description,
        paper.continuous,
        paper.alpha,
        paper.torque_limit,
        duration,
    )
    return run_study(
        cases=(paper, limited),
        solvers=solvers,
        batches=batches,
        evaluation=True,
        progress=progress,
    )


def _number(value, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}g}"


def _kkt_cell(entry) -> str:
    if entry is None:
        return "-"
    return " / ".join(
        _number(entry[key], 2)
        for key in ("stationarity", "primal", "dual", "complementarity")
    )


def format_table(data: dict) -> str:
    """The study as Markdown tables."""
    v = data["versions"]
    lines = [
        "Versions: "
        + ", ".join(f"{k} {v[k]}" for k in v if v[k] is not None)
        + f"; best of {data['batches']} passes.",
        "",
    ]
    for name, case in data["cases"].items():
        lines += [
            f"**{name}**: {case['description']}; {case['qps']} QPs reached the "
            f"solver of {case['filter_solves']} filter solves, "
            f"(m, n) = ({case['shape'][0]}, {case['shape'][1]}).",
            "",
            "| solver | start | us per solve, mean (own) | median / max | "
            "iterations mean / max | to the reference | infeasible | "
            "KKT feasible: stat / primal / dual / compl | KKT infeasible | "
            "max abs(u - u_ref) / scale | feasibility differs |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for solver, starts in case["solvers"].items():
            for start, row in starts.items():
                own = row["mean_own_us"]
                lines.append(
                    f"| {solver} | {start} | {_number(row['mean_us'])} "
                    f"({_number(own)}) | {_number(row['median_us'])} / "
                    f"{_number(row['max_us'])} | "
                    f"{_number(row['mean_iterations'])} / {row['max_iterations']} | "
                    f"{row['delegated']} | {row['infeasible']} | "
                    f"{_kkt_cell(row['kkt']['feasible'])} | "
                    f"{_kkt_cell(row['kkt']['infeasible'])} | "
                    f"{_number(row['max_u_difference'], 2)} | "
                    f"{row['feasibility_disagreements']} |"
                )
        lines.append("")
    if "evaluation" in data:
        lines += [
            f"One cbf_qp evaluation ({data['evaluation']['case']}, as "
            "diagrams.compare times it: 200 logged states, best of 3), and "
            "its parts on the same states:",
            "",
            "| | us per evaluation | of which SafetyFilterQp.solve | "
            "states whose QP reached the solver |",
            "|---|---|---|---|",
        ]
        for solver, row in data["evaluation"]["times"].items():
            runs = row.get("solver_runs")
            lines.append(
                f"| {solver} | {_number(row['us_per_evaluation'])} | "
                f"{_number(row.get('qp_us_per_evaluation'))} | "
                + ("-" if runs is None else f"{100 * runs:.0f}%")
                + " |"
            )
        lines.append("")
    if "summaries" in data:
        s = data["summaries"]
        lines += [
            f"The {s['case']} case for {s['duration']:g} s with each solver:",
            "",
            "| solver | max abs(u) [N m] | min clearance wall / obstacles [m] | "
            "final tracking error [rad] | solves (solver ran) | "
            "mean solve [us] | wall [s] | largest change: torque / clearance / "
            "error |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for solver, row in s["runs"].items():
            clearance = row["min_clearance"]
            d = row.get("difference")
            change = (
                "-"
                if d is None
                else " / ".join(_number(d[k], 2) for k in SUMMARY_FIELDS)
            )
            lines.append(
                f"| {solver} | "
                + ", ".join(_number(x, 6) for x in row["max_abs_torque"])
                + f" | {_number(clearance['boundary'], 6)} / "
                + ", ".join(_number(x, 6) for x in clearance["obstacles"])
                + f" | {_number(row['final_tracking_error'], 6)} | "
                f"{row['qp']['solves']} ({row['qp']['osqp_solves']}) | "
                f"{_number(row['qp']['mean_solve_us'])} | "
                f"{_number(row['wall_time_s'])} | {change} |"
            )
        lines.append("")
    return "\n".join(lines).rstrip()


def _names(text: str, allowed) -> list[str]:
    names = [x.strip().lower() for x in text.split(",") if x.strip()]
    unknown = [x for x in names if x not in allowed]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"expected names among {', '.join(allowed)}, got {text!r}"
        )
    return names


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--cases",
        type=lambda text: _names(text, CASE_NAMES),
        default=list(CASE_NAMES),
        help=f"comma-separated cases (default: all: {', '.join(CASE_NAMES)})",
    )
    parser.add_argument(
        "--solvers",
        type=lambda text: _names(text, STUDY_SOLVERS),
        default=None,
        help="comma-separated solvers (default: every one installed)",
    )
    parser.add_argument(
        "--batches", type=int, default=3, help="timed passes (default 3)"
    )
    parser.add_argument(
        "--no-evaluation",
        action="store_true",
        help="skip the cbf_qp evaluation times",
    )
    parser.add_argument(
        "--summaries",
        action="store_true",
        help="also run the first case for 20 s with each solver (minutes)",
    )
    parser.add_argument("--output", required=True, help="folder for the results")
    args = parser.parse_args(argv)
    if args.batches < 1:
        parser.error(f"--batches: must be >= 1, got {args.batches}")
    installed = study_solvers()
    missing = [s for s in args.solvers or [] if s not in installed]
    if missing:
        print(f"error: --solvers: not installed: {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        output = prepare_output_folder(args.output)
    except OutputFolderError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    chosen = [case for case in CASES if case.name in args.cases]
    try:
        data = run_study(
            cases=chosen,
            solvers=args.solvers,
            batches=args.batches,
            evaluation=not args.no_evaluation,
            summaries=args.summaries,
            output=output,
            progress=lambda message: print(f"qp_study: {message}", file=sys.stderr),
        )
    except KeyboardInterrupt:
        print("\ninterrupted: nothing is saved", file=sys.stderr)
        return 130
    write_json_atomically(data, output / "qp_study.json")
    table = format_table(data)
    write_text_atomically(table + "\n", output / "qp_study.md")
    print(table)
    print(f"wrote {output / 'qp_study.json'} and {output / 'qp_study.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
