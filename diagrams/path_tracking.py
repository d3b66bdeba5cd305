"""The closed-loop diagram: arm, velocity filter, controller, hold, visualiser.

    plant state --+--> [low-pass 1/(tau s + 1) on qdot] --> controller
                  |                                             |
                  +--> [Coulomb friction] --> plant             v
                                          [zero-order hold] --> plant actuation

The filter is present when ``implementation.filter_time_constant > 0``, the
hold when ``implementation.sample_period > 0``, the friction when any
``implementation.coulomb_friction`` coefficient is non-zero, and the
MeshcatVisualizer only when a Meshcat is given.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    CollisionFilterDeclaration,
    GeometrySet,
    Meshcat,
    MeshcatVisualizer,
    Role,
    SceneGraph,
)
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    FirstOrderLowPassFilter,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    VectorLogSink,
    ZeroOrderHold,
)

from diagrams import lead_in as lead_ins
from diagrams import robot
from diagrams.scenario import Scenario
from diagrams.workspace_geometry import register_workspace_geometry
from models import load_arm
from systems.coulomb_friction import CoulombFriction
from systems.free_space_monitor import FreeSpaceMonitor
from systems.kinematics import PlantKinematics
from systems.lead_in_path import LeadInPath
from systems.navigation_function import ShapeWorld, SphereWorld
from systems.path_tracking_controller import LOGGED_OUTPUTS, logged_output_sizes
from systems.reference_path import ReferencePath, TwoLinkKinematics, minimize_over_r

CONTROLLER_LOGS = LOGGED_OUTPUTS
"""The controller outputs that the diagram logs (besides state and torque),
in the order of its port ``logged_outputs``."""


@dataclass
class PathTrackingHandles:
    """Named parts of the diagram that callers read or set.

    Attributes:
        plant, scene_graph, controller: the systems.
        path, world, kinematics: the reference path, the workspace F and the
            model's task-space kinematics x = f(q).
        two_link: the two-joint planar arm's closed form (scenarios with
            ``initial.elbow``), or None.
        loggers: VectorLogSinks by signal: "state" (plant q, v), "torque"
            (the torque applied to the plant), and CONTROLLER_LOGS.
        zero_order_hold: the torque hold, or None.
        velocity_filter: the low-pass filter, or None.
        visualizer: the MeshcatVisualizer, or None.
        free_space_monitor: the witness that ends the run when the end
            effector leaves F, or None.
        lead_in_path: with ``path.lead_in``, the controller's path: `path`
            with the current start's lead-in before it (systems.
            lead_in_path.LeadInPath), else None.
        lead_in: the current start's lead-in (diagrams.lead_in.LeadIn), or
            None (no ``path.lead_in``, or q(0) already on the path).
        lead_in_check: the lead-in planner's validity check, made once.
    """

    plant: MultibodyPlant
    scene_graph: object
    controller: object
    path: ReferencePath
    world: SphereWorld | ShapeWorld
    kinematics: PlantKinematics
    two_link: TwoLinkKinematics | None
    loggers: dict[str, VectorLogSink]
    zero_order_hold: ZeroOrderHold | None = None
    velocity_filter: FirstOrderLowPassFilter | None = None
    visualizer: MeshcatVisualizer | None = None
    free_space_monitor: FreeSpaceMonitor | None = None
    lead_in_path: LeadInPath | None = None
    lead_in: object = None
    lead_in_check: object = None


def add_velocity_filter(builder, state, time_constant: float, nq: int, nv: int):
    """(q, qdot) -> (q, qdot filtered by 1/(tau s + 1)), as in the experiment.

    Returns:
        (estimated_state port, the FirstOrderLowPassFilter); with
        time_constant = 0, (state, None).
    """
    if not time_constant > 0.0:
        return state, None
    split = builder.AddNamedSystem("state_split", Demultiplexer([nq, nv]))
    velocity_filter = builder.AddNamedSystem(
        "velocity_filter", FirstOrderLowPassFilter(time_constant, nv)
    )
    join = builder.AddNamedSystem("estimated_state", Multiplexer([nq, nv]))
    builder.Connect(state, split.get_input_port())
    builder.Connect(split.get_output_port(0), join.get_input_port(0))
    builder.Connect(split.get_output_port(1), velocity_filter.get_input_port())
    builder.Connect(velocity_filter.get_output_port(), join.get_input_port(1))
    return join.get_output_port(), velocity_filter


def add_torque_hold(builder, torque, sample_period: float, nv: int):
    """A ZeroOrderHold on the torque when sample_period > 0.

    Returns:
        (held torque port, the ZeroOrderHold); with sample_period = 0,
        (torque, None).
    """
    if not sample_period > 0.0:
        return torque, None
    zero_order_hold = builder.AddNamedSystem(
        "zero_order_hold", ZeroOrderHold(sample_period, nv)
    )
    builder.Connect(torque, zero_order_hold.get_input_port())
    return zero_order_hold.get_output_port(), zero_order_hold


def exclude_contact(scene_graph: SceneGraph) -> None:
    """Filters every pair of the model's collision geometries.

    The obstacles are not physical (visual geometry only), and a model's own
    collision geometry serves the sphere generator and the SceneGraph
    distance check (diagrams/collision_spheres.py, diagrams/scene_distance.py),
    not a contact model: the simulated arm has none, and the plant does no
    contact query at each step.
    """
    ids = scene_graph.model_inspector().GetAllGeometryIds(Role.kProximity)
    if ids:
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(GeometrySet(ids))
        )


def make_path_tracking_diagram(
    scenario: Scenario,
    *,
    meshcat: Meshcat | None = None,
    stop_on_exit: bool = False,
) -> tuple[Diagram, PathTrackingHandles]:
    """Builds the closed loop of the scenario.

    Args:
        scenario: the scenario (see diagrams/scenario.py).
        meshcat: when given, a MeshcatVisualizer draws the arm and workspace.
        stop_on_exit: add a FreeSpaceMonitor, whose witness function ends a
            simulation when the end effector leaves F (the context needs an
            accuracy, ``context.SetAccuracy``); integrator stages beyond the
            boundary then get the boundary value of (26) instead of an error
            (ControllerParameters.continue_outside_F). It is float only:
            analysis diagrams leave it out.

    Returns:
        (diagram, handles).
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    load_arm(plant, scenario.arm.urdf)
    world = scenario.world()
    register_workspace_geometry(plant, world)
    plant.Finalize()
    exclude_contact(scene_graph)

    parts = start_parts(scenario, plant, world)
    two_link, kinematics, path = parts.two_link, parts.kinematics, parts.path
    lead_in_path, lead_in_check = parts.lead_in_path, parts.lead_in_check
    controller_path = lead_in_path or path
    # The default context is the scenario's start: q(0) as the plant's
    # default positions and (g(0), r(0)) as the controller's default state,
    # so that Simulator(diagram), MonteCarloSimulation or
    # FirstOrderTaylorApproximation begin where simulate() does.
    q0, r0 = initial_configuration(scenario, parts)
    provisional = parts.controller
    plant.SetDefaultPositions(q0)
    controller = builder.AddNamedSystem(
        "controller",
        robot.make_controller(
            scenario,
            plant,
            controller_path,
            world,
            continue_outside_F=stop_on_exit,
            default_state=provisional.initial_state(q0, r0),
        ),
    )

    nq, nv = plant.num_positions(), plant.num_velocities()
    impl = scenario.implementation
    state = plant.get_state_output_port()
    estimated_state, velocity_filter = add_velocity_filter(
        builder, state, impl.filter_time_constant, nq, nv
    )
    builder.Connect(estimated_state, controller.get_input_port())
    torque, zero_order_hold = add_torque_hold(
        builder, controller.GetOutputPort("generalized_force"), impl.sample_period, nv
    )
    actuation = torque
    B = plant.MakeActuationMatrix()
    if not np.array_equal(B, np.eye(nv)):
        to_actuation = builder.AddNamedSystem(
            "generalized_force_to_actuation", MatrixGain(np.linalg.pinv(B))
        )
        builder.Connect(torque, to_actuation.get_input_port())
        actuation = to_actuation.get_output_port()
    builder.Connect(actuation, plant.get_actuation_input_port())

    if np.any(np.asarray(impl.coulomb_friction) != 0.0):
        friction = builder.AddNamedSystem(
            "coulomb_friction",
            CoulombFriction(
                nq, impl.coulomb_friction, impl.friction_smoothing_velocity
            ),
        )
        builder.Connect(state, friction.get_input_port())
        builder.Connect(
            friction.get_output_port(), plant.get_applied_generalized_force_input_port()
        )

    loggers = {
        "state": LogVectorOutput(state, builder),
        "torque": LogVectorOutput(torque, builder),
    }
    # One Python output for the five loggers, split in C++ (one call into
    # the controller's Python per step, not five): the same numbers.
    split = builder.AddNamedSystem(
        "controller_log_split",
        Demultiplexer(list(logged_output_sizes(nq, nv))),
    )
    builder.Connect(controller.GetOutputPort("logged_outputs"), split.get_input_port())
    for i, name in enumerate(CONTROLLER_LOGS):
        loggers[name] = LogVectorOutput(split.get_output_port(i), builder)
    for name, logger in loggers.items():
        logger.set_name(f"{name}_log")

    free_space_monitor = None
    if stop_on_exit:
        free_space_monitor = builder.AddNamedSystem(
            "free_space_monitor",
            FreeSpaceMonitor(
                plant,
                scenario.arm.end_effector_frame,
                world,
                robot_points=controller.robot_points,
            ),
        )
        builder.Connect(state, free_space_monitor.get_input_port())

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)

    diagram = builder.Build()
    diagram.set_name("path_tracking")
    handles = PathTrackingHandles(
        plant=plant,
        scene_graph=scene_graph,
        controller=controller,
        path=path,
        world=world,
        kinematics=kinematics,
        two_link=two_link,
        loggers=loggers,
        zero_order_hold=zero_order_hold,
        velocity_filter=velocity_filter,
        visualizer=visualizer,
        free_space_monitor=free_space_monitor,
        lead_in_path=lead_in_path,
        lead_in=parts.lead_in,
        lead_in_check=lead_in_check,
    )
    return diagram, handles


