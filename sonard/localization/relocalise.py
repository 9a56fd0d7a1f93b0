"""Global localisation against a line map: relocalisation without a usable pose (issue #14).

Chapter 5 tracks a known pose; it says nothing about finding one. sonard does it by
hypothesis generation and tracking (docs/localization.md, *Relocalisation*):

1. **hypotheses from line pairs**: two extracted lines whose normals differ by at least
   ``reloc_pair_angle_rad`` fix a pose when matched to two map targets at the same angle to
   each other: the heading from one normal, Φ = θ'_a − θ_i, the position from the two
   measurement equations of eq. 5.38 solved for (X, Y), n'_a·(X, Y) = ρ'_a − ρ_i and
   n'_b·(X, Y) = ρ'_b − ρ_j (θ', ρ' the target oriented so that its normal points away from
   the robot, as the measured one does). Every ordered pair of targets in both orientations
   is tried, all at once (numpy). When every line of the local scan is parallel to the
   others, or no pair gives a free pose (a wall beside a ghost line whose angle to it fits
   no two targets), single lines matched to targets fix the heading and the distance, and
   the position along the target is sampled (``reloc_line_step_m``); such hypotheses need
   the echoes, and every distinct pose within the margin by lines (of the best by lines and
   of the one the echoes choose) is echo-scored (up to ``MAX_PLATEAU``; beyond that nothing
   is confirmed);
2. **scored by all lines**: a candidate is kept when every line of the cycle (all but one
   from four lines on) is explained by a target at that pose (ρ, θ within tolerance, the
   segments overlapping, the facing side right) and the pose is free (``clearance_m`` from
   every wall, inside the map's extent);
3. **confirmed over cycles**: each kept candidate becomes a track, a pose EKF of its own
   moved by the odometry (plant model) and updated with the matches of each cycle through
   the ordinary gates (5.3.1, joint compatibility). A track that leaves more than
   ``reloc_miss_share`` of its lines unexplained dies. The best track is taken when it is
   ``reloc_confirm_cycles`` old, has matched at least ``reloc_min_lines`` lines on two
   non-parallel walls, and every other track (further than ``reloc_distinct_m`` /
   ``reloc_distinct_rad``) has explained fewer lines than it over the cycles they both
   lived, by ``reloc_margin_lines``.

   (As implemented: the best pose, driven on by the odometry, must stay the best cycle after
   cycle and be *clear* — ``reloc_min_lines``, ``reloc_miss_share`` (lines explained by a
   target or by the phantom of a concave corner) of the window's lines and of the cycle's own
   lines (at least one of those), two thirds of ``reloc_margin`` ahead of every
   distinct rival — in ``reloc_confirm_cycles`` of those cycles, with their margins (each
   counted up to twice ``reloc_margin``) summing to ``reloc_confirm_cycles`` ×
   ``reloc_margin``; a cycle in which it stays best without being clear neither counts nor
   restarts; a distinct best pose, a cycle without hypotheses or an odometry reset
   (``max_odom_step_m``) restarts. The last cycle's best distinct poses, driven on by the
   odometry, are hypotheses of the next cycle too.)

Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.config.localization import LocalizationConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import wrap_angles
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.localization.ekf import PoseEKF
from sonard.localization.matching import jointly_compatible, match_lines, stack
from sonard.localization.measurement import TargetArrays, residual
from sonard.sim.acoustics import Radiation, shortest_distances, simulate_echoes
from sonard.sim.environment import Environment

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

MAX_PAIRS = 60  # line pairs of the local scan that make hypotheses
MAX_SINGLE = 3  # lines that make hypotheses alone when all lines are parallel
MAX_PLATEAU = 400  # single-line hypotheses within the margin echo-scored (office: 70–230)
MAX_NEAR = 8  # neighbours of an echo-best single-line hypothesis scored by echoes too
REFINE_TOP = 3  # … of so many of the best
ANGLE_NEAR_RAD = math.radians(2.0)  # … within this heading of it
# confirmation: a cycle counts when the best pose leads every rival by MARGIN_FLOOR ×
# reloc_margin; the pose is taken after reloc_confirm_cycles such cycles whose margins, each
# counted up to MARGIN_CAP × reloc_margin, sum to reloc_confirm_cycles × reloc_margin
MARGIN_FLOOR = 2.0 / 3.0
MARGIN_CAP = 2.0
CHUNK = 512  # hypotheses scored at once (memory)
ECHO_ALPHA_M = 0.1  # α of the simulation-based confidence f(x) = exp(−(x/α)²) (7.3)
OVERLAP_MARGIN_M = 0.15  # segment overlap tolerance of a candidate's explanation


@dataclass(frozen=True, slots=True)
class Relocalised:
    """A confirmed pose with its covariance, after ``cycles`` cycles of relocalisation."""

    pose: Pose2
    cov: FloatArray
    cycles: int
    hypotheses: int


def _oriented(ta: TargetArrays) -> tuple[FloatArray, FloatArray, IntArray]:
    """Each target in both orientations: ρ' (2M,), θ' (2M,), target index (2M,)."""
    rho = np.concatenate([ta.rho, -ta.rho])
    th = wrap_angles(np.concatenate([ta.theta, ta.theta + math.pi]))
    idx: IntArray = np.concatenate([np.arange(ta.size), np.arange(ta.size)]).astype(np.int64)
    return rho, th, idx


def free_poses(xy: FloatArray, ta: TargetArrays, clearance_m: float) -> BoolArray:
    """Positions (K, 2) inside the targets' extent and at least ``clearance_m`` from all."""
    ends = np.concatenate([ta.p1, ta.p2])
    lo, hi = ends.min(axis=0), ends.max(axis=0)
    ok: BoolArray = np.all((xy > lo) & (xy < hi), axis=1)
    ab = ta.p2 - ta.p1  # (M, 2)
    ll = np.maximum(np.einsum("mc,mc->m", ab, ab), 1e-12)
    rel = xy[:, None, :] - ta.p1[None, :, :]  # (K, M, 2)
    t = np.clip(np.einsum("kmc,mc->km", rel, ab) / ll, 0.0, 1.0)
    gap = rel - t[..., None] * ab[None, :, :]
    ok &= np.hypot(gap[..., 0], gap[..., 1]).min(axis=1, initial=np.inf) >= clearance_m
    return ok


