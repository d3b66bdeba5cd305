"""The cbf_qp law: barrier rows, the QP, the LeafSystem, its keys and runs."""

import json

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Linearize

from diagrams import analysis
from diagrams.path_tracking import (
    initial_configuration,
    make_path_tracking_diagram,
    set_initial_conditions,
)
from diagrams.run_scenario import ScenarioSimulation, simulate
from diagrams.scenario import ScenarioError, load_scenario
from systems.cbf_qp_controller import (
    NO_AUTODIFF,
    CbfParameters,
    CbfQpController,
    SafetyFilterQp,
)
from systems.navigation_function import SphereWorld
from systems.path_tracking_controller import (
    ControllerParameters,
    PathTrackingController,
)
from systems.reference_path import CirclePath, TwoLinkKinematics
from tests import paper_model
from tests.conftest import (
    PAPER_SCENARIO,
    REPO,
    SUMMARY_KEYS,
    load_continuous_paper_scenario,
    make_arm_plant,
)
from tests.test_run_scenario import run_command_line

CENTERS = np.array([[0.5, 0.0], [0.5, 0.0], [0.9, -0.08]])
RADII = np.array([0.5, 0.09, 0.025])
WORLD = SphereWorld.make(CENTERS[0], RADII[0], CENTERS[1:], RADII[1:])
KINEMATICS = TwoLinkKinematics(l1=0.5, l2=0.5, base=np.zeros(2), elbow=1)
PATH = CirclePath(center=[0.5, 0.0], radius=0.3, kinematics=KINEMATICS, speed=0.5)

# The QP's tests: OSQP runs at eps 1e-10 with polishing, which makes its
# solution exact to rounding on the active set; 1e-8 is the accuracy the law
# promises (systems/cbf_qp_controller.py, OSQP_OPTIONS). Rows are compared
# after normalisation to unit length, so the tolerance is in N m.
QP_TOLERANCE = 1e-8


def make_dut(alpha=10.0, torque_limit=None):
    return CbfQpController(
        make_arm_plant(),
        "end_effector",
        PATH,
        WORLD,
        ControllerParameters(),
        CbfParameters(alpha=alpha, torque_limit=torque_limit),
    )


def context_for(dut, t, q, v, g=0.0, r=1.0):
    context = dut.CreateDefaultContext()
    context.SetTime(t)
    context.SetContinuousState([g, r])
    dut.get_input_port().FixValue(context, np.concatenate([q, v]))
    return context


def obstacle_values(x):
    """h_i = O_i(x) of (14)-(15), written out: the wall, then the obstacles."""
    squared = np.sum((x - CENTERS) ** 2, axis=-1)
    signs = np.array([-1.0, 1.0, 1.0])
    return signs * (squared - RADII**2)


