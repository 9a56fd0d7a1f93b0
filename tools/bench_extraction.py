"""Line extraction accuracy and speed on the simulated office's 17 locations (dissertation 4.3.3).

For each location and method (PSC, TR): the extracted lines are matched to the true walls
(the scenario's sonar-visible segments, collinear pieces joined, in the robot frame of the
true pose). A line matches the wall minimising |Δρ|/3 cm + |Δθ|/3° among those within
0.10 m and 10° whose extent its midpoint falls in (±0.3 m); unmatched lines are false lines.
Recall counts the walls answered by ≥ 6 echo paths (first echoes of the noise-free geometry)
that got a line. Prints a table per location, then one line of JSON:

    {"psc": {"median_drho_m", "max_drho_m", "median_dtheta_deg", "max_dtheta_deg",
             "recall", "precision", "lines", "false"}, "tr": {...}, "ms_per_cycle": ...}

``ms_per_cycle`` is the median over cycles of PSC + TR on one cycle (EchoSet built once).

    python tools/bench_extraction.py [--config C] [--scenario office] [--seeds 1]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sonard.config.load import load_config
from sonard.extraction import echo_set
from sonard.extraction.psc import extract_psc
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2

GATE_RHO_M = 0.10
GATE_THETA_RAD = math.radians(10.0)
EXTENT_MARGIN_M = 0.3
MIN_PATHS = 6
METHODS = ("psc", "tr")


@dataclass(slots=True)
class Wall:
    """Collinear sonar-visible map segments, as one robot-frame line with its extent."""

    line: Line
    t_min: float
    t_max: float
    segments: list[int] = field(default_factory=list)


@dataclass(slots=True)
class Tally:
    drho: list[float] = field(default_factory=list)
    dtheta: list[float] = field(default_factory=list)
    walls: int = 0
    found: int = 0
    lines: int = 0
    false: int = 0
    ms: list[float] = field(default_factory=list)


def _along(line: Line, p: np.ndarray) -> np.ndarray:
    return -p[..., 0] * math.sin(line.theta) + p[..., 1] * math.cos(line.theta)


def robot_walls(p1: np.ndarray, p2: np.ndarray, visible: np.ndarray, pose: Pose2) -> list[Wall]:
    """Sonar-visible segments in the robot frame, collinear pieces joined into one wall."""
    walls: list[Wall] = []
    for s in np.flatnonzero(visible):
        a = pose.to_local(p1[s][None, :])[0]
        b = pose.to_local(p2[s][None, :])[0]
        line = Line.through((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))
        ta, tb = sorted(_along(line, np.array([a, b])).tolist())
        for w in walls:
            same = abs(w.line.rho - line.rho) < 0.01 and abs(
                math.remainder(w.line.theta - line.theta, 2 * math.pi)
            ) < math.radians(0.5)
            if same:
                w.t_min, w.t_max = min(w.t_min, ta), max(w.t_max, tb)
                w.segments.append(int(s))
                break
        else:
            walls.append(Wall(line, ta, tb, [int(s)]))
    return walls


def match(ln: ExtractedLine, walls: list[Wall]) -> tuple[int, float, float] | None:
    """(wall index, |Δρ|, |Δθ|) of the best matching wall, or None (a false line)."""
    mid = 0.5 * (np.array(ln.p1) + np.array(ln.p2))
    best: tuple[float, int, float, float] | None = None
    for k, w in enumerate(walls):
        drho = abs(ln.line.rho - w.line.rho)
        dth = abs(math.remainder(ln.line.theta - w.line.theta, 2 * math.pi))
        if drho > GATE_RHO_M or dth > GATE_THETA_RAD:
            continue
        t = float(_along(w.line, mid))
        if not w.t_min - EXTENT_MARGIN_M <= t <= w.t_max + EXTENT_MARGIN_M:
            continue
        score = drho / 0.03 + dth / math.radians(3.0)
        if best is None or score < best[0]:
            best = (score, k, drho, dth)
    return None if best is None else (best[1], best[2], best[3])


def _time(
    fn: Callable[..., list[ExtractedLine]], args: tuple[object, ...], reps: int
) -> tuple[list[ExtractedLine], float]:
    """The result of fn(*args) and its best time in ms over ``reps`` runs."""
    out: list[ExtractedLine] = []
    best = math.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return out, best * 1e3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None)
    ap.add_argument("--scenario", default="office")
    ap.add_argument("--seeds", type=int, default=1, help="noise seeds per location")
    ap.add_argument("--reps", type=int, default=5, help="timing repetitions (minimum kept)")
    ap.add_argument("--no-noise", action="store_true")
    args = ap.parse_args(argv)

    from sonard.sim.simulator import Simulator  # the simulation side of the project

    cfg = load_config(args.config)
    try:
        from sonard.extraction.tr import extract_tr
    except ImportError:
        extract_tr = None  # type: ignore[assignment]
    tallies = {m: Tally() for m in METHODS}
    cycle_ms: list[float] = []
    print(
        f"{'loc':>4} {'seed':>4} {'meth':>5} {'lines':>5} {'walls6':>6} {'found':>5} "
        f"{'false':>5} {'max|dρ| m':>10} {'max|dθ| °':>10} {'ms':>6}"
    )
    for seed in range(args.seeds):
        sim = Simulator(
            cfg,
            args.scenario,
            noise=not args.no_noise,
            seed=cfg.sim.seed + seed,
            path="locations",
            cycles_per_location=1,
        )
        env = sim.scenario.environment
        n_loc = len(sim.scenario.locations) or 1
        for loc in range(n_loc):
            sc = sim.cycle(loc)
            walls = robot_walls(env.p1, env.p2, env.sonar_visible, sc.truth)
            seg_wall = {s: k for k, w in enumerate(walls) for s in w.segments}
            first = sc.echoes.feature[:, 0]
            support = np.zeros(len(walls), dtype=np.int64)
            for f in first[(first >= 0) & (first < sc.echoes.segment_count)]:
                if int(f) in seg_wall:
                    support[seg_wall[int(f)]] += 1
            seen6 = set(np.flatnonzero(support >= MIN_PATHS).tolist())
            ring = sim.ring
            t0 = time.perf_counter()
            echoes = echo_set(sc.cycle, ring, cfg.extraction)
            build_ms = (time.perf_counter() - t0) * 1e3
            results: dict[str, tuple[list[ExtractedLine], float]] = {
                "psc": _time(extract_psc, (echoes, ring, cfg.extraction.psc), args.reps)
            }
            if extract_tr is not None:
                results["tr"] = _time(extract_tr, (echoes, ring, cfg.extraction.tr), args.reps)
            cycle_ms.append(build_ms + sum(ms for _, ms in results.values()))
            for m, (lines, ms) in results.items():
                tl = tallies[m]
                tl.ms.append(ms)
                found: set[int] = set()
                false = 0
                drs: list[float] = []
                dts: list[float] = []
                for ln in lines:
                    hit = match(ln, walls)
                    if hit is None:
                        false += 1
                        continue
                    found.add(hit[0])
                    drs.append(hit[1])
                    dts.append(math.degrees(hit[2]))
                tl.drho += drs
                tl.dtheta += dts
                tl.walls += len(seen6)
                tl.found += len(seen6 & found)
                tl.lines += len(lines)
                tl.false += false
                print(
                    f"{loc + 1:>4} {seed:>4} {m:>5} {len(lines):>5} {len(seen6):>6} "
                    f"{len(seen6 & found):>5} {false:>5} "
                    f"{max(drs, default=float('nan')):>10.4f} "
                    f"{max(dts, default=float('nan')):>10.2f} {ms:>6.2f}"
                )
    summary: dict[str, object] = {}
    for m, tl in tallies.items():
        if not tl.ms:
            summary[m] = None
            continue
        dr, dt = np.array(tl.drho), np.array(tl.dtheta)
        summary[m] = {
            "median_drho_m": round(float(np.median(dr)), 5) if dr.size else None,
            "max_drho_m": round(float(dr.max()), 5) if dr.size else None,
            "median_dtheta_deg": round(float(np.median(dt)), 3) if dt.size else None,
            "max_dtheta_deg": round(float(dt.max()), 3) if dt.size else None,
            "recall": round(tl.found / tl.walls, 4) if tl.walls else None,
            "precision": round((tl.lines - tl.false) / tl.lines, 4) if tl.lines else None,
            "lines": tl.lines,
            "false": tl.false,
            "ms_median": round(float(np.median(tl.ms)), 3),
        }
    summary["ms_per_cycle"] = round(float(np.median(cycle_ms)), 3)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
