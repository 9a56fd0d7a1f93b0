"""Corner phantoms and short duplicates among map segments (docs/mapping.md, *Cleanup*).

A concave corner returns an echo from every direction within the beam; the extractors turn
those echoes into a short line through the corner, normal to the direction from the robot
to it: a *phantom* roughly 45° oblique to both walls. The functions here are pure geometry
over :class:`~sonard.landmarks.segments.MapLine`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sonard.config.mapping import MappingConfig
from sonard.geometry.lines import wrap_angle
from sonard.landmarks.linalg import solve
from sonard.landmarks.segments import FloatArray, MapLine, along

try:  # the compiled corner rules (sonard/extraction/_laserc.c, built by setup.py; optional)
    from sonard.extraction import _laserc as _kernels
except ImportError:  # pragma: no cover - no compiler: the numpy reference runs
    _kernels = None  # type: ignore[assignment]

# two walls form a corner when they are at least this far from parallel ("roughly
# perpendicular": 90° ± 30°)
_WALL_ANGLE_MIN = math.radians(60.0)
_SLACK = 1e-9  # WallArrays.within's bound widened by this (m)


@dataclass(frozen=True, slots=True)
class CornerRule:
    """Thresholds of :func:`is_corner_phantom` (the ``corner_*`` keys of ``[mapping]``)."""

    max_length_m: float = 0.6
    wall_ratio: float = 1.25
    reach_m: float = 1.5
    line_tol_m: float = 0.05
    radius_m: float = 0.30
    min_angle_rad: float = math.radians(20.0)

    @classmethod
    def from_config(cls, cfg: MappingConfig) -> CornerRule:
        return cls(cfg.corner_max_length_m, cfg.corner_wall_ratio, cfg.corner_reach_m,
                   cfg.corner_line_tol_m, cfg.corner_radius_m, cfg.corner_min_angle_rad)


def angle_between(a: MapLine, b: MapLine) -> float:
    """Angle between the two lines' directions, in [0, π/2]."""
    d = abs(wrap_angle(a.theta - b.theta))
    return min(d, math.pi - d)


def _point_segment(p: FloatArray, a: MapLine) -> float:
    """Distance of point ``p`` from segment ``a``."""
    q1, q2 = np.array(a.p1), np.array(a.p2)
    d = q2 - q1
    ll = float(d @ d)
    u = 0.0 if ll <= 0.0 else min(max(float((p - q1) @ d) / ll, 0.0), 1.0)
    return float(np.hypot(*(p - (q1 + u * d))))


def _intersection(a: MapLine, b: MapLine) -> FloatArray | None:
    """Intersection of the two (infinite) lines, ``None`` when (nearly) parallel."""
    m = np.array([[math.cos(a.theta), math.sin(a.theta)], [math.cos(b.theta), math.sin(b.theta)]])
    if abs(float(np.linalg.det(m))) < 1e-9:
        return None
    return solve(m, np.array([a.rho, b.rho]))


def _near_corner(s: MapLine, c: FloatArray, rule: CornerRule) -> bool:
    """``s``'s line passes within ``line_tol_m`` of ``c`` and the segment within ``radius_m``."""
    return (abs(float(s.line.distance(c))) <= rule.line_tol_m
            and _point_segment(c, s) <= rule.radius_m)


def is_corner_phantom(s: MapLine, walls: Sequence[MapLine], rule: CornerRule) -> bool:
    """Whether the short segment ``s`` is the phantom line of a concave corner.

    ``walls`` are the confirmed map segments near ``s``; only those at least ``wall_ratio``
    times longer than ``s`` count. ``s`` is a phantom when it is at most ``max_length_m`` long
    and either

    1. (two walls) two walls at least 60° apart have their lines' intersection c within
       ``reach_m`` of both segments, ``s`` is at least ``min_angle_rad`` oblique to both,
       and ``s``'s line passes within ``line_tol_m`` of c with the segment within
       ``radius_m`` of it; or
    2. (one wall, the other unmapped) ``s`` crosses a wall: it is oblique to it by
       ``min_angle_rad`` … 90° − ``min_angle_rad``, the intersection of the two lines lies
       inside ``s`` (at least ``line_tol_m`` / 3 from both its ends) and within ``line_tol_m``
       of the wall segment. A real wall ends at another wall; it does not pass through it.
    """
    return _short_movable(s, rule) and _phantom(s, WallArrays.of(walls), rule)


