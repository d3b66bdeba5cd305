"""Shared test setup: a headless matplotlib and the paper scenario."""

import os

# The suite sets what it depends on rather than inheriting it: a headless
# matplotlib whatever backend the caller's environment names, and no
# NAVTRACK_STALL (the stall of tests/stalled_*.py, set by the tests that want
# one). SIGINT is given to the children that need it (default_sigint).
os.environ["MPLBACKEND"] = "Agg"
os.environ.pop("NAVTRACK_STALL", None)

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PAPER_SCENARIO = REPO / "models" / "paper_experiment.yaml"

# The summary.json contract of diagrams.run_scenario (docs/reference/outputs.md,
# generated from diagrams/output_keys.py).
SUMMARY_KEYS = {
    "controller",
    "duration",
    "collided",
    "collision",
    "min_clearance",
    "max_navigation_value",
    "max_g",
    "final_tracking_error",
    "speed_last_5s",
    "max_abs_torque",
    "path_rate_ratio_final",
    "wall_time_s",
    "actuator_saturated",
    "qp",
    "min_clearance_spheres",
    "min_signed_distance_links",
    "lambda",
    "min_joint_limit_margin",
    "lead_in",
    "reached_path_after",
    "min_self_distance_links",
    "stall",
    "chain_model",
}


# The summary.json of diagrams.lcm_controller (README, "On a real robot"):
# run_scenario's keys and the client's own.
LCM_SUMMARY_KEYS = SUMMARY_KEYS | {
    "cycles",
    "compute_us",
    "late_cycles",
    "unanswered_statuses",
    "status_latency_us",
    "stopped",
    "q0",
    "r0",
}


def default_sigint() -> None:
    """A subprocess preexec_fn: SIGINT at its default disposition in the child.

    A POSIX shell starts a background job (``cmd &``), and many job runners
    start their jobs, with SIGINT ignored, and an ignored disposition is
    inherited across fork and exec: Python then installs no KeyboardInterrupt
    handler in the child, and a test's Ctrl-C would never arrive. A test that
    sends SIGINT to a child gives it a default SIGINT, whatever this process
    inherited.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def lcm_namespace():
    """A private network namespace for the test's LCM processes
    (tests/lcm_namespace.py), closed after it."""
    from tests.lcm_namespace import Namespace, unavailable

    reason = unavailable()
    if reason is not None:
        pytest.skip(f"no private network namespace for LCM: {reason}")
    space = Namespace()
    try:
        yield space
    finally:
        space.close()


def run_module(module: str, *arguments, timeout: float = 300):
    """``python -m module arguments`` in the repository, its output captured."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", module, *arguments],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def make_arm_plant():
    """The paper's arm from models/two_link_arm.urdf, finalized, continuous."""
    from pydrake.multibody.plant import MultibodyPlant

    from models import load_arm

    plant = MultibodyPlant(0.0)
    load_arm(plant, "package://navtrack/two_link_arm.urdf")
    plant.Finalize()
    return plant


@pytest.fixture
def paper_scenario():
    """The paper's Section 5 scenario as shipped (filter and 1 ms hold on)."""
    from diagrams.scenario import load_scenario

    return load_scenario(PAPER_SCENARIO)


def load_continuous_paper_scenario():
    """The paper scenario without filter and hold (PAPER_NOTES' reference case)."""
    from diagrams.scenario import load_scenario

    scenario = load_scenario(PAPER_SCENARIO)
    scenario.implementation.filter_time_constant = 0.0
    scenario.implementation.sample_period = 0.0
    return scenario


@pytest.fixture
def continuous_scenario():
    """load_continuous_paper_scenario(), fresh for each test."""
    return load_continuous_paper_scenario()


def assert_self_contained_html(html: str) -> None:
    """Nothing to fetch: no external scripts, styles, images or frames."""
    import re

    assert not re.search(r"<script[^>]*\bsrc\s*=", html, re.I)
    assert not re.search(
        r"<(link|img|iframe|embed|object|source|audio|video)\b[^>]*"
        r"\b(src|href|data)\s*=\s*[\"']?(https?:)?//",
        html,
        re.I,
    )
    assert not re.search(r"@import|url\(\s*[\"']?(https?:)?//", html, re.I)
    assert "meshcat" in html.lower()  # meshcat.js is inlined
