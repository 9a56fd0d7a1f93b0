"""Corner phantoms and short duplicates among map segments (docs/mapping.md, *Cleanup*).

A concave corner returns an echo from every direction within the beam; the extractors turn
those echoes into a short line through the corner, normal to the direction from the robot
to it: a *phantom* roughly 45° oblique to both walls. The functions here are pure geometry
over :class:`~sonard.mapping.fusion.MapLine`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sonard.config.mapping import MappingConfig
from sonard.geometry.lines import wrap_angle
from sonard.mapping.fusion import FloatArray, MapLine, along

# two walls form a corner when they are at least this far from parallel ("roughly
# perpendicular": 90° ± 30°)
_WALL_ANGLE_MIN = math.radians(60.0)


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
    return np.asarray(np.linalg.solve(m, np.array([a.rho, b.rho])), dtype=np.float64)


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
    if s.fixed or s.length > rule.max_length_m or s.length <= 0.0:
        return False
    big = [w for w in walls if w.id != s.id and w.length >= rule.wall_ratio * s.length]
    oblique = [w for w in big if angle_between(s, w) >= rule.min_angle_rad]
    for i, a in enumerate(oblique):
        if angle_between(s, a) <= 0.5 * math.pi - rule.min_angle_rad:
            x = _intersection(s, a)
            if x is not None:
                sx = float(along(s.line, x))
                s_lo, s_hi = sorted(float(v) for v in along(s.line, np.array([s.p1, s.p2])))
                margin = rule.line_tol_m / 3.0
                if (s_lo + margin <= sx <= s_hi - margin
                        and _point_segment(x, a) <= rule.line_tol_m):
                    return True
        for b in oblique[i + 1:]:
            if angle_between(a, b) < _WALL_ANGLE_MIN:
                continue
            c = _intersection(a, b)
            if c is None:
                continue
            if (_point_segment(c, a) <= rule.reach_m and _point_segment(c, b) <= rule.reach_m
                    and _near_corner(s, c, rule)):
                return True
    return False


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
