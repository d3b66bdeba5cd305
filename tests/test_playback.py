"""Tests of diagrams/playback.py and diagrams/workspace_geometry.py.

Each playback test records a short synthetic run (made-up joint positions q,
end-effector positions from the test's own plant's forward kinematics; no
simulation) for one model and workspace: the paper's arm in 2-D, the spatial
arm in a 3-D sphere world, the mobile base in a 2-D arena of circles or of
superellipsoids with a collision sphere on it. The page is then read back: it
must fetch nothing from the network, and the commands it embeds (msgpack, as
the browser decodes them) must draw what the test computes independently
(geometry sizes, mesh vertices on the shapes' surfaces, overlay vertices,
recorded poses, a camera that has the whole wall in view). The meshes are
also checked as meshes (closed, facing out), and one scenario among shapes is
simulated (diagrams.run_scenario) and written to its page and figures.
tests/test_paper_experiment.py opens the paper's page in a headless browser;
here only the page among shapes is opened, to see its meshes drawn.
"""

import base64
import gc
import os
import re
from pathlib import Path
from types import SimpleNamespace

import matplotlib.image
import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, Mesh, Meshcat, MeshcatParams, Rgba, Sphere
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

import diagrams.playback as dut_module
from diagrams.playback import (
    CAMERA_POSITION,
    CAMERA_TARGET,
    ArmStyle,
    Playback,
    PlaybackRun,
    bounding_sphere,
    camera_pose,
    circle_points,
    write_playback,
)
from diagrams.scenario import (
    Circle,
    Scenario,
    Workspace,
    load_scenario,
)
from diagrams.workspace_geometry import (
    COLLISION_SPHERE_RGBA,
    WALL_RGBA,
    band_mesh,
    enclosing_radius,
    obj_text,
    prism_mesh,
    register_workspace_geometry,
    superellipse_outline,
    superellipsoid_surface,
    surface_normals,
)
from models import MODELS_DIR, ConfigureParser
from systems.navigation_function import CollisionSphere, ShapeWorld, SphereWorld
from systems.shapes import Sphere as ShapeSphere
from systems.shapes import Superellipsoid as ShapeSuperellipsoid
from systems.shapes import shape_function
from systems.shapes import signed_distance as shape_signed_distance
from systems.task_curves import CircleCurve, PeriodicSplineCurve
from tests.conftest import PAPER_SCENARIO, assert_self_contained_html
from tests.test_paper_experiment import _chromium, _headless

FPS = 64.0  # Playback's default frame rate
# Overlay vertices are stored as Float32Array: 2^-24 relative rounding on
# coordinates below 4 m is under 3e-7 m.
FLOAT32_ATOL = 1e-6  # [m]
WINDOW = (1024, 768)  # a 4:3 window, as the paper's browser test uses
FIELD_OF_VIEW = np.radians(75.0)  # meshcat.js's default camera (vertical)

SPATIAL_ARM = MODELS_DIR / "spatial_arm.urdf"
MOBILE_BASE = MODELS_DIR / "mobile_base.urdf"


# --- helpers -----------------------------------------------------------------


@pytest.fixture
def meshcat():
    """A Meshcat on the loopback interface, emptied afterwards."""
    instance = Meshcat(MeshcatParams(host="localhost"))
    yield instance
    instance.Delete()
    instance.DeleteRecording()
    del instance
    gc.collect()  # a playback diagram holds its Meshcat in a reference cycle


def _commands(html: str) -> list[dict]:
    """The meshcat commands StaticHtml embeds as base64 msgpack data URLs."""
    msgpack = pytest.importorskip("msgpack")
    return [
        msgpack.unpackb(base64.b64decode(data), strict_map_key=False)
        for data in re.findall(
            r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html
        )
    ]


def _by_path(commands: list[dict], kind: str) -> dict[str, dict]:
    """The last command of type `kind` for each path."""
    return {c["path"]: c for c in commands if c["type"] == kind and "path" in c}


def _line_vertices(command: dict) -> np.ndarray:
    """The (n, 3) vertices of a set_object command that draws a line."""
    (geometry,) = command["object"]["geometries"]
    array = geometry["data"]["attributes"]["position"]["array"]
    return np.frombuffer(array.data, dtype="<f4").reshape(-1, 3).astype(float)


def _translation(command: dict) -> np.ndarray:
    """The translation of a set_transform command (column-major 4x4)."""
    return np.array(command["matrix"][12:15])


def _from_camera_frame(value) -> np.ndarray:
    """World coordinates of a point meshcat.js holds in its camera's frame.

    The default camera hangs under /Cameras/default/rotated, turned +90 deg
    about x (meshcat.js create_camera), so its (a, b, c) is world (a, -c, b).
    """
    a, b, c = value
    return np.array([a, -c, b])


def _camera(commands: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, target) in the world frame, as the page sets them."""
    (position,) = [
        c
        for c in commands
        if c["type"] == "set_property"
        and c["path"] == "/Cameras/default/rotated/<object>"
        and c["property"] == "position"
    ]
    (target,) = [c for c in commands if c["type"] == "set_target"]
    return _from_camera_frame(position["value"]), _from_camera_frame(target["value"])


def _pixels(points_W, position, target) -> np.ndarray:
    """Where a perspective camera at `position` looking at `target` (+z up,
    75 deg vertical field of view) draws world points in WINDOW: (n, 2)
    columns and rows, and the points' depth along the view direction."""
    width, height = WINDOW
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = np.asarray(points_W) - position
    depth = d @ forward
    scale = np.tan(FIELD_OF_VIEW / 2) * depth
    x, y = (d @ right) / (scale * width / height), (d @ up) / scale
    return np.column_stack([(x + 1) / 2 * width, (1 - y) / 2 * height]), depth


def _assert_in_view(points_W, position, target) -> np.ndarray:
    """All points in front of the camera and inside WINDOW; returns pixels."""
    pixels, depth = _pixels(points_W, position, target)
    assert np.all(depth > 0.0)
    assert np.all((pixels >= 0.0) & (pixels <= WINDOW)), (
        pixels.min(axis=0),
        pixels.max(axis=0),
    )
    return pixels


def _sphere_surface(center, radius, samples=40) -> np.ndarray:
    """Points spread over a sphere's surface (a latitude-longitude grid)."""
    polar, azimuth = np.meshgrid(
        np.linspace(0.0, np.pi, samples), np.linspace(0.0, 2 * np.pi, samples)
    )
    unit = np.stack(
        [
            np.sin(polar) * np.cos(azimuth),
            np.sin(polar) * np.sin(azimuth),
            np.cos(polar),
        ],
        axis=-1,
    ).reshape(-1, 3)
    return np.asarray(center) + radius * unit


def _forward_kinematics(urdf: Path | str, frame: str, q: np.ndarray) -> np.ndarray:
    """World positions of `frame`'s origin for each row of q, shape (N, 3)."""
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    ConfigureParser(parser)
    if "://" in str(urdf):
        parser.AddModelsFromUrl(str(urdf))
    else:
        parser.AddModels(str(urdf))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(frame)
    positions = []
    for q_k in q:
        plant.SetPositions(context, q_k)
        positions.append(frame.CalcPoseInWorld(context).translation())
    return np.array(positions)


