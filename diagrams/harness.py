"""Time navtrack's controller against a plain C++ loop of the same arm.

How much slower does navtrack's controller make a simulation than Drake's
C++ InverseDynamicsController in the same loop? For the paper's two-link arm
(models/paper_experiment.yaml) in two configurations:

- "experiment": the scenario as shipped, with its velocity filter
  (``implementation.filter_time_constant``) and its zero-order hold on the
  torque (``implementation.sample_period``);
- "continuous": the same with both set to 0, a continuous-time loop.

Each repeat times, for each configuration:

- navtrack: ``diagrams.run_scenario.simulate(scenario=..., duration=...)``;
  the time is the summary's ``wall_time_s`` (``Simulator.Initialize()`` and
  ``AdvanceTo``, without building the diagram or summarising the run).
- the twin: the same plant (the scenario's URDF, with SceneGraph) under
  Drake's InverseDynamicsController (kp = TWIN_KP, kd = TWIN_KD), which
  tracks the reference q_d(t) = phi(r(t)) of navtrack's run just before,
  behind the same velocity filter and zero-order hold, integrated with the
  scenario's ``simulation.simulator_config``. The time is
  ``Simulator.AdvanceTo(duration)`` alone, measured with time.perf_counter.

Before the repeats, both sides run once briefly, untimed
(WARM_UP_DURATION). The table gives the median of the repeats: both wall
times, their ratio (navtrack / twin) and the steps the Simulator took.
``run_scenario``'s summary has no step count, so navtrack's is "n/a"; its
logged samples (one per step, one at the start, and the summary's fill-in
rows near extremes) are given beside it as a rough count. This module
shares no code with diagrams/benchmark.py or diagrams/timing.py: it is a
second, independent measurement of the benchmark's ratios. No visualiser
is created.

Example:
    python -m diagrams.harness --repeats 3 --output out/harness/harness.json
"""

import argparse
import gc
import importlib.metadata
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    FirstOrderLowPassFilter,
    MatrixGain,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from diagrams.atomic_files import write_json_atomically
from diagrams.path_tracking import add_torque_hold, add_velocity_filter
from diagrams.run_scenario import Result, SimulationError, simulate
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from models import MODELS_DIR, load_arm

SCENARIO = MODELS_DIR / "paper_experiment.yaml"
"""The scenario the harness times: the paper's two-link arm."""

CONFIGURATIONS = ("experiment", "continuous")
"""The configurations timed, in the order they run within a repeat."""

TWIN_KP = 100.0
"""[1/s^2] The twin's position gain on each joint (InverseDynamicsController
commands qddot = kp (q_d - q) + kd (v_d - v))."""

TWIN_KD = 20.0
"""[1/s] The twin's velocity gain: 2 sqrt(TWIN_KP), critically damped at
10 rad/s."""

WARM_UP_DURATION = 0.1
"""[s] Before the repeats, each side runs once for this long (or the
duration, if shorter), untimed: the first run in a process loads the
compiled kernels (numba's cache), which would otherwise fall into the first
repeat's time."""

REFERENCE_SPACING = 1e-3
"""[s] The twin's reference is navtrack's phi(r(t)) and its rate, sampled
this far apart and joined by cubic Hermite pieces."""


def configurations(scenario: Scenario) -> dict[str, Scenario]:
    """The scenario in each of CONFIGURATIONS.

    Returns:
        {"experiment": a copy of `scenario` as it is, "continuous": a copy
        with ``implementation.sample_period`` and
        ``implementation.filter_time_constant`` set to 0}.
    """
    experiment = scenario.copy()
    continuous = scenario.copy()
    continuous.implementation.sample_period = 0.0
    continuous.implementation.filter_time_constant = 0.0
    return {"experiment": experiment, "continuous": continuous}


def reference_trajectory(result: Result) -> PiecewisePolynomial:
    """The joint reference navtrack's controller tracked in a run.

    phi(r(t)) and phi'(r) rdot from the run's log, sampled every
    REFERENCE_SPACING by linear interpolation between logged samples, and
    joined by cubic Hermite pieces (whose derivative is the logged rate at
    each break).

    Args:
        result: a finished run of ``diagrams.run_scenario.simulate``.

    Returns:
        q_d(t) on [0, the run's last logged time], shape (nq, 1).
    """
    trajectory = result.trajectory
    t = np.asarray(trajectory.t, dtype=float)
    end = float(t[-1])
    count = max(2, math.ceil(end / REFERENCE_SPACING - 1e-9) + 1)
    breaks = np.linspace(float(t[0]), end, count)
    phi = np.column_stack(
        [np.interp(breaks, t, column) for column in np.asarray(trajectory.phi).T]
    )
    phi_dot = np.column_stack(
        [np.interp(breaks, t, column) for column in np.asarray(trajectory.phi_dot).T]
    )
    return PiecewisePolynomial.CubicHermite(breaks, phi.T, phi_dot.T)


