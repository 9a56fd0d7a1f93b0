"""Missing odometry is said in ``status`` (WARN with its reason) and goes away when it comes."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

from sonard.bus.keys import Keys
from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig
from sonard.daemon.status import status
from tests.daemon.test_service import Pty, frame, make_cfg, pty_pair, start

__all__ = ["pty_pair"]  # the fixture, re-used


async def test_no_odometry_is_a_warning_until_it_arrives(
    tmp_path: Path, port: int, pty_pair: Pty
) -> None:
    d, task = await start(make_cfg(tmp_path, port, pty_pair.path))
    client = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    keys = Keys("t")
    try:
        for seq in range(4):
            os.write(pty_pair.master, frame(seq))
            await asyncio.sleep(0.05)
        for _ in range(100):
            if d.st.counters.processed >= 4:
                break
            await asyncio.sleep(0.05)
        rec = status(d.st, d.source)
        assert rec["level"] in ("WARN", "ERROR")
        assert f"no odometry received on {keys.odom}" in rec["reasons"]

        pub = client.declare_publisher(keys.odom)
        for _ in range(200):
            if pub.matching_status.matching:
                break
            await asyncio.sleep(0.05)
        for k in range(100):
            pub.put(f'{{"t": {k * 0.05}, "x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}}')
            await asyncio.sleep(0.05)
            if d.st.odom_history.newest_mono is not None:
                break
        rec = status(d.st, d.source)
        assert not [r for r in rec["reasons"] if r.startswith("no odometry")], rec["reasons"]
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 5) == 0
        client.close()