def _frame_times(duration: float) -> np.ndarray:
    return np.arange(int(np.floor(duration * FPS + 1e-9)) + 1) / FPS


def _assert_trace_follows(commands, run_name, points_W) -> None:
    """The trace segments' vertices are samples of points_W, end to end."""
    lines = _by_path(commands, "set_object")
    segments = sorted(p for p in lines if p.startswith(f"/overlays/{run_name}/trace/"))
    assert segments
    vertices = [_line_vertices(lines[p]) for p in segments]
    for v in vertices:
        distance = np.linalg.norm(v[:, None, :] - points_W[None, :, :], axis=-1)
        assert distance.min(axis=1).max() < FLOAT32_ATOL
    np.testing.assert_allclose(vertices[0][0], points_W[0], atol=FLOAT32_ATOL)
    np.testing.assert_allclose(vertices[-1][-1], points_W[-1], atol=FLOAT32_ATOL)


# --- scenarios and runs --------------------------------------------------------


def _paper_scenario() -> Scenario:
    return load_scenario(PAPER_SCENARIO, check_navigation_function=False)


def _paper_runs() -> list[PlaybackRun]:
    """Two runs of the paper's arm near q(0) = (-0.5617, 0.6745); the second
    stops early and has an exit point."""
    t = np.linspace(0.0, 1.5, 300)
    runs = []
    for name, phase, n in (("proposed", 0.0, 300), ("naive", 0.4, 180)):
        q = np.column_stack(
            [-0.5617 + 0.6 * np.sin(1.3 * t + phase), 0.6745 + 0.2 * np.cos(2.0 * t)]
        )[:n]
        p_WE = _forward_kinematics(
            "package://navtrack/two_link_arm.urdf", "end_effector", q
        )[:, :2]
        runs.append(
            PlaybackRun(
                name,
                t[:n],
                q,
                p_WE,
                exit_point=p_WE[-1] if name == "naive" else None,
                reference=p_WE + [0.01, -0.01],
            )
        )
    return runs


PAPER_STYLES = [
    ArmStyle("proposed", Rgba(0.1, 0.35, 0.8, 1.0)),
    ArmStyle("naive", Rgba(0.85, 0.15, 0.1, 1.0), Rgba(0.9, 0.25, 0.2, 0.4)),
]

SPHERE_CENTER = np.array([0.45, 0.0, 0.3])  # [m], in front of the spatial arm
SPHERE_RADIUS = 0.3  # [m]


def _spatial_scenario() -> Scenario:
    scenario = Scenario()
    scenario.arm.urdf = str(SPATIAL_ARM)
    scenario.workspace = Workspace(
        boundary=Circle(list(SPHERE_CENTER), SPHERE_RADIUS),
        obstacles=[Circle([0.5, 0.12, 0.35], 0.04), Circle([0.4, -0.1, 0.25], 0.03)],
    )
    scenario.path.circle = None  # a spline path: the caller gives its points
    return scenario


def _spatial_reference_points() -> np.ndarray:
    """A closed tilted ellipse inside the sphere (not repeating its start)."""
    s = np.linspace(0.0, 2 * np.pi, 90, endpoint=False)
    return SPHERE_CENTER + np.column_stack(
        [0.12 * np.cos(s), 0.15 * np.sin(s), 0.05 * np.cos(s) + 0.04 * np.sin(s)]
    )


def _spatial_runs() -> list[PlaybackRun]:
    """The spatial arm with its hand near (0.59, 0, 0.28), inside the sphere:
    q = (yaw, shoulder, elbow) about (0, -0.8, 1.8)."""
    t = np.linspace(0.0, 1.2, 240)
    runs = []
    for name, phase, n in (("proposed", 0.0, 240), ("naive", 1.0, 150)):
        q = np.column_stack(
            [
                0.3 * np.sin(2.0 * t + phase),
                -0.8 + 0.1 * np.sin(3.0 * t),
                1.8 + 0.1 * np.cos(2.5 * t + phase),
            ]
        )[:n]
        p_WE = _forward_kinematics(SPATIAL_ARM, "end_effector", q)
        runs.append(
            PlaybackRun(
                name,
                t[:n],
                q,
                p_WE,
                exit_point=p_WE[-1] if name == "naive" else None,
                reference=p_WE + [0.0, 0.01, -0.01],
            )
        )
    return runs


ARENA_RADIUS = 2.5  # [m]


def _mobile_scenario() -> Scenario:
    scenario = Scenario()
    scenario.arm.urdf = str(MOBILE_BASE)
    scenario.arm.end_effector_frame = "center"
    scenario.workspace = Workspace(
        boundary=Circle([0.5, 0.0], ARENA_RADIUS),
        obstacles=[Circle([0.5, 0.0], 0.4), Circle([1.6, 1.0], 0.3)],
    )
    scenario.path.circle = Circle([0.5, 0.0], 1.5)  # drawn as today's circle
    return scenario


def _mobile_runs() -> list[PlaybackRun]:
    t = np.linspace(0.0, 1.5, 200)
    q = np.column_stack([0.5 + 1.5 * np.cos(t), 1.5 * np.sin(t)])
    p_WE = _forward_kinematics(MOBILE_BASE, "center", q)[:, :2]
    return [PlaybackRun("base", t, q, p_WE, reference=p_WE)]


# --- workspace geometry ----------------------------------------------------------


