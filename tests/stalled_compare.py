"""``python -m tests.stalled_compare ARGS``: the comparison's command line
with a stall, so that a test's Ctrl-C certainly arrives while work is in
progress, whatever the machine's speed.

The proposed law's run of the scenario as given runs as usual; every other
run simulates 1e9 s, so it cannot finish before the signal. Spawned pool
workers import this module again as ``__mp_main__``, so the stall applies in
them too.
"""

import sys

import diagrams.compare as compare

NEVER = 1e9  # [s] of simulated time: years of wall time

_run_start = compare.run_start


def run_start(scenario, item):
    first = item["start"]["kind"] == "given" and item["variant"]["law"] == "proposed"
    if not first:
        scenario = scenario.copy()
        scenario.simulation.duration = NEVER
    return _run_start(scenario, item)


compare.run_start = run_start

if __name__ == "__main__":
    sys.exit(compare.main())
