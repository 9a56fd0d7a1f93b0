"""Robot-frame segments and their (ρ, θ) covariance in the world frame (dissertation 6.2)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.landmarks.segments import floor_cov

FloatArray = NDArray[np.float64]


def jacobian_to_world_wrt_pose(line_r: Line, pose: Pose2) -> FloatArray:
    """∂(ρw, θw)/∂(X, Y, Φ) of :meth:`Line.to_world` (2×3).

    θw = θr + Φ, ρw = ρr + X cos θw + Y sin θw, hence
    ∂ρw/∂X = cos θw, ∂ρw/∂Y = sin θw, ∂ρw/∂Φ = −X sin θw + Y cos θw, ∂θw/∂Φ = 1.
    The ρ row changes sign when the world line is flipped to ρ ≥ 0 (θ + π).
    """
    tw = line_r.theta + pose.theta
    c, s = math.cos(tw), math.sin(tw)
    j = np.array([[c, s, -pose.x * s + pose.y * c], [0.0, 0.0, 1.0]])
    if line_r.rho + pose.x * c + pose.y * s < 0.0:
        j[0] = -j[0]
    return j


def line_to_world(
    line_r: Line, cov_r: FloatArray, pose: Pose2, pose_cov: FloatArray | None
) -> tuple[Line, FloatArray]:
    """World line and covariance: Σw = J_l Σr J_lᵀ + J_p P J_pᵀ (Song & Tang: P' = J P Jᵀ).

    ``J_l`` comes from :meth:`Line.to_world`; ``J_p`` from :func:`jacobian_to_world_wrt_pose`.
    Line and pose errors are taken as independent.
    """
    line_w, cov_w = line_r.to_world(pose, cov_r)
    assert cov_w is not None
    if pose_cov is not None:
        jp = jacobian_to_world_wrt_pose(line_r, pose)
        cov_w = cov_w + jp @ np.asarray(pose_cov, dtype=np.float64) @ jp.T
        cov_w = 0.5 * (cov_w + cov_w.T)
    return line_w, cov_w


def segment_to_world(
    ln: ExtractedLine, pose: Pose2, pose_cov: FloatArray | None, floor: tuple[float, float]
) -> tuple[Line, FloatArray, FloatArray] | None:
    """An extracted segment seen from ``pose`` in the world frame (6.2): its line, the
    covariance (with the pose's, raised to the σ ``floor``) and its end points (eq. 6.2)
    projected onto the line; ``None`` when its covariance or end points are not usable."""
    cov_r = np.asarray(ln.cov, dtype=np.float64)
    ends_r = np.array([ln.p1, ln.p2], dtype=np.float64)
    if (cov_r.shape != (2, 2) or not np.all(np.isfinite(cov_r))
            or not np.all(np.isfinite(ends_r))):
        return None
    line_w, cov_w = line_to_world(ln.line, cov_r, pose, pose_cov)
    return line_w, floor_cov(cov_w, *floor), line_w.project(pose.to_world(ends_r))


def points_to_world(pose: Pose2, p1: tuple[float, float], p2: tuple[float, float]) -> FloatArray:
    """End points (eq. 6.2) as a (2, 2) array."""
    return pose.to_world(np.array([p1, p2], dtype=np.float64))
