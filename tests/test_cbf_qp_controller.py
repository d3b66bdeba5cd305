"""The cbf_qp law: barrier rows, the QP, the LeafSystem, its keys and runs."""

import json
from decimal import Decimal, getcontext

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import Linearize

from diagrams import analysis
from diagrams.path_tracking import (
    initial_configuration,
    make_path_tracking_diagram,
    set_initial_conditions,
)
from diagrams.robot import load_plant
from diagrams.run_scenario import ScenarioSimulation, simulate
from diagrams.scenario import ScenarioError, load_scenario
from systems.cbf_qp_controller import (
    NO_AUTODIFF,
    CbfParameters,
    CbfQpController,
    SafetyFilterQp,
    shape_hessian,
)
from systems.kinematics import RobotPoints
from systems.navigation_function import ShapeWorld, SphereWorld, factor_values
from systems.path_tracking_controller import (
    ControllerParameters,
    PathTrackingController,
)
from systems.reference_path import CirclePath, TwoLinkKinematics
from systems.shapes import Sphere, Superellipsoid, shape_function, signed_distance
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


# --- A ShapeWorld: one barrier per (point, shape) pair.

# Superellipsoids of every kind the Hessian serves: 2-D and 3-D, p = 2, 4, 8,
# rotated, semi-axes of different lengths.
HESSIAN_SHAPES = [
    Superellipsoid.make(center, semi_axes, p, rotation)
    for center, semi_axes, rotation in (
        ([0.5, -0.1], [0.2, 0.08], [0.7]),
        ([0.5, -0.1, 0.3], [0.2, 0.08, 0.12], [0.3, -0.5, 1.1]),
    )
    for p in (2, 4, 8)
]


def points_around(shape, count, rng):
    """Points at up to twice the semi-axes from the centre, along every axis."""
    d = shape.dimension
    return [
        shape.center + shape.rotation @ (shape.semi_axes * rng.uniform(-2, 2, d))
        for _ in range(count)
    ]


@pytest.mark.parametrize(
    "shape", HESSIAN_SHAPES, ids=lambda s: f"{s.dimension}d-p{s.exponent}"
)
@pytest.mark.parametrize("wall", [False, True])
def test_shape_hessian_is_the_derivative_of_the_shape_gradient(shape, wall):
    # Against AutoDiffXd of shapes.shape_function's gradient (exact up to
    # rounding: measured 1.9e-15 of max |H|, so 1e-13) and against central
    # differences of that gradient, step h = 1e-6 m: truncation h^2 |D^3 O|
    # / 6, where D^3 O is homogeneous of degree -1 in y (for p > 2 it grows
    # like 1 / |w| towards the centre), rounding eps |grad O| / h ~ 1e-11;
    # measured up to 7.1e-8 of max |H| (p = 4, a point near the centre),
    # 4e-11 for p = 2, so 3e-7.
    step = 1e-6
    for x in points_around(shape, 20, np.random.default_rng(shape.exponent)):
        dut = shape_hessian(shape, x, wall=wall)
        scale = np.abs(dut).max()
        # symmetric up to the rounding of R H R^T
        np.testing.assert_allclose(dut, dut.T, rtol=0, atol=4e-16 * scale)
        _, gradient = shape_function(
            shape, InitializeAutoDiff(x).reshape(-1), wall=wall
        )
        np.testing.assert_allclose(
            dut, ExtractGradient(gradient), rtol=0, atol=1e-13 * scale
        )
        columns = [
            (
                shape_function(shape, x + step * e, wall=wall)[1]
                - shape_function(shape, x - step * e, wall=wall)[1]
            )
            / (2 * step)
            for e in np.eye(shape.dimension)
        ]
        np.testing.assert_allclose(
            dut, np.column_stack(columns), rtol=0, atol=3e-7 * scale
        )


