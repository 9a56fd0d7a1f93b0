"""Helpers: observe world walls from a pose as robot-frame extracted lines."""

from __future__ import annotations

import numpy as np
import pytest

from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2


def _observe(
    wall: tuple[tuple[float, float], tuple[float, float]],
    pose: Pose2,
    rng: np.random.Generator | None = None,
    sigma_rho: float = 0.01,
    sigma_theta: float = 0.01,
    sigma_end: float = 0.02,
    method: str = "psc",
) -> ExtractedLine:
    """A world wall as the robot at ``pose`` would extract it (noisy when ``rng`` is given)."""
    pts = pose.to_local(np.array(wall, dtype=np.float64))
    line = Line.through((pts[0, 0], pts[0, 1]), (pts[1, 0], pts[1, 1]))
    if rng is not None:
        line = Line.normalized(line.rho + rng.normal(0.0, sigma_rho),
                               line.theta + rng.normal(0.0, sigma_theta))
        d = np.array([-np.sin(line.theta), np.cos(line.theta)])
        pts = pts + rng.normal(0.0, sigma_end, size=(2, 1)) * d
    pts = line.project(pts)
    cov = np.diag([sigma_rho**2, sigma_theta**2])
    return ExtractedLine(method, line, cov, (float(pts[0, 0]), float(pts[0, 1])),
                         (float(pts[1, 0]), float(pts[1, 1])))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def observe():  # type: ignore[no-untyped-def]
    return _observe
