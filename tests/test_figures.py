"""Tests of diagrams/figures.py on made-up runs (no simulation).

The runs are closed-form curves in 2-D and 3-D sphere worlds and worlds of
superellipsoids; the tests read back what the figures drew (line data,
patches, labels, axes) and compare it with the arrays they were given, with
the shapes' own functions (outlines on the surfaces) and with today's drawing
of a sphere world (the same PNG bytes).
"""

import itertools

import matplotlib.image
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon as PolygonPatch

from diagrams import figures as dut
from diagrams.scenario import Circle, Scenario, Workspace
from diagrams.trajectory import Trajectory
from systems.navigation_function import (
    CollisionSphere,
    ShapeWorld,
    SphereWorld,
    clearances,
    sphere_clearances,
)
from systems.shapes import Sphere, Superellipsoid, shape_function, support

# The paper's workspace (models/paper_experiment.yaml), and a 3-D one: a
# ball of radius 0.5 m around (0.5, 0, 0.4) with two spherical obstacles.
WORLD_2D = SphereWorld.make([0.5, 0.0], 0.5, [[0.5, 0.0], [0.9, -0.08]], [0.09, 0.025])
WORLD_3D = SphereWorld.make(
    [0.5, 0.0, 0.4], 0.5, [[0.5, 0.0, 0.4], [0.75, 0.2, 0.55]], [0.1, 0.05]
)
SAMPLES = 400
K, GAMMA4 = 10.0, 5.0

# Exact equality: the figures hand the given arrays' columns to matplotlib,
# which stores them as float64 unchanged.
EXACT = 0.0


def reference_points(dimension: int, samples: int = 200) -> np.ndarray:
    """A circle of radius 0.3 m around the wall's centre; in 3-D an ellipse,
    the circle tilted about the Y axis."""
    s = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    if dimension == 2:
        return np.array([0.5, 0.0]) + 0.3 * np.stack([np.cos(s), np.sin(s)], axis=1)
    return np.array([0.5, 0.0, 0.4]) + 0.3 * np.stack(
        [np.cos(s), np.sin(s), 0.5 * np.cos(s)], axis=1
    )


def made_up_run(dimension: int, joints: int, *, collided: bool) -> tuple:
    """A Trajectory that spirals from near the wall onto the reference circle,
    and its summary; `collided`: the run ends at an exit from F at its last
    sample."""
    t = np.linspace(0.0, 4.0, SAMPLES)
    circle = reference_points(dimension, SAMPLES)
    center = circle.mean(axis=0)
    radius = 0.3 + 0.12 * np.exp(-t)  # from 0.42 m down towards the circle
    p_WE = center + (circle - center) * (radius / 0.3)[:, np.newaxis]
    q = np.stack([np.sin(t + j) for j in range(joints)], axis=1)
    phi = q - 0.2 * np.exp(-t)[:, np.newaxis] * np.arange(1, joints + 1)
    W = 9.9 * np.exp(-2.0 * t)
    trajectory = Trajectory(
        t=t,
        q=q,
        v=np.gradient(q, t, axis=0),
        p_WE=p_WE,
        speed=np.linalg.norm(np.gradient(p_WE, t, axis=0), axis=1),
        torque=np.stack([np.cos(3.0 * t + j) for j in range(joints)], axis=1),
        W=W,
        g=np.maximum(W, 5.5),
        r=np.where(W >= GAMMA4, 1.0, 1.0 + 1.6 * (t - t[np.argmax(W < GAMMA4)])),
        rdot=np.where(W >= GAMMA4, 0.0, 1.6),
        v_path=np.full(SAMPLES, 1.6),
        phi=phi,
        phi_dot=np.gradient(phi, t, axis=0),
        clearance=clearances(p_WE, WORLD_2D if dimension == 2 else WORLD_3D),
    )
    collision = None
    if collided:
        collision = {
            "time": float(t[-1]),
            "obstacle": 1,
            "position": [float(x) for x in p_WE[-1]],
        }
    summary = {"controller": "proposed", "collided": collided, "collision": collision}
    return trajectory, summary


def make_figures(dimension: int, joints: int, *, collided=True, speed_law="task"):
    world = WORLD_2D if dimension == 2 else WORLD_3D
    trajectory, summary = made_up_run(dimension, joints, collided=collided)
    figures = dut.standard_figures(
        world=world,
        trajectory=trajectory,
        summary=summary,
        reference_points=reference_points(dimension),
        v_d=0.5,
        speed_law=speed_law,
        k=K,
        gamma4=GAMMA4,
        title=f"made-up {dimension}-D run",
    )
    return figures, trajectory, summary


