"""Plant models f[k, x(k), u(k)] with Jacobians and motion-dependent process noise Q(k).

The control input u(k) = (Δx, Δy, Δθ) is the motion between two consecutive odometry poses
expressed in the earlier robot frame (eq. 5.34, ``Pose2.relative_to``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.config.localization import LocalizationConfig
from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2

FloatArray = NDArray[np.float64]

UNIT_M = 1.0  # the noise keys give σ after one metre …
UNIT_RAD = 1.0  # … and after one radian of rotation


@dataclass(frozen=True, slots=True)
class PlantPrediction:
    """Predicted state f(x, u), plant Jacobian ∂f/∂x and process noise Q."""

    x: FloatArray
    f_x: FloatArray
    q: FloatArray


def control_from_odometry(earlier: Pose2, later: Pose2) -> FloatArray:
    """u(k) of eq. 5.34: the odometry motion in the earlier robot frame."""
    m = later.relative_to(earlier)
    return np.array([m.x, m.y, m.theta])


# --- holonomic XR4000: point kinematics -------------------------------------------------


def holonomic_f(x: FloatArray, u: FloatArray) -> FloatArray:
    """Eq. 5.35."""
    return np.array(holonomic_step(float(x[0]), float(x[1]), float(x[2]),
                                   float(u[0]), float(u[1]), float(u[2])))


def holonomic_step(
    x: float, y: float, th: float, dx: float, dy: float, dth: float
) -> tuple[float, float, float]:
    """Eq. 5.35 on floats (:func:`holonomic_f`'s figures, without its arrays)."""
    c, s = math.cos(th), math.sin(th)
    return (x + dx * c - dy * s, y + dx * s + dy * c, wrap_angle(th + dth))


def holonomic_jacobian(x: FloatArray, u: FloatArray) -> FloatArray:
    """Eq. 5.42: ∂f/∂x."""
    c, s = math.cos(x[2]), math.sin(x[2])
    return np.array(
        [[1.0, 0.0, -u[0] * s - u[1] * c], [0.0, 1.0, u[0] * c - u[1] * s], [0.0, 0.0, 1.0]]
    )


def holonomic_control_jacobian(x: FloatArray, u: FloatArray) -> FloatArray:
    """∂f/∂u of eq. 5.35: the rotation of the robot frame."""
    c, s = math.cos(x[2]), math.sin(x[2])
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def holonomic_noise(u: FloatArray, cfg: LocalizationConfig) -> FloatArray:
    """Covariance of u: variances grow linearly with the distance and the rotation.

    A random walk in the odometry error: σ² = k²·d for a translation d (k is the σ after 1 m),
    so the growth over a path does not depend on how often the filter predicts.
    """
    d = math.hypot(u[0], u[1])
    var_t = cfg.trans_noise_floor_m**2 + cfg.trans_noise_frac**2 * d * UNIT_M
    var_r = (
        cfg.rot_noise_floor_rad**2
        + cfg.rot_noise_frac**2 * abs(u[2]) * UNIT_RAD
        + cfg.heading_noise_rad_per_m**2 * d * UNIT_M
    )
    return _diag3(var_t, var_t, var_r)


def predict_holonomic(x: FloatArray, u: FloatArray, cfg: LocalizationConfig) -> PlantPrediction:
    g = holonomic_control_jacobian(x, u)
    q = g @ holonomic_noise(u, cfg) @ g.T
    return PlantPrediction(holonomic_f(x, u), holonomic_jacobian(x, u), 0.5 * (q + q.T))


# --- differential drive wheelchair: unicycle ---------------------------------------------


def unicycle_input(u: FloatArray) -> tuple[float, float]:
    """(d, Δθ): the signed chord length and the heading change of an odometry delta.

    A unicycle moving on an arc turns its chord by Δθ/2 against the start heading; the
    lateral component of ``u`` beyond that (wheel slip, odometry noise) is not kinematic
    and is dropped.
    """
    return _signed_chord(float(u[0]), float(u[1])), float(u[2])


def _signed_chord(dx: float, dy: float) -> float:
    d = math.hypot(dx, dy)
    return -d if dx < 0.0 else d


def differential_f(x: FloatArray, u: FloatArray) -> FloatArray:
    """x + d·cos(θ + Δθ/2), y + d·sin(θ + Δθ/2), θ + Δθ (exact for an arc)."""
    return np.array(differential_step(float(x[0]), float(x[1]), float(x[2]),
                                      float(u[0]), float(u[1]), float(u[2])))


def differential_step(
    x: float, y: float, th: float, dx: float, dy: float, dth: float
) -> tuple[float, float, float]:
    """:func:`differential_f` on floats."""
    d = _signed_chord(dx, dy)  # unicycle_input
    phi = th + 0.5 * dth
    return (x + d * math.cos(phi), y + d * math.sin(phi), wrap_angle(th + dth))


def differential_jacobian(x: FloatArray, u: FloatArray) -> FloatArray:
    """∂f/∂x of :func:`differential_f`."""
    d, dth = unicycle_input(u)
    phi = x[2] + 0.5 * dth
    return np.array(
        [[1.0, 0.0, -d * math.sin(phi)], [0.0, 1.0, d * math.cos(phi)], [0.0, 0.0, 1.0]]
    )


def differential_control_jacobian(x: FloatArray, u: FloatArray) -> FloatArray:
    """∂f/∂(d, Δθ) of :func:`differential_f`."""
    d, dth = unicycle_input(u)
    phi = x[2] + 0.5 * dth
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -0.5 * d * s], [s, 0.5 * d * c], [0.0, 1.0]])


