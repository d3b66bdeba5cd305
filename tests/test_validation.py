"""Every validation rule: a bad scenario ends in one ScenarioError naming the key."""

import copy
import warnings

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump, yaml_load

from diagrams.scenario import NavigationFunctionWarning, ScenarioError, load_scenario
from systems.shapes import MAX_EVALUATED_EXPONENT, shape_function
from tests.conftest import PAPER_SCENARIO

BASE = yaml_load(filename=str(PAPER_SCENARIO))

LINK_URDF = """<?xml version="1.0"?>
<robot name="one">
  <link name="a"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.25 0 0"/><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <joint name="weld" type="fixed"><parent link="world"/><child link="a"/></joint>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
    <axis xyz="0 0 1"/></joint>
</robot>
"""


def load(tmp_path, mutate):
    data = copy.deepcopy(BASE)
    mutate(data)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml_dump(data))
    return load_scenario(path)


def setter(*keys, value):
    def mutate(data):
        node = data
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value

    return mutate


def deleter(*keys):
    def mutate(data):
        node = data
        for key in keys[:-1]:
            node = node[key]
        del node[keys[-1]]

    return mutate


def big_workspace(**path_changes):
    """A wall larger than the arm's reach (1 m), so reach is what fails."""

    def mutate(data):
        data["workspace"]["boundary"]["radius"] = 0.7
        data["path"]["circle"].update(path_changes)

    return mutate