def line_labelled(ax, label: str):
    (line,) = [line for line in ax.get_lines() if line.get_label() == label]
    return line


@pytest.mark.parametrize("dimension, joints", [(2, 2), (3, 3)])
def test_standard_figures_are_the_five_with_their_axes(dimension, joints):
    figures, trajectory, summary = make_figures(dimension, joints)
    assert list(figures) == list(dut.STANDARD_FIGURES)
    assert all(isinstance(fig, Figure) for fig in figures.values())
    planes = {2: [(0, 1)], 3: [(0, 1), (0, 2), (1, 2)]}[dimension]
    assert len(figures["workspace"].axes) == len(planes)
    assert len(figures["tracking_error"].axes) == 1
    assert len(figures["speed"].axes) == 1
    assert len(figures["internals"].axes) == 3
    assert len(figures["torques"].axes) == joints

    names = "XYZ"
    for ax, (i, j) in zip(figures["workspace"].axes, planes, strict=True):
        assert ax.get_xlabel() == f"{names[i]} [m]"
        assert ax.get_ylabel() == f"{names[j]} [m]"
        assert ax.get_aspect() == 1.0
        # The trace is the run's p_WE, projected onto the panel's plane.
        np.testing.assert_allclose(
            line_labelled(ax, "proposed").get_xydata(),
            trajectory.p_WE[:, [i, j]],
            rtol=0,
            atol=EXACT,
        )
        start = line_labelled(ax, "start $x(0)$").get_xydata()
        np.testing.assert_allclose(start, [trajectory.p_WE[0, [i, j]]], atol=EXACT)
        # The exit marker is at the collision's position, projected.
        (exit_marker,) = [line for line in ax.get_lines() if line.get_marker() == "X"]
        position = np.asarray(summary["collision"]["position"])
        np.testing.assert_allclose(
            exit_marker.get_xydata(), [position[[i, j]]], atol=EXACT
        )
        assert "leaves F (into O_3" in exit_marker.get_label()
        # The reference path, closed: its first point repeated at the end.
        reference = line_labelled(ax, "reference path").get_xydata()
        points = reference_points(dimension)[:, [i, j]]
        np.testing.assert_allclose(reference, np.vstack([points, points[:1]]))
        # One disc for the wall and one per obstacle, at the projected centres.
        centers = [patch.center for patch in ax.patches]
        np.testing.assert_allclose(
            centers, WORLD_2D.centers if dimension == 2 else WORLD_3D.centers[:, [i, j]]
        )

    (error_ax,) = figures["tracking_error"].axes
    assert error_ax.get_yscale() == "log"
    assert error_ax.get_xlabel() == "t [s]"
    np.testing.assert_allclose(
        line_labelled(error_ax, "proposed (leaves F at 4.000 s)").get_ydata(),
        # The norm computed here, not by Trajectory.tracking_error.
        np.sqrt(np.sum((trajectory.q - trajectory.phi) ** 2, axis=1)),
        rtol=1e-15,  # one rounding of the square root and the sum
    )

    (speed_ax,) = figures["speed"].axes
    assert speed_ax.get_ylabel() == r"$\|\dot x\|$ [m/s]"
    np.testing.assert_allclose(speed_ax.get_lines()[0].get_ydata(), trajectory.speed)
    v_d_line = line_labelled(speed_ax, "assigned $v_d$ = 0.5 m/s")
    np.testing.assert_allclose(v_d_line.get_ydata(), [0.5, 0.5])

    levels, r_ax, rate_ax = figures["internals"].axes
    assert levels.get_yscale() == "log"
    np.testing.assert_allclose(line_labelled(levels, "$k$ = 10").get_ydata(), [K, K])
    np.testing.assert_allclose(
        line_labelled(levels, r"$\gamma_4$ = 5").get_ydata(), [GAMMA4, GAMMA4]
    )
    np.testing.assert_allclose(
        line_labelled(levels, "$g$ (proposed)").get_ydata(), trajectory.g
    )
    np.testing.assert_allclose(
        line_labelled(r_ax, "$r$ (proposed)").get_ydata(), trajectory.r
    )
    np.testing.assert_allclose(
        line_labelled(rate_ax, "$v(r)$ (proposed)").get_ydata(), trajectory.v_path
    )
    np.testing.assert_allclose(
        line_labelled(rate_ax, r"$\dot r$ (proposed)").get_ydata(), trajectory.rdot
    )

    for j, ax in enumerate(figures["torques"].axes):
        assert ax.get_ylabel() == rf"$\tau_{j + 1}$ [N m]"
        np.testing.assert_allclose(
            ax.get_lines()[0].get_ydata(), trajectory.torque[:, j], atol=EXACT
        )


