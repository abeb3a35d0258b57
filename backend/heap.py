"""The garbage collector of a long-running server process: no long pauses on its loop.

CPython's cyclic collector stops the process while it scans, and a full collection scans
everything the process holds: the app, the map, the fleet. At 1,000 robots that was up to
86 ms a pass, 38 passes and 1 s in 45 s (`benchmarks/fleet_scale.py`; robots and browsers
see every pause). What is loaded at start-up lives as long as the process anyway, so it is
moved out of the collector's view (`gc.freeze`), and the youngest generation is collected
less often: telemetry allocates many short-lived objects, which reference counting frees
without the collector's help.
"""

from __future__ import annotations

import gc

YOUNGEST_THRESHOLD = 10_000  # allocations between collections of the youngest generation


def settle() -> None:
    """Collect once, then keep everything alive now out of later collections."""
    gc.collect()
    gc.freeze()
    _, middle, oldest = gc.get_threshold()
    gc.set_threshold(YOUNGEST_THRESHOLD, middle, oldest)
