"""World-frame line segments shared by the coupled SLAM and the global map: the segment
(:class:`MapLine`), Song & Tang's ``similar`` and Kalman ``merge``, extents (6.4.1).

Pure functions over :class:`MapLine`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.landmarks.linalg import solve
from sonard.landmarks.types import MapTarget
from sonard.maps.model import MapSegment

FloatArray = NDArray[np.float64]
_FLIP = np.diag([-1.0, 1.0])
EXT_KEEP = 8  # observed end points kept per side of a segment for the robust extent


@dataclass(frozen=True, slots=True)
class MapLine:
    """A world-frame map segment.

    ``cov`` is the (ρ, θ) covariance; ``None`` marks a stationary prior segment whose line
    never moves. ``p1``/``p2`` lie on the line, ordered along its direction (−sin θ, cos θ).
    """

    id: int
    rho: float
    theta: float
    cov: FloatArray | None
    p1: tuple[float, float]
    p2: tuple[float, float]
    observations: int
    methods: frozenset[str]
    first_t: float
    last_t: float
    prior: int | None = None  # index of the prior-map segment it came from
    corner: bool = False  # judged a corner phantom at the last consolidation (not published)
    ext: FloatArray | None = None  # observed end points, the EXT_KEEP outermost per side

    @property
    def end_points(self) -> FloatArray:
        """The observed end points kept for the extent (``p1``, ``p2`` when none)."""
        return np.array([self.p1, self.p2]) if self.ext is None else self.ext

    @property
    def line(self) -> Line:
        return Line(self.rho, self.theta)

    @property
    def length(self) -> float:
        return math.dist(self.p1, self.p2)

    @property
    def midpoint(self) -> tuple[float, float]:
        return (0.5 * (self.p1[0] + self.p2[0]), 0.5 * (self.p1[1] + self.p2[1]))

    @property
    def fixed(self) -> bool:
        return self.cov is None

    def as_target(self) -> MapTarget:
        """The segment as a localizer target (``cov`` None: a stationary prior segment)."""
        return MapTarget(id=self.id, line=self.line, p1=self.p1, p2=self.p2,
                         cov=None if self.cov is None else self.cov.copy(),
                         observations=self.observations)

    def as_segment(self) -> MapSegment:
        """The segment for the map file: covariance, observations, the methods that saw it
        and the exact (ρ, θ) in ``extra``."""
        c = self.cov
        cov = None if c is None else (
            (float(c[0, 0]), float(c[0, 1])), (float(c[1, 0]), float(c[1, 1])))
        return MapSegment(p1=self.p1, p2=self.p2, cov=cov, observations=self.observations,
                          source="+".join(sorted(self.methods)),
                          extra={"rho_m": self.rho, "theta_rad": self.theta})


# ----------------------------------------------------------------------------- primitives


def normalize(rho: float, theta: float, cov: FloatArray | None) -> tuple[float, float,
                                                                          FloatArray | None]:
    """ρ ≥ 0, θ in (−π, π]; flipping (ρ, θ) → (−ρ, θ + π) negates the covariance's ρθ term."""
    if rho < 0.0:
        rho, theta = -rho, theta + math.pi
        cov = None if cov is None else _FLIP @ cov @ _FLIP
    return rho, wrap_angle(theta), cov


def align(rho: float, theta: float, cov: FloatArray | None, theta_ref: float) -> tuple[
        float, float, FloatArray | None]:
    """The same line with its normal within ±π/2 of ``theta_ref`` (ρ may become negative)."""
    d = wrap_angle(theta - theta_ref)
    if abs(d) > 0.5 * math.pi:
        rho, d = -rho, wrap_angle(d + math.pi)
        cov = None if cov is None else _FLIP @ cov @ _FLIP
    return rho, theta_ref + d, cov


def kalman_merge(
    u1: FloatArray, p1: FloatArray | None, u2: FloatArray, p2: FloatArray
) -> tuple[FloatArray, FloatArray | None]:
    """Song & Tang's DKF merge: K = P1 (P1 + P2)⁻¹, u = u1 + K (u2 − u1), P = P1 − K P1.

    ``u`` = (ρ, θ) of two aligned lines; a ``None`` P1 (stationary) keeps u1.
    """
    if p1 is None:
        return u1, None
    s = p1 + p2
    try:
        k = solve(s.T, p1.T).T  # P1 S⁻¹
    except np.linalg.LinAlgError:
        return u1, p1
    diff = np.array([u2[0] - u1[0], wrap_angle(float(u2[1] - u1[1]))])
    u = u1 + k @ diff
    p = p1 - k @ p1
    return u, 0.5 * (p + p.T)


def floor_cov(cov: FloatArray, sigma_rho: float, sigma_theta: float) -> FloatArray:
    """Raise the diagonal to at least (σρ², σθ²); adding to the diagonal keeps it PSD."""
    out = np.array(cov, dtype=np.float64)
    out[0, 0] = max(out[0, 0], sigma_rho * sigma_rho)
    out[1, 1] = max(out[1, 1], sigma_theta * sigma_theta)
    return out


