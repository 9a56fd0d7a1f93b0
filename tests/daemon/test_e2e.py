"""End to end: ``sonard run`` as a subprocess on a pty fed by the emulator in this process.

A real Zenoh session here subscribes to lines, pose, confidence, faults and safety/stop and
publishes the emulator's odometry. The emulator is killed (pty closed) and restarted on a new
pty behind the same device symlink, as when the board is unplugged and replugged; the daemon
must reconnect, and the critical ``link_lost`` entry and its clearing must appear on
``faults`` and in SQLite. SIGTERM ends it with status 0 within 2 s.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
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
from sonard.config.load import load_config
from sonard.emulator import BoardEmulator, EmulatedCycle, open_pty, stream

pytestmark = pytest.mark.timeout(120)

PERIOD = 0.1  # 10 Hz keeps the test short; the deadline follows the period


class Board:
    """The emulator streaming on a pty reachable through a stable symlink."""

    def __init__(self, link: Path, cfg: Any, on_cycle: Any) -> None:
        self.link = link
        self.emulator = BoardEmulator(cfg)
        self.on_cycle = on_cycle
        self.task: asyncio.Task[Any] | None = None
        self.fds: tuple[int, int] = (-1, -1)

    def start(self) -> None:
        master, slave, path = open_pty()
        self.fds = (master, slave)
        tmp = self.link.with_suffix(".new")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        tmp.symlink_to(path)
        tmp.replace(self.link)  # atomic re-point: the "replugged" device
        self.stop = asyncio.Event()
        self.task = asyncio.create_task(
            stream(self.emulator, master, 1.0 / PERIOD, self.stop, self.on_cycle)
        )

    async def kill(self) -> None:
        assert self.task is not None
        self.task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self.task
        for fd in self.fds:
            os.close(fd)  # the pty disappears: the reader sees a hangup


async def test_daemon_end_to_end(tmp_path: Path, port: int) -> None:
    db = tmp_path / "faults.sqlite3"
    link = tmp_path / "ttySONAR"
    cfg_file = tmp_path / "sonard.toml"
    cfg_file.write_text(
        f"""