def _registered_geometry(world: SphereWorld) -> dict[str, tuple]:
    """name -> (shape, X_WG, rgba) of what register_workspace_geometry adds."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    register_workspace_geometry(plant, world)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    found = {}
    for geometry_id in plant.GetVisualGeometriesForBody(plant.world_body()):
        properties = inspector.GetIllustrationProperties(geometry_id)
        found[inspector.GetName(geometry_id).split("::")[-1]] = (
            inspector.GetShape(geometry_id),
            inspector.GetPoseInFrame(geometry_id),
            properties.GetProperty("phong", "diffuse"),
        )
    return found


@pytest.mark.parametrize("scale", [1.0, 5.0])
def test_planar_workspace_geometry_is_the_papers_scaled_by_the_wall(scale):
    # The paper's workspace (scale 1) and one scale times as large: cylinders
    # 0.08 scale high on each obstacle, a ring of 120 boxes 0.01 scale thick
    # and 0.04 scale high just outside the wall, each 2 % longer than its
    # 3-degree share of the outer circumference.
    center = np.array([0.5, 0.0])
    radius = 0.5 * scale
    world = SphereWorld.make(
        center, radius, [[0.5, 0.0], [0.9, -0.08]], [0.09 * scale, 0.025 * scale]
    )
    dut = _registered_geometry(world)
    assert sorted(dut) == sorted(
        ["obstacle_0", "obstacle_1"] + [f"wall_{j}" for j in range(120)]
    )
    for i, (c, r) in enumerate(
        zip(world.obstacle_centers, world.obstacle_radii, strict=True)
    ):
        shape, X_WG, rgba = dut[f"obstacle_{i}"]
        assert isinstance(shape, Cylinder)
        assert shape.radius() == pytest.approx(r, rel=1e-15)
        assert shape.length() == pytest.approx(0.08 * scale, rel=1e-15)
        np.testing.assert_allclose(X_WG.translation(), [*c, 0.0], atol=1e-15)
    thickness = 0.01 * scale
    length = 2 * np.pi * (radius + thickness) / 120 * 1.02
    for j in (0, 37, 119):
        shape, X_WG, _ = dut[f"wall_{j}"]
        assert isinstance(shape, Box)
        np.testing.assert_allclose(
            shape.size(), [thickness, length, 0.04 * scale], rtol=1e-14
        )
        angle = 2 * np.pi * j / 120
        radial = np.array([np.cos(angle), np.sin(angle)])
        p_WG = center + (radius + thickness / 2) * radial
        # Double-precision rounding of the ring's trigonometry: ~1e-16 m.
        np.testing.assert_allclose(X_WG.translation(), [*p_WG, 0.0], atol=1e-14)
        # Each box's thickness (its x axis) points away from the centre.
        np.testing.assert_allclose(X_WG.rotation().matrix()[:2, 0], radial, atol=1e-15)


def test_spatial_workspace_geometry_is_spheres_with_a_translucent_wall():
    world = SphereWorld.make(
        SPHERE_CENTER,
        SPHERE_RADIUS,
        [[0.5, 0.12, 0.35], [0.4, -0.1, 0.25]],
        [0.04, 0.03],
    )
    dut = _registered_geometry(world)
    assert sorted(dut) == ["obstacle_0", "obstacle_1", "wall"]
    shape, X_WG, rgba = dut["wall"]
    assert isinstance(shape, Sphere) and shape.radius() == SPHERE_RADIUS
    np.testing.assert_array_equal(X_WG.translation(), SPHERE_CENTER)
    assert 0.05 <= rgba.a() <= 0.2  # translucent: the arm inside stays visible
    for i, (c, r) in enumerate(
        zip(world.obstacle_centers, world.obstacle_radii, strict=True)
    ):
        shape, X_WG, rgba = dut[f"obstacle_{i}"]
        assert isinstance(shape, Sphere) and shape.radius() == r
        np.testing.assert_array_equal(X_WG.translation(), c)
        assert rgba.a() == 1.0 and max(rgba.r(), rgba.g(), rgba.b()) < 0.3  # dark


def test_workspace_geometry_rejects_other_dimensions():
    world = SphereWorld.make(np.zeros(4), 1.0, np.zeros((0, 4)), [])
    with pytest.raises(ValueError, match="4 coordinates; only 2-D and 3-D"):
        register_workspace_geometry(MultibodyPlant(0.0), world)


# --- pure helpers ------------------------------------------------------------------


def test_bounding_sphere_holds_the_sphere_and_the_points():
    # By hand: the unit circle and the point (3, 0) give the circle of radius 2
    # about (1, 0), which touches both.
    center, radius = bounding_sphere(np.zeros(2), 1.0, [[3.0, 0.0]])
    np.testing.assert_allclose(center, [1.0, 0.0], atol=1e-15)
    assert radius == pytest.approx(2.0, rel=1e-15)
    # A point inside changes nothing.
    center, radius = bounding_sphere(np.zeros(2), 1.0, [[0.5, 0.5]])
    np.testing.assert_array_equal(center, [0.0, 0.0])
    assert radius == 1.0
    # Any points: the result holds the sphere and each of them (to rounding).
    rng = np.random.default_rng(7)
    c0, r0 = rng.normal(size=3), 0.7
    points = rng.normal(scale=3.0, size=(20, 3))
    center, radius = bounding_sphere(c0, r0, points)
    assert np.linalg.norm(c0 - center) + r0 <= radius + 1e-12
    assert np.all(np.linalg.norm(points - center, axis=1) <= radius + 1e-12)


def test_circle_points_lie_on_the_circle_in_its_plane():
    center, radius, normal = np.array([0.4, -0.1, 0.3]), 0.15, np.array([1.0, 2.0, 2.0])
    dut = circle_points(center, radius, normal, samples=101)
    assert dut.shape == (101, 3)
    np.testing.assert_allclose(np.linalg.norm(dut - center, axis=1), radius, rtol=1e-14)
    np.testing.assert_allclose((dut - center) @ normal / 3.0, 0.0, atol=1e-15)
    np.testing.assert_allclose(dut[0], dut[-1], atol=1e-15)  # closed
    # The 100 distinct points sweep the whole turn: consecutive ones are
    # 2 pi / 100 apart in angle, a chord of 2 r sin(pi / 100).
    chords = np.linalg.norm(np.diff(dut, axis=0), axis=1)
    np.testing.assert_allclose(chords, 2 * radius * np.sin(np.pi / 100), rtol=1e-12)
    planar = circle_points([0.5, 0.0], 0.3, samples=5)
    np.testing.assert_allclose(
        planar,
        [[0.8, 0.0], [0.5, 0.3], [0.2, 0.0], [0.5, -0.3], [0.8, 0.0]],
        atol=1e-15,
    )
    with pytest.raises(ValueError, match="a 3-D circle needs a non-zero normal"):
        circle_points(center, radius, None)


# --- playback pages ------------------------------------------------------------------


def test_paper_playback_keeps_todays_scene_camera_and_overlays(meshcat):
    scenario = _paper_scenario()
    runs = _paper_runs()
    dut = Playback(scenario, meshcat, PAPER_STYLES)
    dut.record(runs)
    html = dut.static_html()
    assert_self_contained_html(html)
    commands = _commands(html)
    # Today's camera, exactly.
    position, target = _camera(commands)
    np.testing.assert_allclose(position, CAMERA_POSITION, atol=1e-15)
    np.testing.assert_allclose(target, CAMERA_TARGET, atol=1e-15)
    # The reference circle, under today's name, at today's height: 0.005 m
    # above the 0.08 m obstacle cylinders centred on z = 0.
    objects = _by_path(commands, "set_object")
    assert "/overlays/reference_path" not in objects
    circle = _line_vertices(objects["/overlays/reference_circle"])
    np.testing.assert_allclose(
        np.linalg.norm(circle[:, :2] - [0.5, 0.0], axis=1), 0.3, atol=FLOAT32_ATOL
    )
    np.testing.assert_allclose(circle[:, 2], 0.045, atol=FLOAT32_ATOL)
    for run in runs:
        lifted = np.column_stack([run.p_WE, np.full(len(run.t), 0.045)])
        _assert_trace_follows(commands, run.name, lifted)
        start = objects[f"/overlays/{run.name}/start"]["object"]["geometries"][0]
        assert start["radius"] == pytest.approx(0.008)  # today's marker size
    for path in (
        "/drake/visualizer/obstacle_0",
        "/drake/visualizer/obstacle_1",
        "/drake/visualizer/wall_0",
        "/overlays/naive/exit",
    ):
        assert path in objects
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    animated = {a["path"] for a in animation["animations"]}
    assert {"/drake/visualizer/proposed/link2", "/overlays/naive/reference"} <= animated


@pytest.mark.skipif(not SPATIAL_ARM.is_file(), reason="no models/spatial_arm.urdf")
def test_spatial_arm_playback_in_a_sphere_world(meshcat):
    scenario = _spatial_scenario()
    runs = _spatial_runs()
    reference_points = _spatial_reference_points()
    dut = Playback(
        scenario,
        meshcat,
        [ArmStyle("proposed", Rgba(0.1, 0.35, 0.8, 1.0)), PAPER_STYLES[1]],
        reference_points=reference_points,
    )
    dut.record(runs)
    html = dut.static_html()
    assert_self_contained_html(html)
    commands = _commands(html)
    objects = _by_path(commands, "set_object")
    transforms = _by_path(commands, "set_transform")
    # The wall and the obstacles are spheres where the workspace says.
    wall = objects["/drake/visualizer/wall"]["object"]
    assert wall["geometries"][0]["type"] == "SphereGeometry"
    assert wall["geometries"][0]["radius"] == SPHERE_RADIUS
    assert wall["materials"][0]["transparent"]
    assert wall["materials"][0]["opacity"] == pytest.approx(0.12)
    np.testing.assert_allclose(
        _translation(transforms["/drake/visualizer/wall"]), SPHERE_CENTER, atol=1e-15
    )
    for i, obstacle in enumerate(scenario.workspace.obstacles):
        sphere = objects[f"/drake/visualizer/obstacle_{i}"]["object"]["geometries"][0]
        assert sphere["type"] == "SphereGeometry"
        assert sphere["radius"] == obstacle.radius
        np.testing.assert_allclose(
            _translation(transforms[f"/drake/visualizer/obstacle_{i}"]),
            obstacle.center,
            atol=1e-15,
        )
    # The reference path, closed, and the traces at their real coordinates.
    drawn = _line_vertices(objects["/overlays/reference_path"])
    np.testing.assert_allclose(
        drawn, np.vstack([reference_points, reference_points[:1]]), atol=FLOAT32_ATOL
    )
    assert "/overlays/reference_circle" not in objects
    for run in runs:
        _assert_trace_follows(commands, run.name, run.p_WE)
    np.testing.assert_allclose(
        _translation(transforms["/overlays/naive/exit"]), runs[1].exit_point, atol=1e-12
    )
    # The recording poses the forearm where the test's own forward kinematics
    # puts it at each frame time, for q linearly interpolated between samples
    # and held after the last. Frames are published at (k + 1e-6) / fps; with
    # |dq/dt| < 1 rad/s and links under 1 m that moves a body by < 2e-8 m.
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    tracks = {a["path"]: a["clip"]["tracks"] for a in animation["animations"]}
    duration = max(run.t[-1] for run in runs)
    times = _frame_times(duration)
    for run in runs:
        q = np.column_stack([np.interp(times, run.t, run.q[:, j]) for j in range(3)])
        expected = _forward_kinematics(SPATIAL_ARM, "forearm", q)
        (track,) = [
            t
            for t in tracks[f"/drake/visualizer/{run.name}/forearm"]
            if t["name"] == ".position"
        ]
        recorded = np.array([key["value"] for key in track["keys"]])
        assert [key["time"] for key in track["keys"]] == list(range(times.size))
        np.testing.assert_allclose(recorded, expected, atol=1e-7)
        # The reference dot follows run.reference (frame times k / fps).
        (track,) = [
            t
            for t in tracks[f"/overlays/{run.name}/reference"]
            if t["name"] == ".position"
        ]
        reference = np.column_stack(
            [np.interp(times, run.t, run.reference[:, i]) for i in range(3)]
        )
        np.testing.assert_allclose(
            [key["value"] for key in track["keys"]], reference, atol=1e-12
        )
    # The camera has the whole wall and the arm's base in view, and the wall
    # is not lost in the distance: the sphere holding both fills
    # tan(asin(sin(37.5 deg) / 1.2)) / tan(37.5 deg) = 77 % of the height, the
    # wall (0.3 m of that sphere's 0.42 m) at least half of that.
    position, target = _camera(commands)
    pixels = _assert_in_view(
        _sphere_surface(SPHERE_CENTER, SPHERE_RADIUS), position, target
    )
    assert np.ptp(pixels[:, 1]) > 0.4 * WINDOW[1]
    _assert_in_view([[0.0, 0.0, 0.0]], position, target)
    # Seen obliquely: neither from straight above nor from the side.
    elevation = np.degrees(
        np.arcsin((position - target)[2] / np.linalg.norm(position - target))
    )
    assert 10.0 < elevation < 60.0


@pytest.mark.skipif(not SPATIAL_ARM.is_file(), reason="no models/spatial_arm.urdf")
def test_a_3d_circle_is_drawn_in_its_plane_and_needs_its_normal(meshcat):
    scenario = _spatial_scenario()
    # What the playback reads of path.circle: centre, radius and, in 3-D, normal.
    scenario.path.circle = SimpleNamespace(
        center=list(SPHERE_CENTER), radius=0.15, normal=[0.0, 0.0, 2.0]
    )
    Playback(scenario, meshcat, PAPER_STYLES[:1])
    objects = _by_path(_commands(meshcat.StaticHtml()), "set_object")
    circle = _line_vertices(objects["/overlays/reference_circle"])
    np.testing.assert_allclose(
        np.linalg.norm(circle - SPHERE_CENTER, axis=1), 0.15, atol=FLOAT32_ATOL
    )
    np.testing.assert_allclose(circle[:, 2], SPHERE_CENTER[2], atol=FLOAT32_ATOL)
    scenario.path.circle.normal = None
    with pytest.raises(ValueError, match="set path.circle.normal or pass reference"):
        Playback(scenario, meshcat, PAPER_STYLES[:1])


@pytest.mark.skipif(not MOBILE_BASE.is_file(), reason="no models/mobile_base.urdf")
def test_mobile_base_playback_scales_with_the_arena(meshcat):
    scenario = _mobile_scenario()
    runs = _mobile_runs()
    dut = Playback(scenario, meshcat, [ArmStyle("base", Rgba(0.1, 0.6, 0.2, 1.0))])
    dut.record(runs)
    html = dut.static_html()
    assert_self_contained_html(html)
    commands = _commands(html)
    objects = _by_path(commands, "set_object")
    # Everything is 2.5 / 0.5 = 5 times the paper's size: cylinders 0.4 m
    # high, overlays 5 x 0.045 m up, markers 5 x 0.008 m and 5 x 0.01 m.
    scale = ARENA_RADIUS / 0.5
    cylinder = objects["/drake/visualizer/obstacle_1"]["object"]["geometries"][0]
    assert cylinder["type"] == "CylinderGeometry"
    assert cylinder["height"] == pytest.approx(0.08 * scale)
    circle = _line_vertices(objects["/overlays/reference_circle"])
    np.testing.assert_allclose(
        np.linalg.norm(circle[:, :2] - [0.5, 0.0], axis=1), 1.5, atol=FLOAT32_ATOL
    )
    np.testing.assert_allclose(circle[:, 2], 0.045 * scale, atol=FLOAT32_ATOL)
    lifted = np.column_stack([runs[0].p_WE, np.full(len(runs[0].t), 0.045 * scale)])
    _assert_trace_follows(commands, "base", lifted)
    marker = objects["/overlays/base/start"]["object"]["geometries"][0]
    assert marker["radius"] == pytest.approx(0.008 * scale)
    dot = objects["/overlays/base/reference"]["object"]["geometries"][0]
    assert dot["radius"] == pytest.approx(0.01 * scale)
    # The camera sees the whole wall ring (its top and bottom edges, 0.1 m
    # either side of z = 0) from above at 70 degrees, from -y as for the paper.
    position, target = _camera(commands)
    angles = np.linspace(0.0, 2 * np.pi, 73)
    ring = np.array(
        [
            [
                0.5 + (ARENA_RADIUS + 0.05) * np.cos(a),
                (ARENA_RADIUS + 0.05) * np.sin(a),
                z,
            ]
            for a in angles
            for z in (-0.1, 0.1)
        ]
    )
    pixels = _assert_in_view(ring, position, target)
    assert np.ptp(pixels[:, 1]) > 0.4 * WINDOW[1]
    view = position - target
    assert np.degrees(np.arctan2(view[2], -view[1])) == pytest.approx(70.0, abs=1e-9)
    assert abs(view[0]) < 1e-12
    # The camera for the same workspace without the model (camera_pose
    # directly): the arena holds the base at every q here, so it adds nothing.
    world = scenario.workspace.sphere_world()
    np.testing.assert_allclose(camera_pose(world)[0], position, atol=1e-12)


@pytest.mark.parametrize(
    "name",
    [
        "spatial_arm",
        "mobile_base",
        "paper_arm_spline",
        "mobile_base_room",
        "paper_arm_shapes",
    ],
)
def test_shipped_example_scenarios_play_back(meshcat, name):
    path = MODELS_DIR / f"{name}.yaml"
    if not path.is_file():
        pytest.skip(f"no models/{name}.yaml")
    scenario = load_scenario(path, check_navigation_function=False)
    d = len(scenario.workspace.boundary.center)
    guess = np.asarray(scenario.initial.joint_guess or [-0.5617, 0.6745])
    t = np.linspace(0.0, 1.0, 100)
    q = guess + 0.1 * np.sin(np.outer(t, np.arange(1, guess.size + 1)))
    p_WE = _forward_kinematics(scenario.arm.urdf, scenario.arm.end_effector_frame, q)[
        :, :d
    ]
    circle = scenario.path.circle
    reference_points = (
        None if circle else PeriodicSplineCurve(scenario.path.waypoints).sample(300)
    )
    dut = Playback(
        scenario, meshcat, PAPER_STYLES[:1], reference_points=reference_points
    )
    dut.record([PlaybackRun("proposed", t, q, p_WE)])
    html = dut.static_html()
    assert_self_contained_html(html)
    commands = _commands(html)
    objects = _by_path(commands, "set_object")
    if circle is not None:
        # The path's own circle (systems/task_curves.py) and the drawn one lie
        # in the same plane, at the same distance from the same centre.
        curve = CircleCurve(
            center=circle.center, radius=circle.radius, normal=circle.normal
        )
        drawn = _line_vertices(objects["/overlays/reference_circle"])[:, :d]
        offsets = drawn - curve.center
        np.testing.assert_allclose(
            np.linalg.norm(offsets, axis=1), circle.radius, atol=FLOAT32_ATOL
        )
        if d == 3:
            np.testing.assert_allclose(offsets @ curve.normal, 0.0, atol=FLOAT32_ATOL)
    else:
        drawn = _line_vertices(objects["/overlays/reference_path"])[:, :d]
        closed = np.vstack([reference_points, reference_points[:1]])
        np.testing.assert_allclose(drawn, closed, atol=FLOAT32_ATOL)
    # In 2-D the trace floats 0.045 m (the paper's) times rho_1 / 0.5 up (a
    # superellipsoid wall: its enclosing radius).
    wall = scenario.workspace.boundary.shape()
    height = 0.045 * enclosing_radius(wall) / 0.5
    lifted = p_WE if d == 3 else np.column_stack([p_WE, np.full(len(t), height)])
    _assert_trace_follows(commands, "proposed", lifted)
    # The whole wall is in view.
    position, target = _camera(commands)
    if scenario.workspace.boundary.is_sphere:
        center = np.zeros(3)
        center[:d] = scenario.workspace.boundary.center
        surface = _sphere_surface(center, scenario.workspace.boundary.radius)
    elif d == 2:
        surface = superellipse_outline(wall, 90)
    else:
        surface, _ = superellipsoid_surface(wall)
    if d == 2:
        surface = np.column_stack([surface[:, :2], np.zeros(len(surface))])
    _assert_in_view(surface, position, target)


def _own_listening_ports() -> set[int]:
    """TCP ports this process listens on (sockets matched by inode in /proc)."""
    fds = Path("/proc/self/fd")
    inodes = set()
    for fd in fds.iterdir():
        try:
            inodes.add(os.readlink(fd))
        except OSError:  # closed since listed
            continue
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            listening = fields[3] == "0A"  # TCP_LISTEN
            if listening and f"socket:[{fields[9]}]" in inodes:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


@pytest.mark.skipif(not Path("/proc/self/fd").exists(), reason="needs Linux /proc")
def test_write_playback_writes_the_page_atomically(tmp_path, monkeypatch):
    started = []
    original = dut_module.start_meshcat

    def start_meshcat(**kwargs):
        meshcat = original(**kwargs)
        started.append((kwargs, meshcat.port()))
        return meshcat

    monkeypatch.setattr(dut_module, "start_meshcat", start_meshcat)
    filename = tmp_path / "out" / "playback.html"
    scenario, runs = _paper_scenario(), _paper_runs()
    # With the automatic collector off, only write_playback itself can free
    # the Meshcat it made.
    gc.disable()
    try:
        dut = write_playback(scenario, runs, PAPER_STYLES, filename)
        listening = _own_listening_ports()
    finally:
        gc.enable()
    # It made its own Meshcat on localhost, and its server has stopped.
    ((kwargs, port),) = started
    assert kwargs == {"host": "localhost"}
    assert port not in listening
    assert dut == filename and dut.is_file()
    # Only the page: the temporary file was renamed over it.
    assert [p.name for p in filename.parent.iterdir()] == ["playback.html"]
    html = dut.read_text()
    assert_self_contained_html(html)
    objects = _by_path(_commands(html), "set_object")
    assert "/overlays/reference_circle" in objects
    assert "/overlays/proposed/trace/000" in objects


def test_write_playback_uses_the_given_meshcat(meshcat, tmp_path):
    reference_points = circle_points([0.5, 0.0], 0.3, samples=50)[:-1]
    write_playback(
        _paper_scenario(),
        _paper_runs()[:1],
        PAPER_STYLES[:1],
        tmp_path / "playback.html",
        reference_points=reference_points,
        meshcat=meshcat,
    )
    # The recording stays in the caller's Meshcat (live viewers see it).
    html = meshcat.StaticHtml()
    objects = _by_path(_commands(html), "set_object")
    assert "/overlays/reference_path" in objects
    assert "/overlays/reference_circle" not in objects
    assert html == (tmp_path / "playback.html").read_text()


def _run(name="proposed", n=50, width=2, d=2, **changes) -> PlaybackRun:
    t = np.linspace(0.0, 0.5, n)
    run = PlaybackRun(name, t, np.zeros((n, width)), np.zeros((n, d)))
    for key, value in changes.items():
        setattr(run, key, value)
    return run


@pytest.mark.parametrize(
    "runs, message",
    [
        ([], "runs is empty"),
        ([_run(), _run()], "runs share a name"),
        ([_run("other")], "run 'other' has no ArmStyle"),
        ([_run(width=3)], r"q must have shape \(50, 2\)"),
        ([_run(d=3)], r"p_WE must have shape \(50, 2\)"),
        ([_run(t=np.linspace(0.5, 0.0, 50))], "t must be finite and non-decreasing"),
        ([_run(exit_point=np.zeros(3))], r"exit_point must have shape \(2,\)"),
        ([_run(reference=np.zeros((49, 2)))], r"reference must have shape \(50, 2\)"),
        ([_run(q=np.full((50, 2), np.nan))], "q holds values that are not finite"),
    ],
)
def test_record_rejects_runs_that_do_not_fit(meshcat, runs, message):
    dut = Playback(_paper_scenario(), meshcat, PAPER_STYLES[:1])
    with pytest.raises(ValueError, match=message):
        dut.record(runs)


@pytest.mark.parametrize(
    "arguments, message",
    [
        ({"reference_points": np.zeros((10, 3))}, r"shape \(N, 2\) with N >= 2"),
        ({"reference_points": np.zeros((1, 2))}, r"shape \(N, 2\) with N >= 2"),
        ({"arms": []}, "arms is empty"),
        ({"arms": PAPER_STYLES[:1] * 2}, "arms share a name"),
        ({"frames_per_second": 0.0}, "frames_per_second must be positive"),
    ],
)
def test_playback_rejects_bad_arguments(meshcat, arguments, message):
    arms = arguments.pop("arms", PAPER_STYLES)
    with pytest.raises(ValueError, match=message):
        Playback(_paper_scenario(), meshcat, arms, **arguments)


def test_show_rejects_positions_of_the_wrong_size(meshcat):
    dut = Playback(_paper_scenario(), meshcat, PAPER_STYLES)
    with pytest.raises(ValueError, match="has 2 positions, got q of size 3"):
        dut.show({"naive": np.zeros(3)})


# --- workspaces among shapes -------------------------------------------------------

# models/mobile_base.yaml in a rounded-rectangle arena (exponent 8) with the
# middle pillar a circle, the others a rotated ellipse and a rotated rounded
# box, and a collision sphere of 0.2 m on the base that the wall applies to.
SHAPE_SCENARIO_YAML = """
arm:
  urdf: package://navtrack/mobile_base.urdf
  end_effector_frame: center
  collision_spheres:
    - {frame: base, offset: [0.0, 0.0, 0.0], radius: 0.2, inside_boundary: true}
