"""SceneDistance against distances known in closed form, in 2-D and 3-D."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw

from diagrams.scene_distance import (
    ELLIPSE_HULL_SIDES,
    SceneDistance,
    min_signed_distance_links,
)

LINK_LENGTH = 0.4  # [m], the ball's centre along the link's +x
BALL_RADIUS = 0.05  # [m]

INERTIAL = """<inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"""

BALL = f"""<collision><origin xyz="{LINK_LENGTH} 0 0"/>
    <geometry><sphere radius="{BALL_RADIUS}"/></geometry></collision>"""

# One revolute joint about +z at the world origin: the ball's centre is
# p(q) = 0.4 (cos q, sin q, 0).
ONE_LINK = f"""<?xml version="1.0"?>
<robot name="one_link">
  <link name="base">{INERTIAL}</link>
  <link name="link">{INERTIAL}{{link_collision}}</link>
  <joint name="weld" type="fixed"><parent link="world"/><child link="base"/></joint>
  <joint name="j" type="revolute"><parent link="base"/><child link="link"/>
    <axis xyz="0 0 1"/></joint>
</robot>
"""

# SceneGraph computes the distance of a sphere to a sphere or a cylinder in
# closed form (Drake's Table 4: 6e-15 and 5e-15 m), so only rounding separates
# it from the formula: 1e-9 m leaves six orders of magnitude to spare.
CLOSED_FORM_TOLERANCE = 1e-9

# Sphere against Ellipsoid is iterative (GJK/EPA); Drake documents a worst
# observed error of 4e-5 m (Table 4 of ComputeSignedDistancePairwiseClosestPoints,
# the same in 1.51.1 and 1.58). Measured here: 9e-7 m on the poses below, and
# 2e-5 m at worst over a sweep of rotations, axes and gaps of -1 to 5 cm, always
# an overestimate.
ELLIPSOID_TOLERANCE = 4e-5

# Sphere against Convex is GJK too: Drake documents 3e-6 m; measured 1e-5 m
# against the 128-gon elliptic prism (256 vertices), both versions.
CONVEX_TOLERANCE = 2e-5


def write_model(tmp_path, link_collision: str = BALL) -> str:
    path = tmp_path / "one_link.urdf"
    path.write_text(ONE_LINK.format(link_collision=link_collision))
    return str(path)


def ball_centres(q: np.ndarray) -> np.ndarray:
    """p(q) for each angle, (N, 3): the model's kinematics, written out."""
    return LINK_LENGTH * np.stack([np.cos(q), np.sin(q), np.zeros_like(q)], axis=1)


ANGLES = np.linspace(-np.pi, np.pi, 10_001)
"""1e4 samples: the size of a logged run the check is meant for."""


@pytest.mark.parametrize(
    "center, rho, penetrates",
    [
        ([0.7, 0.2, 0.15], 0.1, False),
        ([0.0, 0.45, 0.02], 0.08, True),  # the ball passes through it
    ],
)
def test_sphere_obstacle_matches_closed_form(tmp_path, center, rho, penetrates):
    dut = SceneDistance(write_model(tmp_path), [{"center": center, "radius": rho}], 3)
    result = dut.min_signed_distance(ANGLES[:, None])

    distances = (
        np.linalg.norm(ball_centres(ANGLES) - center, axis=1) - BALL_RADIUS - rho
    )
    np.testing.assert_allclose(
        result["distance"], distances.min(), rtol=0, atol=CLOSED_FORM_TOLERANCE
    )
    assert result["time_index"] == int(np.argmin(distances))
    assert result["body"] == "link"
    assert result["obstacle"] == 0
    assert result["unsupported"] == []
    assert (result["distance"] < 0) == penetrates


def test_least_over_obstacles_names_the_obstacle(tmp_path):
    obstacles = [
        {"center": [0.0, 0.0, 1.0], "radius": 0.1},
        {"center": [-0.6, -0.1, 0.0], "radius": 0.1},
    ]
    dut = SceneDistance(write_model(tmp_path), obstacles, 3)
    result = dut.min_signed_distance(ANGLES[:, None])

    expected = min(
        np.linalg.norm(ball_centres(ANGLES) - o["center"], axis=1).min()
        - BALL_RADIUS
        - o["radius"]
        for o in obstacles
    )
    np.testing.assert_allclose(
        result["distance"], expected, rtol=0, atol=CLOSED_FORM_TOLERANCE
    )
    assert result["obstacle"] == 1


def test_circle_obstacle_is_a_vertical_cylinder(tmp_path):
    center, rho = np.array([0.3, -0.55]), 0.12
    dut = SceneDistance(write_model(tmp_path), [{"center": center, "radius": rho}], 2)
    result = dut.min_signed_distance(ANGLES[:, None])

    planar = np.linalg.norm(ball_centres(ANGLES)[:, :2] - center, axis=1)
    distances = planar - BALL_RADIUS - rho
    np.testing.assert_allclose(
        result["distance"], distances.min(), rtol=0, atol=CLOSED_FORM_TOLERANCE
    )
    assert result["time_index"] == int(np.argmin(distances))


