"""The simulated world: map segments as arrays plus the concave corners they form (7.2).

Concave vs convex: where two segments meet (end points within :data:`JOIN_TOL_M`, or an end
point on the other segment's interior, a T-junction), the two wall directions a and b leaving
the junction split the plane into a wedge narrower than 180° and a reflex wedge. Seen from
inside the narrow wedge the junction is a concave dihedral (a corner: retro-reflecting
point); seen from the reflex side it is a convex dihedral (an edge: diffuse, no echo,
dissertation 7.2). A map segment is a thin wall, so both sides may be free space (a
free-standing L-shaped movable wall has a corner on one side and an edge on the other); the
simulator therefore stores every narrow wedge as a corner with its opening (bisector and
half angle) and lets a sensor see it only from inside the opening. Wedges that contain a
third wall leaving the same point, and nearly straight joins (> 175°), are not corners.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.maps.model import LineMap, MapSegment

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

JOIN_TOL_M = 0.01
STRAIGHT_RAD = math.radians(175.0)


@dataclass(frozen=True, slots=True)
class Environment:
    """Segments (S) and concave corners (C) of the world, world frame."""

    p1: FloatArray  # (S, 2)
    p2: FloatArray  # (S, 2)
    laser_visible: BoolArray  # (S,)
    sonar_visible: BoolArray  # (S,)
    reflectivity: FloatArray  # (S,) 0..1, scales the maximal detectable path length
    corners: FloatArray  # (C, 2)
    corner_bisector: FloatArray  # (C,) direction of the opening's bisector into free space
    corner_half_opening: FloatArray  # (C,) half the interior angle (< 90°)
    corner_segments: IntArray  # (C, 2) the two segments forming the corner
    corner_reflectivity: FloatArray  # (C,) the smaller of the two walls' reflectivities

    @property
    def segment_count(self) -> int:
        return int(self.p1.shape[0])

    @property
    def corner_count(self) -> int:
        return int(self.corners.shape[0])

    @staticmethod
    def from_map(m: LineMap) -> Environment:
        return Environment.from_segments(m.segments)

    @staticmethod
    def from_segments(
        segments: Iterable[MapSegment | tuple[Sequence[float], Sequence[float]]],
    ) -> Environment:
        """From map segments or bare ((x1, y1), (x2, y2)) pairs (all visible, reflectivity 1)."""
        segs = [
            s if isinstance(s, MapSegment) else MapSegment(tuple(s[0]), tuple(s[1]))  # type: ignore[arg-type]
            for s in segments
        ]
        p1 = np.array([s.p1 for s in segs], dtype=np.float64).reshape(-1, 2)
        p2 = np.array([s.p2 for s in segs], dtype=np.float64).reshape(-1, 2)
        lv = np.array([s.laser_visible for s in segs], dtype=np.bool_)
        sv = np.array([s.sonar_visible for s in segs], dtype=np.bool_)
        refl = np.array([s.reflectivity for s in segs], dtype=np.float64)
        pts, bis, half, pair = find_corners(p1[sv], p2[sv])
        idx = np.flatnonzero(sv)
        pair = idx[pair] if pair.size else pair
        crefl = np.minimum(refl[pair[:, 0]], refl[pair[:, 1]]) if pair.size else np.zeros(0)
        return Environment(p1, p2, lv, sv, refl, pts, bis, half, pair, crefl)


def find_corners(
    p1: FloatArray, p2: FloatArray, tol: float = JOIN_TOL_M
) -> tuple[FloatArray, FloatArray, FloatArray, IntArray]:
    """Concave corners of a set of segments: (points, bisector, half opening, segment pairs)."""
    n = p1.shape[0]
    junctions: list[FloatArray] = []
    members: list[list[tuple[float, int]]] = []

    def add(point: FloatArray, angle: float, seg: int) -> None:
        for k, q in enumerate(junctions):
            if float(np.hypot(*(q - point))) <= tol:
                if all(s != seg or abs(_wrap(a - angle)) > 1e-9 for a, s in members[k]):
                    members[k].append((angle, seg))
                return
        junctions.append(point.copy())
        members.append([(angle, seg)])

    for i in range(n):
        for a, b in ((p1[i], p2[i]), (p2[i], p1[i])):
            add(a, math.atan2(b[1] - a[1], b[0] - a[0]), i)
    # T-junctions: an end point on the interior of another segment adds both of its directions
    if n > 1:
        e = np.concatenate([p1, p2])  # (2n, 2) end points, row k belongs to segment k mod n
        d = p2 - p1
        ln2 = np.einsum("ij,ij->i", d, d)
        w = np.einsum("kij,ij->ki", e[:, None, :] - p1[None, :, :], d)
        w = w / ln2[None, :]
        foot = p1[None, :, :] + w[:, :, None] * d[None, :, :]
        dist = np.hypot(*(e[:, None, :] - foot).transpose(2, 0, 1))
        inner = np.minimum(w, 1.0 - w) * np.sqrt(ln2)[None, :] > tol
        own = (np.arange(2 * n) % n)[:, None] == np.arange(n)[None, :]
        hit = (w > 0.0) & (w < 1.0) & (dist <= tol) & inner & ~own
        for k, j in zip(*np.nonzero(hit), strict=True):
            ang = math.atan2(d[j, 1], d[j, 0])
            add(e[k], ang, int(j))
            add(e[k], _wrap(ang + math.pi), int(j))
    pts: list[FloatArray] = []
    bis: list[float] = []
    half: list[float] = []
    pair: list[tuple[int, int]] = []
    for q, mem in zip(junctions, members, strict=True):
        if len(mem) < 2:
            continue
        for x in range(len(mem)):
            for y in range(x + 1, len(mem)):
                (aa, sa), (ab, sb) = mem[x], mem[y]
                if sa == sb:
                    continue
                diff = _wrap(ab - aa)
                if abs(diff) >= STRAIGHT_RAD or abs(diff) < 1e-6:
                    continue
                mid = _wrap(aa + 0.5 * diff)
                h = 0.5 * abs(diff)
                inside = any(
                    abs(_wrap(ac - mid)) < h - 1e-9
                    for z, (ac, _) in enumerate(mem)
                    if z not in (x, y)
                )
                if inside:
                    continue
                pts.append(q)
                bis.append(mid)
                half.append(h)
                pair.append((sa, sb))
    return (
        np.array(pts, dtype=np.float64).reshape(-1, 2),
        np.array(bis, dtype=np.float64),
        np.array(half, dtype=np.float64),
        np.array(pair, dtype=np.int64).reshape(-1, 2),
    )


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
