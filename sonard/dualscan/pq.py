"""Lines p·x + q·y = 1 (Song & Tang's form): Hesse conversion and the frame change (III).

``u = (p, q)``: the line's normal is (p, q)/|(p, q)| and its distance from the origin
ρ = 1/|(p, q)|; a line through the origin has no (p, q) form.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2

FloatArray = NDArray[np.float64]


def pq_from_hesse(rho: float, theta: float) -> FloatArray:
    """(p, q) = (cos θ, sin θ) / ρ."""
    if rho <= 0.0:
        raise ValueError("a line through the origin has no p·x + q·y = 1 form")
    return np.array([math.cos(theta) / rho, math.sin(theta) / rho])


def jacobian_pq_wrt_hesse(rho: float, theta: float) -> FloatArray:
    """∂(p, q)/∂(ρ, θ)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[-c / (rho * rho), -s / rho], [-s / (rho * rho), c / rho]])


def hesse_from_pq(u: FloatArray) -> Line:
    """ρ = 1/|(p, q)|, θ = atan2(q, p) (ρ > 0, so already normalised)."""
    p, q = float(u[0]), float(u[1])
    n = math.hypot(p, q)
    if n == 0.0:
        raise ValueError("(p, q) = (0, 0) is the line at infinity")
    return Line.normalized(1.0 / n, math.atan2(q, p))


def jacobian_hesse_wrt_pq(u: FloatArray) -> FloatArray:
    """∂(ρ, θ)/∂(p, q)."""
    p, q = float(u[0]), float(u[1])
    n2 = p * p + q * q
    n3 = n2 * math.sqrt(n2)
    return np.array([[-p / n3, -q / n3], [-q / n2, p / n2]])


def hesse_cov(u: FloatArray, cov_pq: FloatArray) -> tuple[Line, FloatArray]:
    """The Hesse line of (p, q) and its (ρ, θ) covariance J P Jᵀ."""
    j = jacobian_hesse_wrt_pq(u)
    c = j @ np.asarray(cov_pq, dtype=np.float64) @ j.T
    return hesse_from_pq(u), 0.5 * (c + c.T)


def pq_cov(line: Line, cov: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(p, q) of a Hesse line and its covariance from the (ρ, θ) one."""
    j = jacobian_pq_wrt_hesse(line.rho, line.theta)
    c = j @ np.asarray(cov, dtype=np.float64) @ j.T
    return pq_from_hesse(line.rho, line.theta), 0.5 * (c + c.T)


def to_global(u: FloatArray, pose: Pose2) -> FloatArray:
    """(p, q) of a robot-frame line in the frame where the robot is at ``pose`` (III).

    With x_g = x cos γ − y sin γ + x_p, y_g = x sin γ + y cos γ + y_p and n = R(γ)(p, q):
    p_g = n_x / (1 + n·(x_p, y_p)), q_g = n_y / (1 + n·(x_p, y_p)).
    """
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    nx = float(u[0]) * c - float(u[1]) * s
    ny = float(u[0]) * s + float(u[1]) * c
    den = 1.0 + nx * pose.x + ny * pose.y
    if den == 0.0:
        raise ValueError("the line passes through the new origin")
    return np.array([nx / den, ny / den])


def jacobian_to_global(u: FloatArray, pose: Pose2) -> FloatArray:
    """J = ∂(p_g, q_g)/∂(p, q) = (I − g tᵀ) R / s, g = (p_g, q_g), t = (x_p, y_p), s = 1 + n·t."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    r = np.array([[c, -s], [s, c]])
    n = r @ np.asarray(u, dtype=np.float64)
    t = np.array([pose.x, pose.y])
    den = 1.0 + float(n @ t)
    g = n / den
    out: FloatArray = (np.eye(2) - np.outer(g, t)) @ r / den
    return out


def jacobian_to_global_wrt_pose(u: FloatArray, pose: Pose2) -> FloatArray:
    """∂(p_g, q_g)/∂(x_p, y_p, γ): for adding the scanning position's uncertainty."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    r = np.array([[c, -s], [s, c]])
    dr = np.array([[-s, -c], [c, -s]])
    uu = np.asarray(u, dtype=np.float64)
    n = r @ uu
    t = np.array([pose.x, pose.y])
    den = 1.0 + float(n @ t)
    g = n / den
    dn = dr @ uu
    d_t = -np.outer(g, n) / den  # ∂g/∂t
    d_gamma = (dn - g * float(dn @ t)) / den
    return np.column_stack([d_t, d_gamma])


def frame_change(u: FloatArray, cov: FloatArray, pose: Pose2,
                 pose_cov: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
    """(p_g, q_g) and P' = J P Jᵀ (+ the pose's share J_x Σ J_xᵀ when ``pose_cov`` is given)."""
    j = jacobian_to_global(u, pose)
    out = j @ np.asarray(cov, dtype=np.float64) @ j.T
    if pose_cov is not None:
        jx = jacobian_to_global_wrt_pose(u, pose)
        out = out + jx @ np.asarray(pose_cov, dtype=np.float64) @ jx.T
    return to_global(u, pose), 0.5 * (out + out.T)