[daemon]
robot_id = "e2e"
fault_db = "{db}"
cycle_period_s = {PERIOD}
status_period_s = 0.5
[serial]
port = "{link}"
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
[acquisition]
link_lost_s = 0.6
reconnect_initial_s = 0.1
reconnect_max_s = 0.3
"""
    )
    cfg = load_config(cfg_file)
    keys = Keys("e2e")
    truth: dict[int, Any] = {}
    client_holder: list[Any] = []

    def on_cycle(ec: EmulatedCycle) -> None:
        truth[ec.cycle.seq] = ec.truth
        if client_holder:
            o = ec.odom
            client_holder[0].put(
                f'{{"t": {ec.cycle.t}, "x_m": {o.x}, "y_m": {o.y}, "theta_rad": {o.theta}}}',
            )

    board = Board(link, cfg, on_cycle)
    err_path = tmp_path / "stderr.log"  # a file: a pipe nobody reads would fill and block it
    with err_path.open("w") as err_file:
        proc = subprocess.Popen(  # noqa: ASYNC220 - Popen returns at once
            [sys.executable, "-m", "sonard", "run", "--config", str(cfg_file)],
            stdout=subprocess.DEVNULL,
            stderr=err_file,
            text=True,
        )

    def err() -> str:
        return err_path.read_text()[-12000:]

    client = None
    try:
        await asyncio.sleep(0.3)
        for _ in range(50):  # the daemon's listener comes up
            try:
                client = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
                break
            except Exception:
                await asyncio.sleep(0.2)
        assert client is not None
        # the odometry goes out on a publisher that the daemon's subscriber matches before the
        # board starts: a put before Zenoh has the route is dropped, and a drive without
        # odometry is another test (tests/pipeline/test_faults_without_odometry.py)
        odom_pub = client.declare_publisher(keys.odom)
        for _ in range(300):
            if odom_pub.matching_status.matching:
                break
            await asyncio.sleep(0.05)
        assert odom_pub.matching_status.matching, err()
        client_holder.append(odom_pub)
        got: dict[str, list[dict[str, Any]]] = {}

        async def collect(sub: Subscription, until: Any, wait_s: float) -> None:
            end = time.monotonic() + wait_s
            while not until() and time.monotonic() < end:
                try:
                    r = await sub.get(max(0.05, end - time.monotonic()))
                except TimeoutError:
                    break
                got.setdefault(keys.name_of(r.key), []).append(r.json())

        async with Subscription(client, keys.all, maxsize=10_000) as sub:
            await asyncio.sleep(0.3)
            board.start()  # the daemon already retries the port: no stale backlog
            # 1) every cycle arrives, in order, on lines, pose and confidence
            await collect(sub, lambda: len(got.get("pose", [])) >= 42, 30.0)
            poses = got.get("pose", [])
            assert len(poses) >= 40, err()
            first = poses[0]["seq"]
            window = range(first, first + 40)
            missing: set[int] | None = None
            for name in ("pose", "lines", "confidence"):
                seqs = [m["seq"] for m in got[name] if m["seq"] in window]
                assert seqs == sorted(set(seqs)), (name, seqs)  # in order, none twice
                gone = set(window) - set(seqs)
                assert missing is None or gone == missing, (name, gone, missing)  # whole cycles
                missing = gone
            if missing:
                # on a loaded machine the daemon may shed a cycle it cannot reach in time:
                # then it is counted in the status (docs/daemon.md), never lost silently
                def counted() -> bool:
                    return any(
                        s["cycles"]["dropped"] >= len(missing or ()) for s in got.get("status", [])
                    )

                await collect(sub, counted, 5.0)
                assert counted(), (sorted(missing), got.get("status", [])[-1:])
            assert "faulty" in got["confidence"][-1]["confidence"]
            # a faultless board: no sensor is declared faulty (no wolf cried)
            named = [f for f in got.get("faults", []) if f.get("sensors")]
            assert not named, named
            assert all(not c["confidence"]["faulty"] for c in got["confidence"]), err()
            # the pose is close to the emulator's truth
            errs = []
            for m in poses[-10:]:
                p, tr = m["pose"], truth[m["seq"]]
                assert p is not None
                errs.append(math.hypot(p["x_m"] - tr.x, p["y_m"] - tr.y))
            assert max(errs) < 0.25, errs

            # 2) the board goes away: critical link_lost, safety/stop
            got.clear()
            await board.kill()

            def lost() -> bool:
                return any(f["kind"] == "link_lost" for f in got.get("faults", [])) and bool(
                    got.get("safety/stop")
                )

            await collect(sub, lost, 10.0)
            assert lost(), got.get("faults")
            crit = [f for f in got["faults"] if f["kind"] == "link_lost"][0]
            assert crit["severity"] == "critical"
            assert got["safety/stop"][0]["reason"].startswith("link_lost")

            # 3) the board comes back on a new pty: reconnect, cleared, cycles flow again
            board.start()

            def back() -> bool:
                f = got.get("faults", [])
                return any(x["kind"] == "link_lost" and x["severity"] == "cleared" for x in f) and (
                    len([p for p in got.get("pose", []) if p["seq"] > 0]) >= 5
                )

            await collect(sub, back, 15.0)
            assert back(), got.get("faults")

        # both entries are durable in SQLite, acknowledged before they were published
        con = sqlite3.connect(db)
        rows = con.execute(
            "SELECT id, severity FROM faults WHERE kind = 'link_lost' ORDER BY id"
        ).fetchall()
        con.close()
        assert [r[1] for r in rows][-2:] == ["critical", "cleared"]
        published = {f["id"] for f in got["faults"]} | {crit["id"]}
        assert {r[0] for r in rows[-2:]} <= published

        # 4) SIGTERM: exit 0 within 2 s
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        code = await asyncio.to_thread(proc.wait, 5)
        took = time.monotonic() - t0
        assert code == 0, err()
        assert took < 2.0, (took, err())
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        with contextlib.suppress(Exception):
            await board.kill()
        if client is not None:
            client.close()
