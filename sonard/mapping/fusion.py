"""Straight line fusion (dissertation 6.3–6.4; Song & Tang 1996 ``similar`` and ``merge``).

Pure functions over :class:`MapLine`, the map's internal world-frame segment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError

from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.mapping.types import MapTarget
from sonard.maps.model import MapSegment

FloatArray = NDArray[np.float64]
_FLIP = np.diag([-1.0, 1.0])
EXT_KEEP = 8  # observed end points kept per side of a segment for the robust extent


@dataclass(frozen=True, slots=True)
class MapLine:
    """A world-frame map segment.

    ``cov`` is the (ρ, θ) covariance; ``None`` marks a stationary prior segment whose line
    never moves. ``p1``/``p2`` lie on the line, ordered along its direction (−sin θ, cos θ).
    """

    id: int
    rho: float
    theta: float
    cov: FloatArray | None
    p1: tuple[float, float]
    p2: tuple[float, float]
    observations: int
    methods: frozenset[str]
    first_t: float
    last_t: float
    prior: int | None = None  # index of the prior-map segment it came from
    corner: bool = False  # judged a corner phantom at the last consolidation (not published)
    ext: FloatArray | None = None  # observed end points, the EXT_KEEP outermost per side

    @property
    def end_points(self) -> FloatArray:
        """The observed end points kept for the extent (``p1``, ``p2`` when none)."""
        return np.array([self.p1, self.p2]) if self.ext is None else self.ext

    @property
    def line(self) -> Line:
        return Line(self.rho, self.theta)

    @property
    def length(self) -> float:
        return math.dist(self.p1, self.p2)

    @property
    def midpoint(self) -> tuple[float, float]:
        return (0.5 * (self.p1[0] + self.p2[0]), 0.5 * (self.p1[1] + self.p2[1]))

    @property
    def fixed(self) -> bool:
        return self.cov is None

    def as_target(self) -> MapTarget:
        """The segment as a localizer target (``cov`` None: a stationary prior segment)."""
        return MapTarget(id=self.id, line=self.line, p1=self.p1, p2=self.p2,
                         cov=None if self.cov is None else self.cov.copy(),
                         observations=self.observations)

    def as_segment(self) -> MapSegment:
        """The segment for the map file: covariance, observations, the methods that saw it
        and the exact (ρ, θ) in ``extra``."""
        c = self.cov
        cov = None if c is None else (
            (float(c[0, 0]), float(c[0, 1])), (float(c[1, 0]), float(c[1, 1])))
        return MapSegment(p1=self.p1, p2=self.p2, cov=cov, observations=self.observations,
                          source="+".join(sorted(self.methods)),
                          extra={"rho_m": self.rho, "theta_rad": self.theta})


# ----------------------------------------------------------------------------- primitives


def normalize(rho: float, theta: float, cov: FloatArray | None) -> tuple[float, float,
                                                                          FloatArray | None]:
    """ρ ≥ 0, θ in (−π, π]; flipping (ρ, θ) → (−ρ, θ + π) negates the covariance's ρθ term."""
    if rho < 0.0:
        rho, theta = -rho, theta + math.pi
        cov = None if cov is None else _FLIP @ cov @ _FLIP
    return rho, wrap_angle(theta), cov


def align(rho: float, theta: float, cov: FloatArray | None, theta_ref: float) -> tuple[
        float, float, FloatArray | None]:
    """The same line with its normal within ±π/2 of ``theta_ref`` (ρ may become negative)."""
    d = wrap_angle(theta - theta_ref)
    if abs(d) > 0.5 * math.pi:
        rho, d = -rho, wrap_angle(d + math.pi)
        cov = None if cov is None else _FLIP @ cov @ _FLIP
    return rho, theta_ref + d, cov


def kalman_merge(
    u1: FloatArray, p1: FloatArray | None, u2: FloatArray, p2: FloatArray
) -> tuple[FloatArray, FloatArray | None]:
    """Song & Tang's DKF merge: K = P1 (P1 + P2)⁻¹, u = u1 + K (u2 − u1), P = P1 − K P1.

    ``u`` = (ρ, θ) of two aligned lines; a ``None`` P1 (stationary) keeps u1.
    """
    if p1 is None:
        return u1, None
    s = p1 + p2
    try:
        k = np.linalg.solve(s.T, p1.T).T  # P1 S⁻¹
    except np.linalg.LinAlgError:
        return u1, p1
    diff = np.array([u2[0] - u1[0], wrap_angle(float(u2[1] - u1[1]))])
    u = u1 + k @ diff
    p = p1 - k @ p1
    return u, 0.5 * (p + p.T)


