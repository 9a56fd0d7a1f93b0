"""Garbage-collector pauses: what the daemon does about them, and their measurement.

A full (generation 2) collection traverses every tracked object. After the imports (numpy,
scipy, pydantic, zenoh) and the warm-up the daemon holds ~90 000 of them, and one full
collection then stops every thread for 100–200 ms on the 2-core development machine — several
cycle deadlines at 40 Hz. :func:`freeze_startup` collects once and moves everything alive
after the start to the permanent generation (:func:`gc.freeze`): later collections traverse
only what was allocated since (the growing map, the fault history), and the young
generations keep collecting each cycle's short-lived cycles as before.

:class:`GcPauses` times every collection (``gc.callbacks``): ``status.stages_ms.gc`` and the
``sonard stopped`` log line.
"""

from __future__ import annotations

import gc
import time
from collections import deque
from typing import Any

import numpy as np


def freeze_startup() -> int:
    """Collect, then freeze what is left; returns the number of objects frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


class GcPauses:
    """Pause per collection (ms, over the last 1000) and counts per generation."""

    def __init__(self) -> None:
        self.pauses_ms: deque[float] = deque(maxlen=1000)
        self.counts = [0, 0, 0]
        self.longest_ms = 0.0
        self._t0 = 0.0

    def _callback(self, phase: str, info: dict[str, Any]) -> None:
        # called with the GIL held by the thread whose allocation triggered the collection
        if phase == "start":
            self._t0 = time.perf_counter()
            return
        ms = 1e3 * (time.perf_counter() - self._t0)
        gen = int(info.get("generation", 0))
        if 0 <= gen < 3:
            self.counts[gen] += 1
        self.pauses_ms.append(ms)
        self.longest_ms = max(self.longest_ms, ms)

    def install(self) -> None:
        if self._callback not in gc.callbacks:
            gc.callbacks.append(self._callback)

    def remove(self) -> None:
        if self._callback in gc.callbacks:
            gc.callbacks.remove(self._callback)

    def summary(self) -> dict[str, float | None]:
        """p50/p99/max of the last 1000 pauses, as the other ``stages_ms`` entries."""
        if not self.pauses_ms:
            return {"p50": None, "p99": None, "max": None}
        a = np.array(self.pauses_ms, dtype=np.float64)
        p50, p99 = np.percentile(a, [50.0, 99.0])
        return {
            "p50": round(float(p50), 3),
            "p99": round(float(p99), 3),
            "max": round(float(a.max()), 3),
        }

    def log_fields(self) -> dict[str, Any]:
        return {
            "gc_collections": ",".join(map(str, self.counts)),
            "gc_longest_ms": round(self.longest_ms, 3),
        }
