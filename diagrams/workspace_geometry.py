"""The workspace F drawn as visual geometry: obstacles and wall, in 2-D or 3-D.

The task dimension d is the length of the workspace's centres:

- d = 2 (task space X-Y, the arm's plane z = 0): each obstacle is a dark
  upright solid on its outline (a cylinder on a circle, a prism on a
  superellipse), and the wall O_1 is a band just outside the boundary (a
  ring of boxes for a circle, one mesh for a superellipse).
- d = 3: each obstacle is a dark solid (a sphere, or a superellipsoid's
  tessellated surface), and the wall is a translucent one, so that the arm
  inside it stays visible.

Spheres are Drake's own shapes; a superellipsoid (systems/shapes.py) is a
triangle mesh held in memory as OBJ text (``Mesh(InMemoryMesh(...))``), so any
MeshcatVisualizer draws it and Meshcat.StaticHtml() embeds it: nothing is
written to disk. The meshes carry the surface's exact normals (the gradient
of the shape function), so they shade as smooth surfaces.

The 2-D heights and the ring's thickness are the paper's (OBSTACLE_HEIGHT for
a workspace of radius PAPER_BOUNDARY_RADIUS), scaled by geometry_scale(world)
for other workspaces: a mobile robot's arena of a few metres gets proportionally
taller cylinders, the paper's 0.5 m workspace exactly the paper's.

The geometry is visual only (registered without the proximity role): it takes
no part in any contact or distance query. register_collision_spheres adds a
robot's collision spheres to its links the same way, so they move with it.
"""

import io

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import Box, Cylinder, GeometryId, InMemoryMesh, Mesh, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from systems.navigation_function import ShapeWorld, SphereWorld
from systems.shapes import Sphere as SphereShape
from systems.shapes import Superellipsoid

OBSTACLE_HEIGHT = 0.08  # [m], cylinders centred on the arm's plane z = 0
PAPER_BOUNDARY_RADIUS = 0.5  # [m], the wall O_1 of the paper's Section 5
WALL_THICKNESS = 0.01  # [m], the 2-D ring's radial thickness (paper's size)
WALL_SEGMENTS = 120
"""Boxes in the 2-D ring: 3 degrees each, a smooth circle at any zoom."""

OBSTACLE_RGBA = np.array([0.1, 0.1, 0.1, 1.0])
WALL_RGBA = np.array([0.2, 0.45, 0.9, 1.0])
WALL_ALPHA_3D = 0.12
"""Opacity of the 3-D wall sphere: faint enough to see the arm through it."""
COLLISION_SPHERE_RGBA = np.array([0.95, 0.55, 0.1, 0.3])
"""The collision spheres on the links: orange and translucent, so the link
inside each stays visible."""

OUTLINE_SAMPLES = 240
"""Points of a 2-D superellipse mesh's outline: 1.5 degrees of its parameter
each."""
SURFACE_RINGS = 32
SURFACE_SEGMENTS = 64
"""A 3-D superellipsoid mesh: SURFACE_RINGS bands of latitude (5.6 degrees
each) and SURFACE_SEGMENTS of longitude; about 2000 vertices and 4000
triangles, some 200 kB of OBJ text."""


def task_dimension(world: SphereWorld | ShapeWorld) -> int:
    """d, the number of task coordinates: 2 or 3.

    Raises:
        ValueError: the workspace is neither 2-D nor 3-D.
    """
    d = int(np.asarray(world.boundary_center).size)
    if d not in (2, 3):
        raise ValueError(
            f"the workspace's boundary centre has {d} coordinates; only 2-D and "
            "3-D workspaces can be drawn"
        )
    return d


def enclosing_radius(shape) -> float:
    """The radius of the smallest ball about the shape's centre that holds it:
    max |x - c| over its surface.

    For a superellipsoid, with s_j = (y_j / a_j)^p on the simplex, |y|^2 =
    sum_j a_j^2 s_j^(2/p) is concave in s (2/p <= 1), so its stationary point
    is the maximum: s_j proportional to a_j^(2p/(p-2)) for p > 2, and the
    vertex of the largest a_j for p = 2.
    """
    if isinstance(shape, SphereShape):
        return float(shape.radius)
    a = np.asarray(shape.semi_axes, dtype=float)
    p = shape.exponent
    if p == 2:
        return float(a.max())
    # Scaled by the largest semi-axis, so that the power cannot overflow.
    weights = (a / a.max()) ** (2.0 * p / (p - 2.0))
    s = weights / weights.sum()
    return float(np.sqrt(np.sum(a * a * s ** (2.0 / p))))