def is_corner_phantom_among(s: MapLine, walls: WallArrays, rule: CornerRule) -> bool:
    """:func:`is_corner_phantom` with the walls given as arrays (built once for many tests)."""
    if not _short_movable(s, rule):
        return False
    if _kernels is None:
        return _phantom(s, walls, rule)
    return _phantom_compiled(s, walls, rule)


def _phantom_compiled(s: MapLine, walls: WallArrays, rule: CornerRule) -> bool:
    """:func:`_phantom` by ``_laserc.corner_flags``: ``s`` appended to the walls as the one
    candidate (its length ``s.length``, as :func:`_phantom` takes it) and not a wall itself;
    the same operations, the same answer."""
    n = walls.ids.size
    ends = np.array([[s.p1, s.p2]], dtype=np.float64)
    wall_ok = np.ones(n + 1, dtype=np.bool_)
    wall_ok[n] = False
    flag = _corner_flags_compiled(
        np.append(walls.ids, np.int64(s.id)), np.append(walls.theta, s.theta),
        np.append(walls.rho, s.rho), np.concatenate([walls.seg, ends]),
        np.append(walls.length, s.length), np.concatenate([walls.centre, ends.mean(axis=1)]),
        wall_ok, np.array([n], dtype=np.int64), rule)
    return bool(flag[0])


def _corner_flags_compiled(
    ids: NDArray[np.int64], theta: FloatArray, rho: FloatArray, seg: FloatArray,
    length: FloatArray, centre: FloatArray, wall_ok: NDArray[np.bool_],
    cand: NDArray[np.int64], rule: CornerRule,
) -> NDArray[np.bool_]:
    """``_laserc.corner_flags`` (:func:`_corner_flags_numpy`'s rules) on the segments'
    arrays: which of ``cand`` are phantoms, ``wall_ok`` the segments that may be walls."""
    flag = np.zeros(cand.size, dtype=np.bool_)
    assert _kernels is not None
    _kernels.corner_flags(
        np.ascontiguousarray(ids, dtype=np.int64), np.ascontiguousarray(theta),
        np.ascontiguousarray(rho), np.ascontiguousarray(seg), np.ascontiguousarray(length),
        np.ascontiguousarray(centre), np.ascontiguousarray(wall_ok, dtype=np.bool_), cand,
        rule.wall_ratio, rule.reach_m, rule.line_tol_m, rule.radius_m, rule.min_angle_rad,
        0.5 * math.pi - rule.min_angle_rad, _WALL_ANGLE_MIN, _SLACK, flag)
    return flag


def _short_movable(s: MapLine, rule: CornerRule) -> bool:
    """Whether ``s`` may be a phantom at all: not a stationary prior segment, and short."""
    return not (s.fixed or s.length > rule.max_length_m or s.length <= 0.0)


@dataclass(frozen=True, slots=True)
class WallArrays:
    """The segments :func:`is_corner_phantom` compares with, as arrays (built once for many
    phantom tests: :func:`corner_phantoms`)."""

    ids: NDArray[np.int64]
    theta: FloatArray
    rho: FloatArray
    seg: FloatArray  # (k, 2, 2)
    length: FloatArray
    centre: FloatArray = field(init=False)  # (k, 2): the segments' midpoints

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", 0.5 * (self.seg[:, 0] + self.seg[:, 1]))

    def within(self, points: FloatArray, reach: FloatArray | float) -> NDArray[np.bool_]:
        """(…, k): which walls may come within ``reach`` of each of ``points`` (…, 2): a
        cheap necessary test (no point of a segment is nearer to a point than its midpoint's
        distance less half its length; widened by ``_SLACK`` against rounding). Only the
        walls it passes can take part in a phantom rule, which then tests them exactly."""
        p = np.asarray(points, dtype=np.float64)[..., None, :]
        d = np.hypot(self.centre[:, 0] - p[..., 0], self.centre[:, 1] - p[..., 1])
        return np.asarray(d - 0.5 * self.length <= np.asarray(reach)[..., None] + _SLACK,
                          dtype=np.bool_)

    @classmethod
    def of(cls, walls: Sequence[MapLine]) -> WallArrays:
        seg = np.array([[w.p1, w.p2] for w in walls], dtype=np.float64).reshape(-1, 2, 2)
        return cls(np.array([w.id for w in walls], dtype=np.int64),
                   np.array([w.theta for w in walls], dtype=np.float64),
                   np.array([w.rho for w in walls], dtype=np.float64), seg,
                   np.hypot(*(seg[:, 1] - seg[:, 0]).T))

    @classmethod
    def from_geometry(cls, ids: NDArray[np.int64],
                      geometry: tuple[FloatArray, FloatArray, FloatArray]) -> WallArrays:
        """The same arrays from the segments' ids and their (ρ, θ, end points (k, 2, 2))."""
        rho, theta, seg = geometry
        return cls(ids, theta, rho, seg, np.hypot(*(seg[:, 1] - seg[:, 0]).T))


