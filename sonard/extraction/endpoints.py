"""End points of an extracted line from its contributing sensors (dissertation 4.3.1, Fig. 4.20).

The text: for each extracted line the real and virtual sensors that contributed are listed,
"perpendicular reflection lines are drawn from the extracted straight line elements to the
contributive real and virtual sensors", the two outermost of them are determined and "the
points of intersection between the extracted straight line elements and their outermost
perpendicular reflection lines define the endpoints". A perpendicular reflection line from a
(virtual) sensor meets the line at the foot of the perpendicular from the sensor's position
(the virtual sensor of a cross echo sits midway between transmitter and receiver, eq. 4.94).
So: project every contributing (virtual) sensor position onto the line, order the feet along
the line's direction (−sin θ, cos θ) and keep the two extreme ones. TR (4.3.2) uses the same
construction.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sonard.extraction.echoes import EchoSet
from sonard.geometry.lines import Line

Point = tuple[float, float]


def perpendicular_feet(line: Line, origins: NDArray[np.float64]) -> NDArray[np.float64]:
    """Along-line coordinates t of the feet of the perpendiculars from ``origins`` (K, 2).

    A foot is ρ·n + t·d with n = (cos θ, sin θ), d = (−sin θ, cos θ).
    """
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    return -o[:, 0] * math.sin(line.theta) + o[:, 1] * math.cos(line.theta)


def point_at(line: Line, t: float) -> Point:
    """The point ρ·n + t·d of a line."""
    c, s = math.cos(line.theta), math.sin(line.theta)
    return (line.rho * c - t * s, line.rho * s + t * c)


def segment_endpoints(
    line: Line, echoes: EchoSet, members: NDArray[np.int64]
) -> tuple[Point, Point]:
    """End points of ``line`` from the outermost perpendicular reflection lines (4.3.1).

    ``members`` are the rows of ``echoes`` that support the line (repeats allowed). The ends
    are ordered along the line's direction (−sin θ, cos θ), i.e. counter-clockwise about the
    robot seen from the origin. With one contributing (virtual) sensor both ends coincide.
    """
    idx = np.asarray(members, dtype=np.int64)
    if idx.size == 0:
        foot = point_at(line, 0.0)
        return foot, foot
    # the extremes over the rows as given: a repeated row repeats its foot (no np.unique)
    o = echoes.origin[idx]
    t = -o[:, 0] * math.sin(line.theta) + o[:, 1] * math.cos(line.theta)
    return point_at(line, float(t.min())), point_at(line, float(t.max()))
