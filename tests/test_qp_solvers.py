"""The cbf_qp law's QP backends (systems/qp_solvers.py) and the study's.

Every available backend, through SafetyFilterQp as the controller calls it,
meets the KKT conditions of tests/test_cbf_qp_controller.py to 1e-8 on QPs
recorded from paper-scenario runs (feasible, with a torque limit, and
infeasible) and on random ones, and agrees with the reference; the
selection of a backend, with and without DAQP installed, and its errors.
"""

import sys

import numpy as np
import pytest

from diagrams import qp_study
from systems import qp_solvers
from systems.cbf_qp_controller import SafetyFilterQp
from systems.qp_solvers import REFERENCE, SOLVER_VARIABLE, resolve_solver
from tests.test_cbf_qp_controller import QP_TOLERANCE, assert_kkt, normalised

SHIPPED = ["daqp", REFERENCE]
STUDIED = ["proxqp", "quadprog"]
PACKAGES = {**qp_solvers.PACKAGES, **qp_study.STUDY_PACKAGES}

# u of a fast backend against the reference's, / max(1, |u_nom|_inf). Both
# solve the QP to rounding (measured 1.3e-15 for DAQP and quadprog on the
# recorded paper QPs); an infeasible QP is the reference's own solve, from a
# guess that differs by that much (measured 2.9e-10: OSQP's and Clarabel's
# tolerances on the least-violation problem).
AGREEMENT = 1e-8


def require(solver):
    """Skips the test when the solver's package is missing."""
    if solver in PACKAGES:
        pytest.importorskip(PACKAGES[solver])
    return solver


def least_violation_kkt(u, u_nom, A, b, duals, limit_duals, limit, penalty):
    """The KKT conditions of min ||u - u_nom||^2 + penalty sum s s.t.
    A u + s >= b, s >= 0, |u_j| <= limit, on normalised rows, with s the
    violation: stationarity in u, 0 <= duals <= penalty, and complementary
    slackness of the rows and of s >= 0 ((penalty - dual) s = 0). The
    multipliers are of order penalty: their bounds are relative to it."""
    A_hat, b_hat, norms = normalised(A, b)
    duals_hat = duals * norms
    scale = max(1.0, np.abs(u_nom).max())
    gradient = 2.0 * (u - u_nom) - A_hat.T @ duals_hat - limit_duals
    assert np.abs(gradient).max() <= QP_TOLERANCE * scale
    residual = A_hat @ u - b_hat
    slack = np.maximum(-residual, 0.0)
    assert duals_hat.min() >= -QP_TOLERANCE * penalty
    assert duals_hat.max() <= penalty * (1.0 + QP_TOLERANCE)
    met = slack == 0.0
    assert np.abs(duals_hat[met] * residual[met]).max(initial=0.0) <= (
        QP_TOLERANCE * scale
    )
    assert np.abs((penalty - duals_hat) * slack).max() <= QP_TOLERANCE * penalty
    assert np.abs(u).max() <= limit + QP_TOLERANCE
    gap = np.where(limit_duals > 0, u + limit, limit - u)
    assert np.abs(limit_duals * gap).max() <= QP_TOLERANCE * scale


@pytest.fixture(scope="module")
def recorded():
    """QPs of two short runs (the reference's): the paper scenario's first
    0.3 s (continuous, alpha 10), and the torque-limited case to its exit
    at 0.165 s (alpha 100, 3 N m: infeasible from 0.137 s)."""
    paper, limited = qp_study.CASES[0], qp_study.CASES[2]
    paper = qp_study.Case(paper.name, paper.description, True, 10.0, None, 0.3)
    return {case.name: qp_study.record_qps(case)[0] for case in (paper, limited)}


def filter_all(qps, solver, *, cold=False):
    """Every recorded QP through one SafetyFilterQp, in order."""
    m, n = qps.A.shape[1:]
    dut = SafetyFilterQp(n, m, torque_limit=qps.torque_limit, solver=solver)
    solutions = []
    for u_nom, A, b in zip(qps.u_nom, qps.A, qps.b, strict=True):
        if cold:
            dut.reset()
        solutions.append(dut.solve(u_nom, A, b))
    return dut, solutions


def assert_solutions_meet_kkt(qps, solutions):
    for u_nom, A, b, solution in zip(qps.u_nom, qps.A, qps.b, solutions, strict=True):
        if solution.feasible:
            assert_kkt(
                solution.u,
                u_nom,
                A,
                b,
                solution.duals,
                solution.limit_duals,
                limit=qps.torque_limit,
            )
        else:
            least_violation_kkt(
                solution.u,
                u_nom,
                A,
                b,
                solution.duals,
                solution.limit_duals,
                qps.torque_limit,
                qps.slack_penalty,
            )


