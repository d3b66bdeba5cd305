"""The benchmark runs and writes its keys (timings are never asserted)."""

import json
import subprocess
import sys

import numpy as np

from diagrams.benchmark import (
    joint_trajectory,
    make_inverse_dynamics_diagram,
    random_initial_positions,
    time_inverse_dynamics,
    time_path_tracking,
)
from diagrams.path_tracking import make_path_tracking_diagram
from systems.navigation_function import clearances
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
        [sys.executable, "-m", "diagrams.benchmark", "--quick", "--output", tmp_path],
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


def test_inverse_dynamics_twin_follows_the_recorded_reference(paper_scenario):
    # The twin starts where our run starts and tracks phi(r(t)) of that run.
    diagram, handles = make_path_tracking_diagram(paper_scenario)
    ours = time_path_tracking(diagram, handles, paper_scenario, 0.02)
    desired = joint_trajectory(ours)
    np.testing.assert_allclose(
        desired.value(ours.t[-1]).ravel(), ours.reference[-1, :2], atol=1e-12
    )
    twin_diagram, twin_handles = make_inverse_dynamics_diagram(paper_scenario, desired)
    twin = time_inverse_dynamics(
        twin_diagram, twin_handles, paper_scenario, ours.x[0, :2], 0.02
    )
    np.testing.assert_array_equal(twin.x[0], ours.x[0])
    assert twin.t[-1] == ours.t[-1] == 0.02


def test_monte_carlo_starts_are_inside_F(paper_scenario):
    _, handles = make_path_tracking_diagram(paper_scenario)
    starts = random_initial_positions(handles.world, handles.kinematics, 200, seed=3)
    assert np.all(clearances(starts, handles.world) > 0.0)
    cosines = [handles.kinematics.reach_cosine(p) for p in starts]
    assert np.all(np.abs(cosines) < 1.0)