@dataclass
class TwinHandles:
    """Named parts of the twin's diagram.

    Attributes:
        plant: the simulated arm.
        controller_plant: the InverseDynamicsController's own copy of it.
        controller: the InverseDynamicsController.
        velocity_filter: the low-pass filter on qdot, or None.
        zero_order_hold: the torque hold, or None.
    """

    plant: MultibodyPlant
    controller_plant: MultibodyPlant
    controller: InverseDynamicsController
    velocity_filter: FirstOrderLowPassFilter | None
    zero_order_hold: ZeroOrderHold | None


def make_twin_diagram(
    scenario: Scenario, reference: PiecewisePolynomial
) -> tuple[Diagram, TwinHandles]:
    """The plain loop: the scenario's arm under Drake's C++ controller.

    The plant (continuous, with SceneGraph, as navtrack's) feeds its state
    through the scenario's velocity filter to an InverseDynamicsController
    (kp = TWIN_KP, kd = TWIN_KD, no integral term) that tracks `reference`;
    its generalized force goes through the scenario's zero-order hold to the
    plant's actuation. No loggers, monitor or visualiser.

    Args:
        scenario: the scenario; its ``arm.urdf`` and ``implementation``'s
            filter_time_constant and sample_period are read.
        reference: q_d(t), shape (nq, 1); its derivative is v_d(t).

    Returns:
        (diagram, handles).
    """
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    load_arm(plant, scenario.arm.urdf)
    plant.Finalize()
    controller_plant = MultibodyPlant(time_step=0.0)
    load_arm(controller_plant, scenario.arm.urdf)
    controller_plant.Finalize()
    nq, nv = plant.num_positions(), plant.num_velocities()
    if nq != nv:
        raise ValueError(f"the twin needs nq = nv; the arm has {nq} and {nv}")

    controller = builder.AddNamedSystem(
        "controller",
        InverseDynamicsController(
            controller_plant,
            kp=np.full(nq, TWIN_KP),
            ki=np.zeros(nq),
            kd=np.full(nv, TWIN_KD),
            has_reference_acceleration=False,
        ),
    )
    desired = builder.AddNamedSystem(
        "desired_state", TrajectorySource(reference, output_derivative_order=1)
    )
    impl = scenario.implementation
    estimated_state, velocity_filter = add_velocity_filter(
        builder, plant.get_state_output_port(), impl.filter_time_constant, nq, nv
    )
    builder.Connect(estimated_state, controller.get_input_port_estimated_state())
    builder.Connect(
        desired.get_output_port(), controller.get_input_port_desired_state()
    )
    torque, zero_order_hold = add_torque_hold(
        builder,
        controller.get_output_port_generalized_force(),
        impl.sample_period,
        nv,
    )
    B = plant.MakeActuationMatrix()
    if not np.array_equal(B, np.eye(nv)):
        to_actuation = builder.AddNamedSystem(
            "generalized_force_to_actuation", MatrixGain(np.linalg.pinv(B))
        )
        builder.Connect(torque, to_actuation.get_input_port())
        torque = to_actuation.get_output_port()
    builder.Connect(torque, plant.get_actuation_input_port())

    diagram = builder.Build()
    diagram.set_name("harness_twin")
    handles = TwinHandles(
        plant=plant,
        controller_plant=controller_plant,
        controller=controller,
        velocity_filter=velocity_filter,
        zero_order_hold=zero_order_hold,
    )
    return diagram, handles


