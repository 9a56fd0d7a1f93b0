"""Dead-reckoning odometry with systematic drift along a true path.

Each step's true motion (dx, dy, dθ) in the earlier robot frame is distorted:
translation scaled by 1 + trans_scale, rotation by 1 + rot_scale, plus a heading bias
proportional to the distance travelled (rad per metre), plus optional Gaussian noise;
the odometry pose is the composition of the distorted steps, world-aligned at the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sonard.geometry.pose import Pose2


@dataclass(frozen=True, slots=True)
class OdometryModel:
    trans_scale: float = 0.01
    rot_scale: float = 0.01
    heading_bias_rad_per_m: float = 0.005
    trans_sigma: float = 0.0  # m per √m travelled
    rot_sigma: float = 0.0  # rad per √rad turned

    def step(self, motion: Pose2, rng: np.random.Generator | None = None) -> Pose2:
        dist = math.hypot(motion.x, motion.y)
        k = 1.0 + self.trans_scale
        dx, dy = motion.x * k, motion.y * k
        dth = motion.theta * (1.0 + self.rot_scale) + self.heading_bias_rad_per_m * dist
        if rng is not None and (self.trans_sigma > 0.0 or self.rot_sigma > 0.0):
            st = self.trans_sigma * math.sqrt(dist)
            dx += float(rng.normal(0.0, st)) if st > 0 else 0.0
            dy += float(rng.normal(0.0, st)) if st > 0 else 0.0
            sr = self.rot_sigma * math.sqrt(abs(motion.theta))
            dth += float(rng.normal(0.0, sr)) if sr > 0 else 0.0
        return Pose2(dx, dy, dth)


IDEAL = OdometryModel(0.0, 0.0, 0.0)


class Odometry:
    """Integrates distorted steps of a true trajectory (call :meth:`update` in time order)."""

    def __init__(
        self, model: OdometryModel, start: Pose2, rng: np.random.Generator | None = None
    ) -> None:
        self.model = model
        self._truth = start
        self.pose = start
        self._rng = rng

    def update(self, truth: Pose2) -> Pose2:
        motion = truth.relative_to(self._truth)
        self.pose = self.pose.compose(self.model.step(motion, self._rng))
        self._truth = truth
        return self.pose