workspace:
  boundary: {center: [0.0, 0.0], semi_axes: [2.6, 2.2], exponent: 8}
  obstacles:
    - {center: [0.0, 0.0], radius: 0.45}
    - {center: [1.95, 1.25], semi_axes: [0.25, 0.15], rotation: [0.5]}
    - {center: [-1.5, -1.5], semi_axes: [0.25, 0.2], exponent: 4, rotation: [0.3]}
path:
  waypoints: [[1.5, 0.0], [0.8, 1.3], [-0.8, 1.3], [-1.5, 0.0], [-0.8, -1.1],
              [0.8, -1.3]]
  speed: 0.2
  speed_law: task
initial: {end_effector: [1.9, -1.2], joint_guess: [1.9, -1.2], r0: nearest}
controller: {law: proposed, kappa: 8, lambda: 386.203, k: 520.062,
             D1: [816.919, 816.919], D2: [405.886, 405.886], gamma1: 1.0,
             gamma2: 22.0400, gamma3: 0.8, gamma4: 260.031}
implementation: {filter_time_constant: 0.0, sample_period: 0.0}
simulation: {duration: 1.0}
"""

# OBJ vertices are written to 7 significant digits: each coordinate (|x| <=
# 2.7 m here) is off by at most 5e-7 |x|, a point by under 2.5e-6 m.
OBJ_ATOL = 2.5e-6  # [m]


@pytest.fixture(scope="module")
def shape_scenario(tmp_path_factory) -> Scenario:
    """SHAPE_SCENARIO_YAML loaded and checked from a file, as a user's is
    (some 4 s: the checks measure exact distances to the superellipsoids)."""
    path = tmp_path_factory.mktemp("shapes") / "shapes.yaml"
    path.write_text(SHAPE_SCENARIO_YAML)
    return load_scenario(path, check_navigation_function=False)


def _obj(command: dict) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3), faces (m, 3), zero-based) of a set_object command
    whose geometry is an OBJ mesh."""
    (geometry,) = command["object"]["geometries"]
    assert geometry["type"] == "_meshfile_geometry" and geometry["format"] == "obj"
    vertices, faces = [], []
    for line in geometry["data"].splitlines():
        kind, *fields = line.split()
        if kind == "v":
            vertices.append([float(x) for x in fields])
        elif kind == "f":
            faces.append([int(field.split("/")[0]) - 1 for field in fields])
    return np.array(vertices), np.array(faces)


