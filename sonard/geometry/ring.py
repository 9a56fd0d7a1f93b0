"""The sensor arrangement and its echo paths (dissertation 3.2, 4.3.2 eq. 4.94).

An echo path is a (transmitter, receiver) pair: direct when tx = rx, cross otherwise. Each
path sees only the overlap of the two cones (its detection domain) and is represented by a
real sensor (direct) or a virtual sensor (cross): the midpoint of the two sensors, its axis
on the bisector of their headings. For the 24-sensor ring with 15° spacing and 60° cones the
domains are 60°, 45°, 30° and 15° wide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import wrap_angle, wrap_angles
from sonard.geometry.pose import Pose2
from sonard.geometry.sound import cross_circle_radius, tof_to_cross_path, tof_to_direct_distance

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class SensorMount:
    """Where a sensor sits on the robot body (robot frame, heading in rad)."""

    x: float
    y: float
    heading: float

    @property
    def pose(self) -> Pose2:
        return Pose2(self.x, self.y, self.heading)


@dataclass(frozen=True, slots=True)
class EchoPaths:
    """All echo paths of a ring as per-path arrays (index p = 0 … P−1)."""

    tx: IntArray
    rx: IntArray
    origin: FloatArray  # (P, 2) real or virtual sensor position, robot frame
    axis: FloatArray  # (P,) heading of the (virtual) sensor axis
    half_width: FloatArray  # (P,) half of the detection domain's angle
    half_separation: FloatArray  # (P,) s: half the distance between tx and rx (0 if direct)
    index: IntArray  # (N, N) path index of (tx, rx), −1 where no path

    @property
    def count(self) -> int:
        return int(self.tx.shape[0])

    @property
    def is_direct(self) -> NDArray[np.bool_]:
        return np.equal(self.tx, self.rx)

    def lookup(self, tx: NDArray[np.int64], rx: NDArray[np.int64]) -> IntArray:
        """Path indices of (tx, rx) pairs; −1 for pairs that are not paths of this ring."""
        tx = np.asarray(tx, dtype=np.int64)
        rx = np.asarray(rx, dtype=np.int64)
        n = self.index.shape[0]
        ok = (tx >= 0) & (tx < n) & (rx >= 0) & (rx < n)
        out = np.full(tx.shape, -1, dtype=np.int64)
        out[ok] = self.index[tx[ok], rx[ok]]
        return out

    def in_domain(self, path: IntArray, bearing: FloatArray) -> NDArray[np.bool_]:
        """Whether a bearing (robot frame, from the path's origin) lies in the path's domain."""
        off = wrap_angles(np.asarray(bearing) - self.axis[path])
        return np.abs(off) <= self.half_width[path] + 1e-12


@dataclass(frozen=True, slots=True)
class SensorRing:
    """The sensors in periphery order, their cone and the echo paths between them."""

    mounts: tuple[SensorMount, ...]
    cone: float  # full horizontal detection angle of a direct echo, rad
    neighbors: int
    closed: bool
    range_min: float
    range_max: float
    speed_of_sound: float
    paths: EchoPaths = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "paths", _build_paths(self))

    @staticmethod
    def uniform(
        count: int,
        radius: float,
        spacing: float,
        first_angle: float = 0.0,
        **kw: object,
    ) -> SensorRing:
        """A circular ring: sensor i at angle first + i·spacing, looking outwards."""
        mounts = tuple(
            SensorMount(
                radius * math.cos(first_angle + i * spacing),
                radius * math.sin(first_angle + i * spacing),
                wrap_angle(first_angle + i * spacing),
            )
            for i in range(count)
        )
        return SensorRing(mounts=mounts, **kw)  # type: ignore[arg-type]

    @property
    def count(self) -> int:
        return len(self.mounts)

    @property
    def positions(self) -> FloatArray:
        return np.array([[m.x, m.y] for m in self.mounts], dtype=np.float64).reshape(-1, 2)

    @property
    def headings(self) -> FloatArray:
        return np.array([m.heading for m in self.mounts], dtype=np.float64)

    def neighbor_pairs(self) -> list[tuple[int, int]]:
        """(tx, rx) of every path: per transmitter, the direct path then rx at offsets ±1 … ±k
        whose cone overlaps the transmitter's (:meth:`configured_pairs` less
        :meth:`disjoint_pairs`: no echo can go from tx to a wall and back to rx)."""
        return [p for p in self.configured_pairs() if p[0] == p[1] or self._overlaps(*p)]

    def configured_pairs(self) -> list[tuple[int, int]]:
        """Every (tx, rx) the ``neighbors`` setting names: the direct path, then rx at offsets
        ±1 … ±k, whether or not the two cones overlap."""
        n = self.count
        out: list[tuple[int, int]] = []
        for tx in range(n):
            out.append((tx, tx))
            seen = {tx}
            for d in range(1, self.neighbors + 1):
                for rx in (tx - d, tx + d):
                    if self.closed:
                        rx %= n
                    elif not 0 <= rx < n:
                        continue
                    if rx not in seen:
                        seen.add(rx)
                        out.append((tx, rx))
        return out

    def disjoint_pairs(self) -> list[tuple[int, int]]:
        """The configured neighbour pairs (a < b) whose cones never overlap: left out of the
        path set (a rectangular body's corners turn faster than the cone is wide)."""
        return sorted(
            {(min(a, b), max(a, b)) for a, b in self.configured_pairs() if a != b}
            - {(min(a, b), max(a, b)) for a, b in self.neighbor_pairs() if a != b}
        )

    def _overlaps(self, a: int, b: int) -> bool:
        # cones exactly edge to edge (60° apart with 60° cones) share no bearing either
        return overlap(self.mounts[a].heading, self.mounts[b].heading, self.cone)[1] > 1e-9

    def distances(self, path: IntArray, tof_us: FloatArray) -> FloatArray:
        """Range of each echo about its (virtual) sensor: c·t/2 direct, eq. 4.94 cross."""
        p = np.asarray(path, dtype=np.int64)
        tof = np.asarray(tof_us, dtype=np.float64)
        s = self.paths.half_separation[p]
        if tof.ndim == 2:
            s = s[:, None]
        c = self.speed_of_sound
        direct = tof_to_direct_distance(tof, c)
        cross = cross_circle_radius(tof_to_cross_path(tof, c), s)
        return np.where(s == 0.0, direct, cross)


def overlap(h_a: float, h_b: float, cone: float) -> tuple[float, float]:
    """Centre and half-width of the overlap of two cones of full angle ``cone``.

    [a − c/2, a + c/2] ∩ [b − c/2, b + c/2] is centred on the bisector and c − |a − b| wide;
    half-width ≤ 0 means the cones never overlap.
    """
    diff = wrap_angle(h_b - h_a)
    return wrap_angle(h_a + 0.5 * diff), 0.5 * (cone - abs(diff))


def _build_paths(ring: SensorRing) -> EchoPaths:
    pairs = ring.neighbor_pairs()
    n = ring.count
    tx = np.array([p[0] for p in pairs], dtype=np.int64)
    rx = np.array([p[1] for p in pairs], dtype=np.int64)
    pos = ring.positions
    head = ring.headings
    origin = 0.5 * (pos[tx] + pos[rx])
    axis = np.empty(len(pairs))
    half = np.empty(len(pairs))
    for k, (a, b) in enumerate(pairs):
        axis[k], half[k] = overlap(head[a], head[b], ring.cone)
    sep = 0.5 * np.hypot(*(pos[rx] - pos[tx]).T)
    index = np.full((n, n), -1, dtype=np.int64)
    index[tx, rx] = np.arange(len(pairs))
    return EchoPaths(tx, rx, origin, axis, half, sep, index)
