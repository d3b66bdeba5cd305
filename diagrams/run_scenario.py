"""Simulate a scenario and write its summary.json (and, on request, the
standard figures and a self-contained meshcat playback).

Example:
    python -m diagrams.run_scenario --scenario models/spatial_arm.yaml \
        --output out/spatial_arm --figures --playback
"""

import argparse
import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus
from pydrake.trajectories import PiecewisePolynomial

from diagrams import robot
from diagrams.atomic_files import (
    OutputFolderError,
    prepare_output_folder,
    write_json_atomically,
)
from diagrams.path_tracking import (
    CONTROLLER_LOGS,
    PathTrackingHandles,
    initial_configuration,
    make_path_tracking_diagram,
    set_initial_conditions,
)
from diagrams.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    validate_scenario,
)
from diagrams.trajectory import Trajectory
from systems.cbf_qp_controller import CBF_QP, CONTROLLER_LAWS, CbfQpController
from systems.kinematics import RobotPoints
from systems.navigation_function import (
    ShapeWorld,
    clearances,
    shape_clearances,
    sphere_clearances,
)


@dataclass
class Result:
    """A finished run: the summary (the summary.json contract) and the data.

    Attributes:
        reference_points: f(phi(r)) over one lap, the task-space path the
            controller tracks, shape (M, d).
        reference: f(phi(r(t))) at each logged step, shape (N, d).
        angular: which joint coordinates are angles (the rest are lengths).
        lead_in_points: f(phi(r)) along the lead-in, r(0) to r_join, shape
            (N, d), or None without one.
    """

    scenario: Scenario
    summary: dict
    trajectory: Trajectory
    q0: np.ndarray
    r0: float
    reference_points: np.ndarray | None = None
    reference: np.ndarray | None = None
    angular: np.ndarray | None = None
    lead_in_points: np.ndarray | None = None


class SimulationError(RuntimeError):
    """A run that could not go on: a non-finite signal or an integrator failure."""


class RunMonitor:
    """A Simulator monitor: fails the run at once when a state becomes NaN or
    infinite (the plant model would assert on it), and keeps the diagram's
    continuous state at the end of every step (`times`, `states`), from
    which step_interpolant rebuilds the integrator's interpolant in a step.

    Leaving F is not checked here: the diagram's FreeSpaceMonitor finds it
    with a witness function (systems/free_space_monitor.py).
    """

    def __init__(self, diagram, handles: PathTrackingHandles):
        self._diagram = diagram
        self._plant = handles.plant
        self._states = {"plant": handles.plant, "controller": handles.controller}
        if handles.velocity_filter is not None:
            self._states["velocity_filter"] = handles.velocity_filter
        self._hold_context = None
        if handles.zero_order_hold is not None:
            self._states["zero_order_hold"] = handles.zero_order_hold
            self._hold_context = handles.zero_order_hold.GetMyContextFromRoot
        self.times: list[float] = []
        self.states: list[np.ndarray] = []

    def clear(self) -> None:
        """Forgets the steps kept so far (a new run starts)."""
        self.times.clear()
        self.states.clear()

    def non_finite_signal(self, root_context) -> str | None:
        """Names the first state entry that is NaN or infinite, or None."""
        for name, system in self._states.items():
            context = system.GetMyContextFromRoot(root_context)
            if name == "plant":
                q = self._plant.GetPositions(context)
                v = self._plant.GetVelocities(context)
                entries = [("positions q", q), ("velocities v", v)]
            elif name == "controller":
                g, r = context.get_continuous_state_vector().CopyToVector()
                entries = [("state g", [g]), ("state r", [r])]
            elif name == "zero_order_hold":
                entries = [("held torque", context.get_discrete_state_vector().value())]
            else:
                entries = [
                    (
                        "filtered velocity",
                        context.get_continuous_state_vector().CopyToVector(),
                    )
                ]
            for label, values in entries:
                values = np.asarray(values, dtype=float)
                if not np.all(np.isfinite(values)):
                    return f"{name} {label} = {values.tolist()}"
        return None

    def __call__(self, root_context):
        # One check of the whole state; the names only when it fails.
        state = root_context.get_continuous_state_vector().CopyToVector()
        self.times.append(root_context.get_time())
        self.states.append(state)
        total = state.sum()
        if self._hold_context is not None:
            total += self._hold_context(root_context).get_discrete_state_vector()[0]
        if math.isfinite(total):
            return EventStatus.DidNothing()
        bad = self.non_finite_signal(root_context)
        t = root_context.get_time()
        return EventStatus.Failed(
            self._diagram, f"a state became non-finite at t = {t:.6g} s: {bad}"
        )