def test_links_are_not_measured_against_each_other(tmp_path):
    # Three balls at 0.4 m: the base's, fixed at (0.4, 0, 0), and one on each
    # of two links turning about the same axis. With q = (a, -a) link2's ball
    # coincides with the base's, and the base and link2 are not adjacent (the
    # plant filters only adjacent bodies): unfiltered, that pair gives -0.1 m.
    urdf = f"""<?xml version="1.0"?>
<robot name="two_link">
  <link name="base">{INERTIAL}{BALL}</link>
  <link name="link">{INERTIAL}{BALL}</link>
  <link name="link2">{INERTIAL}{BALL}</link>
  <joint name="weld" type="fixed"><parent link="world"/><child link="base"/></joint>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="j2" type="revolute"><parent link="link"/><child link="link2"/>
    <axis xyz="0 0 1"/></joint>
</robot>
"""
    path = tmp_path / "two_link.urdf"
    path.write_text(urdf)
    center, rho = np.array([0.0, 0.0, 2.0]), 0.1
    dut = SceneDistance(str(path), [{"center": center, "radius": rho}], 3)
    q = np.stack([ANGLES[::100], -ANGLES[::100]], axis=1)
    result = dut.min_signed_distance(q)

    # Every ball is 0.4 m from the z axis, in the plane z = 0, whatever q.
    expected = np.hypot(LINK_LENGTH, 2.0) - BALL_RADIUS - rho
    np.testing.assert_allclose(
        result["distance"], expected, rtol=0, atol=CLOSED_FORM_TOLERANCE
    )


@pytest.mark.parametrize("rpy", [[0.0, 0.0, 0.0], [0.4, -0.3, 1.1]])
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("gap", [0.01, -0.002])
def test_ellipsoid_obstacle_on_a_principal_axis(tmp_path, rpy, axis, gap):
    # The ball's centre sits on a principal axis of the ellipsoid, outside it:
    # the nearest point of the ellipsoid to it is then that axis's end (its
    # centre of curvature lies inside), so the signed distance is the gap,
    # also when the ball penetrates less than its radius.
    q0 = 0.3
    semi_axes = np.array([0.1, 0.2, 0.3])
    R_WO = RollPitchYaw(rpy).ToRotationMatrix().matrix()
    p = ball_centres(np.array([q0]))[0]
    center = p - R_WO[:, axis] * (semi_axes[axis] + BALL_RADIUS + gap)
    obstacle = {
        "center": center,
        "semi_axes": semi_axes,
        "exponent": 2,
        "rotation": rpy,
    }
    dut = SceneDistance(write_model(tmp_path), [obstacle], 3)
    result = dut.min_signed_distance([[q0]])

    np.testing.assert_allclose(
        result["distance"], gap, rtol=0, atol=ELLIPSOID_TOLERANCE
    )


def test_ellipse_obstacle_is_a_conservative_hull(tmp_path):
    # On a principal axis the hull touches the ellipse (a tangent point of the
    # circumscribed polygon), so the gap is measured as it is; elsewhere the
    # hull may stand out by up to hull_error_bound, never inside the ellipse.
    theta, semi_axes = 0.5, np.array([0.2, 0.1])
    q0, gap = 0.3, 0.02
    p = ball_centres(np.array([q0]))[0][:2]
    along_minor = np.array([-np.sin(theta), np.cos(theta)])
    center = p - along_minor * (semi_axes[1] + BALL_RADIUS + gap)
    obstacle = {
        "center": center,
        "semi_axes": semi_axes,
        "exponent": None,
        "rotation": [theta],
    }
    dut = SceneDistance(write_model(tmp_path), [obstacle], 2)
    np.testing.assert_allclose(
        dut.min_signed_distance([[q0]])["distance"], gap, atol=CONVEX_TOLERANCE
    )

    bound = dut.hull_error_bound[0]
    assert bound == pytest.approx(0.2 * (1 / np.cos(np.pi / ELLIPSE_HULL_SIDES) - 1))
    # The true signed distance off the axes, clear and penetrating, from a
    # dense sampling of the ellipse (1e5 points: the sampling overestimates the
    # distance to its boundary by < 1e-9 m).
    R_WO = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    t = np.linspace(0, 2 * np.pi, 100_000, endpoint=False)
    p_OB = semi_axes[:, None] * np.stack([np.cos(t), np.sin(t)])
    boundary = center + (R_WO @ p_OB).T
    for q in (0.0, 0.6, 1.2, 2.0):
        p = ball_centres(np.array([q]))[0][:2]
        inside = np.linalg.norm((R_WO.T @ (p - center)) / semi_axes) < 1
        to_boundary = np.linalg.norm(boundary - p, axis=1).min()
        true = (-to_boundary if inside else to_boundary) - BALL_RADIUS
        measured = dut.min_signed_distance([[q]])["distance"]
        assert true - bound - CONVEX_TOLERANCE <= measured <= true + CONVEX_TOLERANCE