CASES = [
    # (rule, mutation, expected message start)
    ("unknown key", setter("path", "bogus", value=1), "path.bogus: unknown key"),
    ("unknown top key", setter("extra", value={}), "extra: unknown key"),
    (
        "wrong type int",
        setter("controller", "kappa", value="abc"),
        "controller.kappa: must be an integer",
    ),
    (
        "wrong type float",
        setter("workspace", "obstacles", value=[{"center": [0.5, 0.0], "radius": [1]}]),
        "workspace.obstacles[0].radius: must be a number",
    ),
    (
        "wrong type list",
        setter("initial", "end_effector", value=3),
        "initial.end_effector: must be a list",
    ),
    (
        "wrong type bool",
        setter("implementation", "friction_compensation", value=2),
        "implementation.friction_compensation: must be true or false",
    ),
    (
        "missing required",
        deleter("path", "speed"),
        "path.speed: missing required key",
    ),
    (
        "no path kind",
        deleter("path", "circle"),
        "path: needs exactly one of circle, waypoints and joint_waypoints, got none",
    ),
    (
        "missing required nested",
        deleter("workspace", "boundary", "center"),
        "workspace.boundary.center: missing required key",
    ),
    (
        "a shape without its size",
        deleter("workspace", "boundary", "radius"),
        "workspace.boundary: needs exactly one of radius and semi_axes, got neither",
    ),
    ("missing section", deleter("initial"), "initial: missing required key"),
    (
        "nan",
        setter("controller", "k", value=float("nan")),
        "controller.k: must be a finite number",
    ),
    (
        "inf in list",
        setter("controller", "D1", value=[float("inf"), 12.0]),
        "controller.D1[0]: must be a finite number",
    ),
    (
        "radius <= 0",
        setter(
            "workspace", "obstacles", value=[{"center": [0.5, 0.0], "radius": -0.1}]
        ),
        "workspace.obstacles[0].radius: must be > 0, got -0.1",
    ),
    (
        "boundary radius",
        setter("workspace", "boundary", "radius", value=0.0),
        "workspace.boundary.radius: must be > 0",
    ),
    (
        "obstacle outside boundary",
        setter(
            "workspace", "obstacles", value=[{"center": [0.98, 0.0], "radius": 0.05}]
        ),
        "workspace.obstacles[0]: must lie strictly",
    ),
    (
        "obstacles overlap",
        setter(
            "workspace",
            "obstacles",
            value=[
                {"center": [0.5, 0.0], "radius": 0.09},
                {"center": [0.55, 0.0], "radius": 0.09},
            ],
        ),
        "workspace.obstacles[1]: overlaps workspace.obstacles[0]",
    ),
    (
        "(as2)",
        setter("path", "circle", "radius", value=0.42),
        "path: the reference circle comes within",
    ),
    ("epsilon", setter("path", "epsilon", value=0.0), "path.epsilon: must be > 0"),
    (
        "path out of reach",
        big_workspace(radius=0.55),
        "path.circle: [1.05, 0.0] (at r = 0.0000) is out of the arm's reach",
    ),
    (
        "path singular",
        big_workspace(radius=0.49999),
        "path.circle: [1.0, 0.0] (at r = 0.0000) is at the singular",
    ),
    (
        "initial out of reach",
        lambda d: (big_workspace()(d), d["initial"].update(end_effector=[1.1, 0.0])),
        "initial.end_effector: [1.1, 0.0] is out",
    ),
    (
        "initial singular",
        lambda d: (
            big_workspace()(d),
            d["initial"].update(end_effector=[0.999999, 0.0]),
        ),
        "initial.end_effector: [1.0, 0.0] is at",
    ),
    (
        "initial outside F",
        setter("initial", "end_effector", value=[0.5, 0.05]),
        "initial.end_effector: [0.5, 0.05] is outside F",
    ),
    (
        "kappa zero",
        setter("controller", "kappa", value=0),
        "controller.kappa: must be a positive integer",
    ),
    (
        "kappa fraction",
        setter("controller", "kappa", value=2.5),
        "controller.kappa: must be an integer",
    ),
    (
        "lambda",
        setter("controller", "lambda", value=-1.0),
        "controller.lambda: must be > 0",
    ),
    ("k < 1", setter("controller", "k", value=0.5), "controller.k: must be >= 1"),
    (
        "D1 size",
        setter("controller", "D1", value=[60.0]),
        "controller.D1: must have 2 entries",
    ),
    (
        "D2 size",
        setter("controller", "D2", value=[1.0, 2.0, 3.0]),
        "controller.D2: must have 2 entries",
    ),
    (
        "D + D1 > D2",
        setter("controller", "D1", value=[1.0, 1.0]),
        "controller.D1: D + D1 > D2 fails",
    ),
    (
        "D2 > 0",
        setter("controller", "D2", value=[0.0, 6.0]),
        "controller.D2: must be positive definite",
    ),
    (
        "gamma1",
        setter("controller", "gamma1", value=0.0),
        "controller.gamma1: must be > 0",
    ),
    (
        "gamma2",
        setter("controller", "gamma2", value=-2.0),
        "controller.gamma2: must be > 0",
    ),
    (
        "gamma3 low",
        setter("controller", "gamma3", value=0.4),
        "controller.gamma3: must be in [0.5, 1)",
    ),
    (
        "gamma3 high",
        setter("controller", "gamma3", value=1.0),
        "controller.gamma3: must be in [0.5, 1)",
    ),
    (
        "gamma4 zero",
        setter("controller", "gamma4", value=0.0),
        "controller.gamma4: must be in (0, k)",
    ),
    (
        "gamma4 = k",
        setter("controller", "gamma4", value=10.0),
        "controller.gamma4: must be in (0, k)",
    ),
    (
        "law",
        setter("controller", "law", value="clever"),
        "controller.law: must be one of",
    ),
    (
        "cbf alpha zero",
        setter("controller", "cbf", value={"alpha": 0.0}),
        "controller.cbf.alpha: must be > 0, got 0.0",
    ),
    (
        "cbf alpha negative",
        setter("controller", "cbf", value={"alpha": -1.0}),
        "controller.cbf.alpha: must be > 0",
    ),
    (
        "cbf torque limit",
        setter("controller", "cbf", value={"torque_limit": 0.0}),
        "controller.cbf.torque_limit: must be > 0 or null",
    ),
    (
        "cbf torque limit type",
        setter("controller", "cbf", value={"torque_limit": "lots"}),
        "controller.cbf.torque_limit: must be a number",
    ),
    (
        "cbf unknown key",
        setter("controller", "cbf", value={"gain": 1.0}),
        "controller.cbf.gain: unknown key",
    ),
    ("speed < 0", setter("path", "speed", value=-0.5), "path.speed: must be >= 0"),
    ("direction", setter("path", "direction", value="up"), "path.direction: must be"),
    ("speed_law", setter("path", "speed_law", value="fast"), "path.speed_law: must be"),
    ("elbow", setter("initial", "elbow", value="up"), "initial.elbow: must be"),
    ("r0", setter("initial", "r0", value="soon"), "initial.r0: must be"),
    (
        "duration",
        setter("simulation", "duration", value=0.0),
        "simulation.duration: must be > 0",
    ),
    (
        "filter",
        setter("implementation", "filter_time_constant", value=-0.005),
        "implementation.filter_time_constant: must be >= 0",
    ),
    (
        "sample period",
        setter("implementation", "sample_period", value=-0.001),
        "implementation.sample_period: must be >= 0",
    ),
    (
        "friction length",
        setter("implementation", "coulomb_friction", value=[0.1]),
        "implementation.coulomb_friction: must have 2 entries",
    ),
    (
        "friction sign",
        setter("implementation", "coulomb_friction", value=[-0.1, 0.0]),
        "implementation.coulomb_friction: must be >= 0",
    ),
    (
        "simulator config",
        setter("simulation", "simulator_config", value={"accuracy": [1]}),
        "simulation.simulator_config.accuracy: must be a number",
    ),
    (
        "path radius",
        setter("path", "circle", "radius", value=-0.3),
        "path.circle.radius: must be > 0",
    ),
    (
        "path center size",
        setter("path", "circle", "center", value=[0.5]),
        "path.circle.center: must have 2 entries",
    ),
    (
        "obstacle center size",
        setter(
            "workspace",
            "obstacles",
            value=[{"center": [0.5, 0.0, 0.0], "radius": 0.09}],
        ),
        "workspace.obstacles[0].center: must have 2 entries",
    ),
    (
        "friction smoothing",
        setter("implementation", "friction_smoothing_velocity", value=0.0),
        "implementation.friction_smoothing_velocity: must be > 0",
    ),
    (
        "huge integer",
        setter("workspace", "boundary", "radius", value=10**400),
        "workspace.boundary.radius: must be a finite number",
    ),
    (
        "integration scheme",
        setter("simulation", "simulator_config", value={"integration_scheme": "magic"}),
        "simulation.simulator_config.integration_scheme: must be one of",
    ),
    (
        "max step",
        setter("simulation", "simulator_config", value={"max_step_size": 0.0}),
        "simulation.simulator_config.max_step_size: must be a finite number > 0",
    ),
    (
        "accuracy",
        setter("simulation", "simulator_config", value={"accuracy": -1.0}),
        "simulation.simulator_config.accuracy: must be a finite number > 0",
    ),
    (
        "path encloses base",
        lambda d: (
            d["workspace"].update(
                boundary={"center": [0.0, 0.0], "radius": 0.9}, obstacles=[]
            ),
            d["path"].update(circle={"center": [0.1, 0.0], "radius": 0.5}),
            d["initial"].update(end_effector=[0.3, 0.3]),
        ),
        "path.circle: must not enclose the arm's base",
    ),
    (
        "urdf missing",
        setter("arm", "urdf", value="/nonexistent/arm.urdf"),
        "arm.urdf: no such file",
    ),
    (
        "frame missing",
        setter("arm", "end_effector_frame", value="tip"),
        "arm.end_effector_frame: the URDF has no frame named 'tip'",
    ),
]


