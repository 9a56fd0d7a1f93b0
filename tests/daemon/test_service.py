"""The daemon in-process on a real pty and real Zenoh: publication, faults, queries, inputs."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import sqlite3
import tty
from pathlib import Path
from typing import Any

import pytest

from sonard.acquisition.frame import encode_frame
from sonard.bus.keys import Keys
from sonard.bus.pubsub import Subscription, query_json
from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig
from sonard.config.load import parse_config
from sonard.config.model import SonardConfig
from sonard.cycles.model import SUPPLY_OK, Cycle
from sonard.daemon.notify import Notifier
from sonard.daemon.service import Daemon


def make_cfg(tmp_path: Path, port: int, tty_path: str, **daemon: object) -> SonardConfig:
    return parse_config(
        {
            "daemon": {
                "fault_db": str(tmp_path / "faults.sqlite3"),
                "robot_id": "t",
                "status_period_s": 0.2,
                **daemon,
            },
            "serial": {"port": tty_path},
            "zenoh": {"listen": [f"tcp/127.0.0.1:{port}"]},
            "acquisition": {"link_lost_s": 5.0},
        }
    )


def frame(seq: int, flags: int = SUPPLY_OK) -> bytes:
    echoes = [(i, i, [5830.0 + 10.0 * i]) for i in range(24)]
    return encode_frame(
        Cycle.from_echo_lists(seq, 0.0, echoes, 24, board_time_us=seq * 250_000, flags=flags)
    )


class Pty:
    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def pty_pair():  # type: ignore[no-untyped-def]
    p = Pty()
    yield p
    p.close()


async def matched_publisher(session: Any, key: str) -> Any:
    """A publisher on ``key`` once the daemon's subscriber matches it: a put before Zenoh has
    the route is dropped."""
    pub = session.declare_publisher(key)
    for _ in range(200):
        if pub.matching_status.matching:
            return pub
        await asyncio.sleep(0.05)
    raise AssertionError(f"no subscriber matched {key} in 10 s")


async def start(
    cfg: SonardConfig, notifier: Notifier | None = None
) -> tuple[Daemon, asyncio.Task[int]]:
    d = Daemon(cfg, install_signals=False, notifier=notifier)
    task = asyncio.create_task(d.run())
    await asyncio.wait_for(d.started.wait(), 10)
    for _ in range(100):
        assert d.source is not None
        if d.source.state.status == "connected":
            break
        await asyncio.sleep(0.05)
    return d, task


async def test_cycles_published_in_order_with_status_and_notify(
    tmp_path: Path, port: int, pty_pair: Pty
) -> None:
    notify_path = str(tmp_path / "notify")
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    srv.bind(notify_path)
    srv.setblocking(False)
    msgs: list[str] = []

    async def drain() -> None:  # the datagram queue is short: read as systemd would
        while True:
            msgs.append((await asyncio.get_running_loop().sock_recv(srv, 4096)).decode())

    drainer = asyncio.create_task(drain())
    cfg = make_cfg(tmp_path, port, pty_pair.path)
    d, task = await start(cfg, Notifier({"NOTIFY_SOCKET": notify_path, "WATCHDOG_USEC": "1"}))
    client = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    keys = Keys("t")
    try:
        async with Subscription(client, keys.all) as sub:
            await asyncio.sleep(0.5)
            for seq in range(20):
                os.write(pty_pair.master, frame(seq))
                await asyncio.sleep(0.02)  # 50 Hz: faster than the nominal rate
            got: dict[str, list[dict[str, object]]] = {}
            deadline = asyncio.get_running_loop().time() + 5
            while len(got.get("pose", [])) < 20 and asyncio.get_running_loop().time() < deadline:
                r = await sub.get(5.0)
                got.setdefault(keys.name_of(r.key), []).append(r.json())
            await asyncio.sleep(0.4)
            while True:
                try:
                    r = await sub.get(0.05)
                except TimeoutError:
                    break
                got.setdefault(keys.name_of(r.key), []).append(r.json())
        for name in ("pose", "lines", "confidence", "echoes"):
            assert [m["seq"] for m in got[name]] == list(range(20)), name
        conf = got["confidence"][0]["confidence"]
        # which sensors the assessor can judge is its business (docs/faults.md): here only
        # that the verdict comes with the cycle, over the ring's sensors
        assert set(conf["unassessed"]) | set(conf["faulty"]) <= set(range(24))
        assert got["echoes"][3]["echoes"][0] == [0, 0, [5830.0]]
        st = got["status"][-1]
        assert st["cycles"]["processed"] == 20
        assert st["cycles"]["dropped"] == 0
        assert st["latency_ms"]["p99"] is not None
        assert st["localization"]["mode"] == "coupled_slam"  # no prior map
        cal = st["localization"]["odom_calibration"]
        assert set(cal) == {"trans_scale", "rot_scale", "heading_drift_rad_per_m"}
        assert all(abs(v) < 0.5 for v in cal.values())
        sent = [m for m in msgs if not m.startswith("STATUS=")]
        ready = [k for k, m in enumerate(sent) if m.startswith("READY=1")]
        assert len(ready) == 1
        assert (
            sent.count("WATCHDOG=1") >= 20
        )  # per processed cycle (and while idle)  # once per processed cycle
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 3) == 0
        client.close()
        drainer.cancel()
        srv.close()


async def test_backpressure_drops_oldest_and_counts(
    tmp_path: Path, port: int, pty_pair: Pty
) -> None:
    cfg = make_cfg(tmp_path, port, pty_pair.path, max_pending_cycles=2)
    d, task = await start(cfg)
    try:
        d._executor.submit(__import__("time").sleep, 1.0)  # the pipeline is stuck for 1 s
        for seq in range(10):
            os.write(pty_pair.master, frame(seq))
        await asyncio.sleep(1.6)
        assert d.counters.received == 10
        # the cycle taken before the stall, then only the newest two that waited
        assert d.counters.processed in (2, 3)
        assert d.counters.dropped_backlog == 10 - d.counters.processed
        assert d._last_record is not None
        assert d._last_record["seq"] == 9
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 3) == 0


async def test_faults_logged_published_and_queryable(
    tmp_path: Path, port: int, pty_pair: Pty
) -> None:
    cfg = make_cfg(tmp_path, port, pty_pair.path)
    d, task = await start(cfg)
    client = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    keys = Keys("t")
    try:
        async with Subscription(client, keys.all) as sub:
            await asyncio.sleep(0.5)
            for seq in range(4):
                os.write(pty_pair.master, frame(seq, flags=0))  # supply voltage missing
                await asyncio.sleep(0.05)
            for seq in range(4, 8):
                os.write(pty_pair.master, frame(seq))
                await asyncio.sleep(0.05)
            faults, stops = [], []
            deadline = asyncio.get_running_loop().time() + 5
            while len(faults) < 2 and asyncio.get_running_loop().time() < deadline:
                r = await sub.get(5.0)
                name = keys.name_of(r.key)
                if name == "faults":
                    faults.append(r.json())
                elif name == "safety/stop":
                    stops.append(r.json())
        faults = [f for f in faults if f["kind"] != "link_lost"]
        assert [(f["severity"], f["kind"]) for f in faults] == [
            ("critical", "supply_voltage"),
            ("cleared", "supply_voltage"),
        ]
        assert stops[0]["reason"].startswith("supply_voltage")
        # committed before published
        con = sqlite3.connect(cfg.daemon.fault_db)
        rows = con.execute("SELECT id, severity, kind FROM faults ORDER BY id").fetchall()
        assert [(r[1], r[2]) for r in rows] == [
            ("critical", "supply_voltage"),
            ("cleared", "supply_voltage"),
        ]
        assert faults[0]["id"] == rows[0][0]
        hist = await asyncio.to_thread(query_json, client, keys.faults + "?severity=critical")
        assert [h["kind"] for h in hist[0]] == ["supply_voltage"]
        reset = await asyncio.to_thread(
            query_json, client, keys.pose_reset + "?x_m=1.5;y_m=-2;theta_rad=0.5"
        )
        assert reset == [{"ok": True, "pose": {"x_m": 1.5, "y_m": -2.0, "theta_rad": 0.5}}]
        # no pose: relocalise, which needs a prior map (this daemon builds its own)
        again = await asyncio.to_thread(query_json, client, keys.pose_reset)
        assert "no prior map" in again[0]["error"]
        m = await asyncio.to_thread(query_json, client, keys.map)
        assert m[0]["frame"] == "world"
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 3) == 0
        client.close()


async def test_bad_input_payloads_counted_never_fatal(
    tmp_path: Path, port: int, pty_pair: Pty
) -> None:
    cfg = make_cfg(tmp_path, port, pty_pair.path)
    d, task = await start(cfg)
    client = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    keys = Keys("t")
    try:
        odom = await matched_publisher(client, keys.odom)
        laser = await matched_publisher(client, keys.laser)
        odom.put(b"garbage")
        odom.put(json.dumps({"t": 1, "x_m": "a", "y_m": 0, "theta_rad": 0}).encode())
        laser.put(b'{"t": 1}')
        odom.put(json.dumps({"t": 1, "x_m": 1.0, "y_m": 0, "theta_rad": 0}).encode())
        await asyncio.sleep(0.5)
        assert d.validator.rejected == {"odom": 2, "laser": 1}
        assert d.validator.accepted["odom"] == 1
        assert d._odom is not None
        assert not task.done()
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 3) == 0
        client.close()


async def test_zenoh_port_in_use_is_an_environmental_error(
    tmp_path: Path, port: int, pty_pair: Pty
) -> None:
    from sonard.errors import EnvironmentalError

    blocker = open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    try:
        with pytest.raises(EnvironmentalError, match="in use"):
            await Daemon(make_cfg(tmp_path, port, pty_pair.path), install_signals=False).run()
    finally:
        blocker.close()


async def test_hung_pipeline_starves_the_watchdog(tmp_path: Path, port: int, pty_pair: Pty) -> None:
    notify_path = str(tmp_path / "notify")
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    srv.bind(notify_path)
    srv.setblocking(False)
    cfg = make_cfg(tmp_path, port, pty_pair.path, cycle_period_s=0.05)
    d, task = await start(cfg, Notifier({"NOTIFY_SOCKET": notify_path, "WATCHDOG_USEC": "1"}))
    loop = asyncio.get_running_loop()

    def pings(wait_s: float) -> int:
        n = 0
        end = loop.time() + wait_s
        while loop.time() < end:
            try:
                n += srv.recv(4096) == b"WATCHDOG=1"
            except BlockingIOError:
                __import__("time").sleep(0.01)
        return n

    try:
        assert await asyncio.to_thread(pings, 0.3) > 0  # idle and healthy: fed
        d._executor.submit(__import__("time").sleep, 1.5)  # the pipeline hangs
        os.write(pty_pair.master, frame(0))
        await asyncio.sleep(0.3)  # the loop is now waiting for the stuck pipeline
        await asyncio.to_thread(pings, 0.1)  # discard what was queued before
        assert await asyncio.to_thread(pings, 0.6) == 0
        await asyncio.sleep(1.0)
        assert await asyncio.to_thread(pings, 0.3) > 0  # back
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 3) == 0
        srv.close()