def test_joint_speed_law_plots_the_joint_speed():
    figures, trajectory, _ = make_figures(2, 2, speed_law="joint")
    (ax,) = figures["speed"].axes
    assert ax.get_ylabel() == r"$\|\dot q\|$ [rad/s]"
    np.testing.assert_allclose(
        ax.get_lines()[0].get_ydata(),
        np.hypot(trajectory.v[:, 0], trajectory.v[:, 1]),
        rtol=1e-15,  # np.hypot and the norm round differently, by an ulp
    )
    line_labelled(ax, "assigned $v_d$ = 0.5 rad/s")


def test_a_run_that_stays_in_F_has_no_exit_marker():
    figures, _, _ = make_figures(3, 3, collided=False)
    for ax in figures["workspace"].axes:
        assert not [line for line in ax.get_lines() if line.get_marker() == "X"]


@pytest.mark.parametrize("dimension", [2, 3])
def test_write_standard_figures_writes_five_pngs(dimension, tmp_path):
    figures, _, _ = make_figures(dimension, dimension)
    paths = dut.write_standard_figures(figures, tmp_path / "out")
    assert [path.name for path in paths] == [
        f"{name}.png" for name in dut.STANDARD_FIGURES
    ]
    for path in paths:
        # 10 kB: a blank 100-dpi canvas of these sizes compresses to ~5 kB.
        assert path.stat().st_size > 10_000, path.name
        image = matplotlib.image.imread(path)
        width, height = figures[path.stem].get_size_inches()
        assert image.shape[:2] == (
            round(height * dut.FIGURE_DPI),
            round(width * dut.FIGURE_DPI),
        )


def test_the_old_scenario_call_draws_the_reference_circle(paper_scenario):
    fig = Figure()
    ax = fig.add_subplot()
    dut.draw_workspace(ax, paper_scenario)
    circle = paper_scenario.path.circle
    xy = line_labelled(ax, "reference circle").get_xydata()
    # Every point on the circle, to the rounding of cos and sin (1e-15 m).
    np.testing.assert_allclose(
        np.linalg.norm(xy - circle.center, axis=1), circle.radius, atol=1e-15
    )
    assert len(ax.patches) == 1 + len(paper_scenario.workspace.obstacles)


def test_draw_workspace_projects_spheres_to_discs_of_the_same_radius():
    fig = Figure()
    ax = fig.add_subplot()
    dut.draw_workspace(ax, WORLD_3D, plane=(2, 0))
    np.testing.assert_allclose(
        [patch.center for patch in ax.patches], WORLD_3D.centers[:, [2, 0]]
    )
    np.testing.assert_allclose(
        [patch.radius for patch in ax.patches], WORLD_3D.radii, atol=EXACT
    )
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("Z [m]", "X [m]")
    assert not ax.get_lines()  # no reference_points, no reference path


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda ax: dut.draw_workspace(ax, WORLD_2D, plane=(0, 2)), "plane"),
        (lambda ax: dut.draw_workspace(ax, WORLD_3D, plane=(1, 1)), "plane"),
        (
            lambda ax: dut.draw_workspace(ax, WORLD_3D, reference_points(2)),
            r"reference_points must have shape \(N, 3\)",
        ),
        (lambda ax: dut.draw_workspace(ax, "world"), "SphereWorld or a Scenario"),
        (
            lambda ax: dut.draw_workspace(
                ax, SphereWorld.make([0.0] * 4, 1.0, np.zeros((0, 4)), [])
            ),
            "2 or 3 dimensions",
        ),
    ],
)
def test_draw_workspace_rejects_bad_input(call, message):
    ax = Figure().add_subplot()
    with pytest.raises(ValueError, match=message):
        call(ax)


def test_standard_figures_reject_a_trace_of_the_wrong_dimension():
    trajectory, summary = made_up_run(2, 2, collided=False)
    arguments = dict(
        trajectory=trajectory,
        summary=summary,
        reference_points=None,
        v_d=0.5,
        k=K,
        gamma4=GAMMA4,
    )
    with pytest.raises(ValueError, match=r"p_WE must have shape \(N, 3\)"):
        dut.standard_figures(world=WORLD_3D, speed_law="task", **arguments)
    with pytest.raises(ValueError, match="speed_law must be task or joint"):
        dut.standard_figures(world=WORLD_2D, speed_law="tasks", **arguments)