def test_shape_hessian_of_a_sphere_and_at_the_centre():
    sphere = Sphere.make([0.1, 0.2, 0.3], 0.4)
    x = np.array([0.5, -0.2, 0.0])
    np.testing.assert_array_equal(shape_hessian(sphere, x, wall=False), 2 * np.eye(3))
    np.testing.assert_array_equal(shape_hessian(sphere, x, wall=True), -2 * np.eye(3))
    _, gradient = shape_function(sphere, InitializeAutoDiff(x).reshape(-1), wall=True)
    np.testing.assert_array_equal(ExtractGradient(gradient), -2 * np.eye(3))
    for shape in HESSIAN_SHAPES:
        at_centre = shape_hessian(shape, shape.center.copy(), wall=False)
        if shape.exponent == 2:
            # The constant Hessian 2 a_min^2 R diag(1/a^2) R^T, exactly the
            # value away from the centre (the same operations).
            x = shape.center + 0.3 * shape.semi_axes
            np.testing.assert_array_equal(
                at_centre, shape_hessian(shape, x, wall=False)
            )
        else:
            # n^2 is not C^2 at the centre for p > 2; the value given there.
            np.testing.assert_array_equal(at_centre, np.zeros_like(at_centre))


def high_precision_hessian_w(w, p):
    """Hess_w n^2 of n^2 = S^(2/p), S = sum w_j^p, unscaled, in 40-digit
    decimals (whose exponent range does not overflow at 1e40000)."""
    getcontext().prec = 40
    w = [Decimal(float(x)) for x in w]
    S = sum(x**p for x in w)
    first, second = S ** (Decimal(2) / p - 2), S ** (Decimal(2) / p - 1)
    d = len(w)
    return np.array(
        [
            [
                float(
                    2 * (2 - p) * first * w[j] ** (p - 1) * w[k] ** (p - 1)
                    + (2 * (p - 1) * second * w[j] ** (p - 2) if j == k else 0)
                )
                for k in range(d)
            ]
            for j in range(d)
        ]
    )


@pytest.mark.parametrize("p", [100, 1000, 10000])
def test_shape_hessian_does_not_overflow_for_a_large_exponent(p):
    # At points from 1e-3 to 1e3 semi-axes away, where S = sum w_j^p reaches
    # 1e30000, against the unscaled formula in 40-digit decimals. The
    # rounding of w is raised to the power p - 2: a relative error of about
    # p eps of max |H|, so 10 p eps.
    shape = Superellipsoid.make([0.5, -0.1, 0.3], [0.2, 0.08, 0.12], p, [0.3, 0, 1])
    a, R = shape.semi_axes, shape.rotation
    rng = np.random.default_rng(p)
    for scale in (1e-3, 1.0, 1e3):
        x = shape.center + R @ (scale * a * rng.uniform(-1, 1, 3))
        dut = shape_hessian(shape, x, wall=False)
        w = R.T @ (x - shape.center) / a
        expected = (
            shape.a_min**2 * R @ (high_precision_hessian_w(w, p) / np.outer(a, a)) @ R.T
        )
        np.testing.assert_allclose(
            dut, expected, rtol=0, atol=10 * p * 2.2e-16 * np.abs(expected).max()
        )


# The spatial arm (models/spatial_arm.yaml's wall, path and start) with two
# collision spheres, one on each link (the forearm's under the wall too), and
# one rotated ellipsoid across the end effector's way to the path: the
# quadratic law runs the end effector into it at 0.062 s.
SHAPE_SPHERES = [
    {"frame": "forearm", "offset": [0.38, 0.0, 0.0], "radius": 0.02,
     "inside_boundary": True},
    {"frame": "upper_arm", "offset": [0.45, 0.0, 0.0], "radius": 0.04},
]  # fmt: skip
SHAPE_OBSTACLE = {
    "center": [0.655, -0.165, 0.392],
    "semi_axes": [0.05, 0.025, 0.035],
    "rotation": [0.3, -0.2, 0.6],
}


