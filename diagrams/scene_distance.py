"""Drake's own check of a logged run: how close the links came to the obstacles.

Independent of the navigation function and of the collision spheres that
stand in for the links, :class:`SceneDistance` asks SceneGraph for the signed
distance between a model's own ``<collision>`` geometry and every obstacle of
the workspace, and reports the least one over a run's joint positions.

Obstacles become anchored proximity geometry (frame W, the world's):

- d = 3: a sphere is a ``Sphere``; a superellipsoid of exponent 2 is an
  ``Ellipsoid`` with semi-axes a, b, c along the axes of its frame O, posed as
  ``X_WO = (R, center)`` with ``R = RollPitchYaw(roll, pitch, yaw)``.
- d = 2: the task plane is world X-Y (z = 0) and an obstacle is the prism over
  its shape: a circle is a vertical ``Cylinder`` (axis +z), an ellipse of
  exponent 2 (rotated by theta about +z) is a ``Convex`` hull of an elliptic
  prism, since SceneGraph has no elliptic cylinder. The prism's cross-section
  is the regular ELLIPSE_HULL_SIDES-gon circumscribed about the unit circle,
  mapped onto the ellipse: an affine image of a circumscribed polygon still
  contains the ellipse, and lies within max(a, b) (sec(pi / n) - 1) of it, so
  the distance it gives is low (the safe side) by at most that much
  (``hull_error_bound``). Both prisms are PLANAR_OBSTACLE_LENGTH long, centred
  on z = 0, so that every link of a planar model meets their side and none
  their caps.
- A superellipsoid of any other exponent has no SceneGraph shape: it is left
  out, and its index listed in ``unsupported`` (and in every result).

Only (link geometry, obstacle) pairs are measured: the model's geometries are
filtered against each other, and SceneGraph never reports two anchored
geometries (obstacle against obstacle, or against geometry of the model's
world body, which cannot move). Geometry of a link welded to the world is
measured (its frame is dynamic in SceneGraph): registering the obstacles
directly with SceneGraph, rather than on the plant's world body, keeps them out
of the plant's own filter of welded bodies.

Which shape pairs Drake computes (ComputeSignedDistancePairwiseClosestPoints,
double; probed on drake 1.51.1 and 1.58, identical): every pair of Sphere,
Box, Capsule, Cylinder, Ellipsoid, Convex and Mesh (as its convex hull); a
HalfSpace (an SDFormat ``<plane>``) only against a Sphere, and throws against
anything else. Such pairs are found when the class is built, left out and
listed in ``unsupported_pairs``. Drake's documented worst errors (its Table 4,
the same in both versions, 2 mm gaps between ~20 cm shapes): ~5e-15 m for a
Sphere against a Sphere, Box, Capsule, Cylinder or HalfSpace (closed form);
3e-6 m against a Convex and 4e-5 m against an Ellipsoid (iterative: GJK/EPA),
up to 5e-5 m for the other pairs. The iterative pairs were measured to err
high (up to 2e-5 m for a sphere against an ellipsoid, 3e-5 m for a sphere or a
box against the elliptic prism): compare the result with a margin (1e-4 m
covers all of it). Beware a Box obstacle, should one be added: a Convex against
a Box (or a box-shaped Convex) with faces exactly aligned came out up to 0.14 m
too high on both versions; no such error was seen with the obstacle shapes
above.
"""

from collections.abc import Mapping, Sequence

import numpy as np
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    Ellipsoid,
    GeometryInstance,
    GeometrySet,
    ProximityProperties,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from models import load_arm

PLANAR_OBSTACLE_LENGTH = 10.0
"""[m] The height of a 2-D obstacle's prism, centred on the task plane z = 0."""

ELLIPSE_HULL_SIDES = 128
"""Sides of the polygon that stands in for a 2-D ellipse: sec(pi/128) - 1 = 3e-4,
so the hull is within 0.03 % of the larger semi-axis of the ellipse."""

OBSTACLE_SOURCE = "navtrack_obstacles"
"""The SceneGraph source that owns the obstacles' geometry."""