def states_near_o3(count, seed=0):
    """(q, qdot, r) with the end effector between O_3 and the wall, moving."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        angle, radius = rng.uniform(-0.6, 0.2), rng.uniform(0.36, 0.499)
        x = np.array([0.5 + radius * np.cos(angle), radius * np.sin(angle)])
        if np.min(obstacle_values(x)) <= 0.0:
            continue
        yield KINEMATICS.inverse(x), 3.0 * rng.normal(size=2), rng.uniform(0, 6.3)


def normalised(A, b):
    norms = np.linalg.norm(A, axis=1)
    return A / norms[:, None], b / norms, norms


def test_ports_state_and_nominal_force_are_the_quadratic_laws():
    dut = make_dut()
    quadratic = PathTrackingController(
        make_arm_plant(),
        "end_effector",
        PATH,
        WORLD,
        ControllerParameters(law="quadratic"),
    )
    names = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert names == [
        quadratic.get_output_port(i).get_name()
        for i in range(quadratic.num_output_ports())
    ]
    assert dut.get_input_port().get_name() == "estimated_state"
    assert dut.num_continuous_states() == 2 and dut.params.law == "quadratic"
    q, v, r = next(states_near_o3(1))
    a, b = (
        context_for(dut, 0.7, q, v, 3.0, r),
        context_for(quadratic, 0.7, q, v, 3.0, r),
    )
    nominal = quadratic.GetOutputPort("generalized_force").Eval(b)
    np.testing.assert_array_equal(dut.EvalControlTerms(a).u_nominal, nominal)
    for name in names[1:]:
        np.testing.assert_array_equal(
            dut.GetOutputPort(name).Eval(a), quadratic.GetOutputPort(name).Eval(b)
        )
    np.testing.assert_array_equal(
        dut.EvalTimeDerivatives(a).CopyToVector(),
        quadratic.EvalTimeDerivatives(b).CopyToVector(),
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_rows_against_the_closed_form_model(seed):
    # a_i = grad O_i^T J M^-1 and hdd_i(u = 0) from the paper's M, C, D and J
    # (tests/paper_model.py), Jdot qdot by a central difference of J along
    # qdot (step 1e-6: truncation 1e-12, rounding 1e-10 of |J| ~ 1).
    dut = make_dut()
    for q, v, r in states_near_o3(5, seed):
        rows = dut.EvalControlTerms(context_for(dut, 0.4, q, v, 0.0, r)).rows
        x, J = paper_model.forward_kinematics(q), paper_model.jacobian(q)
        step = 1e-6
        Jdot_v = (
            (paper_model.jacobian(q + step * v) - paper_model.jacobian(q - step * v))
            / (2 * step)
            @ v
        )
        signs = np.array([-1.0, 1.0, 1.0])
        grad = 2.0 * signs[:, None] * (x - CENTERS)
        M = paper_model.mass_matrix(q)
        A = grad @ J @ np.linalg.inv(M)
        drift = -paper_model.coriolis_matrix(q, v) @ v - paper_model.D @ v
        xdot = J @ v
        free = 2.0 * signs * (xdot @ xdot) + grad @ Jdot_v + A @ drift
        alpha = 10.0
        h, h_dot = obstacle_values(x), grad @ xdot
        np.testing.assert_allclose(rows.h, h, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(rows.h_dot, h_dot, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(rows.A, A, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(rows.h_ddot_free, free, rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(
            rows.b,
            -(free + 2 * alpha * h_dot + alpha**2 * h),
            rtol=1e-8,
            atol=1e-8,
        )


def simulated_rows(scenario, duration, delta):
    """The cbf_qp loop of `scenario` sampled every `delta` s: for each sample
    (h of the logged q, the rows, the force, the set of active rows)."""
    scenario.controller.law = "cbf_qp"
    diagram, handles = make_path_tracking_diagram(scenario)
    simulator = Simulator(diagram)
    config = SimulatorConfig(
        integration_scheme="runge_kutta5",
        accuracy=1e-13,
        max_step_size=delta,
        use_error_control=True,
    )
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    q0, r0 = initial_configuration(scenario, handles)
    set_initial_conditions(diagram, handles, context, q0, r0)
    simulator.Initialize()
    plant, controller = handles.plant, handles.controller
    world = handles.world
    samples = []
    for k in range(round(duration / delta) + 1):
        simulator.AdvanceTo(k * delta)
        q = plant.GetPositions(plant.GetMyContextFromRoot(context))
        x = handles.kinematics.forward(q)
        h = world.signs * (np.sum((x - world.centers) ** 2, axis=1) - world.radii**2)
        terms = controller.EvalControlTerms(controller.GetMyContextFromRoot(context))
        samples.append((h, terms.rows, terms.u, tuple(terms.solution.duals > 0)))
    return samples


@pytest.mark.parametrize(
    "name, duration, rtol",
    [
        # Measured errors: 2.5e-9 of max |hdd| = 2.1 m^2/s^2 (paper arm);
        # 8.6e-5 of 8.6 (spatial arm, with gravity: faster modes).
        ("paper_experiment", 0.3, 1e-8),
        ("spatial_arm", 0.1, 1e-4),
    ],
)
def test_rows_match_finite_differences_of_h_along_a_motion(name, duration, rtol):
    # Along a cbf_qp run integrated to accuracy 1e-13 (RK5), hd and hdd
    # from Richardson-extrapolated central differences of h(q(t)) at steps
    # delta and 2 delta (truncation O(delta^4): halving delta divides the
    # error by 13 here; rounding and integration error ~1e-13 / delta^2 =
    # 1e-7 at most) against h_dot and a . u + hdd(u = 0) of the rows. Samples
    # whose stencil sees the active set change are left out: there u has a
    # kink and hdd is not smooth.
    if name == "paper_experiment":
        scenario = load_continuous_paper_scenario()
    else:
        scenario = load_scenario(REPO / "models" / f"{name}.yaml")
    delta = 1e-3
    samples = simulated_rows(scenario, duration, delta)
    h = np.array([s[0] for s in samples])
    i = np.arange(2, len(samples) - 2)
    first = (8 * (h[i + 1] - h[i - 1]) - (h[i + 2] - h[i - 2])) / (12 * delta)
    near = (h[i + 1] - 2 * h[i] + h[i - 1]) / delta**2
    far = (h[i + 2] - 2 * h[i] + h[i - 2]) / (4 * delta**2)
    second = (4 * near - far) / 3
    keep = np.array([len({samples[j + o][3] for o in range(-2, 3)}) == 1 for j in i])
    assert keep.mean() > 0.9
    h_dot = np.array([samples[j][1].h_dot for j in i])
    h_ddot = np.array([s[1].A @ s[2] + s[1].h_ddot_free for s in samples])[i]
    scale = np.abs(h_ddot).max()
    np.testing.assert_allclose(
        h_dot[keep], first[keep], rtol=0, atol=rtol * np.abs(h_dot).max()
    )
    np.testing.assert_allclose(h_ddot[keep], second[keep], rtol=0, atol=rtol * scale)
    # Some rows were active: the test saw the filter at work.
    assert any(any(s[3]) for s in samples)


def test_one_active_constraint_is_the_projection():
    # With one violated row and the projection onto its half-space meeting
    # the others, the QP's solution is that projection:
    # u = u_nom + max(0, b - a . u_nom) / ||a||^2 a.
    dut = make_dut()
    checked = 0
    for q, v, r in states_near_o3(400):
        terms = dut.EvalControlTerms(context_for(dut, 0.4, q, v, 0.0, r))
        A, b, u_nom = terms.rows.A, terms.rows.b, terms.u_nominal
        violated = np.nonzero(A @ u_nom < b)[0]
        if violated.size != 1:
            continue
        a, bi = A[violated[0]], b[violated[0]]
        projection = u_nom + max(0.0, bi - a @ u_nom) / (a @ a) * a
        A_hat, b_hat, _ = normalised(A, b)
        others = np.delete(np.arange(len(b)), violated[0])
        if np.any(A_hat[others] @ projection < b_hat[others] + 1e-6):
            continue  # another row is (nearly) active too
        scale = max(1.0, np.abs(u_nom).max())
        np.testing.assert_allclose(
            terms.u, projection, rtol=0, atol=QP_TOLERANCE * scale
        )
        checked += 1
        if checked == 10:
            break
    assert checked == 10


def assert_kkt(u, u_nom, A, b, duals, limit_duals=None, limit=None):
    """Stationarity, primal and dual feasibility, complementary slackness of
    min ||u - u_nom||^2 s.t. A u >= b (|u_j| <= limit), on normalised rows."""
    A_hat, b_hat, norms = normalised(A, b)
    duals_hat = duals * norms
    limit_duals = np.zeros_like(u) if limit_duals is None else limit_duals
    scale = max(1.0, np.abs(u_nom).max())
    gradient = 2.0 * (u - u_nom) - A_hat.T @ duals_hat - limit_duals
    assert np.abs(gradient).max() <= QP_TOLERANCE * scale
    residual = A_hat @ u - b_hat
    assert residual.min() >= -QP_TOLERANCE
    assert duals_hat.min() >= -QP_TOLERANCE
    assert np.abs(duals_hat * residual).max() <= QP_TOLERANCE * scale
    if limit is not None:
        assert np.abs(u).max() <= limit + QP_TOLERANCE
        # Lower bound active: dual >= 0; upper bound active: dual <= 0.
        gap = np.where(limit_duals > 0, u + limit, limit - u)
        assert np.abs(limit_duals * gap).max() <= QP_TOLERANCE * scale


def test_two_active_constraints_meet_the_kkt_conditions():
    # Two rows active at the solution (the wall and O_3, whose normals differ
    # between them): the vertex A_active u = b_active, with multipliers >= 0.
    dut = make_dut()
    checked = 0
    for q, v, r in states_near_o3(400, seed=2):
        terms = dut.EvalControlTerms(context_for(dut, 0.4, q, v, 0.0, r))
        solution, rows = terms.solution, terms.rows
        active = np.nonzero(solution.duals * np.linalg.norm(rows.A, axis=1) > 1e-6)[0]
        if active.size != 2:
            continue
        assert_kkt(terms.u, terms.u_nominal, rows.A, rows.b, solution.duals)
        vertex = np.linalg.solve(rows.A[active], rows.b[active])
        scale = max(1.0, np.abs(terms.u_nominal).max())
        np.testing.assert_allclose(terms.u, vertex, rtol=0, atol=QP_TOLERANCE * scale)
        checked += 1
        if checked == 5:
            break
    assert checked == 5


def test_a_row_and_a_torque_limit_meet_the_kkt_conditions():
    dut = make_dut(torque_limit=5.0)
    checked = 0
    for q, v, r in states_near_o3(400, seed=3):
        terms = dut.EvalControlTerms(context_for(dut, 0.4, q, v, 0.0, r))
        solution, rows = terms.solution, terms.rows
        if not solution.feasible or not np.any(solution.limit_duals != 0):
            continue
        if not np.any(solution.duals > 0):
            continue
        assert_kkt(
            terms.u,
            terms.u_nominal,
            rows.A,
            rows.b,
            solution.duals,
            solution.limit_duals,
            limit=5.0,
        )
        checked += 1
        if checked == 5:
            break
    assert checked == 5


def test_an_admissible_nominal_force_is_not_changed():
    dut = make_dut()
    q = KINEMATICS.inverse(np.array([0.5, 0.25]))  # far from every circle
    terms = dut.EvalControlTerms(context_for(dut, 0.4, q, np.zeros(2), 0.0, 1.6))
    assert np.all(terms.rows.A @ terms.u_nominal >= terms.rows.b)
    np.testing.assert_array_equal(terms.u, terms.u_nominal)
    assert terms.solution.iterations == 0 and terms.solution.feasible


def test_least_violation_of_an_infeasible_qp():
    # a . u >= 20 with |u_j| <= 10 and a = (1, 0): infeasible; the least
    # violation is u_1 = 10 (violation 10), and u_2 stays at u_nom's -1 (the
    # second row, 0.3 u_1 + u_2 >= 0, holds there).
    dut = SafetyFilterQp(2, 2, torque_limit=10.0)
    A = np.array([[1.0, 0.0], [0.3, 1.0]])
    b = np.array([20.0, 0.0])
    solution = dut.solve(np.array([3.0, -1.0]), A, b)
    assert not solution.feasible
    np.testing.assert_allclose(solution.u, [10.0, -1.0], rtol=0, atol=QP_TOLERANCE)
    np.testing.assert_allclose(solution.slack, [10.0, 0.0], rtol=0, atol=QP_TOLERANCE)
    # Feasible again: the same filter solves the QP exactly.
    solution = dut.solve(np.array([3.0, -1.0]), A, np.array([5.0, 0.0]))
    assert solution.feasible
    np.testing.assert_allclose(solution.u, [5.0, -1.0], rtol=0, atol=QP_TOLERANCE)


def test_clarabel_solves_the_least_violation_problem_osqp_does_not():
    # The infeasible QP above, with OSQP allowed one iteration: it cannot
    # solve the least-violation problem, Clarabel does, to the same closed
    # form (u = (10, -1), violation 10) to 1e-8 (its tolerances are 1e-12).
    from pydrake.solvers import OsqpSolver

    dut = SafetyFilterQp(2, 2, torque_limit=10.0)
    dut._options.SetOption(OsqpSolver.id(), "max_iter", 1)
    A = np.array([[1.0, 0.0], [0.3, 1.0]])
    solution = dut.solve(np.array([3.0, -1.0]), A, np.array([20.0, 0.0]))
    assert not solution.feasible and solution.fallback
    np.testing.assert_allclose(solution.u, [10.0, -1.0], rtol=0, atol=QP_TOLERANCE)
    np.testing.assert_allclose(solution.slack, [10.0, 0.0], rtol=0, atol=QP_TOLERANCE)


def h_along(trajectory):
    """h_i(q(t)) from the logged joint positions, by the paper's closed form."""
    x = np.array([paper_model.forward_kinematics(q) for q in trajectory.q])
    return obstacle_values(x[:, None, :])


