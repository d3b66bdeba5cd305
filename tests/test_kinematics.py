"""Tests for systems/kinematics.py: PlantKinematics on three plants.

Each quantity is compared with an independent computation: the closed-form
two-link kinematics of systems/reference_path.py, a hand-written closed form
of a spatial yaw-pitch-pitch arm, central finite differences, or the affine
map of a prismatic gantry.
"""

import re

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BallRpyJoint, SpatialInertia

from models import ConfigureParser
from systems.kinematics import IKError, PlantKinematics
from systems.reference_path import TwoLinkKinematics

# A link's mass properties; kinematics does not depend on them.
_INERTIAL = """<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0"
  iyy="0.01" iyz="0" izz="0.01"/></inertial>"""

# Spatial arm. World frame: z up, the yaw axis is the world z axis. At q = 0
# both arm links point along +x; the shoulder (about +y) is 0.3 m above the
# origin, the upper arm is 0.5 m and the forearm 0.45 m to the tip frame.
YAW_PITCH_PITCH_URDF = f"""<?xml version="1.0"?>
<robot name="yaw_pitch_pitch">
  <link name="base">{_INERTIAL}</link>
  <joint name="base_weld" type="fixed">
    <parent link="world"/><child link="base"/>
  </joint>
  <link name="turret">{_INERTIAL}</link>
  <joint name="yaw" type="continuous">
    <parent link="base"/><child link="turret"/><axis xyz="0 0 1"/>
  </joint>
  <link name="upper_arm">{_INERTIAL}</link>
  <joint name="shoulder" type="revolute">
    <parent link="turret"/><child link="upper_arm"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
  <link name="forearm">{_INERTIAL}</link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
  <frame name="tip" link="forearm" xyz="0.45 0 0" rpy="0 0 0"/>
</robot>
"""

# X-Y gantry: a carriage moved along world x, then along world y, from the
# point (0.2, -0.1, 0.05); the tool frame sits (0.03, 0.04, 0) off the carriage.
GANTRY_URDF = f"""<?xml version="1.0"?>
<robot name="gantry">
  <link name="base">{_INERTIAL}</link>
  <joint name="base_weld" type="fixed">
    <parent link="world"/><child link="base"/>
  </joint>
  <link name="bridge">{_INERTIAL}</link>
  <joint name="x" type="prismatic">
    <parent link="base"/><child link="bridge"/>
    <origin xyz="0.2 -0.1 0.05"/><axis xyz="1 0 0"/>
    <limit lower="-5" upper="5" effort="10" velocity="10"/>
  </joint>
  <link name="carriage">{_INERTIAL}</link>
  <joint name="y" type="prismatic">
    <parent link="bridge"/><child link="carriage"/><axis xyz="0 1 0"/>
    <limit lower="-5" upper="5" effort="10" velocity="10"/>
  </joint>
  <frame name="tool" link="carriage" xyz="0.03 0.04 0" rpy="0 0 0"/>
</robot>
"""
GANTRY_OFFSET = np.array([0.23, -0.06])

# Central differences with step h along one coordinate: truncation
# h^2 |d^3 f / dq_k^3| / 6 <= 2e-11 (turning about one axis, every derivative
# of the tip position is as long as the tip's distance from that axis, at most
# 1.25 m here) plus rounding eps |f| / h ~ 1e-11, so 1e-9 leaves a margin of
# 40. The same holds for the derivatives of J, a derivative of f.
FD_STEP = 1e-5
FD_TOLERANCE = 1e-9
# Jdot qdot = d^2/dt^2 f(q + t qdot) at t = 0. The central difference of
# J qdot along qdot errs by h^2 / 6 times d^4/dt^4 f(q + t qdot), at most
# 1.25 m |qdot|_1^4 <= 1.25 * 3^4 for qdot in [-1, 1]^3: 1.7e-9, so 5e-9.
FD_JDOT_TOLERANCE = 5e-9


def two_link_plant() -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    ConfigureParser(parser)
    parser.AddModels(url="package://navtrack/two_link_arm.urdf")
    plant.Finalize()
    return plant


def plant_from_urdf(text: str) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(text, "urdf")
    plant.Finalize()
    return plant


