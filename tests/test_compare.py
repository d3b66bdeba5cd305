"""The comparison: its metrics against closed forms, the distributions and the
best-alpha choice on hand-made tables, the command line and its refusals."""

import json
import math
import os
import re
import subprocess
import sys
from dataclasses import fields

import numpy as np
import pytest

from diagrams import compare
from diagrams.compare import (
    DISTRIBUTED,
    RUN_CRITERIA,
    aggregate,
    best_alphas,
    distribution,
    max_torque_rate,
    mean_speed_error,
    parse_alphas,
    quantile,
    run_row,
    scenario_names,
    starts,
    torque_energy,
)
from diagrams.scenario import ScenarioError, load_scenario
from tests.conftest import PAPER_SCENARIO, REPO, run_module
from tests.test_monte_carlo import interrupt_stalled_run

# ---------------------------------------------------------------------------
# Metrics of one run against closed forms.


def test_continuous_energy_and_rate_of_a_ramp_and_a_sine():
    # u(t) = (a t, b sin(w t)) on [0, T], sampled every h, one sample repeated
    # (a logger may log one time twice).
    a, b, w, T, h = 3.0, 2.0, 5.0, 2.0, 1e-3
    t = np.arange(0.0, T + h / 2, h)
    u = np.column_stack([a * t, b * np.sin(w * t)])
    t, u = np.insert(t, 7, t[7]), np.insert(u, 7, u[7], axis=0)
    # The trapezoid rule of a quadratic f on a uniform grid errs by exactly
    # T h^2 f'' / 12; for the sine, by at most T h^2 max|f''| / 12.
    exact_ramp = a**2 * T**3 / 3 + T * h**2 * 2 * a**2 / 12
    exact_sine = b**2 * (T / 2 - math.sin(2 * w * T) / (4 * w))
    sine_bound = T * h**2 * 2 * b**2 * w**2 / 12
    dut = torque_energy(t, u, sample_period=0.0)
    assert abs(dut - exact_ramp - exact_sine) <= sine_bound
    rate = max_torque_rate(t, u, sample_period=0.0)
    np.testing.assert_allclose(rate[0], a, rtol=1e-12)
    # (sin(w t_(i+1)) - sin(w t_i)) / h = 2 sin(w h / 2) / h cos(w m_i) with
    # m_i the midpoint: at most w (1 - (w h)^2 / 24); some w m_i lies within
    # w h / 2 of a multiple of pi, where |cos| >= 1 - (w h)^2 / 8.
    lowest = b * w * (1 - (w * h) ** 2 / 24) * (1 - (w * h) ** 2 / 8)
    assert lowest <= rate[1] <= b * w


def staircase_log(values, T, *, steps_per_period=3):
    """How Drake's Simulator logs a zero-order hold of period T holding
    values[k] on [kT, (k+1)T): the row at t = 0 is values[0], every later row
    the value held over the step that ends there (the logger publishes at the
    end of a step, before the hold's update due then)."""
    t, u = [0.0], [values[0]]
    for k, value in enumerate(values):
        for j in range(1, steps_per_period + 1):
            t.append((k + j / steps_per_period) * T)
            u.append(value)
    return np.array(t), np.array(u)


def test_held_energy_and_rate_of_a_staircase():
    T = 0.01
    k = np.arange(12)
    values = np.column_stack([0.5 * k, 4.0 - 0.25 * k**2])  # u_k
    t, u = staircase_log(values, T)
    exact = float(np.sum(values**2) * T)
    np.testing.assert_allclose(torque_energy(t, u, sample_period=T), exact, rtol=1e-12)
    # Largest jumps: 0.5 per sample; 0.25 (11^2 - 10^2) = 5.25.
    np.testing.assert_allclose(
        max_torque_rate(t, u, sample_period=T), [0.5 / T, 5.25 / T], rtol=1e-12
    )