def _face_normals(vertices, faces) -> np.ndarray:
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return np.cross(b - a, c - a)


def test_superellipsoid_surface_is_closed_outward_and_on_the_shape():
    shape = ShapeSuperellipsoid.make(
        [0.5, -0.1, 0.3], [0.3, 0.2, 0.1], 4, [0.3, 0.2, 1]
    )
    vertices, faces = superellipsoid_surface(shape, rings=12, segments=20)
    assert vertices.shape == (2 + 11 * 20, 3) and faces.shape == (2 * 20 * 11, 3)
    # On the surface: shape_function is a_min^2 (n^2 - 1), and n^2 carries
    # a few roundings of |x| / a_min (about 1e-14 here).
    for x in vertices:
        value, _ = shape_function(shape, x, wall=False)
        assert abs(value) <= 1e-12 * shape.a_min**2
    # Closed and consistently oriented: every edge is used once in each
    # direction, and V - E + F = 2 (a sphere's topology).
    edges = [tuple(face[[k, (k + 1) % 3]]) for face in faces for k in range(3)]
    assert len(set(edges)) == len(edges)
    assert set(edges) == {(b, a) for a, b in edges}
    assert len(vertices) - len(edges) // 2 + len(faces) == 2
    # Counterclockwise seen from outside: along the surface's outward normal
    # (the shape is convex, so also away from its centre).
    normals = surface_normals(shape, vertices)
    face_normals = _face_normals(vertices, faces)
    for k in range(3):
        assert np.all(np.sum(face_normals * normals[faces[:, k]], axis=1) > 0.0)
    centroids = vertices[faces].mean(axis=1)
    assert np.all(np.sum(face_normals * (centroids - shape.center), axis=1) > 0.0)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, rtol=1e-15)


