"""Parameter space clustering (dissertation 4.3.1, Fig. 4.9, 4.10; docs/extraction-psc.md).

Every echo arc — the circle of a direct echo, the ellipse of a cross echo, limited to the
path's detection domain — is cut into np equidistant points; at each point a potential
reflecting line perpendicular to the reflection line to the (real or virtual) sensor is Hough
transformed into (ρ, θ), accumulated in a grid A, low-pass filtered into B (11 × 11 zero-phase
FIR, Hamming window, fc/fN = 0.2, eq. 4.13–4.14), thresholded and clustered by 8-connected
components; the cluster centres (4.15–4.16) and covariances (4.17) are the lines, each then
fitted to its member echoes' tangency conditions (:func:`fit_lines`, an addition). Everything
is vectorised over all echoes and all clusters at once; what depends only on the ring and the
configuration (the arcs' bearings, the filter's footprint) is computed once per geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage, signal

from sonard.config.extraction import PSCConfig
from sonard.extraction.corners import corner_lines, corner_lines_one_wall, corner_phantoms
from sonard.extraction.echoes import EchoSet
from sonard.extraction.endpoints import perpendicular_feet, point_at
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angles
from sonard.geometry.ring import EchoPaths, SensorRing

try:  # the compiled kernel (setup.py builds it; without a compiler PSC runs in numpy)
    from sonard.extraction import _pscc
except ImportError:  # pragma: no cover - depends on the build
    _pscc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "ArcPoints",
    "PSCStages",
    "arc_table",
    "corner_lines",
    "corner_lines_one_wall",
    "discretise_arcs",
    "extract_psc",
    "psc_stages",
]

TWO_PI = 2.0 * math.pi
# corner_phantoms' angles: two walls meet at >= 60 deg, a phantom is >= 20 deg oblique to both
_SIN_CORNER, _SIN_OFF = math.sin(math.radians(60.0)), math.sin(math.radians(20.0))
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


@dataclass(frozen=True, slots=True)
class ArcTable:
    """What the arcs of a ring's paths share whatever the ranges: (P, np) per path.

    ``direction`` is the unit vector of each point's bearing φ from the (virtual) sensor,
    ``cos_psi``/``sin_psi`` that bearing relative to the focal axis β (tx → rx; 0 direct).
    """

    direction: FloatArray  # (P, np, 2) (cos φ, sin φ)
    cos_psi: FloatArray  # (P, np)
    sin_psi: FloatArray  # (P, np)
    beta: FloatArray  # (P,)
    positions: FloatArray  # (N, 2) the sensors (ring.positions)


_TABLES: dict[tuple[int, int], tuple[EchoPaths, ArcTable]] = {}
_TABLES_MAX = 16


def arc_table(ring: SensorRing, n_points: int) -> ArcTable:
    """The per-path bearings of ``n_points`` points per arc, computed once per ring."""
    paths = ring.paths
    key = (id(paths), n_points)
    hit = _TABLES.get(key)
    if hit is not None and hit[0] is paths:
        return hit[1]
    pos = ring.positions
    f1, f2 = pos[paths.tx], pos[paths.rx]
    beta = np.arctan2(f2[:, 1] - f1[:, 1], f2[:, 0] - f1[:, 0])  # 0 for a direct path
    frac = np.linspace(-1.0, 1.0, n_points)
    phi = paths.axis[:, None] + paths.half_width[:, None] * frac[None, :]  # (P, np)
    psi = phi - beta[:, None]
    table = ArcTable(
        np.stack([np.cos(phi), np.sin(phi)], -1), np.cos(psi), np.sin(psi), beta, pos
    )
    if len(_TABLES) >= _TABLES_MAX:
        _TABLES.pop(next(iter(_TABLES)))
    _TABLES[key] = (paths, table)
    return table


def discretise_arcs(echoes: EchoSet, ring: SensorRing, n_points: int) -> ArcPoints:
    """np equidistant points per echo arc and the potential reflecting line at each.

    An echo arc is the ellipse with foci at the transmitter and receiver and major axis
    2a = path_m (a circle, a = b = range_m, for a direct echo), b = sqrt(a² − s²) (4.94),
    between the bearings axis ± half_width seen from the (virtual) sensor. Points are equally
    spaced in that bearing (equidistant on a circle; on these near-circular ellipses the
    spacing differs by < 1 %). The potential reflecting line is the tangent: its normal is
    the ellipse's gradient (u/a², v/b²) in the focal frame, i.e. the bisector of the focal
    radii, and for a circle the ray from the sensor. The bearings come from the ring's
    :func:`arc_table`; only the radii are per echo.
    """
    tab = arc_table(ring, n_points)
    p = echoes.path
    cp, sp = tab.cos_psi[p], tab.sin_psi[p]
    a2, b2 = 0.5 * echoes.path_m[:, None], echoes.range_m[:, None]
    r = a2 * b2 / np.sqrt((b2 * cp) ** 2 + (a2 * sp) ** 2)  # polar form about the centre
    pts = echoes.origin[:, None, :] + r[..., None] * tab.direction[p]
    gamma = np.arctan2(r * sp / (b2 * b2), r * cp / (a2 * a2)) + tab.beta[p][:, None]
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


@lru_cache(maxsize=4)
def _spread_table(rows: int, cols: int, size: int, cutoff: float) -> tuple[IntArray, FloatArray]:
    """Where each cell's votes land under the filter h ⊗ h, and with which tap.

    ``target[c, j]`` is the flat index of the j-th cell of cell c's (size × size) footprint,
    ``rows · cols`` (a dump cell) where it falls beyond the last ρ row. θ wraps; a footprint
    row below ρ = 0 lands on the mirrored row shifted by π in θ (the line (−ρ, θ) is
    (ρ, θ + π)): the footprint row r + d < 0 is the row −1 − r − d there, with the same tap
    since h is symmetric (with an odd number of θ cells there is no such cell: dump).
    """
    h = fir_kernel(size, cutoff)
    k = size // 2
    off = np.arange(-k, k + 1)
    d, e = (o.ravel() for o in np.meshgrid(off, off, indexing="ij"))
    r = np.arange(rows)[:, None, None]
    t = np.arange(cols)[None, :, None]
    rr = r + d[None, None, :]
    below = rr < 0
    col = np.where(below, t + cols // 2 + e, t + e) % cols
    rr = np.where(below, -1 - r - d[None, None, :], rr)
    dump = (rr >= rows) | (below & (cols % 2 == 1))
    target = np.where(dump, rows * cols, rr * cols + col).reshape(rows * cols, -1)
    return target.astype(np.intp), np.outer(h, h).ravel()


def filter_votes(
    cells: IntArray, votes: FloatArray, shape: tuple[int, int], cfg: PSCConfig
) -> FloatArray:
    """B = A ∗ (h ⊗ h) (eq. 4.14) from the occupied cells of A only, with the ρ/θ topology of
    lines (θ circular; below ρ = 0 the mirrored rows shifted by π; beyond the last ρ row
    nothing: :func:`_spread_table`).

    A is sparse (a few hundred occupied cells of 10⁴): each occupied cell spreads its votes
    over its footprint from a table made once per grid, the same sum as the dense separable
    convolution for a fraction of the work.
    """
    rows, cols = shape
    target, taps = _spread_table(rows, cols, cfg.fir_size, cfg.fir_cutoff)
    spread = votes[:, None] * taps[None, :]
    out = np.bincount(target[cells].ravel(), spread.ravel(), minlength=rows * cols + 1)
    return np.asarray(out[: rows * cols], dtype=np.float64).reshape(rows, cols)


def low_pass(grid: FloatArray, cfg: PSCConfig) -> FloatArray:
    """B = A ∗ h (eq. 4.14) of a dense vote grid (see :func:`filter_votes`)."""
    g = np.asarray(grid, dtype=np.float64)
    cells = np.flatnonzero(g)
    return filter_votes(cells, g.reshape(-1)[cells], (g.shape[0], g.shape[1]), cfg)


def connected_components(mask: BoolArray) -> tuple[IntArray, int]:
    """8-connected components of ``mask`` with the θ axis (columns) closed into a circle."""
    labels, lut, count = _components(mask)
    return (labels if lut is None else lut[labels]), count


def _components(mask: BoolArray) -> tuple[IntArray, IntArray | None, int]:
    """The raster labels of ``mask`` and, when the θ wrap merged some, the look-up table
    raster label → component (numbered by first cell in raster order, 0 = none)."""
    labels, count = ndimage.label(mask, structure=_EIGHT)
    if count < 2:
        return labels, None, int(count)
    first, last = labels[:, 0], labels[:, -1]
    if not (first.any() and last.any()):
        return labels, None, int(count)
    parent = list(range(count + 1))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    merged = False
    hi_all = last.tolist()
    n = len(hi_all)
    for r, u in zip(np.flatnonzero(first).tolist(), first[first > 0].tolist(), strict=True):
        for q in (r - 1, r, r + 1):  # 8-neighbours across the wrap edge
            v = hi_all[q] if 0 <= q < n else 0
            if v:
                ru, rv = root(u), root(v)
                if ru != rv:
                    parent[max(ru, rv)] = min(ru, rv)
                    merged = True
    if not merged:
        return labels, None, int(count)
    # a root is the smallest raster label of its component: renumber the roots in order
    dense = [0] * (count + 1)
    next_id = 0
    for i in range(1, count + 1):
        r = root(i)
        if r == i:
            next_id += 1
            dense[i] = next_id
        else:
            dense[i] = dense[r]
    return labels, np.array(dense, dtype=labels.dtype), next_id


def psc_stages(echoes: EchoSet, ring: SensorRing, cfg: PSCConfig) -> PSCStages:
    """Run PSC and keep every intermediate."""
    stages = _run(echoes, ring, cfg, keep=True)
    assert isinstance(stages, PSCStages)
    return stages


def _run(
    echoes: EchoSet, ring: SensorRing, cfg: PSCConfig, keep: bool
) -> PSCStages | tuple[ExtractedLine, ...]:
    """PSC on one cycle; the lines only, or with ``keep`` every intermediate: the compiled
    kernel when it is built (:func:`_run_kernel`), else numpy (:func:`_run_numpy`)."""
    if _pscc is not None:
        return _run_kernel(echoes, ring, cfg, keep)
    return _run_numpy(echoes, ring, cfg, keep)


def _run_kernel(
    echoes: EchoSet, ring: SensorRing, cfg: PSCConfig, keep: bool
) -> PSCStages | tuple[ExtractedLine, ...]:
    """:func:`_run_numpy` with the votes, the filter, the labelling and the clusters'
    statistics, misfits and end points in the compiled kernel (``sonard/extraction/_pscc.c``),
    the same operations in the same order (bit-identical lines), and the arcs
    (:func:`discretise_arcs`) there too; the refinement of a cluster with misfitting echoes
    stays :func:`_refine`."""
    rows, cols = cfg.rho_bins, cfg.theta_bins
    n_cells = rows * cols
    tab = arc_table(ring, cfg.points_per_arc)
    pos = tab.positions
    e_count, n_points = echoes.count, cfg.points_per_arc
    n_all = e_count * n_points
    # discretise_arcs, and sin θ, cos θ of every point
    pts_all = np.empty((e_count, n_points, 2), dtype=np.float64)
    rho_all, theta_all = np.empty(n_all), np.empty(n_all)
    sin_all, cos_all = np.empty(n_all), np.empty(n_all)
    # the kernel takes C-contiguous int64 / float64 arrays (no copy when they are already)
    e_path, e_tx, e_rx = (np.ascontiguousarray(a, dtype=np.int64)
                          for a in (echoes.path, echoes.tx, echoes.rx))
    e_path_m, e_range, origin = (np.ascontiguousarray(a, dtype=np.float64)
                                 for a in (echoes.path_m, echoes.range_m, echoes.origin))
    _pscc.arcs(
        e_path, e_path_m, e_range, origin, tab.cos_psi, tab.sin_psi, tab.direction, tab.beta,
        n_points, pts_all, rho_all, theta_all, sin_all, cos_all,
    )
    target, taps = _spread_table(rows, cols, cfg.fir_size, cfg.fir_cutoff)
    cell = np.empty(e_count * n_points, dtype=np.int64)
    counts = np.empty(n_cells, dtype=np.int64)
    flat_b = np.empty(n_cells, dtype=np.float64)
    raster = np.empty(n_cells, dtype=np.int64)
    level = cfg.threshold
    count = _pscc.grid(rho_all, theta_all, rows, cols, cfg.rho_step_m, TWO_PI / cols,
                        target, taps, level, cell, counts, flat_b, raster)
    occupancy = cfg.weighting == "occupancy"
    weight = flat_b if occupancy else None
    later = bool((echoes.rank > 0).any())
    refine_on = cfg.refine_rounds > 0 and cfg.max_residual_m > 0.0
    centre = cfg.covariance == "centre"
    foci = (pos[echoes.tx], pos[echoes.rx])
    pt_lab: IntArray | None = None  # each point's component (for refinement and ``keep``)
    w_all: FloatArray | None = None
    echo_of: IntArray | None = None
    point_cluster = np.full(e_count * n_points, -1, dtype=np.int64) if keep else None
    labels = np.zeros((rows, cols), dtype=np.int64) if keep else None
    lines: list[ExtractedLine] = []
    for round_ in range(cfg.split_rounds + 1):
        if not count:
            break
        found, mixed = _pscc.clusters(
            cell, raster, count, n_points, rho_all, theta_all, sin_all, cos_all, weight,
            e_path, e_tx, e_rx, e_path_m, origin, pos, later,
            cfg.min_paths, cfg.max_residual_m, _tan_deg(cfg.max_residual_deg), refine_on,
        )
        if keep or any(f[12] is not None for f in found):
            inside = cell >= 0
            pt_lab = np.where(inside, raster[np.where(inside, cell, 0)], 0)
        for k, r, t, rr, rt, tt, x1, y1, x2, y2, pairs, n_rows, f_rows, f_res, f_tol in found:
            line = Line(r, t)
            cov = np.array([[rr, rt], [rt, tt]])
            if f_rows is not None:
                assert pt_lab is not None
                if w_all is None:
                    w_all = (flat_b[np.where(cell >= 0, cell, 0)] if occupancy
                             else np.ones(e_count * n_points))
                    echo_of = np.arange(e_count * n_points) // n_points
                assert echo_of is not None
                fit = _refine(
                    echoes, foci, cfg, echo_of, rho_all, theta_all, w_all,
                    np.flatnonzero(pt_lab == k + 1), np.array(f_rows, dtype=np.int64),
                    np.array(f_res, dtype=np.float64), f_tol,
                )
                if fit is None:
                    continue  # fewer than min_paths echoes fit the line: no line
                line, cov, sel_rows, members = fit
                n_rows = sel_rows.shape[0]
                foot_r = perpendicular_feet(line, echoes.origin[sel_rows])
                p1 = point_at(line, float(foot_r.min()))
                p2 = point_at(line, float(foot_r.max()))
                pairs = tuple(sorted(set(zip(echoes.tx[sel_rows].tolist(),
                                             echoes.rx[sel_rows].tolist(), strict=True))))
                if point_cluster is not None:
                    point_cluster[members] = len(lines)
            else:
                p1, p2 = (x1, y1), (x2, y2)
                if point_cluster is not None:
                    assert pt_lab is not None
                    point_cluster[pt_lab == k + 1] = len(lines)
            if centre:
                cov = cov / float(n_rows)
            assert pairs is not None
            lines.append(ExtractedLine("psc", line, cov, p1, p2, pairs))
        is_mixed = np.zeros(count + 1, dtype=np.uint8)
        is_mixed[mixed] = 1
        if labels is not None:
            comp = raster.reshape(rows, cols)
            done = (comp > 0) & (is_mixed[comp] == 0)
            labels[done] = comp[done] + int(labels.max())
        if not mixed or round_ == cfg.split_rounds:
            break
        # a blob of several reflectors: look again at its cells above a higher level
        level *= cfg.split_factor
        nxt = np.empty(n_cells, dtype=np.int64)
        count = _pscc.label(flat_b, level, raster, is_mixed, rows, cols, nxt)
        raster = nxt
    if not keep:
        return tuple(lines)
    assert labels is not None
    assert point_cluster is not None
    arcs = ArcPoints(pts_all, rho_all.reshape(e_count, n_points),
                     theta_all.reshape(e_count, n_points))
    return PSCStages(
        arcs, counts.astype(np.float64).reshape(rows, cols), flat_b.reshape(rows, cols),
        labels, point_cluster.reshape(e_count, n_points), tuple(lines), cfg.rho_step_m,
        TWO_PI / cols,
    )


def _run_numpy(
    echoes: EchoSet, ring: SensorRing, cfg: PSCConfig, keep: bool
) -> PSCStages | tuple[ExtractedLine, ...]:
    """PSC on one cycle in numpy (the reference of the compiled kernel)."""
    rows, cols = cfg.rho_bins, cfg.theta_bins
    rstep, tstep = cfg.rho_step_m, TWO_PI / cols
    arcs = discretise_arcs(echoes, ring, cfg.points_per_arc)
    pos = arc_table(ring, cfg.points_per_arc).positions
    e_count, n_points = arcs.rho.shape
    ri = np.floor(arcs.rho / rstep).astype(np.int64)
    ti = np.floor((arcs.theta + math.pi) / tstep).astype(np.int64)
    ti -= cols * (ti >= cols)  # θ = π is the cell of −π
    inside = (ri < rows).ravel()
    flat = (ri * cols + ti).ravel()
    # the points inside the grid, in (echo, point) order, and what the rounds share of them
    pt_all = np.flatnonzero(inside)
    pt_cell = flat[pt_all]
    counts = np.bincount(pt_cell, minlength=rows * cols)  # integer votes per cell
    cells = np.flatnonzero(counts)
    grid_b = filter_votes(cells, counts[cells].astype(np.float64), (rows, cols), cfg)
    flat_b = grid_b.reshape(-1)
    theta_in = arcs.theta.reshape(-1)[pt_all]
    pts = _Points(
        pt_all // n_points,
        arcs.rho.reshape(-1)[pt_all],
        theta_in,
        np.sin(theta_in),
        np.cos(theta_in),
        flat_b[pt_cell] if cfg.weighting == "occupancy" else None,
        bool((echoes.rank > 0).any()),
    )
    point_cluster = np.full(e_count * n_points, -1, dtype=np.int64) if keep else None
    foci = (pos[echoes.tx], pos[echoes.rx])
    labels = np.zeros((rows, cols), dtype=np.int64) if keep else None
    lines: list[ExtractedLine] = []
    level = cfg.threshold
    raster, lut, count = _components((flat_b >= level).reshape(rows, cols))
    for round_ in range(cfg.split_rounds + 1):
        if not count:
            break
        lab_all = raster.reshape(-1)[pt_cell]  # component of each inside point, 0 = none
        if lut is not None:
            lab_all = lut[lab_all]
        hit = np.flatnonzero(lab_all)
        found, mixed = _clusters(
            echoes, foci, pts, hit, lab_all[hit] - 1, count, cfg, keep
        )
        if point_cluster is not None:
            for ln, members in found:
                point_cluster[pt_all[members]] = len(lines)
                lines.append(ln)
        else:
            lines += [ln for ln, _ in found]
        is_mixed = np.zeros(count + 1, dtype=np.bool_)
        is_mixed[mixed] = True
        if labels is not None:
            comp = raster if lut is None else lut[raster]
            done = (comp > 0) & ~is_mixed[comp]
            labels[done] = comp[done] + int(labels.max())
        if not mixed or round_ == cfg.split_rounds:
            break
        # a blob of several reflectors: look again at its cells above a higher level
        level *= cfg.split_factor
        again = is_mixed if lut is None else is_mixed[lut]
        raster, lut, count = _components(again[raster] & (grid_b >= level))
    if not keep:
        return tuple(lines)
    assert labels is not None
    assert point_cluster is not None
    grid_a = counts.astype(np.float64).reshape(rows, cols)
    return PSCStages(
        arcs, grid_a, grid_b, labels, point_cluster.reshape(e_count, n_points), tuple(lines),
        rstep, tstep,
    )


@dataclass(frozen=True, slots=True)
class _Points:
    """The arc points inside the grid, flat in (echo, point) order, shared by the rounds."""

    echo: IntArray  # the echo of each point
    rho: FloatArray
    theta: FloatArray
    sin: FloatArray  # sin θ, cos θ
    cos: FloatArray
    weight: FloatArray | None  # the filtered occupancy of each point's cell ("occupancy")
    later: bool  # later echoes present: one path may bring several echoes


def path_residuals(line: Line, f1: FloatArray, f2: FloatArray, path_m: FloatArray) -> FloatArray:
    """Path length tx → line → rx by the mirror construction minus the measured one.

    Zero for every echo of a true reflecting line (a direct echo: 2·distance); an arc whose
    echo came from elsewhere (another wall, a corner) misses the line.
    """
    c, s = math.cos(line.theta), math.sin(line.theta)
    d1 = 2.0 * ((f1[:, 0] * c + f1[:, 1] * s) - line.rho)  # elementwise (no BLAS): the kernel's
    return np.asarray(np.hypot((f1[:, 0] - d1 * c) - f2[:, 0], (f1[:, 1] - d1 * s) - f2[:, 1])
                      - path_m, dtype=np.float64)


def _clusters(
    echoes: EchoSet,
    foci: tuple[FloatArray, FloatArray],
    pts: _Points,
    hit: IntArray,
    lab: IntArray,
    count: int,
    cfg: PSCConfig,
    keep: bool,
) -> tuple[list[tuple[ExtractedLine, IntArray]], list[int]]:
    """Centres (4.15, 4.16), covariances (4.17), end points and paths of each component.

    ``hit`` are the points (indices into ``pts``) in a component, ``lab`` its index. With
    the points' weights (the filtered occupancy of each point's cell) the centres are
    weighted means; without, the text's plain means. Returns the lines with their points and
    the labels of the components whose echoes do not fit one line (median path misfit >
    ``max_residual_m``); the points of a line only with ``keep``. The misfit test, the end
    points and the paths run for all components at once; only a component with misfitting
    echoes is refined on its own.
    """
    e_idx = pts.echo[hit]
    rho = pts.rho[hit]
    theta = pts.theta[hit]
    n = np.bincount(lab, minlength=count).astype(np.float64)
    w = np.ones_like(rho) if pts.weight is None else pts.weight[hit]
    wsum = np.maximum(np.bincount(lab, w, count), 1e-300)
    rho_c = np.bincount(lab, w * rho, count) / wsum  # eq. 4.15
    # eq. 4.16 as a circular mean: θ is an angle and a cluster may straddle ±π
    theta_c = np.arctan2(
        np.bincount(lab, w * pts.sin[hit], count), np.bincount(lab, w * pts.cos[hit], count)
    )
    dr = rho - rho_c[lab]
    dt = wrap_angles(theta - theta_c[lab])
    dof = np.maximum(n - 1.0, 1.0)
    s_rr = np.bincount(lab, dr * dr, count) / dof  # eq. 4.17
    s_rt = np.bincount(lab, dr * dt, count) / dof
    s_tt = np.bincount(lab, dt * dt, count) / dof
    # which echoes and how many distinct echo paths each cluster has
    member = np.zeros((count, echoes.count), dtype=np.bool_)
    member[lab, e_idx] = True
    if pts.later:  # later echoes: one path may bring several echoes
        by_path = np.zeros((count, int(echoes.path.max()) + 1), dtype=np.bool_)
        by_path[lab, echoes.path[e_idx]] = True
        n_paths = by_path.sum(axis=1)
    else:  # first echoes only: one echo per path
        n_paths = member.sum(axis=1)
    cand = np.flatnonzero((n_paths >= cfg.min_paths) & (n >= 2))
    if cand.shape[0] == 0:
        return [], []
    # (cluster, echo) pairs, by cluster then echo: the rows of each candidate
    ck, rows_all = np.nonzero(member[cand])
    starts = np.searchsorted(ck, np.arange(cand.shape[0] + 1))
    line_k = [Line.normalized(r, t) for r, t in zip(rho_c[cand].tolist(),
                                                    theta_c[cand].tolist(), strict=True)]
    trig = np.array([(math.cos(ln.theta), math.sin(ln.theta), ln.rho) for ln in line_k])
    c, s = trig[ck, 0], trig[ck, 1]
    n_cand = cand.shape[0]
    bad = refine = np.zeros(n_cand, dtype=np.bool_)
    res_all = np.zeros(0)
    mixed: list[int] = []
    # end points (segment_endpoints): extreme feet of the perpendiculars from the members
    o = echoes.origin[rows_all]
    foot = o[:, 1] * c - o[:, 0] * s
    lo_f = np.minimum.reduceat(foot, starts[:-1])
    hi_f = np.maximum.reduceat(foot, starts[:-1])
    tol = misfit_tolerance(cfg, hi_f - lo_f)
    if cfg.max_residual_m > 0.0:
        # path misfit of every (cluster, echo) by the mirror construction (path_residuals)
        f1, f2 = foci[0][rows_all], foci[1][rows_all]
        d1 = 2.0 * (f1[:, 0] * c + f1[:, 1] * s - trig[ck, 2])
        res_all = np.hypot(f1[:, 0] - d1 * c - f2[:, 0], f1[:, 1] - d1 * s - f2[:, 1])
        res_all = np.abs(res_all - echoes.path_m[rows_all])
        worst = np.maximum.reduceat(res_all, starts[:-1])
        over = worst > tol
        if over.any():
            order = np.lexsort((res_all, ck))
            srt = res_all[order]
            size = starts[1:] - starts[:-1]
            median = 0.5 * (srt[starts[:-1] + (size - 1) // 2] + srt[starts[:-1] + size // 2])
            bad = median > tol  # echoes of several reflectors in one blob
            mixed = (cand[bad] + 1).tolist()
            if cfg.refine_rounds > 0:
                refine = ~bad & over
    t_lo, t_hi = lo_f.tolist(), hi_f.tolist()
    tx_all = echoes.tx[rows_all].tolist()
    rx_all = echoes.rx[rows_all].tolist()
    rr, rt, tt = s_rr[cand].tolist(), s_rt[cand].tolist(), s_tt[cand].tolist()
    bounds = starts.tolist()
    use = np.flatnonzero(~bad).tolist()
    refine_l = refine.tolist()
    cand_l = cand.tolist()
    centre = cfg.covariance == "centre"
    out: list[tuple[ExtractedLine, IntArray]] = []
    for j in use:
        lo, hi = bounds[j], bounds[j + 1]
        line = line_k[j]
        cov = np.array([[rr[j], rt[j]], [rt[j], tt[j]]])
        if refine_l[j]:
            k = cand_l[j]
            fit = _refine(
                echoes, foci, cfg, e_idx, rho, theta, w, np.flatnonzero(lab == k),
                rows_all[lo:hi], res_all[lo:hi], float(tol[j]),
            )
            if fit is None:
                continue  # fewer than min_paths echoes fit the line: no line
            line, cov, rows, sel = fit
            n_rows = rows.shape[0]
            foot_r = perpendicular_feet(line, echoes.origin[rows])  # rows are distinct
            p1, p2 = point_at(line, float(foot_r.min())), point_at(line, float(foot_r.max()))
            pairs = tuple(sorted(set(zip(echoes.tx[rows].tolist(), echoes.rx[rows].tolist(),
                                         strict=True))))
            members = hit[sel]
        else:
            n_rows = hi - lo
            p1, p2 = point_at(line, t_lo[j]), point_at(line, t_hi[j])
            pairs = tuple(sorted(set(zip(tx_all[lo:hi], rx_all[lo:hi], strict=True))))
            members = hit[lab == cand_l[j]] if keep else hit[:0]
        if centre:
            # the np points of one arc are one measurement: the centre of the cluster averages
            # as many independent readings as it has echoes
            cov = cov / float(n_rows)
        out.append((ExtractedLine("psc", line, cov, p1, p2, pairs), members))
    return out, mixed


def _tan_deg(deg: float) -> float:
    """tan of an angle in degrees, as the kernel receives it (0 for 0)."""
    return math.tan(math.radians(deg)) if deg > 0.0 else 0.0


def misfit_tolerance(cfg: PSCConfig, span: FloatArray) -> FloatArray:
    """The path misfit a cluster's echo may have (step 9, docs/extraction-psc.md item 15):
    ``max_residual_m``, or more for a cluster whose members' feet span ``span`` metres along
    the line: an echo misfitting by e at the end of that lever arm turns the line by at most
    about e / span, so up to span · tan(``max_residual_deg``) it costs no more angle than
    the noise does."""
    return np.maximum(cfg.max_residual_m, span * _tan_deg(cfg.max_residual_deg))


def _refine(
    echoes: EchoSet,
    foci: tuple[FloatArray, FloatArray],
    cfg: PSCConfig,
    e_idx: IntArray,
    rho: FloatArray,
    theta: FloatArray,
    w: FloatArray,
    sel: IntArray,
    rows: IntArray,
    res: FloatArray,
    tol: float,
) -> tuple[Line, FloatArray, IntArray, IntArray] | None:
    """The centre again from the points of the echoes that fit the line within ``tol``
    (the cluster's :func:`misfit_tolerance`; up to ``refine_rounds`` times); None when fewer
    than ``min_paths`` echoes fit."""
    line, cov = Line(0.0, 0.0), np.zeros((2, 2))
    refined = False
    for _ in range(cfg.refine_rounds):
        inlier = rows[np.abs(res) <= tol]
        if inlier.shape[0] == rows.shape[0]:
            break
        if inlier.shape[0] < cfg.min_paths:
            return None
        fits = np.zeros(echoes.count, dtype=np.bool_)
        fits[inlier] = True
        sel = sel[fits[e_idx[sel]]]
        rows = inlier
        line, cov = _centre(rho[sel], theta[sel], w[sel])
        refined = True
        res = path_residuals(line, foci[0][rows], foci[1][rows], echoes.path_m[rows])
    assert refined  # called only for a cluster with a misfitting echo
    return line, cov, rows, sel


def _centre(rho: FloatArray, theta: FloatArray, w: FloatArray) -> tuple[Line, FloatArray]:
    """Weighted centre (4.15, circular 4.16) and covariance (4.17) of one cluster's points."""
    # sums of products, not BLAS dot products: numpy's pairwise sum, which the kernel repeats
    ws = max(float(w.sum()), 1e-300)
    r = float((w * rho).sum()) / ws
    t = math.atan2(float((w * np.sin(theta)).sum()), float((w * np.cos(theta)).sum()))
    dr, dt = rho - r, wrap_angles(theta - t)
    dof = max(rho.shape[0] - 1, 1)
    rt = float((dr * dt).sum())
    cov = np.array([[float((dr * dr).sum()), rt], [rt, float((dt * dt).sum())]]) / dof
    return Line.normalized(r, t), cov


def fit_lines(
    lines: tuple[ExtractedLine, ...], echoes: EchoSet, ring: SensorRing, cfg: PSCConfig
) -> tuple[ExtractedLine, ...]:
    """Each cluster's line fitted to its member echoes (addition; docs/extraction-psc.md 14).

    The cluster centre (4.15, 4.16) is the centre of gravity of the potential lines in the
    cells above the threshold: it lies where the arcs' curves cross (the true line) only when
    the points around the crossing are spread symmetrically about it, i.e. when the paths
    hearing the wall are symmetric about its normal. The members of a line are, for each of
    its ``paths``, the echo of that path whose path misfit to the cluster centre is least and
    within ``fit_gate_m``; the residual of member i (the mirror construction of
    :func:`path_residuals`) is

        r_i(ρ, θ) = |tx_i′ − rx_i| − m_i,   tx_i′ = tx_i − 2 (n·tx_i − ρ) n,   n = (cos θ, sin θ)

    (a direct echo, tx = rx: 2 |n·p_i − ρ| − 2 d_i, the circle's tangency; a cross echo: the
    line touches the ellipse with foci tx, rx and major axis m, the arc of eq. 4.94), with
    σ_i = ``fit_sigma_m`` + ``fit_sigma_rel`` · m_i. (ρ, θ) minimises Σ (r_i / σ_i)² by
    ``fit_rounds`` Gauss–Newton steps from the cluster centre, with the Jacobian

        ∂r/∂ρ = 2 g·n / |g|,   ∂r/∂θ = −2 g·((t·tx) n + (n·tx − ρ) t) / |g|,

    g = tx′ − rx, t = (−sin θ, cos θ); members misfitting by more than ``fit_reject_k`` σ_i
    are then dropped and the fit repeated, all lines at once. Its covariance is
    C = s² (JᵀWJ)⁻¹, s² = max(χ² / (n − 2), 1). When the fitted θ is within ``fit_keep_k``
    σθ of the centre's, the centre's θ is kept and only ρ is fitted (the data do not tell
    the two apart); a fit moving θ by more than ``fit_max_deg`` or ρ by more than
    ``fit_max_rho_m``, or with fewer than three members, keeps the cluster centre. The end
    points are the extreme feet of the members' (virtual) sensors on the line (as
    :func:`segment_endpoints`); with ``covariance = "fit"`` the covariance is C. The lines
    keep their paths.
    """
    if cfg.fit_rounds == 0 or not lines or echoes.count == 0:
        return lines
    pos = ring.positions
    n_pos = pos.shape[0]
    key_e = echoes.tx * n_pos + echoes.rx
    pl = np.array([i for i, ln in enumerate(lines) for _ in ln.paths], dtype=np.int64)
    pk = np.array([a * n_pos + b for ln in lines for a, b in ln.paths], dtype=np.int64)
    if pk.shape[0] == 0:
        return lines
    pair, e = np.nonzero(pk[:, None] == key_e[None, :])
    li = pl[pair]
    n_l = len(lines)
    rho0 = np.array([ln.line.rho for ln in lines])
    th0 = np.array([ln.line.theta for ln in lines])
    f1, f2, m = pos[echoes.tx[e]], pos[echoes.rx[e]], echoes.path_m[e]
    x1, y1, x2, y2 = f1[:, 0], f1[:, 1], f2[:, 0], f2[:, 1]

    def misfit(rho: FloatArray, th: FloatArray, li: IntArray, x1: FloatArray, y1: FloatArray,
               x2: FloatArray, y2: FloatArray, m: FloatArray
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """r_i and its Jacobian: with n = (c, s), t = (−s, c), q = (n·tx, t·tx), G = the
        mirror image tx′ − rx in the (n, t) frame = (n·tx − 2 d − n·rx, t·tx − t·rx),
        ∂r/∂ρ = 2 G_n / |G|, ∂r/∂θ = −2 (G_n t·tx + G_t d) / |G| (the kernel's arithmetic)."""
        c, s = np.cos(th)[li], np.sin(th)[li]
        qr, qi = x1 * c + y1 * s, y1 * c - x1 * s
        d1 = qr - rho[li]
        gr = (qr - 2.0 * d1) - (x2 * c + y2 * s)
        gi = qi - (y2 * c - x2 * s)
        glen = np.maximum(np.hypot(gr, gi), 1e-12)
        jr = 2.0 * gr / glen
        jt = -2.0 * (gr * qi + gi * d1) / glen
        return glen - m, jr, jt

    res0, _, _ = misfit(rho0, th0, li, x1, y1, x2, y2, m)
    # one echo per path: the best-fitting echo of each (line, path), within the gate
    best = np.full(pk.shape[0], np.inf)
    np.minimum.at(best, pair, np.abs(res0))
    use = (np.abs(res0) == best[pair]) & (np.abs(res0) <= cfg.fit_gate_m)
    _, first = np.unique(pair[use], return_index=True)  # ties: the first echo
    sel = np.flatnonzero(use)[first]
    li, e, m = li[sel], e[sel], m[sel]
    x1, y1, x2, y2 = x1[sel], y1[sel], x2[sel], y2[sel]
    sig = cfg.fit_sigma_m + cfg.fit_sigma_rel * m
    w = 1.0 / (sig * sig)
    need = max(cfg.min_paths, 3)
    prior = math.radians(cfg.fit_prior_deg) ** -2 if cfg.fit_prior_deg > 0.0 else 0.0

    def normal_equations(
        rho: FloatArray, th: FloatArray, li: IntArray, x1: FloatArray, y1: FloatArray,
        x2: FloatArray, y2: FloatArray, m: FloatArray, w: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Per line JᵀWJ (a, b, d), JᵀWr (u, v) and χ²: sums in member order (bincount)."""
        res, jr, jt = misfit(rho, th, li, x1, y1, x2, y2, m)
        wr, wt = w * jr, w * jt
        sums: FloatArray = np.stack(
            [np.bincount(li, v, n_l).astype(np.float64, copy=False)
             for v in (wr * jr, wr * jt, wt * jt, wr * res, wt * res, w * res * res)], 1)
        if prior:  # the cluster centre's θ as a prior of σ = fit_prior_deg (a term of χ²)
            sums[:, 2] += prior
            sums[:, 4] += prior * wrap_angles(th - th0)
        return sums, res

    def gauss_newton(
        rho: FloatArray, th: FloatArray, li: IntArray, x1: FloatArray, y1: FloatArray,
        x2: FloatArray, y2: FloatArray, m: FloatArray, w: FloatArray, ok: BoolArray,
    ) -> tuple[FloatArray, FloatArray, BoolArray]:
        for _ in range(cfg.fit_rounds):
            sums, _ = normal_equations(rho, th, li, x1, y1, x2, y2, m, w)
            a, b, d, u, v = sums[:, 0], sums[:, 1], sums[:, 2], sums[:, 3], sums[:, 4]
            det = a * d - b * b
            ok = ok & (det > 1e-9 * np.maximum(a * d, 1e-300))
            safe = np.where(ok, det, 1.0)
            rho = np.where(ok, rho - (d * u - b * v) / safe, rho)
            th = np.where(ok, th - (a * v - b * u) / safe, th)
        return rho, th, ok

    cnt = np.bincount(li, minlength=n_l)
    ok = cnt >= need
    rho, th, ok = gauss_newton(rho0, th0, li, x1, y1, x2, y2, m, w, ok)
    # members misfitting the fitted line by more than fit_reject_k σ (σ scaled by the line's
    # own misfit when it exceeds the model: s of this fit) are dropped, and the fit repeated
    sums, res = normal_equations(rho, th, li, x1, y1, x2, y2, m, w)
    scale = np.sqrt(np.maximum(sums[:, 5] / np.maximum(cnt - 2, 1), 1.0))
    keep = np.abs(res) <= cfg.fit_reject_k * sig * scale[li]
    if not keep.all():
        li, e, m, w = li[keep], e[keep], m[keep], w[keep]
        x1, y1, x2, y2 = x1[keep], y1[keep], x2[keep], y2[keep]
        cnt = np.bincount(li, minlength=n_l)
        ok &= cnt >= need
        rho, th, ok = gauss_newton(rho, th, li, x1, y1, x2, y2, m, w, ok)
        sums, res = normal_equations(rho, th, li, x1, y1, x2, y2, m, w)
    a, b, d = sums[:, 0], sums[:, 1], sums[:, 2]
    s2 = np.maximum(sums[:, 5] / np.maximum(cnt - 2, 1), 1.0)
    det = np.where(ok, a * d - b * b, 1.0)
    var_th = s2 * a / det  # C = s² (JᵀWJ)⁻¹
    dth = wrap_angles(th - th0)
    # θ within fit_keep_k σθ of the centre's, a θ the members hardly fix (σθ above
    # fit_max_sigma_deg) or a move beyond fit_max_deg: keep the centre's θ, fit ρ alone
    same = ok & ((dth * dth <= cfg.fit_keep_k ** 2 * var_th)
                 | (var_th > math.radians(cfg.fit_max_sigma_deg) ** 2)
                 | (np.abs(dth) > math.radians(cfg.fit_max_deg)))
    if same.any():
        th = np.where(same, th0, th)
        sums_s, _ = normal_equations(rho, th, li, x1, y1, x2, y2, m, w)
        a_s, u_s = sums_s[:, 0], sums_s[:, 3]
        rho = np.where(same & (a_s > 0.0), rho - u_s / np.where(a_s > 0.0, a_s, 1.0), rho)
    ok &= np.abs(rho - rho0) <= cfg.fit_max_rho_m
    if not ok.any():
        return lines
    flip = rho < 0.0  # Line.normalized's (−ρ, θ) → (ρ, θ + π), for the feet's direction
    rho, th = np.where(flip, -rho, rho), np.where(flip, th + math.pi, th)
    # end points: extreme feet of the members' (virtual) sensors on the fitted line
    o = echoes.origin[e]
    foot = o[:, 1] * np.cos(th)[li] - o[:, 0] * np.sin(th)[li]
    t_lo = np.full(n_l, np.inf)
    t_hi = np.full(n_l, -np.inf)
    np.minimum.at(t_lo, li, foot)
    np.maximum.at(t_hi, li, foot)
    cov_fit = cfg.covariance == "fit"
    out: list[ExtractedLine] = []
    for i, ln in enumerate(lines):
        if not ok[i]:
            out.append(ln)
            continue
        line = Line.normalized(float(rho[i]), float(th[i]))
        cov = ln.cov
        if cov_fit:
            k = float(s2[i] / det[i])
            cov = np.array([[d[i] * k, -b[i] * k], [-b[i] * k, a[i] * k]])
        out.append(ExtractedLine("psc", line, cov,
                                 point_at(line, float(t_lo[i])), point_at(line, float(t_hi[i])),
                                 ln.paths))
    return tuple(out)


def extract_psc(echoes: EchoSet, ring: SensorRing, cfg: PSCConfig) -> list[ExtractedLine]:
    """The lines PSC finds in one cycle's echoes (robot frame), each fitted to its member
    echoes (:func:`fit_lines`)."""
    if echoes.count == 0:
        return []
    if _pscc is not None:
        return _extract_kernel(echoes, ring, cfg)  # tangent_to_members included
    lines = _run(echoes, ring, cfg, keep=False)
    assert isinstance(lines, tuple)
    lines = fit_lines(lines, echoes, ring, cfg)
    if cfg.corner_radius_m > 0.0:
        drop = corner_phantoms(lines, cfg.corner_radius_m, cfg.corner_one_wall).tolist()
        lines = tuple(ln for ln, d in zip(lines, drop, strict=True) if not d)
    return tangent_to_members(list(lines), echoes, ring, cfg)


def tangent_to_members(
    lines: list[ExtractedLine], echoes: EchoSet, ring: SensorRing, cfg: PSCConfig
) -> list[ExtractedLine]:
    """The lines that are the reflector of at least ``min_paths`` of their own paths: a path
    counts when one of its echoes misfits the final line (mirror construction, step 9) by no
    more than the line's :func:`misfit_tolerance` (its end points span its members' feet).
    The cluster's misfit test (step 9) is made against the centre before the refinement and
    the member fit move it, and a refinement round's misfits are not tested again; a line
    whose paths no longer fit it is no common tangent of them (docs/extraction-psc.md item
    16). Off with ``max_residual_m = 0``."""
    if cfg.max_residual_m <= 0.0 or not lines:
        return lines
    n = ring.count
    code = echoes.tx.astype(np.int64) * n + echoes.rx.astype(np.int64)
    order = np.argsort(code, kind="stable")
    srt = code[order]
    per = [len(ln.paths) for ln in lines]
    pair = np.array([a * n + b for ln in lines for a, b in ln.paths], dtype=np.int64)
    owner = np.repeat(np.arange(len(lines)), per)
    lo = np.searchsorted(srt, pair, "left")
    many = np.searchsorted(srt, pair, "right") - lo  # echoes of each (line, path)
    slot = np.repeat(np.arange(pair.shape[0]), many)
    first = np.cumsum(many) - many
    rows = order[np.repeat(lo, many) + np.arange(slot.shape[0]) - np.repeat(first, many)]
    par = np.array([(ln.line.rho, math.cos(ln.line.theta), math.sin(ln.line.theta),
                     ln.p2[0] - ln.p1[0], ln.p2[1] - ln.p1[1]) for ln in lines])
    span = np.hypot(par[:, 3], par[:, 4])  # the segment's length, as the kernel's hypot
    pr, c, s = par[owner[slot], 0], par[owner[slot], 1], par[owner[slot], 2]
    pos = ring.positions
    f1, f2 = pos[echoes.tx[rows]], pos[echoes.rx[rows]]
    d1 = 2.0 * ((f1[:, 0] * c + f1[:, 1] * s) - pr)
    res = np.abs(np.hypot((f1[:, 0] - d1 * c) - f2[:, 0], (f1[:, 1] - d1 * s) - f2[:, 1])
                 - echoes.path_m[rows])
    best = np.full(pair.shape[0], np.inf)
    np.minimum.at(best, slot, res)  # the best echo of each (line, path)
    fits = best <= misfit_tolerance(cfg, span)[owner]
    count = np.bincount(owner, weights=fits, minlength=len(lines))
    return [ln for ln, k in zip(lines, count.tolist(), strict=True) if k >= cfg.min_paths]


def _kernel_numbers(cfg: PSCConfig) -> tuple[tuple[int | bool, ...], tuple[float, ...]]:
    """The configuration as the kernel's ``extract`` takes it (its integer and float tuples),
    the derived constants computed as :func:`fit_lines` computes them."""
    prior = math.radians(cfg.fit_prior_deg) ** -2 if cfg.fit_prior_deg > 0.0 else 0.0
    ints = (cfg.points_per_arc, cfg.rho_bins, cfg.theta_bins, cfg.split_rounds,
            cfg.refine_rounds, cfg.min_paths, cfg.fit_rounds, cfg.weighting == "occupancy",
            cfg.covariance == "centre", cfg.covariance == "fit", cfg.corner_one_wall)
    floats = (cfg.rho_step_m, TWO_PI / cfg.theta_bins, cfg.threshold, cfg.split_factor,
              cfg.max_residual_m, _tan_deg(cfg.max_residual_deg), cfg.fit_gate_m,
              cfg.fit_sigma_m, cfg.fit_sigma_rel, prior,
              cfg.fit_reject_k, cfg.fit_keep_k ** 2, math.radians(cfg.fit_max_sigma_deg) ** 2,
              math.radians(cfg.fit_max_deg), cfg.fit_max_rho_m, cfg.corner_radius_m,
              _SIN_CORNER, _SIN_OFF)
    return ints, floats


def _extract_kernel(echoes: EchoSet, ring: SensorRing, cfg: PSCConfig) -> list[ExtractedLine]:
    """:func:`extract_psc` in one call of the compiled kernel: the arcs, votes, filter,
    labelling, clusters, refinement and split rounds of :func:`_run_numpy`, the member fit
    (:func:`fit_lines`) and the corner rules (:func:`corner_phantoms`), the numpy code's
    operations in its order (the same lines)."""
    tab = arc_table(ring, cfg.points_per_arc)
    target, taps = _spread_table(cfg.rho_bins, cfg.theta_bins, cfg.fir_size, cfg.fir_cutoff)
    ints, floats = _kernel_numbers(cfg)
    found = _pscc.extract(
        np.ascontiguousarray(echoes.path, dtype=np.int64),
        np.ascontiguousarray(echoes.tx, dtype=np.int64),
        np.ascontiguousarray(echoes.rx, dtype=np.int64),
        np.ascontiguousarray(echoes.path_m, dtype=np.float64),
        np.ascontiguousarray(echoes.range_m, dtype=np.float64),
        np.ascontiguousarray(echoes.origin, dtype=np.float64),
        bool((echoes.rank > 0).any()),
        tab.cos_psi, tab.sin_psi, tab.direction, tab.beta, tab.positions, target, taps,
        ints, floats,
    )
    return [ExtractedLine("psc", Line(r, t), np.array([[c00, c01], [c10, c11]]), (x1, y1),
                          (x2, y2), pairs)
            for r, t, c00, c01, c10, c11, x1, y1, x2, y2, pairs in found]
