"""The studies' command lines on a Dask cluster started by Dask's own CLI.

A scheduler and workers are separate processes here, as on a real cluster,
and the commands are run as ``python -m``: their module is then __main__,
and whatever they submit must still reach the workers (a task function of
__main__ would travel by value, with that module's globals).
"""

import json
import os
import signal
import socket
import subprocess
import sys

import pytest

from tests.conftest import PAPER_SCENARIO, REPO

pytest.importorskip("dask.distributed")

WORKERS = 2
START_TIMEOUT_S = 60.0


def free_port() -> int:
    """A TCP port of 127.0.0.1 that nothing listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def child_environment() -> dict:
    """The environment of every child: this one's, without the variables that
    change navtrack's code paths or Dask's configuration, matplotlib headless."""
    env = {
        key: value
        for key, value in os.environ.items()
        if not key.startswith(("NAVTRACK_", "DASK_"))
    }
    env["MPLBACKEND"] = "Agg"
    return env


def default_signals() -> None:
    """A preexec_fn: SIGINT and SIGTERM at their default dispositions, whatever
    this process inherited (an ignored one survives fork and exec)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def start(arguments, cwd) -> subprocess.Popen:
    """A Dask CLI process in a session of its own (its pool too: killpg)."""
    return subprocess.Popen(
        [sys.executable, "-m", "dask", *arguments],
        cwd=cwd,
        env=child_environment(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=default_signals,
    )


def stop(process: subprocess.Popen) -> None:
    """Ends the process and everything in its session."""
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGTERM)
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(process.pid, signal.SIGKILL)  # the worker pool's processes
    except ProcessLookupError:
        pass
    process.wait()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """The address of a scheduler with WORKERS single-threaded workers, each
    started by ``dask scheduler`` / ``dask worker`` in a folder of its own
    (the workers import navtrack as installed, not from a working directory)."""
    from dask.distributed import Client

    folder = tmp_path_factory.mktemp("cluster")
    address = f"tcp://127.0.0.1:{free_port()}"
    processes = []
    try:
        processes.append(
            start(
                [
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    address.rsplit(":", 1)[1],
                    "--no-dashboard",
                ],
                folder,
            )
        )
        processes.append(
            start(
                [
                    "worker",
                    address,
                    "--nworkers",
                    str(WORKERS),
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                ],
                folder,
            )
        )
        with Client(address, timeout=START_TIMEOUT_S) as client:
            client.wait_for_workers(WORKERS, timeout=START_TIMEOUT_S)
        yield address
    finally:
        for process in reversed(processes):
            stop(process)


def run_command(module: str, *arguments) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, *arguments],
        cwd=REPO,
        env=child_environment(),
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_monte_carlo_runs_on_the_cluster(scheduler, tmp_path):
    completed = run_command(
        "diagrams.monte_carlo",
        "--scenario",
        str(PAPER_SCENARIO),
        "--samples",
        "2",
        "--duration",
        "0.2",
        "--dask-scheduler",
        scheduler,
        "--output",
        str(tmp_path),
    )
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "Traceback" not in completed.stderr, completed.stderr
    result = json.loads((tmp_path / "monte_carlo.json").read_text())
    assert [entry["index"] for entry in result["samples"]] == [0, 1]
    assert result["totals"]["proposed"]["samples"] == 2


def test_compare_runs_on_the_cluster(scheduler, tmp_path):
    completed = run_command(
        "diagrams.compare",
        "--scenario",
        str(PAPER_SCENARIO),
        "--duration",
        "0.2",
        "--alphas",
        "10",
        "--samples",
        "1",
        "--dask-scheduler",
        scheduler,
        "--output",
        str(tmp_path),
    )
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "Traceback" not in completed.stderr, completed.stderr
    data = json.loads((tmp_path / "comparison.json").read_text())
    entry = data["scenarios"]["paper_experiment"]
    assert list(entry["runs"]) == data["settings"]["laws"]
    assert entry["monte_carlo"]["totals"]["proposed"]["runs"] == 1
