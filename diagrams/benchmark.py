"""Benchmark the controller against Drake's C++ InverseDynamicsController.

Every figure is the median of --repeats runs, all measured in one process
run, so that the ratios compare runs made under the same machine load:

1. the paper scenario as in the experiment (5 ms velocity filter, 1 ms
   zero-order hold, 20 s): wall time and real-time factor;
2. the same diagram with the controller replaced by Drake's C++
   InverseDynamicsController tracking q(t) = phi(r(t)) recorded in run 1,
   with the same filter, hold and plant: wall time and the ratio ours / C++;
3. the same two in the continuous analysis configuration (no filter, no
   hold, the scenario's error-controlled integrator on both sides);
4. one controller evaluation (generalized_force and time derivatives, on a
   context whose inputs change on every call), and the time derivatives
   alone (what an integrator stage needs behind the hold), beside the floor
   of any Python controller that uses the plant's kinematics: a LeafSystem
   whose time derivatives only read the state and compute p_WE and J_WE;
5. the navigation function's value and gradients for 1, 4, 16 and 64
   obstacles inside the wall;
6. Monte Carlo throughput on all local cores (cores x repeats samples of
   20 s, initial end-effector positions uniform in F, r0 nearest) and the
   peak memory of a worker, with the default (implementation.chain_model:
   auto, the compiled chain on these models) and with the chain model
   asked for;
7. the QP solvers side by side on the paper scenario's recorded QPs, and
   one cbf_qp evaluation with each (diagrams.qp_study.qp_solver_times),
   and with the plant's kinematics against the chain model;
8. with --studies N, the documented Monte Carlo study and diagrams.compare's
   Monte Carlo comparison on N starts, and the time of their 200 starts.

Items 4 and 5 time batches of calls; a run is the best batch (timeit's
convention: the one least disturbed by other processes).

Example:
    python -m diagrams.benchmark --repeats 5 --output out/benchmark
"""

import argparse
import importlib.metadata
import os
import platform
import resource
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    ConstantVectorSource,
    FirstOrderLowPassFilter,
    LogVectorOutput,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from diagrams import robot
from diagrams.atomic_files import write_json_atomically
from diagrams.path_tracking import (
    PathTrackingHandles,
    add_torque_hold,
    add_velocity_filter,
    initial_configuration,
    make_path_tracking_diagram,
    set_initial_conditions,
)
from diagrams.scenario import Scenario, load_scenario
from diagrams.timing import ClosedLoopRun, best_microseconds, controller_evaluation_us
from diagrams.workspace_geometry import register_workspace_geometry
from models import load_arm
from systems import float_kernel
from systems.navigation_function import (
    SphereWorld,
    clearances,
    navigation_value_and_gradients,
)

PAPER_SCENARIO = (
    Path(__file__).resolve().parents[1] / "models" / "paper_experiment.yaml"
)
SPATIAL_SCENARIO = PAPER_SCENARIO.parent / "spatial_arm.yaml"
PANDA_SCENARIO = PAPER_SCENARIO.parent / "panda.yaml"
SAMPLE_PERIOD_US = 1000.0  # the paper's 1 ms sampling period
# The documented Monte Carlo study: --continuous --accuracy 1e-5 --max-step 0.01.
MONTE_CARLO_ACCURACY, MONTE_CARLO_MAX_STEP = 1e-5, 0.01
OBSTACLE_COUNTS = (1, 4, 16, 64)
# Gains of the C++ twin: critically damped second-order error dynamics with a
# 10 rad/s natural frequency, well inside what the 5 ms filter and 1 ms hold
# allow. Any stable choice serves: the twin only sets the cost of a step.
TWIN_KP, TWIN_KD = 100.0, 20.0


def chain_configuration(scenario: Scenario) -> Scenario:
    """The scenario with implementation.chain_model: the compiled chain."""
    chain = scenario.copy()
    chain.implementation.chain_model = True
    return chain


def plant_configuration(scenario: Scenario) -> Scenario:
    """The scenario with implementation.chain_model false: the plant's calls
    (the default, auto, takes the chain where it covers the model)."""
    plant = scenario.copy()
    plant.implementation.chain_model = False
    return plant


def evaluation_counts(scenario: Scenario, duration: float) -> dict:
    """Rate-term computations and kinematics updates of the controller per
    derivative evaluation of the integrator, over `duration` s (the free-space
    monitor's witness included: it reads the controller's kinematics)."""
    from diagrams.run_scenario import ScenarioSimulation

    simulation = ScenarioSimulation(scenario)
    controller = simulation.handles.controller
    simulation.prepare()
    controller.kinematics_updates = 0
    controller.rate_term_computations = 0
    simulation.advance(duration)
    evaluations = simulation.simulator.get_integrator().get_num_derivative_evaluations()
    return {
        "derivative_evaluations": evaluations,
        "rate_terms_per_evaluation": controller.rate_term_computations / evaluations,
        "kinematics_updates_per_evaluation": controller.kinematics_updates
        / evaluations,
    }


def continuous_configuration(scenario: Scenario) -> Scenario:
    """The scenario without velocity filter and zero-order hold."""
    continuous = scenario.copy()
    continuous.implementation.filter_time_constant = 0.0
    continuous.implementation.sample_period = 0.0
    return continuous


def _advance(diagram, scenario, duration, set_initial) -> tuple[Simulator, float]:
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulation.simulator_config, simulator)
    set_initial(simulator.get_mutable_context())
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    return simulator, time.perf_counter() - start


