"""Fault detection bench (issue #11): every sensor fault kind, several positions and scenes.

    OPENBLAS_NUM_THREADS=1 python tools/bench_faults.py [--positions 6] [--cycles 24]
                                                        [--onset 8] [--quiet]

Cycles come from the simulator (sonard.sim.simulator: echo model, echo noise, firing groups
along the motion, odometry drift) and run through the same per-cycle chain as the daemon and
``sonard replay`` (sonard.pipeline.CycleProcessor, fault assessment included). A fault is
injected from cycle ``--onset`` on (the cycles before come from the same simulator without
it: same seed, same odometry), so a SLAM map exists when it starts.

Scenes: ``standing`` (office, static at the start pose, prior map), ``driving`` (office
drive, prior map), ``slam`` (office drive, no prior map: the model is the map being built),
``corridor`` (corridor drive, SLAM). Noise: the simulator's default and twice it (σ of the
times of flight, dropout and spurious echo probabilities doubled).

Figures per fault kind: detection rate (declared with the right kind before the run ends),
latency in cycles after the onset (declared at cycle k → k − onset + 1), the same among the
*assessable* runs — decided from the simulator's noise-free truth, not by the assessor: the
fault changed what the sensor's paths measure within the goal window (a dead, miscalibrated
or intermittent sensor had an echo to lose or scale; a squinting one reads a first echo
that differs by more than 2·agree_m, or hears where it would not, or not where it would;
covered and hallucinating sensors always are). A miscalibrated sensor whose scaled echoes
all fall past the 12 ms measuring window has nothing scaled to measure (its received
directions are silent): not assessable as miscalibrated. For the kinds that lose or scale
echoes (dead, intermittent, miscalibrated) the bench also notes whether an echo survives the
tolerance of the cone — is there with every cone narrowed by 2·``faults.sure_margin_deg`` (the
noise-free truth of the true ring and world). Runs whose echoes are only at a cone's edge
stay assessable (that margin is the assessor's own parameter, so it must not define the
denominator); they are marked "cone edge only" among the misses and the figures without them
are printed as well (``…_robust``). A run that is not assessable is still scored: the faulty
sensor must never be reported healthy (neither ``faulty`` nor ``unassessed``) after the onset
on no evidence (``unassessable_runs_reported_healthy``, over the not assessable runs of dead,
covered and intermittent sensors); ``runs_reported_healthy`` counts it over every run of a
kind (reported healthy in some cycle after the onset, before it was declared). A dead
sensor with nothing within range cannot be found by any method: such runs are counted and
reported, not hidden; the
assessor's own count (``assessed``: not ``unassessed`` in at least one cycle) is printed
too. Diagnosis accuracy
(kind; size within 20 % for miscalibrated (scale − 1) and squinting (offset)), and false
alarms per 10,000 faultless sensor-cycles (every sensor of the faultless runs, and the
sensors other than the faulty one in the fault runs, neighbours included; the two neighbours
of the faulty sensor are also counted on their own). ``timing_ms``: median of
``timing_ms.faults`` (wall clock, noisy on a shared machine) and of the assessment's thread
CPU time.

Goals (issue #11): dead, covered, hallucinating declared within 3 cycles, 30 % miscalibration
and 20° squint within 8, in ≥ 99 % of the runs, each with its kind; zero false alarms over
≥ 20,000 faultless sensor-cycles; median fault assessment ≤ 1 ms. Last line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sonard.config.model import SonardConfig
from sonard.geometry.ring import SensorRing
from sonard.pipeline import CycleProcessor
from sonard.sim.acoustics import simulate_echoes
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import SimCycle, Simulator

# kind, parameter, latency goal (cycles), size truth (None: no size)
FAULTS: list[tuple[str, float, int, float | None]] = [
    ("dead", 0.0, 3, None),
    ("covered", 1300.0, 3, None),
    ("hallucinating", 1.0, 3, None),
    ("miscalibrated", 1.3, 8, 1.3),
    ("squinting", 20.0, 8, 20.0),
    ("intermittent", 0.3, 24, None),
]
AGREE_M = SonardConfig().faults.agree_m
WINDOW_M = 12000.0e-6 * SonardConfig().sensors.ring().speed_of_sound  # 12 ms window (3.2)
SCENES = {
    "standing": ("office", "static", True),
    "driving": ("office", "drive", True),
    "slam": ("office", "drive", False),
    "corridor": ("corridor", "drive", False),
}


@dataclass
class Run:
    scene: str
    noise: float
    kind: str
    sensor: int
    declared_at: int | None
    diag_kind: str | None
    size: float | None
    false_alarms: int
    faultless_sensor_cycles: int
    assessable: bool = True  # physically: the fault changed what its paths measure (truth)
    assessed: bool = True  # the assessor had evidence after the onset (not unassessed)
    neighbour_false_alarms: int = 0  # of the two sensors next to the faulty one
    neighbour_sensor_cycles: int = 0
    truth_paths: int = 0  # noise-free: the sensor's paths with an echo in the goal window (max)
    truth_near_m: float = float("inf")  # … nearest first echo (half the acoustic length)
    first_assessed: int | None = None  # cycle after the onset with a verdict (1-based)
    edge_only: bool = False  # assessable, but its echoes only at the edge of its cone
    healthy_cycles: int = 0  # cycles after the onset reported healthy before it was declared
    # squinting: the turned sensor hears nothing on any of its paths in the whole goal window
    # (noise-free truth of the faulty twin) — in those cycles no different from a dead one
    silent_truth: bool = False


def reason(r: Run, goal: int, onset: int) -> str | None:
    """Why a fault run missed its goal (None: within it)."""
    if r.declared_at is not None:
        lat = r.declared_at - onset + 1
        if r.diag_kind != r.kind:
            return f"wrong kind ({r.diag_kind})"
        if lat > goal:
            return "declared late"
        return None
    if not r.assessable:
        return "not assessable"
    why = "never" if r.assessed else "unassessed"
    return f"{why} (cone edge only)" if r.edge_only else why


def _why(r: Run, goal: int, onset: int) -> str | None:
    why = reason(r, goal, onset)
    return f"{why} (turned: silent)" if why is not None and r.silent_truth else why


def config(noise: float) -> SonardConfig:
    cfg = SonardConfig()
    s = cfg.sim
    sim = s.model_copy(
        update={
            "tof_sigma_us": s.tof_sigma_us * noise,
            "dropout_prob": min(1.0, s.dropout_prob * noise),
            "spurious_prob": min(1.0, s.spurious_prob * noise),
        }
    )
    return cfg.model_copy(update={"sim": sim})


def _first(echoes_m: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Noise-free first echo lengths of the masked paths (inf: none)."""
    v = echoes_m[mask, 0]
    return np.where(np.isfinite(v), v, np.inf)


