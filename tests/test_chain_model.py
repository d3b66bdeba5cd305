"""The compiled chain model (systems/chain_model.py) agrees with the plant.

Every quantity the controller reads from the plant (the points' positions
and Jacobians, M(q), the bias term C(q, v) v and its polarization, tau_g(q))
and the rest of the model's API (body poses, the points' Jdot v) is checked
against MultibodyPlant at random states: for every shipped model with its
collision spheres, for a random 5-joint chain and a random 5-joint tree.

The tolerance is the issue's 1e-12, relative to the magnitude of each
quantity (max(1, max |plant value|)): both sides sum the same terms in a
different order and frame, in double precision (eps = 2.2e-16), over at
most ten bodies with lever arms of a few metres; the differences observed
are below 1e-14 relative, so 1e-12 leaves two orders of magnitude.
"""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    BallRpyJoint,
    JacobianWrtVariable,
    PlanarJoint,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)

from diagrams.robot import load_plant
from systems.chain_model import (
    PRISMATIC,
    REVOLUTE,
    WELD,
    ChainModel,
    UnsupportedModel,
    unsupported_reason,
)

ROOT = Path(__file__).resolve().parent.parent
TOLERANCE = 1e-12
STATES = 20

# A scenario of each shipped model: its end-effector frame and, where one
# has them, its collision spheres.
SHIPPED = {
    "two_link_arm": "paper_experiment.yaml",
    "spatial_arm": "spatial_arm_links.yaml",
    "mobile_base": "mobile_base_room.yaml",
    "panda_arm": "panda.yaml",
}


def shipped_model(name: str):
    """(plant, end-effector frame, spheres) of models/<name>.urdf."""
    arm = yaml_load(filename=str(ROOT / "models" / SHIPPED[name]))["arm"]
    assert arm["urdf"] == f"package://navtrack/{name}.urdf"
    spheres = [
        SimpleNamespace(frame=s["frame"], offset=np.array(s["offset"], dtype=float))
        for s in arm.get("collision_spheres", [])
    ]
    return load_plant(arm["urdf"]), arm["end_effector_frame"], spheres