class ScenarioSimulation:
    """A scenario's diagram and Simulator, built once and run many times.

    Drake leaks memory when diagrams are built in a loop; a worker that runs
    many initial conditions builds one ScenarioSimulation and calls run().
    """

    def __init__(self, scenario: Scenario):
        self.scenario = scenario.copy()
        self.diagram, self.handles = make_path_tracking_diagram(
            self.scenario, stop_on_exit=True
        )
        self.simulator = Simulator(self.diagram)
        ApplySimulatorConfig(self.scenario.simulation.simulator_config, self.simulator)
        self.monitor = RunMonitor(self.diagram, self.handles)
        self.simulator.set_monitor(self.monitor)
        self._default_context = self.diagram.CreateDefaultContext()
        self._scene_distance = None  # diagrams.scene_distance, made when needed
        self._self_distance = None

    def prepare(
        self, *, end_effector=None, r0=None, joints=None
    ) -> tuple[np.ndarray, float]:
        """Resets the context to t = 0 with the given (or the scenario's) start:
        the end effector's x(0), or q(0) itself (`joints`).

        Returns:
            (q0, r0).
        """
        initial = self.scenario.copy()
        if end_effector is not None and joints is not None:
            raise ValueError("give at most one of end_effector and joints")
        if end_effector is not None:
            initial.initial.end_effector = [float(x) for x in end_effector]
            initial.initial.joints = None
        if joints is not None:
            initial.initial.joints = [float(x) for x in joints]
            initial.initial.end_effector = None
        if r0 is not None:
            initial.initial.r0 = r0
        # A fresh integrator too: its step-size history would otherwise carry
        # over and make a run depend (at 1e-13) on the one before it.
        ApplySimulatorConfig(self.scenario.simulation.simulator_config, self.simulator)
        context = self.simulator.get_mutable_context()
        context.SetTimeStateAndParametersFrom(self._default_context)
        # The witness isolates the exit from F to 0.01 accuracy in time.
        context.SetAccuracy(self.scenario.simulation.simulator_config.accuracy)
        for logger in self.handles.loggers.values():
            logger.FindMutableLog(context).Clear()
        self.handles.free_space_monitor.reset()
        self.monitor.clear()  # with the loggers: they hold the same steps
        q0, r0 = initial_configuration(initial, self.handles)
        set_initial_conditions(self.diagram, self.handles, context, q0, r0)
        return q0, r0

    def advance(self, duration: float) -> float:
        """Initializes and advances the prepared context; returns the wall time.

        Raises:
            SimulationError: a state became NaN or infinite, or the integrator
                or the controller failed; the message gives the time and state.
        """
        context = self.simulator.get_mutable_context()
        start = time.perf_counter()
        try:
            self.simulator.Initialize()
            self.simulator.AdvanceTo(duration)
        except Exception as error:
            bad = self.monitor.non_finite_signal(context)
            reason = str(error).strip().splitlines()[0] if str(error) else repr(error)
            if bad is not None:
                reason = f"a state is non-finite: {bad} ({reason})"
            state = context.get_continuous_state_vector().CopyToVector()
            raise SimulationError(
                f"the simulation stopped at t = {context.get_time():.6g} s: {reason}; "
                f"continuous state {np.array2string(state, precision=6)}"
            ) from None
        return time.perf_counter() - start

    def run(self, *, end_effector=None, r0=None, duration=None, joints=None) -> Result:
        """Simulates from the given (or the scenario's) start and summarises.

        Returns:
            The Result; ``result.summary`` has the summary.json keys.
        """
        q0, r0 = self.prepare(end_effector=end_effector, r0=r0, joints=joints)
        duration = self.scenario.simulation.duration if duration is None else duration
        wall_time = self.advance(duration)
        # Taken before the dense-output fill-in below evaluates the force again.
        qp = self.qp_statistics()
        frame = self.scenario.arm.end_effector_frame
        rows = _logged_rows(self.handles, self.simulator.get_context())
        trajectory = _trajectory(self.handles, rows, frame)
        steps = _intervals_near_extremes(trajectory)
        if steps:
            extra = _dense_rows(self.handles, self.diagram, rows, self.monitor, steps)
            trajectory = _merge(trajectory, _trajectory(self.handles, extra, frame))
        saturation = first_saturation(self.handles.plant, trajectory)
        collision = self.handles.free_space_monitor.exit
        if collision is not None:
            impl = self.scenario.implementation
            collision = dict(collision)
            infeasible = qp is not None and qp["first_infeasible_time"] is not None
            collision["cause"] = exit_cause(
                law=self.scenario.controller.law,
                saturated=saturation is not None and saturation < collision["time"],
                sample_period=impl.sample_period,
                filter_time_constant=impl.filter_time_constant,
                qp_infeasible=infeasible
                and qp["first_infeasible_time"] <= collision["time"],
            )
        lead_in = self.handles.lead_in
        reached = reached_path_after(
            trajectory,
            collided=collision is not None,
            r_join=None if lead_in is None else lead_in.segment.r_join,
        )
        stall = None
        if collision is None and reached is None:
            stall = self.stall(trajectory)
        summary = summarize(
            trajectory,
            law=self.scenario.controller.law,
            lead_in=None if lead_in is None else lead_in.summary(),
            reached_path_after=reached,
            min_self_distance_links=self.self_distance(trajectory.q),
            stall=stall,
            collision=collision,
            wall_time_s=wall_time,
            actuator_saturated=saturation is not None,
            qp=qp,
            min_clearance_spheres=spheres_summary(
                self.scenario, self.handles.plant, trajectory.q
            ),
            min_signed_distance_links=self.link_distance(trajectory.q),
            lam=self.scenario.controller.lambda_,
            min_joint_limit_margin=joint_limit_summary(
                self.handles.plant, trajectory.q
            ),
            chain_model=self.handles.controller.uses_chain_model,
        )
        kinematics = self.handles.kinematics
        return Result(
            scenario=self.scenario,
            summary=summary,
            trajectory=trajectory,
            q0=q0,
            r0=r0,
            reference_points=self.reference_points,
            reference=np.array([kinematics.forward(phi) for phi in trajectory.phi]),
            angular=kinematics.angular,
            lead_in_points=self._lead_in_points(),
        )

    def _lead_in_points(self) -> np.ndarray | None:
        """f(phi(r)) at 401 points of the current start's lead-in, or None."""
        lead_in = self.handles.lead_in
        if lead_in is None:
            return None
        segment = lead_in.segment
        r = np.linspace(segment.r_start, segment.r_join, 401)
        forward = self.handles.kinematics.forward
        return np.array([forward(segment.evaluate(float(x)).phi) for x in r])

    def link_distance(self, q: np.ndarray) -> float | None:
        """summary.json ``min_signed_distance_links``: the least signed
        distance between the model's own collision geometry and the obstacles
        SceneGraph supports, over the logged positions q (diagrams.
        scene_distance), or None (no collision geometry, no such obstacle)."""
        if self._scene_distance is None:
            from diagrams.scene_distance import SceneDistance

            self._scene_distance = SceneDistance(
                self.scenario.arm.urdf,
                [_obstacle_dict(o) for o in self.scenario.workspace.obstacles],
                len(self.scenario.workspace.boundary.center),
            )
        if self._scene_distance.num_pairs == 0:
            return None
        return float(self._scene_distance.min_signed_distance(q)["distance"])

    def self_distance(self, q: np.ndarray) -> float | None:
        """summary.json ``min_self_distance_links``: SceneGraph's least signed
        distance between two of the model's links over the logged positions
        q, for the pairs the plant does not filter, or None (no such pair)."""
        if self._self_distance is None:
            from diagrams.scene_distance import SelfDistance

            self._self_distance = SelfDistance(self.scenario.arm.urdf)
        found = self._self_distance.min_distance(q)
        return None if found is None else found["distance"]

    def stall(self, trajectory: Trajectory) -> dict | None:
        """summary.json ``stall`` of a run that stayed in F and did not reach
        its path: where it stopped if it ended at rest (stall_report)."""
        controller = self.handles.controller
        gradient = None
        if hasattr(controller, "potential"):  # cbf_qp has none of its own
            q, r = trajectory.q[-1], float(trajectory.r[-1])
            dW_dqbar = controller.potential(q, r)[1]
            gradient = float(np.linalg.norm(np.asarray(dW_dqbar, dtype=float)))
        return stall_report(
            trajectory,
            navigation_value=float(trajectory.W[-1]),
            gradient_norm=gradient,
            k=self.scenario.controller.k,
            gamma4=self.scenario.controller.gamma4,
            law=self.scenario.controller.law,
        )

    def qp_statistics(self) -> dict | None:
        """The cbf_qp law's QP statistics since the run started (summary.json
        ``qp``), or None for the other laws."""
        controller = self.handles.controller
        if not isinstance(controller, CbfQpController):
            return None
        return controller.qp_statistics.summary()

    @cached_property
    def reference_points(self) -> np.ndarray:
        """f(phi(r)) over one lap of the path, shape (721, d)."""
        return robot.reference_task_points(self.handles.path, self.handles.kinematics)[
            1
        ]


