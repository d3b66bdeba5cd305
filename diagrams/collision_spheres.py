"""Spheres that cover a model's collision geometry, as a scenario's YAML.

Every point of every collision (proximity) geometry of the model lies inside
the union of the spheres, and the output says by how much the spheres
overestimate each geometry. Paste the printed block under ``arm:`` in a
scenario file.

Example:
    python -m diagrams.collision_spheres --urdf models/spatial_arm.urdf

The covering rule, for a geometry G (in its own frame, axis +z for cylinders
and capsules):

- sphere of radius r: itself (radius R >= r with ``--radius R``);
- cylinder of radius a and half-length L: n = ceil(2L / s_max) balls on the
  axis at the centres of n equal slabs of thickness s = 2L / n, radius
  rho = sqrt(a^2 + (s/2)^2): the farthest point of a slab from its centre is
  a point of its rim, at exactly that distance, so each ball covers its slab
  and the end caps are covered by the end slabs;
- capsule of radius a between the cap centres z = -L and z = +L: n + 1 balls
  on the axis from -L to +L at spacing s = 2L / n, the same rho: a point of
  the cylindrical part is within s/2 of a centre along the axis and within a
  of the axis, and each hemispherical cap is the ball of radius a <= rho
  about an end centre;
- box of half-extents (h_x, h_y, h_z): a grid of n_x n_y n_z equal cells of
  half-sizes e_i = h_i / n_i, one ball of radius rho = |e| (the cell's
  half-diagonal) at each cell's centre. The grid spans all three dimensions,
  but a dimension no longer than the spacing gets one cell, so by default a
  plate gets one layer and a bar one row: gridding the thin dimension too
  would multiply the count for a smaller overestimate only where the box is
  chunky, and ``--spacing`` asks for that.

The spacing s_max is ``--spacing`` or, by default, the geometry's smallest
width (the diameter 2a, or the box's shortest side). That default minimises
the overestimate of axis balls on a cylinder: with rho = sqrt(a^2 + (s/2)^2)
it is rho - min(a, s/2) (see `overestimate`), which falls with s up to s = 2a
and rises after, so a finer spacing costs more spheres and reaches farther
beyond the end caps; at s = 2a it is (sqrt(2) - 1) a. For a box the same
choice gives near-cubic cells with overestimate (sqrt(3) - 1) times the half
thickness. With ``--radius R`` the spacing follows from R instead: the
largest s with sqrt(a^2 + (s/2)^2) <= R, which needs R > a; a box takes the
fewest cells whose half-diagonal is at most R.
"""

import argparse
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Capsule, Cylinder, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import DiagramBuilder

from models import load_arm

DECIMALS = 6
"""Decimal places of the printed numbers in m (micrometres): centres are
rounded to them and radii rounded up by enough to keep each printed ball
around the exact one."""

MAX_SPHERES_PER_GEOMETRY = 10_000
"""More spheres than this for one geometry means a spacing or radius far too
small for the geometry's size; refuse rather than print a huge list."""

_CEIL_TOLERANCE = 1e-9
"""2L / s within this of an integer n counts as n slabs: 1.1 / 0.1 evaluates
to 11.000000000000002, and a twelfth sphere for it would be waste. The slab
actually used is recomputed as 2L / n, and the radius from it, so the
tolerance never costs coverage."""

_ROUNDING_SLACK = 1e-14
"""[m] Double rounding of a centre passed through a pose: a few tens of ulps
of a metre-scale model, and 100 times below the 1e-12 m to which the tests
check the cover."""


class CoverError(ValueError):
    """Bad input: the model cannot be loaded, has no collision geometry, or
    the requested radius or spacing cannot cover it. The message is one
    sentence, fit for a command line."""


@dataclass(frozen=True)
class CoverSphere:
    """One ball of the cover, fixed in a body frame.

    Attributes:
        frame: the name of the body frame it is fixed in.
        offset: its centre in that frame, shape (3,) [m].
        radius: [m].
        geometry: the name of the collision geometry it helps cover.
    """

    frame: str
    offset: np.ndarray
    radius: float
    geometry: str