def robust_first(sim: Simulator, k: int, sensor: int) -> np.ndarray:
    """Noise-free first echo lengths of ``sensor``'s paths in cycle ``k`` with every cone
    narrowed by 2·``faults.sure_margin_deg`` (inf: none): the echoes that survive the
    mounting and pose tolerance (an echo only at the edge of a cone is not one a healthy
    sensor can be relied on to hear)."""
    ring = sim.ring
    margin = 2.0 * math.radians(SonardConfig().faults.sure_margin_deg)
    narrow = replace(sim.true_ring, cone=ring.cone - margin)
    geo = simulate_echoes(
        narrow, sim.scenario.environment, sim.sensor_poses(k * sim.period),
        radiation=sim.radiation,
    )
    paths = narrow.paths
    return _first(geo.length_m, (paths.tx == sensor) | (paths.rx == sensor))


def changed(kind: str, sensor: int, a: SimCycle, b: SimCycle, ring: SensorRing,
            true_ring: SensorRing, scale: float | None = None) -> bool:
    """Whether the fault physically changes what ``sensor``'s paths measure this cycle
    (noise-free truth of both twins): a dead sensor in front of nothing within range, or a
    squinting one whose turned cone sees the same wall at the same distance, cannot be found
    by any method (counted as not assessable, and reported)."""
    if kind in ("covered", "hallucinating"):
        return True  # they add echoes
    paths = ring.paths
    mine = (paths.tx == sensor) | (paths.rx == sensor)
    if kind == "miscalibrated":
        mine = paths.rx == sensor
    h = _first(a.echoes.length_m, mine)
    if kind == "miscalibrated" and scale is not None:
        # a scaled echo past the measuring window is lost, not scaled: nothing to measure
        # the time base with (that path just looks silent one way)
        h = np.where(h * scale <= WINDOW_M, h, np.inf)
    if kind != "squinting":
        return bool(np.isfinite(h).any())
    ids = true_ring.paths.lookup(paths.tx, paths.rx)
    full = np.full(paths.count, np.inf)
    got = b.echoes.length_m[np.maximum(ids, 0), 0]
    full[ids >= 0] = np.where(np.isfinite(got[ids >= 0]), got[ids >= 0], np.inf)
    f = full[mine]
    both = np.isfinite(h) & np.isfinite(f)
    gap = np.abs(np.where(both, h, 0.0) - np.where(both, f, 0.0))
    diff = np.where(both, gap > 2.0 * AGREE_M, np.isfinite(h) != np.isfinite(f))
    return bool(diff.any())


