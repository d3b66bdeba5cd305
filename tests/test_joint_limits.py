"""Joint limits as factors of Psi (systems/navigation_function.py,
JointLimit, joint_limit_factors, ShapeWorld.joint_limits), their compiled
twin (systems/float_kernel.py), the limits read from a model
(systems/kinematics.py, model_joint_limits) and the scenario rules that use
them (diagrams/validation.py), on Drake's Panda (models/panda_arm.urdf)."""

import copy
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.common.yaml import yaml_dump, yaml_load

from diagrams.robot import load_plant
from diagrams.scenario import ScenarioError, load_scenario
from systems import float_kernel
from systems.kinematics import RobotPoints, model_joint_limits
from systems.navigation_function import (
    JointLimit,
    ShapeWorld,
    joint_limit_factors,
    joint_limit_margins,
    shape_navigation_value_and_gradients,
)
from systems.shapes import Sphere
from tests.conftest import PAPER_SCENARIO, REPO

PANDA_URDF = "package://navtrack/panda_arm.urdf"
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""A Panda pose inside its limits; the flange at about (0.307, 0, 0.590) m."""

K, KAPPA, LAM = 10.0, 8, 1e3

WALL = Sphere.make([0.45, 0.0, 0.45], 0.35)
OBSTACLES = (Sphere.make([0.45, 0.1, 0.35], 0.05), Sphere.make([0.3, -0.15, 0.5], 0.04))


@pytest.fixture(scope="module")
def panda():
    plant = load_plant(PANDA_URDF)
    return plant, plant.CreateDefaultContext()


@pytest.fixture(scope="module")
def limits(panda):
    return model_joint_limits(panda[0])


def points_at(panda, q):
    plant, context = panda
    plant.SetPositions(context, q)
    return RobotPoints(plant, "end_effector", (), 3).positions_and_jacobians(context)


# 4. The limits of a model.


def urdf_limits(path):
    """(name, lower, upper) of every top-level joint with a <limit> that has
    both ends, read from the URDF text."""
    rows = []
    for joint in ET.parse(path).getroot().findall("joint"):
        limit = joint.find("limit")
        if limit is None or limit.get("lower") is None or limit.get("upper") is None:
            continue
        rows.append(
            (joint.get("name"), float(limit.get("lower")), float(limit.get("upper")))
        )
    return rows


def test_the_pandas_limits_are_its_urdfs(limits):
    want = urdf_limits(REPO / "models" / "panda_arm.urdf")
    assert len(want) == 7
    assert [(j.name, j.lower, j.upper) for j in limits] == want
    assert [j.name for j in limits] == [f"panda_joint{i}" for i in range(1, 8)]
    assert [j.index for j in limits] == list(range(7))
    assert limits[3].lower == -3.0718 and limits[3].upper == -0.0698


@pytest.mark.parametrize(
    "urdf",
    [
        "package://navtrack/two_link_arm.urdf",
        "package://navtrack/spatial_arm.urdf",
        str(REPO / "tests" / "three_link_planar.urdf"),
    ],
)
def test_models_without_position_limits_have_none(urdf):
    # revolute joints without lower/upper, or continuous joints
    assert model_joint_limits(load_plant(urdf)) == ()


# 1. The factor L(q) = (q_i - lower)(upper - q_i) / h^2.


def test_the_factor_is_one_at_mid_range_and_zero_at_the_limits(limits):
    n = len(READY)
    middle = np.array([0.5 * (j.lower + j.upper) for j in limits])
    values, _ = joint_limit_factors(middle, limits)
    # (h)(h) / h^2 with h from one subtraction: 1 to rounding
    np.testing.assert_allclose(values, np.ones(n), rtol=0, atol=1e-15)
    for m, joint in enumerate(limits):
        for end in (joint.lower, joint.upper):
            q = middle.copy()
            q[m] = end
            values, _ = joint_limit_factors(q, limits)
            assert values[m] == 0.0  # one factor of the product is exactly 0
            assert np.all(np.delete(values, m) > 0.99)
        # beyond an end the factor, and the margin, are negative
        q = middle.copy()
        q[m] = joint.upper + 0.01
        assert joint_limit_factors(q, limits)[0][m] < 0.0
        assert joint_limit_margins(q, limits)[m] == pytest.approx(-0.01, abs=1e-12)
    # the direct formula at the ready pose, and the margins there
    values, _ = joint_limit_factors(READY, limits)
    for m, joint in enumerate(limits):
        h = 0.5 * (joint.upper - joint.lower)
        want = (READY[m] - joint.lower) * (joint.upper - READY[m]) / h**2
        assert values[m] == pytest.approx(want, rel=1e-15)
    np.testing.assert_allclose(
        joint_limit_margins(READY, limits),
        [min(READY[m] - j.lower, j.upper - READY[m]) for m, j in enumerate(limits)],
        rtol=0,
        atol=0,
    )


def test_the_factors_gradient_matches_differences_and_autodiff(limits):
    # L is quadratic, so central differences have no truncation error; their
    # rounding is a few eps |L| / h = 1e-9 for h = 1e-6 (measured 1e-10).
    # AutoDiffXd differentiates the product (q - l)(u - q) where the float
    # code writes (u + l - 2 q): the same number to a few eps (u - l) / h^2,
    # 1e-14.
    rng = np.random.default_rng(0)
    n = len(READY)
    h = 1e-6
    for _ in range(10):
        q = READY + rng.uniform(-0.3, 0.3, n)
        values, gradients = joint_limit_factors(q, limits)
        assert gradients.shape == (7, n)
        differences = np.stack(
            [
                (
                    joint_limit_factors(q + h * e, limits)[0]
                    - joint_limit_factors(q - h * e, limits)[0]
                )
                / (2 * h)
                for e in np.eye(n)
            ],
            axis=1,
        )
        np.testing.assert_allclose(gradients, differences, rtol=0, atol=1e-9)
        # each factor depends on its own joint only
        np.testing.assert_array_equal(gradients != 0.0, np.eye(n, dtype=bool))
        q_ad = InitializeAutoDiff(q).reshape(-1)
        values_ad, gradients_ad = joint_limit_factors(q_ad, limits)
        np.testing.assert_allclose(ExtractValue(values_ad).reshape(-1), values, atol=0)
        np.testing.assert_allclose(
            ExtractGradient(values_ad), gradients, rtol=0, atol=1e-14
        )
        np.testing.assert_allclose(
            ExtractValue(gradients_ad), gradients, rtol=0, atol=1e-15
        )


# 2. Psi with the limits' factors.


def direct_navigation_value(panda, qbar, phi, limits):
    """W = k s / (s^kappa + lambda prod(all factors))^(1/kappa) of (26), s =
    |qbar|^2, with every factor written out: the wall rho^2 - |p - c|^2, each
    obstacle |p - c|^2 - rho^2, each joint (q_i - l)(u - q_i) / h^2."""
    q = qbar + phi
    p = points_at(panda, q)[0][0]
    factors = [WALL.radius**2 - np.sum((p - WALL.center) ** 2)]
    factors += [np.sum((p - o.center) ** 2) - o.radius**2 for o in OBSTACLES]
    factors += [
        (q[j.index] - j.lower)
        * (j.upper - q[j.index])
        / (0.5 * (j.upper - j.lower)) ** 2
        for j in limits
    ]
    s = qbar @ qbar
    return K * s / (s**KAPPA + LAM * np.prod(factors)) ** (1.0 / KAPPA)


def random_states(count, seed):
    """(qbar, phi) near the ready pose, every point inside F and every joint
    inside its range."""
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-0.1, 0.1, 7), READY + rng.uniform(-0.2, 0.2, 7))
        for _ in range(count)
    ]


def test_the_limits_multiply_psi(panda, limits):
    # W with the limits is (26) with their product in Psi: against the direct
    # evaluation, and against the world without limits whose lambda carries
    # the product. The code sums logarithms where the direct formula
    # multiplies: 1e-13 relative covers the exp/log chain (measured 4e-16).
    world = ShapeWorld(boundary=WALL, obstacles=OBSTACLES, joint_limits=limits)
    plain = ShapeWorld(boundary=WALL, obstacles=OBSTACLES)
    for qbar, phi in random_states(10, 1):
        q = qbar + phi
        points, jacobians = points_at(panda, q)
        W, _, _ = shape_navigation_value_and_gradients(
            qbar, points, jacobians, world, kappa=KAPPA, lam=LAM, k=K, q=q
        )
        product = np.prod(joint_limit_factors(q, limits)[0])
        assert 0.0 < product < 1.0
        W_plain, _, _ = shape_navigation_value_and_gradients(
            qbar, points, jacobians, plain, kappa=KAPPA, lam=LAM * product, k=K
        )
        W_direct = direct_navigation_value(panda, qbar, phi, limits)
        assert W == pytest.approx(W_direct, rel=1e-13)
        assert W == pytest.approx(W_plain, rel=1e-13)
        W_without, _, _ = shape_navigation_value_and_gradients(
            qbar, points, jacobians, plain, kappa=KAPPA, lam=LAM, k=K
        )
        assert W > W_without  # a smaller Psi raises U
    with pytest.raises(ValueError, match="a world with joint limits needs q"):
        shape_navigation_value_and_gradients(
            qbar, points, jacobians, world, kappa=KAPPA, lam=LAM, k=K
        )


def test_the_gradients_with_limits_match_differences(panda, limits):
    # dW/dqbar (phi fixed) and dW/dphi (qbar fixed), both moving q = qbar +
    # phi, against central differences of the direct evaluation. h = 1e-6:
    # truncation h^2 |W'''| / 6 (measured 2.1e-7 at h = 1e-5, so 2.1e-9
    # here) and rounding ~10 eps |W| / h = 1e-9 with |W| < 0.5: 2e-8
    # (measured 2.2e-9).
    world = ShapeWorld(boundary=WALL, obstacles=OBSTACLES, joint_limits=limits)
    h = 1e-6
    for qbar, phi in random_states(3, 2):
        q = qbar + phi
        points, jacobians = points_at(panda, q)
        _, dW_dqbar, dW_dphi = shape_navigation_value_and_gradients(
            qbar, points, jacobians, world, kappa=KAPPA, lam=LAM, k=K, q=q
        )

        def W(qbar_, phi_):
            return direct_navigation_value(panda, qbar_, phi_, limits)

        eye = np.eye(7)
        by_qbar = [(W(qbar + h * e, phi) - W(qbar - h * e, phi)) / (2 * h) for e in eye]
        by_phi = [(W(qbar, phi + h * e) - W(qbar, phi - h * e)) / (2 * h) for e in eye]
        np.testing.assert_allclose(dW_dqbar, by_qbar, rtol=0, atol=2e-8)
        np.testing.assert_allclose(dW_dphi, by_phi, rtol=0, atol=2e-8)


# 3. The compiled kernel.


def test_the_compiled_kernel_with_limits_matches_the_numpy_code(panda, limits):
    # Same formulas, another order of operations: 1e-12 relative, as in
    # tests/test_shape_world.py (measured 3e-16 on W, 2e-15 on the
    # gradients).
    world = ShapeWorld(boundary=WALL, obstacles=OBSTACLES, joint_limits=limits)
    arrays = float_kernel.pair_arrays(world)
    limit_arrays = float_kernel.limit_arrays(world)
    np.testing.assert_array_equal(limit_arrays[0], np.arange(7))
    for qbar, phi in random_states(10, 3):
        q = qbar + phi
        points, jacobians = points_at(panda, q)
        ok, W, dW_dqbar, dW_dphi = float_kernel.pairs_interior(
            qbar, points, jacobians, *arrays, q, *limit_arrays, float(KAPPA), LAM, K
        )
        assert ok
        want = shape_navigation_value_and_gradients(
            qbar, points, jacobians, world, kappa=KAPPA, lam=LAM, k=K, q=q
        )
        np.testing.assert_allclose(W, want[0], rtol=1e-12)
        np.testing.assert_allclose(dW_dqbar, want[1], rtol=1e-11, atol=1e-14)
        np.testing.assert_allclose(dW_dphi, want[2], rtol=1e-11, atol=1e-14)


@pytest.mark.parametrize("value", [-0.0698, 0.0, -3.0718, -3.2])
def test_the_compiled_kernel_declines_outside_a_joints_range(panda, limits, value):
    # Joint 4 at or beyond an end of its range [-3.0718, -0.0698]: its factor
    # is <= 0 and the kernel leaves the point to the general code. The
    # points are those of a pose inside F, so the limit alone declines.
    world = ShapeWorld(boundary=WALL, obstacles=OBSTACLES, joint_limits=limits)
    qbar, phi = random_states(1, 4)[0]
    inside = qbar + phi
    points, jacobians = points_at(panda, inside)
    arguments = (*float_kernel.pair_arrays(world),)
    tail = (*float_kernel.limit_arrays(world), float(KAPPA), LAM, K)
    ok, *_ = float_kernel.pairs_interior(
        qbar, points, jacobians, *arguments, inside, *tail
    )
    assert ok
    outside = inside.copy()
    outside[3] = value
    ok, *_ = float_kernel.pairs_interior(
        qbar, points, jacobians, *arguments, outside, *tail
    )
    assert not ok


# 5. The scenario rules.

PANDA_SCENARIO = {
    "arm": {
        "urdf": PANDA_URDF,
        "end_effector_frame": "end_effector",
        "joint_limits": True,
    },
    # a wall of radius 0.35 m about the circle's centre: the circle, and the
    # flange at the ready pose (0.2 m from the centre), well inside
    "workspace": {"boundary": {"center": [0.45, 0.0, 0.45], "radius": 0.35}},
    "path": {
        "circle": {
            "center": [0.45, 0.0, 0.45],
            "radius": 0.1,
            "normal": [1.0, 0.0, 0.0],
        },
        "direction": "counterclockwise",
        "speed": 0.2,
    },
    "initial": {"joints": READY.tolist()},
    "controller": {"law": "proposed", "D1": [40.0] * 7, "D2": [20.0] * 7},
}

X0 = [0.45, 0.1, 0.45]
"""The circle's start x(0) = c + R Y (the normal is X)."""