def test_planar_meshes_stand_on_the_outline_and_face_out():
    shape = ShapeSuperellipsoid.make([1.0, -0.5], [0.4, 0.25], 8, [0.7])
    outline = superellipse_outline(shape, 60)
    for x in outline:  # the tolerance of the 3-D surface test
        value, _ = shape_function(shape, x, wall=False)
        assert abs(value) <= 1e-12 * shape.a_min**2
    normals = surface_normals(shape, outline)
    height, thickness = 0.08, 0.01
    for vertices, vertex_normals, faces in (
        prism_mesh(outline, normals, height),
        band_mesh(outline, normals, thickness, height),
    ):
        np.testing.assert_allclose(np.abs(vertices[:, 2]), height / 2, rtol=1e-15)
        # Each triangle turns counterclockwise about its vertices' normals.
        face_normals = _face_normals(vertices, faces)
        for k in range(3):
            dots = np.sum(face_normals * vertex_normals[faces[:, k]], axis=1)
            assert np.all(dots > 0.0)
    vertices, vertex_normals, _ = band_mesh(outline, normals, thickness, height)
    # The band's outer side is `thickness` out from the surface along its
    # normal, which for a convex shape is its distance; the inner side is
    # on it (signed_distance: about 1e-12 of the shape's size).
    distances = shape_signed_distance(shape, vertices[:, :2])
    np.testing.assert_allclose(
        np.sort(np.unique(np.round(distances, 9))), [0.0, thickness], atol=1e-11
    )
    # The OBJ text reads back to 7 significant digits.
    text = obj_text(vertices, vertex_normals, [[0, 1, 2]])
    read = np.array(
        [
            [float(v) for v in line.split()[1:]]
            for line in text.splitlines()
            if line[:2] == "v "
        ]
    )
    np.testing.assert_allclose(read, vertices, rtol=5e-7)
    assert text.splitlines()[-1] == "f 1//1 2//2 3//3"


