"""Map targets: the world-frame lines the localizer matches against, and what a map builder
needs of a pose estimate."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2


@dataclass(frozen=True, slots=True)
class MapTarget:
    """A world-frame target line with its segment end points.

    ``cov`` is the 2×2 (ρ, θ) covariance of an uncertain (SLAM) target and ``None`` for a
    stationary prior-map target (dissertation 5.4).
    """

    id: int
    line: Line
    p1: tuple[float, float]
    p2: tuple[float, float]
    cov: NDArray[np.float64] | None = None
    observations: int = 0


class PoseWithCovariance(Protocol):
    """A world-frame pose and its 3×3 covariance (the localizer's ``PoseEstimate``)."""

    @property
    def pose(self) -> Pose2: ...

    @property
    def cov(self) -> NDArray[np.float64]: ...
