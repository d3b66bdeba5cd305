"""Loading scenario files."""

import numpy as np
import pytest

from diagrams.path_tracking import initial_configuration, make_path_tracking_diagram
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from tests.conftest import PAPER_SCENARIO


def test_paper_scenario_loads_with_every_key(paper_scenario):
    dut = paper_scenario
    assert dut.controller.lambda_ == 256.0 and dut.controller.kappa == 8
    assert dut.workspace.obstacles[1].radius == 0.025
    assert dut.implementation.sample_period == 0.001
    assert dut.to_dict()["controller"]["lambda"] == 256.0
    params = dut.controller_parameters()
    np.testing.assert_array_equal(params.D1, np.diag([60.0, 12.0]))


def test_lambda_key_round_trip(tmp_path):
    text = PAPER_SCENARIO.read_text().replace("lambda: 256.0", "lambda: 100.0")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    dut = load_scenario(path)
    assert dut.controller.lambda_ == 100.0
    assert dut.copy().controller.lambda_ == 100.0
    assert Scenario().controller.lambda_ == 256.0


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("speed: 0.5", "speed: 0.5\n  bogus: 1", "bogus"),
        ("kappa: 8", "kappa: 8.5", "kappa"),
        ("law: proposed", "law: clever", "controller.law: must be one of"),
        ("direction: counterclockwise", "direction: up", "path.direction"),
        ("duration: 20.0", "duration: .nan", "simulation.duration: must be a finite"),
        ("r0: 1.0471975511965976", "r0: soon", "initial.r0"),
    ],
)
def test_bad_values_name_the_key(tmp_path, old, new, message):
    path = tmp_path / "s.yaml"
    path.write_text(PAPER_SCENARIO.read_text().replace(old, new))
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


def test_r0_nearest_minimises_the_navigation_function(paper_scenario):
    paper_scenario.initial.r0 = "nearest"
    diagram, handles = make_path_tracking_diagram(paper_scenario)
    q0, r0 = initial_configuration(paper_scenario, handles)
    cost = [
        handles.controller.potential(q0, r)[0] for r in np.linspace(0, 2 * np.pi, 3601)
    ]
    W0 = handles.controller.potential(q0, r0)[0]
    assert W0 <= min(cost) + 1e-9
    assert 0.0 <= r0 < 2 * np.pi