@dataclass(frozen=True)
class GeometryCover:
    """The cover of one collision geometry.

    Attributes:
        frame: the name of the body frame the geometry is fixed in.
        name: the geometry's name.
        shape: the geometry (a pydrake.geometry Sphere, Cylinder, Capsule or
            Box), in its own frame G.
        X_BG: the pose of G in the body frame B.
        spheres: the balls that cover it, centres in B.
        overestimate: the one-sided Hausdorff distance from the union of
            `spheres` to the geometry [m]: the largest distance from a point
            inside some ball to the geometry (exact, see `overestimate`).
    """

    frame: str
    name: str
    shape: object
    X_BG: RigidTransform
    spheres: tuple[CoverSphere, ...]
    overestimate: float

    @property
    def description(self) -> str:
        """The shape and its dimensions, e.g. "cylinder r 0.06 length 0.3"."""
        return describe_shape(self.shape)


@dataclass(frozen=True)
class CoverResult:
    """The spheres that cover every supported collision geometry of a model.

    Attributes:
        urdf: the model, as given.
        geometries: one GeometryCover per covered geometry, in the model's
            body order.
        skipped: one sentence per collision geometry of a shape the cover
            does not handle (a mesh, an ellipsoid, ...).
    """

    urdf: str
    geometries: tuple[GeometryCover, ...]
    skipped: tuple[str, ...]

    @property
    def spheres(self) -> tuple[CoverSphere, ...]:
        """Every ball, geometry by geometry."""
        return tuple(s for g in self.geometries for s in g.spheres)

    @property
    def overestimate(self) -> float:
        """The largest per-geometry overestimate [m]. It bounds the one-sided
        Hausdorff distance from all spheres to the union of the covered
        geometries (a ball may be closer to a neighbouring geometry than to
        its own, never farther from the union than from its own)."""
        return max(g.overestimate for g in self.geometries)


def describe_shape(shape) -> str:
    """A shape and its dimensions in m, e.g. "box 0.5 x 0.06 x 0.06"."""
    if isinstance(shape, Sphere):
        return f"sphere r {shape.radius():g}"
    if isinstance(shape, Cylinder):
        return f"cylinder r {shape.radius():g} length {shape.length():g}"
    if isinstance(shape, Capsule):
        return f"capsule r {shape.radius():g} length {shape.length():g}"
    if isinstance(shape, Box):
        return f"box {shape.width():g} x {shape.depth():g} x {shape.height():g}"
    return type(shape).__name__.lower()


def signed_distance(shape, p_GQ: np.ndarray) -> np.ndarray:
    """The signed distance from points Q to a shape: positive outside.

    Args:
        shape: a Sphere, Cylinder (axis +z), Capsule (axis +z) or Box,
            centred at the origin of its frame G, as Drake defines them.
        p_GQ: the points in G, shape (3,) or (N, 3) [m].

    Returns:
        The distances, shape () or (N,) [m]; inside, minus the distance to
        the surface.
    """
    p = np.asarray(p_GQ, dtype=float)
    if isinstance(shape, Sphere):
        return np.linalg.norm(p, axis=-1) - shape.radius()
    if isinstance(shape, Capsule):
        half = 0.5 * shape.length()
        along = np.clip(p[..., 2], -half, half)
        off_axis = p - np.stack(
            [np.zeros_like(along), np.zeros_like(along), along], axis=-1
        )
        return np.linalg.norm(off_axis, axis=-1) - shape.radius()
    if isinstance(shape, Cylinder):
        # The cylinder is the rectangle |r| <= a, |z| <= L swept about the
        # axis, so its distance is the 2-D box distance in (r, z).
        q = np.stack(
            [
                np.hypot(p[..., 0], p[..., 1]) - shape.radius(),
                np.abs(p[..., 2]) - 0.5 * shape.length(),
            ],
            axis=-1,
        )
    elif isinstance(shape, Box):
        q = np.abs(p) - 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
    else:
        raise TypeError(f"no signed distance for a {type(shape).__name__}")
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    return outside + inside


def overestimate(shape, p_GC: np.ndarray, radius: float) -> float:
    """The one-sided Hausdorff distance from a union of equal balls to a shape.

    For a closed convex set G with support function h_G, the distance from a
    point x is d(x, G) = max(0, max_{|v| = 1} v.x - h_G(v)): the supporting
    plane at x's nearest point attains it, and no supporting plane is
    farther from x than that point. The inner maximum is the signed distance
    sd(x, G) (minus the depth inside G). Over a ball B(c, rho) the two maxima swap:
    max_{x in B} d(x, G) = max(0, max_v v.c + rho - h_G(v)) = max(0, rho +
    sd(c, G)). The union's largest distance is the largest over its balls,
    so the overestimate is exact in closed form for every convex shape. For a
    cylinder of radius a covered by axis balls at spacing s it is
    rho - min(a, s/2): the bulge of the sides, or the end balls reaching
    beyond the caps.

    Args:
        shape: a Sphere, Cylinder, Capsule or Box, in its frame G.
        p_GC: the balls' centres in G, shape (N, 3) [m].
        radius: the balls' radius rho [m].

    Returns:
        max over x in the union of d(x, G) [m].
    """
    return float(max(0.0, radius + np.max(signed_distance(shape, p_GC))))