@pytest.fixture(scope="module")
def reference_solutions(recorded):
    return {name: filter_all(qps, REFERENCE)[1] for name, qps in recorded.items()}


@pytest.mark.parametrize("solver", SHIPPED)
@pytest.mark.parametrize("cold", [False, True], ids=["warm", "cold"])
def test_recorded_qps_meet_the_kkt_conditions(recorded, solver, cold):
    require(solver)
    for qps in recorded.values():
        _, solutions = filter_all(qps, solver, cold=cold)
        assert_solutions_meet_kkt(qps, solutions)


@pytest.mark.parametrize("solver", ["daqp", *STUDIED])
def test_recorded_qps_agree_with_the_reference(recorded, reference_solutions, solver):
    # The fast backends solve the feasible QPs themselves and hand the
    # infeasible ones (619 of the torque-limited case's 1945) to the
    # reference: the same feasibility everywhere, u to AGREEMENT.
    require(solver)
    for name, qps in recorded.items():
        reference = reference_solutions[name]
        if solver in STUDIED:
            result = qp_study.solve_all(qps, solver, warm=False, batches=1)
            feasible, u = result.feasible, result.u
            delegated = int(result.delegated.sum())
        else:
            dut, solutions = filter_all(qps, solver)
            feasible = np.array([s.feasible for s in solutions])
            u = np.array([s.u for s in solutions])
            delegated = dut.backend.delegations
        expected = np.array([s.feasible for s in reference])
        np.testing.assert_array_equal(feasible, expected)
        assert delegated == np.count_nonzero(~expected)
        scale = np.maximum(1.0, np.abs(qps.u_nom).max(axis=1))
        difference = np.abs(u - np.array([s.u for s in reference])).max(axis=1)
        assert (difference / scale).max() <= AGREEMENT
    assert np.count_nonzero(~expected) > 0  # the torque-limited case's


def test_study_backends_meet_their_measured_accuracy(recorded):
    # quadprog, cold (it has no warm start), solves exactly like DAQP;
    # ProxQP meets 1e-8 cold, but warm-started from its previous result
    # its complementarity was 9.8e-7 on the paper QPs and 4.5e-5 on the
    # torque-limited ones: one reason it is not the choice (qp_study).
    for solver, warm, tolerance in (
        ("quadprog", False, QP_TOLERANCE),
        ("proxqp", False, QP_TOLERANCE),
        ("proxqp", True, 1e-4),
    ):
        if solver in PACKAGES:
            try:
                __import__(PACKAGES[solver])
            except ImportError:
                continue
        for qps in recorded.values():
            result = qp_study.solve_all(qps, solver, warm=warm, batches=1)
            kkt = qp_study.kkt_residuals(qps, result)["feasible"]
            assert max(kkt.values()) <= tolerance, (solver, warm, kkt)


