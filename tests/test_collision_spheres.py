"""Tests for diagrams/collision_spheres.py: the spheres cover, the
overestimate is the brute-force one, and the script prints pasteable YAML."""

import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load, yaml_load_typed
from pydrake.geometry import Box, Cylinder, Sphere
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from diagrams.collision_spheres import (
    CoverError,
    cover_model,
    cover_shape,
    overestimate,
)
from models import MODELS_DIR, load_arm
from tests.conftest import run_module

SPATIAL_ARM = "package://navtrack/spatial_arm.urdf"

COVER_TOLERANCE = 1e-12
"""[m] How far outside every sphere a point of the geometry may be. Centres
and samples both pass through a pose product and a square root in double
precision, a few ulps of a 1 m model (~1e-15 m); a corner of a box or the rim
of a cylinder lies exactly on its ball's surface, so a tolerance of 0 would
fail on rounding alone. 1e-12 m is 1000 times that and far below any
clearance the controller resolves."""

LATITUDES = 120
"""The brute-force grid on each sphere: LATITUDES + 1 latitudes and
2 LATITUDES longitudes, steps d = pi / LATITUDES both ways. Any point of a
sphere of radius rho is within a geodesic d/2 (along its meridian) plus d/2
(along its parallel) of a grid point, so within rho d; the distance to a
convex set is 1-Lipschitz, so the grid's maximum is short of the exact one by
at most rho pi / LATITUDES (1.3 mm for rho = 5 cm)."""

# One of each supported shape at a pose with no zero angle, on two links so
# that the frames differ; the mesh is skipped.
SYNTHETIC_URDF = """<?xml version="1.0"?>
<robot name="synthetic">
  <link name="link_a">
    <inertial><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <collision name="box">
      <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.5 1.1"/>
      <geometry><box size="0.3 0.1 0.2"/></geometry>
    </collision>
    <collision name="cylinder">
      <origin xyz="-0.15 0.05 0.2" rpy="1.2 0.4 -0.7"/>
      <geometry><cylinder radius="0.05" length="0.4"/></geometry>
    </collision>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="link_a"/>
    <child link="link_b"/>
    <origin xyz="0.4 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="1" velocity="1"/>
  </joint>
  <link name="link_b">
    <inertial><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <collision name="capsule">
      <origin xyz="0.2 0.1 -0.05" rpy="-0.9 0.6 0.25"/>
      <geometry><capsule radius="0.04" length="0.25"/></geometry>
    </collision>
    <collision name="sphere">
      <origin xyz="0.35 -0.02 0.07" rpy="0.5 0.5 0.5"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    MESH
  </link>
</robot>
"""

MESH = """<collision name="mesh">
      <geometry><mesh filename="tetrahedron.obj"/></geometry>
    </collision>"""

TETRAHEDRON_OBJ = (
    "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
)

# Options that exercise each rule: the default spacing, a fine spacing (a
# grid of 8 x 3 x 5 in the box), and a fixed radius larger than every
# cross-section (0.05, 0.04 and 0.07).
OPTIONS = [{}, {"spacing": 0.04}, {"radius": 0.09}]


@pytest.fixture
def synthetic_urdf(tmp_path) -> str:
    (tmp_path / "tetrahedron.obj").write_text(TETRAHEDRON_OBJ)
    path = tmp_path / "synthetic.urdf"
    path.write_text(SYNTHETIC_URDF.replace("MESH", MESH))
    return str(path)


# --- Independent geometry: samples of each solid and exact distances to it.


