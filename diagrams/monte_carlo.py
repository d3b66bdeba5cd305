"""Monte Carlo over the workspace: start anywhere in F, does the arm avoid and converge?

The paper proves avoidance and tracking "for almost every initial position"
(Theorem 1). This samples initial end-effector positions uniformly in F (the
elbow branch drawn at random among the branches that reach them), starts at
rest with r(0) = nearest, and runs the proposed law and, on the same samples,
the naive law. A model with more joints than task coordinates (the Panda)
is sampled in joint space instead: q(0) uniform within the joint limits,
kept when every factor of Psi is positive (the end effector in F, every
collision sphere clear, every joint inside its limits). With
--end-effector-only, the proposed law also runs with the collision spheres
measured but not avoided (arm.guard_collision_spheres: false).

Far from the path U is flat, and most uniform starts of a many-joint arm sit
on that plateau (kU(0) near k), where a count of exits says little: next to
the exits, monte_carlo_convergence.png shows the time to converge against
the start's distance from the path, ||q(0) - phi(r(0))||.

Runs in parallel on the local cores (one process per core, each building its
diagrams once and resetting the context per sample), or on a Dask cluster
with --dask-scheduler. Finished samples are saved as they come in; after an
interruption (Ctrl-C), --resume continues where the run stopped.

Drake's MonteCarloSimulation / RandomSimulation are not used: they draw the
initial state through each system's SetRandomContext distributions, which
cannot express "uniform in F in task space, then the inverse kinematics", and
they run serially in the Python bindings.

Example:
    python -m diagrams.monte_carlo --scenario models/paper_experiment.yaml \
        --samples 200 --output out/monte_carlo
    python -m diagrams.monte_carlo --scenario models/panda.yaml \
        --samples 200 --end-effector-only --output out/monte_carlo_panda
"""

import argparse
import concurrent.futures
import dataclasses
import functools
import hashlib
import json
import multiprocessing
import multiprocessing.resource_tracker
import os
import signal
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from diagrams.atomic_files import (
    OutputFolderError,
    prepare_output_folder,
    write_json_atomically,
    write_text_atomically,
)
from diagrams.figures import draw_workspace, save_figure
from diagrams.lead_in import NoLeadIn
from diagrams.robot import is_redundant, load_plant, plant_kinematics
from diagrams.run_scenario import (
    REACHED_ERROR,
    ScenarioSimulation,
    SimulationError,
    converged_after,
)
from diagrams.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_from_yaml,
    validate_scenario,
)
from diagrams.validation import (
    SINGULAR_MARGIN,
    SINGULAR_VALUE_MARGIN,
    bounding_half_widths,
    check_arm,
    sphere_clearance_table,
)
from systems import float_kernel
from systems.kinematics import IKError, RobotPoints
from systems.navigation_function import (
    ShapeWorld,
    clearances,
    shape_clearances,
)

CONVERGED_ERROR = (
    REACHED_ERROR  # [rad], "converged": ||q - phi(r)|| below this for good
)
LAWS = ("proposed", "naive")
END_EFFECTOR_ONLY = "end_effector_only"
"""The third law entry (--end-effector-only): the proposed law with
arm.guard_collision_spheres false, the collision spheres measured, not
avoided (the joint limits stay guarded where arm.joint_limits is true)."""
ALL_LAWS = (*LAWS, END_EFFECTOR_ONLY)
PARTIAL_NAME = "monte_carlo.partial.jsonl"
START_MARGIN = 1e-3
"""[m] A start is kept only when every point of the robot is more than this
inside F (in level for each factor, and in Euclidean clearance for the end
effector): q(0) must lie in the interior of F."""


def sample_initial_positions(
    scenario: Scenario, samples: int, seed: int, *, rejected: dict | None = None
) -> list:
    """Initial end-effector positions uniform in F, each with its IK start.

    Rejection sampling over the wall's bounding box in d dimensions; points
    within 1 mm of an obstacle are rejected (q(0) must lie in the interior of
    F), and so are points where the inverse kinematics is not a
    diffeomorphism:
      - two-joint planar arm (``initial.elbow``): within the singular margin
        of the stretched or folded arm; the elbow branch is drawn at random
        (both branches reach every such point of an arm without limits);
      - any other model: where Newton's method from ``initial.joint_guess``
        fails, or ends where sigma_min(J) < 0.01.

    Args:
        rejected: if given, filled with the number of rejected draws by
            reason: "outside_F", "singular", "ik_failed".

    Returns:
        A list of {"index", "initial_end_effector": [...], "elbow"} (elbow
        None for models without the closed form). With collision spheres,
        a start is also rejected unless every sphere is more than 1 mm
        clear of every obstacle (and of the wall where it applies), counted
        as "spheres_not_clear".

    A model with more joints than task coordinates is sampled in joint
    space instead (sample_initial_joints), from the same seed.
    """
    plant = _redundant_plant(scenario)
    if plant is not None:
        return sample_initial_joints(
            scenario, samples, seed, rejected=rejected, plant=plant
        )
    model = check_arm(scenario)
    shapes = not scenario.workspace.spheres_only
    world = (
        scenario.workspace.shape_world()
        if shapes
        else scenario.workspace.sphere_world()
    )
    rng = np.random.default_rng(seed)
    center = np.asarray(world.boundary_center, dtype=float)
    half = (
        bounding_half_widths(world.boundary)
        if shapes
        else np.full(center.size, world.boundary_radius)
    )
    counts = {"outside_F": 0, "singular": 0, "ik_failed": 0}
    spheres = scenario.measured_world()
    if spheres is not None:
        counts["spheres_not_clear"] = 0
        points = RobotPoints(
            model.plant,
            scenario.arm.end_effector_frame,
            spheres.spheres,
            spheres.dimension,
        )
    guess = None
    if model.two_link is None:
        guess = np.asarray(scenario.initial.joint_guess, dtype=float)
    result = []
    while len(result) < samples:
        p = center + rng.uniform(-half, half, center.size)
        clearance = shape_clearances(p, world) if shapes else clearances(p, world)
        if np.min(clearance) <= 1e-3:
            counts["outside_F"] += 1
            continue
        if model.two_link is not None:
            cosine = model.two_link.reach_cosine(p)
            if 1.0 - cosine**2 < SINGULAR_MARGIN**2:
                counts["singular"] += 1
                continue
            elbow = "positive" if rng.random() < 0.5 else "negative"
            if spheres is not None:
                branch = dataclasses.replace(
                    model.two_link, elbow=1 if elbow == "positive" else -1
                )
                q = branch.inverse(p)
        else:
            elbow = None
            try:
                q = model.kinematics.inverse(p, guess)
            except IKError:
                counts["ik_failed"] += 1
                continue
            if model.kinematics.singular_values(q)[-1] < SINGULAR_VALUE_MARGIN:
                counts["singular"] += 1
                continue
        if spheres is not None:
            # every collision sphere clear of every shape (by 1 mm, as p)
            table = sphere_clearance_table(spheres, points, model.plant, q)
            if np.min(table) <= 1e-3:
                counts["spheres_not_clear"] += 1
                continue
        result.append(
            {"index": len(result), "initial_end_effector": p.tolist(), "elbow": elbow}
        )
    if rejected is not None:
        rejected.update(counts)
    return result