def run_case(
    scene: str, noise: float, spec: str | None, cycles: int, onset: int, seed: int,
    goal: int = 3,
) -> tuple[Run, list[float]]:
    cfg = config(noise)
    name, path, prior = SCENES[scene]
    scen = load_scenario(name)
    healthy = Simulator(cfg, scen, faults=FaultSet(), seed=seed, path=path)
    faulty = Simulator(
        cfg, scen, faults=FaultSet.parse([spec] if spec else []), seed=seed, path=path
    )
    proc = CycleProcessor(cfg, scen.map if prior else None)
    cpu: list[float] = []
    assess = proc.assessor.assess

    def timed(*a: Any, **kw: Any) -> Any:
        t = time.thread_time()
        out = assess(*a, **kw)
        cpu.append(1e3 * (time.thread_time() - t))
        return out

    proc.assessor.assess = timed  # type: ignore[method-assign]
    sensor = int(spec.split(":")[0]) if spec else -1
    declared_at = None
    diag_kind = None
    size = None
    fa = 0
    clean = 0
    timing = []
    fa_sensors: set[int] = set()
    nfa = 0
    nclean = 0
    n = proc.ring.count
    nbrs = {(sensor - 1) % n, (sensor + 1) % n} if spec else set()
    assessed = False
    assessable = False
    first_assessed: int | None = None
    robust_echo = False  # an echo in the goal window that survives the cone tolerance
    turned_heard = False  # squinting: the faulty twin's truth has an echo on its paths
    healthy_cycles = 0
    truth_paths = 0
    truth_near = float("inf")
    kind = spec.split(":")[1] if spec else "none"
    true_ring = faulty.true_ring
    for k in range(cycles):
        a = healthy.cycle(k)
        b = faulty.cycle(k)
        sc = b if (spec and k >= onset) else a
        res = proc.process(sc.cycle, now=float(k))
        timing.append(res.timing_ms["faults"])
        for ev in res.events:
            if ev.severity == "cleared" or not ev.sensors:
                continue
            if ev.kind in ("blind_sector", "localization_lost"):
                continue
            for s in ev.sensors:
                if s == sensor and k >= onset and declared_at is None:
                    declared_at = k
                    diag_kind = ev.kind
                    v = ev.evidence.get("size")
                    size = float(v) if isinstance(v, (int, float)) else None
                elif s != sensor:
                    fa_sensors.add(s)
        faulty_now = set(res.confidence["faulty"]) if res.confidence else set()
        if (spec and k >= onset and declared_at is None and res.confidence
                and sensor not in res.confidence["unassessed"] and sensor not in faulty_now):
            healthy_cycles += 1
        if spec and k >= onset and res.confidence and sensor not in res.confidence["unassessed"]:
            if not assessed:
                first_assessed = k - onset + 1
            assessed = True
        if spec and onset <= k < onset + goal:
            if kind in ("dead", "intermittent", "miscalibrated") and not robust_echo:
                robust_echo = bool(np.isfinite(robust_first(healthy, k, sensor)).any())
            if not assessable:
                assessable = changed(
                    kind, sensor, a, b, proc.ring, true_ring,
                    float(spec.split(":")[2]) if kind == "miscalibrated" else None,
                )
            if kind == "squinting" and not turned_heard:
                tp = true_ring.paths
                turned_heard = bool(
                    np.isfinite(_first(b.echoes.length_m, (tp.tx == sensor) | (tp.rx == sensor)))
                    .any()
                )
            paths = proc.ring.paths
            h = _first(a.echoes.length_m, (paths.tx == sensor) | (paths.rx == sensor))
            fin = h[np.isfinite(h)]
            truth_paths = max(truth_paths, int(fin.size))
            if fin.size:
                truth_near = min(truth_near, 0.5 * float(fin.min()))
        for s in range(proc.ring.count):
            if s == sensor and k >= onset:
                continue
            clean += 1
            nclean += s in nbrs
            if s in faulty_now and s != sensor:
                fa += 1
                nfa += s in nbrs
    run = Run(
        scene, noise, kind, sensor, declared_at, diag_kind, size, fa, clean, assessable, assessed,
        nfa, nclean, truth_paths, truth_near, first_assessed,
        assessable and not robust_echo and kind in ("dead", "intermittent", "miscalibrated"),
        healthy_cycles, kind == "squinting" and not turned_heard,
    )
    return run, [*timing, *(-c for c in cpu)]


