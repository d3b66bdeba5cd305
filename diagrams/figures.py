"""Every figure of a run, for any scenario, and atomic PNG files.

The building blocks draw a workspace F (a SphereWorld or a ShapeWorld of
dimension 2 or 3, 3-D as projections onto coordinate planes; spheres as
circles, superellipsoids as their outlines), end-effector traces, the
collision spheres on the links at a few instants, and time series of the
logged signals, for one run or several runs compared (each a
:class:`PlottedRun` with its own style). :func:`standard_figures` composes
them into the five figures of one run of any scenario; the paper experiment
composes the same blocks into its Figs. 3-7.

Figures are built on matplotlib ``Figure`` objects (no pyplot, so no global
state and no backend to choose). Legends sit outside the axes, so they never
cover the data.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon as PolygonPatch

from diagrams.atomic_files import write_bytes_atomically
from diagrams.scenario import Scenario
from diagrams.workspace_geometry import (
    boundary_radius,
    superellipse_outline,
    superellipsoid_surface,
)
from systems.navigation_function import CollisionSphere, ShapeWorld, SphereWorld
from systems.shapes import Shape, signed_distance, support
from systems.shapes import Sphere as SphereShape

if TYPE_CHECKING:
    from diagrams.trajectory import Trajectory

FIGURE_DPI = 100

AXIS_NAMES = ("X", "Y", "Z")
"""The task-space coordinates' names, by index."""

STANDARD_FIGURES = ("workspace", "tracking_error", "speed", "internals", "torques")
"""The names of standard_figures()'s figures, and of the PNG files' stems."""

SPEED_LAWS = ("task", "joint")

LAW_STYLES = {
    "proposed": {"color": "C0", "linestyle": "-", "label": "proposed (33)"},
    "naive": {"color": "C3", "linestyle": "--", "label": r"naive, $\dot r = v(r)$"},
    "quadratic": {
        "color": "C2",
        "linestyle": "-.",
        "label": r"quadratic, $W = k\|\bar q\|^2$",
    },
    "cbf_qp": {"color": "C4", "linestyle": ":", "label": "CBF-QP"},
}
"""Each law's legend entry, colour and line style, the same in every figure
(PlottedRun keywords)."""


def alpha_colors(count: int) -> list:
    """`count` colours of one sequential map for a sweep of the CBF-QP's
    alpha, smallest alpha lightest; apart from the other laws' C0, C2, C3."""
    from matplotlib import colormaps

    cmap = colormaps["plasma"]
    if count == 1:
        return [cmap(0.45)]
    return [cmap(0.75 - 0.6 * i / (count - 1)) for i in range(count)]


_LEGEND_FONT_SIZE = 8


@dataclass(frozen=True)
class PlottedRun:
    """One logged run as the figures draw it.

    Attributes:
        trajectory: the run's logged signals (diagrams.trajectory.Trajectory).
        summary: the run's summary (the summary.json keys; the figures read
            ``controller`` and ``collision``).
        label: the legend entry of its curves, e.g. "proposed (33)".
        name: a short name for the labels of single signals, e.g. "proposed".
        color: its matplotlib colour.
        linestyle: its matplotlib line style.
    """

    trajectory: Trajectory
    summary: dict
    label: str
    name: str
    color: str = "C0"
    linestyle: str = "-"

    @property
    def law(self) -> str | None:
        """The controller law that produced the run (summary["controller"])."""
        return self.summary.get("controller")

    @property
    def collision(self) -> dict | None:
        """Where and when the run left F, or None."""
        return self.summary.get("collision")

    @property
    def end_label(self) -> str:
        """ " (leaves F at ... s)" for a run that left F, else ""."""
        if self.collision is None:
            return ""
        return f" (leaves F at {self.collision['time']:.3f} s)"

    @property
    def style(self) -> dict:
        """The run's colour and line style, as plot() keywords."""
        return {"color": self.color, "linestyle": self.linestyle}


def obstacle_name(index) -> str:
    """The paper's name of a collision's ``obstacle`` entry.

    run_scenario reports "boundary" for the wall O_1 and i for the i-th entry
    of ``workspace.obstacles``, which the paper numbers from O_2.
    """
    if index == "joint_limit":
        return "a joint limit"
    return "wall O_1" if index == "boundary" else f"O_{int(index) + 2}"


# ---------------------------------------------------------------------------
# The workspace.


Workspace = SphereWorld | ShapeWorld
"""A workspace F the figures draw."""

OUTLINE_SAMPLES = 720
"""Points of a superellipse's drawn outline: half a degree of its parameter
each."""
SURFACE_RINGS, SURFACE_SEGMENTS = 90, 180
"""The surface sampling of a 3-D superellipsoid whose projections are drawn:
2 degrees of latitude and of longitude (16 000 points)."""


def world_dimension(world: Workspace) -> int:
    """The dimension d of the task space of `world`."""
    return int(np.asarray(world.boundary_center).size)


