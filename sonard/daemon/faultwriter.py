"""The fault protocol task: commit each event to SQLite (acknowledged = durable), then publish
it on ``faults``; a critical one also on ``safety/stop``."""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import time

from sonard.daemon.state import DaemonState
from sonard.faults.events import FaultEvent

log = logging.getLogger("sonard.daemon")


def stamp(ev: FaultEvent) -> FaultEvent:
    """Wall-clock time for the protocol; producers use the monotonic clock for their logic."""
    return dataclasses.replace(ev, t=time.time(), evidence={**ev.evidence, "t_mono": ev.t})


def record_fault(st: DaemonState, ev: FaultEvent) -> None:
    """Synchronous commit then publish (the shutdown flush)."""
    assert st.faultlog is not None
    ev = st.faultlog.with_clears(stamp(ev))
    try:
        entry_id = st.faultlog.append(ev)
    except Exception as e:  # noqa: BLE001 - the protocol must not stop the service
        st.counters.errors += 1
        log.error("fault protocol write failed: %s", e)
        entry_id = -1
    publish_fault(st, entry_id, ev)


def publish_fault(st: DaemonState, entry_id: int, ev: FaultEvent) -> None:
    assert st.pubs is not None
    st.counters.fault_entries += 1
    key = (ev.kind, tuple(ev.sensors))
    if ev.severity == "cleared":
        st.active.pop(key, None)
    else:
        st.active[key] = ev
    rec = ev.as_record()
    rec["id"] = entry_id
    st.pubs.put("faults", rec)
    # a critical entry (link lost, blind sector, supply voltage: a safety stop) is an error
    lvl = {"critical": logging.ERROR, "cleared": logging.INFO}.get(ev.severity, logging.WARNING)
    log.log(
        lvl,
        f"fault {ev.severity}: {ev.kind}: {ev.message}",
        extra={"fault_id": entry_id, "sensors": ",".join(map(str, ev.sensors))},
    )
    if ev.severity == "critical":
        st.counters.safety_stops += 1
        st.pubs.put(
            "safety/stop",
            {
                "t": ev.t,
                "reason": f"{ev.kind}: {ev.message}",
                "kind": ev.kind,
                "sensors": list(ev.sensors),
                "fault_id": entry_id,
            },
        )


async def fault_writer(st: DaemonState) -> None:
    assert st.faultlog is not None
    while True:
        ev = stamp(await st.faults_q.get())
        try:
            ev = await asyncio.to_thread(st.faultlog.with_clears, ev)
            entry_id = await asyncio.to_thread(st.faultlog.append, ev)
        except Exception as e:  # noqa: BLE001
            st.counters.errors += 1
            log.error("fault protocol write failed: %s", e)
            entry_id = -1
        publish_fault(st, entry_id, ev)


def flush_faults(st: DaemonState) -> None:
    """On shutdown: everything queued is committed and published."""
    while not st.faults_q.empty():
        record_fault(st, st.faults_q.get_nowait())
