"""Map targets: the world-frame lines the localizer matches against."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import Line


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