def workspace_shapes(world: Workspace) -> tuple:
    """(wall, obstacles) of `world` as systems.shapes objects.

    A SphereWorld's circles become Sphere shapes holding its own arrays, so
    both kinds of world are drawn by one code path with the same numbers.
    """
    if isinstance(world, SphereWorld):
        boundary = SphereShape(world.boundary_center, world.boundary_radius)
        obstacles = tuple(
            SphereShape(center, radius)
            for center, radius in zip(
                world.obstacle_centers, world.obstacle_radii, strict=True
            )
        )
        return boundary, obstacles
    return world.boundary, tuple(world.obstacles)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of points in the plane (Andrew's monotone chain).

    Args:
        points: shape (m, 2).

    Returns:
        The indices of the hull's vertices, counterclockwise from the point
        of least x (then least y); points on an edge between two vertices,
        and repeated points, are left out.
    """
    points = np.asarray(points, dtype=float)
    order = np.lexsort((points[:, 1], points[:, 0]))
    xs, ys = points[:, 0].tolist(), points[:, 1].tolist()

    def turns_left(o: int, a: int, b: int) -> bool:
        cross = (xs[a] - xs[o]) * (ys[b] - ys[o]) - (ys[a] - ys[o]) * (xs[b] - xs[o])
        return cross > 0.0

    def chain(indices) -> list[int]:
        kept: list[int] = []
        for i in indices:
            while len(kept) >= 2 and not turns_left(kept[-2], kept[-1], i):
                kept.pop()
            if kept and xs[kept[-1]] == xs[i] and ys[kept[-1]] == ys[i]:
                continue  # a repeated point
            kept.append(i)
        return kept

    order = order.tolist()
    lower, upper = chain(order), chain(order[::-1])
    if len(lower) == 1:  # every point the same
        return np.array(lower)
    return np.array(lower[:-1] + upper[:-1])


def shape_outline(shape: Shape, plane: tuple[int, int] = (0, 1)) -> np.ndarray:
    """Points of the shape's surface whose projections onto `plane` outline
    the projection of the shape.

    2-D: the outline itself (superellipse_outline; for a sphere, its circle).
    3-D: for a superellipsoid, the surface sampled (superellipsoid_surface)
    and, of its projections, the convex hull's vertices (the shape is
    convex, so its projection is); for a sphere, the great circle parallel
    to the plane, whose projection is the sphere's.

    Returns:
        shape (m, d), points on the surface, in order around the outline.
    """
    i, j = plane
    if isinstance(shape, SphereShape):
        angles = 2.0 * np.pi * np.arange(OUTLINE_SAMPLES) / OUTLINE_SAMPLES
        points = np.tile(np.asarray(shape.center, dtype=float), (angles.size, 1))
        points[:, i] += shape.radius * np.cos(angles)
        points[:, j] += shape.radius * np.sin(angles)
        return points
    if shape.dimension == 2:
        return superellipse_outline(shape, OUTLINE_SAMPLES)
    vertices, _ = superellipsoid_surface(shape, SURFACE_RINGS, SURFACE_SEGMENTS)
    return vertices[convex_hull(vertices[:, [i, j]])]


def projection_planes(dimension: int) -> list[tuple[int, int]]:
    """The coordinate planes a workspace of `dimension` is drawn on.

    Returns:
        [(0, 1)] for 2-D; the X-Y, X-Z and Y-Z planes for 3-D.

    Raises:
        ValueError: the dimension is not 2 or 3.
    """
    if dimension == 2:
        return [(0, 1)]
    if dimension == 3:
        return [(0, 1), (0, 2), (1, 2)]
    raise ValueError(f"the task space must have 2 or 3 dimensions, got {dimension}")


def _check_plane(plane, dimension: int) -> tuple[int, int]:
    try:
        i, j = (int(index) for index in plane)
    except (TypeError, ValueError):
        raise ValueError(
            f"plane must be a pair of axis indices, got {plane!r}"
        ) from None
    if i == j or not (0 <= i < dimension and 0 <= j < dimension):
        raise ValueError(
            f"plane must be two different axis indices below {dimension}, got {plane!r}"
        )
    return i, j


def _check_points(points, dimension: int, what: str) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != dimension or points.shape[0] < 1:
        raise ValueError(
            f"{what} must have shape (N, {dimension}) for this {dimension}-D "
            f"workspace, got shape {points.shape}"
        )
    return points


def _check_point(point, dimension: int, what: str) -> None:
    size = np.asarray(point).size
    if size != dimension:
        raise ValueError(
            f"{what} must have {dimension} coordinates for this {dimension}-D "
            f"workspace, got {size}"
        )


def circle_points(center, radius: float, samples: int = 361) -> np.ndarray:
    """`samples` points of the circle in the plane, the first one repeated last.

    Returns:
        Shape (samples, 2).
    """
    angles = np.linspace(0.0, 2.0 * np.pi, samples)
    return np.asarray(center, dtype=float) + radius * np.stack(
        [np.cos(angles), np.sin(angles)], axis=-1
    )


def draw_workspace(
    ax,
    world: Workspace | Scenario,
    reference_points=None,
    *,
    plane: tuple[int, int] = (0, 1),
    reference_label: str = "reference path",
) -> None:
    """F white on grey: the wall's outside and the obstacles are shaded.

    Spheres are drawn as circles, superellipsoids as their outlines
    (shape_outline). For a 3-D world this draws the projection onto the
    coordinate plane `plane`, not a section: each sphere becomes the disc of
    the same radius around its projected centre, each superellipsoid the
    outline of its projection, so a trace that passes above or below an
    obstacle crosses its shadow.

    Args:
        ax: the matplotlib Axes.
        world: the workspace, 2-D or 3-D. A Scenario is read as its
            ``world()``, and when it has a 2-D
            ``path.circle`` and no `reference_points` are given, that circle
            is drawn as the reference (labelled "reference circle").
        reference_points: the task-space path, a closed curve, shape (N, d),
            drawn dotted; None draws none.
        plane: the pair of axis indices (horizontal, vertical) to draw.
        reference_label: the legend entry of the reference path.

    Raises:
        ValueError: `world` is not a workspace or Scenario, the dimension
            is not 2 or 3, `plane` is not two different axes of it, or
            `reference_points` does not have d columns.
    """
    if isinstance(world, Scenario):
        scenario = world
        world = scenario.world()
        circle = getattr(scenario.path, "circle", None)
        if reference_points is None and circle is not None and len(circle.center) == 2:
            reference_points = circle_points(circle.center, circle.radius)
            reference_label = "reference circle"
    if not isinstance(world, (SphereWorld, ShapeWorld)):
        raise ValueError(
            "world must be a ShapeWorld, a SphereWorld or a Scenario, got "
            f"{type(world).__name__}"
        )
    dimension = world_dimension(world)
    projection_planes(dimension)  # checks the dimension
    plane = _check_plane(plane, dimension)
    boundary, obstacles = workspace_shapes(world)
    ax.set_facecolor("0.85")
    patch, _ = _shape_patch(
        boundary, plane, facecolor="white", edgecolor="0.2", linewidth=1.5, zorder=0
    )
    ax.add_patch(patch)
    for i, shape in enumerate(obstacles):
        patch, anchor = _shape_patch(
            shape, plane, facecolor="0.6", edgecolor="0.2", linewidth=1.0, zorder=1
        )
        ax.add_patch(patch)
        # The label just outside the shape's upper right, clear of a small one.
        ax.annotate(
            f"$O_{i + 2}$",
            anchor,
            xytext=(2, 2),
            textcoords="offset points",
            fontsize=9,
            zorder=5,
        )
    if reference_points is not None:
        points = _check_points(reference_points, dimension, "reference_points")
        closed = np.vstack([points, points[:1]])
        ax.plot(
            closed[:, plane[0]],
            closed[:, plane[1]],
            color="0.4",
            linestyle=":",
            linewidth=1.2,
            label=reference_label,
            zorder=2,
        )
    ax.set_aspect("equal")
    ax.set_xlabel(f"{AXIS_NAMES[plane[0]]} [m]")
    ax.set_ylabel(f"{AXIS_NAMES[plane[1]]} [m]")


def _shape_patch(shape, plane, **style):
    """A sphere's disc, or the polygon of a superellipsoid's outline, and
    the point where its name is written: up and right of its projection."""
    if isinstance(shape, SphereShape):
        center = shape.center[list(plane)]
        patch = CirclePatch(center, shape.radius, **style)
        return patch, center + shape.radius * np.sqrt(0.5)
    outline = shape_outline(shape, plane)[:, list(plane)]
    anchor = outline[np.argmax(outline.sum(axis=1))]
    return PolygonPatch(outline, closed=True, **style), anchor


def set_workspace_limits(ax, world: Workspace, plane=(0, 1), *, margin=0.1):
    """Limits of `ax`: the wall's square in `plane`, widened by `margin` radii.

    A superellipsoid wall's square is centred on it and as wide as its
    larger extent along the plane's axes (its support function), widened by
    `margin` of that.
    """
    boundary = workspace_shapes(world)[0]
    if isinstance(boundary, SphereShape):
        c = np.asarray(world.boundary_center)[list(plane)]
        half = boundary.radius * (1.0 + margin)
    else:
        axes = np.eye(world_dimension(world))[list(plane)]
        high, low = support(boundary, axes), -support(boundary, -axes)
        c = 0.5 * (high + low)
        half = 0.5 * float(np.max(high - low)) * (1.0 + margin)
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)


def draw_point(ax, point, plane=(0, 1), **style) -> None:
    """A marker at the task-space `point` projected onto `plane`.

    Args:
        style: plot() keywords (marker, color, label, ...); the marker
            defaults to a dot, drawn above the traces.
    """
    point = np.asarray(point, dtype=float)
    style = {"marker": "o", "linestyle": "none", "zorder": 6, **style}
    ax.plot(point[plane[0]], point[plane[1]], **style)


def draw_run(ax, run: PlottedRun, plane=(0, 1), *, zorder: float = 3.0) -> None:
    """A run's end-effector trace on `plane`, and an X where it leaves F."""
    p = run.trajectory.p_WE
    ax.plot(
        p[:, plane[0]],
        p[:, plane[1]],
        linewidth=1.5,
        zorder=zorder,
        label=run.label,
        **run.style,
    )
    collision = run.collision
    if collision is not None:
        draw_point(
            ax,
            collision["position"],
            plane,
            marker="X",
            markersize=10,
            color=run.color,
            label=f"{run.name} leaves F (into {obstacle_name(collision['obstacle'])}"
            f" at t = {collision['time']:.3f} s)",
        )


