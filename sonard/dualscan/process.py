"""One recorded scan through the Song & Tang chain (section III steps 2–3), pure."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.dualscan.camera import Camera, EdgeRules, match_boundaries
from sonard.dualscan.fused import FusedReadings, apply_constraints
from sonard.dualscan.geometry import DualScanner
from sonard.dualscan.record import DualScanRecord
from sonard.dualscan.walls import Wall, WallRules, extract_walls, fix_ends

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ScanSetup:
    """Everything the chain needs (from ``[dual-scanner]``)."""

    scanner: DualScanner
    walls: WallRules
    camera: Camera
    edges: EdgeRules


@dataclass(frozen=True, slots=True)
class ScanResult:
    """Fused readings, the walls (end points fixed by the camera when it saw boundaries),
    the sonar-only walls, the boundary bearings and the timing."""

    fused: FusedReadings
    walls: tuple[Wall, ...]
    sonar_walls: tuple[Wall, ...]
    boundaries: FloatArray
    timing_ms: dict[str, float]

    def record(self, seq: int, t: float, pose: dict[str, object] | None) -> dict[str, object]:
        """The result record (interfaces.md section 5, plus ``rejections``/``boundaries_rad``)."""
        return {"seq": seq, "t": t, "lines": [w.as_extracted().as_record() for w in self.walls],
                "pose": pose, "rejections": self.fused.rejections(),
                "boundaries_rad": [float(b) for b in self.boundaries],
                "timing_ms": self.timing_ms}


def process_scan(rec: DualScanRecord, images: Sequence[tuple[int, NDArray[np.uint8]]],
                 setup: ScanSetup) -> ScanResult:
    """Constraints, EDKF walls, camera boundaries and end points of one scan."""
    t0 = time.perf_counter()
    fused = apply_constraints(rec.angles, rec.d1, rec.d2, setup.scanner)
    walls = extract_walls(fused, setup.scanner, setup.walls)
    t1 = time.perf_counter()
    bounds: FloatArray = np.zeros(0)
    fixed = walls
    if images:
        shots = [(float(rec.angles[k]), img) for k, img in images]
        full = len(images) * setup.camera.every_steps >= rec.angles.size
        bounds = match_boundaries(shots, setup.camera, setup.edges, closed=full)
        fixed = fix_ends(walls, bounds, fused,
                         inward_rad=setup.scanner.half_beam + math.radians(2.0))
    t2 = time.perf_counter()
    return ScanResult(fused=fused, walls=tuple(fixed), sonar_walls=tuple(walls),
                      boundaries=bounds,
                      timing_ms={"sonar": 1e3 * (t1 - t0), "camera": 1e3 * (t2 - t1),
                                 "total": 1e3 * (t2 - t0)})
