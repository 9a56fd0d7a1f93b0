"""The emulated DSP board: one frame per simulated cycle, with link faults applied.

Link faults (``link:KIND[:PARAM]``, see :mod:`sonard.sim.faults`): ``garbage`` prefixes
random bytes, ``crc`` flips one byte of the frame, ``drop`` sends nothing for the cycle
(``frame == b""``); ``disconnect`` is a silence handled by :func:`sonard.emulator.stream`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sonard.acquisition.frame import encode_frame
from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle, LaserScan
from sonard.geometry.pose import Pose2
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import Scenario
from sonard.sim.simulator import PathKind, Simulator


@dataclass(frozen=True, slots=True)
class EmulatedCycle:
    frame: bytes  # the bytes to send (link faults applied; empty when dropped)
    cycle: Cycle
    truth: Pose2
    odom: Pose2
    laser: LaserScan | None
    clean_frame: bytes = b""  # the frame before link faults


class BoardEmulator:
    """Simulated cycles encoded as DSP frames (interfaces.md section 2)."""

    def __init__(
        self,
        config: SonardConfig,
        scenario: Scenario | str | None = None,
        noise: bool | None = None,
        faults: FaultSet | None = None,
        seed: int | None = None,
        *,
        path: PathKind | None = None,
        pose: Pose2 | None = None,
        laser: bool = False,
    ) -> None:
        self.sim = Simulator(
            config, scenario, noise, faults, seed, path=path, pose=pose, laser=laser
        )
        self.faults: FaultSet = self.sim.faults
        self.seq = 0
        self._rng = np.random.default_rng([self.sim.seed, 0x11F])

    @property
    def period_s(self) -> float:
        return self.sim.period

    def next(self) -> EmulatedCycle:
        sc = self.sim.cycle(self.seq)
        self.seq += 1
        clean = encode_frame(sc.cycle)
        return EmulatedCycle(
            self._link(clean), sc.cycle, sc.truth, sc.odom, sc.laser, clean_frame=clean
        )

    def _link(self, frame: bytes) -> bytes:
        out = frame
        rng = self._rng
        p = self.faults.link_param("drop")
        if p is not None and rng.random() < p:
            return b""
        p = self.faults.link_param("crc")
        if p is not None and rng.random() < p:
            b = bytearray(out)
            k = int(rng.integers(2, len(b)))
            b[k] ^= 1 << int(rng.integers(0, 8))
            out = bytes(b)
        p = self.faults.link_param("garbage")
        if p is not None and rng.random() < p:
            out = rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes() + out
        return out
