"""The map task: every ``daemon.map_period_s`` consolidate the map in the pipeline thread,
right after a cycle, and publish ``map`` when it changed."""

from __future__ import annotations

import asyncio
from typing import Any

from sonard.daemon.state import DaemonState
from sonard.maps.mapfile import map_to_dict


def map_now(st: DaemonState) -> dict[str, Any] | None:
    assert st.processor is not None
    m = st.processor.line_map()
    return None if m is None else map_to_dict(m)


async def map_loop(st: DaemonState) -> None:
    loop = asyncio.get_running_loop()
    while True:
        await asyncio.sleep(st.cfg.daemon.map_period_s)
        if st.counters.processed == 0 or st.processor is None or not st.processor.slam:
            continue
        # right after a cycle: the map pass then runs in the gap before the next cycle
        # instead of delaying one that arrives meanwhile
        st.cycle_done.clear()
        await st.cycle_done.wait()
        snap = await loop.run_in_executor(st.executor, map_now, st)
        if snap is not None and snap != st.map_snapshot:
            st.map_snapshot = snap
            st.map_version += 1
            assert st.pubs is not None
            st.pubs.put("map", snap)
