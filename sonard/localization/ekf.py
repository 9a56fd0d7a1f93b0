"""The extended Kalman filter on the robot pose (dissertation 5.2, eq. 5.10–5.19).

A small own implementation modelled on filterpy's ``kalman.EKF`` (predict/update with an
injectable residual), with the Joseph-form covariance update and guards that keep every
covariance symmetric positive definite.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from sonard.geometry.lines import wrap_angle

FloatArray = NDArray[np.float64]
Residual = Callable[[FloatArray, FloatArray], FloatArray]


# LAPACK's Cholesky factorisation and solve, called directly: the routines scipy's
# cho_factor / cho_solve call, without their per-call checks (a few µs each on 2 × 2 … 6 × 6)
_potrf = lapack.dpotrf
_potrs = lapack.dpotrs


def _spd_factor(p: FloatArray, floor: float) -> tuple[FloatArray, FloatArray | None]:
    """:func:`make_spd` of ``p`` and, when it is ``p`` symmetrised and positive definite, its
    lower Cholesky factor (LAPACK potrf, lower triangle; the upper one is not cleared)."""
    a = np.asarray(p, dtype=np.float64)
    a = 0.5 * (a + a.T)
    # a finite sum means finite entries (an inf or nan would carry into it)
    if not math.isfinite(float(a.sum())) and not np.all(np.isfinite(a)):
        raise ValueError("covariance has non-finite entries")
    if a.size == 0:
        return a, a
    # the common case, cheaply: already positive definite
    c, info = _potrf(a, lower=1, clean=0)
    if info == 0 and min(c.diagonal().tolist()) ** 2 >= floor:
        return a, c
    w, v = np.linalg.eigh(a)
    if w[0] >= floor:
        return a, None
    w = np.maximum(w, floor)
    out: FloatArray = (v * w) @ v.T
    return 0.5 * (out + out.T), None


def make_spd(p: FloatArray, floor: float = 1e-12) -> FloatArray:
    """``p`` symmetrised with its eigenvalues clipped to at least ``floor``."""
    return _spd_factor(p, floor)[0]


def _solve(c: FloatArray, b: FloatArray) -> FloatArray:
    """S⁻¹ b from the lower Cholesky factor ``c`` of S (LAPACK potrs)."""
    x, info = _potrs(c, b, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"potrs: illegal argument {-info}")
    return np.asarray(x, dtype=np.float64)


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

    def __init__(
        self, x: FloatArray, p: FloatArray, eig_floor: float = 1e-12, check: bool = True
    ) -> None:
        """``check`` False: ``p`` is taken as it is, not made symmetric positive definite
        (a caller that checks a whole batch of changes once, as the coupled SLAM does)."""
        self.eig_floor = eig_floor
        self.x = np.asarray(x, dtype=np.float64).copy()
        self.x[2] = wrap_angle(float(self.x[2]))
        p = np.asarray(p, dtype=np.float64)
        self.p = make_spd(p, eig_floor) if check else p

    def predict(self, x_pred: FloatArray, f_x: FloatArray, q: FloatArray) -> None:
        """x̂(k+1|k) = f[k, x̂(k|k), u(k)] (5.10), P(k+1|k) = fx P fxᵀ + Q (5.12).

        Only the leading m = len(x_pred) states move (``f_x`` and ``q`` are m×m): states after
        them (map targets in SLAM) are stationary, so P_mm ← fx P_mm fxᵀ + Q, P_m· ← fx P_m·.
        """
        m = int(np.asarray(x_pred).shape[0])
        x = self.x.copy()
        x[:m] = x_pred
        x[2] = wrap_angle(float(x[2]))
        if m < self.p.shape[0]:
            p = self.p.copy()
            p[:m, :m] = f_x @ self.p[:m, :m] @ f_x.T + q
            p[:m, m:] = f_x @ self.p[:m, m:]
            p[m:, :m] = p[:m, m:].T
        else:  # every state moves: no stationary blocks to carry
            p = f_x @ self.p @ f_x.T + q
        self.x = x
        self.p = make_spd(p, self.eig_floor)

    def update(
        self,
        z: FloatArray,
        z_pred: FloatArray,
        h_x: FloatArray,
        r: FloatArray,
        residual: Residual = plain_residual,
        nu: FloatArray | None = None,
    ) -> UpdateResult:
        """Update with the stacked measurement ``z`` against its prediction (5.13–5.19);
        ``nu``: ``residual(z, z_pred)`` when the caller has it already.

        The covariance uses the Joseph form P = (I − W H) P (I − W H)ᵀ + W R Wᵀ, which equals
        eq. 5.19 for the optimal gain but stays symmetric positive definite numerically. It is
        expanded as P − W(HP) − (W(HP))ᵀ + W S Wᵀ, so a state of n (pose, calibration, map
        targets) costs O(n²·m) for m measurements instead of products of n×n matrices.
        """
        if nu is None:
            nu = residual(z, z_pred)  # (5.14), angles wrapped by the residual
        r = make_spd(r, self.eig_floor)
        hp = h_x @ self.p
        s, cho = _spd_factor(hp @ h_x.T + r, self.eig_floor)  # (5.15)
        if cho is None:  # S was clipped: factor the clipped one
            cho, info = _potrf(s, lower=1, clean=0)
            if info != 0:
                raise np.linalg.LinAlgError(f"{info}-th leading minor not positive definite")
        gain = _solve(cho, hp).T  # P Hᵀ S⁻¹ (5.17)
        nis = float(nu @ _solve(cho, nu))
        x = self.x + gain @ nu  # (5.18)
        x[2] = wrap_angle(float(x[2]))
        whp = gain @ hp
        self.x = x
        self.p = make_spd(self.p - whp - whp.T + gain @ s @ gain.T, self.eig_floor)
        return UpdateResult(nu, s, gain, nis)
