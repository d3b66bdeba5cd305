"""The Monte Carlo tool on a redundant arm: q(0) drawn in joint space, the
end_effector_only law, the exits by kind and the convergence figure."""

import dataclasses
import json

import numpy as np
import pytest

from diagrams import monte_carlo
from diagrams.monte_carlo import (
    ALL_LAWS,
    END_EFFECTOR_ONLY,
    PARTIAL_NAME,
    figure_convergence,
    format_totals,
    joint_position_box,
    run,
    sample_initial_joints,
    sample_initial_positions,
    totals,
)
from diagrams.robot import load_plant
from diagrams.scenario import ScenarioError, load_scenario
from diagrams.validation import check_arm
from systems.navigation_function import (
    factor_values,
    joint_limit_factors,
    joint_limit_margins,
    shape_clearances,
)
from tests.conftest import REPO, load_continuous_paper_scenario

PANDA = REPO / "models" / "panda.yaml"
DRAWS = 40  # accepted starts drawn by the sampler tests (about 6 draws each)


@pytest.fixture(scope="module")
def panda():
    """The Panda scenario (about 10 s to validate) with 0.3 s runs."""
    scenario = load_scenario(PANDA, check_navigation_function=False)
    scenario.simulation.duration = 0.3
    return scenario


@pytest.fixture(scope="module")
def model(panda):
    return check_arm(panda)


@pytest.fixture(scope="module")
def drawn(panda):
    rejected = {}
    samples = sample_initial_positions(panda, DRAWS, seed=11, rejected=rejected)
    return samples, rejected


def robot_points(panda, model, q):
    """The end effector and every collision sphere of the guarded world at q,
    one point at a time (not through RobotPoints, which the sampler uses)."""
    plant = model.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    frames = [(panda.arm.end_effector_frame, np.zeros(3))]
    frames += [(s.frame, s.offset) for s in panda.world().spheres]
    return np.array(
        [
            plant.CalcPointsPositions(
                context,
                plant.GetFrameByName(frame),
                np.reshape(offset, (3, 1)),
                plant.world_frame(),
            )[:, 0]
            for frame, offset in frames
        ]
    )


def test_joint_samples_lie_within_the_limits(panda, model, drawn):
    dut, _ = drawn
    limits = panda.world().joint_limits
    assert len(limits) == 7  # every joint of the Panda has limits
    for sample in dut:
        assert set(sample) == {
            "index",
            "initial_joints",
            "initial_end_effector",
            "elbow",
        }
        assert sample["elbow"] is None
        q = np.array(sample["initial_joints"])
        assert q.shape == (7,)
        margins = joint_limit_margins(q, limits)
        assert np.all(margins >= panda.arm.joint_limit_margin), margins
        # the end effector recorded is f(q(0))
        np.testing.assert_allclose(
            sample["initial_end_effector"], model.kinematics.forward(q), atol=1e-12
        )
    assert [s["index"] for s in dut] == list(range(DRAWS))


def test_every_factor_of_an_accepted_sample_is_positive(panda, model, drawn):
    # Checked with numpy on the guarded world (the sampler uses the compiled
    # kernel): every pair's factor (the influence distance's saturation
    # keeps the sign), every joint-limit factor, and the end effector more
    # than the sampler's 1 mm inside F in Euclidean distance.
    dut, _ = drawn
    world = panda.world()
    assert world.spheres and world.joint_limits  # the guarded world of the file
    for sample in dut:
        q = np.array(sample["initial_joints"])
        points = robot_points(panda, model, q)
        values, _ = factor_values(points, world)
        assert np.all(values > 0.0), (sample["index"], values.min())
        limit_values, _ = joint_limit_factors(q, world.joint_limits)
        assert np.all(limit_values > 0.0)
        assert np.min(shape_clearances(points[0], world)) > 1e-3