def test_h_stays_positive_where_the_qp_was_feasible():
    # The paper scenario's r(0) = pi/3: the quadratic law runs into O_3 at
    # 0.107 s; its filtered form never leaves F.
    scenario = load_continuous_paper_scenario()
    naive = simulate(scenario=scenario, controller="quadratic", duration=0.3)
    assert naive.summary["collided"] and naive.summary["collision"]["obstacle"] == 1
    result = simulate(scenario=scenario, controller="cbf_qp", duration=1.0)
    qp = result.summary["qp"]
    assert qp["infeasible"] == 0 and qp["osqp_solves"] > 0
    assert qp["solves"] > 0 and qp["mean_solve_us"] > 0
    assert not result.summary["collided"]
    h = h_along(result.trajectory)
    assert h.min() > 0.0
    # The filter was needed: it brought the end effector within 5 mm of O_3.
    assert result.summary["min_clearance"]["obstacles"][1] < 0.005


def torque_limited_scenario():
    # alpha = 100 lets the arm approach O_3 fast; 3 N m cannot brake it.
    scenario = load_continuous_paper_scenario()
    scenario.controller.law = "cbf_qp"
    scenario.controller.cbf.alpha = 100.0
    scenario.controller.cbf.torque_limit = 3.0
    scenario.simulation.duration = 0.3
    return scenario