def test_zoom_window_follows_the_shortest_run():
    long_run, summary = made_up_run(2, 2, collided=False)  # 4 s
    short = Trajectory(**{**vars(long_run), "t": long_run.t * 0.0575})  # 0.23 s
    runs = [
        dut.PlottedRun(long_run, summary, label="a", name="a"),
        dut.PlottedRun(short, summary, label="b", name="b"),
    ]
    # Twice 0.23 s rounded up to 0.1 s is 0.5 s, also the least zoom.
    assert dut.zoom_window(runs) == pytest.approx(0.5)
    assert dut.zoom_window(runs, at_least=1.6) == pytest.approx(1.6)
    assert dut.zoom_window(runs[:1], at_least=9.0) == pytest.approx(4.0)


@pytest.mark.parametrize("dimension, panels", [(2, 2), (3, 6)])
def test_workspace_zoom_shows_the_start_and_the_shortest_run_s_end(dimension, panels):
    world = WORLD_2D if dimension == 2 else WORLD_3D
    long_run, summary = made_up_run(dimension, dimension, collided=False)
    short_run, short_summary = made_up_run(dimension, dimension, collided=True)
    short = Trajectory(
        **{
            name: value[:40] if isinstance(value, np.ndarray) else value
            for name, value in vars(short_run).items()
        }
    )
    short_summary["collision"]["position"] = [float(x) for x in short.p_WE[-1]]
    runs = [
        dut.PlottedRun(long_run, summary, label="a", name="a"),
        dut.PlottedRun(short, short_summary, label="b", name="b", color="C3"),
    ]
    fig = dut.figure_workspace(world, runs, reference_points(dimension), zoom=True)
    assert len(fig.axes) == panels
    zooms = fig.axes[1:] if dimension == 2 else fig.axes[3:]
    planes = dut.projection_planes(dimension)
    for ax, (i, j) in zip(zooms, planes, strict=True):
        for point in (long_run.p_WE[0], short.p_WE[-1]):
            x_low, x_high = ax.get_xlim()
            y_low, y_high = ax.get_ylim()
            assert x_low < point[i] < x_high and y_low < point[j] < y_high
        # Square windows, so that equal aspect keeps the panel's shape.
        assert np.diff(ax.get_xlim()) == pytest.approx(np.diff(ax.get_ylim()))


def test_figure_workspace_rejects_a_marked_point_of_the_wrong_dimension():
    trajectory, summary = made_up_run(3, 3, collided=False)
    run = dut.PlottedRun(trajectory, summary, label="a", name="a")
    with pytest.raises(ValueError, match="marked_point must have 3 coordinates"):
        dut.figure_workspace(WORLD_3D, [run], marked_point=[0.5, 0.0])


# --- workspaces among shapes ---------------------------------------------------

# A rounded-rectangle wall (exponent 8) around the paper's workspace, with a
# circle, a rotated ellipse and a rotated rounded box (exponent 4).
SHAPES_2D = ShapeWorld(
    boundary=Superellipsoid.make([0.5, 0.0], [0.55, 0.45], 8),
    obstacles=(
        Sphere.make([0.5, 0.0], 0.08),
        Superellipsoid.make([0.85, -0.2], [0.08, 0.04], 2, [0.6]),
        Superellipsoid.make([0.2, 0.25], [0.06, 0.05], 4, [0.3]),
    ),
)
# An ellipsoid wall and a rotated ellipsoid obstacle in 3-D.
SHAPES_3D = ShapeWorld(
    boundary=Superellipsoid.make([0.5, 0.0, 0.4], [0.55, 0.5, 0.45], 2, [0.2, 0, 0.3]),
    obstacles=(
        Superellipsoid.make([0.5, 0.0, 0.4], [0.12, 0.06, 0.08], 2, [0.3, 0.2, 0.5]),
        Sphere.make([0.75, 0.2, 0.55], 0.05),
    ),
)

# A point on the surface has n(y)^2 = 1, and shape_function is
# a_min^2 (n^2 - 1). The outline points carry a few roundings each (cos and
# sin, the power 2/p, the rotation and the centre: under 10 eps relative to
# |x| <= 1.1 m), and shape_function's own y = R^T (x - c) as many, so n^2
# is 1 to within 20 eps |x| / a_min ~ 1e-13 for a_min >= 0.04 m; 1e-12 leaves
# a margin.
ON_SURFACE = 1e-12  # |n^2 - 1|


