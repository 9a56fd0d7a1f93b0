"""The serial source over a real pseudo-terminal through pyserial: streaming, garbage,
truncation, unplug and replug with backoff, the reported state and counters."""

from __future__ import annotations

import asyncio
import random
import time
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path

import pytest

from sonard.acquisition.frame import encode_raw
from sonard.acquisition.serial_source import LinkState, SerialSource
from sonard.cycles.model import Cycle

from .ptydev import PtyDevice


def frame(seq: int, paths: int = 20) -> bytes:
    rng = random.Random(seq)
    recs = [
        (k % 24, (k + 1) % 24, sorted(rng.randint(500, 20000) for _ in range(rng.randint(0, 4))))
        for k in range(paths)
    ]
    return encode_raw(seq, 1000 * seq, 24, 0xFFFFFF, 1, recs)


async def wait_for(pred: Callable[[], bool], within: float = 15.0) -> None:
    """Poll ``pred``; ``within`` is a bound, not a delay (generous for a loaded CI machine)."""
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > within:
            raise AssertionError("condition not reached in time")
        await asyncio.sleep(0.005)


class Collector:
    def __init__(self, src: SerialSource) -> None:
        self.src = src
        self.cycles: list[Cycle] = []
        self.task = asyncio.get_running_loop().create_task(self._run(), name="collector")

    async def _run(self) -> None:
        async for c in self.src:
            self.cycles.append(c)

    @property
    def seqs(self) -> list[int]:
        return [c.seq for c in self.cycles]


@pytest.fixture
def dev(tmp_path: Path) -> Iterator[PtyDevice]:
    d = PtyDevice(tmp_path / "ttyFAKE")
    yield d
    d.unplug()


@pytest.fixture
async def source(dev: PtyDevice) -> AsyncIterator[tuple[SerialSource, list[LinkState]]]:
    states: list[LinkState] = []
    src = SerialSource(
        str(dev.path),
        reconnect_initial_s=0.02,
        reconnect_max_s=0.08,
        on_state=states.append,
    )
    yield src, states
    await src.stop()


async def test_streaming_with_garbage_in_random_chunks(
    dev: PtyDevice, source: tuple[SerialSource, list[LinkState]]
) -> None:
    src, _ = source
    dev.plug()
    col = Collector(src)
    await wait_for(lambda: src.state.status == "connected")
    rng = random.Random(3)
    data = b"".join(
        (bytes(rng.randrange(256) for _ in range(rng.randint(0, 30))) if k % 3 == 0 else b"")
        + frame(k)
        for k in range(60)
    )
    t0 = time.monotonic()
    await dev.send(data, chunk=97)
    await wait_for(lambda: len(col.cycles) >= 60)
    assert col.seqs == list(range(60))
    c = src.counters
    assert c.frames == 60
    assert c.crc == 0
    assert c.truncated == 0
    assert c.bytes == len(data)
    # host arrival time replaces the board time, monotonic
    ts = [cy.t for cy in col.cycles]
    assert ts == sorted(ts)
    assert t0 <= ts[0] <= time.monotonic()
    assert col.cycles[5].board_time_us == 5000
    assert src.state.reconnects == 0


async def test_truncated_and_corrupt_frames_are_counted(
    dev: PtyDevice, source: tuple[SerialSource, list[LinkState]]
) -> None:
    src, _ = source
    dev.plug()
    col = Collector(src)
    await wait_for(lambda: src.state.status == "connected")
    bad = bytearray(frame(2))
    bad[30] ^= 0x40
    await dev.send(frame(0) + frame(1)[:25] + bytes(bad) + frame(3) + frame(4))
    await wait_for(lambda: len(col.cycles) >= 3)
    await asyncio.sleep(0.05)
    assert col.seqs == [0, 3, 4]
    assert src.counters.truncated == 1
    assert src.counters.crc == 1


async def test_unplug_and_replug_loses_only_frames_sent_while_disconnected(
    dev: PtyDevice, source: tuple[SerialSource, list[LinkState]]
) -> None:
    src, states = source
    dev.plug()
    col = Collector(src)
    await wait_for(lambda: src.state.status == "connected")
    for k in range(5):
        await dev.send(frame(k))
    await wait_for(lambda: len(col.cycles) >= 5)
    await dev.send(frame(5)[:40])  # a frame cut by the unplug
    await wait_for(lambda: src.counters.bytes >= 40 + sum(len(frame(k)) for k in range(5)))
    dev.unplug()
    await wait_for(lambda: src.state.status == "disconnected")
    st = src.state
    assert st.connected_since is None
    assert st.disconnected_since is not None
    # frames 6..9 go nowhere while unplugged; reopening fails with backoff meanwhile
    await wait_for(lambda: src.state.open_failures >= 3)
    assert src.state.retry_in_s <= 0.08
    dev.plug()
    await wait_for(lambda: src.state.status == "connected")
    for k in range(10, 15):
        await dev.send(frame(k))
    await wait_for(lambda: len(col.cycles) >= 10)
    await asyncio.sleep(0.05)
    assert col.seqs == [0, 1, 2, 3, 4, 10, 11, 12, 13, 14]
    st = src.state
    assert st.reconnects == 1
    assert st.connects == 2
    assert st.connected_since is not None
    assert st.disconnected_since is None
    assert src.counters.truncated == 1
    assert src.counters.frames == 10
    seen = [s.status for s in states]
    assert seen[:2] == ["connecting", "connected"]
    assert "disconnected" in seen
    assert seen[-1] == "connected"