def _unit_vectors(rng, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _disk(rng, n: int, radius: float) -> np.ndarray:
    """n points uniform in a disk, and as many on its rim, as (x, y)."""
    angle = rng.uniform(0.0, 2.0 * np.pi, 2 * n)
    r = np.concatenate([radius * np.sqrt(rng.uniform(size=n)), np.full(n, radius)])
    return np.column_stack([r * np.cos(angle), r * np.sin(angle)])


def solid_samples(shape, rng, n: int = 4000) -> np.ndarray:
    """Points of the solid in its frame G: uniform in the volume, on the
    surface, and on the edges and corners where a cover is tightest."""
    if isinstance(shape, Box):
        h = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        volume = rng.uniform(-h, h, (n, 3))
        faces = rng.uniform(-h, h, (n, 3))
        axis = rng.integers(0, 3, n)
        faces[np.arange(n), axis] = h[axis] * rng.choice([-1.0, 1.0], n)
        edges = h * rng.choice([-1.0, 1.0], (n, 3))
        free = rng.integers(0, 3, n)
        edges[np.arange(n), free] = rng.uniform(-h[free], h[free])
        corners = h * np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T
        return np.vstack([volume, faces, edges, corners])
    if isinstance(shape, Sphere):
        r = shape.radius()
        u = _unit_vectors(rng, 2 * n)
        scale = np.concatenate([r * np.cbrt(rng.uniform(size=n)), np.full(n, r)])
        return u * scale[:, None]
    a, half = shape.radius(), 0.5 * shape.length()
    if isinstance(shape, Cylinder):
        # Inside and on the side (the disk's interior and rim at any z), on
        # the caps and the rims (the same at z = +-L).
        side = np.column_stack([_disk(rng, n, a), rng.uniform(-half, half, 2 * n)])
        caps = np.column_stack(
            [_disk(rng, n, a), half * rng.choice([-1.0, 1.0], 2 * n)]
        )
        return np.vstack([side, caps, [[0, 0, half], [0, 0, -half]]])
    # A capsule: uniform by rejection from its bounding box, then the
    # cylindrical surface, the two hemispheres and the seams between them.
    box = rng.uniform([-a, -a, -half - a], [a, a, half + a], (4 * n, 3))
    along = np.clip(box[:, 2], -half, half)
    inside = np.hypot(np.hypot(box[:, 0], box[:, 1]), box[:, 2] - along) <= a
    angle = rng.uniform(0.0, 2.0 * np.pi, n)
    ring = np.column_stack([a * np.cos(angle), a * np.sin(angle)])
    side = np.column_stack([ring, rng.uniform(-half, half, n)])
    seams = np.column_stack([ring, half * rng.choice([-1.0, 1.0], n)])
    u = _unit_vectors(rng, n)
    caps = a * u
    caps[:, 2] = np.abs(caps[:, 2]) * np.sign(rng.uniform(-1, 1, n))
    caps[:, 2] += half * np.sign(caps[:, 2])
    return np.vstack([box[inside], side, seams, caps])


def distance_to(shape, p: np.ndarray) -> np.ndarray:
    """The exact (unsigned) distance from points p in G to the solid."""
    if isinstance(shape, Box):
        h = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        return np.linalg.norm(np.maximum(np.abs(p) - h, 0.0), axis=1)
    if isinstance(shape, Sphere):
        return np.maximum(np.linalg.norm(p, axis=1) - shape.radius(), 0.0)
    a, half = shape.radius(), 0.5 * shape.length()
    r = np.hypot(p[:, 0], p[:, 1])
    if isinstance(shape, Cylinder):
        return np.hypot(np.maximum(r - a, 0.0), np.maximum(np.abs(p[:, 2]) - half, 0.0))
    to_segment = np.hypot(r, p[:, 2] - np.clip(p[:, 2], -half, half))
    return np.maximum(to_segment - a, 0.0)


def _centres_and_radii(spheres) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.array([s.offset for s in spheres]),
        np.array([s.radius for s in spheres]),
    )


def assert_covers(geometry, spheres, rng) -> None:
    """Every sample of the geometry lies in one of `spheres` (body frame)."""
    p_BQ = (geometry.X_BG @ solid_samples(geometry.shape, rng).T).T
    centres, radii = _centres_and_radii(spheres)
    gaps = np.linalg.norm(p_BQ[:, None, :] - centres[None], axis=2) - radii
    worst = float(np.max(np.min(gaps, axis=1)))
    assert worst <= COVER_TOLERANCE, (geometry.name, worst)


def brute_force_overestimate(geometry) -> tuple[float, float]:
    """The largest distance from the union's surface to the geometry on the
    LATITUDES grid, and the grid's resolution bound on its error."""
    step = np.pi / LATITUDES
    theta, phi = np.meshgrid(
        np.arange(LATITUDES + 1) * step, np.arange(2 * LATITUDES) * step
    )
    u = np.column_stack(
        [
            (np.sin(theta) * np.cos(phi)).ravel(),
            (np.sin(theta) * np.sin(phi)).ravel(),
            np.cos(theta).ravel(),
        ]
    )
    X_GB = geometry.X_BG.inverse()
    centres, radii = _centres_and_radii(geometry.spheres)
    best = 0.0
    for centre, radius in zip(centres, radii, strict=True):
        surface = centre + radius * u
        # The union's surface: points of this sphere inside no other ball
        # (only the balls that reach this one can hold any of them).
        near = np.linalg.norm(centres - centre, axis=1) < radii + radius
        depth = radii[near] - np.linalg.norm(
            surface[:, None, :] - centres[near][None], axis=2
        )
        outside = np.sum(depth > 1e-12, axis=1) == 0  # its own depth is 0
        if not np.any(outside):
            continue  # a ball deep in the grid adds nothing to the surface
        p_GQ = (X_GB @ surface[outside].T).T
        best = max(best, float(np.max(distance_to(geometry.shape, p_GQ))))
    return best, float(np.max(radii)) * step


