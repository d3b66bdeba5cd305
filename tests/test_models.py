"""The spatial arm and the mobile base against their specification.

The reference is an independent rigid-body model written from the specification
alone: hand-written forward kinematics of every centre of mass, its Jacobian
and the body's angular-velocity Jacobian, assembled into

    M(q) = sum_i m_i Jv_i^T Jv_i + Jw_i^T R_i I_i R_i^T Jw_i,
    C(q, v) v = Mdot(q, v) v - 1/2 d/dq (v^T M(q) v),
    tau_g(q) = -dV/dq,  V(q) = sum_i m_i g z_i(q).

No plant is used to build it.
"""

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from models import ConfigureParser

GRAVITY = 9.81
"""Drake's default gravity magnitude, m/s^2, acting along world -z."""

SHOULDER_HEIGHT = 0.3
UPPER_ARM_LENGTH = 0.5
FOREARM_LENGTH = 0.45


@dataclass(frozen=True)
class BodySpec:
    """A body's mass properties as the specification states them.

    Attributes:
        mass: kg.
        p_BoBcm: the COM in the body frame, m.
        inertia: rotational inertia about the COM in the body frame, kg m^2.
    """

    mass: float
    p_BoBcm: tuple[float, float, float]
    inertia: np.ndarray


ARM_BODIES = {
    "base": BodySpec(5.0, (0.0, 0.0, 0.0), 0.05 * np.eye(3)),
    "turret": BodySpec(4.0, (0.0, 0.0, 0.15), np.diag([0.04, 0.04, 0.02])),
    "upper_arm": BodySpec(3.0, (0.25, 0.0, 0.0), np.diag([0.002, 0.065, 0.065])),
    "forearm": BodySpec(1.5, (0.2, 0.0, 0.0), np.diag([0.001, 0.025, 0.025])),
}

MOBILE_BODIES = {
    "slider": BodySpec(1.0, (0.0, 0.0, 0.0), 0.01 * np.eye(3)),
    "base": BodySpec(20.0, (0.0, 0.0, 0.0), np.diag([0.5, 0.5, 0.8])),
}


@dataclass(frozen=True)
class BodyState:
    """One moving body of the reference model at a configuration q.

    Attributes:
        mass: kg.
        inertia: rotational inertia about the COM in the body frame, kg m^2.
        R_WB: the body's orientation in the world.
        p_WBcm: the COM position in the world, m.
        Jv: d p_WBcm / dq (3 x nq), so that v_WBcm = Jv v.
        Jw: the angular-velocity Jacobian (3 x nq), so that w_WB = Jw v.
    """

    mass: float
    inertia: np.ndarray
    R_WB: np.ndarray
    p_WBcm: np.ndarray
    Jv: np.ndarray
    Jw: np.ndarray


@dataclass(frozen=True)
class JointSpec:
    """A joint as the specification states it."""

    name: str
    type_name: str  # as Drake's Joint.type_name() reports it
    parent: str
    child: str
    axis: tuple[float, float, float]
    damping: float