CLEAR_START = [0.0, -0.3501, 0.0, -2.1357, 0.0, 1.7868, 0.785]
"""phi(pi / 2) of the Panda scenario's path, rounded: at least 0.93 rad
inside every limit (joint 4 the closest), with the flange at about x(pi /
2) = (0.45, 0, 0.55), inside F."""


def load_panda(tmp_path, mutate=None, base=PANDA_SCENARIO):
    data = copy.deepcopy(base)
    if mutate is not None:
        mutate(data)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml_dump(data))
    return load_scenario(path)


@pytest.fixture(scope="module")
def panda_scenario_path():
    """The valid Panda scenario's reference path phi(r)."""
    from diagrams import robot
    from diagrams.scenario import scenario_from_yaml

    scenario = scenario_from_yaml(yaml_dump(PANDA_SCENARIO))
    plant = robot.load_plant(scenario.arm.urdf)
    return robot.reference_path(scenario, robot.plant_kinematics(scenario, plant), None)


def update(section, **values):
    def mutate(data):
        data[section].update(values)

    return mutate


def replace(section, value):
    def mutate(data):
        data[section] = value

    return mutate


def joint_waypoints(data):
    del data["path"]["circle"], data["path"]["direction"]
    data["path"]["joint_waypoints"] = [
        READY.tolist(),
        (READY + [0.2, 0, 0, 0, 0, 0, 0]).tolist(),
        (READY + [0, 0.1, 0, 0.1, 0, 0, 0]).tolist(),
    ]
    data["path"]["rest_posture"] = READY.tolist()


