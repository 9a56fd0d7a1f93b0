"""The per-cycle processing chain shared by the daemon and ``sonard replay``.

extraction (PSC, TR, laser) → EKF localisation against the prior map or the growing map
(SLAM, decoupled strategy of 5.4: localise first, then add what is new) → map fusion → fault
assessment (chapter 7; sensors declared faulty are left out of the next cycle's extraction).
Pure: no I/O, no asyncio; the daemon runs it in a worker thread.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.extraction import extract
from sonard.extraction.types import ExtractedLine
from sonard.faults.assessor import FaultAssessor
from sonard.faults.events import FaultEvent
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization import Localizer
from sonard.localization.relocalise import direct_ranges
from sonard.localization.slam import CoupledSlam
from sonard.localization.types import PoseEstimate
from sonard.mapping.global_map import GlobalMap
from sonard.mapping.types import MapTarget
from sonard.maps.model import LineMap
from sonard.sim.environment import Environment

# lines of these methods feed the EKF and the map; PSC and TR see the same walls, so only
# one sonar method is used for the pose to keep the measurements independent
POSE_METHODS: tuple[str, ...] = ("tr", "psc", "laser")


def prior_targets(m: LineMap) -> list[MapTarget]:
    """Stationary targets (cov ``None``) from a prior map, sonar-invisible segments left out."""
    out = []
    for k, s in enumerate(m.segments):
        if not s.sonar_visible:
            continue
        out.append(MapTarget(id=k, line=Line.through(s.p1, s.p2), p1=s.p1, p2=s.p2))
    return out


def uses_coupled_slam(cfg: SonardConfig, prior_map: LineMap | None) -> bool:
    """Whether the map is built in the filter's own state: no prior map and
    ``localization.slam = "coupled"`` (otherwise the GlobalMap builds it, decoupled)."""
    return prior_map is None and cfg.localization.slam == "coupled"


STAGES = ("extract", "ekf", "map", "faults")  # the chain's stages in order (timing_ms)


def stage_ms(marks: Sequence[float]) -> dict[str, float]:
    """ms of each of :data:`STAGES` between consecutive clock ``marks`` (one before the
    first stage, one after each), and the ``total``."""
    out = {s: 1e3 * (b - a) for s, a, b in zip(STAGES, marks[:-1], marks[1:], strict=True)}
    out["total"] = 1e3 * (marks[-1] - marks[0])
    return out


@dataclass(slots=True)
class CycleResult:
    """What one cycle produced; :meth:`record` is the result record (interfaces.md 5)."""

    seq: int
    t: float
    lines: list[ExtractedLine]
    estimate: PoseEstimate | None
    timing_ms: dict[str, float]
    confidence: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    events: list[FaultEvent] = field(default_factory=list)  # for the fault protocol
    # the stages of timing_ms (extract, ekf, map, faults, total) in CPU time of this process
    # (time.process_time): what the stage cost, without the time slices other processes took
    # on a shared machine; not part of the result record
    cpu_ms: dict[str, float] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        return {
            "seq": self.seq,
            "t": self.t,
            "lines": [ln.as_record() for ln in self.lines],
            "pose": None if self.estimate is None else self.estimate.as_record(),
            "confidence": self.confidence,
            "timing_ms": {k: round(v, 3) for k, v in self.timing_ms.items()},
        }


class CycleProcessor:
    """Runs one cycle through extraction, localisation and mapping; keeps the filter state."""

    def __init__(
        self,
        cfg: SonardConfig,
        prior_map: LineMap | None = None,
        methods: Sequence[str] | None = None,
        localize: bool = True,
        build_map: bool = True,
    ) -> None:
        self.cfg = cfg
        self.ring = cfg.sensors.ring()
        self.methods = tuple(methods) if methods is not None else tuple(cfg.extraction.methods)
        self.prior = prior_map
        self._prior_targets = prior_targets(prior_map) if prior_map is not None else None
        # with the ring the localizer undoes the motion between firing groups (20 ms apart)
        self.localizer: Localizer | None = None
        self.coupled: CoupledSlam | None = None  # coupled SLAM: pose and map in one filter
        self.global_map: GlobalMap | None = None
        if localize and build_map and uses_coupled_slam(cfg, prior_map):
            self.coupled = CoupledSlam(cfg.localization, cfg.mapping, ring=self.ring)
            self.localizer = self.coupled
        else:
            env = Environment.from_map(prior_map) if prior_map is not None else None
            self.localizer = (
                Localizer(cfg.localization, ring=self.ring, environment=env) if localize else None
            )
            self.global_map = GlobalMap(cfg.mapping) if build_map else None
        self.excluded: NDArray[np.bool_] = np.zeros(self.ring.count, dtype=np.bool_)
        self.pose_methods = tuple(m for m in POSE_METHODS if m in self.methods)[:1]
        self._pose_set = False
        self.assessor = FaultAssessor(cfg, prior_map)
        # SLAM targets first mapped in a cycle without odometry (docs/faults.md): no fault model
        self._known_ids: set[int] = set()
        self._blind_ids: set[int] = set()
        self.stage = ""  # the stage running now (read by the daemon's stuck-pipeline watch)

    @property
    def slam(self) -> bool:
        return self._prior_targets is None

    def targets(self) -> list[MapTarget]:
        if self._prior_targets is not None:
            return self._prior_targets
        if self.coupled is not None:
            return self.coupled.targets()
        return self.global_map.targets() if self.global_map is not None else []

    def _model_targets(self, odometry: bool) -> list[MapTarget] | None:
        """The map being built as the perceptual assessment's model: only in a cycle with
        odometry, and without the targets first mapped in a cycle without it — there the pose
        is a random walk from the last one, a wrong pose makes wrong targets, and their echoes
        are "missed" by sensors facing open space (docs/faults.md)."""
        if self._prior_targets is not None or not self.cfg.faults.enabled:
            return None
        targets = self.targets()
        ids = {t.id for t in targets}
        new = ids - self._known_ids
        self._known_ids = ids  # a target that comes back (fused, long again) is new again
        if new and not odometry:
            self._blind_ids |= new
        if not odometry:
            return None
        if not self._blind_ids:
            return targets
        return [t for t in targets if t.id not in self._blind_ids]

    def set_excluded(self, sensors: Sequence[int]) -> None:
        """Sensors declared faulty: their echo paths are left out from the next cycle on."""
        mask = np.zeros(self.ring.count, dtype=np.bool_)
        mask[[s for s in sensors if 0 <= s < self.ring.count]] = True
        self.excluded = mask

    def reset_pose(self, pose: Pose2) -> None:
        if self.localizer is not None:
            self.localizer.reset(pose)
            self._pose_set = True

    def relocalise(self) -> bool:
        """Find the pose from the prior map in the next cycles (docs/localization.md,
        *Relocalisation*); False without a prior map (SLAM has no map to search)."""
        if self.localizer is None or self._prior_targets is None:
            return False
        self.localizer.relocalise()
        self._pose_set = True
        return True

    def process(
        self,
        cycle: Cycle,
        odom: Pose2 | None = None,
        link_events: Sequence[FaultEvent] = (),
        now: float | None = None,
    ) -> CycleResult:
        """One cycle; ``link_events``: the link monitor's events since the last cycle (for the
        assessment), ``now``: the clock of the fault events (default: wall clock)."""
        t0, c0 = time.perf_counter(), time.process_time()
        steps: dict[str, float] = {}  # extract_echoes, extract_<method>
        self.stage = "extract"
        # sensors the board reports not ok are left out by the extraction itself
        lines = extract(
            cycle, self.ring, self.cfg.extraction, self.methods, self.excluded, timing=steps
        )
        t1, c1 = time.perf_counter(), time.process_time()
        self.stage = "ekf"
        estimate = None
        if self.localizer is not None:
            start = odom if odom is not None else cycle.odom
            if not self._pose_set and self.cfg.localization.relocalise_at_start:
                self.relocalise()
            if not self._pose_set and start is not None:
                # recorded odometry is world-aligned at the start (interfaces.md 3)
                self.reset_pose(start)
            used = [ln for ln in lines if ln.method in self.pose_methods and not ln.pseudo]
            if self._prior_targets is not None and self.coupled is None:
                # the relocalisation and the echo lost test want the direct echoes
                self.localizer.give_ranges(
                    direct_ranges(self.ring, cycle.tx, cycle.rx, cycle.tof_us)
                )
            # coupled SLAM matches against, updates and extends its own targets in step()
            estimate = self.localizer.step(
                cycle.t,
                odom if odom is not None else cycle.odom,
                used,
                None if self.coupled is not None else self.targets(),
            )
        t2, c2 = time.perf_counter(), time.process_time()
        self.stage = "map"
        if self.global_map is not None and estimate is not None and not estimate.lost:
            mapped = [ln for ln in lines if ln.method in self.pose_methods]
            if self.localizer is not None:
                mapped = self.localizer.deskewed(mapped)
            self.global_map.integrate(estimate, mapped, cycle.t)
        t3, c3 = time.perf_counter(), time.process_time()
        self.stage = "faults"
        lost = None if estimate is None else bool(estimate.lost)
        odometry = odom is not None or cycle.odom is not None
        confidence, events = self.assessor.assess(
            cycle, link_events, pose_lost=lost, now=now,
            pose=None if estimate is None or estimate.lost else estimate.pose,
            targets=self._model_targets(odometry),
            lines=lines, pose_cov=None if estimate is None else estimate.cov,
            motion_known=odometry,
        )
        self.set_excluded(self.assessor.declared)
        t4, c4 = time.perf_counter(), time.process_time()
        self.stage = ""
        timing = {**stage_ms((t0, t1, t2, t3, t4)), **steps}
        return CycleResult(cycle.seq, cycle.t, lines, estimate, timing, confidence, events=events,
                           cpu_ms=stage_ms((c0, c1, c2, c3, c4)))

    def line_map(self) -> LineMap | None:
        """The map built so far (consolidated), or ``None`` when not building one."""
        if self.coupled is not None:
            self.coupled.consolidate()
            return self.coupled.to_line_map()
        if self.global_map is None:
            return None
        self.global_map.consolidate()
        built: LineMap = self.global_map.to_line_map()
        return built
