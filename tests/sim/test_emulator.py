"""The DSP board emulator: frames decode with the acquisition decoder, pty round trip, CLI."""

from __future__ import annotations

import asyncio
import json
import os
import select
import subprocess
import sys
import time
import tty
from pathlib import Path

import numpy as np
import pytest
import zenoh

from sonard.acquisition.frame import FrameDecoder
from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.emulator import BoardEmulator, EmulatedCycle, open_pty, stream
from sonard.sim.faults import FaultSet


@pytest.fixture
def cfg(xr4000_config: Path) -> SonardConfig:
    return load_config(xr4000_config)


def same_cycle(got: Cycle, sent: Cycle) -> None:
    assert got.seq == sent.seq % 65536
    assert np.array_equal(got.tx, sent.tx)
    assert np.array_equal(got.rx, sent.rx)
    assert np.array_equal(got.n_echoes, sent.n_echoes)
    np.testing.assert_allclose(
        np.nan_to_num(got.tof_us), np.nan_to_num(np.rint(sent.tof_us)), atol=0.0
    )
    assert np.array_equal(got.sensor_ok, sent.sensor_ok)


def test_frames_decode(cfg: SonardConfig) -> None:
    emu = BoardEmulator(cfg, "office", noise=True, faults=FaultSet.parse(["4:disconnected"], 24))
    dec = FrameDecoder()
    for _ in range(8):
        ec = emu.next()
        assert ec.frame == ec.clean_frame
        got = dec.feed(ec.frame)
        assert len(got) == 1
        same_cycle(got[0], ec.cycle)
        assert not got[0].sensor_ok[4]
        assert got[0].board_time_us == round(ec.cycle.t * 1e6)
    assert dec.counters.rejected == 0


def test_link_faults_are_seen_by_the_decoder(cfg: SonardConfig) -> None:
    faults = FaultSet.parse(["link:crc:0.3", "link:garbage:0.3", "link:drop:0.2"])
    emu = BoardEmulator(cfg, "office", noise=False, faults=faults, seed=5)
    dec = FrameDecoder()
    decoded = dropped = 0
    n = 60
    for _ in range(n):
        ec = emu.next()
        dropped += ec.frame == b""
        decoded += len(dec.feed(ec.frame))
    decoded += len(dec.flush())
    c = dec.counters
    assert dropped > 0
    assert c.crc > 0
    assert c.garbage_bytes > 0
    assert decoded + dropped + c.rejected == n  # every corrupted frame is rejected


async def test_pty_round_trip(cfg: SonardConfig) -> None:
    emu = BoardEmulator(cfg, "corridor", noise=True, path="drive")
    master, slave, path = open_pty()
    reader = os.open(path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(reader)
    sent: list[EmulatedCycle] = []
    stop = asyncio.Event()
    dec = FrameDecoder()
    got: list[Cycle] = []
    loop = asyncio.get_running_loop()

    def readable() -> None:
        try:
            got.extend(dec.feed(os.read(reader, 65536)))
        except BlockingIOError:
            pass
        if len(got) >= 10:
            stop.set()

    loop.add_reader(reader, readable)
    try:
        st = await asyncio.wait_for(stream(emu, master, 50.0, stop, sent.append), timeout=10)
    finally:
        loop.remove_reader(reader)
        os.close(reader)
        os.close(slave)
        os.close(master)
    assert st.frames_sent >= 10
    assert len(got) >= 10
    for g, s in zip(got, sent, strict=False):
        same_cycle(g, s.cycle)
    assert dec.counters.rejected == 0
    # the robot moved and odometry followed
    assert sent[-1].truth.x > sent[0].truth.x
    assert sent[-1].odom.x > sent[0].odom.x


async def test_stream_never_blocks_without_a_reader(cfg: SonardConfig) -> None:
    emu = BoardEmulator(cfg, "office", noise=False)
    master, slave, _ = open_pty()
    stop = asyncio.Event()
    ticks = 0

    async def ticker() -> None:
        nonlocal ticks
        while not stop.is_set():
            ticks += 1
            await asyncio.sleep(0.005)

    t = asyncio.create_task(ticker())
    try:
        st = await asyncio.wait_for(
            stream(emu, master, 400.0, stop, max_cycles=300), timeout=20
        )
    finally:
        stop.set()
        await t
        os.close(slave)
        os.close(master)
    assert st.cycles == 300
    assert st.frames_dropped > 0  # the pty buffer filled up: frames dropped, loop alive
    assert ticks > 20


def _read_frames(path: str, want: int, timeout: float) -> list[Cycle]:
    fd = os.open(path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd)
    dec = FrameDecoder()
    got: list[Cycle] = []
    end = time.monotonic() + timeout
    try:
        while len(got) < want and time.monotonic() < end:
            r, _, _ = select.select([fd], [], [], 0.2)
            if r:
                try:
                    got.extend(dec.feed(os.read(fd, 65536)))
                except (BlockingIOError, OSError):
                    break
    finally:
        os.close(fd)
    return got


def test_emulate_command_pty_and_zenoh_odometry(xr4000_config: Path, port: int) -> None:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("connect/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    odom: list[dict[str, float]] = []
    laser: list[dict[str, object]] = []
    sub = session.declare_subscriber(
        "sonard/robot/odom", lambda s: odom.append(json.loads(s.payload.to_bytes()))
    )
    sub2 = session.declare_subscriber(
        "sonard/robot/laser", lambda s: laser.append(json.loads(s.payload.to_bytes()))
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "sonard", "emulate", "--config", str(xr4000_config),
         "--scenario", "office", "--rate", "20", "--pty", "--cycles", "60", "--laser",
         "--zenoh-connect", f"tcp/127.0.0.1:{port}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        got = _read_frames(path, 5, 15.0)
        assert len(got) >= 5
        assert all(g.path_count == 168 for g in got)
        proc.wait(timeout=20)
        assert proc.returncode == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        sub.undeclare()
        sub2.undeclare()
        session.close()
    assert len(odom) > 5
    assert set(odom[0]) == {"t", "x_m", "y_m", "theta_rad"}
    assert len(laser) > 5
    assert len(laser[0]["ranges_m"]) == 720  # type: ignore[arg-type]


def test_emulate_command_without_zenoh_and_bad_fault(xr4000_config: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "sonard", "emulate", "--config", str(xr4000_config),
         "--scenario", "rectangle", "--rate", "50", "--cycles", "5", "--no-zenoh"],
        capture_output=True, text=True, timeout=30,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("/dev/")
    assert "5 cycles" in proc.stderr
    bad = subprocess.run(
        [sys.executable, "-m", "sonard", "emulate", "--fault", "link:melt", "--no-zenoh"],
        capture_output=True, text=True, timeout=30,
    )
    assert bad.returncode == 2
    assert "melt" in bad.stderr


async def test_link_disconnect_silences_the_stream(cfg: SonardConfig) -> None:
    emu = BoardEmulator(cfg, "office", noise=False, faults=FaultSet.parse(["link:disconnect:5"]))
    master, slave, _ = open_pty()
    try:
        st = await stream(emu, master, 200.0, asyncio.Event(), max_cycles=20)
    finally:
        os.close(slave)
        os.close(master)
    assert st.frames_sent == 4  # frames 1-4, then 2 s of silence (longer than the run)
    assert st.silent_cycles == 16