def floor_cov(cov: FloatArray, sigma_rho: float, sigma_theta: float) -> FloatArray:
    """Raise the diagonal to at least (σρ², σθ²); adding to the diagonal keeps it PSD."""
    out = np.array(cov, dtype=np.float64)
    out[0, 0] = max(out[0, 0], sigma_rho * sigma_rho)
    out[1, 1] = max(out[1, 1], sigma_theta * sigma_theta)
    return out


def along(line: Line, points: FloatArray) -> FloatArray:
    """Position of the feet of ``points`` (…, 2) along the line's direction (−sin θ, cos θ)."""
    p = np.asarray(points, dtype=np.float64)
    return -p[..., 0] * math.sin(line.theta) + p[..., 1] * math.cos(line.theta)


def at(line: Line, s: float) -> tuple[float, float]:
    """The point of the line at position ``s`` along its direction."""
    c, n = math.cos(line.theta), math.sin(line.theta)
    return (line.rho * c - s * n, line.rho * n + s * c)


def orthogonal_regression(points: FloatArray) -> tuple[Line, float]:
    """Total least squares line of points (eq. 4.1–4.12) and its RMSE."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c = p.mean(axis=0)
    d = p - c
    sxx, syy, sxy = float(d[:, 0] @ d[:, 0]), float(d[:, 1] @ d[:, 1]), float(d[:, 0] @ d[:, 1])
    # normal angle minimising Σ (x cos θ + y sin θ − ρ)²: tan 2θ = −2 sxy / (syy − sxx)
    theta = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)
    line = Line.normalized(c[0] * math.cos(theta) + c[1] * math.sin(theta), theta)
    rmse = float(np.sqrt(np.mean(line.distance(p) ** 2)))
    return line, rmse


def mahalanobis2(rho1: float, theta1: float, cov1: FloatArray | None, rho2: float,
                 theta2: float, cov2: FloatArray, at_point: FloatArray) -> float:
    """Squared Mahalanobis distance of two lines' (ρ, θ) about ``at_point``.

    Both lines are moved to a frame at ``at_point`` (so Δρ is the offset there, not a lever
    arm from the world origin) with their covariances, then aligned; S = P1 + P2.
    """
    o = Pose2(float(at_point[0]), float(at_point[1]), 0.0)
    l1, c1 = Line(rho1, theta1).to_robot(o, cov1)
    l2, c2 = Line(rho2, theta2).to_robot(o, cov2)
    assert c2 is not None
    r2, t2, c2 = align(l2.rho, l2.theta, c2, l1.theta)
    assert c2 is not None
    diff = np.array([r2 - l1.rho, t2 - l1.theta])
    s = c2 if c1 is None else c1 + c2
    try:
        return float(diff @ np.linalg.solve(s, diff))
    except np.linalg.LinAlgError:
        return math.inf


def similar(a: MapLine, line: Line, cov: FloatArray, ends: FloatArray, ds: float,
            theta_s: float, dp: float, gate: float) -> float | None:
    """Whether a new segment (``line``, ``cov``, ``ends``) belongs to map segment ``a``.

    Song & Tang's ``similar``: the angle between the lines is below θs, both new end points
    are within ds of ``a``'s line, and the gap along ``a`` is at most dp. Because sonar lines
    are noisy in angle (PSC up to 7.4°, 4.3.3), a segment is also similar when its midpoint is
    within ds of ``a``'s line, the angle is below 3 θs, the gap condition holds, and the lines
    agree within the χ² ``gate`` (0 disables this). Returns the mean distance of the new end
    points from ``a``'s line (the match score: geometric, so an uncertain map segment does not
    attract observations more than a well-observed one) or ``None``.
    """
    d_theta = abs(wrap_angle(line.theta - a.theta))
    d_theta = min(d_theta, math.pi - d_theta)
    if d_theta >= 3.0 * theta_s:  # cheap rejection before any array work
        return None
    la = a.line
    sa = along(la, np.array([a.p1, a.p2]))
    sn = along(la, ends)
    gap = max(float(sn.min()) - float(sa.max()), float(sa.min()) - float(sn.max()), 0.0)
    if gap > dp:
        return None
    mid = ends.mean(axis=0)
    if abs(float(la.distance(mid))) >= ds:
        return None
    dist = np.abs(la.distance(ends))
    if d_theta < theta_s and float(dist.max()) < ds:
        return float(dist.mean())
    d2 = mahalanobis2(a.rho, a.theta, a.cov, line.rho, line.theta, cov, mid)
    return float(dist.mean()) if d2 < gate else None


def extent(line: Line, points: FloatArray) -> tuple[tuple[float, float], tuple[float, float]]:
    """Outermost projections of ``points`` on ``line`` (6.4.1), ordered along the line."""
    s = along(line, points)
    return at(line, float(s.min())), at(line, float(s.max()))


def outermost(line: Line, points: FloatArray, keep: int = EXT_KEEP) -> FloatArray:
    """The ``keep`` points with the smallest and the ``keep`` with the largest projections."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] <= 2 * keep:
        return p
    order = np.argsort(along(line, p), kind="stable")
    out: FloatArray = p[np.concatenate([order[:keep], order[-keep:]])]
    return out


