"""Coupled SLAM: the pose and the map targets in one state (dissertation 5.4, eq. 5.51–5.52).

The system state is x_s = [x_r, c, t_1, …, t_n] with the robot pose x_r = (X, Y, Φ), the
odometry calibration c (:class:`~sonard.localization.localizer.Localizer`, empty when off)
and the world-frame target lines t_i = (ρ_i, θ_i); P_s keeps every robot–target and
target–target cross-covariance (5.52). Re-observing a target therefore also corrects the
targets that were placed from the same, drifted poses: when the robot comes back to a known
wall, the walls it mapped on the way move with the pose (loop closing). The decoupled
strategy of 5.4 drops those cross-covariances and never moves a target once placed
(:mod:`sonard.mapping`).

Each cycle (:meth:`CoupledSlam.step`):

1. prediction of the pose block from the calibrated odometry (5.41–5.43); P_rt ← F P_rt;
2. matching of the extracted lines with the targets (5.3.1 gates with the marginal target
   covariances), then per match the full Jacobian H = [∂h/∂x_r, 0 … ∂h/∂t_i … 0] with
   ∂h/∂t_i = [[σ, σ(X sin θ_i − Y cos θ_i)], [0, 1]] (5.38–5.40 differentiated by the target),
   the Mahalanobis gate and the joint compatibility test with the full S = H P_s Hᵀ + R;
3. the stacked update of the whole state (Joseph form, 5.47–5.49);
4. lines that matched no target go to a pool of *candidates*, merged there by Song & Tang's
   ``similar`` and Kalman ``merge`` in the world frame (as the decoupled map does); a candidate
   seen ``promote_observations`` times that is not a corner phantom becomes a target: the
   state is augmented from this cycle's line z at the pose, t = g(x_r, z),
   P_tt = G_r P_rr G_rᵀ + G_z R G_zᵀ, P_t· = G_r P_r· (6.2 with the cross terms kept);
5. every ``consolidate_period_s``: two targets on the same wall (``similar``, and their
   difference within the χ² gate of its full covariance P_ii + P_jj − P_ij − P_ji) are fused
   by the constraint t_i − t_j = 0 and one of them removed; corner phantoms are removed.

A target's extent (its end points along the line) is not part of the state: the observed
end points are kept in the world frame and projected onto the current line (6.4.1, with
``extent_stray_m``).

Bounded cost (docs/mapping.md, *Bounded cost*): only the targets near the robot are in the
state. Before matching, targets further than ``active_radius_m`` + ``active_hysteresis_m``
(or beyond the ``max_landmarks`` nearest) are marginalised out into the *stored map* with
their marginal covariance; stored targets within ``active_radius_m`` come back into the
state with that covariance and no correlation with the pose or the other targets. The map
(``map_lines``, ``targets``, ``to_line_map``) is the active and the stored targets together.
"""

from __future__ import annotations

import math
import operator
from collections import deque
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from sonard.config.localization import LocalizationConfig
from sonard.config.mapping import MappingConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle, wrap_angles
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.landmarks.bookkeeping import (
    Geometry,
    Landmark,
    StoredTarget,
    concat,
    geometry_of,
    normals,
    parallel_mask,
    segment_distances,
    similar_mask,
)
from sonard.landmarks.corners import (
    CornerRule,
    WallArrays,
    corner_phantoms_among,
    is_corner_phantom_among,
    seen_through_wall,
)
from sonard.landmarks.linalg import solve
from sonard.landmarks.segments import (
    EXT_KEEP,
    MapLine,
    extent,
    merge_into,
    outermost,
    outermost_extent,
    robust_extent,
    similar,
)
from sonard.landmarks.transform import jacobian_to_world_wrt_pose, segments_to_world_rows
from sonard.landmarks.types import MapTarget
from sonard.localization.ekf import PoseEKF
from sonard.localization.localizer import Localizer
from sonard.localization.matching import Match, jointly_compatible, match_lines
from sonard.localization.measurement import TargetArrays
from sonard.localization.plant import (
    holonomic_control_jacobian,
    holonomic_f,
    holonomic_jacobian,
    holonomic_noise,
)
from sonard.localization.scanmatch import Reference, align, fuse_motion
from sonard.localization.types import PoseEstimate
from sonard.maps.model import LineMap

try:  # the compiled explore loop (sonard/extraction/_laserc.c, built by setup.py; optional)
    from sonard.extraction import _laserc
except ImportError:  # pragma: no cover - no compiler: the numpy reference runs
    _laserc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]
_CONSTRAINT_VAR = 1e-10  # variance of the "same wall" constraint t_i − t_j = 0


def _positive_definite(c: FloatArray) -> bool:
    return bool(c[0, 0] > 0.0 and c[0, 0] * c[1, 1] - c[0, 1] * c[1, 0] > 0.0)


def target_jacobian(target: Line, at: Pose2) -> FloatArray:
    """∂(ρ̂, θ̂)/∂(ρ_t, θ_t) of the robot-frame prediction of a target seen from ``at``.

    From 5.38–5.40: ρ̂ = σ(ρ_t − X cos θ_t − Y sin θ_t), θ̂ = θ_t − Φ (+π when σ < 0), so
    ∂ρ̂/∂ρ_t = σ, ∂ρ̂/∂θ_t = σ(X sin θ_t − Y cos θ_t), ∂θ̂/∂θ_t = 1.
    """
    c, s = math.cos(target.theta), math.sin(target.theta)
    sign = -1.0 if target.rho - at.x * c - at.y * s < 0.0 else 1.0
    return np.array([[sign, sign * (at.x * s - at.y * c)], [0.0, 1.0]])


def world_line_jacobians(line_r: Line, at: Pose2) -> tuple[Line, FloatArray, FloatArray]:
    """World line of a robot-frame line seen from ``at``, ∂/∂pose (2×3) and ∂/∂line (2×2)."""
    line_w, _ = line_r.to_world(at)
    tw = line_r.theta + at.theta
    g_z = np.array([[1.0, -at.x * math.sin(tw) + at.y * math.cos(tw)], [0.0, 1.0]])
    if line_r.rho + at.x * math.cos(tw) + at.y * math.sin(tw) < 0.0:
        g_z[0] = -g_z[0]
    return line_w, jacobian_to_world_wrt_pose(line_r, at), g_z


def _geometry_of_stored(stored: Sequence[StoredTarget]) -> Geometry:
    """:func:`geometry_of` the stored targets' lines (their ρ, θ and projected extents)."""
    return (np.array([st.rho for st in stored], dtype=np.float64),
            np.array([st.theta for st in stored], dtype=np.float64),
            np.array([st.seg for st in stored], dtype=np.float64).reshape(-1, 2, 2))


def _take(g: Geometry, idx: NDArray[np.intp]) -> Geometry:
    return g[0][idx], g[1][idx], g[2][idx]


# a line of :meth:`CoupledSlam._explore_pass`: its index, measurement pose, world line,
# world covariance, world end points and robot-frame covariance
_Item = tuple[int, Pose2, Line, FloatArray, FloatArray, FloatArray]
_ITEM_W, _WALL_W, _POOL_W = 10, 10, 11  # the row widths of _laserc.explore's arrays


