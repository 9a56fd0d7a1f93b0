"""Measurement model: world-frame targets seen as robot-frame (ρ, θ) lines (eq. 5.38–5.45).

sonard's lines are in Hesse normal form x·cos θ + y·sin θ = ρ with ρ ≥ 0, so the robot-frame
prediction of a target t = (ρt, θt) at the pose (X, Y, Φ) is

    ρ̂ = σ·(ρt − X·cos θt − Y·sin θt),   θ̂ = θt − Φ + (1 − σ)·π/2,

with σ = sign(ρt − X·cos θt − Y·sin θt): the dissertation's eq. 5.25/5.26 and 5.38–5.40 up to
the sign convention of ρ (its ρ̂ is the target's distance from the robot measured along the
target normal). The Jacobian (5.45) is ∂(ρ̂, θ̂)/∂(X, Y, Φ) = [[−σ cos θt, −σ sin θt, 0],
[0, 0, −1]]. An uncertain (SLAM) target's covariance C_t is moved into the robot frame with
J_t = ∂(ρ̂, θ̂)/∂(ρt, θt) = [[σ, σ(X sin θt − Y cos θt)], [0, 1]] (5.4). Everything here is
vectorised over the targets; :func:`predict_target` is the scalar form built on
:meth:`Line.to_robot` and :meth:`Line.jacobian_to_robot_wrt_pose`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import wrap_angles
from sonard.geometry.pose import Pose2
from sonard.mapping.types import MapTarget

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TargetArrays:
    """Map targets as arrays: (M,) ρ, θ; (M, 2) end points; (M, 2, 2) covariance (0 if None)."""

    rho: FloatArray
    theta: FloatArray
    p1: FloatArray
    p2: FloatArray
    cov: FloatArray

    @property
    def size(self) -> int:
        return int(self.rho.shape[0])

    @staticmethod
    def from_targets(targets: Sequence[MapTarget]) -> TargetArrays:
        m = len(targets)
        cov = np.zeros((m, 2, 2))
        for i, t in enumerate(targets):
            if t.cov is not None:
                cov[i] = t.cov
        return TargetArrays(
            rho=np.array([t.line.rho for t in targets], dtype=np.float64),
            theta=np.array([t.line.theta for t in targets], dtype=np.float64),
            p1=np.array([t.p1 for t in targets], dtype=np.float64).reshape(m, 2),
            p2=np.array([t.p2 for t in targets], dtype=np.float64).reshape(m, 2),
            cov=cov,
        )


@dataclass(frozen=True, slots=True)
class Predicted:
    """Measurement predictions ẑ = (ρ̂, θ̂) (M, 2), Jacobians H (M, 2, 3), target R (M, 2, 2)."""

    z: FloatArray
    h: FloatArray
    r: FloatArray
    sign: FloatArray


def predict_targets(ta: TargetArrays, pose: Pose2) -> Predicted:
    """Eq. 5.38–5.40 and 5.45 for all targets at once (module docstring)."""
    c, s = np.cos(ta.theta), np.sin(ta.theta)
    rho_r = ta.rho - pose.x * c - pose.y * s
    sign = np.where(rho_r < 0.0, -1.0, 1.0)
    z = np.empty((ta.size, 2))
    z[:, 0] = sign * rho_r
    z[:, 1] = wrap_angles(ta.theta - pose.theta + np.where(sign < 0.0, math.pi, 0.0))
    h = np.zeros((ta.size, 2, 3))
    h[:, 0, 0] = -sign * c
    h[:, 0, 1] = -sign * s
    h[:, 1, 2] = -1.0
    jt = np.zeros((ta.size, 2, 2))
    jt[:, 0, 0] = sign
    jt[:, 0, 1] = sign * (pose.x * s - pose.y * c)
    jt[:, 1, 1] = 1.0
    r = jt @ ta.cov @ jt.transpose(0, 2, 1)
    return Predicted(z, h, 0.5 * (r + r.transpose(0, 2, 1)), sign)


def predict_target(target: MapTarget, pose: Pose2) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ẑ (2,), H (2, 3) and the target's robot-frame covariance (2, 2) for one target."""
    line, cov = target.line.to_robot(pose, target.cov)
    h = target.line.jacobian_to_robot_wrt_pose(pose)
    r = np.zeros((2, 2)) if cov is None else cov
    return np.array([line.rho, line.theta]), h, r


def residual(z: FloatArray, z_pred: FloatArray) -> FloatArray:
    """z − ẑ for measurements stacked as (ρ1, θ1, ρ2, θ2, …), angles wrapped (5.31)."""
    nu = np.asarray(z, dtype=np.float64) - np.asarray(z_pred, dtype=np.float64)
    nu[1::2] = wrap_angles(nu[1::2])
    return nu