def simulate(
    *,
    scenario: Scenario,
    controller: str | None = None,
    duration: float | None = None,
) -> Result:
    """Runs the scenario's closed loop and summarises it.

    Args:
        scenario: the scenario.
        controller: overrides ``controller.law`` (proposed, naive, quadratic,
            cbf_qp).
        duration: overrides ``simulation.duration`` [s].

    Returns:
        The Result; ``result.summary`` has the summary.json keys.

    Raises:
        SimulationError: a state became NaN or infinite, or the integrator
            failed.
    """
    scenario = scenario.copy()
    if controller is not None:
        scenario.controller.law = controller
    if duration is not None:
        scenario.simulation.duration = duration
    return ScenarioSimulation(scenario).run()


REFINE_SPACING = 1e-3
"""[s] Around each extreme of the summary, steps longer than this are filled
in from the integrator's dense output at points at most this far apart."""


def _logged_rows(handles: PathTrackingHandles, context) -> dict:
    """The loggers' columns: t, plant state, torque and controller outputs."""
    logs = {name: logger.FindLog(context) for name, logger in handles.loggers.items()}
    rows = {"t": logs["state"].sample_times()}
    for name, log in logs.items():
        rows[name] = log.data().T
    return rows


def _intervals_near_extremes(trajectory: Trajectory) -> list[int]:
    """Steps i (from t_i to t_i+1) longer than REFINE_SPACING next to an extreme.

    The extremes of the summary: the least clearance to each circle, the
    largest kU and g, the largest |torque| of each joint. A smooth signal's
    extreme between samples lies in a step next to its largest sample.
    """
    tr = trajectory
    indices = [int(i) for i in np.argmin(tr.clearance, axis=0)]
    indices += [int(np.argmax(tr.W)), int(np.argmax(tr.g))]
    indices += [int(i) for i in np.argmax(np.abs(tr.torque), axis=0)]
    long_steps = np.diff(tr.t) > REFINE_SPACING
    steps = {j for i in indices for j in (i - 1, i) if 0 <= j < long_steps.size}
    return sorted(j for j in steps if long_steps[j])


