"""The path-tracking controller as an LCM client of a robot's driver.

It reads the driver's status messages, runs the controller that
run_scenario simulates (the velocity filter and the controller with its
state (g, r), stepped once per status by systems.sampled_controller), and
answers every status with one torque command, stamped with the wall clock.
The diagram is

    LcmSubscriberSystem -> status receiver -> SampledController
        -> command sender -> LcmPublisherSystem (the network, and the log)

driven by the messages: the loop waits for a status, runs the diagram's
forced events for it and publishes the command, the pattern of Drake's own
hardware clients that wait on LCM (kuka_plan_runner), so that a command is
computed once per status, whatever the timing.

The start is wherever the robot stands: q(0) is the first status's q
(``initial`` is not used), and r(0) and the lead-in follow the rules of
``initial.r0`` and ``path.lead_in``. The loop stops, publishing nothing
more (the driver's expiry then brakes the arm), on: the end of the duration
(``duration``), a status older than ``hardware.status_timeout``
(``stale_status``), the robot leaving F on the measured state
(``left_free_space``), a joint torque beyond the model's effort limits
(``effort_limit``), after the ramp-in a torque rate beyond the robot's limit
(``torque_rate``), Ctrl-C (``interrupted``) and a status that is not the
driver's (``bad_message``). It then writes summary.json and lcm.log.

Example (both processes in one network namespace, see the README):
    python -m diagrams.lcm_controller --scenario models/panda.yaml \
        --lcm-url 'udpm://239.255.76.67:7667?ttl=0' --output out/lcm
"""

import argparse
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer, PassThrough

from diagrams import robot
from diagrams.atomic_files import (
    OutputFolderError,
    prepare_output_folder,
    write_json_atomically,
)
from diagrams.lcm_log import (
    CONTROLLER_CHANNEL,
    controller_signal,
    summarize_rows,
    write_log_figures,
)
from diagrams.path_tracking import (
    CONTROLLER_LOGS,
    add_velocity_filter,
    initial_configuration,
    start_parts,
)
from diagrams.robot_drivers import (
    DRIVERS,
    BadMessage,
    RobotDriver,
    add_lcm_arguments,
    add_publisher,
    add_subscriber,
    stamp_time,
)
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from systems.free_space_monitor import FreeSpaceMonitor
from systems.kinematics import model_joint_limits
from systems.path_tracking_controller import logged_output_sizes
from systems.sampled_controller import (
    SampledController,
    command_torque,
    first_beyond,
    ramp_scale,
)

STOP_REASONS = (
    "duration",
    "stale_status",
    "left_free_space",
    "effort_limit",
    "torque_rate",
    "interrupted",
    "bad_message",
)
"""summary.json ``stopped.reason``: why the loop stopped publishing."""

LATE_CYCLE = 1e-3
"""[s] A cycle whose command is published more than this after its status
arrived (or never) is late."""


class StartRefused(ValueError):
    """The first status is not a start the controller may take; one sentence."""


@dataclass
class LcmControllerHandles:
    """The client's systems, and what it computes from the measured state."""

    driver: RobotDriver
    plant: object
    world: object
    parts: object
    controller: object
    controller_diagram: object
    sampled: object
    subscriber: object
    sender: object
    publisher: object
    log_publisher: object
    monitor: FreeSpaceMonitor
    joint_limits: tuple = field(default_factory=tuple)


def make_controller_diagram(scenario: Scenario, controller, nq: int, nv: int):
    """The velocity filter and the controller, as run_scenario's diagram has
    them, with the input ``estimated_state`` (q, qdot) and the controller's
    outputs exported."""
    builder = DiagramBuilder()
    state = builder.AddNamedSystem("measured_state", PassThrough(nq + nv))
    builder.ExportInput(state.get_input_port(), "estimated_state")
    estimated, _ = add_velocity_filter(
        builder,
        state.get_output_port(),
        scenario.implementation.filter_time_constant,
        nq,
        nv,
    )
    builder.AddNamedSystem("controller", controller)
    builder.Connect(estimated, controller.get_input_port())
    for name in ("generalized_force", *CONTROLLER_LOGS, "logged_outputs"):
        builder.ExportOutput(controller.GetOutputPort(name), name)
    diagram = builder.Build()
    diagram.set_name("sampled_controller_diagram")
    return diagram


