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

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.extraction.types import ExtractedLine
from sonard.faults.confidence import (
    ArcElements,
    PairReadings,
    StepResults,
    confidences,
    pair_readings,
    path_lengths,
    simulated_pairs,
)
from sonard.faults.diagnosis import Diagnosis, SensorTracker
from sonard.faults.events import FaultEvent
from sonard.faults.evidence import EvidenceRows
from sonard.faults.model import SimulationModel, environment_from_segments, firing_poses, nearby
from sonard.faults.rows import AssessmentRows
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorMount
from sonard.mapping.types import MapTarget
from sonard.maps.model import LineMap
from sonard.sim.environment import Environment

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SQUINT_GRID_DEG = np.arange(-35.0, 35.01, 2.5)
SQUINT_CYCLES = 3
AVAIL_WINDOW = 20
POSE_QUANTUM = np.array([1e-3, 1e-3, 1e-3])  # m, m, rad: poses this close simulate alike


def _r(v: FloatArray | None) -> list[float] | None:
    return None if v is None else [float(x) for x in np.round(v, 4).tolist()]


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
        self.prior_env = Environment.from_map(prior_map) if prior_map is not None else None
        loc = cfg.localization
        self.fire_offsets = np.asarray(
            (np.arange(self.count) % loc.firing_groups) * loc.firing_slot_s, dtype=np.float64
        )
        self._declared: set[int] = set()  # link / board level
        self._supply_bad = False
        self._lost = False
        self._prev: tuple[float, Pose2] | None = None
        self._velocity = np.zeros(3)
        self._slam_key: tuple[tuple[float, ...], ...] | None = None
        self._slam_env: Environment | None = None
        self._heard = np.zeros((AVAIL_WINDOW, int(self.rows.pair_order.max()) + 1))
        self._listened = np.zeros_like(self._heard)
        self._k = 0
        self._history: list[tuple[Environment, FloatArray, PairReadings]] = []
        self._sim_cache: tuple[Environment, bytes, FloatArray, FloatArray | None] | None = None
        self._diag: dict[int, Diagnosis] = {}
        self._blind: tuple[int, ...] | None = None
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
        if pose is not None and self.prior_env is not None:
            self.model_source = "map"
            return self.prior_env, firing_poses(pose, v, self.fire_offsets)
        if pose is not None and targets:
            xy = np.array([pose.x, pose.y])
            p1 = np.array([t.p1 for t in targets], dtype=np.float64).reshape(-1, 2)
            p2 = np.array([t.p2 for t in targets], dtype=np.float64).reshape(-1, 2)
            env = Environment(
                p1, p2, np.ones(len(p1), np.bool_), np.ones(len(p1), np.bool_),
                np.ones(len(p1)), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                np.zeros((0, 2), np.int64), np.zeros(0),
            )
            near = nearby(env, xy, self.model.reach + 0.5)
            if near.segment_count:
                key = tuple(tuple(np.round(np.concatenate([a, b]), 3).tolist())
                            for a, b in zip(near.p1, near.p2, strict=True))
                if key != self._slam_key:
                    self._slam_key = key
                    segs = zip(near.p1.tolist(), near.p2.tolist(), strict=True)
                    self._slam_env = environment_from_segments(
                        [((a[0], a[1]), (b[0], b[1])) for a, b in segs]
                    )
                self.model_source = "slam"
                return self._slam_env, firing_poses(pose, v, self.fire_offsets)
        laser = [ln for ln in (lines or ()) if ln.method == "laser" and not ln.pseudo]
        if laser:
            self.model_source = "laser"
            env = environment_from_segments([(ln.p1, ln.p2) for ln in laser])
            return env, firing_poses(Pose2(0.0, 0.0, 0.0), v, self.fire_offsets)
        self.model_source = None
        return None, None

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

    def _availability(self, real: PairReadings) -> BoolArray:
        """Neighbour orders heard somewhere on the ring lately (real data: no cross echoes)."""
        order = self.rows.pair_order
        k = self._k % AVAIL_WINDOW
        self._k += 1
        m = order.max() + 1
        self._heard[k] = np.bincount(order, real.status == 0, minlength=m)
        self._listened[k] = np.bincount(order, real.status < 3, minlength=m)
        listened = self._listened.sum(axis=0)
        frac = self._heard.sum(axis=0) / np.maximum(listened, 1.0)
        return np.asarray((frac >= self.fcfg.path_availability_min) & (listened > 0))

    # -- squint offset ------------------------------------------------------------------------

    def _squint_offset(self, i: int) -> float | None:
        """Heading offset of sensor i that best explains its recent readings (model search)."""
        if not self._history:
            return None
        rows = self.rows
        mine = np.flatnonzero((rows.pair_a == i) | (rows.pair_b == i))
        best: tuple[float, float] | None = None
        for deg in SQUINT_GRID_DEG:
            mounts = list(self.ring.mounts)
            m = mounts[i]
            mounts[i] = SensorMount(m.x, m.y, m.heading + math.radians(float(deg)))
            ring = replace(self.ring, mounts=tuple(mounts))
            model = replace(self.model, ring=ring)
            score = 0.0
            ids = ring.paths.lookup(self.ring.paths.tx, self.ring.paths.rx)
            for env, poses, real in self._history:
                got = model.distances(env, poses)
                # the turned sensor's cones may meet other neighbours: configured paths only
                path_d = np.where(ids >= 0, got[np.maximum(ids, 0)], np.nan)
                sim = simulated_pairs(rows, self.ring, path_d)[mine]
                d = real.distance[mine]
                st = real.status[mine]
                ok = st <= 1
                dd = np.abs(np.where(ok, d, 0.0) - sim)
                score += float(np.sum(np.where(ok, np.minimum(dd, 0.5), 0.25)))
            if best is None or score < best[0] - 1e-9:
                best = (score, float(deg))
        return None if best is None else best[1]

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
    ) -> tuple[dict[str, Any], list[FaultEvent]]:
        """The confidence record of ``cycle`` and the fault events to record.

        ``link_events``: the link monitor's events since the previous call (passed through);
        ``pose_lost``: the localizer's ``lost`` flag (``None``: no estimate); ``pose``: the
        estimated pose at the cycle start (``None``: none or lost); ``targets``: the map being
        built (SLAM); ``lines``: this cycle's extracted lines (laser lines as a model).
        """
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
        board = set(self._declared) | {int(i) for i in np.flatnonzero(~ok_bits)}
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
        length, listened = path_lengths(cycle, ring)
        real = pair_readings(self.rows, ring, length, listened, fc.consistency_m)
        env, poses = self._model_env(pose, targets, lines)
        sim = sure = sim_path = None
        if env is not None and poses is not None:
            # standing still (same model, poses within 1 mm / 0.06°): the same simulation
            key = np.round(poses / POSE_QUANTUM).astype(np.int64).tobytes()
            c = self._sim_cache
            if c is not None and c[0] is env and c[1] == key:
                sim_path, sure_cached = c[2], c[3]
            else:
                sim_path, sure_cached = self.model.distances(env, poses), None
            sim = simulated_pairs(self.rows, ring, sim_path)
            # the pessimistic model only matters where an expected echo is missing
            silent = (real.status == 1) & (sim < ring.range_max - 0.02)
            if silent.any():
                if sure_cached is None:
                    sure_cached = self.sure_model.distances(env, poses)
                sure = simulated_pairs(self.rows, ring, sure_cached)
            self._sim_cache = (env, key, sim_path, sure_cached)
            self._history.append((env, poses, real))
            del self._history[:-SQUINT_CYCLES]
        else:
            self._history.clear()
        res = confidences(self.rows, self.arcs, real, sim, fc.alpha_m, fc.sigma_rho_m)
        if fc.threshold is not None:
            res = replace(res, tf=np.full(self.count, fc.threshold))
        self.last = res
        confidence.update(
            simulation=_r(res.cs), neighborhood=_r(res.cn), overall=_r(res.co),
            threshold=_r(res.tf), model=self.model_source,
        )
        declared_mask = self.tracker.declared.copy()
        for b in board:
            declared_mask[b] = True
        avail = self._availability(real)
        ev = self.evidence.cycle(
            real, sim, res.nb_x, ring.range_max, declared_mask, avail, sure=sure,
            sim_path=sim_path,
            model_complete=self.model_source == "map",
        )
        new, back = self.tracker.update(ev)
        events: list[FaultEvent] = []
        for i in new:
            d = self.tracker.diagnose(i)
            if d.kind == "squinting" and sim is not None:
                off = self._squint_offset(i)
                if off is not None:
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
        perceptual = {int(i) for i in np.flatnonzero(self.tracker.declared)}
        unassessed = [
            i for i in range(self.count)
            if ev.informative[i] < ev.need[i] and i not in perceptual
        ]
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
        return sorted(self._declared | {int(i) for i in np.flatnonzero(self.tracker.declared)})
