"""The simulated world: map segments as arrays plus the concave corners they form (7.2).

Junctions: two segments touch where their end points are within :data:`JOIN_TOL_M` of each
other (an L), where an end point lies on (or within the tolerance of) the other segment's
interior (a T, also when the wall stops a little short of or overshoots the other), or where
they cross (an X: an overshooting corner or two crossing walls). The junction point is the
intersection of the two wall lines (for an L only when it is within the tolerance of both end
points, otherwise their midpoint), so it does not depend on segment order. Contacts within
the tolerance of each other form one junction.

Concave vs convex: the wall directions leaving a junction (one per wall end at it, two per
wall passing through it: up to four for a crossing) split the plane into wedges. Seen from
inside a wedge narrower than 180° the junction is a concave dihedral (a corner:
retro-reflecting point); seen from outside it is a convex dihedral (an edge: diffuse, no
echo, dissertation 7.2). A map segment is a thin wall, so both sides may be free space (a
free-standing L-shaped movable wall has a corner on one side and an edge on the other); the
simulator therefore stores every wedge between two angularly adjacent wall directions that
is narrower than 175° as a corner with its opening (bisector and half angle) and lets a
sensor see it only from inside the opening. A wedge split by a third wall is two wedges.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from sonard.maps.model import LineMap, MapSegment

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
Contact = tuple[FloatArray, dict[int, set[int]]]  # (point, {segment: directions leaving it})

JOIN_TOL_M = 0.01
STRAIGHT_RAD = math.radians(175.0)
PARALLEL_SIN = 1e-9  # |sin| of the angle between two walls below which they are parallel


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
    corners: list[tuple[FloatArray, float, float, int, int]] = []
    for point, dirs in _junctions(p1, p2, tol):
        if len(dirs) < 2:
            continue
        # wedges between angularly adjacent wall directions (a third wall splits a wedge)
        ring = sorted(dirs)
        for k, (a, sa) in enumerate(ring):
            b, sb = ring[(k + 1) % len(ring)]
            span = (b - a) % (2.0 * math.pi)
            if sa == sb or not 1e-6 < span < STRAIGHT_RAD:
                continue
            corners.append((point, _wrap(a + 0.5 * span), 0.5 * span, sa, sb))
    return (
        np.array([c[0] for c in corners], dtype=np.float64).reshape(-1, 2),
        np.array([c[1] for c in corners], dtype=np.float64),
        np.array([c[2] for c in corners], dtype=np.float64),
        np.array([(c[3], c[4]) for c in corners], dtype=np.int64).reshape(-1, 2),
    )


def _junctions(
    p1: FloatArray, p2: FloatArray, tol: float
) -> list[tuple[FloatArray, list[tuple[float, int]]]]:
    """Junction points with the wall directions leaving them: [(point, [(angle, segment)])].

    Contacts chained within ``tol`` of each other are one junction (at their mean point).
    """
    contacts = _contacts(p1, p2, tol)
    if not contacts:
        return []
    where = np.array([c[0] for c in contacts], dtype=np.float64)
    near = np.hypot(*(where[:, None, :] - where[None, :, :]).transpose(2, 0, 1)) <= tol
    count, label = connected_components(csr_matrix(near), directed=False)
    d = p2 - p1
    out: list[tuple[FloatArray, list[tuple[float, int]]]] = []
    for k in range(count):
        g = [c for c, lab in zip(contacts, label, strict=True) if lab == k]
        point = np.mean(where[label == k], axis=0)
        legs: dict[int, set[int]] = {}
        for _, m in g:
            for seg, signs in m.items():
                legs.setdefault(seg, set()).update(signs)
        dirs = [
            (math.atan2(sign * d[seg, 1], sign * d[seg, 0]), seg)
            for seg in sorted(legs)
            for sign in sorted(legs[seg])
        ]
        out.append((point, dirs))
    return out


def _contacts(p1: FloatArray, p2: FloatArray, tol: float) -> list[Contact]:
    """Pairwise contacts of segments whose bounding boxes (grown by ``tol``) overlap."""
    lo, hi = np.minimum(p1, p2) - tol, np.maximum(p1, p2) + tol
    overlap = np.all((lo[:, None] <= hi[None, :]) & (lo[None, :] <= hi[:, None]), axis=2)
    real = np.hypot(*(p2 - p1).T) > 1e-12  # zero-length segments have no direction
    overlap &= real[:, None] & real[None, :]
    out: list[Contact] = []
    for i, j in zip(*np.nonzero(np.triu(overlap, 1)), strict=True):
        out += _pair_contacts(p1, p2, int(i), int(j), tol)
    return out


def _pair_contacts(p1: FloatArray, p2: FloatArray, i: int, j: int, tol: float) -> list[Contact]:
    """Where segments i and j touch; directions +1 leave towards p2, −1 towards p1.

    L: end points within ``tol``; the point is the wall lines' intersection when it lies within
    ``tol`` of both end points, else the end points' midpoint. T and X: the lines'
    intersection lies within both segments extended by ``tol`` and in the interior (farther
    than ``tol`` from both ends) of at least one; a wall passing through the point leaves it in
    both directions, a wall ending there (within ``tol``) in one. Otherwise an end point within
    ``tol`` of the other's interior (shallow angle or parallel) is a T at that end point.
    """
    di, dj = p2[i] - p1[i], p2[j] - p1[j]
    li, lj = float(np.hypot(*di)), float(np.hypot(*dj))
    ui, uj = di / li, dj / lj
    sin = float(ui[0] * uj[1] - ui[1] * uj[0])
    x: FloatArray | None = None
    ai = aj = 0.0
    if abs(sin) > PARALLEL_SIN:
        w = p1[j] - p1[i]
        ai = float(w[0] * uj[1] - w[1] * uj[0]) / sin  # metres along i from p1[i]
        aj = float(w[0] * ui[1] - w[1] * ui[0]) / sin  # metres along j from p1[j]
        x = p1[i] + ai * ui
    out: list[Contact] = []
    for e, leave_i in ((p1[i], 1), (p2[i], -1)):
        for f, leave_j in ((p1[j], 1), (p2[j], -1)):
            if float(np.hypot(*(e - f))) > tol:
                continue
            if x is not None and max(float(np.hypot(*(x - e))), float(np.hypot(*(x - f)))) <= tol:
                point = x.copy()
            else:
                point = 0.5 * (e + f)
            out.append((point, {i: {leave_i}, j: {leave_j}}))
    if out:
        return out
    if x is not None:
        legs_i, legs_j = _legs(ai, li, tol), _legs(aj, lj, tol)
        if legs_i and legs_j and (len(legs_i) == 2 or len(legs_j) == 2):
            return [(x, {i: legs_i, j: legs_j})]
    # an end point within ``tol`` of the other's interior whose line meets it farther away (a
    # shallow angle, or parallel): a T at the end point
    for a, b, ub, lb in ((i, j, uj, lj), (j, i, ui, li)):
        for e, leave in ((p1[a], 1), (p2[a], -1)):
            r = e - p1[b]
            along = float(r @ ub)
            if abs(float(ub[0] * r[1] - ub[1] * r[0])) <= tol and tol < along < lb - tol:
                out.append((e.copy(), {a: {leave}, b: {1, -1}}))
    return out


def _legs(a: float, length: float, tol: float) -> set[int]:
    """Directions a wall leaves a point ``a`` metres along it (empty: the point is off it)."""
    if a < -tol or a > length + tol:
        return set()
    legs: set[int] = set()
    if a > tol:
        legs.add(-1)
    if a < length - tol:
        legs.add(1)
    if not legs:  # a wall shorter than the tolerance: towards its farther end
        legs.add(1 if a < 0.5 * length else -1)
    return legs


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