def time_path_tracking(
    diagram: Diagram, handles: PathTrackingHandles, scenario: Scenario, duration
) -> ClosedLoopRun:
    """Simulates our closed loop (a diagram of make_path_tracking_diagram)."""
    q0, r0 = initial_configuration(scenario, handles)
    simulator, wall = _advance(
        diagram,
        scenario,
        duration,
        lambda context: set_initial_conditions(diagram, handles, context, q0, r0),
    )
    context = simulator.get_context()
    logs = {name: logger.FindLog(context) for name, logger in handles.loggers.items()}
    g = logs["g"].data()[0]
    r = logs["path_parameter"].data()[0]
    return ClosedLoopRun(
        wall_time_s=wall,
        steps=simulator.get_integrator().get_num_steps_taken(),
        t=logs["state"].sample_times().copy(),
        x=logs["state"].data().T.copy(),
        reference=logs["reference_state"].data().T.copy(),
        g_r=np.column_stack([g, r]),
    )


def joint_trajectory(run: ClosedLoopRun) -> PiecewisePolynomial:
    """q_d(t) = phi(r(t)) of a run, cubic Hermite through (phi, phi_dot)."""
    t, index = np.unique(run.t, return_index=True)
    n = run.reference.shape[1] // 2
    reference = run.reference[index]
    return PiecewisePolynomial.CubicHermite(
        t, reference[:, :n].T.copy(), reference[:, n:].T.copy()
    )


@dataclass
class TwinHandles:
    """The parts of the C++ twin's diagram that are set or read."""

    plant: object
    controller: InverseDynamicsController
    zero_order_hold: ZeroOrderHold | None
    velocity_filter: FirstOrderLowPassFilter | None
    state_log: object


class ReadingFloor(LeafSystem):
    """The least any Python controller of this design costs in the loop: a
    LeafSystem with the controller's input and continuous state (g, r) whose
    time derivatives only read the input and the state (zero rates)."""

    def __init__(self, nx: int):
        super().__init__()
        self._state_port = self.DeclareVectorInputPort("estimated_state", nx)
        self.DeclareContinuousState(2)

    def DoCalcTimeDerivatives(self, context, derivatives):
        self._state_port.Eval(context)
        context.get_continuous_state_vector().CopyToVector()
        derivatives.SetFromVector([0.0, 0.0])


def make_inverse_dynamics_diagram(
    scenario: Scenario, desired: PiecewisePolynomial, *, reading_floor: bool = False
) -> tuple[Diagram, TwinHandles]:
    """Our closed loop with Drake's C++ InverseDynamicsController instead.

    The controller tracks the desired joint trajectory `desired` (position
    and velocity; no reference acceleration). Same plant (with the
    workspace's visual geometry), velocity filter and zero-order hold as
    make_path_tracking_diagram, state and torque loggers; no friction.
    With `reading_floor`, a ReadingFloor reads the controller's input beside
    it: the same steps, plus what the Python framework costs.
    """
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    load_arm(plant, scenario.arm.urdf)
    register_workspace_geometry(plant, scenario.workspace.sphere_world())
    plant.Finalize()
    nq, nv = plant.num_positions(), plant.num_velocities()
    controller = builder.AddNamedSystem(
        "controller",
        InverseDynamicsController(
            plant,
            kp=np.full(nq, TWIN_KP),
            ki=np.zeros(nq),
            kd=np.full(nv, TWIN_KD),
            has_reference_acceleration=False,
        ),
    )
    source = builder.AddNamedSystem(
        "desired_state", TrajectorySource(desired, output_derivative_order=1)
    )
    builder.Connect(source.get_output_port(), controller.get_input_port_desired_state())
    impl = scenario.implementation
    state = plant.get_state_output_port()
    estimated_state, velocity_filter = add_velocity_filter(
        builder, state, impl.filter_time_constant, nq, nv
    )
    builder.Connect(estimated_state, controller.get_input_port_estimated_state())
    if reading_floor:
        floor = builder.AddNamedSystem("reading_floor", ReadingFloor(nq + nv))
        builder.Connect(estimated_state, floor.get_input_port())
    torque, zero_order_hold = add_torque_hold(
        builder, controller.get_output_port_generalized_force(), impl.sample_period, nv
    )
    builder.Connect(torque, plant.get_actuation_input_port())
    state_log = LogVectorOutput(state, builder)
    LogVectorOutput(torque, builder)
    diagram = builder.Build()
    diagram.set_name("inverse_dynamics_twin")
    return diagram, TwinHandles(
        plant, controller, zero_order_hold, velocity_filter, state_log
    )


def time_inverse_dynamics(
    diagram: Diagram, handles: TwinHandles, scenario: Scenario, q0, duration
) -> ClosedLoopRun:
    """Simulates the C++ twin from q(0) = q0, qdot(0) = 0."""

    def set_initial(context):
        plant = handles.plant
        plant_context = plant.GetMyMutableContextFromRoot(context)
        plant.SetPositions(plant_context, q0)
        plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
        if handles.velocity_filter is not None:
            handles.velocity_filter.set_initial_output_value(
                handles.velocity_filter.GetMyMutableContextFromRoot(context),
                np.zeros(plant.num_velocities()),
            )
        if handles.zero_order_hold is not None:
            u0 = handles.controller.get_output_port_generalized_force().Eval(
                handles.controller.GetMyContextFromRoot(context)
            )
            handles.zero_order_hold.SetVectorState(
                handles.zero_order_hold.GetMyMutableContextFromRoot(context), u0
            )

    simulator, wall = _advance(diagram, scenario, duration, set_initial)
    log = handles.state_log.FindLog(simulator.get_context())
    return ClosedLoopRun(
        wall_time_s=wall,
        steps=simulator.get_integrator().get_num_steps_taken(),
        t=log.sample_times().copy(),
        x=log.data().T.copy(),
    )