@dataclass
class _StartParts:
    """What initial_configuration reads of the handles, before they exist
    (start_parts)."""

    kinematics: object
    two_link: object
    path: object
    controller: object
    plant: object
    lead_in_path: object
    lead_in_check: object
    lead_in: object = None


def start_parts(scenario: Scenario, plant: MultibodyPlant, world) -> _StartParts:
    """The scenario's kinematics, reference path and lead-in planner on the
    finalized `plant`, with a provisional controller: r(0) and g(0) come
    from the controller's potential, so a first controller serves to compute
    them (initial_configuration)."""
    two_link = robot.two_link_kinematics(scenario, plant)
    kinematics = robot.plant_kinematics(scenario, plant)
    path = robot.reference_path(scenario, kinematics, two_link)
    # With a lead-in the controller tracks `path` after each start's lead-in.
    lead_in_path = LeadInPath(path) if scenario.path.lead_in else None
    lead_in_check = None
    if lead_in_path is not None:
        lead_in_check = lead_ins.FreeSpaceCheck(scenario, plant)
    provisional = robot.make_controller(scenario, plant, lead_in_path or path, world)
    return _StartParts(
        kinematics, two_link, path, provisional, plant, lead_in_path, lead_in_check
    )


def initial_configuration(
    scenario: Scenario, handles: PathTrackingHandles
) -> tuple[np.ndarray, float]:
    """q(0) from ``initial.end_effector`` and r(0) from ``initial.r0``.

    q(0) comes from the closed form on ``initial.elbow``'s branch, or from
    Newton's method started at ``initial.joint_guess``.

    ``r0: nearest`` picks the r in one period that minimises W = kU at q(0)
    (a 720-point scan refined by golden-section search).

    With ``path.lead_in`` it also plans the start's lead-in
    (diagrams.lead_in.make_lead_in), joining the path at ``initial.r0`` (a
    number) or by the rule of ``r0: nearest``, and sets it on the
    controller's path and in ``handles.lead_in``; r(0) is then the lead-in's
    first r, where phi(r(0)) = q(0).

    Raises:
        diagrams.lead_in.NoLeadIn: with ``path.lead_in``, no lead-in found.
    """
    q0 = robot.initial_joint_positions(scenario, handles.kinematics, handles.two_link)
    r0 = scenario.initial.r0
    if handles.lead_in_path is not None:
        return q0, _set_lead_in(scenario, handles, q0, r0)
    if r0 != "nearest":
        return q0, float(r0)
    controller = handles.controller

    def cost(r):
        return controller.potential(q0, r)[0]

    period = handles.path.period or 2.0 * np.pi
    grid = np.linspace(0.0, period, 720, endpoint=False)
    return q0, minimize_over_r(cost, grid)[0]