def yaw_pitch_pitch_forward(q) -> np.ndarray:
    """The tip of YAW_PITCH_PITCH_URDF, derived by hand.

    R_y(t) maps (a, 0, 0) to (a cos t, 0, -a sin t), so the tip lies at the
    horizontal distance rho = 0.5 cos q1 + 0.45 cos(q1 + q2) from the yaw axis
    and the height z = 0.3 - 0.5 sin q1 - 0.45 sin(q1 + q2); the yaw turns
    (rho, 0) by q0.
    """
    rho = 0.5 * np.cos(q[1]) + 0.45 * np.cos(q[1] + q[2])
    z = 0.3 - 0.5 * np.sin(q[1]) - 0.45 * np.sin(q[1] + q[2])
    return np.array([rho * np.cos(q[0]), rho * np.sin(q[0]), z])


def central_difference(function, q, h=FD_STEP) -> np.ndarray:
    """d function / dq by central differences, stacked on the last axis."""
    columns = []
    for k in range(len(q)):
        e = np.zeros(len(q))
        e[k] = h
        columns.append((function(q + e) - function(q - e)) / (2.0 * h))
    return np.stack(columns, axis=-1)


def yaw_pitch_pitch_samples(count: int, seed: int) -> np.ndarray:
    """Configurations away from the arm's singularities.

    The arm is singular when the elbow is straight or folded (sin q2 = 0) or
    the tip is on the yaw axis (rho = 0); the samples keep |sin q2| >= 0.39
    and rho >= 0.25 m.
    """
    rng = np.random.default_rng(seed)
    samples = []
    while len(samples) < count:
        q = rng.uniform([-np.pi, -0.8, 0.4], [np.pi, 0.8, 2.2])
        if 0.5 * np.cos(q[1]) + 0.45 * np.cos(q[1] + q[2]) >= 0.25:
            samples.append(q)
    return np.array(samples)


def residual_in(message: str) -> float:
    """The residual an IKError message reports, in metres."""
    return float(re.search(r"residual ([-+0-9.e]+) m", message).group(1))


@pytest.fixture(scope="module")
def arm():
    """(dut, plant) for the paper's two-link arm."""
    plant = two_link_plant()
    return PlantKinematics(plant, "end_effector", 2), plant


@pytest.fixture(scope="module")
def spatial_arm():
    return PlantKinematics(plant_from_urdf(YAW_PITCH_PITCH_URDF), "tip", 3)


def test_two_link_matches_closed_form(arm):
    dut, plant = arm
    closed_form = TwoLinkKinematics.from_plant(
        plant, plant.GetFrameByName("end_effector")
    )
    rng = np.random.default_rng(0)
    assert dut.num_positions == 2 and dut.dimension == 2
    assert dut.angular.tolist() == [True, True]
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 2)
        qdot = rng.uniform(-3.0, 3.0, 2)
        # 1e-12: both sides are exact formulas of O(1) (at most ~20 for
        # Jdot qdot) values; rounding leaves ~1e-14.
        np.testing.assert_allclose(dut.forward(q), closed_form.forward(q), atol=1e-12)
        np.testing.assert_allclose(dut.jacobian(q), closed_form.jacobian(q), atol=1e-12)
        np.testing.assert_allclose(
            dut.jacobian_dot_times(q, qdot),
            closed_form.jacobian_dot(q, qdot) @ qdot,
            atol=1e-12,
        )
        x, jacobian = dut.forward_and_jacobian(q)
        np.testing.assert_allclose(x, closed_form.forward(q), atol=1e-12)
        np.testing.assert_allclose(jacobian, closed_form.jacobian(q), atol=1e-12)