@pytest.mark.parametrize("rule, mutate, message", CASES, ids=[c[0] for c in CASES])
def test_rule(tmp_path, rule, mutate, message):
    with pytest.raises(ScenarioError) as raised:
        load(tmp_path, mutate)
    assert str(raised.value).startswith(message), str(raised.value)
    assert "\n" not in str(raised.value)


def test_paper_scenario_is_valid_and_has_no_spurious_minimum(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load(tmp_path, lambda data: None)


def test_urdf_that_does_not_parse(tmp_path):
    urdf = tmp_path / "broken.urdf"
    urdf.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ScenarioError, match=r"^arm.urdf: cannot be loaded"):
        load(tmp_path, setter("arm", "urdf", value=str(urdf)))


def test_urdf_with_unactuated_joint(tmp_path):
    urdf = tmp_path / "one.urdf"
    urdf.write_text(LINK_URDF)
    with pytest.raises(
        ScenarioError, match=r"^arm.urdf: has 1 joint\(s\) but 0 actuated"
    ):
        load(tmp_path, setter("arm", "urdf", value=str(urdf)))


def test_relative_urdf_is_found_next_to_the_scenario(tmp_path):
    urdf = tmp_path / "one.urdf"
    urdf.write_text(LINK_URDF)
    with pytest.raises(ScenarioError, match="has 1 joint"):
        load(tmp_path, setter("arm", "urdf", value="one.urdf"))


