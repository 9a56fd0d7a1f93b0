"""The extended discrete Kalman filter of one wall p·x + q·y = 1 (Song & Tang eqs. 9–23).

State x = (p, q), static (eq. 4: x(k+1) = x(k)). Each accepted reading b(k) = (d(k), θ(k)),
the fused distance along the platform axis and the platform angle, puts the point
(d cos θ, d sin θ) (eqs. 19–20) on the wall:

    f(x, b) = p d cos θ + q d sin θ − 1 = 0                              (eqs. 21–23)

Linearised about (x̂(k−1), b̂(k)) (eqs. 9–13):

    y(k) = −f(x̂(k−1), b̂(k)) + C(k) x̂(k−1) = C(k) x(k) + w(k)          (11)
    C(k) = ∂f/∂x = [d cos θ, d sin θ]                                     (12)
    w(k) = ∂f/∂b (b(k) − b̂(k)),  R(k) = ∂f/∂b Σ_b ∂f/∂bᵀ                 (13)
    ∂f/∂b = [p cos θ + q sin θ, d (q cos θ − p sin θ)]

and the filter (eqs. 14–16, from 6–8):

    K(k) = P(k−1) Cᵀ [C P(k−1) Cᵀ + R]⁻¹
    x̂(k) = x̂(k−1) + K [y(k) − C x̂(k−1)]
    P(k) = [I − K C] P(k−1)

f is linear in x, so y(k) = 1; the "extended" part is R(k), linearised in b about x̂(k−1).
The update runs on filterpy's KalmanFilter (H = C(k), z = y(k), R = R(k), F = I, Q = 0).
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import NDArray

from sonard.dualscan.pq import jacobian_pq_wrt_hesse, pq_from_hesse

FloatArray = NDArray[np.float64]


def measurement_terms(x: FloatArray, d: float, theta: float, sigma_d: float,
                      sigma_theta: float) -> tuple[float, FloatArray, float]:
    """y(k), C(k) and R(k) of eqs. 11–13 for one reading about the estimate ``x``."""
    p, q = float(x[0]), float(x[1])
    c, s = math.cos(theta), math.sin(theta)
    cc = np.array([[d * c, d * s]])  # C(k), eq. 12
    f = p * d * c + q * d * s - 1.0  # eq. 21
    y = -f + float(cc[0] @ np.array([p, q]))  # eq. 11 (= 1)
    fb = np.array([p * c + q * s, d * (q * c - p * s)])  # ∂f/∂b
    r = float(fb[0] ** 2 * sigma_d**2 + fb[1] ** 2 * sigma_theta**2)  # eq. 13
    return y, cc, r


class WallFilter:
    """The EDKF of one wall, fed reading by reading."""

    def __init__(self, x0: FloatArray, p0: FloatArray) -> None:
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.x = np.asarray(x0, dtype=np.float64).reshape(2, 1).copy()
        kf.P = np.asarray(p0, dtype=np.float64).copy()
        kf.F = np.eye(2)  # eq. 4: static wall
        kf.Q = np.zeros((2, 2))
        self._kf = kf
        self.readings = 0

    @classmethod
    def from_reading(cls, d: float, theta: float, psi: float, side: float,
                     sigma_rho: float = 0.3, sigma_theta: float = 0.3) -> WallFilter:
        """Start from one reading: the wall through its point with normal θ + side·ψ.

        The prior (ρ, θ) standard deviations are mapped to (p, q) by the Jacobian.
        """
        normal = theta + side * psi
        rho = d * math.cos(psi)
        j = jacobian_pq_wrt_hesse(rho, normal)
        p0 = j @ np.diag([sigma_rho**2, sigma_theta**2]) @ j.T
        return cls(pq_from_hesse(rho, normal), p0)

    @property
    def x(self) -> FloatArray:
        out: FloatArray = np.asarray(self._kf.x, dtype=np.float64).reshape(2).copy()
        return out

    @property
    def P(self) -> FloatArray:  # noqa: N802 - the paper's name
        out: FloatArray = np.asarray(self._kf.P, dtype=np.float64).copy()
        return 0.5 * (out + out.T)

    def residual(self, d: float, theta: float) -> float:
        """Distance of the reading's point from the current line (m, signed)."""
        p, q = float(self._kf.x[0, 0]), float(self._kf.x[1, 0])
        n = math.hypot(p, q)
        return (p * d * math.cos(theta) + q * d * math.sin(theta) - 1.0) / n

    def update(self, d: float, theta: float, sigma_d: float, sigma_theta: float) -> None:
        """One reading (eqs. 14–16)."""
        y, cc, r = measurement_terms(self.x, d, theta, sigma_d, sigma_theta)
        r = max(r, 1e-12)
        self._kf.predict()
        self._kf.update(np.array([[y]]), R=np.array([[r]]), H=cc)
        self.readings += 1
