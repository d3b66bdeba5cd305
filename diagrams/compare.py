"""Every control law on the same scenarios: safety, tracking, effort, cost.

Runs the proposed law (33), the naive law (rdot = v(r)), the free-space
tracker with the quadratic potential and, when this version has it, the
CBF-QP safety filter (law ``cbf_qp``) once per alpha of --alphas, on each
scenario as given (its initial state and r(0)). Optionally also:

  --samples N   N Monte Carlo starts in F, drawn as diagrams.monte_carlo
                draws them (the same starts for the same --seed), and r(0)
                drawn uniformly over one lap of the path: a distant r(0) is
                what breaks the naive law;
  --r0-study    the paper experiment's r(0) study: the scenario's start with
                24 values of r(0), every 15 degrees.

Per law (and alpha) it reports collisions, the least clearance, the time to
converge, the speed error after convergence, the peak torque, the peak
torque rate, the energy integral of u^2 and the controller's cost per
evaluation (comparison.json's "definitions" say exactly how each is
computed); over the Monte Carlo starts and the r(0) study, the median,
quartiles and worst value of each. Every alpha is reported, and which alpha
is best for which metric is computed, not chosen.

Writes to --output: comparison.json (everything, with the command line),
comparison.md (the tables) and PNG figures per scenario: the traces in the
workspace (one panel per law), the least clearance, tracking error, speed
and torques against time, and box plots of the distributions. Finished runs
are saved as they come in (comparison.partial.jsonl, removed once
comparison.json is written); after an interruption (Ctrl-C) or an error,
--resume continues where the run stopped.

The runs go to the Monte Carlo tool's process pool (one process per core)
or to a Dask cluster (--dask-scheduler).

Example:
    python -m diagrams.compare --scenario models/paper_experiment.yaml \\
        --alphas 1,3,10,30 --output out/compare
"""

from __future__ import annotations

import argparse
import base64
import json
import math
import os
import shlex
import signal
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from diagrams import figures as blocks
from diagrams.atomic_files import (
    OutputFolderError,
    prepare_output_folder,
    write_bytes_atomically,
    write_json_atomically,
    write_text_atomically,
)
from diagrams.lead_in import NoLeadIn
from diagrams.monte_carlo import (
    CONVERGED_ERROR,
    add_pool_options,
    add_simulation_options,
    apply_simulation_options,
    cached_simulation,
    check_pool_options,
    code_digest,
    partial_entries,
    require_dask,
    run_tasks,
    sample_initial_positions,
    scenario_digest,
    time_to_converge,
)
from diagrams.paper_experiment import STUDY_POINTS, r0_grid
from diagrams.run_scenario import SimulationError
from diagrams.scenario import Scenario, ScenarioError, load_scenario
from diagrams.timing import ClosedLoopRun, controller_evaluation_us
from diagrams.trajectory import Trajectory

LAWS = ("proposed", "naive", "quadratic")
"""The laws of the path-tracking controller, compared on every scenario."""

CBF_QP = "cbf_qp"
DEFAULT_ALPHAS = (1.0, 3.0, 10.0, 30.0)  # [1/s], the CBF-QP's sweep

EVALUATION_SAMPLES = 200
EVALUATION_BATCHES = 3
"""The controller's cost: EVALUATION_SAMPLES logged states of the run,
evenly spaced in the log, timed EVALUATION_BATCHES times (best batch)."""

TORQUE_LIMIT_TOLERANCE = 1e-6  # [N m]: a peak this far above the limit is within

R0_SEED_STREAM = 1
"""Monte Carlo r(0) comes from the generator seeded (seed, R0_SEED_STREAM),
apart from the positions' (diagrams.monte_carlo, seeded seed), so the
positions are the Monte Carlo tool's for the same seed."""

DEFINITIONS = {
    "collided": "the end effector left F (the free-space monitor's witness "
    "function ends the run at the crossing)",
    "min_clearance": "least distance [m] of the end effector to the wall and "
    "every obstacle over the run (summary.json min_clearance, their minimum)",
    "min_sphere_clearance": "least clearance [m] of the collision spheres "
    "to the obstacles (and the wall where it applies) over the run "
    "(summary.json min_clearance_spheres, their minimum); null without "
    "collision spheres; below 0: a link collision by the spheres",
    "min_link_distance": "SceneGraph's least signed distance [m] between the "
    "model's collision geometry and the obstacles over the run (summary.json "
    "min_signed_distance_links); null without collision geometry; below 0: a "
    "link collision by SceneGraph",
    "time_to_converge": "the time [s] after which ||q - phi(r)|| stays below "
    f"{CONVERGED_ERROR:g} rad to the end of the run "
    "(monte_carlo.time_to_converge); null: not within the run, or it left F",
    "mean_speed_error": "time average (trapezoid over the logged samples) of "
    "| speed - v_d | from the time to converge to the end; speed is ||xdot|| "
    "[m/s] for path.speed_law task, ||qdot|| [rad/s] for joint; null when "
    "the run did not converge",
    "max_abs_torque": "max over the logged samples and joints of |u_j| "
    "[N m, N for a prismatic joint], gravity compensation included",
    "max_torque_rate": "max over joints of |du_j/dt| [N m/s]. Continuous "
    "control: finite differences of consecutive logged samples with distinct "
    "times (integrator steps, and points of the steps' interpolants near the "
    "extremes). "
    "With a zero-order hold of period T the applied torque is a staircase "
    "whose derivative is 0 between samples and a jump at each: the largest "
    "jump from one held value to the next divided by T, the slope of the "
    "held sequence's linear interpolation (a bound on the slew rate an "
    "actuator would need to follow it)",
    "torque_energy": "integral of u^T u dt [N^2 m^2 s] over the run. "
    "Continuous: trapezoid over the logged samples. With a zero-order hold, "
    "exact for the staircase: Drake's Simulator logs at the end of a step, "
    "before the hold's update due then, so the sample at t_(i+1) holds the "
    "value applied on (t_i, t_(i+1)]: sum of |u(t_(i+1))|^2 (t_(i+1) - t_i)",
    "us_per_evaluation": "wall-clock microseconds of one evaluation of the "
    "controller's generalized_force and time derivatives "
    "(timing.controller_evaluation_us) at "
    f"{EVALUATION_SAMPLES} logged states of the run, a new one each call so "
    f"no cache survives, best of {EVALUATION_BATCHES} batches, the cost of "
    "writing the inputs removed; measured in the main process once every run "
    "has finished, one law after another, single-threaded: close to CPU time "
    "on an unloaded core. The CBF-QP's includes its QP solve, started from the "
    "previous evaluation's solution, which here is a state further away than "
    "in a run. Measured for the runs of each scenario as given only",
    "steps": "the Simulator's steps in the run (Simulator."
    "get_num_steps_taken: one per logged sample), up to its end or its exit "
    "from F; the integrator's own count also has the steps the witness "
    "function's isolation repeats",
    "qp": "the cbf_qp law's QP statistics (summary.json qp): solves, "
    "infeasible, first_infeasible_time, mean_solve_us, max_solve_us",
    "exceeds_torque_limit": "with a torque limit (--torque-limit, or the "
    "scenarios' own controller.cbf.torque_limit): max_abs_torque above the "
    f"limit by more than {TORQUE_LIMIT_TOLERANCE:g}; only the CBF-QP enforces "
    "the limit, the other laws are reported against it",
    "distributions": "over the Monte Carlo starts (or the r(0) study's): "
    "median, q1, q3 (linear interpolation between order statistics) and "
    "worst (the least min_clearance, the largest of the others) of the runs "
    "that did not fail; time_to_converge counts a run that did not converge "
    "as infinitely late, and a statistic that falls on such runs is null; "
    "mean_speed_error is over the converged runs only (count says how many)",
}
"""What each reported metric is and how it is computed (comparison.json)."""


