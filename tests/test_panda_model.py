"""models/panda_arm.urdf against the numbers of Drake's Panda model.

The reference is the table below: the numbers of Drake's
manipulation/models/franka_description/urdf/panda_arm.urdf (RobotLocomotion/drake
at 31eae0b156a77763822a5aeb4fc1633471984755; the same numbers as
RobotLocomotion/models franka_description/urdf/panda_arm.urdf), typed here as
Python literals. A second plant is built from the table with Drake's API alone
(AddRigidBody, RevoluteJoint, WeldFrames, AddJointActuator), without the URDF,
and the two plants are compared: M(q), C(q, v) v, tau_g(q) and the flange's
pose at random states; the limits, the actuators' reflected inertias, the mass
properties and the collision spheres against the table directly.

Tolerances: both plants run the same double-precision computation on the same
numbers, so they may differ only by the rounding of the parsing (rpy to a
rotation matrix, the inertia's shift about the COM). The differences measured
are 0 for every quantity; the bounds, 1e-12 m for positions and 1e-11 times the
magnitude of the compared quantity otherwise, leave a margin over rounding
(double epsilon, 2.2e-16, times the few dozen operations of the recursions).
"""

import numpy as np
import pytest
from pydrake.geometry import Role, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.framework import DiagramBuilder

from models import load_arm

URDF = "package://navtrack/panda_arm.urdf"

POSITION_TOL = 1e-12
"""m: flange positions and frame offsets of the two plants."""

RELATIVE_TOL = 1e-11
"""Of the compared quantity's magnitude: M, C v, tau_g, rotations."""

FLANGE_OFFSET = 0.107
"""m: panda_link8's origin (the end_effector frame) along panda_link7's z."""

# Per joint i = 1..7: the origin of panda_joint<i> in panda_link<i-1> (xyz, m;
# rpy, rad), its axis, position limits (rad), velocity limit (rad/s), effort
# limit (N m), acceleration limit (rad/s^2), and its actuator's gear ratio and
# rotor inertia (kg m^2).
JOINTS = [
    dict(
        xyz=(0, 0, 0.333),
        rpy=(0, 0, 0),
        axis=(0, 0, 1),
        lower=-2.8973,
        upper=2.8973,
        velocity=2.1750,
        effort=87,
        acceleration=15.0,
        gear_ratio=100.0,
        rotor_inertia=0.0000605721456,
    ),
    dict(
        xyz=(0, 0, 0),
        rpy=(-1.57079632679, 0, 0),
        axis=(0, 0, 1),
        lower=-1.7628,
        upper=1.7628,
        velocity=2.1750,
        effort=87,
        acceleration=7.5,
        gear_ratio=100.0,
        rotor_inertia=0.0000605721456,
    ),
    dict(
        xyz=(0, -0.316, 0),
        rpy=(1.57079632679, 0, 0),
        axis=(0, 0, 1),
        lower=-2.8973,
        upper=2.8973,
        velocity=2.1750,
        effort=87,
        acceleration=10.0,
        gear_ratio=100.0,
        rotor_inertia=0.0000462474144,
    ),
    dict(
        xyz=(0.0825, 0, 0),
        rpy=(1.57079632679, 0, 0),
        axis=(0, 0, 1),
        lower=-3.0718,
        upper=-0.0698,
        velocity=2.1750,
        effort=87,
        acceleration=12.5,
        gear_ratio=100.0,
        rotor_inertia=0.0000462474144,
    ),
    dict(
        xyz=(-0.0825, 0.384, 0),
        rpy=(-1.57079632679, 0, 0),
        axis=(0, 0, 1),
        lower=-2.8973,
        upper=2.8973,
        velocity=2.610,
        effort=12,
        acceleration=15.0,
        gear_ratio=100.0,
        rotor_inertia=0.0000205544064,
    ),
    dict(
        xyz=(0, 0, 0),
        rpy=(1.57079632679, 0, 0),
        axis=(0, 0, 1),
        lower=-0.0175,
        upper=3.7525,
        velocity=2.610,
        effort=12,
        acceleration=20.0,
        gear_ratio=100.0,
        rotor_inertia=0.0000205544064,
    ),
    dict(
        xyz=(0.088, 0, 0),
        rpy=(1.57079632679, 0, 0),
        axis=(0, 0, 1),
        lower=-2.8973,
        upper=2.8973,
        velocity=2.610,
        effort=12,
        acceleration=20.0,
        gear_ratio=100.0,
        rotor_inertia=0.0000205544064,
    ),
]

