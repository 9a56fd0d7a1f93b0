"""A 360° laser range finder on the robot: rays against laser-visible segments."""

from __future__ import annotations

import math

import numpy as np

from sonard.cycles.model import LaserScan
from sonard.geometry.pose import Pose2
from sonard.sim.environment import Environment

STEP_RAD = math.radians(0.5)


def laser_scan(
    env: Environment,
    pose: Pose2,
    *,
    step: float = STEP_RAD,
    max_range: float = 20.0,
    sigma: float = 0.0,
    rng: np.random.Generator | None = None,
) -> LaserScan:
    """Scan from the robot origin, angle_min −π, ``step`` increments; NaN = no return."""
    n = int(round(2.0 * math.pi / step))
    ang = -math.pi + step * np.arange(n)
    world = ang + pose.theta
    dx, dy = np.cos(world), np.sin(world)
    sel = np.flatnonzero(env.laser_visible)
    q1, q2 = env.p1[sel], env.p2[sel]
    ranges = np.full(n, np.nan)
    if sel.size:
        sx, sy = q2[:, 0] - q1[:, 0], q2[:, 1] - q1[:, 1]
        wx, wy = q1[:, 0] - pose.x, q1[:, 1] - pose.y
        den = dx[:, None] * sy[None, :] - dy[:, None] * sx[None, :]
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (wx[None, :] * sy[None, :] - wy[None, :] * sx[None, :]) / den
            u = (wx[None, :] * dy[:, None] - wy[None, :] * dx[:, None]) / den
        ok = (np.abs(den) > 1e-15) & (t > 0.0) & (u >= 0.0) & (u <= 1.0) & (t <= max_range)
        t = np.where(ok, t, np.inf)
        best = t.min(axis=1)
        ranges = np.where(np.isfinite(best), best, np.nan)
    if sigma > 0.0 and rng is not None:
        fin = np.isfinite(ranges)
        ranges[fin] = np.maximum(ranges[fin] + rng.normal(0.0, sigma, int(fin.sum())), 0.0)
    return LaserScan(-math.pi, step, ranges)