def test_repeated_and_alternating_positions_stay_correct(arm):
    """Skipping SetPositions for an unchanged q must never return stale values."""
    dut, plant = arm
    closed_form = TwoLinkKinematics.from_plant(
        plant, plant.GetFrameByName("end_effector")
    )
    q = np.array([0.3, 0.7])
    for value in ([0.3, 0.7], [0.3, 0.7], [-1.1, 2.0], [0.3, 0.7]):
        q[:] = value  # the same array, changed in place
        np.testing.assert_allclose(dut.forward(q), closed_form.forward(q), atol=1e-12)
        np.testing.assert_allclose(dut.jacobian(q), closed_form.jacobian(q), atol=1e-12)
    qdot = np.array([1.0, -2.0])
    for value in ([1.0, -2.0], [0.5, 0.5], [1.0, -2.0]):
        qdot[:] = value
        np.testing.assert_allclose(
            dut.jacobian_dot_times(q, qdot),
            closed_form.jacobian_dot(q, qdot) @ qdot,
            atol=1e-12,
        )


def test_two_link_singular_values(arm):
    """det J = l1 l2 sin q2 and ||J||_F^2 = sum of squares of the columns."""
    dut, _ = arm
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        sigma = dut.singular_values(q)
        assert sigma[0] >= sigma[1] >= 0.0
        # The columns are l1 (-s1, c1) + l2 (-s12, c12) and l2 (-s12, c12),
        # so ||J||_F^2 = l1^2 + 2 l2^2 + 2 l1 l2 cos q2. 1e-14: rounding of
        # O(1) numbers.
        np.testing.assert_allclose(
            sigma[0] * sigma[1], 0.25 * abs(np.sin(q[1])), atol=1e-14
        )
        np.testing.assert_allclose(
            sigma @ sigma, 0.25 + 0.5 + 0.5 * np.cos(q[1]), atol=1e-14
        )


@pytest.mark.parametrize("elbow", [1, -1])
def test_two_link_inverse_matches_closed_form(arm, elbow):
    dut, plant = arm
    closed_form = TwoLinkKinematics.from_plant(
        plant, plant.GetFrameByName("end_effector"), elbow
    )
    rng = np.random.default_rng(2 + elbow)
    # Distances 0.2 to 0.9 m from the base keep |sin q2| >= 0.39, so
    # sigma_min(J) >= det J / sigma_max >= 0.25 * 0.39 / ||J||_F >= 0.098 / 1.12
    # = 0.087. The returned q then lies within residual / sigma_min
    # <= 1e-12 / 0.087 = 1.2e-11 of the root.
    for _ in range(200):
        distance = rng.uniform(0.2, 0.9)
        bearing = rng.uniform(-np.pi, np.pi)
        x = distance * np.array([np.cos(bearing), np.sin(bearing)])
        expected = closed_form.inverse(x)
        guess = expected + rng.uniform(-0.1, 0.1, 2)
        np.testing.assert_allclose(dut.inverse(x, guess), expected, atol=1e-10)


def test_spatial_forward_matches_hand_closed_form(spatial_arm):
    dut = spatial_arm
    assert dut.num_positions == 3 and dut.dimension == 3
    assert dut.angular.tolist() == [True, True, True]
    rng = np.random.default_rng(4)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 3)
        # 1e-12: exact formulas of O(1) values on both sides.
        np.testing.assert_allclose(
            dut.forward(q), yaw_pitch_pitch_forward(q), atol=1e-12
        )


def test_spatial_derivatives_match_finite_differences(spatial_arm):
    dut = spatial_arm
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 3)
        qdot = rng.uniform(-1.0, 1.0, 3)
        np.testing.assert_allclose(
            dut.jacobian(q),
            central_difference(yaw_pitch_pitch_forward, q),
            atol=FD_TOLERANCE,
        )
        # Jdot qdot = d/dt [J(q + t qdot)] qdot at t = 0.
        h = FD_STEP
        expected = (
            (dut.jacobian(q + h * qdot) - dut.jacobian(q - h * qdot)) / (2.0 * h)
        ) @ qdot
        np.testing.assert_allclose(
            dut.jacobian_dot_times(q, qdot), expected, atol=FD_JDOT_TOLERANCE
        )