def test_an_infeasible_run_is_counted_and_the_statistics_reset_per_run():
    simulation = ScenarioSimulation(torque_limited_scenario())
    first = simulation.run()
    qp = first.summary["qp"]
    assert qp["infeasible"] > 0
    assert 0.0 < qp["first_infeasible_time"] < first.summary["collision"]["time"]
    # Infeasible only while the arm cannot be braked; h stays >= 0 up to then.
    tr = first.trajectory
    before = tr.t < qp["first_infeasible_time"]
    assert h_along(tr)[before].min() > 0.0
    assert first.summary["collision"]["cause"] == "qp_infeasible"
    assert np.abs(tr.torque).max() <= 3.0 + 1e-9
    # The same diagram run again (as Monte Carlo does): the counts restart,
    # and the run repeats exactly (the integrator and the warm start are
    # reset with the context).
    second = simulation.run()
    assert second.summary["qp"]["infeasible"] == qp["infeasible"]
    assert second.summary["qp"]["first_infeasible_time"] == qp["first_infeasible_time"]
    assert second.summary["qp"]["solves"] == qp["solves"]


def write_scenario(tmp_path, **controller):
    from pydrake.common.yaml import yaml_dump, yaml_load

    data = yaml_load(filename=str(PAPER_SCENARIO))
    data["controller"].update(controller)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml_dump(data))
    return path


