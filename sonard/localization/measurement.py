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

try:  # the compiled prediction (sonard/extraction/_laserc.c, built by setup.py; optional)
    from sonard.extraction import _laserc
except ImportError:  # pragma: no cover - no compiler at install time
    _laserc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TargetArrays:
    """Map targets as arrays: (M,) ρ, θ; (M, 2) end points; (M, 2, 2) covariance (0 if None).

    ``cos``/``sin`` (cos θ, sin θ), ``t1``/``t2`` (the end points along the direction
    (−sin θ, cos θ)) and ``t_lo``/``t_hi`` (their min and max), ``direction`` (that
    direction, (M, 2)), ``ab`` (p2 − p1), ``ab2`` (|p2 − p1|²), ``ab2_long`` (ab2 > 0) and
    ``ab2_div`` (ab2 where > 0, else 1; :func:`~sonard.localization.matching.segment_distance`)
    depend only on the targets: :meth:`from_targets` computes them once per target set
    (None: computed where needed). ``stationary``: every ``cov`` is zero (a prior map), so the
    targets add nothing to R.
    """

    rho: FloatArray
    theta: FloatArray
    p1: FloatArray
    p2: FloatArray
    cov: FloatArray
    cos: FloatArray | None = None
    sin: FloatArray | None = None
    t1: FloatArray | None = None
    t2: FloatArray | None = None
    direction: FloatArray | None = None
    ab: FloatArray | None = None
    ab2: FloatArray | None = None
    stationary: bool = False
    t_lo: FloatArray | None = None
    t_hi: FloatArray | None = None
    ab2_long: NDArray[np.bool_] | None = None
    ab2_div: FloatArray | None = None

    @property
    def size(self) -> int:
        return int(self.rho.shape[0])

    @staticmethod
    def from_targets(targets: Sequence[MapTarget]) -> TargetArrays:
        """The arrays of ``targets``; the same target objects as the last call (a prior map,
        or a map that did not change since) give the last call's arrays."""
        global _last_targets
        last_in, last_out = _last_targets  # one read: another thread may replace the pair
        if len(last_in) == len(targets) and all(
            a is b for a, b in zip(last_in, targets, strict=True)
        ) and last_out is not None:
            return last_out
        m = len(targets)
        cov = np.zeros((m, 2, 2))
        stationary = True
        for i, t in enumerate(targets):
            if t.cov is not None:
                cov[i] = t.cov
                stationary = False
        out = TargetArrays.from_arrays(
            np.array([t.line.rho for t in targets], dtype=np.float64),
            np.array([t.line.theta for t in targets], dtype=np.float64),
            np.array([t.p1 for t in targets], dtype=np.float64).reshape(m, 2),
            np.array([t.p2 for t in targets], dtype=np.float64).reshape(m, 2),
            cov,
            stationary,
        )
        _last_targets = (tuple(targets), out)
        return out

    @staticmethod
    def from_arrays(rho: FloatArray, theta: FloatArray, p1: FloatArray, p2: FloatArray,
                    cov: FloatArray, stationary: bool = False) -> TargetArrays:
        """The arrays with everything that depends only on the targets computed once."""
        c, s = np.cos(theta), np.sin(theta)
        d = np.stack([-s, c], axis=1)  # the targets' directions (M, 2)
        ab = p2 - p1
        t1 = np.einsum("mc,mc->m", p1, d)
        t2 = np.einsum("mc,mc->m", p2, d)
        ab2 = np.einsum("ij,ij->i", ab, ab)
        long = ab2 > 0.0
        return TargetArrays(
            rho=rho, theta=theta, p1=p1, p2=p2, cov=cov, cos=c, sin=s,
            t1=t1,
            t2=t2,
            direction=d,
            ab=ab,
            ab2=ab2,
            stationary=stationary,
            t_lo=np.minimum(t1, t2),
            t_hi=np.maximum(t1, t2),
            ab2_long=long,
            ab2_div=np.where(long, ab2, 1.0),
        )


# the last target set and its arrays (MapTarget is frozen: same objects, same arrays)
_last_targets: tuple[tuple[MapTarget, ...], TargetArrays | None] = ((), None)


@dataclass(frozen=True, slots=True)
class Predicted:
    """Measurement predictions ẑ = (ρ̂, θ̂) (M, 2), Jacobians H (M, 2, 3), target R (M, 2, 2)."""

    z: FloatArray
    h: FloatArray
    r: FloatArray
    sign: FloatArray


def predict_targets(ta: TargetArrays, pose: Pose2) -> Predicted:
    """Eq. 5.38–5.40 and 5.45 for all targets at once (module docstring); ẑ, H and σ compiled
    when the kernel is built (``_laserc.predict_targets``: :func:`_predict_numpy` operation for
    operation; tests/localization/test_gate_kernel.py)."""
    c = np.cos(ta.theta) if ta.cos is None else ta.cos
    s = np.sin(ta.theta) if ta.sin is None else ta.sin
    if _laserc is None:
        z, h, sign = _predict_numpy(ta, pose, c, s)
    else:
        m = ta.size
        z, h, sign = np.empty((m, 2)), np.empty((m, 2, 3)), np.empty(m)
        f64 = np.float64
        _laserc.predict_targets(
            np.ascontiguousarray(ta.rho, dtype=f64), np.ascontiguousarray(ta.theta, dtype=f64),
            np.ascontiguousarray(c, dtype=f64), np.ascontiguousarray(s, dtype=f64),
            np.array([pose.x, pose.y, pose.theta]), z, h, sign)
    if ta.stationary:  # J_t 0 J_tᵀ
        return Predicted(z, h, np.zeros((ta.size, 2, 2)), sign)
    jt = np.zeros((ta.size, 2, 2))
    jt[:, 0, 0] = sign
    jt[:, 0, 1] = sign * (pose.x * s - pose.y * c)
    jt[:, 1, 1] = 1.0
    r = jt @ ta.cov @ jt.transpose(0, 2, 1)
    return Predicted(z, h, 0.5 * (r + r.transpose(0, 2, 1)), sign)


def _predict_numpy(
    ta: TargetArrays, pose: Pose2, c: FloatArray, s: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ẑ (M, 2), H (M, 2, 3) and σ (M,) of :func:`predict_targets` (``c``, ``s``: cos θ and
    sin θ of the targets): the reference of the compiled prediction and its fallback."""
    rho_r = ta.rho - pose.x * c - pose.y * s
    sign = np.where(rho_r < 0.0, -1.0, 1.0)
    z = np.empty((ta.size, 2))
    z[:, 0] = sign * rho_r
    z[:, 1] = wrap_angles(ta.theta - pose.theta + np.where(sign < 0.0, math.pi, 0.0))
    h = np.zeros((ta.size, 2, 3))
    neg = -sign
    h[:, 0, 0] = neg * c
    h[:, 0, 1] = neg * s
    h[:, 1, 2] = -1.0
    return z, h, sign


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
