"""Lines in Hesse normal form x·cos θ + y·sin θ = ρ (ρ ≥ 0, θ in (−π, π]) and segments.

Frame transforms of lines and of their 2×2 (ρ, θ) covariances use the Jacobian of the
transform (Song & Tang 1996: P' = J P Jᵀ; dissertation eq. 5.38–5.40 and 6.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from sonard.geometry.pose import Pose2

FloatArray = NDArray[np.float64]


def wrap_angle(a: float) -> float:
    """Angle into (−π, π]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def wrap_angles(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vectorised :func:`wrap_angle`."""
    w = np.remainder(np.asarray(a, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w <= -np.pi, w + 2.0 * np.pi, w)


@dataclass(frozen=True, slots=True)
class Line:
    """An infinite line x·cos θ + y·sin θ = ρ; construct through :meth:`normalized`."""

    rho: float
    theta: float

    @staticmethod
    def normalized(rho: float, theta: float) -> Line:
        """The same line with ρ ≥ 0 and θ in (−π, π]."""
        if rho < 0.0:
            rho, theta = -rho, theta + math.pi
        return Line(rho, wrap_angle(theta))

    @staticmethod
    def through(p1: tuple[float, float], p2: tuple[float, float]) -> Line:
        """The line through two distinct points."""
        dx, dy = p2[0] - p1[0], p2[1] - p1[1]
        if dx == 0.0 and dy == 0.0:
            raise ValueError("a line needs two distinct points")
        theta = math.atan2(dx, -dy)  # normal to the direction
        rho = p1[0] * math.cos(theta) + p1[1] * math.sin(theta)
        return Line.normalized(rho, theta)

    @property
    def normal(self) -> tuple[float, float]:
        return (math.cos(self.theta), math.sin(self.theta))

    def distance(self, points: FloatArray) -> FloatArray:
        """Signed distance of points (…, 2): positive on the far side from the origin."""
        p = np.asarray(points, dtype=np.float64)
        d: FloatArray = p[..., 0] * math.cos(self.theta) + p[..., 1] * math.sin(self.theta)
        return d - self.rho

    def foot(self, point: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
        """Foot of the perpendicular from ``point``."""
        d = float(self.distance(np.array(point)))
        c, s = math.cos(self.theta), math.sin(self.theta)
        return (point[0] - d * c, point[1] - d * s)

    def project(self, points: FloatArray) -> FloatArray:
        """Feet of the perpendiculars of points (…, 2) on the line."""
        p = np.asarray(points, dtype=np.float64)
        d = self.distance(p)[..., None]
        n = np.array([math.cos(self.theta), math.sin(self.theta)])
        feet: FloatArray = p - d * n
        return feet

    def to_world(
        self, pose: Pose2, cov: FloatArray | None = None
    ) -> tuple[Line, FloatArray | None]:
        """A robot-frame line (and its covariance) in the world frame of ``pose``.

        θw = θr + Φ, ρw = ρr + X cos θw + Y sin θw; J = ∂(ρw, θw)/∂(ρr, θr).
        """
        tw = self.theta + pose.theta
        rw = self.rho + pose.x * math.cos(tw) + pose.y * math.sin(tw)
        j = np.array([[1.0, -pose.x * math.sin(tw) + pose.y * math.cos(tw)], [0.0, 1.0]])
        return _finish(rw, tw, j, cov)

    def to_robot(
        self, pose: Pose2, cov: FloatArray | None = None
    ) -> tuple[Line, FloatArray | None]:
        """A world-frame line (and its covariance) in the robot frame at ``pose``.

        θr = θw − Φ, ρr = ρw − X cos θw − Y sin θw (eq. 5.38–5.40).
        """
        tw = self.theta
        rr = self.rho - pose.x * math.cos(tw) - pose.y * math.sin(tw)
        j = np.array([[1.0, pose.x * math.sin(tw) - pose.y * math.cos(tw)], [0.0, 1.0]])
        return _finish(rr, tw - pose.theta, j, cov)

    def jacobian_to_robot_wrt_pose(self, pose: Pose2) -> FloatArray:
        """∂(ρr, θr)/∂(X, Y, Φ) of :meth:`to_robot`, sign-corrected for a flipped result (5.45)."""
        tw = self.theta
        rr = self.rho - pose.x * math.cos(tw) - pose.y * math.sin(tw)
        j = np.array([[-math.cos(tw), -math.sin(tw), 0.0], [0.0, 0.0, -1.0]])
        if rr < 0.0:
            j[0] = -j[0]
        return j


def _finish(
    rho: float, theta: float, j: FloatArray, cov: FloatArray | None
) -> tuple[Line, FloatArray | None]:
    if rho < 0.0:
        j = j.copy()
        j[0] = -j[0]
    line = Line.normalized(rho, theta)
    if cov is None:
        return line, None
    c = np.asarray(cov, dtype=np.float64)
    out = j @ c @ j.T
    return line, 0.5 * (out + out.T)


@dataclass(frozen=True, slots=True)
class Segment:
    """A line segment: its supporting line and two end points on it."""

    line: Line
    p1: tuple[float, float]
    p2: tuple[float, float]

    @staticmethod
    def from_points(p1: tuple[float, float], p2: tuple[float, float]) -> Segment:
        return Segment(Line.through(p1, p2), p1, p2)

    @staticmethod
    def on_line(line: Line, p1: tuple[float, float], p2: tuple[float, float]) -> Segment:
        """End points projected onto ``line``."""
        pts = line.project(np.array([p1, p2]))
        return Segment(line, _pt(pts[0]), _pt(pts[1]))

    @property
    def length(self) -> float:
        return math.hypot(self.p2[0] - self.p1[0], self.p2[1] - self.p1[1])

    @property
    def midpoint(self) -> tuple[float, float]:
        return (0.5 * (self.p1[0] + self.p2[0]), 0.5 * (self.p1[1] + self.p2[1]))

    def transformed(self, pose: Pose2) -> Segment:
        """This robot-frame segment in the parent frame of ``pose``."""
        pts = pose.to_world(np.array([self.p1, self.p2]))
        line, _ = self.line.to_world(pose)
        return Segment(line, _pt(pts[0]), _pt(pts[1]))


def _pt(p: FloatArray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))
