"""Scan-to-local-map alignment of a laser scan's lines: a motion prior for the SLAM filter.

Wheel odometry between two laser scans seconds apart is off by degrees (the CARMEN logs:
2.6–4.4° RMS per step, up to 18°; docs/real-data.md); matched line by line, a few wrong
associations then turn the whole map. A laser scan, however, overlaps the previous ones
almost entirely: aligning the whole scan to the last few scans measures the motion between
them far better than the wheels. This is the usual front end of laser SLAM (scan matching as
the motion model; Lu & Milios 1997, Censi's PL-ICP 2008); here it works on the extracted
lines (4.2), so it needs no raw points and costs O(points · log(reference points)).

:func:`align`:

1. the current scan's segments (robot frame) and the reference segments (world frame, the last
   scans placed at their estimated poses) are sampled every ``spacing_m`` along their length
   (long walls weigh by their length, a chair leg by its few centimetres), each sample with
   the normal of its segment;
2. rotation: the length-weighted histograms of the segment directions (mod π) of the scan at
   the guessed heading and of the reference are correlated over ±``rotation_search_rad``
   (an angle histogram, Hinkel & Knieriemen 1988); the two best shifts and the guess itself
   are the starting headings;
3. from each start, point-to-line ICP: every sample is paired with the nearest reference
   sample (k-d tree) whose segment is parallel within ``max_angle_rad`` and nearer than the
   current correspondence distance (``max_dist_m`` halved each round down to ``min_dist_m``);
   the residual is the distance to the reference segment's line, e = n·(R p + t − a); the
   pose increment solves the Huber-weighted normal equations Σ w JᵀJ δ = −Σ w J e with
   J = [n_x, n_y, n·(R' p)] (Gauss–Newton, a few iterations per round); compiled
   (``sonard/extraction/_laserc.c``) the whole ICP is one call, the nearest samples from a
   grid instead of the k-d tree (the same pairs; :func:`_icp`);
4. the start with the largest inlier weight wins; its covariance is σ² (Σ w JᵀJ)⁻¹ scaled by
   ``spacing_m / correlation_m`` (samples of one segment are not independent: one segment
   per ``correlation_m`` of its length), σ = max(``point_sigma_m``, the weighted RMS of the
   inlier residuals). Too few inliers (``min_inliers`` samples, ``min_inlier_share`` of the
   weight): no result, the filter keeps the odometry.

The result is a pose measurement in the world frame with its covariance; degenerate
directions (a corridor's length) have almost no information and are left to the odometry
by the caller's information-weighted fusion (:func:`fuse_motion`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from sonard.config.localization import ScanMatchConfig
from sonard.landmarks.linalg import inv, solve

try:  # the compiled ICP (sonard/extraction/_laserc.c, built by setup.py; optional)
    from sonard.extraction import _laserc
except ImportError:  # pragma: no cover - no compiler: the numpy reference runs
    _laserc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Samples:
    """Points sampled along segments, with the unit normal of their segment."""

    points: FloatArray  # (m, 2)
    normals: FloatArray  # (m, 2)

    @property
    def size(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True, slots=True)
class Alignment:
    """The aligned pose (world, x y θ), its covariance, and the inliers' support."""

    pose: FloatArray
    cov: FloatArray
    inliers: int
    inlier_share: float
    rms_m: float