def _field(obstacle, name: str):
    """`obstacle[name]`, or its attribute `name`; None when absent.

    Both the dicts of the brief and a scenario's ``Circle`` (whose unset keys
    are None) are accepted, so a scenario's obstacles can be passed as they are.
    """
    if isinstance(obstacle, Mapping):
        return obstacle.get(name)
    return getattr(obstacle, name, None)


def _ellipse_prism(semi_axes: np.ndarray) -> tuple[np.ndarray, float]:
    """The vertices (3 x 2n, frame O) of the prism over the circumscribed ellipse
    polygon, and the polygon's greatest distance from the ellipse [m]."""
    n = ELLIPSE_HULL_SIDES
    # Vertices of the regular n-gon circumscribed about the unit circle sit at
    # radius sec(pi/n), between the tangent points at angles 2 pi k / n.
    angles = (2 * np.arange(n) + 1) * np.pi / n
    xy = np.stack([np.cos(angles), np.sin(angles)]) / np.cos(np.pi / n)
    xy = semi_axes[:, None] * xy
    half = PLANAR_OBSTACLE_LENGTH / 2
    vertices = np.vstack([np.hstack([xy, xy]), np.repeat([-half, half], n)[None, :]])
    error_bound = float(np.max(semi_axes) * (1 / np.cos(np.pi / n) - 1))
    return np.asfortranarray(vertices), error_bound