def time_twin(
    scenario: Scenario,
    reference: PiecewisePolynomial,
    q0: np.ndarray,
    duration: float,
) -> dict:
    """Builds the twin once and times one run of it.

    The run starts at q(0) = q0, qdot(0) = 0, the filter at 0 and the hold
    at the controller's force at t = 0, as navtrack's does. The Simulator
    takes the scenario's ``simulation.simulator_config``, and the context
    its accuracy.

    Args:
        scenario: the configuration (see make_twin_diagram).
        reference: q_d(t) (reference_trajectory).
        q0: the start [rad].
        duration: the simulated time [s].

    Returns:
        {"wall_time_s": the wall time of ``AdvanceTo(duration)`` [s],
        "steps": the Simulator's steps, "integrator_steps": its integrator's}.
    """
    diagram, handles = make_twin_diagram(scenario, reference)
    simulator = Simulator(diagram)
    config = scenario.simulation.simulator_config
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    context.SetAccuracy(config.accuracy)
    plant = handles.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, np.asarray(q0, dtype=float))
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    if handles.velocity_filter is not None:
        handles.velocity_filter.set_initial_output_value(
            handles.velocity_filter.GetMyMutableContextFromRoot(context),
            np.zeros(plant.num_velocities()),
        )
    if handles.zero_order_hold is not None:
        controller = handles.controller
        u0 = controller.get_output_port_generalized_force().Eval(
            controller.GetMyContextFromRoot(context)
        )
        handles.zero_order_hold.SetVectorState(
            handles.zero_order_hold.GetMyMutableContextFromRoot(context), u0
        )
    simulator.Initialize()
    gc.collect()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall_time = time.perf_counter() - start
    return {
        "wall_time_s": wall_time,
        "steps": int(simulator.get_num_steps_taken()),
        "integrator_steps": int(simulator.get_integrator().get_num_steps_taken()),
    }


def time_navtrack(scenario: Scenario, duration: float) -> tuple[dict, Result]:
    """One run of navtrack's public entry point.

    Args:
        scenario: the configuration.
        duration: the simulated time [s].

    Returns:
        ({"wall_time_s": the summary's ``wall_time_s`` [s], "steps": None
        (the summary has no step count), "logged_samples": the run's
        distinct logged times, "simulated_s": the summary's ``duration``
        [s], less than `duration` when the run left F}, the Result).

    Raises:
        SimulationError: the run failed.
    """
    gc.collect()
    result = simulate(scenario=scenario, duration=duration)
    summary = result.summary
    return {
        "wall_time_s": float(summary["wall_time_s"]),
        "steps": None,  # summary.json has no step count
        "logged_samples": int(np.unique(result.trajectory.t).size),
        "simulated_s": float(summary["duration"]),
    }, result


def _median(values):
    if any(v is None for v in values):
        return None
    return statistics.median(values)