@dataclass(frozen=True)
class ModelSpec:
    """A model's specification and its independent reference dynamics."""

    name: str
    url: str
    joints: tuple[JointSpec, ...]
    body_specs: dict[str, BodySpec]  # every body, welded ones included
    point_frame: str
    bodies: Callable[[np.ndarray], list[BodyState]]
    point: Callable[[np.ndarray], np.ndarray]
    position_range: float  # q is drawn from U(-position_range, position_range)


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def arm_chain_point(q: np.ndarray, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    """A point of the arm: a along the upper arm (b = 0), or b along the forearm.

    For a point of the forearm, a is the upper arm's length 0.5 m.

    With r = a cos(q2) + b cos(q2 + q3) and h = a sin(q2) + b sin(q2 + q3),
    the point is (r cos q1, r sin q1, 0.3 - h); dr/dq2 = -h, dh/dq2 = r,
    dr/dq3 = -b sin(q2 + q3), dh/dq3 = b cos(q2 + q3).

    Returns:
        The point in the world and its 3 x 3 Jacobian with respect to q.
    """
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    c23, s23 = np.cos(q[1] + q[2]), np.sin(q[1] + q[2])
    r = a * np.cos(q[1]) + b * c23
    h = a * np.sin(q[1]) + b * s23
    p = np.array([r * c1, r * s1, SHOULDER_HEIGHT - h])
    jacobian = np.array(
        [
            [-r * s1, -h * c1, -b * s23 * c1],
            [r * c1, -h * s1, -b * s23 * s1],
            [0.0, -r, -b * c23],
        ]
    )
    return p, jacobian


def arm_bodies(q: np.ndarray) -> list[BodyState]:
    """The turret, upper arm and forearm of the spatial arm at q."""
    z = np.array([0.0, 0.0, 1.0])
    # The pitch axes are the turret's +y, turned by the yaw angle.
    y_turret = rot_z(q[0]) @ np.array([0.0, 1.0, 0.0])
    zero = np.zeros(3)
    turret, upper, fore = (ARM_BODIES[n] for n in ("turret", "upper_arm", "forearm"))
    # The upper arm's and forearm's COMs lie on their link's +x axis.
    p_upper, jv_upper = arm_chain_point(q, upper.p_BoBcm[0], 0.0)
    p_fore, jv_fore = arm_chain_point(q, UPPER_ARM_LENGTH, fore.p_BoBcm[0])
    return [
        BodyState(
            mass=turret.mass,
            inertia=turret.inertia,
            R_WB=rot_z(q[0]),
            p_WBcm=rot_z(q[0]) @ np.array(turret.p_BoBcm),
            Jv=np.zeros((3, 3)),  # the turret's COM is on the yaw axis
            Jw=np.column_stack([z, zero, zero]),
        ),
        BodyState(
            mass=upper.mass,
            inertia=upper.inertia,
            R_WB=rot_z(q[0]) @ rot_y(q[1]),
            p_WBcm=p_upper,
            Jv=jv_upper,
            Jw=np.column_stack([z, y_turret, zero]),
        ),
        BodyState(
            mass=fore.mass,
            inertia=fore.inertia,
            R_WB=rot_z(q[0]) @ rot_y(q[1] + q[2]),
            p_WBcm=p_fore,
            Jv=jv_fore,
            Jw=np.column_stack([z, y_turret, y_turret]),
        ),
    ]


def arm_end_effector(q: np.ndarray) -> np.ndarray:
    return arm_chain_point(q, UPPER_ARM_LENGTH, FOREARM_LENGTH)[0]


def mobile_bodies(q: np.ndarray) -> list[BodyState]:
    """The slider (moves with x) and the base (moves with x and y) at q."""
    slider, base = MOBILE_BODIES["slider"], MOBILE_BODIES["base"]
    return [
        BodyState(
            mass=slider.mass,
            inertia=slider.inertia,
            R_WB=np.eye(3),
            p_WBcm=np.array([q[0], 0.0, 0.0]),
            Jv=np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]]),
            Jw=np.zeros((3, 2)),
        ),
        BodyState(
            mass=base.mass,
            inertia=base.inertia,
            R_WB=np.eye(3),
            p_WBcm=np.array([q[0], q[1], 0.0]),
            Jv=np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]),
            Jw=np.zeros((3, 2)),
        ),
    ]


def mobile_center(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], q[1], 0.0])


SPATIAL_ARM = ModelSpec(
    name="spatial_arm",
    url="package://navtrack/spatial_arm.urdf",
    joints=(
        JointSpec("yaw", "revolute", "base", "turret", (0, 0, 1), 0.6),
        JointSpec("shoulder", "revolute", "turret", "upper_arm", (0, 1, 0), 0.5),
        JointSpec("elbow", "revolute", "upper_arm", "forearm", (0, 1, 0), 0.2),
    ),
    body_specs=ARM_BODIES,
    point_frame="end_effector",
    bodies=arm_bodies,
    point=arm_end_effector,
    position_range=np.pi,
)

MOBILE_BASE = ModelSpec(
    name="mobile_base",
    url="package://navtrack/mobile_base.urdf",
    joints=(
        JointSpec("x", "prismatic", "world", "slider", (1, 0, 0), 5.0),
        JointSpec("y", "prismatic", "slider", "base", (0, 1, 0), 5.0),
    ),
    body_specs=MOBILE_BODIES,
    point_frame="center",
    bodies=mobile_bodies,
    point=mobile_center,
    position_range=5.0,
)


def mass_matrix(spec: ModelSpec, q: np.ndarray) -> np.ndarray:
    """sum_i m_i Jv_i^T Jv_i + Jw_i^T R_i I_i R_i^T Jw_i."""
    m = np.zeros((q.size, q.size))
    for body in spec.bodies(q):
        inertia_W = body.R_WB @ body.inertia @ body.R_WB.T
        m += body.mass * body.Jv.T @ body.Jv + body.Jw.T @ inertia_W @ body.Jw
    return m