def explained(
    poses: FloatArray,
    z: FloatArray,
    ends: FloatArray,
    ta: TargetArrays,
    rho_tol: float,
    theta_tol: float,
) -> tuple[BoolArray, BoolArray]:
    """(K, N): whether line n (robot frame z (N, 2), segment ``ends`` (N, 2, 2)) is explained
    at pose k (K, 3) by some target: ρ and θ within tolerance, facing side right (eq. 5.38
    with ρ̂ > 0), the segment overlapping the target's; and (K, M): whether target m explains
    some line."""
    rho_o, th_o, idx = _oriented(ta)
    c, s = np.cos(th_o), np.sin(th_o)
    x, y, phi = poses[:, 0:1], poses[:, 1:2], poses[:, 2:3]
    rho_hat = rho_o[None, :] - x * c[None, :] - y * s[None, :]  # (K, 2M)
    th_hat = th_o[None, :] - phi  # (K, 2M)
    drho = np.abs(z[None, :, None, 0] - rho_hat[:, None, :])  # (K, N, 2M)
    dth = np.abs(wrap_angles(z[None, :, None, 1] - th_hat[:, None, :]))
    ok = (rho_hat[:, None, :] > 0.0) & (drho <= rho_tol) & (dth <= theta_tol)
    # overlap along the target direction (the segment moved to the world frame), for the
    # (pose, line, target) triples that fit in ρ and θ only
    kk, nn, mm = np.nonzero(ok)
    cp, sp = np.cos(poses[kk, 2])[:, None], np.sin(poses[kk, 2])[:, None]
    ex, ey = ends[nn, :, 0], ends[nn, :, 1]  # (P, 2)
    wx = poses[kk, 0, None] + cp * ex - sp * ey  # (P, 2)
    wy = poses[kk, 1, None] + sp * ex + cp * ey
    d = np.stack([-np.sin(ta.theta), np.cos(ta.theta)], axis=1)[idx]  # (2M, 2)
    te = wx * d[mm, 0, None] + wy * d[mm, 1, None]  # (P, 2)
    t1 = np.einsum("mc,mc->m", ta.p1[idx], d)
    t2 = np.einsum("mc,mc->m", ta.p2[idx], d)
    lo, hi = np.minimum(t1, t2)[mm], np.maximum(t1, t2)[mm]
    apart = (te.max(axis=1) < lo - OVERLAP_MARGIN_M) | (te.min(axis=1) > hi + OVERLAP_MARGIN_M)
    ok[kk[apart], nn[apart], mm[apart]] = False
    lines_ok: BoolArray = np.asarray(ok.any(axis=2), dtype=np.bool_)
    seen = np.asarray(ok.any(axis=1), dtype=np.bool_)  # (K, 2M)
    targets_ok: BoolArray = seen[:, : ta.size] | seen[:, ta.size :]
    return lines_ok, targets_ok


def corner_lines(
    poses: FloatArray, z: FloatArray, env: Environment, rho_tol: float, theta_tol: float
) -> BoolArray:
    """(K, N): whether line n (robot frame z (N, 2)) is the phantom of a concave corner of
    ``env`` at pose k (K, 3): a corner retro-reflects like a point (7.2), and the line fitted to
    its echoes passes within ``rho_tol`` of it with its normal within 2·``theta_tol`` of the
    bearing to it, the robot inside the corner's opening."""
    k, n = poses.shape[0], z.shape[0]
    if env.corner_count == 0 or n == 0:
        return np.zeros((k, n), dtype=np.bool_)
    w = env.corners[None, :, :] - poses[:, None, :2]  # (K, C, 2) robot → corner, world
    bearing = np.arctan2(w[..., 1], w[..., 0])  # (K, C)
    inside = np.abs(wrap_angles(bearing + math.pi - env.corner_bisector[None, :])) < (
        env.corner_half_opening[None, :]
    )
    th_w = z[None, :, 1] + poses[:, 2:3]  # (K, N) the line's normal, world
    c, s = np.cos(th_w), np.sin(th_w)
    dist = w[:, None, :, 0] * c[..., None] + w[:, None, :, 1] * s[..., None]  # (K, N, C)
    ok = (np.abs(dist - z[None, :, None, 0]) <= rho_tol) & (
        np.abs(wrap_angles(th_w[..., None] - bearing[:, None, :])) <= 2.0 * theta_tol
    ) & inside[:, None, :]
    out: BoolArray = np.asarray(ok.any(axis=2), dtype=np.bool_)
    return out