# ---------------------------------------------------------------------------
# The laws compared.


def cbf_qp_available() -> bool:
    """Whether this version has the cbf_qp law (systems/cbf_qp_controller.py)."""
    try:
        from systems.cbf_qp_controller import CBF_QP as name
    except ImportError:
        return False
    return name == CBF_QP


@dataclass(frozen=True)
class Variant:
    """One law to compare: a law, and for cbf_qp its alpha [1/s]."""

    law: str
    alpha: float | None = None

    @property
    def name(self) -> str:
        """The key of its results, e.g. "naive" or "cbf_qp alpha=10"."""
        return self.law if self.alpha is None else f"{self.law} alpha={self.alpha:g}"

    @property
    def label(self) -> str:
        """Its legend entry."""
        label = blocks.LAW_STYLES[self.law]["label"]
        return label if self.alpha is None else rf"{label}, $\alpha$ = {self.alpha:g}"


def variants(alphas: Sequence[float], *, cbf_qp: bool | None = None) -> list[Variant]:
    """proposed, naive, quadratic and, when cbf_qp is available, one cbf_qp
    variant per alpha (in the given order)."""
    if cbf_qp is None:
        cbf_qp = cbf_qp_available()
    extra = [Variant(CBF_QP, float(alpha)) for alpha in alphas] if cbf_qp else []
    return [Variant(law) for law in LAWS] + extra


def variant_scenario(
    scenario: Scenario,
    variant: Variant,
    *,
    torque_limit: float | None = None,
    elbow: str | None = None,
) -> Scenario:
    """The scenario with the variant's law (and cbf_qp's alpha and torque
    limit), and the elbow branch when given."""
    result = scenario.copy()
    result.controller.law = variant.law
    if variant.alpha is not None:
        result.controller.cbf.alpha = variant.alpha
        result.controller.cbf.torque_limit = torque_limit
    if elbow is not None:
        result.initial.elbow = elbow
    return result


def variant_styles(runs: Sequence[Variant]) -> dict[str, dict]:
    """PlottedRun keywords of each variant, by name: the laws' LAW_STYLES,
    the cbf_qp variants one colour each along a sequential map."""
    sweep = [v for v in runs if v.alpha is not None]
    colors = dict(zip(sweep, blocks.alpha_colors(len(sweep)), strict=True))
    styles = {}
    for v in runs:
        style = dict(blocks.LAW_STYLES[v.law], label=v.label)
        if v in colors:
            style.update(color=colors[v], linestyle="-")
        styles[v.name] = style
    return styles


# ---------------------------------------------------------------------------
# The metrics of one run: pure functions of the logged data.


def _distinct_times(t, torque) -> tuple[np.ndarray, np.ndarray]:
    """The samples with increasing times; of equal times, the last."""
    t, torque = np.asarray(t, dtype=float), np.asarray(torque, dtype=float)
    keep = np.append(np.diff(t) > 0.0, True)
    return t[keep], torque[keep]


def max_torque_rate(t, torque, *, sample_period: float) -> np.ndarray | None:
    """max |du_j/dt| per joint, from logged samples (see DEFINITIONS).

    Args:
        t: sample times [s], shape (N,), non-decreasing.
        torque: the applied torque at those times, shape (N, n).
        sample_period: the zero-order hold's period T [s]; 0 for continuous
            control.

    Returns:
        Shape (n,), or None with fewer than two distinct times.
    """
    t, u = _distinct_times(t, torque)
    if t.size < 2:
        return None
    du = np.abs(np.diff(u, axis=0))
    if sample_period > 0.0:
        return du.max(axis=0) / sample_period
    return (du / np.diff(t)[:, None]).max(axis=0)


def torque_energy(t, torque, *, sample_period: float) -> float:
    """The integral of u^T u dt over the logged samples (see DEFINITIONS).

    Continuous control (sample_period 0): the trapezoid rule. With a hold:
    sum of |u(t_(i+1))|^2 (t_(i+1) - t_i), the logged value at the end of
    each interval being the one held over it.
    """
    t, u = _distinct_times(t, torque)
    if t.size < 2:
        return 0.0
    power = np.sum(u**2, axis=1)
    if sample_period > 0.0:
        return float(np.sum(power[1:] * np.diff(t)))
    return float(np.trapezoid(power, t))


def mean_speed_error(t, speed, v_d: float, since: float | None) -> float | None:
    """Time average of |speed - v_d| over [since, end] (trapezoid), or None
    when `since` is None or leaves no interval."""
    if since is None:
        return None
    t, speed = np.asarray(t, dtype=float), np.asarray(speed, dtype=float)
    after = t >= since
    t, error = t[after], np.abs(speed[after] - v_d)
    if t.size < 2 or not t[-1] > t[0]:
        return None
    return float(np.trapezoid(error, t) / (t[-1] - t[0]))


def run_metrics(
    trajectory: Trajectory,
    summary: dict,
    *,
    v_d: float,
    speed_law: str,
    sample_period: float,
    torque_limit: float | None = None,
    lead_in: bool = False,
) -> dict:
    """The compared metrics of one run (DEFINITIONS), from its logged data
    and its summary (the summary.json keys). With `lead_in` (path.lead_in)
    the time to converge is the summary's reached_path_after: the error of
    a lead-in run is below the threshold from t = 0."""
    tr = trajectory
    if lead_in:
        converged = summary["reached_path_after"]
    else:
        converged = time_to_converge(tr, summary)
    speed = tr.speed if speed_law == "task" else np.linalg.norm(tr.v, axis=1)
    peak = np.abs(tr.torque).max(axis=0)
    rate = max_torque_rate(tr.t, tr.torque, sample_period=sample_period)
    clearance = summary["min_clearance"]
    metrics = {
        "collided": bool(summary["collided"]),
        "collision": summary["collision"],
        "duration": float(tr.t[-1]),
        "min_clearance": float(min(clearance["boundary"], *clearance["obstacles"])),
        "min_clearance_by_circle": clearance,
        "min_sphere_clearance": _least_sphere_clearance(summary),
        "min_link_distance": summary.get("min_signed_distance_links"),
        "time_to_converge": converged,
        "final_tracking_error": summary["final_tracking_error"],
        "mean_speed_error": mean_speed_error(tr.t, speed, v_d, converged),
        "max_abs_torque": float(peak.max()),
        "max_abs_torque_by_joint": [float(x) for x in peak],
        "max_torque_rate": None if rate is None else float(rate.max()),
        "max_torque_rate_by_joint": None if rate is None else rate.tolist(),
        "torque_energy": torque_energy(tr.t, tr.torque, sample_period=sample_period),
        "actuator_saturated": summary["actuator_saturated"],
        "qp": summary.get("qp"),
        "wall_time_s": summary["wall_time_s"],
    }
    if torque_limit is not None:
        metrics["exceeds_torque_limit"] = bool(
            peak.max() > torque_limit + TORQUE_LIMIT_TOLERANCE
        )
    return metrics


