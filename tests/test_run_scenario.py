"""The scenario runner: summary.json contract and its command line."""

import json

import numpy as np
import pytest

from diagrams.run_scenario import simulate, summarize
from diagrams.trajectory import Trajectory
from tests.conftest import (
    PAPER_SCENARIO,
    REPO,
    SUMMARY_KEYS,
    assert_self_contained_html,
    run_module,
)


def test_speed_mean_is_a_time_average():
    # Uneven samples: 1 m/s for 4 s, then 0 m/s sampled densely for 1 s. A
    # plain average of samples would be ~0.1; the time average is 0.8.
    t = np.concatenate([[0.0, 4.0], np.linspace(4.001, 5.0, 50)])
    speed = np.concatenate([[1.0, 1.0], np.zeros(50)])
    n = t.size
    trajectory = Trajectory(
        t=t,
        q=np.zeros((n, 2)),
        v=np.zeros((n, 2)),
        p_WE=np.zeros((n, 2)),
        speed=speed,
        torque=np.zeros((n, 2)),
        W=np.zeros(n),
        g=np.zeros(n),
        r=np.zeros(n),
        rdot=np.zeros(n),
        v_path=np.ones(n),
        phi=np.zeros((n, 2)),
        phi_dot=np.zeros((n, 2)),
        clearance=np.ones((n, 3)),
    )
    summary = summarize(trajectory, law="proposed", collision=None, wall_time_s=0.0)
    # Exact trapezoid: 4 s at 1, a 1 ms ramp to 0, then 0: (4 + 0.0005) / 5.
    np.testing.assert_allclose(
        summary["speed_last_5s"]["mean"], 4.0005 / 5.0, rtol=1e-12
    )
    assert set(summary) == SUMMARY_KEYS


def run_command_line(*arguments):
    return run_module("diagrams.run_scenario", *arguments)


def test_command_line_smoke(tmp_path):
    completed = run_command_line(
        "--scenario",
        str(PAPER_SCENARIO),
        "--duration",
        "0.1",
        "--output",
        str(tmp_path),
    )
    assert completed.returncode == 0, completed.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS
    assert summary["controller"] == "proposed" and summary["collided"] is False
    assert summary["qp"] is None  # the cbf_qp law's statistics only
    np.testing.assert_allclose(summary["duration"], 0.1)
    # max kU = kU(0) = 9.8945 (PAPER_NOTES), reached at t = 0.
    np.testing.assert_allclose(summary["max_navigation_value"], 9.8945, atol=1e-4)


def test_command_line_rejects_a_bad_scenario(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(PAPER_SCENARIO.read_text().replace("radius: 0.09", "radius: -0.1"))
    completed = run_command_line(
        "--scenario", str(bad), "--output", str(tmp_path / "out")
    )
    assert completed.returncode == 2
    assert "workspace.obstacles[0].radius: must be > 0, got -0.1" in completed.stderr
    assert "Traceback" not in completed.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "name", ["spatial_arm.yaml", "mobile_base.yaml", "paper_arm_spline.yaml"]
)
def test_example_scenarios_run_with_figures_and_playback(tmp_path, name):
    from diagrams.figures import STANDARD_FIGURES

    completed = run_command_line(
        "--scenario",
        str(REPO / "models" / name),
        "--duration",
        "0.3",
        "--output",
        str(tmp_path),
        "--figures",
        "--playback",
    )
    assert completed.returncode == 0, completed.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS
    assert summary["collided"] is False
    np.testing.assert_allclose(summary["duration"], 0.3)
    obstacles = {"spatial_arm.yaml": 3, "mobile_base.yaml": 3}.get(name, 2)
    assert len(summary["min_clearance"]["obstacles"]) == obstacles
    assert min(summary["min_clearance"]["obstacles"]) > 0
    for figure in STANDARD_FIGURES:
        assert (tmp_path / f"{figure}.png").stat().st_size > 10_000
    page = (tmp_path / "playback.html").read_text()
    assert_self_contained_html(page)
    assert "embedded-json" in page and len(page) > 100_000  # meshcat.js and data


@pytest.mark.parametrize(
    "module, extra",
    [
        ("diagrams.run_scenario", []),
        ("diagrams.paper_experiment", ["--quick", "--no-meshcat"]),
        ("diagrams.monte_carlo", ["--samples", "1"]),
        ("diagrams.compare", []),
    ],
)
def test_an_output_folder_that_cannot_be_created_is_one_sentence(
    tmp_path, module, extra
):
    blocker = tmp_path / "file"
    blocker.write_text("")
    completed = run_module(
        module,
        "--scenario",
        str(PAPER_SCENARIO),
        "--output",
        str(blocker / "out"),
        *extra,
    )
    assert completed.returncode == 2
    assert completed.stderr.startswith("error: --output: cannot create the folder")
    assert completed.stderr.count("\n") == 1 and "Traceback" not in completed.stderr