def _slab_count(length: float, spacing: float) -> int:
    """The fewest equal slabs of `length` no thicker than `spacing`."""
    return max(1, math.ceil(length / spacing - _CEIL_TOLERANCE))


def _half_width(shape) -> float:
    """The half-width a of the cross-section the axis balls must reach."""
    if isinstance(shape, Sphere | Cylinder | Capsule):
        return float(shape.radius())
    return 0.5 * min(shape.width(), shape.depth(), shape.height())


def _box_cells(half: np.ndarray, radius: float) -> np.ndarray | None:
    """The fewest cells (n_x, n_y, n_z) whose half-diagonal is at most radius.

    A small branch and bound: the count n_x n_y n_z falls as a dimension
    gets fewer cells, and each n_i needs h_i / n_i < radius, so the search
    walks n_x and n_y upward from those minima, takes the least feasible n_z,
    and stops a branch once its product cannot beat the best (or exceeds
    MAX_SPHERES_PER_GEOMETRY, which bounds the search). Ties go to the
    largest least half-size, the smaller overestimate.

    Returns:
        The cell counts, or None if every grid has more than
        MAX_SPHERES_PER_GEOMETRY cells.
    """
    lowest = [math.floor(h / radius) + 1 for h in half]
    best, best_key = None, (MAX_SPHERES_PER_GEOMETRY, -math.inf)
    n_x = lowest[0]
    while n_x * lowest[1] * lowest[2] <= best_key[0]:
        n_y = lowest[1]
        while n_x * n_y * lowest[2] <= best_key[0]:
            room = radius**2 - (half[0] / n_x) ** 2 - (half[1] / n_y) ** 2
            if room > 0.0:
                n_z = max(lowest[2], math.ceil(half[2] / math.sqrt(room)))
                cells = np.array([n_x, n_y, n_z])
                key = (n_x * n_y * n_z, -float(np.min(half / cells)))
                if key <= best_key:
                    best, best_key = cells, key
            n_y += 1
        n_x += 1
    return best


def cover_shape(
    shape, *, radius: float | None = None, spacing: float | None = None
) -> tuple[np.ndarray, float]:
    """Balls that cover one shape, by the rule in the module docstring.

    Args:
        shape: a Sphere, Cylinder (axis +z), Capsule (axis +z) or Box, in
            its frame G.
        radius: the balls' radius; None to derive it from the spacing.
        spacing: the largest distance between neighbouring centres; None
            for the shape's smallest width. Not used with `radius`.

    Returns:
        (p_GC, rho): the centres in G, shape (N, 3), and their radius.

    Raises:
        CoverError: `radius` is too small for the shape's cross-section, or
            the cover would need more than MAX_SPHERES_PER_GEOMETRY balls.
    """
    a = _half_width(shape)
    if radius is not None and not isinstance(shape, Box):
        # A ball centred on the axis reaches the cross-section's edge only
        # if it is wider; a sphere may be covered by itself.
        too_small = radius < a if isinstance(shape, Sphere) else radius <= a
        if too_small:
            needed = "at least" if isinstance(shape, Sphere) else "more than"
            raise CoverError(
                f"--radius {radius:g} cannot cover a {describe_shape(shape)}: "
                f"it must be {needed} the cross-section's half-width {a:g}"
            )
    if isinstance(shape, Sphere):
        return np.zeros((1, 3)), float(a if radius is None else radius)
    if isinstance(shape, Box):
        half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        if radius is None:
            step = 2.0 * a if spacing is None else spacing
            cells = np.array([_slab_count(2.0 * h, step) for h in half])
        else:
            cells = _box_cells(half, radius)
            if cells is None:
                _check_count(shape, MAX_SPHERES_PER_GEOMETRY + 1)
        _check_count(shape, int(np.prod(cells)))
        e = half / cells
        axes = [
            -h + e_i * (2 * np.arange(n) + 1)
            for h, e_i, n in zip(half, e, cells, strict=True)
        ]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return grid, _radius_at_least(radius, float(np.linalg.norm(e)))
    length = float(shape.length())
    if radius is None:
        step = 2.0 * a if spacing is None else spacing
    else:
        step = 2.0 * math.sqrt(radius**2 - a**2)
    if isinstance(shape, Cylinder):
        n = _slab_count(length, step)
        _check_count(shape, n)
        s = length / n
        z = -0.5 * length + s * (np.arange(n) + 0.5)
    else:
        # A capsule's caps are balls of radius a about z = -L and +L, so the
        # end centres sit there; a capsule of zero length is one ball.
        n = _slab_count(length, step) if length > 0.0 else 0
        _check_count(shape, n + 1)
        s = length / n if n else 0.0
        z = -0.5 * length + s * np.arange(n + 1)
    centres = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
    return centres, _radius_at_least(radius, math.hypot(a, 0.5 * s))


