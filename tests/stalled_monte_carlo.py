"""``python -m tests.stalled_monte_carlo ARGS``: the Monte Carlo command line
with a stall, so that a test's Ctrl-C certainly arrives while work is in
progress, whatever the machine's speed.

``NAVTRACK_STALL=sample`` (default): sample 0 runs as usual; every later
sample simulates 1e9 s, so it cannot finish before the signal. The run is
otherwise the real one: the signal interrupts a worker inside Drake's
``AdvanceTo``.
``NAVTRACK_STALL=figure``: every sample finishes, then writing monte_carlo.png
waits forever.
``NAVTRACK_STALL=import``: a pool worker, importing this module, waits
until the file named by ``NAVTRACK_RELEASE`` exists (its initializer has not
run yet); the samples then run as usual.
``NAVTRACK_STALL=crash``: sample 0 runs as usual; the process that runs
sample 1 aborts (as a failed assertion in native code would), and every
later sample stalls.

Spawned pool workers import this module again as ``__mp_main__``, so the
stall applies in them too.
"""

import os
import sys
import threading
import time

import diagrams.monte_carlo as monte_carlo

STALL = os.environ.get("NAVTRACK_STALL", "sample")
NEVER = 1e9  # [s] of simulated time: years of wall time

_run_sample = monte_carlo.run_sample
_save_figure = monte_carlo.save_figure


def run_sample(scenario, sample):
    if STALL == "crash" and sample["index"] == 1:
        os.abort()
    if STALL in ("sample", "crash") and sample["index"] > 0:
        scenario = scenario.copy()
        scenario.simulation.duration = NEVER
    return _run_sample(scenario, sample)


def save_figure(figure, path):
    if STALL == "figure":
        threading.Event().wait()
    return _save_figure(figure, path)


if STALL == "import" and __name__ == "__mp_main__":
    while not os.path.exists(os.environ["NAVTRACK_RELEASE"]):
        time.sleep(0.05)

monte_carlo.run_sample = run_sample
monte_carlo.save_figure = save_figure

if __name__ == "__main__":
    sys.exit(monte_carlo.main())