def robust_extent(line: Line, points: FloatArray,
                  stray: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Outermost projections (6.4.1) after dropping stray end points.

    On each side, an outermost projection further than ``stray`` from the next one is
    dropped, and so on, up to EXT_KEEP − 1 points and never more than half of them: an end
    seen once, well beyond the others (an echo from past the wall's end taken into the fit),
    does not stretch the published segment; two observations close together do.
    ``stray`` = 0 keeps the outermost.
    """
    s = np.sort(along(line, points))
    lo, hi = 0, s.size - 1
    if stray > 0.0:
        limit = min(EXT_KEEP - 1, (s.size - 1) // 2)
        while lo < limit and s[lo + 1] - s[lo] > stray:
            lo += 1
        while s.size - 1 - hi < limit and s[hi] - s[hi - 1] > stray:
            hi -= 1
    return at(line, float(s[lo])), at(line, float(s[hi]))


def merge_into(a: MapLine, rho: float, theta: float, cov: FloatArray, ends: FloatArray,
               observations: int, methods: frozenset[str], t: float,
               floor: tuple[float, float]) -> MapLine:
    """``a`` merged with another segment by :func:`kalman_merge`; extent by 6.4.1."""
    r2, t2, c2 = align(rho, theta, cov, a.theta)
    assert c2 is not None
    u, p = kalman_merge(np.array([a.rho, a.theta]), a.cov, np.array([r2, t2]), c2)
    r, th, p = normalize(float(u[0]), float(u[1]), p)
    if p is not None:
        p = floor_cov(p, *floor)
    line = Line(r, th)
    q1, q2 = extent(line, np.vstack([np.array([a.p1, a.p2]), ends]))
    return replace(a, rho=r, theta=th, cov=p, p1=q1, p2=q2,
                   observations=a.observations + observations, methods=a.methods | methods,
                   last_t=max(a.last_t, t),
                   ext=outermost(line, np.vstack([a.end_points, ends])))


# ----------------------------------------------------------------------------- regions (6.3)


def regions(ends: FloatArray, link_m: float) -> NDArray[np.intp]:
    """Region label per segment (single linkage over Delaunay edges shorter than ``link_m``).

    ``ends`` is (n, 2, 2). Nodes are the midpoints (6.3) and, because merged map segments are
    long, also the end points, so that collinear pieces meeting end to end link up.
    """
    n = ends.shape[0]
    if n <= 1:
        return np.zeros(n, dtype=np.intp)
    nodes = np.concatenate([ends[:, 0], ends[:, 1], ends.mean(axis=1)])
    owner = np.tile(np.arange(n), 3)
    try:
        tri = Delaunay(nodes)
    except QhullError:  # all nodes collinear: joggle them
        tri = Delaunay(nodes, qhull_options="QJ")
    s = tri.simplices
    a = np.concatenate([s[:, 0], s[:, 1], s[:, 2]])
    b = np.concatenate([s[:, 1], s[:, 2], s[:, 0]])
    keep = np.hypot(*(nodes[a] - nodes[b]).T) <= link_m
    oa, ob = owner[a[keep]], owner[b[keep]]
    g = coo_matrix((np.ones(oa.size), (oa, ob)), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    return np.asarray(labels, dtype=np.intp)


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
            info += np.linalg.inv(c)
        cov = np.asarray(np.linalg.inv(info), dtype=np.float64)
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