def test_spatial_inverse_round_trip(spatial_arm):
    dut = spatial_arm
    rng = np.random.default_rng(6)
    for q in yaw_pitch_pitch_samples(100, seed=7):
        x = yaw_pitch_pitch_forward(q)
        solution = dut.inverse(x, q + rng.uniform(-0.1, 0.1, 3))
        # The stopping test is 1e-12 max(1, ||x||); the hand closed form and
        # Drake differ by rounding (~1e-15).
        assert (
            np.linalg.norm(yaw_pitch_pitch_forward(solution) - x)
            <= 1e-12 * max(1.0, np.linalg.norm(x)) + 1e-14
        )
        # The yaw column of J, rho (-sin q0, cos q0, 0), is orthogonal to the
        # pitch columns, so the singular values are rho >= 0.25 and those of
        # the planar 0.5/0.45 m arm: det = 0.225 |sin q2| >= 0.088 over
        # sigma_max <= ||J||_F <= 1.05 gives sigma_min >= 0.083. So q lies
        # within 1.25e-12 / 0.083 = 1.5e-11 of the root.
        np.testing.assert_allclose(solution, q, atol=1e-10)
        # f(inverse(x)) = x from a farther guess, which may find another
        # branch: the stopping threshold, at most 1.25e-12, plus rounding.
        other = dut.inverse(x, q + rng.uniform(-0.3, 0.3, 3))
        assert np.linalg.norm(yaw_pitch_pitch_forward(other) - x) <= 1.3e-12


def test_prismatic_gantry_is_affine_and_solved_in_one_step():
    dut = PlantKinematics(plant_from_urdf(GANTRY_URDF), "tool", 2)
    assert dut.angular.tolist() == [False, False]
    rng = np.random.default_rng(8)
    for _ in range(20):
        q = rng.uniform(-1.0, 1.0, 2)
        qdot = rng.uniform(-1.0, 1.0, 2)
        # f(q) = q + offset, J = I, Jdot = 0: exact up to rounding of O(1)
        # sums (1e-15).
        np.testing.assert_allclose(dut.forward(q), q + GANTRY_OFFSET, atol=1e-15)
        np.testing.assert_allclose(dut.jacobian(q), np.eye(2), atol=1e-15)
        np.testing.assert_allclose(dut.jacobian_dot_times(q, qdot), 0.0, atol=1e-15)
        np.testing.assert_allclose(dut.singular_values(q), [1.0, 1.0], atol=1e-15)
        x = rng.uniform(-1.0, 1.0, 2)
        # One Newton step on an affine f lands on the root (max_iterations=1
        # raises otherwise); what remains is the rounding of x - offset.
        solution = dut.inverse(x, q, max_iterations=1)
        np.testing.assert_allclose(solution, x - GANTRY_OFFSET, atol=1e-15)


def test_autodiff_positions(spatial_arm):
    dut = spatial_arm
    rng = np.random.default_rng(9)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 3)
        q_ad = InitializeAutoDiff(q).ravel()
        x_ad = dut.forward(q_ad)
        # Values: the same computation in another scalar type; rounding of O(1)
        # values (1e-15).
        np.testing.assert_allclose(
            ExtractValue(x_ad).ravel(), dut.forward(q), atol=1e-15
        )
        # d forward / dq by forward-mode differentiation of Drake's kinematics
        # against the float Jacobian: two exact computations, 1e-12.
        np.testing.assert_allclose(ExtractGradient(x_ad), dut.jacobian(q), atol=1e-12)
        jacobian_ad = dut.jacobian(q_ad)
        assert jacobian_ad.shape == (3, 3)
        dj_dq = np.array(
            [[entry.derivatives() for entry in row] for row in jacobian_ad]
        )
        np.testing.assert_allclose(
            dj_dq, central_difference(dut.jacobian, q), atol=FD_TOLERANCE
        )
        x_ad, jacobian_ad = dut.forward_and_jacobian(q_ad)
        np.testing.assert_allclose(
            ExtractValue(jacobian_ad), dut.jacobian(q), atol=1e-15
        )
        qdot = rng.uniform(-1.0, 1.0, 3)
        np.testing.assert_allclose(
            ExtractValue(dut.jacobian_dot_times(q_ad, qdot)).ravel(),
            dut.jacobian_dot_times(q, qdot),
            atol=1e-15,
        )