def differential_noise(u: FloatArray, cfg: LocalizationConfig) -> FloatArray:
    """Covariance of (d, Δθ) from independent wheel errors σ² = k²·|wheel travel|.

    Wheel travels s_r,l = s ± b·Δθ/2 with the arc length s; d = (s_r + s_l)/2 and
    Δθ = (s_r − s_l)/b (the chord ≈ the arc for the covariance), b = ``wheel_base_m``.
    """
    d, dth = unicycle_input(u)
    b = cfg.wheel_base_m
    half = 0.5 * dth
    arc = d if abs(half) < 1e-9 else d * half / math.sin(half)
    s_r, s_l = arc + 0.5 * b * dth, arc - 0.5 * b * dth
    k2 = cfg.trans_noise_frac**2 * UNIT_M
    j = np.array([[0.5, 0.5], [1.0 / b, -1.0 / b]])
    q: FloatArray = j @ np.diag([k2 * abs(s_r), k2 * abs(s_l)]) @ j.T
    q[0, 0] += cfg.trans_noise_floor_m**2
    q[1, 1] += (
        cfg.rot_noise_floor_rad**2
        + cfg.rot_noise_frac**2 * abs(dth) * UNIT_RAD
        + cfg.heading_noise_rad_per_m**2 * abs(d) * UNIT_M
    )
    return q


def predict_differential(x: FloatArray, u: FloatArray, cfg: LocalizationConfig) -> PlantPrediction:
    g = differential_control_jacobian(x, u)
    q = g @ differential_noise(u, cfg) @ g.T
    # the unicycle cannot move sideways, but slip can: a lateral floor keeps Q definite
    q[:2, :2] += np.eye(2) * cfg.trans_noise_floor_m**2
    return PlantPrediction(differential_f(x, u), differential_jacobian(x, u), 0.5 * (q + q.T))


def predict(x: FloatArray, u: FloatArray, cfg: LocalizationConfig) -> PlantPrediction:
    """The plant model selected by ``cfg.plant``."""
    if cfg.plant == "differential":
        return predict_differential(x, u, cfg)
    return predict_holonomic(x, u, cfg)


def transition(x: FloatArray, u: FloatArray, cfg: LocalizationConfig) -> FloatArray:
    """f(x, u) of the plant model selected by ``cfg.plant`` (no Jacobian, no noise)."""
    if cfg.plant == "differential":
        return differential_f(x, u)
    return holonomic_f(x, u)


def transition_step(cfg: LocalizationConfig) -> Callable[
    [float, float, float, float, float, float], tuple[float, float, float]
]:
    """:func:`transition` on floats, (x, y, θ, Δx, Δy, Δθ) → (x, y, θ): the plant model's
    :func:`holonomic_step` or :func:`differential_step`."""
    return differential_step if cfg.plant == "differential" else holonomic_step


def idle_noise(dt: float, cfg: LocalizationConfig) -> FloatArray:
    """Q for ``dt`` seconds without odometry: a random walk in every coordinate."""
    dt = max(dt, 0.0)
    vt = cfg.trans_noise_floor_m**2 + cfg.idle_trans_noise_m_per_s**2 * dt
    vr = cfg.rot_noise_floor_rad**2 + cfg.idle_rot_noise_rad_per_s**2 * dt
    return _diag3(vt, vt, vr)


def _diag3(a: float, b: float, c: float) -> FloatArray:
    """np.diag([a, b, c]) (the same array, built directly)."""
    return np.array([[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]])