def test_drake_logs_a_hold_as_torque_energy_assumes():
    # A ramp u(t) = t through a 0.1 s hold, logged per step with steps of at
    # most T/3 (an integrator forces them): the held value on [kT, (k+1)T)
    # is kT, so the integral of u^2 over [0, 1] is sum_k (kT)^2 T.
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (
        ConstantVectorSource,
        Integrator,
        LogVectorOutput,
        TrajectorySource,
        ZeroOrderHold,
    )
    from pydrake.trajectories import PiecewisePolynomial

    T = 0.1
    builder = DiagramBuilder()
    ramp = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 2.0], [[0.0, 2.0]]))
    )
    hold = builder.AddSystem(ZeroOrderHold(T, 1))
    builder.Connect(ramp.get_output_port(), hold.get_input_port())
    clock = builder.AddSystem(Integrator(1))
    one = builder.AddSystem(ConstantVectorSource([1.0]))
    builder.Connect(one.get_output_port(), clock.get_input_port())
    logger = LogVectorOutput(hold.get_output_port(), builder)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_maximum_step_size(T / 3)
    simulator.AdvanceTo(1.0)
    log = logger.FindLog(simulator.get_context())
    t, u = log.sample_times(), log.data().T
    assert t.size > 30  # several steps per period
    exact = sum((k * T) ** 2 * T for k in range(10))
    np.testing.assert_allclose(torque_energy(t, u, sample_period=T), exact, rtol=1e-12)
    np.testing.assert_allclose(max_torque_rate(t, u, sample_period=T), [1.0])


def test_mean_speed_error_after_convergence():
    # speed = v_d + e^-t: the mean of |speed - v_d| over [1, 3] is
    # (e^-1 - e^-3) / 2; the trapezoid errs by at most 2 h^2 max|f''| / 12.
    h, v_d = 1e-3, 0.5
    t = np.arange(0.0, 3.0 + h / 2, h)
    dut = mean_speed_error(t, v_d + np.exp(-t), v_d, since=1.0)
    exact = (math.exp(-1) - math.exp(-3)) / 2
    assert abs(dut - exact) <= 2 * h**2 * math.exp(-1) / 12 / 2
    assert mean_speed_error(t, t, v_d, since=None) is None
    assert mean_speed_error(t, t, v_d, since=3.0) is None  # no interval left


def test_too_few_samples_have_no_rate_and_no_energy():
    t, u = np.array([0.0, 0.0]), np.ones((2, 2))
    assert max_torque_rate(t, u, sample_period=0.0) is None
    assert torque_energy(t, u, sample_period=0.0) == 0.0


# ---------------------------------------------------------------------------
# Distributions and the best alpha on hand-made tables.


def test_quantile_is_numpys_and_handles_never():
    values = np.random.default_rng(0).normal(size=37)
    for p in (0.0, 0.25, 0.5, 0.75, 1.0):
        assert quantile(values, p) == pytest.approx(np.quantile(values, p), abs=1e-15)
    with_never = [1.0, 2.0, math.inf, math.inf]
    assert quantile(with_never, 0.25) == 1.75
    assert quantile(with_never, 0.5) == math.inf  # halfway to a never
    assert distribution(with_never, worst="max") == {
        "count": 4,
        "median": None,
        "q1": 1.75,
        "q3": None,
        "worst": None,
    }
    assert distribution([], worst="min")["median"] is None


def metrics(**values):
    """A run's metrics with every key aggregate() reads."""
    base = {
        "collided": False,
        "actuator_saturated": False,
        "time_to_converge": 1.0,
        "qp": None,
        **dict.fromkeys(DISTRIBUTED, 1.0),
    }
    return {**base, **values}


def test_aggregate_counts_and_distributions():
    runs = [
        metrics(min_clearance=0.03, time_to_converge=2.0, max_abs_torque=4.0),
        metrics(min_clearance=0.01, time_to_converge=None, mean_speed_error=None),
        metrics(collided=True, min_clearance=-1e-10, time_to_converge=None),
        metrics(
            min_clearance=0.05,
            time_to_converge=4.0,
            max_abs_torque=9.0,
            actuator_saturated=True,
        ),
        {"failed": "boom", "collided": False, "time_to_converge": None},
    ]
    dut = aggregate(runs)
    assert (dut["runs"], dut["failed"], dut["collisions"], dut["converged"]) == (
        5,
        1,
        1,
        2,
    )
    assert dut["qp_infeasible_runs"] is None and dut["exceeds_torque_limit"] is None
    assert dut["actuator_saturated"] == 1
    # Clearances sorted: -1e-10, 0.01, 0.03, 0.05.
    assert dut["min_clearance"]["worst"] == -1e-10
    assert dut["min_clearance"]["median"] == pytest.approx(0.02)
    # Times sorted: 2, 4, never, never: the median falls between 4 and never.
    assert dut["time_to_converge"]["q1"] == 3.5
    assert dut["time_to_converge"]["median"] is None
    assert dut["mean_speed_error"]["count"] == 3  # the converged-only metric
    assert dut["max_abs_torque"]["worst"] == 9.0
    row = compare.aggregate_row(dut)
    assert set(row) == set(compare.AGGREGATE_CRITERIA)
    assert row["failed"] == 1 and row["time_to_converge median"] == math.inf
    assert row["min_clearance worst"] == -1e-10


