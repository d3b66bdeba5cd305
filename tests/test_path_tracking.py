"""The closed loop: properties of simulated trajectories against the paper.

Reference numbers are PAPER_NOTES.md's (an independent implementation, RK4 at
0.1 ms converged to 1e-10). Our runs use error-controlled RK3 (accuracy 1e-7);
each tolerance below says where it comes from.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams.path_tracking import (
    initial_configuration,
    make_path_tracking_diagram,
    set_initial_conditions,
)
from diagrams.run_scenario import simulate
from tests import paper_model
from tests.conftest import load_continuous_paper_scenario


@pytest.fixture(scope="module")
def proposed_run():
    """The paper scenario, proposed law, continuous, 20 s (about 20 s wall)."""
    scenario = load_continuous_paper_scenario()
    return simulate(scenario=scenario, controller="proposed")


def contexts_along_a_run(scenario, times):
    """Diagram contexts at `times` of a proposed run (continuous diagram)."""
    diagram, handles = make_path_tracking_diagram(scenario)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    q0, r0 = initial_configuration(scenario, handles)
    set_initial_conditions(diagram, handles, context, q0, r0)
    simulator.Initialize()
    contexts = []
    for t in times:
        simulator.AdvanceTo(t)
        contexts.append(context.Clone())
    return diagram, handles, contexts


def rddot_against_finite_differences(scenario, times):
    """(rddot, central difference of rdot) along a run, and the terms, per time.

    Central difference along the vector field: x(t +- h) = x +- h f(x).
    Truncation is O(h^2) (~1e-10 for h = 1e-5), rounding ~eps/h ~ 1e-11.
    """
    diagram, handles, contexts = contexts_along_a_run(scenario, times)
    controller = handles.controller
    h = 1e-5
    checked = []
    for context in contexts:
        x = context.get_continuous_state_vector().CopyToVector()
        xdot = diagram.EvalTimeDerivatives(context).CopyToVector()
        rdots = []
        for sign in (1.0, -1.0):
            shifted = context.Clone()
            shifted.SetTime(context.get_time() + sign * h)
            shifted.SetContinuousState(x + sign * h * xdot)
            sub = controller.GetMyContextFromRoot(shifted)
            rdots.append(controller.EvalControlTerms(sub).rdot)
        terms = controller.EvalControlTerms(controller.GetMyContextFromRoot(context))
        checked.append((terms.rddot, (rdots[0] - rdots[1]) / (2 * h), terms))
    return checked


def test_rddot_is_the_time_derivative_of_rdot(continuous_scenario):
    checked = rddot_against_finite_differences(
        continuous_scenario, [0.3, 2.0, 3.0, 4.0, 5.0]
    )
    for rddot, fd, _ in checked:
        np.testing.assert_allclose(rddot, fd, rtol=1e-5, atol=1e-8)
    # r is frozen at 0.3 s (kU >= gamma4) and moves from about 1.5 s on.
    assert sum(terms.rdot != 0.0 for _, _, terms in checked) == 4


def test_error_system_20_holds_along_a_run(continuous_scenario):
    # M qbar_ddot + (C(qdot, q) + D + D1) qbar_dot + dW/dqbar = 0, with the
    # paper's closed-form M and C and qddot from the simulated plant.
    diagram, handles, contexts = contexts_along_a_run(
        continuous_scenario, [0.01, 0.2, 0.7, 1.5, 3.0]
    )
    plant, controller = handles.plant, handles.controller
    D1 = controller.params.D1
    for context in contexts:
        plant_context = plant.GetMyContextFromRoot(context)
        q, v = plant.GetPositions(plant_context), plant.GetVelocities(plant_context)
        qddot = plant.EvalTimeDerivatives(plant_context).CopyToVector()[2:]
        terms = controller.EvalControlTerms(controller.GetMyContextFromRoot(context))
        qbar_dot, qbar_ddot = v - terms.phi_dot, qddot - terms.phi_ddot
        residual = (
            paper_model.mass_matrix(q) @ qbar_ddot
            + (paper_model.coriolis_matrix(q, v) + paper_model.D + D1) @ qbar_dot
            + terms.dW_dqbar
        )
        # Terms are O(10 N m); the identity is exact up to rounding.
        np.testing.assert_allclose(residual, [0.0, 0.0], atol=1e-11)


def test_proposed_law_matches_the_reference(proposed_run):
    s, tr = proposed_run.summary, proposed_run.trajectory
    k = 10.0
    assert not s["collided"] and s["duration"] == 20.0
    # Never leaves F: every clearance positive at every step.
    assert np.all(tr.clearance > 0.0)
    # kU <= k and g <= k throughout (Lemma 2 / (29)); g(0) = kU(0).
    assert np.all(tr.W < k) and np.all(tr.g < k)
    assert tr.g[0] == tr.W[0]
    # (30): H_bar - g <= 0. Integration error of g and q is below 1e-6.
    qbar_dot = tr.v - tr.phi_dot
    kinetic = np.array(
        [
            0.5 * w @ paper_model.mass_matrix(q) @ w
            for q, w in zip(tr.q, qbar_dot, strict=True)
        ]
    )
    assert np.max(kinetic + tr.W - tr.g) < 1e-6
    # Reference: min clearance 0.0304 (t = 0) / 0.1323 / 0.0383 m, printed to
    # 0.1 mm: tolerance 1e-4 m.
    np.testing.assert_allclose(s["min_clearance"]["boundary"], 0.0304, atol=1e-4)
    np.testing.assert_allclose(
        s["min_clearance"]["obstacles"], [0.1323, 0.0383], atol=1e-4
    )
    # max kU = max g = 9.8945 at t = 0 (an algebraic value): 1e-4.
    np.testing.assert_allclose(s["max_navigation_value"], 9.8945, atol=1e-4)
    np.testing.assert_allclose(s["max_g"], 9.8945, atol=1e-4)
    # Tracking error 2.7e-4 rad at 20 s, printed to 2 digits: 5e-6 for the
    # rounding plus 1.5e-5 for integration (the error decays ~ exp(-0.3 t), so
    # it is sensitive to where r stands): 2e-5.
    np.testing.assert_allclose(s["final_tracking_error"], 2.7e-4, atol=2e-5)
    # First below 1e-3 rad at 16.4 s (printed to 0.1 s).
    below = tr.tracking_error < 1e-3
    first = tr.t[np.argmax(below)]
    assert abs(first - 16.4) < 0.1
    # Speed over the last 5 s: mean 0.49998 m/s (0.4998 to 0.5002).
    np.testing.assert_allclose(s["speed_last_5s"]["mean"], 0.49998, atol=2e-5)
    np.testing.assert_allclose(s["speed_last_5s"]["min"], 0.4998, atol=1e-4)
    np.testing.assert_allclose(s["speed_last_5s"]["max"], 0.5002, atol=1e-4)
    # rdot / v(r) at 20 s: 0.99998.
    np.testing.assert_allclose(s["path_rate_ratio_final"], 0.99998, atol=2e-5)
    # Max torque 9.55, 1.67 N m (printed to 0.01).
    np.testing.assert_allclose(s["max_abs_torque"], [9.55, 1.67], atol=0.01)


def test_naive_law_leaves_F_into_obstacle_1(continuous_scenario):
    # Reference: into O_3 (0-based obstacle 1) at t = 0.232 s, x = (0.8964,
    # -0.1047), quoted to 1 ms; ours is the witness function's crossing.
    s = simulate(scenario=continuous_scenario, controller="naive", duration=2.0).summary
    assert s["collided"] and s["collision"]["obstacle"] == 1
    np.testing.assert_allclose(s["collision"]["time"], 0.232, atol=1e-3)
    np.testing.assert_allclose(s["collision"]["position"], [0.8964, -0.1047], atol=3e-4)
    assert s["duration"] < 0.24


def test_naive_law_with_filter_and_hold(paper_scenario):
    # Reference with the 5 ms filter and 1 ms hold: into O_3 at 0.228 s.
    s = simulate(scenario=paper_scenario, controller="naive", duration=1.0).summary
    assert s["collided"] and s["collision"]["obstacle"] == 1
    np.testing.assert_allclose(s["collision"]["time"], 0.228, atol=1e-3)


def test_friction_compensation_cancels_friction(continuous_scenario):
    base = simulate(scenario=continuous_scenario, duration=1.0).trajectory
    rough = continuous_scenario.copy()
    rough.implementation.coulomb_friction = [0.8, 0.2]
    rough.implementation.friction_compensation = True
    compensated = simulate(scenario=rough, duration=1.0).trajectory
    # The compensation sees the true velocity, so it cancels exactly; the two
    # runs differ only by the integrator's error control (accuracy 1e-7).
    np.testing.assert_allclose(compensated.q[-1], base.q[-1], atol=1e-6)
    rough.implementation.friction_compensation = False
    uncompensated = simulate(scenario=rough, duration=1.0).trajectory
    assert np.max(np.abs(uncompensated.q[-1] - base.q[-1])) > 1e-3


def test_visualiser_free_diagram_converts_to_autodiff(continuous_scenario):
    diagram, _ = make_path_tracking_diagram(continuous_scenario)
    diagram_ad = diagram.ToAutoDiffXd()
    assert diagram_ad.num_continuous_states() == diagram.num_continuous_states() == 6


@pytest.mark.parametrize("name", ["paper", "spatial_arm.yaml", "mobile_base.yaml"])
def test_the_default_context_is_the_scenarios_start(name):
    # Tools that begin from CreateDefaultContext (Simulator(diagram),
    # MonteCarloSimulation, FirstOrderTaylorApproximation) must start where
    # simulate() does: q(0), qdot(0) = 0 and (g(0), r(0)) exactly as
    # set_initial_conditions sets them.
    from pydrake.systems.framework import InputPortSelection, OutputPortSelection
    from pydrake.systems.primitives import FirstOrderTaylorApproximation

    scenario = (
        load_continuous_paper_scenario() if name == "paper" else load_continuous(name)
    )
    diagram, handles = make_path_tracking_diagram(scenario)
    default = diagram.CreateDefaultContext()
    expected = diagram.CreateDefaultContext()
    # every entry must come from set_initial_conditions, not the default
    expected.SetContinuousState(np.full(expected.num_continuous_states(), np.nan))
    q0, r0 = initial_configuration(scenario, handles)
    set_initial_conditions(diagram, handles, expected, q0, r0)
    np.testing.assert_array_equal(
        default.get_continuous_state_vector().CopyToVector(),
        expected.get_continuous_state_vector().CopyToVector(),
    )
    # Today's NaN at q = 0 (on the paper's wall) is gone: the linearisation
    # at the default context is finite.
    linear = FirstOrderTaylorApproximation(
        diagram, default, InputPortSelection.kNoInput, OutputPortSelection.kNoOutput
    )
    assert np.all(np.isfinite(linear.A())) and np.all(np.isfinite(linear.f0()))


# Beyond the paper's arm: the same identities on other Lagrange systems.

NEW_SCENARIOS = ["spatial_arm.yaml", "mobile_base.yaml", "paper_arm_spline.yaml"]


def load_continuous(name):
    """A models/ scenario without filter and hold."""
    from diagrams.scenario import load_scenario
    from tests.conftest import REPO

    scenario = load_scenario(REPO / "models" / name, check_navigation_function=False)
    scenario.implementation.filter_time_constant = 0.0
    scenario.implementation.sample_period = 0.0
    return scenario


def christoffel_coriolis(plant, context, q, v, h=1e-6):
    """C(q, v) from the Christoffel symbols of central differences of M(q).

    C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) v_k, independent
    of the controller's polarization identity on CalcBiasTerm.
    """
    n = q.size
    dM = np.empty((n, n, n))  # dM[k] = dM/dq_k
    for k in range(n):
        step = np.zeros(n)
        step[k] = h
        plant.SetPositions(context, q + step)
        plus = plant.CalcMassMatrix(context)
        plant.SetPositions(context, q - step)
        dM[k] = (plus - plant.CalcMassMatrix(context)) / (2 * h)
    plant.SetPositions(context, q)
    gamma = 0.5 * (
        np.einsum("kij->ijk", dM)
        + np.einsum("jik->ijk", dM)
        - np.einsum("ijk->ijk", dM)
    )
    return gamma @ v


SHAPE_SCENARIOS = [
    "spatial_arm_links.yaml",
    "mobile_base_room.yaml",
    "paper_arm_shapes.yaml",
    "panda.yaml",
]
"""The whole robot among shapes: collision spheres, superellipsoids; the
Panda's 7 joints with their limits and the posture rule."""