def random_urdf(seed: int, branched: bool = False) -> str:
    """A random tree of 5 revolute and prismatic joints, a weld in the middle
    and a base welded to the world at a random pose: random axes, joint
    frames, masses, centres of mass, inertias and rotor inertias. With
    `branched`, each link hangs from a random earlier one."""
    rng = np.random.default_rng(seed)

    def origin(scale):
        xyz = " ".join(f"{x:.17g}" for x in rng.uniform(-scale, scale, 3))
        rpy = " ".join(f"{x:.17g}" for x in rng.uniform(-np.pi, np.pi, 3))
        return f'<origin xyz="{xyz}" rpy="{rpy}"/>'

    def link(name):
        a, b, c = rng.uniform(0.05, 0.6, 3)
        m = rng.uniform(0.3, 5.0)
        moments = m / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
        return (
            f'<link name="{name}"><inertial>{origin(0.3)}<mass value="{m:.17g}"/>'
            f'<inertia ixx="{moments[0]:.17g}" iyy="{moments[1]:.17g}" '
            f'izz="{moments[2]:.17g}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )

    kinds = ["revolute", "prismatic", "revolute", "prismatic", "revolute"]
    rng.shuffle(kinds)
    parts = [
        link("base"),
        f'<joint name="base_weld" type="fixed">{origin(0.5)}'
        '<parent link="world"/><child link="base"/></joint>',
    ]
    names = ["base"]
    movable = []
    for i in range(6):
        name = f"link{i + 1}"
        parent = names[rng.integers(len(names))] if branched else names[-1]
        parts.append(link(name))
        if i == 3:
            kind, axis = "fixed", ""
        else:
            kind = kinds.pop()
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            axis = '<axis xyz="{:.17g} {:.17g} {:.17g}"/>'.format(*direction)
            if kind == "revolute":
                kind = "continuous"  # Drake's revolute joint without limits
            else:
                axis += '<limit lower="-1" upper="1" effort="10" velocity="10"/>'
            movable.append(f"joint{i + 1}")
        parts.append(
            f'<joint name="joint{i + 1}" type="{kind}">{origin(0.4)}'
            f'<parent link="{parent}"/><child link="{name}"/>{axis}</joint>'
        )
        names.append(name)
    for joint in movable[::2]:
        parts.append(
            f'<transmission name="{joint}_t"><type>transmission_interface/'
            f'SimpleTransmission</type><joint name="{joint}"><hardwareInterface>'
            "hardware_interface/EffortJointInterface</hardwareInterface></joint>"
            f'<actuator name="{joint}_motor"><mechanicalReduction>1'
            "</mechanicalReduction>"
            f'<drake:gear_ratio value="{rng.uniform(1, 50):.17g}"/>'
            f'<drake:rotor_inertia value="{rng.uniform(1e-5, 1e-3):.17g}"/>'
            "</actuator></transmission>"
        )
    xyz = " ".join(f"{x:.17g}" for x in rng.uniform(-0.3, 0.3, 3))
    parts.append(f'<frame name="tool" link="link6" xyz="{xyz}" rpy="0.3 -0.2 1.1"/>')
    return (
        '<?xml version="1.0"?><robot name="random" '
        'xmlns:drake="http://drake.mit.edu">' + "".join(parts) + "</robot>"
    )


def random_model(seed: int, branched: bool = False):
    """(plant, "tool", spheres) of random_urdf, with a random gravity."""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(random_urdf(seed, branched), "urdf")
    rng = np.random.default_rng(seed + 100)
    plant.mutable_gravity_field().set_gravity_vector(rng.normal(0.0, 5.0, 3))
    plant.Finalize()
    assert plant.num_velocities() == 5
    spheres = [
        SimpleNamespace(frame=frame, offset=rng.uniform(-0.3, 0.3, 3))
        for frame in ["world", "base", "link1", "link3", "link4", "link6", "tool"]
    ]
    return plant, "tool", spheres


def random_states(plant, count: int, seed: int):
    """(q, v, w): q uniform within the joint limits where they are finite
    (else in [-pi, pi]), v and w normal."""
    rng = np.random.default_rng(seed)
    lower = plant.GetPositionLowerLimits()
    upper = plant.GetPositionUpperLimits()
    finite = np.isfinite(lower) & np.isfinite(upper)
    lower = np.where(finite, lower, -np.pi)
    upper = np.where(finite, upper, np.pi)
    nv = plant.num_velocities()
    for _ in range(count):
        yield rng.uniform(lower, upper), rng.normal(0.0, 1.5, nv), rng.normal(size=nv)


def plant_values(plant, context, frames, q, v, w) -> dict:
    """What the controller asks the plant for today, and the model's other
    quantities, at (q, v): each frame is (Frame, offsets (3, k))."""
    world = plant.world_frame()
    kV = JacobianWrtVariable.kV
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v + w)
    plus = plant.CalcBiasTerm(context)
    plant.SetVelocities(context, v - w)
    minus = plant.CalcBiasTerm(context)
    plant.SetVelocities(context, v)
    points = np.concatenate(
        [plant.CalcPointsPositions(context, f, p, world) for f, p in frames], axis=1
    ).T
    jacobians = np.concatenate(
        [
            plant.CalcJacobianTranslationalVelocity(context, kV, f, p, world, world)
            for f, p in frames
        ]
    ).reshape(len(points), 3, -1)
    accelerations = np.concatenate(
        [
            plant.CalcBiasTranslationalAcceleration(context, kV, f, p, world, world)
            for f, p in frames
        ],
        axis=1,
    ).T
    return {
        "points": points,
        "jacobians": jacobians,
        "M": plant.CalcMassMatrix(context),
        "bias": plant.CalcBiasTerm(context),
        "coriolis_product": (plus - minus) / 4.0,
        "tau_g": plant.CalcGravityGeneralizedForces(context),
        "bias_accelerations": accelerations,
    }


def model_values(model: ChainModel, q, v, w) -> dict:
    """The same quantities from the chain model, through every entry point."""
    points, jacobians = model.positions_and_jacobians(q)
    M, Cw, tau_g = model.dynamics(q, v, w)
    stage = model.stage(q, v)
    bias, accelerations = model.bias_term_and_accelerations(q, v)
    return {
        "points": points,
        "jacobians": jacobians,
        "M": M,
        "bias": bias,
        "coriolis_product": Cw,
        "tau_g": tau_g,
        "bias_accelerations": accelerations,
        # the other entry points give the same numbers
        "stage.points": stage.points,
        "stage.jacobians": stage.jacobians,
        "stage.M": stage.M,
        "stage.C v": stage.C @ v,
        "stage.C w": stage.C @ w,
        "stage.tau_g": stage.tau_g,
        "mass_matrix": model.mass_matrix(q),
        "gravity_forces": model.gravity_forces(q),
        "dynamics bias": model.dynamics(q, v)[1],
        "bias_term": model.bias_term(q, v),
        "positions": model.positions(q),
    }


REFERENCE = {
    "stage.points": "points",
    "stage.jacobians": "jacobians",
    "stage.M": "M",
    "stage.C v": "bias",
    "stage.C w": "coriolis_product",
    "stage.tau_g": "tau_g",
    "mass_matrix": "M",
    "gravity_forces": "tau_g",
    "dynamics bias": "bias",
    "bias_term": "bias",
    "positions": "points",
}