def _model_with_scene_graph(urdf: str):
    """(builder, plant, scene_graph): the model loaded and finalized on a
    continuous plant with its SceneGraph, the diagram not yet built."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    load_arm(plant, urdf)
    plant.Finalize()
    return builder, plant, scene_graph


def obstacle_geometry(obstacle, dimension: int):
    """The SceneGraph shape of one obstacle and its pose in the world.

    Args:
        obstacle: ``{"center", "radius"}`` (a sphere) or ``{"center",
            "semi_axes", "exponent", "rotation"}`` (a superellipsoid; exponent
            None is 2, rotation None is the identity). Unset keys may be
            absent or None.
        dimension: d, 2 or 3.

    Returns:
        ``(shape, X_WG, error_bound)``, error_bound [m] being how far the shape
        may stand out of the obstacle (0 when it is exact), or None when
        SceneGraph has no shape for it (a superellipsoid of exponent != 2).

    Raises:
        ValueError: the obstacle is malformed for dimension d.
    """
    center = np.asarray(_field(obstacle, "center"), dtype=float).reshape(-1)
    if center.size != dimension:
        raise ValueError(
            f"an obstacle's centre has {center.size} coordinates, expected {dimension}"
        )
    radius = _field(obstacle, "radius")
    semi_axes = _field(obstacle, "semi_axes")
    if (radius is None) == (semi_axes is None):
        raise ValueError("an obstacle gives exactly one of radius and semi_axes")
    # The 2-D task plane is world z = 0.
    p_WO = center if dimension == 3 else np.array([center[0], center[1], 0.0])
    if radius is not None:
        if not radius > 0:
            raise ValueError(f"an obstacle's radius must be > 0, got {radius}")
        if dimension == 3:
            return Sphere(radius), RigidTransform(p_WO), 0.0
        return Cylinder(radius, PLANAR_OBSTACLE_LENGTH), RigidTransform(p_WO), 0.0

    semi_axes = np.asarray(semi_axes, dtype=float).reshape(-1)
    if semi_axes.size != dimension or not np.all(semi_axes > 0):
        raise ValueError(
            f"an obstacle's semi_axes must be {dimension} numbers > 0, got "
            f"{semi_axes.tolist()}"
        )
    exponent = _field(obstacle, "exponent")
    if exponent is not None and exponent != 2:
        return None
    rotation = _field(obstacle, "rotation")
    angles = np.zeros(1 if dimension == 2 else 3)
    if rotation is not None:
        angles = np.asarray(rotation, dtype=float).reshape(-1)
    if angles.size != (1 if dimension == 2 else 3):
        raise ValueError(
            "an obstacle's rotation is [theta] in 2-D and [roll, pitch, yaw] in "
            f"3-D, got {angles.tolist()}"
        )
    if dimension == 3:
        R_WO = RollPitchYaw(angles).ToRotationMatrix()
        return Ellipsoid(*semi_axes), RigidTransform(R_WO, p_WO), 0.0
    vertices, error_bound = _ellipse_prism(semi_axes)
    X_WO = RigidTransform(RotationMatrix.MakeZRotation(angles[0]), p_WO)
    return Convex(vertices, "elliptic prism"), X_WO, error_bound


class SceneDistance:
    """The least signed distance between a model's links and the obstacles.

    A small diagram (a MultibodyPlant and its SceneGraph, never simulated)
    holds the model's collision geometry and the obstacles as anchored
    proximity geometry; each sample sets the plant's positions and queries the
    SceneGraph's query object.

    Attributes:
        unsupported: indices of the obstacles SceneGraph has no shape for
            (superellipsoids of exponent != 2); they are not measured.
        unsupported_pairs: ``(body, obstacle index, message)`` for each (link
            geometry, obstacle) pair whose signed distance Drake does not
            compute; they are not measured.
        hull_error_bound: obstacle index -> how much lower [m] than the true
            distance the measured one may be, for obstacles approximated by a
            convex hull (2-D ellipses).
        nq: the model's number of positions, the columns of q_samples.
        num_pairs: the (link geometry, obstacle) pairs that are measured.
    """

    def __init__(self, urdf: str, obstacles: Sequence, dimension: int):
        """Builds the plant and SceneGraph and registers the obstacles.

        Args:
            urdf: the model, ``package://navtrack/...`` or a file path.
            obstacles: the obstacles, as for obstacle_geometry().
            dimension: d, 2 (task plane world X-Y) or 3.

        Raises:
            ValueError: d is not 2 or 3, or an obstacle is malformed.
        """
        if dimension not in (2, 3):
            raise ValueError(f"dimension must be 2 or 3, got {dimension}")
        builder, plant, scene_graph = _model_with_scene_graph(urdf)
        self._plant = plant
        self.nq = plant.num_positions()

        self.unsupported: list[int] = []
        self.hull_error_bound: dict[int, float] = {}
        source_id = scene_graph.RegisterSource(OBSTACLE_SOURCE)
        self._obstacle_of: dict = {}  # GeometryId -> obstacle index
        for i, obstacle in enumerate(obstacles):
            geometry = obstacle_geometry(obstacle, dimension)
            if geometry is None:
                self.unsupported.append(i)
                continue
            shape, X_WG, error_bound = geometry
            geometry_id = scene_graph.RegisterAnchoredGeometry(
                source_id, GeometryInstance(X_WG, shape, f"obstacle_{i}")
            )
            scene_graph.AssignRole(source_id, geometry_id, ProximityProperties())
            self._obstacle_of[geometry_id] = i
            if error_bound > 0:
                self.hull_error_bound[i] = error_bound

        inspector = scene_graph.model_inspector()
        self._body_of: dict = {}  # GeometryId -> body name, the model's geometry
        for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
            frame_id = inspector.GetFrameId(geometry_id)
            if geometry_id in self._obstacle_of or frame_id == (
                scene_graph.world_frame_id()
            ):
                continue
            self._body_of[geometry_id] = plant.GetBodyFromFrameId(frame_id).name()
        # The model's links are not measured against each other.
        filters = scene_graph.collision_filter_manager()
        filters.Apply(
            CollisionFilterDeclaration().ExcludeWithin(GeometrySet(list(self._body_of)))
        )

        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyContextFromRoot(self._context)
        self._scene_graph_context = scene_graph.GetMyContextFromRoot(self._context)
        self._query_port = scene_graph.get_query_output_port()
        self._shape_of = {
            geometry_id: inspector.GetShape(geometry_id).__class__.__name__
            for geometry_id in (*self._body_of, *self._obstacle_of)
        }

        # Shape pairs Drake does not support throw whatever the poses (its
        # Table 4), so one query per pair at q = 0 finds them all; the pairwise
        # query would otherwise throw for every sample.
        self.unsupported_pairs: list[tuple[str, int, str]] = []
        query_object = self._query_object()
        excluded = CollisionFilterDeclaration()
        for link_id, body in self._body_of.items():
            for obstacle_id, i in self._obstacle_of.items():
                try:
                    query_object.ComputeSignedDistancePairClosestPoints(
                        link_id, obstacle_id
                    )
                except RuntimeError as error:
                    if "not supported" not in str(error):
                        continue  # a failure of these poses, not of the shapes
                    self.unsupported_pairs.append(
                        (body, i, self._describe(link_id, obstacle_id, error))
                    )
                    excluded.ExcludeBetween(
                        GeometrySet(link_id), GeometrySet(obstacle_id)
                    )
        scene_graph.collision_filter_manager(self._scene_graph_context).Apply(excluded)
        self.num_pairs = len(self._body_of) * len(self._obstacle_of) - len(
            self.unsupported_pairs
        )

    def _query_object(self):
        return self._query_port.Eval(self._scene_graph_context)

    def _describe(self, link_id, obstacle_id, error: Exception) -> str:
        return (
            f"Drake computes no signed distance between a {self._shape_of[link_id]} "
            f"of body '{self._body_of[link_id]}' and obstacle "
            f"{self._obstacle_of[obstacle_id]} ({self._shape_of[obstacle_id]}): "
            f"{str(error).splitlines()[0]}"
        )

    def min_signed_distance(self, q_samples: np.ndarray) -> dict:
        """The least signed distance over the samples and the measured pairs.

        Every sample is evaluated (no stride): after the first, the query is
        given the least distance so far as its ``max_distance``, so the
        broadphase culls every pair that cannot lower it and most samples cost
        one pose update and an empty query.

        Args:
            q_samples: (N, nq) joint positions, one sample a row, N >= 1.

        Returns:
            ``{"distance"``: the least signed distance [m], negative when a
            link penetrates an obstacle, ``"time_index"``: the row it occurs
            at (the first, on ties), ``"body"``: the link's body name,
            ``"obstacle"``: the obstacle's index, ``"unsupported"``: the
            obstacles left out ``}``.

        Raises:
            ValueError: q_samples is not (N, nq), or nothing can be measured
                (no collision geometry, or no supported obstacle).
            RuntimeError: Drake failed for one pair at one sample; the message
                names the sample, the body, the obstacle and both shapes.
        """
        q_samples = np.asarray(q_samples, dtype=float)
        if q_samples.ndim != 2 or q_samples.shape[1] != self.nq or not len(q_samples):
            raise ValueError(
                f"q_samples must be (N, {self.nq}) with N >= 1, got {q_samples.shape}"
            )
        if self.num_pairs == 0:
            raise ValueError(
                "nothing to measure: the model has no collision geometry, or no "
                "obstacle SceneGraph can represent (unsupported: "
                f"{self.unsupported}, unsupported pairs: {len(self.unsupported_pairs)})"
            )
        best = (np.inf, -1, None)  # distance, sample, SignedDistancePair
        for k, q in enumerate(q_samples):
            self._plant.SetPositions(self._plant_context, q)
            query_object = self._query_object()
            try:
                pairs = query_object.ComputeSignedDistancePairwiseClosestPoints(
                    max_distance=best[0]
                )
            except RuntimeError as error:
                raise self._diagnose(k, query_object) from error
            for pair in pairs:
                if pair.distance < best[0]:
                    best = (pair.distance, k, pair)
        distance, k, pair = best
        link_id = pair.id_B if pair.id_A in self._obstacle_of else pair.id_A
        obstacle_id = pair.id_A if pair.id_A in self._obstacle_of else pair.id_B
        return {
            "distance": float(distance),
            "time_index": int(k),
            "body": self._body_of[link_id],
            "obstacle": self._obstacle_of[obstacle_id],
            "unsupported": list(self.unsupported),
        }

    def _diagnose(self, k: int, query_object) -> RuntimeError:
        """The error naming the pair the pairwise query failed on at sample k."""
        unsupported = {(body, i) for body, i, _ in self.unsupported_pairs}
        for link_id, body in self._body_of.items():
            for obstacle_id, i in self._obstacle_of.items():
                if (body, i) in unsupported:
                    continue
                try:
                    query_object.ComputeSignedDistancePairClosestPoints(
                        link_id, obstacle_id
                    )
                except RuntimeError as error:
                    return RuntimeError(
                        f"sample {k}: {self._describe(link_id, obstacle_id, error)}"
                    )
        return RuntimeError(f"sample {k}: Drake's signed distance query failed")


def min_signed_distance_links(
    urdf: str, obstacles: Sequence, dimension: int, q_samples: np.ndarray
) -> float | None:
    """The least signed distance [m] between the model's links and the obstacles.

    Args:
        urdf: the model, ``package://navtrack/...`` or a file path.
        obstacles: the obstacles, as for obstacle_geometry().
        dimension: d, 2 or 3.
        q_samples: (N, nq) joint positions.

    Returns:
        SceneDistance.min_signed_distance()'s distance, or None when the model
        has no collision geometry or no obstacle is supported.
    """
    dut = SceneDistance(urdf, obstacles, dimension)
    if dut.num_pairs == 0:
        return None
    return dut.min_signed_distance(q_samples)["distance"]


class SelfDistance:
    """SceneGraph's signed distance between the model's own links.

    A lead-in must not fold the arm into itself, and no factor of Psi guards
    that. This measures every pair of the model's ``<collision>`` geometries
    that the plant does not filter (MultibodyPlant filters a body against its
    parent and against bodies welded to it), with the accuracy of
    SceneDistance's module docstring for the same shape pairs.

    Attributes:
        nq: the model's number of positions.
        num_pairs: the geometry pairs measured (0: nothing to measure).
    """

    def __init__(self, urdf: str):
        builder, plant, scene_graph = _model_with_scene_graph(urdf)
        self._plant = plant
        self.nq = plant.num_positions()
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyContextFromRoot(self._context)
        self._scene_graph_context = scene_graph.GetMyContextFromRoot(self._context)
        self._query_port = scene_graph.get_query_output_port()
        inspector = self._query_object().inspector()
        self._body_of = {
            geometry_id: plant.GetBodyFromFrameId(
                inspector.GetFrameId(geometry_id)
            ).name()
            for geometry_id in inspector.GetAllGeometryIds(Role.kProximity)
        }
        self.num_pairs = len(inspector.GetCollisionCandidates())

    def _query_object(self):
        return self._query_port.Eval(self._scene_graph_context)

    def distance(self, q: np.ndarray, max_distance: float = np.inf) -> dict | None:
        """The least signed distance between two links at q [m], with the two
        bodies, or None when every pair is farther than `max_distance` (or
        there is no pair)."""
        self._plant.SetPositions(self._plant_context, np.asarray(q, dtype=float))
        pairs = self._query_object().ComputeSignedDistancePairwiseClosestPoints(
            max_distance=max_distance
        )
        if not pairs:
            return None
        pair = min(pairs, key=lambda p: p.distance)
        return {
            "distance": float(pair.distance),
            "bodies": sorted([self._body_of[pair.id_A], self._body_of[pair.id_B]]),
        }

    def min_distance(self, q_samples: np.ndarray) -> dict | None:
        """The least signed distance over rows of q_samples: {"distance",
        "time_index", "bodies"}, or None when nothing is measured."""
        if self.num_pairs == 0:
            return None
        best, index = None, -1
        for k, q in enumerate(np.asarray(q_samples, dtype=float)):
            bound = np.inf if best is None else best["distance"]
            found = self.distance(q, bound)
            if found is not None and (best is None or found["distance"] < bound):
                best, index = found, k
        if best is None:
            return None
        return {**best, "time_index": index}