def expected(poses: FloatArray, ta: TargetArrays, reach_m: float, inset_m: float) -> BoolArray:
    """(K, M): targets a ring at pose k cannot miss: the foot of the perpendicular from the
    robot lies on the segment (``inset_m`` inside its ends) within ``reach_m``, and no other
    target crosses the way to it (a specular wall echoes along its normal)."""
    d = np.stack([-np.sin(ta.theta), np.cos(ta.theta)], axis=1)  # (M, 2)
    nrm = np.stack([np.cos(ta.theta), np.sin(ta.theta)], axis=1)
    xy = poses[:, None, :2]  # (K, 1, 2)
    dist = ta.rho[None, :] - poses[:, :2] @ nrm.T  # (K, M) signed, positive: origin side
    foot = xy + dist[..., None] * nrm[None, :, :]  # (K, M, 2)
    t = np.einsum("kmc,mc->km", foot, d)
    t1, t2 = np.einsum("mc,mc->m", ta.p1, d), np.einsum("mc,mc->m", ta.p2, d)
    lo, hi = np.minimum(t1, t2) + inset_m, np.maximum(t1, t2) - inset_m
    ok = (np.abs(dist) <= reach_m) & (np.abs(dist) > 0.05) & (t >= lo) & (t <= hi)
    # occlusion: the way robot → foot crossed by target j (strictly inside both), for the
    # (pose, target) pairs still in question only (P of the K × M)
    kk, mm = np.nonzero(ok)
    a0 = xy[kk]  # (P, 1, 2)
    a1 = foot[kk, mm][:, None, :]
    b0, b1 = ta.p1[None, :, :], ta.p2[None, :, :]  # (1, M, 2)

    def cross(u: FloatArray, v: FloatArray) -> FloatArray:
        return np.asarray(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0], dtype=np.float64)

    r, q = a1 - a0, b1 - b0
    den = cross(r, q)
    den = np.where(np.abs(den) < 1e-12, np.nan, den)
    with np.errstate(invalid="ignore"):
        ua = cross(b0 - a0, q) / den
        ub = cross(b0 - a0, r) / den
    hit = (ua > 1e-6) & (ua < 1.0 - 1e-3) & (ub >= 0.0) & (ub <= 1.0)  # (P, M)
    hit[np.arange(kk.shape[0]), mm] = False
    blocked = hit.any(axis=1)
    ok[kk[blocked], mm[blocked]] = False
    out: BoolArray = ok
    return out


def pair_poses(
    z: FloatArray, pairs: tuple[NDArray[np.int64], NDArray[np.int64]], ta: TargetArrays,
    cfg: LocalizationConfig,
) -> FloatArray:
    """Poses (K, 3) from the line pairs (i, j) matched to every target pair (module doc, 1)."""
    rho_o, th_o, idx = _oriented(ta)
    m2 = rho_o.shape[0]
    ii, jj = pairs
    grid = np.meshgrid(np.arange(m2), np.arange(m2), indexing="ij")
    a, b = grid[0].ravel(), grid[1].ravel()
    distinct = idx[a] != idx[b]
    a, b = a[distinct], b[distinct]
    # (pairs, target pairs): the heading from each line, consistent within tolerance
    phi_a = wrap_angles(th_o[a][None, :] - z[ii, 1][:, None])
    phi_b = wrap_angles(th_o[b][None, :] - z[jj, 1][:, None])
    dphi = wrap_angles(phi_b - phi_a)
    pi_, ti = np.nonzero(np.abs(dphi) <= cfg.reloc_angle_tol_rad)
    ta_, tb_ = a[ti], b[ti]
    li, lj = ii[pi_], jj[pi_]
    phi = wrap_angles(phi_a[pi_, ti] + 0.5 * dphi[pi_, ti])
    # n'_a·X = ρ'_a − ρ_i, n'_b·X = ρ'_b − ρ_j (eq. 5.38 solved for the position)
    ca, sa, cb, sb = np.cos(th_o[ta_]), np.sin(th_o[ta_]), np.cos(th_o[tb_]), np.sin(th_o[tb_])
    ra, rb = rho_o[ta_] - z[li, 0], rho_o[tb_] - z[lj, 0]
    det = ca * sb - sa * cb
    good = np.abs(det) > math.sin(cfg.reloc_pair_angle_rad) * 0.8
    det = np.where(good, det, 1.0)
    x = (ra * sb - rb * sa) / det
    y = (ca * rb - cb * ra) / det
    out: FloatArray = np.stack([x, y, phi], axis=1)[good]
    return out


