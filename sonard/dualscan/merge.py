"""Song & Tang's ``similar`` and Kalman ``merge`` of two world-frame segments (section III).

A segment is u = (p, q) with covariance P (p·x + q·y = 1) and two end points on the line.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from sonard.dualscan.pq import hesse_from_pq
from sonard.geometry.lines import Line

T = TypeVar("T")

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PQSegment:
    """A segment p·x + q·y = 1 with its (p, q) covariance and end points."""

    u: FloatArray
    cov: FloatArray
    p1: tuple[float, float]
    p2: tuple[float, float]
    observations: int = 1

    @property
    def line(self) -> Line:
        return hesse_from_pq(self.u)

    @property
    def ends(self) -> FloatArray:
        return np.array([self.p1, self.p2], dtype=np.float64)


def _dist(u: FloatArray, pts: FloatArray) -> FloatArray:
    """Distances of points (n, 2) from p·x + q·y = 1."""
    out: FloatArray = np.abs(pts @ u - 1.0) / float(np.hypot(u[0], u[1]))
    return out


def _along(line: Line, pts: FloatArray) -> FloatArray:
    d = np.array([-math.sin(line.theta), math.cos(line.theta)])
    out: FloatArray = pts @ d
    return out


def angle_between(a: PQSegment, b: PQSegment) -> float:
    """Angle between the two lines (0..π/2)."""
    d = abs(math.atan2(float(a.u[0] * b.u[1] - a.u[1] * b.u[0]), float(a.u @ b.u)))
    return min(d, math.pi - d)


def gap(a: PQSegment, b: PQSegment) -> float:
    """Distance between the two nearest ends when the projections do not overlap, else 0."""
    la = a.line
    sa, sb = _along(la, a.ends), _along(la, b.ends)
    if max(sb.min() - sa.max(), sa.min() - sb.max()) <= 0.0:
        return 0.0
    return float(min(math.dist(p, r) for p in (a.p1, a.p2) for r in (b.p1, b.p2)))


def similar(a: PQSegment, b: PQSegment, theta_s: float, d_s: float, d_p: float) -> bool:
    """The four conditions of section III.

    1) the angle between the lines is below θs; 2) each end of ``a`` is within ds of ``b``'s
    line; 3) each end of ``b`` within ds of ``a``'s line; 4) when the projections do not
    overlap, the two nearest ends are less than dp apart.
    """
    if angle_between(a, b) >= theta_s:
        return False
    if float(_dist(b.u, a.ends).max()) >= d_s or float(_dist(a.u, b.ends).max()) >= d_s:
        return False
    return gap(a, b) < d_p


def merge(a: PQSegment, b: PQSegment) -> PQSegment:
    """The DKF merge: K = P_a (P_a + P_b)⁻¹, u = u_a + K (u_b − u_a), P = P_a − K P_a.

    The end points are the outermost projections of all four ends on the merged line.
    """
    s = a.cov + b.cov
    k = np.linalg.solve(s.T, a.cov.T).T
    u = a.u + k @ (b.u - a.u)
    p = a.cov - k @ a.cov
    p = 0.5 * (p + p.T)
    line = hesse_from_pq(u)
    pts = line.project(np.vstack([a.ends, b.ends]))
    t = _along(line, pts)
    lo, hi = int(np.argmin(t)), int(np.argmax(t))
    return PQSegment(u=u, cov=p, p1=(float(pts[lo, 0]), float(pts[lo, 1])),
                     p2=(float(pts[hi, 0]), float(pts[hi, 1])),
                     observations=a.observations + b.observations)


def merge_until_stable(items: list[T], is_similar: Callable[[T, T], bool],
                       merged: Callable[[T, T], T]) -> list[T]:
    """Step 6 of section III's loop: merge the first similar pair in order until none is left."""
    changed = True
    while changed:
        changed = False
        out: list[T] = []
        for s in items:
            for k, o in enumerate(out):
                if is_similar(o, s):
                    out[k] = merged(o, s)
                    changed = True
                    break
            else:
                out.append(s)
        items = out
    return items


def merge_all(segments: list[PQSegment], theta_s: float, d_s: float,
              d_p: float) -> list[PQSegment]:
    """Step 6 of section III: merge similar pairs until none is left (most observed first)."""
    items = sorted(segments, key=lambda s: -s.observations)
    return merge_until_stable(items, lambda a, b: similar(a, b, theta_s, d_s, d_p), merge)