def test_the_rejected_draws_add_up(panda, model, drawn):
    # Replays the sampler's stream (one uniform vector of 7 per draw): the
    # accepted samples are the draws that pass, in order, and every other
    # draw up to the last sample is a rejection with the first reason that
    # fails, checked here with numpy factor_values (the sampler uses the
    # kernel's levels, whose sign is the factor's) on the guarded world
    # without its influence distance: the 1 mm rule is on the shapes'
    # functions O themselves, not on the saturated factors.
    dut, rejected = drawn
    assert set(rejected) == {"joint_limits", "outside_F", "spheres_not_clear"}
    draws = DRAWS + sum(rejected.values())
    lower, upper = joint_position_box(model.plant)
    stream = np.random.default_rng(11).uniform(lower, upper, size=(draws, 7))
    world = dataclasses.replace(panda.world(), influence=None)
    end_effector = np.array([pair.point == 0 for pair in world.pairs])
    margin = panda.arm.joint_limit_margin
    reasons, accepted = {key: 0 for key in rejected}, []
    for q in stream:
        if np.min(joint_limit_margins(q, world.joint_limits)) < margin:
            reasons["joint_limits"] += 1
            continue
        points = robot_points(panda, model, q)
        values, _ = factor_values(points, world)
        # 1 mm in level (O / 2a) is a value of 2 a 1e-3
        scales = np.array([pair.scale for pair in world.pairs])
        clear = values > 2.0 * scales * 1e-3
        inside = np.min(shape_clearances(points[0], world)) > 1e-3
        if not (np.all(clear[end_effector]) and inside):
            reasons["outside_F"] += 1
        elif not np.all(clear[~end_effector]):
            reasons["spheres_not_clear"] += 1
        else:
            accepted.append(q)
    assert reasons == rejected
    np.testing.assert_array_equal(accepted, [s["initial_joints"] for s in dut])


def test_joint_samples_are_reproducible(panda, model, drawn):
    dut, rejected = drawn
    again = {}
    assert sample_initial_positions(panda, DRAWS, seed=11, rejected=again) == dut
    assert again == rejected
    other = sample_initial_positions(panda, 3, seed=12)
    assert other[0]["initial_joints"] != dut[0]["initial_joints"]
    # a shorter study is the start of a longer one
    assert sample_initial_positions(panda, 3, seed=11) == dut[:3]
    # the seed alone decides: not the plant's (or the sampler's) history
    assert sample_initial_joints(panda, 3, seed=11, plant=model.plant) == dut[:3]


def test_a_joint_without_limits_is_named(tmp_path):
    text = (REPO / "models" / "panda_arm.urdf").read_text()
    start = text.index('<joint name="panda_joint7" type="revolute">')
    end = text.index("</joint>", start)
    joint = text[start:end].replace('type="revolute"', 'type="continuous"')
    joint = joint.replace('lower="-2.8973" upper="2.8973" ', "")
    (tmp_path / "arm.urdf").write_text(text[:start] + joint + text[end:])
    plant = load_plant(str(tmp_path / "arm.urdf"))
    with pytest.raises(ScenarioError, match="joint 'panda_joint7' has no finite"):
        joint_position_box(plant)


@pytest.fixture(scope="module")
def tiny(panda, tmp_path_factory):
    """Two Panda starts, every law, 0.3 s each, on one worker."""
    output = tmp_path_factory.mktemp("panda")
    return output, run(
        scenario=panda,
        samples=2,
        seed=3,
        workers=1,
        output_dir=output,
        end_effector_only=True,
    )