def _least_sphere_clearance(summary: dict) -> float | None:
    values = [
        value
        for sphere in summary.get("min_clearance_spheres") or []
        for value in [*sphere["obstacles"], sphere["boundary"]]
        if value is not None
    ]
    return float(min(values)) if values else None


def failed_metrics(message: str) -> dict:
    """The entry of a run that an error stopped (a SimulationError, or any
    other exception, named by its type)."""
    return {"failed": message, "collided": False, "time_to_converge": None}


def evaluation_us(scenario: Scenario, trajectory: Trajectory) -> float:
    """The microseconds per evaluation of the scenario's controller on a
    run's logged states (DEFINITIONS["us_per_evaluation"])."""
    # This process's simulation of it (the one that ran it, on one worker).
    controller = cached_simulation(scenario).handles.controller
    run = ClosedLoopRun(
        wall_time_s=0.0,
        steps=0,
        t=trajectory.t,
        x=np.hstack([trajectory.q, trajectory.v]),
        g_r=np.column_stack([trajectory.g, trajectory.r]),
    )
    return controller_evaluation_us(
        run, controller, EVALUATION_SAMPLES, EVALUATION_BATCHES
    )


# ---------------------------------------------------------------------------
# Distributions and the best alpha: pure functions of the metrics.


def quantile(values: Sequence[float], p: float) -> float:
    """numpy's default (linear) quantile, where +inf may be among the values:
    a quantile that interpolates towards an infinite one is infinite."""
    x = np.sort(np.asarray(values, dtype=float))
    h = (x.size - 1) * p
    lo, hi = math.floor(h), math.ceil(h)
    if lo == hi or x[lo] == x[hi]:
        return float(x[lo])
    return float(x[lo] + (h - lo) * (x[hi] - x[lo]))


def distribution(values: Sequence[float], *, worst: str) -> dict:
    """count, median, q1, q3 and the worst value ("min" or "max"); a
    non-finite statistic is None (see DEFINITIONS["distributions"])."""
    if not values:
        return {"count": 0, "median": None, "q1": None, "q3": None, "worst": None}

    def finite(x):
        return float(x) if math.isfinite(x) else None

    return {
        "count": len(values),
        "median": finite(quantile(values, 0.5)),
        "q1": finite(quantile(values, 0.25)),
        "q3": finite(quantile(values, 0.75)),
        "worst": finite(min(values) if worst == "min" else max(values)),
    }


DISTRIBUTED = {
    "min_clearance": "min",
    "time_to_converge": "max",
    "mean_speed_error": "max",
    "max_abs_torque": "max",
    "max_torque_rate": "max",
    "torque_energy": "max",
}
"""The metrics whose distributions are reported, and which end is worst."""


def aggregate(runs: Sequence[dict]) -> dict:
    """Counts and distributions (DEFINITIONS) over the runs of one law."""
    done = [m for m in runs if "failed" not in m]
    result = {
        "runs": len(runs),
        "failed": len(runs) - len(done),
        "no_lead_in": sum("no_lead_in" in m for m in runs),
        "collisions": sum(m["collided"] for m in done),
        "converged": sum(m["time_to_converge"] is not None for m in done),
        "actuator_saturated": sum(m.get("actuator_saturated", False) for m in done),
    }
    qp = [m["qp"] for m in done if m.get("qp") is not None]
    result["qp_infeasible_runs"] = sum(q["infeasible"] > 0 for q in qp) if qp else None
    limits = [m["exceeds_torque_limit"] for m in done if "exceeds_torque_limit" in m]
    result["exceeds_torque_limit"] = sum(limits) if limits else None
    for metric, worst in DISTRIBUTED.items():
        if metric == "time_to_converge":
            values = [math.inf if m[metric] is None else m[metric] for m in done]
        else:
            values = [m[metric] for m in done if m[metric] is not None]
        result[metric] = distribution(values, worst=worst)
    return result


RUN_CRITERIA = {
    "collided": "min",
    "min_clearance": "max",
    "time_to_converge": "min",
    "mean_speed_error": "min",
    "max_abs_torque": "min",
    "max_torque_rate": "min",
    "torque_energy": "min",
    "us_per_evaluation": "min",
    "qp_infeasible": "min",
}
"""The metrics of one run that the best alpha is computed for, and which
way is better."""

AGGREGATE_CRITERIA = {
    "failed": "min",
    "collisions": "min",
    "converged": "max",
    "qp_infeasible_runs": "min",
    **{
        f"{metric} {statistic}": "max" if metric == "min_clearance" else "min"
        for metric in DISTRIBUTED
        for statistic in ("median", "worst")
    },
}
"""The same for the distributions over many starts."""

NEVER = ("time_to_converge",)
"""Metrics whose None means "never" (worst), not "undefined" (skipped)."""


def run_row(metrics: dict) -> dict:
    """The values of RUN_CRITERIA of one run's metrics (None: undefined,
    inf: never converged).

    A run that left F ended there: its clearance, peaks, energy and cost
    cover a shorter run and are not compared (None), so an alpha cannot
    look best on energy by crashing early; it never converged.
    """
    if "failed" in metrics:
        return dict.fromkeys(RUN_CRITERIA)
    qp = metrics.get("qp")
    row = {
        "collided": int(metrics["collided"]),
        "qp_infeasible": None if qp is None else qp["infeasible"],
    }
    for metric in RUN_CRITERIA:
        if metric not in row:
            row[metric] = None if metrics["collided"] else metrics.get(metric)
    if row["time_to_converge"] is None:
        row["time_to_converge"] = math.inf
    return row


def aggregate_row(totals: dict) -> dict:
    """The values of AGGREGATE_CRITERIA of one law's aggregate()."""
    names = ("failed", "collisions", "converged", "qp_infeasible_runs")
    row = {name: totals[name] for name in names}
    for metric in DISTRIBUTED:
        for statistic in ("median", "worst"):
            value = totals[metric][statistic]
            if value is None and metric in NEVER and totals[metric]["count"]:
                value = math.inf
            row[f"{metric} {statistic}"] = value
    return row


def best_alphas(table: Mapping[float, Mapping], criteria: Mapping[str, str]) -> dict:
    """For each metric, the alpha (or the alphas, on a tie) with the best value.

    Args:
        table: by alpha, the metrics' values; None is undefined and takes no
            part, inf is a value (e.g. never converged).
        criteria: by metric, "min" or "max": which way is better.

    Returns:
        By metric, {"alphas": [...], "value": v} (alphas in the table's
        order; values within a relative 1e-9 are a tie); no alphas and
        value None when no alpha has a value.
    """
    result = {}
    for metric, better in criteria.items():
        values = {
            alpha: row.get(metric)
            for alpha, row in table.items()
            if row.get(metric) is not None
        }
        if not values:
            result[metric] = {"alphas": [], "value": None}
            continue
        best = (min if better == "min" else max)(values.values())
        tied = [
            alpha
            for alpha, value in values.items()
            if value == best or math.isclose(value, best, rel_tol=1e-9)
        ]
        result[metric] = {
            "alphas": tied,
            "value": float(best) if math.isfinite(best) else None,
        }
    return result


def _alpha_table(entries: Mapping[str, dict], runs: Sequence[Variant], row) -> dict:
    return {v.alpha: row(entries[v.name]) for v in runs if v.alpha is not None}


# ---------------------------------------------------------------------------
# Running: one task is one law from one start, in a worker.