def test_best_alpha_on_a_hand_made_table():
    table = {
        1.0: {"clearance": 0.02, "time": math.inf, "torque": 3.0, "rate": None},
        3.0: {"clearance": 0.03, "time": 5.0, "torque": 3.0 * (1 + 1e-12)},
        10.0: {"clearance": 0.03, "time": 4.0, "torque": 7.0, "rate": None},
        30.0: {"clearance": -1e-9, "time": math.inf, "torque": 2.0 + 1.0},
    }
    criteria = {"clearance": "max", "time": "min", "torque": "min", "rate": "min"}
    dut = best_alphas(table, criteria)
    assert dut["clearance"] == {"alphas": [3.0, 10.0], "value": 0.03}
    assert dut["time"] == {"alphas": [10.0], "value": 4.0}
    assert dut["torque"]["alphas"] == [1.0, 3.0, 30.0]  # ties within 1e-9
    assert dut["rate"] == {"alphas": [], "value": None}
    never = best_alphas({1.0: {"time": math.inf}, 2.0: {"time": math.inf}}, criteria)
    assert never["time"] == {"alphas": [1.0, 2.0], "value": None}


def test_a_run_that_left_F_competes_only_on_leaving_F():
    stayed = run_row(metrics(torque_energy=5.0, us_per_evaluation=100.0))
    crashed = run_row(metrics(collided=True, torque_energy=0.1, time_to_converge=None))
    assert set(stayed) == set(RUN_CRITERIA)
    assert crashed["collided"] == 1 and crashed["time_to_converge"] == math.inf
    assert crashed["torque_energy"] is None and crashed["min_clearance"] is None
    dut = best_alphas({1.0: stayed, 30.0: crashed}, RUN_CRITERIA)
    assert dut["torque_energy"]["alphas"] == [1.0]
    assert dut["collided"]["alphas"] == [1.0]


# ---------------------------------------------------------------------------
# The runs.


def test_starts_are_the_monte_carlo_tools_and_the_r0_studys(paper_scenario):
    from diagrams.monte_carlo import sample_initial_positions
    from diagrams.paper_experiment import r0_grid

    dut, rejected = starts(paper_scenario, samples=5, seed=3, r0_study=True)
    assert dut[0] == {"kind": "given", "index": 0}
    study = [s["r0"] for s in dut if s["kind"] == "r0_study"]
    np.testing.assert_array_equal(study, r0_grid(paper_scenario, 24))
    assert np.allclose(np.diff(study), np.pi / 12)  # every 15 degrees
    drawn = [s for s in dut if s["kind"] == "monte_carlo"]
    expected = sample_initial_positions(paper_scenario, 5, 3)
    assert [s["initial_end_effector"] for s in drawn] == [
        s["initial_end_effector"] for s in expected
    ]
    assert [s["elbow"] for s in drawn] == [s["elbow"] for s in expected]
    fractions = [s["r0_fraction"] for s in drawn]
    assert all(0.0 <= f < 1.0 for f in fractions) and len(set(fractions)) == 5
    again, _ = starts(paper_scenario, samples=5, seed=3, r0_study=False)
    assert [s for s in again if s["kind"] == "monte_carlo"] == drawn
    assert set(rejected) == {"outside_F", "singular", "ik_failed"}


def test_variants_sweep_alpha_only_when_the_law_exists():
    assert [v.name for v in compare.variants([1, 10], cbf_qp=False)] == [
        "proposed",
        "naive",
        "quadratic",
    ]
    names = [v.name for v in compare.variants([1, 10], cbf_qp=True)]
    assert names[3:] == ["cbf_qp alpha=1", "cbf_qp alpha=10"]