# The collision spheres on the links.

SPHERE_INSTANT_STYLES = {
    "start": {"edgecolor": "0.35", "linestyle": "--"},
    "least": {"edgecolor": "C1", "linestyle": "-"},
    "end": {"edgecolor": "C4", "linestyle": ":"},
}
"""How the collision spheres are drawn at t = 0, at their least clearance
and at the end of the run: thin unfilled circles."""


def _signed_distance_bounds(shape, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds lo <= s <= hi on the signed distance s of points x (..., d) to
    the shape's surface, cheap to evaluate; exact (lo = hi) for a sphere.

    With the gauge n(x) (x = c + n(x) (z - c), z on the surface), a
    superellipsoid K of least semi-axis a_min holds the ball B(c, a_min)
    (it holds the ellipsoid of its semi-axes), so K + B((n - 1) a_min) lies
    in c + n (K - c): outside, s >= a_min (n - 1); inside, the ball of radius
    (1 - n) a_min about x is in K, s <= -a_min (1 - n). The surface point z
    on the ray bounds |s| by |x - c| |1 - 1/n|, and inside, |s| <= a_min
    (K lies between two planes 2 a_min apart).
    """
    offsets = x - shape.center
    distances = np.linalg.norm(offsets, axis=-1)
    if isinstance(shape, SphereShape):
        value = distances - shape.radius
        return value, value
    w = np.abs(offsets @ shape.rotation) / shape.semi_axes
    # The p-norm of w, scaled by its largest entry so that no power overflows.
    largest = w.max(axis=-1)
    safe = np.where(largest > 0.0, largest, 1.0)
    n = largest * np.sum((w / safe[..., np.newaxis]) ** shape.exponent, axis=-1) ** (
        1.0 / shape.exponent
    )
    a_min = shape.a_min
    with np.errstate(divide="ignore", invalid="ignore"):
        ray = np.where(n > 0.0, distances * np.abs(1.0 - 1.0 / n), np.inf)
    outside = n >= 1.0
    lo = np.where(outside, a_min * (n - 1.0), -np.minimum(a_min, ray))
    hi = np.where(outside, ray, -a_min * (1.0 - n))
    return lo, hi


def least_sphere_clearance(
    sphere_points: np.ndarray, spheres: Sequence[CollisionSphere], world: Workspace
) -> tuple[int, float] | None:
    """The sample at which the collision spheres come closest to the
    workspace's surfaces, and that clearance.

    The clearance of sphere j at sample k is its least Euclidean clearance
    to the obstacles and, where the wall applies to it (inside_boundary),
    to the wall: the values whose least over the run summary.json reports
    (navigation_function.sphere_clearances). The distance to a
    superellipsoid costs a search (systems.shapes.signed_distance), so cheap
    bounds (_signed_distance_bounds) screen the pairs first and only those
    that may hold the least are measured exactly.

    Args:
        sphere_points: the spheres' centres at each sample, shape (m, J, d).
        spheres: the J collision spheres (radius, inside_boundary), e.g.
            navigation_function.CollisionSphere.
        world: the workspace.

    Returns:
        (sample index, clearance [m]), the earliest sample on a tie; None
        when no sphere has a shape to keep clear of.
    """
    points = np.asarray(sphere_points, dtype=float)
    radii = np.array([float(sphere.radius) for sphere in spheres])
    walled = np.array(
        [bool(getattr(sphere, "inside_boundary", False)) for sphere in spheres]
    )
    boundary, obstacles = workspace_shapes(world)
    pairs = []  # (shape, wall, spheres, lower bounds, upper bounds)
    for shape, wall in [(boundary, True)] + [(o, False) for o in obstacles]:
        chosen = np.flatnonzero(walled) if wall else np.arange(len(radii))
        if chosen.size == 0:
            continue
        lo, hi = _signed_distance_bounds(shape, points[:, chosen])
        if wall:  # the distance inside the wall is minus its signed distance
            lo, hi = -hi, -lo
        pairs.append((shape, wall, chosen, lo - radii[chosen], hi - radii[chosen]))
    if not pairs:
        return None
    least_upper = min(float(hi.min()) for *_, hi in pairs)
    # The bounds carry a few roundings of the shapes' size.
    slack = 1e-9 * boundary_radius(world)
    best = (np.inf, 0)
    for shape, wall, chosen, lo, _ in pairs:
        samples, columns = np.nonzero(lo <= least_upper + slack)
        if samples.size == 0:
            continue
        if isinstance(shape, SphereShape):
            values = lo[samples, columns]
        else:
            centers = points[samples, chosen[columns]]
            distance = np.asarray(signed_distance(shape, centers), dtype=float)
            values = (-distance if wall else distance) - radii[chosen[columns]]
        # The earliest sample among equal values.
        order = np.lexsort((samples, values))[0]
        best = min(best, (float(values[order]), int(samples[order])))
    return best[1], best[0]


def collision_sphere_instants(
    t: np.ndarray,
    sphere_points: np.ndarray,
    spheres: Sequence[CollisionSphere],
    world: Workspace,
) -> list[tuple[int, str, dict]]:
    """The samples at which the workspace figure draws the collision spheres:
    t = 0, the least clearance (least_sphere_clearance) and the end, each
    once, with its legend entry and style (SPHERE_INSTANT_STYLES).

    Args:
        t: the sample times [s], shape (m,).
        sphere_points, spheres, world: as least_sphere_clearance.

    Returns:
        (sample index, label, style) in time order.
    """
    t = np.asarray(t, dtype=float)
    last = t.size - 1
    least = least_sphere_clearance(sphere_points, spheres, world)
    notes: dict[int, list[str]] = {0: [], last: []}
    roles = {0: "start", last: "end"}
    if last > 0:
        notes[last].append("end")
    if least is not None:
        index, clearance = least
        notes.setdefault(index, []).insert(
            0, f"least clearance {1e3 * clearance:.1f} mm"
        )
        roles[index] = "least"
    instants = []
    for index in sorted(notes):
        label = f"collision spheres at t = {t[index]:.3g} s"
        if notes[index]:
            label += f" ({', '.join(notes[index])})"
        instants.append((index, label, SPHERE_INSTANT_STYLES[roles[index]]))
    return instants


def draw_collision_spheres(
    ax,
    centers: np.ndarray,
    radii: Sequence[float],
    plane: tuple[int, int] = (0, 1),
    *,
    label: str | None = None,
    **style,
) -> None:
    """The collision spheres at one instant as thin circles of their radii
    around their centres projected onto `plane` (a 3-D ball's projection is
    the disc of its radius), between the workspace and the traces.

    Args:
        centers: shape (J, d).
        radii: shape (J,).
        label: the legend entry (on the first circle only).
        style: Circle patch keywords (edgecolor, linestyle, ...).
    """
    style = {"fill": False, "linewidth": 0.8, "zorder": 2.5, **style}
    for j, (center, radius) in enumerate(
        zip(np.asarray(centers, dtype=float), radii, strict=True)
    ):
        ax.add_patch(
            CirclePatch(
                center[list(plane)],
                float(radius),
                label=label if j == 0 else None,
                **style,
            )
        )


def _check_sphere_points(sphere_points, spheres, world, runs, dimension: int):
    """The collision spheres' centres and the spheres, checked against the
    first run's samples; spheres default to the ShapeWorld's."""
    if spheres is None:
        spheres = getattr(world, "spheres", ())
    spheres = tuple(spheres)
    points = np.asarray(sphere_points, dtype=float)
    samples = runs[0].trajectory.t.size
    wanted = (samples, len(spheres), dimension)
    if points.shape != wanted or not spheres:
        raise ValueError(
            "sphere_points must have shape (samples of the first run, number of "
            f"spheres, d) = {wanted}, got {points.shape}"
            + ("" if spheres else "; pass spheres (the world has none)")
        )
    return points, spheres


def _zoom_box(world: Workspace, runs: Sequence[PlottedRun]):
    """The start and the end of the shortest run (where a run leaves F), as a
    centre and a half width: at least 0.16 wall radii, and 0.08 wall radii
    beyond both points (a superellipsoid wall: its enclosing radius)."""
    start = runs[0].trajectory.p_WE[0]
    shortest = min(runs, key=lambda run: run.trajectory.t[-1])
    end = shortest.trajectory.p_WE[-1]
    rho = boundary_radius(world)
    half = max(0.16 * rho, 0.6 * np.max(np.abs(start - end)) + 0.08 * rho)
    return 0.5 * (start + end), half


def _outside_legend(fig, ax) -> None:
    """The legend of `ax`'s labelled artists, below every axes of `fig`."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="outside lower center",
            ncol=min(3, len(handles)),
            fontsize=_LEGEND_FONT_SIZE,
        )