@pytest.mark.parametrize("name", NEW_SCENARIOS + SHAPE_SCENARIOS)
def test_error_system_20_holds_on_other_models(name):
    # M qbar_ddot + (C(qdot, q) + D + D1) qbar_dot + dW/dqbar = 0 with gravity
    # cancelled exactly by -tau_g: M and qddot from the simulated plant (M is
    # checked against the model's specification in tests/test_models.py), C
    # from finite differences of M (step 1e-6: error ~1e-9 relative in M's
    # derivatives, times |qdot| <= a few rad/s and M <= 2 kg m^2 or 21 kg).
    from systems.path_tracking_controller import joint_damping

    scenario = load_continuous(name)
    scenario.initial.r0 = "nearest"  # the arm moves at once (no stall at kU ~ k)
    diagram, handles, contexts = contexts_along_a_run(scenario, [0.01, 0.2, 0.6, 1.2])
    plant, controller = handles.plant, handles.controller
    D, D1 = joint_damping(plant), controller.params.D1
    n = plant.num_positions()
    model_context = plant.CreateDefaultContext()
    fastest = 0.0
    for context in contexts:
        plant_context = plant.GetMyContextFromRoot(context)
        q, v = plant.GetPositions(plant_context), plant.GetVelocities(plant_context)
        qddot = plant.EvalTimeDerivatives(plant_context).CopyToVector()[n:]
        terms = controller.EvalControlTerms(controller.GetMyContextFromRoot(context))
        qbar_dot, qbar_ddot = v - terms.phi_dot, qddot - terms.phi_ddot
        plant.SetPositions(model_context, q)
        M = plant.CalcMassMatrix(model_context)
        C = christoffel_coriolis(plant, model_context, q, v)
        residual = M @ qbar_ddot + (C + D + D1) @ qbar_dot + terms.dW_dqbar
        fastest = max(fastest, np.abs(v).max())
        scale = np.abs(terms.u).max() + np.abs(terms.dW_dqbar).max()
        np.testing.assert_allclose(residual, np.zeros(n), atol=1e-6 * scale)
    assert fastest > 0.1  # C(qdot, q) is exercised [rad/s or m/s]