def test_a_tiny_panda_run_has_the_new_keys(panda, model, tiny):
    output, result = tiny
    written = json.loads((output / "monte_carlo.json").read_text())
    assert written == json.loads(json.dumps(result))
    assert not (output / PARTIAL_NAME).exists()
    assert (output / "monte_carlo.png").stat().st_size > 10_000
    assert (output / "monte_carlo_convergence.png").stat().st_size > 10_000
    assert set(result["rejected_draws"]) == {
        "joint_limits",
        "outside_F",
        "spheres_not_clear",
    }
    starts = sample_initial_positions(panda, 2, seed=3)
    for entry, start in zip(result["samples"], starts, strict=True):
        assert entry["initial_joints"] == start["initial_joints"]
        for law in ALL_LAWS:
            run_entry = entry[law]
            assert "failed" not in run_entry, run_entry
            assert run_entry["controller"] == (
                "naive" if law == "naive" else "proposed"
            )
            # ||q(0) - phi(r(0))||, computed here from the path
            q0 = np.array(entry["initial_joints"])
            distance = np.linalg.norm(q0 - model.path.phi(run_entry["r0"]))
            np.testing.assert_allclose(
                run_entry["initial_tracking_error"], distance, rtol=1e-6
            )
            assert 0.0 < run_entry["initial_navigation_value"] <= panda.controller.k
            assert len(run_entry["min_joint_limit_margin"]) == 7
        # the end_effector_only law measures the spheres it does not avoid
        assert len(entry[END_EFFECTOR_ONLY]["min_clearance_spheres"]) == 44
    assert set(result["totals"]) == set(ALL_LAWS)
    for law, t in result["totals"].items():
        assert t["samples"] == 2
        exits = t["end_effector_exits"] + t["sphere_exits"] + t["joint_limit_exits"]
        assert exits == t["collisions"], (law, t)
        assert t["link_collisions_spheres"] is not None


def test_a_tiny_panda_run_prints_every_law(tiny, capsys):
    _, result = tiny
    lines = format_totals(result).splitlines()
    assert [line.split(":")[0].strip() for line in lines[:3]] == list(ALL_LAWS)
    assert lines[3].startswith(f"draws: {2 + sum(result['rejected_draws'].values())}")
    for done, entry in enumerate(result["samples"], start=1):
        monte_carlo._print_progress(done, 2, entry, 0.0)
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 2
    for line in printed:
        # one bracket per line: the Ctrl-C tests count the finished samples so
        assert line.count("[") == 1 and " q0 at x0 = (" in line, line
        assert "rad from the path" in line and "; end-effector only " in line, line


def test_resume_needs_the_same_end_effector_only(tmp_path):
    scenario = load_continuous_paper_scenario()
    header = monte_carlo._header(scenario, 2, 0, end_effector_only=True)
    (tmp_path / PARTIAL_NAME).write_text(json.dumps(header) + "\n")
    assert monte_carlo._read_partial(tmp_path / PARTIAL_NAME, header) == {}
    with pytest.raises(ScenarioError, match="--end-effector-only differ"):
        monte_carlo._read_partial(
            tmp_path / PARTIAL_NAME, monte_carlo._header(scenario, 2, 0)
        )


def test_end_effector_only_is_refused_without_guarded_spheres(tmp_path, capsys):
    arguments = [
        "--scenario",
        str(REPO / "models" / "paper_experiment.yaml"),
        "--samples",
        "2",
        "--end-effector-only",
        "--output",
        str(tmp_path / "out"),
    ]
    assert monte_carlo.main(arguments) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --end-effector-only: "), err
    assert not (tmp_path / "out").exists()
    scenario = load_continuous_paper_scenario()
    with pytest.raises(ScenarioError, match="^--end-effector-only: "):
        run(
            scenario=scenario,
            samples=1,
            output_dir=tmp_path / "library",
            end_effector_only=True,
        )


def test_end_effector_only_is_refused_with_spheres_not_guarded(panda):
    scenario = panda.copy()
    scenario.arm.guard_collision_spheres = False
    with pytest.raises(ScenarioError, match="^--end-effector-only: .*guarded"):
        monte_carlo.check_end_effector_only(scenario)


def exit_run(collision=None, **extra):
    """A law's entry with `collision` (None: no exit)."""
    return {
        "collided": collision is not None,
        "collision": collision,
        "time_to_converge": None if collision else 1.0,
        "initial_tracking_error": 0.5,
        **extra,
    }


