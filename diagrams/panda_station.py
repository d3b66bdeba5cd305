"""A simulated Panda station that speaks drake-franka-driver's messages.

The scenario's plant, with the driver's torque mode around it: it publishes
``lcmt_panda_status`` (PANDA_STATUS) every 1 ms and applies the torque of
the latest ``lcmt_panda_command`` (PANDA_COMMAND) plus gravity compensation,
which the robot adds itself (unless ``hardware.command_includes_gravity``,
the driver's ``--remove_gravity_compensation``). Without a command, or with
an expired one, it applies what the driver does: gravity compensation and
the damping -kd v (diagrams/robot_drivers.py). Gravity is computed at the
state of each 1 ms tick and held over it, as a 1 kHz robot controller does.

In real time a command is expired when its ``utime`` is more than
``--expire-sec`` from the station's wall clock, so a command stamped with
another clock (the simulation time, as Drake's senders stamp by default)
brakes the arm. With ``--lockstep`` the station publishes a status, waits
for the command that answers it, then advances 1 ms: as fast as both
processes go, and deterministic. Either process may start first: the
station re-publishes its status until it is answered, and it stops when
the controller has stopped answering.

Example (in a network namespace of its own, see the README):
    python -m diagrams.panda_station --scenario models/panda.yaml \
        --lcm-url 'udpm://239.255.76.67:7667?ttl=0' --lockstep --no-meshcat
"""

import argparse
import signal
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams import robot
from diagrams.atomic_files import (
    OutputFolderError,
    prepare_output_folder,
    write_json_atomically,
)
from diagrams.path_tracking import exclude_contact
from diagrams.robot_drivers import (
    DRIVERS,
    RobotDriver,
    add_lcm_arguments,
    add_publisher,
    add_subscriber,
    stamp_time,
)
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from diagrams.workspace_geometry import register_workspace_geometry
from models import load_arm

TICK = 1e-3
"""[s] The station's period: one status and one torque per tick."""

REPUBLISH_PERIOD = 0.05
"""[s] (wall clock) In lockstep, an unanswered status is published again
this often."""


class Station:
    """The simulated robot and the driver's side of the messages.

    Attributes:
        plant, diagram, simulator: the robot's simulation (the plant and its
            visualiser only: the messages are handled outside it, so that
            their arrival never cuts an integrator step).
        interface: the driver's message systems (command subscriber and
            receiver, status sender and publisher), run by forced events.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        lcm: DrakeLcm | None = None,
        meshcat=None,
        q0=None,
        driver: RobotDriver | None = None,
    ):
        self.scenario = scenario
        self.driver = driver or DRIVERS[scenario.hardware.driver]
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        load_arm(plant, scenario.arm.urdf)
        register_workspace_geometry(plant, scenario.world())
        plant.Finalize()
        exclude_contact(scene_graph)
        builder.ExportInput(plant.get_actuation_input_port(), "actuation")
        if meshcat is not None:
            from pydrake.geometry import MeshcatVisualizer

            MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
        self.plant = plant
        self.diagram = builder.Build()
        self.diagram.set_name("panda_station")
        self.simulator = Simulator(self.diagram)
        ApplySimulatorConfig(scenario.simulation.simulator_config, self.simulator)
        context = self.simulator.get_mutable_context()
        self._plant_context = plant.GetMyMutableContextFromRoot(context)
        if q0 is None:
            model = robot.load_plant(scenario.arm.urdf)
            q0 = robot.initial_joint_positions(
                scenario,
                robot.plant_kinematics(scenario, model),
                robot.two_link_kinematics(scenario, model),
            )
        plant.SetPositions(self._plant_context, np.asarray(q0, dtype=float))
        plant.SetVelocities(self._plant_context, np.zeros(plant.num_velocities()))
        self._actuation = self.diagram.get_input_port(0)
        self._gravity_context = plant.CreateDefaultContext()
        self.steps = 0
        self.command = np.zeros(plant.num_velocities())
        self.applied = np.zeros(plant.num_velocities())
        self.interface = None
        if lcm is not None:
            self._make_interface(lcm)
        self.simulator.Initialize()

    def _make_interface(self, lcm: DrakeLcm) -> None:
        driver, n = self.driver, self.plant.num_positions()
        builder = DiagramBuilder()
        subscriber = add_subscriber(
            builder,
            "command_subscriber",
            driver.command_channel,
            driver.command_type,
            lcm,
        )
        receiver = builder.AddNamedSystem(
            "command_receiver", driver.make_command_receiver()
        )
        builder.Connect(subscriber.get_output_port(), receiver.get_input_port(0))
        builder.ExportInput(receiver.get_input_port(1), "receiver_position")
        builder.ExportOutput(receiver.GetOutputPort(driver.torque_port), "torque")
        sender = builder.AddNamedSystem("status_sender", driver.make_status_sender())
        for what, port in driver.station_inputs.items():
            builder.ExportInput(sender.GetInputPort(port), what)
        publisher = add_publisher(
            builder,
            "status_publisher",
            driver.status_channel,
            driver.status_type,
            lcm,
            sender.get_output_port(),
        )
        self.interface = builder.Build()
        self._interface_context = self.interface.CreateDefaultContext()
        self._publisher = publisher
        self._publisher_context = publisher.GetMyContextFromRoot(
            self._interface_context
        )
        self.interface.GetInputPort("receiver_position").FixValue(
            self._interface_context, np.zeros(n)
        )

    @property
    def time(self) -> float:
        """The simulated time [s]."""
        return self.steps * TICK

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) now."""
        return (
            self.plant.GetPositions(self._plant_context).copy(),
            self.plant.GetVelocities(self._plant_context).copy(),
        )

    def gravity_compensation(self, q) -> np.ndarray:
        """-tau_g(q), what the robot adds to a command without gravity."""
        self.plant.SetPositions(self._gravity_context, q)
        return -self.plant.CalcGravityGeneralizedForces(self._gravity_context)

    def step(self, command=None) -> np.ndarray:
        """Applies `command` (None: no valid command) for one tick.

        Returns:
            The joint torque applied over the tick.
        """
        q, v = self.state()
        compensation = self.gravity_compensation(q)
        if command is None:
            applied = compensation + self.driver.brake_torque(v)
        elif self.scenario.hardware.command_includes_gravity:
            applied = np.asarray(command, dtype=float)
        else:
            applied = np.asarray(command, dtype=float) + compensation
        self.command = np.zeros_like(v) if command is None else np.asarray(command)
        self.applied = applied
        self._actuation.FixValue(self.simulator.get_mutable_context(), applied)
        self.steps += 1
        self.simulator.AdvanceTo(self.steps * TICK)
        return applied

    def publish_status(self, utime: int) -> None:
        """Publishes the status now, stamped `utime` [us]."""
        q, v = self.state()
        context = self._interface_context
        values = {
            "position": q,
            "velocity": v,
            "torque_commanded": self.command,
            "torque_measured": self.applied,
        }
        for what, value in values.items():
            self.interface.GetInputPort(what).FixValue(context, value)
        context.SetTime(stamp_time(utime))
        self._publisher.ForcedPublish(self._publisher_context)

    def received_torque(self) -> np.ndarray:
        """The command receiver's torque, of the newest command received."""
        self.interface.ExecuteForcedEvents(self._interface_context, publish=False)
        return self.interface.GetOutputPort("torque").Eval(self._interface_context)