def test_not_yaml(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("controller: {law: [")
    with pytest.raises(
        ScenarioError, match="not valid YAML at line 1, column 20"
    ) as raised:
        load_scenario(path)
    assert "\n" not in str(raised.value)
    path.write_text("")
    with pytest.raises(ScenarioError, match="must be a mapping of the scenario's keys"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "absent.yaml")


@pytest.mark.parametrize("kappa", [8, 16])
def test_warns_about_a_spurious_minimum(tmp_path, kappa):
    # A small obstacle between the path and the wall leaves a minimum of kU
    # behind it (seen from targets near r = 0), at kappa = 8 and still at 16.
    def mutate(data):
        data["workspace"]["obstacles"][1] = {"center": [0.83, -0.1], "radius": 0.038}
        data["controller"]["kappa"] = kappa

    with pytest.warns(
        NavigationFunctionWarning, match=f"kappa = {kappa} may be too small"
    ):
        load(tmp_path, mutate)


# Rules for any model (the spatial arm, the mobile base, splines).

SPATIAL = yaml_load(filename=str(PAPER_SCENARIO.parent / "spatial_arm.yaml"))
MOBILE = yaml_load(filename=str(PAPER_SCENARIO.parent / "mobile_base.yaml"))


def load_from(base, tmp_path, mutate):
    data = copy.deepcopy(base)
    mutate(data)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml_dump(data))
    return load_scenario(path)


def updater(*keys, **values):
    """Updates the mapping at `keys` with `values`."""

    def mutate(data):
        node = data
        for key in keys:
            node = node[key]
        node.update(values)

    return mutate


def free_sphere(center, radius, circle_radius, end_effector):
    """The spatial arm in an empty sphere, with a horizontal circle about its centre."""

    def mutate(data):
        data["workspace"] = {"boundary": {"center": center, "radius": radius}}
        data["path"]["circle"] = {
            "center": center,
            "radius": circle_radius,
            "normal": [0.0, 0.0, 1.0],
        }
        data["initial"]["end_effector"] = end_effector

    return mutate


def chain(*mutations):
    def mutate(data):
        for mutation in mutations:
            mutation(data)

    return mutate