def corner_phantoms(lines: Sequence[MapLine], rule: CornerRule) -> list[int]:
    """Indices of the segments of ``lines`` that :func:`is_corner_phantom` flags among
    ``lines``: the tests of :func:`_phantom` for all short segments at once (S short
    segments × W walls, and S × the wall pairs that meet at ≥ 60° within ``reach_m`` of both
    — a pair's corner does not depend on the short segment, so it is computed once)."""
    return corner_phantoms_among(WallArrays.of(lines), [s.fixed for s in lines], rule)


def corner_phantoms_among(walls: WallArrays, exempt: Sequence[bool], rule: CornerRule,
                          is_wall: NDArray[np.bool_] | None = None) -> list[int]:
    """:func:`corner_phantoms` of segments given as arrays (``exempt``: which are never
    phantoms — stationary prior segments, or segments only there as walls; ``is_wall``:
    which may serve as walls, default all — :func:`is_corner_phantom`'s ``walls`` for every
    segment at once)."""
    ends = walls.seg.tolist()
    cand = np.array([k for k, (f, (p1, p2)) in enumerate(zip(exempt, ends, strict=True))
                     if not f and 0.0 < math.dist(p1, p2) <= rule.max_length_m],
                    dtype=np.int64)
    if cand.size == 0 or walls.ids.size < 2:
        return []
    if _kernels is not None:
        wall_ok = np.ones(walls.ids.size, dtype=np.bool_) if is_wall is None else is_wall
        flag = _corner_flags_compiled(walls.ids, walls.theta, walls.rho, walls.seg,
                                      walls.length, walls.centre, wall_ok, cand, rule)
    else:
        flag = _corner_flags_numpy(walls, cand, rule, is_wall)
    out: list[int] = cand[flag].tolist()
    return out


def _corner_flags_numpy(walls: WallArrays, cand: NDArray[np.int64], rule: CornerRule,
                        is_wall: NDArray[np.bool_] | None) -> NDArray[np.bool_]:
    """Which of the short segments ``cand`` (indices of ``walls``) are phantoms
    (:func:`corner_phantoms_among`'s rules): the numpy reference and fallback of
    ``_laserc.corner_flags`` (the same operations, the same flags)."""
    th_s, rho_s = walls.theta[cand], walls.rho[cand]
    ends_s = walls.seg[cand]  # (S, 2, 2)
    len_s = walls.length[cand]
    n_s = cand.size
    mid = ends_s.mean(axis=1)  # (S, 2)
    # a wall further than reach + radius + |s| from s's midpoint can take part in neither rule
    use = ((walls.ids[None, :] != walls.ids[cand][:, None])
           & (walls.length[None, :] >= rule.wall_ratio * len_s[:, None])
           & walls.within(mid, rule.reach_m + rule.radius_m + len_s))
    if is_wall is not None:
        use &= is_wall[None, :]
    ang_s = _angles(th_s[:, None], walls.theta[None, :])  # (S, W)
    use &= ang_s >= rule.min_angle_rad
    flag = np.zeros(n_s, dtype=np.bool_)
    sin_s, cos_s = np.sin(th_s), np.cos(th_s)
    # one wall: s crosses it
    one = use & (ang_s <= 0.5 * math.pi - rule.min_angle_rad)
    if one.any():
        x, ok = _intersections(rho_s[:, None], th_s[:, None], walls.rho[None, :],
                               walls.theta[None, :])  # (S, W, 2)
        sx = -x[..., 0] * sin_s[:, None] + x[..., 1] * cos_s[:, None]
        se = -ends_s[..., 0] * sin_s[:, None] + ends_s[..., 1] * cos_s[:, None]  # (S, 2)
        margin = rule.line_tol_m / 3.0
        one &= (ok & (sx >= se.min(axis=1)[:, None] + margin)
                & (sx <= se.max(axis=1)[:, None] - margin))
        si, wi = np.nonzero(one)
        hit = _point_segments(x[si, wi], walls.seg[wi]) <= rule.line_tol_m
        flag[si[hit]] = True
    # two walls at least 60° apart meeting near s: the pairs among the walls any s may use
    rest = ~flag
    cols = np.flatnonzero(use[rest].any(axis=0))
    if cols.size >= 2:
        i, j = np.triu_indices(cols.size, 1)
        i, j = cols[i], cols[j]
        pair = _angles(walls.theta[i], walls.theta[j]) >= _WALL_ANGLE_MIN
        i, j = i[pair], j[pair]
        c, ok = _intersections(walls.rho[i], walls.theta[i], walls.rho[j], walls.theta[j])
        ok &= ((_point_segments(c, walls.seg[i]) <= rule.reach_m)
               & (_point_segments(c, walls.seg[j]) <= rule.reach_m))
        i, j, c = i[ok], j[ok], c[ok]
        if i.size:
            rows = np.flatnonzero(rest)
            both = use[rows][:, i] & use[rows][:, j]  # (S', P)
            dist = np.abs(c[None, :, 0] * cos_s[rows, None] + c[None, :, 1] * sin_s[rows, None]
                          - rho_s[rows, None])
            near = both & (dist <= rule.line_tol_m)
            si, pi = np.nonzero(near)
            if si.size:
                hit = _point_segments(c[pi], ends_s[rows[si]]) <= rule.radius_m
                flag[rows[si[hit]]] = True
    return flag