def assert_on_surface(shape, points) -> None:
    for x in points:
        value, _ = shape_function(shape, np.asarray(x), wall=False)
        assert abs(value) <= ON_SURFACE * shape.a_min**2, (x, value)


def test_convex_hull_matches_a_brute_force_hull():
    rng = np.random.default_rng(3)

    def extreme(points) -> set[int]:
        """Points in no closed triangle of three others and on no segment
        between two others: the hull's vertices."""

        def cross(o, a, b):
            return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

        def on_segment(p, a, b):
            between = (p[0] - a[0]) * (p[0] - b[0]) + (p[1] - a[1]) * (p[1] - b[1])
            return cross(a, b, p) == 0 and between <= 0

        def in_triangle(p, a, b, c):
            if cross(a, b, c) == 0:
                return False  # flat: on_segment covers it
            signs = [cross(a, b, p), cross(b, c, p), cross(c, a, p)]
            return all(s >= 0 for s in signs) or all(s <= 0 for s in signs)

        found = set()
        for i, p in enumerate(points):
            others = [q for k, q in enumerate(points) if k != i]
            covered = any(
                on_segment(p, a, b) for a, b in itertools.combinations(others, 2)
            ) or any(
                in_triangle(p, a, b, c) for a, b, c in itertools.combinations(others, 3)
            )
            if not covered:
                found.add(i)
        return found

    # Random points, and integer points on a small grid (exact arithmetic,
    # with many collinear triples and points on the hull's edges).
    cases = [rng.normal(size=(25, 2)) for _ in range(3)]
    cases.append(rng.choice(np.arange(-3, 4), size=(30, 2)).astype(float))
    cases[-1] = np.unique(cases[-1], axis=0)
    for points in cases:
        indices = dut.convex_hull(points)
        assert set(indices.tolist()) == extreme(points.tolist())
        # Counterclockwise, every point on the left of (or on) every edge.
        hull = points[indices]
        edges = np.roll(hull, -1, axis=0) - hull
        turns = (
            edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
            - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
        )
        assert np.all(turns > 0.0)
        for start, edge in zip(hull, edges, strict=True):
            offsets = points - start
            assert np.all(edge[0] * offsets[:, 1] - edge[1] * offsets[:, 0] >= -1e-12)
    # Repeated and collinear points: the two ends only.
    line = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [1.0, 1.0], [0.0, 0.0]])
    assert sorted(dut.convex_hull(line).tolist()) == [0, 2]


def test_a_2d_shape_world_figure_draws_outlines_on_the_surfaces():
    trajectory, summary = made_up_run(2, 2, collided=False)
    figures = dut.standard_figures(
        world=SHAPES_2D,
        trajectory=trajectory,
        summary=summary,
        reference_points=reference_points(2),
        v_d=0.5,
        speed_law="task",
        k=K,
        gamma4=GAMMA4,
    )
    # 10 kB as in test_write_standard_figures_writes_five_pngs.
    assert len(dut.figure_png(figures["workspace"])) > 10_000
    (ax,) = figures["workspace"].axes
    wall, circle, ellipse, box = ax.patches
    assert isinstance(circle, CirclePatch)
    np.testing.assert_array_equal(circle.center, SHAPES_2D.obstacles[0].center)
    assert circle.radius == SHAPES_2D.obstacles[0].radius
    for patch, shape in zip(
        (wall, ellipse, box),
        (SHAPES_2D.boundary, *SHAPES_2D.obstacles[1:]),
        strict=True,
    ):
        assert isinstance(patch, PolygonPatch)
        xy = patch.get_xy()
        assert len(xy) > 100  # a smooth outline, closed
        np.testing.assert_array_equal(xy[0], xy[-1])
        assert_on_surface(shape, xy)
        # It goes once around the shape: its angles about the centre cover
        # the whole turn, and it is convex.
        angles = np.unwrap(np.arctan2(*(xy - shape.center).T[::-1]))
        assert abs(angles[-1] - angles[0]) == pytest.approx(2 * np.pi, rel=1e-12)
        assert len(dut.convex_hull(xy[:-1])) > 0.9 * (len(xy) - 1)
    # The obstacles are named up and right of their outlines.
    names = [text.get_text() for text in ax.texts]
    assert names == ["$O_2$", "$O_3$", "$O_4$"]
    # The limits: the wall's extent along X (0.55 m, the larger) and 10 %.
    np.testing.assert_allclose(ax.get_xlim(), [0.5 - 0.605, 0.5 + 0.605], atol=1e-12)
    np.testing.assert_allclose(ax.get_ylim(), [-0.605, 0.605], atol=1e-12)
    # The same drawing from a Scenario with these shapes.
    scenario = Scenario()
    scenario.workspace = Workspace(
        boundary=Circle([0.5, 0.0], semi_axes=[0.55, 0.45], exponent=8),
        obstacles=[
            Circle([0.5, 0.0], 0.08),
            Circle([0.85, -0.2], semi_axes=[0.08, 0.04], rotation=[0.6]),
            Circle([0.2, 0.25], semi_axes=[0.06, 0.05], exponent=4, rotation=[0.3]),
        ],
    )
    scenario.path.circle = None
    from_scenario = Figure().add_subplot()
    dut.draw_workspace(from_scenario, scenario)
    for mine, theirs in zip(from_scenario.patches, ax.patches, strict=True):
        assert type(mine) is type(theirs)
        if isinstance(mine, CirclePatch):
            np.testing.assert_array_equal(mine.center, theirs.center)
            assert mine.radius == theirs.radius
        else:
            np.testing.assert_array_equal(mine.get_xy(), theirs.get_xy())