def test_unreachable_point_raises_ik_error(arm):
    dut, _ = arm
    with pytest.raises(IKError, match=r"x = \[2\.0, 0\.0\]") as info:
        dut.inverse([2.0, 0.0], [0.1, 0.5])
    # The reachable set is the disk of radius l1 + l2 = 1 m, so no q gets
    # closer than 1 m to (2, 0); the message prints three digits.
    assert residual_in(str(info.value)) == pytest.approx(1.0, abs=5e-3)
    assert issubclass(IKError, ValueError)


def test_singular_start_raises_ik_error(arm):
    dut, _ = arm
    # At q = 0 the arm is stretched along +X: f = (1, 0), J has rank 1.
    with pytest.raises(IKError, match=r"singular Jacobian") as info:
        dut.inverse([0.5, 0.3], [0.0, 0.0])
    assert "x = [0.5, 0.3]" in str(info.value)
    # ||(1, 0) - (0.5, 0.3)|| = sqrt(0.34) = 0.583 (three digits printed).
    assert residual_in(str(info.value)) == pytest.approx(np.sqrt(0.34), abs=5e-4)


def test_too_few_iterations_raise_ik_error(arm):
    dut, _ = arm
    with pytest.raises(IKError, match=r"did not converge in 1 iterations"):
        dut.inverse([0.3, 0.6], [0.2, 2.0], max_iterations=1)