# Per link 0..7: mass (kg), COM in the link frame (m), and the inertia about
# the COM in the link frame (ixx, iyy, izz, ixy, ixz, iyz; kg m^2).
# panda_link8 has no inertia.
LINKS = [
    dict(
        mass=2.92,
        com=(-0.025566, -2.88e-05, 0.057332),
        inertia=(
            0.00782229414331,
            0.0109027971813,
            0.0102355503949,
            -1.56191622996e-05,
            -0.00126005738123,
            1.08233858202e-05,
        ),
    ),
    dict(
        mass=2.74,
        com=(0, -0.0324958, -0.0675818),
        inertia=(
            0.0180416958283,
            0.0159136071891,
            0.00620690827127,
            0.0,
            0.0,
            0.0046758424612,
        ),
    ),
    dict(
        mass=2.74,
        com=(0, -0.06861, 0.0322285),
        inertia=(
            0.0182856182281,
            0.00621358421175,
            0.0161514346309,
            0.0,
            0.0,
            -0.00472844221905,
        ),
    ),
    dict(
        mass=2.38,
        com=(0.0469893, 0.0316374, -0.031704),
        inertia=(
            0.00771376630908,
            0.00989108008727,
            0.00811723558464,
            -0.00248490625138,
            -0.00332147581033,
            -0.00217796151484,
        ),
    ),
    dict(
        mass=2.38,
        com=(-0.0360446, 0.0336853, 0.031882),
        inertia=(
            0.00799663881132,
            0.00825390705278,
            0.0102515004345,
            0.00347095570217,
            -0.00241222942995,
            0.00235774044121,
        ),
    ),
    dict(
        mass=2.74,
        com=(0, 0.0610427, -0.104176),
        inertia=(
            0.030371374513,
            0.0288752887402,
            0.00444134056164,
            6.50283587108e-07,
            -1.05129179916e-05,
            -0.00775653445787,
        ),
    ),
    dict(
        mass=1.55,
        com=(0.0510509, 0.009108, 0.0106343),
        inertia=(
            0.00303336450376,
            0.00404479911567,
            0.00558234286039,
            -0.000437276865508,
            0.000629257294877,
            0.000130472021025,
        ),
    ),
    dict(
        mass=0.54,
        com=(0.0109695, 0.0107965, 0.0650411),
        inertia=(
            0.000888868887021,
            0.000888001373233,
            0.0007176834609,
            -0.00012239074652,
            3.98699829666e-05,
            -9.33825115206e-05,
        ),
    ),
]

