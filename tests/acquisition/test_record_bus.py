"""``sonard record`` also writes the odometry and laser published on Zenoh (real sessions on
loopback, a real pty for the serial port, the recorder as a subprocess)."""

from __future__ import annotations

import asyncio
import json
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig
from sonard.cycles.header import read_header

from .ptydev import PtyDevice
from .test_record_cli import echoes_of, mini_frame


@pytest.fixture
def dev(tmp_path: Path) -> Iterator[PtyDevice]:
    d = PtyDevice(tmp_path / "ttyBUS")
    d.plug()
    yield d
    d.unplug()


def config(tmp_path: Path, dev: PtyDevice, port: int) -> Path:
    cfg = tmp_path / "rec.toml"
    cfg.write_text(
        f'[sensors]\ncount = 24\n[daemon]\nrobot_id = "chair"\ncycle_period_s = 0.25\n'
        f'[serial]\nport = "{dev.path}"\n'
        f'[zenoh]\nmode = "peer"\nlisten = ["tcp/127.0.0.1:{port}"]\nconnect = []\n',
        encoding="utf-8",
    )
    return cfg


async def test_record_writes_odom_and_laser_from_zenoh(
    tmp_path: Path, dev: PtyDevice, port: int
) -> None:
    out = tmp_path / "c.jsonl"
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "sonard", "record", "--config", str(config(tmp_path, dev, port)),
        "--out", str(out), stderr=asyncio.subprocess.PIPE,
    )
    assert proc.stderr is not None
    line = await asyncio.wait_for(proc.stderr.readline(), 30)
    assert b"connected" in line, line
    session = open_session(ZenohConfig(mode="peer", listen=[],
                                       connect=[f"tcp/127.0.0.1:{port}"]))
    try:
        await asyncio.sleep(1.0)  # the peers meet
        scan = {"t": 0.0, "angle_min_rad": -1.0, "angle_increment_rad": 0.5,
                "ranges_m": [1.0, None, 2.5]}
        # cycles 0-2 before any input; then odometry every 20 ms (x grows by 1 cm a sample)
        # and a laser scan with every frame
        await dev.send(b"".join(mini_frame(s, echoes_of(s)) for s in range(3)))
        await asyncio.sleep(0.3)
        session.put("sonard/chair/odom", b"not json")  # rejected, counted
        x = 0.0
        for seq in range(3, 15):
            for _ in range(5):
                x += 0.01
                session.put("sonard/chair/odom",
                            json.dumps({"t": x, "x_m": x, "y_m": 0.0, "theta_rad": 0.1}))
                await asyncio.sleep(0.02)
            session.put("sonard/chair/laser", json.dumps(scan))
            await asyncio.sleep(0.02)
            await dev.send(mini_frame(seq, echoes_of(seq)))
        await asyncio.sleep(0.5)
    finally:
        session.close()  # type: ignore[no-untyped-call]
    proc.send_signal(signal.SIGTERM)
    _, err = await asyncio.wait_for(proc.communicate(), 20)
    assert proc.returncode == 0, err
    h = read_header(out)
    assert h is not None
    assert h.source["kind"] == "record"
    assert h.sensors is not None
    assert h.sensors["count"] == 24
    recs = [json.loads(x) for x in out.read_text().splitlines()[1:]]
    assert [r["seq"] for r in recs] == list(range(15))
    assert all("odom" not in r and "laser" not in r for r in recs[:3])
    later = recs[4:]
    assert all("odom" in r for r in later)
    xs = [r["odom"]["x_m"] for r in later]
    assert xs == sorted(xs)
    assert 0.0 < xs[0] < xs[-1] <= x + 1e-9
    assert all(r["odom"]["theta_rad"] == pytest.approx(0.1) for r in later)
    assert sum("laser" in r for r in later) >= len(later) - 2
    las = next(r["laser"] for r in later if "laser" in r)
    assert las == {k: scan[k] for k in ("angle_min_rad", "angle_increment_rad", "ranges_m")}
    assert b"odom 60 (1 rejected)" in err
    assert b"laser 12 (0 rejected)" in err


async def test_record_without_bus(tmp_path: Path, dev: PtyDevice, port: int) -> None:
    out = tmp_path / "c.jsonl"
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "sonard", "record", "--config", str(config(tmp_path, dev, port)),
        "--out", str(out), "--no-bus", "--cycles", "2", stderr=asyncio.subprocess.PIPE,
    )
    assert proc.stderr is not None
    line = await asyncio.wait_for(proc.stderr.readline(), 30)
    assert b"connected" in line, line
    await dev.send(b"".join(mini_frame(s, echoes_of(s)) for s in range(2)))
    _, err = await asyncio.wait_for(proc.communicate(), 20)
    assert proc.returncode == 0, err
    assert b"bus inputs" not in err
    assert len(out.read_text().splitlines()) == 3  # header + 2 cycles
