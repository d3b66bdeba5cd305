"""What the scripts' figures share: the workspace drawing and atomic PNG files.

Figures are built on matplotlib ``Figure`` objects (no pyplot, so no global
state and no backend to choose).
"""

import io
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch

from diagrams.atomic_files import write_bytes_atomically
from diagrams.scenario import Scenario

FIGURE_DPI = 100


def draw_workspace(ax, scenario: Scenario) -> None:
    """F white on grey: the wall's outside and the obstacles are shaded."""
    world = scenario.workspace.sphere_world()
    ax.set_facecolor("0.85")
    ax.add_patch(
        CirclePatch(
            world.boundary_center,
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
        # The label just outside the circle's upper right, clear of a small one.
        ax.annotate(
            f"$O_{i + 2}$",
            center + radius * np.sqrt(0.5),
            xytext=(2, 2),
            textcoords="offset points",
            fontsize=9,
            zorder=5,
        )
    circle = scenario.path.circle
    angles = np.linspace(0.0, 2.0 * np.pi, 361)
    ax.plot(
        circle.center[0] + circle.radius * np.cos(angles),
        circle.center[1] + circle.radius * np.sin(angles),
        color="0.4",
        linestyle=":",
        linewidth=1.2,
        label="reference circle",
        zorder=2,
    )
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")


def save_figure(fig: Figure, filename: Path) -> None:
    """Saves `fig` as a PNG at FIGURE_DPI, atomically."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=FIGURE_DPI)
    write_bytes_atomically(buffer.getvalue(), filename)
