"""How lambda, the number of collision spheres and the influence distance
decide whether the whole-arm run converges.

Psi is a product with a factor per (point, shape) pair. Every factor added
makes Psi smaller near the path, so with the paper's factors one lambda
cannot serve every sphere count: a lambda that leaves the end-effector-only
arm well behaved puts the many-sphere arm on the plateau U = 1 (r frozen,
the pull proportional to 1 - U), and a lambda large enough to move it makes
the barriers thin (U stays small until a point is very close to a shape, so
the clearance can vanish and the integrator may stall). With
``controller.influence_distance`` a factor is 1 beyond that distance of its
shape, and only the shapes near a point enter Psi.

For each number of spheres (an evenly spread subset of the scenario's
``arm.collision_spheres``; 0 is the end effector alone) and each lambda,
stated as ``controller.potential_width`` w (the geometric mean of
Psi^(1/kappa) along the path is w^2), with and without the influence
distance, one run of the proposed law from the scenario's start records the
resolved lambda, kU(0), the time after which ||q - phi(r)|| stays below
1e-3, the least clearance of the end effector and of the spheres, and
SceneGraph's least signed distance between the links and the obstacles.

Example:
    python -m diagrams.lambda_study --output out/lambda_study
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from diagrams.atomic_files import (
    OutputFolderError,
    prepare_output_folder,
    write_json_atomically,
    write_text_atomically,
)
from diagrams.monte_carlo import add_pool_options, check_pool_options, run_tasks
from diagrams.monte_carlo import time_to_converge as converge_time
from diagrams.run_scenario import SimulationError, simulate
from diagrams.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    validate_scenario,
)

STUDY_SCENARIO = (
    Path(__file__).resolve().parents[1] / "models" / "spatial_arm_links.yaml"
)
SPHERE_COUNTS = (0, 3, 7, 21)
WIDTHS = (0.5, 0.6541, 1.0)
INFLUENCE = (None, 0.05)


def sphere_subset(count: int, available: int) -> list[int]:
    """`count` indices spread evenly over range(available) (all if count >=
    available)."""
    if count >= available:
        return list(range(available))
    if count == 0:
        return []
    return sorted({int(round(x)) for x in np.linspace(0, available - 1, count)})


def variant(
    scenario: Scenario, *, spheres: int, width: float, influence: float | None
) -> Scenario:
    """The scenario with `spheres` of its collision spheres guarded, lambda
    from potential_width `width`, and the influence distance; checked
    (lambda resolved). With 0 spheres every sphere is measured, not guarded
    (the end effector alone); otherwise the guarded ones are measured, and
    SceneGraph measures the whole links."""
    result = scenario.copy()
    chosen = sphere_subset(spheres, len(scenario.arm.collision_spheres))
    result.arm.collision_spheres = [scenario.arm.collision_spheres[i] for i in chosen]
    result.arm.guard_collision_spheres = spheres > 0
    if spheres == 0:
        result.arm.collision_spheres = list(scenario.arm.collision_spheres)
    result.controller.potential_width = width
    result.controller.start_potential = None
    result.controller.influence_distance = influence
    validate_scenario(result, check_navigation_function=False)
    return result


def run_case(scenario: Scenario, case: dict) -> dict:
    """One study run; the study.json entry."""
    import warnings

    # a case on the plateau warns (PlateauWarning); the table says so
    warnings.simplefilter("ignore")
    entry = dict(case)
    try:
        trial = variant(
            scenario,
            spheres=case["spheres"],
            width=case["width"],
            influence=case["influence"],
        )
    except ScenarioError as error:
        entry["failed"] = f"invalid: {error}"
        return entry
    entry["lambda"] = trial.controller.lambda_
    try:
        result = simulate(scenario=trial, controller="proposed")
    except SimulationError as error:
        entry["failed"] = str(error).split(";")[0]
        return entry
    summary = result.summary
    spheres = [
        value
        for sphere in summary["min_clearance_spheres"]
        for value in [*sphere["obstacles"], sphere["boundary"]]
        if value is not None
    ]
    clearance = summary["min_clearance"]
    entry.update(
        W0=float(result.trajectory.W[0]),
        time_to_converge=converge_time(result.trajectory, summary),
        final_tracking_error=summary["final_tracking_error"],
        collided=summary["collided"],
        end_effector_clearance=min([clearance["boundary"], *clearance["obstacles"]]),
        sphere_clearance=min(spheres) if spheres else None,
        link_distance=summary["min_signed_distance_links"],
        max_abs_torque=max(summary["max_abs_torque"]),
    )
    return entry


def run(
    *,
    scenario: Scenario,
    counts=SPHERE_COUNTS,
    widths=WIDTHS,
    influences=INFLUENCE,
    workers: int | None = None,
    dask_scheduler: str | None = None,
) -> dict:
    """Every (spheres, width, influence) case; returns {"cases": [...]}, in
    the order of the cases, and prints nothing."""
    cases = [
        {"index": i, "spheres": n, "width": w, "influence": d}
        for i, (d, n, w) in enumerate(
            (d, n, w) for d in influences for n in counts for w in widths
        )
    ]
    entries = list(
        run_tasks(
            scenario,
            cases,
            task=run_case,
            workers=workers,
            dask_scheduler=dask_scheduler,
        )
    )
    entries.sort(key=lambda entry: entry["index"])
    return {"scenario_duration": scenario.simulation.duration, "cases": entries}


def _number(value, digits=3) -> str:
    if value is None:
        return "–"
    return f"{value:.{digits}g}"


def format_table(result: dict) -> str:
    """The study as a markdown table."""
    lines = [
        "| influence [m] | spheres | w [rad] | lambda | kU(0) | converged [s] | "
        "error at end [rad] | end effector [m] | spheres [m] | SceneGraph [m] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in result["cases"]:
        head = (
            f"| {_number(e['influence'])} | {e['spheres']} | {e['width']:g} | "
            f"{_number(e.get('lambda'))} |"
        )
        if "failed" in e:
            lines.append(f"{head} failed: {e['failed'][:70]} |||||||")
            continue
        converged = e["time_to_converge"]
        lines.append(
            f"{head} {e['W0']:.6g} | "
            f"{'never' if converged is None else f'{converged:.2f}'} | "
            f"{e['final_tracking_error']:.2g} | {e['end_effector_clearance']:.3g} | "
            f"{_number(e['sphere_clearance'])} | {_number(e['link_distance'])} |"
        )
    return "\n".join(lines)


def _floats(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be comma-separated numbers, got {text!r}"
        ) from None
    if not values or not all(v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"must be positive numbers, got {text!r}")
    return values


def _counts(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be comma-separated integers, got {text!r}"
        ) from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"must be integers >= 0, got {text!r}")
    return values


def _influences(text: str) -> list[float | None]:
    values = []
    for x in text.split(","):
        if x.strip() == "none":
            values.append(None)
        else:
            values += _floats(x)
    return values


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--scenario",
        default=str(STUDY_SCENARIO),
        help="the robot with collision spheres (default: "
        "models/spatial_arm_links.yaml)",
    )
    parser.add_argument(
        "--spheres",
        type=_counts,
        default=list(SPHERE_COUNTS),
        help="comma-separated numbers of guarded spheres (0: the end effector alone)",
    )
    parser.add_argument(
        "--widths",
        type=_floats,
        default=list(WIDTHS),
        help="comma-separated controller.potential_width values [rad]",
    )
    parser.add_argument(
        "--influences",
        type=_influences,
        default=list(INFLUENCE),
        help="comma-separated controller.influence_distance values [m], 'none' "
        "for the paper's factors",
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="override simulation.duration"
    )
    add_pool_options(parser)
    parser.add_argument("--output", required=True, help="folder for the results")
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, check_navigation_function=False)
        if not scenario.arm.collision_spheres:
            raise ScenarioError(f"{args.scenario}: has no arm.collision_spheres")
        if args.duration is not None:
            if not args.duration > 0:
                raise ScenarioError(f"--duration: must be > 0, got {args.duration}")
            scenario.simulation.duration = args.duration
        check_pool_options(args)
        output = prepare_output_folder(args.output)
    except (ScenarioError, OutputFolderError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        result = run(
            scenario=scenario,
            counts=args.spheres,
            widths=args.widths,
            influences=args.influences,
            workers=args.workers,
            dask_scheduler=args.dask_scheduler,
        )
    except KeyboardInterrupt:
        print("\ninterrupted: nothing is saved", file=sys.stderr)
        return 130
    write_json_atomically(result, output / "lambda_study.json")
    table = format_table(result)
    write_text_atomically(table + "\n", output / "lambda_study.md")
    print(table)
    print(f"wrote {output / 'lambda_study.json'} and {output / 'lambda_study.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