def random_qps(seed, count, *, rows=4, inputs=3):
    """(u_nom, A, b) with rows of every scale: some with u_nom admitted,
    most not, a few infeasible under a limit of 10."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        A = rng.normal(size=(rows, inputs)) * 10.0 ** rng.uniform(-2, 2, (rows, 1))
        u_nom = rng.normal(scale=5.0, size=inputs)
        x = rng.normal(scale=6.0, size=inputs)  # a point every row admits
        b = A @ x - np.abs(rng.normal(size=rows)) * np.linalg.norm(A, axis=1)
        yield u_nom, A, b


@pytest.mark.parametrize("solver", SHIPPED)
@pytest.mark.parametrize("limit", [None, 10.0])
def test_random_qps_meet_the_kkt_conditions(solver, limit):
    require(solver)
    dut = SafetyFilterQp(3, 4, torque_limit=limit, solver=solver)
    reference = SafetyFilterQp(3, 4, torque_limit=limit, solver=REFERENCE)
    counts = {True: 0, False: 0}
    for u_nom, A, b in random_qps(7, 300):
        solution = dut.solve(u_nom, A, b)
        expected = reference.solve(u_nom, A, b)
        assert solution.feasible == expected.feasible
        counts[solution.feasible] += 1
        scale = max(1.0, np.abs(u_nom).max())
        np.testing.assert_allclose(
            solution.u, expected.u, rtol=0, atol=AGREEMENT * scale
        )
        if solution.feasible:
            assert_kkt(
                solution.u,
                u_nom,
                A,
                b,
                solution.duals,
                solution.limit_duals,
                limit=limit,
            )
        else:
            least_violation_kkt(
                solution.u, u_nom, A, b, solution.duals, solution.limit_duals,
                limit, 1e4,
            )  # fmt: skip
    if limit is None:
        assert counts[False] == 0
    else:
        assert counts[False] > 0  # x beyond the limit: some are infeasible
    assert counts[True] > 100


@pytest.mark.parametrize("solver", SHIPPED)
def test_closed_forms(solver):
    # The tests of test_cbf_qp_controller.py, with every backend: one active
    # row is the projection; a . u >= 20 under |u_j| <= 10 has the least
    # violation u = (10, -1), slack 10; then feasible again.
    require(solver)
    dut = SafetyFilterQp(2, 2, torque_limit=10.0, solver=solver)
    A = np.array([[1.0, 0.0], [0.3, 1.0]])
    solution = dut.solve(np.array([3.0, -1.0]), A, np.array([20.0, 0.0]))
    assert not solution.feasible and solution.iterations > 0
    np.testing.assert_allclose(solution.u, [10.0, -1.0], rtol=0, atol=QP_TOLERANCE)
    np.testing.assert_allclose(solution.slack, [10.0, 0.0], rtol=0, atol=QP_TOLERANCE)
    solution = dut.solve(np.array([3.0, -1.0]), A, np.array([5.0, 0.0]))
    assert solution.feasible and solution.iterations > 0
    np.testing.assert_allclose(solution.u, [5.0, -1.0], rtol=0, atol=QP_TOLERANCE)
    np.testing.assert_allclose(solution.duals, [4.0, 0.0], rtol=0, atol=QP_TOLERANCE)
    # an upper limit active: u_1 = 10, its multiplier negative
    solution = dut.solve(np.array([12.0, 1.0]), A, np.array([5.0, 0.0]))
    np.testing.assert_allclose(solution.u, [10.0, 1.0], rtol=0, atol=QP_TOLERANCE)
    np.testing.assert_allclose(
        solution.limit_duals, [-4.0, 0.0], rtol=0, atol=QP_TOLERANCE
    )
    # admitted: no solver
    solution = dut.solve(np.array([6.0, 1.0]), A, np.array([5.0, 0.0]))
    assert solution.iterations == 0
    np.testing.assert_array_equal(solution.u, [6.0, 1.0])


def test_daqp_hands_infeasible_qps_to_the_reference():
    # The reference's OSQP allowed one iteration: Clarabel solves the
    # least-violation problem, as without DAQP (the same test as
    # test_clarabel_solves_the_least_violation_problem_osqp_does_not).
    from pydrake.solvers import OsqpSolver

    require("daqp")
    dut = SafetyFilterQp(2, 2, torque_limit=10.0, solver="daqp")
    dut._options.SetOption(OsqpSolver.id(), "max_iter", 1)
    A = np.array([[1.0, 0.0], [0.3, 1.0]])
    solution = dut.solve(np.array([3.0, -1.0]), A, np.array([20.0, 0.0]))
    assert not solution.feasible and solution.fallback
    assert dut.backend.delegations == 1
    np.testing.assert_allclose(solution.u, [10.0, -1.0], rtol=0, atol=QP_TOLERANCE)
    # a feasible QP: DAQP's, not the reference's (which would now fail)
    solution = dut.solve(np.array([3.0, -1.0]), A, np.array([5.0, 0.0]))
    assert solution.feasible and dut.backend.delegations == 1


# --- Selection.

ALL = "auto, daqp, mathematicalprogram"


def test_auto_picks_daqp_when_it_imports(monkeypatch):
    require("daqp")
    monkeypatch.delenv(SOLVER_VARIABLE, raising=False)
    assert resolve_solver() == "daqp" == resolve_solver("auto")
    assert SafetyFilterQp(2, 3).solver == "daqp"
    assert qp_solvers.available_solvers() == ["daqp", REFERENCE]


def test_without_daqp_auto_is_the_reference(monkeypatch):
    # DAQP not importable (None in sys.modules makes `import daqp` fail).
    monkeypatch.setitem(sys.modules, "daqp", None)
    monkeypatch.delenv(SOLVER_VARIABLE, raising=False)
    assert not qp_solvers.importable("daqp")
    assert qp_solvers.available_solvers() == [REFERENCE]
    assert resolve_solver() == REFERENCE
    dut = SafetyFilterQp(2, 3)
    assert dut.solver == REFERENCE
    assert isinstance(dut.backend, qp_solvers.MathematicalProgramBackend)
    with pytest.raises(ValueError) as raised:
        SafetyFilterQp(2, 3, solver="daqp")
    assert str(raised.value) == (
        "solver: the QP solver 'daqp' needs the Python package daqp, which is "
        "not installed (pip install daqp, or choose auto or mathematicalprogram)"
    )
    monkeypatch.setenv(SOLVER_VARIABLE, "daqp")
    with pytest.raises(ValueError, match=f"^{SOLVER_VARIABLE}: the QP solver"):
        SafetyFilterQp(2, 3)


def test_the_argument_beats_the_environment_variable(monkeypatch):
    monkeypatch.setenv(SOLVER_VARIABLE, REFERENCE)
    assert SafetyFilterQp(2, 3).solver == REFERENCE
    monkeypatch.setenv(SOLVER_VARIABLE, " MathematicalProgram ")
    assert resolve_solver() == REFERENCE
    monkeypatch.setenv(SOLVER_VARIABLE, "")
    assert resolve_solver() == resolve_solver("auto")
    monkeypatch.setenv(SOLVER_VARIABLE, "osqp")
    assert resolve_solver(REFERENCE) == REFERENCE
    if qp_solvers.importable("daqp"):
        assert SafetyFilterQp(2, 3, solver="DAQP").solver == "daqp"


@pytest.mark.parametrize(
    "given, source",
    [("osqp", "solver"), ("proxqp", "solver"), ("", "solver")],
)
def test_a_bad_name_is_one_sentence(monkeypatch, given, source):
    monkeypatch.delenv(SOLVER_VARIABLE, raising=False)
    with pytest.raises(ValueError) as raised:
        SafetyFilterQp(2, 3, solver=given)
    assert str(raised.value) == (
        f"{source}: unknown QP solver {given!r}; expected one of {ALL}"
    )


def test_a_bad_environment_variable_is_one_sentence(monkeypatch):
    monkeypatch.setenv(SOLVER_VARIABLE, "gurobi")
    with pytest.raises(ValueError) as raised:
        SafetyFilterQp(2, 3)
    assert str(raised.value) == (
        f"{SOLVER_VARIABLE}: unknown QP solver 'gurobi'; expected one of {ALL}"
    )


# --- The law with DAQP.


def test_a_paper_run_with_daqp_is_the_reference_run_to_rounding():
    # 0.3 s of the paper scenario (continuous, alpha 10: the filter brings
    # the end effector within 5 mm of O_3): the QP statistics count DAQP's
    # solves as OSQP's were, and the summary numbers agree (measured
    # differences below 1e-12).
    from diagrams.run_scenario import simulate
    from tests.conftest import load_continuous_paper_scenario

    require("daqp")
    scenario = load_continuous_paper_scenario()
    results = {}
    for solver in ("daqp", REFERENCE):
        with qp_study.solver_environment(solver):
            results[solver] = simulate(
                scenario=scenario, controller="cbf_qp", duration=0.3
            ).summary
    fast, reference = results["daqp"], results[REFERENCE]
    assert fast["qp"]["infeasible"] == 0 and fast["qp"]["osqp_solves"] > 0
    assert not fast["collided"]
    np.testing.assert_allclose(
        fast["max_abs_torque"], reference["max_abs_torque"], rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        fast["min_clearance"]["obstacles"],
        reference["min_clearance"]["obstacles"],
        rtol=0,
        atol=1e-12,
    )
    assert fast["qp"]["mean_osqp_solve_us"] < reference["qp"]["mean_osqp_solve_us"]


# --- The study.


def test_the_study_writes_its_tables(tmp_path, capsys):
    # A 0.15 s paper case, the reference only (every machine has it): the
    # recorded QPs round-trip through their .npz, the reference meets the
    # KKT conditions and agrees with itself, and the tables print.
    import json

    case = qp_study.Case("short", "0.15 s", True, 10.0, None, 0.15)
    data = qp_study.run_study(
        cases=(case,), solvers=[REFERENCE], batches=1, output=tmp_path
    )
    row = data["cases"]["short"]["solvers"][REFERENCE]
    assert set(row) == {"cold", "warm"} and row["warm"]["kkt_met"]
    assert row["warm"]["max_u_difference"] == 0.0 and row["cold"]["delegated"] == 0
    times = data["evaluation"]["times"]
    assert set(times) == {"quadratic law alone", "barrier rows", REFERENCE}
    json.dumps(data)  # serialisable as it stands
    loaded = qp_study.RecordedQps.load(tmp_path / "qps_short.npz")
    assert len(loaded) == data["cases"]["short"]["qps"] > 0
    assert loaded.torque_limit is None and loaded.slack_penalty == 1e4
    table = qp_study.format_table(data)
    assert "| mathematicalprogram | warm |" in table
    assert "| quadratic law alone |" in table


def test_the_study_refuses_bad_names(capsys):
    with pytest.raises(SystemExit):
        qp_study.main(["--cases", "paper,nope", "--output", "unused"])
    assert "argument --cases: expected names among paper" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        qp_study.main(["--solvers", "osqp", "--output", "unused"])
    assert "argument --solvers: expected names among daqp" in capsys.readouterr().err
