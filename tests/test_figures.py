"""Tests of diagrams/figures.py on made-up runs (no simulation).

The runs are closed-form curves in 2-D and 3-D sphere worlds; the tests read
back what the figures drew (line data, labels, axes) and compare it with the
arrays they were given.
"""

import matplotlib.image
import numpy as np
import pytest
from matplotlib.figure import Figure

from diagrams import figures as dut
from diagrams.trajectory import Trajectory
from systems.navigation_function import SphereWorld, clearances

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
