"""Reproduce Section 5 of Sakurama & Nakano: Figs. 3-7, an r(0) study, a playback.

Simulates the paper's experiment (models/paper_experiment.yaml: the 5 ms
velocity filter and the 1 ms zero-order hold on, as on the hardware) with the
proposed law (33) and with the naive law rdot = v(r), and writes to the
output folder:

  fig3_workspace.png      end-effector paths in F (proposed solid, naive
                          dashed to where it leaves F), and a zoom at x(0)
  fig4_tracking_error.png theta_i - phi_i(r) and ||q - phi(r)|| (log scale)
  fig5_speed.png          ||xdot|| against the assigned v_d
  fig6_torques.png        tau_1, tau_2 of both laws
  fig7_internals.png      kU, g and the level k; r; rdot against v(r)
  r0_study.png/.json      r(0) over a full turn (the paper does not print
                          r(0)): does the naive law leave F, when and into
                          what; the proposed law's clearance and final error
  playback.html           a self-contained meshcat recording of both runs (the
                          scene tree's check boxes show or hide each arm)
  summary.json            both runs' summaries (run_scenario's keys), the
                          proof checks and the files written

and prints a table of the headline numbers; progress goes to stderr, with the
live Meshcat's URL (localhost only; --no-meshcat: no server, no playback).
The runs are simulated in parallel worker processes, one per core. The r(0)
study keeps the filter but not the hold (--study-hold keeps it) and runs
5 s (--study-duration), so the whole command takes a few minutes on two
cores.

Example:
    python -m diagrams.paper_experiment --output out/paper_experiment
    python -m diagrams.paper_experiment --quick --no-meshcat  # a smoke test
"""

import argparse
import multiprocessing
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import Meshcat, Rgba

from diagrams import figures as blocks
from diagrams.atomic_files import (
    OutputFolderError,
    prepare_output_folder,
    write_bytes_atomically,
    write_json_atomically,
)
from diagrams.figures import (
    PlottedRun,
    draw_workspace,
    obstacle_name,
    save_figure,
    set_workspace_limits,
)
from diagrams.path_tracking import initial_configuration, make_path_tracking_diagram
from diagrams.playback import ArmStyle, Playback, PlaybackRun, start_meshcat
from diagrams.run_scenario import ScenarioSimulation
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from diagrams.trajectory import Trajectory
from models import MODELS_DIR

DEFAULT_SCENARIO = MODELS_DIR / "paper_experiment.yaml"
DEFAULT_OUTPUT = Path("out") / "paper_experiment"
LAWS = ("proposed", "naive")

# The r(0) study: 24 values (every 15 degrees) over one turn, each law for
# 5 s from the paper's x(0), with the experiment's 5 ms filter but without
# the 1 ms hold. The hold makes a run 1.6 times slower and moves the safety
# figures by under 1 mm (PAPER_NOTES.md; the study's r(0) = pi/3 row against
# the main runs shows it again). In the default study every naive exit comes
# before 1 s, and the proposed law's closest approaches to the wall and O_3
# before 1.1 s; only O_2, which the path itself passes at 0.21 m, is
# approached later (r0_study.json's findings give these times). So 5 s
# answers the safety questions; the final tracking error is the error at
# 5 s, not a converged one.
STUDY_POINTS = 24
STUDY_DURATION = 5.0  # [s]

# --quick: main runs long enough for the naive exit (0.23 s) and the
# proposed law's closest approach to O_3 (1.0 s), the study's too; a 4-point
# r(0) grid that holds the scenario's r(0).
QUICK_DURATION = 1.5  # [s]
QUICK_STUDY_DURATION = 1.2  # [s]
QUICK_STUDY_POINTS = 4

FIGURE_SIZES = {  # [in]; the PNGs are figures.FIGURE_DPI times these, in pixels
    "fig3_workspace": (12.0, 6.5),
    "fig4_tracking_error": (11.0, 8.0),
    "fig5_speed": (11.0, 4.5),
    "fig6_torques": (11.0, 6.5),
    "fig7_internals": (11.0, 9.0),
    "r0_study": (13.0, 10.0),
}
"""The figures, by file stem, and their sizes."""

RUN_STYLES = {law: blocks.LAW_STYLES[law] for law in LAWS}
"""The main runs' legend entries and line styles, by law."""
OUTCOME_COLORS = {"none": "0.55", "wall O_1": "C1", "O_2": "C4", "O_3": "C3"}


@dataclass
class ExperimentResult:
    """What run() produced.

    Attributes:
        paths: the files written, by name (the figures' stems, "r0_study_json",
            "playback" when written, "summary").
        summaries: run_scenario's summary of each main run, by law.
        checks: the proof checks of the proposed run (see proof_checks()).
        study: the content of r0_study.json.
        trajectories: each main run's logged data, by law.
        wall_time_s: wall time of run() [s].
    """

    paths: dict[str, Path]
    summaries: dict[str, dict]
    checks: dict
    study: dict
    trajectories: dict[str, Trajectory] = field(repr=False)
    wall_time_s: float


