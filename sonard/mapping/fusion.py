"""Straight line fusion (dissertation 6.3–6.4; Song & Tang 1996 ``similar`` and ``merge``).

Pure functions over :class:`MapLine`, the map's internal world-frame segment; the segment and
the primitives it shares with the coupled SLAM live in :mod:`sonard.landmarks.segments`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.landmarks.linalg import inv

# the segment and its primitives, shared with the coupled SLAM, re-exported
from sonard.landmarks.segments import _FLIP as _FLIP
from sonard.landmarks.segments import EXT_KEEP as EXT_KEEP
from sonard.landmarks.segments import FloatArray as FloatArray
from sonard.landmarks.segments import MapLine as MapLine
from sonard.landmarks.segments import align as align
from sonard.landmarks.segments import along as along
from sonard.landmarks.segments import at as at
from sonard.landmarks.segments import extent as extent
from sonard.landmarks.segments import floor_cov as floor_cov
from sonard.landmarks.segments import kalman_merge as kalman_merge
from sonard.landmarks.segments import mahalanobis2 as mahalanobis2
from sonard.landmarks.segments import merge_into as merge_into
from sonard.landmarks.segments import normalize as normalize
from sonard.landmarks.segments import orthogonal_regression as orthogonal_regression
from sonard.landmarks.segments import outermost as outermost
from sonard.landmarks.segments import robust_extent as robust_extent
from sonard.landmarks.segments import similar as similar

# ----------------------------------------------------------------------------- regions (6.3)


def regions(ends: FloatArray, link_m: float) -> NDArray[np.intp]:
    """Region label per segment (single linkage over Delaunay edges shorter than ``link_m``).

    ``ends`` is (n, 2, 2). Nodes are the midpoints (6.3) and, because merged map segments are
    long, also the end points, so that collinear pieces meeting end to end link up.

    The components of the Delaunay edges up to ``link_m`` are those of *all* node pairs up to
    ``link_m`` (single linkage): a pair p, q within it is either a Delaunay edge (no other node
    in the closed disk on the diameter pq) or has a node r in that disk, both of whose
    distances to p and q are shorter, and so on. So the pairs come from a k-d tree
    (``query_pairs``, microseconds) instead of a triangulation (qhull: about 2 ms even for ten
    segments); unlike qhull, which keeps one of two coincident nodes, two segments sharing an
    end point exactly are linked through it.
    """
    n = ends.shape[0]
    if n <= 1:
        return np.zeros(n, dtype=np.intp)
    # the midpoints as ends.mean(axis=1) computes them (the sum of the two, halved)
    nodes = np.concatenate([ends[:, 0], ends[:, 1], (ends[:, 0] + ends[:, 1]) / 2.0])
    if nodes.shape[0] <= _DENSE_NODES:
        # a consolidation's neighbourhood: every pair's hypot at once (no tree to build)
        x, y = nodes[:, 0], nodes[:, 1]
        near = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :]) <= link_m
        a, b = np.nonzero(np.triu(near, 1))
    else:
        # the tree's radius a little wide, the link decided by the same hypot as always
        pairs = cKDTree(nodes).query_pairs(link_m * (1.0 + 1e-9), output_type="ndarray")
        a, b = pairs[:, 0], pairs[:, 1]
        keep = np.hypot(*(nodes[a] - nodes[b]).T) <= link_m
        a, b = a[keep], b[keep]
    return components(n, a % n, b % n)  # node k belongs to segment k mod n


# up to this many nodes (3 per segment) regions() takes every pair's distance at once: the
# same links as the k-d tree's (each pair a < b by the same hypot), ~4x faster at 40 nodes
_DENSE_NODES = 150


def components(n: int, a: NDArray[np.intp], b: NDArray[np.intp]) -> NDArray[np.intp]:
    """Connected components of the undirected graph on ``n`` nodes with edges a[k]–b[k]:
    labels 0, 1, … in the order of each component's smallest node (what scipy's
    ``connected_components`` numbers them by, without building a sparse matrix).

    Union–find whose root is always its set's smallest node (the lesser root wins a union,
    paths halved on the way up); the labels number the roots in node order. (Until
    2026-12-22 min-label propagation in numpy: the same labels, ~70 µs for the twenty edges
    of a consolidation against ~10 µs.)
    """
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in zip(a.tolist(), b.tolist(), strict=True):
        ri, rj = root(i), root(j)
        if ri < rj:
            parent[rj] = ri
        elif rj < ri:
            parent[ri] = rj
    number: dict[int, int] = {}
    labels = [number.setdefault(root(i), len(number)) for i in range(n)]
    return np.array(labels, dtype=np.intp)


# ----------------------------------------------------------------------------- fusion (6.4)


def _fuse_group(members: Sequence[MapLine], new_id: int, floor: tuple[float, float],
                line: Line | None = None) -> MapLine:
    """One segment from a group of movable members.

    Without ``line``: Kalman merges in turn (Song & Tang), starting from the most observed
    member. With a regression ``line`` (6.4.2): that line, with the information sum of the
    members' covariances.
    """
    ref = max(members, key=lambda m: (m.observations, m.length))
    cov: FloatArray | None
    if line is None:
        rho, theta, cov = ref.rho, ref.theta, ref.cov
        for m in members:
            if m is ref:
                continue
            assert m.cov is not None
            r2, t2, c2 = align(m.rho, m.theta, m.cov, theta)
            assert c2 is not None
            u, cov = kalman_merge(np.array([rho, theta]), cov, np.array([r2, t2]), c2)
            rho, theta = float(u[0]), float(u[1])
    else:
        rho, theta = line.rho, line.theta
        info = np.zeros((2, 2))
        for m in members:
            assert m.cov is not None
            _, _, c = align(m.rho, m.theta, m.cov, theta)
            assert c is not None
            info += inv(c)
        cov = inv(info)
    rho, theta, cov = normalize(rho, theta, cov)
    if cov is not None:
        cov = floor_cov(0.5 * (cov + cov.T), *floor)
    out_line = Line(rho, theta)
    pts = np.array([[m.p1, m.p2] for m in members]).reshape(-1, 2)
    q1, q2 = extent(out_line, pts)
    methods: frozenset[str] = frozenset().union(*(m.methods for m in members))
    return MapLine(
        id=new_id, rho=rho, theta=theta, cov=cov, p1=q1, p2=q2,
        observations=sum(m.observations for m in members), methods=methods,
        first_t=min(m.first_t for m in members), last_t=max(m.last_t for m in members),
        prior=ref.prior, ext=outermost(out_line, np.vstack([m.end_points for m in members])),
    )


def _pieces(line: Line, members: Sequence[MapLine], dp: float) -> list[list[int]]:
    """Split members into runs along ``line`` whose gaps are at most ``dp``."""
    iv = []
    for k, m in enumerate(members):
        s = along(line, np.array([m.p1, m.p2]))
        iv.append((float(s.min()), float(s.max()), k))
    iv.sort()
    out: list[list[int]] = []
    hi = -math.inf
    for lo, up, k in iv:
        if out and lo - hi <= dp:
            out[-1].append(k)
            hi = max(hi, up)
        else:
            out.append([k])
            hi = up
    return out


def _consistent(line: Line, m: MapLine, ds: float, theta_s: float, gate: float) -> bool:
    """``m`` lies along a cluster's fused ``line``: its midpoint within 1.5 ds and its angle
    within 1.5 θs, or the lines agree within the χ² ``gate``.

    1.5 cells is the reach of a cluster member from the cluster centre on the grid before a
    chain of cells would be needed; it stops chaining across walls 3 cells apart.
    """
    ends = np.array([m.p1, m.p2])
    mid = ends.mean(axis=0)
    if abs(float(line.distance(mid))) >= 1.5 * ds:
        return False
    d_theta = abs(wrap_angle(line.theta - m.theta))
    d_theta = min(d_theta, math.pi - d_theta)
    if d_theta < 1.5 * theta_s:
        return True
    assert m.cov is not None
    return mahalanobis2(line.rho, line.theta, None, m.rho, m.theta, m.cov, mid) < gate


def _split_fuse(group: Sequence[MapLine], next_id: list[int], floor: tuple[float, float],
                ds: float, theta_s: float, dp: float, gate: float) -> list[MapLine]:
    """Fuse a cluster: members inconsistent with the fused line are kept apart, then the
    consistent ones are split into pieces along the line by gaps larger than dp."""
    if len(group) == 1:
        return list(group)
    fused = _fuse_group(group, -1, floor)
    ok = [_consistent(fused.line, m, ds, theta_s, gate) for m in group]
    inside = [m for m, k in zip(group, ok, strict=True) if k]
    outside = [m for m, k in zip(group, ok, strict=True) if not k]
    if len(inside) <= 1:
        return list(group)
    out = list(outside)
    for piece in _pieces(fused.line, inside, dp):
        ms = [inside[k] for k in piece]
        if len(ms) == 1:
            out.append(ms[0])
        else:
            out.append(_fuse_group(ms, _take(next_id), floor))
    return out


def _take(next_id: list[int]) -> int:
    next_id[0] += 1
    return next_id[0] - 1


def cluster_fusion(region: Sequence[MapLine], next_id: list[int], rho_step: float,
                   theta_step: float, floor: tuple[float, float], dp: float,
                   gate: float) -> list[MapLine]:
    """Clustering approach (6.4.1) for one region.

    Lines are Hough transformed about the region's centroid o and folded to θ in [0, π) with a
    signed ρ, so the same line never appears twice; the θ axis closes on itself with ρ mirrored.
    Occupied cells of the ρ_step × θ_step grid are clustered by 8-connected components (4.3.1;
    the FIR smoothing is left out: the items are already fused segments, and an 11 × 11 kernel
    of 0.10 m cells would join walls 0.3 m apart). Each cluster is fused by Kalman merges
    (the information-weighted centre, 4.15–4.16 with weights), its extent by 6.4.1.
    """
    movable = [m for m in region if not m.fixed]
    fixed = [m for m in region if m.fixed]
    if len(movable) <= 1:
        return list(region)
    mids = np.array([m.midpoint for m in movable])
    o = mids.mean(axis=0)
    origin = Pose2(float(o[0]), float(o[1]), 0.0)
    n_theta = max(1, round(math.pi / theta_step))
    cell_t = math.pi / n_theta
    cells: dict[tuple[int, int], list[int]] = {}
    for k, m in enumerate(movable):
        loc, _ = Line(m.rho, m.theta).to_robot(origin)
        r, th = loc.rho, loc.theta  # fold to θ in [0, π), ρ signed
        if th < 0.0:
            r, th = -r, th + math.pi
        elif th >= math.pi:
            r, th = -r, 0.0
        ir = math.floor(r / rho_step)
        it = min(math.floor(th / cell_t), n_theta - 1)
        cells.setdefault((ir, it), []).append(k)
    keys = list(cells)
    index = {c: i for i, c in enumerate(keys)}
    parent = list(range(len(keys)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for (ir, it), i in index.items():
        for dr in (-1, 0, 1):
            for dt in (-1, 0, 1):
                jt, jr = it + dt, ir + dr
                if jt < 0 or jt >= n_theta:  # across the seam θ = 0 ≡ π, ρ mirrored
                    jt, jr = jt % n_theta, -jr - 1
                j = index.get((jr, jt))
                if j is not None:
                    a, b = find(i), find(j)
                    if a != b:
                        parent[a] = b
    clusters: dict[int, list[MapLine]] = {}
    for c, i in index.items():
        clusters.setdefault(find(i), []).extend(movable[k] for k in cells[c])
    out = list(fixed)
    for group in clusters.values():
        out.extend(_split_fuse(group, next_id, floor, rho_step, theta_step, dp, gate))
    return out


def regression_fusion(region: Sequence[MapLine], next_id: list[int], rmse_max: float,
                      floor: tuple[float, float], dp: float) -> list[MapLine]:
    """Regression approach (6.4.2) for one region.

    Segments are ordered by their midpoints' projections on the midpoints' regression line,
    then regression lines are fitted cumulatively to the end points of consecutive segments;
    when the RMSE exceeds ``rmse_max`` the previous line is kept and a new one begun.
    """
    movable = [m for m in region if not m.fixed]
    fixed = [m for m in region if m.fixed]
    if len(movable) <= 1:
        return list(region)
    mids = np.array([m.midpoint for m in movable])
    if len(movable) >= 2 and float(np.ptp(mids, axis=0).max()) > 0.0:
        order_line, _ = orthogonal_regression(mids)
        order = np.argsort(along(order_line, mids), kind="stable")
    else:
        order = np.arange(len(movable))
    groups: list[list[MapLine]] = []
    current: list[MapLine] = []
    for k in order:
        m = movable[int(k)]
        if current:
            pts = np.array([[q.p1, q.p2] for q in [*current, m]]).reshape(-1, 2)
            _, rmse = orthogonal_regression(pts)
            if rmse > rmse_max:
                groups.append(current)
                current = []
        current.append(m)
    groups.append(current)
    out = list(fixed)
    for g in groups:
        if len(g) == 1:
            out.append(g[0])
            continue
        pts = np.array([[q.p1, q.p2] for q in g]).reshape(-1, 2)
        line, _ = orthogonal_regression(pts)
        for piece in _pieces(line, g, dp):
            ms = [g[k] for k in piece]
            if len(ms) == 1:
                out.append(ms[0])
            else:
                sub, _ = orthogonal_regression(np.array([[q.p1, q.p2] for q in ms]).reshape(-1, 2))
                out.append(_fuse_group(ms, _take(next_id), floor, line=sub))
    return out


def _pair_similar(a: MapLine, b: MapLine, ds: float, theta_s: float, dp: float) -> bool:
    """Song & Tang's ``similar`` between two map segments, symmetric: each midpoint within ds
    of the other line, the angle below θs and the gap along the longer one at most dp."""
    d_theta = abs(wrap_angle(a.theta - b.theta))
    if min(d_theta, math.pi - d_theta) >= theta_s:
        return False
    la, lb = a.line, b.line
    if abs(float(la.distance(np.array(b.midpoint)))) >= ds:
        return False
    if abs(float(lb.distance(np.array(a.midpoint)))) >= ds:
        return False
    ref = la if a.length >= b.length else lb
    sa = along(ref, np.array([a.p1, a.p2]))
    sb = along(ref, np.array([b.p1, b.p2]))
    gap = max(float(sb.min()) - float(sa.max()), float(sa.min()) - float(sb.max()), 0.0)
    return gap <= dp


def similar_merge(region: Sequence[MapLine], next_id: list[int], ds: float, theta_s: float,
                  dp: float, floor: tuple[float, float], passes: int = 3) -> list[MapLine]:
    """Song & Tang's step 6 over a region: merge similar pairs of map segments in turn.

    Run after the grid clustering: the Hough grid about the region's centroid separates two
    observations of one wall that differ by a few degrees when the centroid is far along the
    wall (Δρ = lever arm × Δθ); pairs are judged where they are. Most observed first.
    """
    fixed = [m for m in region if m.fixed]
    items = sorted((m for m in region if not m.fixed),
                   key=lambda m: (-m.observations, -m.length, m.id))
    for _ in range(passes):
        out: list[MapLine] = []
        changed = False
        for m in items:
            for k, o in enumerate(out):
                if _pair_similar(o, m, ds, theta_s, dp):
                    out[k] = _fuse_group([o, m], _take(next_id), floor)
                    changed = True
                    break
            else:
                out.append(m)
        items = out
        if not changed:
            break
    return fixed + items