def test_exit_cause_order():
    from diagrams.run_scenario import EXIT_CAUSES, exit_cause

    def cause(**changes):
        options = dict(
            law="proposed", saturated=False, sample_period=0.0, filter_time_constant=0.0
        )
        options.update(changes)
        return exit_cause(**options)

    assert cause(law="naive", saturated=True, sample_period=1e-3) == "law"
    assert cause(saturated=True, sample_period=1e-3) == "actuator_saturation"
    assert cause(sample_period=1e-3, filter_time_constant=5e-3) == "sampling"
    assert cause(filter_time_constant=5e-3) == "velocity_filter"
    assert cause() == "integration"
    # cbf_qp: an infeasible QP first, else the causes of the proposed law.
    assert cause(law="cbf_qp", qp_infeasible=True, saturated=True) == "qp_infeasible"
    assert cause(law="cbf_qp", sample_period=1e-3) == "sampling"
    assert cause(law="cbf_qp") == "integration"
    assert cause(law="naive", qp_infeasible=True) == "law"
    assert set(EXIT_CAUSES) == {
        "law",
        "qp_infeasible",
        "actuator_saturation",
        "sampling",
        "velocity_filter",
        "integration",
    }


@pytest.mark.parametrize(
    "change, continuous, cause, saturated",
    [
        # The URDF's 1000 N m effort limit clips u (1.7e11 N m at t = 0): the
        # arm meets the wall at 0.444 s continuous, 0.125 s with the hold.
        ({"k": 1e12}, True, "actuator_saturation", True),
        ({"k": 1e12}, False, "actuator_saturation", True),
        # Unclipped (at most 76 N m), but the 1 ms hold cannot follow the
        # steep navigation function near O_3: into O_3 at 0.172 s. Without
        # the hold it passes 4e-5 m from O_3 and stays in F.
        ({"kappa": 200}, False, "sampling", False),
        ({"kappa": 200}, True, None, False),
    ],
)
def test_an_exit_of_the_proposed_law_names_its_cause(
    paper_scenario, change, continuous, cause, saturated
):
    scenario = paper_scenario.copy()
    for key, value in change.items():
        setattr(scenario.controller, key, value)
    if continuous:
        scenario.implementation.filter_time_constant = 0.0
        scenario.implementation.sample_period = 0.0
    summary = simulate(scenario=scenario, duration=0.5).summary
    assert summary["actuator_saturated"] is saturated
    if cause is None:
        assert not summary["collided"]
        assert 0 < summary["min_clearance"]["obstacles"][1] < 1e-4
    else:
        assert summary["collision"]["cause"] == cause


def test_the_naive_law_exits_by_the_law(paper_scenario):
    summary = simulate(
        scenario=paper_scenario, controller="naive", duration=0.5
    ).summary
    assert summary["collision"]["cause"] == "law"
    assert summary["actuator_saturated"] is False


def test_gains_that_clip_or_destabilise_the_hold_warn_at_load(tmp_path):
    from diagrams.scenario import NumericalExitWarning, load_scenario

    bad = tmp_path / "bad.yaml"
    bad.write_text(PAPER_SCENARIO.read_text().replace("k: 10.0", "k: 1.0e12"))
    with pytest.warns(NumericalExitWarning) as caught:
        load_scenario(bad, check_navigation_function=False)
    messages = [str(w.message) for w in caught]
    assert any(
        m.startswith("controller: the commanded torque at t = 0") for m in messages
    )
    assert any(
        m.startswith("implementation.sample_period: with 0.001 s") for m in messages
    )


def test_dense_fill_in_behind_a_hold_uses_the_value_held_in_the_step(
    paper_scenario, monkeypatch
):
    # The first integrator step of a hold period (t_j = kT, t_(j+1)]: the
    # Simulator logs at the end of a step, before the hold's update due
    # then, so the value applied in it is the one logged at t_(j+1), not the
    # previous period's value logged at t_j (tests/test_compare.py checks
    # this logging order on a held ramp).
    from diagrams import run_scenario
    from diagrams.run_scenario import ScenarioSimulation, _dense_rows, _logged_rows

    monkeypatch.setattr(run_scenario, "REFINE_SPACING", 1e-5)  # points in any step
    simulation = ScenarioSimulation(paper_scenario)
    simulation.prepare()
    simulation.advance(0.05)
    rows = _logged_rows(simulation.handles, simulation.simulator.get_context())
    t = rows["t"]
    T = paper_scenario.implementation.sample_period
    firsts = [
        j
        for j in range(1, len(t) - 1)
        if abs(t[j] / T - round(t[j] / T)) < 1e-9 and t[j] > 0.0
    ]
    firsts = [j for j in firsts if np.any(rows["torque"][j + 1] != rows["torque"][j])]
    assert len(firsts) >= 10
    extra = _dense_rows(
        simulation.handles,
        simulation.diagram,
        rows,
        simulation.monitor,
        firsts[:10],
    )
    assert extra["t"].size > 0
    # Independently of the logging order: the value held on [kT, (k+1)T) is
    # what the hold sampled at kT, its input evaluated on the state the run
    # had at kT (kept by the monitor). Same computation on the same state:
    # equal up to rounding, 1e-12 N m.
    hold = simulation.handles.zero_order_hold
    context = simulation.diagram.CreateDefaultContext()
    hold_context = hold.GetMyContextFromRoot(context)
    times = np.asarray(simulation.monitor.times)
    for at, torque in zip(extra["t"], extra["torque"], strict=True):
        sampled_at = T * np.floor(at / T + 1e-9)
        i = int(np.argmin(np.abs(times - sampled_at)))
        assert abs(times[i] - sampled_at) < 1e-12
        context.SetTime(times[i])
        context.SetContinuousState(simulation.monitor.states[i])
        np.testing.assert_allclose(
            torque, hold.get_input_port().Eval(hold_context), rtol=0, atol=1e-12
        )