def _run_one(scenario: Scenario, variant: Variant, item: dict):
    """Builds (or reuses) the variant's simulation, runs it from the start
    and measures it: (simulation, result, metrics)."""
    start = item["start"]
    simulation = cached_simulation(
        variant_scenario(
            scenario,
            variant,
            torque_limit=item["torque_limit"],
            elbow=start.get("elbow"),
        )
    )
    r0 = start.get("r0")
    if start.get("r0_fraction") is not None:
        period = simulation.handles.path.period or 2.0 * math.pi
        r0 = start["r0_fraction"] * period
    if start.get("initial_joints") is not None:  # a redundant arm's sample
        result = simulation.run(joints=start["initial_joints"], r0=r0)
    else:
        result = simulation.run(end_effector=start.get("initial_end_effector"), r0=r0)
    path = simulation.scenario.path
    metrics = run_metrics(
        result.trajectory,
        result.summary,
        v_d=path.speed,
        speed_law=path.speed_law,
        sample_period=simulation.scenario.implementation.sample_period,
        torque_limit=item["torque_limit"],
        lead_in=path.lead_in,
    )
    return simulation, result, metrics


def run_start(scenario: Scenario, item: dict) -> dict:
    """Runs one variant from one start in this process (a run_tasks task).

    Args:
        item: "variant" ({law, alpha}), "torque_limit", "start" ({kind,
            index, initial_end_effector (or initial_joints for a redundant
            arm), elbow, r0 or r0_fraction}: None
            keeps the scenario's own; r0_fraction is r(0) as a fraction of
            the path's lap) and "keep_trajectory" (return the logged data,
            for the figures and the controller's cost).

    Returns:
        {"kind", "index", "variant", "start", "metrics"} and, when kept,
        "trajectory", "reference_points", "angular", "summary".
    """
    variant = Variant(**item["variant"])
    start = item["start"]
    outcome = {
        "kind": start["kind"],
        "index": start["index"],
        "variant": variant.name,
        "start": start,
    }
    try:
        simulation, result, metrics = _run_one(scenario, variant, item)
    except SimulationError as error:
        # Recorded, not raised: one failing run must not end the comparison.
        outcome["metrics"] = failed_metrics(str(error))
        return outcome
    except NoLeadIn as error:
        # a start with no lead-in: counted apart from the runs (no_lead_in)
        outcome["metrics"] = {
            "no_lead_in": str(error),
            "failed": f"NoLeadIn: {error}",
            "collided": False,
            "time_to_converge": None,
        }
        return outcome
    except Exception as error:  # noqa: BLE001 - any other error, named
        outcome["metrics"] = failed_metrics(f"{type(error).__name__}: {error}")
        return outcome
    metrics["r0"] = float(result.r0)
    metrics["steps"] = simulation.simulator.get_num_steps_taken()
    outcome["metrics"] = metrics
    if item["keep_trajectory"]:
        outcome["trajectory"] = result.trajectory
        outcome["reference_points"] = result.reference_points
        outcome["angular"] = result.angular
        outcome["summary"] = result.summary
    return outcome


def starts(
    scenario: Scenario, *, samples: int, seed: int, r0_study: bool
) -> tuple[list[dict], dict]:
    """The starts of a scenario: as given, the r(0) study's, the Monte Carlo's.

    Returns:
        (starts, rejected): each start a dict for run_start's "start";
        rejected: the Monte Carlo sampler's rejected draws by reason.
    """
    result = [{"kind": "given", "index": 0}]
    if r0_study:
        for i, r0 in enumerate(r0_grid(scenario, STUDY_POINTS)):
            result.append({"kind": "r0_study", "index": i, "r0": float(r0)})
    rejected = {}
    if samples > 0:
        positions = sample_initial_positions(scenario, samples, seed, rejected=rejected)
        fractions = np.random.default_rng([seed, R0_SEED_STREAM]).uniform(
            0.0, 1.0, samples
        )
        for sample, fraction in zip(positions, fractions, strict=True):
            start = {
                "kind": "monte_carlo",
                "index": sample["index"],
                "initial_end_effector": sample["initial_end_effector"],
                "elbow": sample["elbow"],
                "r0_fraction": float(fraction),
            }
            if "initial_joints" in sample:  # q(0) itself, for nq > d
                start["initial_joints"] = sample["initial_joints"]
            result.append(start)
    return result, rejected


@dataclass
class Comparison:
    """What run() produced.

    Attributes:
        data: the content of comparison.json.
        given: per scenario name, per variant name, the outcome of the run
            as given (run_start's, with its trajectory), for the figures.
        variants: the variants compared.
        scenarios: the scenarios, by name.
    """

    data: dict
    given: dict[str, dict[str, dict]] = field(repr=False)
    variants: list[Variant]
    scenarios: dict[str, Scenario] = field(repr=False)


def common_torque_limit(
    scenarios: Mapping[str, Scenario], torque_limit: float | None
) -> float | None:
    """The limit to compare under: --torque-limit, or else the scenarios'
    own controller.cbf.torque_limit when they all set the same one.

    Raises:
        ScenarioError: no --torque-limit, and the scenarios' own limits differ
            (or some have none), naming --torque-limit.
    """
    if torque_limit is not None:
        return torque_limit
    own = {name: s.controller.cbf.torque_limit for name, s in scenarios.items()}
    if len(set(own.values())) > 1:
        given = ", ".join(f"{name}: {limit}" for name, limit in own.items())
        raise ScenarioError(
            "--torque-limit: the scenarios' controller.cbf.torque_limit differ "
            f"({given}); give --torque-limit to compare them under one limit"
        )
    return next(iter(own.values()))


# ---------------------------------------------------------------------------
# The runs finished so far: comparison.partial.jsonl.

PARTIAL_NAME = "comparison.partial.jsonl"
"""In the output folder: a header naming the comparison, then one line per
finished run (run_start's outcome and its scenario's name), appended as the
runs finish; write_outputs removes it once comparison.json is written."""


def partial_header(
    scenarios: Mapping[str, Scenario],
    *,
    alphas: Sequence[float],
    torque_limit: float | None,
    samples: int,
    seed: int,
    r0_study: bool,
) -> dict:
    """What a comparison's runs depend on: the first line of its partial file.

    Args:
        torque_limit: the limit compared under (common_torque_limit's).
    """
    return {
        "scenario_digests": {name: scenario_digest(s) for name, s in scenarios.items()},
        "code_digest": code_digest(),
        "alphas": [float(a) for a in alphas],
        "torque_limit": torque_limit,
        "samples": samples,
        "seed": seed,
        "r0_study": bool(r0_study),
        "cbf_qp_available": cbf_qp_available(),
    }


def _run_key(name: str, kind: str, index: int, variant: str) -> tuple:
    return (name, kind, index, variant)


def _item_key(name: str, item: dict) -> tuple:
    start = item["start"]
    return _run_key(
        name, start["kind"], start["index"], Variant(**item["variant"]).name
    )


def _encode_array(array) -> dict | None:
    """An array as JSON, exactly: dtype, shape and its bytes in base64."""
    if array is None:
        return None
    array = np.ascontiguousarray(array)
    return {
        "dtype": array.dtype.str,
        "shape": list(array.shape),
        "base64": base64.b64encode(array.tobytes()).decode("ascii"),
    }


def _decode_array(data: dict | None) -> np.ndarray | None:
    if data is None:
        return None
    raw = base64.b64decode(data["base64"])
    return np.frombuffer(raw, dtype=data["dtype"]).reshape(data["shape"]).copy()