def differences(plant, frame, spheres, count=STATES, seed=0) -> dict:
    """The largest relative difference |model - plant| / max(1, |plant|) of
    every quantity over `count` random states."""
    model = ChainModel.from_plant(plant, frame, spheres)
    context = plant.CreateDefaultContext()
    frames = [(plant.GetFrameByName(frame), np.zeros((3, 1)))] + [
        (plant.GetFrameByName(s.frame), np.reshape(s.offset, (3, 1))) for s in spheres
    ]
    worst: dict = {}
    for q, v, w in random_states(plant, count, seed):
        want = plant_values(plant, context, frames, q, v, w)
        got = model_values(model, q, v, w)
        plant.SetPositions(context, q)
        R_WB, p_WB = model.body_poses(q)
        for i, name in enumerate(model.body_names):
            X = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(name))
            got[f"pose {i}"] = np.concatenate([R_WB[i].ravel(), p_WB[i]])
            want[f"pose {i}"] = np.concatenate(
                [X.rotation().matrix().ravel(), X.translation()]
            )
        for key, value in got.items():
            reference = want[REFERENCE.get(key, key)]
            assert value.shape == reference.shape, key
            scale = max(1.0, float(np.max(np.abs(reference))))
            error = float(np.max(np.abs(value - reference))) / scale
            worst[key] = max(worst.get(key, 0.0), error)
    return worst


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_models_match_the_plant(name):
    plant, frame, spheres = shipped_model(name)
    assert unsupported_reason(plant) is None
    worst = differences(plant, frame, spheres)
    assert max(worst.values()) <= TOLERANCE, worst


@pytest.mark.parametrize("branched", [False, True])
@pytest.mark.parametrize("seed", [1, 2])
def test_random_five_joint_models_match_the_plant(seed, branched):
    plant, frame, spheres = random_model(seed, branched)
    model = ChainModel.from_plant(plant, frame, spheres)
    assert np.count_nonzero(model.reflected_inertia) == 3  # every other joint
    kinds = set(model.topology[:, 1])
    assert kinds == {WELD, REVOLUTE, PRISMATIC}
    parents = list(model.topology[:, 0])
    assert branched == any(parents.count(b) > 1 for b in set(parents))
    worst = differences(plant, frame, spheres)
    assert max(worst.values()) <= TOLERANCE, worst


def test_the_panda_reflected_inertia_is_drakes():
    """rotor_inertia * gear_ratio^2 on the diagonal, as the URDF says."""
    plant, frame, _ = shipped_model("panda_arm")
    model = ChainModel.from_plant(plant, frame)
    np.testing.assert_allclose(
        model.reflected_inertia,
        [0.605721456, 0.605721456, 0.462474144, 0.462474144] + [0.205544064] * 3,
        rtol=1e-15,
    )


def test_a_task_dimension_keeps_the_first_coordinates():
    plant, frame, spheres = shipped_model("spatial_arm")
    full = ChainModel.from_plant(plant, frame, spheres)
    planar = ChainModel.from_plant(plant, frame, spheres, dimension=2)
    q, v, _ = next(random_states(plant, 1, 3))
    points, jacobians = planar.positions_and_jacobians(q)
    assert points.shape == (1 + len(spheres), 2)
    np.testing.assert_array_equal(points, full.positions(q)[:, :2])
    np.testing.assert_array_equal(jacobians, full.positions_and_jacobians(q)[1][:, :2])
    np.testing.assert_array_equal(
        planar.bias_accelerations(q, v), full.bias_accelerations(q, v)[:, :2]
    )


def test_the_damping_is_the_plants():
    plant, frame, _ = shipped_model("mobile_base")
    np.testing.assert_array_equal(ChainModel.from_plant(plant, frame).damping, [5, 5])


def _one_body_plant(add_joint):
    plant = MultibodyPlant(0.0)
    body = plant.AddRigidBody(
        "body", SpatialInertia(1.0, np.zeros(3), UnitInertia(0.1, 0.1, 0.1))
    )
    add_joint(plant, body)
    plant.Finalize()
    return plant


def _ball(plant, body):
    plant.AddJoint(BallRpyJoint("ball", plant.world_frame(), body.body_frame()))


def _planar(plant, body):
    plant.AddJoint(
        PlanarJoint("planar", plant.world_frame(), body.body_frame(), np.zeros(3))
    )


def _floating(plant, body):
    pass  # Drake joins a free body to the world by a floating joint


def _coupled(plant, body):
    other = plant.AddRigidBody(
        "other", SpatialInertia(1.0, np.zeros(3), UnitInertia(0.1, 0.1, 0.1))
    )
    first = plant.AddJoint(
        RevoluteJoint("first", plant.world_frame(), body.body_frame(), [0, 0, 1])
    )
    second = plant.AddJoint(
        RevoluteJoint(
            "second",
            body.body_frame(),
            other.body_frame(),
            [0, 0, 1],
        )
    )
    plant.AddCouplerConstraint(first, second, 2.0)