def _radius_at_least(radius: float | None, needed: float) -> float:
    """The requested radius, or what the cells need: the tolerance in the
    slab count may leave the requested one short by an ulp or so."""
    return needed if radius is None else max(float(radius), needed)


def _check_count(shape, count: int) -> None:
    if count > MAX_SPHERES_PER_GEOMETRY:
        raise CoverError(
            f"a {describe_shape(shape)} would need more than "
            f"{MAX_SPHERES_PER_GEOMETRY} spheres; ask for a larger --spacing or "
            "--radius"
        )


def _rounded(p_BC: np.ndarray, rho: float, decimals: int | None):
    """Centres rounded to `decimals` places, and a radius rounded up by
    enough to keep each rounded ball around the exact one, so the rounded
    cover still covers.

    Dividing the rounded integers by 10**decimals (exact) rather than
    multiplying by 10**-decimals (inexact) gives the double nearest the
    decimal, which prints as it. A radius short of the exact bound by less
    than _ROUNDING_SLACK is accepted: that is double rounding of centres
    computed through a pose (0.45 arrives as 0.44999999999999996), and a
    step up for it would print the hand's 0.03 as 0.030001.
    """
    if decimals is None:
        return p_BC, rho
    scale = 10.0**decimals
    centres = np.round(p_BC * scale) / scale + 0.0  # + 0.0: no -0.0
    needed = rho + float(np.max(np.linalg.norm(centres - p_BC, axis=1)))
    steps = math.ceil((needed - _ROUNDING_SLACK) * scale)
    while steps / scale < needed - _ROUNDING_SLACK:  # the product may round down
        steps += 1
    return centres, steps / scale


def _copy_shape(shape):
    """An owned copy of an inspector's shape, which may not outlive it."""
    if isinstance(shape, Sphere):
        return Sphere(shape.radius())
    if isinstance(shape, Cylinder):
        return Cylinder(shape.radius(), shape.length())
    if isinstance(shape, Capsule):
        return Capsule(shape.radius(), shape.length())
    return Box(shape.width(), shape.depth(), shape.height())