def _wall_rows(rho: FloatArray, theta: FloatArray, seg: FloatArray,
               cov: FloatArray) -> FloatArray:
    """Walls as ``_laserc.explore``'s rows: ρ, θ, the two end points, the covariance."""
    n = rho.shape[0]
    return np.concatenate([rho[:, None], theta[:, None], seg.reshape(n, 4),
                           cov.reshape(n, 4)], axis=1)


def _wall_geometry(rows: FloatArray) -> Geometry:
    """(ρ, θ, end points) of wall rows (:func:`_wall_rows`)."""
    return (rows[:, 0].copy(), rows[:, 1].copy(),
            np.ascontiguousarray(rows[:, 2:6]).reshape(-1, 2, 2))


class _ActiveView:
    """The targets in the state as arrays (ρ, θ, marginal covariance, segment), with their
    :class:`MapLine` records built only when asked for; valid while the targets' part of the
    state (``key``) and the landmark records (``marks``, by identity) stay the same."""

    __slots__ = ("key_x", "key_c", "marks", "rho", "theta", "cov", "seg", "_lines", "_ta")

    def __init__(self, key_x: bytes, key_c: bytes, marks: tuple[Landmark, ...],
                 t: FloatArray, cov: FloatArray, seg: FloatArray) -> None:
        self.key_x, self.key_c, self.marks = key_x, key_c, marks
        self.rho = t[:, 0].copy()
        self.theta = t[:, 1].copy()
        self.cov, self.seg = cov, seg
        self._lines: list[MapLine | None] = [None] * len(marks)
        self._ta: TargetArrays | None = None

    @property
    def size(self) -> int:
        return len(self.marks)

    def geometry(self) -> Geometry:
        """(ρ, θ, segments) as :func:`geometry_of` gives them for :meth:`lines`."""
        return self.rho, self.theta, self.seg

    def line(self, k: int) -> MapLine:
        m = self._lines[k]
        if m is None:
            lm, sg = self.marks[k], self.seg[k]
            m = MapLine(
                id=lm.id, rho=float(self.rho[k]), theta=float(self.theta[k]), cov=self.cov[k],
                p1=(float(sg[0, 0]), float(sg[0, 1])), p2=(float(sg[1, 0]), float(sg[1, 1])),
                observations=lm.observations, methods=lm.methods, first_t=lm.first_t,
                last_t=lm.last_t, ext=lm.ends,
            )
            self._lines[k] = m
        return m

    def lines(self) -> list[MapLine]:
        return [self.line(k) for k in range(len(self.marks))]

    def target_arrays(self) -> TargetArrays:
        """:meth:`TargetArrays.from_targets` of the targets (as_target of :meth:`lines`)."""
        if self._ta is None:
            self._ta = TargetArrays.from_arrays(self.rho, self.theta, self.seg[:, 0].copy(),
                                                self.seg[:, 1].copy(), self.cov.copy())
        return self._ta