def test_step_interpolant_is_the_integrators_dense_output(continuous_scenario):
    # Where Drake's dense output works (no witness retried a step), the
    # interpolant rebuilt from the monitor's states is the same cubic
    # Hermite: the same states and derivatives at the step ends. 1e-12 is
    # rounding on states of order 10 (the largest are g and r).
    from diagrams.run_scenario import ScenarioSimulation, step_interpolant

    simulation = ScenarioSimulation(continuous_scenario)
    simulation.prepare()
    simulation.monitor.clear()
    simulation.simulator.Initialize()
    integrator = simulation.simulator.get_mutable_integrator()
    integrator.StartDenseIntegration()
    simulation.simulator.AdvanceTo(0.3)
    dense = integrator.StopDenseIntegration()
    times = np.asarray(simulation.monitor.times)
    assert times[0] == 0.0 and times[-1] == 0.3 and np.all(np.diff(times) > 0)
    checked = 0
    # From the second step: Drake's first segment starts from a derivative
    # that is f at neither of its ends (measured: an acceleration 6e-3 off
    # f(0, x0), from the integrator's rejected first try), so there the two
    # differ by 3e-8; the rebuilt one uses f(0, x0).
    for j in range(1, times.size - 1, 7):
        a, b = times[j], times[j + 1]
        dut = step_interpolant(
            simulation.diagram, simulation.handles, simulation.monitor, a, b
        )
        for at in np.linspace(a, b, 5):
            np.testing.assert_allclose(
                dut.value(at)[:, 0], dense.value(at)[:, 0], rtol=0, atol=1e-12
            )
            checked += 1
    assert checked > 100
    with pytest.raises(ValueError, match="not the end of a step"):
        step_interpolant(
            simulation.diagram,
            simulation.handles,
            simulation.monitor,
            times[0],
            0.5 * (times[1] + times[2]),
        )


def test_an_exit_localised_across_retried_substeps_is_reported(paper_scenario):
    # A cbf_qp run (alpha = 1, continuous, accuracy 1e-5, steps up to 10 ms)
    # from one of the comparison's Monte Carlo starts: while the witness
    # isolates its exit from F, a retried step needs several substeps.
    # With Drake's dense output on, drake 1.51 aborted the process there
    # (PiecewisePolynomial::ConcatenateInTime); the run must end with the
    # exit found by the witness instead.
    from diagrams.run_scenario import ScenarioSimulation

    scenario = paper_scenario
    scenario.implementation.filter_time_constant = 0.0
    scenario.implementation.sample_period = 0.0
    scenario.simulation.simulator_config.accuracy = 1e-5
    scenario.simulation.simulator_config.max_step_size = 0.01
    scenario.simulation.duration = 2.5
    scenario.controller.law = "cbf_qp"
    scenario.controller.cbf.alpha = 1.0
    scenario.initial.elbow = "negative"
    simulation = ScenarioSimulation(scenario)
    period = simulation.handles.path.period or 2.0 * np.pi
    result = simulation.run(
        end_effector=[0.7870983074886834, -0.26063055700704785],
        r0=0.9587716588308863 * period,
    )
    collision = result.summary["collision"]
    assert collision is not None and collision["obstacle"] == "boundary"
    # The witness localises the exit in time, to the Simulator's isolation
    # window (Simulator::GetCurrentWitnessTimeIsolation: 0.01 x accuracy x
    # 1 s = 1e-7 s): the run ends beyond the boundary by at most that window
    # times the end effector's speed (37.6 m/s here): a crossing found, not
    # one missed.
    assert 1.9 < collision["time"] < 2.0
    window = 0.01 * scenario.simulation.simulator_config.accuracy * 1.0
    overshoot = window * result.trajectory.speed[-2:].max()
    assert -overshoot < result.summary["min_clearance"]["boundary"] < 0.0
