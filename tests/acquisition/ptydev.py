"""A fake serial device on a pseudo-terminal reached through a symlink that can be unplugged."""

from __future__ import annotations

import asyncio
import contextlib
import os
import tty
from pathlib import Path


class PtyDevice:
    """``path`` is a symlink to the pty slave; ``unplug`` closes the master and removes the
    link (the reader sees EIO, reopening fails); ``plug`` makes a new pty at the same path."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.master: int | None = None

    def plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # bytes pass unchanged even before the reader configures the port
        name = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(master, False)
        tmp = self.path.with_suffix(".new")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        tmp.symlink_to(name)
        tmp.replace(self.path)
        self.master = master

    def unplug(self) -> None:
        if self.master is not None:
            os.close(self.master)
            self.master = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    async def send(self, data: bytes, chunk: int = 256) -> None:
        """Write without blocking the event loop (the pty buffer is small)."""
        assert self.master is not None
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.master, view[:chunk])
            except BlockingIOError:
                await asyncio.sleep(0.002)
                continue
            view = view[n:]
            await asyncio.sleep(0)

    def drain_output(self) -> None:
        """Discard what the reader wrote to the device (nothing is expected)."""
        assert self.master is not None
        with contextlib.suppress(BlockingIOError, OSError):
            while os.read(self.master, 4096):
                pass