def run_command_line(*arguments):
    return run_module("diagrams.compare", *arguments)


def test_command_line_smoke(tmp_path):
    from diagrams.run_scenario import simulate
    from diagrams.scenario import load_scenario

    arguments = [
        "--scenario",
        str(PAPER_SCENARIO),
        "--duration",
        "0.05",
        "--samples",
        "1",
        "--alphas",
        "10",
        "--torque-limit",
        "10",
        "--workers",
        "1",
        "--output",
        str(tmp_path),
    ]
    completed = run_command_line(*arguments)
    assert completed.returncode == 0, completed.stderr
    data = json.loads((tmp_path / "comparison.json").read_text())
    assert data["command"].endswith(" ".join(arguments))
    entry = data["scenarios"]["paper_experiment"]
    laws = ["proposed", "naive", "quadratic"]
    if compare.cbf_qp_available():
        laws.append("cbf_qp alpha=10")
        assert entry["runs"]["cbf_qp alpha=10"]["qp"]["solves"] > 0
        assert entry["best_alpha"]["min_clearance"]["alphas"] == [10.0]
    assert list(entry["runs"]) == laws == data["settings"]["laws"]
    # The proposed run against an independent run of the same scenario.
    proposed = entry["runs"]["proposed"]
    summary = simulate(scenario=load_scenario(PAPER_SCENARIO), duration=0.05).summary
    clearance = summary["min_clearance"]
    assert proposed["min_clearance"] == min(
        clearance["boundary"], *clearance["obstacles"]
    )
    assert proposed["max_abs_torque"] == max(summary["max_abs_torque"])
    assert proposed["us_per_evaluation"] > 0
    assert proposed["exceeds_torque_limit"] is False
    # One Monte Carlo start, every law from it, r(0) within one lap.
    [start] = entry["monte_carlo"]["starts"]
    assert 0.0 <= start["r0"] < 2 * np.pi and set(laws) <= set(start)
    assert entry["monte_carlo"]["totals"]["proposed"]["runs"] == 1
    report = (tmp_path / "comparison.md").read_text()
    assert data["command"] in report and "| proposed |" in report
    for figure in entry["figures"].values():
        assert (tmp_path / figure).stat().st_size > 10_000
    assert set(entry["figures"]) == {*compare.SCENARIO_FIGURES, "monte_carlo"}


SHIPPED_EXAMPLES = sorted((REPO / "models").glob("*.yaml"))


@pytest.mark.parametrize("example", SHIPPED_EXAMPLES, ids=lambda path: path.stem)
def test_every_shipped_example_compares_and_draws(example, tmp_path):
    # Superellipsoids, collision spheres, 3-D and redundant arms among them:
    # the figures of the runs as given are drawn for any world. The fewest
    # runs the flags allow: the scenario as given, one alpha, 0.05 s.
    completed = run_command_line(
        "--scenario",
        str(example),
        "--duration",
        "0.05",
        "--alphas",
        "10",
        "--workers",
        "1",
        "--output",
        str(tmp_path),
    )
    assert completed.returncode == 0, completed.stdout + completed.stderr
    data = json.loads((tmp_path / "comparison.json").read_text())
    entry = data["scenarios"][example.stem]
    assert list(entry["runs"]) == data["settings"]["laws"]
    assert set(entry["figures"]) == set(compare.SCENARIO_FIGURES)
    for figure in entry["figures"].values():
        assert (tmp_path / figure).stat().st_size > 10_000


def test_scenario_names_are_unique():
    assert scenario_names(["a/x.yaml", "b/x.yaml", "y.yaml", "x.yaml"]) == [
        "x",
        "x-2",
        "y",
        "x-3",
    ]


@pytest.mark.parametrize("text", ["1,x", "0", "-1,3", "nan", "", "1,,3", "3,3"])
def test_bad_alphas_are_refused(text):
    with pytest.raises(ScenarioError, match="--alphas"):
        parse_alphas(text)


def test_alphas_parse():
    assert parse_alphas("1,3,10,30") == [1.0, 3.0, 10.0, 30.0]
    assert parse_alphas("0.5") == [0.5]


