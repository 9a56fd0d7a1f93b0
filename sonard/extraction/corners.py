"""Corner phantoms among the lines of one cycle (PSC and TR; docs/extraction-psc.md).

A concave corner retro-reflects: every arc of its echoes passes through the corner point, so
both sonar extractors see a short "line" through the corner perpendicular to the sensors'
bearing, oblique to both walls. Neither the text's PSC nor its TR has a test against it; these
two rules drop such lines after extraction.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sonard.extraction.types import ExtractedLine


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
    n = len(lines)
    out = np.zeros(n, dtype=np.bool_)
    if n < 3:
        return out
    th = np.array([ln.line.theta for ln in lines])
    rh = np.array([ln.line.rho for ln in lines])
    mid = np.array([[0.5 * (ln.p1[0] + ln.p2[0]), 0.5 * (ln.p1[1] + ln.p2[1])] for ln in lines])
    for i in range(n):
        for j in range(i + 1, n):
            det = math.sin(th[j] - th[i])
            if abs(det) < math.sin(min_angle_rad):
                continue
            x = (rh[i] * math.sin(th[j]) - rh[j] * math.sin(th[i])) / det
            y = (rh[j] * math.cos(th[i]) - rh[i] * math.cos(th[j])) / det
            dist = np.abs(x * np.cos(th) + y * np.sin(th) - rh)
            near = np.hypot(mid[:, 0] - x, mid[:, 1] - y) <= 2.0 * radius_m
            oblique = (np.abs(np.sin(th - th[i])) >= math.sin(off_rad)) & (
                np.abs(np.sin(th - th[j])) >= math.sin(off_rad)
            )
            hit = (dist <= radius_m) & near & oblique
            hit[[i, j]] = False
            out |= hit
    return out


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
    n = len(lines)
    if n < 2:
        return np.zeros(n, dtype=np.bool_)
    th = np.array([ln.line.theta for ln in lines])
    rh = np.array([ln.line.rho for ln in lines])
    p1 = np.array([ln.p1 for ln in lines])
    p2 = np.array([ln.p2 for ln in lines])
    mid = 0.5 * (p1 + p2)  # (n, 2)
    nrm = np.stack([np.cos(th), np.sin(th)], axis=1)
    dirv = np.stack([-np.sin(th), np.cos(th)], axis=1)
    # [i, j]: line i's midpoint against line j
    dist = np.abs(mid @ nrm.T - rh[None, :])
    t = mid @ dirv.T
    t1 = np.einsum("jc,jc->j", p1, dirv)
    t2 = np.einsum("jc,jc->j", p2, dirv)
    outside = (t < np.minimum(t1, t2)[None, :]) | (t > np.maximum(t1, t2)[None, :])
    oblique = np.abs(np.sin(th[:, None] - th[None, :])) >= math.sin(off_rad)
    hit = (dist <= radius_m) & outside & oblique
    np.fill_diagonal(hit, False)
    found: NDArray[np.bool_] = np.asarray(hit.any(axis=1), dtype=np.bool_)
    return found