def _case(c: tuple[str, float, str | None, int, int, int, int]) -> tuple[Run, list[float]]:
    return run_case(*c)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--positions", type=int, default=6)
    ap.add_argument("--cycles", type=int, default=24)
    ap.add_argument("--onset", type=int, default=8)
    ap.add_argument("--clean-runs", type=int, default=4, help="faultless runs per scene/noise")
    ap.add_argument("--scenes", default="standing,driving,slam,corridor")
    ap.add_argument("--kinds", default=",".join(f[0] for f in FAULTS))
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (timing: use 1)")
    args = ap.parse_args(argv)
    scenes = [s for s in args.scenes.split(",") if s]
    kinds = [f for f in FAULTS if f[0] in args.kinds.split(",")]
    n = SonardConfig().sensors.sensor_count
    positions = [int(round(i * n / args.positions)) % n for i in range(args.positions)]
    positions = [(p + 1) % n for p in positions]  # not only the cardinal sensors
    runs: list[Run] = []
    timing: list[float] = []
    cpu: list[float] = []
    t0 = time.monotonic()
    cases: list[tuple[str, float, str | None, int, int, int, int]] = []
    for scene in scenes:
        for noise in (1.0, 2.0):
            for rep in range(args.clean_runs):
                cases.append((scene, noise, None, args.cycles * 2, 0, 100 + rep, 3))
            for kind, param, goal, _ in kinds:
                for j, pos in enumerate(positions):
                    cases.append(
                        (scene, noise, f"{pos}:{kind}:{param}", args.cycles, args.onset, 1 + j,
                         min(goal, args.cycles - args.onset))
                    )
    with multiprocessing.Pool(args.jobs) as pool:
        for r, tm in pool.imap(_case, cases):
            runs.append(r)
            timing += [t for t in tm if t >= 0.0]
            cpu += [-t for t in tm if t < 0.0]
            if not args.quiet and r.kind != "none":
                lat = None if r.declared_at is None else r.declared_at - args.onset + 1
                print(
                    f"{r.scene:<9} noise×{r.noise:.0f} {r.sensor:>2}:{r.kind:<14} declared "
                    f"{'-' if lat is None else lat:>3}  as {r.diag_kind or '-':<14}"
                    f" size {r.size if r.size is not None else '-'!s:<8} "
                    f"false alarms {r.false_alarms}"
                    f"{'' if r.assessable else '  (not assessable)'}",
                    file=sys.stderr, flush=True,
                )
    per_kind: dict[str, dict[str, float | int | None]] = {}
    all_met = True
    met_a = True
    print(f"{'kind':<14} {'runs':>5} {'rate':>6} {'in goal':>8} {'assess.':>8} {'in goal':>8} "
          f"{'assessed':>8} {'kind ok':>8} {'size ok':>8} {'lat med':>8} {'lat max':>8}")
    for kind, _param, goal, truth in kinds:
        rs = [r for r in runs if r.kind == kind]
        det = [r for r in rs if r.declared_at is not None]
        lats = [r.declared_at - args.onset + 1 for r in det if r.declared_at is not None]
        right = [r for r in det if r.diag_kind == kind]
        in_goal = [
            r for r in right
            if r.declared_at is not None and r.declared_at - args.onset + 1 <= goal
        ]
        ra = [r for r in rs if r.assessable]
        rr = [r for r in ra if not r.edge_only]
        un = [r for r in rs if not r.assessable and kind in ("dead", "covered", "intermittent")]
        rd = [r for r in rs if r.assessed]
        in_goal_a = [r for r in in_goal if r.assessable]
        size_ok = None
        if truth is not None:
            ok = 0
            for r in right:
                if r.size is None:
                    continue
                if kind == "miscalibrated":
                    ok += abs((r.size - 1.0) - (truth - 1.0)) <= 0.2 * abs(truth - 1.0)
                else:
                    ok += abs(r.size - truth) <= 0.2 * abs(truth)
            size_ok = ok / max(len(right), 1)
        entry: dict[str, float | int | None] = {
            "runs": len(rs),
            "detection_rate": round(len(det) / max(len(rs), 1), 4),
            "within_goal_rate": round(len(in_goal) / max(len(rs), 1), 4),
            "assessable_runs": len(ra),
            "assessed_runs": len(rd),
            "within_goal_rate_assessable": round(len(in_goal_a) / max(len(ra), 1), 4),
            "assessable_runs_robust": len(rr),
            "within_goal_rate_robust": round(
                len([r for r in in_goal_a if not r.edge_only]) / max(len(rr), 1), 4
            ),
            "unassessable_runs_reported_healthy": (
                len([r for r in un if r.healthy_cycles > 0]) if un else None
            ),
            # every run: the faulty sensor reported healthy after the onset before it was
            # declared (a dead sensor "unassessed" is not missed silently; one called healthy is)
            "runs_reported_healthy": len([r for r in rs if r.healthy_cycles > 0]),
            "reported_healthy_cycles_max": max((r.healthy_cycles for r in rs), default=0),
            "goal_cycles": goal,
            # squinting: runs whose turned sensor hears nothing in the goal window (truth),
            # indistinguishable from a dead sensor there; the rate over the others beside
            "silent_runs": len([r for r in rs if r.silent_truth]) if kind == "squinting" else None,
            "within_goal_rate_not_silent": round(
                len([r for r in in_goal if not r.silent_truth])
                / max(len([r for r in rs if not r.silent_truth]), 1), 4
            ) if kind == "squinting" else None,
            "kind_accuracy": round(len(right) / max(len(det), 1), 4),
            "size_accuracy": None if size_ok is None else round(size_ok, 4),
            "latency_median": float(np.median(lats)) if lats else None,
            "latency_max": int(max(lats)) if lats else None,
        }
        per_kind[kind] = entry
        if kind != "intermittent":
            all_met &= float(entry["within_goal_rate"] or 0.0) >= 0.99
            met_a &= float(entry["within_goal_rate_assessable"] or 0.0) >= 0.99
        print(
            f"{kind:<14} {len(rs):>5} {entry['detection_rate']:>6} {entry['within_goal_rate']:>8} "
            f"{len(ra):>8} {entry['within_goal_rate_assessable']:>8} {len(rd):>8} "
            f"{entry['kind_accuracy']:>8} {entry['size_accuracy']!s:>8} "
            f"{entry['latency_median']!s:>8} {entry['latency_max']!s:>8}"
        )
    goals = {k: g for k, _p, g, _t in kinds}
    misses: dict[str, dict[str, int]] = {}
    miss_rows = []
    for r in runs:
        if r.kind == "none":
            continue
        why = _why(r, goals[r.kind], args.onset)
        if why is None:
            continue
        group = why.split(" (")[0]
        misses.setdefault(r.kind, {})
        misses[r.kind][group] = misses[r.kind].get(group, 0) + 1
        miss_rows.append((r.kind, r.scene, r.noise, r.sensor, why, r))
    print("misses (kind, scene, noise, sensor: why; latency; first verdict; noise-free truth of "
          "the goal window: its paths with an echo, nearest)")
    for kind, scene, noise, sensor, why, r in sorted(miss_rows, key=lambda m: m[:4]):
        lat = "-" if r.declared_at is None else str(r.declared_at - args.onset + 1)
        fa_ = "-" if r.first_assessed is None else str(r.first_assessed)
        near = f"{r.truth_near_m:.2f} m" if np.isfinite(r.truth_near_m) else "none"
        print(f"  {kind:<14} {scene:<9} ×{noise:.0f} {sensor:>2}: {why:<26} lat {lat:>3} "
              f"verdict {fa_:>3}  truth {r.truth_paths:>2} paths, {near}")
    fa = sum(r.false_alarms for r in runs)
    clean = sum(r.faultless_sensor_cycles for r in runs)
    fa_rate = 1e4 * fa / max(clean, 1)
    med = float(np.median(timing)) if timing else 0.0
    cpu_med = float(np.median(cpu)) if cpu else 0.0
    nfa = sum(r.neighbour_false_alarms for r in runs)
    nclean = sum(r.neighbour_sensor_cycles for r in runs)
    print(f"false alarms: {fa} in {clean} faultless sensor-cycles ({fa_rate:.2f} per 10,000), "
          f"{nfa} in the {nclean} of the faulty sensor's neighbours; fault assessment median "
          f"{med:.3f} ms wall, {cpu_med:.3f} ms CPU; {time.monotonic() - t0:.0f} s")
    all_met &= fa == 0 and clean >= 20000
    out = {
        "per_kind": per_kind,
        "misses": misses,
        "false_alarms": fa,
        "faultless_sensor_cycles": clean,
        "false_alarms_per_10k": round(fa_rate, 3),
        "neighbour_false_alarms": nfa,
        "neighbour_sensor_cycles": nclean,
        "timing_ms_faults_median": round(med, 3),
        "timing_ms_faults_cpu_median": round(cpu_med, 3),
        "timing_goal_met": med <= 1.0,
        "scenes": scenes,
        "noise_levels": [1.0, 2.0],
        "positions": positions,
        "goals_met": bool(all_met),
        "goals_met_assessable": bool(met_a and fa == 0 and clean >= 20000),
        "timing_note": "timing_ms.faults (wall) median over all runs, inflated with --jobs > 1 "
        "and on a loaded machine; cpu: thread CPU time of the assessment",
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