@pytest.fixture(scope="module")
def shape_scenario():
    """The scenario, law cbf_qp. load_scenario accepts it (the obstacle
    inside the wall, the path and every sphere clear of it by epsilon) but
    takes 30 to 60 s to check it, with ~11000 exact distances to the
    ellipsoid at 3 ms each: the test reads it unchecked."""
    from pydrake.common.yaml import yaml_dump, yaml_load

    from diagrams.scenario import scenario_from_yaml

    data = yaml_load(filename=str(REPO / "models" / "spatial_arm.yaml"))
    data["arm"]["collision_spheres"] = SHAPE_SPHERES
    data["workspace"]["obstacles"] = [SHAPE_OBSTACLE]
    # lambda large enough that kU(0) is off the plateau (no PlateauWarning
    # when the file is checked; neither the quadratic law nor the QP reads it)
    data["controller"]["lambda"] = 1e4
    data["controller"]["law"] = "cbf_qp"
    return scenario_from_yaml(yaml_dump(data))


@pytest.fixture(scope="module")
def shape_dut(shape_scenario):
    return make_path_tracking_diagram(shape_scenario.copy())


class IndependentModel:
    """h_m(q) and qdd(q, v, u) without the controller's code: each point by
    its own CalcPointsPositions, each factor by shapes.shape_function, qdd
    by the plant's forward dynamics (gravity and joint damping included)
    with u applied as a generalized force."""

    def __init__(self, world):
        self.world = world
        self.plant = load_plant("package://navtrack/spatial_arm.urdf")
        self.context = self.plant.CreateDefaultContext()
        frames = [("end_effector", np.zeros(3))]
        frames += [(s.frame, s.offset) for s in world.spheres]
        self.frames = [(self.plant.GetFrameByName(f), o) for f, o in frames]
        self.plant.get_actuation_input_port().FixValue(
            self.context, np.zeros(self.plant.num_actuators())
        )

    def points(self, q):
        self.plant.SetPositions(self.context, q)
        world = self.plant.world_frame()
        return [
            self.plant.CalcPointsPositions(self.context, frame, offset, world)[:, 0]
            for frame, offset in self.frames
        ]

    def h(self, q):
        points = self.points(q)
        return np.array(
            [
                shape_function(pair.function, points[pair.point], wall=pair.wall)[0]
                for pair in self.world.pairs
            ]
        )

    def qdd(self, q, v, u):
        self.plant.SetPositions(self.context, q)
        self.plant.SetVelocities(self.context, v)
        self.plant.get_applied_generalized_force_input_port().FixValue(self.context, u)
        return self.plant.EvalTimeDerivatives(self.context).CopyToVector()[q.size :]


def shape_states(handles, count, seed):
    """(q, qdot) near the start, every point clear of every shape, moving."""
    rng = np.random.default_rng(seed)
    q0 = handles.controller.path.phi(np.pi)
    model = IndependentModel(handles.world)
    states = []
    while len(states) < count:
        q = q0 + rng.uniform(-0.3, 0.3, q0.size)
        if model.h(q).min() > 0.0:
            states.append((q, rng.normal(size=q0.size)))
    return states