def partial_line(name: str, outcome: dict) -> str:
    """One finished run of scenario `name` as a line of the partial file; its
    logged data, where kept, to the last bit."""
    line = {"scenario": name}
    for key, value in outcome.items():
        if key == "trajectory":
            value = {
                f.name: _encode_array(getattr(value, f.name)) for f in fields(value)
            }
        elif key in ("reference_points", "angular"):
            value = _encode_array(value)
        line[key] = value
    return json.dumps(line)


def _outcome_of_line(line: dict) -> tuple[str, dict]:
    """(scenario name, outcome) of a line that partial_line wrote."""
    outcome = dict(line)
    name = outcome.pop("scenario")
    if "trajectory" in outcome:
        outcome["trajectory"] = Trajectory(
            **{key: _decode_array(data) for key, data in outcome["trajectory"].items()}
        )
        for key in ("reference_points", "angular"):
            outcome[key] = _decode_array(outcome[key])
    return name, outcome


def read_partial(path: Path, header: dict) -> dict:
    """The finished runs of a partial file written by the same comparison, by
    (scenario, kind, index, variant); {} when there is no file.

    Raises:
        ScenarioError: naming --resume, the file is from a different
            comparison (scenarios, code, --alphas, --torque-limit, --samples,
            --seed or --r0-study differ) or its header is unreadable.
    """
    differs = (
        "comparison (the scenarios, the code, --alphas, --torque-limit, "
        "--samples, --seed or --r0-study"
    )
    finished = {}
    for line in partial_entries(path, header, differs):
        name, outcome = _outcome_of_line(line)
        key = _run_key(name, outcome["kind"], outcome["index"], outcome["variant"])
        finished[key] = outcome
    return finished


def _start_partial(path: Path, header: dict, finished: dict) -> None:
    """(Re)writes the partial file: the header and each finished run once,
    dropping a line that a killed run left cut short."""
    lines = [json.dumps(header)]
    lines += [partial_line(key[0], outcome) for key, outcome in finished.items()]
    write_text_atomically("\n".join(lines) + "\n", path)


def run(
    *,
    scenarios: Mapping[str, Scenario],
    alphas: Sequence[float] = DEFAULT_ALPHAS,
    torque_limit: float | None = None,
    samples: int = 0,
    seed: int = 0,
    r0_study: bool = False,
    workers: int | None = None,
    dask_scheduler: str | None = None,
    command: str | None = None,
    progress: Callable | None = None,
    output_dir: Path | str | None = None,
    resume: bool = False,
) -> Comparison:
    """Runs every law on every scenario; nothing is printed, and nothing is
    written without `output_dir`.

    Args:
        scenarios: by name (the name of its results and figures), each run
            as given: its initial state, r0, implementation and duration.
        alphas: the cbf_qp law's alphas [1/s], each a variant (when this
            version has the law).
        torque_limit: the cbf_qp law's torque limit, and the limit the other
            laws' peaks are reported against; None: the scenarios' own
            controller.cbf.torque_limit (common_torque_limit).
        samples: Monte Carlo starts per scenario (0: none).
        seed: the Monte Carlo seed.
        r0_study: also the 24 values of r(0) of the paper's study.
        workers: local processes (default one per core); 1: this process.
        dask_scheduler: run on the Dask scheduler at this address instead.
        command: the command line, recorded in the result.
        progress: called as progress(done, total, outcome) after each run.
        output_dir: where to save the runs as they finish (PARTIAL_NAME),
            for `resume`; None saves nothing.
        resume: run only the runs that the partial file in `output_dir`
            does not hold; the others are read from it.

    Returns:
        The Comparison. The runs' results, and with them comparison.json,
        are the same whether the runs were resumed or not; the wall times
        and the controller's cost are measured again.

    Raises:
        ScenarioError: `resume` with a partial file of another comparison.
    """
    if dask_scheduler is not None:
        require_dask()
    torque_limit = common_torque_limit(scenarios, torque_limit)
    cbf_qp = cbf_qp_available()
    compared = variants(alphas, cbf_qp=cbf_qp)
    started = time.perf_counter()
    plans = {}
    for name, scenario in scenarios.items():
        scenario_starts, rejected = starts(
            scenario, samples=samples, seed=seed, r0_study=r0_study
        )
        items = [
            {
                "variant": {"law": v.law, "alpha": v.alpha},
                "torque_limit": torque_limit,
                "start": start,
                "keep_trajectory": start["kind"] == "given",
            }
            for start in scenario_starts
            for v in compared
        ]
        plans[name] = (items, rejected)
    total = sum(len(items) for items, _ in plans.values())
    finished = {}
    partial_path = None
    if output_dir is not None:
        partial_path = Path(output_dir) / PARTIAL_NAME
        header = partial_header(
            scenarios,
            alphas=alphas,
            torque_limit=torque_limit,
            samples=samples,
            seed=seed,
            r0_study=r0_study,
        )
        finished = read_partial(partial_path, header) if resume else {}
        partial_path.parent.mkdir(parents=True, exist_ok=True)
        _start_partial(partial_path, header, finished)
    done = len(finished)
    outcomes = {}
    with open(partial_path, "a") if partial_path else nullcontext() as partial:
        for name, (items, _) in plans.items():
            pending = [item for item in items if _item_key(name, item) not in finished]
            # No pool (or cluster client) for a scenario whose runs are all saved.
            stream = None
            if pending:
                stream = run_tasks(
                    scenarios[name],
                    pending,
                    task=run_start,
                    workers=workers,
                    dask_scheduler=dask_scheduler,
                )
            try:
                for outcome in stream or ():
                    if partial is not None:
                        partial.write(partial_line(name, outcome) + "\n")
                        partial.flush()
                        os.fsync(partial.fileno())
                    key = (outcome["kind"], outcome["index"], outcome["variant"])
                    finished[_run_key(name, *key)] = outcome
                    done += 1
                    if progress is not None:
                        progress(done, total, outcome)
            finally:
                if stream is not None:
                    stream.close()  # stops the pool or cancels the cluster's futures
            # In the order of the runs, however they finished or were saved.
            outcomes[name] = [finished[_item_key(name, item)] for item in items]
            # Timed here, one law after another, with no worker competing.
            for outcome in outcomes[name]:
                if "trajectory" in outcome:
                    variant = next(v for v in compared if v.name == outcome["variant"])
                    outcome["metrics"]["us_per_evaluation"] = evaluation_us(
                        variant_scenario(
                            scenarios[name], variant, torque_limit=torque_limit
                        ),
                        outcome["trajectory"],
                    )
    data = {
        "command": command,
        "settings": {
            "laws": [v.name for v in compared],
            "alphas": [float(a) for a in alphas],
            "torque_limit": torque_limit,
            "samples": samples,
            "seed": seed,
            "r0_study": r0_study,
            "cbf_qp_available": cbf_qp,
            "converged_error": CONVERGED_ERROR,
        },
        "definitions": DEFINITIONS,
        "scenarios": {},
    }
    if not cbf_qp:
        data["settings"]["note"] = (
            "the cbf_qp law is not in this version of navtrack: "
            "only proposed, naive and quadratic are compared"
        )
    given = {}
    for name, scenario in scenarios.items():
        entry, given[name] = _scenario_result(
            scenario, compared, outcomes[name], plans[name][1], samples, r0_study
        )
        data["scenarios"][name] = entry
    data["wall_time_s"] = time.perf_counter() - started
    return Comparison(
        data=data, given=given, variants=compared, scenarios=dict(scenarios)
    )


