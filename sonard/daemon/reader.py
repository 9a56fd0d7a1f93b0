"""Acquisition tasks: the serial reader fills the ring buffer, the link monitor ticks.

The reader never waits for processing; :func:`take` hands the processing task the next cycle
and drops (and counts) what was overwritten or waits more than ``daemon.max_pending_cycles``.
"""

from __future__ import annotations

import asyncio
import time

from sonard.daemon.state import Arrival, CycleSource, DaemonState
from sonard.faults.events import FaultEvent


async def read_cycles(st: DaemonState, source: CycleSource) -> None:
    async for cycle in source:
        now = time.monotonic()
        st.counters.received += 1
        st.ring.append(Arrival(cycle, now))
        link_events(st, st.monitor.on_cycle(cycle, now))
        st.wake.set()


async def check_link(st: DaemonState, source: CycleSource) -> None:
    every = st.cfg.daemon.link_check_period_s
    while True:
        await asyncio.sleep(every)
        link_events(st, st.monitor.tick(time.monotonic(), source.counters))


def link_events(st: DaemonState, events: list[FaultEvent]) -> None:
    """Link events go to the fault protocol at once and to the assessor with a cycle."""
    for ev in events:
        st.faults_q.put_nowait(ev)
    st.link_pending += events


def take(st: DaemonState) -> Arrival | None:
    """The next cycle to process; overwritten and too-old cycles are dropped, counted."""
    appended = st.ring.appended
    oldest = appended - len(st.ring)
    if st.next < oldest:
        st.counters.dropped_backlog += oldest - st.next
        st.drop_marks.append((time.monotonic(), oldest - st.next))
        st.next = oldest
    waiting = appended - st.next
    if waiting <= 0:
        return None
    limit = st.cfg.daemon.max_pending_cycles
    if waiting > limit:
        st.counters.dropped_backlog += waiting - limit
        st.drop_marks.append((time.monotonic(), waiting - limit))
        st.next = appended - limit
    item = st.ring[st.next - oldest]
    st.next += 1
    return item