# --- The cover.


def shipped_models() -> list[Path]:
    return sorted(MODELS_DIR.glob("*.urdf"))


@pytest.mark.parametrize("path", shipped_models(), ids=lambda p: p.name)
def test_shipped_models_are_covered(path):
    rng = np.random.default_rng(1)
    if "<collision" not in path.read_text():
        with pytest.raises(CoverError, match="no collision geometry"):
            cover_model(str(path))
        return
    dut = cover_model(str(path))
    assert dut.geometries and not dut.skipped
    for geometry in dut.geometries:
        assert_covers(geometry, geometry.spheres, rng)


def test_spatial_arm_has_collision_geometry_matching_its_visuals():
    # Every visual of spatial_arm.urdf has a collision twin, so all seven are
    # covered; a change to the model that drops one shows here.
    dut = cover_model(SPATIAL_ARM)
    assert [(g.frame, g.description) for g in dut.geometries] == [
        ("base", "cylinder r 0.12 length 0.05"),
        ("turret", "cylinder r 0.06 length 0.3"),
        ("turret", "cylinder r 0.045 length 0.1"),
        ("upper_arm", "box 0.5 x 0.06 x 0.06"),
        ("upper_arm", "cylinder r 0.04 length 0.09"),
        ("forearm", "box 0.45 x 0.05 x 0.05"),
        ("forearm", "sphere r 0.03"),
    ]


@pytest.mark.parametrize("options", OPTIONS, ids=str)
def test_synthetic_shapes_are_covered(synthetic_urdf, options):
    rng = np.random.default_rng(2)
    dut = cover_model(synthetic_urdf, **options)
    assert [g.name for g in dut.geometries] == ["box", "cylinder", "capsule", "sphere"]
    assert [g.frame for g in dut.geometries] == ["link_a"] * 2 + ["link_b"] * 2
    assert len(dut.skipped) == 1 and "mesh" in dut.skipped[0]
    for geometry in dut.geometries:
        assert_covers(geometry, geometry.spheres, rng)
    # The exact numbers cover too, not only the printed (rounded) ones.
    for geometry in cover_model(synthetic_urdf, decimals=None, **options).geometries:
        assert_covers(geometry, geometry.spheres, rng)


def test_spacing_and_radius_are_honoured(synthetic_urdf):
    for geometry in cover_model(synthetic_urdf, spacing=0.04, decimals=None).geometries:
        centres, _ = _centres_and_radii(geometry.spheres)
        if len(centres) > 1:
            gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)
            np.fill_diagonal(gaps, np.inf)
            assert np.max(np.min(gaps, axis=1)) <= 0.04 * (1 + 1e-9)
    for geometry in cover_model(synthetic_urdf, radius=0.09, decimals=None).geometries:
        np.testing.assert_allclose([s.radius for s in geometry.spheres], 0.09)


def test_box_with_a_radius_takes_the_fewest_cells():
    # Against every grid up to 12 cells a side: no covering grid whose
    # half-diagonal fits the radius has fewer cells.
    dut = Box(0.3, 0.1, 0.2)
    half = np.array([0.15, 0.05, 0.1])
    for radius in [0.04, 0.06, 0.09, 0.2]:
        centres, rho = cover_shape(dut, radius=radius)
        assert rho == pytest.approx(radius)
        n = np.arange(1, 13)
        grids = np.stack(np.meshgrid(n, n, n, indexing="ij"), axis=-1).reshape(-1, 3)
        fits = np.sum((half / grids) ** 2, axis=1) <= radius**2
        assert len(centres) == np.min(np.prod(grids[fits], axis=1))


# --- The overestimate.


@pytest.mark.parametrize("options", OPTIONS, ids=str)
def test_overestimate_against_brute_force(synthetic_urdf, options):
    dut = cover_model(synthetic_urdf, **options)
    overall = 0.0
    for geometry in dut.geometries:
        brute, resolution = brute_force_overestimate(geometry)
        # The grid's maximum is a maximum over points of the union, so it
        # can only fall short of the exact value, by at most its resolution.
        assert geometry.overestimate >= brute - 1e-12, geometry.name
        assert geometry.overestimate - brute <= resolution, geometry.name
        overall = max(overall, brute)
    assert dut.overestimate >= overall - 1e-12