GENERIC_CASES = [
    (
        "dimension 4",
        SPATIAL,
        updater("workspace", "boundary", center=[0.5, 0.0, 0.3, 0.0]),
        "workspace.boundary.center: must have 2 or 3 entries",
    ),
    (
        "fewer joints than task coordinates",
        SPATIAL,
        updater("arm", urdf="package://navtrack/two_link_arm.urdf"),
        "arm.urdf: the model has 2 position(s), 2 velocity(ies) and 2 actuator(s), "
        "but the task space has 3 coordinates",
    ),
    (
        "obstacle centre entries",
        SPATIAL,
        lambda d: d["workspace"]["obstacles"][0].update(center=[0.55, 0.0]),
        "workspace.obstacles[0].center: must have 3 entries",
    ),
    (
        "obstacle outside the wall in 3-D",
        SPATIAL,
        lambda d: d["workspace"]["obstacles"][1].update(center=[0.55, 0.0, 0.58]),
        "workspace.obstacles[1]: must lie strictly inside the boundary",
    ),
    (
        "obstacles overlap in 3-D",
        SPATIAL,
        lambda d: d["workspace"]["obstacles"][2].update(center=[0.55, 0.05, 0.25]),
        "workspace.obstacles[2]: overlaps workspace.obstacles[0]",
    ),
    (
        "initial entries",
        SPATIAL,
        updater("initial", end_effector=[0.7, -0.1]),
        "initial.end_effector: must have 3 entries",
    ),
    (
        "path centre entries",
        SPATIAL,
        lambda d: d["path"]["circle"].update(center=[0.55, 0.0]),
        "path.circle.center: must have 3 entries",
    ),
    (
        "3-D circle needs a normal",
        SPATIAL,
        lambda d: d["path"]["circle"].pop("normal"),
        "path.circle.normal: is required for a 3-D circle",
    ),
    (
        "zero normal",
        SPATIAL,
        lambda d: d["path"]["circle"].update(normal=[0.0, 0.0, 0.0]),
        "path.circle.normal: must not be zero",
    ),
    (
        "2-D circle has no normal",
        yaml_load(filename=str(PAPER_SCENARIO)),
        lambda d: d["path"]["circle"].update(normal=[0.0, 0.0, 1.0]),
        "path.circle.normal: is only for a 3-D circle",
    ),
    (
        "two path kinds",
        SPATIAL,
        updater("path", waypoints=[[0.6, 0, 0.3], [0.5, 0.1, 0.3], [0.5, -0.1, 0.3]]),
        "path: needs exactly one of circle, waypoints and joint_waypoints, got circle "
        "and waypoints",
    ),
    (
        "direction with waypoints",
        MOBILE,
        updater("path", direction="clockwise"),
        "path.direction: cannot be given with path.waypoints",
    ),
    (
        "too few waypoints",
        MOBILE,
        updater("path", waypoints=[[1.5, 0.0], [0.8, 1.3]]),
        "path.waypoints: needs at least 3 points",
    ),
    (
        "waypoint entries",
        MOBILE,
        updater("path", waypoints=[[1.5, 0.0], [0.8, 1.3, 0.0], [-0.8, 1.3]]),
        "path.waypoints[1]: must have 2 entries",
    ),
    (
        "repeated waypoint",
        MOBILE,
        updater("path", waypoints=[[1.5, 0.0], [0.8, 1.3], [0.8, 1.3], [-1.5, 0.0]]),
        "path.waypoints[2]: repeats the point before it",
    ),
    (
        "waypoint path clearance (as2)",
        MOBILE,
        updater("path", waypoints=[[1.5, 0.0], [1.6, 1.3], [-0.8, 1.3], [-1.5, 0.0]]),
        "path: the reference path comes within",
    ),
    (
        "3-D circle clearance (as2)",
        SPATIAL,
        lambda d: d["path"]["circle"].update(radius=0.22),
        "path: the reference circle comes within",
    ),
    (
        "joint waypoint entries",
        SPATIAL,
        lambda d: (
            d["path"].pop("circle"),
            d["path"].pop("direction"),
            d["path"].update(joint_waypoints=[[0, -0.6], [0.3, -0.5], [-0.3, -0.5]]),
        ),
        "path.joint_waypoints[0]: must have 3 entries",
    ),
    (
        "joint path clearance (as2)",
        SPATIAL,
        lambda d: (
            d["path"].pop("circle"),
            d["path"].pop("direction"),
            d["path"].update(
                joint_waypoints=[[0.0, -0.6, 1.4], [0.3, -0.5, 1.3], [-0.3, -0.5, 1.3]]
            ),
        ),
        "path: the reference path f(phi(r)) comes within",
    ),
    (
        "D1 entries",
        SPATIAL,
        updater("controller", D1=[40.0, 12.0]),
        "controller.D1: must have 3 entries (one per joint)",
    ),
    (
        "joint guess entries",
        SPATIAL,
        updater("initial", joint_guess=[0.0, -0.6]),
        "initial.joint_guess: must have 3 entries",
    ),
    (
        "elbow and joint guess",
        SPATIAL,
        updater("initial", elbow="positive"),
        "initial: needs exactly one of elbow",
    ),
    (
        "neither elbow nor joint guess",
        SPATIAL,
        lambda d: d["initial"].pop("joint_guess"),
        "initial: needs exactly one of elbow",
    ),
    (
        "elbow on a mobile base",
        MOBILE,
        lambda d: (
            d["initial"].pop("joint_guess"),
            d["initial"].update(elbow="positive"),
        ),
        "initial.elbow: is only for a two-joint planar arm",
    ),
    (
        "path out of reach",
        SPATIAL,
        free_sphere([0.8, 0.0, 0.3], 0.3, 0.2, [0.8, 0.1, 0.3]),
        "path: the inverse kinematics fails at r = 0.0000 on the path",
    ),
    (
        "initial position out of reach",
        SPATIAL,
        free_sphere([0.8, 0.0, 0.3], 0.3, 0.1, [1.0, 0.0, 0.3]),
        "initial.end_effector: the inverse kinematics from initial.joint_guess fails",
    ),
    (
        "initial position near a singularity",
        SPATIAL,
        free_sphere([0.7, 0.0, 0.3], 0.3, 0.1, [0.9499, 0.0, 0.3]),
        "initial.end_effector: q(0) = ",
    ),
    (
        "path near a singularity",
        SPATIAL,
        free_sphere([0.7, 0.0, 0.3], 0.3, 0.2499, [0.7, 0.1, 0.3]),
        "path: passes near a singular configuration at r = 0.0000",
    ),
]