# The collision spheres: (link, centre in the link frame (m), radius (m)).
SPHERES = [
    ("panda_link0", (0.02, 0.0, 0.04), 0.06),
    ("panda_link0", (0.01, 0.05, 0.06), 0.06),
    ("panda_link0", (0.01, -0.05, 0.06), 0.06),
    ("panda_link0", (-0.06, 0.0, 0.06), 0.06),
    ("panda_link0", (-0.06, 0.05, 0.06), 0.06),
    ("panda_link0", (-0.03, 0.05, 0.06), 0.06),
    ("panda_link0", (-0.03, -0.05, 0.06), 0.06),
    ("panda_link0", (-0.06, -0.05, 0.06), 0.06),
    ("panda_link0", (-0.09, -0.05, 0.06), 0.06),
    ("panda_link0", (-0.09, 0.0, 0.06), 0.06),
    ("panda_link0", (-0.09, 0.05, 0.06), 0.06),
    ("panda_link0", (-0.12, 0.0, 0.06), 0.06),
    ("panda_link0", (0.0, 0.0, 0.113), 0.06),
    ("panda_link0", (0.0, 0.0, 0.083), 0.06),
    ("panda_link1", (0.0, 0.0, -0.13), 0.06),
    ("panda_link1", (0.0, 0.0, -0.16), 0.06),
    ("panda_link1", (0.0, 0.0, -0.19), 0.06),
    ("panda_link1", (0.0, -0.04, -0.06), 0.06),
    ("panda_link1", (0.0, -0.075, 0.0), 0.06),
    ("panda_link1", (0.0, -0.035, 0.0), 0.06),
    ("panda_link2", (0.0, 0.0, 0.0), 0.06),
    ("panda_link2", (0.0, 0.0, 0.035), 0.06),
    ("panda_link2", (0.0, 0.0, 0.075), 0.06),
    ("panda_link2", (0.0, -0.171, 0.0), 0.06),
    ("panda_link2", (0.0, -0.136, 0.0), 0.06),
    ("panda_link2", (0.0, -0.07, 0.04), 0.06),
    ("panda_link3", (0.0, 0.0, -0.11), 0.06),
    ("panda_link3", (0.0, 0.0, -0.07), 0.06),
    ("panda_link3", (0.0825, 0.03, 0.0), 0.06),
    ("panda_link3", (0.0825, 0.06, 0.0), 0.06),
    ("panda_link3", (0.04, 0.03, -0.03), 0.06),
    ("panda_link4", (0.0, 0.0, 0.06), 0.06),
    ("panda_link4", (0.0, 0.0, 0.03), 0.06),
    ("panda_link4", (-0.035, 0.03, 0.04), 0.05),
    ("panda_link4", (-0.05, 0.04, 0.01), 0.055),
    ("panda_link4", (0.0, 0.0, 0.0), 0.06),
    ("panda_link4", (-0.0825, 0.064, 0.0), 0.06),
    ("panda_link4", (-0.0825, 0.104, 0.0), 0.06),
    ("panda_link5", (0.0, 0.0, -0.24), 0.06),
    ("panda_link5", (0.0, 0.0, -0.21), 0.06),
    ("panda_link5", (0.0, 0.09, -0.055), 0.035),
    ("panda_link5", (0.0, 0.085, -0.08), 0.035),
    ("panda_link5", (0.0, 0.085, -0.11), 0.035),
    ("panda_link5", (0.0, 0.08, -0.13), 0.035),
    ("panda_link5", (0.0, 0.08, -0.15), 0.035),
    ("panda_link5", (0.0, 0.07, -0.16), 0.04),
    ("panda_link5", (0.0, 0.08, -0.02), 0.05),
    ("panda_link5", (0.0, 0.08, 0.0), 0.055),
    ("panda_link5", (0.0, 0.05, -0.20), 0.055),
    ("panda_link5", (0.0, 0.07, 0.0), 0.06),
    ("panda_link6", (0.08, 0.03, 0.0), 0.06),
    ("panda_link6", (0.04, 0.01, 0.0), 0.06),
    ("panda_link6", (0.04, 0.0, 0.0), 0.06),
    ("panda_link6", (0.0, 0.0, 0.01), 0.06),
    ("panda_link6", (0.0, 0.0, -0.03), 0.05),
    ("panda_link7", (0.0, 0.0, 0.06), 0.06),
    ("panda_link7", (0.0, 0.0, 0.01), 0.05),
    ("panda_link8", (0.042, 0.042, -0.02), 0.04),
]

# Link pairs whose collisions the model filters beyond the joint-adjacent ones.
FILTERED_PAIRS = {(5, 7), (6, 8)}

LINK_NAMES = [f"panda_link{i}" for i in range(9)]
JOINT_NAMES = [f"panda_joint{i}" for i in range(1, 8)]
N_SAMPLES = 20


def _table_plant() -> MultibodyPlant:
    """The Panda from the tables, with Drake's API; no URDF is read."""
    plant = MultibodyPlant(0.0)
    bodies = []
    for name, link in zip(LINK_NAMES[:8], LINKS, strict=True):
        ixx, iyy, izz, ixy, ixz, iyz = link["inertia"]
        M_BBcm = SpatialInertia.MakeFromCentralInertia(
            link["mass"],
            np.array(link["com"], dtype=float),
            RotationalInertia(ixx, iyy, izz, ixy, ixz, iyz),
        )
        bodies.append(plant.AddRigidBody(name, M_BBcm))
    bodies.append(plant.AddRigidBody(LINK_NAMES[8], SpatialInertia.Zero()))
    plant.WeldFrames(plant.world_frame(), bodies[0].body_frame())
    for i, (name, spec) in enumerate(zip(JOINT_NAMES, JOINTS, strict=True)):
        X_PJ = RigidTransform(RollPitchYaw(spec["rpy"]), np.array(spec["xyz"], float))
        frame_on_parent = plant.AddFrame(
            FixedOffsetFrame(f"{name}_parent", bodies[i].body_frame(), X_PJ)
        )
        joint = plant.AddJoint(
            RevoluteJoint(
                name,
                frame_on_parent,
                bodies[i + 1].body_frame(),
                np.array(spec["axis"], float),
                spec["lower"],
                spec["upper"],
            )
        )
        joint.set_velocity_limits([-spec["velocity"]], [spec["velocity"]])
        joint.set_acceleration_limits([-spec["acceleration"]], [spec["acceleration"]])
        actuator = plant.AddJointActuator(f"{name}_motor", joint, spec["effort"])
        actuator.set_default_gear_ratio(spec["gear_ratio"])
        actuator.set_default_rotor_inertia(spec["rotor_inertia"])
    X_78 = RigidTransform([0.0, 0.0, FLANGE_OFFSET])
    plant.WeldFrames(bodies[7].body_frame(), bodies[8].body_frame(), X_78)
    plant.AddFrame(
        FixedOffsetFrame("end_effector", bodies[8].body_frame(), RigidTransform())
    )
    plant.Finalize()
    return plant


