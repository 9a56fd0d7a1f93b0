"""The echoes of one cycle as flat arrays, ready for the extractors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.cycles.model import Cycle
from sonard.geometry.ring import SensorRing

try:  # the compiled kernel (setup.py builds it; without a compiler the set is built in numpy)
    from sonard.extraction import _pscc
except ImportError:  # pragma: no cover - depends on the build
    _pscc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class EchoSet:
    """One row per echo: the path it came by and its range about the (virtual) sensor.

    ``range_m`` is c·t/2 for a direct echo and r = sqrt((c·t/2)² − s²) for a cross echo
    (eq. 4.94, the circle about the virtual sensor); ``path_m`` the total acoustic path
    (2d direct, c·t cross) for the exact ellipse.
    """

    path: IntArray
    tx: IntArray
    rx: IntArray
    rank: IntArray  # 0 = first echo of its path
    path_m: FloatArray
    range_m: FloatArray
    origin: FloatArray  # (E, 2)
    axis: FloatArray
    half_width: FloatArray
    half_separation: FloatArray

    @property
    def count(self) -> int:
        return int(self.path.shape[0])

    @property
    def is_direct(self) -> BoolArray:
        return np.equal(self.tx, self.rx)

    def first_only(self) -> EchoSet:
        """The rows of first echoes (rank 0), in their order: the set ``from_cycle`` gives
        with ``later_echoes`` false, row for row (every row is computed on its own)."""
        k = np.flatnonzero(self.rank == 0)
        if k.size == self.count:
            return self
        return EchoSet(
            path=self.path[k], tx=self.tx[k], rx=self.rx[k], rank=self.rank[k],
            path_m=self.path_m[k], range_m=self.range_m[k], origin=self.origin[k],
            axis=self.axis[k], half_width=self.half_width[k],
            half_separation=self.half_separation[k],
        )

    @staticmethod
    def from_cycle(
        cycle: Cycle,
        ring: SensorRing,
        later_echoes: bool = False,
        exclude: BoolArray | None = None,
    ) -> EchoSet:
        """Echoes of a cycle; paths unknown to the ring, out of range or involving an excluded
        (faulty) sensor are dropped.

        The compiled kernel (``_pscc.echoes``, issue 13) when it is built: one pass over the
        cycle's paths, the rows and values of :meth:`from_cycle_numpy` (each row is computed
        on its own, by the same operations); else numpy.
        """
        if _pscc is None:
            return EchoSet.from_cycle_numpy(cycle, ring, later_echoes, exclude)
        p = ring.paths
        tof = np.ascontiguousarray(cycle.tof_us, dtype=np.float64)
        size = int(tof.size)
        path, tx, rx, rank = (np.empty(size, dtype=np.int64) for _ in range(4))
        path_m, range_m, axis, hw, hs = (np.empty(size) for _ in range(5))
        origin = np.empty((size, 2))
        ex = None if exclude is None else np.ascontiguousarray(exclude, dtype=np.bool_)
        n = _pscc.echoes(
            np.ascontiguousarray(cycle.tx, dtype=np.int64),
            np.ascontiguousarray(cycle.rx, dtype=np.int64), tof,
            np.ascontiguousarray(p.index, dtype=np.int64),
            np.ascontiguousarray(p.half_separation, dtype=np.float64),
            np.ascontiguousarray(p.origin, dtype=np.float64),
            np.ascontiguousarray(p.axis, dtype=np.float64),
            np.ascontiguousarray(p.half_width, dtype=np.float64), ex, later_echoes,
            ring.speed_of_sound * 1e-6, ring.range_max * 1.5,
            path, tx, rx, rank, path_m, range_m, origin, axis, hw, hs,
        )
        return EchoSet(
            path=path[:n], tx=tx[:n], rx=rx[:n], rank=rank[:n], path_m=path_m[:n],
            range_m=range_m[:n], origin=origin[:n], axis=axis[:n], half_width=hw[:n],
            half_separation=hs[:n],
        )

    @staticmethod
    def from_cycle_numpy(
        cycle: Cycle,
        ring: SensorRing,
        later_echoes: bool = False,
        exclude: BoolArray | None = None,
    ) -> EchoSet:
        """:meth:`from_cycle` in numpy (the reference of the compiled kernel)."""
        tx, rx, tof, rank = cycle.all_echoes()
        keep = np.ones(tx.shape, dtype=np.bool_) if later_echoes else rank == 0
        path = ring.paths.lookup(tx, rx)
        keep &= path >= 0
        if exclude is not None:
            ex = np.asarray(exclude, dtype=np.bool_)
            keep &= ~ex[np.clip(tx, 0, ex.shape[0] - 1)] & ~ex[np.clip(rx, 0, ex.shape[0] - 1)]
        tx, rx, tof, rank, path = tx[keep], rx[keep], tof[keep], rank[keep], path[keep]
        p = ring.paths
        c = ring.speed_of_sound
        path_m = tof * (c * 1e-6)
        s = p.half_separation[path]
        with np.errstate(invalid="ignore"):
            rng = np.sqrt((0.5 * path_m) ** 2 - s * s)
        ok = np.isfinite(rng) & (rng > 0.0) & (rng <= ring.range_max * 1.5)
        return EchoSet(
            path=path[ok],
            tx=tx[ok],
            rx=rx[ok],
            rank=rank[ok],
            path_m=path_m[ok],
            range_m=rng[ok],
            origin=p.origin[path[ok]],
            axis=p.axis[path[ok]],
            half_width=p.half_width[path[ok]],
            half_separation=s[ok],
        )