def step_interpolant(
    diagram,
    handles: PathTrackingHandles,
    monitor: RunMonitor,
    a: float,
    b: float,
    held_torque=None,
):
    """The diagram's continuous state inside the integrator step (a, b).

    The cubic Hermite interpolant of the state and its time derivative at
    both ends: what Drake's dense output builds for a step
    (IntegratorBase::DenseStep), rebuilt afterwards from the states the
    monitor kept. Where the Simulator's step took several integrator
    substeps (while a witness was isolated), it is one cubic over the
    whole step, where Drake's would have one per substep. Drake's own
    dense output is not used: while the Simulator localises a witness, a
    retried step that needs more than one substep makes it abort the
    process (ConcatenateInTime in drake 1.51).

    Args:
        a, b: consecutive step ends, as logged.
        held_torque: behind a zero-order hold, the value held in the step.

    Returns:
        A PiecewisePolynomial of the continuous state on [a, b].
    """
    times = np.asarray(monitor.times)
    ends = []
    for at in (a, b):
        i = int(np.searchsorted(times, at, side="right")) - 1
        if i < 0 or times[i] != at:
            raise ValueError(f"t = {at!r} s is not the end of a step of this run")
        ends.append(monitor.states[i])
    context = diagram.CreateDefaultContext()
    if held_torque is not None:
        hold = handles.zero_order_hold
        hold.SetVectorState(hold.GetMyMutableContextFromRoot(context), held_torque)
    derivatives = []
    for at, state in zip((a, b), ends, strict=True):
        context.SetTime(at)
        context.SetContinuousState(state)
        derivatives.append(diagram.EvalTimeDerivatives(context).CopyToVector())
    return PiecewisePolynomial.CubicHermite(
        [a, b], np.column_stack(ends), np.column_stack(derivatives)
    )


def _dense_rows(
    handles: PathTrackingHandles,
    diagram,
    rows: dict,
    monitor: RunMonitor,
    steps: list[int],
) -> dict:
    """Log rows inside the given steps, from the step's interpolant.

    step_interpolant interpolates the diagram's continuous state within
    each step (the integrator's Hermite interpolant). Behind a zero-order
    hold the torque inside step j is the held value logged at the step's
    end: the Simulator logs at the end of a step, before the hold's update
    due then, so the sample at t_(j+1) is the value applied on (t_j,
    t_(j+1)] (diagrams/compare.py's energy relies on the same fact, and
    tests/test_compare.py checks it on a held ramp); steps never cross a
    hold update, which is an event.
    """
    t = rows["t"]
    extra = {name: [] for name in rows}
    context = diagram.CreateDefaultContext()
    controller, plant = handles.controller, handles.plant
    plant_context = plant.GetMyContextFromRoot(context)
    controller_context = controller.GetMyContextFromRoot(context)
    hold = handles.zero_order_hold
    for j in steps:
        a, b = t[j], t[j + 1]
        pieces = math.ceil((b - a) / REFINE_SPACING - 1e-9)
        if pieces < 2:
            continue
        held = rows["torque"][j + 1] if hold is not None else None
        interpolant = step_interpolant(diagram, handles, monitor, a, b, held)
        if hold is not None:
            hold.SetVectorState(hold.GetMyMutableContextFromRoot(context), held)
        for at in a + (b - a) * np.arange(1, pieces) / pieces:
            context.SetTime(at)
            context.SetContinuousState(interpolant.value(at)[:, 0])
            if hold is not None:
                torque = held
            else:
                torque = controller.GetOutputPort("generalized_force").Eval(
                    controller_context
                )
            extra["t"].append(at)
            extra["state"].append(plant.GetPositionsAndVelocities(plant_context))
            extra["torque"].append(torque)
            for name in CONTROLLER_LOGS:
                extra[name].append(
                    controller.GetOutputPort(name).Eval(controller_context)
                )
    if not extra["t"]:
        return {name: np.empty((0,) + np.shape(v)[1:]) for name, v in rows.items()}
    return {name: np.array(values) for name, values in extra.items()}


