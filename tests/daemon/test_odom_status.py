"""Missing odometry is said in ``status`` (WARN with its reason) and goes away when it comes."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

from sonard.bus.keys import Keys
from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig
from sonard.config.load import parse_config
from sonard.daemon.service import Daemon
from sonard.daemon.status import status
from sonard.emulator import BoardEmulator
from sonard.geometry.pose import Pose2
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


async def test_the_embedded_emulators_cycles_get_their_own_odometry(tmp_path: Path,
                                                                     port: int) -> None:
    # the emulator's odometry goes into the history in the loop step that writes its frame:
    # through Zenoh alone it often arrived after the reader took the frame (one cycle of lag)
    cfg = parse_config({
        "daemon": {"fault_db": str(tmp_path / "f.db"), "robot_id": "t", "cycle_period_s": 0.1},
        "serial": {"port": "emulator"},
        "zenoh": {"listen": [f"tcp/127.0.0.1:{port}"]},
    })
    d = Daemon(cfg, install_signals=False)
    task = asyncio.create_task(d.run())
    await asyncio.wait_for(d.started.wait(), 20)
    proc = d.st.processor
    assert proc is not None
    seen: list[tuple[int, Pose2 | None]] = []
    real = proc.process

    def process(cycle, odom=None, link_events=(), now=None):  # type: ignore[no-untyped-def]
        seen.append((cycle.seq, odom))
        return real(cycle, odom, link_events, now)

    proc.process = process  # type: ignore[method-assign]
    try:
        for _ in range(200):
            if len(seen) >= 20:
                break
            await asyncio.sleep(0.05)
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 10) == 0
    emu = BoardEmulator(cfg, cfg.sim.scenario, cfg.sim.noise, None, cfg.sim.seed)
    truth = {}
    for _ in range(max(s for s, _ in seen) + 1):
        ec = emu.next()
        truth[ec.cycle.seq] = ec.odom
    moving = [(s, o) for s, o in seen if s > 0 and truth[s] != truth[s - 1]]
    assert len(moving) >= 10
    own = [s for s, o in moving if o is not None and o == truth[s]]
    assert len(own) >= 0.9 * len(moving), (len(own), len(moving))
