"""The firing schedule of dissertation 3.2.

With cones overlapping up to the k-th neighbour, sensors 2k + 2 apart can fire together
without a listener hearing two transmitters: for 24 sensors and k = 3 every 8th sensor
fires (groups of three), eight groups 20 ms apart (12 ms measuring + 8 ms decay), then
90 ms of serial transfer: a 250 ms cycle. Group g fires at t0 + g·20 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.ring import SensorRing

SLOT_S = 0.020
TRANSFER_S = 0.090


@dataclass(frozen=True, slots=True)
class FiringSchedule:
    count: int
    stride: int  # number of groups; sensor i is in group i mod stride
    slot_s: float = SLOT_S
    transfer_s: float = TRANSFER_S

    @staticmethod
    def for_ring(ring: SensorRing, slot_s: float = SLOT_S) -> FiringSchedule:
        stride = max(1, min(ring.count, 2 * ring.neighbors + 2))
        return FiringSchedule(ring.count, stride, slot_s)

    @property
    def groups(self) -> int:
        return self.stride

    @property
    def duration_s(self) -> float:
        """Firing of all groups plus the transfer window (250 ms for the XR4000 ring)."""
        return self.groups * self.slot_s + self.transfer_s

    def group_of(self) -> NDArray[np.int64]:
        return np.arange(self.count, dtype=np.int64) % self.stride

    def members(self, group: int) -> NDArray[np.int64]:
        return np.arange(group, self.count, self.stride, dtype=np.int64)

    def fire_offsets_s(self) -> NDArray[np.float64]:
        """Firing time of each sensor after the cycle start."""
        return self.group_of().astype(np.float64) * self.slot_s
