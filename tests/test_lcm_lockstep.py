"""The station and the LCM client in lockstep, as two processes over udpm,
against the same loop in one process and against run_scenario."""

import json

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from diagrams.lcm_controller import make_lcm_controller, start_from
from diagrams.lcm_log import read_log, summarize_rows
from diagrams.panda_station import Station
from diagrams.run_scenario import simulate
from diagrams.scenario import load_scenario
from systems.sampled_controller import command_torque, ramp_scale
from tests.conftest import REPO
from tests.lcm_namespace import LCM_URL, finish

PANDA = REPO / "models" / "panda.yaml"
DURATION = 0.3  # [s] 300 cycles: the lead-in's steep start, where errors grow


def one_process(scenario, duration: float) -> dict:
    """The station's plant and the client's controller, stepped in one loop
    without LCM: each tick the controller takes the plant's (q, v) at
    t_k = k ms and the plant applies the command over the tick."""
    station = Station(scenario)
    _, handles = make_lcm_controller(scenario, DrakeLcm("memq://"))
    dut = handles.sampled
    context = dut.CreateDefaultContext()
    plant = handles.plant
    plant_context = plant.CreateDefaultContext()
    rows = {"t": [], "state": [], "torque": []}
    rows.update({name: [] for name in ("navigation_value", "path_parameter")})
    rows.update({name: [] for name in ("path_speed", "reference_state", "g")})
    k = 0
    while True:
        q, v = station.state()
        t = (k * 1000) / 1e6
        if t > duration:
            break
        if k == 0:
            dut.set_initial_state(start_from(scenario, handles, q)[1])
        dut.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, v]))
        dut.GetInputPort("sample_time").FixValue(context, [t])
        dut.ExecuteForcedEvents(context, publish=False)
        u = dut.GetOutputPort("generalized_force").Eval(context)
        plant.SetPositions(plant_context, q)
        tau_g = plant.CalcGravityGeneralizedForces(plant_context)
        scale = ramp_scale(t, scenario.hardware.ramp_in_time)
        command = command_torque(u, tau_g, scale, includes_gravity=False)
        rows["t"].append(t)
        rows["state"].append(np.concatenate([q, v]))
        rows["torque"].append(scale * (u + tau_g) - tau_g)
        for name in ("navigation_value", "path_parameter", "path_speed"):
            port = handles.controller_diagram.GetOutputPort(name)
            rows[name].append(port.Eval(dut.controller_context).copy())
        for name in ("reference_state", "g"):
            port = handles.controller_diagram.GetOutputPort(name)
            rows[name].append(port.Eval(dut.controller_context).copy())
        station.step(command)
        k += 1
    return {name: np.array(values) for name, values in rows.items()}


def clearances(summary: dict) -> np.ndarray:
    """Every least clearance of a summary: the end effector's to the wall and
    each obstacle, then each collision sphere's to each obstacle [m]."""
    values = [
        summary["min_clearance"]["boundary"],
        *summary["min_clearance"]["obstacles"],
    ]
    for sphere in summary["min_clearance_spheres"]:
        values += sphere["obstacles"]
    return np.array(values)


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
        str(PANDA),
        "--lcm-url",
        LCM_URL,
        "--output",
        str(tmp_path),
        "--duration",
        str(DURATION),
        "--ramp-in-time",
        "0",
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
    assert summary["stopped"]["reason"] == "duration"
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
