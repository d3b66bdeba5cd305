"""The Panda among its shapes: joint-limit exits, the CBF-QP's joint-limit
rows, joint-space paths for nq > d, and the validation of the factors at the
start (models/panda.yaml, models/panda_arm.urdf)."""

import functools

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator, Multiplexer

from diagrams.robot import load_plant
from diagrams.run_scenario import simulate
from diagrams.scenario import load_scenario, scenario_from_yaml
from diagrams.validation import ScenarioError
from systems.cbf_qp_controller import pair_barrier_rows
from systems.free_space_monitor import FreeSpaceMonitor
from systems.kinematics import RobotPoints, model_joint_limits
from systems.navigation_function import ShapeWorld, joint_limit_factors
from systems.shapes import Sphere
from tests.conftest import REPO

URDF = "package://navtrack/panda_arm.urdf"
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="module")
def plant():
    return load_plant(URDF)


def limits_world(plant) -> ShapeWorld:
    """A wall far from the arm, no obstacle, no sphere: only the joint limits
    can be reached."""
    return ShapeWorld(
        boundary=Sphere.make([0.3, 0.0, 0.5], 2.0),
        obstacles=(),
        joint_limits=model_joint_limits(plant),
    )


def test_the_monitor_stops_at_a_joint_limit(plant):
    # q(t) = q0 + v t with joint 4 (index 3) from -0.5 rad at +1 rad/s: it
    # reaches its upper limit -0.0698 rad at t* = 0.4302 s exactly (the
    # integrator is exact on a constant rate); the witness isolates the
    # crossing to the context's accuracy 1e-10 times the time scale.
    builder = DiagramBuilder()
    q0 = READY.copy()
    q0[3] = -0.5
    v = np.zeros(7)
    v[3] = 1.0
    integrator = builder.AddSystem(Integrator(7))
    rate = builder.AddSystem(ConstantVectorSource(v))
    state = builder.AddSystem(Multiplexer([7, 7]))
    builder.Connect(rate.get_output_port(), integrator.get_input_port())
    builder.Connect(integrator.get_output_port(), state.get_input_port(0))
    builder.Connect(rate.get_output_port(), state.get_input_port(1))
    monitor = builder.AddSystem(
        FreeSpaceMonitor(plant, "end_effector", limits_world(plant))
    )
    builder.Connect(state.get_output_port(), monitor.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    integrator.set_integral_value(integrator.GetMyMutableContextFromRoot(context), q0)
    context.SetAccuracy(1e-10)
    simulator.Initialize()
    status = simulator.AdvanceTo(2.0)
    assert status.reason().name == "kReachedTerminationCondition"
    exit = monitor.exit
    assert exit["obstacle"] == "joint_limit"
    assert exit["joint"] == "panda_joint4" and exit["limit"] == "upper"
    assert exit["time"] == pytest.approx(-0.0698 + 0.5, abs=1e-8)
    assert "joint 'panda_joint4' reached its upper limit" in status.message()


def test_the_cbf_rows_of_a_joint_limit_match_its_factor(plant):
    # h = L(q), h_dot = dL/dt and h_ddot_free = the second derivative of L
    # along q + t v at u = 0 with qddot = M^-1 drift, against central
    # differences of joint_limit_factors (step 1e-4: truncation ~1e-8 of the
    # O(1) terms, rounding ~1e-16 / 1e-8).
    world = limits_world(plant)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    q = READY + rng.uniform(-0.2, 0.2, 7)
    v = rng.uniform(-0.5, 0.5, 7)
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    points = RobotPoints(plant, "end_effector", (), 3)
    p, J = points.positions_and_jacobians(context)
    M = plant.CalcMassMatrix(context)
    drift = rng.normal(0.0, 1.0, 7)
    rows = pair_barrier_rows(
        q=q,
        points=p,
        jacobians=J,
        bias_accelerations=points.bias_accelerations(context),
        v=v,
        M=M,
        drift=drift,
        world=world,
        alpha=3.0,
    )
    pairs = len(world.pairs)
    assert rows.A.shape == (pairs + 7, 7)
    qddot = np.linalg.solve(M, drift)

    def L(t):
        return joint_limit_factors(q + t * v + 0.5 * t * t * qddot, world.joint_limits)[
            0
        ]

    h = 1e-4
    np.testing.assert_allclose(rows.h[pairs:], L(0.0), rtol=1e-14)
    np.testing.assert_allclose(rows.h_dot[pairs:], (L(h) - L(-h)) / (2 * h), atol=1e-8)
    second = (L(h) - 2.0 * L(0.0) + L(-h)) / (h * h)
    np.testing.assert_allclose(rows.h_ddot_free[pairs:], second, atol=1e-6)
    # hdd = a . u + h_ddot_free: the row is grad L^T M^-1
    u = rng.normal(0.0, 1.0, 7)
    qddot_u = np.linalg.solve(M, drift + u)
    gradient = np.zeros((7, 7))
    for m, limit in enumerate(world.joint_limits):
        gradient[m, limit.index] = (
            limit.upper + limit.lower - 2.0 * q[limit.index]
        ) / limit.half_range**2
    np.testing.assert_allclose(
        rows.A[pairs:] @ u, gradient @ (qddot_u - qddot), atol=1e-12
    )


def panda_data() -> dict:
    from pydrake.common.yaml import yaml_load

    return yaml_load(filename=str(REPO / "models" / "panda.yaml"))


def test_joint_waypoints_drive_a_redundant_arm(tmp_path):
    # A closed joint-space spline through three postures of the Panda: no
    # posture rule (the path is q itself); the task speed law reads the
    # end effector's speed through the 3 x 7 Jacobian.
    from pydrake.common.yaml import yaml_dump

    data = panda_data()
    data["path"] = {
        "joint_waypoints": [
            (READY + [0.0, 0.2, 0.0, 0.1, 0.0, 0.0, 0.0]).tolist(),
            (READY + [0.2, 0.1, 0.1, 0.0, 0.0, 0.1, 0.0]).tolist(),
            (READY + [-0.2, 0.1, -0.1, 0.0, 0.0, 0.1, 0.0]).tolist(),
        ],
        "speed": 0.1,
    }
    data["arm"]["collision_spheres"] = []
    data["workspace"]["obstacles"] = []
    data["initial"] = {"joints": (READY + [0.1, 0.1, 0.0, 0.1, 0.0, 0.0, 0.0]).tolist()}
    data["controller"].pop("start_potential")
    data["controller"]["lambda"] = 1.0
    path = tmp_path / "panda_joints.yaml"
    path.write_text(yaml_dump(data))
    scenario = load_scenario(path, check_navigation_function=False)
    summary = simulate(scenario=scenario, duration=0.5).summary
    assert not summary["collided"]
    assert len(summary["min_joint_limit_margin"]) == 7
    assert all(m > 0.0 for m in summary["min_joint_limit_margin"])


def test_a_sphere_inside_a_factors_cover_at_the_start_is_refused():
    # The table's factor is the superellipsoid scaled by 1 + r / a_min
    # (a_min = 0.1 m, r = 0.06 m: 1.6), a cover larger than the table grown
    # by r: a start with the last sphere 0.2 m beside the table top clears it
    # in Euclidean distance but lies in the factor's zero set.
    data = panda_data()
    data["initial"]["joints"] = [0.748, -0.096, 0.347, -2.604, -0.857, 1.466, 0.785]
    from pydrake.common.yaml import yaml_dump

    with pytest.raises(ScenarioError) as raised:
        from diagrams.scenario import validate_scenario

        scenario = scenario_from_yaml(yaml_dump(data))
        validate_scenario(scenario, check_navigation_function=False)
    assert str(raised.value).startswith(
        "arm.collision_spheres: arm.collision_spheres["
    ), str(raised.value)
    assert "starts inside the cover of workspace.obstacles[0]" in str(raised.value)


def test_compare_runs_a_redundant_arm_from_its_sampled_joints():
    # diagrams.compare's Monte Carlo starts of the Panda carry q(0) itself
    # (the posture rule from x(0) would pick another posture): the run
    # starts exactly at the sample's joints.
    import dataclasses

    from diagrams.compare import Variant, run_start, starts

    scenario = load_scenario(REPO / "models" / "panda.yaml")
    scenario.simulation.duration = 0.05
    items, _ = starts(scenario, samples=1, seed=0, r0_study=False)
    sample = next(s for s in items if s["kind"] == "monte_carlo")
    assert len(sample["initial_joints"]) == 7
    outcome = run_start(
        scenario,
        {
            "variant": dataclasses.asdict(Variant(law="proposed")),
            "torque_limit": None,
            "start": sample,
            "keep_trajectory": True,
        },
    )
    np.testing.assert_array_equal(
        outcome["trajectory"].q[0], np.asarray(sample["initial_joints"])
    )


def test_a_search_over_r_at_one_q_computes_the_points_once():
    # The potential at one q over many r (the start's searches) reuses the
    # guarded points and Jacobians while q stays, and gives, to the last
    # bit, what a controller that computes them afresh gives.
    from diagrams import robot
    from diagrams.validation import check_arm

    scenario = load_scenario(REPO / "models" / "panda.yaml")
    model = check_arm(scenario)
    make = functools.partial(
        robot.make_controller, scenario, model.plant, model.path, scenario.world()
    )
    memo, fresh = make(), make()
    calls = []
    original = memo._points.positions_and_jacobians
    memo._points.positions_and_jacobians = lambda c: calls.append(1) or original(c)
    rng = np.random.default_rng(5)
    other = model.q0 + rng.normal(0.0, 0.05, model.q0.size)
    for r in np.linspace(0.0, 6.0, 7):
        for q in (model.q0, model.q0, other):
            W, dW_dqbar, dW_dphi, _ = memo.potential(q, float(r))
            fresh._points_memo = (None, None)  # afresh, every call
            expected = fresh.potential(q, float(r))
            assert W == expected[0]
            assert np.array_equal(dW_dqbar, expected[1])
            assert np.array_equal(dW_dphi, expected[2])
    assert len(calls) == 7 * 2  # once per change of q
