"""``sonard record`` as a subprocess on a real pty, fed by an independent minimal encoder."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import struct
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from .ptydev import PtyDevice


def crc_ccitt_false(data: bytes) -> int:
    """Bitwise CRC-16/CCITT-FALSE, written independently of the package."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


assert crc_ccitt_false(b"123456789") == 0x29B1


def mini_frame(seq: int, echoes: list[tuple[int, int, list[int]]], n: int = 24) -> bytes:
    ok_mask = (1 << n) - 1 if seq % 2 else ((1 << n) - 1) & ~(1 << 5)
    body = struct.pack("<BBHIIBH", 1, n, seq, 250_000 * seq, ok_mask, 1, len(echoes))
    for tx, rx, tofs in echoes:
        body += struct.pack(f"<BBB{len(tofs)}H", tx, rx, len(tofs), *tofs)
    return b"\xa5\x5a" + body + struct.pack("<H", crc_ccitt_false(body))


def echoes_of(seq: int) -> list[tuple[int, int, list[int]]]:
    return [(s, s, [1000 + seq + s]) for s in range(0, 24, 3)] + [
        (0, 1, [2000 + seq, 2500 + seq]),
        (1, 0, []),
    ]


@pytest.fixture
def dev(tmp_path: Path) -> Iterator[PtyDevice]:
    d = PtyDevice(tmp_path / "ttyFAKE")
    d.plug()
    yield d
    d.unplug()


def write_config(tmp_path: Path, port: str) -> Path:
    cfg = tmp_path / "rec.toml"
    cfg.write_text(
        f'[sensors]\ncount = 24\n\n[serial]\nport = "{port}"\nbaudrate = 115200\n',
        encoding="utf-8",
    )
    return cfg


async def start(cfg: Path, out: Path, *extra: str) -> asyncio.subprocess.Process:
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "sonard",
        "record",
        "--config",
        str(cfg),
        "--out",
        str(out),
        *extra,
        stderr=asyncio.subprocess.PIPE,
    )
    assert proc.stderr is not None
    line = await asyncio.wait_for(proc.stderr.readline(), 20)
    assert b"connected" in line, line
    return proc


def lines(path: Path) -> list[dict[str, object]]:
    """The cycles of a recorded file (its header record, format 2, left out)."""
    recs = [json.loads(x) for x in path.read_text(encoding="utf-8").splitlines() if x.strip()]
    return [r for r in recs if "header" not in r]


async def test_records_every_intact_frame_and_nothing_else(tmp_path: Path, dev: PtyDevice) -> None:
    out = tmp_path / "cycles.jsonl"
    proc = await start(write_config(tmp_path, str(dev.path)), out, "--cycles", "0")
    good = list(range(10))
    stream = b"garbage\xa5"
    for seq in good:
        stream += mini_frame(seq, echoes_of(seq))
        if seq == 3:
            bad = bytearray(mini_frame(100, echoes_of(100)))
            bad[20] ^= 0xFF  # CRC error
            stream += bytes(bad)
        if seq == 6:
            stream += mini_frame(101, echoes_of(101))[:30]  # truncated
    await dev.send(stream, chunk=61)
    for _ in range(200):
        if len(lines(out)) >= len(good):
            break
        await asyncio.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = await asyncio.wait_for(proc.communicate(), 10)
    assert proc.returncode == 0, err
    recs = lines(out)
    assert [r["seq"] for r in recs] == good
    for r in recs:
        seq = int(r["seq"])  # type: ignore[call-overload]
        assert r["echoes"] == [[tx, rx, [float(v) for v in t]] for tx, rx, t in echoes_of(seq)]
        ok = r["sensor_ok"]
        assert isinstance(ok, list)
        assert len(ok) == 24
        assert ok[5] is bool(seq % 2)
    ts = [float(r["t"]) for r in recs]  # type: ignore[arg-type]
    assert ts == sorted(ts)
    assert b"wrote 10 cycles" in err


async def test_stops_after_n_cycles(tmp_path: Path, dev: PtyDevice) -> None:
    out = tmp_path / "c.jsonl"
    proc = await start(write_config(tmp_path, str(dev.path)), out, "--cycles", "3")
    await dev.send(b"".join(mini_frame(s, echoes_of(s)) for s in range(6)))
    _, err = await asyncio.wait_for(proc.communicate(), 15)
    assert proc.returncode == 0, err
    assert [r["seq"] for r in lines(out)] == [0, 1, 2]


async def test_emulator_port_is_an_error(tmp_path: Path) -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "sonard",
        "record",
        "--config",
        str(write_config(tmp_path, "emulator")),
        "--out",
        str(tmp_path / "x.jsonl"),
        stderr=asyncio.subprocess.PIPE,
    )
    _, err = await asyncio.wait_for(proc.communicate(), 15)
    assert proc.returncode == 2
    assert b"serial.port" in err
    assert b"real serial port or pty" in err
    assert "x.jsonl" not in os.listdir(tmp_path)


async def test_live_counter_on_a_terminal_and_sigint(tmp_path: Path, dev: PtyDevice) -> None:
    out = tmp_path / "tty.jsonl"
    master, slave = os.openpty()
    os.set_blocking(master, False)
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "sonard",
        "record",
        "--config",
        str(write_config(tmp_path, str(dev.path))),
        "--out",
        str(out),
        stderr=slave,
    )
    os.close(slave)
    seen = b""

    async def read_until(marker: bytes) -> None:
        nonlocal seen
        for _ in range(500):
            try:
                seen += os.read(master, 4096)
            except (BlockingIOError, OSError):
                pass
            if marker in seen:
                return
            await asyncio.sleep(0.02)

    await read_until(b" connected ")  # the live line shows the link status
    await dev.send(b"".join(mini_frame(s, echoes_of(s)) for s in range(4)))
    await read_until(b"cycles 4 ")
    proc.send_signal(signal.SIGINT)
    assert await asyncio.wait_for(proc.wait(), 10) == 0
    os.close(master)
    assert b"\rcycles 4 " in seen
    assert b"connected" in seen
    assert [r["seq"] for r in lines(out)] == [0, 1, 2, 3]