def test_enclosing_radius_is_the_farthest_surface_point():
    for shape in (
        ShapeSuperellipsoid.make([0.0, 0.0], [2.6, 2.2], 8),
        ShapeSuperellipsoid.make([1.0, 2.0, 3.0], [0.3, 0.2, 0.1], 4, [0.3, 0.2, 1]),
        ShapeSuperellipsoid.make([0.0, 0.0, 0.0], [0.3, 0.2, 0.1], 2),
    ):
        if shape.dimension == 2:
            surface = superellipse_outline(shape, 20_000)
        else:
            surface, _ = superellipsoid_surface(shape, 400, 800)
        farthest = np.linalg.norm(surface - shape.center, axis=1).max()
        # Dense samples come within their spacing's second order of the
        # maximum (a smooth maximum, or for p = 2 a sampled vertex).
        assert enclosing_radius(shape) == pytest.approx(farthest, rel=1e-4)
        assert enclosing_radius(shape) >= farthest * (1 - 1e-12)


def test_shape_world_geometry_is_meshes_where_there_are_superellipsoids():
    wall = ShapeSuperellipsoid.make([0.0, 0.0], [2.6, 2.2], 8)
    ellipse = ShapeSuperellipsoid.make([1.0, 1.0], [0.25, 0.15], 2, [0.5])
    pillar = ShapeSphere.make([0.0, 0.0], 0.45)
    dut = _registered_geometry(ShapeWorld(wall, (pillar, ellipse)))
    assert sorted(dut) == ["obstacle_0", "obstacle_1", "wall"]
    scale = enclosing_radius(wall) / 0.5  # as geometry_scale
    cylinder, X_WG, rgba = dut["obstacle_0"]
    assert isinstance(cylinder, Cylinder)
    assert cylinder.length() == pytest.approx(0.08 * scale, rel=1e-15)
    np.testing.assert_array_equal(X_WG.translation(), [0.0, 0.0, 0.0])
    for name in ("obstacle_1", "wall"):
        shape, X_WG, rgba = dut[name]
        assert isinstance(shape, Mesh) and shape.extension() == ".obj"
        # Meshes are in world coordinates, in the world frame.
        assert X_WG.IsExactlyIdentity()
        assert rgba.a() == 1.0
    # 3-D: the superellipsoid wall is translucent as the sphere wall is.
    wall3 = ShapeSuperellipsoid.make([0.5, 0.0, 0.3], [0.4, 0.35, 0.3], 4)
    dut = _registered_geometry(
        ShapeWorld(wall3, (ShapeSphere.make([0.5, 0.0, 0.3], 0.05),))
    )
    assert isinstance(dut["wall"][0], Mesh) and dut["wall"][2].a() == pytest.approx(
        0.12
    )
    assert isinstance(dut["obstacle_0"][0], Sphere)


def test_a_shape_world_of_spheres_is_drawn_as_the_sphere_world():
    # With collision spheres a world of spheres is a ShapeWorld only (no
    # sphere_world): it is drawn as the SphereWorld would be, wall included.
    world = SphereWorld.make([0.5, 0.0], 0.5, [[0.5, 0.0], [0.9, -0.08]], [0.09, 0.025])
    shapes = ShapeWorld(
        ShapeSphere.make([0.5, 0.0], 0.5),
        (ShapeSphere.make([0.5, 0.0], 0.09), ShapeSphere.make([0.9, -0.08], 0.025)),
        spheres=(CollisionSphere("link2", np.zeros(3), 0.02),),
    )
    assert shapes.sphere_world is None
    expected, dut = _registered_geometry(world), _registered_geometry(shapes)
    assert sorted(dut) == sorted(expected)
    for name, (shape, X_WG, rgba) in expected.items():
        assert type(dut[name][0]) is type(shape)
        assert dut[name][1].IsExactlyEqualTo(X_WG)
        assert dut[name][2] == rgba


def test_shape_world_playback_draws_meshes_and_collision_spheres(
    meshcat, shape_scenario
):
    scenario = shape_scenario
    world = scenario.workspace.shape_world()
    t = np.linspace(0.0, 1.0, 120)
    q = np.column_stack([1.9 - 0.3 * t, -1.2 + 0.4 * t])
    p_WE = _forward_kinematics(MOBILE_BASE, "center", q)[:, :2]
    runs = [
        PlaybackRun("proposed", t, q, p_WE),
        PlaybackRun("naive", t, q[::-1], p_WE[::-1]),
    ]
    dut = Playback(scenario, meshcat, PAPER_STYLES)
    dut.record(runs)
    html = dut.static_html()
    assert_self_contained_html(html)
    commands = _commands(html)
    objects = _by_path(commands, "set_object")
    scale = enclosing_radius(world.boundary) / 0.5
    cylinder = objects["/drake/visualizer/obstacle_0"]["object"]["geometries"][0]
    assert cylinder["type"] == "CylinderGeometry"
    assert cylinder["height"] == pytest.approx(0.08 * scale)
    assert cylinder["radiusTop"] == pytest.approx(0.45)
    # Each superellipsoid is a prism on its outline, 0.08 scale high, and the
    # wall a band 0.01 scale thick just outside its outline, half as high.
    for i in (1, 2):
        vertices, faces = _obj(objects[f"/drake/visualizer/obstacle_{i}"])
        shape = world.obstacles[i]
        distances = shape_signed_distance(shape, vertices[:, :2])
        centre = np.all(np.abs(vertices[:, :2] - shape.center) <= OBJ_ATOL, axis=1)
        assert np.all((np.abs(distances) <= OBJ_ATOL) | centre)
        np.testing.assert_allclose(np.abs(vertices[:, 2]), 0.04 * scale, rtol=1e-6)
        assert faces.max() < len(vertices)
    vertices, _ = _obj(objects["/drake/visualizer/wall"])
    distances = shape_signed_distance(world.boundary, vertices[:, :2])
    on_inner = np.abs(distances) <= OBJ_ATOL
    on_outer = np.abs(distances - 0.01 * scale) <= OBJ_ATOL
    assert np.all(on_inner | on_outer) and on_inner.any() and on_outer.any()
    np.testing.assert_allclose(np.abs(vertices[:, 2]), 0.02 * scale, rtol=1e-6)
    wall_material = objects["/drake/visualizer/wall"]["object"]["materials"][0]
    assert wall_material["color"] == _hex(WALL_RGBA)
    # The collision sphere rides on each model's base, translucent, in its
    # own colour even on the recoloured model.
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    animated = {a["path"] for a in animation["animations"]}
    for run in runs:
        path = f"/drake/visualizer/{run.name}/base/{run.name}/collision_sphere_0"
        sphere = objects[path]["object"]
        assert sphere["geometries"][0]["type"] == "SphereGeometry"
        assert sphere["geometries"][0]["radius"] == 0.2
        assert sphere["materials"][0]["transparent"]
        assert sphere["materials"][0]["opacity"] == pytest.approx(0.3)
        assert sphere["materials"][0]["color"] == _hex(COLLISION_SPHERE_RGBA)
        # It moves with its body: the body has a track, the sphere none.
        assert f"/drake/visualizer/{run.name}/base" in animated
        assert path not in animated
    # The camera has the whole wall in view (its band, 0.02 scale up and
    # down), from above at 70 degrees as for any 2-D workspace.
    position, target = _camera(commands)
    outline = superellipse_outline(world.boundary, 90)
    band = [[*x, z] for x in outline for z in (-0.02 * scale, 0.02 * scale)]
    pixels = _assert_in_view(band, position, target)
    assert np.ptp(pixels[:, 1]) > 0.4 * WINDOW[1]


