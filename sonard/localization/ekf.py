"""The extended Kalman filter on the robot pose (dissertation 5.2, eq. 5.10–5.19).

A small own implementation modelled on filterpy's ``kalman.EKF`` (predict/update with an
injectable residual), with the Joseph-form covariance update and guards that keep every
covariance symmetric positive definite.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from sonard.geometry.lines import wrap_angle

FloatArray = NDArray[np.float64]
Residual = Callable[[FloatArray, FloatArray], FloatArray]


def make_spd(p: FloatArray, floor: float = 1e-12) -> FloatArray:
    """``p`` symmetrised with its eigenvalues clipped to at least ``floor``."""
    a = np.asarray(p, dtype=np.float64)
    a = 0.5 * (a + a.T)
    if not np.all(np.isfinite(a)):
        raise ValueError("covariance has non-finite entries")
    try:  # the common case, cheaply: already positive definite
        c = np.linalg.cholesky(a)
        if float(np.min(np.diag(c))) ** 2 >= floor:
            return a
    except np.linalg.LinAlgError:
        pass
    w, v = np.linalg.eigh(a)
    if w[0] >= floor:
        return a
    w = np.maximum(w, floor)
    out: FloatArray = (v * w) @ v.T
    return 0.5 * (out + out.T)


def plain_residual(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class UpdateResult:
    """Innovation ν (5.14), its covariance S (5.15), gain W (5.17) and ν' S⁻¹ ν."""

    innovation: FloatArray
    s: FloatArray
    gain: FloatArray
    nis: float


class PoseEKF:
    """State x̂ = (x, y, θ, …) in the world frame and its covariance P (eq. 5.23, 5.7).

    The pose comes first; what follows (odometry calibration, SLAM targets) is carried along.
    """

    __slots__ = ("x", "p", "eig_floor")

    def __init__(self, x: FloatArray, p: FloatArray, eig_floor: float = 1e-12) -> None:
        self.eig_floor = eig_floor
        self.x = np.asarray(x, dtype=np.float64).copy()
        self.x[2] = wrap_angle(float(self.x[2]))
        self.p = make_spd(np.asarray(p, dtype=np.float64), eig_floor)

    def predict(self, x_pred: FloatArray, f_x: FloatArray, q: FloatArray) -> None:
        """x̂(k+1|k) = f[k, x̂(k|k), u(k)] (5.10), P(k+1|k) = fx P fxᵀ + Q (5.12).

        Only the leading m = len(x_pred) states move (``f_x`` and ``q`` are m×m): states after
        them (map targets in SLAM) are stationary, so P_mm ← fx P_mm fxᵀ + Q, P_m· ← fx P_m·.
        """
        m = int(np.asarray(x_pred).shape[0])
        x = self.x.copy()
        x[:m] = x_pred
        x[2] = wrap_angle(float(x[2]))
        p = self.p.copy()
        p[:m, :m] = f_x @ self.p[:m, :m] @ f_x.T + q
        p[:m, m:] = f_x @ self.p[:m, m:]
        p[m:, :m] = p[:m, m:].T
        self.x = x
        self.p = make_spd(p, self.eig_floor)

    def update(
        self,
        z: FloatArray,
        z_pred: FloatArray,
        h_x: FloatArray,
        r: FloatArray,
        residual: Residual = plain_residual,
    ) -> UpdateResult:
        """Update with the stacked measurement ``z`` against its prediction (5.13–5.19).

        The covariance uses the Joseph form P = (I − W H) P (I − W H)ᵀ + W R Wᵀ, which equals
        eq. 5.19 for the optimal gain but stays symmetric positive definite numerically. It is
        expanded as P − W(HP) − (W(HP))ᵀ + W S Wᵀ, so a state of n (pose, calibration, map
        targets) costs O(n²·m) for m measurements instead of products of n×n matrices.
        """
        nu = residual(z, z_pred)  # (5.14), angles wrapped by the residual
        r = make_spd(r, self.eig_floor)
        hp = h_x @ self.p
        s = make_spd(hp @ h_x.T + r, self.eig_floor)  # (5.15)
        cho = scipy.linalg.cho_factor(s, lower=True, check_finite=False)
        gain = scipy.linalg.cho_solve(cho, hp, check_finite=False).T  # P Hᵀ S⁻¹ (5.17)
        nis = float(nu @ scipy.linalg.cho_solve(cho, nu, check_finite=False))
        x = self.x + gain @ nu  # (5.18)
        x[2] = wrap_angle(float(x[2]))
        whp = gain @ hp
        self.x = x
        self.p = make_spd(self.p - whp - whp.T + gain @ s @ gain.T, self.eig_floor)
        return UpdateResult(nu, s, gain, nis)