async def test_backoff_doubles_and_is_capped_until_the_device_appears(
    dev: PtyDevice, source: tuple[SerialSource, list[LinkState]]
) -> None:
    src, states = source
    src.start()
    await wait_for(lambda: src.state.open_failures >= 5)
    retries = [s.retry_in_s for s in states if s.status == "disconnected"]
    assert retries[:4] == pytest.approx([0.02, 0.04, 0.08, 0.08])
    assert "ttyFAKE" in src.state.last_error
    dev.plug()
    await wait_for(lambda: src.state.status == "connected")
    assert src.state.reconnects == 0
    await dev.send(frame(1))
    assert (await asyncio.wait_for(src.get(), 2.0)).seq == 1  # type: ignore[union-attr]


async def test_event_loop_is_not_blocked_while_streaming(
    dev: PtyDevice, source: tuple[SerialSource, list[LinkState]]
) -> None:
    src, _ = source
    dev.plug()
    col = Collector(src)
    await wait_for(lambda: src.state.status == "connected")
    lags: list[float] = []

    async def heartbeat() -> None:
        while True:
            t = time.monotonic()
            await asyncio.sleep(0.005)
            lags.append(time.monotonic() - t - 0.005)

    hb = asyncio.get_running_loop().create_task(heartbeat(), name="heartbeat")
    await dev.send(b"".join(frame(k, paths=168) for k in range(100)), chunk=1024)
    await wait_for(lambda: len(col.cycles) >= 100, within=10)
    hb.cancel()
    assert max(lags) < 0.1


async def test_stop_ends_iteration_and_closes(
    dev: PtyDevice, source: tuple[SerialSource, list[LinkState]]
) -> None:
    src, _ = source
    dev.plug()
    col = Collector(src)
    await wait_for(lambda: src.state.status == "connected")
    await src.stop()
    await asyncio.wait_for(col.task, 2.0)
    assert src.state.status == "closed"
    assert await src.get() is None


@pytest.mark.parametrize("down_s", [3.0, 10.0])
async def test_replug_is_noticed_at_once_and_the_first_frame_after_it_is_processed(
    dev: PtyDevice, down_s: float, caplog: pytest.LogCaptureFixture
) -> None:
    # default backoff (0.1 s doubling to 5 s): after 10 s unplugged the next attempt could be
    # up to 5 s away; watching the device path reopens within ~50 ms of the replug
    caplog.set_level("INFO", logger="sonard.serial")
    src = SerialSource(str(dev.path))
    assert src.initial == 0.1
    assert src.max_delay == 5.0
    dev.plug()
    col = Collector(src)
    try:
        await wait_for(lambda: src.state.status == "connected")
        await dev.send(frame(0))
        await wait_for(lambda: col.seqs == [0])
        dev.unplug()
        await asyncio.sleep(down_s)
        assert src.state.status == "disconnected"
        failures = src.state.open_failures
        assert failures >= 3  # it kept trying, backing off
        dev.plug()
        t_plug = time.monotonic()
        # the board's first frame, one cycle period (0.25 s) after it comes back, then more
        await asyncio.sleep(0.25)
        await dev.send(frame(1))
        await wait_for(lambda: len(col.cycles) >= 2, within=5.0)
        await dev.send(frame(2))
        await wait_for(lambda: len(col.cycles) >= 3, within=5.0)
        assert col.seqs == [0, 1, 2]
        assert src.state.reconnects == 1
        assert src.state.connected_since is not None
        assert src.state.connected_since - t_plug < 0.25  # reopened before the frame came
    finally:
        await src.stop()
    text = [r.getMessage() for r in caplog.records if r.name == "sonard.serial"]
    disc = [m for m in text if "disconnected after" in m]
    assert len(disc) == 1
    assert "ttyFAKE" in disc[0]
    fails = [m for m in text if "cannot open" in m]
    # the cause is named; the same cause repeated is logged once (rate-limited), not per try
    assert len(fails) == 1, text
    assert "No such file or directory" in fails[0]
    assert failures > len(fails)
    assert any("device appeared" in m for m in text)
    recon = [m for m in text if "reconnected after" in m]
    assert len(recon) == 1
    down = float(recon[0].split("reconnected after ")[1].split(" s")[0])
    assert down == pytest.approx(down_s, abs=1.0)


async def test_failed_opens_are_logged_again_after_the_rate_limit(
    dev: PtyDevice, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level("INFO", logger="sonard.serial")
    src = SerialSource(
        str(dev.path), reconnect_initial_s=0.02, reconnect_max_s=0.05, failure_log_period_s=0.3
    )
    src.start()
    try:
        await asyncio.sleep(1.0)
        n = src.state.open_failures
    finally:
        await src.stop()
    fails = [r.getMessage() for r in caplog.records if "cannot open" in r.getMessage()]
    assert n >= 10
    assert 2 <= len(fails) <= 5, fails  # the first, then about one per 0.3 s
    assert "still cannot open" in fails[-1]
    assert "attempts" in fails[-1]