def _hex(rgba) -> int:
    """The 24-bit colour meshcat's materials carry: Drake truncates each
    channel, int(255 c) (0.45 gives 114, not 115)."""
    r, g, b = (int(255 * float(c)) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


@pytest.fixture(scope="module")
def shape_run(shape_scenario):
    """A 1 s run of the shape scenario through diagrams.run_scenario.simulate."""
    from diagrams.run_scenario import simulate

    return simulate(scenario=shape_scenario.copy())


def _sphere_points(result) -> np.ndarray:
    """The collision spheres' centres at each logged sample, shape (N, J, d),
    from the run's q through systems.kinematics.RobotPoints."""
    from diagrams.robot import load_plant
    from systems.kinematics import RobotPoints

    scenario = result.scenario
    plant = load_plant(scenario.arm.urdf)
    spheres = scenario.arm.collision_spheres_of_world()
    d = len(scenario.workspace.boundary.center)
    points = RobotPoints(plant, scenario.arm.end_effector_frame, spheres, d)
    context = plant.CreateDefaultContext()
    centers = []
    for q in result.trajectory.q:
        plant.SetPositions(context, q)
        centers.append(points.positions(context)[1:])
    return np.array(centers)


def test_a_shape_scenario_runs_to_its_playback_and_figures(shape_run, tmp_path):
    from diagrams.figures import (
        STANDARD_FIGURES,
        standard_figures,
        write_standard_figures,
    )
    from diagrams.run_scenario import write_run_playback

    result = shape_run
    assert not result.summary["collided"]
    html = write_run_playback(result, tmp_path / "playback.html").read_text()
    assert_self_contained_html(html)
    objects = _by_path(_commands(html), "set_object")
    for path in (
        "/drake/visualizer/obstacle_1",
        "/drake/visualizer/obstacle_2",
        "/drake/visualizer/wall",
    ):
        assert objects[path]["object"]["geometries"][0]["type"] == "_meshfile_geometry"
    assert "/drake/visualizer/proposed/base/proposed/collision_sphere_0" in objects
    # The figures as diagrams/run_scenario.write_figures is to draw them: the
    # scenario's world and the spheres' centres over the run.
    scenario = result.scenario
    points = _sphere_points(result)
    figures = standard_figures(
        world=scenario.world(),
        trajectory=result.trajectory,
        summary=result.summary,
        reference_points=result.reference_points,
        v_d=scenario.path.speed,
        speed_law=scenario.path.speed_law,
        k=scenario.controller.k,
        gamma4=scenario.controller.gamma4,
        angular=result.angular,
        sphere_points=points,
        spheres=scenario.arm.collision_spheres_of_world(),
    )
    written = write_standard_figures(figures, tmp_path / "figures")
    assert [p.stem for p in written] == list(STANDARD_FIGURES)
    # The least clearance the figure marks is summary.json's.
    (ax,) = figures["workspace"].axes
    labels = [p.get_label() for p in ax.patches if p.get_label().startswith("coll")]
    least = result.summary["min_clearance_spheres"][0]
    clearance = min(least["boundary"], *least["obstacles"])
    assert any(f"least clearance {1e3 * clearance:.1f} mm" in label for label in labels)


def test_write_figures_draws_a_shape_scenario(shape_run, tmp_path):
    from diagrams.run_scenario import write_figures

    written = write_figures(shape_run, tmp_path)
    assert len(written) == 5 and all(path.stat().st_size > 10_000 for path in written)


# CI installs chromium and sets NAVTRACK_REQUIRE_CHROMIUM=1 (as for
# tests/test_paper_experiment.py's browser test, whose runner this reuses).
@pytest.mark.skipif(
    _chromium() is None and not os.environ.get("NAVTRACK_REQUIRE_CHROMIUM"),
    reason="no chromium installed to open the playback (Debian: apt-get install "
    "chromium)",
)
def test_shape_playback_renders_its_meshes_in_headless_chromium(shape_run, tmp_path):
    from diagrams.playback import BACKGROUND_RGB
    from diagrams.run_scenario import write_run_playback

    assert _chromium() is not None, "NAVTRACK_REQUIRE_CHROMIUM is set: install chromium"
    html = write_run_playback(shape_run, tmp_path / "playback.html")
    shot = tmp_path / "shot.png"
    completed = _headless(html, tmp_path / "chromium", 500, f"--screenshot={shot}")
    assert shot.is_file(), completed.stderr[-2000:]
    image = (matplotlib.image.imread(shot)[..., :3] * 255).round()
    assert image.shape == (WINDOW[1], WINDOW[0], 3)
    background = np.all(np.abs(image - np.array(BACKGROUND_RGB) * 255) <= 3, axis=-1)
    assert background.mean() > 0.3  # WebGL drew the page
    position, target = _camera(_commands(html.read_text()))
    world = shape_run.scenario.workspace.shape_world()
    scale = enclosing_radius(world.boundary) / 0.5

    def around(point):  # the 3 x 3 pixels about where `point` is drawn
        pixels, _ = _pixels([point], position, target)
        column, row = (int(value) for value in pixels[0])
        return image[row - 1 : row + 2, column - 1 : column + 2].reshape(-1, 3)

    # The superellipsoid obstacles' tops (z = 0.04 scale) are dark, as the
    # paper's cylinders are in its browser test.
    for shape in world.obstacles[1:]:
        assert around([*shape.center, 0.04 * scale]).max() < 80, shape.center
    # The wall's band is blue at the middle of its top, at either end of X.
    for x in superellipse_outline(world.boundary, 4)[[0, 2]]:
        normal = surface_normals(world.boundary, x[np.newaxis])[0]
        middle = [*(x + 0.005 * scale * normal), 0.02 * scale]
        pixels = around(middle)
        assert np.max(pixels[:, 2] - pixels[:, 0]) > 60, (x, pixels)