def _wall_utime() -> int:
    return time.time_ns() // 1000


class _CommandInbox:
    """The commands received, as (utime, torque), decoded in Python."""

    def __init__(self, lcm: DrakeLcm, driver: RobotDriver):
        self.latest = None
        self.count = 0
        self.bad = 0
        self._driver = driver
        lcm.Subscribe(driver.command_channel, self._on_command)

    def _on_command(self, data: bytes) -> None:
        try:
            message = self._driver.command_type.decode(data)
        except Exception:
            self.bad += 1
            return
        torque = self._driver.command_torque(message)
        if torque.size != self._driver.num_joints:
            self.bad += 1
            return
        self.count += 1
        self.latest = (int(message.utime), torque)  # torque: the check only


def run(
    *,
    scenario: Scenario,
    lcm_url: str,
    duration: float,
    lockstep: bool = False,
    meshcat=None,
    q0=None,
    expire_time: float | None = None,
    start_timeout: float = 60.0,
    answer_timeout: float = 2.0,
) -> dict:
    """Runs the station until `duration` [s] of simulated time (lockstep) or
    of wall time (real time), or, in lockstep, until the controller stops
    answering for `answer_timeout` [s].

    Returns:
        The station's summary: {"lockstep", "ticks", "time", "commands"
        (received), "applied" (ticks with a valid command), "expired"
        (ticks whose newest command had expired), "without_command"
        (ticks before any command), "bad_commands", "final_q", "ended"}.
    """
    lcm = DrakeLcm(lcm_url)
    station = Station(scenario, lcm=lcm, meshcat=meshcat, q0=q0)
    driver = station.driver
    inbox = _CommandInbox(lcm, driver)
    expire_us = int(1e6 * (driver.expire_time if expire_time is None else expire_time))
    counts = {"applied": 0, "expired": 0, "without_command": 0}
    ticks = round(duration / TICK)
    ended = "duration"
    try:
        if lockstep:
            ended = _run_lockstep(
                station, lcm, inbox, ticks, counts, start_timeout, answer_timeout
            )
        else:
            _run_real_time(station, lcm, inbox, ticks, counts, expire_us)
    except KeyboardInterrupt:
        ended = "interrupted"
    q, _ = station.state()
    return {
        "lockstep": bool(lockstep),
        "ticks": int(station.steps),
        "time": float(station.time),
        "commands": int(inbox.count),
        **{key: int(value) for key, value in counts.items()},
        "bad_commands": int(inbox.bad),
        "final_q": [float(x) for x in q],
        "ended": ended,
    }


