"""Planar poses (x, y, θ) with composition; REP-103 axes (x forward, y left, θ CCW)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import wrap_angle


@dataclass(frozen=True, slots=True)
class Pose2:
    """A pose of a robot (or sensor) frame in a parent frame."""

    x: float
    y: float
    theta: float

    def compose(self, other: Pose2) -> Pose2:
        """self ⊕ other: ``other`` expressed in self's frame, returned in the parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.theta + other.theta),
        )

    def inverse(self) -> Pose2:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle(-self.theta))

    def lerp(self, other: Pose2, f: float) -> Pose2:
        """The pose a fraction ``f`` of the way from self to ``other`` (θ on the shorter arc)."""
        return Pose2(
            self.x + f * (other.x - self.x),
            self.y + f * (other.y - self.y),
            wrap_angle(self.theta + f * wrap_angle(other.theta - self.theta)),
        )

    def relative_to(self, earlier: Pose2) -> Pose2:
        """The motion from ``earlier`` to self in the earlier frame (eq. 5.34's control input)."""
        return earlier.inverse().compose(self)

    def to_world(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Points (…, 2) in this frame → parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        p = np.asarray(points, dtype=np.float64)
        out = np.empty_like(p)
        out[..., 0] = self.x + c * p[..., 0] - s * p[..., 1]
        out[..., 1] = self.y + s * p[..., 0] + c * p[..., 1]
        return out

    def to_local(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Points (…, 2) in the parent frame → this frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        p = np.asarray(points, dtype=np.float64)
        dx = p[..., 0] - self.x
        dy = p[..., 1] - self.y
        out = np.empty_like(p)
        out[..., 0] = c * dx + s * dy
        out[..., 1] = -s * dx + c * dy
        return out

    def as_array(self) -> NDArray[np.float64]:
        return np.array([self.x, self.y, self.theta])