def along(line: Line, points: FloatArray) -> FloatArray:
    """Position of the feet of ``points`` (…, 2) along the line's direction (−sin θ, cos θ)."""
    p = np.asarray(points, dtype=np.float64)
    return -p[..., 0] * math.sin(line.theta) + p[..., 1] * math.cos(line.theta)


def at(line: Line, s: float) -> tuple[float, float]:
    """The point of the line at position ``s`` along its direction."""
    c, n = math.cos(line.theta), math.sin(line.theta)
    return (line.rho * c - s * n, line.rho * n + s * c)


def orthogonal_regression(points: FloatArray) -> tuple[Line, float]:
    """Total least squares line of points (eq. 4.1–4.12) and its RMSE."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c = p.mean(axis=0)
    d = p - c
    sxx, syy, sxy = float(d[:, 0] @ d[:, 0]), float(d[:, 1] @ d[:, 1]), float(d[:, 0] @ d[:, 1])
    # normal angle minimising Σ (x cos θ + y sin θ − ρ)²: tan 2θ = −2 sxy / (syy − sxx)
    theta = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)
    line = Line.normalized(c[0] * math.cos(theta) + c[1] * math.sin(theta), theta)
    rmse = float(np.sqrt(np.mean(line.distance(p) ** 2)))
    return line, rmse


def mahalanobis2(rho1: float, theta1: float, cov1: FloatArray | None, rho2: float,
                 theta2: float, cov2: FloatArray, at_point: FloatArray) -> float:
    """Squared Mahalanobis distance of two lines' (ρ, θ) about ``at_point``.

    Both lines are moved to a frame at ``at_point`` (so Δρ is the offset there, not a lever
    arm from the world origin) with their covariances, then aligned; S = P1 + P2.
    """
    o = Pose2(float(at_point[0]), float(at_point[1]), 0.0)
    l1, c1 = Line(rho1, theta1).to_robot(o, cov1)
    l2, c2 = Line(rho2, theta2).to_robot(o, cov2)
    assert c2 is not None
    r2, t2, c2 = align(l2.rho, l2.theta, c2, l1.theta)
    assert c2 is not None
    diff = np.array([r2 - l1.rho, t2 - l1.theta])
    s = c2 if c1 is None else c1 + c2
    try:
        return float(diff @ solve(s, diff))
    except np.linalg.LinAlgError:
        return math.inf


def similar(a: MapLine, line: Line, cov: FloatArray, ends: FloatArray, ds: float,
            theta_s: float, dp: float, gate: float) -> float | None:
    """Whether a new segment (``line``, ``cov``, ``ends``) belongs to map segment ``a``.

    Song & Tang's ``similar``: the angle between the lines is below θs, both new end points
    are within ds of ``a``'s line, and the gap along ``a`` is at most dp. Because sonar lines
    are noisy in angle (PSC up to 7.4°, 4.3.3), a segment is also similar when its midpoint is
    within ds of ``a``'s line, the angle is below 3 θs, the gap condition holds, and the lines
    agree within the χ² ``gate`` (0 disables this). Returns the mean distance of the new end
    points from ``a``'s line (the match score: geometric, so an uncertain map segment does not
    attract observations more than a well-observed one) or ``None``.
    """
    d_theta = abs(wrap_angle(line.theta - a.theta))
    d_theta = min(d_theta, math.pi - d_theta)
    if d_theta >= 3.0 * theta_s:  # cheap rejection before any array work
        return None
    if ends.shape == (2, 2):
        return _similar_two(a, line, cov, ends, d_theta, ds, theta_s, dp, gate)
    la = a.line
    sa = along(la, np.array([a.p1, a.p2]))
    sn = along(la, ends)
    gap = max(float(sn.min()) - float(sa.max()), float(sa.min()) - float(sn.max()), 0.0)
    if gap > dp:
        return None
    mid = ends.mean(axis=0)
    if abs(float(la.distance(mid))) >= ds:
        return None
    dist = np.abs(la.distance(ends))
    if d_theta < theta_s and float(dist.max()) < ds:
        return float(dist.mean())
    d2 = mahalanobis2(a.rho, a.theta, a.cov, line.rho, line.theta, cov, mid)
    return float(dist.mean()) if d2 < gate else None


def _similar_two(a: MapLine, line: Line, cov: FloatArray, ends: FloatArray, d_theta: float,
                 ds: float, theta_s: float, dp: float, gate: float) -> float | None:
    """:func:`similar` of a segment given by its two end points, in scalars (the same
    operations in the same order as the array form: the same result to the bit)."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    e: list[float] = ends.ravel().tolist()
    x1, y1, x2, y2 = e
    sa1, sa2 = -a.p1[0] * s + a.p1[1] * c, -a.p2[0] * s + a.p2[1] * c
    sn1, sn2 = -x1 * s + y1 * c, -x2 * s + y2 * c
    gap = max(min(sn1, sn2) - max(sa1, sa2), min(sa1, sa2) - max(sn1, sn2), 0.0)
    if gap > dp:
        return None
    mx, my = (x1 + x2) / 2.0, (y1 + y2) / 2.0
    if abs(mx * c + my * s - a.rho) >= ds:
        return None
    d1, d2_ = abs(x1 * c + y1 * s - a.rho), abs(x2 * c + y2 * s - a.rho)
    if d_theta < theta_s and max(d1, d2_) < ds:
        return (d1 + d2_) / 2.0
    if gate <= 0.0:  # the χ² form disabled (d2 < gate would need d2 < 0)
        return None
    d2 = mahalanobis2(a.rho, a.theta, a.cov, line.rho, line.theta, cov, np.array([mx, my]))
    return (d1 + d2_) / 2.0 if d2 < gate else None