def figure_workspace(
    world: Workspace,
    runs: Sequence[PlottedRun],
    reference_points=None,
    *,
    reference_label: str = "reference path",
    marked_point=None,
    marked_label: str = "",
    zoom: bool = False,
    title: str = "End-effector path in F",
    figsize: tuple[float, float] | None = None,
    sphere_points: np.ndarray | None = None,
    spheres: Sequence[CollisionSphere] | None = None,
) -> Figure:
    """The end-effector traces in F, the start, the exits and the reference.

    2-D: the plane; 3-D: the projections onto the X-Y, X-Z and Y-Z planes side
    by side (see draw_workspace), each with the same content. With
    `sphere_points`, the first run's collision spheres at t = 0, at their
    least clearance and at the end (collision_sphere_instants).

    Args:
        world: the workspace, 2-D or 3-D.
        runs: the runs to draw (the first one's start is marked).
        reference_points: the task-space path, shape (N, d), or None.
        reference_label: its legend entry.
        marked_point: a task-space point to mark with a white dot (e.g.
            phi_x(r(0))), or None.
        marked_label: its legend entry.
        zoom: add, under each projection (at its right for 2-D), a view
            zoomed on the start and on the end of the shortest run.
        title: the heading, above the plane (2-D) or above the three
            projections (3-D).
        figsize: the figure's size [in]; None: one that fits the panels.
        sphere_points: the centres of the first run's collision spheres at
            each of its samples, shape (N, J, d) (N = len(trajectory.t)), or
            None to draw none.
        spheres: the J collision spheres (radius, inside_boundary), e.g.
            navigation_function.CollisionSphere; None: the ShapeWorld's.

    Raises:
        ValueError: a trace, an exit position or the marked point does not
            have d coordinates, or sphere_points does not fit the first run
            and the spheres.
    """
    dimension = world_dimension(world)
    planes = projection_planes(dimension)
    for run in runs:
        _check_points(run.trajectory.p_WE, dimension, f"{run.name}'s p_WE")
        if run.collision is not None:
            _check_point(
                run.collision["position"], dimension, f"{run.name}'s exit position"
            )
    if marked_point is not None:
        _check_point(marked_point, dimension, "marked_point")
    instants = []
    if sphere_points is not None:
        sphere_points, spheres = _check_sphere_points(
            sphere_points, spheres, world, runs, dimension
        )
        radii = [sphere.radius for sphere in spheres]
        instants = collision_sphere_instants(
            runs[0].trajectory.t, sphere_points, spheres, world
        )
    columns = len(planes)
    if figsize is None:
        figsize = (7.5, 7.5) if dimension == 2 else (15.0, 6.0)
        if zoom:
            figsize = (14.0, 6.5) if dimension == 2 else (15.0, 11.0)
    fig = Figure(figsize=figsize, layout="constrained")
    if zoom and dimension == 2:
        main_axes, zoom_axes = fig.subplots(
            1, 2, gridspec_kw={"width_ratios": [1.6, 1.0]}
        )
        main_axes, zoom_axes = [main_axes], [zoom_axes]
    elif zoom:
        grid = fig.subplots(2, columns, squeeze=False)
        main_axes, zoom_axes = list(grid[0]), list(grid[1])
    else:
        main_axes, zoom_axes = list(fig.subplots(1, columns, squeeze=False)[0]), []
    for index, plane in enumerate(planes):
        panels = [main_axes[index]] + ([zoom_axes[index]] if zoom else [])
        for ax in panels:
            draw_workspace(
                ax,
                world,
                reference_points,
                plane=plane,
                reference_label=reference_label,
            )
            for sample, label, style in instants:
                draw_collision_spheres(
                    ax, sphere_points[sample], radii, plane, label=label, **style
                )
            for order, run in enumerate(runs):
                draw_run(ax, run, plane, zorder=3.0 + order)
            draw_point(
                ax,
                runs[0].trajectory.p_WE[0],
                plane,
                color="k",
                label="start $x(0)$",
            )
            if marked_point is not None:
                draw_point(
                    ax,
                    marked_point,
                    plane,
                    color="k",
                    markerfacecolor="white",
                    label=marked_label,
                )
        set_workspace_limits(main_axes[index], world, plane)
        if zoom:
            center, half = _zoom_box(world, runs)
            ax = zoom_axes[index]
            ax.set_xlim(center[plane[0]] - half, center[plane[0]] + half)
            ax.set_ylim(center[plane[1]] - half, center[plane[1]] + half)
            main_axes[index].indicate_inset_zoom(ax, edgecolor="0.3")
            ax.set_title("Near the start", fontsize=10)
        if dimension == 3:
            main_axes[index].set_title(
                f"{AXIS_NAMES[plane[0]]}-{AXIS_NAMES[plane[1]]} projection",
                fontsize=10,
            )
    if title:
        if dimension == 2:
            main_axes[0].set_title(title)
        else:
            fig.suptitle(title)
    _outside_legend(fig, main_axes[0])
    return fig


