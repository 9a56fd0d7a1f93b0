"""Corner phantoms among the lines of one cycle (PSC and TR; docs/extraction-psc.md).

A concave corner retro-reflects: every arc of its echoes passes through the corner point, so
both sonar extractors see a short "line" through the corner perpendicular to the sensors'
bearing, oblique to both walls. Neither the text's PSC nor its TR has a test against it; these
two rules drop such lines after extraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from sonard.extraction.types import ExtractedLine

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _arrays(
    lines: list[ExtractedLine] | tuple[ExtractedLine, ...],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """θ, ρ, p1 (n, 2) and p2 (n, 2) of the lines."""
    a = np.array([(ln.line.theta, ln.line.rho, *ln.p1, *ln.p2) for ln in lines]).reshape(-1, 6)
    return a[:, 0], a[:, 1], a[:, 2:4], a[:, 4:6]


@lru_cache(maxsize=64)
def _pairs(n: int) -> tuple[IntArray, IntArray]:
    """Every pair i < j of n lines."""
    i, j = np.triu_indices(n, 1)
    return i.astype(np.int64), j.astype(np.int64)


@dataclass(frozen=True, slots=True)
class _Geometry:
    """The lines as arrays: θ, ρ, cos θ, sin θ, end points and segment midpoints."""

    th: FloatArray
    rh: FloatArray
    c: FloatArray
    s: FloatArray
    p1: FloatArray  # (n, 2)
    p2: FloatArray
    mid: FloatArray

    @staticmethod
    def of(lines: list[ExtractedLine] | tuple[ExtractedLine, ...]) -> _Geometry:
        th, rh, p1, p2 = _arrays(lines)
        return _Geometry(th, rh, np.cos(th), np.sin(th), p1, p2, 0.5 * (p1 + p2))


def corner_lines(
    lines: list[ExtractedLine] | tuple[ExtractedLine, ...],
    radius_m: float,
    min_angle_rad: float = math.radians(60.0),
    off_rad: float = math.radians(20.0),
) -> NDArray[np.bool_]:
    """Which lines are the phantom of a concave corner between two other lines.

    A corner retro-reflects: every arc of its echoes passes through the corner point, so the
    potential lines cluster at the line through the corner perpendicular to the bearing of
    the sensors — a short "line" across the corner, oblique to both walls. A line is such a
    phantom when it passes within ``radius_m`` of the intersection of two other lines that
    meet at ≥ ``min_angle_rad``, its segment's midpoint lies within 2·``radius_m`` of it, and
    it is oblique by ≥ ``off_rad`` to both.
    """
    if len(lines) < 3:
        return np.zeros(len(lines), dtype=np.bool_)
    return _between_two(_Geometry.of(lines), radius_m, min_angle_rad, off_rad)


def _between_two(
    g: _Geometry, radius_m: float, min_angle_rad: float, off_rad: float
) -> NDArray[np.bool_]:
    n = g.th.shape[0]
    th, rh, c, s, mid = g.th, g.rh, g.c, g.s, g.mid
    i, j = _pairs(n)
    det = np.sin(th[j] - th[i])
    keep = np.abs(det) >= math.sin(min_angle_rad)
    if not keep.any():
        return np.zeros(n, dtype=np.bool_)
    i, j, det = i[keep], j[keep], det[keep]
    x = (rh[i] * s[j] - rh[j] * s[i]) / det  # the corner of lines i and j (pairs, )
    y = (rh[j] * c[i] - rh[i] * c[j]) / det
    dist = np.abs(x[:, None] * c[None, :] + y[:, None] * s[None, :] - rh[None, :])
    near = np.hypot(mid[None, :, 0] - x[:, None], mid[None, :, 1] - y[:, None]) <= 2.0 * radius_m
    off = math.sin(off_rad)
    oblique = (np.abs(np.sin(th[None, :] - th[i][:, None])) >= off) & (
        np.abs(np.sin(th[None, :] - th[j][:, None])) >= off
    )
    hit = (dist <= radius_m) & near & oblique  # (pairs, n)
    pair = np.arange(i.shape[0])
    hit[pair, i] = False
    hit[pair, j] = False
    found: NDArray[np.bool_] = np.asarray(hit.any(axis=0), dtype=np.bool_)
    return found


def corner_lines_one_wall(
    lines: list[ExtractedLine] | tuple[ExtractedLine, ...],
    radius_m: float,
    off_rad: float = math.radians(20.0),
) -> NDArray[np.bool_]:
    """Which lines are the phantom of a concave corner of which only one wall was extracted.

    The phantom sits at the corner, on the extracted wall's line beyond the wall's segment:
    a line is such a phantom when its segment's midpoint lies within ``radius_m`` of another
    line, outside that line's segment (p1–p2), and it is oblique to it by ≥ ``off_rad``. Two
    real walls cannot drop each other: a wall's midpoint is the foot of the robot's
    perpendicular, and the robot (radius ≥ 0.25 m) cannot stand within ``radius_m`` of the
    other wall's line.
    """
    if len(lines) < 2:
        return np.zeros(len(lines), dtype=np.bool_)
    return _one_wall(_Geometry.of(lines), radius_m, off_rad)


def _one_wall(g: _Geometry, radius_m: float, off_rad: float) -> NDArray[np.bool_]:
    th, rh, c, s, p1, p2, mid = g.th, g.rh, g.c, g.s, g.p1, g.p2, g.mid
    # [i, j]: line i's midpoint against line j
    dist = np.abs(mid[:, 0:1] * c[None, :] + mid[:, 1:2] * s[None, :] - rh[None, :])
    t = mid[:, 1:2] * c[None, :] - mid[:, 0:1] * s[None, :]
    t1 = p1[:, 1] * c - p1[:, 0] * s
    t2 = p2[:, 1] * c - p2[:, 0] * s
    outside = (t < np.minimum(t1, t2)[None, :]) | (t > np.maximum(t1, t2)[None, :])
    oblique = np.abs(np.sin(th[:, None] - th[None, :])) >= math.sin(off_rad)
    hit = (dist <= radius_m) & outside & oblique
    np.fill_diagonal(hit, False)
    found: NDArray[np.bool_] = np.asarray(hit.any(axis=1), dtype=np.bool_)
    return found


def corner_phantoms(
    lines: list[ExtractedLine] | tuple[ExtractedLine, ...],
    radius_m: float,
    one_wall: bool = True,
) -> NDArray[np.bool_]:
    """Both rules at once (:func:`corner_lines`, and with ``one_wall``
    :func:`corner_lines_one_wall`), the lines' arrays built once."""
    n = len(lines)
    if n < 2 or (n < 3 and not one_wall):
        return np.zeros(n, dtype=np.bool_)
    g = _Geometry.of(lines)
    drop = (_between_two(g, radius_m, math.radians(60.0), math.radians(20.0)) if n >= 3
            else np.zeros(n, dtype=np.bool_))
    if one_wall:
        drop |= _one_wall(g, radius_m, math.radians(20.0))
    return drop
