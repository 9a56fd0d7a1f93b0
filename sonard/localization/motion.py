"""Motion of the robot while one cycle's sensor groups fire (dissertation 3.2).

The groups fire ``slot`` seconds apart, so the echoes of one line were measured from
different robot positions. Driving at v towards a wall, a sensor firing τ later measures
the wall (n·v)·τ closer; neighbouring sensors fire in consecutive slots, so the fitted line
is tilted (about 3.5° at 0.2 m/s for the XR4000 ring) as well as shifted. :func:`deskew`
moves every supporting range back to the cycle start and refits the common tangent
(docs/localization.md).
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
GAUSS_NEWTON_STEPS = 3


def deskew(
    line: ExtractedLine, origins: FloatArray, taus: FloatArray, velocity: FloatArray
) -> ExtractedLine:
    """``line`` as seen from the cycle-start position of a robot translating at ``velocity``.

    ``origins`` (K, 2) are the (virtual) sensor positions of the line's echo paths, ``taus``
    (K,) their firing times after the cycle start, ``velocity`` the robot-frame (vx, vy) in
    m/s. The line is the common tangent of the echo circles, ρ − n(θ)·o_k = r_k; at the
    cycle start every range was longer by δ_k = (n·v)·τ_k. The start-time tangent is the
    least-squares solution of ρ − n(θ)·o_k = r_k + δ_k, by Gauss-Newton from the measured
    line (Jacobian [1, −t·o_k], t the line direction). At rest the line is returned unchanged.
    """
    if origins.shape[0] == 0:
        return line
    rho, th = line.line.rho, line.line.theta
    n = np.array([math.cos(th), math.sin(th)])
    ranges = rho - origins @ n  # of the paths on the measured line
    spread = float(np.ptp(origins @ np.array([-n[1], n[0]])))
    if origins.shape[0] < 2 or spread < MIN_SPREAD_M:
        new = Line.normalized(rho + float(n @ velocity) * float(np.mean(taus)), th)
    else:
        for _ in range(GAUSS_NEWTON_STEPS):  # the tangent condition is non-linear in θ
            n = np.array([math.cos(th), math.sin(th)])
            t = np.array([-n[1], n[0]])
            res = rho - origins @ n - (ranges + float(n @ velocity) * taus)
            jac = np.stack([np.ones(origins.shape[0]), -(origins @ t)], axis=1)
            step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
            rho, th = rho + float(step[0]), th + float(step[1])
        new = Line.normalized(rho, th)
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