def sample_segments(segments: FloatArray, spacing: float) -> Samples:
    """Points every ``spacing`` along each segment (n, 2, 2), at the centres of equal pieces
    (at least one point per segment, at its midpoint), with the segment's unit normal."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    if seg.shape[0] == 0:
        return Samples(np.zeros((0, 2)), np.zeros((0, 2)))
    d = seg[:, 1] - seg[:, 0]
    length = np.hypot(d[:, 0], d[:, 1])
    count = np.maximum(1, np.round(length / spacing).astype(np.int64))
    which = np.repeat(np.arange(seg.shape[0]), count)
    first = np.cumsum(count) - count
    k = np.arange(which.shape[0]) - first[which]
    f = (k + 0.5) / count[which]
    pts = seg[which, 0] + f[:, None] * d[which]
    safe = np.maximum(length, 1e-12)
    normal = np.stack([-d[:, 1] / safe, d[:, 0] / safe], axis=1)
    return Samples(pts, normal[which])


def direction_histogram(segments: FloatArray, bins: int) -> FloatArray:
    """Length-weighted histogram of the segments' directions mod π (``bins`` over [0, π)),
    smoothed by a circular [1, 2, 1] kernel."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    d = seg[:, 1] - seg[:, 0]
    ang = np.mod(np.arctan2(d[:, 1], d[:, 0]), math.pi)
    idx = np.minimum((ang / math.pi * bins).astype(np.int64), bins - 1)
    h = np.bincount(idx, weights=np.hypot(d[:, 0], d[:, 1]), minlength=bins).astype(np.float64)
    return 0.25 * np.roll(h, 1) + 0.5 * h + 0.25 * np.roll(h, -1)


