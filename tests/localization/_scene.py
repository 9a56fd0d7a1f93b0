"""Synthetic walls and the lines a robot would extract from them (no simulator needed)."""

from __future__ import annotations

import numpy as np

from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, Segment
from sonard.geometry.pose import Pose2
from sonard.mapping.types import MapTarget


def wall(i: int, p1: tuple[float, float], p2: tuple[float, float], cov=None) -> MapTarget:
    return MapTarget(i, Line.through(p1, p2), p1, p2, cov)


def observe(
    target: MapTarget,
    pose: Pose2,
    rng: np.random.Generator,
    sigma_rho: float = 0.01,
    sigma_theta: float = 0.01,
) -> ExtractedLine:
    """The wall as seen from ``pose`` (robot frame) with Gaussian (ρ, θ) noise."""
    rel = pose.inverse()
    seg = Segment.from_points(target.p1, target.p2).transformed(rel)
    rho = seg.line.rho + rng.normal(0.0, sigma_rho) if sigma_rho > 0 else seg.line.rho
    th = seg.line.theta + rng.normal(0.0, sigma_theta) if sigma_theta > 0 else seg.line.theta
    line = Line.normalized(rho, th)
    s = Segment.on_line(line, seg.p1, seg.p2)
    cov = np.diag([max(sigma_rho, 1e-3) ** 2, max(sigma_theta, 1e-3) ** 2])
    return ExtractedLine("psc", line, cov, s.p1, s.p2)