def test_totals_count_the_exits_by_kind():
    joint = {
        "time": 0.1,
        "obstacle": "joint_limit",
        "position": [0.0, 0.0, 0.0],
        "joint": "panda_joint4",
        "limit": "upper",
        "cause": "law",
    }
    sphere = {"time": 0.2, "obstacle": 0, "position": [0, 0, 0], "sphere": 12}
    end_effector = {"time": 0.3, "obstacle": "boundary", "sphere": "end_effector"}
    plain = {"time": 0.4, "obstacle": 1}  # a world of the end effector alone
    failed = {"failed": "stopped", "collided": False, "time_to_converge": None}
    naive = [joint, sphere, end_effector, plain, None]
    entries = [
        {"index": i, "proposed": exit_run(), "naive": exit_run(c)}
        for i, c in enumerate(naive)
    ]
    entries.append({"index": 5, "proposed": failed, "naive": exit_run()})
    dut = totals(entries)
    assert set(dut) == {"proposed", "naive"}  # no end_effector_only entries
    assert dut["naive"]["collisions"] == 4
    assert dut["naive"]["joint_limit_exits"] == 1
    assert dut["naive"]["sphere_exits"] == 1
    assert dut["naive"]["end_effector_exits"] == 2
    assert dut["naive"]["converged"] == 2
    assert dut["proposed"]["collisions"] == 0
    assert dut["proposed"]["failed"] == 1 and dut["proposed"]["converged"] == 5
    text = format_totals({"samples": entries, "totals": dut})
    assert "4 collisions (66.7%: 2 by the end effector, 1 by a sphere, 1 at a " in text
    assert "1 failed" in text


def test_the_convergence_figure_counts_each_law():
    entries = [
        {
            "index": i,
            "initial_end_effector": [0.5, 0.0, 0.4],
            "elbow": None,
            "proposed": exit_run(),
            "naive": exit_run({"obstacle": 0, "sphere": 3} if i < 2 else None),
            END_EFFECTOR_ONLY: exit_run(time_to_converge=None) if i else exit_run(),
        }
        for i in range(4)
    ]
    scenario = load_continuous_paper_scenario()
    result = {"samples": entries, "totals": totals(entries)}
    fig = figure_convergence(scenario, result)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert "proposed: 4 converged" in labels
    assert "naive: 2 left F" in labels and "naive: 2 converged" in labels
    duration = scenario.simulation.duration
    assert f"end effector only: 3 not within {duration:g} s" in labels


def test_with_a_lead_in_starts_whose_links_touch_are_rejected(panda):
    """With path.lead_in the sampler also rejects draws whose links are within
    1 mm of each other, checked here by Drake's own query at full range (no
    max_distance) on every accepted start; the rest of the stream is the
    same, so the starts without the lead-in that pass the new test are kept
    in order."""
    from diagrams.scene_distance import SelfDistance

    variant = panda.copy()
    variant.path.lead_in = True
    rejected = {}
    dut = sample_initial_positions(variant, 30, seed=4, rejected=rejected)
    assert "self_collision" in rejected
    self_distance = SelfDistance(variant.arm.urdf)
    for sample in dut:
        assert self_distance.distance(sample["initial_joints"])["distance"] > 1e-3
    plain = sample_initial_positions(panda, 30 + rejected["self_collision"], seed=4)
    kept = [
        s["initial_joints"]
        for s in plain
        if self_distance.distance(s["initial_joints"])["distance"] > 1e-3
    ]
    np.testing.assert_array_equal(kept[:30], [s["initial_joints"] for s in dut])


def test_a_start_with_no_lead_in_is_counted(panda, monkeypatch):
    """A start the planner cannot serve is recorded as no_lead_in for each
    law and counted in the totals, not raised."""
    from diagrams import lead_in

    variant = panda.copy()
    variant.path.lead_in = True
    sample = sample_initial_positions(variant, 1, seed=2)[0]

    def refuse(*args, **kwargs):
        raise lead_in.NoLeadIn("no clear lead-in found within 0 s of planning")

    for law in monte_carlo.LAWS:  # built (and their own start planned) first
        simulation = monte_carlo._simulation(variant, law, None)
        assert simulation.handles.lead_in_path is not None
    monkeypatch.setattr(lead_in, "make_lead_in", refuse)
    entry = monte_carlo.run_sample(variant, sample)
    for law in monte_carlo.LAWS:
        assert entry[law]["no_lead_in"].startswith("no clear lead-in")
        assert entry[law]["time_to_converge"] is None
    totals = monte_carlo.totals([entry])
    assert totals["proposed"]["no_lead_in"] == 1
    assert totals["proposed"]["failed"] == 0