def boundary_radius(world: SphereWorld | ShapeWorld) -> float:
    """The wall's radius rho_1, or for a superellipsoid wall the radius of the
    smallest ball about its centre that holds it (enclosing_radius)."""
    if isinstance(world, SphereWorld):
        return float(world.boundary_radius)
    return enclosing_radius(world.boundary)


def geometry_scale(world: SphereWorld | ShapeWorld) -> float:
    """The size of the drawn details relative to the paper's: rho_1 / 0.5 m.

    Heights, thicknesses and marker sizes are multiplied by it, so they keep
    their proportion to the workspace; it is exactly 1 for the paper's wall.
    A superellipsoid wall counts by its enclosing radius (boundary_radius).
    """
    return boundary_radius(world) / PAPER_BOUNDARY_RADIUS


# ---------------------------------------------------------------------------
# Superellipse and superellipsoid surfaces.


def _signed_power(c: np.ndarray, p: int) -> np.ndarray:
    """sign(c) |c|^(2/p): with it, (f(cos t))^p + (f(sin t))^p = 1 for even p."""
    return np.sign(c) * np.abs(c) ** (2.0 / p)


def superellipse_outline(
    shape: Superellipsoid, samples: int = OUTLINE_SAMPLES
) -> np.ndarray:
    """Points of a 2-D superellipsoid's outline, counterclockwise.

    With f(c) = sign(c) |c|^(2/p), the shape-frame point (a_1 f(cos t),
    a_2 f(sin t)) satisfies sum_j (y_j / a_j)^p = cos^2 t + sin^2 t = 1 for
    even p; it is rotated and moved to the centre, x = c + R y.

    Args:
        shape: the superellipsoid, 2-D.
        samples: the number of points, at t = 2 pi k / samples.

    Returns:
        shape (samples, 2), the first point not repeated.
    """
    t = 2.0 * np.pi * np.arange(samples) / samples
    p = shape.exponent
    y = np.column_stack(
        [
            shape.semi_axes[0] * _signed_power(np.cos(t), p),
            shape.semi_axes[1] * _signed_power(np.sin(t), p),
        ]
    )
    return shape.center + y @ shape.rotation.T


