"""A self-contained meshcat playback of logged path-tracking runs.

The runs are simulated without a visualiser (diagrams/run_scenario.py builds
analysis diagrams); this module replays their logged joint trajectories
through a visualisation-only diagram, records the frames with
MeshcatVisualizer's recording and exports the page with Meshcat.StaticHtml():

    (q of each run at frame time t_k) --> [plant: one model per run + workspace]
        --> SceneGraph --> MeshcatVisualizer (recording) --> StaticHtml()

Any model works (the paper's arm, a spatial arm, a mobile base: q of any
width), in a task space of d = 2 or 3 coordinates, d being the length of the
workspace's centres. Each run gets its own copy of the model, a model instance
named after the run, so the meshcat scene tree lists the runs under
``/drake/visualizer`` and its check boxes hide or show each one. The workspace
(obstacles and wall, spheres and superellipsoids) is
diagrams/workspace_geometry.py's visual geometry, and so are the collision
spheres of ``arm.collision_spheres``: translucent balls fixed to each model's
links, which the recording moves with the links (no track of their own).
Lines and markers live under ``/overlays``:

    /overlays/reference_path        the closed reference path, from the
                                    caller's points (any path)
    /overlays/reference_circle      or, without them, path.circle over one turn
    /overlays/<run>/trace/<j>       the end-effector trace, in segments that
                                    appear as the recording reaches them
    /overlays/<run>/start           p_WE(0)
    /overlays/<run>/exit            where the run left F (when it did)
    /overlays/<run>/reference       phi_x(r(t)), moving with the recording

In 2-D the task space is the plane z = 0 and the overlays float at a height
above the obstacles (overlay_height); in 3-D they are drawn where they are.
Sizes and heights scale with the workspace (geometry_scale: rho_1 / 0.5 m, or
a superellipsoid wall's enclosing radius / 0.5 m), so the paper's workspace
looks as it always has.

The page embeds meshcat.js and the recording, so it opens from disk with no
network and no running Python. write_playback() does it all in one call:
record the runs and write the page atomically.
"""

import gc
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    RoleAssign,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder

from diagrams.atomic_files import write_text_atomically
from diagrams.scenario import Scenario
from diagrams.workspace_geometry import (
    OBSTACLE_HEIGHT,
    PAPER_BOUNDARY_RADIUS,
    boundary_radius,
    geometry_scale,
    register_collision_spheres,
    register_workspace_geometry,
    task_dimension,
)
from models import ConfigureParser
from systems.navigation_function import ShapeWorld, SphereWorld
from systems.shapes import Sphere as SphereShape

# In 2-D, lines and markers float just above the obstacle cylinders (centred on
# the arm's plane z = 0), so neither the obstacles nor the links hide them.
# These are the sizes for the paper's workspace; other workspaces scale them by
# geometry_scale().
OVERLAY_HEIGHT = OBSTACLE_HEIGHT / 2 + 0.005  # [m]
ARM_LIFT = 0.002  # [m]
REFERENCE_DOT_RADIUS = 0.01  # [m]
START_MARKER_RADIUS = 0.008  # [m]
EXIT_MARKER_RADIUS = 0.012  # [m]
LINE_WIDTH = 2.0  # [pixels]
VISUALIZER_PREFIX = "visualizer"
"""The MeshcatVisualizer's folder: arm `name` is /drake/visualizer/<name>."""
BACKGROUND_RGB = (0.93, 0.94, 0.96)
"""The page's background colour (top and bottom of meshcat's gradient)."""
REFERENCE_RGBA = Rgba(0.35, 0.35, 0.35, 1.0)

# The paper's workspace: from above at about 70 degrees, looking at the middle
# of what the arm can cover while its end effector is in F (the workspace,
# x in [0, 1] and |y| <= 0.5, and the elbow, which reaches x = -0.14 and
# y = -0.5 while the end effector rounds the circle near the base). The target
# sits a little towards the camera so that the perspective's larger near half
# stays in view: the scene fills about 60 % of a 4:3 window's height at any
# time.
CAMERA_TARGET = (0.42, -0.05, 0.0)  # [m], world frame
CAMERA_POSITION = (0.42, -0.40, 0.92)  # [m], world frame
PAPER_BOUNDARY_CENTER = (0.5, 0.0)  # [m], the wall O_1 of Section 5

