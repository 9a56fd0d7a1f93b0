"""One scan's walls: accepted readings grouped reading by reading into EDKFs (II-D, III 1–3).

The readings are taken in platform order starting after a rejected step (so a wall is not
cut at the start of the scan). A reading joins the current wall when its point is within
``gate_m`` of the current line and its normal estimate θ + side·ψ within ``normal_tol_rad``
of the line's normal, with at most ``max_skip`` steps since the wall's last reading;
otherwise the wall is closed and the reading starts a new one. Walls with fewer than
``min_readings`` readings are dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from sonard.dualscan.edkf import WallFilter
from sonard.dualscan.fused import FusedReadings
from sonard.dualscan.geometry import DualScanner
from sonard.dualscan.pq import hesse_cov
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class WallRules:
    """Grouping of readings into walls."""

    gate_m: float = 0.05
    normal_tol_rad: float = math.radians(15.0)
    max_skip: int = 3
    min_readings: int = 5


@dataclass(frozen=True, slots=True)
class Wall:
    """A wall estimated in one scan, robot frame.

    ``u``/``cov_pq``: the EDKF's (p, q) and covariance; ``line``/``cov``: the Hesse form and
    its (ρ, θ) covariance; ``p1``/``p2``: end points on the line, ordered counter-clockwise
    (sonar-only: the outermost fused points; :func:`fix_ends` moves them onto the camera's
    boundaries); ``steps``: the readings' step indices; ``history``: (p, q) after each reading.
    """

    u: FloatArray
    cov_pq: FloatArray
    line: Line
    cov: FloatArray
    p1: tuple[float, float]
    p2: tuple[float, float]
    steps: tuple[int, ...]
    history: FloatArray
    camera_ends: tuple[bool, bool] = (False, False)

    def as_extracted(self) -> ExtractedLine:
        """The wall as a line of the rest of sonard (interfaces.md section 5, ``edkf``)."""
        return ExtractedLine(method="edkf", line=self.line, cov=self.cov, p1=self.p1, p2=self.p2)


def _order(fused: FusedReadings) -> NDArray[np.intp]:
    """Step indices of the scan starting just after a rejected step."""
    n = fused.theta.size
    rejected = np.flatnonzero(~fused.accepted)
    start = int(rejected[0]) + 1 if rejected.size else 0
    out: NDArray[np.intp] = (np.arange(n) + start) % n
    return out


def _bearing(pt: tuple[float, float]) -> float:
    return math.atan2(pt[1], pt[0])


def _finish(f: WallFilter, idx: list[int], fused: FusedReadings,
            hist: list[FloatArray]) -> Wall | None:
    u, cov_pq = f.x, f.P
    if not np.all(np.isfinite(u)) or math.hypot(float(u[0]), float(u[1])) == 0.0:
        return None
    line, cov = hesse_cov(u, cov_pq)
    d, th = fused.d[idx], fused.theta[idx]
    pts = line.project(np.stack([d * np.cos(th), d * np.sin(th)], axis=1))
    # counter-clockwise order about the origin: relative bearings from the normal
    rel = np.array([wrap_angle(math.atan2(p[1], p[0]) - line.theta) for p in pts])
    lo, hi = int(np.argmin(rel)), int(np.argmax(rel))
    return Wall(u=u, cov_pq=cov_pq, line=line, cov=cov,
                p1=(float(pts[lo, 0]), float(pts[lo, 1])),
                p2=(float(pts[hi, 0]), float(pts[hi, 1])),
                steps=tuple(idx), history=np.array(hist))


def extract_walls(fused: FusedReadings, g: DualScanner,
                  rules: WallRules | None = None) -> list[Wall]:
    """Group the accepted readings into walls, one EDKF each, fed reading by reading."""
    rules = rules or WallRules()
    ok = fused.accepted
    walls: list[Wall] = []
    f: WallFilter | None = None
    idx: list[int] = []
    hist: list[FloatArray] = []
    last = -(10**9)

    def close() -> None:
        if f is not None and len(idx) >= rules.min_readings:
            w = _finish(f, idx, fused, hist)
            if w is not None:
                walls.append(w)

    for pos, k in enumerate(_order(fused)):
        if not ok[k]:
            continue
        d, th = float(fused.d[k]), float(fused.theta[k])
        psi, side = float(fused.psi[k]), float(fused.side[k])
        sd = float(fused.sigma_d[k])
        joins = False
        if f is not None and pos - last <= rules.max_skip + 1:
            u = f.x
            normal = math.atan2(float(u[1]), float(u[0]))
            joins = (abs(f.residual(d, th)) < rules.gate_m
                     and abs(wrap_angle(th + side * psi - normal)) < rules.normal_tol_rad)
        if not joins:
            close()
            f = WallFilter.from_reading(d, th, psi, side)
            idx, hist = [], []
        assert f is not None
        f.update(d, th, max(sd, 1e-4), max(g.sigma_angle_rad, 1e-6))
        idx.append(int(k))
        hist.append(f.x)
        last = pos
    close()
    return walls


def fix_ends(walls: Sequence[Wall], boundaries: FloatArray, inward_rad: float = 0.07,
             reach_rad: float = math.radians(60.0)) -> list[Wall]:
    """End points fixed by the camera's boundary bearings (II-E step 3).

    For each end, the boundary nearest to the sonar end's bearing, searched outward (away
    from the wall's middle) from ``inward_rad`` inside the end up to ``reach_rad`` beyond it,
    where the ray still meets the line in front; the end moves to that intersection.
    """
    b = np.asarray(boundaries, dtype=np.float64).reshape(-1)
    out: list[Wall] = []
    for w in walls:
        ends = [w.p1, w.p2]
        fixed = [False, False]
        for e, sign in ((0, -1.0), (1, 1.0)):
            if b.size == 0:
                continue
            b_end = _bearing(ends[e])
            rel = sign * np.array([wrap_angle(float(x) - b_end) for x in b])
            # relative to the normal: the ray meets the line in front while |·| < 90°
            to_normal = np.array([wrap_angle(float(x) - w.line.theta) for x in b])
            cand = (rel > -inward_rad) & (rel < reach_rad) & (np.abs(to_normal) < math.radians(85))
            if not np.any(cand):
                continue
            k = int(np.flatnonzero(cand)[np.argmin(rel[cand])])
            r = w.line.rho / math.cos(to_normal[k])
            ends[e] = (r * math.cos(float(b[k])), r * math.sin(float(b[k])))
            fixed[e] = True
        out.append(replace(w, p1=ends[0], p2=ends[1], camera_ends=(fixed[0], fixed[1])))
    return out