def superellipsoid_surface(
    shape: Superellipsoid,
    rings: int = SURFACE_RINGS,
    segments: int = SURFACE_SEGMENTS,
) -> tuple[np.ndarray, np.ndarray]:
    """A triangle mesh of a 3-D superellipsoid's surface.

    The vertices are the superquadric parametrisation at latitude u and
    longitude v, y = (a_1 f(cos u) f(cos v), a_2 f(cos u) f(sin v),
    a_3 f(sin u)) with f as in superellipse_outline (sum_j (y_j / a_j)^p =
    cos^2 u (cos^2 v + sin^2 v) + sin^2 u = 1), rotated and moved to the
    centre; u runs over rings - 1 latitudes between the poles, and each pole
    is one vertex.

    Args:
        shape: the superellipsoid, 3-D.
        rings: bands of latitude, >= 2.
        segments: bands of longitude, >= 3.

    Returns:
        (vertices, faces): shape (2 + (rings - 1) segments, 3) world points on
        the surface, and shape (2 segments (rings - 1), 3) vertex indices,
        each triangle counterclockwise seen from outside.
    """
    p = shape.exponent
    u = -0.5 * np.pi + np.pi * np.arange(1, rings) / rings
    v = 2.0 * np.pi * np.arange(segments) / segments
    cu, su = _signed_power(np.cos(u), p), _signed_power(np.sin(u), p)
    cv, sv = _signed_power(np.cos(v), p), _signed_power(np.sin(v), p)
    a = shape.semi_axes
    ring_points = np.stack(
        [
            a[0] * np.outer(cu, cv),
            a[1] * np.outer(cu, sv),
            a[2] * np.outer(su, np.ones(segments)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    y = np.vstack([[0.0, 0.0, -a[2]], ring_points, [0.0, 0.0, a[2]]])
    vertices = shape.center + y @ shape.rotation.T
    north = len(vertices) - 1

    def ring(k):  # the indices of ring k (0 the southernmost)
        return 1 + k * segments + np.arange(segments)

    # Fans about the poles and two triangles per cell between rings, each
    # turning counterclockwise about the outward normal (the rotation is
    # proper, so it keeps the turn).
    faces = []
    first, last = ring(0), ring(rings - 2)
    faces.append(np.column_stack([np.zeros(segments, int), np.roll(first, -1), first]))
    for k in range(rings - 2):
        low, high = ring(k), ring(k + 1)
        faces.append(np.column_stack([low, np.roll(low, -1), np.roll(high, -1)]))
        faces.append(np.column_stack([low, np.roll(high, -1), high]))
    faces.append(np.column_stack([np.full(segments, north), last, np.roll(last, -1)]))
    return vertices, np.vstack(faces)


def surface_normals(shape: Superellipsoid, points: np.ndarray) -> np.ndarray:
    """The outward unit normals of the surface at `points` (on or near it).

    The normal is the gradient of S(y) = sum_j (y_j / a_j)^p, y = R^T (x - c),
    whose direction is R (w^(p-1) / a) with w = y / a (undefined at the
    centre, where the gradient vanishes).

    Returns:
        shape (m, d), each of unit length.
    """
    y = (np.asarray(points, dtype=float) - shape.center) @ shape.rotation
    w = y / shape.semi_axes
    gradient = (w ** (shape.exponent - 1) / shape.semi_axes) @ shape.rotation.T
    return gradient / np.linalg.norm(gradient, axis=1, keepdims=True)


# ---------------------------------------------------------------------------
# Meshes.


def prism_mesh(outline: np.ndarray, normals: np.ndarray, height: float):
    """An upright prism on a convex counterclockwise outline, z in +-height/2.

    Returns:
        (vertices (m, 3), normals (m, 3), faces (k, 3)): the sides share their
        outline normals (smooth), the caps have their own vertices with
        normals -z and +z; triangles counterclockwise seen from outside.
    """
    n = len(outline)
    low, high = -0.5 * height, 0.5 * height
    j, nxt = np.arange(n), np.roll(np.arange(n), -1)

    def lifted(points, z):
        return np.column_stack([points, np.full(len(points), z)])

    planar = np.column_stack([normals, np.zeros(n)])
    down, up = [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]
    center = outline.mean(axis=0, keepdims=True)  # inside: the outline is convex
    blocks = [  # (vertices, normals)
        (lifted(outline, low), planar),  # the sides
        (lifted(outline, high), planar),
        (lifted(outline, low), np.tile(down, (n, 1))),  # the caps
        (lifted(outline, high), np.tile(up, (n, 1))),
        (lifted(center, low), [down]),
        (lifted(center, high), [up]),
    ]
    vertices = [block[0] for block in blocks]
    vertex_normals = [np.asarray(block[1], dtype=float) for block in blocks]
    bottom, top, cap_bottom, cap_top = j, n + j, 2 * n + j, 3 * n + j
    bottom_center, top_center = 4 * n, 4 * n + 1
    faces = [
        np.column_stack([bottom, bottom[nxt], top[nxt]]),
        np.column_stack([bottom, top[nxt], top]),
        np.column_stack([np.full(n, top_center), cap_top, cap_top[nxt]]),
        np.column_stack([np.full(n, bottom_center), cap_bottom[nxt], cap_bottom]),
    ]
    return np.vstack(vertices), np.vstack(vertex_normals), np.vstack(faces)


def band_mesh(
    outline: np.ndarray, normals: np.ndarray, thickness: float, height: float
):
    """An upright band just outside a convex counterclockwise outline: the
    outline moved out by `thickness` along its normals, z in +-height/2.

    Returns:
        (vertices (m, 3), normals (m, 3), faces (k, 3)): the outer side faces
        out, the inner side towards the inside of the outline, the top up and
        the bottom down; triangles counterclockwise seen from their side.
    """
    n = len(outline)
    low, high = -0.5 * height, 0.5 * height
    j, nxt = np.arange(n), np.roll(np.arange(n), -1)
    inner, outer = outline, outline + thickness * normals

    def lifted(points, z):
        return np.column_stack([points, np.full(n, z)])

    planar = np.column_stack([normals, np.zeros(n)])
    down, up = np.tile([0.0, 0.0, -1.0], (n, 1)), np.tile([0.0, 0.0, 1.0], (n, 1))
    blocks = [  # (vertices, normals): one block of n per ring
        (lifted(outer, low), planar),  # 0: outer side
        (lifted(outer, high), planar),
        (lifted(inner, low), -planar),  # 2: inner side
        (lifted(inner, high), -planar),
        (lifted(inner, high), up),  # 4: top
        (lifted(outer, high), up),
        (lifted(inner, low), down),  # 6: bottom
        (lifted(outer, low), down),
    ]
    index = [block * n + j for block in range(len(blocks))]

    def quads(a, b, c, d):  # the quads (a, b, c, d) as triangles abc, acd
        return [np.column_stack([a, b, c]), np.column_stack([a, c, d])]

    faces = (
        quads(index[0], index[0][nxt], index[1][nxt], index[1])
        + quads(index[2], index[3], index[3][nxt], index[2][nxt])
        + quads(index[4], index[5], index[5][nxt], index[4][nxt])
        + quads(index[6], index[6][nxt], index[7][nxt], index[7])
    )
    vertices = np.vstack([block[0] for block in blocks])
    vertex_normals = np.vstack([block[1] for block in blocks])
    return vertices, vertex_normals, np.vstack(faces)


def obj_text(vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray) -> str:
    """A Wavefront OBJ mesh: vertices with their normals, triangles.

    Coordinates are written to 7 significant digits, as many as the browser's
    float32 vertex buffers keep.
    """
    text = io.StringIO()
    np.savetxt(text, vertices, fmt="v %.7g %.7g %.7g")
    np.savetxt(text, normals, fmt="vn %.5f %.5f %.5f")
    one_based = np.repeat(np.asarray(faces, dtype=int) + 1, 2, axis=1)
    np.savetxt(text, one_based, fmt="f %d//%d %d//%d %d//%d")
    return text.getvalue()


def superellipsoid_mesh(
    shape: Superellipsoid, name: str, *, height: float = 0.0, band: float = 0.0
) -> Mesh:
    """A superellipsoid as an in-memory OBJ mesh in world coordinates.

    Args:
        shape: the superellipsoid.
        name: the mesh's name (its file name hint).
        height: 2-D only: the height of the prism or band.
        band: 2-D only: 0 for a solid prism on the outline (an obstacle),
            else the thickness of a band just outside it (the wall).
    """
    # Cached by the shape's numbers: every path-tracking diagram registers
    # the workspace, a study builds many, and a 3-D mesh takes some 50 ms to
    # write.
    key = (
        shape.center.tobytes(),
        shape.semi_axes.tobytes(),
        shape.exponent,
        shape.rotation.tobytes(),
        float(height),
        float(band),
    )
    contents = _OBJ_CACHE.get(key)
    if contents is None:
        contents = _superellipsoid_obj(shape, float(height), float(band))
        if len(_OBJ_CACHE) >= _OBJ_CACHE_SIZE:
            _OBJ_CACHE.pop(next(iter(_OBJ_CACHE)))  # the oldest
        _OBJ_CACHE[key] = contents
    return Mesh(InMemoryMesh(mesh_file=MemoryFile(contents, ".obj", name)))


_OBJ_CACHE: dict[tuple, str] = {}
_OBJ_CACHE_SIZE = 64


def _superellipsoid_obj(shape: Superellipsoid, height: float, band: float) -> str:
    if shape.dimension == 2:
        outline = superellipse_outline(shape)
        normals = surface_normals(shape, outline)
        if band > 0.0:
            return obj_text(*band_mesh(outline, normals, band, height))
        return obj_text(*prism_mesh(outline, normals, height))
    vertices, faces = superellipsoid_surface(shape)
    return obj_text(vertices, surface_normals(shape, vertices), faces)


# ---------------------------------------------------------------------------
# Registration.


def register_workspace_geometry(
    plant: MultibodyPlant, world: SphereWorld | ShapeWorld
) -> None:
    """Adds the obstacles and the wall O_1 to `plant` as visual geometry.

    In 2-D: cylinders (spheres) or prisms (superellipsoids) for the
    obstacles, named ``obstacle_<i>``, and for the wall a ring of boxes
    ``wall_<j>`` (a circle) or a band ``wall`` (a superellipse). In 3-D:
    spheres or superellipsoid meshes, named ``obstacle_<i>`` and ``wall``.
    A workspace of spheres is drawn alike whether it is given as a
    SphereWorld or a ShapeWorld.

    Args:
        plant: a MultibodyPlant registered with a SceneGraph, not yet finalized.
        world: the workspace F.

    Raises:
        ValueError: the workspace is neither 2-D nor 3-D.
    """
    d = task_dimension(world)
    if isinstance(world, SphereWorld):
        boundary = SphereShape(world.boundary_center, world.boundary_radius)
        obstacles = [
            SphereShape(center, radius)
            for center, radius in zip(
                world.obstacle_centers, world.obstacle_radii, strict=True
            )
        ]
    else:
        boundary, obstacles = world.boundary, world.obstacles
    scale = geometry_scale(world)
    for i, shape in enumerate(obstacles):
        _register_obstacle(plant, f"obstacle_{i}", shape, d, scale)
    _register_wall(plant, boundary, d, scale)


def _register_obstacle(plant, name: str, shape, d: int, scale: float) -> None:
    body = plant.world_body()
    height = OBSTACLE_HEIGHT * scale
    if isinstance(shape, SphereShape):
        if d == 2:
            pose = RigidTransform([shape.center[0], shape.center[1], 0.0])
            geometry = Cylinder(shape.radius, height)
        else:
            pose, geometry = RigidTransform(shape.center), Sphere(shape.radius)
    else:
        pose, geometry = (
            RigidTransform(),
            superellipsoid_mesh(shape, name, height=height),
        )
    plant.RegisterVisualGeometry(body, pose, geometry, name, OBSTACLE_RGBA)


def _register_wall(plant, boundary, d: int, scale: float) -> None:
    body = plant.world_body()
    if d == 3:
        wall_rgba = WALL_RGBA.copy()
        wall_rgba[3] = WALL_ALPHA_3D
        if isinstance(boundary, SphereShape):
            pose, geometry = RigidTransform(boundary.center), Sphere(boundary.radius)
        else:
            pose, geometry = RigidTransform(), superellipsoid_mesh(boundary, "wall")
        plant.RegisterVisualGeometry(body, pose, geometry, "wall", wall_rgba)
        return
    thickness = WALL_THICKNESS * scale
    height = OBSTACLE_HEIGHT * scale / 2
    if not isinstance(boundary, SphereShape):
        mesh = superellipsoid_mesh(boundary, "wall", height=height, band=thickness)
        plant.RegisterVisualGeometry(body, RigidTransform(), mesh, "wall", WALL_RGBA)
        return
    # The wall O_1: a ring of boxes just outside the boundary circle, each a
    # little longer than its share of the circumference so that no gap shows.
    radius = boundary.radius
    length = 2.0 * np.pi * (radius + thickness) / WALL_SEGMENTS * 1.02
    for j in range(WALL_SEGMENTS):
        angle = 2.0 * np.pi * j / WALL_SEGMENTS
        p = boundary.center + (radius + thickness / 2) * np.array(
            [np.cos(angle), np.sin(angle)]
        )
        plant.RegisterVisualGeometry(
            body,
            RigidTransform(RotationMatrix.MakeZRotation(angle), [p[0], p[1], 0.0]),
            Box(thickness, length, height),
            f"wall_{j}",
            WALL_RGBA,
        )


def register_collision_spheres(
    plant: MultibodyPlant,
    spheres,
    model_instance: ModelInstanceIndex | None = None,
    rgba: np.ndarray = COLLISION_SPHERE_RGBA,
) -> list[GeometryId]:
    """Adds a robot's collision spheres to its links as visual geometry.

    Each sphere is fixed to the body of its frame (at the frame's fixed pose
    in that body, then the sphere's offset), so it moves with the link in
    every visualiser, recordings included. Named ``collision_sphere_<j>``.

    Args:
        plant: the plant holding the robot, not yet finalized.
        spheres: the collision spheres (frame, offset, radius), e.g.
            systems.navigation_function.CollisionSphere.
        model_instance: the robot's model instance, where its frame names
            are looked up; None: names unique in the plant.
        rgba: their colour.

    Returns:
        The spheres' geometry ids, in order.

    Raises:
        ValueError: a sphere names a frame the model does not have.
    """
    ids = []
    for j, sphere in enumerate(spheres):
        try:
            frame = (
                plant.GetFrameByName(sphere.frame)
                if model_instance is None
                else plant.GetFrameByName(sphere.frame, model_instance)
            )
        except RuntimeError:
            raise ValueError(
                f"collision sphere {j}: the model has no frame named {sphere.frame!r}"
            ) from None
        X_BS = frame.GetFixedPoseInBodyFrame() @ RigidTransform(
            np.asarray(sphere.offset, dtype=float).reshape(3)
        )
        ids.append(
            plant.RegisterVisualGeometry(
                frame.body(),
                X_BS,
                Sphere(float(sphere.radius)),
                f"collision_sphere_{j}",
                rgba,
            )
        )
    return ids