# ---------------------------------------------------------------------------
# Time series.


def time_axes(fig: Figure, rows: int, zoom_end: float | None = None) -> np.ndarray:
    """Axes for time plots, one row per signal, shape (rows, columns).

    Args:
        fig: the figure to add them to.
        rows: how many signals.
        zoom_end: None: one column, the whole run; a time [s]: a second,
            narrower column showing [0, zoom_end].
    """
    if zoom_end is None:
        axes = fig.subplots(rows, 1, squeeze=False, sharex=True)
    else:
        axes = fig.subplots(
            rows, 2, squeeze=False, gridspec_kw={"width_ratios": [3, 1]}
        )
        for ax in axes[:, 1]:
            ax.set_xlim(0.0, zoom_end)
        axes[0, 1].set_title(f"first {zoom_end:g} s", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    return axes


def zoom_window(runs: Sequence[PlottedRun], *, at_least: float = 0.0) -> float:
    """A zoom on the start: twice the shortest run's length, rounded up to
    0.1 s, at least 0.5 s (and `at_least`), at most the longest run's length."""
    durations = [float(run.trajectory.t[-1]) for run in runs]
    end = max(0.5, at_least, np.ceil(20.0 * min(durations)) / 10.0)
    return float(min(end, max(durations)))


def plot_series(axes_row, t, y, *, semilogy=False, label=None, **style) -> None:
    """Plots y(t) on each axes of a row of time_axes(): over the whole run in
    the first, and over its time window in a zoom axes (so that the zoom's
    y-range fits the window); the legend entry on the first only."""
    t, y = np.asarray(t), np.asarray(y)
    for index, ax in enumerate(axes_row):
        shown = slice(None) if index == 0 else t <= ax.get_xlim()[1]
        text = label if index == 0 else None
        (ax.semilogy if semilogy else ax.plot)(t[shown], y[shown], label=text, **style)


def plot_runs(
    axes_row,
    runs: Sequence[PlottedRun],
    y_of: Callable,
    *,
    label: bool = True,
    **options,
) -> None:
    """plot_series of y_of(trajectory) for each run, in its style."""
    for run in runs:
        plot_series(
            axes_row,
            run.trajectory.t,
            y_of(run.trajectory),
            label=run.label + run.end_label if label else None,
            **run.style,
            **options,
        )


def row_legend(axes_row) -> None:
    """The legend of a row's labelled curves, at the right of its last axes."""
    handles, labels = axes_row[0].get_legend_handles_labels()
    if handles:
        axes_row[-1].legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            borderaxespad=0.0,
            fontsize=_LEGEND_FONT_SIZE,
        )


