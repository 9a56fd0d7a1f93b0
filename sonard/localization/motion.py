"""Motion of the robot while one cycle's sensor groups fire (dissertation 3.2).

The groups fire ``slot`` seconds apart, so the echoes of one line were measured from
different robot positions. Driving at v towards a wall, a sensor firing τ later measures
the wall (n·v)·τ closer; neighbouring sensors fire in consecutive slots, so the fitted line
is tilted (about 3.5° at 0.2 m/s for the XR4000 ring) as well as shifted. :func:`deskew`
moves every supporting echo back to the cycle start and refits the line (docs/localization.md).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, Segment

FloatArray = NDArray[np.float64]

MIN_SPREAD_M = 0.01  # tangent points closer than this give no direction


def deskew(
    line: ExtractedLine, origins: FloatArray, taus: FloatArray, velocity: FloatArray
) -> ExtractedLine:
    """``line`` as seen from the cycle-start position of a robot translating at ``velocity``.

    ``origins`` (K, 2) are the (virtual) sensor positions of the line's echo paths, ``taus``
    (K,) their firing times after the cycle start, ``velocity`` the robot-frame (vx, vy) in
    m/s. The tangent points o_k + r_k·n of the fitted line are moved by (n·v)·τ_k along the
    normal (the range at the cycle start) and the line is refitted by orthogonal regression;
    for a robot at rest the refit returns the line unchanged.
    """
    if origins.shape[0] == 0:
        return line
    th = line.line.theta
    n = np.array([math.cos(th), math.sin(th)])
    r = line.line.rho - origins @ n  # ranges of the paths on the fitted line
    closing = float(n @ velocity)
    pts = origins + (r + closing * taus)[:, None] * n
    c = pts.mean(axis=0)
    t = np.array([-n[1], n[0]])
    spread = float(np.ptp((pts - c) @ t)) if pts.shape[0] > 1 else 0.0
    if spread < MIN_SPREAD_M:
        new = Line.normalized(float(c @ n), th)
    else:
        _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
        nn = vt[-1]
        if nn @ n < 0.0:
            nn = -nn
        new = Line.normalized(float(c @ nn), math.atan2(nn[1], nn[0]))
    seg = Segment.on_line(new, line.p1, line.p2)
    return replace(line, line=new, p1=seg.p1, p2=seg.p2)


def rotated(line: ExtractedLine, angle: float) -> ExtractedLine:
    """``line`` measured in a frame turned by ``angle`` about the robot centre, in the
    unturned frame: θ + angle, ρ unchanged (end points turned likewise)."""
    if angle == 0.0:
        return line
    c, s = math.cos(angle), math.sin(angle)

    def turn(p: tuple[float, float]) -> tuple[float, float]:
        return (c * p[0] - s * p[1], s * p[0] + c * p[1])

    new = Line.normalized(line.line.rho, line.line.theta + angle)
    return replace(line, line=new, p1=turn(line.p1), p2=turn(line.p2))