def test_spatial_arm_overestimate_against_brute_force():
    for geometry in cover_model(SPATIAL_ARM).geometries:
        brute, resolution = brute_force_overestimate(geometry)
        assert brute - 1e-12 <= geometry.overestimate <= brute + resolution


def test_cylinder_overestimate_closed_form():
    # Axis balls at spacing s on a cylinder of radius a: rho - min(a, s/2),
    # the side bulge or the end ball beyond the cap (module docstring).
    for a, length, spacing in [(0.06, 0.3, None), (0.05, 0.4, 0.03), (0.1, 0.05, None)]:
        dut = Cylinder(a, length)
        centres, rho = cover_shape(dut, spacing=spacing)
        s = length / len(centres)
        assert rho == pytest.approx(math.hypot(a, s / 2), rel=1e-15)
        assert overestimate(dut, centres, rho) == pytest.approx(
            rho - min(a, s / 2), abs=1e-15
        )


def test_test_distances_agree_with_drake(synthetic_urdf):
    # The brute force above trusts distance_to; Drake's own point queries
    # check it on points around every geometry, at the model's q = 0.
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    load_arm(plant, synthetic_urdf)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(context)
    )
    inspector = query.inspector()
    plant_context = plant.GetMyContextFromRoot(context)
    rng = np.random.default_rng(3)
    for geometry in cover_model(synthetic_urdf).geometries:
        X_WB = plant.EvalBodyPoseInWorld(
            plant_context, plant.GetBodyByName(geometry.frame)
        )
        p_GQ = rng.uniform(-0.4, 0.4, (200, 3))
        expected = distance_to(geometry.shape, p_GQ)
        for point, distance in zip(
            (X_WB @ geometry.X_BG @ p_GQ.T).T, expected, strict=True
        ):
            drake = {
                inspector.GetName(r.id_G).split("::")[-1]: r.distance
                for r in query.ComputeSignedDistanceToPoint(point, np.inf)
            }
            assert max(drake[geometry.name], 0.0) == pytest.approx(distance, abs=1e-9)


# --- Bad input.


def test_bad_input_raises_one_sentence(tmp_path, synthetic_urdf):
    cases = [
        (str(tmp_path / "missing.urdf"), {}, "no such file"),
        (str(MODELS_DIR / "two_link_arm.urdf"), {}, "no collision geometry"),
        (SPATIAL_ARM, {"radius": 0.1}, "base/base_collision.*half-width 0.12"),
        (synthetic_urdf, {"radius": 0.06}, "sphere.*at least"),
        (SPATIAL_ARM, {"spacing": 0.0}, "positive"),
        (SPATIAL_ARM, {"spacing": -1.0}, "positive"),
        (SPATIAL_ARM, {"radius": 0.2, "spacing": 0.1}, "not both"),
        (synthetic_urdf, {"spacing": 1e-4}, "spheres"),
    ]
    for urdf, options, message in cases:
        with pytest.raises(CoverError, match=message) as error:
            cover_model(urdf, **options)
        assert "\n" not in str(error.value)


# --- The command line.


def test_main_prints_yaml_that_pastes_under_arm():
    from diagrams.scenario import Arm

    done = run_module("diagrams.collision_spheres", "--urdf", SPATIAL_ARM, timeout=60)
    assert done.returncode == 0, done.stderr
    printed = yaml_load(data=done.stdout)
    expected = cover_model(SPATIAL_ARM)
    assert list(printed) == ["collision_spheres"]
    assert len(printed["collision_spheres"]) == len(expected.spheres)
    for entry, sphere in zip(
        printed["collision_spheres"], expected.spheres, strict=True
    ):
        assert sorted(entry) == ["frame", "offset", "radius"]
        assert entry["frame"] == sphere.frame
        assert entry["offset"] == sphere.offset.tolist()
        assert entry["radius"] == sphere.radius
    comments = [line for line in done.stdout.splitlines() if line.startswith("#")]
    assert len(comments) == len(expected.geometries) + 1
    assert comments[-1].startswith("# total: 27 spheres on 7 geometries")
    # The block pastes under arm: and loads into the scenario's schema.
    arm = yaml_load_typed(
        schema=Arm, data=f"urdf: {SPATIAL_ARM}\n" + done.stdout, defaults=Arm()
    )
    assert [s.frame for s in arm.collision_spheres] == [
        s.frame for s in expected.spheres
    ]


def test_main_bad_input_is_one_line():
    done = run_module(
        "diagrams.collision_spheres", "--urdf", "no/such/model.urdf", timeout=60
    )
    assert done.returncode == 1
    assert done.stdout == ""
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert "no such file" in done.stderr