def test_rddot_is_the_time_derivative_of_rdot_on_a_spline_path():
    # As test_rddot_is_the_time_derivative_of_rdot, on the paper arm's spline
    # path (Newton's inverse kinematics, a spline's v(r) is not constant).
    checked = rddot_against_finite_differences(
        load_continuous("paper_arm_spline.yaml"), [0.3, 1.0, 2.0, 3.5]
    )
    for rddot, fd, terms in checked:
        assert terms.point.dv != 0.0  # the spline's speed law varies with r
        np.testing.assert_allclose(rddot, fd, rtol=1e-5, atol=1e-8)
    assert sum(terms.rdot != 0.0 for _, _, terms in checked) >= 3


@pytest.mark.parametrize("chain_model", [False, "auto"])
def test_gravity_is_compensated_exactly(chain_model):
    # At rest at q = phi(r) with the path frozen (speed 0), qbar = 0, so (19)
    # is u = -tau_g(q) alone: the spatial arm must stay put. Uncompensated, it
    # would fall (tau_g is about 10 N m at the shoulder here). With the
    # plant's own tau_g the balance is exact and nothing moves (1e-9); with
    # the chain model's (equal to the plant's to ~1e-15) the arm is off its
    # equilibrium by that rounding and the integrator steps: the drift over
    # 2 s is then the integrator's error, within 10 x its accuracy (1e-7) in
    # q (measured 5.2e-8 rad) and 1e-4 in v (measured 8.6e-6 rad/s).
    scenario = load_continuous("spatial_arm.yaml")
    scenario.path.speed = 0.0
    scenario.implementation.chain_model = chain_model
    exact = chain_model is False
    diagram, handles = make_path_tracking_diagram(scenario)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    r0 = 1.0
    q0 = handles.path.phi(r0)
    set_initial_conditions(diagram, handles, context, q0, r0)
    plant = handles.plant
    plant_context = plant.GetMyContextFromRoot(context)
    tau_g = plant.CalcGravityGeneralizedForces(plant_context)
    assert np.abs(tau_g).max() > 5.0
    u = handles.controller.GetOutputPort("generalized_force").Eval(
        handles.controller.GetMyContextFromRoot(context)
    )
    np.testing.assert_allclose(u, -tau_g, atol=1e-12)
    simulator.AdvanceTo(2.0)
    accuracy = scenario.simulation.simulator_config.accuracy
    np.testing.assert_allclose(
        plant.GetPositions(plant_context), q0, atol=1e-9 if exact else 10 * accuracy
    )
    np.testing.assert_allclose(
        plant.GetVelocities(plant_context), 0.0, atol=1e-9 if exact else 1e-4
    )
