"""Line extraction accuracy and speed on a simulated scenario's locations (dissertation 4.3.3).

For each location, noise seed and method (PSC, TR) the extracted lines are compared with the
true walls: the scenario's sonar-visible segments, collinear pieces joined, in the robot
frame of the true pose.

- A line **matches** a wall when |Δρ| ≤ 0.10 m, |Δθ| ≤ 10° and its segment overlaps the
  wall's extent along the wall (the extracted p1–p2 projected onto the wall's line must
  intersect the true extent, 0.05 m tolerance); among several, the wall minimising
  |Δρ|/3 cm + |Δθ|/3°. A line matching no wall is a false line. Every matched line's |Δρ|,
  |Δθ| enter the medians and maxima.
- **recall** = walls that got a matching line / walls seen by ≥ 6 echo paths (first echoes of
  the noise-free geometry whose feature is one of the wall's segments; the two directions of
  a cross pair count as two paths).
- **precision** = matching lines / all extracted lines.
- ``ms_per_cycle`` = median over cycles of EchoSet + PSC + TR on one cycle (best of
  ``--reps``), single-threaded BLAS.

Goals (issue 5): median |Δρ| ≤ 0.015 m, median |Δθ| ≤ 2°, max no worse than the
dissertation's (PSC 0.032 m / 7.4°, TR 0.036 m / 5.1°), recall ≥ 0.8, precision ≥ 0.9, and
PSC + TR ≤ 5 ms per cycle. ``goals_met`` of a method holds when its pooled metrics and its
metrics for every seed on its own meet them (and the time goal holds).

Prints a table per location, then one line of JSON:

    {"psc": {"median_drho_m", "max_drho_m", "median_dtheta_deg", "max_dtheta_deg",
             "recall", "precision", "lines", "false", "ms_median", "goals_met"},
     "tr": {...}, "ms_per_cycle": ..., "scenario": ..., "seeds": [...],
     "per_seed": {"1": {"psc": {...}, "tr": {...}}, ...}, "goals_met": ...}

    python tools/bench_extraction.py [--config C] [--scenario office] [--seeds N]
                                     [--first-seed S] [--no-noise] [--quiet]
                                     [--heading-offset DEG]

``--heading-offset DEG`` turns the robot at every location by DEG (the positions stay). The
scenarios' locations face the walls square, so every wall normal lies on a sensor axis (ring:
a multiple of 15°) and the set of paths that hear a wall is symmetric about its normal; an
offset that is not a multiple of the sensor spacing checks the figures away from that special
case (docs/extraction-tr.md section 11).

``--cycles N`` (default 1) takes N cycles at each location while the robot stands, and TR
extracts from the echoes of all N together (``stack_echoes``: one least-squares fit of the
readings of every cycle); PSC and the walls use the last cycle. The simulator's noise is
independent from cycle to cycle, a real ring's at a standing pose is not (the same surface
and the same multipath give much the same error), so N > 1 overstates what standing buys.

``--seeds N`` runs the noise seeds S … S + N − 1 (S = ``--first-seed``, default the
configuration's ``[sim] seed``, 1).

``--sim KEY=VALUE`` (repeatable) sets a ``[sim]`` key on top of the noise level, e.g.
``--noise harsh --sim rough_gain=0`` for the harsh level without rough-wall returns: the
error budget of the harsh goals by artefact (docs/extraction-psc.md, "Which harsh goals fail
and why").
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # "one core": set before numpy loads

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass, field, replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from sonard.config.load import load_config  # noqa: E402
from sonard.config.model import SonardConfig  # noqa: E402
from sonard.extraction import echo_set, tr_echo_set  # noqa: E402
from sonard.extraction.psc import extract_psc  # noqa: E402
from sonard.extraction.tr import extract_tr, stack_echoes  # noqa: E402
from sonard.extraction.types import ExtractedLine  # noqa: E402
from sonard.geometry.lines import Line  # noqa: E402
from sonard.geometry.pose import Pose2  # noqa: E402
from sonard.sim.noise import NOISE_LEVELS  # noqa: E402

GATE_RHO_M = 0.10
GATE_THETA_RAD = math.radians(10.0)
OVERLAP_TOL_M = 0.05
MIN_PATHS = 6
METHODS = ("psc", "tr")
GOALS = {  # method: (max |Δρ| m, max |Δθ| °) of the dissertation (4.3.3)
    "psc": (0.032, 7.4),
    "tr": (0.036, 5.1),
}
GOAL_MEDIAN_DRHO_M = 0.015
GOAL_MEDIAN_DTHETA_DEG = 2.0
GOAL_RECALL = 0.8
GOAL_PRECISION = 0.9
GOAL_MS = 5.0
# issue 14, at the harsh noise level (sonard.sim.noise.HARSH), on the ring and the wheelchair
HARSH_MEDIAN_DTHETA_DEG = 1.5
HARSH_MAX_DTHETA_DEG = 6.0
HARSH_MEDIAN_DRHO_M = 0.01
HARSH_RECALL = 0.85
HARSH_PRECISION = 0.95
ROOT = Path(__file__).resolve().parent.parent
BODY_CONFIG = {"wheelchair": str(ROOT / "config" / "wheelchair.toml")}
BODY_SCENARIO = {"ring": "office", "wheelchair": "corridor"}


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

    def add(self, other: Tally) -> None:
        self.drho += other.drho
        self.dtheta += other.dtheta
        self.walls += other.walls
        self.found += other.found
        self.lines += other.lines
        self.false += other.false
        self.ms += other.ms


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
    ends = np.array([ln.p1, ln.p2], dtype=np.float64)
    best: tuple[float, int, float, float] | None = None
    for k, w in enumerate(walls):
        drho = abs(ln.line.rho - w.line.rho)
        dth = abs(math.remainder(ln.line.theta - w.line.theta, 2 * math.pi))
        if drho > GATE_RHO_M or dth > GATE_THETA_RAD:
            continue
        t = _along(w.line, ends)
        if float(t.max()) < w.t_min - OVERLAP_TOL_M or float(t.min()) > w.t_max + OVERLAP_TOL_M:
            continue  # the segments do not overlap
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
    for _ in range(max(reps, 1)):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return out, best * 1e3


def summarise(tl: Tally, method: str, ms_per_cycle: float | None) -> dict[str, object]:
    """The metrics of one tally and whether they meet the goals."""
    dr, dt = np.array(tl.drho), np.array(tl.dtheta)
    out: dict[str, object] = {
        "median_drho_m": round(float(np.median(dr)), 5) if dr.size else None,
        "max_drho_m": round(float(dr.max()), 5) if dr.size else None,
        "median_dtheta_deg": round(float(np.median(dt)), 3) if dt.size else None,
        "max_dtheta_deg": round(float(dt.max()), 3) if dt.size else None,
        "recall": round(tl.found / tl.walls, 4) if tl.walls else None,
        "precision": round((tl.lines - tl.false) / tl.lines, 4) if tl.lines else None,
        "lines": tl.lines,
        "false": tl.false,
        "ms_median": round(float(np.median(tl.ms)), 3) if tl.ms else None,
    }
    max_dr, max_dt = GOALS[method]
    ok = bool(
        dr.size
        and float(np.median(dr)) <= GOAL_MEDIAN_DRHO_M
        and float(np.median(dt)) <= GOAL_MEDIAN_DTHETA_DEG
        and float(dr.max()) <= max_dr
        and float(dt.max()) <= max_dt
        and (tl.walls == 0 or tl.found / tl.walls >= GOAL_RECALL)
        and tl.lines
        and (tl.lines - tl.false) / tl.lines >= GOAL_PRECISION
        and (ms_per_cycle is None or ms_per_cycle <= GOAL_MS)
    )
    out["goals_met"] = ok
    return out


def evaluate(
    cfg: SonardConfig,
    scenario: str,
    seeds: list[int],
    *,
    noise: bool = True,
    reps: int = 5,
    out: Callable[[str], None] | None = print,
    heading_offset_deg: float = 0.0,
    cycles: int = 1,
) -> dict[str, object]:
    """Run the bench; ``out`` receives the table rows (None: silent). Returns the summary.
    ``heading_offset_deg`` turns the robot at every location (positions unchanged); TR uses
    the last ``cycles`` standing cycles at each location together."""
    from sonard.sim.scenarios import load_scenario
    from sonard.sim.simulator import Simulator  # the simulation side of the project

    scene = load_scenario(scenario)
    if heading_offset_deg:
        turn = math.radians(heading_offset_deg)
        scene = replace(scene, locations=tuple(
            Pose2(p.x, p.y, p.theta + turn) for p in scene.locations))

    per_seed: dict[int, dict[str, Tally]] = {}
    cycle_ms: list[float] = []
    if out is not None:
        out(
            f"{'loc':>4} {'seed':>4} {'meth':>5} {'lines':>5} {'walls6':>6} {'found':>5} "
            f"{'false':>5} {'max|dρ| m':>10} {'max|dθ| °':>10} {'ms':>6}"
        )
    for seed in seeds:
        tallies = per_seed.setdefault(seed, {m: Tally() for m in METHODS})
        sim = Simulator(
            cfg, scene, noise=noise, seed=seed, path="locations", cycles_per_location=cycles
        )
        env = sim.scenario.environment
        n_loc = len(sim.scenario.locations) or 1
        ring = sim.ring
        for loc in range(n_loc):
            earlier = [sim.cycle(loc * cycles + j) for j in range(cycles - 1)]
            sc = sim.cycle(loc * cycles + cycles - 1)
            walls = robot_walls(env.p1, env.p2, env.sonar_visible, sc.truth)
            seg_wall = {s: k for k, w in enumerate(walls) for s in w.segments}
            first = sc.echoes.feature[:, 0]
            support = np.zeros(len(walls), dtype=np.int64)
            for f in first[(first >= 0) & (first < sc.echoes.segment_count)]:
                if int(f) in seg_wall:
                    support[seg_wall[int(f)]] += 1
            seen6 = set(np.flatnonzero(support >= MIN_PATHS).tolist())
            t0 = time.perf_counter()
            echoes = echo_set(sc.cycle, ring, cfg.extraction)
            build_ms = (time.perf_counter() - t0) * 1e3
            tr_echoes = tr_echo_set(sc.cycle, ring, cfg.extraction, echoes)  # as extract()
            if earlier:  # the robot stood: the echoes of every cycle in one set
                tr_echoes = stack_echoes(
                    [tr_echo_set(c.cycle, ring, cfg.extraction, echo_set(
                        c.cycle, ring, cfg.extraction)) for c in earlier] + [tr_echoes])
            results = {
                "psc": _time(extract_psc, (echoes, ring, cfg.extraction.psc), reps),
                "tr": _time(extract_tr, (tr_echoes, ring, cfg.extraction.tr), reps),
            }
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
                if out is not None:
                    out(
                        f"{loc + 1:>4} {seed:>4} {m:>5} {len(lines):>5} {len(seen6):>6} "
                        f"{len(seen6 & found):>5} {false:>5} "
                        f"{max(drs, default=float('nan')):>10.4f} "
                        f"{max(dts, default=float('nan')):>10.2f} {ms:>6.2f}"
                    )
    ms_cycle = round(float(np.median(cycle_ms)), 3) if cycle_ms else None
    summary: dict[str, object] = {}
    seed_rows: dict[str, dict[str, dict[str, object]]] = {}
    for seed, tallies in per_seed.items():
        seed_rows[str(seed)] = {m: summarise(tl, m, None) for m, tl in tallies.items()}
    met: dict[str, bool] = {}
    for m in METHODS:
        pooled = Tally()
        for tallies in per_seed.values():
            pooled.add(tallies[m])
        row = summarise(pooled, m, ms_cycle)
        every = all(bool(rows[m]["goals_met"]) for rows in seed_rows.values())
        met[m] = bool(row["goals_met"]) and every
        row["goals_met"] = met[m]
        summary[m] = row
    summary["ms_per_cycle"] = ms_cycle
    summary["scenario"] = scenario
    summary["heading_offset_deg"] = heading_offset_deg
    summary["cycles"] = cycles
    summary["seeds"] = list(seeds)
    summary["per_seed"] = seed_rows
    summary["goals_met"] = all(met.values())
    return summary


def harsh_goals(summary: dict[str, object]) -> dict[str, bool]:
    """Issue 14's goals at the harsh level, per method (pooled figures)."""
    met: dict[str, bool] = {}
    for m in METHODS:
        row = summary[m]
        assert isinstance(row, dict)
        met[m] = bool(
            row["median_dtheta_deg"] is not None
            and row["median_dtheta_deg"] <= HARSH_MEDIAN_DTHETA_DEG
            and row["max_dtheta_deg"] <= HARSH_MAX_DTHETA_DEG
            and row["median_drho_m"] <= HARSH_MEDIAN_DRHO_M
            and (row["recall"] is None or row["recall"] >= HARSH_RECALL)
            and row["precision"] is not None
            and row["precision"] >= HARSH_PRECISION
        )
    return met


