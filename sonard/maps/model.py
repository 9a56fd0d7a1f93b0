"""A world-frame line map: segments with their optional properties."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import Line, Segment


@dataclass(frozen=True, slots=True)
class MapSegment:
    """A map segment; ``extra`` keeps fields sonard does not interpret (round trip).

    Known optional properties: ``laser_visible`` (False for glass or objects outside the scan
    plane), ``reflectivity`` (0..1, scales the echo range), ``rho_m``/``theta_rad``/``cov``,
    ``source``, ``observations``.
    """

    p1: tuple[float, float]
    p2: tuple[float, float]
    laser_visible: bool = True
    sonar_visible: bool = True
    reflectivity: float = 1.0
    cov: tuple[tuple[float, float], tuple[float, float]] | None = None
    observations: int | None = None
    source: str | None = None
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def segment(self) -> Segment:
        return Segment.from_points(self.p1, self.p2)

    @property
    def line(self) -> Line:
        return Line.through(self.p1, self.p2)


@dataclass(frozen=True, slots=True)
class LineMap:
    segments: tuple[MapSegment, ...]
    frame: str = "world"

    def endpoints(self) -> NDArray[np.float64]:
        """(S, 2, 2) array of end points."""
        return np.array([[s.p1, s.p2] for s in self.segments], dtype=np.float64).reshape(-1, 2, 2)
