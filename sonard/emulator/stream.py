"""Streaming emulated frames to a file descriptor (pty master or serial device).

Non-blocking: a frame that the descriptor does not take at once stays in a bounded
pending buffer flushed when writable; when nobody reads and the buffer is full, frames are
dropped (counted) rather than stalling the event loop.
"""

from __future__ import annotations

import asyncio
import errno
import logging
import os
import tty
from collections.abc import Callable
from dataclasses import dataclass

from sonard.emulator.board import BoardEmulator, EmulatedCycle
from sonard.sim.faults import DISCONNECT_S

MAX_PENDING = 65536
log = logging.getLogger(__name__)


@dataclass(slots=True)
class StreamStats:
    cycles: int = 0
    frames_sent: int = 0
    bytes_sent: int = 0
    frames_dropped: int = 0  # pending buffer full or no reader
    silent_cycles: int = 0  # link:drop and link:disconnect


def open_pty() -> tuple[int, int, str]:
    """(master fd, slave fd, slave path) of a new pseudo-terminal in raw mode.

    Raw mode matters: a cooked line discipline would translate CR bytes of the frames.
    Keep the slave fd open while streaming so that writes do not fail before a reader opens.
    """
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


async def stream(
    emulator: BoardEmulator,
    fd: int,
    rate_hz: float,
    stop: asyncio.Event,
    on_cycle: Callable[[EmulatedCycle], None] | None = None,
    *,
    max_cycles: int | None = None,
    stats: StreamStats | None = None,
) -> StreamStats:
    """Write one frame per cycle at ``rate_hz`` to ``fd`` until ``stop`` is set."""
    st = stats if stats is not None else StreamStats()
    loop = asyncio.get_running_loop()
    os.set_blocking(fd, False)
    period = 1.0 / rate_hz
    pending = bytearray()
    writer_on = False
    disconnect_every = emulator.faults.link_param("disconnect")
    silent_until = -1.0

    def flush() -> None:
        nonlocal writer_on
        while pending:
            try:
                n = os.write(fd, pending)
            except BlockingIOError:
                break
            except OSError as e:
                if e.errno in (errno.EIO, errno.EPIPE):  # pty without a reader: data is lost
                    pending.clear()
                    break
                raise
            st.bytes_sent += n
            del pending[:n]
        if pending and not writer_on:
            loop.add_writer(fd, flush)
            writer_on = True
        elif not pending and writer_on:
            loop.remove_writer(fd)
            writer_on = False

    next_t = loop.time()
    try:
        while not stop.is_set() and (max_cycles is None or st.cycles < max_cycles):
            ec = emulator.next()
            st.cycles += 1
            now = loop.time()
            if disconnect_every and st.cycles % max(1, int(disconnect_every)) == 0:
                silent_until = now + DISCONNECT_S
            if now < silent_until or not ec.frame:
                st.silent_cycles += 1
            elif len(pending) + len(ec.frame) > MAX_PENDING:
                st.frames_dropped += 1
            else:
                pending.extend(ec.frame)
                st.frames_sent += 1
                flush()
            if on_cycle is not None:
                try:
                    on_cycle(ec)
                except Exception:  # a failing consumer must not stop the board
                    log.exception("emulator on_cycle callback failed")
            next_t += period
            delay = next_t - loop.time()
            if delay < -period:  # fell behind (suspended): do not burst to catch up
                next_t = loop.time()
                delay = 0.0
            try:
                await asyncio.wait_for(stop.wait(), timeout=max(delay, 0.0))
            except TimeoutError:
                pass
        # let what is pending go out (briefly) before returning
        for _ in range(50):
            if not pending:
                break
            flush()
            await asyncio.sleep(0.01)
    finally:
        if writer_on:
            loop.remove_writer(fd)
    return st
