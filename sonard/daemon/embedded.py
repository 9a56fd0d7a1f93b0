"""The embedded DSP board emulator of ``sonard run`` without a serial port.

A pseudo-terminal pair is created; the emulator (:mod:`sonard.emulator`) writes its frames to
the master at the configured cycle rate while the daemon reads the slave path through the
normal :class:`~sonard.acquisition.serial_source.SerialSource`, so the whole acquisition path
runs as on the wheelchair. The emulator's odometry is published on the ``odom`` key, which the
daemon's own subscriber receives like a robot base's.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
from collections.abc import Callable

from sonard.config.model import SonardConfig
from sonard.emulator import BoardEmulator, EmulatedCycle, StreamStats, open_pty, stream
from sonard.geometry.pose import Pose2

log = logging.getLogger("sonard.daemon")


class EmbeddedEmulator:
    """Owns the pty pair; :meth:`run` streams until cancelled."""

    def __init__(self, cfg: SonardConfig, publish_odom: Callable[[float, Pose2], None]) -> None:
        self.cfg = cfg
        self.publish_odom = publish_odom
        self.master, self.slave, self.port = open_pty()
        self.stats = StreamStats()
        self._stop = asyncio.Event()

    def _on_cycle(self, ec: EmulatedCycle) -> None:
        self.publish_odom(ec.cycle.t, ec.odom)

    async def run(self) -> None:
        sim = self.cfg.sim
        emulator = await asyncio.to_thread(
            BoardEmulator, self.cfg, sim.scenario, sim.noise, None, sim.seed
        )
        rate = 1.0 / self.cfg.daemon.cycle_period_s
        log.info(
            "embedded DSP emulator",
            extra={"scenario": sim.scenario, "pty": self.port, "rate_hz": rate},
        )
        try:
            await stream(emulator, self.master, rate, self._stop, self._on_cycle, stats=self.stats)
        finally:
            self.close()

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.master = self.slave = -1