def make_lcm_controller(
    scenario: Scenario, lcm: DrakeLcm, log: DrakeLcm | None = None
) -> tuple:
    """The client's diagram, before its first status.

    Args:
        scenario: the scenario (``hardware`` names the driver).
        lcm: the network's DrakeLcm (status in, commands out).
        log: a DrakeLcm writing the log file, which gets every command too.

    Returns:
        (diagram, LcmControllerHandles).
    """
    driver = DRIVERS[scenario.hardware.driver]
    plant = robot.load_plant(scenario.arm.urdf)
    world = scenario.world()
    parts = start_parts(scenario, plant, world)
    controller = robot.make_controller(
        scenario, plant, parts.lead_in_path or parts.path, world
    )
    nq, nv = plant.num_positions(), plant.num_velocities()
    if nq != driver.num_joints or nv != driver.num_joints:
        raise ScenarioError(
            f"arm.urdf: the {driver.name} driver has {driver.num_joints} joints, "
            f"the model {nq}"
        )
    controller_diagram = make_controller_diagram(scenario, controller, nq, nv)
    builder = DiagramBuilder()
    subscriber = add_subscriber(
        builder, "status_subscriber", driver.status_channel, driver.status_type, lcm
    )
    receiver = builder.AddNamedSystem("status_receiver", driver.make_status_receiver())
    builder.Connect(subscriber.get_output_port(), receiver.get_input_port())
    state = builder.AddNamedSystem("measured_state", Multiplexer([nq, nv]))
    builder.Connect(
        receiver.GetOutputPort(driver.position_port), state.get_input_port(0)
    )
    builder.Connect(
        receiver.GetOutputPort(driver.velocity_port), state.get_input_port(1)
    )
    sampled = builder.AddNamedSystem(
        "sampled_controller",
        SampledController(
            controller_diagram, np.zeros(_num_states(controller_diagram))
        ),
    )
    builder.Connect(state.get_output_port(), sampled.GetInputPort("estimated_state"))
    builder.ExportInput(sampled.GetInputPort("sample_time"), "sample_time")
    sender = builder.AddNamedSystem("command_sender", driver.make_command_sender())
    builder.ExportInput(sender.GetInputPort(driver.torque_port), "torque_command")
    builder.ExportOutput(
        sampled.GetOutputPort("generalized_force"), "generalized_force"
    )
    builder.ExportOutput(state.get_output_port(), "measured_state")

    def command_publisher(name, bus):
        return add_publisher(
            builder,
            name,
            driver.command_channel,
            driver.command_type,
            bus,
            sender.get_output_port(),
        )

    publisher = command_publisher("command_publisher", lcm)
    log_publisher = command_publisher("command_log", log) if log is not None else None
    diagram = builder.Build()
    diagram.set_name("lcm_controller")
    monitor = FreeSpaceMonitor(
        plant,
        scenario.arm.end_effector_frame,
        world,
        robot_points=controller.robot_points,
    )
    handles = LcmControllerHandles(
        driver=driver,
        plant=plant,
        world=world,
        parts=parts,
        controller=controller,
        controller_diagram=controller_diagram,
        sampled=sampled,
        subscriber=subscriber,
        sender=sender,
        publisher=publisher,
        log_publisher=log_publisher,
        monitor=monitor,
        joint_limits=model_joint_limits(plant),
    )
    return diagram, handles


def _num_states(diagram) -> int:
    return diagram.CreateDefaultContext().num_continuous_states()


def start_from(scenario: Scenario, handles: LcmControllerHandles, q0) -> tuple:
    """The start at the measured q(0): r(0) (and the lead-in) by the rules of
    ``initial.r0`` and ``path.lead_in``, and z(0) of the controller diagram.

    Raises:
        StartRefused: q(0) is beyond a joint's limits or outside F (some
            factor of Psi is not positive), or no lead-in is found.

    Returns:
        (r0, z0).
    """
    q0 = np.asarray(q0, dtype=float)
    for limit in handles.joint_limits:
        if not limit.lower < q0[limit.index] < limit.upper:
            raise StartRefused(
                f"the first status has joint {limit.name!r} at "
                f"{q0[limit.index]:.6g}, outside its limits "
                f"[{limit.lower:.6g}, {limit.upper:.6g}]; no command was published"
            )
    exit_ = _exit_at(handles, q0, np.zeros_like(q0))
    if exit_ is not None:
        raise StartRefused(
            f"the first status puts {_where(exit_)} outside F (a factor of Psi is "
            "not positive); no command was published"
        )
    start = scenario.copy()
    start.initial.joints = [float(x) for x in q0]
    start.initial.end_effector = None
    start.initial.elbow = None
    try:
        _, r0 = initial_configuration(start, handles.parts)
    except ValueError as error:
        raise StartRefused(
            f"no lead-in from the first status's q: {error}; no command was published"
        ) from None
    diagram = handles.controller_diagram
    context = diagram.CreateDefaultContext()
    handles.controller.SetInitialState(
        handles.controller.GetMyMutableContextFromRoot(context), q0, r0
    )
    # What every cycle calls, once before the first: a compiled function's
    # first call compiles it or loads its cache (up to seconds), which in the
    # first cycle would trip the watchdog.
    diagram.get_input_port().FixValue(context, np.concatenate([q0, np.zeros_like(q0)]))
    diagram.EvalTimeDerivatives(context)
    diagram.GetOutputPort("generalized_force").Eval(context)
    handles.controller.gravity_forces(q0)
    # and again, so that the run starts afresh (the cbf_qp law's QP
    # statistics and warm start)
    handles.controller.SetInitialState(
        handles.controller.GetMyMutableContextFromRoot(context), q0, r0
    )
    return float(r0), context.get_continuous_state_vector().CopyToVector()