@pytest.fixture(scope="module")
def urdf_model():
    """The URDF's plant and its SceneGraph (for the collision geometry)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    load_arm(plant, URDF)
    plant.Finalize()
    return plant, scene_graph


@pytest.fixture(scope="module")
def table_plant() -> MultibodyPlant:
    return _table_plant()


def _samples():
    """N_SAMPLES states, q uniform within the table's position limits."""
    rng = np.random.default_rng(20240611)
    lower = np.array([j["lower"] for j in JOINTS])
    upper = np.array([j["upper"] for j in JOINTS])
    speed = np.array([j["velocity"] for j in JOINTS])
    for _ in range(N_SAMPLES):
        yield rng.uniform(lower, upper), rng.uniform(-speed, speed)


def test_sizes_and_gravity(urdf_model):
    plant, _ = urdf_model
    assert (plant.num_positions(), plant.num_velocities()) == (7, 7)
    assert plant.num_actuators() == 7
    assert plant.num_actuated_dofs() == 7
    np.testing.assert_array_equal(
        plant.gravity_field().gravity_vector(), [0.0, 0.0, -9.81]
    )
    for name in JOINT_NAMES:
        joint = plant.GetJointByName(name)
        assert isinstance(joint, RevoluteJoint)
        assert joint.default_damping() == 0.0


def test_dynamics_and_flange_match_the_table_plant(urdf_model, table_plant):
    plant, _ = urdf_model
    a, b = plant.CreateDefaultContext(), table_plant.CreateDefaultContext()
    ee_a = plant.GetFrameByName("end_effector")
    ee_b = table_plant.GetFrameByName("end_effector")
    worst = {"M": 0.0, "Cv": 0.0, "tau_g": 0.0, "p": 0.0, "R": 0.0}
    for q, v in _samples():
        for p, c in ((plant, a), (table_plant, b)):
            p.SetPositions(c, q)
            p.SetVelocities(c, v)
        pairs = {
            "M": (plant.CalcMassMatrix(a), table_plant.CalcMassMatrix(b)),
            "Cv": (plant.CalcBiasTerm(a), table_plant.CalcBiasTerm(b)),
            "tau_g": (
                plant.CalcGravityGeneralizedForces(a),
                table_plant.CalcGravityGeneralizedForces(b),
            ),
        }
        for key, (x, y) in pairs.items():
            scale = max(np.abs(y).max(), 1.0)
            err = np.abs(x - y).max()
            worst[key] = max(worst[key], err / scale)
            assert err <= RELATIVE_TOL * scale, (key, q, v, err)
        X_a = ee_a.CalcPoseInWorld(a)
        X_b = ee_b.CalcPoseInWorld(b)
        worst["p"] = max(
            worst["p"], np.abs(X_a.translation() - X_b.translation()).max()
        )
        worst["R"] = max(
            worst["R"], np.abs(X_a.rotation().matrix() - X_b.rotation().matrix()).max()
        )
    assert worst["p"] <= POSITION_TOL
    assert worst["R"] <= RELATIVE_TOL
    print("max differences (relative for M, Cv, tau_g; m for p):", worst)