def line_poses(z: FloatArray, lines: IntArray, ta: TargetArrays, step_m: float) -> FloatArray:
    """Poses (K, 3) from single lines matched to every target (each orientation): the heading
    Φ = θ'_t − θ_i and the distance n'_t·(X, Y) = ρ'_t − ρ_i from eq. 5.38, the position
    along the target sampled every ``step_m`` over its extent and 1 m beyond its ends."""
    rho_o, th_o, idx = _oriented(ta)
    li = np.repeat(lines, rho_o.shape[0])
    to = np.tile(np.arange(rho_o.shape[0]), lines.shape[0])
    c, s = np.cos(th_o[to]), np.sin(th_o[to])
    t1 = -s * ta.p1[idx[to], 0] + c * ta.p1[idx[to], 1]
    t2 = -s * ta.p2[idx[to], 0] + c * ta.p2[idx[to], 1]
    lo = np.minimum(t1, t2) - 1.0
    count = (np.floor((np.maximum(t1, t2) + 1.0 - lo) / step_m) + 1).astype(np.int64)
    rep = np.repeat(np.arange(li.shape[0]), count)
    first = np.cumsum(count) - count
    along = lo[rep] + step_m * (np.arange(rep.shape[0]) - first[rep])
    dist = rho_o[to[rep]] - z[li[rep], 0]
    x = dist * c[rep] - along * s[rep]
    y = dist * s[rep] + along * c[rep]
    phi = wrap_angles(th_o[to[rep]] - z[li[rep], 1])
    out: FloatArray = np.stack([x, y, phi], axis=1)
    return out


def _keys(poses: FloatArray) -> IntArray:
    """The 2 cm × 1° cell of each pose (K, 3) → (K, 3) integers."""
    out: IntArray = np.round(poses / np.array([0.02, 0.02, math.radians(1.0)])).astype(np.int64)
    return out


def _keys_in(poses: FloatArray, among: FloatArray) -> BoolArray:
    """(K,): whether pose k falls in the 2 cm × 1° cell of one of ``among``."""
    a, b = _keys(poses), _keys(among)
    out: BoolArray = np.any(np.all(a[:, None, :] == b[None, :, :], axis=2), axis=1)
    return out