@pytest.mark.parametrize(
    "add_joint, words",
    [
        (_floating, "floating base"),
        (_ball, "ball_rpy joint"),
        (_planar, "planar joint"),
        (_coupled, "constraint"),
    ],
)
def test_unsupported_models_are_refused_in_one_sentence(add_joint, words):
    plant = _one_body_plant(add_joint)
    reason = unsupported_reason(plant)
    assert reason is not None and words in reason
    assert "\n" not in reason and ". " not in reason
    with pytest.raises(UnsupportedModel) as raised:
        ChainModel.from_plant(plant, "body")
    assert str(raised.value) == reason


def test_a_missing_frame_is_named():
    plant, _, _ = shipped_model("two_link_arm")
    sphere = SimpleNamespace(frame="no_such_frame", offset=np.zeros(3))
    with pytest.raises(ValueError, match="collision sphere 0.*no_such_frame"):
        ChainModel.from_plant(plant, "end_effector", [sphere])


def test_the_compiled_functions_are_numba_dispatchers():
    from systems import chain_model

    assert hasattr(chain_model.stage_into, "py_func")


def test_out_arrays_are_written_and_returned():
    plant, frame, spheres = shipped_model("panda_arm")
    model = ChainModel.from_plant(plant, frame, spheres)
    (q, v, w), (q2, v2, w2) = random_states(plant, 2, 5)
    for call in [
        lambda x, y, z, out=None: model.positions_and_jacobians(x, out=out),
        lambda x, y, z, out=None: model.dynamics(x, y, z, out=out),
        lambda x, y, z, out=None: model.stage(x, y, out=out),
    ]:
        earlier = call(q, v, w)
        got = call(q2, v2, w2, out=earlier)
        assert all(a is b for a, b in zip(got, earlier, strict=True))
        for a, b in zip(got, call(q2, v2, w2), strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["paper_experiment.yaml", "panda.yaml"])
def test_the_controller_on_the_chain_model_runs_as_on_the_plant(name):
    # implementation.chain_model swaps every plant call of the controller for
    # the compiled model, equal to the plant's to ~1e-15 (above); over 0.5 s
    # of error-controlled integration the summaries move by rounding only:
    # measured 6e-14 N m on the peak torque over 3 s; 1e-9 relative here.
    import warnings

    from diagrams.run_scenario import simulate
    from diagrams.scenario import load_scenario
    from tests.conftest import REPO

    summaries = []
    for chain in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scenario = load_scenario(
                REPO / "models" / name, check_navigation_function=False
            )
        scenario.implementation.chain_model = chain
        result = simulate(scenario=scenario, duration=0.5)
        summaries.append(result.summary)
    plant_run, chain_run = summaries
    assert (plant_run["chain_model"], chain_run["chain_model"]) == (False, True)
    np.testing.assert_allclose(
        chain_run["max_abs_torque"], plant_run["max_abs_torque"], rtol=1e-9
    )
    np.testing.assert_allclose(
        chain_run["final_tracking_error"], plant_run["final_tracking_error"], rtol=1e-9
    )
    np.testing.assert_allclose(
        chain_run["min_clearance"]["obstacles"],
        plant_run["min_clearance"]["obstacles"],
        rtol=1e-9,
    )


def test_auto_is_the_default_and_the_summary_says_which():
    """implementation.chain_model: auto (the default) takes the chain on a
    model it covers; the controller says so, and so does summary.json."""
    from diagrams.path_tracking import make_path_tracking_diagram
    from diagrams.scenario import load_scenario

    scenario = load_scenario(
        ROOT / "models" / "paper_experiment.yaml", check_navigation_function=False
    )
    assert scenario.implementation.chain_model == "auto"
    _, handles = make_path_tracking_diagram(scenario)
    assert handles.controller.uses_chain_model
    scenario.implementation.chain_model = False
    _, handles = make_path_tracking_diagram(scenario)
    assert not handles.controller.uses_chain_model


def test_a_model_the_chain_does_not_cover_is_named_in_one_sentence():
    from diagrams.validation import chain_model_refusal

    reason = chain_model_refusal(_one_body_plant(_planar))
    assert reason.startswith("the compiled chain model does not cover this model")
    assert "planar joint" in reason and "\n" not in reason


def test_chain_model_takes_true_false_or_auto(tmp_path):
    from diagrams.scenario import ScenarioError, load_scenario

    text = (ROOT / "models" / "paper_experiment.yaml").read_text()
    path = tmp_path / "bad.yaml"
    path.write_text(
        text.replace("implementation: {", "implementation: {chain_model: always, ")
    )
    with pytest.raises(ScenarioError, match="implementation.chain_model: must be"):
        load_scenario(path, check_navigation_function=False)