# Any other workspace: the camera looks at the centre of a sphere that holds
# the wall and every model's fixed base, from CAMERA_DISTANCE_FACTOR times the
# distance at which that sphere would just touch the top and bottom of meshcat's
# default view (a perspective camera with a 75 degree vertical field of view;
# a window wider than tall shows more sideways).
CAMERA_VERTICAL_FIELD_OF_VIEW = np.radians(75.0)
CAMERA_DISTANCE_FACTOR = 1.2
CAMERA_ELEVATION_2D = np.radians(70.0)  # from -y, as for the paper's workspace
CAMERA_ELEVATION_3D = np.radians(25.0)
CAMERA_AZIMUTH_3D = np.radians(-70.0)  # from +x towards +y: mostly from -y


@dataclass(frozen=True)
class ArmStyle:
    """How one run's model and trace are drawn.

    Attributes:
        name: the run's name; its model is the model instance ``name`` in the
            scene tree.
        trace_color: colour of the end-effector trace and markers.
        arm_color: colour of every link of this model, or None for the URDF's.
    """

    name: str
    trace_color: Rgba
    arm_color: Rgba | None = None


@dataclass
class PlaybackRun:
    """The logged data of one run that the playback needs.

    N is the number of samples, n the model's number of positions and d the
    task dimension (2 or 3).

    Attributes:
        name: the ArmStyle.name of the model that plays it.
        t: sample times [s], shape (N,), non-decreasing.
        q: joint positions, shape (N, n) [rad or m].
        p_WE: end-effector positions, shape (N, d) [m].
        exit_point: where the end effector left F, shape (d,), or None. After
            its last sample a run holds its final pose.
        reference: phi_x(r(t)), the point of the path the run is tracking,
            shape (N, d) [m], drawn as a dot in the run's colour; or None.
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    p_WE: np.ndarray
    exit_point: np.ndarray | None = None
    reference: np.ndarray | None = None


@dataclass
class PlaybackHandles:
    """Named parts of the playback diagram.

    Attributes:
        plant: the plant holding one model per ArmStyle and the workspace.
        scene_graph: its SceneGraph.
        visualizer: the MeshcatVisualizer.
        model_instances: each model's instance, by ArmStyle.name.
    """

    plant: MultibodyPlant
    scene_graph: SceneGraph
    visualizer: MeshcatVisualizer
    model_instances: dict[str, ModelInstanceIndex] = field(default_factory=dict)


def make_playback_diagram(
    scenario: Scenario,
    *,
    meshcat: Meshcat,
    arms: Sequence[ArmStyle],
    frames_per_second: float = 64.0,
) -> tuple[Diagram, PlaybackHandles]:
    """Builds the visualisation-only diagram: one model per style, the workspace.

    Each model carries the scenario's collision spheres (arm.collision_spheres,
    guarded or only measured) as translucent visual geometry on its links,
    which keeps its own colour when the style recolours the model.

    Args:
        scenario: the scenario whose model and workspace are drawn.
        meshcat: the Meshcat to draw in.
        arms: one style per run; names must be distinct.
        frames_per_second: the visualiser's publish rate, which is the
            recording's frame rate.

    Returns:
        (diagram, handles). The plant is never simulated: its positions are
        set from the logged runs.

    Raises:
        ValueError: no style, two styles share a name, a collision sphere
            names a frame the model does not have, or the workspace is
            neither 2-D nor 3-D.
    """
    names = [arm.name for arm in arms]
    if not names:
        raise ValueError("arms is empty: the playback needs one ArmStyle per run")
    if len(set(names)) != len(names):
        raise ValueError(f"arms share a name ({names}); each run needs its own")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    instances = {}
    spheres = scenario.arm.collision_spheres_of_world()
    sphere_ids = set()
    for arm in arms:
        # The prefix keeps the instances' names distinct while parsing; the
        # rename gives the scene tree the run's name.
        parser = Parser(plant, arm.name)
        ConfigureParser(parser)
        if "://" in scenario.arm.urdf:
            (instance,) = parser.AddModelsFromUrl(scenario.arm.urdf)
        else:
            (instance,) = parser.AddModels(scenario.arm.urdf)
        plant.RenameModelInstance(instance, arm.name)
        instances[arm.name] = instance
        sphere_ids.update(register_collision_spheres(plant, spheres, instance))
    register_workspace_geometry(plant, playback_world(scenario))
    plant.Finalize()
    for arm in arms:
        if arm.arm_color is not None:
            _recolor(plant, scene_graph, instances[arm.name], arm.arm_color, sphere_ids)
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder,
        scene_graph,
        meshcat,
        MeshcatVisualizerParams(
            publish_period=1.0 / frames_per_second, prefix=VISUALIZER_PREFIX
        ),
    )
    diagram = builder.Build()
    diagram.set_name("playback")
    return diagram, PlaybackHandles(
        plant=plant,
        scene_graph=scene_graph,
        visualizer=visualizer,
        model_instances=instances,
    )


def playback_world(scenario: Scenario) -> SphereWorld | ShapeWorld:
    """The workspace the playback draws: the SphereWorld of a workspace of
    spheres (today's scene, whatever the collision spheres), else the
    ShapeWorld of its shapes (the collision spheres are drawn on the links,
    not as part of the workspace)."""
    if scenario.workspace.spheres_only:
        return scenario.workspace.sphere_world()
    return scenario.workspace.shape_world()


def _recolor(plant, scene_graph, instance, color: Rgba, keep=frozenset()) -> None:
    """Gives every visual geometry of `instance` the colour `color`, except
    the geometry ids in `keep` (the collision spheres keep their own)."""
    inspector = scene_graph.model_inspector()
    drake_logger = logging.getLogger("drake")
    level = drake_logger.level
    # SceneGraph warns on every illustration update that it must precede the
    # visualiser's initialisation; it does here (no context exists yet).
    drake_logger.setLevel(logging.ERROR)
    try:
        for body_index in plant.GetBodyIndices(instance):
            body = plant.get_body(body_index)
            for geometry_id in plant.GetVisualGeometriesForBody(body):
                if geometry_id in keep:
                    continue
                properties = inspector.GetIllustrationProperties(geometry_id)
                if properties is None:
                    continue
                properties.UpdateProperty("phong", "diffuse", color)
                scene_graph.AssignRole(
                    plant.get_source_id(), geometry_id, properties, RoleAssign.kReplace
                )
    finally:
        drake_logger.setLevel(level)


def is_paper_workspace(world: SphereWorld | ShapeWorld) -> bool:
    """Whether `world`'s wall is the paper's: centre (0.5, 0), radius 0.5 m."""
    if isinstance(world, ShapeWorld) and not isinstance(world.boundary, SphereShape):
        return False
    return (
        task_dimension(world) == 2
        and np.array_equal(world.boundary_center, PAPER_BOUNDARY_CENTER)
        and boundary_radius(world) == PAPER_BOUNDARY_RADIUS
    )


def bounding_sphere(
    center: np.ndarray, radius: float, points: np.ndarray
) -> tuple[np.ndarray, float]:
    """A sphere that holds the sphere (center, radius) and every point.

    The points are taken in turn, each growing the sphere just enough to
    reach it (so the result holds all of them, though it is not always the
    smallest such sphere).

    Args:
        center: shape (k,).
        radius: >= 0.
        points: shape (m, k).

    Returns:
        (centre, radius).
    """
    center = np.array(center, dtype=float)
    radius = float(radius)
    for point in np.asarray(points, dtype=float).reshape(-1, center.size):
        offset = point - center
        distance = float(np.linalg.norm(offset))
        if distance > radius:
            grown = (distance + radius) / 2
            center = center + (grown - radius) / distance * offset
            radius = grown
    return center, radius


def camera_pose(
    world: SphereWorld | ShapeWorld, fixed_points: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Where the playback's camera stands and what it looks at.

    For the paper's workspace, CAMERA_POSITION and CAMERA_TARGET. Otherwise
    the camera looks at the centre c of a sphere (c, R) holding the wall and
    `fixed_points`, from the distance CAMERA_DISTANCE_FACTOR R / sin(fov / 2)
    (fov: meshcat's vertical field of view), so that the whole sphere is in
    view: in 2-D from -y at CAMERA_ELEVATION_2D above the plane z = 0, in 3-D
    obliquely (CAMERA_AZIMUTH_3D, CAMERA_ELEVATION_3D).

    Args:
        world: the workspace F; a superellipsoid wall counts as its
            enclosing ball (workspace_geometry.boundary_radius).
        fixed_points: world points that must be in view too (e.g. the bases
            of fixed-base models), shape (m, 3); in 2-D only their x and y
            count.

    Returns:
        (camera position, target), each shape (3,), in the world frame [m].
    """
    if is_paper_workspace(world):
        return np.array(CAMERA_POSITION), np.array(CAMERA_TARGET)
    d = task_dimension(world)
    points = np.zeros((0, 3)) if fixed_points is None else np.asarray(fixed_points)
    center, radius = bounding_sphere(
        world.boundary_center, boundary_radius(world), points.reshape(-1, 3)[:, :d]
    )
    target = np.zeros(3)
    target[:d] = center
    if d == 2:
        elevation, azimuth = CAMERA_ELEVATION_2D, -np.pi / 2
    else:
        elevation, azimuth = CAMERA_ELEVATION_3D, CAMERA_AZIMUTH_3D
    direction = np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    distance = (
        CAMERA_DISTANCE_FACTOR * radius / np.sin(CAMERA_VERTICAL_FIELD_OF_VIEW / 2)
    )
    return target + distance * direction, target


def circle_points(
    center: Sequence[float],
    radius: float,
    normal: Sequence[float] | None = None,
    samples: int = 361,
) -> np.ndarray:
    """Points of a circle over one turn, the first repeated at the end.

    Args:
        center: shape (d,), d = 2 or 3.
        radius: the circle's radius.
        normal: the circle's axis, shape (3,); needed in 3-D only.
        samples: the number of points returned.

    Returns:
        shape (samples, d).

    Raises:
        ValueError: a 3-D circle without a (non-zero) normal.
    """
    center = np.asarray(center, dtype=float)
    angles = np.linspace(0.0, 2.0 * np.pi, samples)
    if center.size == 2:
        return center + radius * np.column_stack([np.cos(angles), np.sin(angles)])
    n = None if normal is None else np.asarray(normal, dtype=float)
    if n is None or n.shape != (3,) or not np.linalg.norm(n) > 0.0:
        raise ValueError(
            f"a 3-D circle needs a non-zero normal of 3 coordinates, got {normal!r}; "
            "set path.circle.normal or pass reference_points"
        )
    n = n / np.linalg.norm(n)
    # Any orthonormal pair (u, v) spanning the circle's plane draws it.
    u = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return center + radius * (np.outer(np.cos(angles), u) + np.outer(np.sin(angles), v))


class Playback:
    """Draws the workspace and the models in a Meshcat, records runs, exports HTML.

    Construction draws the scene (live viewers see it at once); record()
    replays runs into the Meshcat's recording; static_html() returns the page.
    """

    def __init__(
        self,
        scenario: Scenario,
        meshcat: Meshcat,
        arms: Sequence[ArmStyle],
        *,
        frames_per_second: float = 64.0,
        trace_segment_duration: float = 0.1,
        reference_points: np.ndarray | None = None,
    ):
        """
        Args:
            scenario: the scenario of the runs (model, workspace, path).
            meshcat: the Meshcat to draw in; its scene is cleared first.
            arms: one style per run to be recorded.
            frames_per_second: the recording's frame rate.
            trace_segment_duration: each trace is cut into segments of this
                many seconds of the run, each shown from its start time on [s].
            reference_points: points of the closed reference path in task
                space, shape (N, d), drawn as /overlays/reference_path; None
                draws path.circle (when the scenario has one) as
                /overlays/reference_circle.

        Raises:
            ValueError: reference_points is not an (N, d) array of finite
                numbers with N >= 2, a style is invalid (see
                make_playback_diagram), or a rate is not positive.
        """
        if not frames_per_second > 0.0:
            raise ValueError(
                f"frames_per_second must be positive, got {frames_per_second}"
            )
        if not trace_segment_duration > 0.0:
            raise ValueError(
                f"trace_segment_duration must be positive, got {trace_segment_duration}"
            )
        world = playback_world(scenario)
        self._d = task_dimension(world)
        self._scale = geometry_scale(world)
        # Checked before the Meshcat is touched: bad input leaves it as it was.
        self._reference_line = _reference_line(
            scenario, self._check_points(reference_points, "reference_points")
        )
        self._meshcat = meshcat
        self._scenario = scenario
        self._world = world
        self._styles = {arm.name: arm for arm in arms}
        self._fps = float(frames_per_second)
        self._segment_duration = float(trace_segment_duration)
        meshcat.Delete()
        meshcat.DeleteRecording()
        self._diagram, self._handles = make_playback_diagram(
            scenario, meshcat=meshcat, arms=arms, frames_per_second=self._fps
        )
        self._context = self._diagram.CreateDefaultContext()
        self._draw_static_scene()
        self.show({})
        # Where models overlap (all of them at t = 0) their coplanar faces
        # would flicker; each further model is drawn a little higher. The
        # visualiser sets each body's pose relative to its model instance's
        # folder, so the lift moves a whole model.
        for i, arm in enumerate(arms):
            meshcat.SetTransform(
                f"/drake/{VISUALIZER_PREFIX}/{arm.name}",
                RigidTransform([0.0, 0.0, i * ARM_LIFT * self._scale]),
            )

    @property
    def handles(self) -> PlaybackHandles:
        """The playback diagram's plant, scene graph, visualiser and models."""
        return self._handles

    @property
    def task_dimension(self) -> int:
        """d, the number of task coordinates (2 or 3)."""
        return self._d

    @property
    def overlay_height(self) -> float:
        """The height z of 2-D lines and markers [m] (3-D: unused)."""
        return OVERLAY_HEIGHT * self._scale

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(camera position, target) of the page's view, see camera_pose()."""
        return camera_pose(self._world, self._fixed_base_points())

    def _fixed_base_points(self) -> np.ndarray:
        """World origins of the bodies welded to the world, one row per body."""
        plant = self._handles.plant
        context = plant.CreateDefaultContext()
        points = [
            body.EvalPoseInWorld(context).translation()
            for body in plant.GetBodiesWeldedTo(plant.world_body())
            if body.index() != plant.world_body().index()
        ]
        return np.array(points).reshape(-1, 3)

    def _check_points(self, points, what: str) -> np.ndarray | None:
        if points is None:
            return None
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != self._d or points.shape[0] < 2:
            raise ValueError(
                f"{what} must have shape (N, {self._d}) with N >= 2 for this "
                f"{self._d}-D workspace, got shape {points.shape}"
            )
        if not np.all(np.isfinite(points)):
            raise ValueError(f"{what} holds values that are not finite")
        return points

    def _draw_static_scene(self) -> None:
        meshcat = self._meshcat
        if self._reference_line is not None:
            path, points = self._reference_line
            meshcat.SetLine(path, self._lift(points).T, LINE_WIDTH, REFERENCE_RGBA)
        # In 2-D the grid lies in the arm's plane and would cross every link;
        # in 3-D it would slice through the workspace's lower half.
        meshcat.SetProperty("/Grid", "visible", False)
        meshcat.SetProperty("/Axes", "visible", False)
        meshcat.SetProperty("/Background", "top_color", list(BACKGROUND_RGB))
        meshcat.SetProperty("/Background", "bottom_color", list(BACKGROUND_RGB))
        position, target = self.camera_pose()
        meshcat.SetCameraPose(position, target)

    def show(self, positions: dict[str, np.ndarray]) -> None:
        """Publishes the models at joint positions by name (live, not recorded).

        Raises:
            ValueError: a name is not one of the styles', or its q has the
                wrong size.
        """
        for name, q in positions.items():
            self._check_positions(name, np.asarray(q, dtype=float).reshape(-1))
        self._set_positions(positions)
        self._context.SetTime(0.0)
        visualizer = self._handles.visualizer
        visualizer.ForcedPublish(visualizer.GetMyContextFromRoot(self._context))

    def _check_positions(self, name: str, q: np.ndarray) -> None:
        if name not in self._styles:
            raise ValueError(
                f"no ArmStyle is named {name!r}; the styles are {list(self._styles)}"
            )
        n = self._handles.plant.num_positions(self._handles.model_instances[name])
        if q.size != n:
            raise ValueError(
                f"the model of {name!r} has {n} positions, got q of size {q.size}"
            )

    def _set_positions(self, positions: dict[str, np.ndarray]) -> None:
        plant = self._handles.plant
        plant_context = plant.GetMyMutableContextFromRoot(self._context)
        for name, q in positions.items():
            plant.SetPositions(plant_context, self._handles.model_instances[name], q)

    def _check_run(self, run: PlaybackRun) -> None:
        """Raises ValueError naming what in `run` does not fit the playback."""
        if run.name not in self._styles:
            raise ValueError(
                f"run {run.name!r} has no ArmStyle; the styles are {list(self._styles)}"
            )
        t = np.asarray(run.t, dtype=float)
        if t.ndim != 1 or t.size == 0:
            raise ValueError(
                f"run {run.name!r}: t must be a non-empty 1-D array, got shape "
                f"{t.shape}"
            )
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0.0):
            raise ValueError(f"run {run.name!r}: t must be finite and non-decreasing")
        n = self._handles.plant.num_positions(self._handles.model_instances[run.name])
        d = self._d
        shapes = {"q": (t.size, n), "p_WE": (t.size, d)}
        if run.reference is not None:
            shapes["reference"] = (t.size, d)
        if run.exit_point is not None:
            shapes["exit_point"] = (d,)
        for key, shape in shapes.items():
            value = np.asarray(getattr(run, key), dtype=float)
            if value.shape != shape:
                raise ValueError(
                    f"run {run.name!r}: {key} must have shape {shape} ({t.size} "
                    f"samples, {n} positions, d = {d}), got {value.shape}"
                )
            if not np.all(np.isfinite(value)):
                raise ValueError(
                    f"run {run.name!r}: {key} holds values that are not finite"
                )

    def record(self, runs: Sequence[PlaybackRun]) -> None:
        """Replays `runs` into the recording and publishes it to live viewers.

        The recording lasts as long as the longest run; a shorter run (one
        that left F) holds its last pose, and its exit marker appears then.

        Raises:
            ValueError: no runs, two runs share a name, or a run's arrays do
                not fit (see PlaybackRun for the shapes).
        """
        if not runs:
            raise ValueError("runs is empty: there is nothing to record")
        names = [run.name for run in runs]
        if len(set(names)) != len(names):
            raise ValueError(f"runs share a name ({names}); each needs its own model")
        for run in runs:
            self._check_run(run)
        visualizer = self._handles.visualizer
        duration = max(float(run.t[-1]) for run in runs)
        visualizer_context = visualizer.GetMyContextFromRoot(self._context)
        animation = visualizer.StartRecording(set_transforms_while_recording=False)
        for k in range(int(np.floor(duration * self._fps + 1e-9)) + 1):
            # The recording files a publish at floor(t fps): the offset keeps
            # frame k from rounding down to k - 1.
            time = (k + 1e-6) / self._fps
            self._set_positions({run.name: _sample(run, time) for run in runs})
            self._context.SetTime(time)
            visualizer.ForcedPublish(visualizer_context)
        visualizer.StopRecording()
        self._animate_references(animation, runs, duration)
        for run in runs:
            appearances = self._draw_trace(run) + self._draw_markers(run)
            for path, start in appearances:
                # Hidden until the recording reaches `start`.
                if start > 0.0:
                    animation.SetProperty(0, path, "visible", False)
                animation.SetProperty(animation.frame(start), path, "visible", True)
        animation.set_autoplay(True)
        animation.set_clamp_when_finished(True)
        visualizer.PublishRecording()
        self._meshcat.Flush()

    def _animate_references(self, animation, runs, duration: float) -> None:
        """A dot per run at phi_x(r(t)): where on the path its reference is."""
        times = np.arange(animation.frame(duration) + 1) / self._fps
        for run in runs:
            if run.reference is None:
                continue
            path = f"/overlays/{run.name}/reference"
            color = self._styles[run.name].trace_color
            self._meshcat.SetObject(
                path,
                Sphere(REFERENCE_DOT_RADIUS * self._scale),
                Rgba(color.r(), color.g(), color.b(), 0.6),
            )
            reference = np.asarray(run.reference, dtype=float)
            points = self._lift(
                np.column_stack(
                    [np.interp(times, run.t, reference[:, i]) for i in range(self._d)]
                )
            )
            self._meshcat.SetTransform(path, RigidTransform(points[0]))
            for k in range(times.size):
                animation.SetTransform(k, path, RigidTransform(points[k]))

    def _draw_markers(self, run: PlaybackRun) -> list[tuple[str, float]]:
        """Draws the start and exit markers; returns (path, time shown from)."""
        meshcat = self._meshcat
        start = f"/overlays/{run.name}/start"
        meshcat.SetObject(
            start, Sphere(START_MARKER_RADIUS * self._scale), Rgba(0, 0, 0, 1)
        )
        p_WE = np.asarray(run.p_WE, dtype=float)
        meshcat.SetTransform(start, RigidTransform(self._lift(p_WE[:1])[0]))
        if run.exit_point is None:
            return [(start, 0.0)]
        exit_ = f"/overlays/{run.name}/exit"
        meshcat.SetObject(
            exit_,
            Sphere(EXIT_MARKER_RADIUS * self._scale),
            self._styles[run.name].trace_color,
        )
        exit_point = np.asarray(run.exit_point, dtype=float).reshape(1, -1)
        meshcat.SetTransform(exit_, RigidTransform(self._lift(exit_point)[0]))
        return [(start, 0.0), (exit_, float(run.t[-1]))]

    def _draw_trace(self, run: PlaybackRun) -> list[tuple[str, float]]:
        """Draws the trace in segments; returns (path, start time) of each."""
        color = self._styles[run.name].trace_color
        t = np.asarray(run.t, dtype=float)
        p_WE = np.asarray(run.p_WE, dtype=float)
        t_end = float(t[-1])
        starts = np.arange(0.0, t_end, self._segment_duration)
        segments = []
        for j, start in enumerate(starts):
            stop = min(start + self._segment_duration, t_end)
            # Each segment shares its end point with the next, so the trace
            # has no gaps.
            inside = (t >= start) & (t <= stop)
            indices = np.flatnonzero(inside)
            if indices.size == 0:
                continue
            last = min(indices[-1] + 1, t.size - 1)
            indices = np.arange(max(indices[0] - 1, 0), last + 1)
            # At most ~200 vertices per segment: the page stays small and the
            # line is still smooth at the recording's frame rate.
            step = max(1, indices.size // 200)
            indices = np.unique(np.concatenate([indices[::step], indices[-1:]]))
            path = f"/overlays/{run.name}/trace/{j:03d}"
            self._meshcat.SetLine(path, self._lift(p_WE[indices]).T, LINE_WIDTH, color)
            segments.append((path, float(start)))
        return segments

    def _lift(self, points: np.ndarray) -> np.ndarray:
        """Task-space points (m, d) as world points (m, 3) for the overlays."""
        if self._d == 3:
            return np.asarray(points, dtype=float)
        return np.column_stack(
            [points[:, 0], points[:, 1], np.full(len(points), self.overlay_height)]
        )

    def static_html(self) -> str:
        """The self-contained page: scene, camera and recording."""
        return self._meshcat.StaticHtml()


def _reference_line(
    scenario: Scenario, points: np.ndarray | None
) -> tuple[str, np.ndarray] | None:
    """(meshcat path, closed (N, d) points) of the reference line, or None."""
    if points is not None:
        if not np.array_equal(points[0], points[-1]):
            points = np.vstack([points, points[:1]])  # the path is closed
        return "/overlays/reference_path", points
    circle = getattr(scenario.path, "circle", None)
    if circle is None:
        return None
    return "/overlays/reference_circle", circle_points(
        circle.center, circle.radius, getattr(circle, "normal", None)
    )


def _sample(run: PlaybackRun, time: float) -> np.ndarray:
    """q of `run` at `time`, linearly interpolated, held after its last sample."""
    q = np.asarray(run.q, dtype=float)
    return np.array([np.interp(time, run.t, q[:, j]) for j in range(q.shape[1])])


def write_playback(
    scenario: Scenario,
    runs: list[PlaybackRun],
    styles: list[ArmStyle],
    filename,
    *,
    reference_points: np.ndarray | None = None,
    meshcat: Meshcat | None = None,
) -> Path:
    """Records `runs` and writes the self-contained page to `filename`.

    The file is written atomically (a temporary file renamed over it), so an
    interrupted run leaves either the old page or the new one.

    Args:
        scenario: the scenario of the runs.
        runs: the logged runs, one per style.
        styles: how each run is drawn (ArmStyle.name = PlaybackRun.name).
        filename: the HTML file to write; its folder is created if needed.
        reference_points: the closed reference path, shape (N, d), or None
            for path.circle (see Playback).
        meshcat: the Meshcat to record in (live viewers see the recording);
            None starts one on localhost, whose server stops once this
            function returns.

    Returns:
        The path of the written file.

    Raises:
        ValueError: as Playback and Playback.record.
    """
    owned = meshcat is None
    if owned:
        meshcat = start_meshcat(host="localhost")
    try:
        viewer = Playback(scenario, meshcat, styles, reference_points=reference_points)
        viewer.record(runs)
        path = Path(filename)
        write_text_atomically(viewer.static_html(), path)
    finally:
        if owned:
            # A pydrake diagram holds its visualiser's Meshcat in a reference
            # cycle: only the cycle collector frees it and stops its server.
            viewer = meshcat = None
            gc.collect()
    return path


DEFAULT_MESHCAT_PORT = 7000  # Drake's first choice


def start_meshcat(
    *, host: str = "localhost", port: int | None = None, notify=None
) -> Meshcat:
    """Starts a Meshcat server, on the loopback interface unless told otherwise.

    Drake's own default listens on all interfaces, which exposes the
    visualiser and its control channel to the network; exposing it here takes
    an explicit `host` (e.g. "0.0.0.0").

    Args:
        host: the interface to listen on.
        port: the port to try first (default 7000); when it is taken, the next
            free one up to 99 ports above is used, and `notify` is told.
        notify: called with one line of text for the user, or None.

    Raises:
        RuntimeError: no port is free in that range.
    """
    first = DEFAULT_MESHCAT_PORT if port is None else int(port)
    for candidate in range(first, first + 100):
        try:
            meshcat = Meshcat(MeshcatParams(host=host, port=candidate))
        except RuntimeError:
            continue
        if candidate != first and notify is not None:
            notify(f"Meshcat port {first} is taken; using port {candidate}")
        return meshcat
    raise RuntimeError(f"no free port for Meshcat in {first} to {first + 99}")
