"""Self-localization by multi-target tracking (dissertation 5.3) and the SLAM side of 5.4.

Each cycle: predict the pose from the odometry motion (5.41, 5.43), match the extracted
lines against the targets detectable from the predicted pose (5.3.1), update with all matches
stacked (5.47–5.49). With a prior map the targets carry no covariance; in SLAM mode they do,
and the decoupled strategy of 5.4 is: call :meth:`Localizer.step` against the current map
first, then let the map builder add the lines at the returned pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from sonard.config.localization import LocalizationConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.pose import Pose2
from sonard.localization import plant
from sonard.localization.ekf import PoseEKF
from sonard.localization.matching import Match, match_lines, stack
from sonard.localization.measurement import TargetArrays, residual
from sonard.localization.types import PoseEstimate
from sonard.mapping.types import MapTarget

FloatArray = NDArray[np.float64]
TargetsProvider = Callable[[], Sequence[MapTarget]]


def initial_covariance(cfg: LocalizationConfig) -> FloatArray:
    return np.diag(np.square(np.asarray(cfg.initial_std, dtype=np.float64)))


class Localizer:
    """The per-cycle pose filter; pure (no I/O), one instance per robot."""

    def __init__(
        self, cfg: LocalizationConfig, targets_provider: TargetsProvider | None = None
    ) -> None:
        self.cfg = cfg
        self._provider = targets_provider
        self._ekf = PoseEKF(
            np.asarray(cfg.initial_pose, dtype=np.float64), initial_covariance(cfg), cfg.eig_floor
        )
        self._last_odom: Pose2 | None = None
        self._last_t: float | None = None
        self._last_match_t: float | None = None
        self._nis_ema = 0.0
        self.last_matches: list[Match] = []

    @property
    def pose(self) -> Pose2:
        x = self._ekf.x
        return Pose2(float(x[0]), float(x[1]), float(x[2]))

    @property
    def cov(self) -> FloatArray:
        return self._ekf.p.copy()

    def reset(self, pose: Pose2, cov: FloatArray | None = None) -> None:
        """Restart the filter at ``pose`` (covariance from ``initial_std`` when None)."""
        p = initial_covariance(self.cfg) if cov is None else np.asarray(cov, dtype=np.float64)
        if p.shape != (3, 3):
            raise ValueError(f"pose covariance must be 3×3, got {p.shape}")
        self._ekf = PoseEKF(pose.as_array(), p, self.cfg.eig_floor)
        self._last_match_t = self._last_t
        self._nis_ema = 0.0
        self.last_matches = []

    def _predict(self, t: float, odom: Pose2 | None) -> None:
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        x = self._ekf.x
        if odom is not None and self._last_odom is not None:
            u = plant.control_from_odometry(self._last_odom, odom)
            if math.hypot(u[0], u[1]) <= self.cfg.max_odom_step_m:
                pr = plant.predict(x, u, self.cfg)
                self._ekf.predict(pr.x, pr.f_x, pr.q)
            else:  # an odometry reset: no usable motion
                self._ekf.predict(x, np.eye(3), plant.idle_noise(dt, self.cfg))
        elif self._last_t is not None:
            self._ekf.predict(x, np.eye(3), plant.idle_noise(dt, self.cfg))
        if odom is not None:
            self._last_odom = odom

    def step(
        self,
        t: float,
        odom: Pose2 | None,
        lines: Sequence[ExtractedLine],
        targets: Sequence[MapTarget] | None = None,
    ) -> PoseEstimate:
        """One cycle: prediction from ``odom``, matching of ``lines``, update.

        ``targets`` defaults to the provider given at construction (none: prediction only).
        """
        if self._last_t is None:
            self._last_match_t = t
        self._predict(t, odom)
        self._last_t = t
        if targets is None:
            targets = self._provider() if self._provider is not None else ()

        matches: list[Match] = []
        nis = 0.0
        if lines and targets:
            ta = TargetArrays.from_targets(targets)
            matches = match_lines(lines, ta, self.pose, self._ekf.p, self.cfg)
        if matches:
            z, zp, h, r = stack(matches)
            res = self._ekf.update(z, zp, h, r, residual)
            nis = res.nis
            a = self.cfg.nis_smoothing
            self._nis_ema = (1.0 - a) * self._nis_ema + a * nis / z.shape[0]
            self._last_match_t = t
        self.last_matches = matches

        starved = self._last_match_t is not None and t - self._last_match_t > self.cfg.lost_after_s
        lost = starved or self._nis_ema > self.cfg.lost_nis_per_dof
        return PoseEstimate(self.pose, self.cov, lost=lost, matched=len(matches), nis=nis)
