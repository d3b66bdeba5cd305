"""How far an LCM client run is from the same loop in one process and from
run_scenario's continuous loop under a zero-order hold.

The one-process loop is the station's plant and the client's controller
stepped together without LCM: each tick the controller takes the plant's
(q, v) at t_k = k ms and the plant applies the command over the tick. It
must agree with a lockstep run of the two processes to rounding. The
continuous loop is run_scenario's with ``implementation.sample_period`` =
1 ms: it differs in what the controller sees (the state at each status
against the continuous state) and in (g, r), one Heun step per cycle
against the simulator's integration.

Example (after a lockstep run of the station and the client into out/lcm,
with --ramp-in-time 0):
    python -m diagrams.lcm_agreement --scenario models/panda.yaml \
        --client-output out/lcm
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm

from diagrams.lcm_controller import make_lcm_controller, start_from
from diagrams.lcm_log import read_log, summarize_rows
from diagrams.panda_station import Station
from diagrams.run_scenario import simulate
from diagrams.scenario import ScenarioError, load_scenario
from systems.sampled_controller import command_torque, ramp_scale


def one_process(scenario, duration: float) -> dict:
    """The station's plant and the client's controller, stepped in one loop
    without LCM: each tick the controller takes the plant's (q, v) at
    t_k = k ms and the plant applies the command over the tick."""
    station = Station(scenario)
    _, handles = make_lcm_controller(scenario, DrakeLcm("memq://"))
    dut = handles.sampled
    context = dut.CreateDefaultContext()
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
        u = dut.GetOutputPort("generalized_force").Eval(context).copy()
        dut.complete_step(context)  # as the client does once u is out
        tau_g = handles.controller.gravity_forces(q)  # the client's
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


def run(*, scenario, client_output, duration: float | None = None) -> dict:
    """The client run's distances to the one-process loop and to run_scenario.

    Args:
        scenario: the scenario the client ran (with its ramp-in time).
        client_output: the client's output folder (summary.json, lcm.log).
        duration: the client's duration [s] (default ``simulation.duration``).

    Returns:
        {"cycles", "one_process": {"max_state", "final_tracking_error",
        "min_clearances"}, "run_scenario": {"final_tracking_error",
        "min_clearances", "collided"}}: absolute differences [rad, m].
    """
    client_output = Path(client_output)
    duration = scenario.simulation.duration if duration is None else duration
    summary = json.loads((client_output / "summary.json").read_text())
    logged = read_log(scenario, client_output / "lcm.log")
    reference = one_process(scenario, duration)
    in_process = summarize_rows(scenario, reference, collision=None, wall_time_s=0.0)
    held = scenario.copy()
    held.implementation.sample_period = 1e-3
    simulated = simulate(scenario=held, duration=duration)
    continuous = simulated.summary
    tr = simulated.trajectory
    # (g, r) at the cycles' times, from the continuous loop's steps (its hold
    # ends a step at every 1 ms, so these are its step ends)
    r_continuous = np.interp(logged["t"], tr.t, tr.r)
    g_continuous = np.interp(logged["t"], tr.t, tr.g)
    size = min(len(logged["t"]), len(reference["t"]))
    return {
        "cycles": summary["cycles"],
        "one_process": {
            "cycles": int(len(reference["t"])),
            "max_state": float(
                np.max(np.abs(logged["state"][:size] - reference["state"][:size]))
            ),
            "final_tracking_error": abs(
                summary["final_tracking_error"] - in_process["final_tracking_error"]
            ),
            "min_clearances": float(
                np.max(np.abs(clearances(summary) - clearances(in_process)))
            ),
        },
        "run_scenario": {
            "final_tracking_error": abs(
                summary["final_tracking_error"] - continuous["final_tracking_error"]
            ),
            "min_clearances": float(
                np.max(np.abs(clearances(summary) - clearances(continuous)))
            ),
            "max_r": float(
                np.max(np.abs(logged["path_parameter"][:, 0] - r_continuous))
            ),
            "max_g": float(np.max(np.abs(logged["g"][:, 0] - g_continuous))),
            "collided": [summary["collided"], continuous["collided"]],
            "final_tracking_error_values": [
                summary["final_tracking_error"],
                continuous["final_tracking_error"],
            ],
        },
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", required=True, help="scenario YAML file")
    parser.add_argument(
        "--client-output",
        required=True,
        help="the LCM client's output folder (summary.json, lcm.log)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="the client's --duration [s] (default simulation.duration)",
    )
    parser.add_argument(
        "--ramp-in-time",
        type=float,
        default=0.0,
        help="the client's --ramp-in-time [s] (default 0)",
    )
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, check_navigation_function=False)
        if not (Path(args.client_output) / "summary.json").is_file():
            raise ScenarioError(
                f"--client-output: {args.client_output} has no summary.json"
            )
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    scenario.hardware.ramp_in_time = args.ramp_in_time
    result = run(
        scenario=scenario, client_output=args.client_output, duration=args.duration
    )
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
