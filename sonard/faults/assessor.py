"""The fault assessment stage of the per-cycle chain (dissertation chapter 7).

Stable interface: ``FaultAssessor(cfg, prior_map).assess(cycle, link_events, …) ->
(confidence, events)``; the pipeline runs it for the daemon and ``sonard replay`` alike.

Every cycle:

1. the simulation model (7.2, :mod:`sonard.faults.model`) from the prior map, else the map
   being built (SLAM targets), else the laser lines of the cycle, at the estimated pose (each
   sensor at its own firing time);
2. cs (7.3), cn (7.4), co = λ1·cs + λ2·cn and tf (7.5) with λ and tf from the row counts
   of the geometry (:mod:`sonard.faults.rows`), published as the text defines them
   (``simulation`` is ``null`` without a model, then co = cn and tf = 1/mn);
3. the decision on evidence (:mod:`sonard.faults.evidence`, :mod:`sonard.faults.diagnosis`):
   informative rows only, CUSUM over cycles, declare / reintegrate with hysteresis, the
   diagnosis in the fault entry's evidence;
4. recovery: declared sensors are masked out of the neighbours' rows (and, by the
   pipeline, out of extraction); a blind sector of adjacent faulty sensors wider than
   ``faults.blind_sector_max`` is a critical ``blind_sector`` entry (→ ``safety/stop``).

The hardware and link level of 7.5 (connected, supply voltage, fired; serial data complete,
correct, timely) comes from the acquisition layer's link monitor as events; the assessor keeps
which sensors they declare faulty and never emits a board-level entry itself.

Pure: no I/O, no asyncio.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import replace
from itertools import chain
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.extraction.types import ExtractedLine
from sonard.faults import kernels
from sonard.faults.confidence import (
    SILENT,
    ArcElements,
    PairReadings,
    StepResults,
    confidences,
    simulated_pairs,
)
from sonard.faults.diagnosis import Diagnosis, SensorTracker
from sonard.faults.events import FaultEvent
from sonard.faults.evidence import (
    RANGE_EPS_M,
    CycleEvidence,
    EvidenceRows,
    _possible,
    reciprocity,
    time_base,
)
from sonard.faults.model import (
    PossibleEchoes,
    SimulationModel,
    environment_from_segments,
    firing_poses,
)
from sonard.faults.rows import AssessmentRows
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorMount, SensorRing
from sonard.mapping.types import MapTarget
from sonard.maps.model import LineMap
from sonard.sim.environment import Environment

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SQUINT_GRID_DEG = np.arange(-35.0, 35.01, 2.5)
SQUINT_CYCLES = 3
SQUINT_MIN_DEG = 5.0  # a smaller best offset is the configured heading
SQUINT_MARGIN = 0.15  # m per cycle by which a turned cone must explain the readings better
SQUINT_DETECT_M = 0.25  # … to declare a sensor squinting on that alone
SQUINT_TIE_M = 0.03  # m per cycle: offsets that fit as well as the best one
AVAIL_WINDOW = 20
SLAM_REUSE_M = 0.005  # a SLAM model whose segments moved less than this is reused
POSE_QUANTUM = np.array([1e-3, 1e-3, 1e-3])  # m, m, rad: poses this close simulate alike


def _r(v: FloatArray | None) -> list[float] | None:
    # float64's tolist() gives Python floats already
    return None if v is None else list(np.asarray(v, np.float64).round(4).tolist())


def sectors(faulty: BoolArray, closed: bool) -> list[list[int]]:
    """Runs of adjacent faulty sensors in periphery order (wrapping when ``closed``)."""
    n = faulty.shape[0]
    if faulty.all():
        return [list(range(n))]
    runs: list[list[int]] = []
    cur: list[int] = []
    for i in range(n):
        if faulty[i]:
            cur.append(i)
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    if closed and len(runs) > 1 and runs[0][0] == 0 and runs[-1][-1] == n - 1:
        runs[0] = runs.pop() + runs[0]
    return runs


def _shortened(env: Environment, cut: float) -> Environment | None:
    """The segments of ``env`` shortened by ``cut`` at both ends (shorter ones dropped), as
    a model of planes only (None: none left)."""
    d = env.p2 - env.p1
    ll = np.hypot(d[:, 0], d[:, 1])
    keep = ll > 2.0 * cut + 0.02
    if not keep.any():
        return None
    u = d[keep] / ll[keep][:, None]
    qa, qb = env.p1[keep] + cut * u, env.p2[keep] - cut * u
    return _planes_xy(np.concatenate([qa, qb], axis=1))


def _seen_again(ends: FloatArray, cycle_of: NDArray[np.int64], tol_m: float = 0.1,
                tol_rad: float = 0.15) -> BoolArray:
    """(L,) whether each segment (L, 4) lies along a segment of another cycle: both of its
    end points within ``tol_m`` of the other's line and the directions within ``tol_rad``."""
    d = ends[:, 2:] - ends[:, :2]
    ln = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    nx, ny = -d[:, 1] / ln, d[:, 0] / ln  # (L,) unit normals
    rho = nx * ends[:, 0] + ny * ends[:, 1]
    # (i, j): segment j's end points against segment i's line
    off1 = np.abs(nx[:, None] * ends[None, :, 0] + ny[:, None] * ends[None, :, 1] - rho[:, None])
    off2 = np.abs(nx[:, None] * ends[None, :, 2] + ny[:, None] * ends[None, :, 3] - rho[:, None])
    along = np.abs(nx[:, None] * nx[None, :] + ny[:, None] * ny[None, :]) >= math.cos(tol_rad)
    other = cycle_of[:, None] != cycle_of[None, :]
    near = (off1 <= tol_m) & (off2 <= tol_m) & along & other
    return np.asarray(near.any(axis=0), dtype=np.bool_)


def _squint_scores(dd: FloatArray, ok: BoolArray) -> FloatArray:
    """The squint search's score per pair (and trial heading, ``dd`` (…, pairs)): the
    distance difference capped at 0.5 m where the pair was heard or silent (``ok`` (pairs,)),
    0.25 m where its directions disagree or it was not listened to."""
    out: FloatArray = np.where(ok, np.minimum(dd, 0.5), 0.25)
    return out