def test_scenario_keys_build_the_cbf_qp_controller(tmp_path):
    path = write_scenario(
        tmp_path, law="cbf_qp", cbf={"alpha": 3.0, "torque_limit": 12.5}
    )
    scenario = load_scenario(path)
    _, handles = make_path_tracking_diagram(scenario)
    assert isinstance(handles.controller, CbfQpController)
    assert handles.controller.cbf == CbfParameters(alpha=3.0, torque_limit=12.5)
    defaults = load_scenario(write_scenario(tmp_path, law="cbf_qp"))
    assert defaults.cbf_parameters() == CbfParameters(alpha=10.0, torque_limit=None)
    assert defaults.to_dict()["controller"]["cbf"] == {
        "alpha": 10.0,
        "torque_limit": None,
    }


# Bad controller.cbf values: tests/test_validation.py (CASES, "cbf ...").


def test_scalar_conversion_raises_one_clear_error():
    dut = make_dut()
    for convert in (
        dut.ToAutoDiffXd,
        dut.ToSymbolic,
        lambda: dut.ToScalarType[AutoDiffXd](),
    ):
        with pytest.raises(TypeError) as raised:
            convert()
        assert str(raised.value) == NO_AUTODIFF
    assert dut.ToAutoDiffXdMaybe() is None
    builder = DiagramBuilder()
    builder.AddSystem(make_dut())
    diagram = builder.Build()
    with pytest.raises(TypeError) as raised:
        diagram.ToAutoDiffXd()
    assert str(raised.value) == NO_AUTODIFF
    context = dut.CreateDefaultContext()
    dut.get_input_port().FixValue(context, np.zeros(4))
    with pytest.raises(TypeError) as raised:
        Linearize(dut, context)
    assert str(raised.value) == NO_AUTODIFF


def test_analysis_refuses_the_cbf_qp_law(tmp_path, capsys):
    path = write_scenario(tmp_path, law="cbf_qp")
    with pytest.raises(ScenarioError) as raised:
        analysis.make_analysis_diagram(load_scenario(path))
    assert str(raised.value) == f"controller.law: cannot be analysed: {NO_AUTODIFF}"
    assert analysis.main(["--scenario", str(path), "--output", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == f"error: {raised.value}"


def test_command_line_runs_cbf_qp(tmp_path):
    completed = run_command_line(
        "--scenario",
        str(PAPER_SCENARIO),
        "--controller",
        "cbf_qp",
        "--duration",
        "0.05",
        "--output",
        str(tmp_path),
    )
    assert completed.returncode == 0, completed.stderr
    assert "Polishing" not in completed.stdout  # OSQP's console is quiet
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS and summary["controller"] == "cbf_qp"
    assert summary["qp"]["solves"] > 0 and summary["qp"]["infeasible"] == 0
