"""Leaving F found by a witness function (systems/free_space_monitor.py)."""

import math

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder

from diagrams.run_scenario import simulate
from models import load_arm
from systems.free_space_monitor import FreeSpaceMonitor
from systems.navigation_function import SphereWorld, clearances

MASS, DAMPING = 21.0, 5.0  # the mobile base along x: 1 + 20 kg, 5 N s/m


def coasting_base(max_step: float):
    """The mobile base, unactuated, coasting at 1 m/s along +x towards the wall
    of an arena of radius 1 m, 0.5 m away; returns (simulator, monitor)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    load_arm(plant, "package://navtrack/mobile_base.urdf")
    plant.Finalize()
    world = SphereWorld.make([0.0, 0.0], 1.0, [[-0.5, 0.0]], [0.2])
    monitor = builder.AddSystem(FreeSpaceMonitor(plant, "center", world))
    builder.Connect(plant.get_state_output_port(), monitor.get_input_port())
    builder.ExportInput(plant.get_actuation_input_port(), "actuation")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.get_input_port().FixValue(context, np.zeros(2))
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, [0.5, 0.0])
    plant.SetVelocities(plant_context, [1.0, 0.0])
    config = SimulatorConfig(
        integration_scheme="runge_kutta5", max_step_size=max_step, accuracy=1e-10
    )
    ApplySimulatorConfig(config, simulator)
    context.SetAccuracy(1e-10)
    return simulator, monitor


@pytest.mark.parametrize("max_step", [1e-3, 0.5])
def test_exit_time_is_found_inside_a_step(max_step):
    # x(t) = 0.5 + (m v0 / c)(1 - exp(-c t / m)) reaches the wall x = 1 at
    # t* = -(m / c) ln(1 - c 0.5 / (m v0)). The witness isolates the crossing
    # to 0.01 x accuracy = 1e-12 s; the integrator's own error at accuracy
    # 1e-10 bounds the rest. With steps of up to 0.5 s (error-controlled RK5
    # takes steps of several tens of ms here) the exit is still found at the
    # same instant.
    simulator, monitor = coasting_base(max_step)
    simulator.Initialize()
    status = simulator.AdvanceTo(5.0)
    exact = -(MASS / DAMPING) * math.log(1.0 - DAMPING * 0.5 / MASS)
    assert status.reason().name == "kReachedTerminationCondition"
    assert monitor.exit["obstacle"] == "boundary"
    assert monitor.exit["time"] == pytest.approx(exact, abs=1e-8)
    np.testing.assert_allclose(monitor.exit["position"], [1.0, 0.0], atol=1e-8)
    assert simulator.get_context().get_time() == monitor.exit["time"]
    if max_step == 0.5:
        assert simulator.get_integrator().get_largest_step_size_taken() > 0.01


def test_a_clear_run_is_not_stopped():
    # Coasting from x = 0.5 m at 0.1 m/s stops after m v0 / c = 0.42 m.
    simulator, monitor = coasting_base(0.5)
    context = simulator.get_mutable_context()
    plant = simulator.get_system().GetSubsystemByName("plant")
    plant.SetVelocities(plant.GetMyMutableContextFromRoot(context), [0.1, 0.0])
    simulator.Initialize()
    simulator.AdvanceTo(10.0)
    assert monitor.exit is None
    assert simulator.get_context().get_time() == 10.0


def test_naive_collision_is_found_at_the_same_instant_with_long_steps(
    continuous_scenario,
):
    # PAPER_NOTES: the naive law enters O_3 at 0.232 s. The witness gives the
    # crossing (clearance 0 to 1e-8 m) whatever the step cap; the two runs
    # differ only by the integrator's error at accuracy 1e-7.
    exits = []
    for max_step in (1e-3, 0.1):
        scenario = continuous_scenario.copy()
        scenario.simulation.simulator_config.max_step_size = max_step
        summary = simulate(scenario=scenario, controller="naive", duration=1.0).summary
        exit_ = summary["collision"]
        world = scenario.workspace.sphere_world()
        assert exit_["obstacle"] == 1
        assert abs(clearances(np.array(exit_["position"]), world)[2]) < 1e-8
        exits.append(exit_["time"])
    assert exits[0] == pytest.approx(0.2324, abs=1e-4)
    assert exits[1] == pytest.approx(exits[0], abs=1e-6)


@pytest.mark.parametrize(
    "name", ["paper_experiment.yaml", "spatial_arm.yaml", "mobile_base.yaml"]
)
def test_summary_does_not_depend_on_the_step_cap(name):
    # Steps of up to 1 ms (the former default) against steps as long as the
    # accuracy 1e-7 allows, with the dense output filling in long steps: the
    # summary's clearances agree to 1e-3 m and kU to 1e-3 relative (the
    # issue's bound; measured differences are below 1e-6).
    from diagrams.scenario import load_scenario
    from tests.conftest import REPO

    scenario = load_scenario(REPO / "models" / name, check_navigation_function=False)
    scenario.implementation.filter_time_constant = 0.0
    scenario.implementation.sample_period = 0.0
    summaries = []
    for max_step in (1e-3, 0.1):
        variant = scenario.copy()
        variant.simulation.simulator_config.max_step_size = max_step
        summaries.append(simulate(scenario=variant, duration=2.0).summary)
    capped, free = summaries
    assert capped["collided"] == free["collided"] is False
    np.testing.assert_allclose(
        free["min_clearance"]["obstacles"],
        capped["min_clearance"]["obstacles"],
        atol=1e-3,
    )
    assert free["min_clearance"]["boundary"] == pytest.approx(
        capped["min_clearance"]["boundary"], abs=1e-3
    )
    assert free["max_navigation_value"] == pytest.approx(
        capped["max_navigation_value"], rel=1e-3
    )
    np.testing.assert_allclose(
        free["max_abs_torque"], capped["max_abs_torque"], rtol=1e-3
    )


def test_least_clearance_is_the_least_of_the_clearances():
    # The witness value against navigation_function.clearances at points
    # inside and outside F; both compute rho - ||p - c|| in a few float
    # operations on values below 2 m, so they agree to 1e-14 m.
    _, monitor = coasting_base(0.1)
    rng = np.random.default_rng(0)
    for p in rng.uniform(-1.5, 1.5, (200, 2)):
        want = clearances(p, monitor._world)
        least, index = monitor.least_clearance(p)
        assert abs(least - want.min()) <= 1e-14
        assert want[index] == want.min()