def _merge(first: Trajectory, second: Trajectory) -> Trajectory:
    """Both trajectories' rows, in time order."""
    order = np.argsort(np.concatenate([first.t, second.t]), kind="stable")
    return Trajectory(
        **{
            f.name: np.concatenate([getattr(first, f.name), getattr(second, f.name)])[
                order
            ]
            for f in dataclasses.fields(Trajectory)
        }
    )


def _trajectory(
    handles: PathTrackingHandles, rows: dict, frame_name: str
) -> Trajectory:
    plant = handles.plant
    nq = plant.num_positions()
    t = rows["t"]
    x = rows["state"]
    q, v = x[:, :nq], x[:, nq:]
    plant_context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(frame_name)
    world_frame = plant.world_frame()
    d = handles.world.boundary_center.size
    p_WE = np.empty((t.size, d))
    speed = np.empty(t.size)
    for i in range(t.size):
        plant.SetPositions(plant_context, q[i])
        p_WE[i] = plant.CalcPointsPositions(
            plant_context, frame, np.zeros(3), world_frame
        )[:d, 0]
        J = plant.CalcJacobianTranslationalVelocity(
            plant_context,
            JacobianWrtVariable.kV,
            frame,
            np.zeros(3),
            world_frame,
            world_frame,
        )
        speed[i] = np.linalg.norm(J[:d] @ v[i])
    path_parameter = rows["path_parameter"]
    reference = rows["reference_state"]
    r = path_parameter[:, 0]
    return Trajectory(
        t=t,
        q=q,
        v=v,
        p_WE=p_WE,
        speed=speed,
        torque=rows["torque"],
        W=rows["navigation_value"][:, 0],
        g=rows["g"][:, 0],
        r=r,
        rdot=path_parameter[:, 1],
        v_path=rows["path_speed"][:, 0],
        phi=reference[:, :nq],
        phi_dot=reference[:, nq:],
        clearance=world_clearances(p_WE, handles.world),
    )


def world_clearances(p_WE: np.ndarray, world) -> np.ndarray:
    """The end effector's Euclidean clearance to the wall and each obstacle,
    shape (m, l), for a SphereWorld or a ShapeWorld."""
    if isinstance(world, ShapeWorld):
        return shape_clearances(p_WE, world)
    return clearances(p_WE, world)


def robot_point_positions(scenario: Scenario, plant, q: np.ndarray) -> np.ndarray:
    """The end effector and every collision sphere at each row of q, shape
    (m, 1 + spheres, d) (RobotPoints)."""
    world = scenario.measured_world()
    spheres = world.spheres if world is not None else ()
    d = len(scenario.workspace.boundary.center)
    robot_points = RobotPoints(plant, scenario.arm.end_effector_frame, spheres, d)
    context = plant.CreateDefaultContext()
    points = np.empty((q.shape[0], robot_points.count, d))
    for i in range(q.shape[0]):
        plant.SetPositions(context, q[i])
        points[i] = robot_points.positions(context)
    return points


def spheres_summary(scenario: Scenario, plant, q: np.ndarray) -> list[dict]:
    """summary.json ``min_clearance_spheres``: per collision sphere, in the
    order of ``arm.collision_spheres``, {frame, radius, boundary, obstacles}
    (least clearances over the logged positions q, shape (m, nq); boundary
    None where the wall does not apply), whether the spheres are guarded or
    only measured. Empty without collision spheres."""
    world = scenario.measured_world()
    if world is None:
        return []
    points = robot_point_positions(scenario, plant, q)
    return [
        {
            "frame": sphere.frame,
            "radius": float(sphere.radius),
            "boundary": entry["boundary"],
            "obstacles": entry["obstacles"],
        }
        for sphere, entry in zip(
            world.spheres, sphere_clearances(points, world), strict=True
        )
    ]


EXIT_CAUSES = {
    "law": "the law has no avoidance guarantee (naive and quadratic)",
    "qp_infeasible": "the cbf_qp law's QP was infeasible before the exit "
    "(controller.cbf.torque_limit): the least-violation force does not keep "
    "the barrier conditions",
    "actuator_saturation": "the plant clipped the commanded torque to the "
    "model's effort limits, so the loop was not the law (19) any more",
    "sampling": "the zero-order hold: the proposed law's guarantee is for the "
    "continuous-time loop, and implementation.sample_period is too long for "
    "these gains near an obstacle",
    "velocity_filter": "the velocity filter: the guarantee assumes the true "
    "qdot, and implementation.filter_time_constant delays it",
    "integration": "the integrator's error (the continuous-time loop cannot "
    "leave F); tighten simulation.simulator_config.accuracy",
}
"""Why a run left F (summary.json ``collision.cause``), and what it means."""


