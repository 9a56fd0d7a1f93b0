"""Bounded work per input in the daemon (issue 17), in-process on a real pty and real Zenoh:
a 40,000-point laser message is rejected, counted and costs the cycles around it less than a
cycle period; a stage over the cycle deadline is a warning naming the stage; a pipeline stuck
longer than the watchdog allows is a critical fault-protocol entry before the restart."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import sqlite3
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import sonard.pipeline
from sonard.bus.keys import Keys
from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig
from sonard.daemon.deadline import StageDeadline
from sonard.daemon.notify import Notifier
from tests.daemon.test_service import Pty, frame, make_cfg, pty_pair, start

__all__ = ["pty_pair"]  # the fixture, re-used


def rows(db: str, kind: str) -> list[tuple[str, str]]:
    con = sqlite3.connect(db)
    try:
        return [
            (r[0], r[1])
            for r in con.execute("SELECT severity, message FROM faults WHERE kind = ?", (kind,))
        ]
    finally:
        con.close()


async def feed(pty: Pty, n: int, period: float, first: int = 0) -> None:
    for seq in range(first, first + n):
        os.write(pty.master, frame(seq))
        await asyncio.sleep(period)


async def test_40000_point_laser_message_is_rejected_and_costs_less_than_a_cycle(
    tmp_path: Path, port: int, pty_pair: Pty
) -> None:
    cfg = make_cfg(tmp_path, port, pty_pair.path)
    cfg = cfg.model_copy(update={"extraction": cfg.extraction.model_copy(
        update={"methods": ["psc", "tr", "laser"]})})
    period = cfg.daemon.cycle_period_s
    d, task = await start(cfg)
    client = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    keys = Keys("t")
    st = d.st
    try:
        await feed(pty_pair, 8, period)
        before = st.counters.processed
        assert before >= 4
        # a publisher the daemon's laser subscriber matches: a put before Zenoh has the
        # route is dropped (one of the two was, now and then, under load)
        pub = client.declare_publisher(keys.laser)
        for _ in range(200):
            if pub.matching_status.matching:
                break
            await asyncio.sleep(0.05)
        assert pub.matching_status.matching
        # ranges alternating 0 and 10^6 m (the probe), and a plausible 0..10 m one
        for far in (1e6, 10.0):
            scan = {"t": time.time(), "angle_min_rad": -3.14159,
                    "angle_increment_rad": 2 * 3.14159 / 40_000,
                    "ranges_m": [0.0 if k % 2 else far for k in range(40_000)]}
            pub.put(json.dumps(scan).encode())
        t_sent = time.monotonic()
        n_lat = len(st.latency_ms._d)
        await feed(pty_pair, 8, period, first=8)
        await asyncio.sleep(0.5)
        assert st.validator.rejected["laser"] == 2
        assert st.validator.kinds["laser.ranges_m"] == 2
        assert st.validator.accepted["laser"] == 0
        assert st.laser is None  # never handed to the pipeline
        assert st.counters.processed - before >= 6  # the cycles kept coming
        around = list(st.latency_ms._d)[n_lat - 2:]  # the cycles just before and after it
        assert around
        assert max(around) < 1e3 * period, around
        assert st.counters.deadline_misses == 0
        assert time.monotonic() - t_sent < 10
        assert rows(cfg.daemon.fault_db, "stage_overrun") == []
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 5) == 0
        client.close()


def slow_once(
    monkeypatch: pytest.MonkeyPatch, seconds: float, on_call: int = 3
) -> list[float]:
    """The pipeline's extraction takes ``seconds`` longer on its ``on_call``-th call."""
    real: Callable[..., Any] = sonard.pipeline.extract
    calls: list[float] = []

    def extract(*a: Any, **kw: Any) -> Any:
        calls.append(time.monotonic())
        if len(calls) == on_call:
            time.sleep(seconds)
        return real(*a, **kw)

    monkeypatch.setattr(sonard.pipeline, "extract", extract)
    return calls


async def test_stage_over_the_cycle_deadline_is_a_warning_naming_the_stage(
    tmp_path: Path, port: int, pty_pair: Pty, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = make_cfg(tmp_path, port, pty_pair.path)
    d, task = await start(cfg)
    slow_once(monkeypatch, 0.4)  # > the 0.25 s period
    try:
        await feed(pty_pair, 8, cfg.daemon.cycle_period_s)
        for _ in range(40):
            if rows(cfg.daemon.fault_db, "stage_overrun"):
                break
            await asyncio.sleep(0.1)
        got = rows(cfg.daemon.fault_db, "stage_overrun")
        assert len(got) == 1, got
        assert got[0][0] == "warning"
        assert "stage extract" in got[0][1]
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 5) == 0


async def test_stuck_pipeline_is_a_critical_entry_before_the_watchdog_expires(
    tmp_path: Path, port: int, pty_pair: Pty, monkeypatch: pytest.MonkeyPatch
) -> None:
    notify_path = str(tmp_path / "notify")
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    srv.bind(notify_path)
    srv.setblocking(False)
    cfg = make_cfg(tmp_path, port, pty_pair.path)
    # a 4 s watchdog: systemd would kill 4 s after the last ping; stuck = 1 s in one cycle
    d, task = await start(cfg, Notifier({"NOTIFY_SOCKET": notify_path, "WATCHDOG_USEC": "4000000"}))
    calls = slow_once(monkeypatch, 3.0)
    try:
        await feed(pty_pair, 3, cfg.daemon.cycle_period_s)
        for _ in range(60):
            if len(calls) >= 3 and rows(cfg.daemon.fault_db, "pipeline_stuck"):
                break
            await asyncio.sleep(0.05)
        seen = time.monotonic()
        got = rows(cfg.daemon.fault_db, "pipeline_stuck")
        assert got, "no pipeline_stuck entry"
        assert got[0][0] == "critical"
        assert "stage extract" in got[0][1]
        hang = calls[2]
        assert seen - hang < 2.0  # committed well before the watchdog (≥ 2 s after the hang)
        assert d.st.counters.safety_stops >= 1
        await asyncio.sleep(3.0)  # the cycle ends: cleared
        assert [s for s, _ in rows(cfg.daemon.fault_db, "pipeline_stuck")] == [
            "critical", "cleared",
        ]
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 5) == 0
        srv.close()


def test_stage_deadline_warns_once_per_stage_and_clears() -> None:
    sd = StageDeadline(0.1, clear_after=3)
    assert sd.check(0.0, {"extract": 50.0, "ekf": 1.0, "total": 200.0}) == []
    ev = sd.check(1.0, {"extract": 150.0, "ekf": 1.0})
    assert [(e.severity, e.kind) for e in ev] == [("warning", "stage_overrun")]
    assert "stage extract" in ev[0].message
    assert sd.check(2.0, {"extract": 150.0}) == []  # still active: no flood
    ev = sd.check(3.0, {"extract": 150.0, "map": 120.0})
    assert len(ev) == 1
    assert "stage map" in ev[0].message
    assert sd.check(4.0, {"extract": 1.0}) == []
    assert sd.check(5.0, {"extract": 1.0}) == []
    ev = sd.check(6.0, {"extract": 1.0})
    assert [e.severity for e in ev] == ["cleared"]
