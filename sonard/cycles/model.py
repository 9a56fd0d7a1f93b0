"""One measurement cycle of the ultrasonic ring, held as numpy arrays per echo path.

``tx[p]``, ``rx[p]`` name path record p; ``tof_us[p, k]`` is its k-th echo (ascending, NaN
padded to :data:`MAX_ECHOES`); ``n_echoes[p]`` counts them (0 = listened, heard nothing).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.pose import Pose2

MAX_ECHOES = 4  # per path (dissertation 3.2)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

SUPPLY_OK = 0x01
DSP_OVERRUN = 0x02


@dataclass(frozen=True, slots=True)
class LaserScan:
    """A 360° scan in the robot frame; NaN = no return."""

    angle_min: float
    angle_increment: float
    ranges: FloatArray

    @property
    def angles(self) -> FloatArray:
        return self.angle_min + self.angle_increment * np.arange(
            self.ranges.shape[0], dtype=np.float64
        )

    def points(self) -> FloatArray:
        """(M, 2) robot-frame points of the returns."""
        ok = np.isfinite(self.ranges)
        a = self.angles[ok]
        r = self.ranges[ok]
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


@dataclass(frozen=True, slots=True)
class Cycle:
    """A measurement cycle: echo paths listened to, their times of flight, and context."""

    seq: int
    t: float
    tx: IntArray
    rx: IntArray
    tof_us: FloatArray  # (P, MAX_ECHOES), NaN padded
    sensor_ok: BoolArray
    odom: Pose2 | None = None
    laser: LaserScan | None = None
    board_time_us: int | None = None  # from the serial frame; not in the recorded file
    flags: int = SUPPLY_OK
    n_echoes: IntArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "n_echoes", np.count_nonzero(np.isfinite(self.tof_us), axis=1).astype(np.int64)
        )

    @property
    def path_count(self) -> int:
        return int(self.tx.shape[0])

    @property
    def supply_ok(self) -> bool:
        return bool(self.flags & SUPPLY_OK)

    @property
    def dsp_overrun(self) -> bool:
        return bool(self.flags & DSP_OVERRUN)

    @staticmethod
    def from_echo_lists(
        seq: int,
        t: float,
        echoes: Iterable[tuple[int, int, Sequence[float]]],
        sensor_count: int,
        sensor_ok: Sequence[bool] | None = None,
        **kw: object,
    ) -> Cycle:
        """Build from [tx, rx, [tof…]] records as in the recorded-cycle file."""
        recs = list(echoes)
        p = len(recs)
        tx = np.fromiter((r[0] for r in recs), dtype=np.int64, count=p)
        rx = np.fromiter((r[1] for r in recs), dtype=np.int64, count=p)
        tof = np.full((p, MAX_ECHOES), np.nan)
        for k, r in enumerate(recs):
            times = sorted(float(v) for v in r[2])[:MAX_ECHOES]
            tof[k, : len(times)] = times
        ok = (
            np.ones(sensor_count, dtype=np.bool_)
            if sensor_ok is None
            else np.asarray(sensor_ok, dtype=np.bool_)
        )
        return Cycle(seq=seq, t=t, tx=tx, rx=rx, tof_us=tof, sensor_ok=ok, **kw)  # type: ignore[arg-type]

    def echo_lists(self) -> list[tuple[int, int, list[float]]]:
        """The [tx, rx, [tof…]] records of the recorded-cycle file."""
        out = []
        for k in range(self.path_count):
            n = int(self.n_echoes[k])
            out.append((int(self.tx[k]), int(self.rx[k]), [float(v) for v in self.tof_us[k, :n]]))
        return out

    def first_echoes(self) -> tuple[IntArray, IntArray, FloatArray]:
        """(tx, rx, tof) of the first echo of every path that heard one."""
        has = self.n_echoes > 0
        return self.tx[has], self.rx[has], self.tof_us[has, 0]

    def all_echoes(self) -> tuple[IntArray, IntArray, FloatArray, IntArray]:
        """(tx, rx, tof, rank) of every echo, flattened (rank 0 = first echo)."""
        ok = np.isfinite(self.tof_us)
        pi, ki = np.nonzero(ok)
        return self.tx[pi], self.rx[pi], self.tof_us[pi, ki], ki.astype(np.int64)
