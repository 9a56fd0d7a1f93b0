"""One scan's walls: accepted readings grouped reading by reading into EDKFs (II-D, III 1–3).

The readings are taken in platform order starting after a rejected step (so a wall is not
cut at the start of the scan). A reading joins the current wall when its point is within
max(``gate_m``, ``gate_sigma`` σ_d) of the current line and its normal estimate θ + side·ψ
within max(``normal_tol_rad``, ``gate_sigma`` σ_ψ) of the line's normal, with at most
``max_skip`` steps since the wall's last reading; otherwise the wall is closed and the
reading starts a new one. Walls with fewer than ``min_readings`` readings are dropped, and
so are walls whose readings disagree with the final line (mean of
((r/σ_d)² + (Δnormal/σ_ψ)²)/2 above ``max_chi2``; r the distance of a fused point from the
line, Δnormal its normal estimate's difference): chance alignments of multipath readings
that slipped through the constraints.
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
    gate_sigma: float = 3.0
    max_skip: int = 3
    min_readings: int = 10
    max_chi2: float = 6.0  # mean squared normalised residual of the readings on the wall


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
            hist: list[FloatArray], max_chi2: float) -> Wall | None:
    u, cov_pq = f.x, f.P
    if not np.all(np.isfinite(u)) or math.hypot(float(u[0]), float(u[1])) == 0.0:
        return None
    line, cov = hesse_cov(u, cov_pq)
    d, th = fused.d[idx], fused.theta[idx]
    r = d * np.cos(th - line.theta) - line.rho
    dn = np.remainder(th + fused.side[idx] * fused.psi[idx] - line.theta + np.pi,
                      2.0 * np.pi) - np.pi
    chi2 = 0.5 * float(np.mean((r / np.maximum(fused.sigma_d[idx], 1e-4)) ** 2
                               + (dn / np.maximum(fused.sigma_psi[idx], 1e-4)) ** 2))
    if chi2 > max_chi2:
        return None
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
            w = _finish(f, idx, fused, hist, rules.max_chi2)
            if w is not None:
                walls.append(w)

    for pos, k in enumerate(_order(fused)):
        if not ok[k]:
            continue
        d, th = float(fused.d[k]), float(fused.theta[k])
        psi, side = float(fused.psi[k]), float(fused.side[k])
        sd = float(fused.sigma_d[k])
        gate = max(rules.gate_m, rules.gate_sigma * sd)
        tol = max(rules.normal_tol_rad, rules.gate_sigma * float(fused.sigma_psi[k]))
        joins = False
        if f is not None and pos - last <= rules.max_skip + 1:
            u = f.x
            normal = math.atan2(float(u[1]), float(u[0]))
            joins = (abs(f.residual(d, th)) < gate
                     and abs(wrap_angle(th + side * psi - normal)) < tol)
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


def fix_ends(walls: Sequence[Wall], boundaries: FloatArray,
             fused: FusedReadings | None = None, inward_rad: float = math.radians(13.0),
             reach_rad: float = math.radians(60.0), occlusion_m: float = 0.10) -> list[Wall]:
    """End points fixed by the camera's boundary bearings (II-E step 3).

    For each end, among the boundaries from ``inward_rad`` inside the sonar end's bearing
    (the outermost fused readings can lie up to β/2 past a wall's end: echoes from the end
    itself) to ``reach_rad`` beyond it, where the ray still meets the line in front, the one
    nearest in bearing to the sonar end; the end moves to where that ray meets the line.
    With ``fused``, a boundary past an accepted reading more than ``occlusion_m`` in front of
    the line is not taken: something nearer hides the wall there (the text leaves the choice
    of boundaries to its reference [11]).
    """
    b = np.asarray(boundaries, dtype=np.float64).reshape(-1)
    occ_b = occ_r = np.zeros(0)
    if fused is not None:
        ok = fused.accepted
        occ_b, occ_r = fused.theta[ok], fused.d[ok]
    out: list[Wall] = []
    for w in walls:
        ends = [w.p1, w.p2]
        fixed = [False, False]
        for e, sign in ((0, -1.0), (1, 1.0)):
            if b.size == 0:
                continue
            b_end = _bearing(ends[e])
            rel = sign * _wrap(b - b_end)
            to_normal = _wrap(b - w.line.theta)
            cand = (rel > -inward_rad) & (rel < reach_rad) & (np.abs(to_normal) < math.radians(85))
            if occ_b.size:
                o_rel = sign * _wrap(occ_b - b_end)
                o_n = _wrap(occ_b - w.line.theta)
                with np.errstate(divide="ignore", invalid="ignore"):
                    r_line = np.where(np.cos(o_n) > 0.05, w.line.rho / np.cos(o_n), np.inf)
                hides = (o_rel > 0.0) & (occ_r < r_line - occlusion_m)
                if np.any(hides):
                    cand &= rel < float(np.min(o_rel[hides]))
            if not np.any(cand):
                continue
            k = int(np.flatnonzero(cand)[np.argmin(np.abs(rel[cand]))])
            r = w.line.rho / math.cos(float(to_normal[k]))
            ends[e] = (r * math.cos(float(b[k])), r * math.sin(float(b[k])))
            fixed[e] = True
        out.append(replace(w, p1=ends[0], p2=ends[1], camera_ends=(fixed[0], fixed[1])))
    return out


def _wrap(a: FloatArray) -> FloatArray:
    out: FloatArray = np.remainder(np.asarray(a, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi
    return out
