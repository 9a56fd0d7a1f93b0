"""End to end in the daemon: ``sonard run`` as a subprocess (embedded emulator with three
adjacent dead sensors, prior map), a real Zenoh session on loopback, the SQLite protocol.

The dead sensors are found by the perceptual assessment (their board bits say ok), each is a
``dead`` warning; together they form a blind sector wider than ``faults.blind_sector_max``
(2): a critical ``blind_sector`` entry, committed to SQLite, and ``safety/stop`` on Zenoh.
"""

from __future__ import annotations

import asyncio
import json
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from sonard.bus.keys import Keys
from sonard.bus.pubsub import Subscription
from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig
from sonard.sim.scenarios import load_scenario
from tests.conftest import free_tcp_port

pytestmark = pytest.mark.timeout(120)


async def test_blind_sector_is_critical_end_to_end(tmp_path: Path, port: int) -> None:
    db = tmp_path / "faults.sqlite3"
    scen = load_scenario("office")
    map_file = tmp_path / "office.json"
    map_file.write_text(
        json.dumps({"frame": "world", "segments": [
            {"p1": list(s.p1), "p2": list(s.p2), "reflectivity": s.reflectivity,
             "laser_visible": s.laser_visible, "sonar_visible": s.sonar_visible}
            for s in scen.map.segments
        ]})
    )
    here = free_tcp_port()  # this test's session listens; the daemon connects to it
    cfg_file = tmp_path / "sonard.toml"
    cfg_file.write_text(
        f"""
[daemon]
robot_id = "bs"
fault_db = "{db}"
cycle_period_s = 0.1
status_period_s = 0.5
prior_map = "{map_file}"
[serial]
port = "emulator"
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
connect = ["tcp/127.0.0.1:{here}"]
[sim]
scenario = "office"
path = "static"
faults = ["23:dead", "0:dead", "1:dead"]
"""
    )
    keys = Keys("bs")
    # subscribed before the daemon starts: the first cycles' entries are not missed
    client = open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{here}"], connect=[]))
    sub = Subscription(client, keys.all, maxsize=10_000)
    await sub.__aenter__()
    proc = subprocess.Popen(  # noqa: ASYNC220 - Popen returns at once
        [sys.executable, "-m", "sonard", "run", "--config", str(cfg_file)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        got: dict[str, list[dict[str, Any]]] = {}
        end = time.monotonic() + 40.0
        while time.monotonic() < end and not (got.get("safety/stop") and got.get("confidence")):
            try:
                r = await sub.get(max(0.05, end - time.monotonic()))
            except TimeoutError:
                break
            got.setdefault(keys.name_of(r.key), []).append(r.json())
        assert got.get("safety/stop"), (got.get("faults"), proc.poll())
        stop = got["safety/stop"][0]
        assert stop["kind"] == "blind_sector"
        assert sorted(stop["sensors"]) == [0, 1, 23]
        faults = got.get("faults", [])
        dead = {f["sensors"][0] for f in faults if f["kind"] == "dead"}
        assert dead == {0, 1, 23}
        assert all(f["severity"] == "warning" for f in faults if f["kind"] == "dead")
        conf = got["confidence"][-1]["confidence"]
        assert {0, 1, 23} <= set(conf["faulty"])
        assert conf["model"] == "map"
        assert len(conf["simulation"]) == 24
        # no other sensor was declared (no false alarm next to the sector)
        others = {s for f in faults if f["kind"] != "blind_sector" for s in f["sensors"]}
        assert others == {0, 1, 23}
        # committed to SQLite before it was published
        con = sqlite3.connect(db)
        rows = con.execute("SELECT id, severity, kind, sensors FROM faults ORDER BY id").fetchall()
        con.close()
        crit = [r for r in rows if r[2] == "blind_sector"]
        assert crit
        assert crit[0][1] == "critical"
        assert sorted(json.loads(crit[0][3])) == [0, 1, 23]
        assert stop["fault_id"] == crit[0][0]
        # (a loaded machine may add the daemon's own stage_overrun: timing, not a sensor)
        assert {r[2] for r in rows if r[2] not in ("blind_sector", "stage_overrun")} == {"dead"}
        proc.send_signal(signal.SIGTERM)
        assert await asyncio.to_thread(proc.wait, 5) == 0
    finally:
        await sub.__aexit__(None, None, None)
        client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
