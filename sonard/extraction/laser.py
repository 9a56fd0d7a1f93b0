"""Polygonal model from a laser scan by orthogonal regression (dissertation 4.2, Fig. 4.4–4.6).

The scan (robot frame) is one list of points in bearing order. From the first point on, the
list up to its end is fitted (eq. 4.3–4.12); while the RMSE exceeds the threshold the list is
cut at the point farthest from the chord through its first and last point, and the part up
to that point is fitted again. An accepted group ends at its dividing point, which starts the
next group. A full 360° scan is then closed by fusing the last and the first group (Fig. 4.6).
Consecutive lines are intersected into segments; segments with ρ < 0.4 m or bridging a scanner
transition are pseudo segments. Groups never span a gap in the scan (no returns, or a jump
between consecutive samples, :func:`scan_breaks`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.config.extraction import LaserLinesConfig
from sonard.cycles.model import LaserScan
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle

try:  # the compiled split (sonard/extraction/_laserc.c, built by setup.py; optional)
    from sonard.extraction import _laserc
except ImportError:  # pragma: no cover - no compiler: the numpy reference runs
    _laserc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]
Point = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Fit:
    """An orthogonal regression line (eq. 4.4–4.6) and its RMSE (4.12)."""

    rho: float
    theta: float
    rmse: float


def fit_line(pts: FloatArray) -> Fit:
    """Closed-form orthogonal regression of points (n, 2).

    θ = ½·atan2(−2 Sxy, Syy − Sxx) (4.5), ρ = x̄ cos θ + ȳ sin θ (4.4),
    SSE = ½ (Sxx + Syy − sqrt(4 Sxy² + (Syy − Sxx)²)) (4.6), RMSE = sqrt(SSE / n) (4.12).
    """
    n = pts.shape[0]
    mean = np.add.reduce(pts, axis=0) / n  # pts.mean(axis=0) without its Python wrapper
    d = pts - mean
    sxx = float(d[:, 0] @ d[:, 0])  # eq. 4.9
    syy = float(d[:, 1] @ d[:, 1])  # eq. 4.10
    sxy = float(d[:, 0] @ d[:, 1])  # eq. 4.11
    theta = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)
    rho = float(mean[0]) * math.cos(theta) + float(mean[1]) * math.sin(theta)
    sse = 0.5 * (sxx + syy - math.sqrt(4.0 * sxy * sxy + (syy - sxx) ** 2))
    return Fit(rho, theta, math.sqrt(max(sse, 0.0) / n))


def _farthest(pts: FloatArray, i: int, j: int) -> int:
    """Index in (i, j) of the point farthest from the chord through points i and j."""
    a, b = pts[i], pts[j]
    d = b - a
    norm = math.hypot(float(d[0]), float(d[1]))
    mid = pts[i + 1 : j]
    if norm == 0.0:
        dist = np.hypot(mid[:, 0] - a[0], mid[:, 1] - a[1])
    else:
        dist = np.abs(d[0] * (mid[:, 1] - a[1]) - d[1] * (mid[:, 0] - a[0])) / norm
    return i + 1 + int(np.argmax(dist))


def split_groups(
    pts: FloatArray, rmse_max: float, split_first: bool = False
) -> list[tuple[int, int]]:
    """Groups [i, j] (inclusive, sharing their dividing points) of the points in order.

    ``split_first``: cut the whole list once before the first fit (a closed 360° scan is never
    one line; the text draws the first chord through the first and last sample).
    :func:`_split_groups_numpy`, compiled when the kernel is built (``_laserc.split_groups``:
    the same operations, the same groups to the bit).
    """
    if _laserc is None:
        return _split_groups_numpy(pts, rmse_max, split_first)
    p = np.ascontiguousarray(pts, dtype=np.float64)
    out = np.empty(2 * max(p.shape[0] - 1, 0), dtype=np.int64)
    n = _laserc.split_groups(p, rmse_max, split_first, out)
    g: list[int] = out[: 2 * n].tolist()
    return list(zip(g[0::2], g[1::2], strict=True))


def _split_groups_numpy(
    pts: FloatArray, rmse_max: float, split_first: bool = False
) -> list[tuple[int, int]]:
    """:func:`split_groups` in numpy and scalars: the reference and the fallback."""
    m = pts.shape[0]
    groups: list[tuple[int, int]] = []
    start = 0
    first = split_first
    rmse = _prefix_rmse(pts)
    while start < m - 1:
        end = m - 1
        if first and end - start >= 2:
            end = _farthest(pts, start, end)
        first = False
        while end - start >= 2 and rmse(start, end) >= rmse_max:
            end = _farthest(pts, start, end)
        groups.append((start, end))
        start = end
    return groups


def _prefix_rmse(pts: FloatArray) -> Callable[[int, int], float]:
    """The RMSE (4.6, 4.12) of :func:`fit_line` of any points [i, j] (inclusive) in O(1):
    prefix sums of x, y, x², y², xy (taken about the first point, which keeps the centred
    sums (4.9–4.11) well conditioned), evaluated in scalars."""
    q = pts - pts[0]
    zero = np.zeros((1, 5))
    c = np.concatenate([zero, np.cumsum(np.stack(
        [q[:, 0], q[:, 1], q[:, 0] * q[:, 0], q[:, 1] * q[:, 1], q[:, 0] * q[:, 1]], axis=1),
        axis=0)]).tolist()

    def rmse(i: int, j: int) -> float:
        a, b = c[i], c[j + 1]
        n = j - i + 1
        sx, sy = b[0] - a[0], b[1] - a[1]
        sxx = b[2] - a[2] - sx * sx / n  # eq. 4.9
        syy = b[3] - a[3] - sy * sy / n  # eq. 4.10
        sxy = b[4] - a[4] - sx * sy / n  # eq. 4.11
        sse = 0.5 * (sxx + syy - math.sqrt(4.0 * sxy * sxy + (syy - sxx) ** 2))
        return math.sqrt(max(sse, 0.0) / n)

    return rmse


def _intersect(a: Line, b: Line) -> Point | None:
    det = math.sin(b.theta - a.theta)
    if abs(det) < math.sin(math.radians(5.0)):
        return None  # nearly parallel: the intersection says nothing
    x = (a.rho * math.sin(b.theta) - b.rho * math.sin(a.theta)) / det
    y = (b.rho * math.cos(a.theta) - a.rho * math.cos(b.theta)) / det
    return (x, y)


def _project(line: Line, p: FloatArray) -> Point:
    """:meth:`Line.project` of one point, in scalars (the same operations)."""
    x, y = float(p[0]), float(p[1])
    c, s = math.cos(line.theta), math.sin(line.theta)
    d = x * c + y * s - line.rho
    return (x - d * c, y - d * s)


def line_covariance(
    line: Line, pts: FloatArray, bearings: FloatArray, sigma_r: float
) -> FloatArray:
    """(ρ, θ) covariance of a regression line from the range noise of its points.

    A point's range error σr moves it by σr·|cos α| across the line (α between the beam and
    the normal). Rotating about the centroid and shifting along the normal are independent:
    var θ = σ²/Σ(tᵢ − t̄)², var ρ = σ²/n + t̄²·var θ, cov = t̄·var θ with t the coordinate
    along the line direction (−sin θ, cos θ) and σ² the mean perpendicular variance.
    """
    c, s = math.cos(line.theta), math.sin(line.theta)
    cos_a = np.cos(bearings - line.theta)
    sigma2 = float(np.mean((sigma_r * cos_a) ** 2))
    sigma2 = max(sigma2, (0.1 * sigma_r) ** 2)
    t = -pts[:, 0] * s + pts[:, 1] * c
    tm = float(t.mean())
    stt = max(float(((t - tm) ** 2).sum()), 1e-12)
    var_t = sigma2 / stt
    n = pts.shape[0]
    return np.array([[sigma2 / n + tm * tm * var_t, tm * var_t], [tm * var_t, var_t]])


def model_error(line: Line, pts: FloatArray, sigma_m: float, sigma_theta: float) -> FloatArray:
    """(ρ, θ) covariance of an error σ_m across the line at the points' centroid and σ_θ of
    its direction: var ρ = σ_m² + t̄² σ_θ², cov = t̄ σ_θ² (t̄ the centroid along the line, as
    in :func:`line_covariance`)."""
    tm = float(np.mean(-pts[:, 0] * math.sin(line.theta) + pts[:, 1] * math.cos(line.theta)))
    b = sigma_theta * sigma_theta
    return np.array([[sigma_m * sigma_m + tm * tm * b, tm * b], [tm * b, b]])


def extract_laser(scan: LaserScan, cfg: LaserLinesConfig) -> list[ExtractedLine]:
    """Real and pseudo segments of a scan's polygonal model (robot frame).

    The samples are first cut into runs at breaks (:func:`scan_breaks`): a group never spans
    a run of beams without return (glass, open space) nor a jump between consecutive samples.
    A closed 360° scan without any break is one cyclic list (wrap-around fusion, Fig. 4.6).
    Each break is bridged by a pseudo segment between the samples either side of it.
    """
    ok = np.isfinite(scan.ranges) & (scan.ranges > 0.0)
    beam = np.flatnonzero(ok)
    bearings = scan.angles[ok]
    r = scan.ranges[ok]
    pts = np.stack([r * np.cos(bearings), r * np.sin(bearings)], axis=1)
    m = pts.shape[0]
    if m < 2:
        return []
    n_beams = scan.ranges.shape[0]
    span = abs(scan.angle_increment) * n_beams
    closed = span >= 2.0 * math.pi - 1.5 * abs(scan.angle_increment)
    brk = scan_breaks(pts, r, beam, n_beams, abs(scan.angle_increment), closed, cfg)
    if closed and not brk.any():
        groups = split_groups(pts, cfg.rmse_max_m, split_first=True)
        if len(groups) >= 2:
            groups = _fuse(pts, groups, cfg.rmse_max_m)
        lines = []
        for i, j in groups:
            idx = _indices(i, j, m)
            f = fit_line(pts[idx])
            lines.append((Line.normalized(f.rho, f.theta), idx))
        return _segments(lines, pts, bearings, True, cfg)
    # brk[k]: a break between sample k and the next (k = m − 1: the wrap to sample 0).
    cuts = np.flatnonzero(brk[: m - 1]) + 1
    runs = [np.arange(a, b, dtype=np.int64) for a, b in zip([0, *cuts], [*cuts, m], strict=True)]
    if closed and not brk[m - 1] and len(runs) > 1:
        runs[0] = np.concatenate([runs.pop(), runs[0]])  # the last run continues the first
    pieces: list[list[tuple[Line, NDArray[np.int64]]] | ExtractedLine] = []
    for k, run in enumerate(runs):
        if run.shape[0] >= 2:
            lines = []
            for i, j in split_groups(pts[run], cfg.rmse_max_m):
                idx = run[i : j + 1]
                f = fit_line(pts[idx])
                lines.append((Line.normalized(f.rho, f.theta), idx))
            pieces.append(lines)
        if closed or k < len(runs) - 1:
            bridge = _bridge(pts, bearings, int(run[-1]), int(runs[(k + 1) % len(runs)][0]), cfg)
            if bridge is not None:
                pieces.append(bridge)
    # the covariances of all runs' lines at once, then the segments in scan order
    kept = [g for piece in pieces if isinstance(piece, list) for g in piece
            if g[1].shape[0] >= cfg.min_points]
    covs = iter(_covariances(kept, pts, bearings, cfg))
    out: list[ExtractedLine] = []
    for piece in pieces:
        if isinstance(piece, list):
            out += _segments(piece, pts, bearings, False, cfg, covs)
        else:
            out.append(piece)
    return out


def _bridge(
    pts: FloatArray, bearings: FloatArray, a: int, b: int, cfg: LaserLinesConfig
) -> ExtractedLine | None:
    """The pseudo segment across a break, from the last sample of a run to the first of the
    next (no surface was measured between them: the polygon closes, the map skips it)."""
    p, q = pts[a], pts[b]
    if a == b or math.hypot(float(q[0] - p[0]), float(q[1] - p[1])) < 1e-9:
        return None
    px, py, qx, qy = float(p[0]), float(p[1]), float(q[0]), float(q[1])
    line = Line.through((px, py), (qx, qy))
    cov = _two_point_covariance(line, px, py, qx, qy, float(bearings[a]), float(bearings[b]),
                                cfg.range_sigma_m)
    return ExtractedLine("laser", line, cov, (px, py), (qx, qy), (), True)


def _two_point_covariance(line: Line, px: float, py: float, qx: float, qy: float,
                          bp: float, bq: float, sigma_r: float) -> FloatArray:
    """:func:`line_covariance` of the line through two points, in scalars."""
    c, s = math.cos(line.theta), math.sin(line.theta)
    sigma2 = 0.5 * ((sigma_r * math.cos(bp - line.theta)) ** 2
                    + (sigma_r * math.cos(bq - line.theta)) ** 2)
    sigma2 = max(sigma2, (0.1 * sigma_r) ** 2)
    tp, tq = -px * s + py * c, -qx * s + qy * c
    tm = 0.5 * (tp + tq)
    stt = max((tp - tm) ** 2 + (tq - tm) ** 2, 1e-12)
    var_t = sigma2 / stt
    return np.array([[sigma2 / 2 + tm * tm * var_t, tm * var_t], [tm * var_t, var_t]])


def scan_breaks(
    pts: FloatArray,
    r: FloatArray,
    beam: NDArray[np.int64],
    n_beams: int,
    step: float,
    closed: bool,
    cfg: LaserLinesConfig,
) -> NDArray[np.bool_]:
    """brk[k]: whether samples k and k + 1 (k = m − 1: the last and, for a closed scan, the
    first) belong to different runs: ≥ ``gap_beams`` beams without return lie between them
    (a single missing beam is a dropout and does not break), or they are
    farther apart than max(``gap_min_m``, ``gap_factor`` · r · Δφ) with r the larger range
    (a surface seen at incidence α spaces its samples r·Δφ/cos α; the factor admits
    α up to acos(1/factor)). An open scan always breaks after its last sample.
    """
    m = pts.shape[0]
    nxt = np.roll(np.arange(m), -1)
    skipped = (beam[nxt] - beam) % n_beams > cfg.gap_beams  # a run of beams without return
    if m == 1:
        skipped[:] = True
    dist = np.hypot(*(pts[nxt] - pts).T)
    limit = np.maximum(cfg.gap_min_m, cfg.gap_factor * np.maximum(r, r[nxt]) * step)
    out: NDArray[np.bool_] = skipped | (dist > limit)
    if not closed:
        out[m - 1] = True
    return out


def _indices(i: int, j: int, m: int) -> NDArray[np.int64]:
    """Point indices of group [i, j]; j < i wraps past the end of the list."""
    if j >= i:
        return np.arange(i, j + 1, dtype=np.int64)
    return np.concatenate([np.arange(i, m), np.arange(0, j + 1)]).astype(np.int64)


def _fuse(pts: FloatArray, groups: list[tuple[int, int]], rmse_max: float) -> list[tuple[int, int]]:
    """Close the polygon: fit the last and first groups as one list (Fig. 4.6)."""
    m = pts.shape[0]
    (i_last, _), (_, j_first) = groups[-1], groups[0]
    idx = _indices(i_last, j_first, m)
    sub = split_groups(pts[idx], rmse_max)
    fused = [((i_last + a) % m, (i_last + b) % m) for a, b in sub]
    return fused + groups[1:-1]  # cyclic order: the fused groups end where groups[1] starts


def _segments(
    lines: list[tuple[Line, NDArray[np.int64]]],
    pts: FloatArray,
    bearings: FloatArray,
    closed: bool,
    cfg: LaserLinesConfig,
    covs: Iterator[FloatArray] | None = None,
) -> list[ExtractedLine]:
    """End points at the intersections of consecutive lines, falling back on the projected
    end samples where consecutive lines are nearly parallel or meet far from the samples.
    ``covs``: the covariances of the lines with at least ``min_points`` points, in order
    (:func:`_covariances`; computed here when not given)."""
    n = len(lines)
    out: list[ExtractedLine] = []
    transitions = [math.radians(a) for a in cfg.transitions_deg]
    tol = math.radians(cfg.transition_tol_deg)
    keep = [k for k, (_, idx) in enumerate(lines) if idx.shape[0] >= cfg.min_points]
    if covs is None:
        covs = iter(_covariances([lines[k] for k in keep], pts, bearings, cfg))
    for k in keep:
        cov = next(covs)
        line, idx = lines[k]
        first, last = pts[idx[0]], pts[idx[-1]]
        p1 = _end(line, lines[k - 1][0] if closed or k > 0 else None, first)
        p2 = _end(line, lines[(k + 1) % n][0] if closed or k < n - 1 else None, last)
        pseudo = line.rho < cfg.pseudo_rho_m or _bridges(
            float(bearings[idx[0]]), float(bearings[idx[-1]]), transitions, tol
        )
        out.append(ExtractedLine("laser", line, cov, p1, p2, (), pseudo))
    return out


def _covariances(lines: list[tuple[Line, NDArray[np.int64]]], pts: FloatArray,
                 bearings: FloatArray, cfg: LaserLinesConfig) -> FloatArray:
    """(k, 2, 2): :func:`line_covariance` + :func:`model_error` of each line from its points,
    all lines at once (sums over each line's points by ``np.add.reduceat``)."""
    k = len(lines)
    if k == 0:
        return np.zeros((0, 2, 2))
    idx = np.concatenate([i for _, i in lines])
    count = np.array([i.shape[0] for _, i in lines], dtype=np.int64)
    start = np.cumsum(count) - count
    theta = np.array([ln.theta for ln, _ in lines], dtype=np.float64)
    th = np.repeat(theta, count)
    p = pts[idx]
    sigma_r = cfg.range_sigma_m
    cos_a = np.cos(bearings[idx] - th)
    sigma2 = np.add.reduceat((sigma_r * cos_a) ** 2, start) / count
    sigma2 = np.maximum(sigma2, (0.1 * sigma_r) ** 2)
    t = -p[:, 0] * np.sin(th) + p[:, 1] * np.cos(th)  # along each line
    tm = np.add.reduceat(t, start) / count
    stt = np.maximum(np.add.reduceat((t - np.repeat(tm, count)) ** 2, start), 1e-12)
    var_t = sigma2 / stt
    b = cfg.line_sigma_theta_rad ** 2
    out = np.empty((k, 2, 2))
    out[:, 0, 0] = sigma2 / count + tm * tm * var_t + cfg.line_sigma_m ** 2 + tm * tm * b
    out[:, 0, 1] = out[:, 1, 0] = tm * var_t + tm * b
    out[:, 1, 1] = var_t + b
    return out


def _end(line: Line, other: Line | None, sample: FloatArray) -> Point:
    if other is not None:
        q = _intersect(line, other)
        if q is not None and math.hypot(q[0] - sample[0], q[1] - sample[1]) <= 0.5:
            return q
    return _project(line, sample)


def _bridges(b1: float, b2: float, transitions: list[float], tol: float) -> bool:
    """Whether a group's first and last samples sit on either side of a scanner transition,
    each within ``tol`` of it (the endpoints coincide with the scanners' limit angles)."""
    for a in transitions:
        d1, d2 = wrap_angle(b1 - a), wrap_angle(b2 - a)
        if d1 <= 0.0 <= d2 and -d1 <= tol and d2 <= tol:
            return True
    return False