def _scenario_result(scenario, compared, outcomes, rejected, samples, r0_study):
    """The scenario's entry of comparison.json, and its runs as given."""
    by_kind = {}
    for outcome in outcomes:
        by_kind.setdefault(outcome["kind"], {}).setdefault(outcome["index"], {})[
            outcome["variant"]
        ] = outcome
    given = by_kind["given"][0]
    runs = {v.name: given[v.name]["metrics"] for v in compared}
    entry = {
        "scenario": scenario.to_dict(),
        "runs": runs,
        "best_alpha": best_alphas(_alpha_table(runs, compared, run_row), RUN_CRITERIA),
    }
    kinds = (["r0_study"] if r0_study else []) + (["monte_carlo"] if samples else [])
    for kind in kinds:
        found = by_kind.get(kind, {})
        rows = []
        for index in sorted(found):
            first = found[index][compared[0].name]
            row = {
                key: value
                for key, value in first["start"].items()
                if key not in ("kind", "r0_fraction")
            }
            # Every law that ran has the same r(0); a failed one has none.
            r0s = [
                o["metrics"]["r0"]
                for o in found[index].values()
                if "r0" in o["metrics"]
            ]
            row["r0"] = r0s[0] if r0s else first["start"].get("r0")
            row.update({v.name: found[index][v.name]["metrics"] for v in compared})
            rows.append(row)
        totals = {v.name: aggregate([row[v.name] for row in rows]) for v in compared}
        entry[kind] = {
            "starts": rows,
            "totals": totals,
            "best_alpha": best_alphas(
                _alpha_table(totals, compared, aggregate_row), AGGREGATE_CRITERIA
            ),
        }
        if kind == "monte_carlo":
            entry[kind]["rejected_draws"] = rejected
    return entry, given


# ---------------------------------------------------------------------------
# The report: comparison.md.

RUN_COLUMNS = (
    ("left F", "collided"),
    ("min clearance [m]", "min_clearance"),
    ("time to converge [s]", "time_to_converge"),
    ("mean abs(speed - v_d) after [{speed}]", "mean_speed_error"),
    ("max abs(u) [{torque}]", "max_abs_torque"),
    ("max abs(du/dt) [{torque}/s]", "max_torque_rate"),
    ("int u^T u dt [({torque})^2 s]", "torque_energy"),
    ("us per evaluation", "us_per_evaluation"),
)
"""The columns of a table of runs: heading and metric."""

METRIC_NAMES = {
    "collided": "left F",
    "failed": "runs that failed (an error stopped them)",
    "collisions": "runs that left F",
    "converged": "runs converged",
    "qp_infeasible": "infeasible QPs",
    "qp_infeasible_runs": "runs with an infeasible QP",
    "min_clearance": "min clearance",
    "time_to_converge": "time to converge",
    "mean_speed_error": "mean abs(speed - v_d) after convergence",
    "max_abs_torque": "max abs(u)",
    "max_torque_rate": "max abs(du/dt)",
    "torque_energy": "int u^T u dt",
    "us_per_evaluation": "us per evaluation",
}


def _number(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        return "never"
    return f"{value:.{digits}g}"


def _units(scenario: Scenario, angular) -> dict:
    prismatic = angular is not None and not all(angular)
    return {
        "speed": "m/s" if scenario.path.speed_law == "task" else "rad/s",
        "torque": "N" if prismatic and not any(angular) else "N m",
    }


def _run_cells(metrics: dict, duration: float) -> list[str]:
    if "failed" in metrics:
        return [f"failed: {metrics['failed']}"] + ["-"] * (len(RUN_COLUMNS) - 1)
    cells = []
    for _, metric in RUN_COLUMNS:
        value = metrics.get(metric)
        if metric == "collided":
            collision = metrics["collision"]
            cell = (
                f"at {collision['time']:.4g} s, into "
                f"{blocks.obstacle_name(collision['obstacle'])} "
                f"(cause: {collision['cause']})"
                if value
                else "no"
            )
        elif metric == "time_to_converge" and value is None:
            cell = "left F" if metrics["collided"] else f"not within {duration:g} s"
        elif metric == "max_abs_torque" and metrics["actuator_saturated"]:
            cell = f"{_number(value)} (above the model's effort limit: clipped)"
        else:
            cell = _number(value)
        cells.append(cell)
    qp = metrics.get("qp")
    if qp is not None:
        first = qp["first_infeasible_time"]
        cells.append(
            f"{qp['solves']} / {qp['infeasible']}"
            + ("" if first is None else f" (first at {first:.4g} s)")
        )
    if "exceeds_torque_limit" in metrics:
        cells.append("no" if metrics["exceeds_torque_limit"] else "yes")
    return cells


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    width = len(header)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * width]
    for row in rows:
        cells = list(row) + ["-"] * (width - len(row))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _runs_table(data: dict, entry: dict, units: dict, duration: float) -> list[str]:
    limit = data["settings"]["torque_limit"]
    header = ["law"] + [h.format(**units) for h, _ in RUN_COLUMNS]
    cbf = any(m.get("qp") is not None for m in entry["runs"].values())
    if cbf:
        header.append("QP solves / infeasible")
    if limit is not None:
        header.append(f"abs(u) within {limit:g} {units['torque']}")
    rows = []
    for name, metrics in entry["runs"].items():
        cells = _run_cells(metrics, duration)
        if cbf and metrics.get("qp") is None and "failed" not in metrics:
            cells.insert(len(RUN_COLUMNS), "-")
        rows.append([name] + cells)
    return _table(header, rows)


def _spread(d: dict, metric: str) -> str:
    if d["count"] == 0:
        return "-"
    text = (
        f"{_number(d['median'])} [{_number(d['q1'])}, {_number(d['q3'])}], "
        f"{_number(d['worst'])}"
    )
    if metric == "time_to_converge":
        text = text.replace("-", "never")
    return text


def _totals_table(totals: dict, units: dict) -> list[str]:
    header = ["law", "left F", "converged"]
    header += [
        h.format(**units) + ": median [q1, q3], worst"
        for h, metric in RUN_COLUMNS
        if metric in DISTRIBUTED
    ]
    cbf = any(t["qp_infeasible_runs"] is not None for t in totals.values())
    if cbf:
        header.append("runs with an infeasible QP")
    limited = any(t["exceeds_torque_limit"] is not None for t in totals.values())
    if limited:
        header.append("runs above the torque limit")
    clipped = any(t["actuator_saturated"] for t in totals.values())
    if clipped:
        header.append("runs above the model's effort limit (clipped)")
    rows = []
    for name, t in totals.items():
        ran = t["runs"] - t["failed"]
        row = [
            name,
            f"{t['collisions']} of {ran}",
            f"{t['converged']} of {ran}",
        ]
        row += [
            _spread(t[metric], metric)
            for _, metric in RUN_COLUMNS
            if metric in DISTRIBUTED
        ]
        if cbf:
            row.append(_number(t["qp_infeasible_runs"]))
        if limited:
            row.append(_number(t["exceeds_torque_limit"]))
        if clipped:
            row.append(_number(t["actuator_saturated"]))
        if t["failed"]:
            row[0] += f" ({t['failed']} failed)"
        rows.append(row)
    return _table(header, rows)