def _phantom(s: MapLine, walls: WallArrays, rule: CornerRule) -> bool:
    """:func:`is_corner_phantom` of a short movable ``s`` against the arrays ``walls``."""
    s_len = s.length
    ends_s = np.array([s.p1, s.p2], dtype=np.float64)
    # a wall further than reach + radius + |s| from s's midpoint can take part in neither rule
    mid = ends_s.mean(axis=0)
    use = ((walls.ids != s.id) & (walls.length >= rule.wall_ratio * s_len)
           & walls.within(mid, rule.reach_m + rule.radius_m + s_len))
    if not use.any():
        return False
    # vectorised over the walls (the loops of the definition above, in numpy)
    th, rho, seg = walls.theta[use], walls.rho[use], walls.seg[use]
    ang_s = _angles(s.theta, th)
    ob = ang_s >= rule.min_angle_rad
    th, rho, seg, ang_s = th[ob], rho[ob], seg[ob], ang_s[ob]
    if th.size == 0:
        return False
    # one wall: s crosses it
    one = ang_s <= 0.5 * math.pi - rule.min_angle_rad
    x, ok = _intersections(s.rho, s.theta, rho, th)
    sx = along(s.line, x)
    s_lo, s_hi = sorted(float(v) for v in along(s.line, ends_s))
    margin = rule.line_tol_m / 3.0
    one &= ok & (sx >= s_lo + margin) & (sx <= s_hi - margin)
    if one.any() and bool(np.any(_point_segments(x[one], seg[one]) <= rule.line_tol_m)):
        return True
    # two walls at least 60° apart meeting near s
    i, j = np.triu_indices(th.size, 1)
    pair = _angles(th[i], th[j]) >= _WALL_ANGLE_MIN
    i, j = i[pair], j[pair]
    if i.size == 0:
        return False
    c, ok = _intersections(rho[i], th[i], rho[j], th[j])
    near = (ok & (_point_segments(c, seg[i]) <= rule.reach_m)
            & (_point_segments(c, seg[j]) <= rule.reach_m)
            & (np.abs(s.line.distance(c)) <= rule.line_tol_m))
    if not near.any():
        return False
    ends = np.broadcast_to(ends_s, (int(near.sum()), 2, 2))
    return bool(np.any(_point_segments(c[near], ends) <= rule.radius_m))


