"""The pose estimate the localizer reports each cycle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.pose import Pose2


@dataclass(frozen=True, slots=True)
class PoseEstimate:
    """World-frame pose with its 3×3 covariance; ``lost`` when matching has failed too long.

    ``matched`` counts the extracted lines matched to map targets in this cycle and ``nis``
    is the normalised innovation squared of the update (0 when nothing matched).
    """

    pose: Pose2
    cov: NDArray[np.float64]
    lost: bool = False
    matched: int = 0
    nis: float = 0.0

    def as_record(self) -> dict[str, object]:
        return {
            "x_m": self.pose.x,
            "y_m": self.pose.y,
            "theta_rad": self.pose.theta,
            "cov": [[float(v) for v in row] for row in self.cov],
            "lost": self.lost,
        }