def extent(line: Line, points: FloatArray) -> tuple[tuple[float, float], tuple[float, float]]:
    """Outermost projections of ``points`` on ``line`` (6.4.1), ordered along the line."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape == (2, 2):  # in scalars: the same operations as below
        sn, c = math.sin(line.theta), math.cos(line.theta)
        e: list[float] = pts.ravel().tolist()
        s1, s2 = -e[0] * sn + e[1] * c, -e[2] * sn + e[3] * c
        return at(line, min(s1, s2)), at(line, max(s1, s2))
    s = along(line, points)
    return at(line, float(s.min())), at(line, float(s.max()))


def outermost(line: Line, points: FloatArray, keep: int = EXT_KEEP) -> FloatArray:
    """The ``keep`` points with the smallest and the ``keep`` with the largest projections."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] <= 2 * keep:
        return p
    order = np.argsort(along(line, p), kind="stable")
    out: FloatArray = p[np.concatenate([order[:keep], order[-keep:]])]
    return out


def robust_extent(line: Line, points: FloatArray,
                  stray: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Outermost projections (6.4.1) after dropping stray end points.

    On each side, an outermost projection further than ``stray`` from the next one is
    dropped, and so on, up to EXT_KEEP − 1 points and never more than half of them: an end
    seen once, well beyond the others (an echo from past the wall's end taken into the fit),
    does not stretch the published segment; two observations close together do.
    ``stray`` = 0 keeps the outermost.
    """
    return _robust(line, np.sort(along(line, points)), stray)


def outermost_extent(line: Line, points: FloatArray, stray: float, keep: int = EXT_KEEP
                     ) -> tuple[FloatArray, tuple[tuple[float, float], tuple[float, float]]]:
    """:func:`outermost` of ``points`` and :func:`robust_extent` of those, with the
    projections computed once (the same values: a point's projection is its own)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    s_all = along(line, p)
    if p.shape[0] <= 2 * keep:
        return p, _robust(line, np.sort(s_all), stray)
    order = np.argsort(s_all, kind="stable")
    idx = np.concatenate([order[:keep], order[-keep:]])
    out: FloatArray = p[idx]
    return out, _robust(line, np.sort(s_all[idx]), stray)


def _robust(line: Line, s: FloatArray, stray: float
            ) -> tuple[tuple[float, float], tuple[float, float]]:
    """:func:`robust_extent` from the sorted projections ``s``."""
    lo, hi = 0, s.size - 1
    if stray > 0.0:
        limit = min(EXT_KEEP - 1, (s.size - 1) // 2)
        while lo < limit and s[lo + 1] - s[lo] > stray:
            lo += 1
        while s.size - 1 - hi < limit and s[hi] - s[hi - 1] > stray:
            hi -= 1
    return at(line, float(s[lo])), at(line, float(s[hi]))


def merge_into(a: MapLine, rho: float, theta: float, cov: FloatArray, ends: FloatArray,
               observations: int, methods: frozenset[str], t: float,
               floor: tuple[float, float]) -> MapLine:
    """``a`` merged with another segment by :func:`kalman_merge`; extent by 6.4.1."""
    r2, t2, c2 = align(rho, theta, cov, a.theta)
    assert c2 is not None
    u, p = kalman_merge(np.array([a.rho, a.theta]), a.cov, np.array([r2, t2]), c2)
    r, th, p = normalize(float(u[0]), float(u[1]), p)
    if p is not None:
        p = floor_cov(p, *floor)
    line = Line(r, th)
    e = np.asarray(ends, dtype=np.float64)
    if e.shape == (2, 2):  # extent() of a's and the new end points, in scalars (same operations)
        sn, c = math.sin(th), math.cos(th)
        (x1, y1), (x2, y2) = a.p1, a.p2
        (x3, y3), (x4, y4) = e.tolist()
        sv = (-x1 * sn + y1 * c, -x2 * sn + y2 * c, -x3 * sn + y3 * c, -x4 * sn + y4 * c)
        q1, q2 = at(line, min(sv)), at(line, max(sv))
    else:
        q1, q2 = extent(line, np.vstack([np.array([a.p1, a.p2]), ends]))
    return replace(a, rho=r, theta=th, cov=p, p1=q1, p2=q2,
                   observations=a.observations + observations, methods=a.methods | methods,
                   last_t=max(a.last_t, t),
                   ext=outermost(line, np.vstack([a.end_points, ends])))
