"""The Monte Carlo tool: determinism across workers and Dask, resume, safety."""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from diagrams.monte_carlo import PARTIAL_NAME, run, sample_initial_positions
from systems.navigation_function import clearances
from tests.conftest import REPO, load_continuous_paper_scenario

SAMPLES, SEED = 3, 7


@pytest.fixture(scope="module")
def scenario():
    scenario = load_continuous_paper_scenario()
    scenario.simulation.duration = 1.0  # seconds per run keep the tests short
    return scenario


def without_wall_time(result):
    """The results with the (machine-dependent) wall times removed."""
    entries = json.loads(json.dumps(result["samples"]))
    for entry in entries:
        for law in ("proposed", "naive"):
            del entry[law]["wall_time_s"]
    return entries


@pytest.fixture(scope="module")
def serial(scenario, tmp_path_factory):
    return run(
        scenario=scenario,
        samples=SAMPLES,
        seed=SEED,
        workers=1,
        output_dir=tmp_path_factory.mktemp("serial"),
    )


def run_serial(scenario, output_dir, **options):
    """run() of SAMPLES samples of `scenario` on one worker."""
    return run(
        scenario=scenario,
        samples=SAMPLES,
        seed=SEED,
        workers=1,
        output_dir=output_dir,
        **options,
    )


def test_samples_are_uniform_in_F_and_reproducible(scenario):
    dut = sample_initial_positions(scenario, 400, seed=3)
    assert dut == sample_initial_positions(scenario, 400, seed=3)
    points = np.array([s["initial_end_effector"] for s in dut])
    assert np.all(clearances(points, scenario.workspace.sphere_world()) > 1e-3)
    elbows = [s["elbow"] for s in dut]
    assert 150 < elbows.count("positive") < 250  # ~Binomial(400, 1/2): 5 sigma
    # Uniform in F: the share inside the path circle matches its area share
    # (pi 0.3^2 - pi 0.09^2) / (pi 0.5^2 - pi 0.09^2 - pi 0.025^2) = 0.337;
    # binomial standard deviation 0.024, tolerance 4 sigma.
    inside = np.linalg.norm(points - [0.5, 0.0], axis=1) < 0.3
    assert abs(inside.mean() - 0.337) < 0.1


def test_proposed_law_never_collides(serial):
    assert serial["totals"]["proposed"]["collisions"] == 0
    assert serial["totals"]["proposed"]["samples"] == SAMPLES
    for entry in serial["samples"]:
        assert not entry["proposed"]["collided"]
        assert entry["proposed"]["min_clearance"]["boundary"] > 0


def test_two_workers_give_the_same_results(scenario, serial, tmp_path):
    parallel = run(
        scenario=scenario, samples=SAMPLES, seed=SEED, workers=2, output_dir=tmp_path
    )
    assert without_wall_time(parallel) == without_wall_time(serial)
    assert parallel["totals"] == serial["totals"]
    written = json.loads((tmp_path / "monte_carlo.json").read_text())
    assert set(written) == {"scenario", "seed", "samples", "totals"}
    assert (tmp_path / "monte_carlo.png").stat().st_size > 10_000
    assert not (tmp_path / PARTIAL_NAME).exists()


def test_dask_local_cluster_gives_the_same_results(scenario, serial, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        result = run(
            scenario=scenario,
            samples=SAMPLES,
            seed=SEED,
            dask_scheduler=cluster.scheduler_address,
            output_dir=tmp_path,
        )
    assert without_wall_time(result) == without_wall_time(serial)


def test_interrupted_run_resumes_to_the_same_totals(scenario, serial, tmp_path):
    def interrupt_after_two(done, total, entry, eta):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_serial(
            scenario,
            tmp_path,
            progress=interrupt_after_two,
        )
    assert not (tmp_path / "monte_carlo.json").exists()
    saved = (tmp_path / PARTIAL_NAME).read_text().splitlines()
    assert len(saved) == 1 + 2  # header and two finished samples
    done = []
    resumed = run_serial(
        scenario,
        tmp_path,
        resume=True,
        progress=lambda *args: done.append(args[0]),
    )
    assert done == [3]  # only the missing sample ran
    assert resumed["totals"] == serial["totals"]
    assert without_wall_time(resumed) == without_wall_time(serial)


def test_resume_survives_a_line_cut_short(scenario, serial, tmp_path):
    # A run killed while writing leaves a fragment; resuming must not glue the
    # next entry onto it (which would lose every later entry on the next resume).
    def interrupt_after_one(done, total, entry, eta):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_serial(
            scenario,
            tmp_path,
            progress=interrupt_after_one,
        )
    partial = tmp_path / PARTIAL_NAME
    with open(partial, "a") as stream:
        stream.write('{"index": 2, "proposed": {"contr')
    with pytest.raises(KeyboardInterrupt):
        run_serial(
            scenario,
            tmp_path,
            resume=True,
            progress=interrupt_after_one,
        )
    lines = partial.read_text().splitlines()
    assert len(lines) == 3 and all(json.loads(line) for line in lines)
    resumed = run_serial(
        scenario,
        tmp_path,
        resume=True,
    )
    assert without_wall_time(resumed) == without_wall_time(serial)


def test_ctrl_c_with_worker_processes_is_quiet(tmp_path):
    scenario_file = tmp_path / "s.yaml"
    text = (REPO / "models" / "paper_experiment.yaml").read_text()
    scenario_file.write_text(text.replace("duration: 20.0", "duration: 0.5"))
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "diagrams.monte_carlo",
            "--scenario",
            str(scenario_file),
            "--samples",
            "6",
            "--workers",
            "2",
            "--output",
            str(tmp_path / "out"),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = process.stdout.readline()
    assert line.startswith("[1/6]"), line + process.stderr.read()
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    assert "interrupted:" in stderr


def test_command_line_ctrl_c_saves_and_resumes(tmp_path):
    scenario_file = tmp_path / "s.yaml"
    text = (REPO / "models" / "paper_experiment.yaml").read_text()
    scenario_file.write_text(text.replace("duration: 20.0", "duration: 0.5"))
    command = [
        sys.executable,
        "-m",
        "diagrams.monte_carlo",
        "--scenario",
        str(scenario_file),
        "--samples",
        "4",
        "--workers",
        "1",
        "--seed",
        "1",
        "--output",
        str(tmp_path / "out"),
    ]
    process = subprocess.Popen(
        command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    # Wait for the first finished sample, then press Ctrl-C.
    line = process.stdout.readline()
    assert line.startswith("[1/4]"), line + process.stderr.read()
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130
    assert "interrupted:" in stderr and "--resume" in stderr
    assert "Traceback" not in stderr
    assert not (tmp_path / "out" / "monte_carlo.json").exists()
    completed = subprocess.run(
        command + ["--resume"], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert completed.returncode == 0, completed.stderr
    result = json.loads((tmp_path / "out" / "monte_carlo.json").read_text())
    assert result["totals"]["proposed"]["samples"] == 4


def test_resume_of_a_different_run_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / PARTIAL_NAME).write_text(json.dumps({"scenario_digest": "x"}) + "\n")
    completed = subprocess.run(
        [
            sys.executable,
            "-m",
            "diagrams.monte_carlo",
            "--scenario",
            str(REPO / "models" / "paper_experiment.yaml"),
            "--samples",
            "2",
            "--resume",
            "--output",
            str(out),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    assert completed.returncode == 2
    assert "belongs to a different run" in completed.stderr