@pytest.mark.parametrize(
    ("change", "flag"),
    [
        ({"--scenario": "no/such/file.yaml"}, "no/such/file.yaml"),
        ({"--alphas": "1,x"}, "--alphas"),
        ({"--samples": "-1"}, "--samples"),
        ({"--samples": "2", "--seed": "-1"}, "--seed"),
        ({"--torque-limit": "0"}, "--torque-limit"),
        ({"--workers": "0"}, "--workers"),
        ({"--output": "FILE/inside"}, "--output"),
    ],
)
def test_bad_input_is_refused_with_one_line(change, flag, tmp_path, capsys):
    (tmp_path / "FILE").write_text("a file, not a folder")
    options = {
        "--scenario": str(PAPER_SCENARIO),
        "--output": "out",
        **change,
    }
    arguments = []
    for key, value in options.items():
        value = str(tmp_path / value) if key == "--output" else value
        arguments += [key, value]
    assert compare.main(arguments) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and flag in err, err
    assert not (tmp_path / "out").exists()


def test_a_scenarios_own_torque_limit_is_kept_or_a_conflict_refused(tmp_path):
    # Without --torque-limit, a scenario's controller.cbf.torque_limit is the
    # limit its cbf_qp runs enforce; scenarios with different ones need
    # --torque-limit, and the message names it.
    text = PAPER_SCENARIO.read_text()
    marker = "controller: {law: proposed,"
    assert marker in text
    limited = tmp_path / "limited.yaml"
    limited.write_text(
        text.replace(marker, "controller: {cbf: {torque_limit: 7.5}, law: proposed,")
    )
    scenarios = {"limited": load_scenario(limited)}
    assert compare.common_torque_limit(scenarios, None) == 7.5
    assert compare.common_torque_limit(scenarios, 3.0) == 3.0
    variant = compare.Variant("cbf_qp", 10.0)
    limit = compare.common_torque_limit(scenarios, None)
    dut = compare.variant_scenario(scenarios["limited"], variant, torque_limit=limit)
    assert dut.controller.cbf.torque_limit == 7.5
    scenarios["paper"] = load_scenario(PAPER_SCENARIO)
    with pytest.raises(ScenarioError, match="--torque-limit"):
        compare.common_torque_limit(scenarios, None)


def test_bad_input_exits_2_from_the_command_line(tmp_path):
    completed = run_command_line(
        "--scenario", str(PAPER_SCENARIO), "--alphas", "0", "--output", str(tmp_path)
    )
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1 and "--alphas" in completed.stderr
    assert not list(tmp_path.iterdir())


def test_ctrl_c_with_worker_processes_saves_the_finished_runs(tmp_path):
    # The proposed law's run finishes, every other run stalls: the Ctrl-C
    # leaves that run saved and no result, and --resume runs the other three.
    out = tmp_path / "out"
    arguments = [
        "--scenario",
        str(PAPER_SCENARIO),
        "--duration",
        "0.05",
        "--alphas",
        "10",
        "--workers",
        "2",
        "--output",
        str(out),
    ]
    returncode, stdout, stderr = interrupt_stalled_run(
        arguments, wait_for="[1/", module="tests.stalled_compare"
    )
    assert returncode == 130, stdout + stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    assert "interrupted: the finished runs (1) are saved in " in stderr, stderr
    assert "--resume" in stderr, stderr
    assert [path.name for path in out.iterdir()] == [compare.PARTIAL_NAME]
    completed = run_command_line(*arguments, "--resume")
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.count("[") == 3  # only the three missing runs ran
    data = json.loads((out / "comparison.json").read_text())
    assert (
        list(data["scenarios"]["paper_experiment"]["runs"]) == data["settings"]["laws"]
    )
    assert not (out / compare.PARTIAL_NAME).exists()