def exit_cause(
    *,
    law: str,
    saturated: bool,
    sample_period: float,
    filter_time_constant: float,
    qp_infeasible: bool = False,
) -> str:
    """The cause of an exit from F, one of EXIT_CAUSES.

    Theorem 1 guarantees that the proposed law's continuous-time loop never
    leaves F, so an exit of the proposed law is never the law's: it is the
    first of torque saturation before the exit, the zero-order hold, the
    velocity filter, or else the integration. (Measured on the paper's
    scenario: k = 1e12 exits because the URDF's 1000 N m effort limit clips
    u, at every sample period and accuracy tried; kappa = 200 exits with the
    1 ms hold only, not at 0.1 ms, nor without the hold at any accuracy.)
    The cbf_qp law's continuous-time loop cannot leave F either while its QP
    is feasible (the exponential CBF keeps every h_i > 0): its exit is
    ``qp_infeasible`` when a QP before the exit was infeasible, else the
    first of the same causes.
    """
    if law == CBF_QP and qp_infeasible:
        return "qp_infeasible"
    if law not in ("proposed", CBF_QP):
        return "law"
    if saturated:
        return "actuator_saturation"
    if sample_period > 0.0:
        return "sampling"
    if filter_time_constant > 0.0:
        return "velocity_filter"
    return "integration"


def first_saturation(plant, trajectory: Trajectory) -> float | None:
    """The first logged time at which a commanded actuator effort exceeds the
    model's effort limit (MultibodyPlant then clips it), or None."""
    upper, lower = plant.GetEffortUpperLimits(), plant.GetEffortLowerLimits()
    if np.all(np.isinf(upper)) and np.all(np.isinf(lower)):
        return None
    B = plant.MakeActuationMatrix()
    effort = trajectory.torque @ np.linalg.pinv(B).T
    over = np.nonzero(np.any((effort > upper) | (effort < lower), axis=1))[0]
    return float(trajectory.t[over[0]]) if over.size else None


REACHED_ERROR = 1e-3
"""[rad, or m] ``reached_path_after``: ||q - phi(r)|| at most this for good
(monte_carlo.CONVERGED_ERROR, the same threshold)."""


def converged_after(t, error, threshold: float) -> float | None:
    """The first time after which `error` stays below `threshold` until the
    end (the last sample), or None when the last sample is not below it."""
    above = np.nonzero(np.asarray(error) >= threshold)[0]
    if above.size == 0:
        return 0.0
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1])


def reached_path_after(
    trajectory: Trajectory, *, collided: bool, r_join: float | None
) -> float | None:
    """summary.json ``reached_path_after``: the first time after which r is
    past the lead-in (r >= r_join) and ||q - phi(r)|| stays below
    REACHED_ERROR for the rest of the run; None when that never holds or the
    run left F. Without a lead-in (r_join None) it is monte_carlo's time to
    converge."""
    if collided:
        return None
    error = trajectory.tracking_error
    if r_join is not None:  # on the lead-in counts as not yet there
        error = np.where(trajectory.r < r_join, np.inf, error)
    return converged_after(trajectory.t, error, REACHED_ERROR)


STALL_SPEED = 1e-2
"""[rad/s, or m/s] A run that has not reached its path ends at rest when
||qdot|| stays below this over its last STALL_WINDOW."""

STALL_WINDOW = 1.0
"""[s] See STALL_SPEED."""

PLATEAU_GAP = 0.01
"""``stall`` case ``plateau``: k - kU at the end at most this fraction of k
(U within 1 % of 1, where U is flat: its gradient and the force vanish, and
beta(kU) = 0 holds r still)."""

MINIMUM_GRADIENT = 1e-2
"""``stall`` case ``spurious_minimum``: ||d(kU)/dq|| at the end at most this,
with kU below the plateau: the robot rests at a critical point of kU other
than the target."""


def stall_report(
    trajectory: Trajectory,
    *,
    navigation_value: float,
    gradient_norm: float | None,
    k: float,
    gamma4: float,
    law: str,
) -> dict | None:
    """Where a run that ends at rest away from its path stopped, or None.

    Returns:
        None when the run is still moving over its last STALL_WINDOW; else
        {"time": the end [s], "q": q there, "tracking_error", "navigation_value"
        (kU there), "gradient_norm" (||d(kU)/dq||, None under cbf_qp),
        "case"}: "plateau" (k - kU <= PLATEAU_GAP k: U flat near 1, the force
        small, r frozen by (34)), "spurious_minimum" (below the plateau, the
        gradient at most MINIMUM_GRADIENT: a critical point of kU other than
        the target; r moves there only while kU < gamma4), else "other". The
        cases are those of the proposed law's potential; under another law
        they describe kU as the controller computes it.
    """
    tr = trajectory
    last = tr.t >= tr.t[-1] - STALL_WINDOW
    if tr.t[-1] - tr.t[0] < STALL_WINDOW:
        return None
    if np.max(np.linalg.norm(tr.v[last], axis=1)) > STALL_SPEED:
        return None
    if k - navigation_value <= PLATEAU_GAP * k and law != "quadratic":
        case = "plateau"
    elif gradient_norm is not None and gradient_norm <= MINIMUM_GRADIENT:
        case = "spurious_minimum"
    else:
        case = "other"
    return {
        "time": float(tr.t[-1]),
        "q": [float(x) for x in tr.q[-1]],
        "tracking_error": float(tr.tracking_error[-1]),
        "navigation_value": float(navigation_value),
        "gradient_norm": gradient_norm,
        "case": case,
    }


