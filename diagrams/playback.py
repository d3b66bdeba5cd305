"""A self-contained meshcat playback of logged path-tracking runs.

The runs are simulated without a visualiser (diagrams/run_scenario.py builds
analysis diagrams); this module replays their logged joint trajectories
through a visualisation-only diagram, records the frames with
MeshcatVisualizer's recording and exports the page with Meshcat.StaticHtml():

    (q of each run at frame time t_k) --> [plant: one arm per run + workspace]
        --> SceneGraph --> MeshcatVisualizer (recording) --> StaticHtml()

Each run gets its own copy of the arm, a model instance named after the run,
so the meshcat scene tree lists the runs under ``/drake/visualizer`` and its
check boxes hide or show each one. The workspace (obstacles, wall ring) is
the same visual geometry diagrams/path_tracking.py registers for the closed
loop. Lines and markers live under ``/overlays``:

    /overlays/reference_circle      phi_x(r) over one turn
    /overlays/<run>/trace/<j>       the end-effector trace, in segments that
                                    appear as the recording reaches them
    /overlays/<run>/start           p_WE(0)
    /overlays/<run>/exit            where the run left F (when it did)
    /overlays/<run>/reference       phi_x(r(t)), moving with the recording

The page embeds meshcat.js and the recording, so it opens from disk with no
network and no running Python.
"""

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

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

from diagrams.path_tracking import OBSTACLE_HEIGHT, register_workspace_geometry
from diagrams.scenario import Scenario
from models import ConfigureParser

# Lines and markers float just above the obstacle cylinders (centred on the
# arm's plane z = 0), so neither the obstacles nor the links hide them.
OVERLAY_HEIGHT = OBSTACLE_HEIGHT / 2 + 0.005  # [m]
ARM_LIFT = 0.002  # [m]
VISUALIZER_PREFIX = "visualizer"
"""The MeshcatVisualizer's folder: arm `name` is /drake/visualizer/<name>."""
BACKGROUND_RGB = (0.93, 0.94, 0.96)
"""The page's background colour (top and bottom of meshcat's gradient)."""

# From above at about 70 degrees, looking at the middle of what the arm can
# cover while its end effector is in F (the workspace, x in [0, 1] and
# |y| <= 0.5, and the elbow, which reaches x = -0.14 and y = -0.5 while the
# end effector rounds the circle near the base). The target sits a little
# towards the camera so that the perspective's larger near half stays in view:
# the scene fills about 60 % of a 4:3 window's height at any time.
CAMERA_TARGET = (0.42, -0.05, 0.0)  # [m], world frame
CAMERA_POSITION = (0.42, -0.40, 0.92)  # [m], world frame


@dataclass(frozen=True)
class ArmStyle:
    """How one run's arm and trace are drawn.

    Attributes:
        name: the run's name; its arm is the model instance ``name`` in the
            scene tree.
        trace_color: colour of the end-effector trace and markers.
        arm_color: colour of every link of this arm, or None for the URDF's.
    """

    name: str
    trace_color: Rgba
    arm_color: Rgba | None = None


@dataclass
class PlaybackRun:
    """The logged data of one run that the playback needs.

    Attributes:
        name: the ArmStyle.name of the arm that plays it.
        t: sample times [s], shape (N,), increasing.
        q: joint positions, shape (N, 2) [rad].
        p_WE: end-effector positions, shape (N, 2) [m].
        exit_point: where the end effector left F, shape (2,), or None. After
            its last sample a run holds its final pose.
        reference: phi_x(r(t)), the point of the path the run is tracking,
            shape (N, 2) [m], drawn as a dot in the run's colour; or None.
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
        plant: the plant holding one arm per ArmStyle and the workspace.
        scene_graph: its SceneGraph.
        visualizer: the MeshcatVisualizer.
        model_instances: each arm's model instance, by ArmStyle.name.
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
    """Builds the visualisation-only diagram: one arm per style, the workspace.

    Args:
        scenario: the scenario whose arm and workspace are drawn.
        meshcat: the Meshcat to draw in.
        arms: one style per run; names must be distinct.
        frames_per_second: the visualiser's publish rate, which is the
            recording's frame rate.

    Returns:
        (diagram, handles). The plant is never simulated: its positions are
        set from the logged runs.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    instances = {}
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
    register_workspace_geometry(plant, scenario.workspace.sphere_world())
    plant.Finalize()
    for arm in arms:
        if arm.arm_color is not None:
            _recolor(plant, scene_graph, instances[arm.name], arm.arm_color)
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


def _recolor(plant, scene_graph, instance, color: Rgba) -> None:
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
                properties = inspector.GetIllustrationProperties(geometry_id)
                if properties is None:
                    continue
                properties.UpdateProperty("phong", "diffuse", color)
                scene_graph.AssignRole(
                    plant.get_source_id(), geometry_id, properties, RoleAssign.kReplace
                )
    finally:
        drake_logger.setLevel(level)