def _time_figure(figsize, rows: int, zoom_end, default_height: float) -> tuple:
    if figsize is None:
        figsize = (11.0 if zoom_end is not None else 10.0, 1.0 + default_height * rows)
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, time_axes(fig, rows, zoom_end)


def joint_units(angular: Sequence[bool] | None, joints: int) -> list[tuple[str, str]]:
    """(position, force) units of each joint: (rad, N m) for an angle, (m, N)
    for a prismatic coordinate; angles when `angular` is None."""
    if angular is None:
        angular = [True] * joints
    return [("rad", "N m") if a else ("m", "N") for a in angular]


def _norm_unit(units: list[tuple[str, str]]) -> str:
    kinds = sorted({position for position, _ in units})
    return kinds[0] if len(kinds) == 1 else " or ".join(kinds)


def figure_tracking_error(
    runs: Sequence[PlottedRun],
    *,
    per_joint: bool = False,
    zoom_end: float | None = None,
    title: str = "Tracking error",
    figsize: tuple[float, float] | None = None,
    angular: Sequence[bool] | None = None,
) -> Figure:
    """||q - phi(r)|| against t (log scale), and each q_i - phi_i(r) first
    when `per_joint`. `angular` marks the revolute coordinates (for units)."""
    joints = runs[0].trajectory.q.shape[1]
    units = joint_units(angular, joints)
    rows = (joints if per_joint else 0) + 1
    fig, axes = _time_figure(figsize, rows, zoom_end, 2.6)
    if per_joint:
        for j in range(joints):
            plot_runs(
                axes[j],
                runs,
                lambda tr, j=j: tr.q[:, j] - tr.phi[:, j],
                label=j == 0,
            )
            axes[j, 0].set_ylabel(rf"$q_{j + 1} - \phi_{j + 1}(r)$ [{units[j][0]}]")
    plot_runs(
        axes[-1],
        runs,
        lambda tr: tr.tracking_error,
        label=not per_joint,
        semilogy=True,
    )
    axes[-1, 0].set_ylabel(rf"$\|q - \phi(r)\|$ [{_norm_unit(units)}]")
    row_legend(axes[0])
    axes[0, 0].set_title(title)
    return fig


def figure_speed(
    runs: Sequence[PlottedRun],
    *,
    v_d: float,
    speed_law: str,
    zoom_end: float | None = None,
    title: str = "",
    figsize: tuple[float, float] | None = None,
) -> Figure:
    """The speed the speed law assigns, against v_d.

    speed_law "task": the end-effector speed ||xdot|| [m/s]; "joint": the
    joint speed ||qdot|| [rad/s] (systems/reference_path.py).

    Raises:
        ValueError: an unknown speed law.
    """
    if speed_law not in SPEED_LAWS:
        raise ValueError(f"speed_law must be task or joint, got {speed_law!r}")
    task = speed_law == "task"
    fig, axes = _time_figure(figsize, 1, zoom_end, 3.5)
    plot_runs(
        axes[0],
        runs,
        (lambda tr: tr.speed) if task else (lambda tr: np.linalg.norm(tr.v, axis=1)),
    )
    unit = "m/s" if task else "rad/s"
    for i, ax in enumerate(axes[0]):
        ax.axhline(
            v_d,
            color="k",
            linewidth=0.8,
            linestyle="-.",
            label=f"assigned $v_d$ = {v_d:g} {unit}" if i == 0 else None,
        )
    axes[0, 0].set_ylabel(r"$\|\dot x\|$ [m/s]" if task else r"$\|\dot q\|$ [rad/s]")
    row_legend(axes[0])
    axes[0, 0].set_title(title or ("End-effector speed" if task else "Joint speed"))
    return fig


def figure_torques(
    runs: Sequence[PlottedRun],
    *,
    zoom_end: float | None = None,
    title: str = "Joint torques",
    figsize: tuple[float, float] | None = None,
    angular: Sequence[bool] | None = None,
) -> Figure:
    """Each joint's torque (or force, for a prismatic joint) against t."""
    joints = runs[0].trajectory.torque.shape[1]
    units = joint_units(angular, joints)
    fig, axes = _time_figure(figsize, joints, zoom_end, 2.6)
    for j in range(joints):
        plot_runs(axes[j], runs, lambda tr, j=j: tr.torque[:, j], label=j == 0)
        axes[j, 0].set_ylabel(rf"$\tau_{j + 1}$ [{units[j][1]}]")
    row_legend(axes[0])
    axes[0, 0].set_title(title)
    return fig