def make_plain_plant_loop(scenario: Scenario, *, reading_floor: bool) -> Diagram:
    """The least closed loop of Drake's C++ InverseDynamicsController: the
    scenario's plant alone (no SceneGraph), its velocity filter and hold, a
    constant set point and no loggers; with `reading_floor`, a ReadingFloor
    beside the controller. Against the twin's loop, it shows what the twin's
    other parts (SceneGraph, the loggers, the trajectory source) add to the
    floor a Python controller pays."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", robot.load_plant(scenario.arm.urdf))
    nq, nv = plant.num_positions(), plant.num_velocities()
    impl = scenario.implementation
    estimated_state, _ = add_velocity_filter(
        builder, plant.get_state_output_port(), impl.filter_time_constant, nq, nv
    )
    controller = builder.AddNamedSystem(
        "controller",
        InverseDynamicsController(
            robot.load_plant(scenario.arm.urdf),
            kp=np.full(nq, TWIN_KP),
            ki=np.zeros(nq),
            kd=np.full(nv, TWIN_KD),
            has_reference_acceleration=False,
        ),
    )
    set_point = builder.AddNamedSystem(
        "set_point",
        ConstantVectorSource(np.concatenate([PLAIN_SET_POINT[:nq], np.zeros(nv)])),
    )
    builder.Connect(
        set_point.get_output_port(), controller.get_input_port_desired_state()
    )
    builder.Connect(estimated_state, controller.get_input_port_estimated_state())
    if reading_floor:
        floor = builder.AddNamedSystem("reading_floor", ReadingFloor(nq + nv))
        builder.Connect(estimated_state, floor.get_input_port())
    torque, _ = add_torque_hold(
        builder, controller.get_output_port_generalized_force(), impl.sample_period, nv
    )
    builder.Connect(torque, plant.get_actuation_input_port())
    diagram = builder.Build()
    diagram.set_name("plain_plant_loop")
    return diagram


PLAIN_SET_POINT = np.array([0.3, 0.3, 0.3])
"""The plain-plant loop's set point [rad] (its first nq entries)."""


def plain_plant_floor(scenario: Scenario, duration: float, repeats: int) -> dict:
    """The reading floor in the plain-plant loop: the wall time of the loop
    with a ReadingFloor against the loop alone (the same steps), median of
    `repeats` runs of `duration` seconds each."""

    def wall(reading_floor):
        diagram = make_plain_plant_loop(scenario, reading_floor=reading_floor)
        simulator, seconds = _advance(diagram, scenario, duration, lambda c: None)
        return seconds, simulator.get_integrator().get_num_steps_taken()

    runs = {False: [], True: []}
    for _ in range(repeats):
        for reading_floor in runs:
            runs[reading_floor].append(wall(reading_floor))
    cpp = statistics.median(seconds for seconds, _ in runs[False])
    floor = statistics.median(seconds for seconds, _ in runs[True])
    return {
        "cpp_s": cpp,
        "floor_s": floor,
        "steps": runs[False][0][1],
        "floor_steps": runs[True][0][1],
        "reading_floor_ratio": floor / cpp,
    }


def compare_with_inverse_dynamics(
    scenario: Scenario, duration: float, repeats: int
) -> tuple[dict, ClosedLoopRun]:
    """Median wall times of our closed loop and of its C++ twin.

    The runs alternate (ours, C++, ours, C++, ...) so that both sides see the
    same machine load. The twin tracks phi(r(t)) of our first run.

    Returns:
        (figures, our first run).
    """
    diagram, handles = make_path_tracking_diagram(scenario)
    ours = [time_path_tracking(diagram, handles, scenario, duration)]
    nq = handles.plant.num_positions()
    q0 = ours[0].x[0, :nq]
    twin_diagram, twin_handles = make_inverse_dynamics_diagram(
        scenario, joint_trajectory(ours[0])
    )
    floor_diagram, floor_handles = make_inverse_dynamics_diagram(
        scenario, joint_trajectory(ours[0]), reading_floor=True
    )
    twin, floor = [], []
    for i in range(repeats):
        if i > 0:
            ours.append(time_path_tracking(diagram, handles, scenario, duration))
        twin.append(
            time_inverse_dynamics(twin_diagram, twin_handles, scenario, q0, duration)
        )
        floor.append(
            time_inverse_dynamics(floor_diagram, floor_handles, scenario, q0, duration)
        )
    ours_s = statistics.median(run.wall_time_s for run in ours)
    twin_s = statistics.median(run.wall_time_s for run in twin)
    floor_s = statistics.median(run.wall_time_s for run in floor)
    tracking = np.abs(twin[0].x[-1, :nq] - ours[0].reference[-1, :nq]).max()
    figures = {
        "wall_time_s": ours_s,
        "cpp_wall_time_s": twin_s,
        "ratio": ours_s / twin_s,
        "realtime_factor": duration / ours_s,
        "cpp_realtime_factor": duration / twin_s,
        "steps": ours[0].steps,
        "cpp_steps": twin[0].steps,
        "cpp_final_tracking_error_rad": float(tracking),
        "reading_floor_ratio": floor_s / twin_s,
    }
    figures["own_cost_per_step"] = own_cost_per_step(figures)
    return figures, ours[0]


def own_cost_per_step(figures: dict) -> float:
    """The controller's own cost per integrator step: (our wall time per step
    - the reading floor's per step) / the twin's per step, the floor taking
    the twin's steps (so its per-step time is reading_floor_ratio times the
    twin's). Per step, because our law takes other steps than the twin."""
    ours = figures["wall_time_s"] / figures["steps"]
    twin = figures["cpp_wall_time_s"] / figures["cpp_steps"]
    return ours / twin - figures["reading_floor_ratio"]


