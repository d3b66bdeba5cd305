"""The Monte Carlo tool: determinism across workers and Dask, resume, safety."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from diagrams.monte_carlo import PARTIAL_NAME, run, sample_initial_positions
from systems.navigation_function import clearances
from tests.conftest import REPO, default_sigint, load_continuous_paper_scenario

SAMPLES, SEED = 3, 7


@pytest.fixture(scope="module")
def scenario():
    scenario = load_continuous_paper_scenario()
    scenario.simulation.duration = 1.0  # seconds per run keep the tests short
    return scenario


def without_wall_time(result):
    """The samples of `result` without their (machine-dependent) wall times."""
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


# The samples the end-effector sampler drew before joint-space sampling was
# added (the same seed must keep giving them): the paper's scenario, seed 7.
PAPER_SAMPLES = [
    ([0.625095466604667, 0.3972138009695755], "negative"),
    ([0.22520718999059186, -0.19983371508877457], "negative"),
    ([0.7970694287520462, -0.032065047156279225], "positive"),
]


def test_end_effector_samples_are_unchanged(scenario):
    rejected = {}
    dut = sample_initial_positions(scenario, SAMPLES, seed=SEED, rejected=rejected)
    assert [s["elbow"] for s in dut] == [elbow for _, elbow in PAPER_SAMPLES]
    np.testing.assert_allclose(
        [s["initial_end_effector"] for s in dut],
        [p for p, _ in PAPER_SAMPLES],
        rtol=0,
        atol=1e-15,
    )
    assert rejected == {"outside_F": 1, "singular": 0, "ik_failed": 0}
    assert all(set(s) == {"index", "initial_end_effector", "elbow"} for s in dut)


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
    assert set(written) == {"scenario", "seed", "samples", "totals", "rejected_draws"}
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


def short_scenario_file(tmp_path):
    scenario_file = tmp_path / "s.yaml"
    text = (REPO / "models" / "paper_experiment.yaml").read_text()
    scenario_file.write_text(text.replace("duration: 20.0", "duration: 0.5"))
    return scenario_file


def monte_carlo_arguments(scenario_file, output, *, samples, workers, seed=0):
    return [
        "--scenario",
        str(scenario_file),
        "--samples",
        str(samples),
        "--workers",
        str(workers),
        "--seed",
        str(seed),
        "--output",
        str(output),
    ]


def interrupt_stalled_run(
    arguments, *, stall="sample", wait_for, module="tests.stalled_monte_carlo"
):
    """Runs `module` (a command line with a stall), presses Ctrl-C once
    `wait_for` is printed.

    The stall (see tests/stalled_monte_carlo.py) guarantees that the run is
    still in progress when the signal arrives. Like a terminal's Ctrl-C, the
    signal goes to the whole process group, pool workers included.

    Returns:
        (return code, stdout, stderr).
    """
    process = subprocess.Popen(
        [sys.executable, "-m", module, *arguments],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "NAVTRACK_STALL": stall},
        start_new_session=True,
        # the Ctrl-C must arrive whatever disposition this process inherited
        preexec_fn=default_sigint,
    )
    try:
        lines = []
        while not any(line.startswith(wait_for) for line in lines):
            line = process.stdout.readline()
            assert line, "".join(lines) + process.stderr.read()
            lines.append(line)
        os.killpg(process.pid, signal.SIGINT)
        stdout, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    return process.returncode, "".join(lines) + stdout, stderr


def resume(arguments):
    """The real command line with --resume, to completion."""
    return subprocess.run(
        [sys.executable, "-m", "diagrams.monte_carlo", *arguments, "--resume"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_ctrl_c_with_worker_processes_is_quiet(tmp_path):
    arguments = monte_carlo_arguments(
        short_scenario_file(tmp_path), tmp_path / "out", samples=6, workers=2
    )
    returncode, stdout, stderr = interrupt_stalled_run(arguments, wait_for="[1/6]")
    assert returncode == 130, stdout + stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    # Sample 0 finished; every other sample stalls (it cannot finish).
    assert "interrupted: 1 of 6 samples are saved" in stderr, stderr
    assert not (tmp_path / "out" / "monte_carlo.json").exists()


def test_command_line_ctrl_c_saves_and_resumes(tmp_path):
    arguments = monte_carlo_arguments(
        short_scenario_file(tmp_path), tmp_path / "out", samples=4, workers=1, seed=1
    )
    returncode, stdout, stderr = interrupt_stalled_run(arguments, wait_for="[1/4]")
    assert returncode == 130, stdout + stderr
    assert "interrupted: 1 of 4 samples are saved" in stderr and "--resume" in stderr
    assert "Traceback" not in stderr
    assert not (tmp_path / "out" / "monte_carlo.json").exists()
    completed = resume(arguments)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.count("[") == 3  # only the three missing samples ran
    result = json.loads((tmp_path / "out" / "monte_carlo.json").read_text())
    assert result["totals"]["proposed"]["samples"] == 4
    assert [entry["index"] for entry in result["samples"]] == [0, 1, 2, 3]


def test_a_worker_that_dies_ends_the_run_with_one_sentence(tmp_path):
    # The worker that runs sample 1 aborts; the others would never finish.
    # The run must end (not wait for the lost sample forever) with exit
    # status 1, the cause, and what is saved.
    arguments = monte_carlo_arguments(
        short_scenario_file(tmp_path), tmp_path / "out", samples=4, workers=2
    )
    completed = subprocess.run(
        [sys.executable, "-m", "tests.stalled_monte_carlo", *arguments],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NAVTRACK_STALL": "crash"},
    )
    assert completed.returncode == 1, completed.stdout + completed.stderr
    assert "Traceback" not in completed.stderr, completed.stderr
    [line] = [x for x in completed.stderr.splitlines() if x.startswith("error:")]
    # The signal named is the aborted worker's (SIGABRT) or, in some runs (2
    # of 10 here), that of another worker the executor stopped (SIGTERM):
    # the executor does not say which worker broke the pool.
    assert re.search(r"a worker process was killed by SIG(ABRT|TERM)", line), line
    # Sample 0 may or may not have finished before the abort ended the pool.
    assert " samples are saved in " in line or "nothing is saved" in line, line
    assert not (tmp_path / "out" / "monte_carlo.json").exists()


def test_ctrl_c_while_the_pool_is_built_stops_it(scenario, monkeypatch):
    # A Ctrl-C that arrives while the pool is being built, once its workers
    # exist (here sent to the process right after the first task is
    # submitted, as a terminal's would be), must come out of the run as
    # KeyboardInterrupt and leave no worker running, for the first pool of a
    # process (which starts multiprocessing's resource tracker, a step that
    # unblocks SIGINT) and for a later one.
    import concurrent.futures
    import multiprocessing

    from diagrams import monte_carlo

    submit = concurrent.futures.ProcessPoolExecutor.submit
    started = []

    def submit_then_interrupt(pool, *args, **kwargs):
        future = submit(pool, *args, **kwargs)
        if not started:
            started.append(len(multiprocessing.active_children()))
            os.kill(os.getpid(), signal.SIGINT)
        return future

    monkeypatch.setattr(
        concurrent.futures.ProcessPoolExecutor, "submit", submit_then_interrupt
    )
    items = sample_initial_positions(scenario, 3, seed=SEED)
    others = set(multiprocessing.active_children())
    # This process may have inherited an ignored SIGINT (a background job),
    # which the pool honours (the next test): Python's own handler here.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for _ in range(2):
            started.clear()
            stream = monte_carlo.run_tasks(
                scenario, items, task=monte_carlo._sample_task, workers=2
            )
            with pytest.raises(KeyboardInterrupt):
                next(stream)
            assert started and started[0] > len(others), "no worker had started"
            wait_for_no_workers(others)
    finally:
        signal.signal(signal.SIGINT, previous)


def wait_for_no_workers(others) -> None:
    """Waits until no child process but `others` is alive."""
    import multiprocessing

    # The stopped workers are joined; the pool's own threads let any other
    # go as they wind down: none may be left after a generous 60 s (on this
    # machine all are gone within 1 s).
    deadline = time.monotonic() + 60.0
    while set(multiprocessing.active_children()) - others:
        assert time.monotonic() < deadline, multiprocessing.active_children()
        time.sleep(0.1)


def test_an_ignored_sigint_while_the_pool_is_built_is_ignored(scenario, monkeypatch):
    # A process started with SIGINT ignored (in the background) is not
    # interrupted by one: the SIGINT noted during the build is dropped and
    # the run goes on.
    import concurrent.futures
    import multiprocessing

    from diagrams import monte_carlo

    submit = concurrent.futures.ProcessPoolExecutor.submit
    sent = []

    def submit_then_interrupt(pool, *args, **kwargs):
        future = submit(pool, *args, **kwargs)
        if not sent:
            sent.append(True)
            os.kill(os.getpid(), signal.SIGINT)
        return future

    monkeypatch.setattr(
        concurrent.futures.ProcessPoolExecutor, "submit", submit_then_interrupt
    )
    items = sample_initial_positions(scenario, 2, seed=SEED)
    others = set(multiprocessing.active_children())
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        entries = list(
            monte_carlo.run_tasks(
                scenario, items, task=monte_carlo._sample_task, workers=2
            )
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    assert sent
    assert sorted(entry["index"] for entry in entries) == [0, 1]
    wait_for_no_workers(others)


def test_ctrl_c_while_the_results_are_written_keeps_every_sample(tmp_path):
    arguments = monte_carlo_arguments(
        short_scenario_file(tmp_path), tmp_path / "out", samples=2, workers=1
    )
    returncode, stdout, stderr = interrupt_stalled_run(
        arguments, stall="figure", wait_for="[2/2]"
    )
    assert returncode == 130, stdout + stderr
    assert "interrupted: 2 of 2 samples are saved" in stderr, stderr
    assert "Traceback" not in stderr
    completed = resume(arguments)
    assert completed.returncode == 0, completed.stderr
    assert "[" not in completed.stdout  # nothing was left to simulate
    assert (tmp_path / "out" / "monte_carlo.png").exists()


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


def test_samples_in_3d_start_from_the_joint_guess():
    # The spatial arm: uniform in the wall's sphere, every accepted start in F
    # and reached by Newton's method from initial.joint_guess; the rejected
    # draws are counted.
    from diagrams.scenario import load_scenario

    scenario = load_scenario(REPO / "models" / "spatial_arm.yaml")
    rejected = {}
    dut = sample_initial_positions(scenario, 200, seed=2, rejected=rejected)
    points = np.array([s["initial_end_effector"] for s in dut])
    assert points.shape == (200, 3)
    assert np.all(clearances(points, scenario.workspace.sphere_world()) > 1e-3)
    assert all(s["elbow"] is None for s in dut)
    # Outside F: the bounding cube's corners (1 - pi/6) and the obstacles with
    # their 1 mm margin (1.2 % of the sphere): 0.483. About 385 draws give a
    # binomial standard deviation of 0.025; the tolerance is 4 of them.
    draws = 200 + sum(rejected.values())
    assert abs(rejected["outside_F"] / draws - (1 - np.pi / 6 * 0.988)) < 0.1
    # the samples drawn before joint-space sampling was added, seed 2
    np.testing.assert_allclose(
        points[:2],
        [
            [0.40696728054958986, -0.12090531395152601, 0.48853544435656815],
            [0.3051495652810582, 0.0600603155793924, 0.43713631608707676],
        ],
        rtol=0,
        atol=1e-15,
    )


def test_workers_do_not_need_the_clients_model_file(tmp_path):
    # A relative arm.urdf is resolved on the client; a worker on another host
    # may not have it. The model's text travels with the task: here the file
    # is deleted once the task is made, and process and Dask workers (whose
    # working directory is not the scenario's) still run the sample.
    import multiprocessing
    import shutil

    from diagrams.monte_carlo import (
        _dask_task,
        _init_worker,
        _pool_task,
        _sample_task,
        portable_scenario,
        run_sample,
    )
    from diagrams.scenario import load_scenario

    distributed = pytest.importorskip("dask.distributed")
    (tmp_path / "model").mkdir()
    shutil.copy(REPO / "models" / "two_link_arm.urdf", tmp_path / "model" / "arm.urdf")
    text = (REPO / "models" / "paper_experiment.yaml").read_text()
    text = text.replace("package://navtrack/two_link_arm.urdf", "model/arm.urdf")
    (tmp_path / "s.yaml").write_text(text.replace("duration: 20.0", "duration: 0.3"))
    scenario = load_scenario(tmp_path / "s.yaml")
    sample = sample_initial_positions(scenario, 1, seed=SEED)[0]
    expected = without_wall_time({"samples": [run_sample(scenario, sample)]})
    portable = portable_scenario(scenario)
    shutil.rmtree(tmp_path / "model")

    context = multiprocessing.get_context("spawn")
    with context.Pool(
        1, initializer=_init_worker, initargs=(portable, os.getpid())
    ) as pool:
        pooled = pool.starmap(_pool_task, [(_sample_task, sample)])
    assert without_wall_time({"samples": pooled}) == expected
    with (
        distributed.LocalCluster(
            n_workers=1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = client.submit(_dask_task, portable, _sample_task, sample).result()
    assert without_wall_time({"samples": [remote]}) == expected


def test_converged_after_is_the_last_exit_from_above():
    from diagrams.monte_carlo import converged_after

    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert converged_after(t, [5, 0.5, 2, 0.5, 0.1], threshold=1.0) == 3.0
    assert converged_after(t, [0.5, 0.5, 0.5, 0.5, 0.1], threshold=1.0) == 0.0
    assert converged_after(t, [0.5, 0.5, 0.5, 0.5, 1.0], threshold=1.0) is None


@pytest.mark.parametrize(
    ("flag", "value"), [("--samples", "0"), ("--seed", "-1"), ("--workers", "0")]
)
def test_bad_options_are_one_sentence(flag, value, tmp_path, capsys):
    from diagrams import monte_carlo

    options = {"--samples": "2", "--seed": "0", "--workers": "1", flag: value}
    arguments = ["--scenario", str(REPO / "models" / "paper_experiment.yaml")]
    for key, option in options.items():
        arguments += [key, option]
    assert monte_carlo.main([*arguments, "--output", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {flag}"), err


def test_the_ctrl_c_tests_pass_in_a_job_started_with_sigint_ignored():
    # A POSIX shell starts `cmd &` with SIGINT ignored, and children inherit
    # that: the Ctrl-C tests must pass there as from a terminal, because
    # they give their child a default SIGINT themselves.
    def ignore_sigint():
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    completed = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "tests/test_monte_carlo.py::test_command_line_ctrl_c_saves_and_resumes",
            "tests/test_monte_carlo.py::test_ctrl_c_while_the_pool_is_built_stops_it",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=ignore_sigint,
    )
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "2 passed" in completed.stdout, completed.stdout


def _children(pid: int) -> list[int]:
    """The pids whose parent is `pid` (from /proc)."""
    result = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = open(f"/proc/{entry}/stat").read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                result.append(int(entry))
    return result


def _alive(pid: int) -> bool:
    """Whether pid runs (a zombie, dead but not reaped, does not)."""
    try:
        stat = open(f"/proc/{pid}/stat").read()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _pool_workers(pid: int) -> list[int]:
    """The spawned pool workers among pid's children (one that has just
    ended is not)."""
    workers = []
    for child in _children(pid):
        try:
            command = open(f"/proc/{child}/cmdline").read()
        except OSError:
            continue
        if "spawn_main" in command:
            workers.append(child)
    return workers


def _stalled_run(tmp_path, env: dict) -> subprocess.Popen:
    """The Monte Carlo command (4 samples, 2 workers) with a stall, in a
    session of its own so that its whole group can be killed."""
    arguments = monte_carlo_arguments(
        short_scenario_file(tmp_path), tmp_path / "out", samples=4, workers=2
    )
    return subprocess.Popen(
        [sys.executable, "-m", "tests.stalled_monte_carlo", *arguments],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **env},
        start_new_session=True,
    )


def _kill_and_wait_for_workers(process, workers, release=None) -> None:
    """Kills the parent outright, then (after touching release, if given)
    waits until none of its workers runs: a generous 30 s for workers that
    poll their parent every PARENT_POLL_S = 1 s. Whatever is left of the
    process group is killed in the end."""
    try:
        process.kill()
        process.wait()
        if release is not None:
            release.touch()
        deadline = time.monotonic() + 30.0
        while any(_alive(pid) for pid in workers):
            assert time.monotonic() < deadline, [p for p in workers if _alive(p)]
            time.sleep(0.2)
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)  # anything left
        except ProcessLookupError:
            pass


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs Linux /proc")
def test_workers_started_after_their_parent_died_exit(tmp_path):
    # The race of a parent killed while its workers still import their
    # modules: when a worker's initializer runs, its own os.getppid() is
    # already its new parent, so the worker must be told which pid to watch.
    # The workers here wait in their imports until the test, having killed
    # the parent, releases them; they must then exit (the watcher sees at
    # once that the parent is gone), not wait forever on the dead parent's
    # task queue.
    release = tmp_path / "release"
    process = _stalled_run(
        tmp_path, {"NAVTRACK_STALL": "import", "NAVTRACK_RELEASE": str(release)}
    )
    workers = []
    try:
        # a failure, not a hang, if the pool never starts: a generous 300 s
        # for two processes to be spawned
        deadline = time.monotonic() + 300.0
        while len(workers) < 2:
            assert process.poll() is None, process.stderr.read()
            assert time.monotonic() < deadline, "the pool's workers never started"
            time.sleep(0.05)
            workers = _pool_workers(process.pid)
    finally:
        _kill_and_wait_for_workers(process, workers, release)


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs Linux /proc")
def test_workers_do_not_outlive_a_killed_parent(tmp_path):
    # A parent killed outright cannot stop its pool; its workers, in the
    # middle of a simulation of 1e9 s, must notice and exit.
    process = _stalled_run(tmp_path, {"NAVTRACK_STALL": "sample"})
    workers = []
    try:
        lines = []
        while not any(line.startswith("[1/4]") for line in lines):
            line = process.stdout.readline()
            assert line, "".join(lines) + process.stderr.read()
            lines.append(line)
        workers = _pool_workers(process.pid)
        assert len(workers) == 2, workers
    finally:
        _kill_and_wait_for_workers(process, workers)