def summarize(
    trajectory: Trajectory,
    *,
    law: str,
    collision: dict | None,
    wall_time_s: float,
    actuator_saturated: bool = False,
    qp: dict | None = None,
    min_clearance_spheres: list | None = None,
    min_signed_distance_links: float | None = None,
    lam: float | None = None,
    min_joint_limit_margin: list | None = None,
    lead_in: dict | None = None,
    reached_path_after: float | None = None,
    min_self_distance_links: float | None = None,
    stall: dict | None = None,
    chain_model: bool | None = None,
) -> dict:
    """The summary.json contract, from a run's logged data.

    Extremes are over every logged integrator step. speed_last_5s's mean is
    the time average (trapezoidal rule) over the last 5 s of simulated time.
    ``qp`` is the cbf_qp law's QP statistics (QpStatistics.summary()), None
    for the other laws. ``chain_model``: whether the controller took its
    terms from the compiled chain model (implementation.chain_model).
    """
    tr = trajectory
    t_end = float(tr.t[-1])
    last = tr.t >= t_end - 5.0
    t_last, speed_last = tr.t[last], tr.speed[last]
    if t_last.size >= 2 and t_last[-1] > t_last[0]:
        mean_speed = float(np.trapezoid(speed_last, t_last) / (t_last[-1] - t_last[0]))
    else:
        mean_speed = float(speed_last.mean())
    v_end = tr.v_path[-1]
    return {
        "controller": law,
        "duration": t_end,
        "collided": collision is not None,
        "collision": collision,
        "min_clearance": {
            "boundary": float(tr.clearance[:, 0].min()),
            "obstacles": [float(c) for c in tr.clearance[:, 1:].min(axis=0)],
        },
        "max_navigation_value": float(tr.W.max()),
        "max_g": float(tr.g.max()),
        "final_tracking_error": float(tr.tracking_error[-1]),
        "speed_last_5s": {
            "mean": mean_speed,
            "min": float(speed_last.min()),
            "max": float(speed_last.max()),
        },
        "max_abs_torque": [float(x) for x in np.abs(tr.torque).max(axis=0)],
        "path_rate_ratio_final": float(tr.rdot[-1] / v_end) if v_end != 0 else None,
        "wall_time_s": float(wall_time_s),
        "actuator_saturated": bool(actuator_saturated),
        "qp": qp,
        "min_clearance_spheres": list(min_clearance_spheres or []),
        "min_signed_distance_links": min_signed_distance_links,
        "lambda": None if lam is None else float(lam),
        "min_joint_limit_margin": list(min_joint_limit_margin or []),
        "lead_in": lead_in,
        "reached_path_after": reached_path_after,
        "min_self_distance_links": min_self_distance_links,
        "stall": stall,
        "chain_model": chain_model,
    }


def joint_limit_summary(plant, q: np.ndarray) -> list:
    """summary.json ``min_joint_limit_margin``: per position of q, the least
    min(q_i - lower_i, upper_i - q_i) over the logged positions q (shape
    (m, nq)) [rad or m], None for a coordinate without both limits."""
    from systems.kinematics import model_joint_limits

    result = [None] * plant.num_positions()
    q = np.asarray(q, dtype=float).reshape(-1, plant.num_positions())
    for limit in model_joint_limits(plant):
        column = q[:, limit.index]
        margin = np.minimum(column - limit.lower, limit.upper - column)
        result[limit.index] = float(margin.min())
    return result


def _obstacle_dict(obstacle) -> dict:
    """A workspace obstacle as diagrams.scene_distance takes it."""
    if obstacle.is_sphere:
        return {"center": list(obstacle.center), "radius": obstacle.radius}
    return {
        "center": list(obstacle.center),
        "semi_axes": list(obstacle.semi_axes),
        "exponent": 2 if obstacle.exponent is None else int(obstacle.exponent),
        "rotation": obstacle.rotation,
    }