def run(*, scenario: Scenario, duration: float = 20.0, repeats: int = 3) -> dict:
    """Times navtrack and the twin in each configuration.

    After an untimed warm-up of both sides (WARM_UP_DURATION), each repeat
    runs, for each configuration in turn, navtrack and then the twin on the
    reference of that navtrack run, so both sides of a ratio run under the
    same machine load.

    Args:
        scenario: the scenario as shipped (configurations derives the rest).
        duration: the simulated time of every run [s], > 0.
        repeats: the runs of each side in each configuration, >= 1.

    Returns:
        {"scenario", "duration_s", "repeats", "python", "drake",
        "configurations": {name: {"sample_period_s",
        "filter_time_constant_s", "navtrack_wall_time_s", "twin_wall_time_s"
        (medians [s]), "ratio" (their quotient, navtrack / twin),
        "navtrack_steps" (None: not reported), "navtrack_logged_samples",
        "navtrack_simulated_s", "twin_steps", "twin_integrator_steps"
        (medians), "navtrack_wall_times_s", "twin_wall_times_s" (each
        repeat's)}}}.

    Raises:
        ValueError: `duration` or `repeats` out of range.
        SimulationError: a navtrack run failed.
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration: must be a finite number > 0, got {duration}")
    if repeats < 1:
        raise ValueError(f"repeats: must be at least 1, got {repeats}")
    variants = configurations(scenario)
    warm_up = min(duration, WARM_UP_DURATION)
    for variant in variants.values():
        _, result = time_navtrack(variant, warm_up)
        time_twin(variant, reference_trajectory(result), result.q0, warm_up)
    runs = {name: {"navtrack": [], "twin": []} for name in variants}
    for _ in range(repeats):
        for name, variant in variants.items():
            navtrack, result = time_navtrack(variant, duration)
            reference = reference_trajectory(result)
            twin = time_twin(variant, reference, result.q0, duration)
            runs[name]["navtrack"].append(navtrack)
            runs[name]["twin"].append(twin)

    found = {}
    for name, variant in variants.items():
        navtrack, twin = runs[name]["navtrack"], runs[name]["twin"]
        ours = statistics.median(r["wall_time_s"] for r in navtrack)
        theirs = statistics.median(r["wall_time_s"] for r in twin)
        found[name] = {
            "sample_period_s": variant.implementation.sample_period,
            "filter_time_constant_s": variant.implementation.filter_time_constant,
            "navtrack_wall_time_s": ours,
            "twin_wall_time_s": theirs,
            "ratio": ours / theirs,
            "navtrack_steps": _median([r["steps"] for r in navtrack]),
            "navtrack_logged_samples": _median([r["logged_samples"] for r in navtrack]),
            "navtrack_simulated_s": min(r["simulated_s"] for r in navtrack),
            "twin_steps": _median([r["steps"] for r in twin]),
            "twin_integrator_steps": _median([r["integrator_steps"] for r in twin]),
            "navtrack_wall_times_s": [r["wall_time_s"] for r in navtrack],
            "twin_wall_times_s": [r["wall_time_s"] for r in twin],
        }
    return {
        "scenario": str(SCENARIO.relative_to(MODELS_DIR.parent)),
        "duration_s": float(duration),
        "repeats": int(repeats),
        "python": platform.python_version(),
        "drake": importlib.metadata.version("drake"),
        "configurations": found,
    }


def format_table(results: dict) -> str:
    """The medians of `run`'s results as a small fixed-width table."""
    header = (
        "configuration",
        "navtrack [s]",
        "twin [s]",
        "ratio",
        "navtrack steps",
        "twin steps",
    )
    rows = [header]
    for name, entry in results["configurations"].items():
        steps = entry["navtrack_steps"]
        navtrack_steps = (
            "n/a" if steps is None else f"{steps:g}"
        ) + f" ({entry['navtrack_logged_samples']:g} samples)"
        rows.append(
            (
                name,
                f"{entry['navtrack_wall_time_s']:.3f}",
                f"{entry['twin_wall_time_s']:.3f}",
                f"{entry['ratio']:.2f}",
                navtrack_steps,
                f"{entry['twin_steps']:g}",
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    lines = [
        f"{results['duration_s']:g} s simulated, median of "
        f"{results['repeats']} repeat(s); python {results['python']}, "
        f"drake {results['drake']}"
    ]
    for i, row in enumerate(rows):
        cells = [row[0].ljust(widths[0])]
        for cell, width in zip(row[1:], widths[1:], strict=True):
            cells.append(cell.rjust(width))
        lines.append("  ".join(cells))
        if i == 0:
            lines.append("  ".join("-" * width for width in widths))
    for name, entry in results["configurations"].items():
        if entry["navtrack_simulated_s"] < results["duration_s"]:
            lines.append(
                f"note: {name}: navtrack's run stopped at "
                f"{entry['navtrack_simulated_s']:.6g} s (it left F)"
            )
    return "\n".join(lines)


def _output_problem(output: str) -> str | None:
    """Why `output` cannot be written, in one sentence, or None."""
    path = Path(output)
    if path.is_dir():
        return f"--output: {output} is a folder; give a file name"
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        return f"--output: cannot create the folder {parent}: {reason}"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"--output: the folder {parent} is not writable"
    return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="runs of each side in each configuration; the table gives the "
        "medians (default: %(default)s)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=20.0,
        help="simulated time of every run [s] (default: %(default)s)",
    )
    parser.add_argument(
        "--output",
        default=None,
        help="also write the numbers as JSON to this file (written to a "
        "temporary file, then renamed)",
    )
    args = parser.parse_args(argv)
    problem = None
    if args.repeats < 1:
        problem = f"--repeats: must be at least 1, got {args.repeats}"
    elif not (math.isfinite(args.duration) and args.duration > 0.0):
        problem = f"--duration: must be a finite number > 0, got {args.duration}"
    elif args.output is not None:
        problem = _output_problem(args.output)
    if problem is None:
        try:
            scenario = load_scenario(SCENARIO, check_navigation_function=False)
        except ScenarioError as error:
            problem = str(error)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        results = run(scenario=scenario, duration=args.duration, repeats=args.repeats)
    except SimulationError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(format_table(results))
    if args.output is not None:
        write_json_atomically(results, args.output)
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
