"""The whole robot among shapes, end to end: the example scenarios, the
scenario keys and their validation, the exit, the summary and SceneGraph's
check (systems/navigation_function.py ShapeWorld, diagrams/validation.py)."""

import json
import warnings

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump, yaml_load

from diagrams.run_scenario import simulate
from diagrams.scenario import PlateauWarning, ScenarioError, load_scenario
from systems.navigation_function import ShapeWorld, SphereWorld
from tests.conftest import REPO, SUMMARY_KEYS, run_module

MODELS = REPO / "models"
EXAMPLES = ["spatial_arm_links.yaml", "mobile_base_room.yaml", "paper_arm_shapes.yaml"]


def load_data(name: str) -> dict:
    return yaml_load(filename=str(MODELS / name))


def write(tmp_path, data: dict, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml_dump(data))
    return path


@pytest.mark.parametrize("name", EXAMPLES)
def test_the_examples_run(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # paper_arm_shapes' spurious minima
        scenario = load_scenario(MODELS / name)
    assert isinstance(scenario.world(), ShapeWorld)
    result = simulate(scenario=scenario, duration=0.3)
    summary = result.summary
    assert set(summary) == SUMMARY_KEYS and not summary["collided"]
    spheres = scenario.arm.collision_spheres
    assert len(summary["min_clearance_spheres"]) == len(spheres)
    for entry, sphere in zip(summary["min_clearance_spheres"], spheres, strict=True):
        assert entry["frame"] == sphere.frame and entry["radius"] == sphere.radius
        assert (entry["boundary"] is None) == (not sphere.inside_boundary)
        assert len(entry["obstacles"]) == len(scenario.workspace.obstacles)
        assert min(entry["obstacles"]) > 0  # guarded: the proof's claim
    assert summary["lambda"] == scenario.controller.lambda_
    json.dumps(summary)  # the contract is JSON


def test_unguarded_spheres_change_no_number(tmp_path):
    # The paper scenario with collision spheres that are only measured
    # (guard_collision_spheres: false) keeps the paper's SphereWorld, so its
    # run is bit for bit the plain scenario's; the spheres are measured.
    plain = load_scenario(MODELS / "paper_experiment.yaml")
    assert isinstance(plain.world(), SphereWorld)
    data = load_data("paper_experiment.yaml")
    data["arm"]["collision_spheres"] = [
        {"frame": "link2", "offset": [0.48, 0.0, 0.0], "radius": 0.005}
    ]
    data["arm"]["guard_collision_spheres"] = False
    measured = load_scenario(write(tmp_path, data))
    assert isinstance(measured.world(), SphereWorld)
    a = simulate(scenario=plain, duration=0.5).summary
    b = simulate(scenario=measured, duration=0.5).summary
    for key in a:
        if key not in ("wall_time_s", "min_clearance_spheres"):
            assert a[key] == b[key], key
    assert a["min_clearance_spheres"] == [] and len(b["min_clearance_spheres"]) == 1


def test_radius_and_semi_axes_with_exponent_2_give_the_same_run(tmp_path):
    # The paper scenario with its obstacles as superellipsoids of equal
    # semi-axes and p = 2: the factors agree to 1e-15 relative (test_shapes),
    # so a short run agrees to the integrator's accuracy (1e-7 relative,
    # error control), far below the summary's physical scales.
    data = load_data("paper_experiment.yaml")
    data["implementation"] = {"filter_time_constant": 0.0, "sample_period": 0.0}
    for obstacle in data["workspace"]["obstacles"]:
        radius = obstacle.pop("radius")
        obstacle["semi_axes"] = [radius, radius]
    shapes = load_scenario(write(tmp_path, data), check_navigation_function=False)
    assert isinstance(shapes.world(), ShapeWorld)
    paper = load_scenario(MODELS / "paper_experiment.yaml")
    paper.implementation.filter_time_constant = 0.0
    paper.implementation.sample_period = 0.0
    a = simulate(scenario=shapes, duration=1.0).summary
    b = simulate(scenario=paper, duration=1.0).summary
    np.testing.assert_allclose(a["max_abs_torque"], b["max_abs_torque"], rtol=1e-6)
    np.testing.assert_allclose(
        a["min_clearance"]["obstacles"], b["min_clearance"]["obstacles"], atol=1e-9
    )
    assert a["final_tracking_error"] == pytest.approx(b["final_tracking_error"], 1e-5)


def test_a_link_that_reaches_an_obstacle_ends_the_run_naming_the_sphere():
    # The quadratic law has no avoidance: from the example's start with the
    # reference at r(0) = 3.5 the forearm swings into obstacle 0 at 0.445 s,
    # and the witness over every factor stops the run there.
    scenario = load_scenario(MODELS / "spatial_arm_links.yaml")
    scenario.controller.law = "quadratic"
    scenario.initial.r0 = 3.5
    result = simulate(scenario=scenario, duration=1.0)
    collision = result.summary["collision"]
    assert collision is not None and collision["sphere"] != "end_effector"
    j, i = collision["sphere"], collision["obstacle"]
    sphere = scenario.arm.collision_spheres[j]
    obstacle = scenario.workspace.obstacles[i]
    # At the exit the sphere touches the obstacle: its centre is rho + r from
    # the obstacle's centre, to the witness isolation's accuracy in time
    # (0.01 x 1e-7 s) times the sphere's speed (< 5 m/s): 1e-8 m, and 1e-6
    # covers the solve's tolerance.
    distance = np.linalg.norm(np.array(collision["position"]) - obstacle.center)
    assert distance == pytest.approx(obstacle.radius + sphere.radius, abs=1e-6)


def test_scenegraph_agrees_with_the_spheres_where_both_are_exact(tmp_path):
    # A robot whose collision geometry is the collision sphere itself,
    # among circular pillars: SceneGraph's distance between the sphere and a
    # pillar's vertical cylinder is the planar distance minus both radii,
    # exactly the sphere's clearance, on the same logged samples (Drake's
    # sphere-cylinder distance is analytic: 1e-12).
    urdf = (MODELS / "mobile_base.urdf").read_text()
    urdf = urdf.replace(
        '<link name="base">',
        '<link name="base">\n    <collision><geometry><sphere radius="0.005"/>'
        "</geometry></collision>",
        1,
    )
    (tmp_path / "disk.urdf").write_text(urdf)
    data = load_data("mobile_base.yaml")
    data["arm"]["urdf"] = str(tmp_path / "disk.urdf")
    data["arm"]["collision_spheres"] = [
        {"frame": "center", "offset": [0.0, 0.0, 0.0], "radius": 0.005}
    ]  # small: the base's path passes 14 mm from a pillar
    data["simulation"]["duration"] = 6.0
    scenario = load_scenario(write(tmp_path, data), check_navigation_function=False)
    summary = simulate(scenario=scenario).summary
    spheres = min(summary["min_clearance_spheres"][0]["obstacles"])
    assert summary["min_signed_distance_links"] == pytest.approx(spheres, abs=1e-12)


BAD = [
    (
        "both radius and semi_axes",
        lambda d: d["workspace"]["obstacles"][0].update(semi_axes=[0.1, 0.1]),
        "workspace.obstacles[0]: needs exactly one of radius and semi_axes, got "
        "radius and semi_axes",
    ),
    (
        "semi_axes of the wrong length",
        lambda d: d["workspace"]["obstacles"][1].update(semi_axes=[0.3]),
        "workspace.obstacles[1].semi_axes: must have 2 entries",
    ),
    (
        "a non-positive semi-axis",
        lambda d: d["workspace"]["obstacles"][1].update(semi_axes=[0.35, 0.0]),
        "workspace.obstacles[1].semi_axes: must all be > 0",
    ),
    (
        "an odd exponent",
        lambda d: d["workspace"]["obstacles"][2].update(exponent=3),
        "workspace.obstacles[2].exponent: must be an even integer >= 2",
    ),
    (
        "a 3-D rotation in 2-D",
        lambda d: d["workspace"]["obstacles"][1].update(rotation=[0.1, 0.2, 0.3]),
        "workspace.obstacles[1].rotation: must be one angle [rad] in 2-D",
    ),
    (
        "an exponent with a radius",
        lambda d: d["workspace"]["obstacles"][0].update(exponent=4),
        "workspace.obstacles[0].exponent: applies to semi_axes only",
    ),
    (
        "an obstacle through the wall",
        lambda d: d["workspace"]["obstacles"][2].update(center=[0.2, -1.45]),
        "workspace.obstacles[2]: must lie strictly inside the boundary",
    ),
    (
        "overlapping shapes",
        lambda d: d["workspace"]["obstacles"][2].update(center=[-0.5, 0.1]),
        "workspace.obstacles[2]: overlaps workspace.obstacles[1]",
    ),
    (
        "a path too close to a rounded box",
        lambda d: d["workspace"]["obstacles"][2].update(center=[0.2, -0.55]),
        "path: the reference path comes within",
    ),
    (
        "an unknown frame",
        lambda d: d["arm"]["collision_spheres"][0].update(frame="wheel"),
        "arm.collision_spheres[0].frame: the URDF has no frame named 'wheel'",
    ),
    (
        "an offset of 2 numbers",
        lambda d: d["arm"]["collision_spheres"][0].update(offset=[0.0, 0.0]),
        "arm.collision_spheres[0].offset: must have 3",
    ),
    (
        "a negative sphere radius",
        lambda d: d["arm"]["collision_spheres"][0].update(radius=-0.1),
        "arm.collision_spheres[0].radius: must be >= 0",
    ),
    (
        "a sphere under the wall as large as the room",
        lambda d: d["arm"]["collision_spheres"][0].update(radius=1.6),
        "arm.collision_spheres[0].radius: must be smaller than the boundary's least "
        "semi-axis",
    ),
    (
        "a sphere that starts inside a pillar",
        lambda d: d["arm"]["collision_spheres"][0].update(radius=0.9),
        "arm.collision_spheres: arm.collision_spheres[0] (frame 'center') starts",
    ),
    (
        "a sphere the path drives into a pillar",
        lambda d: d["arm"]["collision_spheres"][0].update(radius=0.45),
        "path: the reference path drives arm.collision_spheres[0]",
    ),
    (
        "lambda and potential_width",
        lambda d: d["controller"].update(**{"lambda": 5.0}),
        "controller: give lambda or potential_width, not both",
    ),
    (
        "potential_width and start_potential",
        lambda d: d["controller"].update(start_potential=100.0),
        "controller: give at most one of potential_width and start_potential",
    ),
    (
        "a start potential above k",
        lambda d: (
            d["controller"].pop("potential_width"),
            d["controller"].update(start_potential=600.0),
        ),
        "controller.start_potential: must be in (0, k)",
    ),
    (
        "a start potential whose lambda overflows",
        lambda d: (
            d["controller"].pop("potential_width"),
            d["controller"].update(start_potential=1e-40),
        ),
        "controller.start_potential: gives lambda = exp(",
    ),
    (
        "a potential width whose lambda underflows",
        lambda d: d["controller"].update(potential_width=1e-30),
        "controller.potential_width: gives lambda = exp(",
    ),
    (
        "an exponent with a radius where every shape is a sphere",
        lambda d: d["workspace"].update(
            boundary={"center": [0.0, 0.0], "radius": 2.5},
            obstacles=[{"center": [1.0, 0.5], "radius": 0.2, "rotation": [0.3]}],
        ),
        "workspace.obstacles[0].rotation: applies to semi_axes only",
    ),
    (
        "a negative influence distance",
        lambda d: d["controller"].update(influence_distance=-0.1),
        "controller.influence_distance: must be > 0",
    ),
]


@pytest.mark.parametrize(
    "mutate, message", [b[1:] for b in BAD], ids=[b[0] for b in BAD]
)
def test_every_new_rule_names_its_key(tmp_path, mutate, message):
    data = load_data("mobile_base_room.yaml")
    mutate(data)
    with pytest.raises(ScenarioError) as raised:
        load_scenario(write(tmp_path, data), check_navigation_function=False)
    text = str(raised.value)
    assert message in text, text
    assert "\n" not in text  # one sentence


def test_the_plateau_is_warned_about(tmp_path):
    # The example's 88 factors with the paper's lambda = 256 and no influence
    # distance: kU(0) is within 1e-6 of k (measured: 10 in double precision).
    data = load_data("spatial_arm_links.yaml")
    data["controller"].pop("potential_width")
    data["controller"].pop("influence_distance")
    data["controller"]["lambda"] = 256.0
    with pytest.warns(PlateauWarning, match="kU\\(0\\) = .* is within"):
        load_scenario(write(tmp_path, data), check_navigation_function=False)


def test_start_potential_gives_the_asked_ku0(tmp_path):
    data = load_data("mobile_base_room.yaml")
    data["controller"].pop("potential_width")
    data["controller"]["start_potential"] = 100.0
    data["initial"]["r0"] = 0.5
    scenario = load_scenario(write(tmp_path, data), check_navigation_function=False)
    result = simulate(scenario=scenario, duration=0.01)
    # W(0) is computed from the resolved lambda by the controller: the
    # closed-form inversion holds to rounding through exp and log of numbers
    # of size ~100 (a few hundred eps: 1e-10 relative).
    assert result.trajectory.W[0] == pytest.approx(100.0, rel=1e-10)


def test_end_effector_only_on_the_command_line(tmp_path):
    completed = run_module(
        "diagrams.run_scenario",
        "--scenario",
        str(MODELS / "spatial_arm_links.yaml"),
        "--end-effector-only",
        "--duration",
        "0.2",
        "--output",
        str(tmp_path / "out"),
    )
    assert completed.returncode == 0, completed.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert len(summary["min_clearance_spheres"]) == 21  # measured, not guarded
    completed = run_module(
        "diagrams.run_scenario",
        "--scenario",
        str(MODELS / "spatial_arm.yaml"),
        "--end-effector-only",
        "--output",
        str(tmp_path / "out2"),
    )
    assert completed.returncode == 2
    assert completed.stderr.strip() == (
        "error: --end-effector-only: the scenario has no arm.collision_spheres"
    )