def _run_lockstep(station, lcm, inbox, ticks, counts, start_timeout, answer_timeout):
    answered = None  # the utime of the last command taken
    while station.steps < ticks:
        utime = round(station.time * 1e6)
        station.publish_status(utime)
        started = time.perf_counter()
        published = started
        timeout = start_timeout if answered is None else answer_timeout
        while inbox.latest is None or inbox.latest[0] == answered:
            lcm.HandleSubscriptions(1)
            now = time.perf_counter()
            if now - started > timeout:
                return "no_answer" if answered is not None else "no_controller"
            if now - published > REPUBLISH_PERIOD:
                station.publish_status(utime)
                published = now
        answered = inbox.latest[0]
        station.step(station.received_torque())
        counts["applied"] += 1
    return "duration"


def _run_real_time(station, lcm, inbox, ticks, counts, expire_us):
    start = time.perf_counter()
    station.publish_status(_wall_utime())
    while station.steps < ticks:
        deadline = start + (station.steps + 1) * TICK
        while True:
            lcm.HandleSubscriptions(0)
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                break
            time.sleep(min(remaining, 2e-4))
        command = None
        if inbox.latest is None:
            counts["without_command"] += 1
        elif abs(_wall_utime() - inbox.latest[0]) > expire_us:
            counts["expired"] += 1
        else:
            command = station.received_torque()
            counts["applied"] += 1
        station.step(command)
        station.publish_status(_wall_utime())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_lcm_arguments(parser)
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="how long to run [s] (simulated time in lockstep, else wall "
        "time); default simulation.duration plus 1 s",
    )
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="publish a status, wait for its command, then advance 1 ms",
    )
    parser.add_argument(
        "--expire-sec",
        type=float,
        default=None,
        help="the driver's command expiry [s] outside lockstep (default the "
        "driver's, 0.05 for the Panda)",
    )
    parser.add_argument(
        "--joints",
        default=None,
        help="q(0) as comma-separated joint positions, instead of the "
        "scenario's initial",
    )
    parser.add_argument(
        "--start-timeout",
        type=float,
        default=60.0,
        help="in lockstep, how long to wait for the first command [s] (default 60)",
    )
    parser.add_argument(
        "--no-meshcat",
        action="store_true",
        help="do not draw the robot and the obstacles in meshcat",
    )
    parser.add_argument(
        "--output",
        default=None,
        help="folder for station.json, the station's counts (optional)",
    )
    args = parser.parse_args(argv)
    # Ctrl-C stops the loop cleanly, even where this process was started with
    # SIGINT ignored (a shell's background job)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        scenario = load_scenario(args.scenario, check_navigation_function=False)
        duration = (
            scenario.simulation.duration + 1.0
            if args.duration is None
            else args.duration
        )
        if not 0 < duration < float("inf"):
            raise ScenarioError(f"--duration: must be > 0 and finite, got {duration}")
        if args.expire_sec is not None and not 0 <= args.expire_sec < float("inf"):
            raise ScenarioError(
                f"--expire-sec: must be >= 0 and finite, got {args.expire_sec}"
            )
        q0 = None
        if args.joints is not None:
            try:
                q0 = [float(x) for x in args.joints.split(",")]
            except ValueError:
                raise ScenarioError(
                    f"--joints: must be comma-separated numbers, got {args.joints!r}"
                ) from None
            n = DRIVERS[scenario.hardware.driver].num_joints
            if len(q0) != n:
                raise ScenarioError(f"--joints: needs {n} entries, got {len(q0)}")
        output = None if args.output is None else prepare_output_folder(args.output)
    except (ScenarioError, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    meshcat = None
    if not args.no_meshcat:
        from diagrams.playback import start_meshcat

        meshcat = start_meshcat(notify=print)
        print(f"meshcat: {meshcat.web_url()}", flush=True)
    summary = run(
        scenario=scenario,
        lcm_url=args.lcm_url,
        duration=duration,
        lockstep=args.lockstep,
        meshcat=meshcat,
        q0=q0,
        expire_time=args.expire_sec,
        start_timeout=args.start_timeout,
    )
    if output is not None:
        write_json_atomically(summary, Path(output) / "station.json")
    print(
        f"station: {summary['ended']} after {summary['ticks']} ticks; "
        f"{summary['applied']} applied, {summary['expired']} expired, "
        f"{summary['without_command']} without a command"
    )
    ok = ("duration", "no_answer", "interrupted")
    return 0 if summary["ended"] in ok else 1


if __name__ == "__main__":
    sys.exit(main())
