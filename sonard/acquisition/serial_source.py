"""The serial source: DSP frames from a serial port (pyserial-asyncio), decoded into cycles,
with reconnect on unplug and a reported link state.

Reconnect state machine (docs/acquisition.md)::

    connecting --open ok--> connected --EOF / EIO / error--> disconnected --backoff--> connecting
        \\--open failed--> disconnected (backoff doubles, capped)          stop() --> closed

The first retry waits ``reconnect_initial_s``; each failed open doubles the wait up to
``reconnect_max_s``; a successful open resets it. While waiting, a device given by path (not a
pyserial URL) is watched every ``watch_period_s``: when it appears (a replug) it is reopened at
once and the backoff restarts, so a replug costs no more than that period, not the backoff.
The port is opened in a worker thread, reads are event-loop callbacks, so nothing blocks the
loop. On a disconnect the decoder is flushed: a partial frame counts as truncated.

Logged (logger ``sonard.serial``): a disconnect with its cause and the time connected, a failed
open when its cause changes and otherwise at most every ``failure_log_period_s`` (with the
attempts so far), the device appearing, and the (re)connect with the time down.

Use::

    async with SerialSource("/dev/ttyUSB0") as src:
        async for cycle in src:
            ...  # src.state, src.counters at any time
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import os
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from typing import Any, Literal

import serial
import serial_asyncio

from sonard.acquisition.frame import DEFAULT_MAX_FRAME_BYTES, DecoderCounters, FrameDecoder
from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle

Status = Literal["idle", "connecting", "connected", "disconnected", "closed"]
_STOP = object()
log = logging.getLogger("sonard.serial")


@dataclass(frozen=True, slots=True)
class LinkState:
    """A snapshot of the serial link; times are on the source's clock (monotonic by default).

    ``reconnects`` counts successful opens after the first; ``open_failures`` failed opens;
    ``dropped`` cycles discarded because the consumer fell ``queue_size`` behind.
    """

    status: Status
    port: str
    connected_since: float | None
    disconnected_since: float | None
    connects: int
    reconnects: int
    open_failures: int
    retry_in_s: float
    last_error: str
    dropped: int

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class _Protocol(asyncio.Protocol):
    def __init__(self, on_data: Callable[[bytes], None], lost: asyncio.Future[Exception | None]):
        self._on_data = on_data
        self.lost = lost

    def data_received(self, data: bytes) -> None:
        self._on_data(data)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.lost.done():
            self.lost.set_result(exc)


class SerialSource:
    """Decoded cycles from a serial port, reconnecting with capped exponential backoff.

    Async-iterate it for :class:`Cycle` objects (iteration starts the source if needed and
    stops it when the loop is left). ``state`` is a :class:`LinkState`, ``counters`` the
    decoder's :class:`DecoderCounters`. With ``use_host_time`` each cycle's ``t`` is replaced
    by ``clock()`` at the arrival of its last byte; otherwise ``t = board_time_us / 1e6``.
    ``on_state`` is called with every new state (from the event loop).
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        *,
        max_frame_bytes: int = DEFAULT_MAX_FRAME_BYTES,
        reconnect_initial_s: float = 0.1,
        reconnect_max_s: float = 5.0,
        use_host_time: bool = True,
        queue_size: int = 256,
        open_timeout_s: float = 5.0,
        watch_period_s: float = 0.05,
        failure_log_period_s: float = 30.0,
        clock: Callable[[], float] = time.monotonic,
        on_state: Callable[[LinkState], None] | None = None,
    ) -> None:
        self.port = port
        self.baudrate = baudrate
        self.decoder = FrameDecoder(max_frame_bytes)
        self.initial = reconnect_initial_s
        self.max_delay = max(reconnect_max_s, reconnect_initial_s)
        self.use_host_time = use_host_time
        self.open_timeout = open_timeout_s
        self.watch_period = watch_period_s
        self.failure_log_period = failure_log_period_s
        self.clock = clock
        self.on_state = on_state
        self._queue: asyncio.Queue[object] = asyncio.Queue(maxsize=queue_size)
        self._task: asyncio.Task[None] | None = None
        self._status: Status = "idle"
        self._connected_since: float | None = None
        self._disconnected_since: float | None = None
        self._connects = 0
        self._failures = 0
        self._retry = 0.0
        self._error = ""
        self._dropped = 0
        self._logged_error = ""
        self._logged_at = -1e18
        self._attempts_down = 0  # failed opens since the link was last up

    @classmethod
    def from_config(cls, cfg: SonardConfig, **kw: Any) -> SerialSource:
        """From ``[serial]`` (port, baudrate) and ``[acquisition]`` (reconnect, frame size)."""
        a = cfg.acquisition
        return cls(
            cfg.serial.port,
            cfg.serial.baudrate,
            max_frame_bytes=a.max_frame_bytes,
            reconnect_initial_s=a.reconnect_initial_s,
            reconnect_max_s=a.reconnect_max_s,
            use_host_time=a.use_host_time,
            **kw,
        )

    # -- public API -------------------------------------------------------------------------

    @property
    def state(self) -> LinkState:
        return LinkState(
            status=self._status,
            port=self.port,
            connected_since=self._connected_since,
            disconnected_since=self._disconnected_since,
            connects=self._connects,
            reconnects=max(0, self._connects - 1),
            open_failures=self._failures,
            retry_in_s=self._retry,
            last_error=self._error,
            dropped=self._dropped,
        )

    @property
    def counters(self) -> DecoderCounters:
        return self.decoder.counters

    def start(self) -> None:
        """Start the reader task (idempotent); needs a running event loop."""
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(
                self._run(), name=f"sonard-serial:{self.port}"
            )

    async def stop(self) -> None:
        """Stop reading, close the port and end any iteration."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            await asyncio.wait([task])
        self._set_status("closed")
        self._put(_STOP)

    async def __aenter__(self) -> SerialSource:
        self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def __aiter__(self) -> AsyncIterator[Cycle]:
        started_here = self._task is None and self._status != "closed"
        if started_here:
            self.start()
        try:
            while True:
                item = await self._queue.get()
                if item is _STOP:
                    return
                assert isinstance(item, Cycle)
                yield item
        finally:
            if started_here:
                await self.stop()

    async def get(self) -> Cycle | None:
        """The next cycle, or None once stopped."""
        item = await self._queue.get()
        if item is _STOP:
            self._put(_STOP)  # keep later callers ending too
            return None
        assert isinstance(item, Cycle)
        return item

    # -- internals --------------------------------------------------------------------------

    def _set_status(self, status: Status) -> None:
        self._status = status
        if self.on_state is not None:
            self.on_state(self.state)

    def _put(self, item: object) -> None:
        if self._queue.full():
            old = self._queue.get_nowait()
            if old is not _STOP:
                self._dropped += 1
        self._queue.put_nowait(item)

    def _emit(self, cycles: list[Cycle], t: float) -> None:
        for c in cycles:
            self._put(dataclasses.replace(c, t=t) if self.use_host_time else c)

    def _on_data(self, data: bytes) -> None:
        cycles = self.decoder.feed(data)
        if cycles:
            self._emit(cycles, self.clock())

    def _open(self) -> serial.Serial:
        return serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0)

    async def _open_port(self) -> serial.Serial:
        """Open in a worker thread; a port opened after a timeout or cancellation is closed."""
        fut = asyncio.ensure_future(asyncio.to_thread(self._open))
        try:
            return await asyncio.wait_for(asyncio.shield(fut), self.open_timeout)
        except BaseException:
            fut.add_done_callback(_close_opened)
            raise

    def _device_path(self) -> str | None:
        """The file to watch for a replug; None for a pyserial URL (socket://, loop://…)."""
        return None if "://" in self.port else self.port

    async def _wait_retry(self, delay: float) -> bool:
        """Sleep out the backoff; True as soon as the device path appears after being absent."""
        path = self._device_path()
        if path is None or self.watch_period <= 0.0:
            await asyncio.sleep(delay)
            return False
        loop = asyncio.get_running_loop()
        end = loop.time() + delay
        absent = not _exists(path)
        while (left := end - loop.time()) > 0.0:
            await asyncio.sleep(min(self.watch_period, left))
            if not _exists(path):
                absent = True
            elif absent:
                log.info("serial %s: device appeared, reopening now", self.port)
                return True
        return False

    def _log_open_failure(self) -> None:
        now = self.clock()
        down = now - self._disconnected_since if self._disconnected_since is not None else 0.0
        if self._error != self._logged_error:
            log.warning(
                "serial %s: cannot open (attempt %d, down %.1f s): %s",
                self.port, self._attempts_down, down, self._error,
            )
        elif now - self._logged_at >= self.failure_log_period:
            log.warning(
                "serial %s: still cannot open after %d attempts over %.1f s: %s",
                self.port, self._attempts_down, down, self._error,
            )
        else:
            return
        self._logged_error = self._error
        self._logged_at = now

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        delay = self.initial
        try:
            while True:
                self._set_status("connecting")
                try:
                    ser = await self._open_port()
                    lost: asyncio.Future[Exception | None] = loop.create_future()
                    proto = _Protocol(self._on_data, lost)
                    try:
                        transport, _ = await serial_asyncio.connection_for_serial(
                            loop, lambda p=proto: p, ser
                        )
                    except BaseException:
                        ser.close()
                        raise
                except (OSError, serial.SerialException, TimeoutError, ValueError) as e:
                    self._failures += 1
                    self._attempts_down += 1
                    self._error = f"open {self.port}: {e or type(e).__name__}"
                    if self._disconnected_since is None:
                        self._disconnected_since = self.clock()
                    self._log_open_failure()
                    self._retry = delay
                    self._set_status("disconnected")
                    if await self._wait_retry(delay):
                        delay = self.initial
                    else:
                        delay = min(2.0 * delay, self.max_delay)
                    continue
                delay = self.initial
                now = self.clock()
                if self._connects:
                    down = now - self._disconnected_since if self._disconnected_since else 0.0
                    log.info(
                        "serial %s: reconnected after %.1f s down (%d failed opens)",
                        self.port, down, self._attempts_down,
                    )
                elif self._attempts_down:
                    log.info(
                        "serial %s: opened after %d failed attempts", self.port,
                        self._attempts_down,
                    )
                else:
                    log.info("serial %s: opened at %d baud", self.port, self.baudrate)
                self._connects += 1
                self._connected_since = now
                self._disconnected_since = None
                self._attempts_down = 0
                self._logged_error = ""
                self._retry = 0.0
                self._set_status("connected")
                try:
                    exc = await lost
                finally:
                    transport.close()
                    self._emit(self.decoder.flush(), self.clock())
                self._error = f"{self.port}: {exc}" if exc is not None else f"{self.port}: closed"
                now = self.clock()
                up = now - self._connected_since
                log.warning(
                    "serial %s: disconnected after %.1f s connected: %s; reopening",
                    self.port, up, exc if exc is not None else "closed by the device",
                )
                self._connected_since = None
                self._disconnected_since = now
                self._retry = delay
                self._set_status("disconnected")
                await self._wait_retry(delay)
        finally:
            self._connected_since = None


def _exists(path: str) -> bool:
    """A stat of the device node (or its udev symlink): cheap, never waits on the device."""
    return os.path.exists(path)


def _close_opened(fut: asyncio.Future[serial.Serial]) -> None:
    if not fut.cancelled() and fut.exception() is None:
        fut.result().close()
