"""The processing task: each cycle through the pipeline thread, its results published there.

extraction → EKF → map update → fault assessment run in the single pipeline thread (deadline =
one cycle period); the thread then publishes the cycle's results (``pose``, ``lines``,
``confidence``) itself, without the hop back to the event loop. The loop hands the thread the
next waiting cycle as soon as the previous one is done, and only then does the previous
cycle's bookkeeping (counters, deadline, fault events) and publishes its raw ``echoes``, so
the pipeline thread never waits for the loop.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import time
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

import numpy as np

from sonard.cycles.model import Cycle
from sonard.daemon.reader import take
from sonard.daemon.state import Arrival, DaemonState, odom_max_age_s, wall_time
from sonard.faults.events import FaultEvent
from sonard.geometry.pose import Pose2

log = logging.getLogger("sonard.daemon")


@dataclass(frozen=True, slots=True)
class Done:
    """What the pipeline thread hands back for one cycle (monotonic instants)."""

    record: dict[str, Any]
    events: list[FaultEvent]
    started: float  # the thread began the cycle
    processed: float  # the chain returned
    published: float  # pose, lines and confidence are out: the cycle's deadline instant
    cpu_ms: float  # the pipeline thread's CPU time in the chain (the rest of it: waiting)


@dataclass(slots=True)
class InFlight:
    """A cycle handed to the pipeline thread."""

    arrival: Arrival
    cycle: Cycle
    link: list[FaultEvent]
    head: dict[str, Any]
    future: asyncio.Future[Done]


def work(
    st: DaemonState,
    cycle: Cycle,
    odom: Pose2 | None,
    link_events: list[FaultEvent],
    head: dict[str, Any],
) -> Done:
    """In the pipeline thread: extraction → EKF → map update → fault assessment, then the
    results are published (``head``: seq, t, t_mono, source of every per-cycle record).
    Zenoh publishers are thread-safe; each key is published from this thread only, in order."""
    assert st.processor is not None
    started = time.monotonic()
    st.work_started = started
    st.work_busy = True
    cpu = time.thread_time()
    try:
        # the fault assessment is part of the pipeline: the same in ``sonard replay``
        result = st.processor.process(cycle, odom, link_events, now=started)
    finally:
        st.work_busy = False
    processed = time.monotonic()
    cpu_ms = 1e3 * (time.thread_time() - cpu)
    record = result.record()
    assert st.pubs is not None
    st.pubs.put("pose", {**head, "pose": record["pose"]})
    st.pubs.put("lines", {**head, "lines": record["lines"]})
    st.pubs.put(
        "confidence",
        {**head, "confidence": record["confidence"], "timing_ms": record["timing_ms"]},
    )
    return Done(record, result.events, started, processed, time.monotonic(), cpu_ms)


def submit(st: DaemonState, arr: Arrival) -> InFlight:
    """Hand ``arr`` to the pipeline thread with the latest laser scan and the odometry of the
    moment it was decoded."""
    cycle = arr.cycle
    if cycle.laser is None and st.laser is not None:
        t_l, scan = st.laser
        if time.monotonic() - t_l <= st.period:
            cycle = dataclasses.replace(cycle, laser=scan)
    # at the cycle's decoding, not the newest; none when it stopped coming
    odom = st.odom_history.at(arr.mono, odom_max_age_s(st.period))
    link, st.link_pending = st.link_pending, []
    head = cycle_head(st, cycle, arr.mono)
    assert st.loop is not None
    fut: Future[Done] = st.executor.submit(work, st, cycle, odom, link, head)
    return InFlight(arr, cycle, link, head, asyncio.wrap_future(fut, loop=st.loop))


async def process_loop(st: DaemonState) -> None:
    # idle wake-ups only as often as the watchdog needs them (none without a watchdog)
    wd = st.notifier.watchdog_s
    idle = None if wd is None else max(st.period, wd / 4)
    st.loop = st.loop or asyncio.get_running_loop()
    flight: InFlight | None = None
    while True:
        if flight is None:
            st.wake.clear()
            arr = take(st)
            if arr is None:
                st.pipeline_idle.set()
                try:
                    await asyncio.wait_for(st.wake.wait(), idle)
                except TimeoutError:
                    # idle (no cycle: link down, board slow) but not hung: feed the watchdog
                    st.notifier.watchdog()
                continue
            st.pipeline_idle.clear()
            flight = submit(st, arr)
        done = await flight.future
        back = time.monotonic()
        # the next waiting cycle goes to the pipeline thread before this one's bookkeeping
        nxt = take(st)
        current, flight = flight, (submit(st, nxt) if nxt is not None else None)
        finish(st, current, done, back)


def finish(st: DaemonState, f: InFlight, done: Done, back: float) -> None:
    """A cycle's bookkeeping once its results are out: latency and deadline, counters, its
    fault events to the protocol, ``echoes``, the watchdog."""
    record, arr = done.record, f.arrival
    timing = record["timing_ms"]
    st.queue_ms.add(1e3 * (done.started - arr.mono))
    st.return_ms.add(1e3 * (back - done.published))
    st.publish_ms.add(1e3 * (done.published - done.processed))
    # the deadline: one period from the decoded cycle to its results published (docs/daemon.md)
    lat = done.published - arr.mono
    st.latency_ms.add(1e3 * lat)
    st.processing_ms.add(float(timing.get("total", 0.0)))
    st.chain_cpu_ms.add(done.cpu_ms)
    events = [*done.events, *st.stage_deadline.check(time.monotonic(), timing)]
    if lat > st.period:
        st.counters.deadline_misses += 1
        st.miss_marks.append(done.published)
    st.counters.processed += 1
    st.last_record = record
    st.last_cycle_mono = done.published
    st.cycle_done.set()
    st.rate_marks.append(done.published)
    linked = {id(e) for e in f.link}
    for ev in events:
        if id(ev) not in linked:  # link events are already in the protocol
            st.faults_q.put_nowait(ev)
    if st.cfg.daemon.publish_echoes:
        assert st.pubs is not None
        st.pubs.put("echoes", {**echoes_record(f.cycle), **f.head})
    if not st.notifier.ready_sent:
        st.notifier.ready("first cycle processed")
        log.info("first cycle processed", extra={"seq": f.cycle.seq})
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


def echoes_record(cycle: Cycle) -> dict[str, Any]:
    """The recorded-cycle JSON object of ``cycle`` (the same as
    :func:`sonard.cycles.jsonl.cycle_to_dict`), built from whole-array ``tolist`` calls: this
    runs on the event loop every cycle, beside the pipeline thread."""
    out: dict[str, Any] = {"seq": cycle.seq, "t": cycle.t}
    if cycle.odom is not None:
        out["odom"] = {"x_m": cycle.odom.x, "y_m": cycle.odom.y, "theta_rad": cycle.odom.theta}
    out["sensor_ok"] = np.asarray(cycle.sensor_ok, dtype=np.bool_).tolist()
    out["echoes"] = [
        [a, b, row[:n]]
        for a, b, row, n in zip(
            np.asarray(cycle.tx).tolist(),
            np.asarray(cycle.rx).tolist(),
            np.asarray(cycle.tof_us, dtype=np.float64).tolist(),
            cycle.n_echoes.tolist(),
            strict=True,
        )
    ]
    if cycle.laser is not None:
        out["laser"] = {
            "angle_min_rad": cycle.laser.angle_min,
            "angle_increment_rad": cycle.laser.angle_increment,
            "ranges_m": [
                v if math.isfinite(v) else None
                for v in np.asarray(cycle.laser.ranges, dtype=np.float64).tolist()
            ],
        }
    return out