def seen_through_wall(s: MapLine, viewpoint: FloatArray, walls: WallArrays,
                      rule: CornerRule) -> bool:
    """Whether the short segment ``s``, seen from ``viewpoint``, lies behind a wall.

    ``s`` (movable, at most ``max_length_m`` long) is behind a wall when the sight line from
    ``viewpoint`` to its midpoint crosses a wall segment at least ``wall_ratio`` times longer
    and the midpoint lies more than ``line_tol_m`` beyond that wall's line. Sound does not
    pass through a wall: such a line is an echo of the corner or of a second bounce (the
    concave corner's phantom whose line runs on behind one of its walls while the other wall
    is not mapped yet, which :func:`is_corner_phantom` cannot see). Only sonar segments (no
    laser observation): a laser line behind a target says more often that the target or the
    pose is off (the ACES log: ATE 2.61 → 6.57 m with laser lines tested too).
    """
    if "laser" in s.methods or not _short_movable(s, rule):
        return False
    use = (walls.ids != s.id) & (walls.length >= rule.wall_ratio * s.length)
    if not use.any():
        return False
    th, rho, seg = walls.theta[use], walls.rho[use], walls.seg[use]
    v = np.asarray(viewpoint, dtype=np.float64).reshape(2)
    mid = 0.5 * (np.array(s.p1, dtype=np.float64) + np.array(s.p2, dtype=np.float64))
    c, sn = np.cos(th), np.sin(th)
    side_v = c * v[0] + sn * v[1] - rho
    side_m = c * mid[0] + sn * mid[1] - rho
    cross = (side_v * side_m < 0.0) & (np.abs(side_m) > rule.line_tol_m)
    if not cross.any():
        return False
    f = side_v[cross] / (side_v[cross] - side_m[cross])
    x = v[None, :] + f[:, None] * (mid - v)[None, :]
    return bool(np.any(_point_segments(x, seg[cross]) <= 1e-9))


def _angles(a: float | FloatArray, b: FloatArray) -> FloatArray:
    """:func:`angle_between` of directions ``a`` and ``b``, vectorised."""
    d = np.abs(np.remainder(np.asarray(a) - b + math.pi, 2.0 * math.pi) - math.pi)
    return np.asarray(np.minimum(d, math.pi - d), dtype=np.float64)


def _intersections(rho_a: float | FloatArray, th_a: float | FloatArray, rho_b: FloatArray,
                   th_b: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """:func:`_intersection` vectorised: points (k, 2) and whether the lines are not parallel.

    cos a·x + sin a·y = ρa, cos b·x + sin b·y = ρb, det = sin(b − a) (Cramer's rule)."""
    det = np.cos(th_a) * np.sin(th_b) - np.sin(th_a) * np.cos(th_b)
    ok = np.abs(det) >= 1e-9
    safe = np.where(ok, det, 1.0)
    x = (rho_a * np.sin(th_b) - rho_b * np.sin(th_a)) / safe
    y = (rho_b * np.cos(th_a) - rho_a * np.cos(th_b)) / safe
    return np.stack([x, y], axis=-1), np.asarray(ok, dtype=np.bool_)


def _point_segments(p: FloatArray, seg: FloatArray) -> FloatArray:
    """:func:`_point_segment` vectorised: points (k, 2) to segments (k, 2, 2)."""
    q1, q2 = seg[:, 0], seg[:, 1]
    d = q2 - q1
    ll = np.einsum("ij,ij->i", d, d)
    u = np.clip(np.einsum("ij,ij->i", p - q1, d) / np.where(ll > 0.0, ll, 1.0), 0.0, 1.0)
    u = np.where(ll > 0.0, u, 0.0)
    foot = q1 + u[:, None] * d
    return np.asarray(np.hypot(*(p - foot).T), dtype=np.float64)


def absorbs(a: MapLine, s: MapLine, ds: float, theta_max: float) -> bool:
    """Whether the shorter, less observed ``s`` is another observation of ``a``.

    Both of ``s``'s end points lie within ``ds`` of ``a``'s line, the angle is below
    ``theta_max`` and ``s`` overlaps ``a``'s extent: a short sonar segment whose angle is off
    by a few degrees (σθ of a 0.2 m TR line is ≈ 2°) but which lies along the wall.
    """
    if a.id == s.id or s.fixed or a.length <= s.length or a.observations < s.observations:
        return False
    if angle_between(a, s) >= theta_max:
        return False
    ends = np.array([s.p1, s.p2])
    if float(np.abs(a.line.distance(ends)).max()) >= ds:
        return False
    la = a.line
    sa = along(la, np.array([a.p1, a.p2]))
    sn = along(la, ends)
    return float(sn.max()) > float(sa.min()) and float(sn.min()) < float(sa.max())