def bias_term(spec: ModelSpec, q: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
    """Mdot v - 1/2 d/dq (v^T M v) by central differences of step h in q."""
    mdot = (mass_matrix(spec, q + h * v) - mass_matrix(spec, q - h * v)) / (2 * h)
    grad = np.zeros(q.size)
    for k in range(q.size):
        e = np.zeros(q.size)
        e[k] = h
        grad[k] = (
            v @ mass_matrix(spec, q + e) @ v - v @ mass_matrix(spec, q - e) @ v
        ) / (2 * h)
    return mdot @ v - 0.5 * grad


def potential_energy(spec: ModelSpec, q: np.ndarray) -> float:
    return sum(b.mass * GRAVITY * b.p_WBcm[2] for b in spec.bodies(q))


def gravity_force(spec: ModelSpec, q: np.ndarray) -> np.ndarray:
    """-dV/dq = -g sum_i m_i dz_i/dq, with dz_i/dq the last row of Jv_i."""
    return -GRAVITY * sum(b.mass * b.Jv[2] for b in spec.bodies(q))


def random_states(
    spec: ModelSpec, n: int, seed: int
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """n seeded pairs (q, v), with |v| <= 2 per coordinate."""
    rng = np.random.default_rng(seed)
    nq = len(spec.joints)
    q = rng.uniform(-spec.position_range, spec.position_range, (n, nq))
    v = rng.uniform(-2.0, 2.0, (n, nq))
    return zip(q, v, strict=True)


def make_plant(url: str) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    ConfigureParser(parser)
    parser.AddModelsFromUrl(url)
    plant.Finalize()
    return plant


@pytest.fixture(scope="module", params=[SPATIAL_ARM, MOBILE_BASE], ids=lambda s: s.name)
def case(request):
    spec = request.param
    return spec, make_plant(spec.url)


def test_reference_jacobians_differentiate_reference_kinematics():
    # The hand-derived Jacobians against central differences of the hand-written
    # positions and rotations (w^ = Rdot R^T). Step 1e-6 on O(1) quantities:
    # truncation ~1e-12, rounding ~1e-10, hence 1e-8.
    h = 1e-6
    for spec in (SPATIAL_ARM, MOBILE_BASE):
        for q, v in random_states(spec, 5, seed=10):
            now = spec.bodies(q)
            plus, minus = spec.bodies(q + h * v), spec.bodies(q - h * v)
            for b, bp, bm in zip(now, plus, minus, strict=True):
                np.testing.assert_allclose(
                    (bp.p_WBcm - bm.p_WBcm) / (2 * h), b.Jv @ v, atol=1e-8
                )
                w_hat = (bp.R_WB - bm.R_WB) / (2 * h) @ b.R_WB.T
                w = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
                np.testing.assert_allclose(w, b.Jw @ v, atol=1e-8)


def test_joints_match_specification(case):
    spec, dut = case
    assert dut.num_positions() == dut.num_velocities() == len(spec.joints)
    for joint_spec in spec.joints:
        joint = dut.GetJointByName(joint_spec.name)
        assert joint.type_name() == joint_spec.type_name
        assert joint.parent_body().name() == joint_spec.parent
        assert joint.child_body().name() == joint_spec.child
        if joint_spec.type_name == "revolute":
            axis = joint.revolute_axis()
        else:
            axis = joint.translation_axis()
        np.testing.assert_array_equal(axis, joint_spec.axis)
        np.testing.assert_array_equal(
            joint.default_damping_vector(), [joint_spec.damping]
        )
        # Continuous / unlimited: no position or velocity limit clips anything.
        assert np.all(np.isneginf(joint.position_lower_limits()))
        assert np.all(np.isposinf(joint.position_upper_limits()))
        assert np.all(np.isposinf(joint.velocity_upper_limits()))


def test_every_joint_is_actuated_without_effort_limit(case):
    spec, dut = case
    assert dut.num_actuators() == dut.num_positions()
    np.testing.assert_array_equal(
        dut.MakeActuationMatrix(), np.eye(dut.num_positions())
    )
    for index in dut.GetJointActuatorIndices():
        assert np.isposinf(dut.get_joint_actuator(index).effort_limit())


def test_mass_properties_match_specification(case):
    # Also covers what M(q) cannot see (the turret's Ixx and Iyy, the base).
    spec, dut = case
    for name, body_spec in spec.body_specs.items():
        body = dut.GetBodyByName(name)
        assert body.default_mass() == body_spec.mass
        np.testing.assert_array_equal(body.default_com(), body_spec.p_BoBcm)
        # Parallel-axis theorem: Drake reports the inertia about the body origin.
        c = np.array(body_spec.p_BoBcm)
        I_BBo = body_spec.inertia + body_spec.mass * (
            c @ c * np.eye(3) - np.outer(c, c)
        )
        # Rounding in the shift of entries up to ~0.3 kg m^2.
        np.testing.assert_allclose(
            body.default_rotational_inertia().CopyToFullMatrix3(),
            I_BBo,
            rtol=0,
            atol=1e-15,
        )
    total = sum(b.mass for b in spec.body_specs.values())
    assert dut.CalcTotalMass(dut.CreateDefaultContext()) == pytest.approx(
        total, rel=1e-15
    )


def test_mass_matrix_matches_reference(case):
    spec, dut = case
    context = dut.CreateDefaultContext()
    for q, _ in random_states(spec, 20, seed=0):
        dut.SetPositions(context, q)
        # Both are exact formulas: only rounding on entries of size ~1 to 21.
        np.testing.assert_allclose(
            dut.CalcMassMatrix(context), mass_matrix(spec, q), rtol=0, atol=1e-12
        )


def test_bias_term_matches_reference(case):
    spec, dut = case
    context = dut.CreateDefaultContext()
    # Step 1e-5 in q, |v| <= 2, M entries ~1: truncation of the central
    # differences h^2 |v|^3 |d3M/dq3| / 6 ~ 1e-10, rounding eps |M| |v|^2 / h
    # ~ 1e-10 (measured 2e-10 on bias terms up to ~2 N m); 1e-8 keeps a margin.
    h = 1e-5
    for q, v in random_states(spec, 20, seed=1):
        dut.SetPositions(context, q)
        dut.SetVelocities(context, v)
        np.testing.assert_allclose(
            dut.CalcBiasTerm(context), bias_term(spec, q, v, h), rtol=0, atol=1e-8
        )


def test_gravity_matches_reference(case):
    spec, dut = case
    context = dut.CreateDefaultContext()
    # The analytic -dV/dq is exact up to rounding. The central difference of V
    # with step 1e-5 (|V| ~ 40 J, |d3V/dq3| ~ 20 J): truncation h^2 |d3V| / 6
    # ~ 3e-10, rounding eps |V| / h ~ 1e-9 (measured 5e-10); hence 1e-7.
    h = 1e-5
    for q, _ in random_states(spec, 20, seed=2):
        dut.SetPositions(context, q)
        tau_g = dut.CalcGravityGeneralizedForces(context)
        np.testing.assert_allclose(tau_g, gravity_force(spec, q), rtol=0, atol=1e-12)
        fd = np.array(
            [
                -(potential_energy(spec, q + h * e) - potential_energy(spec, q - h * e))
                / (2 * h)
                for e in np.eye(q.size)
            ]
        )
        np.testing.assert_allclose(tau_g, fd, rtol=0, atol=1e-7)


def test_point_position_matches_closed_form(case):
    spec, dut = case
    context = dut.CreateDefaultContext()
    frame = dut.GetFrameByName(spec.point_frame)
    for q, _ in random_states(spec, 20, seed=3):
        dut.SetPositions(context, q)
        p = dut.CalcPointsPositions(context, frame, np.zeros(3), dut.world_frame())
        # Exact closed form; rounding on coordinates of size <= 5 m.
        np.testing.assert_allclose(p[:, 0], spec.point(q), rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    "q, p_WE",
    [
        # The header comment's poses: stretched along +x at height 0.3 ...
        ((0.0, 0.0, 0.0), (0.95, 0.0, 0.3)),
        # ... yaw swings it towards +y ...
        ((np.pi / 2, 0.0, 0.0), (0.0, 0.95, 0.3)),
        # ... a positive shoulder angle points it down ...
        ((0.0, np.pi / 2, 0.0), (0.0, 0.0, 0.3 - 0.95)),
        # ... and a positive elbow angle bends the forearm down.
        ((0.0, 0.0, np.pi / 2), (0.5, 0.0, 0.3 - 0.45)),
    ],
)
def test_spatial_arm_sign_convention(q, p_WE):
    dut = make_plant(SPATIAL_ARM.url)
    context = dut.CreateDefaultContext()
    dut.SetPositions(context, q)
    frame = dut.GetFrameByName("end_effector")
    p = dut.CalcPointsPositions(context, frame, np.zeros(3), dut.world_frame())
    # cos(pi/2) ~ 6e-17 times lengths < 1 m: rounding only.
    np.testing.assert_allclose(p[:, 0], p_WE, rtol=0, atol=1e-15)
