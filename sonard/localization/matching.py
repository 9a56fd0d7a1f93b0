"""Matching extracted lines with map targets (dissertation 5.3.1, validation gates).

A target is a candidate for an extracted line when, at the predicted pose,

- its segment is within ``max_range_m`` and the robot is at least ``min_range_m`` off its line;
- it faces the robot from the side the echo came from: the predicted robot-frame normal
  (pointing from the robot to the target) is within ``max_angle_diff_rad`` of the extracted
  normal — a pose on the wrong side of a wall turns that normal by π;
- the extracted segment, moved to the world frame, overlaps the target segment along the
  target's direction (with ``overlap_margin_m`` plus the 3σ pose uncertainty);
- the Mahalanobis distance νᵀ S⁻¹ ν of the innovation (angle wrapped) is within the χ² gate
  ``gate_chi2`` with S = H P Hᵀ + R_line + R_target (eq. 5.46).
- with a prior map's corners (``refused``, :func:`corner_refused`): the line is not turned
  from the target's normal towards one of its concave corners by more than CORNER_SHARE of
  the way (a mixture with the corner's echoes; docs/localization.md, "Lines next to a
  concave corner").

Among the gated pairs a one-to-one assignment minimises the summed Mahalanobis distances
(scipy.optimize.linear_sum_assignment).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from itertools import chain

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from sonard.config.localization import LocalizationConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import wrap_angles
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.landmarks.linalg import solve
from sonard.localization.measurement import (
    Predicted,
    TargetArrays,
    predict_targets,
    residual,
)
from sonard.localization.plant import holonomic_jacobian
from sonard.sim.environment import Environment

try:  # the compiled gates and corner rule (sonard/extraction/_laserc.c, built by setup.py;
    # optional)
    from sonard.extraction import _laserc
except ImportError:  # pragma: no cover - no compiler at install time
    _laserc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

ZERO = Pose2(0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Match:
    """One correspondence: measurement z, prediction ẑ, Jacobian H and R = R_line + R_target."""

    line_index: int
    target_index: int
    z: FloatArray
    z_pred: FloatArray
    h: FloatArray
    r: FloatArray
    d2: float


def segment_distance(
    p: FloatArray,
    a: FloatArray,
    b: FloatArray,
    ab: FloatArray | None = None,
    ll: FloatArray | None = None,
    long: BoolArray | None = None,
    ll_div: FloatArray | None = None,
) -> FloatArray:
    """Distance of the point ``p`` (2,) to the segments a–b (M, 2); ``ab`` (b − a), ``ll``
    (|b − a|²), ``long`` (ll > 0) and ``ll_div`` (ll where > 0, else 1) when known already."""
    if ab is None:
        ab = b - a
    if ll is None:
        ll = np.einsum("ij,ij->i", ab, ab)
    if long is None or ll_div is None:
        long = ll > 0.0
        ll_div = np.where(long, ll, 1.0)
    t = np.where(long, np.einsum("ij,ij->i", p - a, ab) / ll_div, 0.0)
    t = np.minimum(np.maximum(t, 0.0), 1.0)  # np.clip without its wrapper
    foot = a + t[:, None] * ab
    return np.asarray(np.hypot(foot[:, 0] - p[0], foot[:, 1] - p[1]), dtype=np.float64)


def match_lines(
    lines: Sequence[ExtractedLine],
    ta: TargetArrays,
    pose: Pose2,
    p: FloatArray,
    cfg: LocalizationConfig,
    shifts: Sequence[Pose2] | None = None,
    refused: BoolArray | None = None,
    predicted: Predicted | None = None,
) -> list[Match]:
    """Gated one-to-one matches of ``lines`` (robot frame) with the targets ``ta`` (world).

    ``shifts[i]`` is the robot's motion from ``pose`` to where line i was measured (its echoes'
    firing times, in the robot frame); line i is then predicted with h(x ⊕ shift) and the
    Jacobian H(x ⊕ shift)·∂(x ⊕ shift)/∂x (eq. 5.42 with the shift as input).
    ``refused[i, j]`` (len(lines), M): pairs that are no candidates — line i turned towards
    the phantom of a concave corner of target j (:func:`corner_refused`, docs/localization.md,
    "Lines next to a concave corner"). ``predicted``: ``predict_targets(ta, pose)`` when the
    caller has it already (used where a line's measurement pose is ``pose`` to the bit).
    """
    use = [i for i, ln in enumerate(lines) if not ln.pseudo]
    if not use or ta.size == 0:
        return []
    n, m = len(use), ta.size

    z_e = np.array([[lines[i].line.rho, lines[i].line.theta] for i in use])
    r_e = np.array([lines[i].cov for i in use], dtype=np.float64).reshape(n, 2, 2)
    ends_r = np.array([[lines[i].p1, lines[i].p2] for i in use], dtype=np.float64)

    # the lines measured from the same pose (all of them when the ring deskews: no shift)
    # share one prediction; elementwise the same figures as line by line
    groups: dict[Pose2, list[int]] = {}
    for row, i in enumerate(use):
        groups.setdefault(shifts[i] if shifts is not None else ZERO, []).append(row)
    x = pose.as_array()
    if len(groups) == 1 and _laserc is not None:
        shift = next(iter(groups))
        return _match_compiled(use, ta, pose, shift, p, cfg, refused if refused is None or (
            n == len(lines)) else refused[use], predicted, z_e, r_e, ends_r, x)
    # predictions per measurement pose: z (G, M, 2), H (G, M, 2, 3), R_t (G, M, 2, 2),
    # H P Hᵀ (G, M, 2, 2), the targets in view (G, M), with G = 1 for one measurement pose
    # (broadcast over the lines), else G = N (row k: line use[k])
    one = len(groups) == 1
    if not one:
        z_p = np.empty((n, m, 2))
        h_p = np.empty((n, m, 2, 3))
        r_t = np.empty((n, m, 2, 2))
        hph = np.empty((n, m, 2, 2))
        ok_t = np.empty((n, m), dtype=np.bool_)
        ends_w = np.empty((n, 2, 2))
    for shift, rows_k in groups.items():
        at = pose.compose(shift)
        pred = predicted if predicted is not None and _same_pose(at, pose) else (
            predict_targets(ta, at))
        f = holonomic_jacobian(x, shift.as_array())
        pos = np.array([at.x, at.y])
        dist = segment_distance(pos, ta.p1, ta.p2, ta.ab, ta.ab2, ta.ab2_long, ta.ab2_div)
        seen = (dist <= cfg.max_range_m) & (pred.z[:, 0] >= cfg.min_range_m)
        h_k = pred.h @ f
        hph_k = h_k @ p @ h_k.transpose(0, 2, 1)
        if one:  # the arrays themselves, broadcast over the lines
            z_p, h_p, r_t, ok_t, hph = (
                pred.z[None], h_k[None], pred.r[None], seen[None], hph_k[None])
            ends_w = at.to_world(ends_r)
        else:
            z_p[rows_k], h_p[rows_k], r_t[rows_k], ok_t[rows_k] = pred.z, h_k, pred.r, seen
            hph[rows_k] = hph_k
            ends_w[rows_k] = at.to_world(ends_r[rows_k])

    # facing side: normals agree (N, M)
    nu0 = z_e[:, None, 0] - z_p[..., 0]
    nu1 = wrap_angles(z_e[:, None, 1] - z_p[..., 1])
    ok = ok_t & (np.abs(nu1) <= cfg.max_angle_diff_rad)
    if refused is not None:
        ok &= ~(refused if n == len(lines) else refused[use])

    # overlap along the target direction
    d, t_lo, t_hi = _along(ta)
    te = np.einsum("nkc,mc->nkm", ends_w, d)  # (N, 2, M)
    norm = np.hypot(ends_r[..., 0], ends_r[..., 1])  # (N, 2)
    reach = np.maximum(norm[:, 0], norm[:, 1])  # (N,): the max over the two end points
    margin0, margin1 = _margins(p, cfg)
    margin = margin0 + margin1 * reach
    ok &= np.maximum(te[:, 0], te[:, 1]) >= t_lo[None, :] - margin[:, None]
    ok &= np.minimum(te[:, 0], te[:, 1]) <= t_hi[None, :] + margin[:, None]
    if not ok.any():
        return []

    # Mahalanobis gate, S = H P Hᵀ + R (5.46)
    s = hph + r_t + r_e[:, None, :, :]  # (N, M, 2, 2)
    det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
    det = np.where(det > 0.0, det, np.inf)
    d2 = (
        nu0 ** 2 * s[..., 1, 1]
        - 2.0 * nu0 * nu1 * s[..., 0, 1]
        + nu1 ** 2 * s[..., 0, 0]
    ) / det
    ok &= np.isfinite(d2) & (d2 <= cfg.gate_chi2)
    if not ok.any():
        return []

    cost = np.where(ok, d2, _big(cfg))
    return _assign(use, ok, d2, cost, z_e, r_e, z_p, h_p, r_t, one)


def _big(cfg: LocalizationConfig) -> float:
    """The assignment's cost of a pair outside the gates."""
    return cfg.gate_chi2 * 1e3 + 1.0


def _along(ta: TargetArrays) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The targets' directions (M, 2) and their end points' min and max along them."""
    sin_t = np.sin(ta.theta) if ta.sin is None else ta.sin
    cos_t = np.cos(ta.theta) if ta.cos is None else ta.cos
    d = np.stack([-sin_t, cos_t], axis=1) if ta.direction is None else ta.direction  # (M, 2)
    if ta.t_lo is None or ta.t_hi is None:
        t1 = np.einsum("mc,mc->m", ta.p1, d) if ta.t1 is None else ta.t1
        t2 = np.einsum("mc,mc->m", ta.p2, d) if ta.t2 is None else ta.t2
        return d, np.minimum(t1, t2), np.maximum(t1, t2)
    return d, ta.t_lo, ta.t_hi


def _margins(p: FloatArray, cfg: LocalizationConfig) -> tuple[float, float]:
    """The overlap margin of a line reaching r from the robot is m0 + m1·r: the configured
    margin plus the 3σ position, and the 3σ heading."""
    return (cfg.overlap_margin_m + 3.0 * math.sqrt(max(p[0, 0] + p[1, 1], 0.0)),
            3.0 * math.sqrt(max(p[2, 2], 0.0)))


def _match_compiled(
    use: list[int],
    ta: TargetArrays,
    pose: Pose2,
    shift: Pose2,
    p: FloatArray,
    cfg: LocalizationConfig,
    refused: BoolArray | None,
    predicted: Predicted | None,
    z_e: FloatArray,
    r_e: FloatArray,
    ends_r: FloatArray,
    x: FloatArray,
) -> list[Match]:
    """:func:`match_lines` for lines measured from one pose, the gates compiled
    (``_laserc.gate``: the numpy gates of :func:`match_lines`, operation for operation; the
    products H·F and H P Hᵀ stay numpy's)."""
    assert _laserc is not None
    at = pose.compose(shift)
    pred = predicted if predicted is not None and _same_pose(at, pose) else (
        predict_targets(ta, at))
    f = holonomic_jacobian(x, shift.as_array())
    h_k = pred.h @ f
    hph_k = h_k @ p @ h_k.transpose(0, 2, 1)
    ab = ta.p2 - ta.p1 if ta.ab is None else ta.ab
    if ta.ab2_long is None or ta.ab2_div is None:
        ll = np.einsum("ij,ij->i", ab, ab) if ta.ab2 is None else ta.ab2
        long, div = ll > 0.0, np.where(ll > 0.0, ll, 1.0)
    else:
        long, div = ta.ab2_long, ta.ab2_div
    d, t_lo, t_hi = _along(ta)
    margin0, margin1 = _margins(p, cfg)
    n, m = z_e.shape[0], ta.size
    ok = np.empty((n, m), dtype=np.bool_)
    d2 = np.empty((n, m))
    cost = np.empty((n, m))
    c = np.ascontiguousarray
    f64 = np.float64
    n_ok = _laserc.gate(
        c(ta.p1, dtype=f64), c(ab, dtype=f64), c(long, dtype=np.bool_), c(div, dtype=f64),
        c(pred.z, dtype=f64), hph_k, c(pred.r, dtype=f64), c(d, dtype=f64),
        np.array([at.x, at.y, math.cos(at.theta), math.sin(at.theta)]),
        c(t_lo, dtype=f64), c(t_hi, dtype=f64), z_e, r_e, ends_r,
        None if refused is None else c(refused, dtype=np.bool_),
        np.array([cfg.max_range_m, cfg.min_range_m, cfg.max_angle_diff_rad, margin0, margin1,
                  cfg.gate_chi2, _big(cfg)]),
        ok, d2, cost,
    )
    if n_ok == 0:
        return []
    return _assign(use, ok, d2, cost, z_e, r_e, pred.z[None], h_k[None], pred.r[None], True)


def _assign(
    use: list[int],
    ok: BoolArray,
    d2: FloatArray,
    cost: FloatArray,
    z_e: FloatArray,
    r_e: FloatArray,
    z_p: FloatArray,
    h_p: FloatArray,
    r_t: FloatArray,
    one: bool,
) -> list[Match]:
    """The one-to-one assignment among the gated pairs and its matches (``z_p``, ``h_p``,
    ``r_t``: per measurement pose, row 0 for all lines when ``one``)."""
    rows, cols = linear_sum_assignment(cost)
    out: list[Match] = []
    for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
        if not ok[i, j]:
            continue
        k = 0 if one else i
        out.append(
            Match(
                line_index=use[i],
                target_index=j,
                z=z_e[i].copy(),
                z_pred=z_p[k, j].copy(),
                h=h_p[k, j].copy(),
                r=r_e[i] + r_t[k, j],
                d2=float(d2[i, j]),
            )
        )
    return out


def _same_pose(a: Pose2, b: Pose2) -> bool:
    """Whether two poses are the same to the bit (signed zeros too)."""
    return _POSE_BITS.pack(a.x, a.y, a.theta) == _POSE_BITS.pack(b.x, b.y, b.theta)


_POSE_BITS = struct.Struct("<3d")


def joint_nis(matches: Sequence[Match], p: FloatArray) -> float:
    """νᵀ S⁻¹ ν of the stacked matches (eq. 5.31, 5.46)."""
    return _nis(stacked(matches), p)


@dataclass(frozen=True, slots=True)
class Stacked:
    """:func:`stack` of some matches and their innovation ν = residual(z, ẑ) (5.31)."""

    z: FloatArray
    z_pred: FloatArray
    h: FloatArray
    r: FloatArray
    nu: FloatArray


def stacked(matches: Sequence[Match]) -> Stacked:
    z, zp, h, r = stack(matches)
    return Stacked(z, zp, h, r, residual(z, zp))


def _nis(st: Stacked, p: FloatArray) -> float:
    s = st.h @ p @ st.h.T + st.r
    return float(st.nu @ solve(s, st.nu))


_PAIR = np.array([0, 1], dtype=np.intp)  # a match's two rows


@lru_cache(maxsize=256)
def _joint_gate(gate_chi2: float, n: int) -> float:
    """χ²(2n) quantile at the confidence of the per-match gate (χ²(2) CDF = 1 − e^(−g/2))."""
    return float(chi2.ppf(1.0 - math.exp(-0.5 * gate_chi2), 2 * n))


def jointly_compatible(
    matches: Sequence[Match], p: FloatArray, cfg: LocalizationConfig
) -> list[Match]:
    """The matches, minus those that contradict the others.

    Each match passed its own gate, but two can still pull the pose apart (one of them
    wrong). The stacked innovation must pass the χ²(2n) gate at the confidence of
    ``gate_chi2`` (χ²(2) CDF = 1 − exp(−g/2)); otherwise the match whose removal lowers the
    joint NIS most is dropped, and so on.
    """
    return jointly_compatible_stacked(matches, p, cfg)[0]


def jointly_compatible_stacked(
    matches: Sequence[Match], p: FloatArray, cfg: LocalizationConfig
) -> tuple[list[Match], Stacked | None]:
    """:func:`jointly_compatible`, and the kept matches :func:`stacked` when the test stacked
    them (two or more kept), for the update to take (None: stack them there).

    S = H P Hᵀ + R of all the matches is formed once: the S of a subset is its rows and
    columns (each entry is the same sum over the state — the same products in the same
    order; checked to the bit on the replays), and so is its innovation, so each trial
    removal costs one small solve instead of a product with the whole covariance.
    """
    ms = list(matches)
    if len(ms) <= 1:
        return ms, None
    st = stacked(ms)
    s_all = st.h @ p @ st.h.T + st.r
    keep = list(range(len(ms)))

    def nis(sub: Sequence[int]) -> float:
        if len(sub) == len(ms):  # all of them: S itself
            return float(st.nu @ solve(s_all, st.nu))
        rows = (2 * np.asarray(sub, dtype=np.intp)[:, None] + _PAIR).ravel()
        nu = st.nu[rows]
        return float(nu @ solve(s_all[np.ix_(rows, rows)], nu))

    while len(keep) > 1:
        if nis(keep) <= _joint_gate(cfg.gate_chi2, len(keep)):
            kept = [ms[i] for i in keep]
            return kept, (st if len(kept) == len(ms) else stacked(kept))
        k = min(range(len(keep)), key=lambda i: nis(keep[:i] + keep[i + 1 :]))
        keep.pop(k)
    return [ms[i] for i in keep], None


def stack(matches: Sequence[Match]) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Stacked z, ẑ, H and block-diagonal R of the matches (eq. 5.28, 5.30, 5.40, 5.45).

    The measurements are interleaved (ρ1, θ1, ρ2, θ2, …) instead of all ρ first; the order
    of the rows does not change the filter.
    """
    k = len(matches)
    z = np.concatenate([mt.z for mt in matches])
    zp = np.concatenate([mt.z_pred for mt in matches])
    h = np.concatenate([mt.h for mt in matches], axis=0)
    r = np.zeros((2 * k, 2 * k))
    for i, mt in enumerate(matches):
        r[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = mt.r
    return z, zp, h, r


# the largest share of the turn from a wall's normal towards the bearing of one of its corners
# that a line may show and still be matched with the wall (docs/localization.md, "Lines next
# to a concave corner")
CORNER_SHARE = 0.25
# … and by more than this: a line turned less is biased less than its own σθ (1.5–4°), and
# next to a corner seen almost along the wall's normal (Δ → 0) noise alone would exceed the share
CORNER_MIN_TURN_RAD = math.radians(2.0)


def corner_refused(
    lines: Sequence[ExtractedLine],
    target_ids: Sequence[int],
    theta_pred: FloatArray,
    env: Environment,
    ring: SensorRing,
    pose: Pose2,
) -> BoolArray | None:
    """(len(lines), M): the pairs (line i, target j) refused because line i is turned from
    target j's wall towards the phantom of a concave corner on that wall, at ``pose``
    (``theta_pred`` (M,): the targets' predicted robot-frame normals); None when there is
    none (docs/localization.md, "Lines next to a concave corner").

    A concave corner C retro-reflects like a point (7.2): its echoes lie on circles through C,
    and the line fitted to them (PSC or TR) is the phantom through C across the bearing θc to
    it. Next to a wall's corner the corner's echoes come in with the wall's, and the fitted
    line is a mixture: it passes near C (the wall and the phantom both do) with its normal
    turned from the wall's θ̂ towards θc by w·Δ, Δ = θc − θ̂, w ∈ [0, 1] the unknown weight
    of the corner's echoes in the fit (the wheelchair's flat front face: 8–18° at w ≈ 0.5–1).
    The line's own normal gives w: a pair is refused when (θ − θ̂)·sign Δ > CORNER_SHARE·|Δ|
    and > CORNER_MIN_TURN_RAD (no allowance for the heading σ: docs/localization.md). A
    corner counts when the robot is inside its opening and one of the line's sensors has it
    inside its cone within range_max; the pair is refused when one of the corners it counts
    refuses it.
    """
    n, m = len(lines), len(target_ids)
    if n == 0 or m == 0 or env.corner_count == 0:
        return None
    geo = _corner_geometry(env, ring, target_ids)
    if geo.corners.shape[0] == 0:  # no corner is on one of the targets
        return None
    if _laserc is None:
        return _corner_refused_numpy(lines, theta_pred, geo, ring.range_max, pose)
    theta_l = np.array([ln.line.theta for ln in lines], dtype=np.float64)
    counts = np.array([2 * len(ln.paths) for ln in lines], dtype=np.int64)
    idx = np.array(list(chain.from_iterable(ln.paths for ln in lines)),
                   dtype=np.int64).reshape(-1)
    out = np.empty((n, m), dtype=np.bool_)
    refused = _laserc.corner_refused(
        geo.corners, geo.bisector, geo.half_opening, geo.on_bytes, geo.sensors,
        np.array([pose.x, pose.y, math.cos(pose.theta), math.sin(pose.theta)]),
        theta_l, idx, np.ascontiguousarray(theta_pred, dtype=np.float64), counts, out,
        geo.half_cone, float(ring.range_max), CORNER_SHARE, CORNER_MIN_TURN_RAD,
    )
    return out if refused > 0 else None


def _corner_refused_numpy(
    lines: Sequence[ExtractedLine],
    theta_pred: FloatArray,
    geo: _CornerGeometry,
    range_max: float,
    pose: Pose2,
) -> BoolArray | None:
    """:func:`corner_refused` after the per-map geometry: the reference of the compiled
    ``_laserc.corner_refused`` (operation for operation) and its fallback."""
    n, m = len(lines), theta_pred.shape[0]
    cw = geo.corners - np.array([pose.x, pose.y])  # (C', 2) robot → corner, world
    wx, wy = cw[:, 0], cw[:, 1]
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    crx, cry = c * wx + s * wy, -s * wx + c * wy  # (C',) robot frame
    bearing = np.arctan2(cry, crx)  # (C',) from the robot centre
    rel_x = crx[None, :] - geo.sensor_x[:, None]  # (S, C')
    rel_y = cry[None, :] - geo.sensor_y[:, None]
    theta_l = np.array([ln.line.theta for ln in lines], dtype=np.float64)
    # every angle difference wrapped in one call (elementwise: the same figures): the robot
    # off each corner's bisector (C',), the corner off each sensor's axis (S, C'), the
    # corner's bearing off each target's normal (M, C'), each line's normal off the
    # target's (N, M); every corner here is on a target (the per-map selection), those the
    # robot is not inside the opening of are masked out at the end
    nc = geo.corners.shape[0]
    sc, mc = rel_x.size, m * nc
    wrapped = wrap_angles(np.concatenate([
        np.arctan2(wy, wx) + math.pi - geo.bisector,
        (np.arctan2(rel_y, rel_x) - geo.sensor_heading[:, None]).ravel(),
        (bearing[None, :] - theta_pred[:, None]).ravel(),
        (theta_l[:, None] - theta_pred[None, :]).ravel(),
    ]))
    inside = np.abs(wrapped[:nc]) < geo.half_opening  # (C',): robot in the opening
    if not inside.any():
        return None
    off = np.abs(wrapped[nc : nc + sc]).reshape(rel_x.shape)
    delta = wrapped[nc + sc : nc + sc + mc].reshape(m, nc)  # (M, C')
    turn = wrapped[nc + sc + mc :].reshape(n, m)  # (N, M)
    sees = (off <= geo.half_cone) & (np.hypot(rel_x, rel_y) <= range_max)
    # the sensors of each line's paths (N, S), and the corners they see (N, C')
    member = np.zeros((n, geo.sensor_x.shape[0]), dtype=np.float64)
    counts = [2 * len(ln.paths) for ln in lines]
    if any(counts):
        idx = np.array(list(chain.from_iterable(ln.paths for ln in lines)),
                       dtype=np.int64).reshape(-1)  # tx, rx of every path, line by line
        rows = np.repeat(np.arange(n), counts)
        valid = (idx >= 0) & (idx < member.shape[1])
        member[rows[valid], idx[valid]] = 1.0
    seen = (member @ sees.astype(np.float64)) > 0.0
    limit = np.maximum(CORNER_SHARE * np.abs(delta), CORNER_MIN_TURN_RAD)  # (M, C')
    turned = turn[:, :, None] * np.sign(delta)[None, :, :] > limit[None, :, :]  # (N, M, C')
    on = geo.on & inside[None, :]  # (M, C'): corner on target j, robot in its opening
    out = (turned & on[None, :, :] & seen[:, None, :]).any(axis=2)
    return out if out.any() else None


@dataclass(frozen=True, slots=True)
class _CornerGeometry:
    """What :func:`corner_refused` takes from a static map and the ring: the corners on one of
    the targets (C' of the environment's C, in its order), their openings, which target each
    is on (M, C'), and the sensors' positions and headings (S,)."""

    corners: FloatArray
    bisector: FloatArray
    half_opening: FloatArray
    on: BoolArray
    sensor_x: FloatArray
    sensor_y: FloatArray
    sensor_heading: FloatArray
    half_cone: float
    on_bytes: NDArray[np.int8]  # ``on`` as bytes, C-contiguous (the compiled rule's)
    sensors: FloatArray  # (S, 3): x, y, heading (the compiled rule's)


# the last (environment, ring, target ids) and its geometry: a prior map gives the same each
# cycle (Environment and SensorRing are frozen; one read of the pair, as measurement.py does)
_last_corner_geometry: tuple[tuple[object, object, tuple[int, ...]], _CornerGeometry | None] = (
    (None, None, ()), None
)


def _corner_geometry(
    env: Environment, ring: SensorRing, target_ids: Sequence[int]
) -> _CornerGeometry:
    global _last_corner_geometry
    ids_t = tuple(target_ids)
    (last_env, last_ring, last_ids), last = _last_corner_geometry
    if last is not None and last_env is env and last_ring is ring and last_ids == ids_t:
        return last
    ids = np.asarray(ids_t, dtype=np.int64)
    segs = env.corner_segments
    on = (ids[:, None] == segs[None, :, 0]) | (ids[:, None] == segs[None, :, 1])  # (M, C)
    use = np.flatnonzero(on.any(axis=0))
    pos = ring.positions
    geo = _CornerGeometry(
        corners=env.corners[use],
        bisector=env.corner_bisector[use],
        half_opening=env.corner_half_opening[use],
        on=on[:, use],
        sensor_x=pos[:, 0].copy(),
        sensor_y=pos[:, 1].copy(),
        sensor_heading=ring.headings,
        half_cone=0.5 * ring.cone,
        on_bytes=np.ascontiguousarray(on[:, use], dtype=np.int8),
        sensors=np.ascontiguousarray(np.column_stack([pos[:, 0], pos[:, 1], ring.headings]),
                                     dtype=np.float64),
    )
    _last_corner_geometry = ((env, ring, ids_t), geo)
    return geo