def test_pair_rows_match_finite_differences_along_the_vector_field(shape_dut):
    # One row per (point, shape) pair. Along q(s) = q + s qdot + s^2 qdd / 2
    # with qdd from the plant's forward dynamics at a fixed u, dh/ds at 0 is
    # hd and d^2h/ds^2 is hdd = a . u + hdd(u = 0) (the curve is the motion
    # to second order). Richardson-extrapolated central differences at steps
    # delta and 2 delta: truncation O(delta^4) (halving delta divides the
    # error by ~20 here), rounding eps |h| / delta^2 ~ 3e-10 m^2/s^2 on hdd;
    # measured 4.8e-11 (hd) and 2.2e-10 (hdd) of their largest values at
    # delta = 2.5e-4 s, so 1e-9 and 5e-9.
    _, handles = shape_dut
    dut = handles.controller
    world = dut.world
    assert world.sphere_world is None and len(world.pairs) == 5
    assert {pair.point for pair in world.pairs} == {0, 1, 2}
    model = IndependentModel(world)
    rng = np.random.default_rng(7)
    alpha, delta = dut.cbf.alpha, 2.5e-4
    h_dot, first, h_ddot, second = [], [], [], []
    for q, v in shape_states(handles, 8, seed=3):
        rows = dut.barrier_terms(q, v)
        assert rows.A.shape == (5, 3) and rows.b.shape == (5,)
        # The same factors from positions computed point by point.
        np.testing.assert_allclose(rows.h, model.h(q), rtol=0, atol=1e-15)
        for u in (np.zeros(3), 10.0 * rng.normal(size=3)):
            qdd = model.qdd(q, v, u)
            h = {
                k: model.h(q + k * delta * v + 0.5 * (k * delta) ** 2 * qdd)
                for k in (-2, -1, 0, 1, 2)
            }
            first.append((8 * (h[1] - h[-1]) - (h[2] - h[-2])) / (12 * delta))
            near = (h[1] - 2 * h[0] + h[-1]) / delta**2
            far = (h[2] - 2 * h[0] + h[-2]) / (4 * delta**2)
            second.append((4 * near - far) / 3)
            h_dot.append(rows.h_dot)
            h_ddot.append(rows.A @ u + rows.h_ddot_free)
            np.testing.assert_allclose(
                rows.b,
                -(rows.h_ddot_free + 2 * alpha * rows.h_dot + alpha**2 * rows.h),
                rtol=1e-14,
                atol=1e-14,
            )
    h_dot, h_ddot = np.array(h_dot), np.array(h_ddot)
    np.testing.assert_allclose(h_dot, first, rtol=0, atol=1e-9 * np.abs(h_dot).max())
    np.testing.assert_allclose(h_ddot, second, rtol=0, atol=5e-9 * np.abs(h_ddot).max())


def test_a_shape_world_of_spheres_is_the_sphere_world():
    # A ShapeWorld that is a SphereWorld is used as one: the same rows, bit
    # for bit, from the same code.
    shapes = ShapeWorld(
        boundary=Sphere.make(CENTERS[0], RADII[0]),
        obstacles=tuple(
            Sphere.make(c, r) for c, r in zip(CENTERS[1:], RADII[1:], strict=True)
        ),
    )
    dut = CbfQpController(
        make_arm_plant(),
        "end_effector",
        PATH,
        shapes,
        ControllerParameters(),
        CbfParameters(),
    )
    assert isinstance(dut.world, SphereWorld)
    reference = make_dut()
    for q, v, r in states_near_o3(5, seed=4):
        a = dut.EvalControlTerms(context_for(dut, 0.4, q, v, 0.0, r))
        b = reference.EvalControlTerms(context_for(reference, 0.4, q, v, 0.0, r))
        for name in a.rows._fields:
            np.testing.assert_array_equal(getattr(a.rows, name), getattr(b.rows, name))
        np.testing.assert_array_equal(a.u, b.u)