def sim_overrides(items: list[str]) -> dict[str, float]:
    """``KEY=VALUE`` strings as [sim] keys (float values); unknown keys are refused."""
    from sonard.config.sim import SimConfig

    out: dict[str, float] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in SimConfig.model_fields:
            raise SystemExit(f"--sim {item!r}: expected KEY=VALUE with a [sim] key")
        out[key] = float(value)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--config", default=None, help="the ring body's configuration")
    ap.add_argument("--scenario", default=None,
                    help="default: office (ring), corridor (wheelchair)")
    ap.add_argument("--seeds", type=int, default=1, help="number of noise seeds")
    ap.add_argument("--first-seed", type=int, default=None, help="default: [sim] seed")
    ap.add_argument("--reps", type=int, default=5, help="timing repetitions (minimum kept)")
    ap.add_argument("--no-noise", action="store_true")
    ap.add_argument("--noise", choices=("default", "harsh", "both"), default="default",
                    help="noise level (sonard.sim.noise.NOISE_LEVELS)")
    ap.add_argument("--body", choices=("ring", "wheelchair", "both"), default="ring",
                    help="ring: --config (xr4000); wheelchair: config/wheelchair.toml")
    ap.add_argument("--quiet", action="store_true", help="no per-location table")
    ap.add_argument("--heading-offset", type=float, default=0.0,
                    help="turn the robot at every location by this many degrees")
    ap.add_argument("--cycles", type=int, default=1,
                    help="standing cycles per location that TR uses together")
    ap.add_argument("--sim", action="append", default=[], metavar="KEY=VALUE",
                    help="a [sim] key set on top of the noise level (repeatable)")
    args = ap.parse_args(argv)
    extra = sim_overrides(args.sim)
    bodies = ("ring", "wheelchair") if args.body == "both" else (args.body,)
    levels = ("default", "harsh") if args.noise == "both" else (args.noise,)
    runs: dict[str, dict[str, object]] = {}
    for body in bodies:
        base = load_config(args.config if body == "ring" else BODY_CONFIG[body])
        scenario = args.scenario or BODY_SCENARIO[body]
        first = base.sim.seed if args.first_seed is None else args.first_seed
        seeds = list(range(first, first + max(args.seeds, 1)))
        for level in levels:
            cfg = base.model_copy(
                update={"sim": base.sim.model_copy(update={**NOISE_LEVELS[level], **extra})}
            )
            if not args.quiet:
                print(f"# body {body}, scenario {scenario}, noise {level}")
            summary = evaluate(
                cfg, scenario, seeds, noise=not args.no_noise, reps=args.reps,
                out=None if args.quiet else print, heading_offset_deg=args.heading_offset,
                cycles=max(args.cycles, 1),
            )
            summary["body"] = body
            summary["noise"] = level
            if level == "harsh":
                summary["harsh_goals_met"] = harsh_goals(summary)
            runs[f"{body}/{level}"] = summary
    print(f"{'run':>18} {'meth':>5} {'med|dρ|':>8} {'max|dρ|':>8} {'med|dθ|':>8} "
          f"{'max|dθ|':>8} {'recall':>7} {'prec':>7} {'ms':>6}")
    for name, sm in runs.items():
        for m in METHODS:
            r = sm[m]
            assert isinstance(r, dict)
            print(f"{name:>18} {m:>5} {r['median_drho_m']!s:>8} {r['max_drho_m']!s:>8} "
                  f"{r['median_dtheta_deg']!s:>8} {r['max_dtheta_deg']!s:>8} "
                  f"{r['recall']!s:>7} {r['precision']!s:>7} {r['ms_median']!s:>6}")
    if len(runs) == 1:
        print(json.dumps(next(iter(runs.values()))))
    else:
        harsh = [all(v.values()) for sm in runs.values()
                 if isinstance(v := sm.get("harsh_goals_met"), dict)]
        print(json.dumps({
            "runs": runs,
            "goals_met": all(bool(sm["goals_met"]) for sm in runs.values()),
            "harsh_goals_met": all(harsh) if harsh else None,
        }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
