"""Processes that talk LCM inside a private network namespace.

Each Namespace is a network namespace of its own (``unshare -n``), whose
loopback carries the multicast route, so that the tests' LCM traffic
(``udpm://...?ttl=0``) never leaves it: two runs of the suite at once do
not cross, and nothing reaches the host's network. Its processes are
started in it with ``nsenter --net``, each with a default SIGINT
(conftest.default_sigint).
"""

import shutil
import subprocess
import sys
import time

from tests.conftest import REPO, default_sigint

SETUP = "ip link set lo up && ip route add 224.0.0.0/4 dev lo"
"""The namespace's loopback, up, with the multicast route on it."""

LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
"""The tests' LCM URL (inside a namespace only)."""


def unavailable() -> str | None:
    """Why a private network namespace cannot be made here, or None."""
    for tool in ("unshare", "nsenter", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed"
    probe = subprocess.run(
        ["unshare", "-n", "bash", "-c", SETUP],
        capture_output=True,
        text=True,
        timeout=30,
    )
    if probe.returncode != 0:
        return f"unshare -n is not permitted here: {probe.stderr.strip()}"
    return None


class Namespace:
    """A private network namespace, held open by a sleeping process."""

    def __init__(self):
        self._holder = subprocess.Popen(
            ["unshare", "-n", "bash", "-c", f"{SETUP} && exec sleep 3600"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        self._net = f"/proc/{self._holder.pid}/ns/net"
        self.processes = []
        deadline = time.monotonic() + 30.0
        while True:
            route = subprocess.run(
                [
                    "nsenter",
                    f"--net={self._net}",
                    "ip",
                    "route",
                    "show",
                    "table",
                    "all",
                ],
                capture_output=True,
                text=True,
            )
            if "224.0.0.0/4" in route.stdout:
                break
            if self._holder.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(
                    "the namespace's multicast route did not appear: "
                    + self._holder.stderr.read().decode(errors="replace")
                )
            time.sleep(0.05)

    def popen(self, module: str, *arguments: str) -> subprocess.Popen:
        """``python -m module arguments`` in the namespace, output captured."""
        return self._start("-m", module, *arguments)

    def python(self, code: str) -> subprocess.Popen:
        """``python -c code`` in the namespace, output captured."""
        return self._start("-c", code)

    def _start(self, *arguments: str) -> subprocess.Popen:
        process = subprocess.Popen(
            ["nsenter", f"--net={self._net}", sys.executable, *arguments],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=default_sigint,
        )
        self.processes.append(process)
        return process

    def close(self) -> None:
        """Ends its processes that still run, and the namespace."""
        for process in self.processes:
            if process.poll() is None:
                process.kill()
                process.communicate()
        self._holder.kill()
        self._holder.wait()


def patient_scenario(folder, status_timeout: float = 5.0, source=None):
    """A copy of `source` (models/panda.yaml) whose watchdog waits
    `status_timeout` [s]: a loaded machine may hold a process back for more
    than the default 0.1 s, which would end a test's run as stale_status."""
    source = REPO / "models" / "panda.yaml" if source is None else source
    text = source.read_text() if hasattr(source, "read_text") else str(source)
    path = folder / f"patient_{status_timeout:g}.yaml"
    path.write_text(text + f"hardware: {{status_timeout: {status_timeout}}}\n")
    return path


def finish(process: subprocess.Popen, timeout: float = 240.0) -> tuple[int, str, str]:
    """(return code, stdout, stderr) of a process, once it ends."""
    out, err = process.communicate(timeout=timeout)
    return process.returncode, out, err
