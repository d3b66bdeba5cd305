"""The workspace F drawn as visual geometry: obstacles and wall, in 2-D or 3-D.

The task dimension d is the length of the workspace's centres:

- d = 2 (task space X-Y, the arm's plane z = 0): each obstacle is a dark
  cylinder standing on its circle, and the wall O_1 is a ring of boxes just
  outside the boundary circle.
- d = 3: each obstacle is a dark sphere, and the wall is a translucent sphere,
  so that the arm inside it stays visible.

The 2-D heights and the ring's thickness are the paper's (OBSTACLE_HEIGHT for
a workspace of radius PAPER_BOUNDARY_RADIUS), scaled by geometry_scale(world)
for other workspaces: a mobile robot's arena of a few metres gets proportionally
taller cylinders, the paper's 0.5 m workspace exactly the paper's.

The geometry is visual only (registered on the world body without the
proximity role): it takes no part in any contact or distance query.
"""

import numpy as np
from pydrake.geometry import Box, Cylinder, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant

from systems.navigation_function import ShapeWorld, SphereWorld

OBSTACLE_HEIGHT = 0.08  # [m], cylinders centred on the arm's plane z = 0
PAPER_BOUNDARY_RADIUS = 0.5  # [m], the wall O_1 of the paper's Section 5
WALL_THICKNESS = 0.01  # [m], the 2-D ring's radial thickness (paper's size)
WALL_SEGMENTS = 120
"""Boxes in the 2-D ring: 3 degrees each, a smooth circle at any zoom."""

OBSTACLE_RGBA = np.array([0.1, 0.1, 0.1, 1.0])
WALL_RGBA = np.array([0.2, 0.45, 0.9, 1.0])
WALL_ALPHA_3D = 0.12
"""Opacity of the 3-D wall sphere: faint enough to see the arm through it."""


def task_dimension(world: SphereWorld) -> int:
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


def geometry_scale(world: SphereWorld) -> float:
    """The size of the drawn details relative to the paper's: rho_1 / 0.5 m.

    Heights, thicknesses and marker sizes are multiplied by it, so they keep
    their proportion to the workspace; it is exactly 1 for the paper's wall.
    """
    return float(world.boundary_radius) / PAPER_BOUNDARY_RADIUS


def register_workspace_geometry(plant: MultibodyPlant, world: SphereWorld) -> None:
    """Adds the obstacles and the wall O_1 to `plant` as visual geometry.

    In 2-D: cylinders for the obstacles and a ring of boxes for the wall,
    named ``obstacle_<i>`` and ``wall_<j>``. In 3-D: spheres, named
    ``obstacle_<i>`` and ``wall``.

    Args:
        plant: a MultibodyPlant registered with a SceneGraph, not yet finalized.
        world: the workspace F.

    Raises:
        ValueError: the workspace is neither 2-D nor 3-D.
    """
    if isinstance(world, ShapeWorld):
        if world.sphere_world is None:
            _register_shapes(plant, world)
            return
        world = world.sphere_world
    if task_dimension(world) == 2:
        _register_planar(plant, world)
    else:
        _register_spatial(plant, world)


def _register_planar(plant: MultibodyPlant, world: SphereWorld) -> None:
    body = plant.world_body()
    scale = geometry_scale(world)
    height = OBSTACLE_HEIGHT * scale
    for i, (center, radius) in enumerate(
        zip(world.obstacle_centers, world.obstacle_radii, strict=True)
    ):
        plant.RegisterVisualGeometry(
            body,
            RigidTransform([center[0], center[1], 0.0]),
            Cylinder(radius, height),
            f"obstacle_{i}",
            OBSTACLE_RGBA,
        )
    # The wall O_1: a ring of boxes just outside the boundary circle, each a
    # little longer than its share of the circumference so that no gap shows.
    radius = world.boundary_radius
    thickness = WALL_THICKNESS * scale
    length = 2.0 * np.pi * (radius + thickness) / WALL_SEGMENTS * 1.02
    for j in range(WALL_SEGMENTS):
        angle = 2.0 * np.pi * j / WALL_SEGMENTS
        p = world.boundary_center + (radius + thickness / 2) * np.array(
            [np.cos(angle), np.sin(angle)]
        )
        plant.RegisterVisualGeometry(
            body,
            RigidTransform(RotationMatrix.MakeZRotation(angle), [p[0], p[1], 0.0]),
            Box(thickness, length, height / 2),
            f"wall_{j}",
            WALL_RGBA,
        )


def _register_spatial(plant: MultibodyPlant, world: SphereWorld) -> None:
    body = plant.world_body()
    for i, (center, radius) in enumerate(
        zip(world.obstacle_centers, world.obstacle_radii, strict=True)
    ):
        plant.RegisterVisualGeometry(
            body, RigidTransform(center), Sphere(radius), f"obstacle_{i}", OBSTACLE_RGBA
        )
    wall_rgba = WALL_RGBA.copy()
    wall_rgba[3] = WALL_ALPHA_3D
    plant.RegisterVisualGeometry(
        body,
        RigidTransform(world.boundary_center),
        Sphere(world.boundary_radius),
        "wall",
        wall_rgba,
    )


def _register_shapes(plant: MultibodyPlant, world: ShapeWorld) -> None:
    """A ShapeWorld's spheres as in a SphereWorld; other shapes are drawn by
    the playback (diagrams/playback.py) as triangle meshes."""
    from systems.shapes import Sphere as SphereShape

    body = plant.world_body()
    d = task_dimension(world)
    for i, shape in enumerate(world.obstacles):
        if not isinstance(shape, SphereShape):
            continue
        if d == 2:
            height = OBSTACLE_HEIGHT
            pose = RigidTransform([shape.center[0], shape.center[1], 0.0])
            geometry = Cylinder(shape.radius, height)
        else:
            pose, geometry = RigidTransform(shape.center), Sphere(shape.radius)
        plant.RegisterVisualGeometry(
            body, pose, geometry, f"obstacle_{i}", OBSTACLE_RGBA
        )
