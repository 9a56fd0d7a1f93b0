"""Parameter space clustering (dissertation 4.3.1, Fig. 4.9, 4.10; docs/extraction-psc.md).

Every echo arc — the circle of a direct echo, the ellipse of a cross echo, limited to the
path's detection domain — is cut into np equidistant points; at each point a potential
reflecting line perpendicular to the reflection line to the (real or virtual) sensor is Hough
transformed into (ρ, θ), accumulated in a grid A, low-pass filtered into B (11 × 11 zero-phase
FIR, Hamming window, fc/fN = 0.2, eq. 4.13–4.14), thresholded and clustered by 8-connected
components; the cluster centres (4.15–4.16) and covariances (4.17) are the lines. Everything
is vectorised over all echoes at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage, signal

from sonard.config.extraction import PSCConfig
from sonard.extraction.corners import corner_lines, corner_lines_one_wall
from sonard.extraction.echoes import EchoSet
from sonard.extraction.endpoints import segment_endpoints
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angles
from sonard.geometry.ring import SensorRing

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "ArcPoints",
    "PSCStages",
    "corner_lines",
    "corner_lines_one_wall",
    "discretise_arcs",
    "extract_psc",
    "psc_stages",
]

TWO_PI = 2.0 * math.pi
_EIGHT = np.ones((3, 3), dtype=np.int64)


@dataclass(frozen=True, slots=True)
class ArcPoints:
    """The discretised echo arcs: (E, np) arrays; row e belongs to echo e."""

    points: FloatArray  # (E, np, 2) points on the arcs, robot frame
    rho: FloatArray  # (E, np) potential reflecting line through each point, ρ ≥ 0
    theta: FloatArray  # (E, np) its normal angle in (−π, π]


@dataclass(frozen=True, slots=True)
class PSCStages:
    """Every intermediate of one PSC run (for plots and tests)."""

    arcs: ArcPoints
    grid_a: FloatArray  # (R, T) votes, rows ρ, columns θ
    grid_b: FloatArray  # (R, T) low-pass filtered
    labels: IntArray  # (R, T) merged connected components of B ≥ threshold, 0 = none
    point_cluster: IntArray  # (E, np) index into ``lines`` of each point's cluster, −1 = none
    lines: tuple[ExtractedLine, ...]
    rho_step: float
    theta_step: float


def discretise_arcs(echoes: EchoSet, ring: SensorRing, n_points: int) -> ArcPoints:
    """np equidistant points per echo arc and the potential reflecting line at each.

    An echo arc is the ellipse with foci at the transmitter and receiver and major axis
    2a = path_m (a circle, a = b = range_m, for a direct echo), b = sqrt(a² − s²) (4.94),
    between the bearings axis ± half_width seen from the (virtual) sensor. Points are equally
    spaced in that bearing (equidistant on a circle; on these near-circular ellipses the
    spacing differs by < 1 %). The potential reflecting line is the tangent: its normal is
    the ellipse's gradient (u/a², v/b²) in the focal frame, i.e. the bisector of the focal
    radii, and for a circle the ray from the sensor.
    """
    pos = ring.positions
    f1 = pos[echoes.tx]
    f2 = pos[echoes.rx]
    beta = np.arctan2(f2[:, 1] - f1[:, 1], f2[:, 0] - f1[:, 0])  # 0 for a direct echo
    a = 0.5 * echoes.path_m
    b = echoes.range_m
    frac = np.linspace(-1.0, 1.0, n_points)
    phi = echoes.axis[:, None] + echoes.half_width[:, None] * frac[None, :]  # (E, np)
    psi = phi - beta[:, None]
    cp, sp = np.cos(psi), np.sin(psi)
    a2, b2 = a[:, None], b[:, None]
    r = a2 * b2 / np.sqrt((b2 * cp) ** 2 + (a2 * sp) ** 2)  # polar form about the centre
    pts = echoes.origin[:, None, :] + r[..., None] * np.stack([np.cos(phi), np.sin(phi)], -1)
    gamma = np.arctan2(r * sp / (b2 * b2), r * cp / (a2 * a2)) + beta[:, None]
    rho = pts[..., 0] * np.cos(gamma) + pts[..., 1] * np.sin(gamma)  # Hesse form, eq. 4.1
    theta = np.where(rho < 0.0, gamma + math.pi, gamma)
    return ArcPoints(pts, np.abs(rho), wrap_angles(theta))


@lru_cache(maxsize=8)
def fir_kernel(size: int, cutoff: float) -> FloatArray:
    """The 1-D Hamming-window FIR low-pass (fc/fN = ``cutoff``); the 2-D filter is h ⊗ h.

    ``firwin`` scales to unit DC gain, so h ⊗ h sums to 1. Odd length and symmetric taps
    make the centred convolution zero phase.
    """
    h = signal.firwin(size, cutoff, window="hamming")
    return np.asarray(h, dtype=np.float64)


def low_pass(grid: FloatArray, cfg: PSCConfig) -> FloatArray:
    """B = A ∗ h (eq. 4.14) with the ρ/θ topology of lines.

    θ is circular (wrap); below ρ = 0 the grid continues with the mirrored rows shifted by
    π in θ (the line (−ρ, θ) is (ρ, θ + π)); beyond the last ρ row nothing.
    """
    h = fir_kernel(cfg.fir_size, cfg.fir_cutoff)
    k = cfg.fir_size // 2
    rows, cols = grid.shape
    below = grid[: min(k, rows)][::-1]
    if cols % 2 == 0:
        below = np.roll(below, cols // 2, axis=1)
    else:
        below = np.zeros_like(below)
    padded = np.concatenate([below, grid], axis=0)
    out = ndimage.convolve1d(padded, h, axis=0, mode="constant", cval=0.0)[below.shape[0] :]
    return np.asarray(ndimage.convolve1d(out, h, axis=1, mode="wrap"), dtype=np.float64)


def connected_components(mask: BoolArray) -> tuple[IntArray, int]:
    """8-connected components of ``mask`` with the θ axis (columns) closed into a circle."""
    labels, count = ndimage.label(mask, structure=_EIGHT)
    labels = labels.astype(np.int64)
    if count < 2:
        return labels, int(count)
    first, last = labels[:, 0], labels[:, -1]
    parent = np.arange(count + 1)

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = int(parent[i])
        return i

    for shift in (-1, 0, 1):  # 8-neighbours across the wrap edge
        lo = first[max(shift, 0) : len(first) + min(shift, 0)]
        hi = last[max(-shift, 0) : len(last) + min(-shift, 0)]
        both = (lo > 0) & (hi > 0)
        for u, v in set(zip(lo[both].tolist(), hi[both].tolist(), strict=True)):
            ru, rv = root(u), root(v)
            if ru != rv:
                parent[max(ru, rv)] = min(ru, rv)
    roots = np.array([root(i) for i in range(count + 1)], dtype=np.int64)
    uniq, dense = np.unique(roots, return_inverse=True)  # root 0 stays 0
    return dense.astype(np.int64)[labels], int(uniq.shape[0] - 1)


def psc_stages(echoes: EchoSet, ring: SensorRing, cfg: PSCConfig) -> PSCStages:
    """Run PSC and keep every intermediate."""
    rows, cols = cfg.rho_bins, cfg.theta_bins
    rstep, tstep = cfg.rho_step_m, TWO_PI / cols
    arcs = discretise_arcs(echoes, ring, cfg.points_per_arc)
    e_count, n_points = arcs.rho.shape
    ri = np.floor(arcs.rho / rstep).astype(np.int64)
    ti = np.floor((arcs.theta + math.pi) / tstep).astype(np.int64) % cols
    inside = ri < rows
    flat = np.where(inside, ri * cols + ti, 0)
    grid_a = np.bincount(flat[inside], minlength=rows * cols).astype(np.float64)
    grid_a = grid_a.reshape(rows, cols)
    grid_b = low_pass(grid_a, cfg)
    point_cluster = np.full((e_count, n_points), -1, dtype=np.int64)
    weight = grid_b.reshape(-1)[flat] if cfg.weighting == "occupancy" else None
    foci = (ring.positions[echoes.tx], ring.positions[echoes.rx])
    labels = np.zeros((rows, cols), dtype=np.int64)
    lines: list[ExtractedLine] = []
    level = cfg.threshold
    comp, count = connected_components(grid_b >= level)
    for round_ in range(cfg.split_rounds + 1):
        if not count:
            break
        cell = np.where(inside, comp.reshape(-1)[flat], 0)  # (E, np) component of each point
        found, mixed = _clusters(
            echoes, foci, arcs, cell, count, cfg, point_cluster, weight, len(lines)
        )
        lines += found
        done = (comp > 0) & ~np.isin(comp, mixed)
        labels[done] = comp[done] + int(labels.max())
        if not mixed or round_ == cfg.split_rounds:
            break
        # a blob of several reflectors: look again at its cells above a higher level
        level *= cfg.split_factor
        comp, count = connected_components(np.isin(comp, mixed) & (grid_b >= level))
    return PSCStages(arcs, grid_a, grid_b, labels, point_cluster, tuple(lines), rstep, tstep)


def path_residuals(line: Line, f1: FloatArray, f2: FloatArray, path_m: FloatArray) -> FloatArray:
    """Path length tx → line → rx by the mirror construction minus the measured one.

    Zero for every echo of a true reflecting line (a direct echo: 2·distance); an arc whose
    echo came from elsewhere (another wall, a corner) misses the line.
    """
    n = np.array([math.cos(line.theta), math.sin(line.theta)])
    d1 = f1 @ n - line.rho
    mirror = f1 - 2.0 * d1[:, None] * n
    return np.asarray(np.hypot(*(mirror - f2).T) - path_m, dtype=np.float64)


def _clusters(
    echoes: EchoSet,
    foci: tuple[FloatArray, FloatArray],
    arcs: ArcPoints,
    cell: IntArray,
    count: int,
    cfg: PSCConfig,
    point_cluster: IntArray,
    weight: FloatArray | None,
    first: int,
) -> tuple[list[ExtractedLine], list[int]]:
    """Centres (4.15, 4.16), covariances (4.17), end points and paths of each component.

    With ``weight`` (the filtered occupancy of each point's cell) the centres are weighted
    means; without, the text's plain means. Returns the lines and the labels of the
    components whose echoes do not fit one line (median path misfit > ``max_residual_m``).
    """
    e_idx, p_idx = np.nonzero(cell)
    lab = cell[e_idx, p_idx] - 1
    rho = arcs.rho[e_idx, p_idx]
    theta = arcs.theta[e_idx, p_idx]
    n = np.bincount(lab, minlength=count).astype(np.float64)
    w = np.ones_like(rho) if weight is None else weight[e_idx, p_idx]
    wsum = np.maximum(np.bincount(lab, w, count), 1e-300)
    rho_c = np.bincount(lab, w * rho, count) / wsum  # eq. 4.15
    # eq. 4.16 as a circular mean: θ is an angle and a cluster may straddle ±π
    theta_c = np.arctan2(
        np.bincount(lab, w * np.sin(theta), count), np.bincount(lab, w * np.cos(theta), count)
    )
    dr = rho - rho_c[lab]
    dt = wrap_angles(theta - theta_c[lab])
    dof = np.maximum(n - 1.0, 1.0)
    s_rr = np.bincount(lab, dr * dr, count) / dof  # eq. 4.17
    s_rt = np.bincount(lab, dr * dt, count) / dof
    s_tt = np.bincount(lab, dt * dt, count) / dof
    # distinct echo paths per cluster
    pair = np.unique(lab * (int(echoes.path.max()) + 1) + echoes.path[e_idx])
    n_paths = np.bincount(pair // (int(echoes.path.max()) + 1), minlength=count)
    out: list[ExtractedLine] = []
    mixed: list[int] = []
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(count + 1))
    for k in range(count):
        if n_paths[k] < cfg.min_paths or n[k] < 2:
            continue
        sel = order[bounds[k] : bounds[k + 1]]
        members = e_idx[sel]
        line = Line.normalized(float(rho_c[k]), float(theta_c[k]))
        rows = np.unique(members)
        cov = np.array([[s_rr[k], s_rt[k]], [s_rt[k], s_tt[k]]])
        if cfg.max_residual_m > 0.0:
            res = path_residuals(line, foci[0][rows], foci[1][rows], echoes.path_m[rows])
            if float(np.median(np.abs(res))) > cfg.max_residual_m:
                mixed.append(k + 1)  # echoes of several reflectors merged into one blob
                continue
            weak = False
            for _ in range(cfg.refine_rounds):
                inlier = rows[np.abs(res) <= cfg.max_residual_m]
                if inlier.shape[0] == rows.shape[0]:
                    break
                if inlier.shape[0] < cfg.min_paths:
                    weak = True  # fewer than min_paths echoes fit the line: no line
                    break
                # the centre again from the points of the echoes that fit the line
                sel = sel[np.isin(e_idx[sel], inlier)]
                members, rows = e_idx[sel], inlier
                line, cov = _centre(rho[sel], theta[sel], w[sel])
                res = path_residuals(line, foci[0][rows], foci[1][rows], echoes.path_m[rows])
            if weak:
                continue
        if cfg.covariance == "centre":
            # the np points of one arc are one measurement: the centre of the cluster averages
            # as many independent readings as it has echoes
            cov = cov / float(rows.shape[0])
        p1, p2 = segment_endpoints(line, echoes, members)
        paths = tuple(
            sorted(
                {(int(a), int(b)) for a, b in zip(echoes.tx[rows], echoes.rx[rows], strict=True)}
            )
        )
        point_cluster[e_idx[sel], p_idx[sel]] = first + len(out)
        out.append(ExtractedLine("psc", line, cov, p1, p2, paths))
    return out, mixed


def _centre(rho: FloatArray, theta: FloatArray, w: FloatArray) -> tuple[Line, FloatArray]:
    """Weighted centre (4.15, circular 4.16) and covariance (4.17) of one cluster's points."""
    ws = max(float(w.sum()), 1e-300)
    r = float(w @ rho) / ws
    t = math.atan2(float(w @ np.sin(theta)), float(w @ np.cos(theta)))
    dr, dt = rho - r, wrap_angles(theta - t)
    dof = max(rho.shape[0] - 1, 1)
    cov = np.array([[dr @ dr, dr @ dt], [dr @ dt, dt @ dt]]) / dof
    return Line.normalized(r, t), cov


def extract_psc(echoes: EchoSet, ring: SensorRing, cfg: PSCConfig) -> list[ExtractedLine]:
    """The lines PSC finds in one cycle's echoes (robot frame)."""
    if echoes.count == 0:
        return []
    lines = psc_stages(echoes, ring, cfg).lines
    if cfg.corner_radius_m > 0.0:
        drop = corner_lines(lines, cfg.corner_radius_m)
        if cfg.corner_one_wall:
            drop |= corner_lines_one_wall(lines, cfg.corner_radius_m)
        return [ln for ln, d in zip(lines, drop, strict=True) if not d]
    return list(lines)
