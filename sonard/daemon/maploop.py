"""The map task: every ``daemon.map_period_s`` consolidate the map in the pipeline thread
while it has no cycle to process, and publish ``map`` when it changed."""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any

from sonard.daemon.state import DaemonState
from sonard.maps.mapfile import map_to_dict


def map_now(st: DaemonState) -> dict[str, Any] | None:
    assert st.processor is not None
    m = st.processor.line_map()
    return None if m is None else map_to_dict(m)


async def map_loop(st: DaemonState) -> None:
    loop = asyncio.get_running_loop()
    every = st.cfg.daemon.map_period_s
    while True:
        await asyncio.sleep(every)
        if st.counters.processed == 0 or st.processor is None or not st.processor.slam:
            continue
        # in a gap between cycles (the last one done, none waiting) so that the map pass does
        # not delay a cycle; a pipeline that never has a gap still gets its map pass after
        # another period
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(st.pipeline_idle.wait(), every)
        snap = await loop.run_in_executor(st.executor, map_now, st)
        if snap is not None and snap != st.map_snapshot:
            st.map_snapshot = snap
            st.map_version += 1
            assert st.pubs is not None
            st.pubs.put("map", snap)