class Playback:
    """Draws the workspace and the arms in a Meshcat, records runs, exports HTML.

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
    ):
        """
        Args:
            scenario: the scenario of the runs (arm, workspace, path).
            meshcat: the Meshcat to draw in; its scene is cleared first.
            arms: one style per run to be recorded.
            frames_per_second: the recording's frame rate.
            trace_segment_duration: each trace is cut into segments of this
                many seconds of the run, each shown from its start time on [s].
        """
        self._meshcat = meshcat
        self._scenario = scenario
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
        # Where arms overlap (all of them at t = 0) their coplanar faces would
        # flicker; each further arm is drawn ARM_LIFT higher. The visualiser
        # sets each body's pose relative to its model instance's folder, so
        # the lift moves a whole arm.
        for i, arm in enumerate(arms):
            meshcat.SetTransform(
                f"/drake/{VISUALIZER_PREFIX}/{arm.name}",
                RigidTransform([0.0, 0.0, i * ARM_LIFT]),
            )

    @property
    def handles(self) -> PlaybackHandles:
        return self._handles

    def _draw_static_scene(self) -> None:
        meshcat = self._meshcat
        circle = self._scenario.path.circle
        angles = np.linspace(0.0, 2.0 * np.pi, 361)
        meshcat.SetLine(
            "/overlays/reference_circle",
            np.vstack(
                [
                    circle.center[0] + circle.radius * np.cos(angles),
                    circle.center[1] + circle.radius * np.sin(angles),
                    np.full(angles.size, OVERLAY_HEIGHT),
                ]
            ),
            2.0,
            Rgba(0.35, 0.35, 0.35, 1.0),
        )
        # The grid lies in the arm's plane and would cross every link.
        meshcat.SetProperty("/Grid", "visible", False)
        meshcat.SetProperty("/Axes", "visible", False)
        meshcat.SetProperty("/Background", "top_color", list(BACKGROUND_RGB))
        meshcat.SetProperty("/Background", "bottom_color", list(BACKGROUND_RGB))
        meshcat.SetCameraPose(np.array(CAMERA_POSITION), np.array(CAMERA_TARGET))

    def show(self, positions: dict[str, np.ndarray]) -> None:
        """Publishes the arms at joint positions by name (live, not recorded)."""
        self._set_positions(positions)
        self._context.SetTime(0.0)
        visualizer = self._handles.visualizer
        visualizer.ForcedPublish(visualizer.GetMyContextFromRoot(self._context))

    def _set_positions(self, positions: dict[str, np.ndarray]) -> None:
        plant = self._handles.plant
        plant_context = plant.GetMyMutableContextFromRoot(self._context)
        for name, q in positions.items():
            plant.SetPositions(plant_context, self._handles.model_instances[name], q)

    def record(self, runs: Sequence[PlaybackRun]) -> None:
        """Replays `runs` into the recording and publishes it to live viewers.

        The recording lasts as long as the longest run; a shorter run (one
        that left F) holds its last pose, and its exit marker appears then.
        """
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
                path, Sphere(0.01), Rgba(color.r(), color.g(), color.b(), 0.6)
            )
            x = np.interp(times, run.t, run.reference[:, 0])
            y = np.interp(times, run.t, run.reference[:, 1])
            self._meshcat.SetTransform(path, RigidTransform(_lift([x[0], y[0]])))
            for k in range(times.size):
                animation.SetTransform(k, path, RigidTransform(_lift([x[k], y[k]])))

    def _draw_markers(self, run: PlaybackRun) -> list[tuple[str, float]]:
        """Draws the start and exit markers; returns (path, time shown from)."""
        meshcat = self._meshcat
        start = f"/overlays/{run.name}/start"
        meshcat.SetObject(start, Sphere(0.008), Rgba(0, 0, 0, 1))
        meshcat.SetTransform(start, RigidTransform(_lift(run.p_WE[0])))
        if run.exit_point is None:
            return [(start, 0.0)]
        exit_ = f"/overlays/{run.name}/exit"
        meshcat.SetObject(exit_, Sphere(0.012), self._styles[run.name].trace_color)
        meshcat.SetTransform(exit_, RigidTransform(_lift(run.exit_point)))
        return [(start, 0.0), (exit_, float(run.t[-1]))]

    def _draw_trace(self, run: PlaybackRun) -> list[tuple[str, float]]:
        """Draws the trace in segments; returns (path, start time) of each."""
        color = self._styles[run.name].trace_color
        t_end = float(run.t[-1])
        starts = np.arange(0.0, t_end, self._segment_duration)
        segments = []
        for j, start in enumerate(starts):
            stop = min(start + self._segment_duration, t_end)
            # Each segment shares its end point with the next, so the trace
            # has no gaps.
            inside = (run.t >= start) & (run.t <= stop)
            indices = np.flatnonzero(inside)
            if indices.size == 0:
                continue
            last = min(indices[-1] + 1, run.t.size - 1)
            indices = np.arange(max(indices[0] - 1, 0), last + 1)
            # At most ~200 vertices per segment: the page stays small and the
            # line is still smooth at the recording's frame rate.
            step = max(1, indices.size // 200)
            indices = np.unique(np.concatenate([indices[::step], indices[-1:]]))
            path = f"/overlays/{run.name}/trace/{j:03d}"
            points = run.p_WE[indices]
            self._meshcat.SetLine(
                path,
                np.vstack([points.T, np.full(len(points), OVERLAY_HEIGHT)]),
                2.0,
                color,
            )
            segments.append((path, float(start)))
        return segments

    def static_html(self) -> str:
        """The self-contained page: scene, camera and recording."""
        return self._meshcat.StaticHtml()


def _lift(p: np.ndarray) -> np.ndarray:
    return np.array([p[0], p[1], OVERLAY_HEIGHT])


def _sample(run: PlaybackRun, time: float) -> np.ndarray:
    """q of `run` at `time`, linearly interpolated, held after its last sample."""
    return np.array(
        [np.interp(time, run.t, run.q[:, j]) for j in range(run.q.shape[1])]
    )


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
