"""The processing task: each cycle through the pipeline thread, then published.

extraction → EKF → map update → fault assessment run in the single pipeline thread (deadline =
one cycle period); the pose is published from that thread, the other records from the loop.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import time
from typing import Any

from sonard.cycles.jsonl import cycle_to_dict
from sonard.cycles.model import Cycle
from sonard.daemon.reader import take
from sonard.daemon.state import DaemonState, wall_time
from sonard.faults.events import FaultEvent
from sonard.geometry.pose import Pose2

log = logging.getLogger("sonard.daemon")


def work(
    st: DaemonState,
    cycle: Cycle,
    odom: Pose2 | None,
    link_events: list[FaultEvent],
    head: dict[str, Any],
) -> tuple[dict[str, Any], list[FaultEvent]]:
    """In the pipeline thread: extraction → EKF → map update → fault assessment, then
    the pose is published (``head``: seq, t, t_mono, source of every per-cycle record)."""
    assert st.processor is not None
    st.work_started = time.monotonic()
    st.work_busy = True
    try:
        # the fault assessment is part of the pipeline: the same in ``sonard replay``
        result = st.processor.process(cycle, odom, link_events, now=time.monotonic())
    finally:
        st.work_busy = False
    events = result.events
    record = result.record()
    # the pose goes out from here, without waiting for the hop back to the event loop
    # (Zenoh publishers are thread-safe; the other records follow from the loop)
    assert st.pubs is not None
    st.pubs.put("pose", {**head, "pose": record["pose"]})
    return record, events


async def process_loop(st: DaemonState) -> None:
    loop = asyncio.get_running_loop()
    # idle wake-ups only as often as the watchdog needs them (none without a watchdog)
    wd = st.notifier.watchdog_s
    idle = None if wd is None else max(st.period, wd / 4)
    while True:
        try:
            await asyncio.wait_for(st.wake.wait(), idle)
        except TimeoutError:
            # idle (no cycle: link down, board slow) but not hung: keep the watchdog fed
            st.notifier.watchdog()
            continue
        st.wake.clear()
        while (arr := take(st)) is not None:
            cycle = arr.cycle
            if cycle.laser is None and st.laser is not None:
                t_l, scan = st.laser
                if time.monotonic() - t_l <= st.period:
                    cycle = dataclasses.replace(cycle, laser=scan)
            odom = st.odom.pose if st.odom is not None else None
            link, st.link_pending = st.link_pending, []
            head = cycle_head(st, cycle, arr.mono)
            record, events = await loop.run_in_executor(
                st.executor, work, st, cycle, odom, link, head
            )
            back = time.monotonic()
            publish_cycle(st, cycle, record, head)
            done = time.monotonic()
            st.queue_ms.add(1e3 * (st.work_started - arr.mono))
            st.return_ms.add(1e3 * (back - st.work_started) - record["timing_ms"]["total"])
            st.publish_ms.add(1e3 * (done - back))
            lat = done - arr.mono
            st.latency_ms.add(1e3 * lat)
            st.processing_ms.add(float(record.get("timing_ms", {}).get("total", 0.0)))
            events = [*events, *st.stage_deadline.check(time.monotonic(), record["timing_ms"])]
            if lat > st.period:
                st.counters.deadline_misses += 1
                st.miss_marks.append(done)
            st.counters.processed += 1
            st.last_cycle_mono = done
            st.cycle_done.set()
            st.rate_marks.append(done)
            linked = {id(e) for e in link}
            for ev in events:
                if id(ev) not in linked:  # link events are already in the protocol
                    st.faults_q.put_nowait(ev)
            if not st.notifier.ready_sent:
                st.notifier.ready("first cycle processed")
                log.info("first cycle processed", extra={"seq": cycle.seq})
            st.notifier.watchdog()  # from the processing path: a hung pipeline stops it


def cycle_head(st: DaemonState, cycle: Cycle, arrival_mono: float) -> dict[str, Any]:
    """The common fields of a cycle's records: ``t`` is the UTC wall-clock time of its
    arrival, ``t_mono`` the cycle's own time (host monotonic clock by default), ``source``
    ``serial`` or ``emulator`` (docs/zenoh.md)."""
    return {
        "seq": cycle.seq,
        "t": round(wall_time(arrival_mono), 6),
        "t_mono": cycle.t,
        "source": st.source_kind,
    }


def publish_cycle(
    st: DaemonState, cycle: Cycle, record: dict[str, Any], head: dict[str, Any]
) -> None:
    assert st.pubs is not None
    st.pubs.put("lines", {**head, "lines": record["lines"]})
    st.pubs.put(
        "confidence",
        {**head, "confidence": record["confidence"], "timing_ms": record["timing_ms"]},
    )
    if st.cfg.daemon.publish_echoes:
        st.pubs.put("echoes", {**cycle_to_dict(cycle), **head})
    st.last_record = record