def test_bad_arguments_raise_value_error(arm):
    dut, _ = arm
    with pytest.raises(ValueError, match=r"q must have shape \(2,\)"):
        dut.forward([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match=r"x must have shape \(2,\)"):
        dut.inverse([0.1, 0.2, 0.3], [0.0, 1.0])
    with pytest.raises(ValueError, match=r"guess must be finite"):
        dut.inverse([0.5, 0.3], [np.nan, 1.0])
    with pytest.raises(ValueError, match=r"tolerance must be positive"):
        dut.inverse([0.5, 0.3], [0.0, 1.0], tolerance=0.0)
    with pytest.raises(ValueError, match=r"max_iterations must be a positive"):
        dut.inverse([0.5, 0.3], [0.0, 1.0], max_iterations=0)


def test_constructor_rejects_unsuitable_plants():
    plant = two_link_plant()
    with pytest.raises(ValueError, match=r"dimension must be 2 or 3, got 4"):
        PlantKinematics(plant, "end_effector", 4)
    with pytest.raises(ValueError, match=r"no frame named 'hand'"):
        PlantKinematics(plant, "hand", 2)
    with pytest.raises(ValueError, match=r"2 positions but the task point has 3"):
        PlantKinematics(plant, "end_effector", 3)

    unfinalized = MultibodyPlant(0.0)
    Parser(unfinalized).AddModelsFromString(GANTRY_URDF, "urdf")
    with pytest.raises(ValueError, match=r"finalized"):
        PlantKinematics(unfinalized, "tool", 2)

    free = MultibodyPlant(0.0)
    free.AddRigidBody("box", SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    free.Finalize()
    with pytest.raises(ValueError, match=r"7 positions but 6 velocities"):
        PlantKinematics(free, "box", 3)

    ball = MultibodyPlant(0.0)
    body = ball.AddRigidBody(
        "ball", SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1)
    )
    ball.AddJoint(BallRpyJoint("socket", ball.world_frame(), body.body_frame(), 0.0))
    ball.Finalize()
    with pytest.raises(ValueError, match=r"'socket' is a ball_rpy joint"):
        PlantKinematics(ball, "ball", 3)

    twice = MultibodyPlant(0.0)
    parser = Parser(twice)
    parser.SetAutoRenaming(True)
    parser.AddModelsFromString(GANTRY_URDF, "urdf")
    parser.AddModelsFromString(GANTRY_URDF, "urdf")
    twice.Finalize()
    with pytest.raises(ValueError, match=r"'tool' is not unique"):
        PlantKinematics(twice, "tool", 2)


# A tree: a side branch (two joints) off the first link, declared before the
# branch that carries the tool, with a prismatic joint between revolute ones
# and tilted axes; the side branch's coordinates lie between the tool's.
TREE_URDF = f"""<?xml version="1.0"?>
<robot name="tree">
  <link name="base">{_INERTIAL}</link>
  <joint name="base_weld" type="fixed">
    <parent link="world"/><child link="base"/>
  </joint>
  <link name="trunk">{_INERTIAL}</link>
  <joint name="turn" type="continuous">
    <parent link="base"/><child link="trunk"/><axis xyz="0 0 1"/>
  </joint>
  <link name="side">{_INERTIAL}</link>
  <joint name="side_joint" type="continuous">
    <parent link="trunk"/><child link="side"/>
    <origin xyz="0.1 0.2 0.3"/><axis xyz="1 0 0"/>
  </joint>
  <link name="side_tip">{_INERTIAL}</link>
  <joint name="side_slide" type="prismatic">
    <parent link="side"/><child link="side_tip"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/>
  </joint>
  <link name="slider">{_INERTIAL}</link>
  <joint name="slide" type="prismatic">
    <parent link="trunk"/><child link="slider"/>
    <origin xyz="0 0 0.4" rpy="0.3 -0.2 0.1"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/>
  </joint>
  <link name="arm">{_INERTIAL}</link>
  <joint name="shoulder" type="continuous">
    <parent link="slider"/><child link="arm"/>
    <origin xyz="0.2 -0.1 0.05" rpy="0.5 0 0"/><axis xyz="0 1 1"/>
  </joint>
  <link name="hand">{_INERTIAL}</link>
  <joint name="wrist" type="continuous">
    <parent link="arm"/><child link="hand"/>
    <origin xyz="0.35 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <frame name="tool" link="hand" xyz="0.1 0.05 -0.02" rpy="0 0 0"/>
</robot>
"""


def test_hessians_of_a_tree_match_finite_differences():
    # A side branch moves neither the tool nor its Jacobian: those entries
    # are constants without derivatives in AutoDiffXd, and must read as 0.
    # Reference: central differences of J and of Jdot qdot with h = 1e-6:
    # truncation h^2/6 times a third derivative of O(1) (links under 1 m),
    # about 2e-13, and rounding eps |J| / h, about 2e-10; tolerance 1e-8.
    plant = plant_from_urdf(TREE_URDF)
    dut = PlantKinematics(plant, "tool", 3)
    n, h = dut.num_positions, 1e-6
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, qdot = rng.uniform(-2.0, 2.0, n), rng.normal(0.0, 1.0, n)
        H = dut.hessians(q)
        T = dut.third_derivative_times(q, qdot)
        for m in range(n):
            step = np.zeros(n)
            step[m] = h
            dJ = (dut.jacobian(q + step) - dut.jacobian(q - step)) / (2 * h)
            np.testing.assert_allclose(H[:, :, m], dJ, rtol=0, atol=1e-8)
            dA = (
                dut.jacobian_dot_times(q + step, qdot)
                - dut.jacobian_dot_times(q - step, qdot)
            ) / (2 * h)
            np.testing.assert_allclose(T[:, m], dA, rtol=0, atol=1e-8)
    side = [
        plant.GetJointByName(name).position_start()
        for name in ("side_joint", "side_slide")
    ]
    assert np.all(H[:, side, :] == 0.0) and np.all(H[:, :, side] == 0.0)
    tool = [
        plant.GetJointByName(name).position_start()
        for name in ("turn", "slide", "shoulder", "wrist")
    ]
    assert min(tool) < min(side) and max(side) < max(tool)
    assert np.abs(H).max() > 0.1  # the tool's own entries are not all zero


def test_gradients_of_constants_are_zeros():
    # ExtractGradient gives no columns at all when no entry has derivatives
    # (every entry a constant); the Hessians must still have n columns.
    from pydrake.autodiffutils import AutoDiffXd

    from systems.kinematics import _gradients

    constants = np.array([[AutoDiffXd(1.0), AutoDiffXd(2.0)]] * 3, dtype=object)
    got = _gradients(constants, 4)
    assert got.shape == (6, 4) and np.all(got == 0.0)
    mixed = np.array([AutoDiffXd(1.0, [1.0, 2.0]), AutoDiffXd(3.0)], dtype=object)
    np.testing.assert_array_equal(_gradients(mixed, 2), [[1.0, 2.0], [0.0, 0.0]])
    assert _gradients(mixed, 2).flags.c_contiguous