BEST_RUN_NOTE = (
    "Best alpha for each metric, computed over the cbf_qp rows above (ties all "
    "listed; no single alpha is picked). Runs that left F count for 'left F' "
    "and as never converged, and take no part in the other metrics: they "
    "ended early."
)
BEST_STUDY_NOTE = (
    "Best alpha for each statistic, computed over the cbf_qp rows above (ties "
    "all listed; no single alpha is picked). The distributions include runs "
    "that left F, which end there."
)


def _best_alpha_table(best: dict, note: str) -> list[str]:
    rows = []
    for metric, found in best.items():
        name, _, statistic = metric.partition(" ")
        label = METRIC_NAMES.get(name, name) + (f" ({statistic})" if statistic else "")
        alphas = ", ".join(f"{a:g}" for a in found["alphas"]) or "none has a value"
        value = found["value"]
        shown = "never" if value is None and found["alphas"] else _number(value)
        rows.append([label, alphas, shown])
    return [
        note,
        "",
        *_table(["metric", "best alpha [1/s]", "value"], rows),
    ]


def _r0_table(study: dict, names: Sequence[str]) -> list[str]:
    rows = []
    for row in study["starts"]:
        cells = [f"{math.degrees(row['r0']):.0f}"]
        for name in names:
            m = row[name]
            if "failed" in m:
                cells.append("failed")
            elif m["collided"]:
                cells.append(f"left F at {m['collision']['time']:.3g} s")
            else:
                cells.append(f"{1e3 * m['min_clearance']:.1f} mm")
        rows.append(cells)
    return [
        "Per r(0): the time it left F, or its least clearance:",
        "",
        *_table(["r(0) [deg]", *names], rows),
    ]


def format_report(comparison: Comparison) -> str:
    """comparison.md: the command, and per scenario the tables and figures."""
    data = comparison.data
    settings = data["settings"]
    sweep = any(v.alpha is not None for v in comparison.variants)
    lines = ["# Comparison of the control laws", ""]
    if data["command"]:
        lines += ["```sh", data["command"], "```", ""]
    limit = settings["torque_limit"]
    lines.append(
        f"Laws: {', '.join(settings['laws'])}. Torque limit: "
        f"{'none' if limit is None else f'{limit:g}'}. Converged: "
        f"||q - phi(r)|| below {settings['converged_error']:g} rad for good. "
        f"Wall time {data['wall_time_s']:.0f} s."
    )
    if "note" in settings:
        lines += ["", f"Note: {settings['note']}."]
    for name, entry in data["scenarios"].items():
        given = comparison.given[name]
        first = next(iter(given.values()))
        scenario = comparison.scenarios[name]
        units = _units(scenario, first.get("angular"))
        impl = scenario.implementation
        duration = scenario.simulation.duration
        configuration = (
            "continuous"
            if impl.sample_period == 0 and impl.filter_time_constant == 0
            else f"filter {impl.filter_time_constant:g} s, "
            f"hold {impl.sample_period:g} s"
        )
        r0 = first["metrics"].get("r0")
        lines += [
            "",
            f"## {name}",
            "",
            f"As given: r(0) = {_number(r0)} rad, {duration:g} s, {configuration}, "
            f"v_d = {scenario.path.speed:g} {units['speed']}.",
            "",
            *_runs_table(data, entry, units, duration),
        ]
        if sweep:
            lines += ["", *_best_alpha_table(entry["best_alpha"], BEST_RUN_NOTE)]
        lines += [""] + [
            f"![{name}: {figure}]({file})"
            for figure, file in entry["figures"].items()
            if figure in SCENARIO_FIGURES
        ]
        for kind, title in (
            ("r0_study", f"r(0) study ({STUDY_POINTS} values, every 15 degrees)"),
            ("monte_carlo", "Monte Carlo"),
        ):
            if kind not in entry:
                continue
            study = entry[kind]
            lines += ["", f"### {title}", ""]
            if kind == "monte_carlo":
                lines += [
                    f"{len(study['starts'])} starts uniform in F, r(0) uniform over "
                    f"a lap, seed {settings['seed']}; rejected draws "
                    f"{study['rejected_draws']}.",
                    "",
                ]
            lines += _totals_table(study["totals"], units)
            if sweep:
                lines += ["", *_best_alpha_table(study["best_alpha"], BEST_STUDY_NOTE)]
            if kind == "r0_study":
                lines += ["", *_r0_table(study, list(study["totals"]))]
            lines += ["", f"![{name}: {kind}]({entry['figures'][kind]})"]
    lines += ["", "## Definitions", ""]
    lines += [f"- **{key}**: {text}." for key, text in data["definitions"].items()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# Figures.

SCENARIO_FIGURES = ("workspace", "clearance", "tracking_error", "speed", "torques")
"""The figures of each scenario's runs as given, by name (file
<scenario>_<name>.png); "r0_study" and "monte_carlo" add box plots."""


def _plotted_runs(comparison: Comparison, name: str) -> list:
    styles = variant_styles(comparison.variants)
    given = comparison.given[name]
    return [
        blocks.PlottedRun(
            given[v.name]["trajectory"],
            given[v.name]["summary"],
            name=v.name,
            **styles[v.name],
        )
        for v in comparison.variants
        if "trajectory" in given[v.name]
    ]


def scenario_figures(comparison: Comparison, name: str) -> dict:
    """The figures of one scenario, by name (SCENARIO_FIGURES, then the
    studies' box plots)."""
    entry = comparison.data["scenarios"][name]
    scenario = comparison.scenarios[name]
    runs = _plotted_runs(comparison, name)
    first = comparison.given[name][comparison.variants[0].name]
    angular = first.get("angular")
    units = _units(scenario, angular)
    result = {}
    if runs:  # none when every run as given failed
        result = _given_figures(scenario, name, runs, first, angular)
    for kind, what in (("r0_study", "r(0) study"), ("monte_carlo", "Monte Carlo")):
        if kind in entry:
            study = entry[kind]
            styles = variant_styles(comparison.variants)
            result[kind] = blocks.figure_distributions(
                study["starts"],
                {v.name: styles[v.name]["color"] for v in comparison.variants},
                torque_unit=units["torque"],
                title=f"{name}: {what}, {len(study['starts'])} starts",
            )
    return result


def _given_figures(scenario, name, runs, first, angular) -> dict:
    # A SphereWorld for the paper's case, a ShapeWorld for any other: both
    # are drawn by figures.draw_workspace.
    world = scenario.world()
    zoom = blocks.zoom_window(runs)
    return {
        "workspace": blocks.figure_traces(
            world, runs, first.get("reference_points"), title=f"{name}: traces in F"
        ),
        "clearance": blocks.figure_clearance(runs, title=f"{name}: least clearance"),
        "tracking_error": blocks.figure_tracking_error(
            runs, zoom_end=zoom, title=f"{name}: tracking error", angular=angular
        ),
        "speed": blocks.figure_speed(
            runs,
            v_d=scenario.path.speed,
            speed_law=scenario.path.speed_law,
            zoom_end=zoom,
            title=f"{name}: speed",
        ),
        "torques": blocks.figure_torques(
            runs, zoom_end=zoom, title=f"{name}: torques", angular=angular
        ),
    }


def write_outputs(comparison: Comparison, output_dir) -> list[Path]:
    """Writes the figures, comparison.md and, last, comparison.json, and
    then removes the runs saved in `output_dir` (PARTIAL_NAME), which it
    holds in full.

    Every file is rendered first and then written atomically, so an
    interruption leaves no partial file, and comparison.json exists only
    when everything else was written.

    Returns:
        The files written.
    """
    output_dir = Path(output_dir)
    files = {}
    for name in comparison.data["scenarios"]:
        entry = comparison.data["scenarios"][name]
        entry["figures"] = {}
        for figure, fig in scenario_figures(comparison, name).items():
            filename = f"{name}_{figure}.png"
            entry["figures"][figure] = filename
            files[output_dir / filename] = blocks.figure_png(fig)
    report = format_report(comparison)
    for path, png in files.items():
        write_bytes_atomically(png, path)
    write_text_atomically(report, output_dir / "comparison.md")
    write_json_atomically(comparison.data, output_dir / "comparison.json")
    (output_dir / PARTIAL_NAME).unlink(missing_ok=True)
    return [*files, output_dir / "comparison.md", output_dir / "comparison.json"]


# ---------------------------------------------------------------------------
# The command line.


def parse_alphas(text: str) -> list[float]:
    """The values of --alphas: comma-separated numbers > 0, none repeated.

    Raises:
        ScenarioError: naming --alphas.
    """
    try:
        alphas = [float(part) for part in text.split(",")]
    except ValueError:
        alphas = []
    if not alphas or not all(math.isfinite(a) and a > 0 for a in alphas):
        raise ScenarioError(
            f"--alphas: must be comma-separated numbers > 0 (e.g. 1,3,10,30), "
            f"got {text!r}"
        )
    if len(set(alphas)) != len(alphas):
        raise ScenarioError(f"--alphas: a value is repeated in {text!r}")
    return alphas


def scenario_names(files: Sequence[str]) -> list[str]:
    """A name per scenario file: its stem, with -2, -3, ... on a repeat."""
    names = []
    for file in files:
        stem = Path(file).stem
        name, count = stem, 1
        while name in names:
            count += 1
            name = f"{stem}-{count}"
        names.append(name)
    return names


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--scenario",
        action="append",
        required=True,
        help="scenario YAML file (repeat the flag for more scenarios)",
    )
    parser.add_argument(
        "--samples",
        type=int,
        default=0,
        help="Monte Carlo starts per scenario, r(0) uniform over a lap (default 0)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the Monte Carlo")
    parser.add_argument(
        "--alphas",
        default=",".join(f"{a:g}" for a in DEFAULT_ALPHAS),
        help="the cbf_qp law's alphas [1/s], one run each (default %(default)s)",
    )
    parser.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        help="the cbf_qp law's |u_j| limit (N m or N); the other laws' peaks "
        "are reported against it (default: the scenarios' own "
        "controller.cbf.torque_limit, none if they set none)",
    )
    parser.add_argument(
        "--r0-study",
        action="store_true",
        help=f"also the scenario's start with {STUDY_POINTS} values of r(0), "
        "every 15 degrees (the paper experiment's r(0) study)",
    )
    add_pool_options(parser)
    add_simulation_options(parser)
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted comparison in --output (the same command "
        "otherwise): only the runs it had not finished are run",
    )
    parser.add_argument("--output", required=True, help="folder for the results")
    args = parser.parse_args(argv)
    args.started = time.time()
    arguments = sys.argv[1:] if argv is None else list(argv)
    args.command = shlex.join(["python", "-m", "diagrams.compare", *arguments])
    try:
        return _main(args)
    except KeyboardInterrupt:
        print(f"\n{_interrupted_message(args)}", file=sys.stderr)
        return 130


