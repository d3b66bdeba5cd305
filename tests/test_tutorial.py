"""The tutorial "Your own robot" (docs/tutorial/own_robot.md), followed as a
new user would: its shell and Python blocks run in order, from the
repository's root, with a home folder of their own, so that the model and
the scenario live outside the repository. The one change: ``--duration 2``
is added to the run (the page's 10 s would make the test slow; the arm
reaches its path within the first second).
"""

import json
import os
import re
import shlex
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import REPO, SUMMARY_KEYS

PAGE = REPO / "docs" / "tutorial" / "own_robot.md"
FENCE = re.compile(r"^```(sh|python)\n(.*?)^```", re.M | re.S)
DURATION = 2.0  # [s], replaces the scenario's 10 s


def steps() -> list[tuple[str, str]]:
    """The page's shell and Python blocks, in order."""
    return FENCE.findall(PAGE.read_text())


@pytest.fixture(scope="module")
def followed(tmp_path_factory) -> dict:
    """The tutorial, run: its home folder and each block's output."""
    home = tmp_path_factory.mktemp("home")
    environment = {"HOME": str(home), "PATH": os.environ["PATH"], "MPLBACKEND": "Agg"}
    outputs = []
    for language, block in steps():
        if language == "sh":
            command = block.replace(".venv/bin/python", shlex.quote(sys.executable))
            command = re.sub(
                r"(-m diagrams\.run_scenario [^\n]*)",
                rf"\1 --duration {DURATION}",
                command,
            )
            arguments = ["bash", "-c", command]
        else:
            arguments = [sys.executable, "-c", block]
        run = subprocess.run(
            arguments,
            cwd=REPO,
            env=environment,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert run.returncode == 0, f"{language} block failed:\n{block}\n{run.stderr}"
        outputs.append(run.stdout)
    return {"home": home, "outputs": outputs}


def test_the_page_has_every_step():
    languages = [language for language, _ in steps()]
    assert languages.count("sh") >= 3  # copy, check, run
    assert languages.count("python") >= 2  # load, read the summary
    text = PAGE.read_text()
    assert "--figures --playback" in text


def test_the_model_is_the_users_own(followed):
    home = followed["home"]
    urdf = home / "my_robot" / "long_arm.urdf"
    assert urdf.is_file()
    # no shipped scenario uses the tutorial's model
    for scenario in (REPO / "models").glob("*.yaml"):
        assert "long_arm" not in scenario.read_text()
    # the loaded scenario points to the copy in the home folder
    printed = "\n".join(followed["outputs"]).splitlines()
    assert str(urdf.resolve()) in printed


def test_the_run_stays_in_free_space_and_reaches_its_path(followed):
    out = followed["home"] / "my_robot" / "out"
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS
    assert summary["collided"] is False
    assert summary["duration"] == pytest.approx(DURATION)
    # the clearance to the wall at the start, computed from the scenario's
    # numbers: radius 0.3 less the start's distance from the wall's centre
    start_clearance = 0.3 - np.hypot(0.45 - 0.3, -0.2 - 0.0)
    clearance = summary["min_clearance"]
    assert 0.0 < clearance["boundary"] <= start_clearance + 1e-12
    assert min(clearance["obstacles"]) > 0.0
    assert summary["max_g"] < 10.0  # g < k, controller.k of the scenario
    # kU(0) = 3 by controller.start_potential, and g(0) = kU(0)
    assert summary["max_navigation_value"] == pytest.approx(3.0, rel=1e-6)
    assert summary["reached_path_after"] is not None
    assert summary["final_tracking_error"] < 1e-3


def test_the_figures_and_the_playback_are_written(followed):
    out = followed["home"] / "my_robot" / "out"
    for name in ("workspace", "tracking_error", "speed", "internals", "torques"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "meshcat" in (out / "playback.html").read_text().lower()
    # the Python step printed the summary it read
    assert "False" in followed["outputs"][-1]


def test_the_readme_steps_are_the_tutorials():
    readme = (REPO / "README.md").read_text()
    section = readme.split("## Your own robot in five steps")[1].split("\n## ")[0]
    commands = re.findall(
        r"^\s*(\.venv/bin/python [^\n]+|mkdir [^\n]+)$", section, re.M
    )
    assert len(commands) == 3
    page = PAGE.read_text()
    assert all(command.strip() in page for command in commands)