def test_the_qp_keeps_every_pair_clear_in_a_shape_world(shape_scenario):
    # The quadratic law alone runs the end effector into the ellipsoid; its
    # filtered form keeps every barrier positive for 1 s (the scenario's
    # RK3 at accuracy 1e-7; h_m at the end of each of its ~1450 steps), with
    # the QP meeting the KKT conditions to 1e-8 at every step. Three rows
    # take turns to be active: the end effector's against the ellipsoid
    # (least h 3.5e-4 m^2), the forearm sphere's against the deflated wall
    # (in the first 0.06 s) and against the inflated ellipsoid (least h
    # 2e-4 m^2, from 0.66 s).
    naive = simulate(scenario=shape_scenario, controller="quadratic", duration=0.2)
    assert naive.summary["collided"]
    assert naive.summary["collision"]["sphere"] == "end_effector"
    diagram, handles = make_path_tracking_diagram(shape_scenario.copy())
    simulator = Simulator(diagram)
    ApplySimulatorConfig(shape_scenario.simulation.simulator_config, simulator)
    context = simulator.get_mutable_context()
    q0, r0 = initial_configuration(shape_scenario, handles)
    set_initial_conditions(diagram, handles, context, q0, r0)
    plant, controller = handles.plant, handles.controller
    world = controller.world
    model = IndependentModel(world)
    qs, h, active = [], [], np.zeros(len(world.pairs), dtype=bool)

    def record(root):
        qs.append(plant.GetPositions(plant.GetMyContextFromRoot(root)))
        h.append(model.h(qs[-1]))
        terms = controller.EvalControlTerms(controller.GetMyContextFromRoot(root))
        solution, rows = terms.solution, terms.rows
        assert solution.feasible and solution.duals.shape == (len(world.pairs),)
        assert_kkt(terms.u, terms.u_nominal, rows.A, rows.b, solution.duals)
        active[:] |= solution.duals * np.linalg.norm(rows.A, axis=1) > 1e-6
        return EventStatus.Succeeded()

    simulator.set_monitor(record)
    simulator.Initialize()
    simulator.AdvanceTo(1.0)
    h = np.array(h)
    assert len(h) > 100 and h.min() > 0.0
    assert controller.qp_statistics.infeasible == 0
    pairs = [(pair.point, pair.shape) for pair in world.pairs]
    assert all(active[pairs.index(pair)] for pair in ((0, 1), (1, 0), (1, 1)))
    # The factors are conservative for the balls: where a point's factor
    # against the ellipsoid is least, its ball is clear of the ellipsoid.
    radii = [0.0] + [sphere.radius for sphere in world.spheres]
    for m, (point, shape) in enumerate(pairs):
        if shape == 1:
            p = model.points(qs[int(np.argmin(h[:, m]))])[point]
            assert signed_distance(world.obstacles[0], p) > radii[point]


def test_the_barriers_are_the_shape_functions_with_an_influence_distance(
    shape_scenario, shape_dut
):
    # With controller.influence_distance, Psi's factors saturate (h(O) = 1
    # beyond O_d, the same sign and zero set); the barriers stay O_m, whose
    # rows would otherwise vanish away from the shapes: the same rows.
    scenario = shape_scenario.copy()
    scenario.controller.influence_distance = 0.05
    _, saturated = make_path_tracking_diagram(scenario)
    dut, reference = saturated.controller, shape_dut[1].controller
    assert dut.world.influence == 0.05 and reference.world.influence is None
    model = IndependentModel(dut.world)
    for q, v in shape_states(saturated, 3, seed=5):
        a, b = dut.barrier_terms(q, v), reference.barrier_terms(q, v)
        for name in a._fields:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        # Psi's factors are saturated here: 1 for the shapes beyond 5 cm.
        factors, _ = factor_values(np.array(model.points(q)), dut.world)
        assert np.any(factors == 1.0) and np.all(factors <= 1.0)


def test_point_bias_accelerations_are_the_derivative_of_the_jacobians(shape_dut):
    # Jdot_j qdot = (d/ds) J_j(q + s qdot) qdot at s = 0 (qdot = v for these
    # joints), by a central difference of RobotPoints' Jacobians, step 1e-6:
    # truncation ~1e-12 |qdot|^3, rounding eps |J| |qdot| / 1e-6 ~ 1e-10;
    # measured 1.2e-10 of the largest value, so 1e-8.
    _, handles = shape_dut
    world = handles.world
    plant = load_plant("package://navtrack/spatial_arm.urdf")
    context = plant.CreateDefaultContext()
    points = RobotPoints(plant, "end_effector", world.spheres, 3)
    step = 1e-6
    for q, v in shape_states(handles, 5, seed=6):
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        biases = points.bias_accelerations(context)
        assert biases.shape == (3, 3)
        jacobians = []
        for sign in (1.0, -1.0):
            plant.SetPositions(context, q + sign * step * v)
            jacobians.append(points.positions_and_jacobians(context)[1] @ v)
        expected = (jacobians[0] - jacobians[1]) / (2 * step)
        np.testing.assert_allclose(
            biases, expected, rtol=0, atol=1e-8 * np.abs(expected).max()
        )