class KinematicsFloor(LeafSystem):
    """The least a Python controller of this design does at a stage.

    Its time derivatives read the estimated state and the continuous state,
    update the plant's kinematics at q (p_WE and J_WE, as the controller's
    navigation function needs) and write two numbers. The ports and state
    are the controller's (generalized_force is zero).
    """

    def __init__(self, plant: MultibodyPlant, end_effector_frame: str):
        super().__init__()
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._plant = plant.Clone()
        self._plant_context = self._plant.CreateDefaultContext()
        self._frame = self._plant.GetFrameByName(end_effector_frame)
        self._nq = nq
        self._state_port = self.DeclareVectorInputPort("estimated_state", nq + nv)
        self.DeclareContinuousState(2)
        self.DeclareVectorOutputPort(
            "generalized_force", nv, lambda context, output: output.SetZero()
        )

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = self._state_port.Eval(context)
        g, r = context.get_continuous_state_vector().CopyToVector().tolist()
        plant, plant_context = self._plant, self._plant_context
        world = plant.world_frame()
        plant.SetPositions(plant_context, x[: self._nq])
        origin = np.zeros(3)
        plant.CalcPointsPositions(plant_context, self._frame, origin, world)
        plant.CalcJacobianTranslationalVelocity(
            plant_context, JacobianWrtVariable.kV, self._frame, origin, world, world
        )
        derivatives.SetFromVector([g, r])


def scattered_world(count: int, rng) -> SphereWorld:
    """The paper's wall with `count` small obstacles scattered inside it."""
    center, radius = np.array([0.5, 0.0]), 0.5
    angles = rng.uniform(0.0, 2 * np.pi, count)
    distances = radius * np.sqrt(rng.uniform(0.0, 0.8, count))
    centers = center + distances[:, None] * np.column_stack(
        [np.cos(angles), np.sin(angles)]
    )
    return SphereWorld.make(center, radius, centers, np.full(count, 0.005))


def navigation_function_us(
    counts, scenario: Scenario, samples: int, batches: int
) -> dict:
    """Microseconds per navigation_value_and_gradients call, by obstacle count.

    For each count, the wall and `count` small obstacles inside it, and
    `samples` random end-effector positions in F with random qbar and J.
    """
    rng = np.random.default_rng(0)
    c = scenario.controller
    result = {}
    for count in counts:
        world = scattered_world(count, rng)
        points = []
        while len(points) < samples:
            p = rng.uniform([0.0, -0.5], [1.0, 0.5])
            if np.min(clearances(p, world)) > 0.0:
                points.append(p)
        qbars = rng.normal(0.0, 0.3, (samples, 2))
        jacobians = rng.normal(0.0, 0.5, (samples, 2, 2))
        arguments = list(zip(qbars, points, jacobians, strict=True))

        def loop(world=world, arguments=arguments):
            for qbar, p, J in arguments:
                navigation_value_and_gradients(
                    qbar, p, J, world, kappa=c.kappa, lam=c.lambda_, k=c.k
                )

        result[str(count)] = best_microseconds(loop, samples, batches)
    return result


FACTOR_COUNTS = (1, 10, 20, 40)
"""Factors of Psi at which the pair kernel is timed (benchmark row)."""


def pair_kernel_us(counts, samples: int, batches: int) -> dict:
    """Microseconds per potential evaluation by the number of factors of Psi.

    "today" is the compiled kernel of the paper's world (the end effector
    against the wall and two obstacles, 3 factors, float_kernel.
    navigation_interior); each count is the pair kernel (float_kernel.
    pairs_interior) of an end effector and count - 1 collision spheres
    against one superellipsoid (exponent 4, rotated) inside a spherical wall
    (count 1: the wall alone).
    """
    from systems.navigation_function import CollisionSphere, ShapeWorld
    from systems.shapes import Sphere, Superellipsoid

    rng = np.random.default_rng(1)
    result = {}
    wall = SphereWorld.make([0.5, 0.0], 0.5, [[0.5, 0.0], [0.9, -0.08]], [0.09, 0.025])
    p = np.array([0.62, 0.18])
    qbar = np.array([0.2, -0.1])
    J = np.array([[0.3, -0.2], [0.4, 0.5]])
    arguments = (
        np.ascontiguousarray(wall.centers),
        np.ascontiguousarray(wall.signs),
        np.ascontiguousarray(wall.radii**2),
        0.0,
    )

    def today():
        for _ in range(samples):
            float_kernel.navigation_interior(qbar, p, J, *arguments, 8.0, 256.0, 10.0)

    result["today"] = best_microseconds(today, samples, batches)
    for count in counts:
        spheres = tuple(
            CollisionSphere("forearm", np.zeros(3), 0.01) for _ in range(count - 1)
        )
        obstacle = Superellipsoid.make(
            [0.55, 0.0, 0.3], [0.05, 0.03, 0.04], 4, [0.1, 0.2, 0.3]
        )
        world = ShapeWorld(
            boundary=Sphere.make([0.55, 0.0, 0.3], 0.6),
            obstacles=(obstacle,) if count > 1 else (),
            spheres=spheres,
        )
        arrays = float_kernel.pair_arrays(world)
        no_limits = float_kernel.limit_arrays(world)
        points = np.array([0.55, 0.25, 0.3]) + rng.uniform(-0.02, 0.02, (count, 3))
        jacobians = rng.normal(0.0, 0.5, (count, 3, 3))

        def loop(
            points=points, jacobians=jacobians, arrays=arrays, no_limits=no_limits
        ):
            qbar3 = np.array([0.2, -0.1, 0.15])
            q3 = np.zeros(3)
            for _ in range(samples):
                float_kernel.pairs_interior(
                    qbar3,
                    points,
                    jacobians,
                    *arrays,
                    q3,
                    *no_limits,
                    8.0,
                    256.0,
                    10.0,
                )

        # the wall (for the end effector) plus one obstacle per point
        factors = len(world.pairs)
        result[str(factors)] = best_microseconds(loop, samples, batches)
    return result


def monte_carlo(scenario: Scenario, *, samples: int, duration: float) -> dict:
    """Samples per minute of the Monte Carlo tool itself on all local cores.

    diagrams.monte_carlo.run as the documented study runs it: continuous
    configuration, error-controlled RK3 at accuracy MONTE_CARLO_ACCURACY with
    steps of at most MONTE_CARLO_MAX_STEP, both laws, `duration` seconds
    each, sampling, inverse kinematics and r0 = nearest included.
    """
    import tempfile

    from diagrams import monte_carlo as tool

    workers = len(os.sched_getaffinity(0))
    study = study_configuration(scenario, duration)
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        tool.run(scenario=study, samples=samples, workers=workers, output_dir=folder)
        wall = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {
        "samples_per_minute": 60.0 * samples / wall,
        "peak_rss_mb_per_worker": peak_mb,
        "workers": workers,
        "samples": samples,
        "laws": list(tool.LAWS),
    }


