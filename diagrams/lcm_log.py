"""An LCM client run's data: its summary, and its log read back for figures.

diagrams/lcm_controller.py writes lcm.log with, per cycle, the status it
answered (the driver's status channel), the command it published (the
command channel) and the controller's outputs (CONTROLLER_CHANNEL). The
summary and the figures take the run_scenario forms (diagrams/
run_scenario.py's summarize and write_figures), over the cycles instead of
the integrator's steps.
"""

from pathlib import Path
from types import SimpleNamespace

import drake
import numpy as np
from pydrake.lcm import DrakeLcm

from diagrams import robot
from diagrams.path_tracking import CONTROLLER_LOGS
from diagrams.robot_drivers import DRIVERS
from diagrams.run_scenario import (
    Result,
    _trajectory,
    joint_limit_summary,
    reached_path_after,
    spheres_summary,
    summarize,
    write_figures,
)
from diagrams.scenario import Scenario

CONTROLLER_CHANNEL = "NAVTRACK_CONTROLLER"
"""The log's channel of the controller's outputs at each cycle (an
lcmt_drake_signal: t, then CONTROLLER_LOGS in order); written to the log
file only, never to the network."""


def controller_signal(t: float, outputs: dict) -> bytes:
    """The CONTROLLER_CHANNEL message of one cycle."""
    values = [float(t)]
    names = ["t"]
    for name in CONTROLLER_LOGS:
        entries = np.atleast_1d(outputs[name])
        values += [float(x) for x in entries]
        names += [f"{name}[{i}]" for i in range(entries.size)]
    message = drake.lcmt_drake_signal()
    message.timestamp = int(round(t * 1e6))
    message.dim = len(values)
    message.val = values
    message.coord = names
    return message.encode()


def trajectory_of_rows(scenario: Scenario, plant, rows: dict):
    """The run_scenario Trajectory of the cycles' rows."""
    handles = SimpleNamespace(plant=plant, world=scenario.world())
    return _trajectory(handles, rows, scenario.arm.end_effector_frame)


def summarize_rows(
    scenario: Scenario,
    rows: dict,
    *,
    collision: dict | None,
    wall_time_s: float,
    lead_in=None,
    chain_model: bool | None = None,
) -> dict:
    """run_scenario's summary.json keys that apply to an LCM client run.

    Extremes are over the cycles (the states the controller measured).
    ``stall`` and ``qp`` are None, and the SceneGraph distances
    (``min_signed_distance_links``, ``min_self_distance_links``) are not
    computed: None.
    """
    if len(rows["t"]) == 0:
        return {"controller": scenario.controller.law, "duration": 0.0}
    plant = robot.load_plant(scenario.arm.urdf)
    trajectory = trajectory_of_rows(scenario, plant, rows)
    upper = plant.GetEffortUpperLimits()
    return summarize(
        trajectory,
        law=scenario.controller.law,
        collision=collision,
        wall_time_s=wall_time_s,
        actuator_saturated=bool(np.any(np.abs(trajectory.torque) > upper)),
        min_clearance_spheres=spheres_summary(scenario, plant, trajectory.q),
        lam=scenario.controller.lambda_,
        min_joint_limit_margin=joint_limit_summary(plant, trajectory.q),
        lead_in=None if lead_in is None else lead_in.summary(),
        reached_path_after=reached_path_after(
            trajectory,
            collided=collision is not None,
            r_join=None if lead_in is None else lead_in.segment.r_join,
        ),
        chain_model=chain_model,
    )


def read_log(scenario: Scenario, filename) -> dict:
    """The cycles' rows of an lcm.log: per answered status, its t, state,
    the torque the robot applies (the command, plus the robot's own gravity
    compensation when the command excludes it), the command, and the
    controller's outputs."""
    driver = DRIVERS[scenario.hardware.driver]
    messages = []
    reader = DrakeLcm(f"file://{Path(filename).resolve()}?speed=0&mode=r")
    for channel in (driver.status_channel, driver.command_channel, CONTROLLER_CHANNEL):
        reader.Subscribe(
            channel, lambda data, channel=channel: messages.append((channel, data))
        )
    while reader.HandleSubscriptions(0) > 0:
        pass
    del reader
    plant = robot.load_plant(scenario.arm.urdf)
    context = plant.CreateDefaultContext()
    rows = {name: [] for name in ("t", "state", "torque", "command", *CONTROLLER_LOGS)}
    status = command = None
    sizes = _output_sizes(plant.num_positions())
    for channel, data in messages:
        if channel == driver.status_channel:
            status, command = driver.decode_status(data), None
        elif channel == driver.command_channel:
            command = driver.command_torque(driver.command_type.decode(data))
        elif status is not None and command is not None:
            values = np.array(drake.lcmt_drake_signal.decode(data).val)
            q = np.array(status.joint_position)
            v = np.array(status.joint_velocity)
            plant.SetPositions(context, q)
            tau_g = plant.CalcGravityGeneralizedForces(context)
            applied = (
                command
                if scenario.hardware.command_includes_gravity
                else (command - tau_g)
            )
            rows["t"].append(values[0])
            rows["state"].append(np.concatenate([q, v]))
            rows["torque"].append(applied)
            rows["command"].append(command)
            start = 1
            for name in CONTROLLER_LOGS:
                rows[name].append(values[start : start + sizes[name]])
                start += sizes[name]
            status = command = None
    return {name: np.array(values) for name, values in rows.items()}


def _output_sizes(nq: int) -> dict:
    return {
        "navigation_value": 1,
        "path_parameter": 2,
        "path_speed": 1,
        "reference_state": 2 * nq,
        "g": 1,
    }


def write_log_figures(scenario: Scenario, filename, summary: dict, output_dir):
    """The standard figures of the run in lcm.log, as PNGs in output_dir."""
    rows = read_log(scenario, filename)
    plant = robot.load_plant(scenario.arm.urdf)
    trajectory = trajectory_of_rows(scenario, plant, rows)
    kinematics = robot.plant_kinematics(scenario, plant)
    two_link = robot.two_link_kinematics(scenario, plant)
    path = robot.reference_path(scenario, kinematics, two_link)
    result = Result(
        scenario=scenario,
        summary=summary,
        trajectory=trajectory,
        q0=trajectory.q[0],
        r0=float(trajectory.r[0]),
        reference_points=robot.reference_task_points(path, kinematics)[1],
        reference=np.array([kinematics.forward(phi) for phi in trajectory.phi]),
        angular=kinematics.angular,
    )
    return write_figures(result, Path(output_dir))