def write_figures(result: Result, output_dir: Path) -> list[Path]:
    """The standard figures of a run (diagrams.figures.STANDARD_FIGURES) as PNGs."""
    from diagrams.figures import standard_figures, write_standard_figures

    scenario = result.scenario
    measured = scenario.measured_world()
    sphere_points, spheres = None, None
    if measured is not None:
        # the spheres' centres at every logged sample, drawn at a few instants
        spheres = measured.spheres
        sphere_points = robot_point_positions(
            scenario, robot.load_plant(scenario.arm.urdf), result.trajectory.q
        )[:, 1:]
    figures = standard_figures(
        world=scenario.world() if measured is None else measured,
        sphere_points=sphere_points,
        spheres=spheres,
        trajectory=result.trajectory,
        summary=result.summary,
        reference_points=result.reference_points,
        v_d=scenario.path.speed,
        speed_law=scenario.path.speed_law,
        k=scenario.controller.k,
        gamma4=scenario.controller.gamma4,
        angular=result.angular,
    )
    lead_in = result.summary.get("lead_in")
    if lead_in is not None:
        from diagrams.figures import figure_lead_in

        figures["lead_in"] = figure_lead_in(
            trajectory=result.trajectory,
            lead_in=lead_in,
            lead_in_points=result.lead_in_points,
            reference_points=result.reference_points,
        )
    return write_standard_figures(figures, output_dir)


def write_run_playback(result: Result, filename: Path, *, meshcat=None) -> Path:
    """The run as a self-contained meshcat recording (diagrams.playback)."""
    from pydrake.geometry import Rgba

    from diagrams.playback import ArmStyle, PlaybackRun, write_playback

    law = result.summary["controller"]
    collision = result.summary["collision"]
    tr = result.trajectory
    run = PlaybackRun(
        name=law,
        t=tr.t,
        q=tr.q,
        p_WE=tr.p_WE,
        exit_point=None if collision is None else np.array(collision["position"]),
        reference=result.reference,
    )
    return write_playback(
        result.scenario,
        [run],
        [ArmStyle(law, Rgba(0.1, 0.35, 0.8, 1.0))],
        filename,
        reference_points=result.reference_points,
        meshcat=meshcat,
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", required=True, help="scenario YAML file")
    parser.add_argument(
        "--controller",
        choices=CONTROLLER_LAWS,
        default=None,
        help="override the scenario's controller.law",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="override simulation.duration [s]",
    )
    parser.add_argument(
        "--end-effector-only",
        action="store_true",
        help="guard only the end effector (arm.guard_collision_spheres: false): "
        "the collision spheres are measured (min_clearance_spheres), not avoided",
    )
    parser.add_argument(
        "--lead-in",
        action="store_true",
        help="set path.lead_in: the path starts where the robot stands and joins "
        "the scenario's path C^2 (diagrams/lead_in.py)",
    )
    parser.add_argument("--output", required=True, help="folder for summary.json")
    parser.add_argument(
        "--figures",
        action="store_true",
        help="also write the standard figures (workspace, tracking_error, speed, "
        "internals, torques) as PNGs to the output folder",
    )
    parser.add_argument(
        "--playback",
        action="store_true",
        help="also write playback.html, the self-contained meshcat recording",
    )
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        if args.end_effector_only:
            if not scenario.arm.collision_spheres:
                raise ScenarioError(
                    "--end-effector-only: the scenario has no arm.collision_spheres"
                )
            scenario.arm.guard_collision_spheres = False
        if args.lead_in:
            scenario.path.lead_in = True
        if args.end_effector_only or args.lead_in:
            validate_scenario(scenario, check_navigation_function=False)
        if args.duration is not None and not args.duration > 0:
            raise ScenarioError(f"--duration: must be > 0, got {args.duration}")
        output_dir = prepare_output_folder(args.output)
    except (ScenarioError, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        result = simulate(
            scenario=scenario, controller=args.controller, duration=args.duration
        )
    except SimulationError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    collision = result.summary["collision"]
    if collision is not None and collision["obstacle"] == "joint_limit":
        print(
            f"note: joint {collision['joint']!r} reached its {collision['limit']} "
            f"limit at t = {collision['time']:.6g} s; cause: {collision['cause']} "
            f"({EXIT_CAUSES[collision['cause']]})",
            file=sys.stderr,
        )
    elif collision is not None:
        obstacle = collision["obstacle"]
        into = (
            "the wall" if obstacle == "boundary" else f"workspace.obstacles[{obstacle}]"
        )
        sphere = collision.get("sphere", "end_effector")
        what = (
            "the end effector"
            if sphere == "end_effector"
            else f"arm.collision_spheres[{sphere}]"
        )
        print(
            f"note: {what} left F at t = {collision['time']:.6g} s into "
            f"{into}; cause: {collision['cause']} ({EXIT_CAUSES[collision['cause']]})",
            file=sys.stderr,
        )
    written = [output_dir / "summary.json"]
    write_json_atomically(result.summary, written[0])
    if args.figures:
        written += write_figures(result, output_dir)
    if args.playback:
        written.append(write_run_playback(result, output_dir / "playback.html"))
    print("wrote " + ", ".join(str(path) for path in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
