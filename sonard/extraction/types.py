"""What every line extractor returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import Line

METHODS = ("psc", "tr", "laser", "edkf")


@dataclass(frozen=True, slots=True)
class ExtractedLine:
    """A reflection line found in one cycle, robot frame (interfaces.md section 5 ``lines``).

    ``cov`` is the 2×2 covariance of (ρ, θ); ``paths`` the (tx, rx) echo paths that support it
    (empty for laser lines); ``pseudo`` marks laser pseudo segments (scanner transitions).
    ``second_echo`` marks a line of TR's second-echo pass (docs/extraction-tr.md section 12),
    ``refit`` one TR fitted again without outlying readings (section 11): such a line is
    published and may match a map target, but starts no new one (:attr:`seeds_map`;
    docs/mapping.md, "Lines that start no target"). No flag is part of the record.
    """

    method: str
    line: Line
    cov: NDArray[np.float64]
    p1: tuple[float, float]
    p2: tuple[float, float]
    paths: tuple[tuple[int, int], ...] = ()
    pseudo: bool = False
    second_echo: bool = False
    refit: bool = False

    @property
    def seeds_map(self) -> bool:
        """Whether a map may start a new target or segment from this line."""
        return not (self.pseudo or self.second_echo or self.refit)

    def as_record(self) -> dict[str, object]:
        return {
            "method": self.method,
            "frame": "robot",
            "rho_m": self.line.rho,
            "theta_rad": self.line.theta,
            "cov": [[float(v) for v in row] for row in self.cov],
            "p1": [self.p1[0], self.p1[1]],
            "p2": [self.p2[0], self.p2[1]],
            "paths": [[a, b] for a, b in self.paths],
        }
