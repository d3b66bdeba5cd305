"""Work per derivative evaluation, counted rather than timed: the controller
computes its rate terms and updates its kinematics at most once per time
derivative the integrator asks for, the free-space monitor's witness
included (it reads the controller's kinematics at the same q)."""

import warnings

import pytest

from diagrams.run_scenario import ScenarioSimulation
from diagrams.scenario import load_scenario
from tests.conftest import REPO


@pytest.mark.parametrize(
    "name",
    [
        "paper_experiment.yaml",  # the 5 ms filter and the 1 ms hold
        "spatial_arm_links.yaml",  # 21 collision spheres, continuous
        "panda.yaml",  # 7 joints, 44 spheres, joint limits
    ],
)
@pytest.mark.parametrize("chain_model", ["auto", False])
def test_one_rate_term_and_one_kinematics_update_per_derivative(name, chain_model):
    """On the default path (auto: the compiled chain, one call per stage
    that computes the kinematics, the rate terms and the force) and on the
    plant's."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = load_scenario(
            REPO / "models" / name, check_navigation_function=False
        )
    scenario.implementation.chain_model = chain_model
    simulation = ScenarioSimulation(scenario)
    controller = simulation.handles.controller
    assert controller.uses_chain_model == (chain_model == "auto")
    simulation.prepare()
    controller.kinematics_updates = 0
    controller.rate_term_computations = 0
    simulation.advance(0.5)
    evaluations = simulation.simulator.get_integrator().get_num_derivative_evaluations()
    # Initialize evaluates the force once before the integrator's first
    # derivative (the hold's and the loggers' first samples): one spare each.
    assert evaluations > 100
    assert controller.rate_term_computations <= evaluations + 1
    assert controller.kinematics_updates <= evaluations + 1
    # and they are counted: nearly every evaluation is at a new q
    assert controller.kinematics_updates >= evaluations / 2
    # the witness ran at every step (and more while isolating), on the
    # controller's kinematics: it added no update of its own
    steps = simulation.simulator.get_integrator().get_num_steps_taken()
    assert simulation.handles.free_space_monitor.witness_evaluations >= steps