def _planes_xy(ends: FloatArray) -> Environment:
    """Bare planes, no corners, from (L, 4) end points x1, y1, x2, y2: lines extracted in one
    cycle do not say where walls meet (and overlapping copies of one wall must not make a
    corner reflector); the map's targets before :func:`nearby` picks those within reach."""
    k = ends.shape[0]
    return Environment(
        np.ascontiguousarray(ends[:, :2]), np.ascontiguousarray(ends[:, 2:]), np.ones(k, np.bool_),
        np.ones(k, np.bool_), np.ones(k), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
        np.zeros((0, 2), np.int64), np.zeros(0),
    )


class FaultAssessor:
    """Confidences every cycle, faults declared on evidence, link and board faults kept."""

    def __init__(self, cfg: SonardConfig, prior_map: LineMap | None = None) -> None:
        self.cfg = cfg
        self.fcfg = cfg.faults
        self.ring = cfg.sensors.ring()
        self.count = self.ring.count
        self.rows = AssessmentRows.from_ring(self.ring)
        self.arcs = ArcElements.build(self.rows, self.ring, cfg.faults.arc_points)
        self.evidence = EvidenceRows(self.rows, self.arcs, cfg.faults, self.ring)
        self.tracker = SensorTracker(self.count, cfg.faults)
        self.model = SimulationModel.for_ring(self.ring, cfg.sim.cone_edge_db)
        # the pessimistic model: a narrower cone, so that an echo it predicts does not hinge
        # on the pose estimate or a grazing incidence (missing echoes are judged against it)
        margin = 2.0 * math.radians(cfg.faults.sure_margin_deg)
        narrow = replace(self.ring, cone=self.ring.cone - margin)
        self.sure_model = SimulationModel.for_ring(narrow, cfg.sim.cone_edge_db)
        # … and the permissive one: what a healthy sensor may hear (a wider cone, the
        # diffuse returns of rough walls) is not evidence against it
        wide = replace(self.ring, cone=self.ring.cone + margin)
        self.wide_model = SimulationModel.for_ring(wide, cfg.sim.cone_edge_db)
        self.prior_env = Environment.from_map(prior_map) if prior_map is not None else None
        loc = cfg.localization
        self.fire_offsets = np.asarray(
            (np.arange(self.count) % loc.firing_groups) * loc.firing_slot_s, dtype=np.float64
        )
        self._declared: set[int] = set()  # link / board level
        self._supply_bad = False
        self._pose_certain = True  # the pose is known well enough for the prior map's model
        self._heading_sd_deg = 0.0  # … and its heading σ (the squint search's gate)
        self._lost = False
        self._prev: tuple[float, Pose2] | None = None
        self._velocity = np.zeros(3)
        self._slam_key: FloatArray | None = None
        self._slam_env: Environment | None = None
        self._slam_sure_env: Environment | None = None
        # the firing groups (sensor s fires in slot s mod groups): crosstalk between members
        self._group_of = (
            np.arange(self.count, dtype=np.int64) % cfg.localization.firing_groups
            if cfg.faults.may_crosstalk else None
        )
        self._prev_lengths: FloatArray | None = None  # every echo of every path, last cycle
        self._nb_memory: list[tuple[FloatArray, BoolArray]] = []  # world ends, supporters
        self._heard = np.zeros((AVAIL_WINDOW, int(self.rows.pair_order.max()) + 1))
        self._listened = np.zeros_like(self._heard)
        # the window's sums, kept (counts: integers, exact in float64 in any order)
        self._heard_sum = np.zeros(self._heard.shape[1])
        self._listened_sum = np.zeros(self._heard.shape[1])
        self._k = 0
        # per recent cycle the model, the firing poses, the readings and what may be heard
        self._history: list[tuple[Environment, FloatArray, PairReadings, PossibleEchoes]] = []
        self._squint_views: dict[int, tuple[SensorRing, FloatArray, SensorRing]] = {}
        # … and the pessimistic model's distances with the paths simulated so far
        self._sim_cache: tuple[
            Environment, bytes, FloatArray, tuple[FloatArray, BoolArray] | None, PossibleEchoes
        ] | None = None
        self._diag: dict[int, Diagnosis] = {}
        self._board_mask = np.zeros(self.count, dtype=np.bool_)
        self._squint_steady = False
        self._odd = np.zeros((SQUINT_CYCLES, self.count), dtype=np.bool_)  # disagreeing rows
        self._searched = np.full(self.count, -SQUINT_CYCLES, dtype=np.int64)  # squint search
        self._blind: tuple[int, ...] | None = None
        self._motion_known = True  # assess(motion_known=…): this cycle's odometry
        # the decisions' time base (faults.evidence_period_s): the last cycle's and the last
        # evidence cycle's times, and that cycle's unassessed sensors
        self._t_cycle: float | None = None
        self._t_evidence: float | None = None
        self._unassessed: list[int] = []
        self.last: StepResults | None = None
        self.model_source: str | None = None

    # -- link / board level -----------------------------------------------------------------

    def _track(self, ev: FaultEvent) -> None:
        if ev.kind == "sensor_not_ok":
            if ev.severity == "cleared":
                self._declared.difference_update(ev.sensors)
            else:
                self._declared.update(ev.sensors)
        elif ev.kind == "supply_voltage":
            self._supply_bad = ev.severity != "cleared"

    # -- the simulation model -----------------------------------------------------------------

    def _model_env(
        self,
        pose: Pose2 | None,
        targets: Sequence[MapTarget] | None,
        lines: Sequence[ExtractedLine] | None,
    ) -> tuple[Environment | None, FloatArray | None]:
        v = self._velocity
        if pose is not None and self.prior_env is not None and self._pose_certain:
            self.model_source = "map"
            return self.prior_env, firing_poses(pose, v, self.fire_offsets)
        if pose is not None and targets:
            xy = np.array([pose.x, pose.y])
            # one pass over the map (it grows with the run): end points as one flat array
            ends = np.fromiter(
                chain.from_iterable(t.p1 + t.p2 for t in targets), np.float64, 4 * len(targets)
            ).reshape(-1, 4)
            near = kernels.nearby(_planes_xy(ends), xy, self.model.reach + 0.5)
            if near.segment_count:
                # the map's targets are refined every cycle by fractions of a mm: the model
                # (corners found in O(segments²)) is rebuilt only when a segment within reach
                # moved by SLAM_REUSE_M or the set changed
                key = np.concatenate([near.p1, near.p2], axis=1)
                old = self._slam_key
                if old is None or old.shape != key.shape or not np.all(
                    np.abs(old - key) <= SLAM_REUSE_M
                ):
                    self._slam_key = key
                    segs = zip(near.p1.tolist(), near.p2.tolist(), strict=True)
                    self._slam_env = environment_from_segments(
                        [((a[0], a[1]), (b[0], b[1])) for a, b in segs]
                    )
                    # what *must* be heard: bare planes (the model's corners are where built
                    # segments meet, not necessarily walls: a corner retro-reflects widely),
                    # shortened at both ends (a mapped segment's end points are uncertain)
                    self._slam_sure_env = _shortened(near, self.fcfg.slam_shrink_m)
                self.model_source = "slam"
                return self._slam_env, firing_poses(pose, v, self.fire_offsets)
        laser = [ln for ln in (lines or ()) if ln.method == "laser" and not ln.pseudo]
        if laser:
            self.model_source = "laser"
            env = environment_from_segments([(ln.p1, ln.p2) for ln in laser])
            return env, firing_poses(Pose2(0.0, 0.0, 0.0), v, self.fire_offsets)
        self.model_source = None
        return None, None

    @staticmethod
    def _heading_sd(cov: FloatArray) -> float:
        """1 σ of the heading (°) of a pose with covariance ``cov``; inf for a covariance
        that is not a finite 3 × 3."""
        c = np.asarray(cov, dtype=np.float64)
        if c.shape != (3, 3) or not np.all(np.isfinite(c)):
            return math.inf
        return math.degrees(math.sqrt(max(float(c[2, 2]), 0.0)))

    def _certain(self, cov: FloatArray, heading: float) -> bool:
        """Whether a pose with covariance ``cov`` (heading σ ``heading``, °) is known well
        enough to simulate the prior map from it (1 σ of heading and of the worst position
        direction)."""
        if not heading <= self.fcfg.model_heading_sigma_deg:
            return False
        c = np.asarray(cov, dtype=np.float64)
        # the position block's largest eigenvalue in closed form (symmetric 2 × 2; the lower
        # triangle, as eigvalsh reads it)
        a, d, b = float(c[0, 0]), float(c[1, 1]), float(c[1, 0])
        largest = 0.5 * (a + d) + math.hypot(0.5 * (a - d), b)
        return math.sqrt(max(largest, 0.0)) <= self.fcfg.model_position_sigma_m

    def _motion(self, t: float, pose: Pose2 | None) -> None:
        if pose is None:
            self._prev = None
            self._velocity = np.zeros(3)
            return
        if self._prev is not None and t > self._prev[0]:
            u = pose.relative_to(self._prev[1])
            dt = t - self._prev[0]
            self._velocity = np.array([u.x, u.y, u.theta]) / dt
        self._prev = (t, pose)

    def _evidence_due(self, t: float) -> bool:
        """Whether the cycle at ``t`` is evidence for the decisions: the first one, one about
        ``faults.evidence_period_s`` after the last evidence cycle (within half a cycle), or
        one after the clock went back. At the text's 250 ms cycle every cycle is."""
        period = self.fcfg.evidence_period_s
        prev, last = self._t_cycle, self._t_evidence
        self._t_cycle = t
        due = (period <= 0.0 or prev is None or last is None or t <= prev or t < last
               or t - last + 0.5 * (t - prev) >= period - 1e-6)  # times as sums of periods
        if due:
            self._t_evidence = t
        return due

    def _availability(self, real: PairReadings) -> BoolArray:
        """Neighbour orders heard somewhere on the ring lately (real data: no cross echoes)."""
        order = self.rows.pair_order
        k = self._k % AVAIL_WINDOW
        self._k += 1
        m = self._heard.shape[1]
        heard = np.bincount(order, real.status == 0, minlength=m)
        listened_now = np.bincount(order, real.status < 3, minlength=m)
        self._heard_sum += heard - self._heard[k]
        self._listened_sum += listened_now - self._listened[k]
        self._heard[k], self._listened[k] = heard, listened_now
        listened = self._listened_sum
        frac = self._heard_sum / np.maximum(listened, 1.0)
        return np.asarray((frac >= self.fcfg.path_availability_min) & (listened > 0))

    def _neighbour_model(
        self,
        lines: Sequence[ExtractedLine] | None,
        real: PairReadings,
        gone: BoolArray,
        pose: Pose2 | None,
        need: BoolArray | None = None,
    ) -> tuple[FloatArray | None, FloatArray | None]:
        """Per pair, the distance the sonar lines of this and the last
        ``neighbour_memory`` cycles predict for the sensors that heard nothing on any pair
        (beyond the text: the neighbourhood's geometry as a model, also with SLAM and without
        any model). Only lines supported by at least ``neighbour_min_paths`` paths of two or
        more sensors, none of them declared, count; earlier cycles' lines are moved by the
        pose estimate (none without one). A silent sensor supports none of this cycle's
        lines: the evidence is its neighbours' geometry, or its own and its neighbours' of
        the last cycles (a wall does not vanish from every path at once while the robot
        moves a few cm). One simulation of the silent sensors' paths (and one with the
        narrowed cone), robot frame, each sensor at its firing time. ``need``: the pairs
        whose prediction can count this cycle (the others are d_max, not simulated)."""
        fc = self.fcfg
        n = self.count
        if not fc.neighbour_model:
            return None, None
        # this cycle's lines as arrays: end points (L, 2) and who supports them (L, N)
        ends: list[tuple[float, float, float, float]] = []
        members: list[list[int]] = []
        for ln in lines or ():
            if ln.method == "laser" or ln.pseudo or len(ln.paths) < fc.neighbour_min_paths:
                continue
            who = kernels.supporters(ln.paths, n)
            if len(who) >= 2:
                ends.append((ln.p1[0], ln.p1[1], ln.p2[0], ln.p2[1]))
                members.append(who)
        e = np.array(ends, dtype=np.float64).reshape(-1, 4)
        w = np.zeros((len(members), n), dtype=np.bool_)
        if members:  # one assignment: (line, sensor) flat
            w.reshape(-1)[[j * n + k for j, who in enumerate(members) for k in who]] = True
        rows = self.rows
        quiet = kernels.quiet_sensors(rows, real, self.ring.range_max) & ~gone
        mask = quiet[rows.pair_a] | quiet[rows.pair_b]
        if need is not None:
            mask &= need
        # no prediction could count (evidence.cycle: rows without one): the memory only
        active = bool(quiet.any() and mask.any())
        past = self._nb_memory
        now = e.shape[0]
        if pose is None:
            past.clear()
        else:
            if not self._motion_known:
                # no odometry this cycle: the pose is a random walk from the last one, the
                # earlier lines moved by it would be walls where there are none (an odometry
                # gap at 4 Hz declared three healthy sensors dead, a blind sector)
                past.clear()
            c, s_ = math.cos(pose.theta), math.sin(pose.theta)
            x0, y0 = pose.x, pose.y
            # (c·x − s·y) + x0, (s·x + c·y) + y0 per end point: numpy's element-wise
            # operations in their order, on the few lines' floats directly
            world = np.array(
                [(c * ax - s_ * ay + x0, s_ * ax + c * ay + y0,
                  c * bx - s_ * by + x0, s_ * bx + c * by + y0)
                 for ax, ay, bx, by in e.tolist()], dtype=np.float64,
            ).reshape(-1, 4)
            if past and active:
                ow = np.concatenate([q for q, _ in past])
                om = np.concatenate([m_ for _, m_ in past])
                cycle_of = np.concatenate(
                    [np.zeros(now, np.int64)]
                    + [np.full(q.shape[0], j + 1, np.int64) for j, (q, _) in enumerate(past)]
                )
                # earlier cycles' lines into this cycle's robot frame
                dx, dy = ow[:, 0::2] - x0, ow[:, 1::2] - y0
                back = np.empty_like(ow)
                back[:, 0::2] = dx * c + dy * s_
                back[:, 1::2] = -dx * s_ + dy * c
                e = np.concatenate([e, back])
                w = np.concatenate([w, om])
            past.append((world, w[:now]))
            del past[: max(0, len(past) - fc.neighbour_memory)]
        if e.shape[0] == 0 or not active:
            return None, None
        # this cycle's lines; of the earlier cycles' only those a now silent sensor supported
        # (the others are seen again this cycle, or gone)
        use = ~(w & gone).any(axis=1) & ((np.arange(e.shape[0]) < now) | (w & quiet).any(axis=1))
        if e.shape[0] > now:
            # … and of those only walls seen in more than one cycle: a line of one cycle's
            # ghost or crosstalk echoes a sensor took part in is no wall it must hear next
            # (harsh noise, SLAM: a healthy sensor facing open space declared dead on it)
            use[now:] &= _seen_again(e, cycle_of)[now:]
        # the pessimistic model only (as for a missing echo against the map): the narrowed
        # cone on the lines shortened at both ends (an extracted line's end points are
        # uncertain; a wall that ends is not the sensor's fault), lines within reach only
        cut = fc.neighbour_shrink_m
        reach = fc.neighbour_expect_max_m + kernels.body_radius(self.ring)
        pa, pb = e[use, :2], e[use, 2:]
        ll = np.hypot(pb[:, 0] - pa[:, 0], pb[:, 1] - pa[:, 1])
        long_ = ll > 2.0 * cut + 0.02
        pa, pb, ll = pa[long_], pb[long_], ll[long_]
        u = (pb - pa) / ll[:, None]
        qa, qb = pa + cut * u, pb - cut * u
        near = kernels.point_segment_distance(np.zeros(2), qa, qb) <= reach
        if not near.any():
            return None, None
        planes = np.concatenate([qa[near], qb[near]], axis=1)
        poses = firing_poses(Pose2(0.0, 0.0, 0.0), self._velocity, self.fire_offsets)
        # a pair's distance is its path pair_ab's (simulated_pairs): those paths only
        subset = np.unique(rows.pair_ab[mask]).astype(np.int64)
        d_sure = self.sure_model.distances(_planes_xy(planes), poses, subset)
        nbm = np.where(mask, simulated_pairs(rows, self.ring, d_sure), self.ring.range_max)
        return np.asarray(nbm, np.float64), None

    # -- squint offset ------------------------------------------------------------------------

    def _squint_offset(self, i: int, lenient: bool = False, prefilter: bool = False
                       ) -> tuple[float, float, float, float] | None:
        """Heading offset of sensor i that best explains its recent readings (model search):
        (offset, its score, the score of the configured heading, the score of a dead
        sensor), scores summed over the last cycles (lower is better). ``lenient``: the
        configured heading also explains what a healthy sensor may hear there steadily
        (declaring a sensor on the search alone); else only its specular echoes (telling
        squint from dead in a sensor declared anyway, keeping a squinting one declared).
        ``prefilter`` (with ``lenient``): ``None`` where the specular scores alone already
        fail the declaration's tests (:meth:`_squint_may_pass`), before asking what may be
        heard."""
        if not self._history:
            return None
        rows = self.rows
        dmax = self.ring.range_max
        mine = (rows.pair_a == i) | (rows.pair_b == i)
        # pairs with a declared partner say nothing about i (masking)
        gone = self.tracker.declared | self._board_mask
        mine &= ~gone[rows.pair_a] & ~gone[rows.pair_b] | (rows.pair_a == rows.pair_b)
        mine = np.flatnonzero(mine)

        def score(sim: FloatArray, real: PairReadings) -> float:
            d = real.distance[mine]
            ok = real.status[mine] <= 1
            dd = np.abs(np.where(ok, d, 0.0) - sim)
            return float(np.sum(_squint_scores(dd, ok)))

        dead = sum(score(np.full(mine.size, dmax), real) for _, _, real, _ in self._history)
        # all trial headings in one simulation per cycle: K turned copies of sensor i appended
        # to the ring, its pairs' paths repeated with i replaced by each copy
        paths = self.ring.paths
        sub = np.unique(rows.pair_ab[mine])  # the paths its pairs are simulated on
        grid = np.radians(SQUINT_GRID_DEG)
        n, k = self.count, grid.shape[0]
        view = self._squint_view(i, grid)
        copies = (n + np.arange(k))[:, None]
        tx = np.where(paths.tx[sub] == i, copies, paths.tx[sub]).reshape(-1)
        rx = np.where(paths.rx[sub] == i, copies, paths.rx[sub]).reshape(-1)
        half = np.tile(paths.half_separation[sub], k)
        at = np.searchsorted(sub, rows.pair_ab[mine])
        per_pair: list[FloatArray] = []  # (K, pairs) score per cycle
        k0 = int(np.argmin(np.abs(SQUINT_GRID_DEG)))
        seen: list[tuple[FloatArray, FloatArray, BoolArray, PairReadings, PossibleEchoes]] = []
        for env, poses, real, may in self._history:
            px = np.concatenate([poses, np.repeat(poses[i : i + 1], k, axis=0)])
            d = self.model.pair_distances(env, px, tx, rx, half, ring=view).reshape(k, -1)
            sim = np.where(np.isfinite(d[:, at]), np.minimum(d[:, at], dmax), dmax)
            dist = real.distance[mine]
            ok = real.status[mine] <= 1
            dd = np.abs(np.where(ok, dist, 0.0)[None, :] - sim)
            seen.append((dd, dist, ok, real, may))
        if lenient and prefilter and not self._squint_may_pass(seen, k0, dead):
            return None
        for dd, dist, ok, _, may in seen:
            if lenient:
                # what may be heard, asked for the heard pairs only (the others keep dd)
                with np.errstate(invalid="ignore"):
                    h = np.flatnonzero(ok & (dist < dmax - 0.02))
                if h.size:
                    both = np.concatenate([rows.pair_ab[mine[h]], rows.pair_ba[mine[h]]])
                    dh = dist[h]
                    pos = _possible(np.concatenate([dh, dh]), may.at(both), self.fcfg.agree_m)
                    dd[k0, h[pos[: h.size] | pos[h.size:]]] = 0.0
            per_pair.append(_squint_scores(dd, ok))
        pp = np.array(per_pair)  # (H, K, pairs)
        pc = pp.sum(axis=2)
        totals = pc.sum(axis=0)
        jb = int(np.argmin(totals))
        # the gain must not hinge on one partner or pair: a squinting neighbour disturbs the
        # pairs it shares with a healthy sensor, which a turned cone of the healthy one may
        # explain
        gain = (pp[:, k0, :] - pp[:, jb, :]).sum(axis=0)
        partner = np.where(rows.pair_a[mine] == i, rows.pair_b[mine], rows.pair_a[mine])
        by_partner = np.bincount(partner, gain, minlength=self.count)
        by_partner[i] = 0.0  # its direct pair is its own, counted as a single pair below
        # … nor on one pair (a direct path grazing a wall flips with the pose error)
        rest = float(gain.sum() - max(0.0, float(by_partner.max()), float(gain.max())))
        # the turned cone must fit better in every cycle, not on the sum only
        self._squint_steady = bool(
            np.all(pc[:, jb] <= pc[:, k0] - SQUINT_DETECT_M / SQUINT_CYCLES)
            and 0 < jb < k - 1  # an optimum at the edge of the search is none
            and rest >= SQUINT_DETECT_M * len(self._history)
        )
        scores = [(float(t), float(g)) for t, g in zip(totals, SQUINT_GRID_DEG, strict=True)]
        best = min(scores)
        at0 = min(scores, key=lambda v: abs(v[1]))[0]
        # a flat wall fits a range of offsets alike: the centre of the run of offsets
        # within SQUINT_TIE_M per cycle of the best one around it
        tol = best[0] + SQUINT_TIE_M * len(self._history)
        j = [v[1] for v in scores].index(best[1])
        lo = hi = j
        while lo > 0 and scores[lo - 1][0] <= tol:
            lo -= 1
        while hi < len(scores) - 1 and scores[hi + 1][0] <= tol:
            hi += 1
        return 0.5 * (scores[lo][1] + scores[hi][1]), best[0], at0, dead

    def _squint_view(self, i: int, grid: FloatArray) -> SensorRing:
        """The ring with K turned copies of sensor i appended (the trial headings ``grid``),
        kept per sensor (a ring's and the grid's are fixed; the simulator keeps its mount
        tables per ring object)."""
        hit = self._squint_views.get(i)
        if hit is not None and hit[0] is self.ring and np.array_equal(hit[1], grid):
            return hit[2]
        m = self.ring.mounts[i]
        view = copy.copy(self.ring)
        object.__setattr__(view, "mounts", self.ring.mounts + tuple(
            SensorMount(m.x, m.y, m.heading + float(g)) for g in grid
        ))
        self._squint_views[i] = (self.ring, grid, view)
        return view

    def _squint_may_pass(
        self, seen: list[tuple[FloatArray, FloatArray, BoolArray, PairReadings, PossibleEchoes]],
        k0: int, dead: float,
    ) -> bool:
        """Whether the lenient squint search could still declare: its scores differ from the
        specular ones (``seen``: per cycle the distances' differences) only at the configured
        heading k0, lower there (what may be heard counts as agreement), so a turned cone
        that does not beat the specular configured heading by the declaration's margins
        (the best offset at k0 or the search's edge, a cycle where it fits worse, the best
        score not below the configured and the dead one by SQUINT_DETECT_M per cycle) cannot
        beat the lenient one: the same sums of the same non-negative scores, only k0's
        smaller, so the best offset and its score stay and k0's totals only fall."""
        pp = np.array([_squint_scores(dd, ok) for dd, _, ok, _, _ in seen])
        pc = pp.sum(axis=2)
        totals = pc.sum(axis=0)
        jb = int(np.argmin(totals))
        k = totals.shape[0]
        if jb == k0 or not 0 < jb < k - 1:
            return False
        if not np.all(pc[:, jb] <= pc[:, k0] - SQUINT_DETECT_M / SQUINT_CYCLES):
            return False
        margin = SQUINT_DETECT_M * len(seen)
        return not float(totals[jb]) > min(float(totals[k0]), dead) - margin

    def _squint_detect(self, ev: CycleEvidence, board: set[int]) -> dict[int, Diagnosis]:
        """Squint as evidence (beyond the text): a sensor with a bad pair verdict against a
        prior map in each of the last SQUINT_CYCLES cycles while it still hears is tested
        against turned cones; a turned cone that explains its readings clearly better (by
        SQUINT_DETECT_M per cycle) than the configured heading and than silence declares it
        squinting. At most one search per cycle (each costs one simulation per offset)."""
        k = self._k
        odd = ev.bad > 0
        if self.fcfg.squint_model_trigger and ev.model_dis is not None:
            odd |= ev.model_dis > 0  # … or the confirmed map disagreed, outvoted by an overlap
        self._odd[k % SQUINT_CYCLES] = odd
        if len(self._history) < SQUINT_CYCLES:
            return {}
        cand = [
            int(i) for i in np.flatnonzero(self._odd.sum(axis=0) >= SQUINT_CYCLES)
            if not self.tracker.declared[i] and int(i) not in board
            and self.tracker.cov_run[i] == 0  # a covered sensor rings: not a turned cone
            and not ev.direct_d[i] < self.fcfg.covered_max_m  # … nor when only it rings
            and k - self._searched[i] >= SQUINT_CYCLES and self._heard_lately(int(i))
        ]
        if not cand:
            return {}
        i = max(cand, key=lambda j: (int(ev.bad[j]), -j))
        self._searched[i] = k
        fit = self._squint_offset(i, lenient=True, prefilter=True)
        if fit is None:
            return {}
        off, best, at0, dead = fit
        margin = SQUINT_DETECT_M * len(self._history)
        if abs(off) < SQUINT_MIN_DEG or best > min(at0, dead) - margin:
            return {}
        if not self._squint_steady:
            return {}
        figures = {"squint_score": best, "configured_score": at0, "dead_score": dead}
        return {i: Diagnosis("squinting", off, "deg", figures)}

    def _heard_lately(self, i: int) -> bool:
        """Whether sensor i heard an echo on any of its pairs in the recent cycles."""
        rows = self.rows
        mine = (rows.pair_a == i) | (rows.pair_b == i)
        dmax = self.ring.range_max - 0.02
        for _, _, real, _ in self._history:
            st = real.status[mine]
            d = real.distance[mine]
            if ((st == 2) | ((st == 0) & (d < dmax))).any():  # NaN < dmax: False
                return True
        return False

    # -- the assessment -----------------------------------------------------------------------

    def assess(
        self,
        cycle: Cycle,
        link_events: Iterable[FaultEvent] = (),
        *,
        pose_lost: bool | None = None,
        now: float | None = None,
        pose: Pose2 | None = None,
        targets: Sequence[MapTarget] | None = None,
        lines: Sequence[ExtractedLine] | None = None,
        pose_cov: FloatArray | None = None,
        motion_known: bool = True,
    ) -> tuple[dict[str, Any], list[FaultEvent]]:
        """The confidence record of ``cycle`` and the fault events to record.

        ``link_events``: the link monitor's events since the previous call (passed through);
        ``pose_lost``: the localizer's ``lost`` flag (``None``: no estimate); ``pose``: the
        estimated pose at the cycle start (``None``: none or lost) and ``pose_cov`` its 3×3
        covariance (the prior map is no model at a pose less certain than
        ``faults.model_heading_sigma_deg`` / ``model_position_sigma_m``); ``targets``: the
        map being built (SLAM); ``lines``: this cycle's extracted lines (laser lines as a
        model); ``motion_known``: the robot's motion since the last cycle is known (odometry):
        else earlier cycles' lines are not moved into this one (the neighbourhood's memory).
        """
        self._motion_known = motion_known
        # a heading search needs the robot's own heading known better than the offsets it
        # tells apart (SQUINT_MIN_DEG): turned by an uncertain pose, the configured cone of
        # a healthy sensor is beaten by a turned one (maid body, harsh rectangle: the pose
        # 2.7° off at σ 4°, a healthy sensor declared squinting by +25°)
        self._heading_sd_deg = 0.0 if pose_cov is None else self._heading_sd(pose_cov)
        self._pose_certain = pose_cov is None or self._certain(pose_cov, self._heading_sd_deg)
        t_now = time.time() if now is None else now
        events = list(link_events)
        for ev in events:
            self._track(ev)
        if pose_lost is not None and pose_lost != self._lost:
            self._lost = pose_lost
            seq = {"seq": float(cycle.seq)}
            events.append(
                FaultEvent(t_now, "warning", "localization_lost", "localization lost", evidence=seq)
                if pose_lost
                else FaultEvent(
                    t_now, "cleared", "localization_lost", "localization recovered", evidence=seq
                )
            )
        ok_bits = np.ones(self.count, dtype=np.bool_)
        bits = np.asarray(cycle.sensor_ok, dtype=np.bool_)[: self.count]
        ok_bits[: bits.shape[0]] = bits
        board = set(self._declared) | set((~ok_bits).nonzero()[0].tolist())
        if self._supply_bad or not cycle.supply_ok:
            board = set(range(self.count))
        confidence: dict[str, Any] = {
            "simulation": None, "neighborhood": None, "overall": None,
            "threshold": None, "model": None,
        }
        unassessed: list[int] = []
        if self.fcfg.enabled:
            perceptual, unassessed, ev2 = self._perceptual(
                cycle, pose if not pose_lost else None, targets, lines, board, t_now, confidence
            )
            events += ev2
        else:
            perceptual = set()
            unassessed = [i for i in range(self.count) if i not in board]
        faulty = board | perceptual
        if not (self._supply_bad or not cycle.supply_ok):  # that one is critical by itself
            events += self._blind_sector(faulty, board, cycle.seq, t_now)
        confidence["faulty"] = sorted(faulty)
        confidence["unassessed"] = [i for i in unassessed if i not in faulty]
        return confidence, events

    def _perceptual(
        self,
        cycle: Cycle,
        pose: Pose2 | None,
        targets: Sequence[MapTarget] | None,
        lines: Sequence[ExtractedLine] | None,
        board: set[int],
        t_now: float,
        confidence: dict[str, Any],
    ) -> tuple[set[int], list[int], list[FaultEvent]]:
        fc = self.fcfg
        ring = self.ring
        self._motion(cycle.t, pose)
        # between evidence cycles (a ring faster than the text's 250 ms): this cycle's
        # confidences, the last evidence cycle's decisions
        due = self._evidence_due(cycle.t)
        length, listened = kernels.path_lengths(cycle, ring)
        real = kernels.pair_readings(self.rows, ring, length, listened, fc.consistency_m)
        env, poses = self._model_env(pose, targets, lines)
        sim = sure = sim_path = may = None
        if env is not None and poses is not None:
            # standing still (same model, poses within 1 mm / 0.06°): the same simulation
            key = (poses / POSE_QUANTUM).round().astype(np.int64).tobytes()
            c = self._sim_cache
            if c is not None and c[0] is env and c[1] == key:
                sim_path, sure_cached, may = c[2], c[3], c[4]
            else:
                sim_path, sure_cached = self.model.distances(env, poses), None
                may = PossibleEchoes(self.model, self.wide_model, env, poses,
                                     fc.may_rough_gain, self._group_of)
            sim = simulated_pairs(self.rows, ring, sim_path)
            # the pessimistic model only matters where an expected echo is missing
            silent = (real.status == 1) & (sim < ring.range_max - 0.02)
            if due and silent.any():
                # … on the pairs where evidence.cycle reads it: an echo expected, the pair
                # silent or heard only beyond reach (the others' entries are never read)
                st_, dm_ = real.status, ring.range_max - RANGE_EPS_M
                with np.errstate(invalid="ignore"):
                    far = (st_ == SILENT) | ((st_ == 0) & ~(real.distance < dm_))
                want = np.zeros(ring.paths.count, dtype=np.bool_)
                want[self.rows.pair_ab[far & (sim < dm_)]] = True
                if sure_cached is None:
                    sure_cached = (np.full(ring.paths.count, np.nan),
                                   np.zeros(ring.paths.count, dtype=np.bool_))
                todo = np.flatnonzero(want & ~sure_cached[1])
                sure_env = self._slam_sure_env if self.model_source == "slam" else env
                if todo.size and sure_env is not None:
                    d_s = self.sure_model.distances(sure_env, poses, todo)
                    table = sure_cached[0].copy()
                    table[todo] = d_s[todo]
                    sure_cached = (table, sure_cached[1] | want)
                sure = simulated_pairs(self.rows, ring, sure_cached[0])
            self._sim_cache = (env, key, sim_path, sure_cached, may)
        if env is not None and poses is not None and due:
            # what may be heard in three cycles on end: the diffuse returns at their mean
            # amplitude (the speckle changes from cycle to cycle as the robot moves)
            steady = PossibleEchoes(self.model, self.wide_model, env, poses,
                                    fc.may_rough_gain_steady, like=may)
            self._history.append((env, poses, real, steady))
            del self._history[:-SQUINT_CYCLES]
        elif env is None or poses is None:
            self._history.clear()
        res = confidences(self.rows, self.arcs, real, sim, fc.alpha_m, fc.sigma_rho_m)
        if fc.threshold is not None:
            res = replace(res, tf=np.full(self.count, fc.threshold))
        self.last = res
        confidence.update(
            simulation=_r(res.cs), neighborhood=_r(res.cn), overall=_r(res.co),
            threshold=_r(res.tf), model=self.model_source,
        )
        if not due:
            declared = {int(i) for i in np.flatnonzero(self.tracker.declared)}
            return declared, [i for i in self._unassessed if i not in declared], []
        self._board_mask = np.zeros(self.count, dtype=np.bool_)
        self._board_mask[sorted(board)] = True
        declared_mask = self.tracker.declared | self._board_mask
        avail = self._availability(real)
        # the lines' prediction counts only for a silent pair of an order heard on the ring
        # (and, with the prior map, one the map expects an echo on): evidence.cycle
        need_nb = (real.status == SILENT) & avail[self.rows.pair_order]
        if sim is not None and self.model_source == "map":
            need_nb &= sim < ring.range_max - RANGE_EPS_M
        nbm, nbm_sure = self._neighbour_model(lines, real, declared_mask, pose, need_nb)
        ev = self.evidence.cycle(
            real, sim, res.nb_x, ring.range_max, declared_mask, avail, sure=sure,
            sim_path=sim_path, nbm=nbm, nbm_sure=nbm_sure,
            model_complete=self.model_source == "map", may=may,
        )
        tests: dict[str, Any] = {}  # the reciprocity and time-base figures (one replace)
        if fc.reciprocity:
            lengths = kernels.all_lengths(cycle.tx, cycle.rx, cycle.tof_us, ring)
            rp, rx_ = reciprocity(
                self.rows, lengths, listened, self._prev_lengths, declared_mask,
                fc.consistency_m, fc.recip_persist_m, may=may,
                half_separation=ring.paths.half_separation, may_tol_m=fc.agree_m,
            )
            self._prev_lengths = lengths
            tests.update(recip_pairs=rp, recip_extra=rx_)
        if fc.scale_test:
            if not fc.reciprocity:
                lengths = kernels.all_lengths(cycle.tx, cycle.rx, cycle.tof_us, ring)
            sp_, sq_ = time_base(self.rows, lengths, declared_mask, fc.consistency_m, fc.scale_dev)
            tests.update(scale_pairs=sp_, scale_ratio=sq_)
        if tests:
            ev = replace(ev, **tests)
        new, back = self.tracker.update(ev)
        for i in list(back):
            # a squinting sensor's rows agree with its neighbours' (the turned cone hears real
            # walls): it is reintegrated only when a turned cone no longer explains its
            # readings better than the configured heading
            if self._diag.get(i, Diagnosis("dead")).kind == "squinting" and sim is not None:
                fit = self._squint_offset(i)
                if fit is not None:
                    off, best, at0, dead = fit
                    margin = SQUINT_MARGIN * len(self._history)
                    if abs(off) >= SQUINT_MIN_DEG and best < min(at0, dead) - margin:
                        self.tracker.force(i)
                        back.remove(i)
        squint: dict[int, Diagnosis] = {}
        if (sim is not None and self.model_source == "map" and fc.squint_search
                and self._heading_sd_deg <= fc.squint_heading_sigma_deg):
            squint = self._squint_detect(ev, board)
            for i in squint:
                self.tracker.force(i)
            new = sorted(set(new) | set(squint))
        events: list[FaultEvent] = []
        for i in new:
            if i in squint:
                self._diag[i] = squint[i]
                events.append(self._declare_event(i, squint[i], cycle, res, t_now))
                continue
            d = self.tracker.diagnose(i)
            if d.kind in ("squinting", "dead") and sim is not None and self._heard_lately(i):
                # a squinting sensor still hears, at distances that fit a turned cone: squint
                # when a turned cone explains the readings clearly better than the configured
                # one and than silence (a sensor that heard nothing cannot tell)
                fit = self._squint_offset(i)
                if fit is not None:
                    off, best, at0, dead = fit
                    margin = SQUINT_MARGIN * len(self._history)
                    if abs(off) >= SQUINT_MIN_DEG and best < min(at0, dead) - margin:
                        d = replace(
                            d, kind="squinting", size=off, unit="deg",
                            figures={**d.figures, "squint_score": best, "dead_score": dead},
                        )
                    elif d.kind == "squinting":
                        d = replace(d, size=off)
            self._diag[i] = d
            events.append(self._declare_event(i, d, cycle, res, t_now))
        for i in back:
            d = self._diag.pop(i, Diagnosis("dead"))
            events.append(
                FaultEvent(
                    t_now, "cleared", d.kind, f"sensor {i} healthy again: reintegrated",
                    (i,), {"seq": float(cycle.seq), "overall": float(res.co[i])},
                )
            )
        perceptual = set(self.tracker.declared.nonzero()[0].tolist())
        unassessed = [
            i for i in range(self.count)
            if ev.informative[i] < ev.need[i] and i not in perceptual
        ]
        self._unassessed = unassessed
        return perceptual, unassessed, events

    def _declare_event(
        self, i: int, d: Diagnosis, cycle: Cycle, res: StepResults, t_now: float
    ) -> FaultEvent:
        m = self.ring.mounts[i]
        size = ""
        if d.kind == "miscalibrated" and d.size is not None:
            size = f", times scaled by {d.size:.3f}"
        elif d.kind == "squinting" and d.size is not None:
            size = f", heading off by {d.size:+.1f}°"
        elif d.kind == "covered" and d.size is not None:
            size = f", rings at {d.size:.2f} m"
        elif d.kind == "intermittent" and d.size is not None:
            size = f", silent in {100.0 * d.size:.0f} % of the cycles"
        evidence: dict[str, float | str] = {
            "diagnosis": d.kind,
            "seq": float(cycle.seq),
            "t_cycle": float(cycle.t),
            "heading_deg": round(math.degrees(m.heading), 2),
            "x_m": m.x,
            "y_m": m.y,
            "overall": float(res.co[i]),
            "threshold": float(res.tf[i]),
            "neighborhood": float(res.cn[i]),
            **({"simulation": float(res.cs[i])} if res.cs is not None else {}),
            **d.figures,
        }
        if d.size is not None:
            evidence["size"] = float(d.size)
            evidence["size_unit"] = d.unit
        if self.model_source:
            evidence["model"] = self.model_source
        return FaultEvent(
            t_now, "warning", d.kind,
            f"sensor {i} {d.kind}{size}: excluded, continuing on the reduced sensor system",
            (i,), evidence,
        )

    def _blind_sector(
        self, faulty: set[int], board: set[int], seq: int, t_now: float
    ) -> list[FaultEvent]:
        """A sector of only board-level (not ok) sensors is the link monitor's entry."""
        mask = np.zeros(self.count, dtype=np.bool_)
        mask[list(faulty)] = True
        runs = sectors(mask, self.ring.closed) if faulty else []
        runs = [r for r in runs if not set(r) <= board]
        widest = max(runs, key=len) if runs else []
        limit = self.fcfg.blind_sector_max
        out: list[FaultEvent] = []
        if len(widest) > limit and self._blind is None:
            self._blind = tuple(widest)
            out.append(
                FaultEvent(
                    t_now, "critical", "blind_sector",
                    f"blind sector of {len(widest)} adjacent sensors "
                    f"({widest[0]}..{widest[-1]}) wider than {limit}: stop",
                    self._blind, {"seq": float(seq), "width": float(len(widest))},
                )
            )
        elif len(widest) <= limit and self._blind is not None:
            out.append(
                FaultEvent(
                    t_now, "cleared", "blind_sector",
                    f"blind sector {self._blind[0]}..{self._blind[-1]} closed",
                    self._blind, {"seq": float(seq), "width": float(len(widest))},
                )
            )
            self._blind = None
        return out

    @property
    def declared(self) -> list[int]:
        """Sensors declared faulty (debounced: link, board and perceptual) after the last cycle."""
        if self._supply_bad:
            return list(range(self.count))
        return sorted(self._declared | set(self.tracker.declared.nonzero()[0].tolist()))
