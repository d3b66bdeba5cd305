"""``python -m tests.stalled_compare ARGS``: the comparison's command line
with a stall, so that a test's Ctrl-C certainly arrives while work is in
progress, whatever the machine's speed.

The proposed law's run of the scenario as given runs as usual; every other
run sleeps for good instead of simulating (a long simulation would not do:
a law that leaves F, or a run that fails, ends early), so it cannot finish
before the signal. Spawned pool workers import this module again as
``__mp_main__``, so the stall applies in them too.

``NAVTRACK_STALL=crash``: the naive law's run of the scenario as given
aborts its process instead (as a failed assertion in native code would).
"""

import os
import sys
import time

import diagrams.compare as compare

_run_start = compare.run_start


def run_start(scenario, item):
    given = item["start"]["kind"] == "given"
    if os.environ.get("NAVTRACK_STALL") == "crash" and given:
        if item["variant"]["law"] == "naive":
            os.abort()
    first = given and item["variant"]["law"] == "proposed"
    if not first:
        while True:
            time.sleep(3600.0)
    return _run_start(scenario, item)


compare.run_start = run_start

if __name__ == "__main__":
    sys.exit(compare.main())