class CoupledSlam(Localizer):
    """Pose and line map in one EKF (module docstring); pure, one instance per robot."""

    # new targets of one pass checked once at its end (:meth:`_explore`; False: after each,
    # the same result)
    defer_target_checks = True
    # the loop of the explore pass compiled (_laserc.explore) when the kernel is built
    # (False: the numpy reference, :meth:`_explore_numpy`)
    compiled_explore = True

    def __init__(
        self,
        cfg: LocalizationConfig,
        mapping: MappingConfig | None = None,
        *,
        ring: SensorRing | None = None,
        fire_offsets_s: Sequence[float] | None = None,
    ) -> None:
        super().__init__(cfg, None, ring=ring, fire_offsets_s=fire_offsets_s)
        self.mapping = mapping or MappingConfig()
        self._marks: list[Landmark] = []  # the targets in the state, in state order
        self._stored: list[StoredTarget] = []  # the targets marginalised out (far away)
        self._stored_geo: Geometry | None = None  # their lines (ρ, θ, segments), cached
        # the published stored targets as MapTarget (the fault assessment asks every cycle;
        # a map of a thousand segments is rebuilt only when the stored map changes)
        self._stored_pub: list[MapTarget] | None = None
        # by the stored record's identity (held, so the identity is not reused), while stored
        self._pub_of: dict[int, tuple[StoredTarget, MapTarget]] = {}
        # the targets in the state as arrays and lines, cached until they change
        self._view: _ActiveView | None = None
        self._pool: list[MapLine] = []
        self._item_rows = np.zeros((0, _ITEM_W))  # the explore pass's lines as kernel rows
        # the pool's arrays as the last compiled explore pass left them (_pool_arrays)
        self._pool_cache: tuple[list[MapLine], dict[int, int], FloatArray, FloatArray,
                                NDArray[np.int64]] | None = None
        self._next_id = 0
        self._last_maintain: float | None = None
        self.revision = 0  # bumps whenever the map changes
        # scan matching (docs/real-data.md): this cycle's laser segments (robot frame), those
        # of the last scans placed in the scan matcher's own frame (world-like, drifting), the
        # last scan's pose in that frame and this cycle's (None: not aligned this cycle)
        self._scan_now: FloatArray | None = None
        self._scan_hist: deque[FloatArray] = deque(maxlen=cfg.scan_match.history_scans)
        self._chain: FloatArray | None = None
        self._chain_now: FloatArray | None = None
        self.scan_matched = 0  # cycles whose motion prior came from scan matching
        self.reset(Pose2(*cfg.initial_pose))  # no targets yet: the start pose is the map frame

    def _calibrated_noise_scale(self) -> float:
        # the map's frame is unobservable: a filter that trusts the calibrated odometry less
        # lets the whole map turn with the heading (docs/localization.md, SLAM)
        return self.cfg.slam_calibrated_noise_scale

    # ------------------------------------------------------------------ state views

    @property
    def state_size(self) -> int:
        return int(self._ekf.x.shape[0])

    def __len__(self) -> int:
        """Targets in the map: in the state and stored."""
        return len(self._marks) + len(self._stored)

    @property
    def active_count(self) -> int:
        """Targets in the filter's state."""
        return len(self._marks)

    def _line(self, k: int) -> Line:
        x = self._ekf.x
        i = self._o + 2 * k
        return Line(float(x[i]), float(x[i + 1]))

    def _chosen(self, line: Line, ends: FloatArray) -> FloatArray:
        return np.array(robust_extent(line, ends, self.mapping.extent_stray_m))

    def map_lines(self) -> list[MapLine]:
        """All targets, in the state and stored, as map segments (marginal covariance,
        robust extent)."""
        return self._active_lines() + [st.line for st in self._stored]

    def _active_lines(self) -> list[MapLine]:
        """The targets in the state as map segments (cached until the state changes)."""
        return self._active().lines()

    def _active(self) -> _ActiveView:
        """The targets in the state as arrays and lines: the cached view while the targets'
        part of the state (x[o:], their marginal covariances) and the landmarks are the same;
        when only targets were appended (a new target), the rows before them are kept."""
        o, n = self._o, len(self._marks)
        x, p = self._ekf.x, self._ekf.p
        d = p[o:, o:]  # its 2×2 diagonal blocks: the targets' marginal covariances
        cov = np.ascontiguousarray(as_strided(
            d, shape=(n, 2, 2), strides=(2 * (d.strides[0] + d.strides[1]), *d.strides),
            writeable=False))
        key_x, key_c = x[o:].tobytes(), cov.tobytes()
        v = self._view
        if v is not None and v.key_x == key_x and v.key_c == key_c and len(v.marks) == n and all(
                map(operator.is_, v.marks, self._marks)):
            return v
        first = 0
        if v is not None and 0 < len(v.marks) <= n:
            k = len(v.marks)
            if (key_x[: 16 * k] == v.key_x and key_c[: 32 * k] == v.key_c
                    and all(map(operator.is_, v.marks, self._marks))):
                first = k
        t = x[o:].reshape(n, 2)
        seg = self._segments(t[first:], self._marks[first:])
        if first:
            assert v is not None
            seg = np.concatenate([v.seg, seg])
        nv = _ActiveView(key_x, key_c, tuple(self._marks), t, cov, seg)
        if first:
            assert v is not None
            nv._lines[:first] = v._lines
        self._view = nv
        return nv

    @staticmethod
    def _segments(t: FloatArray, marks: Sequence[Landmark]) -> FloatArray:
        """The chosen end points of ``marks`` projected onto their current lines ``t`` (n, 2)
        (which move every update; which end points are strays hardly changes with it, so
        they are chosen only when the end points change, in _chosen): (n, 2, 2)."""
        n = t.shape[0]
        if n == 0:
            return np.zeros((0, 2, 2))
        c, s = np.cos(t[:, 1]), np.sin(t[:, 1])
        chosen = np.stack([lm.extent for lm in marks])  # (n, 2, 2)
        u = -chosen[..., 0] * s[:, None] + chosen[..., 1] * c[:, None]  # along each line
        px = t[:, 0, None] * c[:, None] - u * s[:, None]
        py = t[:, 0, None] * s[:, None] + u * c[:, None]
        return np.stack([px, py], axis=-1)

    def published(self) -> list[MapLine]:
        """Targets at least ``min_length_m`` long (every target was seen often enough)."""
        return [m for m in self.map_lines() if m.length >= self.mapping.min_length_m]

    def targets(self) -> list[MapTarget]:
        """The published targets (:meth:`published`) as localizer targets."""
        if self._stored_pub is None:
            have = self._pub_of
            pub: dict[int, tuple[StoredTarget, MapTarget]] = {}
            for st in self._stored:
                e = have.get(id(st))
                pub[id(st)] = e if e is not None and e[0] is st else (st, st.line.as_target())
            self._pub_of = pub
            self._stored_pub = [pub[id(st)][1] for st in self._stored
                                if st.line.length >= self.mapping.min_length_m]
        active = [m.as_target() for m in self._active_lines()
                  if m.length >= self.mapping.min_length_m]
        return active + self._stored_pub

    def to_line_map(self) -> LineMap:
        """The map (round-trips through the map file, readable back as a prior map)."""
        return LineMap(tuple(m.as_segment() for m in self.published()))

    # ------------------------------------------------------------------ filter

    def reset(self, pose: Pose2, cov: FloatArray | None = None) -> None:
        """Restart the pose at ``pose``; the targets stay, uncorrelated with the new pose.

        With no targets yet the pose *defines* the map frame: its covariance is then zero
        (``initial_std`` would only add a common uncertainty to every target, which makes the
        gates loose and is never observable).
        """
        if cov is None and not self._marks and not self._stored:
            cov = np.zeros((3, 3))
        super().reset(pose, cov)
        self._scan_hist.clear()  # a new start: no motion to the reference scans is known
        self._chain = None

    def step(
        self,
        t: float,
        odom: Pose2 | None,
        lines: Sequence[ExtractedLine],
        targets: Sequence[MapTarget] | None = None,
    ) -> PoseEstimate:
        """One cycle: prediction, matching, update of pose and map, new candidates and targets.

        ``targets`` is ignored: the targets are the filter's own.
        """
        self._scan_now = self._scan_segments(lines)
        self._chain_now = None
        first = self._last_t is None
        lines = self._begin(t, odom, lines)
        if first:
            self._held = True  # the first cycle has no motion: nothing was dead reckoned
        self._window()
        shifts = self.measurement_shifts(lines)
        matches = self._match(lines, shifts)
        estimate = self._conclude(t, matches, bool(self._marks), lines)
        self._normalize()
        apart: set[int] = set()
        if matches:
            apart = self._observed(lines, shifts, matches, t)
        if not estimate.lost:
            taken = {m.line_index for m in matches} - apart
            self._explore(lines, shifts, taken, t)
        period = self.mapping.consolidate_period_s
        if self._last_maintain is None:
            self._last_maintain = t
        elif period > 0.0 and t - self._last_maintain >= period:  # 0: only when called
            self.consolidate(t)  # a fusion of two targets also moves the pose
            estimate = replace(estimate, pose=self.pose, cov=self.cov)
        self._keep_scan()
        return estimate

    # ------------------------------------------------------------------ scan matching

    def _scan_segments(self, lines: Sequence[ExtractedLine]) -> FloatArray | None:
        """The laser segments (robot frame, (n, 2, 2)) of a cycle when scan matching is on
        (``scan_match.mode`` auto and the cycle has laser lines), else ``None``."""
        if self.cfg.scan_match.mode == "off":
            return None
        seg = [(ln.p1, ln.p2) for ln in lines if ln.method == "laser" and not ln.pseudo]
        if not seg:
            return None
        return np.asarray(seg, dtype=np.float64).reshape(-1, 2, 2)

    def _keep_scan(self) -> None:
        """This cycle's scan into the reference, at its pose in the scan matcher's frame: the
        aligned pose, else the last one moved by the odometry; without either (the first
        scan, no odometry, a reset) the reference restarts with this scan alone."""
        seg = self._scan_now
        if seg is None:
            return
        x = self._chain_now
        if x is None or self._chain is None:
            self._scan_hist.clear()
            x = self._ekf.x[:3].copy()
        c, s = math.cos(float(x[2])), math.sin(float(x[2]))
        self._scan_hist.append(seg @ np.array([[c, s], [-s, c]]) + x[:2])
        self._chain = x

    def _predict_motion(self, u: FloatArray) -> FloatArray:
        """The odometry prediction, or with a laser scan and reference scans the motion of
        the odometry and of the scan alignment fused by information (scanmatch.py).

        The scan is aligned to the last ``history_scans`` scans placed in the scan matcher's
        own frame (a chain of alignments: the filter's updates do not disturb it), from the
        last scan's pose there moved by the odometry; the aligned motion is the pose found
        relative to the last scan's, with the alignment's covariance; the odometry's is the
        plant noise of the raw odometry (the calibration is left out of such a step: the
        scan measures the motion the calibration would correct)."""
        seg, prev = self._scan_now, self._chain
        if seg is None or prev is None or not self._scan_hist:
            return super()._predict_motion(u)
        o = self._o
        x3 = self._ekf.x[:3].copy()
        u_o = np.asarray(u, dtype=np.float64)
        ref = Reference(np.concatenate(list(self._scan_hist)), self.cfg.scan_match.spacing_m)
        guess = holonomic_f(prev, u_o)
        found = align(seg, ref, guess, self.cfg.scan_match)
        if found is None:
            self._chain_now = guess
            return super()._predict_motion(u)
        self._chain_now = found.pose
        g0 = holonomic_control_jacobian(prev, u_o)  # the last scan's frame in the chain
        rel = Pose2(*found.pose).relative_to(Pose2(*prev))
        u_s = np.array([rel.x, rel.y, rel.theta])
        q_s = g0.T @ found.cov @ g0
        # the odometry with its full (uncalibrated) noise: the scan measures what the
        # calibration would correct, and the calibration stays out of this step
        u_f, q_f, _ = fuse_motion(u_o, holonomic_noise(u_o, self.cfg), u_s, q_s)
        g = holonomic_control_jacobian(x3, u_f)
        a = np.eye(o)
        a[:3, :3] = holonomic_jacobian(x3, u_f)
        q = np.zeros((o, o))
        q[:3, :3] = g @ q_f @ g.T
        self._ekf.predict(np.concatenate([holonomic_f(x3, u_f), self._ekf.x[3:o]]), a,
                          0.5 * (q + q.T))
        self.scan_matched += 1
        self._held = True  # the lost test: this motion was measured, not dead reckoned
        return u_f

    def _match(self, lines: Sequence[ExtractedLine], shifts: Sequence[Pose2]) -> list[Match]:
        """Gated matches with full-state Jacobians and R = the line's covariance only."""
        n = len(self._marks)
        if n == 0 or not lines:
            return []
        ta = self._active().target_arrays()
        pose = self.pose
        cand = match_lines(lines, ta, pose, self._ekf.p[:3, :3], self.cfg, shifts)
        x, p, dim = self._ekf.x, self._ekf.p, self.state_size
        out = []
        for m in cand:
            j = m.target_index
            at = pose.compose(shifts[m.line_index])
            it = self._o + 2 * j
            h = np.zeros((2, dim))
            h[:, :3] = m.h
            h[:, it : it + 2] = target_jacobian(Line(float(x[it]), float(x[it + 1])), at)
            r = np.asarray(lines[m.line_index].cov, dtype=np.float64)
            cols = [*range(self._o), it, it + 1]
            hs = h[:, cols]
            s_mat = hs @ p[np.ix_(cols, cols)] @ hs.T + r
            nu = np.array([m.z[0] - m.z_pred[0], wrap_angle(float(m.z[1] - m.z_pred[1]))])
            try:
                d2 = float(nu @ solve(s_mat, nu))
            except np.linalg.LinAlgError:
                continue
            if not d2 <= self.cfg.gate_chi2:
                continue
            out.append(Match(m.line_index, j, m.z, m.z_pred, h, r, d2))
        return jointly_compatible(out, p, self.cfg)

    def _normalize(self) -> None:
        """Target lines back to ρ ≥ 0, θ in (−π, π]; a flip negates that ρ's row and column."""
        x = self._ekf.x
        o = self._o
        if x.shape[0] <= o:
            return
        rho = x[o::2]
        neg = np.flatnonzero(rho < 0.0)
        if neg.size:
            idx = o + 2 * neg
            x[idx] = -x[idx]
            x[idx + 1] += math.pi
            p = self._ekf.p
            p[idx, :] = -p[idx, :]
            p[:, idx] = -p[:, idx]
        x[o + 1 :: 2] = wrap_angles(x[o + 1 :: 2])

    def _observed(self, lines: Sequence[ExtractedLine], shifts: Sequence[Pose2],
                  matches: Sequence[Match], t: float) -> set[int]:
        """Matched targets: end points, counts and methods after the update.

        A line further than ``max_gap_m`` along the target from its extent is another piece
        of the same wall line (the other side of a doorway): it corrected the pose and the
        line, but does not stretch the target across the gap. Returns those lines' indices;
        they go to the candidate pool to become a target of their own.
        """
        pose = self.pose
        apart: set[int] = set()
        for m in matches:
            ln = lines[m.line_index]
            k = m.target_index
            lm = self._marks[k]
            line_w = self._line(k)
            ends = line_w.project(pose.compose(shifts[m.line_index]).to_world(
                np.array([ln.p1, ln.p2], dtype=np.float64)))
            # along(line_w, ·) of the new and the chosen end points, in scalars
            sn, cs = math.sin(line_w.theta), math.cos(line_w.theta)
            (a1, b1), (a2, b2) = ends.tolist()
            (c1, d1), (c2, d2) = lm.extent.tolist()
            n1, n2 = -a1 * sn + b1 * cs, -a2 * sn + b2 * cs
            o1, o2 = -c1 * sn + d1 * cs, -c2 * sn + d2 * cs
            gap = max(min(n1, n2) - max(o1, o2), min(o1, o2) - max(n1, n2))
            if gap > self.mapping.max_gap_m:
                apart.add(m.line_index)
                continue
            ext, chosen = outermost_extent(line_w, np.vstack([lm.ends, ends]),
                                           self.mapping.extent_stray_m)
            self._marks[k] = replace(lm, ends=ext, extent=np.array(chosen),
                                     observations=lm.observations + 1,
                                     methods=lm.methods | {ln.method}, last_t=t)
        self.revision += 1
        return apart


    # ------------------------------------------------------------------ active window

    def _active_segments(self) -> FloatArray:
        """The segments of the targets in the state, (n, 2, 2)."""
        return self._active().seg

    def _stored_segments(self) -> FloatArray:
        return self._stored_geometry()[2]

    def _stored_geometry(self) -> Geometry:
        """:func:`geometry_of` the stored targets' lines, cached until the stored map changes."""
        if self._stored_geo is None:
            self._stored_geo = _geometry_of_stored(self._stored)
        return self._stored_geo

    def _stored_near(self) -> NDArray[np.intp]:
        """Stored targets within ``active_radius_m`` + ``active_hysteresis_m`` (those left
        out of the state by ``max_landmarks``; indices): a line along one of them is no new
        wall."""
        if not self._stored:
            return np.zeros(0, dtype=np.intp)
        cfg = self.mapping
        d = segment_distances(self._ekf.x[:2].copy(), self._stored_segments())
        return np.flatnonzero(d <= cfg.active_radius_m + cfg.active_hysteresis_m)

    def _window(self) -> None:
        """Keep the targets near the robot in the state, the others in the stored map.

        Active targets beyond ``active_radius_m`` + ``active_hysteresis_m`` leave; stored
        targets within ``active_radius_m`` enter; of all that would then be in the state the
        ``max_landmarks`` nearest stay. Cost: O(stored) vectorised distances, and a change of
        the state (O(state²)) only when the set changes.
        """
        cfg = self.mapping
        n, m = len(self._marks), len(self._stored)
        if n == 0 and m == 0:
            return
        pos = self._ekf.x[:2].copy()
        d_act = segment_distances(pos, self._active_segments()) if n else np.zeros(0)
        d_st = segment_distances(pos, self._stored_segments()) if m else np.zeros(0)
        stay = np.flatnonzero(d_act <= cfg.active_radius_m + cfg.active_hysteresis_m)
        enter = np.flatnonzero(d_st <= cfg.active_radius_m)
        if stay.size + enter.size > cfg.max_landmarks:
            d = np.concatenate([d_act[stay], d_st[enter]])
            keep = np.sort(np.argsort(d, kind="stable")[: cfg.max_landmarks])
            enter = enter[keep[keep >= stay.size] - stay.size]
            stay = stay[keep[keep < stay.size]]
        if stay.size == n and enter.size == 0:
            return
        gone = np.ones(n, dtype=np.bool_)
        gone[stay] = False
        leave = np.flatnonzero(gone)  # np.setdiff1d(arange(n), stay), without its sort
        if leave.size == 0 or enter.size == 0 or not self.defer_target_checks:
            self._store(leave)
            self._activate(enter)
            return
        # both: the covariance checked once, for the state after both (the state after the
        # first is a leading block of it, as in _explore); otherwise undone, checked each
        snap = (self._ekf, list(self._marks), list(self._stored), self._stored_geo)
        self._store(leave, check=False)
        self._activate(enter, check=False)
        if self._passes_check():
            return
        self._ekf, self._marks, self._stored, self._stored_geo = snap
        self._view = None
        self._store(leave)
        self._activate(enter)

    def _passes_check(self) -> bool:
        """Whether the state's covariance, changed without :class:`PoseEKF`'s check, passes
        it unchanged (then the state is the checked one; else the caller undoes and redoes
        its changes checking each)."""
        ekf = self._ekf
        checked = PoseEKF(ekf.x, ekf.p, self.cfg.eig_floor)
        if not np.array_equal(checked.p, ekf.p):
            return False
        self._ekf = checked
        return True

    def _store(self, leave: NDArray[np.intp], check: bool = True) -> None:
        """Marginalise the targets ``leave`` (indices into the state's targets) into the
        stored map: their marginal covariance is kept, their correlations dropped
        (``check`` False: the covariance is checked by the caller, :meth:`_window`)."""
        if leave.size == 0:
            return
        view = self._active()
        added: list[StoredTarget] = []
        for k in leave.tolist():
            ml = view.line(k)
            assert ml.cov is not None
            added.append(StoredTarget(self._marks[k], ml.rho, ml.theta, ml.cov.copy()))
        self._stored.extend(added)
        if self._stored_geo is not None:  # the cached arrays gain the same rows
            self._stored_geo = concat(self._stored_geo, _geometry_of_stored(added))
        keep = np.ones(self.state_size, dtype=np.bool_)
        idx = self._o + 2 * leave
        keep[idx] = False
        keep[idx + 1] = False
        self._ekf = PoseEKF(self._ekf.x[keep], self._ekf.p[np.ix_(keep, keep)],
                            self.cfg.eig_floor, check=check)
        gone = set(leave.tolist())
        self._marks = [lm for k, lm in enumerate(self._marks) if k not in gone]
        self._stored_pub = None

    def _activate(self, enter: NDArray[np.intp], check: bool = True) -> None:
        """Bring the stored targets ``enter`` back into the state with their stored
        covariance, uncorrelated with the pose and the other targets (``check``: as
        :meth:`_store`'s)."""
        if enter.size == 0:
            return
        back = [self._stored[k] for k in enter.tolist()]
        x, p = self._ekf.x, self._ekf.p
        n, k = x.shape[0], 2 * len(back)
        big = np.zeros((n + k, n + k))
        big[:n, :n] = p
        for j, st in enumerate(back):
            big[n + 2 * j : n + 2 * j + 2, n + 2 * j : n + 2 * j + 2] = st.cov
        x_new = np.concatenate([x, np.array([[st.rho, st.theta] for st in back]).ravel()])
        self._ekf = PoseEKF(x_new, big, self.cfg.eig_floor, check=check)
        self._marks.extend(st.mark for st in back)
        gone = set(enter.tolist())
        self._stored = [st for j, st in enumerate(self._stored) if j not in gone]
        if self._stored_geo is not None:  # the cached arrays lose the same rows
            stay = np.ones(self._stored_geo[0].shape[0], dtype=np.bool_)
            stay[enter] = False
            self._stored_geo = _take(self._stored_geo, np.flatnonzero(stay))
        self._stored_pub = None

    @classmethod
    def from_line_map(cls, line_map: LineMap, cfg: LocalizationConfig,
                      mapping: MappingConfig | None = None, *, ring: SensorRing | None = None,
                      t: float = 0.0) -> CoupledSlam:
        """Continue a map: its segments become stored targets (``cov`` from the file, the
        ``min_sigma_*`` floor when it has none); those near the robot enter the state at
        the first step."""
        slam = cls(cfg, mapping, ring=ring)
        mc = slam.mapping
        floor = np.diag([mc.min_sigma_rho_m ** 2, mc.min_sigma_theta_rad ** 2])
        for seg in line_map.segments:
            line = Line.through(seg.p1, seg.p2)
            ends = np.array([seg.p1, seg.p2], dtype=np.float64)
            cov = floor if seg.cov is None else np.asarray(seg.cov, dtype=np.float64)
            mark = Landmark(id=slam._next_id, ends=outermost(line, ends),
                            extent=slam._chosen(line, ends), observations=seg.observations or 1,
                            methods=frozenset((seg.source or "prior").split("+")), first_t=t,
                            last_t=t)
            slam._stored.append(StoredTarget(mark, line.rho, line.theta, cov.copy()))
            slam._next_id += 1
        slam._stored_geo = None
        slam.revision += 1
        return slam

    # ------------------------------------------------------------------ new targets

    def _explore(self, lines: Sequence[ExtractedLine], shifts: Sequence[Pose2],
                 taken: set[int], t: float) -> None:
        """:meth:`_explore_pass` with the new targets' covariance checked once at the end.

        Each new target appends rows to P that leave the rows before it as they were; P
        stays exactly symmetric, and when the whole augmented P is positive definite so is
        each of its leading blocks (the state after each earlier new target), which
        :class:`PoseEKF` would then have kept as it was. So the pass appends the targets
        without the check (one Cholesky factorisation per new target saved) and checks the
        result once; in the rare other case it is undone and run again checking each.
        """
        if not self.defer_target_checks:
            self._explore_pass(lines, shifts, taken, t, defer=False)
            return
        snap = (self._ekf, list(self._marks), list(self._pool), self._next_id, self.revision)
        if not self._explore_pass(lines, shifts, taken, t, defer=True):
            return
        if self._passes_check():
            return
        self._ekf, self._marks, self._pool, self._next_id, self.revision = (
            snap[0], snap[1], snap[2], snap[3], snap[4])
        self._view = None
        self._explore_pass(lines, shifts, taken, t, defer=False)

    def _explore_pass(self, lines: Sequence[ExtractedLine], shifts: Sequence[Pose2],
                      taken: set[int], t: float, defer: bool) -> bool:
        """Unmatched lines into the candidate pool; confirmed candidates become targets
        (``defer``: the state's covariance is not checked after each; True when one was).

        Only lines within ``active_radius_m`` of the robot are mapped (a target further away
        would leave the state at once; it is mapped when the robot comes nearer), and
        candidates further than ``active_radius_m`` + ``active_hysteresis_m`` are dropped, so
        the pool, like the state, holds only what is near the robot.

        The loop over the lines is :meth:`_explore_numpy` (the reference and the fallback),
        or when the kernel is built and ``compiled_explore`` is on :meth:`_explore_compiled`
        (``_laserc.explore``: the same decisions; the candidates' merged lines and
        covariances agree to rounding, tests/localization/test_slam_kernel.py).
        """
        items = self._explore_items(lines, shifts, taken, t)
        if not items:
            return False
        if _laserc is None or not self.compiled_explore:
            return self._explore_numpy(lines, shifts, items, t, defer)
        return self._explore_compiled(lines, shifts, items, t, defer)

    def _explore_items(self, lines: Sequence[ExtractedLine], shifts: Sequence[Pose2],
                       taken: set[int], t: float) -> list[_Item]:
        """The pool without the candidates out of reach, and the lines that may start a
        target, in the world frame (:data:`_Item`)."""
        cfg = self.mapping
        floor = (cfg.min_sigma_rho_m, cfg.min_sigma_theta_rad)
        pose, pose_cov = self.pose, self.cov
        if self._pool:
            seg = (geometry_of(self._pool)[2] if _laserc is None or not self.compiled_explore
                   else self._pool_arrays()[0][:, 2:6].reshape(-1, 2, 2))
            far = segment_distances(self._ekf.x[:2].copy(), seg)
            keep = far <= cfg.active_radius_m + cfg.active_hysteresis_m
            if not keep.all():
                self._pool = [c for c, k in zip(self._pool, keep.tolist(), strict=True) if k]
        # a line of TR's second-echo pass or refit updates a target it matches but starts
        # none (ExtractedLine.seeds_map; docs/mapping.md, "Lines that start no target")
        use = [i for i, ln in enumerate(lines) if i not in taken and ln.seeds_map]
        if not use:
            return []
        ends_r = np.array([[lines[i].p1, lines[i].p2] for i in use], dtype=np.float64)
        near_r = segment_distances(np.zeros(2), ends_r.reshape(-1, 2, 2))
        # the lines within reach in the world frame (the pose does not change in this pass)
        items: list[_Item] = []
        # (a target further than active_radius_m would leave the state at once; it is
        # mapped when the robot comes nearer)
        reach = [i for i, d_r in zip(use, near_r.tolist(), strict=True)
                 if d_r <= cfg.active_radius_m]
        ats = [pose.compose(shifts[i]) for i in reach]
        ok, rows = segments_to_world_rows([lines[i] for i in reach], ats, pose_cov, floor)
        kept: list[int] = []
        for m, r in enumerate(ok):
            i = reach[r]
            cov_r = np.asarray(lines[i].cov, dtype=np.float64)
            if not _positive_definite(cov_r):
                continue  # a target must not start from a line without a usable covariance
            row = rows[m]
            items.append((i, ats[r], Line(float(row[0]), float(row[1])),
                          row[2:6].reshape(2, 2), row[6:10].reshape(2, 2), cov_r))
            kept.append(m)
        self._item_rows = rows[kept]
        return items

    def _explore_numpy(self, lines: Sequence[ExtractedLine], shifts: Sequence[Pose2],
                       items_in: Sequence[_Item], t: float, defer: bool) -> bool:
        """The loop of :meth:`_explore_pass` over its lines: each is dropped when it lies
        along a wall (a target, a stored target near), merged into the most similar
        candidate of the pool or added to it; a merged candidate seen often enough becomes
        a target unless it is a corner phantom."""
        cfg = self.mapping
        floor = (cfg.min_sigma_rho_m, cfg.min_sigma_theta_rad)
        pose = self.pose
        pool_geo = geometry_of(self._pool)  # the pool's lines, kept in step with it below
        items = []
        for i, at, line_w, cov_w, ends, cov_r in items_in:
            q1, q2 = extent(line_w, ends)
            new = MapLine(id=-1, rho=line_w.rho, theta=line_w.theta, cov=cov_w, p1=q1, p2=q2,
                          observations=1, methods=frozenset({lines[i].method}), first_t=t,
                          last_t=t, ext=ends)
            items.append((i, at, line_w, cov_w, ends, cov_r, new))
        # the cheap ``similar`` pre-tests of every line at once: against the walls (again
        # after a new target), and a row per candidate kept up to date as the pool changes;
        # a row written while line ``col`` is handled is only read for the lines after it
        g_items = geometry_of([it[6] for it in items])
        n_items = len(items)
        # the walls: the targets in the state, the stored ones near, the targets added here;
        # ``wall_of`` says which (≥ 0: a target in the state, < 0: stored −1 − index); their
        # records are built only for the walls a line is compared with
        view = self._active()
        near = self._stored_near()
        wall_of = [*range(view.size), *(-1 - near).tolist()]
        wall_geo = concat(view.geometry(), _take(self._stored_geometry(), near))
        wall_arrays: WallArrays | None = None

        def wall(j: int) -> MapLine:
            r = wall_of[j]
            return view.line(r) if r >= 0 else self._stored[-1 - r].line

        wall_mask = similar_mask(wall_geo, g_items, cfg)
        pool_mask = similar_mask(pool_geo, g_items, cfg)
        # a line that joins the pool unmerged is its own item: its row is the items' own
        self_mask = similar_mask(g_items, g_items, cfg)

        n_items_w = normals(g_items[1])

        def later_row(theta: float, col: int) -> NDArray[np.bool_]:
            """The pre-test row of a line of normal angle ``theta`` that changed while line
            ``col`` was handled, against the lines after it (False before): the angle bound
            of ``similar_mask`` alone, a cheaper superset (``similar`` decides each pair)."""
            out = np.zeros((1, n_items), dtype=np.bool_)
            if col + 1 < n_items:
                out[:, col + 1 :] = parallel_mask(normals(np.array([theta])),
                                                  n_items_w[:, col + 1 :], cfg)
            return out

        augmented = False
        for col, (i, at, line_w, cov_w, ends, cov_r, new) in enumerate(items):
            ln = lines[i]
            close = wall_mask[:, col].nonzero()[0]
            if any(similar(wall(int(j)), line_w, cov_w, ends, cfg.rho_step_m,
                           cfg.theta_step_rad, cfg.max_gap_m, cfg.merge_gate_chi2) is not None
                   for j in close):
                continue  # along a target but gated out: not a new wall
            best: tuple[float, int] | None = None
            for k in pool_mask[:, col].nonzero()[0].tolist():
                score = similar(self._pool[k], line_w, cov_w, ends, cfg.rho_step_m,
                                cfg.theta_step_rad, cfg.max_gap_m, cfg.merge_gate_chi2)
                if score is not None and (best is None or score < best[0]):
                    best = (score, k)
            if best is None:
                self._pool.append(new)
                pool_mask = np.vstack([pool_mask, self_mask[col : col + 1]])
                continue
            k = best[1]
            c = merge_into(self._pool[k], line_w.rho, line_w.theta, cov_w, ends, 1, new.methods,
                           t, floor)
            self._pool[k] = c
            pool_mask[k] = later_row(c.theta, col)[0]
            if c.observations >= cfg.promote_observations and c.length >= cfg.min_length_m:
                if wall_arrays is None:
                    wall_arrays = self._wall_arrays(wall_of, wall_geo)
                rule = self._corner_rule()
                if is_corner_phantom_among(c, wall_arrays, rule) or seen_through_wall(
                        c, np.array([pose.x, pose.y]), wall_arrays, rule):
                    continue
                del self._pool[k]
                pool_mask = np.delete(pool_mask, k, axis=0)
                self._augment(ln, cov_r, at, shifts[i], c, t, defer)
                augmented = True
                # the other targets did not move: the new one joins the walls
                view = self._active()
                added = _take(view.geometry(), np.array([view.size - 1]))
                wall_of.append(view.size - 1)
                wall_geo = concat(wall_geo, added)
                wall_arrays = None
                wall_mask = np.vstack([wall_mask, later_row(float(added[1][0]), col)])
        return augmented

    def _explore_compiled(self, lines: Sequence[ExtractedLine], shifts: Sequence[Pose2],
                          items: Sequence[_Item], t: float, defer: bool) -> bool:
        """:meth:`_explore_numpy` with the loop in ``_laserc.explore``: the ``similar`` tests
        against every wall and candidate (the numpy loop's pre-tests only skip pairs that
        ``similar`` rejects), the merges and new candidates on arrays; the kernel returns
        at each candidate that reaches ``promote_observations`` and ``min_length_m``, whose
        corner rules and new target stay here. The candidates' records are rebuilt at the
        end for the ones that changed."""
        cfg = self.mapping
        pose = self.pose
        n_items = len(items)
        it = self._item_rows  # the items' rows (ρ, θ, covariance, end points), in order
        # the walls (rows ρ, θ, p1, p2, cov): the targets in the state, the stored ones near,
        # the targets added here (``wall_of`` as in _explore_numpy)
        view = self._active()
        n0 = view.size
        near = self._stored_near()
        wall_of = [*range(n0), *(-1 - near).tolist()]
        n_walls = len(wall_of)
        walls = np.empty((n_walls + n_items, _WALL_W))
        walls[:n0] = _wall_rows(view.rho, view.theta, view.seg, view.cov)
        if near.size:
            g = _take(self._stored_geometry(), near)
            walls[n0:n_walls] = _wall_rows(
                g[0], g[1], g[2], np.array([self._stored[j].cov for j in near.tolist()]))
        wall_arrays: WallArrays | None = None
        # the pool (rows ρ, θ, p1, p2, cov, last_t; end points; observations and their count)
        # and per row the record while it is unchanged, methods, first_t and the record it
        # was merged from (id, prior, corner carried over as merge_into's replace does)
        pool = self._pool
        n_pool = len(pool)
        cap = n_pool + n_items
        rows = np.empty((cap, _POOL_W))
        ext = np.empty((cap, 2 * EXT_KEEP + 2, 2))
        ints = np.empty((cap, 2), dtype=np.int64)
        have = self._pool_arrays()
        rows[:n_pool], ext[:n_pool], ints[:n_pool] = have
        same: list[MapLine | None] = list(pool)
        origin: list[MapLine | None] = list(pool)
        methods = [c.methods for c in pool]
        first = [c.first_t for c in pool]
        params = np.array([cfg.rho_step_m, cfg.theta_step_rad, cfg.max_gap_m,
                           cfg.merge_gate_chi2, cfg.min_sigma_rho_m, cfg.min_sigma_theta_rad,
                           cfg.min_length_m, float(cfg.promote_observations), t])
        act = np.empty(n_items, dtype=np.int64)

        def record(k: int) -> MapLine:
            m = same[k]
            if m is not None:
                return m
            r = rows[k].tolist()
            b = origin[k]
            m = MapLine(id=-1 if b is None else b.id, rho=r[0], theta=r[1],
                        cov=rows[k, 6:10].reshape(2, 2).copy(), p1=(r[2], r[3]),
                        p2=(r[4], r[5]), observations=int(ints[k, 0]), methods=methods[k],
                        first_t=first[k], last_t=r[10],
                        prior=None if b is None else b.prior,
                        corner=False if b is None else b.corner,
                        ext=ext[k, : int(ints[k, 1])].copy())
            return m

        augmented = False
        col = 0
        while col < n_items:
            stop, n_pool = _laserc.explore(it, walls, n_walls, rows, ext, ints, n_pool, col,
                                           params, act)
            for c_ in range(col, min(stop + 1, n_items)):  # the records follow the rows
                k = int(act[c_])
                if k == -2:
                    same.append(None)
                    origin.append(None)
                    methods.append(frozenset({lines[items[c_][0]].method}))
                    first.append(t)
                elif k >= 0:
                    same[k] = None
                    methods[k] = methods[k] | {lines[items[c_][0]].method}
            col = stop + 1
            if stop >= n_items:
                break
            k = int(act[stop])  # a candidate to promote
            c = record(k)
            same[k] = c
            if wall_arrays is None:
                wall_arrays = self._wall_arrays(wall_of, _wall_geometry(walls[:n_walls]))
            rule = self._corner_rule()
            if is_corner_phantom_among(c, wall_arrays, rule) or seen_through_wall(
                    c, np.array([pose.x, pose.y]), wall_arrays, rule):
                continue
            rows[k : n_pool - 1] = rows[k + 1 : n_pool]
            ext[k : n_pool - 1] = ext[k + 1 : n_pool]
            ints[k : n_pool - 1] = ints[k + 1 : n_pool]
            n_pool -= 1
            for lst in (same, origin, methods, first):
                del lst[k]
            i, at, _, _, _, cov_r = items[stop]
            self._augment(lines[i], cov_r, at, shifts[i], c, t, defer)
            augmented = True
            # the new target joins the walls
            k_new = len(self._marks) - 1
            if defer:  # the state's other rows as they were: the new target's row alone
                o = self._o
                t_new = self._ekf.x[o + 2 * k_new : o + 2 * k_new + 2].reshape(1, 2)
                walls[n_walls] = _wall_rows(
                    t_new[:, 0], t_new[:, 1], self._segments(t_new, self._marks[-1:]),
                    self._ekf.p[-2:, -2:].reshape(1, 2, 2))[0]
            else:  # a checked covariance may have changed: every target's row again, from
                # the new view (_explore_numpy reads it)
                view = self._active()
                act_rows = _wall_rows(view.rho, view.theta, view.seg, view.cov)
                walls[:n0] = act_rows[:n0]
                ns = n_walls - k_new  # the stored ones
                walls[n0 + ns : n0 + ns + view.size - n0] = act_rows[n0:]
            wall_of.append(k_new)
            n_walls += 1
            wall_arrays = None
        self._pool = [m if m is not None else record(k) for k, m in enumerate(same)]
        self._pool_cache = (list(self._pool), {id(c): k for k, c in enumerate(self._pool)},
                            rows[:n_pool], ext[:n_pool], ints[:n_pool])
        return augmented

    def _pool_arrays(self) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """The pool as ``_laserc.explore``'s arrays (rows, end points, observations and
        their count): taken from those the last compiled pass left when the pool holds the
        same records (the same objects, some of them dropped since), else built."""
        pool = self._pool
        cache = self._pool_cache
        if cache is not None:
            held, index, rows, ext, ints = cache
            idx = [index.get(id(c), -1) for c in pool]
            if -1 not in idx and all(map(operator.is_, (held[j] for j in idx), pool)):
                return rows[idx], ext[idx], ints[idx]
        n = len(pool)
        rows = np.empty((n, _POOL_W))
        ext = np.empty((n, 2 * EXT_KEEP + 2, 2))
        ints = np.empty((n, 2), dtype=np.int64)
        for k, c in enumerate(pool):
            assert c.cov is not None
            rows[k, 0], rows[k, 1] = c.rho, c.theta
            rows[k, 2:4], rows[k, 4:6] = c.p1, c.p2
            rows[k, 6:10] = c.cov.reshape(4)
            rows[k, 10] = c.last_t
            e = c.end_points
            ext[k, : e.shape[0]] = e
            ints[k] = (c.observations, e.shape[0])
        return rows, ext, ints

    def _wall_arrays(self, wall_of: Sequence[int], geo: Geometry) -> WallArrays:
        """:meth:`WallArrays.of` the walls of :meth:`_explore` (``wall_of``, geometry ``geo``)."""
        marks = self._marks
        ids = np.array([marks[r].id if r >= 0 else self._stored[-1 - r].mark.id
                        for r in wall_of], dtype=np.int64)
        return WallArrays.from_geometry(ids, geo)

    def _augment(self, ln: ExtractedLine, cov_r: FloatArray, at: Pose2, shift: Pose2,
                 cand: MapLine, t: float, defer: bool = False) -> None:
        """A new target from the line ``ln`` seen at ``at`` (= pose ⊕ shift), cross terms kept
        (``defer``: the covariance is checked by the caller, :meth:`_explore`)."""
        line_w, g_at, g_z = world_line_jacobians(ln.line, at)
        g_r = g_at @ holonomic_jacobian(self._ekf.x[:3], shift.as_array())
        x, p = self._ekf.x, self._ekf.p
        n = x.shape[0]
        p_xt = p[:, :3] @ g_r.T  # (n, 2)
        p_tt = g_r @ p[:3, :3] @ g_r.T + g_z @ cov_r @ g_z.T
        big = np.zeros((n + 2, n + 2))
        big[:n, :n] = p
        big[:n, n:] = p_xt
        big[n:, :n] = p_xt.T
        big[n:, n:] = 0.5 * (p_tt + p_tt.T)
        x_new = np.concatenate([x, [line_w.rho, line_w.theta]])
        self._ekf = PoseEKF(x_new, big, self.cfg.eig_floor, check=not defer)
        ends = outermost(line_w, cand.end_points)
        self._marks.append(Landmark(
            id=self._next_id, ends=ends, extent=self._chosen(line_w, ends),
            observations=cand.observations,
            methods=cand.methods, first_t=cand.first_t, last_t=t,
        ))
        self._next_id += 1
        self.revision += 1

    # ------------------------------------------------------------------ maintenance

    def _corner_rule(self) -> CornerRule:
        return CornerRule.from_config(self.mapping)

    def consolidate(self, t: float | None = None) -> None:
        """Same-wall targets fused, corner phantoms removed, stale candidates dropped."""
        now = self._last_t if t is None else t
        if now is None:
            return
        self._last_maintain = now
        cfg = self.mapping
        self._pool = [c for c in self._pool if now - c.last_t <= cfg.candidate_ttl_s]
        while self._fuse_one():
            pass
        if cfg.corner_phantoms:
            rule = self._corner_rule()
            view = self._active()
            ids = np.array([lm.id for lm in view.marks], dtype=np.int64)
            gone = corner_phantoms_among(WallArrays.from_geometry(ids, view.geometry()),
                                         [False] * view.size, rule)
            for k in reversed(gone):
                self._remove(k)

    def _fuse_one(self) -> bool:
        """Fuse the first pair of targets that lie on the same wall; True when one was."""
        cfg = self.mapping
        view = self._active()
        if view.size < 2:
            return False
        near = similar_mask(view.geometry(), view.geometry(), cfg)
        near &= near.T
        p = self._ekf.p
        for i, j in zip(*np.nonzero(np.triu(near, 1)), strict=True):
            a, b = view.line(int(i)), view.line(int(j))
            assert b.cov is not None
            ends = np.array([b.p1, b.p2])
            if similar(a, b.line, b.cov, ends, cfg.rho_step_m, cfg.theta_step_rad,
                       cfg.max_gap_m, 0.0) is None:
                continue
            ia, ib = self._o + 2 * int(i), self._o + 2 * int(j)
            d = np.array([a.rho - b.rho, wrap_angle(a.theta - b.theta)])
            c = (p[ia:ia + 2, ia:ia + 2] + p[ib:ib + 2, ib:ib + 2]
                 - p[ia:ia + 2, ib:ib + 2] - p[ib:ib + 2, ia:ia + 2])
            try:
                d2 = float(d @ solve(c, d))
            except np.linalg.LinAlgError:
                continue
            if cfg.merge_gate_chi2 > 0.0 and not d2 <= cfg.merge_gate_chi2:
                continue
            self._constrain_same(int(i), int(j))
            return True
        return False

    def _constrain_same(self, i: int, j: int) -> None:
        """Fuse target j into target i by the constraint t_i − t_j = 0, then remove j."""
        dim = self.state_size
        ia, ib = self._o + 2 * i, self._o + 2 * j
        h = np.zeros((2, dim))
        h[0, ia], h[1, ia + 1] = 1.0, 1.0
        h[0, ib], h[1, ib + 1] = -1.0, -1.0
        x = self._ekf.x
        zp = np.array([x[ia] - x[ib], wrap_angle(float(x[ia + 1] - x[ib + 1]))])
        self._ekf.update(np.zeros(2), zp, h, np.eye(2) * _CONSTRAINT_VAR,
                         lambda z, z_pred: np.asarray(z - z_pred, dtype=np.float64))
        self._normalize()
        a, b = self._marks[i], self._marks[j]
        line = self._line(i)
        ends = outermost(line, np.vstack([a.ends, b.ends]))
        self._marks[i] = replace(
            a, ends=ends, extent=self._chosen(line, ends),
            observations=a.observations + b.observations, methods=a.methods | b.methods,
            first_t=min(a.first_t, b.first_t), last_t=max(a.last_t, b.last_t),
        )
        self._remove(j)

    def _remove(self, k: int) -> None:
        """Marginalise target k out of the state (drop its rows and columns)."""
        keep = np.ones(self.state_size, dtype=np.bool_)
        keep[self._o + 2 * k : self._o + 2 * k + 2] = False
        self._ekf = PoseEKF(self._ekf.x[keep], self._ekf.p[np.ix_(keep, keep)],
                                 self.cfg.eig_floor)
        del self._marks[k]
        self.revision += 1