def test_a_worker_that_dies_ends_the_comparison_with_one_sentence(tmp_path):
    # The worker that runs the naive law aborts, the other runs stall: the
    # comparison must end, not wait for the lost run forever.
    out = tmp_path / "out"
    completed = subprocess.run(
        [
            sys.executable,
            "-m",
            "tests.stalled_compare",
            "--scenario",
            str(PAPER_SCENARIO),
            "--duration",
            "0.05",
            "--alphas",
            "10",
            "--workers",
            "2",
            "--output",
            str(out),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NAVTRACK_STALL": "crash"},
    )
    assert completed.returncode == 1, completed.stdout + completed.stderr
    assert "Traceback" not in completed.stderr, completed.stderr
    [line] = [x for x in completed.stderr.splitlines() if x.startswith("error:")]
    # The signal named is the aborted worker's (SIGABRT) or, in some runs (2
    # of 10 here), that of another worker the executor stopped (SIGTERM):
    # the executor does not say which worker broke the pool.
    assert re.search(r"a worker process was killed by SIG(ABRT|TERM)", line), line
    # The proposed law's run may or may not have finished before the abort.
    assert " are saved in " in line or line.endswith("nothing is saved"), line
    assert not (out / "comparison.json").exists()


def without_timings(data):
    """comparison.json's scenarios without what depends on the machine: wall
    times, the controller's cost and the QP's solve times."""
    scenarios = json.loads(json.dumps(data["scenarios"]))
    for entry in scenarios.values():
        for row in [entry["runs"], *entry["monte_carlo"]["starts"]]:
            for metrics in row.values():
                if isinstance(metrics, dict):
                    metrics.pop("wall_time_s")
                    metrics.pop("us_per_evaluation", None)
                    for key in list(metrics.get("qp") or {}):
                        if key.endswith("_us"):
                            del metrics["qp"][key]
        del entry["best_alpha"]["us_per_evaluation"]
    return scenarios


def test_a_dask_cluster_gives_the_same_results(paper_scenario):
    distributed = pytest.importorskip("dask.distributed")
    paper_scenario.simulation.duration = 0.05
    options = dict(
        scenarios={"paper": paper_scenario}, alphas=[10.0], samples=1, seed=2
    )
    serial = compare.run(workers=1, **options)
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        remote = compare.run(dask_scheduler=cluster.scheduler_address, **options)
    assert without_timings(remote.data) == without_timings(serial.data)
    assert list(remote.given["paper"]) == [v.name for v in serial.variants]


def test_an_interrupted_comparison_resumes_to_the_same_output(paper_scenario, tmp_path):
    # As the Monte Carlo's resume is tested: interrupted after five of its
    # eight runs (the four as given, with their logged data, and one Monte
    # Carlo start), a line cut short appended, resumed: the same results,
    # figures included, as one uninterrupted comparison.
    paper_scenario.simulation.duration = 0.05
    options = dict(
        scenarios={"paper": paper_scenario},
        alphas=[10.0],
        samples=1,
        seed=2,
        workers=1,
    )
    whole = compare.run(**options)
    expected = without_timings(whole.data)
    compare.write_outputs(whole, tmp_path / "whole")  # adds the figures' names

    def interrupt_after_five(done, total, outcome):
        if done == 5:
            raise KeyboardInterrupt

    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        compare.run(output_dir=out, progress=interrupt_after_five, **options)
    partial = out / compare.PARTIAL_NAME
    assert len(partial.read_text().splitlines()) == 1 + 5  # the header, five runs
    with open(partial, "a") as stream:
        stream.write('{"scenario": "paper", "kind": "monte_ca')
    with pytest.raises(ScenarioError, match="--resume"):
        compare.run(output_dir=out, resume=True, **{**options, "alphas": [3.0]})
    done = []
    dut = compare.run(
        output_dir=out,
        resume=True,
        progress=lambda *args: done.append(args[0]),
        **options,
    )
    assert done == [6, 7, 8]  # only the missing runs ran
    for name, outcome in whole.given["paper"].items():
        resumed = dut.given["paper"][name]
        for key in ("trajectory", "reference_points", "angular"):
            assert type(resumed[key]) is type(outcome[key])
        for f in fields(outcome["trajectory"]):
            np.testing.assert_array_equal(
                getattr(resumed["trajectory"], f.name),
                getattr(outcome["trajectory"], f.name),
            )
        np.testing.assert_array_equal(
            resumed["reference_points"], outcome["reference_points"]
        )
        np.testing.assert_array_equal(resumed["angular"], outcome["angular"])
    assert without_timings(dut.data) == expected
    compare.write_outputs(dut, out)
    assert not partial.exists()
    written = json.loads((out / "comparison.json").read_text())
    complete = json.loads((tmp_path / "whole" / "comparison.json").read_text())
    assert without_timings(written) == without_timings(complete)
    for figure in written["scenarios"]["paper"]["figures"].values():
        assert (out / figure).read_bytes() == (tmp_path / "whole" / figure).read_bytes()


def test_the_runs_survive_an_error_while_the_results_are_written(
    paper_scenario, monkeypatch, tmp_path
):
    # An error after every run has finished (here in a figure) leaves the
    # runs saved; --resume then runs nothing and writes the results.
    paper_scenario.simulation.duration = 0.05
    options = dict(scenarios={"paper": paper_scenario}, alphas=[10.0], workers=1)
    dut = compare.run(output_dir=tmp_path, **options)

    def failing(comparison, name):
        raise ValueError("a figure failed")

    with monkeypatch.context() as patch:
        patch.setattr(compare, "scenario_figures", failing)
        with pytest.raises(ValueError, match="a figure failed"):
            compare.write_outputs(dut, tmp_path)
    assert not (tmp_path / "comparison.json").exists()
    done = []
    resumed = compare.run(
        output_dir=tmp_path, resume=True, progress=done.append, **options
    )
    assert done == []
    compare.write_outputs(resumed, tmp_path)
    assert (tmp_path / "comparison.json").exists()
    assert not (tmp_path / compare.PARTIAL_NAME).exists()


def test_runs_that_all_fail_are_reported(paper_scenario, monkeypatch, tmp_path):
    # Every run raises SimulationError: the report says so and writes no
    # figure of the runs as given (there is none to draw).
    def failing(scenario, item):
        start = item["start"]
        return {
            "kind": start["kind"],
            "index": start["index"],
            "variant": compare.Variant(**item["variant"]).name,
            "start": start,
            "metrics": compare.failed_metrics("the simulation stopped at t = 0 s"),
        }

    monkeypatch.setattr(compare, "run_start", failing)
    dut = compare.run(
        scenarios={"paper": paper_scenario}, alphas=[3.0], samples=2, workers=1
    )
    written = compare.write_outputs(dut, tmp_path)
    entry = json.loads((tmp_path / "comparison.json").read_text())["scenarios"]["paper"]
    assert entry["figures"] == {"monte_carlo": "paper_monte_carlo.png"}
    totals = entry["monte_carlo"]["totals"]["proposed"]
    assert (totals["runs"], totals["failed"], totals["collisions"]) == (2, 2, 0)
    assert "failed: the simulation stopped" in (tmp_path / "comparison.md").read_text()
    assert len(written) == 3


def test_any_error_of_one_run_is_recorded_not_raised(monkeypatch):
    # One run that raises (here a ValueError from inside the simulation) is
    # a failed run with the error named; the comparison goes on.
    class Failing:
        def run(self, **_):
            raise ValueError("the path point is out of reach")

    monkeypatch.setattr(compare, "cached_simulation", lambda scenario: Failing())
    item = {
        "variant": {"law": "proposed", "alpha": None},
        "torque_limit": None,
        "start": {"kind": "given", "index": 0},
        "keep_trajectory": False,
    }
    outcome = compare.run_start(load_scenario(PAPER_SCENARIO), item)
    assert outcome["metrics"] == {
        "failed": "ValueError: the path point is out of reach",
        "collided": False,
        "time_to_converge": None,
    }


def test_steps_are_counted_per_run(paper_scenario):
    # The count of one run, not the cached simulation's running total: the
    # same run twice gives the same count, and a fresh simulation of the
    # same scenario takes as many steps.
    from diagrams.run_scenario import ScenarioSimulation

    paper_scenario.simulation.duration = 0.05
    item = {
        "variant": {"law": "proposed", "alpha": None},
        "torque_limit": None,
        "start": {"kind": "given", "index": 0},
        "keep_trajectory": False,
    }
    first = compare.run_start(paper_scenario, item)["metrics"]["steps"]
    second = compare.run_start(paper_scenario, item)["metrics"]["steps"]
    fresh = ScenarioSimulation(paper_scenario)
    fresh.run()
    assert first == second == fresh.simulator.get_num_steps_taken()
    assert first >= 50  # 50 hold periods of 1 ms, each at least one step
