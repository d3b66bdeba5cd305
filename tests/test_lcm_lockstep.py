"""The station and the LCM client in lockstep, as two processes over udpm,
against the same loop in one process and against run_scenario."""

import json

import numpy as np
import pytest

from diagrams.figures import STANDARD_FIGURES
from diagrams.lcm_agreement import clearances, one_process
from diagrams.lcm_log import read_log, summarize_rows
from diagrams.run_scenario import simulate
from diagrams.scenario import load_scenario
from tests.conftest import LCM_SUMMARY_KEYS, REPO
from tests.lcm_namespace import LCM_URL, finish, patient_scenario

PANDA = REPO / "models" / "panda.yaml"
DURATION = 0.3  # [s] 300 cycles: the lead-in's steep start, where errors grow


@pytest.fixture(scope="module")
def scenario():
    s = load_scenario(PANDA, check_navigation_function=False)
    s.hardware.ramp_in_time = 0.0  # run_scenario's loop has none
    return s


def test_lockstep_two_processes_agree_with_one_process_and_run_scenario(
    lcm_namespace, scenario, tmp_path
):
    # The controller starts first: the station's first status must reach it.
    client = lcm_namespace.popen(
        "diagrams.lcm_controller",
        "--scenario",
        str(patient_scenario(tmp_path)),
        "--lcm-url",
        LCM_URL,
        "--output",
        str(tmp_path),
        "--duration",
        str(DURATION),
        "--ramp-in-time",
        "0",
        "--figures",
    )
    station = lcm_namespace.popen(
        "diagrams.panda_station",
        "--scenario",
        str(PANDA),
        "--lcm-url",
        LCM_URL,
        "--lockstep",
        "--no-meshcat",
        "--duration",
        str(DURATION + 1.0),
        "--output",
        str(tmp_path),
    )
    code, out, err = finish(client)
    assert code == 0, err
    code_station, _, err_station = finish(station)
    assert code_station == 0, err_station
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == LCM_SUMMARY_KEYS
    assert set(summary["compute_us"]) == {"p50", "p90", "p99", "p999", "max"}
    assert summary["unanswered_statuses"] == 0  # lockstep: each one answered
    assert summary["stopped"]["reason"] == "duration"
    for name in STANDARD_FIGURES:  # --figures, drawn from lcm.log
        assert (tmp_path / f"{name}.png").stat().st_size > 0
    cycles = round(DURATION / 1e-3) + 1  # t = 0, 1 ms, ..., DURATION
    assert summary["cycles"] == cycles
    station_counts = json.loads((tmp_path / "station.json").read_text())
    assert station_counts["applied"] == cycles  # every status answered once

    reference = one_process(scenario, DURATION)
    logged = read_log(scenario, tmp_path / "lcm.log")
    assert logged["t"].shape == reference["t"].shape == (cycles,)
    # The same arithmetic in both: LCM carries the doubles unchanged, so the
    # two agree to rounding, far inside the 1e-9 rad.
    np.testing.assert_allclose(logged["state"], reference["state"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(logged["torque"], reference["torque"], rtol=0, atol=1e-9)
    in_process = summarize_rows(scenario, reference, collision=None, wall_time_s=0.0)
    assert summary["final_tracking_error"] == pytest.approx(
        in_process["final_tracking_error"], abs=1e-9
    )  # [rad] the bound
    np.testing.assert_allclose(
        clearances(summary), clearances(in_process), rtol=0, atol=1e-9
    )  # [m] the bound

    held = scenario.copy()
    held.implementation.sample_period = 1e-3
    continuous = simulate(scenario=held, duration=DURATION).summary
    assert not continuous["collided"] and not summary["collided"]
    # The 1e-4: the two loops differ in what the controller sees (the
    # state at each status, and (g, r) by one Heun step per cycle, against
    # the continuous state and (g, r) integrated to the simulator's accuracy).
    assert summary["final_tracking_error"] == pytest.approx(
        continuous["final_tracking_error"], abs=1e-4
    )
    np.testing.assert_allclose(
        clearances(summary), clearances(continuous), rtol=0, atol=1e-4
    )