def _exit_at(handles, q, v, context=None) -> dict | None:
    """The free-space monitor's exit at (q, v), or None; `context`: a
    context of the monitor to reuse (MonitorContext)."""
    context = context or MonitorContext(handles.monitor)
    context.set_state(np.concatenate([q, v]))
    return handles.monitor.check(context.context)


class MonitorContext:
    """A context of the free-space monitor whose state input is set in place."""

    def __init__(self, monitor):
        self.context = monitor.CreateDefaultContext()
        size = monitor.get_input_port().size()
        self._fixed = monitor.get_input_port().FixValue(self.context, np.zeros(size))

    def set_state(self, x) -> None:
        self._fixed.GetMutableData().get_mutable_value().SetFromVector(x)


def _where(exit_: dict) -> str:
    if exit_["obstacle"] == "joint_limit":
        return f"joint {exit_['joint']!r} at its {exit_['limit']} limit"
    sphere = exit_.get("sphere", "end_effector")
    what = (
        "the end effector"
        if sphere == "end_effector"
        else f"arm.collision_spheres[{sphere}]"
    )
    into = (
        "the wall"
        if exit_["obstacle"] == "boundary"
        else f"workspace.obstacles[{exit_['obstacle']}]"
    )
    return f"{what} (at {into})"


class _Stop(Exception):
    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason
        self.message = message
        self.status_age = None  # [s] stale_status: the last status's age


@dataclass
class ControllerRun:
    """A finished client run: the cycles' data and the summary."""

    summary: dict
    rows: dict
    q0: np.ndarray | None
    r0: float | None
    log: Path | None
    message: str = ""


def run(
    *,
    scenario: Scenario,
    lcm_url: str,
    output: Path,
    duration: float | None = None,
    start_timeout: float = 30.0,
    figures: bool = False,
) -> ControllerRun:
    """Runs the client until it stops, then writes summary.json and lcm.log.

    Args:
        scenario: the scenario.
        lcm_url: the network's LCM URL.
        output: the folder for summary.json, lcm.log (and the figures).
        duration: overrides ``simulation.duration`` [s], from the first status.
        start_timeout: [s] how long to wait for the first status.
        figures: also write the standard figures, from lcm.log.

    Raises:
        StartRefused: the first status is not a start it may take (nothing
            was published, nothing written).
    """
    output = Path(output)
    duration = scenario.simulation.duration if duration is None else duration
    temporary = output / f".lcm.log.{os.getpid()}"
    log = DrakeLcm(f"file://{temporary}?mode=w")
    lcm = DrakeLcm(lcm_url)
    try:
        diagram, handles = make_lcm_controller(scenario, lcm, log)
        loop = _Loop(scenario, diagram, handles, lcm, log, duration, start_timeout)
        loop.run()
    except BaseException:
        # a refused start (or a failure) leaves no file behind
        temporary.unlink(missing_ok=True)
        raise
    summary = loop.summary()
    rows = loop.rows()
    q0, r0 = loop.q0, loop.r0
    del loop, diagram, handles, log  # closes the log file
    log_path = output / "lcm.log"
    os.replace(temporary, log_path)
    write_json_atomically(summary, output / "summary.json")
    result = ControllerRun(summary, rows, q0, r0, log_path)
    if figures:
        write_log_figures(scenario, log_path, summary, output)
    return result