def _redundant_plant(scenario: Scenario):
    """The model's plant when it has more joints than task coordinates, else
    None (also when it cannot be loaded: check_arm then says why)."""
    try:
        plant = load_plant(scenario.arm.urdf)
        redundant = is_redundant(scenario, plant_kinematics(scenario, plant))
    except Exception:  # Drake's parser raises RuntimeError or worse
        return None
    return plant if redundant else None


def joint_position_box(plant) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper): the model's position limits, each entry finite.

    Raises:
        ScenarioError: a joint has no finite position limits (naming it).
    """
    lower = np.asarray(plant.GetPositionLowerLimits(), dtype=float)
    upper = np.asarray(plant.GetPositionUpperLimits(), dtype=float)
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        start, count = joint.position_start(), joint.num_positions()
        rows = slice(start, start + count)
        if count and not (
            np.all(np.isfinite(lower[rows]))
            and np.all(np.isfinite(upper[rows]))
            and np.all(lower[rows] < upper[rows])
        ):
            raise ScenarioError(
                f"arm.urdf: joint {joint.name()!r} has no finite position limits; "
                "the Monte Carlo of a model with more joints than task "
                "coordinates draws q(0) uniformly within the joint limits"
            )
    return lower, upper


def sampling_world(scenario: Scenario) -> ShapeWorld:
    """The workspace with every collision sphere, guarded or only measured:
    what a joint-space start must have clear (no influence distance, whose
    saturation does not change a factor's sign)."""
    return scenario.workspace.shape_world(scenario.arm.collision_spheres_of_world())


def _least_levels(world: ShapeWorld):
    """A function of the robot's points (the end effector first) returning
    (the least level of the end effector's factors, that of the spheres',
    inf without spheres) [m], navigation_function.factor_levels."""
    point = np.array([pair.point for pair in world.pairs])
    groups = [np.nonzero(point == 0)[0], np.nonzero(point > 0)[0]]
    arrays = float_kernel.pair_arrays(world)[:-1]
    subsets = [tuple(np.ascontiguousarray(a[g]) for a in arrays) for g in groups]

    def least(points):
        return tuple(
            float_kernel.least_pair_level(points, *subset)[0] if g.size else np.inf
            for g, subset in zip(groups, subsets, strict=True)
        )

    return least


def sample_initial_joints(
    scenario: Scenario,
    samples: int,
    seed: int,
    *,
    rejected: dict | None = None,
    plant=None,
) -> list:
    """Joint positions q(0) uniform within the joint limits, kept where every
    factor of Psi is positive: for a model with more joints than task
    coordinates, whose starts an end-effector position does not determine.

    Each draw is q = uniform(lower, upper) from numpy's default_rng(seed)
    (one vector of nq per draw), kept when, in this order (the first that
    fails names the rejection):
      - every joint is at least ``arm.joint_limit_margin`` (and strictly)
        inside its limits ("joint_limits");
      - the end effector's factors (the wall, each obstacle) are more than
        1 mm in level (factor_levels), and the end effector is more than
        1 mm inside F in Euclidean clearance, as the end-effector sampler's
        rule ("outside_F");
      - every collision sphere's factors are more than 1 mm in level
        ("spheres_not_clear"); the level of a superellipsoid's inflated
        cover is conservative, so the sphere is then clear of the shape;
      - with ``path.lead_in``, no two links closer than 1 mm (SceneGraph,
        diagrams.scene_distance.SelfDistance: "self_collision"), since a
        lead-in must not fold the arm into itself and no factor of Psi
        guards that.
    The spheres count whether they are guarded or only measured: the same
    starts serve the end_effector_only law.

    Args:
        rejected: if given, filled with the number of rejected draws by
            reason: "joint_limits", "outside_F", with collision
            spheres "spheres_not_clear", and with ``path.lead_in`` (for a
            model with collision geometry) "self_collision".
        plant: the model's finalized plant (robot.load_plant), if at hand.

    Returns:
        A list of {"index", "initial_joints": q(0), "initial_end_effector":
        f(q(0)), "elbow": None}.

    Raises:
        ScenarioError: a joint has no finite position limits.
    """
    if plant is None:
        plant = load_plant(scenario.arm.urdf)
    lower, upper = joint_position_box(plant)
    margin = float(scenario.arm.joint_limit_margin)
    world = sampling_world(scenario)
    points = RobotPoints(
        plant, scenario.arm.end_effector_frame, world.spheres, world.dimension
    )
    least_levels = _least_levels(world)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(seed)
    counts = {"joint_limits": 0, "outside_F": 0}
    if world.spheres:
        counts["spheres_not_clear"] = 0
    self_distance = None
    if scenario.path.lead_in:
        from diagrams.scene_distance import SelfDistance

        self_distance = SelfDistance(scenario.arm.urdf)
        if self_distance.num_pairs:
            counts["self_collision"] = 0
        else:
            self_distance = None
    result = []
    while len(result) < samples:
        q = rng.uniform(lower, upper)
        inside = np.minimum(q - lower, upper - q)
        if not (np.all(inside > 0.0) and np.all(inside >= margin)):
            counts["joint_limits"] += 1
            continue
        plant.SetPositions(context, q)
        p = points.positions(context)
        end_effector, spheres = least_levels(p)
        if (
            end_effector <= START_MARGIN
            or np.min(shape_clearances(p[0], world)) <= START_MARGIN
        ):
            counts["outside_F"] += 1
            continue
        if spheres <= START_MARGIN:
            counts["spheres_not_clear"] += 1
            continue
        if self_distance is not None:
            touching = self_distance.distance(q, START_MARGIN)
            if touching is not None and touching["distance"] <= START_MARGIN:
                counts["self_collision"] += 1
                continue
        result.append(
            {
                "index": len(result),
                "initial_joints": q.tolist(),
                "initial_end_effector": p[0].tolist(),
                "elbow": None,
            }
        )
    if rejected is not None:
        rejected.update(counts)
    return result


def time_to_converge(trajectory, summary: dict) -> float | None:
    """First time after which ||q - phi(r)|| stays below CONVERGED_ERROR, or None."""
    if summary["collided"]:
        return None
    return converged_after(trajectory.t, trajectory.tracking_error, CONVERGED_ERROR)


# Each worker process (or Dask worker thread) keeps its simulations: Drake
# leaks memory when diagrams are built in a loop.
_local = threading.local()


def cached_simulation(variant: Scenario) -> ScenarioSimulation:
    """This process's (or Dask worker thread's) ScenarioSimulation of
    `variant`, built on the first call and reused for every later one with
    an equal scenario."""
    cache = getattr(_local, "cache", None)
    if cache is None:
        cache = _local.cache = {}
    key = scenario_digest(variant)
    if key not in cache:
        cache[key] = ScenarioSimulation(variant)
    return cache[key]


def _simulation(scenario: Scenario, law: str, elbow: str) -> ScenarioSimulation:
    if law == END_EFFECTOR_ONLY:
        variant = end_effector_only_scenario(scenario)
        variant.controller.law = "proposed"
    else:
        variant = scenario.copy()
        variant.controller.law = law
    if elbow is not None:  # otherwise Newton from initial.joint_guess
        variant.initial.elbow = elbow
    variant.initial.r0 = "nearest"
    return cached_simulation(variant)


def check_end_effector_only(scenario: Scenario) -> None:
    """Raises ScenarioError (naming --end-effector-only) unless the scenario
    guards collision spheres, the only case in which the end_effector_only
    law differs from the proposed one."""
    if not (scenario.arm.collision_spheres and scenario.arm.guard_collision_spheres):
        raise ScenarioError(
            "--end-effector-only: needs a scenario whose collision spheres are "
            "guarded (arm.collision_spheres given, arm.guard_collision_spheres "
            "true); here the proposed law already guards the end effector only"
        )


def end_effector_only_scenario(scenario: Scenario) -> Scenario:
    """The scenario with arm.guard_collision_spheres false, validated again
    as run_scenario --end-effector-only does (a lambda given as
    controller.start_potential or potential_width is derived for the world
    without the spheres); made once per process (or Dask worker thread) and
    copied.

    Raises:
        ScenarioError: see check_end_effector_only, or the variant is
            invalid (naming the flag).
    """
    check_end_effector_only(scenario)
    cache = getattr(_local, "end_effector_only", None)
    if cache is None:
        cache = _local.end_effector_only = {}
    key = scenario_digest(scenario)
    if key not in cache:
        variant = scenario.copy()
        variant.arm.guard_collision_spheres = False
        with warnings.catch_warnings():
            # the scenario's own warnings were given when it was loaded
            warnings.simplefilter("ignore")
            try:
                validate_scenario(variant, check_navigation_function=False)
            except ScenarioError as error:
                raise ScenarioError(f"--end-effector-only: {error}") from None
        cache[key] = variant
    return cache[key].copy()


def scenario_digest(scenario: Scenario) -> str:
    """A fingerprint of the scenario (its every key, as to_dict gives them)."""
    text = json.dumps(scenario.to_dict(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def sample_laws(end_effector_only: bool = False) -> tuple:
    """The law entries of each sample: LAWS, and END_EFFECTOR_ONLY on request."""
    return ALL_LAWS if end_effector_only else LAWS


def run_sample(
    scenario: Scenario, sample: dict, *, end_effector_only: bool = False
) -> dict:
    """Runs both laws (and, with `end_effector_only`, the end_effector_only
    law) from one start; the monte_carlo.json entry.

    The start is q(0) itself when the sample has "initial_joints", else the
    end effector's position. Each law's entry is its summary.json with
    "time_to_converge", "r0", "initial_tracking_error" (||q(0) - phi(r(0))||,
    the start's distance from the path) and "initial_navigation_value"
    (kU(0)).
    """
    entry = dict(sample)
    joints = sample.get("initial_joints")
    for law in sample_laws(end_effector_only):
        simulation = _simulation(scenario, law, sample["elbow"])
        try:
            if joints is not None:
                result = simulation.run(joints=joints)
            else:
                result = simulation.run(end_effector=sample["initial_end_effector"])
        except (SimulationError, NoLeadIn) as error:
            # Recorded, not raised: one failing start must not end the study.
            entry[law] = {
                "no_lead_in" if isinstance(error, NoLeadIn) else "failed": str(error),
                "collided": False,
                "time_to_converge": None,
                "initial_tracking_error": None,
                "initial_navigation_value": None,
            }
            continue
        summary = dict(result.summary)
        if scenario.path.lead_in:
            # the time to converge of a lead-in run: its error is below the
            # threshold from t = 0, so today's rule would read 0
            summary["time_to_converge"] = summary["reached_path_after"]
        else:
            summary["time_to_converge"] = time_to_converge(result.trajectory, summary)
        summary["r0"] = result.r0
        summary["initial_tracking_error"] = float(result.trajectory.tracking_error[0])
        summary["initial_navigation_value"] = float(result.trajectory.W[0])
        entry[law] = summary
    return entry


def exit_kind(run: dict) -> str | None:
    """What ended a run that left F: "end_effector" (the end effector
    reached the wall or an obstacle), "sphere" (a collision sphere's factor
    reached 0) or "joint_limit"; None for a run that did not."""
    collision = run.get("collision")
    if not run.get("collided") or collision is None:
        return None
    if collision["obstacle"] == "joint_limit":
        return "joint_limit"
    if collision.get("sphere", "end_effector") == "end_effector":
        return "end_effector"
    return "sphere"


def entry_laws(entries: list) -> tuple:
    """The laws the entries hold: LAWS, and END_EFFECTOR_ONLY when run."""
    return sample_laws(bool(entries) and all(END_EFFECTOR_ONLY in e for e in entries))


def totals(entries: list) -> dict:
    """Per law: samples, collisions (every exit), converged, failed; the
    exits by kind (exit_kind): "end_effector_exits", "sphere_exits",
    "joint_limit_exits"; and the link collisions: runs in which a collision
    sphere came within 0 of an obstacle or the wall where it applies
    ("link_collisions_spheres", from min_clearance_spheres, guarded or only
    measured), and runs in which SceneGraph's signed distance between the
    model's collision geometry and the obstacles went below 0
    ("link_collisions_scene", from min_signed_distance_links); None where
    the scenario has no spheres or no such geometry."""
    result = {}
    for law in entry_laws(entries):
        runs = [e[law] for e in entries]
        kinds = [exit_kind(run) for run in runs]
        result[law] = {
            "samples": len(entries),
            "collisions": sum(run["collided"] for run in runs),
            "end_effector_exits": kinds.count("end_effector"),
            "sphere_exits": kinds.count("sphere"),
            "joint_limit_exits": kinds.count("joint_limit"),
            "converged": sum(run["time_to_converge"] is not None for run in runs),
            "failed": sum("failed" in run for run in runs),
            "no_lead_in": sum("no_lead_in" in run for run in runs),
            "link_collisions_spheres": _count_below_zero(runs, _least_sphere_clearance),
            "link_collisions_scene": _count_below_zero(
                runs, lambda run: run.get("min_signed_distance_links")
            ),
        }
    return result


def _least_sphere_clearance(run: dict) -> float | None:
    spheres = run.get("min_clearance_spheres") or []
    values = [
        value
        for sphere in spheres
        for value in [*sphere["obstacles"], sphere["boundary"]]
        if value is not None
    ]
    return min(values) if values else None


def _count_below_zero(runs: list, measure) -> int | None:
    """How many runs have measure(run) < 0; None when no run has a value."""
    values = [
        measure(run) for run in runs if "failed" not in run and "no_lead_in" not in run
    ]
    values = [v for v in values if v is not None]
    if not values:
        return None
    return sum(v < 0.0 for v in values)


def portable_scenario(scenario: Scenario) -> tuple[str, str | None]:
    """What a worker on another host needs: the scenario's YAML and, when its
    model is a file rather than a ``package://`` URL, the file's text.

    A relative or absolute ``arm.urdf`` path is resolved on the client; a
    worker elsewhere may not have that file, so its text travels with the
    task (meshes it references must be reachable as ``package://`` URLs).
    """
    urdf = scenario.arm.urdf
    text = None if "://" in urdf else Path(urdf).read_text()
    return scenario.to_yaml(), text


_worker_models = {}  # model text digest -> this process's copy of the file


def scenario_on_worker(portable: tuple[str, str | None]) -> Scenario:
    """The scenario of portable_scenario(), its model file written locally."""
    text, model = portable
    scenario = scenario_from_yaml(text)
    if model is not None:
        digest = hashlib.sha256(model.encode()).hexdigest()[:16]
        if digest not in _worker_models:
            folder = Path(tempfile.mkdtemp(prefix="navtrack-model-"))
            path = folder / Path(scenario.arm.urdf).name
            path.write_text(model)
            _worker_models[digest] = path
        scenario.arm.urdf = str(_worker_models[digest])
    return scenario


def _dask_task(portable: tuple[str, str | None], task, item: dict) -> dict:
    return task(scenario_on_worker(portable), item)


_worker_scenario = None


def _init_worker(portable: tuple[str, str | None], parent: int) -> None:
    """Runs first in each pool worker; parent is the pid of the process that
    built the pool (given by that process: a worker's own os.getppid() at
    this point may already be its new parent, if the pool's process died
    while this worker imported its modules)."""
    global _worker_scenario
    _watch_parent(parent)
    _worker_scenario = scenario_on_worker(portable)
    # Ctrl-C reaches the whole process group: the parent stops the pool and
    # reports; the workers stay quiet instead of each printing a traceback.
    # A worker is born with SIGINT blocked (see _run_local).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


PARENT_POLL_S = 1.0
"""How often a pool worker checks that the process that started it lives."""


def _watch_parent(parent: int) -> None:
    """Ends this worker when its parent is gone.

    A parent killed outright (SIGKILL, SIGTERM, a crash) cannot stop its
    pool, and a worker in the middle of a long simulation would otherwise run
    on, orphaned, until it finishes: a daemon thread checks the parent's pid
    and exits the process when it differs from parent (the worker was
    re-parented), at once if it already does.
    """

    def watch():
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


def _pool_task(task, item: dict) -> dict:
    return task(_worker_scenario, item)


def require_dask() -> None:
    """Raises ScenarioError (naming --dask-scheduler) without dask.distributed."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise ScenarioError(
            "--dask-scheduler: needs dask.distributed (pip install 'navtrack[cluster]')"
        ) from None


def run_tasks(
    scenario: Scenario,
    items: list,
    *,
    task,
    workers: int | None = None,
    dask_scheduler: str | None = None,
):
    """Yields task(scenario, item) for each item, in completion order, from a
    pool of local processes or from a Dask cluster.

    Args:
        task: a module-level function (workers import it by name), called
            in a worker as task(scenario, item); each worker receives the
            scenario once (portable_scenario) and keeps it.
        items: picklable task arguments (dicts of plain data).
        workers: local processes, default one per core; 1 runs in this
            process.
        dask_scheduler: the address of a Dask scheduler to run on instead.

    Closing the generator (or an exception, Ctrl-C included, while it
    yields) stops the pool or cancels the cluster's futures.
    """
    if dask_scheduler is not None:
        yield from _run_dask(scenario, items, dask_scheduler, task)
    else:
        yield from _run_local(scenario, items, workers or os.cpu_count() or 1, task)


def _sample_task(
    scenario: Scenario, sample: dict, *, end_effector_only: bool = False
) -> dict:
    # run_sample looked up when called, so a test may replace it.
    if end_effector_only:
        return run_sample(scenario, sample, end_effector_only=True)
    return run_sample(scenario, sample)


class WorkerDied(RuntimeError):
    """A pool worker process ended while it ran a task (a crash in native
    code or the system running out of memory); the pool cannot go on."""


def _run_local(scenario, pending, workers, task):
    """Yields finished entries, in completion order, from a process pool.

    Raises:
        WorkerDied: a worker process died; the entries yielded so far are
            all that finished.
    """
    if workers == 1:
        for item in pending:
            yield task(scenario, item)
        return
    others = set(multiprocessing.active_children())
    # While the pool is built, SIGINT is blocked in this thread, and a spawned
    # worker inherits the mask across fork and exec: it cannot die of a
    # Ctrl-C while it imports drake (its initializer then ignores SIGINT and
    # unblocks it). Other threads of this process (drake's, the BLAS's) do
    # not block it, so a Ctrl-C can still arrive: a handler only notes it,
    # and it is raised once the build is done, inside the try that stops the
    # pool; an interruption in the middle of starting a worker could leave
    # one that nothing stops. The resource tracker unblocks SIGINT when it
    # starts, which would leave the later workers unprotected: it is started
    # first.
    multiprocessing.resource_tracker.ensure_running()
    interrupted = []
    pool, processes = None, set()
    try:
        handler = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            pool = concurrent.futures.ProcessPoolExecutor(
                workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker,
                initargs=(portable_scenario(scenario), os.getpid()),
            )
            run = functools.partial(_pool_task, task)
            futures = [pool.submit(run, item) for item in pending]
            processes = set(multiprocessing.active_children()) - others
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
            signal.signal(signal.SIGINT, handler)
        if interrupted:
            _deliver_interrupt(handler)
        for future in concurrent.futures.as_completed(futures):
            try:
                yield future.result()
            except concurrent.futures.process.BrokenProcessPool:
                raise WorkerDied(_death_message(processes)) from None
    finally:
        # Done, failed, or interrupted (Ctrl-C, the generator closed): no
        # worker outlives the run, even one in the middle of a long task.
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
            alive = processes | (set(multiprocessing.active_children()) - others)
            for process in alive:
                process.terminate()
            for process in alive:
                process.join(timeout=10.0)
                if process.exitcode is None:
                    process.kill()
                    process.join()
            pool.shutdown(wait=True)


def _deliver_interrupt(handler) -> None:
    """Acts on a SIGINT noted while the pool was built as the disposition
    that was in force would have: nothing if SIGINT was ignored (a process
    started in the background honours that), the handler's own action if it
    was a Python handler (KeyboardInterrupt for Python's default one), and
    KeyboardInterrupt otherwise."""
    if handler == signal.SIG_IGN:
        return
    if callable(handler):
        handler(signal.SIGINT, None)
        return
    raise KeyboardInterrupt


def _death_message(processes) -> str:
    """What ended the pool: the exit status of the workers that died."""
    for process in processes:
        process.join(timeout=1.0)
    codes = sorted({p.exitcode for p in processes if p.exitcode not in (None, 0)})
    if len(codes) > 1:
        # The executor terminates the other workers once one has died.
        codes = [code for code in codes if code != -signal.SIGTERM]
    if not codes:
        return (
            "a worker process ended in the middle of a run without an error "
            "status (its set-up failed: see the lines above, or something "
            "stopped it); the pool cannot go on"
        )
    how = ", ".join(
        f"was killed by {signal.Signals(-code).name}"
        if code < 0
        else f"exited with status {code}"
        for code in codes
    )
    return (
        f"a worker process {how} in the middle of a run (a crash in native "
        "code, or the machine ran out of memory); the pool cannot go on"
    )


def _run_dask(scenario, pending, address, task):
    """Yields finished entries from a Dask cluster at `address`."""
    from dask.distributed import Client, as_completed

    with Client(address) as client:
        # A list: scatter would send the pair's two items separately.
        [remote] = client.scatter([portable_scenario(scenario)], broadcast=True)
        futures = [
            client.submit(_dask_task, remote, task, item, pure=False)
            for item in pending
        ]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BaseException:
            client.cancel(futures)
            raise


def code_digest() -> str:
    """A fingerprint of the code that computes a run (systems/, diagrams/)."""
    digest = hashlib.sha256()
    for package in ("systems", "diagrams"):
        folder = Path(__file__).resolve().parent.parent / package
        for source in sorted(folder.glob("*.py")):
            digest.update(source.name.encode())
            digest.update(source.read_bytes())
    return digest.hexdigest()[:16]


def _header(
    scenario: Scenario, samples: int, seed: int, end_effector_only: bool = False
) -> dict:
    return {
        "scenario_digest": scenario_digest(scenario),
        "code_digest": code_digest(),
        "converged_error": CONVERGED_ERROR,
        "samples": samples,
        "seed": seed,
        "end_effector_only": bool(end_effector_only),
    }


def partial_entries(path: Path, header: dict, differs: str) -> list[dict]:
    """The entries after the header of a partial file written by the same run
    (a line cut short when the run was killed is skipped); [] when there is
    no file.

    Args:
        differs: what differs when the header does not match, for the message.

    Raises:
        ScenarioError: naming --resume, the header differs or is unreadable.
    """
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    try:
        same = bool(lines) and json.loads(lines[0]) == header
    except json.JSONDecodeError:
        same = False
    if not same:
        raise ScenarioError(
            f"--resume: {path} belongs to a different {differs} differ); remove "
            "it or run without --resume"
        )
    entries = []
    for line in lines[1:]:
        try:
            entries.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut short when the run was killed
    return entries


def _read_partial(path: Path, header: dict) -> dict:
    """Finished entries by index from a partial file written by the same run.

    Raises:
        ScenarioError: the file is from a different run (scenario, code,
            samples or seed) or its header is unreadable.
    """
    differs = "run (the scenario, the code, --samples, --seed or --end-effector-only"
    return {e["index"]: e for e in partial_entries(path, header, differs)}


def _start_partial(path: Path, header: dict, finished: dict) -> None:
    """(Re)writes the partial file: the header and each finished entry once.

    Rewriting drops a line that a killed run left cut short, so entries
    appended after it stay readable.
    """
    lines = [json.dumps(header)] + [json.dumps(finished[i]) for i in sorted(finished)]
    write_text_atomically("\n".join(lines) + "\n", path)


def run(
    *,
    scenario: Scenario,
    samples: int,
    output_dir: Path,
    seed: int = 0,
    workers: int | None = None,
    dask_scheduler: str | None = None,
    resume: bool = False,
    progress=None,
    end_effector_only: bool = False,
) -> dict:
    """Runs the Monte Carlo study and writes monte_carlo.json, monte_carlo.png
    and monte_carlo_convergence.png.

    Args:
        scenario: the scenario; its initial position, elbow and r0 are replaced
            by the samples (r0 = nearest).
        samples: number of initial positions (joint positions for a model
            with more joints than task coordinates).
        output_dir: where the results go.
        seed: seed of the sampler; the same seed gives the same samples and
            results on any number of workers or on a cluster.
        workers: local processes, default one per core.
        dask_scheduler: address of a Dask scheduler to run on instead.
        resume: continue from the finished samples of an interrupted run.
        progress: called as progress(done, total, entry, eta_seconds).
        end_effector_only: also run the END_EFFECTOR_ONLY law on every
            sample (a scenario with guarded collision spheres only).

    Returns:
        The content of monte_carlo.json.

    Raises:
        ScenarioError: `end_effector_only` for a scenario without guarded
            collision spheres, or a joint without finite limits (joint-space
            sampling).
    """
    if dask_scheduler is not None:
        require_dask()
    task = _sample_task
    if end_effector_only:
        end_effector_only_scenario(scenario)  # fails here, not in a worker
        task = functools.partial(_sample_task, end_effector_only=True)
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    partial_path = output_dir / PARTIAL_NAME
    header = _header(scenario, samples, seed, end_effector_only)
    finished = _read_partial(partial_path, header) if resume else {}
    rejected = {}
    all_samples = sample_initial_positions(scenario, samples, seed, rejected=rejected)
    pending = [s for s in all_samples if s["index"] not in finished]
    stream = run_tasks(
        scenario,
        pending,
        task=task,
        workers=workers,
        dask_scheduler=dask_scheduler,
    )
    _start_partial(partial_path, header, finished)
    start = time.perf_counter()
    try:
        with open(partial_path, "a") as partial:
            for count, entry in enumerate(stream, start=1):
                partial.write(json.dumps(entry) + "\n")
                partial.flush()
                os.fsync(partial.fileno())
                finished[entry["index"]] = entry
                if progress is not None:
                    elapsed = time.perf_counter() - start
                    eta = elapsed / count * (len(pending) - count)
                    progress(len(finished), samples, entry, eta)
    finally:
        stream.close()  # stops the pool or cancels the cluster's futures
    entries = [finished[i] for i in range(samples)]
    result = {
        "scenario": scenario.to_dict(),
        "seed": seed,
        "samples": entries,
        "totals": totals(entries),
        "rejected_draws": rejected,
    }
    write_json_atomically(result, output_dir / "monte_carlo.json")
    save_figure(figure_monte_carlo(scenario, result), output_dir / "monte_carlo.png")
    save_figure(
        figure_convergence(scenario, result),
        output_dir / "monte_carlo_convergence.png",
    )
    partial_path.unlink()
    return result


def figure_monte_carlo(scenario: Scenario, result: dict):
    """The workspace with each start coloured by the proposed law's time to converge.

    Circles: elbow positive, triangles: elbow negative; grey: did not converge
    within the duration; red crosses: the naive law left F from there; black
    crosses: the proposed law left F (none are expected); orange plus signs:
    the end_effector_only law left F, where it was run. A joint-space start
    is drawn at its end effector's position f(q(0)).
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.5, 7.5))
    ax = fig.add_subplot()
    draw_workspace(ax, scenario)
    entries = result["samples"]
    duration = scenario.simulation.duration
    norm = Normalize(0.0, duration)
    cmap = colormaps["viridis"]
    # A 3-D workspace is drawn as its X-Y projection.
    for elbow, marker, label in (
        ("positive", "o", "start, elbow positive"),
        ("negative", "^", "start, elbow negative"),
        (None, "o", "start"),
    ):
        chosen = [e for e in entries if e["elbow"] == elbow]
        if not chosen:
            continue
        xy = np.array([e["initial_end_effector"] for e in chosen])[:, :2]
        times = [e["proposed"]["time_to_converge"] for e in chosen]
        colors = ["0.55" if t is None else cmap(norm(t)) for t in times]
        ax.scatter(
            *xy.T,
            c=colors,
            marker=marker,
            s=22,
            edgecolors="k",
            linewidths=0.3,
            zorder=4,
            label=label,
        )
    for law, color, marker, label in (
        ("naive", "C3", "x", "naive law leaves F"),
        ("proposed", "k", "x", "proposed law leaves F"),
        (END_EFFECTOR_ONLY, "C1", "+", "end-effector-only law leaves F"),
    ):
        hits = np.array(
            [
                e["initial_end_effector"][:2]
                for e in entries
                if law in e and e[law]["collided"]
            ]
        )
        if hits.size:
            ax.scatter(
                *hits.T,
                marker=marker,
                color=color,
                s=40,
                linewidths=1.2,
                zorder=5,
                label=f"{label} ({len(hits)})",
            )
    colorbar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.8)
    colorbar.set_label(
        f"proposed: time to stay below {CONVERGED_ERROR:g} rad [s] "
        f"(grey: not within {duration:g} s)"
    )
    t = result["totals"]
    ax.set_title(
        f"{t['proposed']['samples']} starts: proposed {t['proposed']['collisions']} "
        f"collisions, {t['proposed']['converged']} converged; naive "
        f"{t['naive']['collisions']} collisions"
    )
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    return fig


LAW_COLORS = {"proposed": "C0", "naive": "C3", END_EFFECTOR_ONLY: "C1"}


def figure_convergence(scenario: Scenario, result: dict):
    """Time to converge against the start's distance from the path, per law.

    Each run that converged is a dot at (||q(0) - phi(r(0))||, the time after
    which ||q - phi(r)|| stays below CONVERGED_ERROR); each run that did not
    within the duration is an open triangle on the line at the duration,
    each exit a cross above it, counted in the legend. Far from the path U
    is flat (kU(0) near k), and the time to converge shows how long a start
    on that plateau takes to come off it.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.5, 6.0))
    ax = fig.add_subplot()
    entries = result["samples"]
    duration = scenario.simulation.duration
    top, exit_row = 1.04 * duration, 1.09 * duration
    for law in entry_laws(entries):
        runs = [
            e[law] for e in entries if e[law].get("initial_tracking_error") is not None
        ]
        color = LAW_COLORS[law]
        converged = [r for r in runs if r["time_to_converge"] is not None]
        exits = [r for r in runs if r["collided"]]
        never = [r for r in runs if r["time_to_converge"] is None and not r["collided"]]
        label = law.replace("_", " ")
        ax.scatter(
            [r["initial_tracking_error"] for r in converged],
            [r["time_to_converge"] for r in converged],
            s=18,
            color=color,
            alpha=0.8,
            label=f"{label}: {len(converged)} converged",
        )
        ax.scatter(
            [r["initial_tracking_error"] for r in never],
            [top] * len(never),
            s=26,
            marker="^",
            facecolors="none",
            edgecolors=color,
            label=f"{label}: {len(never)} not within {duration:g} s",
        )
        if exits:
            ax.scatter(
                [r["initial_tracking_error"] for r in exits],
                [exit_row] * len(exits),
                s=30,
                marker="x",
                color=color,
                label=f"{label}: {len(exits)} left F",
            )
    failed = {
        law: sum("failed" in e[law] for e in entries) for law in entry_laws(entries)
    }
    ax.axhline(duration, color="0.5", linestyle="--", linewidth=0.8)
    ax.set_ylim(0.0, 1.14 * duration)
    ax.set_xlim(left=0.0)
    ax.set_xlabel("the start's distance from the path ||q(0) - phi(r(0))|| [rad]")
    ax.set_ylabel(f"time to stay below {CONVERGED_ERROR:g} rad [s]")
    note = ", ".join(f"{law} {n} failed" for law, n in failed.items() if n)
    ax.set_title(
        f"{len(entries)} starts, r(0) nearest, {duration:g} s each"
        + (f" ({note})" if note else "")
    )
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    ax.grid(True, alpha=0.3)
    return fig


def _describe_run(run: dict, *, left: str = "left F") -> str:
    """One law's outcome for a progress line ("ok", "failed", "left F by
    sphere 12", ...), without square brackets (a test counts them)."""
    if "failed" in run:
        return "failed"
    kind = exit_kind(run)
    if kind is None:
        return "ok"
    collision = run["collision"]
    if kind == "joint_limit":
        return f"{left} at the {collision['limit']} limit of {collision['joint']}"
    if kind == "sphere":
        return f"{left} by sphere {collision['sphere']}"
    return left


def _print_progress(done, total, entry, eta):
    p, n = entry["proposed"], entry["naive"]
    converge = p["time_to_converge"]
    x0 = ", ".join(f"{x:.3f}" for x in entry["initial_end_effector"])
    elbow = f" {entry['elbow']:>8}" if entry["elbow"] else ""
    start = f"x0 = ({x0}){elbow}"
    if "initial_joints" in entry:
        distance = p.get("initial_tracking_error")
        far = "" if distance is None else f", {distance:.2f} rad from the path"
        start = f"q0 at x0 = ({x0}){far}"
    third = ""
    if END_EFFECTOR_ONLY in entry:
        e = entry[END_EFFECTOR_ONLY]
        third = f"; end-effector only {_describe_run(e)}"
    proposed = _describe_run(p, left="COLLIDED")
    print(
        f"[{done}/{total}] {start}: proposed {proposed}, converged "
        f"{'never' if converge is None else f'at {converge:.1f} s'}; naive "
        f"{_describe_run(n)}{third}; about {eta / 60:.1f} min left",
        flush=True,
    )


def format_totals(result: dict) -> str:
    """The totals of each law, one line each, and the rejected draws."""
    lines = []
    width = max(9, *(len(law) for law in result["totals"]))
    for law, t in result["totals"].items():
        lines.append(
            f"{law:>{width}}: {t['samples']} samples, {t['collisions']} collisions "
            f"({t['collisions'] / t['samples']:.1%}{_exits(t)}), {t['converged']} "
            f"converged ({t['converged'] / t['samples']:.1%})"
            + (f", {t['failed']} failed" if t["failed"] else "")
            + (f", {t['no_lead_in']} with no lead-in" if t.get("no_lead_in") else "")
            + _link_collisions(t)
        )
    rejected = result.get("rejected_draws") or {}
    if rejected:
        accepted = len(result["samples"])
        draws = accepted + sum(rejected.values())
        reasons = ", ".join(f"{n} {reason}" for reason, n in rejected.items())
        lines.append(
            f"draws: {draws} for {accepted} starts "
            f"({draws / accepted:.2f} per start); rejected: {reasons}"
        )
    return "\n".join(lines)


def _exits(t: dict) -> str:
    """': N by the end effector, M by a sphere, K at a joint limit' for the
    exits that were not all the end effector's."""
    if "end_effector_exits" not in t or t["end_effector_exits"] == t["collisions"]:
        return ""
    return (
        f": {t['end_effector_exits']} by the end effector, {t['sphere_exits']} "
        f"by a sphere, {t['joint_limit_exits']} at a joint limit"
    )


def _link_collisions(t: dict) -> str:
    """', N link collisions by the spheres, M by SceneGraph' where measured."""
    parts = []
    if t.get("link_collisions_spheres") is not None:
        parts.append(f"{t['link_collisions_spheres']} by the spheres")
    if t.get("link_collisions_scene") is not None:
        parts.append(f"{t['link_collisions_scene']} by SceneGraph")
    return f"; link collisions: {', '.join(parts)}" if parts else ""


def add_pool_options(parser: argparse.ArgumentParser) -> None:
    """--workers and --dask-scheduler, where run_tasks runs (check_pool_options
    checks them)."""
    parser.add_argument(
        "--workers", type=int, default=None, help="local processes (default: cores)"
    )
    parser.add_argument(
        "--dask-scheduler", default=None, help="run on the Dask scheduler at ADDRESS"
    )


def check_pool_options(args: argparse.Namespace) -> None:
    """Raises ScenarioError, naming the flag, for the options of
    add_pool_options that cannot work."""
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
    if args.dask_scheduler is not None:
        require_dask()


def add_simulation_options(parser: argparse.ArgumentParser) -> None:
    """--duration, --accuracy, --max-step, --continuous and --lead-in, the overrides of
    a study's simulation settings (apply_simulation_options applies them)."""
    parser.add_argument(
        "--duration", type=float, default=None, help="override simulation.duration [s]"
    )
    parser.add_argument(
        "--accuracy",
        type=float,
        default=None,
        help="override simulation.simulator_config.accuracy (error control)",
    )
    parser.add_argument(
        "--max-step",
        type=float,
        default=None,
        help="override simulation.simulator_config.max_step_size [s]",
    )
    parser.add_argument(
        "--continuous",
        action="store_true",
        help="drop the scenario's velocity filter and zero-order hold (the "
        "analysis configuration)",
    )
    parser.add_argument(
        "--lead-in",
        action="store_true",
        help="set path.lead_in: each run's path starts where the robot stands "
        "and joins the scenario's path C^2 (diagrams/lead_in.py); a start with "
        "no lead-in counts as no_lead_in",
    )


def apply_simulation_options(scenario: Scenario, args: argparse.Namespace) -> None:
    """Applies the options of add_simulation_options to `scenario` in place.

    Raises:
        ScenarioError: a value out of range, naming its flag.
    """
    if args.duration is not None:
        if not args.duration > 0:
            raise ScenarioError(f"--duration: must be > 0, got {args.duration}")
        scenario.simulation.duration = args.duration
    config = scenario.simulation.simulator_config
    for flag, value, name in (
        ("--accuracy", args.accuracy, "accuracy"),
        ("--max-step", args.max_step, "max_step_size"),
    ):
        if value is not None:
            if not 0 < value < float("inf"):
                raise ScenarioError(f"{flag}: must be a finite number > 0, got {value}")
            setattr(config, name, value)
    if args.continuous:
        scenario.implementation.filter_time_constant = 0.0
        scenario.implementation.sample_period = 0.0
    if getattr(args, "lead_in", False) and not scenario.path.lead_in:
        scenario.path.lead_in = True
        validate_scenario(scenario, check_navigation_function=False)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", required=True, help="scenario YAML file")
    parser.add_argument("--samples", type=int, required=True, help="number of samples")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampler")
    add_pool_options(parser)
    add_simulation_options(parser)
    parser.add_argument(
        "--resume", action="store_true", help="continue an interrupted run in --output"
    )
    parser.add_argument(
        "--end-effector-only",
        action="store_true",
        help="also run the proposed law with the collision spheres measured, not "
        "avoided (arm.guard_collision_spheres: false), on the same starts: the "
        "law entry end_effector_only (scenarios with guarded collision spheres)",
    )
    parser.add_argument("--output", required=True, help="folder for the results")
    args = parser.parse_args(argv)
    args.started = time.time()
    try:
        return _main(args)
    except KeyboardInterrupt:
        print(f"\n{_interrupted_message(args)}", file=sys.stderr)
        return 130


def _interrupted_message(args) -> str:
    """What a Ctrl-C left on disk, for any moment of a run."""
    return f"interrupted: {_saved_message(args)}"


def _saved_message(args) -> str:
    """What a run that ended early left on disk, for any moment of it."""
    output = Path(args.output)
    partial = output / PARTIAL_NAME
    if partial.exists():
        done = 0
        try:
            lines = partial.read_text().splitlines()[1:]
        except OSError:
            lines = []
        for line in lines:
            try:
                json.loads(line)
                done += 1
            except json.JSONDecodeError:
                pass  # a line cut short by the interruption
        return (
            f"{done} of {args.samples} samples are saved in {partial}; "
            "run the same command with --resume to continue"
        )
    result = output / "monte_carlo.json"
    if result.exists() and result.stat().st_mtime >= args.started:
        return f"the results in {result} were already complete"
    return "no sample had finished: nothing is saved"


def _main(args) -> int:
    try:
        scenario = load_scenario(args.scenario)
        if args.samples < 1:
            raise ScenarioError(f"--samples: must be >= 1, got {args.samples}")
        if args.seed < 0:
            raise ScenarioError(f"--seed: must be >= 0, got {args.seed}")
        check_pool_options(args)
        if args.end_effector_only:
            check_end_effector_only(scenario)
        apply_simulation_options(scenario, args)
        prepare_output_folder(args.output)
        if args.resume:
            _read_partial(
                Path(args.output) / PARTIAL_NAME,
                _header(scenario, args.samples, args.seed, args.end_effector_only),
            )
    except (ScenarioError, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        result = run(
            scenario=scenario,
            samples=args.samples,
            output_dir=Path(args.output),
            seed=args.seed,
            workers=args.workers,
            dask_scheduler=args.dask_scheduler,
            resume=args.resume,
            progress=_print_progress,
            end_effector_only=args.end_effector_only,
        )
    except WorkerDied as error:
        print(f"error: {error}; {_saved_message(args)}", file=sys.stderr)
        return 1
    except (ScenarioError, OSError, RuntimeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2 if isinstance(error, ScenarioError) else 1
    print(format_totals(result))
    print(
        f"wrote {Path(args.output) / 'monte_carlo.json'}, monte_carlo.png and "
        "monte_carlo_convergence.png"
    )
    # The results are complete: a Ctrl-C from here on, while the interpreter
    # shuts down, would otherwise kill it by the signal without a word.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return 0


if __name__ == "__main__":
    # Run as `python -m`, this file is the module __main__, whose functions
    # Dask's serializer sends by value with this module's globals, the
    # thread-local cache of simulations among them, which cannot be pickled.
    # The importable module's main submits its own functions, which a worker
    # imports by name.
    from diagrams.monte_carlo import main as module_main

    sys.exit(module_main())
