"""Deadlines of the pipeline: a stage over the cycle period is a warning naming the stage; a
pipeline stuck in one cycle longer than the watchdog allows is a critical entry, committed
before systemd's watchdog restarts the service.

:class:`StageDeadline` is pure (fed each cycle's ``timing_ms``); :func:`pipeline_watch` is the
task that looks at the cycle in flight from the event loop (the pipeline thread is the one that
is stuck, so nothing in it can report).
"""

from __future__ import annotations

import asyncio
import time
from typing import TYPE_CHECKING

from sonard.faults.events import FaultEvent
from sonard.pipeline import STAGES

if TYPE_CHECKING:  # the state holds a StageDeadline
    from sonard.daemon.state import DaemonState


class StageDeadline:
    """``check(t, timing_ms)`` → fault events: a ``stage_overrun`` warning when a stage took
    longer than the period (once per stage while active), cleared after ``clear_after``
    cycles with every stage within it."""

    def __init__(self, period_s: float, clear_after: int = 20) -> None:
        self.deadline_ms = 1e3 * period_s
        self.clear_after = clear_after
        self.active: set[str] = set()
        self._good = 0

    def check(self, t: float, timing_ms: dict[str, float]) -> list[FaultEvent]:
        over = [(s, timing_ms[s]) for s in STAGES if timing_ms.get(s, 0.0) > self.deadline_ms]
        out: list[FaultEvent] = []
        if not over:
            self._good += 1
            if self.active and self._good >= self.clear_after:
                out.append(FaultEvent(
                    t, "cleared", "stage_overrun",
                    f"every pipeline stage within the {self.deadline_ms:.0f} ms deadline for "
                    f"{self._good} cycles (was: {', '.join(sorted(self.active))})",
                ))
                self.active.clear()
            return out
        self._good = 0
        for stage, ms in over:
            if stage in self.active:
                continue
            self.active.add(stage)
            out.append(FaultEvent(
                t, "warning", "stage_overrun",
                f"pipeline stage {stage} took {ms:.0f} ms, over the cycle deadline of "
                f"{self.deadline_ms:.0f} ms",
                evidence={"ms": round(ms, 3), "deadline_ms": self.deadline_ms},
            ))
        return out


def stuck_after_s(st: DaemonState) -> float:
    """How long one cycle may take before it is a stuck pipeline: a quarter of the watchdog
    interval (the last ping may be half an interval old when the cycle starts), else 10 s."""
    wd = st.notifier.watchdog_s
    return max(wd / 4.0, 2.0 * st.period) if wd else max(10.0, 4.0 * st.period)


async def pipeline_watch(st: DaemonState) -> None:
    """Report a cycle in flight longer than :func:`stuck_after_s` (critical, with the stage it
    is in), and its end (cleared) if it ever finishes."""
    limit = stuck_after_s(st)
    reported = 0.0  # work_started of the cycle reported stuck
    while True:
        await asyncio.sleep(min(0.25, limit / 4.0))
        started, busy = st.work_started, st.work_busy
        if busy and reported != started and time.monotonic() - started > limit:
            reported = started
            proc = st.processor
            stage = (proc.stage if proc is not None else "") or "pipeline"
            st.faults_q.put_nowait(FaultEvent(
                time.monotonic(), "critical", "pipeline_stuck",
                f"pipeline stuck in stage {stage} for {time.monotonic() - started:.1f} s "
                f"(limit {limit:.1f} s); the watchdog will restart the service",
                evidence={"stuck_s": round(time.monotonic() - started, 3), "limit_s": limit},
            ))
        elif reported and (not busy or started != reported):
            reported = 0.0
            st.faults_q.put_nowait(FaultEvent(
                time.monotonic(), "cleared", "pipeline_stuck", "the stuck cycle finished",
            ))