def study_configuration(scenario: Scenario, duration: float) -> Scenario:
    """The documented Monte Carlo and comparison studies' settings: continuous,
    accuracy MONTE_CARLO_ACCURACY, steps of at most MONTE_CARLO_MAX_STEP,
    `duration` s."""
    study = continuous_configuration(scenario)
    study.simulation.duration = duration
    study.simulation.simulator_config.accuracy = MONTE_CARLO_ACCURACY
    study.simulation.simulator_config.max_step_size = MONTE_CARLO_MAX_STEP
    return study


def studies(scenario: Scenario, *, samples: int, duration: float) -> dict:
    """The documented two long studies on `samples` starts, on all local cores:
    diagrams.monte_carlo (both laws; the default, auto, and the chain
    model asked for) and diagrams.compare's Monte Carlo comparison (every law, the
    cbf_qp law at alpha 1, 3, 10 and 30, on the scenario's own start and
    `samples` drawn starts). Both are linear in the starts (each start is
    the same runs, spread over the same workers), so the time of the
    documented 200 starts is the measured time per start times 200 (201 runs
    of each law for compare, which adds the scenario's own start).

    Returns:
        {"samples", "monte_carlo": {samples_per_minute, minutes_for_200},
        "monte_carlo_chain": the same with the chain model, "compare":
        {wall_time_s, runs, minutes_for_200}}.
    """
    from diagrams import compare

    result = {"samples": samples}
    for key, variant in (
        ("monte_carlo", scenario),
        ("monte_carlo_chain", chain_configuration(scenario)),
    ):
        rate = monte_carlo(variant, samples=samples, duration=duration)[
            "samples_per_minute"
        ]
        result[key] = {"samples_per_minute": rate, "minutes_for_200": 200.0 / rate}
    study = study_configuration(scenario, duration)
    start = time.perf_counter()
    comparison = compare.run(
        scenarios={"paper_experiment": study},
        alphas=compare.DEFAULT_ALPHAS,
        samples=samples,
        seed=0,
        workers=len(os.sched_getaffinity(0)),
    )
    wall = time.perf_counter() - start
    result["compare"] = {
        "wall_time_s": wall,
        "runs": _comparison_runs(comparison),
        "minutes_for_200": wall * 201.0 / (samples + 1) / 60.0,
    }
    return result


def _comparison_runs(comparison) -> int:
    """The runs of a Comparison: every variant at the given start and at
    every Monte Carlo start."""
    total = 0
    for entry in comparison.data["scenarios"].values():
        starts = len(entry.get("monte_carlo", {}).get("starts", []))
        total += len(entry["runs"]) * (1 + starts)
    return total


def cbf_qp_evaluation(
    scenario: Scenario, samples: int, batches: int, repeats: int, duration: float
) -> dict:
    """us per cbf_qp evaluation (alpha 10, continuous, the solver of
    systems.qp_solvers' "auto") at the states of a `duration` s run, with the
    plant's kinematics and with the chain model, and the nominal quadratic
    law's alone with the chain model, as diagrams.compare times it."""
    from diagrams.run_scenario import ScenarioSimulation, simulate

    study = continuous_configuration(scenario)
    study.controller.law = "cbf_qp"
    study.controller.cbf.alpha = 10.0
    trajectory = simulate(scenario=study, duration=duration).trajectory
    run = ClosedLoopRun.from_trajectory(trajectory)
    nominal = chain_configuration(study)
    nominal.controller.law = "quadratic"
    result = {}
    for key, variant in (
        ("plant_us", plant_configuration(study)),
        ("chain_us", chain_configuration(study)),
        ("chain_quadratic_us", nominal),
    ):
        controller = ScenarioSimulation(variant).handles.controller
        result[key] = statistics.median(
            controller_evaluation_us(run, controller, samples, batches)
            for _ in range(repeats)
        )
    return result


def qp_solvers(quick: bool) -> dict:
    """diagrams.qp_study.qp_solver_times: the QP solvers side by side on the
    paper scenario's recorded QPs, and one cbf_qp evaluation with each (a
    0.2 s run of each case for --quick)."""
    from diagrams import qp_study

    return qp_study.qp_solver_times(duration=0.2 if quick else 3.0)