def test_a_3d_shape_world_figure_outlines_the_projections():
    trajectory, summary = made_up_run(3, 3, collided=False)
    fig = dut.standard_figures(
        world=SHAPES_3D,
        trajectory=trajectory,
        summary=summary,
        reference_points=reference_points(3),
        v_d=0.5,
        speed_law="task",
        k=K,
        gamma4=GAMMA4,
    )["workspace"]
    assert len(dut.figure_png(fig)) > 10_000
    rng = np.random.default_rng(11)
    # Independent surface samples: random points of the unit sphere mapped
    # onto each ellipsoid (p = 2: x = c + R (a * s)).
    unit = rng.normal(size=(4000, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    # The drawn outline is the hull of surface samples 2 degrees apart in
    # latitude and longitude, so it lies inside the true projection, by at
    # most the gap of the hull of unit-sphere samples no more than a cell's
    # diagonal (2 sqrt(2) degrees) apart, 1 - cos(sqrt(2) degrees), scaled by
    # the largest semi-axis (the ellipsoid is a linear image of the sphere).
    gap_bound = 1.0 - np.cos(np.radians(np.sqrt(2.0)))
    for ax, plane in zip(fig.axes, dut.projection_planes(3), strict=True):
        wall, obstacle, sphere = ax.patches
        assert isinstance(sphere, CirclePatch)
        for patch, shape in (
            (wall, SHAPES_3D.boundary),
            (obstacle, SHAPES_3D.obstacles[0]),
        ):
            outline = dut.shape_outline(shape, plane)
            assert_on_surface(shape, outline)
            xy = patch.get_xy()[:-1]
            np.testing.assert_array_equal(xy, outline[:, list(plane)])
            samples = (shape.center + (unit * shape.semi_axes) @ shape.rotation.T)[
                :, list(plane)
            ]
            edges = np.roll(xy, -1, axis=0) - xy
            normals = np.column_stack([edges[:, 1], -edges[:, 0]])  # outward
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            # How far each sample lies beyond each edge's line, and the gap
            # between each edge and the true projection (the ellipsoid's
            # support function in the edge's outward normal).
            beyond = samples @ normals.T - np.sum(xy * normals, axis=1)
            directions = np.zeros((len(normals), 3))
            directions[:, list(plane)] = normals
            gap = support(shape, directions) - np.sum(xy * normals, axis=1)
            assert gap.min() >= -1e-12  # the hull is inside the projection
            assert gap.max() <= gap_bound * shape.semi_axes.max()
            assert beyond.max() <= gap.max() + 1e-12


def _todays_workspace_axes(world: SphereWorld, plane) -> Figure:
    """The axes draw_workspace and set_workspace_limits drew for a
    SphereWorld before shapes (a copy of that code), with reference points."""
    fig = Figure()
    ax = fig.add_subplot()
    ax.set_facecolor("0.85")
    ax.add_patch(
        CirclePatch(
            world.boundary_center[list(plane)],
            world.boundary_radius,
            facecolor="white",
            edgecolor="0.2",
            linewidth=1.5,
            zorder=0,
        )
    )
    for i, (center, radius) in enumerate(
        zip(world.obstacle_centers, world.obstacle_radii, strict=True)
    ):
        center = center[list(plane)]
        ax.add_patch(
            CirclePatch(
                center,
                radius,
                facecolor="0.6",
                edgecolor="0.2",
                linewidth=1.0,
                zorder=1,
            )
        )
        ax.annotate(
            f"$O_{i + 2}$",
            center + radius * np.sqrt(0.5),
            xytext=(2, 2),
            textcoords="offset points",
            fontsize=9,
            zorder=5,
        )
    points = reference_points(world.boundary_center.size)
    closed = np.vstack([points, points[:1]])
    ax.plot(
        closed[:, plane[0]],
        closed[:, plane[1]],
        color="0.4",
        linestyle=":",
        linewidth=1.2,
        label="reference path",
        zorder=2,
    )
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'XYZ'[plane[0]]} [m]")
    ax.set_ylabel(f"{'XYZ'[plane[1]]} [m]")
    c = np.asarray(world.boundary_center)[list(plane)]
    half = world.boundary_radius * 1.1
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    return fig


@pytest.mark.parametrize(
    "world, plane", [(WORLD_2D, (0, 1)), (WORLD_3D, (0, 1)), (WORLD_3D, (2, 0))]
)
def test_a_sphere_world_is_drawn_pixel_for_pixel_as_before(world, plane):
    fig = Figure()
    ax = fig.add_subplot()
    dut.draw_workspace(
        ax, world, reference_points(world.boundary_center.size), plane=plane
    )
    dut.set_workspace_limits(ax, world, plane)
    assert dut.figure_png(fig) == dut.figure_png(_todays_workspace_axes(world, plane))
    # The same world as a ShapeWorld of spheres is the same figure.
    shapes = ShapeWorld(
        boundary=Sphere.make(world.boundary_center, world.boundary_radius),
        obstacles=tuple(
            Sphere.make(c, r)
            for c, r in zip(world.obstacle_centers, world.obstacle_radii, strict=True)
        ),
    )
    trajectory, summary = made_up_run(world.boundary_center.size, 2, collided=True)
    arguments = dict(
        trajectory=trajectory,
        summary=summary,
        reference_points=reference_points(world.boundary_center.size),
        v_d=0.5,
        speed_law="task",
        k=K,
        gamma4=GAMMA4,
    )
    assert dut.figure_png(
        dut.standard_figures(world=world, **arguments)["workspace"]
    ) == dut.figure_png(dut.standard_figures(world=shapes, **arguments)["workspace"])


# --- collision spheres ---------------------------------------------------------

SPHERES = (
    CollisionSphere("a", np.zeros(3), 0.03, inside_boundary=True),
    CollisionSphere("b", np.zeros(3), 0.02),
)


def sphere_run(dimension: int):
    """A made-up run and its two collision spheres' centres: one trailing the
    end effector (shrunk towards the centre), one ahead of it."""
    trajectory, summary = made_up_run(dimension, dimension, collided=False)
    center = trajectory.p_WE.mean(axis=0)
    first = center + 0.85 * (trajectory.p_WE - center)
    second = np.roll(trajectory.p_WE, -15, axis=0) + 0.02
    return trajectory, summary, np.stack([first, second], axis=1)


def brute_force_least(points, world: ShapeWorld) -> tuple[int, float]:
    """(sample, clearance) of the least collision-sphere clearance, from
    navigation_function.sphere_clearances over every sample."""
    with_end_effector = np.concatenate([points[:, :1] * 0.0, points], axis=1)
    least = []
    for entry in sphere_clearances(with_end_effector, world):
        if entry["boundary"] is not None:
            least.append((entry["boundary"], entry["boundary_index"]))
        least += list(zip(entry["obstacles"], entry["obstacle_indices"], strict=True))
    value, index = min(least)
    return index, value


@pytest.mark.parametrize("world", [SHAPES_2D, SHAPES_3D])
def test_least_sphere_clearance_is_the_brute_force_least(world):
    world = ShapeWorld(world.boundary, world.obstacles, SPHERES)
    _, _, points = sphere_run(world.dimension)
    index, value = dut.least_sphere_clearance(points, SPHERES, world)
    expected_index, expected = brute_force_least(points, world)
    assert index == expected_index
    # signed_distance is accurate to about 1e-12 times the shapes' size, and
    # a point's result may differ by that much with the batch it comes in.
    assert value == pytest.approx(expected, abs=1e-11)
    # Deep inside an obstacle and near the wall too (negative clearances).
    shifted = points.copy()
    shifted[200, 1] = world.obstacles[1].center
    index, value = dut.least_sphere_clearance(shifted, SPHERES, world)
    assert (index, value) == pytest.approx(brute_force_least(shifted, world), abs=1e-11)
    assert value < 0.0 and index == 200


@pytest.mark.parametrize("dimension", [2, 3])
def test_workspace_figure_draws_the_collision_spheres_at_three_instants(dimension):
    world = SHAPES_2D if dimension == 2 else SHAPES_3D
    world = ShapeWorld(world.boundary, world.obstacles, SPHERES)
    trajectory, summary, points = sphere_run(dimension)
    least, clearance = brute_force_least(points, world)
    assert 0 < least < len(trajectory.t) - 1  # three distinct instants
    fig = dut.standard_figures(
        world=world,
        trajectory=trajectory,
        summary=summary,
        reference_points=None,
        v_d=0.5,
        speed_law="task",
        k=K,
        gamma4=GAMMA4,
        sphere_points=points,
    )["workspace"]
    instants = [0, least, len(trajectory.t) - 1]
    labels = [
        "collision spheres at t = 0 s",
        f"collision spheres at t = {trajectory.t[least]:.3g} s (least clearance "
        f"{1e3 * clearance:.1f} mm)",
        "collision spheres at t = 4 s (end)",
    ]
    for ax, plane in zip(fig.axes, dut.projection_planes(dimension), strict=True):
        drawn = [p for p in ax.patches if isinstance(p, CirclePatch) and not p.fill]
        assert len(drawn) == 3 * len(SPHERES)
        for k, (index, label) in enumerate(zip(instants, labels, strict=True)):
            circles = drawn[k * len(SPHERES) : (k + 1) * len(SPHERES)]
            assert circles[0].get_label() == label
            np.testing.assert_array_equal(
                [c.center for c in circles], points[index][:, list(plane)]
            )
            assert [c.radius for c in circles] == [s.radius for s in SPHERES]
    handles, texts = (
        fig.legends[0].legend_handles,
        [t.get_text() for t in fig.legends[0].get_texts()],
    )
    assert all(label in texts for label in labels), texts
    assert len(handles) == len(texts)


def test_collision_spheres_with_a_sphere_world_take_their_radii_from_spheres():
    trajectory, summary, points = sphere_run(2)
    run = dut.PlottedRun(trajectory, summary, label="a", name="a")
    fig = dut.figure_workspace(WORLD_2D, [run], sphere_points=points, spheres=SPHERES)
    drawn = [
        p for p in fig.axes[0].patches if isinstance(p, CirclePatch) and not p.fill
    ]
    # Two or three instants (the least clearance may be at either end).
    assert len(drawn) in (4, 6)
    assert [c.radius for c in drawn] == [0.03, 0.02] * (len(drawn) // 2)
    assert drawn[0].get_label().startswith("collision spheres at t = 0 s")
    with pytest.raises(ValueError, match="pass spheres"):
        dut.figure_workspace(WORLD_2D, [run], sphere_points=points)
    with pytest.raises(
        ValueError, match=r"sphere_points must have shape .* = \(400, 2, 2\)"
    ):
        dut.figure_workspace(WORLD_2D, [run], sphere_points=points[1:], spheres=SPHERES)


@pytest.mark.parametrize("name", ["mobile_base_room", "paper_arm_shapes"])
def test_shipped_shape_scenarios_draw_their_shapes(name):
    from diagrams.scenario import load_scenario
    from models import MODELS_DIR

    path = MODELS_DIR / f"{name}.yaml"
    if not path.is_file():
        pytest.skip(f"no models/{name}.yaml")
    scenario = load_scenario(path, check_navigation_function=False)
    ax = Figure().add_subplot()
    dut.draw_workspace(ax, scenario)
    world = scenario.world()
    dut.set_workspace_limits(ax, world)
    shapes = [scenario.workspace.boundary, *scenario.workspace.obstacles]
    assert len(ax.patches) == len(shapes)
    for patch, config in zip(ax.patches, shapes, strict=True):
        if config.is_sphere:
            assert isinstance(patch, CirclePatch) and patch.radius == config.radius
        else:
            assert isinstance(patch, PolygonPatch)
            assert_on_surface(config.shape(), patch.get_xy())