def _set_lead_in(scenario, handles, q0, r0) -> float:
    """Plans the lead-in from q0 and sets it on the controller's path; r(0)."""
    handles.lead_in_path.set_segment(None)
    handles.lead_in = None
    r_join = None if r0 == "nearest" else float(r0)
    lead_in = lead_ins.make_lead_in(
        scenario, handles.plant, handles.path, q0, r_join, check=handles.lead_in_check
    )
    handles.lead_in = lead_in
    if lead_in is None:  # already on the path
        return r_join if r_join is not None else lead_ins.nearest_join(handles.path, q0)
    handles.lead_in_path.set_segment(lead_in.segment)
    return lead_in.segment.r_start


def set_initial_conditions(
    diagram: Diagram,
    handles: PathTrackingHandles,
    context: Context,
    q0: np.ndarray,
    r0: float,
) -> None:
    """q(0) = q0, qdot(0) = 0, (g(0), r(0)) = (W(0), r0), the hold primed.

    The filter starts at qdot(0) = 0 and the zero-order hold at the
    controller's output at t = 0, so no zero torque is applied in the first
    sample period.
    """
    plant, controller = handles.plant, handles.controller
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, q0)
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    controller.SetInitialState(controller.GetMyMutableContextFromRoot(context), q0, r0)
    if handles.velocity_filter is not None:
        handles.velocity_filter.set_initial_output_value(
            handles.velocity_filter.GetMyMutableContextFromRoot(context),
            np.zeros(plant.num_velocities()),
        )
    if handles.zero_order_hold is not None:
        u0 = controller.GetOutputPort("generalized_force").Eval(
            controller.GetMyContextFromRoot(context)
        )
        handles.zero_order_hold.SetVectorState(
            handles.zero_order_hold.GetMyMutableContextFromRoot(context), u0
        )