def test_limits_and_actuators(urdf_model):
    plant, _ = urdf_model
    lower = [j["lower"] for j in JOINTS]
    upper = [j["upper"] for j in JOINTS]
    velocity = np.array([j["velocity"] for j in JOINTS])
    acceleration = np.array([j["acceleration"] for j in JOINTS])
    effort = np.array([j["effort"] for j in JOINTS], dtype=float)
    np.testing.assert_array_equal(plant.GetPositionLowerLimits(), lower)
    np.testing.assert_array_equal(plant.GetPositionUpperLimits(), upper)
    np.testing.assert_array_equal(plant.GetVelocityUpperLimits(), velocity)
    np.testing.assert_array_equal(plant.GetVelocityLowerLimits(), -velocity)
    np.testing.assert_array_equal(plant.GetAccelerationUpperLimits(), acceleration)
    np.testing.assert_array_equal(plant.GetAccelerationLowerLimits(), -acceleration)
    np.testing.assert_array_equal(plant.GetEffortUpperLimits(), effort)
    np.testing.assert_array_equal(plant.GetEffortLowerLimits(), -effort)
    for name, spec in zip(JOINT_NAMES, JOINTS, strict=True):
        joint = plant.GetJointByName(name)
        assert joint.velocity_start() == joint.position_start()
        actuators = [
            plant.get_joint_actuator(i)
            for i in plant.GetJointActuatorIndices()
            if plant.get_joint_actuator(i).joint().index() == joint.index()
        ]
        assert len(actuators) == 1
        (actuator,) = actuators
        assert actuator.effort_limit() == spec["effort"]
        assert actuator.default_gear_ratio() == spec["gear_ratio"]
        assert actuator.default_rotor_inertia() == spec["rotor_inertia"]


def test_joint_frames_and_mass_properties(urdf_model):
    plant, _ = urdf_model
    for i, (name, spec) in enumerate(zip(JOINT_NAMES, JOINTS, strict=True)):
        joint = plant.GetJointByName(name)
        assert joint.parent_body().name() == LINK_NAMES[i]
        assert joint.child_body().name() == LINK_NAMES[i + 1]
        X_PJ = RigidTransform(RollPitchYaw(spec["rpy"]), np.array(spec["xyz"], float))
        X_got = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        np.testing.assert_allclose(
            X_got.GetAsMatrix4(), X_PJ.GetAsMatrix4(), rtol=0, atol=POSITION_TOL
        )
        X_child = joint.frame_on_child().GetFixedPoseInBodyFrame()
        assert X_child.IsExactlyIdentity()
        np.testing.assert_array_equal(joint.revolute_axis(), spec["axis"])
    for name, link in zip(LINK_NAMES[:8], LINKS, strict=True):
        body = plant.GetBodyByName(name)
        assert body.default_mass() == link["mass"]
        np.testing.assert_array_equal(body.default_com(), link["com"])
        ixx, iyy, izz, ixy, ixz, iyz = link["inertia"]
        I_expected = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        M = body.default_spatial_inertia()
        I_cm = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        np.testing.assert_allclose(I_cm, I_expected, rtol=0, atol=1e-15)
    assert plant.GetBodyByName(LINK_NAMES[8]).default_mass() == 0.0


def test_end_effector_is_on_link7_z_at_the_flange(urdf_model):
    plant, _ = urdf_model
    context = plant.CreateDefaultContext()
    ee = plant.GetFrameByName("end_effector")
    assert ee.body().name() == LINK_NAMES[8]
    frame7 = plant.GetJointByName("panda_joint7").frame_on_child()
    for q, _ in _samples():
        plant.SetPositions(context, q)
        X_7E = ee.CalcPose(context, frame7)
        np.testing.assert_allclose(
            X_7E.translation(), [0.0, 0.0, FLANGE_OFFSET], rtol=0, atol=POSITION_TOL
        )
        np.testing.assert_allclose(X_7E.rotation().matrix(), np.eye(3), atol=1e-15)


def test_collision_geometry_is_the_table_spheres(urdf_model):
    plant, scene_graph = urdf_model
    inspector = scene_graph.model_inspector()
    found = []
    for name in LINK_NAMES:
        body = plant.GetBodyByName(name)
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            assert inspector.GetFrameId(geometry_id) == plant.GetBodyFrameIdOrThrow(
                body.index()
            )
            shape = inspector.GetShape(geometry_id)
            assert isinstance(shape, Sphere)
            X_BG = inspector.GetPoseInFrame(geometry_id)
            assert X_BG.rotation().IsExactlyIdentity()
            found.append((name, tuple(X_BG.translation()), shape.radius()))
    assert sorted(found) == sorted(SPHERES)
    assert inspector.NumGeometriesWithRole(Role.kProximity) == len(SPHERES)


def test_collision_filters(urdf_model):
    plant, scene_graph = urdf_model
    inspector = scene_graph.model_inspector()
    first = [
        plant.GetCollisionGeometriesForBody(plant.GetBodyByName(n))[0]
        for n in LINK_NAMES
    ]
    for i in range(9):
        for j in range(i + 1, 9):
            expected = j == i + 1 or (i, j) in FILTERED_PAIRS
            assert inspector.CollisionFiltered(first[i], first[j]) == expected, (i, j)