def r0_grid(scenario: Scenario, points: int) -> np.ndarray:
    """`points` values of r(0) evenly over one turn, in [0, 2 pi).

    The grid is shifted so that it contains the scenario's own r(0) when
    that is a number, so the study repeats the main runs' start.
    """
    step = 2.0 * np.pi / points
    r0 = scenario.initial.r0
    offset = 0.0 if isinstance(r0, str) else float(r0) % step
    # A shift within rounding of a full step is no shift.
    if np.isclose(offset, step):
        offset = 0.0
    return np.mod(offset + step * np.arange(points), 2.0 * np.pi)


_SIMULATIONS: dict[tuple[str, str], ScenarioSimulation] = {}
"""A worker's simulations, by (scenario YAML, law): each diagram is built once
and reused for every r(0), as Drake leaks memory when diagrams are built in a
loop."""


def _simulate_task(task: dict) -> dict:
    """One simulation in a worker process.

    The scenario travels as YAML text (its own contract; SimulatorConfig does
    not pickle); r(0) and the duration are given per run.
    """
    key = (task["scenario"], task["law"])
    if key not in _SIMULATIONS:
        scenario = yaml_load_typed(schema=Scenario, data=task["scenario"])
        scenario.controller.law = task["law"]
        _SIMULATIONS[key] = ScenarioSimulation(scenario)
    simulation = _SIMULATIONS[key]
    start = time.perf_counter()
    result = simulation.run(r0=task["r0"], duration=task["duration"])
    tr = result.trajectory
    closest = np.argmin(tr.clearance, axis=0)
    controller = simulation.scenario.controller
    outcome = {
        "key": task["key"],
        "law": task["law"],
        "r0": float(result.r0),
        "duration": task["duration"],
        "summary": result.summary,
        "initial_tracking_error": float(tr.tracking_error[0]),
        "min_clearance_time": {
            "boundary": float(tr.t[closest[0]]),
            "obstacles": [float(tr.t[i]) for i in closest[1:]],
        },
        "checks": proof_checks(tr, k=controller.k, gamma4=controller.gamma4),
        "wall_time_s": time.perf_counter() - start,
    }
    if task["keep_trajectory"]:
        outcome["trajectory"] = tr
    else:
        # Enough of the end-effector path to draw it in the study's figure.
        step = max(1, tr.t.size // 400)
        outcome["p_WE"] = np.vstack([tr.p_WE[::step], tr.p_WE[-1:]])
    return outcome


def proof_checks(trajectory: Trajectory, *, k: float, gamma4: float) -> dict:
    """The inequalities the paper's proof rests on, along a logged run.

    g <= k (Corollary 1: kU <= g <= k keeps the end effector in F), and
    rdot = 0 whenever kU >= gamma_4 (beta of (35) vanishes on [gamma_4, k],
    so the path waits while the arm is far from it).

    Returns:
        A dict of:

        - max_g_minus_k: max over the run of g - k (negative when g < k);
        - max_W_minus_g: max of kU - g (<= 0 along solutions of (28));
        - max_abs_rdot_while_frozen: max |rdot| over the samples with
          kU >= gamma_4 (0 when there are none);
        - frozen_time_s: the time with kU >= gamma_4, by the trapezoidal rule
          on the sample intervals whose both ends have kU >= gamma_4;
        - first_unfrozen_time_s: the first time kU < gamma_4, or None.
    """
    tr = trajectory
    frozen = tr.W >= gamma4
    both = frozen[:-1] & frozen[1:]
    unfrozen = np.flatnonzero(~frozen)
    return {
        "max_g_minus_k": float(np.max(tr.g - k)),
        "max_W_minus_g": float(np.max(tr.W - tr.g)),
        "max_abs_rdot_while_frozen": float(
            np.max(np.abs(tr.rdot[frozen]), initial=0.0)
        ),
        "frozen_time_s": float(np.sum(np.diff(tr.t)[both])),
        "first_unfrozen_time_s": float(tr.t[unfrozen[0]]) if unfrozen.size else None,
    }


def _study_entry(r0: float, proposed: dict, naive: dict) -> dict:
    def law_entry(outcome: dict) -> dict:
        summary = outcome["summary"]
        collision = summary["collision"]
        return {
            "left_F": summary["collided"],
            "time": collision["time"] if collision else None,
            "into": obstacle_name(collision["obstacle"]) if collision else None,
            "position": collision["position"] if collision else None,
            "min_clearance": summary["min_clearance"],
            "min_clearance_time": outcome["min_clearance_time"],
            "initial_tracking_error": outcome["initial_tracking_error"],
            "final_tracking_error": summary["final_tracking_error"],
            "max_navigation_value": summary["max_navigation_value"],
            "max_g": summary["max_g"],
            "duration": summary["duration"],
        }

    entry = {
        "r0": float(r0),
        "r0_deg": round(float(np.degrees(r0)), 9),
        "naive": law_entry(naive),
        "proposed": law_entry(proposed),
    }
    # When kU first drops below gamma_4, so that beta > 0 and r starts to
    # move; None: r(t) = r(0) for the whole run.
    entry["proposed"]["path_started_at"] = proposed["checks"]["first_unfrozen_time_s"]
    return entry


def _study_findings(runs: list[dict]) -> dict:
    by_target = {}
    for entry in runs:
        into = entry["naive"]["into"]
        if into is not None:
            by_target.setdefault(into, []).append(round(entry["r0_deg"], 3))
    names = _clearance_names(len(runs[0]["proposed"]["min_clearance"]["obstacles"]))
    proposed_clearances = np.array([_clearance_row(e["proposed"]) for e in runs])
    started = [e for e in runs if e["proposed"]["path_started_at"] is not None]
    exits = [e["naive"]["time"] for e in runs if e["naive"]["left_F"]]
    return {
        "runs": len(runs),
        "naive_left_F": sum(e["naive"]["left_F"] for e in runs),
        "naive_exits_by_target_r0_deg": by_target,
        "naive_latest_exit_time": max(exits) if exits else None,
        "proposed_left_F": sum(e["proposed"]["left_F"] for e in runs),
        "proposed_min_clearance": {
            name: float(proposed_clearances[:, j].min()) for j, name in enumerate(names)
        },
        "proposed_min_clearance_r0_deg": {
            name: runs[int(np.argmin(proposed_clearances[:, j]))]["r0_deg"]
            for j, name in enumerate(names)
        },
        "proposed_latest_closest_approach_s": {
            name: max(
                (_clearance_row_times(e["proposed"])[j] for e in started), default=None
            )
            for j, name in enumerate(names)
        },
        "proposed_path_never_started_r0_deg": [
            round(e["r0_deg"], 3)
            for e in runs
            if e["proposed"]["path_started_at"] is None
        ],
        "proposed_latest_path_start": max(
            (e["proposed"]["path_started_at"] for e in started), default=None
        ),
        "proposed_final_tracking_error_range_when_started": [
            min((e["proposed"]["final_tracking_error"] for e in started), default=None),
            max((e["proposed"]["final_tracking_error"] for e in started), default=None),
        ],
    }


def _clearance_names(obstacles: int) -> list[str]:
    return ["wall O_1"] + [f"O_{i + 2}" for i in range(obstacles)]


def _clearance_row_times(law_entry: dict) -> list[float]:
    times = law_entry["min_clearance_time"]
    return [times["boundary"], *times["obstacles"]]


def _clearance_row(law_entry: dict) -> list[float]:
    clearance = law_entry["min_clearance"]
    return [clearance["boundary"], *clearance["obstacles"]]


# ---------------------------------------------------------------------------
# Figures: each takes the runs' data and returns a matplotlib Figure, drawn
# with diagrams/figures.py's building blocks. The time plots have a second
# column zoomed on the start, where the naive run lives until it leaves F
# (0.23 s in the paper scenario).


def _circle_point(scenario: Scenario, r) -> np.ndarray:
    """phi_x(r), as CirclePath.task_space defines it: shape (2,), or (N, 2)
    for N values of r."""
    path = scenario.path
    sense = -1.0 if path.direction == "clockwise" else 1.0
    r = np.asarray(r, dtype=float)
    return np.asarray(path.circle.center) + path.circle.radius * np.stack(
        [np.cos(r), sense * np.sin(r)], axis=-1
    )


def _reference_points(scenario: Scenario) -> np.ndarray:
    """The reference circle phi_x sampled every degree, shape (360, 2)."""
    return _circle_point(scenario, np.radians(np.arange(360)))


def _runs(trajectories, summaries) -> list[PlottedRun]:
    """Both main runs in the paper's styles, the proposed law first."""
    return [
        PlottedRun(trajectories[law], summaries[law], name=law, **RUN_STYLES[law])
        for law in LAWS
    ]


def figure_workspace(scenario, trajectories, summaries, r0) -> Figure:
    """Fig. 3: the end-effector paths in the X-Y plane, and a zoom at the start."""
    return blocks.figure_workspace(
        scenario.workspace.sphere_world(),
        _runs(trajectories, summaries),
        _reference_points(scenario),
        reference_label="reference circle",
        marked_point=_circle_point(scenario, r0),
        marked_label=rf"$\phi_x(r(0))$, $r(0)$ = {np.degrees(r0):.0f} deg",
        zoom=True,
        title="End-effector path in F (Fig. 3)",
        figsize=FIGURE_SIZES["fig3_workspace"],
    )


def figure_tracking_error(trajectories, summaries) -> Figure:
    """Fig. 4: theta_i - phi_i(r) and the norm of the error (log scale)."""
    runs = _runs(trajectories, summaries)
    return blocks.figure_tracking_error(
        runs,
        per_joint=True,
        zoom_end=blocks.zoom_window(runs),
        title="Tracking error (Fig. 4)",
        figsize=FIGURE_SIZES["fig4_tracking_error"],
    )


def figure_speed(scenario, trajectories, summaries) -> Figure:
    """Fig. 5: the end-effector speed against the assigned v_d."""
    runs = _runs(trajectories, summaries)
    task = scenario.path.speed_law == "task"
    return blocks.figure_speed(
        runs,
        v_d=scenario.path.speed,
        speed_law=scenario.path.speed_law,
        zoom_end=blocks.zoom_window(runs),
        title=("End-effector speed" if task else "Joint speed") + " (Fig. 5)",
        figsize=FIGURE_SIZES["fig5_speed"],
    )


def figure_torques(trajectories, summaries) -> Figure:
    """Fig. 6: the joint torques of both laws."""
    runs = _runs(trajectories, summaries)
    return blocks.figure_torques(
        runs,
        zoom_end=blocks.zoom_window(runs),
        title="Joint torques (Fig. 6)",
        figsize=FIGURE_SIZES["fig6_torques"],
    )


def figure_internals(scenario, trajectories, summaries, checks) -> Figure:
    """Fig. 7: kU, g and k; r; rdot and v(r), with the frozen interval shaded."""
    runs = _runs(trajectories, summaries)
    # The zoom shows the frozen start of the proposed law as well.
    unfrozen = checks["first_unfrozen_time_s"] or 0.0
    return blocks.figure_internals(
        runs,
        k=scenario.controller.k,
        gamma4=scenario.controller.gamma4,
        zoom_end=blocks.zoom_window(runs, at_least=np.ceil(15.0 * unfrozen) / 10.0),
        title="Inside the proposed law (Fig. 7): max $g - k$ = "
        rf"{checks['max_g_minus_k']:.3g}, max $|\dot r|$ while $kU \geq \gamma_4$ = "
        f"{checks['max_abs_rdot_while_frozen']:.3g}",
        figsize=FIGURE_SIZES["fig7_internals"],
    )


def figure_r0_study(scenario, study: dict, naive_paths: dict) -> Figure:
    """The r(0) study: where the naive law goes, and the proposed law's margins."""
    fig = Figure(figsize=FIGURE_SIZES["r0_study"], layout="constrained")
    (ax_ws, ax_exit), (ax_clear, ax_error) = fig.subplots(2, 2)
    runs = study["runs"]
    config = study["configuration"]
    duration = config["duration_s"]
    r0_deg = np.array([e["r0_deg"] for e in runs])
    outcome = [e["naive"]["into"] or "none" for e in runs]
    never = np.array([e["proposed"]["path_started_at"] is None for e in runs])

    world = scenario.workspace.sphere_world()
    draw_workspace(
        ax_ws, world, _reference_points(scenario), reference_label="reference circle"
    )
    for entry, target in zip(runs, outcome, strict=True):
        color = OUTCOME_COLORS.get(target, "C5")
        ax_ws.plot(*naive_paths[entry["r0"]].T, color=color, linewidth=0.9, alpha=0.8)
        ax_ws.plot(
            *_circle_point(scenario, entry["r0"]),
            marker="o",
            color=color,
            markersize=6,
            linestyle="none",
        )
        if entry["naive"]["position"] is not None:
            ax_ws.plot(
                *entry["naive"]["position"],
                marker="X",
                color=color,
                markersize=8,
                linestyle="none",
            )
    for target, color in OUTCOME_COLORS.items():
        if target in outcome:
            ax_ws.plot(
                [],
                [],
                color=color,
                marker="o",
                label=(
                    f"stays in F for {duration:g} s"
                    if target == "none"
                    else f"leaves F into {target}"
                ),
            )
    set_workspace_limits(ax_ws, world)
    ax_ws.legend(loc="upper left", fontsize=8)
    ax_ws.set_title(
        r"Naive law: end-effector paths from $x(0)$; "
        r"dots: $\phi_x(r(0))$; crosses: exits"
    )

    def shade_never(ax):
        step = 360.0 / len(runs)
        for value in r0_deg[never]:
            ax.axvspan(
                value - step / 2, value + step / 2, color="0.5", alpha=0.12, linewidth=0
            )

    for target in OUTCOME_COLORS:
        chosen = [i for i, o in enumerate(outcome) if o == target]
        if not chosen:
            continue
        if target == "none":
            ax_exit.plot(
                r0_deg[chosen],
                np.full(len(chosen), duration),
                marker="o",
                markerfacecolor="white",
                color=OUTCOME_COLORS[target],
                linestyle="none",
                label=f"stays in F for {duration:g} s",
            )
        else:
            ax_exit.plot(
                r0_deg[chosen],
                [runs[i]["naive"]["time"] for i in chosen],
                marker="X",
                markersize=8,
                color=OUTCOME_COLORS[target],
                linestyle="none",
                label=f"into {target}",
            )
    ax_exit.set_yscale("log")
    ax_exit.set_ylabel("time the naive law leaves F [s]")
    ax_exit.legend(fontsize=8)
    ax_exit.set_title("Naive law: when it leaves F")

    names = _clearance_names(len(world.obstacle_radii))
    clearances = np.array([_clearance_row(e["proposed"]) for e in runs])
    for j, name in enumerate(names):
        ax_clear.plot(
            r0_deg,
            clearances[:, j],
            marker="o",
            markersize=4,
            label=f"to {name}",
        )
    ax_clear.axhline(0.0, color="k", linewidth=0.8)
    ax_clear.set_ylabel("proposed law: min clearance [m]")
    ax_clear.legend(fontsize=8)
    ax_clear.set_title("Proposed law: closest approach (it never leaves F)")

    ax_error.semilogy(
        r0_deg,
        [e["proposed"]["initial_tracking_error"] for e in runs],
        marker="o",
        markersize=5,
        markerfacecolor="white",
        color="0.3",
        linestyle="none",
        label=r"$\|q - \phi(r)\|$ at $t = 0$",
    )
    ax_error.semilogy(
        r0_deg,
        [e["proposed"]["final_tracking_error"] for e in runs],
        marker="o",
        markersize=4,
        color="C0",
        label=f"proposed, at t = {duration:g} s",
    )
    stayed = [i for i, o in enumerate(outcome) if o == "none"]
    ax_error.semilogy(
        r0_deg[stayed],
        [runs[i]["naive"]["final_tracking_error"] for i in stayed],
        marker="s",
        markersize=4,
        markerfacecolor="white",
        color="C3",
        linestyle="none",
        label=f"naive, at t = {duration:g} s (runs that stay in F)",
    )
    ax_error.set_ylabel(r"$\|q - \phi(r)\|$ [rad]")
    ax_error.legend(fontsize=8)
    ax_error.set_title(
        f"Tracking error; shaded: the proposed law's r does not start in {duration:g} s"
    )
    for ax in (ax_exit, ax_clear, ax_error):
        shade_never(ax)
        ax.set_xlabel("$r(0)$ [deg]")
        ax.set_xticks(np.arange(0, 361, 45))
        ax.set_xlim(-360.0 / len(runs), 360.0)
        ax.grid(True, alpha=0.3)
    hold = config["sample_period_s"]
    fig.suptitle(
        f"r(0) study (not in the paper): {len(runs)} values of r(0), each law "
        f"{duration:g} s from x(0), filter {1e3 * config['filter_time_constant_s']:g}"
        " ms, " + (f"hold {1e3 * hold:g} ms" if hold > 0 else "no hold")
    )
    return fig


# ---------------------------------------------------------------------------
# The experiment.


def _worker_count(workers: int | None) -> int:
    if workers is not None:
        return max(1, int(workers))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def _describe(outcome: dict) -> str:
    """One progress line's verdict on a finished run."""
    summary = outcome["summary"]
    collision = summary["collision"]
    if collision is not None:
        return (
            f"leaves F into {obstacle_name(collision['obstacle'])} at "
            f"{collision['time']:.3f} s"
        )
    clearance = min(_clearance_row(summary))
    text = (
        f"stays in F (min clearance {clearance:.4f} m), final error "
        f"{summary['final_tracking_error']:.2e} rad"
    )
    if (
        outcome["law"] == "proposed"
        and outcome["checks"]["first_unfrozen_time_s"] is None
    ):
        text += ", r does not start (kU >= gamma_4 throughout)"
    return text


def _make_tasks(scenario, *, r0, duration, grid, study_scenario, study_duration):
    """The runs, longest first so that no core idles at the end."""
    main_text = yaml_dump_typed(scenario)
    study_text = yaml_dump_typed(study_scenario)

    def task(key, text, task_r0, task_duration, keep_trajectory):
        return {
            "key": key,
            "law": key[-1],
            "scenario": text,
            "r0": float(task_r0),
            "duration": float(task_duration),
            "keep_trajectory": keep_trajectory,
        }

    def study(law):
        return [
            task(("study", i, law), study_text, value, study_duration, False)
            for i, value in enumerate(grid)
        ]

    return [
        task(("main", "proposed"), main_text, r0, duration, True),
        *study("proposed"),
        task(("main", "naive"), main_text, r0, duration, True),
        *study("naive"),
    ]


def _run_tasks(tasks, *, workers: int, report) -> dict:
    """Runs `tasks` in a spawned process pool; returns the outcomes by key."""
    outcomes = {}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = [pool.submit(_simulate_task, task) for task in tasks]
        try:
            for done, future in enumerate(as_completed(futures), start=1):
                outcome = future.result()
                key = outcome["key"]
                outcomes[key] = outcome
                what = (
                    f"main {key[1]:8s} ({outcome['duration']:g} s)"
                    if key[0] == "main"
                    else f"study r(0) = {np.degrees(outcome['r0']):5.1f} deg "
                    f"{key[2]:8s}"
                )
                report(
                    f"[{done:3d}/{len(tasks)}] {what}: {_describe(outcome)} "
                    f"({outcome['wall_time_s']:.1f} s wall)"
                )
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return outcomes


def _study(grid, outcomes, study_scenario, study_duration, main_r0) -> dict:
    """The content of r0_study.json."""
    runs = [
        _study_entry(
            r0, outcomes[("study", i, "proposed")], outcomes[("study", i, "naive")]
        )
        for i, r0 in enumerate(grid)
    ]
    impl = study_scenario.implementation
    return {
        "description": (
            "r(0) is not printed in the paper; this scans it over one turn. "
            "For each r(0) both laws run from the paper's x(0) for duration_s "
            "seconds with the filter and hold given here (sample_period_s 0: no "
            "hold). naive.time / into / position: when, into which obstacle and "
            "where the end effector leaves F (null: it stays in F). "
            "min_clearance_time: when each minimum is reached. "
            "final_tracking_error is ||q - phi(r)|| at the end of the run. "
            "proposed.path_started_at: the first time kU < gamma_4, when r "
            "starts to move (null: r stays r(0) for the whole run)."
        ),
        "configuration": {
            "duration_s": float(study_duration),
            "points": int(len(grid)),
            "filter_time_constant_s": float(impl.filter_time_constant),
            "sample_period_s": float(impl.sample_period),
            "speed_law": study_scenario.path.speed_law,
            "main_r0": float(main_r0),
        },
        "runs": runs,
        "findings": _study_findings(runs),
    }


def run(
    *,
    scenario: Scenario,
    output_dir: Path,
    duration: float | None = None,
    study_points: int = STUDY_POINTS,
    study_duration: float = STUDY_DURATION,
    study_hold: bool = False,
    workers: int | None = None,
    meshcat: Meshcat | None = None,
    playback: bool = True,
    progress: Callable[[str], None] | None = None,
) -> ExperimentResult:
    """Simulates both laws and the r(0) study, and writes every output file.

    The runs go to a pool of spawned worker processes (spawn: a fresh
    interpreter per worker, the safe start for Drake), so a caller's main
    module must be import-safe (an ``if __name__ == "__main__"`` guard).

    Args:
        scenario: the experiment (models/paper_experiment.yaml).
        output_dir: the folder to write to; created if missing.
        duration: the main runs' duration [s]; None: simulation.duration.
        study_points: how many values of r(0) the study scans (one turn).
        study_duration: each study run's duration [s].
        study_hold: keep the scenario's zero-order hold in the study runs
            (off by default: see STUDY_DURATION).
        workers: worker processes; None: one per available core.
        meshcat: the Meshcat to record the playback in; None: one bound to
            localhost is created when `playback` is on.
        playback: whether to record and write playback.html.
        progress: called with a line of text at each step (e.g. print).

    Returns:
        The ExperimentResult.
    """
    started = time.perf_counter()
    report = progress or (lambda line: None)
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    main_duration = float(duration or scenario.simulation.duration)
    # The main runs' q(0) and r(0) (r0 may be "nearest"), from the closed
    # loop's own helpers.
    _, handles = make_path_tracking_diagram(scenario)
    q0, r0 = initial_configuration(scenario, handles)
    del handles

    viewer = None
    if playback:
        viewer = Playback(
            scenario,
            meshcat or start_meshcat(),
            [
                ArmStyle("proposed", Rgba(0.1, 0.35, 0.8, 1.0)),
                ArmStyle(
                    "naive", Rgba(0.85, 0.15, 0.1, 1.0), Rgba(0.9, 0.25, 0.2, 0.4)
                ),
            ],
        )
        viewer.show({"proposed": q0, "naive": q0})

    grid = r0_grid(scenario, study_points)
    study_scenario = scenario.copy()
    if not study_hold:
        study_scenario.implementation.sample_period = 0.0
    tasks = _make_tasks(
        scenario,
        r0=r0,
        duration=main_duration,
        grid=grid,
        study_scenario=study_scenario,
        study_duration=study_duration,
    )
    workers = _worker_count(workers)
    report(
        f"simulating both laws for {main_duration:g} s and {len(grid)} values of "
        f"r(0) for {study_duration:g} s each ({len(tasks)} runs) on {workers} "
        "worker processes"
    )
    outcomes = _run_tasks(tasks, workers=workers, report=report)

    trajectories = {law: outcomes[("main", law)]["trajectory"] for law in LAWS}
    summaries = {
        law: {
            **outcomes[("main", law)]["summary"],
            "r0": float(r0),
            "q0": [float(x) for x in q0],
        }
        for law in LAWS
    }
    checks = outcomes[("main", "proposed")]["checks"]
    study = _study(grid, outcomes, study_scenario, study_duration, r0)

    paths = {}
    naive_paths = {
        float(grid[i]): outcomes[("study", i, "naive")]["p_WE"]
        for i in range(len(grid))
    }
    figures = {
        "fig3_workspace": lambda: figure_workspace(
            scenario, trajectories, summaries, r0
        ),
        "fig4_tracking_error": lambda: figure_tracking_error(trajectories, summaries),
        "fig5_speed": lambda: figure_speed(scenario, trajectories, summaries),
        "fig6_torques": lambda: figure_torques(trajectories, summaries),
        "fig7_internals": lambda: figure_internals(
            scenario, trajectories, summaries, checks
        ),
        "r0_study": lambda: figure_r0_study(scenario, study, naive_paths),
    }
    for name, make in figures.items():
        paths[name] = output_dir / f"{name}.png"
        save_figure(make(), paths[name])
        report(f"wrote {paths[name]}")
    paths["r0_study_json"] = output_dir / "r0_study.json"
    write_json_atomically(study, paths["r0_study_json"])

    if viewer is not None:
        report("recording the playback")
        collision = summaries["naive"]["collision"]
        viewer.record(
            [
                PlaybackRun(
                    law,
                    trajectories[law].t,
                    trajectories[law].q,
                    trajectories[law].p_WE,
                    exit_point=(
                        np.asarray(collision["position"])
                        if law == "naive" and collision
                        else None
                    ),
                    reference=_circle_point(scenario, trajectories[law].r),
                )
                for law in LAWS
            ]
        )
        paths["playback"] = output_dir / "playback.html"
        write_bytes_atomically(viewer.static_html().encode("utf-8"), paths["playback"])
        report(f"wrote {paths['playback']}")

    wall_time = time.perf_counter() - started
    paths["summary"] = output_dir / "summary.json"
    impl = scenario.implementation
    write_json_atomically(
        {
            "description": (
                "The paper's Section 5 experiment, both laws (run_scenario's "
                "summary keys, plus r0 and q0). checks.proposed: the proof's "
                "inequalities along the proposed run (see proof_checks). File "
                "names are relative to this file's folder."
            ),
            "duration": main_duration,
            "configuration": {
                "filter_time_constant_s": float(impl.filter_time_constant),
                "sample_period_s": float(impl.sample_period),
                "r0": float(r0),
                "k": float(scenario.controller.k),
                "gamma4": float(scenario.controller.gamma4),
            },
            "proposed": summaries["proposed"],
            "naive": summaries["naive"],
            "checks": {"proposed": checks},
            "figures": {name: f"{name}.png" for name in FIGURE_SIZES},
            "r0_study": {"figure": "r0_study.png", "data": "r0_study.json"},
            "playback": "playback.html" if "playback" in paths else None,
            "wall_time_s": wall_time,
        },
        paths["summary"],
    )
    return ExperimentResult(
        paths=paths,
        summaries=summaries,
        checks=checks,
        study=study,
        trajectories=trajectories,
        wall_time_s=wall_time,
    )


def format_report(result: ExperimentResult, scenario: Scenario) -> str:
    """The headline numbers of both laws as a text table, and the files."""
    proposed, naive = result.summaries["proposed"], result.summaries["naive"]
    k = scenario.controller.k
    names = _clearance_names(len(proposed["min_clearance"]["obstacles"]))

    def collision_text(summary):
        collision = summary["collision"]
        if collision is None:
            return "never"
        x, y = collision["position"]
        return (
            f"at {collision['time']:.3f} s into "
            f"{obstacle_name(collision['obstacle'])}, x = ({x:.4f}, {y:.4f})"
        )

    def speed(summary):
        if summary["collided"]:
            return "- (the run ended)"
        s = summary["speed_last_5s"]
        return f"{s['mean']:.4f} ({s['min']:.4f} to {s['max']:.4f})"

    def both(format_one):
        return format_one(proposed), format_one(naive)

    rows = [("", "proposed", "naive")]
    for j, name in enumerate(names):
        rows.append(
            (
                f"min clearance to {name} [m]",
                *both(lambda s, j=j: f"{_clearance_row(s)[j]:.4f}"),
            )
        )
    rows += [
        (f"max kU (k = {k:g})", *both(lambda s: f"{s['max_navigation_value']:.4f}")),
        (f"max g (k = {k:g})", *both(lambda s: f"{s['max_g']:.4f}")),
        (
            "final tracking error [rad]",
            f"{proposed['final_tracking_error']:.2e}",
            f"{naive['final_tracking_error']:.2e}"
            + (" (at the exit)" if naive["collided"] else ""),
        ),
        (
            f"speed over the last 5 s [m/s] (v_d = {scenario.path.speed:g})",
            *both(speed),
        ),
        (
            "max |tau_1|, |tau_2| [N m]",
            *both(lambda s: ", ".join(f"{x:.2f}" for x in s["max_abs_torque"])),
        ),
        (
            "rdot / v(r) at the end",
            *both(lambda s: f"{s['path_rate_ratio_final']:.5f}"),
        ),
        ("leaves F (collision)", *both(collision_text)),
    ]
    widths = [max(len(row[j]) for row in rows) for j in range(3)]
    impl = scenario.implementation
    lines = [
        f"Paper experiment (Section 5): r(0) = {np.degrees(proposed['r0']):.1f} deg, "
        f"{proposed['duration']:g} s, filter {1e3 * impl.filter_time_constant:g} ms, "
        f"hold {1e3 * impl.sample_period:g} ms; the naive run ends at "
        f"{naive['duration']:.3f} s",
        "",
    ]
    for j, row in enumerate(rows):
        lines.append(f"  {row[0]:<{widths[0]}}  {row[1]:<{widths[1]}}  {row[2]}")
        if j == 0:
            lines.append("  " + "-" * (sum(widths) + 4))
    checks = result.checks
    lines += [
        "",
        f"Proof checks, proposed: max g - k = {checks['max_g_minus_k']:.4f} (g <= k); "
        f"max kU - g = {checks['max_W_minus_g']:.1e} (kU <= g); max |rdot| while "
        f"kU >= gamma_4 = {checks['max_abs_rdot_while_frozen']:.2g} (r frozen for "
        f"the first {checks['frozen_time_s']:.3f} s)",
    ]
    findings = result.study["findings"]
    config = result.study["configuration"]

    def degrees(values):
        return ", ".join(f"{d:g}" for d in values) or "none"

    exits = "; ".join(
        f"into {target} for r(0) = {degrees(values)} deg"
        for target, values in findings["naive_exits_by_target_r0_deg"].items()
    )
    clearance = ", ".join(
        f"{name} {value:.4f} m"
        for name, value in findings["proposed_min_clearance"].items()
    )
    low, high = findings["proposed_final_tracking_error_range_when_started"]
    hold = config["sample_period_s"]
    latest = ", ".join(
        f"{name} {value:.2f} s"
        for name, value in findings["proposed_latest_closest_approach_s"].items()
        if value is not None
    )
    lines += [
        f"r(0) study: {findings['runs']} values over a turn, "
        f"{config['duration_s']:g} s each, filter "
        f"{1e3 * config['filter_time_constant_s']:g} ms, "
        + (f"hold {1e3 * hold:g} ms" if hold > 0 else "no hold")
        + ":",
        f"  naive leaves F for {findings['naive_left_F']} of them"
        + (f": {exits}" if exits else "")
        + (
            f" (all by {findings['naive_latest_exit_time']:.3f} s)"
            if findings["naive_latest_exit_time"] is not None
            else ""
        ),
        f"  proposed leaves F for {findings['proposed_left_F']}; min clearance "
        f"{clearance}" + (f" (latest closest approach: {latest})" if latest else ""),
        f"  proposed: r does not start within the run (kU >= gamma_4 throughout) for "
        f"r(0) = "
        f"{degrees(findings['proposed_path_never_started_r0_deg'])} deg"
        + (
            f"; where it starts, final error {low:.1e} to {high:.1e} rad"
            if low is not None
            else ""
        ),
        "",
        f"Wrote, in {result.wall_time_s:.0f} s:",
    ]
    lines += [f"  {path}" for path in result.paths.values()]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m diagrams.paper_experiment",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--scenario",
        default=str(DEFAULT_SCENARIO),
        help="scenario YAML file (default: models/paper_experiment.yaml)",
    )
    parser.add_argument(
        "--output",
        default=str(DEFAULT_OUTPUT),
        help=f"folder for the figures, JSON and playback (default: {DEFAULT_OUTPUT})",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="duration of the two main runs [s] (default: the scenario's, 20 s; "
        f"{QUICK_DURATION:g} s with --quick)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"a smoke test: {QUICK_DURATION:g} s main runs and a "
        f"{QUICK_STUDY_POINTS}-point r(0) study of {QUICK_STUDY_DURATION:g} s runs",
    )
    parser.add_argument(
        "--study-points",
        type=int,
        default=None,
        help=f"values of r(0) in the study, over one turn (default: {STUDY_POINTS})",
    )
    parser.add_argument(
        "--study-duration",
        type=float,
        default=None,
        help=f"duration of each study run [s] (default: {STUDY_DURATION:g})",
    )
    parser.add_argument(
        "--study-hold",
        action="store_true",
        help="keep the scenario's 1 ms zero-order hold in the study runs "
        "(1.6 times slower; default: filter only)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes (default: one per available core)",
    )
    parser.add_argument(
        "--no-meshcat",
        action="store_true",
        help="start no Meshcat server: no live view and no playback.html",
    )
    parser.add_argument(
        "--meshcat-host",
        default="localhost",
        help="interface the Meshcat server listens on (default localhost only; "
        "0.0.0.0 exposes it to the network)",
    )
    parser.add_argument(
        "--meshcat-port",
        type=int,
        default=None,
        help="first port to try for Meshcat (default 7000; the next free one "
        "is used when it is taken)",
    )
    args = parser.parse_args(argv)
    duration = args.duration or (QUICK_DURATION if args.quick else None)
    study_points = args.study_points or (
        QUICK_STUDY_POINTS if args.quick else STUDY_POINTS
    )
    study_duration = args.study_duration or (
        QUICK_STUDY_DURATION if args.quick else STUDY_DURATION
    )
    try:
        scenario = load_scenario(args.scenario)
        for flag, value in (
            ("--duration", args.duration),
            ("--study-duration", args.study_duration),
        ):
            if value is not None and not value > 0:
                raise ScenarioError(f"{flag}: must be > 0, got {value}")
        if args.study_points is not None and args.study_points < 1:
            raise ScenarioError(
                f"--study-points: must be >= 1, got {args.study_points}"
            )
        if args.workers is not None and args.workers < 1:
            raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
        prepare_output_folder(args.output)
    except (ScenarioError, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    meshcat = None
    if not args.no_meshcat:
        try:
            meshcat = start_meshcat(
                host=args.meshcat_host, port=args.meshcat_port, notify=progress
            )
        except RuntimeError as error:
            print(f"error: --meshcat-port: {error}", file=sys.stderr)
            return 2
        where = (
            "localhost only" if args.meshcat_host == "localhost" else args.meshcat_host
        )
        progress(f"live Meshcat ({where}): {meshcat.web_url()}")
    result = run(
        scenario=scenario,
        output_dir=Path(args.output),
        duration=duration,
        study_points=study_points,
        study_duration=study_duration,
        study_hold=args.study_hold,
        workers=args.workers,
        meshcat=meshcat,
        playback=not args.no_meshcat,
        progress=progress,
    )
    print(format_report(result, scenario))
    return 0


if __name__ == "__main__":
    sys.exit(main())