def machine() -> dict:
    """Cores, CPU model, Python and drake versions."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cores": len(os.sched_getaffinity(0)),
        "cpu": model,
        "python": platform.python_version(),
        "drake": importlib.metadata.version("drake"),
    }


def run(
    *,
    scenario: Scenario,
    repeats: int = 5,
    quick: bool = False,
    study_samples: int = 0,
    progress=None,
) -> dict:
    """Runs the benchmark and returns the benchmark.json contents.

    Args:
        scenario: the paper scenario (filter and hold on).
        repeats: runs per figure; each figure is their median.
        quick: one run of each on a short duration (a smoke test).
        study_samples: also time the documented Monte Carlo study and
            comparison on this many starts (see studies); 0: not.
        progress: called with a short message before each part, or None.
    """
    say = progress or (lambda message: None)
    if quick:
        repeats, duration, samples, batches = 1, 0.05, 20, 2
    else:
        duration, samples, batches = scenario.simulation.duration, 500, 10
    say(f"experiment configuration, ours and C++, {repeats} x {duration:g} s")
    experiment, first_run = compare_with_inverse_dynamics(scenario, duration, repeats)
    say(f"continuous configuration, ours and C++, {repeats} x {duration:g} s")
    continuous, _ = compare_with_inverse_dynamics(
        continuous_configuration(scenario), duration, repeats
    )
    say("the reading floor in the plain-plant loop, experiment and continuous")
    plain_floor = {
        "experiment": plain_plant_floor(scenario, duration, repeats),
        "continuous": plain_plant_floor(
            continuous_configuration(scenario), duration, repeats
        ),
    }
    say("one controller evaluation")
    _, handles = make_path_tracking_diagram(scenario)
    controller = handles.controller
    eval_us = statistics.median(
        controller_evaluation_us(first_run, controller, samples, batches)
        for _ in range(repeats)
    )
    derivatives_us = statistics.median(
        controller_evaluation_us(
            first_run, controller, samples, batches, with_force=False
        )
        for _ in range(repeats)
    )
    floor = KinematicsFloor(handles.plant, scenario.arm.end_effector_frame)
    floor_us = statistics.median(
        controller_evaluation_us(first_run, floor, samples, batches, with_force=False)
        for _ in range(repeats)
    )
    say(f"with the compiled chain model, ours and C++, {repeats} x {duration:g} s")
    chain_experiment, chain_run = compare_with_inverse_dynamics(
        chain_configuration(scenario), duration, repeats
    )
    chain_continuous, _ = compare_with_inverse_dynamics(
        chain_configuration(continuous_configuration(scenario)), duration, repeats
    )
    _, chain_handles = make_path_tracking_diagram(chain_configuration(scenario))
    for key, with_force in (("controller_eval_us", True), ("derivatives_us", False)):
        chain_experiment[key] = statistics.median(
            controller_evaluation_us(
                chain_run,
                chain_handles.controller,
                samples,
                batches,
                with_force=with_force,
            )
            for _ in range(repeats)
        )
    say("evaluation counts")
    counts = evaluation_counts(scenario, min(duration, 1.0))
    say("navigation function")
    nav = [
        navigation_function_us(OBSTACLE_COUNTS, scenario, samples, batches)
        for _ in range(repeats)
    ]
    nav_us = {key: statistics.median(n[key] for n in nav) for key in nav[0]}
    say("the pair kernel against the number of factors")
    pairs = [pair_kernel_us(FACTOR_COUNTS, samples, batches) for _ in range(repeats)]
    pair_us = {key: statistics.median(n[key] for n in pairs) for key in pairs[0]}
    say(f"spatial arm (3 joints, 3-D), continuous, {repeats} x {duration:g} s")
    spatial_scenario = load_scenario(SPATIAL_SCENARIO, check_navigation_function=False)
    spatial, spatial_run = compare_with_inverse_dynamics(
        continuous_configuration(spatial_scenario), duration, repeats
    )
    _, spatial_handles = make_path_tracking_diagram(spatial_scenario)
    spatial["controller_eval_us"] = statistics.median(
        controller_evaluation_us(
            spatial_run, spatial_handles.controller, samples, batches
        )
        for _ in range(repeats)
    )
    spatial["controller_derivatives_eval_us"] = statistics.median(
        controller_evaluation_us(
            spatial_run, spatial_handles.controller, samples, batches, with_force=False
        )
        for _ in range(repeats)
    )
    say("Panda (7 joints, 44 collision spheres, joint limits), one evaluation")
    panda = panda_evaluation(samples, batches, repeats, 0.05 if quick else 2.0)
    workers = len(os.sched_getaffinity(0))
    say(f"Monte Carlo, {workers * repeats} samples of both laws, {duration:g} s each")
    mc = monte_carlo(scenario, samples=workers * repeats, duration=duration)
    say(f"the same with the chain model, {workers * repeats} samples")
    mc_chain = monte_carlo(
        chain_configuration(scenario), samples=workers * repeats, duration=duration
    )
    say("the QP solvers side by side, and one cbf_qp evaluation with each")
    qp = qp_solvers(quick)
    say("one cbf_qp evaluation with the plant and with the chain model")
    cbf_qp = cbf_qp_evaluation(
        scenario, samples, batches, repeats, 0.05 if quick else 3.0
    )
    long_studies = None
    if study_samples:
        say(f"the documented Monte Carlo study and comparison, {study_samples} starts")
        long_studies = studies(scenario, samples=study_samples, duration=duration)
    return {
        "realtime_factor_experiment": experiment["realtime_factor"],
        "ratio_experiment": experiment["ratio"],
        "ratio_continuous": continuous["ratio"],
        "controller_eval_us": eval_us,
        "navigation_function_us": nav_us,
        "pair_kernel_us": pair_us,
        "monte_carlo_samples_per_minute": mc["samples_per_minute"],
        "peak_rss_mb_per_worker": mc["peak_rss_mb_per_worker"],
        "machine": machine(),
        "details": {
            "repeats": repeats,
            "duration_s": duration,
            "controller_derivatives_eval_us": derivatives_us,
            "kinematics_floor_derivatives_us": floor_us,
            # always true: numba is a dependency (the key kept for readers)
            "float_kernel": True,
            "experiment": experiment,
            "continuous": continuous,
            "plain_plant_floor": plain_floor,
            "spatial_arm": spatial,
            "panda": panda,
            "chain_experiment": chain_experiment,
            "chain_continuous": chain_continuous,
            "evaluation_counts": counts,
            "monte_carlo": mc,
            "monte_carlo_chain": mc_chain,
            "qp_solvers": qp,
            "cbf_qp": cbf_qp,
            "studies": long_studies,
        },
    }


def panda_evaluation(samples: int, batches: int, repeats: int, duration: float):
    """One controller evaluation of models/panda.yaml (the whole arm among its
    shapes, joint limits on), at the states of a continuous `duration` s run.

    Returns:
        {"factors", "controller_eval_us", "controller_derivatives_eval_us",
        "wall_time_s" of the run, "duration_s"}.
    """
    scenario = continuous_configuration(
        load_scenario(PANDA_SCENARIO, check_navigation_function=False)
    )
    result = {"duration_s": duration}
    for prefix, variant in (("", scenario), ("chain_", chain_configuration(scenario))):
        diagram, handles = make_path_tracking_diagram(variant)
        run = time_path_tracking(diagram, handles, variant, duration)
        world = handles.controller.world
        result["factors"] = len(world.pairs) + len(world.joint_limits)
        result[prefix + "wall_time_s"] = run.wall_time_s
        for key, with_force in (
            ("controller_eval_us", True),
            ("controller_derivatives_eval_us", False),
        ):
            result[prefix + key] = statistics.median(
                controller_evaluation_us(
                    run, handles.controller, samples, batches, with_force=with_force
                )
                for _ in range(repeats)
            )
    return result


def format_table(results: dict) -> str:
    """The benchmark as a Markdown table, with the issue's targets."""
    d = results["details"]
    e, c, sp = d["experiment"], d["continuous"], d["spatial_arm"]
    nav = results["navigation_function_us"]
    pairs = results.get("pair_kernel_us") or {"today": float("nan")}
    m = results["machine"]
    rows = [
        ("quantity", "measured", "target"),
        ("---", "---", "---"),
        (
            f"experiment ({d['duration_s']:g} s, filter + 1 ms hold): wall time",
            f"{e['wall_time_s']:.2f} s ({e['steps']} steps)",
            "",
        ),
        (
            "experiment: real-time factor",
            f"{results['realtime_factor_experiment']:.2f}",
            "reported",
        ),
        (
            "experiment, C++ InverseDynamicsController: wall time",
            f"{e['cpp_wall_time_s']:.2f} s ({e['cpp_steps']} steps)",
            "",
        ),
        (
            "experiment: ratio ours / C++",
            f"{results['ratio_experiment']:.2f}",
            "",
        ),
        (
            "continuous: wall time ours / C++",
            f"{c['wall_time_s']:.2f} s ({c['steps']} steps) / "
            f"{c['cpp_wall_time_s']:.2f} s ({c['cpp_steps']} steps)",
            "",
        ),
        (
            "continuous: ratio ours / C++",
            f"{results['ratio_continuous']:.2f}",
            "",
        ),
        *_reading_floor_rows(e, c, d.get("plain_plant_floor")),
        (
            "one controller evaluation (output + derivatives)",
            f"{results['controller_eval_us']:.1f} us "
            f"({results['controller_eval_us'] / SAMPLE_PERIOD_US:.1%} of 1 ms)",
            "<= 20 us",
        ),
        (
            "time derivatives alone (a stage behind the hold)",
            f"{d['controller_derivatives_eval_us']:.1f} us",
            "<= 10 us",
        ),
        (
            "floor: time derivatives that only compute p_WE and J_WE",
            f"{d['kinematics_floor_derivatives_us']:.1f} us",
            "",
        ),
        (
            "spatial arm, continuous: wall time ours / C++ (ratio)",
            f"{sp['wall_time_s']:.2f} s / {sp['cpp_wall_time_s']:.2f} s "
            f"({sp['ratio']:.2f})",
            "",
        ),
        (
            "spatial arm: one evaluation / time derivatives alone",
            f"{sp['controller_eval_us']:.1f} / "
            f"{sp['controller_derivatives_eval_us']:.1f} us",
            "",
        ),
        *_chain_rows(d),
        *_panda_rows(d),
        (
            "navigation function, 1 / 4 / 16 / 64 obstacles",
            " / ".join(f"{nav[key]:.1f}" for key in nav) + " us",
            "linear",
        ),
        (
            "pair kernel: paper's 3 factors today / "
            + " / ".join(f"{key} factors" for key in pairs if key != "today"),
            " / ".join(f"{pairs[key]:.2f}" for key in pairs) + " us",
            "linear, <= 2x today at 20",
        ),
        (
            f"Monte Carlo, {d['monte_carlo']['workers']} workers, both laws, "
            "continuous, accuracy 1e-5, steps <= 10 ms",
            f"{results['monte_carlo_samples_per_minute']:.1f} samples/min",
            ">= 80",
        ),
        *_later_rows(d),
        (
            "peak memory per worker",
            f"{results['peak_rss_mb_per_worker']:.0f} MB",
            "",
        ),
    ]
    lines = ["| " + " | ".join(row) + " |" for row in rows]
    lines.append("")
    lines.append(
        f"Machine: {m['cores']} cores, {m['cpu']}, Python {m['python']}, "
        f"drake {m['drake']}; median of {d['repeats']} runs."
    )
    return "\n".join(lines)