@pytest.mark.parametrize(
    "dimension, superellipsoid",
    [
        (3, {"center": [0.4, 0.0, 0.0], "semi_axes": [0.1, 0.1, 0.1], "exponent": 4}),
        (2, {"center": [0.4, 0.0], "semi_axes": [0.1, 0.1], "exponent": 4}),
    ],
)
def test_unsupported_obstacles_are_listed(tmp_path, dimension, superellipsoid):
    # The superellipsoid swallows the ball at q = 0; being unsupported, it must
    # be listed, and the answer is the other obstacle's alone.
    sphere = {"center": [0.0, 0.9, 0.0][:dimension], "radius": 0.1}
    dut = SceneDistance(write_model(tmp_path), [superellipsoid, sphere], dimension)
    assert dut.unsupported == [0]
    result = dut.min_signed_distance(ANGLES[::10, None])
    assert result["unsupported"] == [0]
    assert result["obstacle"] == 1
    np.testing.assert_allclose(
        result["distance"],
        0.9 - LINK_LENGTH - BALL_RADIUS - 0.1,  # at q = pi / 2, a sample
        atol=CLOSED_FORM_TOLERANCE,
    )

    only = min_signed_distance_links(
        write_model(tmp_path), [superellipsoid], dimension, ANGLES[:, None]
    )
    assert only is None


def test_unsupported_shape_pairs_are_listed(tmp_path):
    # A HalfSpace (SDFormat <plane>) has a signed distance to a Sphere only:
    # against the ellipsoid Drake throws, on 1.51 and 1.58 alike.
    sdf = """<?xml version="1.0"?>
<sdf version="1.7"><model name="m">
  <link name="floor"><pose>0 0 -1 0 0 0</pose>
    <collision name="plane"><geometry><plane><normal>0 0 1</normal></plane>
    </geometry></collision></link>
  <joint name="weld" type="fixed"><parent>world</parent><child>floor</child></joint>
</model></sdf>
"""
    path = tmp_path / "floor.sdf"
    path.write_text(sdf)
    obstacles = [
        {"center": [0.0, 0.0, 0.0], "semi_axes": [0.1, 0.2, 0.3]},
        {"center": [0.0, 0.0, 0.0], "radius": 0.25},
    ]
    dut = SceneDistance(str(path), obstacles, 3)
    assert [(body, i) for body, i, _ in dut.unsupported_pairs] == [("floor", 0)]
    assert "HalfSpace" in dut.unsupported_pairs[0][2]
    assert "Ellipsoid" in dut.unsupported_pairs[0][2]
    result = dut.min_signed_distance(np.zeros((1, 0)))
    assert (result["body"], result["obstacle"]) == ("floor", 1)
    np.testing.assert_allclose(result["distance"], 0.75, atol=CLOSED_FORM_TOLERANCE)


def test_model_without_collision_geometry_gives_none(tmp_path):
    urdf = write_model(tmp_path, link_collision="")
    obstacles = [{"center": [0.4, 0.0, 0.0], "radius": 0.1}]
    assert min_signed_distance_links(urdf, obstacles, 3, ANGLES[:, None]) is None
    with pytest.raises(ValueError, match="no collision geometry"):
        SceneDistance(urdf, obstacles, 3).min_signed_distance(ANGLES[:, None])


@pytest.mark.parametrize(
    "obstacle, dimension, message",
    [
        ({"center": [0.0, 0.0], "radius": 0.1}, 3, "coordinates"),
        ({"center": [0.0, 0.0, 0.0]}, 3, "exactly one"),
        ({"center": [0.0, 0.0], "radius": -0.1}, 2, "> 0"),
        ({"center": [0.0, 0.0], "semi_axes": [0.1, 0.2, 0.3]}, 2, "semi_axes"),
        (
            {"center": [0.0, 0.0], "semi_axes": [0.1, 0.2], "rotation": [0, 0, 1]},
            2,
            "rotation",
        ),
    ],
)
def test_malformed_obstacles_are_refused(tmp_path, obstacle, dimension, message):
    with pytest.raises(ValueError, match=message):
        SceneDistance(write_model(tmp_path), [obstacle], dimension)


def test_samples_of_the_wrong_shape_are_refused(tmp_path):
    dut = SceneDistance(
        write_model(tmp_path), [{"center": [1, 0, 0], "radius": 0.1}], 3
    )
    with pytest.raises(ValueError, match=r"\(N, 1\)"):
        dut.min_signed_distance(np.zeros((5, 2)))
