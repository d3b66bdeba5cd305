"""The benchmark runs and writes its keys (timings are never asserted)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from diagrams.benchmark import (
    joint_trajectory,
    make_inverse_dynamics_diagram,
    own_cost_per_step,
    time_inverse_dynamics,
    time_path_tracking,
)
from diagrams.compare import DEFAULT_ALPHAS, variants
from diagrams.path_tracking import make_path_tracking_diagram
from diagrams.scenario import load_scenario
from tests.conftest import REPO

KEYS = {
    "realtime_factor_experiment",
    "ratio_experiment",
    "ratio_continuous",
    "controller_eval_us",
    "navigation_function_us",
    "monte_carlo_samples_per_minute",
    "peak_rss_mb_per_worker",
    "machine",
}


def test_command_line_quick(tmp_path):
    completed = subprocess.run(
        [
            sys.executable,
            "-m",
            "diagrams.benchmark",
            "--quick",
            "--studies",
            "1",
            "--output",
            tmp_path,
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert completed.returncode == 0, completed.stderr
    assert "| experiment: ratio ours / C++ |" in completed.stdout
    results = json.loads((tmp_path / "benchmark.json").read_text())
    assert KEYS <= set(results)
    assert set(results["navigation_function_us"]) == {"1", "4", "16", "64"}
    assert set(results["machine"]) == {"cores", "cpu", "python", "drake"}
    for key in KEYS - {"navigation_function_us", "machine"}:
        assert results[key] > 0.0
    spatial = results["details"]["spatial_arm"]
    assert spatial["ratio"] > 0 and spatial["controller_eval_us"] > 0
    assert results["details"]["monte_carlo"]["laws"] == ["proposed", "naive"]
    assert (
        "| spatial arm: one evaluation / time derivatives alone |" in completed.stdout
    )
    assert results["details"]["kinematics_floor_derivatives_us"] > 0.0
    details = results["details"]
    assert details["panda"]["factors"] == 143
    assert details["panda"]["controller_eval_us"] > 0.0
    assert details["chain_experiment"]["ratio"] > 0.0
    counts = details["evaluation_counts"]
    assert counts["derivative_evaluations"] > 0
    assert "| rate terms / kinematics updates per derivative evaluation |" in (
        completed.stdout
    )
    assert "| Panda (143 factors): one evaluation / time derivatives alone |" in (
        completed.stdout
    )
    assert details["monte_carlo_chain"]["samples_per_minute"] > 0.0
    # the QP solvers side by side: the reference always, each case's QPs
    qp = details["qp_solvers"]
    for case in qp["cases"].values():
        assert case["qps"] > 0
        assert "mathematicalprogram" in case["solvers"]
    assert "| cbf_qp, one evaluation (paper, continuous, alpha 10)" in (
        completed.stdout
    )
    assert details["experiment"]["reading_floor_ratio"] > 0.0
    assert "| floor: the C++ twin plus a Python LeafSystem" in completed.stdout
    for key in ("experiment", "continuous"):
        figures = details[key]
        assert figures["own_cost_per_step"] == own_cost_per_step(figures)
    assert "| own cost per step: (ours per step - floor per step)" in (completed.stdout)
    # the plain-plant loop's floor: the same steps with and without the
    # ReadingFloor (it has no dynamics of its own to change them)
    for plain in details["plain_plant_floor"].values():
        assert plain["steps"] == plain["floor_steps"] > 0
        assert plain["reading_floor_ratio"] > 0.0
    assert "| floor in the plain-plant loop" in completed.stdout
    assert set(details["cbf_qp"]) == {"plant_us", "chain_us", "chain_quadratic_us"}
    # --studies 1: one Monte Carlo sample of each kind and one compared start
    # besides the scenario's own: every law twice
    studies = details["studies"]
    assert studies["samples"] == 1
    assert studies["compare"]["runs"] == 2 * len(variants(DEFAULT_ALPHAS))
    for key in ("monte_carlo", "monte_carlo_chain"):
        entry = studies[key]
        assert entry["minutes_for_200"] == pytest.approx(
            200.0 / entry["samples_per_minute"]
        )
    assert "the documented Monte Carlo comparison, measured on 1 starts" in (
        completed.stdout
    )

    assert results["details"]["float_kernel"] is True


@pytest.mark.parametrize("name", ["paper_experiment.yaml", "spatial_arm.yaml"])
def test_inverse_dynamics_twin_follows_the_recorded_reference(name):
    # The twin starts where our run starts and tracks phi(r(t)) of that run.
    scenario = load_scenario(REPO / "models" / name, check_navigation_function=False)
    diagram, handles = make_path_tracking_diagram(scenario)
    n = handles.plant.num_positions()
    ours = time_path_tracking(diagram, handles, scenario, 0.02)
    desired = joint_trajectory(ours)
    np.testing.assert_allclose(
        desired.value(ours.t[-1]).ravel(), ours.reference[-1, :n], atol=1e-12
    )
    twin_diagram, twin_handles = make_inverse_dynamics_diagram(scenario, desired)
    twin = time_inverse_dynamics(
        twin_diagram, twin_handles, scenario, ours.x[0, :n], 0.02
    )
    np.testing.assert_array_equal(twin.x[0], ours.x[0])
    assert twin.t[-1] == ours.t[-1] == 0.02


def test_the_reading_floor_takes_the_twin_s_steps():
    # The floor's rates are zero, so its two states add nothing to the
    # integrator's error estimate: the twin with and without it takes the
    # same steps through the same states, and the ratio of their wall times
    # is the framework's cost alone.
    scenario = load_scenario(
        REPO / "models" / "paper_experiment.yaml", check_navigation_function=False
    )
    diagram, handles = make_path_tracking_diagram(scenario)
    ours = time_path_tracking(diagram, handles, scenario, 0.05)
    n = handles.plant.num_positions()
    runs = []
    for floor in (False, True):
        twin_diagram, twin_handles = make_inverse_dynamics_diagram(
            scenario, joint_trajectory(ours), reading_floor=floor
        )
        runs.append(
            time_inverse_dynamics(
                twin_diagram, twin_handles, scenario, ours.x[0, :n], 0.05
            )
        )
    assert runs[0].steps == runs[1].steps
    np.testing.assert_array_equal(runs[0].x, runs[1].x)


def test_own_cost_per_step_is_the_issue_s_measure():
    # The performance issue's own example: our continuous run at 7.42 times
    # the twin's wall time, in 17839 steps against the twin's 13639, beside
    # a floor of 1.94: 7.42 x 13639 / 17839 - 1.94 = 3.733 (its "about 3.7").
    figures = {
        "wall_time_s": 7.42,
        "steps": 17839,
        "cpp_wall_time_s": 1.0,
        "cpp_steps": 13639,
        "reading_floor_ratio": 1.94,
    }
    assert own_cost_per_step(figures) == pytest.approx(
        7.42 * 13639 / 17839 - 1.94, rel=1e-12
    )
    assert own_cost_per_step(figures) == pytest.approx(3.733, abs=5e-4)