SPATIAL = yaml_load(filename=str(REPO / "models" / "spatial_arm.yaml"))
PAPER = yaml_load(filename=str(PAPER_SCENARIO))

RULES = [
    # (rule, base, mutation, expected message start)
    (
        "end effector and joints",
        PANDA_SCENARIO,
        update("initial", end_effector=X0),
        "initial: needs exactly one of end_effector (the start in task space) and "
        "joints (the start in joint space), got both",
    ),
    (
        "neither end effector nor joints",
        PANDA_SCENARIO,
        replace("initial", {"r0": 0.0}),
        "initial: needs exactly one of end_effector (the start in task space) and "
        "joints (the start in joint space), got neither",
    ),
    (
        "elbow with joints",
        PANDA_SCENARIO,
        update("initial", elbow="positive"),
        "initial.elbow: cannot accompany initial.joints",
    ),
    (
        "joints entries",
        PANDA_SCENARIO,
        update("initial", joints=READY[:6].tolist()),
        "initial.joints: must have 7 entries, got 6",
    ),
    (
        "rest posture entries",
        PANDA_SCENARIO,
        update("path", rest_posture=[0.0, 0.0, 0.0]),
        "path.rest_posture: must have 7 entries, got 3",
    ),
    (
        "posture weights entries",
        PANDA_SCENARIO,
        update("path", posture_weights=[1.0] * 6),
        "path.posture_weights: must have 7 entries, got 6",
    ),
    (
        "a zero posture weight",
        PANDA_SCENARIO,
        update("path", posture_weights=[1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0]),
        "path.posture_weights: must all be > 0, got 0.0 at joint 3",
    ),
    (
        "a negative posture weight",
        PANDA_SCENARIO,
        update("path", posture_weights=[-1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]),
        "path.posture_weights: must all be > 0, got -1.0 at joint 0",
    ),
    (
        "rest posture on a square model",
        SPATIAL,
        update("path", rest_posture=[0.0, -0.6, 1.4]),
        "path.rest_posture: is only for a model with more joints than task "
        "coordinates; this one has 3 joints for 3 coordinates",
    ),
    (
        "posture weights on a square model",
        SPATIAL,
        update("path", posture_weights=[1.0, 1.0, 1.0]),
        "path.posture_weights: is only for a model with more joints than task "
        "coordinates",
    ),
    (
        "rest posture with joint waypoints",
        PANDA_SCENARIO,
        joint_waypoints,
        "path.rest_posture: is only for a task-space path (circle or waypoints)",
    ),
    (
        "end effector without joint guess (no elbow either)",
        PANDA_SCENARIO,
        replace("initial", {"end_effector": X0}),
        "initial: needs exactly one of elbow",
    ),
    (
        "end effector with an elbow and no joint guess",
        PANDA_SCENARIO,
        replace("initial", {"end_effector": X0, "elbow": "positive"}),
        "initial.joint_guess: is required with initial.end_effector when the model "
        "has more joints than task coordinates",
    ),
    (
        "negative joint limit margin",
        PANDA_SCENARIO,
        update("arm", joint_limit_margin=-0.01),
        "arm.joint_limit_margin: must be >= 0 [rad or m], got -0.01",
    ),
    (
        # the ready pose is 0.7158 rad from joint 4's lower limit, -3.0718
        "q(0) near a limit",
        PANDA_SCENARIO,
        update("arm", joint_limit_margin=0.8),
        "initial.joints: q(0) is 0.7158 from joint 'panda_joint4''s lower limit, "
        "less than arm.joint_limit_margin = 0.8",
    ),
    (
        "joint limits on a model without any (the paper's arm)",
        PAPER,
        update("arm", joint_limits=True),
        "arm.joint_limits: is true but no joint of the model has position limits",
    ),
    (
        "joint limits on a model without any (continuous joints)",
        SPATIAL,
        update("arm", joint_limits=True),
        "arm.joint_limits: is true but no joint of the model has position limits",
    ),
]