def figure_traces(world, runs, reference_points, *, title: str):
    """The end-effector trace of each run in F, one panel per run (a 3-D
    workspace in its X-Y projection)."""
    columns = min(4, len(runs))
    rows = math.ceil(len(runs) / columns)
    fig = Figure(figsize=(4.0 * columns, 4.2 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False)
    for ax, run in zip(axes.flat, runs, strict=False):
        draw_workspace(ax, world, reference_points)
        draw_run(ax, run)
        draw_point(ax, run.trajectory.p_WE[0], color="k", markersize=4)
        set_workspace_limits(ax, world)
        collision = run.collision
        outcome = (
            f"left F at {collision['time']:.3g} s"
            if collision is not None
            else f"min clearance {1e3 * run.trajectory.clearance.min():.1f} mm"
        )
        ax.set_title(f"{run.name}\n{outcome}", fontsize=9)
    for ax in axes.flat[len(runs) :]:
        ax.set_visible(False)
    if world_dimension(world) == 3:
        title += " (X-Y projection)"
    fig.suptitle(title)
    return fig


def figure_clearance(runs, *, title: str):
    """The least clearance to the wall and the obstacles against t."""
    fig = Figure(figsize=(11.0, 4.5), layout="constrained")
    zoom = zoom_window(runs)
    axes = time_axes(fig, 1, zoom)
    plot_runs(axes[0], runs, lambda tr: tr.clearance.min(axis=1))
    for ax in axes[0]:
        ax.axhline(0.0, color="k", linewidth=0.8)
    axes[0, 0].set_ylabel("least clearance [m]")
    axes[0, 0].set_title(title)
    row_legend(axes[0])
    return fig


def figure_distributions(
    starts: Sequence[Mapping[str, Mapping]],
    colors: Mapping[str, str],
    *,
    torque_unit: str,
    title: str,
):
    """Box plots over the starts of a study, per law: the least clearance,
    the time to converge (converged runs only) and the peak |u| (on a log
    axis when its values span more than three decades).

    Args:
        starts: per start, per law name, the run's metrics
            ("min_clearance", "time_to_converge", "max_abs_torque", and
            "failed" for a run that failed, which is left out).
        colors: the laws to show, in order, with their colours.
    """
    names = list(colors)
    panels = (
        ("min_clearance", "least clearance [m]"),
        ("time_to_converge", "time to converge [s] (converged runs)"),
        ("max_abs_torque", f"max abs(u) [{torque_unit}]"),
    )
    fig = Figure(figsize=(max(9.0, 1.1 * len(names) * 3), 5.0), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (metric, label) in zip(axes, panels, strict=True):
        data, positions, box_colors, ticks = [], [], [], []
        for i, name in enumerate(names):
            values = [
                s[name][metric]
                for s in starts
                if "failed" not in s[name] and s[name][metric] is not None
            ]
            tick = name
            if metric == "time_to_converge":
                tick += f"\n{len(values)} of {len(starts)}"
            ticks.append(tick)
            if values:
                data.append(values)
                positions.append(i)
                box_colors.append(colors[name])
        if data:
            boxes = ax.boxplot(data, positions=positions, patch_artist=True, widths=0.6)
            for patch, color in zip(boxes["boxes"], box_colors, strict=True):
                patch.set_facecolor(color)
                patch.set_alpha(0.5)
            # Every start as a dot, spread sideways (a fixed spread: the
            # same figure from the same data).
            for position, values, color in zip(
                positions, data, box_colors, strict=True
            ):
                spread = 0.2 if len(values) > 1 else 0.0
                ax.scatter(
                    position + np.linspace(-spread, spread, len(values)),
                    values,
                    s=6,
                    color=color,
                    edgecolors="k",
                    linewidths=0.2,
                    zorder=3,
                )
        ax.set_xticks(range(len(names)), ticks, rotation=45, ha="right", fontsize=8)
        ax.set_xlim(-0.6, len(names) - 0.4)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)
        if metric == "min_clearance":
            ax.axhline(0.0, color="k", linewidth=0.8)
        values = np.concatenate(data) if data else np.empty(0)
        if metric == "max_abs_torque" and values.size and values.min() > 0:
            if values.max() > 1e3 * values.min():
                ax.set_yscale("log")
    fig.suptitle(title)
    return fig


def figure_internals(
    runs: Sequence[PlottedRun],
    *,
    k: float,
    gamma4: float,
    zoom_end: float | None = None,
    title: str = "Inside the controller",
    figsize: tuple[float, float] | None = None,
) -> Figure:
    """kU and g with the levels k and gamma_4; r; rdot against v(r).

    The first run is the one the figure is about: its g and v(r) are drawn,
    and, when its law is "proposed", the times with kU >= gamma_4 (beta = 0 in
    (33), so r waits) are shaded. The other runs add their kU, r and rdot for
    comparison.
    """
    fig, axes = _time_figure(figsize, 3, zoom_end, 2.8)
    first = runs[0]
    tr = first.trajectory
    if first.law == "proposed":
        frozen = tr.W >= gamma4
        for i, ax in enumerate(axes.flat):
            ax.fill_between(
                tr.t,
                0,
                1,
                where=frozen,
                transform=ax.get_xaxis_transform(),
                color="C2",
                alpha=0.15,
                linewidth=0,
                label=r"$kU \geq \gamma_4$: $\beta = 0$, $\dot r$ frozen"
                if i == 0
                else None,
            )
    row = axes[0]
    for order, run in enumerate(runs):
        plot_series(
            row,
            run.trajectory.t,
            run.trajectory.W,
            semilogy=True,
            label=f"$kU$ ({run.name})" + run.end_label,
            **run.style,
        )
        if order == 0:
            plot_series(
                row,
                tr.t,
                tr.g,
                semilogy=True,
                color="C1" if first.color != "C1" else "C4",
                linestyle=first.linestyle,
                label=f"$g$ ({first.name})",
            )
    for i, ax in enumerate(row):
        ax.axhline(
            k, color="k", linewidth=1.0, label=f"$k$ = {k:g}" if i == 0 else None
        )
        ax.axhline(
            gamma4,
            color="C2",
            linewidth=1.0,
            linestyle="-.",
            label=rf"$\gamma_4$ = {gamma4:g}" if i == 0 else None,
        )
    row[0].set_ylabel("$kU$, $g$")
    row[0].set_title(title, fontsize=10)
    for run in runs:
        plot_series(
            axes[1],
            run.trajectory.t,
            run.trajectory.r,
            label=f"$r$ ({run.name})",
            **run.style,
        )
    axes[1, 0].set_ylabel("$r$ [rad]")
    for order, run in enumerate(runs):
        free_rate = run.law in ("naive", "quadratic", "cbf_qp")  # rdot = v(r)
        rate = r"$\dot r = v(r)$" if free_rate else r"$\dot r$"
        plot_series(
            axes[2],
            run.trajectory.t,
            run.trajectory.rdot,
            label=f"{rate} ({run.name})",
            **run.style,
        )
        if order == 0:
            plot_series(
                axes[2],
                tr.t,
                tr.v_path,
                color="k",
                linewidth=0.8,
                linestyle="-.",
                label=f"$v(r)$ ({first.name})",
            )
    axes[2, 0].set_ylabel(r"$\dot r$, $v(r)$ [rad/s]")
    for axes_row in axes:
        row_legend(axes_row)
    return fig


# ---------------------------------------------------------------------------
# The standard set for one run of any scenario.


def standard_figures(
    *,
    world: Workspace,
    trajectory: Trajectory,
    summary: dict,
    reference_points,
    v_d: float,
    speed_law: str,
    k: float,
    gamma4: float,
    title: str = "",
    angular: Sequence[bool] | None = None,
    sphere_points: np.ndarray | None = None,
    spheres: Sequence[CollisionSphere] | None = None,
) -> dict[str, Figure]:
    """The five figures of one run, for a task space of 2 or 3 dimensions.

    Args:
        world: the workspace F (a SphereWorld, or a ShapeWorld, e.g.
            Scenario.world()).
        trajectory: the run's logged signals, p_WE of shape (N, d).
        summary: the run's summary (summary.json keys: ``controller`` names
            the run, ``collision`` marks its exit from F).
        reference_points: the task-space path, shape (M, d), or None.
        v_d: the assigned speed (m/s for speed_law "task", rad/s for "joint").
        speed_law: "task" or "joint".
        k, gamma4: the controller's level k and threshold gamma_4.
        title: a heading for every figure (e.g. the scenario's name); "" for
            none.
        angular: which joint coordinates are angles (rad, N m) rather than
            lengths (m, N); None for all angles.
        sphere_points: the centres of the collision spheres at each logged
            sample, shape (N, J, d), drawn on the workspace figure at t = 0,
            at their least clearance and at the end; None draws none.
        spheres: the J collision spheres (radius, inside_boundary), e.g.
            Scenario.arm.collision_spheres_of_world(); None: the ShapeWorld's.

    Returns:
        By name (STANDARD_FIGURES): "workspace" (the trace, start, exit and
        reference in the plane, or in three projections for 3-D),
        "tracking_error" (||q - phi(r)||, log scale), "speed" (||xdot||, or
        ||qdot|| for the joint law, against v_d), "internals" (kU and g
        against k and gamma_4, r, rdot against v(r)) and "torques" (one row
        per joint).

    Raises:
        ValueError: p_WE or reference_points does not have the world's
            dimension, sphere_points does not fit the trajectory and the
            spheres, or the speed law is unknown.
    """
    dimension = world_dimension(world)
    projection_planes(dimension)
    _check_points(trajectory.p_WE, dimension, "trajectory.p_WE")
    if reference_points is not None:
        _check_points(reference_points, dimension, "reference_points")
    if speed_law not in SPEED_LAWS:
        raise ValueError(f"speed_law must be task or joint, got {speed_law!r}")
    name = summary.get("controller") or "run"
    run = PlottedRun(trajectory, summary, label=name, name=name)
    max_g_minus_k = float(np.max(trajectory.g - k))
    figures = {
        "workspace": figure_workspace(
            world,
            [run],
            reference_points,
            title=f"{title}: end-effector path in F"
            if title
            else "End-effector path in F",
            sphere_points=sphere_points,
            spheres=spheres,
        ),
        "tracking_error": figure_tracking_error([run], angular=angular),
        "speed": figure_speed([run], v_d=v_d, speed_law=speed_law),
        "internals": figure_internals(
            [run],
            k=k,
            gamma4=gamma4,
            title=f"Inside the controller: max $g - k$ = {max_g_minus_k:.3g}",
        ),
        "torques": figure_torques([run], angular=angular),
    }
    if title:
        for name, fig in figures.items():
            if name != "workspace":
                fig.suptitle(title)
    return figures


def write_standard_figures(figures: dict[str, Figure], output_dir) -> list[Path]:
    """Saves each figure as ``<name>.png`` in `output_dir` (created if missing).

    Returns:
        The files written, in the order of `figures`.
    """
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        path = output_dir / f"{name}.png"
        save_figure(fig, path)
        paths.append(path)
    return paths


def figure_png(fig: Figure) -> bytes:
    """`fig` as a PNG at FIGURE_DPI."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=FIGURE_DPI)
    return buffer.getvalue()


def save_figure(fig: Figure, filename: Path) -> None:
    """Saves `fig` as a PNG at FIGURE_DPI, atomically."""
    write_bytes_atomically(figure_png(fig), filename)


def figure_lead_in(
    *,
    trajectory,
    lead_in: dict,
    lead_in_points: np.ndarray,
    reference_points: np.ndarray,
    threshold: float = 1e-3,
) -> Figure:
    """The lead-in (summary.json ``lead_in``): where it runs and how closely
    it is tracked.

    Left, in the two task coordinates the path and the lead-in spread over
    most: the path's lap, the
    lead-in f(phi(r)) for r in [r(0), r_join] and the end effector's
    trajectory. Right: ||q - phi(r)|| against time (log scale), with the
    threshold of ``reached_path_after`` and the moment r passes r_join.

    Args:
        trajectory: the run's Trajectory.
        lead_in: summary.json ``lead_in``.
        lead_in_points: f(phi(r)) along the lead-in, shape (N, d).
        reference_points: f(phi(r)) over one lap of the path, shape (M, d).
        threshold: ``reached_path_after``'s error threshold [rad].
    """
    fig = Figure(figsize=(11.0, 4.6), layout="constrained")
    space, error = fig.subplots(1, 2)
    spread = np.ptp(np.vstack([reference_points, lead_in_points]), axis=0)
    axes = np.sort(np.argsort(spread)[::-1][:2])
    space.plot(*reference_points[:, axes].T, color="0.55", lw=1.5, label="path")
    space.plot(
        *lead_in_points[:, axes].T, color="tab:orange", lw=2.0, ls="--", label="lead-in"
    )
    space.plot(
        *trajectory.p_WE[:, axes].T, color="tab:blue", lw=1.0, label="end effector"
    )
    space.plot(*trajectory.p_WE[0, axes], "ko", ms=5, label="x(0)")
    space.set_aspect("equal", adjustable="datalim")
    names = "xyz"
    space.set_xlabel(f"{names[axes[0]]} [m]")
    space.set_ylabel(f"{names[axes[1]]} [m]")
    space.set_title(
        f"lead-in: {lead_in['planner']}, {lead_in['length']:.2f} rad, "
        f"{lead_in['duration']:.2f} s"
    )
    space.legend(loc="best", fontsize=8)
    floor = 1e-16  # an error of exactly 0 at t = 0 has no logarithm
    error.semilogy(trajectory.t, np.maximum(trajectory.tracking_error, floor))
    error.axhline(threshold, color="tab:red", lw=1.0, ls=":", label="1e-3 rad")
    past = np.nonzero(trajectory.r >= lead_in["r_join"])[0]
    if past.size:
        error.axvline(
            trajectory.t[past[0]],
            color="tab:orange",
            lw=1.0,
            ls="--",
            label="r = r_join",
        )
    error.set_xlabel("t [s]")
    error.set_ylabel("||q - phi(r)|| [rad]")
    error.set_title("tracking error along the lead-in and after")
    error.legend(loc="best", fontsize=8)
    return fig