def cover_model(
    urdf: str,
    *,
    radius: float | None = None,
    spacing: float | None = None,
    decimals: int | None = DECIMALS,
) -> CoverResult:
    """Spheres that cover every collision geometry of a model.

    Args:
        urdf: ``package://navtrack/...`` or a path to any model file a
            Parser reads.
        radius: every sphere's radius [m]; the spacing then follows from it.
        spacing: the largest distance between neighbouring centres [m];
            default the geometry's smallest width. Not with `radius`.
        decimals: the decimal places in m of the returned numbers (centres
            rounded, radii rounded up so the cover still covers); None
            keeps them exact.

    Returns:
        The spheres and their overestimates, geometry by geometry.

    Raises:
        CoverError: the file is missing or unreadable, the model has no
            collision geometry of a supported shape, radius or spacing is
            not positive or both are given, or radius is too small.
    """
    if radius is not None and spacing is not None:
        raise CoverError("give --radius or --spacing, not both")
    for flag, value in (("--radius", radius), ("--spacing", spacing)):
        if value is not None and not 0.0 < value < math.inf:
            raise CoverError(f"{flag} must be a positive length, not {value:g}")
    if "://" not in urdf and not Path(urdf).is_file():
        raise CoverError(f"{urdf}: no such file")

    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    try:
        load_arm(plant, urdf)
    except RuntimeError as error:
        first_line = str(error).strip().splitlines()[0] if str(error) else ""
        raise CoverError(f"could not load {urdf}: {first_line}") from None
    plant.Finalize()
    inspector = scene_graph.model_inspector()

    covers, skipped = [], []
    for index in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(index))
        frame_id = plant.GetBodyFrameIdIfExists(body.index())
        if frame_id is None:
            continue
        for geometry_id in inspector.GetGeometries(frame_id, Role.kProximity):
            # Drake scopes the name by the model instance; the body already
            # says which model it belongs to.
            name = inspector.GetName(geometry_id).removeprefix(
                plant.GetModelInstanceName(body.model_instance()) + "::"
            )
            shape = inspector.GetShape(geometry_id)
            if not isinstance(shape, Sphere | Cylinder | Capsule | Box):
                skipped.append(
                    f"skipped {body.name()}/{name}: a {type(shape).__name__} is "
                    "not a sphere, cylinder, capsule or box"
                )
                continue
            shape = _copy_shape(shape)
            # The pose in the geometry's registered frame, the body frame:
            # GetPoseInFrame in Drake 1.51 and 1.58 alike (GetPoseInParent
            # is gone from both).
            X_BG = RigidTransform(inspector.GetPoseInFrame(geometry_id))
            try:
                p_GC, rho = cover_shape(shape, radius=radius, spacing=spacing)
            except CoverError as error:
                raise CoverError(f"{body.name()}/{name}: {error}") from None
            p_BC, rho = _rounded((X_BG @ p_GC.T).T, rho, decimals)
            spheres = tuple(
                CoverSphere(body.name(), centre, rho, name) for centre in p_BC
            )
            p_GC = (X_BG.inverse() @ p_BC.T).T
            covers.append(
                GeometryCover(
                    body.name(),
                    name,
                    shape,
                    X_BG,
                    spheres,
                    overestimate(shape, p_GC, rho),
                )
            )
    if not covers:
        reason = "; ".join(skipped) if skipped else "it has no <collision> element"
        raise CoverError(f"{urdf} has no collision geometry to cover ({reason})")
    return CoverResult(urdf, tuple(covers), tuple(skipped))


def _number(value: float) -> str:
    return repr(float(value) + 0.0)


def _yaml_name(name: str) -> str:
    """A frame name as a YAML scalar: plain when safe, else double-quoted."""
    if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.\-]*", name) and name.lower() not in {
        "true",
        "false",
        "null",
        "yes",
        "no",
        "on",
        "off",
    }:
        return name
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def format_yaml(result: CoverResult) -> str:
    """The ``collision_spheres:`` block for ``arm:`` in a scenario file.

    The spheres come first, then a comment line per geometry with its
    overestimate, one per skipped geometry, and the total.
    """
    lines = ["collision_spheres:"]
    for s in result.spheres:
        offset = ", ".join(_number(x) for x in s.offset)
        lines.append(
            f"  - {{frame: {_yaml_name(s.frame)}, offset: [{offset}], "
            f"radius: {_number(s.radius)}}}"
        )
    for g in result.geometries:
        count = len(g.spheres)
        plural = "s" if count != 1 else ""
        lines.append(
            f"# {g.frame}/{g.name} ({g.description}): {count} sphere{plural} of "
            f"radius {_number(g.spheres[0].radius)}, overestimate "
            f"{g.overestimate:.6f} m"
        )
    lines.extend(f"# {line}" for line in result.skipped)
    lines.append(
        f"# total: {len(result.spheres)} spheres on {len(result.geometries)} "
        f"geometries, overestimate {result.overestimate:.6f} m (the largest)"
    )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--urdf",
        required=True,
        help="the model: package://navtrack/... or a file path",
    )
    size = parser.add_mutually_exclusive_group()
    size.add_argument(
        "--radius",
        type=float,
        help="every sphere's radius [m]; the spacing follows from it",
    )
    size.add_argument(
        "--spacing",
        type=float,
        help="the largest distance between neighbouring centres [m] "
        "(default: each geometry's smallest width)",
    )
    args = parser.parse_args()
    try:
        result = cover_model(args.urdf, radius=args.radius, spacing=args.spacing)
    except CoverError as error:
        print(f"collision_spheres: error: {error}", file=sys.stderr)
        return 1
    sys.stdout.write(format_yaml(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