def _reading_floor_rows(experiment: dict, continuous: dict, plain=None) -> list:
    """The framework's floor (absent from a benchmark.json of an older
    version): the twin with a ReadingFloor beside it, against the twin; and
    the same in the plain-plant loop (no SceneGraph, loggers or trajectory
    source), where the benchmark.json has it."""
    if "reading_floor_ratio" not in experiment:
        return []
    rows = [
        (
            "floor: the C++ twin plus a Python LeafSystem that only reads its "
            "input and state, against the twin: experiment / continuous",
            f"{experiment['reading_floor_ratio']:.2f} / "
            f"{continuous['reading_floor_ratio']:.2f}",
            "",
        ),
        (
            "own cost per step: (ours per step - floor per step) / twin per "
            "step, experiment / continuous",
            f"{own_cost_per_step(experiment):.2f} / "
            f"{own_cost_per_step(continuous):.2f}",
            "<= 0.6",
        ),
    ]
    if plain:
        rows.append(
            (
                "floor in the plain-plant loop (the plant alone, the C++ "
                "controller at a set point, no loggers): experiment / continuous",
                f"{plain['experiment']['reading_floor_ratio']:.2f} / "
                f"{plain['continuous']['reading_floor_ratio']:.2f}",
                "",
            )
        )
    return rows


