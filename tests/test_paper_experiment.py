"""Tests of diagrams/paper_experiment.py and its playback (diagrams/playback.py).

One --quick run in a subprocess (module fixture, about 25 s on two cores)
feeds most tests: they check the files it writes and the data behind the
figures against PAPER_NOTES.md's reference numbers, and open playback.html
in a headless chromium.
"""

import base64
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from diagrams import paper_experiment as dut
from diagrams.figures import FIGURE_DPI
from diagrams.playback import BACKGROUND_RGB, CAMERA_POSITION, CAMERA_TARGET
from diagrams.trajectory import Trajectory
from tests.conftest import REPO, SUMMARY_KEYS, assert_self_contained_html

OUTPUT_FILES = [f"{name}.png" for name in dut.FIGURE_SIZES] + [
    "r0_study.json",
    "playback.html",
    "summary.json",
]


def _run_module(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "diagrams.paper_experiment", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The --quick smoke run: (completed process, output folder)."""
    output = tmp_path_factory.mktemp("paper_experiment")
    completed = _run_module("--quick", "--output", str(output))
    return completed, output


def _output(quick) -> Path:
    """The quick run's folder, once it is known to have succeeded."""
    completed, output = quick
    assert completed.returncode == 0, completed.stderr[-3000:]
    return output


@pytest.fixture(scope="module")
def summary(quick):
    return json.loads((_output(quick) / "summary.json").read_text())


@pytest.fixture(scope="module")
def study(quick):
    return json.loads((_output(quick) / "r0_study.json").read_text())


def test_quick_run_exits_cleanly_and_reports(quick):
    completed, output = quick
    assert completed.returncode == 0, completed.stderr[-3000:]
    # Progress: the live URL, bound to localhost, and a line per finished run
    # (2 main runs + 2 laws x QUICK_STUDY_POINTS).
    runs = 2 + 2 * dut.QUICK_STUDY_POINTS
    assert re.search(
        r"live Meshcat \(localhost only\): http://localhost:\d+", completed.stderr
    )
    assert len(re.findall(rf"^\[\s*\d+/{runs}\] ", completed.stderr, re.M)) == runs
    # The report: the table's rows and every file written.
    for row in (
        "min clearance to wall O_1",
        "min clearance to O_2",
        "min clearance to O_3",
        "max kU (k = 10)",
        "max g (k = 10)",
        "final tracking error",
        "speed over the last 5 s",
        "max |tau_1|, |tau_2|",
        "leaves F (collision)",
        "r(0) study",
    ):
        assert row in completed.stdout
    for name in OUTPUT_FILES:
        assert str(output / name) in completed.stdout


def test_every_file_exists_and_is_not_trivial(quick):
    output = _output(quick)
    for name in OUTPUT_FILES:
        assert (output / name).stat().st_size > 1000, name
    for name, (width, height) in dut.FIGURE_SIZES.items():
        image = matplotlib.image.imread(output / f"{name}.png")
        assert image.shape[:2] == (
            round(height * FIGURE_DPI),
            round(width * FIGURE_DPI),
        ), name
        # Not a blank canvas: many distinct colours (RGB packed in one int).
        rgb = np.round(image[..., :3] * 255).astype(np.uint32)
        packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
        assert np.unique(packed).size > 50, name
    # No temporary files of the atomic writes are left behind.
    assert not [p.name for p in output.iterdir() if p.name.startswith(".")]


def test_summary_has_both_runs_and_the_paths(quick, summary):
    output = _output(quick)
    for law in ("proposed", "naive"):
        assert SUMMARY_KEYS <= summary[law].keys()
        assert summary[law]["controller"] == law
    assert summary["duration"] == dut.QUICK_DURATION
    for name, filename in summary["figures"].items():
        assert (output / filename).is_file(), name
    assert (output / summary["playback"]).is_file()
    assert (output / summary["r0_study"]["data"]).is_file()
    assert (output / summary["r0_study"]["figure"]).is_file()


def test_figure_data_match_the_paper_notes(summary):
    """The data behind Figs. 3-7, against PAPER_NOTES' filter-and-hold numbers."""
    proposed, naive = summary["proposed"], summary["naive"]
    # Fig. 3: the proposed law never leaves F ...
    assert not proposed["collided"]
    assert proposed["min_clearance"]["boundary"] > 0
    assert min(proposed["min_clearance"]["obstacles"]) > 0
    # ... at 0.0304 m from the wall at t = 0 (x(0) alone fixes it) and 0.0380 m
    # from O_3 at t = 1.0 s, inside the 1.5 s quick run. 0.5 mm: the notes
    # give 4 digits, and the filter and hold move safety figures < 1 mm.
    assert proposed["min_clearance"]["boundary"] == pytest.approx(0.0304, abs=1e-4)
    assert proposed["min_clearance"]["obstacles"][1] == pytest.approx(0.0380, abs=5e-4)
    # The naive law leaves F into O_3 (obstacles[1]) at 0.228 s. 2 ms: two
    # sample periods of the hold, whose phase the reference's RK4 at 0.1 ms
    # and our error-controlled RK3 resolve differently.
    assert naive["collided"]
    assert naive["collision"]["obstacle"] == 1
    assert naive["collision"]["time"] == pytest.approx(0.228, abs=2e-3)
    # Continuous reference x = (0.8964, -0.1047); 1 mm as above.
    np.testing.assert_allclose(
        naive["collision"]["position"], [0.8964, -0.1047], atol=1e-3
    )
    # Fig. 7: max kU = g(0) = kU(0) = 9.8945, fixed by q(0) and r(0) (4 digits).
    assert proposed["max_navigation_value"] == pytest.approx(9.8945, abs=1e-4)
    assert proposed["max_g"] == pytest.approx(9.8945, abs=1e-4)
    checks = summary["checks"]["proposed"]
    assert checks["max_g_minus_k"] < 0  # g <= k, Corollary 1
    assert checks["max_W_minus_g"] <= 1e-9  # kU <= g; 1e-9: round-off only
    # beta(kU) = 0 exactly while kU >= gamma_4, so rdot is exactly 0.
    assert checks["max_abs_rdot_while_frozen"] == 0.0
    assert checks["frozen_time_s"] > 0.5  # kU(0) = 9.89 >= gamma_4 = 5


def test_r0_study_covers_a_turn_and_the_proposed_law_stays_in_F(summary, study):
    config = study["configuration"]
    assert config["points"] == dut.QUICK_STUDY_POINTS
    assert config["duration_s"] == dut.QUICK_STUDY_DURATION
    # The study keeps the 5 ms filter and drops the 1 ms hold (by default).
    assert config["filter_time_constant_s"] == 0.005
    assert config["sample_period_s"] == 0.0
    r0 = np.array([entry["r0"] for entry in study["runs"]])
    np.testing.assert_allclose(np.diff(np.sort(r0)), 2 * np.pi / r0.size, atol=1e-12)
    for entry in study["runs"]:
        assert not entry["proposed"]["left_F"], entry["r0_deg"]
        if entry["naive"]["left_F"]:
            assert entry["naive"]["into"] in ("wall O_1", "O_2", "O_3")
            assert 0 < entry["naive"]["time"] <= config["duration_s"]
    assert study["findings"]["naive_left_F"] >= 1
    assert study["findings"]["proposed_left_F"] == 0
    # The grid contains the main runs' r(0) = pi/3. Without the hold its naive
    # run leaves F at the same place within 1 ms (one sample period), and the
    # proposed law's closest approach to O_3 moves by under 0.5 mm
    # (PAPER_NOTES: the filter and hold move the safety figures by < 1 mm).
    (same,) = [e for e in study["runs"] if np.isclose(e["r0"], np.pi / 3)]
    main = summary["naive"]["collision"]
    assert same["naive"]["time"] == pytest.approx(main["time"], abs=1e-3)
    np.testing.assert_allclose(same["naive"]["position"], main["position"], atol=5e-4)
    assert same["proposed"]["min_clearance"]["obstacles"][1] == pytest.approx(
        summary["proposed"]["min_clearance"]["obstacles"][1], abs=5e-4
    )
    assert same["naive"]["into"] == "O_3"


def _messages(html: str) -> list[bytes]:
    """The msgpack commands StaticHtml embeds as base64 data URLs."""
    return [
        base64.b64decode(data)
        for data in re.findall(
            r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html
        )
    ]


def test_playback_is_self_contained_and_holds_the_recording(quick):
    html = (_output(quick) / "playback.html").read_text()
    assert_self_contained_html(html)
    messages = _messages(html)
    (animation,) = [m for m in messages if b"set_animation" in m]
    # Both arms are animated; the trace segments appear over time.
    for path in (
        b"/drake/visualizer/proposed/link2",
        b"/drake/visualizer/naive/link2",
        b"/overlays/proposed/trace/",
        b"/overlays/naive/reference",
    ):
        assert path in animation
    # The obstacles and the wall are static: no track could hide them.
    assert b"obstacle_" not in animation and b"wall_" not in animation
    scene = b"".join(m for m in messages if b"set_animation" not in m)
    for path in (
        b"/drake/visualizer/obstacle_0",
        b"/drake/visualizer/obstacle_1",
        b"/drake/visualizer/wall_0",
        b"/overlays/reference_circle",
        b"/overlays/naive/exit",
        b"/Cameras/default",
    ):
        assert path in scene


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


HEADLESS_ATTEMPTS, HEADLESS_TIMEOUT = 3, 90  # [s] per attempt


def _headless(html: Path, workdir: Path, virtual_time_ms: int, *extra: str):
    """Runs chromium headless and offline on `html` for `virtual_time_ms`.

    Headless chromium now and then never ends a --virtual-time-budget run of
    this WebGL page (seen once in eight suite runs: the process sat until
    the timeout, its renderer idle); such a hung browser says nothing about
    the page, so it is killed and started again with a fresh profile. A
    normal run takes 2 to 10 s.
    """
    for attempt in range(HEADLESS_ATTEMPTS):
        try:
            return _headless_once(
                html, workdir / f"attempt_{attempt}", virtual_time_ms, *extra
            )
        except subprocess.TimeoutExpired:
            if attempt == HEADLESS_ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")


def _headless_once(html: Path, workdir: Path, virtual_time_ms: int, *extra: str):
    """One chromium run; on timeout its whole process group is killed."""
    command = [
        _chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--no-first-run",
        "--disable-quic",
        "--disable-sync",
        f"--user-data-dir={workdir / 'profile'}",
        "--window-size=1024,768",
        f"--virtual-time-budget={virtual_time_ms}",
        *extra,
        html.as_uri(),
    ]
    process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        stdout, stderr = process.communicate(timeout=HEADLESS_TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        raise
    return subprocess.CompletedProcess(command, process.returncode, stdout, stderr)


def _pixel(p_W, width=1024, height=768, fov_deg=75.0):
    """Where meshcat's default perspective camera (75 deg vertical field of
    view), posed by playback's CAMERA_POSITION / CAMERA_TARGET with +z up,
    draws the world point p_W: (column, row)."""
    camera, target = np.array(CAMERA_POSITION), np.array(CAMERA_TARGET)
    forward = (target - camera) / np.linalg.norm(target - camera)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = np.asarray(p_W) - camera
    scale = np.tan(np.radians(fov_deg) / 2) * (d @ forward)
    x, y = (d @ right) / (scale * width / height), (d @ up) / scale
    return int((x + 1) / 2 * width), int((1 - y) / 2 * height)


# CI installs chromium and sets NAVTRACK_REQUIRE_CHROMIUM=1, so there the
# browser test fails instead of skipping when chromium is missing.
@pytest.mark.skipif(
    _chromium() is None and not os.environ.get("NAVTRACK_REQUIRE_CHROMIUM"),
    reason="no chromium installed to open the "
    "playback (Debian: apt-get install chromium)",
)
def test_playback_renders_offline_in_headless_chromium(quick, tmp_path):
    assert _chromium() is not None, "NAVTRACK_REQUIRE_CHROMIUM is set: install chromium"
    html = _output(quick) / "playback.html"
    shots = {}
    for ms in (300, 1400):  # the quick recording lasts 1.5 s
        shot = tmp_path / f"shot_{ms}.png"
        completed = _headless(html, tmp_path / str(ms), ms, f"--screenshot={shot}")
        assert shot.is_file(), completed.stderr[-2000:]
        shots[ms] = (matplotlib.image.imread(shot)[..., :3] * 255).round()
    background = np.array(BACKGROUND_RGB) * 255
    for ms, image in shots.items():
        assert image.shape == (768, 1024, 3)
        # WebGL drew the page's background (a failed canvas leaves white) ...
        is_background = np.all(np.abs(image - background) <= 3, axis=-1)
        assert is_background.mean() > 0.3, ms
        # ... and the scene over it: left of the control panel (top right),
        # the workspace and arm cover well over 3 % of the window.
        assert (~is_background[:, :700]).mean() > 0.03, ms
        # The obstacles' tops (z = 0.04 m) are dark at every time shown.
        for center in ((0.5, 0.0), (0.9, -0.08)):
            column, row = _pixel([*center, 0.04])
            assert image[row - 1 : row + 2, column - 1 : column + 2].max() < 80, (
                ms,
                center,
            )
    # The recording plays: the arm has moved between the two screenshots.
    changed = np.any(np.abs(shots[300] - shots[1400]) > 30, axis=-1)
    assert changed.sum() > 500
    # The playback controls exist in the page.
    dom = _headless(html, tmp_path / "dom", 500, "--dump-dom").stdout
    for control in ("Animations", "play", "pause", "reset", "time", "timeScale"):
        assert f">{control}<" in dom, control


def test_no_meshcat_writes_no_playback(tmp_path):
    completed = _run_module(
        "--quick",
        "--no-meshcat",
        "--duration",
        "0.3",
        "--study-points",
        "1",
        "--study-duration",
        "0.3",
        "--output",
        str(tmp_path),
        timeout=300,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "Meshcat" not in completed.stderr
    assert not (tmp_path / "playback.html").exists()
    assert json.loads((tmp_path / "summary.json").read_text())["playback"] is None


@pytest.mark.parametrize(
    "args",
    [
        ["--duration", "-1"],
        ["--study-points", "0"],
        ["--workers", "0"],
        ["--scenario", "missing.yaml"],
    ],
)
def test_main_rejects_bad_arguments(args, capsys):
    assert dut.main(args) == 2
    assert "error:" in capsys.readouterr().err


def test_r0_grid_holds_the_scenario_r0(paper_scenario):
    grid = dut.r0_grid(paper_scenario, 24)
    assert grid.size == 24 and np.all((0 <= grid) & (grid < 2 * np.pi))
    assert np.isclose(grid, np.pi / 3).sum() == 1
    quick_grid = dut.r0_grid(paper_scenario, 4)
    assert np.isclose(quick_grid, np.pi / 3).sum() == 1
    paper_scenario.initial.r0 = "nearest"
    np.testing.assert_allclose(dut.r0_grid(paper_scenario, 4), np.arange(4) * np.pi / 2)


def test_proof_checks_on_a_made_up_trajectory():
    t = np.linspace(0.0, 2.0, 21)
    W = np.where(t < 1.0, 8.0, 1.0)  # above gamma_4 = 5 on [0, 0.9]
    n = t.size
    tr = Trajectory(
        t=t,
        q=np.zeros((n, 2)),
        v=np.zeros((n, 2)),
        p_WE=np.zeros((n, 2)),
        speed=np.zeros(n),
        torque=np.zeros((n, 2)),
        W=W,
        g=np.full(n, 9.0),
        r=np.zeros(n),
        rdot=np.where(t < 1.0, 0.0, 1.5),
        v_path=np.full(n, 1.5),
        phi=np.zeros((n, 2)),
        phi_dot=np.zeros((n, 2)),
        clearance=np.ones((n, 3)),
    )
    checks = dut.proof_checks(tr, k=10.0, gamma4=5.0)
    assert checks["max_g_minus_k"] == pytest.approx(-1.0)
    assert checks["max_W_minus_g"] == pytest.approx(-1.0)
    assert checks["max_abs_rdot_while_frozen"] == 0.0
    assert checks["frozen_time_s"] == pytest.approx(0.9)
    assert checks["first_unfrozen_time_s"] == pytest.approx(1.0)


def test_obstacle_names_follow_the_paper():
    assert dut.obstacle_name("boundary") == "wall O_1"
    assert dut.obstacle_name(0) == "O_2"
    assert dut.obstacle_name(1) == "O_3"