@pytest.mark.parametrize(
    "rule, base, mutate, message", RULES, ids=[c[0] for c in RULES]
)
def test_rule(tmp_path, rule, base, mutate, message):
    with pytest.raises(ScenarioError) as raised:
        load_panda(tmp_path, mutate, base)
    assert str(raised.value).startswith(message), str(raised.value)
    assert "\n" not in str(raised.value)


def test_a_path_near_a_limit_names_the_joint_and_r(tmp_path, panda_scenario_path):
    # q(0) at CLEAR_START (0.936 rad from its nearest limit) passes a margin
    # of 0.85 rad; the path, from the ready pose as its rest posture and
    # seed, comes 0.772 rad from joint 4's lower limit near r = 3 pi / 2.
    # The message names the joint and the first r (of the validation's
    # grid) where the margin fails: there, on the same path built here,
    # joint 4's margin is the one quoted (to its 6 digits, and r's 4
    # decimals move phi by less than 1e-4 rad) and below 0.85.
    def mutate(data):
        data["arm"]["joint_limit_margin"] = 0.85
        data["initial"]["joints"] = CLEAR_START
        data["path"]["rest_posture"] = READY.tolist()

    with pytest.raises(ScenarioError) as raised:
        load_panda(tmp_path, mutate)
    message = str(raised.value)
    found = re.fullmatch(
        r"path: the reference path phi\(r\) comes (\S+) from joint "
        r"'panda_joint4''s lower limit at r = (\d+\.\d{4}), less than "
        r"arm.joint_limit_margin = 0.85",
        message,
    )
    assert found, message
    least, r = float(found.group(1)), float(found.group(2))
    margin = panda_scenario_path.phi(r)[3] - (-3.0718)
    assert least < 0.85 and margin < 0.85 + 1e-4
    assert least == pytest.approx(margin, abs=1e-4)


@pytest.mark.parametrize(
    "initial",
    [
        {"joints": READY.tolist()},
        {"end_effector": X0, "joint_guess": READY.tolist()},
    ],
    ids=["joints", "end_effector"],
)
def test_the_panda_scenario_is_valid(tmp_path, limits, initial):
    # initial.joints gives q(0) itself; initial.end_effector with a
    # joint_guess gives the posture rule's solution at x(0).
    scenario = load_panda(tmp_path, replace("initial", initial))
    world = scenario.world()
    assert world.joint_limits == limits
    assert isinstance(world.joint_limits[0], JointLimit)