def _interrupted_message(args) -> str:
    """What a Ctrl-C left on disk, for any moment of a comparison."""
    return f"interrupted: {_saved_message(args)}"


def _saved_message(args) -> str:
    """What a comparison that ended early left on disk, for any moment of it."""
    output = Path(args.output)
    result = output / "comparison.json"
    if result.exists() and result.stat().st_mtime >= args.started:
        return f"the results in {result} were already complete"
    partial = output / PARTIAL_NAME
    if partial.exists():
        try:
            lines = partial.read_text().splitlines()[1:]
        except OSError:
            lines = []
        done = 0
        for line in lines:
            try:
                json.loads(line)
                done += 1
            except json.JSONDecodeError:
                pass  # a line cut short by the interruption
        if done:
            return (
                f"the finished runs ({done}) are saved in {partial}; run the "
                "same command with --resume to continue"
            )
    return "no run had finished: nothing is saved"


def _print_progress(done: int, total: int, outcome: dict) -> None:
    m = outcome["metrics"]
    if "failed" in m:
        status = f"failed: {m['failed']}"
    elif m["collided"]:
        status = f"left F at {m['collision']['time']:.3g} s"
    else:
        status = f"min clearance {1e3 * m['min_clearance']:.1f} mm"
    print(
        f"[{done}/{total}] {outcome['kind']} {outcome['index']}, "
        f"{outcome['variant']}: {status}",
        flush=True,
    )


def _main(args) -> int:
    try:
        alphas = parse_alphas(args.alphas)
        if args.samples < 0:
            raise ScenarioError(f"--samples: must be >= 0, got {args.samples}")
        if args.seed < 0:
            raise ScenarioError(f"--seed: must be >= 0, got {args.seed}")
        limit = args.torque_limit
        if limit is not None and not 0 < limit < math.inf:
            raise ScenarioError(f"--torque-limit: must be a number > 0, got {limit}")
        check_pool_options(args)
        scenarios = {}
        for name, file in zip(
            scenario_names(args.scenario), args.scenario, strict=True
        ):
            scenario = load_scenario(file)
            apply_simulation_options(scenario, args)
            scenarios[name] = scenario
        limit = common_torque_limit(scenarios, limit)
        output_dir = prepare_output_folder(args.output)
        if args.resume:  # refused here, before anything runs
            read_partial(
                output_dir / PARTIAL_NAME,
                partial_header(
                    scenarios,
                    alphas=alphas,
                    torque_limit=limit,
                    samples=args.samples,
                    seed=args.seed,
                    r0_study=args.r0_study,
                ),
            )
    except (ScenarioError, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not cbf_qp_available():
        print(
            "note: this version has no cbf_qp law; comparing proposed, naive "
            "and quadratic (--alphas is not used)",
            file=sys.stderr,
        )
    try:
        comparison = run(
            scenarios=scenarios,
            alphas=alphas,
            torque_limit=limit,
            samples=args.samples,
            seed=args.seed,
            r0_study=args.r0_study,
            workers=args.workers,
            dask_scheduler=args.dask_scheduler,
            command=args.command,
            progress=_print_progress,
            output_dir=output_dir,
            resume=args.resume,
        )
    except (OSError, RuntimeError) as error:  # WorkerDied, a Dask scheduler
        print(f"error: {error}; {_saved_message(args)}", file=sys.stderr)
        return 1
    try:
        written = write_outputs(comparison, output_dir)
    except Exception:
        # A bug: its traceback follows; the runs are kept for --resume.
        print(
            f"error while writing the results: {_saved_message(args)}",
            file=sys.stderr,
        )
        raise
    print(f"wrote {len(written)} files to {output_dir}: comparison.json, comparison.md")
    # The results are complete: a Ctrl-C from here on, while the interpreter
    # shuts down, would otherwise kill it by the signal without a word.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return 0


if __name__ == "__main__":
    # As diagrams.monte_carlo does: the importable module's main, whose task
    # functions a Dask worker imports by name rather than receiving this
    # __main__ module's by value, with its globals.
    from diagrams.compare import main as module_main

    sys.exit(module_main())