@pytest.mark.parametrize(
    "rule, base, mutate, message", GENERIC_CASES, ids=[c[0] for c in GENERIC_CASES]
)
def test_rule_for_any_model(tmp_path, rule, base, mutate, message):
    with pytest.raises(ScenarioError) as raised:
        load_from(base, tmp_path, mutate)
    assert str(raised.value).startswith(message), str(raised.value)
    assert "\n" not in str(raised.value)


@pytest.mark.parametrize(
    "name", ["spatial_arm.yaml", "mobile_base.yaml", "paper_arm_spline.yaml"]
)
def test_example_scenarios_are_valid(name):
    load_scenario(PAPER_SCENARIO.parent / name)


def test_sample_period_that_implies_too_many_samples_is_refused(tmp_path):
    # 0.3 s at 1e-12 s would be 3e11 samples: the run would never end.
    def mutate(data):
        data["implementation"]["sample_period"] = 1e-12
        data["simulation"]["duration"] = 0.3

    with pytest.raises(ScenarioError) as raised:
        load(tmp_path, mutate)
    assert str(raised.value) == (
        "implementation.sample_period: 1e-12 s gives 3e+11 samples in "
        "simulation.duration = 0.3 s; at most 1e+08 are allowed"
    )


def test_publish_every_time_step_is_accepted_on_every_drake(tmp_path):
    # drake 1.58 removed SimulatorConfig.publish_every_time_step; a scenario
    # that sets it loads everywhere, with a warning where it has no effect.
    from pydrake.systems.analysis import SimulatorConfig

    from diagrams.scenario import ScenarioWarning

    has_key = "publish_every_time_step" in {f.name for f in SimulatorConfig.__fields__}
    mutate = setter(
        "simulation", "simulator_config", value={"publish_every_time_step": True}
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scenario = load(tmp_path, mutate)
    ours = [w for w in caught if issubclass(w.category, ScenarioWarning)]
    if has_key:
        assert not ours
        assert scenario.simulation.simulator_config.publish_every_time_step is True
    else:
        (warning,) = ours
        assert str(warning.message).startswith(
            "simulation.simulator_config.publish_every_time_step: has no effect"
        )


def test_validation_does_not_import_the_diagram():
    # The architecture's rule (no import circle scenario -> validation ->
    # path_tracking -> scenario): no import of diagrams.path_tracking in
    # validation.py, at module level or inside a function.
    import ast

    from tests.conftest import REPO

    tree = ast.parse((REPO / "diagrams" / "validation.py").read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module or "")
            imported.update(f"{node.module}.{alias.name}" for alias in node.names)
    assert "diagrams.robot" in imported  # the walk sees the imports
    assert not any(name.startswith("diagrams.path_tracking") for name in imported)


SHAPES = yaml_load(filename=str(PAPER_SCENARIO.parent / "paper_arm_shapes.yaml"))


def box_exponent(exponent):
    """paper_arm_shapes.yaml with its rounded box (obstacles[1], exponent 8)
    given another exponent."""

    def mutate(data):
        box = data["workspace"]["obstacles"][1]
        assert box["exponent"] == 8
        box["exponent"] = exponent

    return mutate


@pytest.mark.parametrize("exponent", [MAX_EVALUATED_EXPONENT + 2, 2000])
def test_an_exponent_a_double_cannot_evaluate_is_refused(tmp_path, exponent):
    # Refused by the exponent's own check, before any later check evaluates
    # the shape (and numpy's overflow warnings leak from systems/shapes.py).
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(ScenarioError) as raised:
            load_from(SHAPES, tmp_path, box_exponent(exponent))
    message = str(raised.value)
    assert message.startswith(
        f"workspace.obstacles[1].exponent: must be at most {MAX_EVALUATED_EXPONENT}"
    ), message
    assert message.endswith(f"got {exponent}") and "\n" not in message, message


def test_the_largest_exponent_is_accepted_and_evaluates(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        # paper_arm_shapes' spurious minima are known (its section of docs/shapes.md)
        warnings.simplefilter("ignore", NavigationFunctionWarning)
        scenario = load_from(SHAPES, tmp_path, box_exponent(MAX_EVALUATED_EXPONENT))
    dut = scenario.workspace.obstacles[1].shape()
    assert dut.exponent == MAX_EVALUATED_EXPONENT
    R, a = dut.rotation, dut.semi_axes
    # Along an axis the scaled coordinate is exactly 1/2 (shape_function's
    # worst case: the least S); on the surface, inside, outside, far away.
    for local, sign in (
        ([a[0], 0.0], 0),
        ([0.0, -a[1]], 0),
        ([0.5 * a[0], 0.25 * a[1]], -1),
        ([1.5 * a[0], 0.9 * a[1]], 1),
        ([1e3 * a[0], -1e3 * a[1]], 1),
    ):
        x = dut.center + R @ np.asarray(local)
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            value, gradient = shape_function(dut, x, wall=False)
        assert np.isfinite(value) and np.all(np.isfinite(gradient)), (local, value)
        if sign == 0:
            assert abs(value) < 1e-15, value  # O = a_min^2 (n^2 - 1), n^2 rounded
        else:
            assert np.sign(value) == sign, (local, value)
        assert np.linalg.norm(gradient) > 0.0


def test_the_least_sphere_clearance_is_the_whole_tables():
    # The path check's pruned least (only the rows that can hold it are
    # evaluated exactly) against the whole table's min and first argmin, to
    # the last bit: the same distances, evaluated fewer times. Panda along
    # its path and at random joints near it (some spheres then inside the
    # superellipsoid), and with the wall applying to half the spheres.
    import dataclasses

    from diagrams.robot import load_plant
    from diagrams.validation import least_sphere_clearance, sphere_clearance_table
    from systems.kinematics import RobotPoints
    from systems.navigation_function import ShapeWorld
    from systems.shapes import shape_from_config
    from tests.conftest import REPO

    scenario = load_scenario(REPO / "models" / "panda.yaml")
    plant = load_plant(scenario.arm.urdf)
    rng = np.random.default_rng(3)
    base = np.array(scenario.initial.joints)
    q = base + rng.normal(0.0, 0.4, (400, base.size))
    spheres = scenario.arm.collision_spheres_of_world()
    halves = tuple(
        dataclasses.replace(s, inside_boundary=bool(j % 2))
        for j, s in enumerate(spheres)
    )
    for chosen in (spheres, halves):
        world = scenario.workspace.shape_world(chosen)
        points = RobotPoints(plant, scenario.arm.end_effector_frame, chosen, 3)
        table = sphere_clearance_table(world, points, plant, q)
        least = table.min(axis=(1, 2))
        expected = (int(np.argmin(least)), float(least.min()))
        assert expected[1] < 0.0  # some sphere inside an obstacle
        assert least_sphere_clearance(world, points, plant, q) == expected
        # a tie: the first row that holds the least is named
        twice = np.concatenate([q, q])
        assert least_sphere_clearance(world, points, plant, twice) == expected
    # A superellipsoid wall (its inside distance iterates a batch until all
    # of it converges: the same bits need the table's one call over every
    # centre) and a rotated obstacle (the rotation's product rounds by the
    # number of rows: the pruned rows take the whole set's), with spheres
    # near the wall and inside the obstacle.
    wall = shape_from_config([0.5, 0.0, 0.4], semi_axes=[0.75, 0.7, 0.6], exponent=4)
    rotated = shape_from_config(
        [0.5, 0.0, 0.3],
        semi_axes=[0.2, 0.25, 0.1],
        exponent=8,
        rotation=[0.3, 0.5, 0.7],
    )
    for obstacles in (
        (rotated,),
        (rotated, *scenario.workspace.shape_world().obstacles[1:]),
    ):
        world = ShapeWorld(boundary=wall, obstacles=obstacles, spheres=halves)
        points = RobotPoints(plant, scenario.arm.end_effector_frame, halves, 3)
        table = sphere_clearance_table(world, points, plant, q)
        least = table.min(axis=(1, 2))
        expected = (int(np.argmin(least)), float(least.min()))
        assert least_sphere_clearance(world, points, plant, q) == expected
        walls = table[:, 1::2, 0]
        assert (walls < 0.05).any() and (table[:, :, 1] < 0).any()


class _GivenPoints:
    """A stand-in for the plant and its RobotPoints whose "joint positions"
    are the points themselves (the end effector's first), so that a test
    can place the spheres' centres where it wants."""

    def __init__(self, spheres: int, dimension: int = 3):
        self.count, self._shape = spheres + 1, (spheres + 1, dimension)

    def CreateDefaultContext(self):
        return {}

    def SetPositions(self, context, row):
        context["q"] = np.array(row)

    def positions(self, context):
        return context["q"].reshape(self._shape)


def test_the_least_sphere_clearance_to_a_superellipsoid_wall_is_the_tables():
    # The wall's inside distance iterates a batch until all of it converges,
    # so a point's bits depend on the batch: the pruned least takes the
    # table's one call over every centre. Sphere 0 stays at a point near an
    # exponent-8 wall whose distance alone has other bits than among many
    # points; sphere 1 moves about deeper inside, so sphere 0 holds the least.
    from diagrams.validation import least_sphere_clearance, sphere_clearance_table
    from systems.navigation_function import CollisionSphere, ShapeWorld
    from systems.shapes import shape_from_config, signed_distance

    wall = shape_from_config([0.0, 0.0, 0.0], semi_axes=[1.0, 0.8, 0.6], exponent=8)
    sphere = CollisionSphere(
        frame="f", offset=np.zeros(3), radius=0.0, inside_boundary=True
    )
    world = ShapeWorld(boundary=wall, obstacles=(), spheres=(sphere, sphere))
    given = _GivenPoints(2)
    rng = np.random.default_rng(0)
    points = rng.uniform(-1.0, 1.0, (4000, 3)) * [1.0, 0.8, 0.6]
    depth = signed_distance(wall, points)

    def centres_with(i):
        centres = np.empty((50, 2, 3))
        centres[:, 0] = points[i]
        centres[:, 1] = 0.5 * np.delete(points, i, axis=0)[:50]
        return centres

    def by_sphere(centres):  # a call per sphere
        return -signed_distance(wall, np.ascontiguousarray(centres[:, 0]))[0]

    def together(centres):  # the table's one call over every centre
        return -signed_distance(wall, centres.reshape(-1, 3))[0]

    near = [i for i in range(len(points)) if -0.01 < depth[i] < 0.0]
    differing = [
        i for i in near if by_sphere(centres_with(i)) != together(centres_with(i))
    ]
    assert differing  # points whose bits depend on the batch exist
    for i in differing[:5]:
        centres = centres_with(i)
        q = np.concatenate([np.zeros((50, 1, 3)), centres], axis=1).reshape(50, -1)
        table = sphere_clearance_table(world, given, given, q)
        least = table.min(axis=(1, 2))
        expected = (int(np.argmin(least)), float(least.min()))
        assert least_sphere_clearance(world, given, given, q) == expected
        assert expected[1] == together(centres) != by_sphere(centres)