def _driven(poses: FloatArray, moved: Pose2) -> FloatArray:
    """Poses (K, 3) ⊕ ``moved`` (the odometry motion in each pose's frame)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out: FloatArray = np.stack([
        poses[:, 0] + c * moved.x - s * moved.y,
        poses[:, 1] + s * moved.x + c * moved.y,
        wrap_angles(poses[:, 2] + moved.theta),
    ], axis=1)
    return out


@dataclass(frozen=True, slots=True)
class _Seen:
    """A line of an earlier cycle and the odometry pose of that cycle."""

    line: ExtractedLine
    odom: Pose2


def _moved(ln: ExtractedLine, rel: Pose2) -> tuple[float, float, FloatArray]:
    """(ρ, θ, ends (2, 2)) of a line of frame ``rel`` in the current frame."""
    line, _ = ln.line.to_world(rel)
    ends = rel.to_world(np.array([ln.p1, ln.p2], dtype=np.float64))
    return line.rho, line.theta, ends


def distinct(a: Pose2, b: Pose2, cfg: LocalizationConfig) -> bool:
    """Whether two poses are distinct places for the relocalisation: further apart than
    ``reloc_distinct_m`` in position or ``reloc_distinct_rad`` in heading."""
    return (
        math.hypot(a.x - b.x, a.y - b.y) > cfg.reloc_distinct_m
        or abs(float(wrap_angles(np.array([a.theta - b.theta]))[0])) > cfg.reloc_distinct_rad
    )


class Relocaliser:
    """Global localisation over cycles (module doc); one instance per relocalisation.

    The lines of the last ``reloc_window_cycles`` cycles are carried into the current robot
    frame by the odometry (a local scan: a few decimetres of driving, within the match
    tolerances even at 5 % and 3°/m drift), so hypotheses come from and are scored by the lines
    of several cycles at once, and a hypothesis found late is judged on the same evidence as
    one found early.
    """

    def __init__(
        self,
        cfg: LocalizationConfig,
        clearance_m: float = 0.2,
        *,
        ring: SensorRing | None = None,
        edge_db: float = -3.0,
        fire_offsets_s: FloatArray | None = None,
        environment: Environment | None = None,
    ) -> None:
        """``ring``: the sensor ring; with it the best poses by lines are also scored by the
        cycle's direct echoes against the simulation model of 7.2 (:meth:`step`'s
        ``ranges``). ``environment``: the map's walls with their reflectivities for that model
        (default: built from the targets, reflectivity 1)."""
        self.cfg = cfg
        self.clearance_m = clearance_m
        self._ring = ring
        self._fire = fire_offsets_s  # firing time of each sensor after the cycle start
        self._rad = Radiation.for_cone(0.5 * ring.cone, edge_db) if ring is not None else None
        self._given_env = environment
        self._env: tuple[int, Environment] | None = None
        self._seen: list[list[_Seen]] = []
        # (odometry, ranges, robot-frame velocity (vx, vy, ω)) of the window
        self._echoes: list[tuple[Pose2, FloatArray, FloatArray]] = []
        self._best: Pose2 | None = None  # the last cycle's best pose (current frame)
        # the last cycle's best distinct poses (current frame): hypotheses of this cycle too
        self._carry: FloatArray = np.zeros((0, 3))
        self._clear = 0  # cycles with the same best pose (not distinct) in which it was clear
        self._lead = 0.0  # the margins of those cycles, summed (each at most MARGIN_CAP ×)
        self._last_odom: Pose2 | None = None
        self.cycles = 0
        self.hypotheses = 0
        self.best: Pose2 | None = None
        # this cycle's figures, for diagnosis (tools/bench_relocalise.py --trace)
        self.trace: dict[str, object] = {}

    def step(
        self,
        odom: Pose2 | None,
        lines: Sequence[ExtractedLine],
        ta: TargetArrays,
        ranges: FloatArray | None = None,
        velocity: FloatArray | None = None,
    ) -> Relocalised | None:
        """One cycle: ``odom`` the cycle's odometry pose (None: not known, the robot taken to
        stand), ``lines`` the cycle's lines (robot frame), ``ta`` the map targets, ``ranges``
        the first direct echo of each sensor (m, NaN: none; :func:`direct_ranges`),
        ``velocity`` the robot-frame (vx, vy, ω) while the groups fired (None: standing)."""
        self.cycles += 1
        self.trace = {"cycle": self.cycles}
        zero = Pose2(0.0, 0.0, 0.0)
        last = self._last_odom
        if odom is None:
            odom = last if last is not None else zero
        moved = odom.relative_to(last) if last is not None else zero
        self._last_odom = odom
        if math.hypot(moved.x, moved.y) > self.cfg.max_odom_step_m:
            # an odometry reset, not motion (as the localizer takes it): nothing of the window
            # can be carried into this frame, start again
            self._seen, self._echoes, self._carry = [], [], np.zeros((0, 3))
            self._restart()
            self.trace["odom_reset"] = True
        if self._best is not None:  # driven on by the odometry
            self._best = self._best.compose(moved)
        self._carry = _driven(self._carry, moved)
        self._seen.append([_Seen(ln, odom) for ln in lines if not ln.pseudo])
        self._seen = self._seen[-self.cfg.reloc_window_cycles :]
        if ranges is not None:
            vel = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=np.float64)
            self._echoes = [*self._echoes, (odom, ranges, vel)][-self.cfg.reloc_echo_cycles :]
        local = [(s, odom.inverse().compose(s.odom)) for cyc in self._seen for s in cyc]
        n = len(local)
        if n < 2 or ta.size < 2:
            return None
        rows = [_moved(s.line, rel) for s, rel in local]
        z = np.array([[r[0], r[1]] for r in rows])
        ends = np.array([r[2] for r in rows])
        # this cycle's lines: by their place in the window (the last cycle's entries), not by
        # a zero relative pose, which odom⁻¹ ∘ odom misses by rounding (1e-18) in most cycles
        n_new = len(self._seen[-1])
        newest = np.arange(n) >= n - n_new
        self.trace["lines"] = n
        ii, jj = np.triu_indices(n, 1)
        sep = np.abs(wrap_angles(z[ii, 1] - z[jj, 1]))
        keep = (sep >= self.cfg.reloc_pair_angle_rad) & (
            sep <= math.pi - self.cfg.reloc_pair_angle_rad
        )
        ii, jj = ii[keep], jj[keep]
        length = np.hypot(*(ends[:, 1] - ends[:, 0]).T)
        poses = np.zeros((0, 3))
        if ii.size:
            if ii.size > MAX_PAIRS:  # the longest lines carry the pose best
                order = np.argsort(-(length[ii] + length[jj]) - 10.0 * (newest[ii] | newest[jj]))
                ii, jj = ii[order[:MAX_PAIRS]], jj[order[:MAX_PAIRS]]
            poses = pair_poses(z, (ii, jj), ta, self.cfg)
        # only parallel walls in view (driving along a wall), or no pair matching any two
        # targets (a pair with a ghost line: a wall seen beside a phantom of a corner): one
        # line fixes the heading and the distance to a target, the position along it is
        # sampled (module doc, 1)
        poses = self._distinct_free(poses, ta)
        single = poses.shape[0] == 0
        if single and (self.cfg.reloc_line_step_m <= 0.0 or ranges is None or self._ring is None):
            self._restart()
            self._carry = np.zeros((0, 3))
            return None
        if single:
            pick = np.argsort(-length - 10.0 * newest)[:MAX_SINGLE]
            poses = self._distinct_free(
                line_poses(z, pick.astype(np.int64), ta, self.cfg.reloc_line_step_m), ta
            )
        # the last cycle's best poses, driven on by the odometry, stay hypotheses: a pose
        # found from one line (or one pair) is still scored when this cycle's lines make
        # other hypotheses (module doc, 3)
        carried = np.zeros(0, dtype=np.int64)
        if self._carry.shape[0]:
            poses = self._distinct_free(np.concatenate([poses, self._carry]), ta)
            carried = np.flatnonzero(_keys_in(poses, self._carry))
        self.hypotheses = int(poses.shape[0])
        if poses.shape[0] == 0:
            self._restart()
            self._carry = np.zeros((0, 3))
            return None
        scored = [
            self._score(poses[k : k + CHUNK], z, ends, ta)
            for k in range(0, poses.shape[0], CHUNK)
        ]
        counts = np.concatenate([sc[0] for sc in scored])  # lines explained
        score = np.concatenate([sc[1] for sc in scored])  # minus targets missed
        line_score = score
        self.trace.update({"all_poses": poses, "all_line_score": score})
        unscored = -np.inf  # line score of the best distinct pose not scored by echoes
        if ranges is not None and self._ring is not None:
            n_top = self.cfg.reloc_echo_hypotheses
            w, margin = self.cfg.reloc_echo_weight, self.cfg.reloc_margin
            if single:
                # the plateau of look-alike places along a wall: every distinct pose within
                # the margin by lines is echo-scored (up to MAX_PLATEAU of them)
                ranked = self._top(poses, score, MAX_PLATEAU + 1)
                level = float(score[ranked[0]]) - margin
                n_top = min(max(n_top, int(np.sum(score[ranked] >= level))), MAX_PLATEAU)
            else:
                ranked = self._top(poses, score, n_top + 1)
            top = ranked[:n_top]
            # the carried poses are scored by the echoes whatever their line score: the echoes
            # chose them in the last cycle
            top = np.concatenate([top, carried[~np.isin(carried, top)]])
            back = [(e_odom.relative_to(odom), rng, vel) for e_odom, rng, vel in self._echoes]
            echo = self._echo_score(poses[top], back, ta)
            if single:
                # the samples along a wall differ only in their echoes, and _top kept one per
                # reloc_distinct_m: score the nearest neighbours of the REFINE_TOP best too (a
                # place 0.1 m along the wall from the true one loses its echoes across, and
                # the mirror place would win against it)
                order = np.argsort(-(score[top] + w * echo), kind="stable")[:REFINE_TOP]
                for k0 in top[order].tolist():
                    gap = np.hypot(poses[:, 0] - poses[k0, 0], poses[:, 1] - poses[k0, 1])
                    near = np.flatnonzero(
                        (gap <= self.cfg.reloc_distinct_m)
                        & (np.abs(wrap_angles(poses[:, 2] - poses[k0, 2])) <= ANGLE_NEAR_RAD)
                        & (score >= score[k0] - 1.0)
                    )
                    near = near[~np.isin(near, top)]
                    near = near[np.argsort(gap[near], kind="stable")[:MAX_NEAR]]
                    top = np.concatenate([top, near])
                    echo = np.concatenate([echo, self._echo_score(poses[near], back, ta)])
                # the plateau is the margin below the line score of the pose the echoes chose
                # (it may trail the best by lines): score the rest of it too
                while True:
                    chosen = float(score[top[int(np.argmax(score[top] + w * echo))]])
                    need = min(int(np.sum(score[ranked] >= chosen - margin)), MAX_PLATEAU)
                    if need <= n_top:
                        break
                    more = ranked[n_top:need]
                    more = more[~np.isin(more, top)]
                    top = np.concatenate([top, more])
                    echo = np.concatenate([echo, self._echo_score(poses[more], back, ta)])
                    n_top = need
                if ranked.shape[0] > n_top:
                    unscored = float(score[ranked[n_top]])
            poses, counts = poses[top], counts[top]
            line_score = score[top]
            score = line_score + self.cfg.reloc_echo_weight * echo
        k_best = int(np.argmax(score))
        self._carry = poses[self._top(poses, score, self.cfg.reloc_echo_hypotheses)]
        best = poses[k_best]
        bp = Pose2(float(best[0]), float(best[1]), float(best[2]))
        self.best = bp
        dist = np.hypot(poses[:, 0] - best[0], poses[:, 1] - best[1])
        dth = np.abs(wrap_angles(poses[:, 2] - best[2]))
        rival = (dist > self.cfg.reloc_distinct_m) | (dth > self.cfg.reloc_distinct_rad)
        rival_s = float(score[rival].max(initial=-np.inf))
        cfg = self.cfg
        lines_n = int(counts[k_best])
        ok = self._accounted(best, z, ends, ta)
        accounted = int(ok.sum())
        # a cycle counts only with lines of its own, at least one and 1 − miss share of them
        # (rounded down) explained: the window's older lines are placed by the odometry, and
        # a robot carried without it (a kidnap while relocalising) leaves them where it was —
        # a pose that explains them but nothing seen now is not confirmed by this cycle
        accounted_new = int(ok[newest].sum())
        margin = float(score[k_best]) - rival_s
        clear = (
            lines_n >= cfg.reloc_min_lines
            and accounted >= (1.0 - cfg.reloc_miss_share) * n
            and accounted_new >= max(1, math.floor((1.0 - cfg.reloc_miss_share) * n_new))
            and margin >= MARGIN_FLOOR * cfg.reloc_margin
        )
        if single:
            # along a wall the lines leave many places alike: every place within the margin
            # by lines must have been scored by the echoes
            clear = clear and unscored < float(line_score[k_best]) - cfg.reloc_margin
        # the same best pose (driven on by the odometry) cycle after cycle, its margins summed
        # over the cycles it was clear in; a cycle where it stays best but is not clear keeps
        # it, without counting: a distinct best pose (or no hypothesis) starts again
        restart = self._best is None or distinct(self._best, bp, cfg)
        if restart:
            self._restart()
        self._best = bp
        if clear:
            self._clear += 1
            self._lead += min(margin, MARGIN_CAP * cfg.reloc_margin)
        self.trace.update({
            "poses": poses, "score": score, "line_score": line_score, "counts": counts,
            "best": bp, "single": single, "hyp": self.hypotheses, "explained": lines_n,
            "accounted": accounted, "accounted_newest": f"{accounted_new}/{n_new}",
            "restart": restart,
            "margin": round(margin, 2), "lead": round(self._lead, 2),
            "unscored_gap": round(float(line_score[k_best]) - unscored, 2),
            "clear": clear, "count": self._clear,
        })
        if rival.any():
            k_r = int(np.flatnonzero(rival)[int(np.argmax(score[rival]))])
            self.trace.update({
                "rival_m": round(float(dist[k_r]), 2),
                "rival_deg": round(math.degrees(float(dth[k_r])), 1),
                "rival_line_gap": round(float(line_score[k_best] - line_score[k_r]), 2),
            })
        if (self._clear < cfg.reloc_confirm_cycles
                or self._lead < cfg.reloc_confirm_cycles * cfg.reloc_margin):
            return None
        return self._refine(bp, [s.line for s in self._seen[-1]],
                            ta, len(poses))

    def _restart(self) -> None:
        """No best pose: the confirmation starts again."""
        self._best, self._clear, self._lead = None, 0, 0.0

    def _distinct_free(self, poses: FloatArray, ta: TargetArrays) -> FloatArray:
        """One pose per 2 cm × 1° (many pairs give the same pose), the free ones only."""
        if poses.shape[0] == 0:
            return poses
        key = _keys(poses)
        _, first = np.unique(key, axis=0, return_index=True)
        poses = poses[np.sort(first)]
        out: FloatArray = poses[free_poses(poses[:, :2], ta, self.clearance_m)]
        return out

    def _score(
        self, poses: FloatArray, z: FloatArray, ends: FloatArray, ta: TargetArrays
    ) -> tuple[NDArray[np.int64], FloatArray]:
        """Lines explained; and the same minus ``reloc_miss_weight`` per target the pose
        cannot miss that explains none of them."""
        lines_ok, targets_ok = explained(
            poses, z, ends, ta, self.cfg.reloc_rho_tol_m, self.cfg.reloc_angle_tol_rad
        )
        exp = expected(poses, ta, self.cfg.reloc_expect_m, 0.15)
        missing = (exp & ~targets_ok).sum(axis=1)
        count = lines_ok.sum(axis=1)
        return count, count - self.cfg.reloc_miss_weight * missing

    def _accounted(
        self, pose: FloatArray, z: FloatArray, ends: FloatArray, ta: TargetArrays
    ) -> BoolArray:
        """(N,): lines at ``pose`` (3,) explained by a target or the phantoms of a corner
        (:func:`corner_lines`): what the lines leave unexplained (``reloc_miss_share``)."""
        p = pose[None, :]
        tol_r, tol_a = self.cfg.reloc_rho_tol_m, self.cfg.reloc_angle_tol_rad
        lines_ok, _ = explained(p, z, ends, ta, tol_r, tol_a)
        ok: BoolArray = (lines_ok | corner_lines(p, z, self._environment(ta), tol_r, tol_a))[0]
        return ok

    def _top(self, poses: FloatArray, score: FloatArray, limit: int) -> NDArray[np.int64]:
        """Indices of the ``limit`` best distinct poses (greedy): best first, each taken
        when no pose taken before lies within ``reloc_distinct_m`` and ``reloc_distinct_rad``
        of it — each pose taken rules out its look-alikes among the rest at once."""
        order = np.argsort(-score, kind="stable")
        ranked = poses[order]
        n = order.shape[0]
        alive = np.ones(n, dtype=np.bool_)
        # look-alikes lie in the 3 × 3 cells of reloc_distinct_m around a pose
        step = self.cfg.reloc_distinct_m
        cell = np.floor(ranked[:, :2] / step).astype(np.int64)
        by_cell = np.lexsort((np.arange(n), cell[:, 1], cell[:, 0]))
        keys, first = np.unique(cell[by_cell], axis=0, return_index=True)
        bounds = np.append(first, n)
        members = {(int(a), int(b)): by_cell[bounds[j] : bounds[j + 1]]
                   for j, (a, b) in enumerate(keys.tolist())}
        empty = np.zeros(0, dtype=np.int64)
        out: list[int] = []
        i = 0
        while len(out) < limit and i < n:
            i += int(np.argmax(alive[i:]))
            if not alive[i]:
                break
            out.append(int(order[i]))
            cx, cy = int(cell[i, 0]), int(cell[i, 1])
            near = np.concatenate([members.get((cx + a, cy + b), empty)
                                   for a in (-1, 0, 1) for b in (-1, 0, 1)])
            near = near[near > i]
            alike = (np.hypot(ranked[near, 0] - ranked[i, 0], ranked[near, 1] - ranked[i, 1])
                     <= step) & (
                np.abs(wrap_angles(ranked[near, 2] - ranked[i, 2])) <= self.cfg.reloc_distinct_rad
            )
            alive[near[alike]] = False
            i += 1
        return np.array(out, dtype=np.int64)

    def _environment(self, ta: TargetArrays) -> Environment:
        if self._given_env is not None:
            return self._given_env
        key = hash((ta.p1.tobytes(), ta.p2.tobytes()))
        if self._env is None or self._env[0] != key:
            segs = [((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))
                    for a, b in zip(ta.p1, ta.p2, strict=True)]
            self._env = (key, Environment.from_segments(segs))
        return self._env[1]

    def _echo_score(
        self,
        poses: FloatArray,
        window: Sequence[tuple[Pose2, FloatArray, FloatArray]],
        ta: TargetArrays,
    ) -> FloatArray:
        """Mean over the window's cycles of Σ over the sensors of f(d − d_sim) − 1,
        f(x) = exp(−(x/α)²) (7.3, α = 0.1 m): d the measured first direct echo, d_sim the
        shortest detectable distance of the simulation model (7.2) at the pose moved back by
        the odometry to that cycle and on by the velocity to each sensor's firing time
        (``window``: (motion to that cycle, ranges, velocity)); no echo counts as
        ``range_max``, as 7.3 draws it."""
        ring = self._ring
        assert ring is not None
        env = self._environment(ta)
        fire = self._fire if self._fire is not None else np.zeros(ring.count)
        out = np.zeros(poses.shape[0])
        for rel, ranges, vel in window:
            for k, p in enumerate(poses):
                at = Pose2(float(p[0]), float(p[1]), float(p[2])).compose(rel)
                f = echo_agreement(ring, env, at, ranges, fire, vel, self._rad)
                out[k] += float(np.sum(f - 1.0))
        return out / max(len(window), 1)


    def _refine(
        self, pose: Pose2, lines: Sequence[ExtractedLine], ta: TargetArrays, k: int
    ) -> Relocalised:
        """The confirmed pose updated with this cycle's matches (5.47–5.49) from a prior as
        wide as the tolerances."""
        std = np.array([self.cfg.reloc_rho_tol_m, self.cfg.reloc_rho_tol_m,
                        self.cfg.reloc_angle_tol_rad]) / 2.0
        ekf = PoseEKF(pose.as_array(), np.diag(std**2), self.cfg.eig_floor)
        ms = jointly_compatible(match_lines(lines, ta, pose, ekf.p, self.cfg), ekf.p, self.cfg)
        if ms:
            z, zp, h, r = stack(ms)
            ekf.update(z, zp, h, r, residual)
        x = ekf.x
        return Relocalised(Pose2(float(x[0]), float(x[1]), float(x[2])), ekf.p.copy(),
                           self.cycles, k)


def direct_ranges(ring: SensorRing, tx: NDArray[np.int64], rx: NDArray[np.int64],
                  tof_us: FloatArray) -> FloatArray:
    """The first direct echo of each sensor (m; NaN when none) from a cycle's path records:
    d = c·t/2 (2.1.2)."""
    out = np.full(ring.count, np.nan)
    direct = (tx == rx) & (tx >= 0) & (tx < ring.count)
    first = tof_us[:, 0] if tof_us.ndim == 2 else tof_us
    out[tx[direct]] = first[direct] * 1e-6 * ring.speed_of_sound / 2.0
    return out


def echo_agreement(
    ring: SensorRing,
    env: Environment,
    pose: Pose2,
    ranges: FloatArray,
    fire_offsets_s: FloatArray,
    velocity: FloatArray,
    radiation: Radiation | None = None,
) -> FloatArray:
    """Per sensor f(d − d_sim), f(x) = exp(−(x/α)²), α = 0.1 m (7.3): ``ranges`` d the
    measured first direct echoes (NaN: none, taken as ``range_max`` as 7.3 draws it), d_sim
    the shortest detectable distance of the simulation model (7.2) with the robot at
    ``pose`` moved on by ``velocity`` (robot frame vx, vy, ω) to each sensor's firing time.
    ``ring`` is a ring of direct paths only (``neighbors = 0``)."""
    step = fire_offsets_s[:, None] * velocity[None, :]  # (N, 3) motion to each firing
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    per_sensor = np.stack([
        pose.x + c * step[:, 0] - s * step[:, 1],
        pose.y + s * step[:, 0] + c * step[:, 1],
        pose.theta + step[:, 2],
    ], axis=1)
    direct = ring.paths.tx == ring.paths.rx
    sim = shortest_distances(
        ring, simulate_echoes(ring, env, per_sensor, radiation=radiation), fill=ring.range_max
    )[direct]
    d = np.where(np.isfinite(ranges), ranges, ring.range_max)
    out: FloatArray = np.exp(-np.square((d - sim) / ECHO_ALPHA_M))
    return out