class _Loop:
    """One run of the message-driven loop (run())."""

    def __init__(self, scenario, diagram, handles, lcm, log, duration, start_timeout):
        self.scenario = scenario
        self.diagram = diagram
        self.handles = handles
        self.lcm = lcm
        self.log = log
        self.duration = float(duration)
        self.start_timeout = float(start_timeout)
        self.context = diagram.CreateDefaultContext()
        self.inbox = []
        self._interrupted = False  # Ctrl-C, taken between cycles (run)
        lcm.Subscribe(handles.driver.status_channel, self._on_status)
        self.cycles = 0
        self.compute = []
        self.late = 0
        self.unanswered = 0  # statuses never answered (counted late)
        self.latency = []  # [us] command stamp - status stamp, per cycle
        self.stopped = None
        self.collision = None
        self.q0 = None
        self.r0 = None
        self._rows = {name: [] for name in ("t", "state", "torque", "command")}
        # CONTROLLER_LOGS' slices of the port logged_outputs (one evaluation
        # a cycle for the five)
        plant = handles.plant
        ends = np.cumsum(
            [0, *logged_output_sizes(plant.num_positions(), plant.num_velocities())]
        ).tolist()
        self._log_slices = list(zip(CONTROLLER_LOGS, ends[:-1], ends[1:], strict=True))
        for name in CONTROLLER_LOGS:
            self._rows[name] = []
        self._utime0 = None
        self._last_utime = None
        self._last_command = None
        self._status_data = None
        self._last_t = 0.0
        self._last_arrival = None
        self._wall_start = None
        self._hardware = scenario.hardware
        self._effort = handles.plant.GetEffortUpperLimits()
        self._monitor_context = MonitorContext(handles.monitor)
        self._logged_outputs = handles.controller_diagram.GetOutputPort(
            "logged_outputs"
        )
        self._sample_time = diagram.GetInputPort("sample_time").FixValue(
            self.context, [0.0]
        )
        self._torque_command = diagram.GetInputPort("torque_command").FixValue(
            self.context, np.zeros(handles.driver.num_joints)
        )
        self._sampled_context = handles.sampled.GetMyMutableContextFromRoot(
            self.context
        )
        # the controller's own context inside the sampled controller's
        self._controller_context = handles.controller.GetMyContextFromRoot(
            handles.sampled.controller_context
        )
        self._publisher_context = handles.publisher.GetMyContextFromRoot(self.context)
        self._log_context = handles.log_publisher.GetMyContextFromRoot(self.context)

    def _on_status(self, data: bytes) -> None:
        self.inbox.append((time.perf_counter(), data))

    def run(self) -> None:
        # Ctrl-C is taken between cycles: a cycle's row, its log entries and
        # its command are all written, or none of them
        restore = None
        if threading.current_thread() is threading.main_thread():
            restore = signal.signal(signal.SIGINT, self._on_interrupt)
        try:
            while True:
                self._interrupt_point()
                self._cycle()
        except _Stop as stop:
            if self._status_data is not None:  # the status it stopped at
                self.log.Publish(self.handles.driver.status_channel, self._status_data)
            self.stopped = {
                "reason": stop.reason,
                "time": float(self._last_t),
                "message": stop.message,
                "status_age": stop.status_age,
            }
        except KeyboardInterrupt:
            self.stopped = {
                "reason": "interrupted",
                "time": float(self._last_t),
                "message": "Ctrl-C",
                "status_age": None,
            }
        finally:
            if restore is not None:
                signal.signal(signal.SIGINT, restore)

    def _on_interrupt(self, signum, frame) -> None:
        self._interrupted = True

    def _interrupt_point(self) -> None:
        if self._interrupted:
            raise KeyboardInterrupt

    def _wait(self):
        """The newest status's (arrival, bytes), the older ones counted late."""
        if self._last_arrival is None:
            deadline = time.perf_counter() + self.start_timeout
        else:
            deadline = self._last_arrival + self._hardware.status_timeout
        while not self.inbox:
            self._interrupt_point()
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                what = (
                    f"no status for {self.start_timeout:g} s"
                    if self._last_arrival is None
                    else f"no status for {self._hardware.status_timeout:g} s "
                    "(hardware.status_timeout)"
                )
                stop = _Stop("stale_status", what)
                if self._last_arrival is not None:
                    stop.status_age = time.perf_counter() - self._last_arrival
                    self._last_t += stop.status_age
                raise stop
            self.lcm.HandleSubscriptions(max(1, min(10, int(remaining * 1e3))))
        # the statuses already queued too: the newest is answered
        while self.lcm.HandleSubscriptions(0) > 0:
            pass
        newest = self.inbox[-1]
        self.late += len(self.inbox) - 1
        self.unanswered += len(self.inbox) - 1
        self.inbox.clear()
        return newest

    def _cycle(self) -> None:
        h = self.handles
        driver = h.driver
        arrival, data = self._wait()
        try:
            message = driver.decode_status(data)
        except BadMessage as error:
            raise _Stop("bad_message", str(error)) from None
        utime = int(message.utime)
        if utime == self._last_utime:
            # a re-published status (lockstep): the same command again
            if self._last_command is not None:
                h.publisher.ForcedPublish(self._publisher_context)
            return
        self._status_data = data  # logged once the command is out
        q = np.asarray(message.joint_position, dtype=float)
        v = np.asarray(message.joint_velocity, dtype=float)
        if self._utime0 is None:
            self._utime0 = utime
            self._wall_start = time.perf_counter()
            self.r0, z0 = start_from(self.scenario, h, q)
            self.q0 = q
            h.sampled.set_initial_state(z0)
            # the watchdog counts from the end of the start's computation
            arrival = time.perf_counter()
        t = (utime - self._utime0) / 1e6
        dt = t - self._last_t
        if self._last_utime is not None:
            # statuses the LCM queue dropped while this client was busy (it
            # keeps the first pending one): gaps in the driver's period
            missed = round(dt / self.handles.driver.status_period) - 1
            if missed > 0:
                self.late += missed
                self.unanswered += missed
        self._last_t = t
        self._last_utime = utime
        self._last_arrival = arrival
        if t > self.duration:  # the status at t = duration is answered
            raise _Stop("duration", f"the duration {self.duration:g} s is over")
        # The controller first: its kinematics at q serve the free-space
        # check too (robot_points keeps the latest q's points).
        self._sample_time.GetMutableData().get_mutable_value().SetAtIndex(0, t)
        try:
            self.diagram.ExecuteForcedEvents(self.context, publish=False)
        except Exception:
            self._check_free_space(t, q, v)  # outside F: the reason
            raise
        if not h.controller.all_factors_positive(self._controller_context, q):
            # the controller's compiled stage at q did not establish that
            # every factor of Psi is positive: the monitor tells
            self._check_free_space(t, q, v)
        u = self.diagram.GetOutputPort("generalized_force").Eval(self.context)
        tau_g = h.controller.gravity_forces(q)
        scale = ramp_scale(t, self._hardware.ramp_in_time)
        command = command_torque(
            u, tau_g, scale, includes_gravity=self._hardware.command_includes_gravity
        )
        applied = scale * (u + tau_g) - tau_g
        checks = [("effort_limit", applied, self._effort, "N m", "its effort limit")]
        if self._last_command is not None and t > self._hardware.ramp_in_time:
            # per the robot's period at least: statuses that come closer
            # together (a station catching up) are not applied faster
            period = max(dt, driver.status_period)
            rate = np.abs(command - self._last_command) / period
            limit = f"the {driver.name}'s limit"
            checks.append(
                ("torque_rate", rate, driver.torque_rate_limit, "N m/s", limit)
            )
        for reason, values, limits, unit, what in checks:
            j = first_beyond(values, limits)
            if j is not None:
                self._record(t, q, v, applied, command)
                quantity = "torque" if reason == "effort_limit" else "torque rate"
                raise _Stop(
                    reason,
                    f"joint {j} {quantity} {values[j]:.6g} {unit} is beyond {what} "
                    f"{limits[j]:.6g} {unit}",
                )
        self._torque_command.GetMutableData().get_mutable_value().SetFromVector(command)
        self._interrupt_point()  # a Ctrl-C during the start publishes nothing
        stamp = time.time_ns() // 1000
        self.context.SetTime(stamp_time(stamp))
        h.publisher.ForcedPublish(self._publisher_context)
        published = time.perf_counter()
        self.latency.append(stamp - utime)
        self._record(t, q, v, applied, command)
        self.log.Publish(driver.status_channel, data)
        self._status_data = None
        h.log_publisher.ForcedPublish(self._log_context)
        self._log_controller(t)
        self._last_command = command
        self.cycles += 1
        self.compute.append(published - arrival)
        if published - arrival > LATE_CYCLE:
            self.late += 1

    def _check_free_space(self, t, q, v) -> None:
        exit_ = _exit_at(self.handles, q, v, self._monitor_context)
        if exit_ is not None:
            exit_["time"] = float(t)
            self.collision = exit_
            raise _Stop("left_free_space", f"{_where(exit_)} left F")

    def _record(self, t, q, v, applied, command) -> None:
        # the step's second evaluation, after the command: the controller's
        # outputs logged are at (z_k, x_k); should it fail, as the update's
        # evaluation can, the monitor says whether q has left F
        try:
            self.handles.sampled.complete_step(self._sampled_context)
        except Exception:
            self._check_free_space(t, q, v)
            raise
        rows = self._rows
        rows["t"].append(t)
        rows["state"].append(np.concatenate([q, v]))
        rows["torque"].append(np.array(applied))
        rows["command"].append(np.array(command))
        context = self.handles.sampled.controller_context
        joined = self._logged_outputs.Eval(context)
        for name, start, stop in self._log_slices:
            rows[name].append(joined[start:stop].copy())

    def _log_controller(self, t: float) -> None:
        outputs = {name: self._rows[name][-1] for name in CONTROLLER_LOGS}
        self.log.Publish(CONTROLLER_CHANNEL, controller_signal(t, outputs))

    def rows(self) -> dict:
        return {name: np.array(values) for name, values in self._rows.items()}

    def summary(self) -> dict:
        wall = (
            0.0 if self._wall_start is None else time.perf_counter() - self._wall_start
        )
        summary = summarize_rows(
            self.scenario,
            self.rows(),
            collision=self.collision,
            wall_time_s=wall,
            lead_in=self.handles.parts.lead_in,
            chain_model=self.handles.controller.uses_chain_model,
        )
        compute = np.array(self.compute) * 1e6
        summary["cycles"] = int(self.cycles)
        summary["compute_us"] = (
            {
                "p50": float(np.percentile(compute, 50)),
                "p90": float(np.percentile(compute, 90)),
                "p99": float(np.percentile(compute, 99)),
                "p999": float(np.percentile(compute, 99.9)),
                "max": float(compute.max()),
            }
            if compute.size
            else None
        )
        latency = np.array(self.latency, dtype=float)
        summary["status_latency_us"] = (
            {
                "p50": float(np.percentile(latency, 50)),
                "p99": float(np.percentile(latency, 99)),
                "max": float(latency.max()),
            }
            if latency.size
            else None
        )
        summary["late_cycles"] = int(self.late)
        summary["unanswered_statuses"] = int(self.unanswered)
        summary["stopped"] = self.stopped
        summary["r0"] = self.r0
        summary["q0"] = None if self.q0 is None else [float(x) for x in self.q0]
        return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_lcm_arguments(parser)
    parser.add_argument(
        "--output", required=True, help="folder for summary.json and lcm.log"
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="override simulation.duration [s], counted from the first status",
    )
    parser.add_argument(
        "--ramp-in-time",
        type=float,
        default=None,
        help="override hardware.ramp_in_time [s] (0: no ramp-in)",
    )
    parser.add_argument(
        "--start-timeout",
        type=float,
        default=30.0,
        help="how long to wait for the first status [s] (default 30)",
    )
    parser.add_argument(
        "--figures",
        action="store_true",
        help="also write the standard figures, drawn from lcm.log",
    )
    args = parser.parse_args(argv)
    # Ctrl-C stops the loop cleanly, even where this process was started with
    # SIGINT ignored (a shell's background job)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        scenario = load_scenario(args.scenario)
        for flag, value in (
            ("--duration", args.duration),
            ("--start-timeout", args.start_timeout),
        ):
            if value is not None and not 0 < value < float("inf"):
                raise ScenarioError(f"{flag}: must be > 0 and finite, got {value}")
        if args.ramp_in_time is not None:
            if not 0 <= args.ramp_in_time < float("inf"):
                raise ScenarioError(
                    f"--ramp-in-time: must be >= 0 and finite, got {args.ramp_in_time}"
                )
            scenario.hardware.ramp_in_time = args.ramp_in_time
        output = prepare_output_folder(args.output)
    except (ScenarioError, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        result = run(
            scenario=scenario,
            lcm_url=args.lcm_url,
            output=output,
            duration=args.duration,
            start_timeout=args.start_timeout,
            figures=args.figures,
        )
    except StartRefused as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    stopped = result.summary["stopped"]
    print(
        f"stopped: {stopped['reason']} at t = {stopped['time']:.6g} s "
        f"({stopped['message']}); wrote {output / 'summary.json'}, {result.log}"
    )
    return 0 if stopped["reason"] in ("duration", "interrupted") else 1


if __name__ == "__main__":
    sys.exit(main())