def rotation_candidates(scan_w: FloatArray, ref: FloatArray, search: float,
                        bins: int = 360) -> list[float]:
    """The two best rotations (rad, within ±``search``) that turn the directions of the
    segments ``scan_w`` onto those of ``ref`` (both world frame): circular correlation of the
    direction histograms (:func:`direction_histogram`)."""
    hs = direction_histogram(scan_w, bins)
    hr = direction_histogram(ref, bins)
    step = math.pi / bins
    k_max = min(int(search / step), bins // 2 - 1)
    shifts = np.arange(-k_max, k_max + 1)
    # score(k) = Σ_b hs[b] hr[b + k] (the scan's directions turned by k bins), by the FFT
    corr = np.fft.irfft(np.conj(np.fft.rfft(hs)) * np.fft.rfft(hr), n=bins)
    score = corr[shifts % bins]
    order = np.argsort(-score, kind="stable")
    out: list[float] = []
    for j in order.tolist():
        if score[j] <= 0.0:
            break
        if all(abs(int(shifts[j]) - round(o / step)) > 2 for o in out):
            out.append(float(shifts[j]) * step)
        if len(out) == 2:
            break
    return out


class Reference:
    """The reference of an alignment: world-frame segments sampled, and for the numpy ICP
    in a k-d tree (built when first asked for: the compiled ICP grids the samples itself)."""

    def __init__(self, segments: FloatArray, spacing: float) -> None:
        self.segments = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
        self.samples = sample_segments(self.segments, spacing)
        self._tree: cKDTree | None = None

    @property
    def tree(self) -> cKDTree | None:
        """The samples' k-d tree; ``None`` without samples."""
        if self._tree is None and self.samples.size:
            self._tree = cKDTree(self.samples.points)
        return self._tree


_REG = 1e-9 * np.eye(3)  # the regularisation of the normal equations (the same values each call)


def _rot(theta: float) -> FloatArray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


_Round = tuple[FloatArray, FloatArray, float, FloatArray]  # pose, Σ w JᵀJ, inlier weight, e


class _Query:
    """The reference's normals and points with one extra row for cKDTree's "no neighbour"
    index, each coordinate its own contiguous array (gathers of one column)."""

    def __init__(self, ref: Reference) -> None:
        self.n = ref.samples.size
        normals = np.vstack([ref.samples.normals, np.zeros((1, 2))])
        points = np.vstack([ref.samples.points, np.zeros((1, 2))])
        self.nx, self.ny = normals[:, 0].copy(), normals[:, 1].copy()
        self.px, self.py = points[:, 0].copy(), points[:, 1].copy()


def _icp_round(scan: Samples, ref: Reference, rq: _Query, x: FloatArray, dist: float,
               p: ScanMatchConfig) -> _Round | None:
    """One correspondence-distance round of point-to-line ICP (up to ``iterations``
    Gauss–Newton steps) from ``x``; ``None`` when fewer than 3 samples pair up."""
    tree = ref.tree
    assert tree is not None
    cos_max = math.cos(p.max_angle_rad)
    k = min(3, rq.n)
    x = x.copy()
    out: _Round | None = None
    pts = scan.points
    m = pts.shape[0]
    every = np.arange(m)
    for _ in range(p.iterations):
        rt = _rot(float(x[2])).T
        q = pts @ rt + x[:2]
        nq = scan.normals @ rt
        _, ii = tree.query(q, k=k, distance_upper_bound=dist)
        ii = ii.reshape(m, k)  # rq.n: no neighbour (its normal is 0: not parallel)
        ok = np.abs(rq.nx[ii] * nq[:, 0:1] + rq.ny[ii] * nq[:, 1:2]) >= cos_max
        first = ok.argmax(axis=1)  # the nearest parallel one of each sample's neighbours
        rows = np.flatnonzero(ok[every, first])
        if rows.shape[0] < 3:
            return None
        j = ii[rows, first[rows]]
        nx, ny = rq.nx[j], rq.ny[j]
        qr = q[rows]
        e = nx * (qr[:, 0] - rq.px[j]) + ny * (qr[:, 1] - rq.py[j])
        rp = pts[rows] @ rt  # R p
        jac = np.empty((rows.shape[0], 3))
        jac[:, 0] = nx
        jac[:, 1] = ny
        jac[:, 2] = -nx * rp[:, 1] + ny * rp[:, 0]
        ae = np.abs(e)
        w = np.where(ae <= p.huber_m, 1.0, p.huber_m / np.maximum(ae, 1e-12))
        jw = jac * w[:, None]
        a = jw.T @ jac
        b = jw.T @ e
        try:
            delta = -solve(a + _REG, b)
        except np.linalg.LinAlgError:
            return None
        x = x + delta
        out = (x, a, float(w.sum()), e)
        if abs(delta[2]) < 1e-5 and math.hypot(delta[0], delta[1]) < 1e-4:
            break
    return out


def _icp(scan: Samples, ref: Reference, starts: Sequence[FloatArray],
         p: ScanMatchConfig) -> _Round | None:
    """Point-to-line ICP from each start (:func:`_icp_numpy`), compiled when the kernel is
    built (``_laserc.icp``: the same pairs, steps and decisions, sums and solve in another
    order, so the poses agree to ~1e-15, not to the bit; tests/localization/
    test_scanmatch_kernel.py)."""
    if _laserc is None:
        return _icp_numpy(scan, ref, starts, p)
    return _icp_compiled(scan, ref, starts, p)


def _icp_compiled(scan: Samples, ref: Reference, starts: Sequence[FloatArray],
                  p: ScanMatchConfig) -> _Round | None:
    """:func:`_icp_numpy` in one call of the compiled kernel."""
    x, a = np.empty(3), np.empty((3, 3))
    e = np.empty(scan.size)
    got = _laserc.icp(
        np.ascontiguousarray(scan.points), np.ascontiguousarray(scan.normals),
        np.ascontiguousarray(ref.samples.points), np.ascontiguousarray(ref.samples.normals),
        np.ascontiguousarray(np.asarray(starts, dtype=np.float64).reshape(-1, 3)),
        p.max_dist_m, p.min_dist_m, p.iterations, math.cos(p.max_angle_rad), p.huber_m,
        x, a, e)
    if got is None:
        return None
    count, weight = got
    return x, a, weight, e[:count].copy()


def _icp_numpy(scan: Samples, ref: Reference, starts: Sequence[FloatArray],
               p: ScanMatchConfig) -> _Round | None:
    """Point-to-line ICP from each start, the correspondence distance halved each round from
    ``max_dist_m`` down to ``min_dist_m``; the start with the largest inlier weight wins.
    The starts run round by round: one that has reached the pose of another (1 mm, 0.006°)
    would end there too, and stops."""
    rq = _Query(ref)
    live: list[_Round] = [(np.asarray(x0, dtype=np.float64), np.zeros((3, 3)), 0.0,
                           np.zeros(0)) for x0 in starts]
    dist = p.max_dist_m
    while live:
        nxt: list[_Round] = []
        for st in live:
            out = _icp_round(scan, ref, rq, st[0], dist, p)
            if out is None:
                continue
            twin = next((m for m, o in enumerate(nxt)
                         if abs(float(o[0][2] - out[0][2])) < 1e-4
                         and math.hypot(float(o[0][0] - out[0][0]),
                                        float(o[0][1] - out[0][1])) < 1e-3), None)
            if twin is None:
                nxt.append(out)
            elif out[2] > nxt[twin][2]:
                nxt[twin] = out
        live = nxt
        if dist <= p.min_dist_m:
            break
        dist = max(p.min_dist_m, 0.5 * dist)
    return max(live, key=lambda o: o[2]) if live else None


def align(scan_segments: FloatArray, ref: Reference, guess: FloatArray,
          p: ScanMatchConfig) -> Alignment | None:
    """The pose (world) that lays the scan's segments (robot frame) onto the reference,
    started from ``guess`` (module docstring); ``None`` when it is not supported."""
    seg = np.asarray(scan_segments, dtype=np.float64).reshape(-1, 2, 2)
    if ref.samples.size == 0 or seg.shape[0] == 0:
        return None
    scan = sample_segments(seg, p.spacing_m)
    if scan.size < p.min_inliers:
        return None
    g = np.asarray(guess, dtype=np.float64)
    r = _rot(float(g[2]))
    scan_w = seg @ r.T + g[:2]
    starts = [0.0]
    for d in rotation_candidates(scan_w, ref.segments, p.rotation_search_rad)[:1]:
        if all(abs(d - s) > 0.01 for s in starts):
            starts.append(d)
    x0s = []
    for d in starts:
        x0 = g.copy()
        x0[2] += d  # turned about the robot: the odometry's heading is its weak part
        x0s.append(x0)
    best = _icp(scan, ref, x0s, p)
    if best is None:
        return None
    x, a, w_in, e = best
    share = w_in / scan.size
    inliers = int(np.count_nonzero(np.abs(e) <= p.min_dist_m))
    if inliers < p.min_inliers or share < p.min_inlier_share:
        return None
    rms = float(np.sqrt(np.mean(np.square(np.clip(e, -p.huber_m, p.huber_m)))))
    sigma2 = max(p.point_sigma_m, rms) ** 2 * (p.correlation_m / p.spacing_m)
    # a direction without information (a corridor's length) keeps a huge, finite variance
    cov = sigma2 * inv(a + 1e-9 * (1.0 + np.trace(a)) * np.eye(3))
    cov = 0.5 * (cov + cov.T)
    x[2] = math.atan2(math.sin(float(x[2])), math.cos(float(x[2])))
    return Alignment(x, cov, inliers, share, rms)


def fuse_motion(u_odom: FloatArray, q_odom: FloatArray, u_scan: FloatArray,
                q_scan: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Information-weighted mean of two measurements of one motion (same frame):
    u = Q (Q_o⁻¹ u_o + Q_s⁻¹ u_s), Q = (Q_o⁻¹ + Q_s⁻¹)⁻¹; the heading of ``u_scan`` is first
    taken to the branch nearest the odometry's. Returns (u, Q, K_o = Q Q_o⁻¹), K_o the
    weight of the odometry (∂u/∂u_o)."""
    us = np.asarray(u_scan, dtype=np.float64).copy()
    us[2] = float(u_odom[2]) + math.remainder(float(us[2] - u_odom[2]), 2.0 * math.pi)
    io = inv(q_odom)
    is_ = inv(q_scan)
    q = inv(io + is_)
    q = 0.5 * (q + q.T)
    u = q @ (io @ u_odom + is_ @ us)
    return u, q, q @ io


def segments_of(points: Sequence[tuple[tuple[float, float], tuple[float, float]]]) -> FloatArray:
    """(n, 2, 2) array of segments given as pairs of end points."""
    return np.asarray(points, dtype=np.float64).reshape(-1, 2, 2)