def _later_rows(details: dict) -> list:
    """The rows of the Monte Carlo with the chain model, the QP solvers and
    the long studies (absent from a benchmark.json of an older version)."""
    rows = []
    mc = details.get("monte_carlo_chain")
    if mc is not None:
        rows.append(
            (
                "Monte Carlo with the chain model",
                f"{mc['samples_per_minute']:.1f} samples/min",
                ">= 80",
            )
        )
    qp = details.get("qp_solvers")
    if qp is not None:
        for name, case in qp["cases"].items():
            cells = []
            for solver, starts in case["solvers"].items():
                row = starts.get("warm") or starts["cold"]
                start = "warm" if "warm" in starts else "cold"
                met = "KKT met" if row["kkt_met"] else "KKT missed"
                cells.append(f"{solver} {row['mean_us']:.1f} ({start}, {met})")
            rows.append(
                (
                    f"QP solvers, {case['qps']} QPs of the {name} case: us per solve",
                    "; ".join(cells),
                    "KKT to 1e-8",
                )
            )
        times = qp.get("evaluation", {}).get("times", {})
        cells = [
            f"{solver} {row['us_per_evaluation']:.1f}" for solver, row in times.items()
        ]
        if cells:
            rows.append(
                (
                    "cbf_qp, one evaluation (paper, continuous, alpha 10): per "
                    "solver, and its parts",
                    "; ".join(cells) + " us",
                    "<= 40 us",
                )
            )
    cbf_qp = details.get("cbf_qp")
    if cbf_qp is not None:
        rows.append(
            (
                "cbf_qp, one evaluation (alpha 10, continuous): plant / chain "
                "model (its nominal quadratic law alone)",
                f"{cbf_qp['plant_us']:.1f} / {cbf_qp['chain_us']:.1f} "
                f"({cbf_qp['chain_quadratic_us']:.1f}) us",
                "<= 40 us (chain model)",
            )
        )
    long_studies = details.get("studies")
    if long_studies is None:
        measured = "not run (--studies N)"
        rows += [
            ("Monte Carlo, the documented 200-sample study", measured, ">= 80"),
            ("diagrams.compare, the documented 200 Monte Carlo starts", measured, ""),
        ]
        return rows
    n = long_studies["samples"]
    for key, what in (
        ("monte_carlo", "default: auto"),
        ("monte_carlo_chain", "chain model"),
    ):
        entry = long_studies[key]
        rows.append(
            (
                f"Monte Carlo, the documented study ({what}), measured on {n} samples",
                f"{entry['samples_per_minute']:.1f} samples/min (200 samples: "
                f"{entry['minutes_for_200']:.1f} min)",
                ">= 80",
            )
        )
    entry = long_studies["compare"]
    rows.append(
        (
            f"diagrams.compare, the documented Monte Carlo comparison, measured on "
            f"{n} starts ({entry['runs']} runs)",
            f"{entry['wall_time_s'] / 60.0:.1f} min; 200 starts: "
            f"{entry['minutes_for_200']:.1f} min",
            "<= 15 min (200 starts)",
        )
    )
    return rows


def _panda_rows(details: dict) -> list:
    """The Panda's row (absent from a benchmark.json of an older version)."""
    panda = details.get("panda")
    if panda is None:
        return []
    rows = [
        (
            f"Panda ({panda['factors']} factors): one evaluation / time "
            "derivatives alone",
            f"{panda['controller_eval_us']:.1f} / "
            f"{panda['controller_derivatives_eval_us']:.1f} us",
            "<= 50 us (one evaluation)",
        )
    ]
    if "chain_controller_eval_us" in panda:
        rows.append(
            (
                "Panda, compiled chain model: one evaluation / time derivatives",
                f"{panda['chain_controller_eval_us']:.1f} / "
                f"{panda['chain_controller_derivatives_eval_us']:.1f} us",
                "<= 50 us (one evaluation)",
            )
        )
    return rows


def _chain_rows(details: dict) -> list:
    """The compiled chain model's and the evaluation counts' rows (absent
    from a benchmark.json of an older version)."""
    rows = []
    e, c = details.get("chain_experiment"), details.get("chain_continuous")
    if e is not None:
        rows += [
            (
                "chain model: experiment ratio ours / C++ (real-time factor)",
                f"{e['ratio']:.2f} ({e['realtime_factor']:.2f})",
                "",
            ),
            ("chain model: continuous ratio ours / C++", f"{c['ratio']:.2f}", ""),
            (
                "chain model: one evaluation / time derivatives alone",
                f"{e['controller_eval_us']:.1f} / {e['derivatives_us']:.1f} us",
                "<= 20 / <= 10 us",
            ),
        ]
    counts = details.get("evaluation_counts")
    if counts is not None:
        rows.append(
            (
                "rate terms / kinematics updates per derivative evaluation",
                f"{counts['rate_terms_per_evaluation']:.4f} / "
                f"{counts['kinematics_updates_per_evaluation']:.4f}",
                "1.0 / 1.0",
            )
        )
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--repeats",
        type=int,
        default=5,
        help="runs per figure; each figure is their median (default 5)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="one run of each on a short duration (for the test suite)",
    )
    parser.add_argument(
        "--output",
        default=".",
        help="folder for benchmark.json (default: the current folder)",
    )
    parser.add_argument(
        "--studies",
        type=int,
        default=0,
        metavar="N",
        help="also time the documented Monte Carlo study and diagrams.compare's "
        "Monte Carlo comparison on N starts each, and the 200 starts from "
        "them (default 0: not)",
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats: must be >= 1, got {args.repeats}")
    if args.studies < 0:
        parser.error(f"--studies: must be >= 0, got {args.studies}")
    results = run(
        scenario=load_scenario(PAPER_SCENARIO),
        repeats=args.repeats,
        quick=args.quick,
        study_samples=args.studies,
        progress=lambda message: print(f"benchmark: {message}", file=sys.stderr),
    )
    print(format_table(results))
    output = Path(args.output) / "benchmark.json"
    write_json_atomically(results, output)
    print(f"wrote {output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
