"""EKF self-localization against a line map (dissertation chapter 5)."""

from sonard.localization.ekf import PoseEKF, UpdateResult, make_spd
from sonard.localization.localizer import Localizer, TargetsProvider, initial_covariance
from sonard.localization.matching import Match, joint_nis, jointly_compatible, match_lines, stack
from sonard.localization.measurement import TargetArrays, predict_target, predict_targets, residual
from sonard.localization.motion import deskew, rotated
from sonard.localization.plant import PlantPrediction, control_from_odometry, predict
from sonard.localization.types import PoseEstimate

__all__ = [
    "Localizer",
    "Match",
    "PlantPrediction",
    "PoseEKF",
    "PoseEstimate",
    "TargetArrays",
    "TargetsProvider",
    "UpdateResult",
    "control_from_odometry",
    "deskew",
    "initial_covariance",
    "joint_nis",
    "jointly_compatible",
    "make_spd",
    "match_lines",
    "predict",
    "predict_target",
    "predict_targets",
    "residual",
    "rotated",
    "stack",
]
