"""Per-stage cost of the whole per-cycle chain (issue 13): extraction by method, EKF, map,
fault assessment, from the pipeline's own ``timing_ms``.

    python tools/bench_pipeline.py [--config C] [--laps 3] [--slam-laps 12] [--seed 1]
                                   [--data DIR] [--real-scans N] [--no-real] [--quiet]

Three runs, each through ``sonard.pipeline.CycleProcessor`` exactly as ``sonard replay`` and
the daemon run it, followed by the daemon's fault assessment (``FaultAssessor.assess``, timed
as the daemon's processing task does when the pipeline does not time it itself):

1. **office drive, prior map** (``--laps`` laps of the simulated office drive, the scenario map
   as prior map, as ``sonard replay --map``): median and p99 ms per stage —
   ``extract_echoes``, ``extract_psc``, ``extract_tr`` (``extract`` is their sum), ``ekf``,
   ``map``, ``faults`` and the chain (``total`` + ``faults``).
2. **office tour in SLAM** (``--slam-laps`` laps of the office ``tour``, no prior map, the
   configuration's SLAM strategy): the chain's median, p99 and max per lap, with the number
   of map targets at the lap's end, so growth with the map is visible.
3. **CARMEN logs in SLAM** (when the real-data folder holds them: ``--data``, else
   ``$SONARD_REAL_DATA``, ``shared/`` beside the clone, ``/work/shared/data/real``): each log
   imported with ``sonard import carmen`` (a subprocess, into a temporary folder), replayed
   with ``config/carmen.toml`` and no prior map; ms per scan against the scan index in blocks
   of 25 scans (median, p99, max). ``--real-scans N`` keeps the first N scans of each log.

The machine is shared: wall-clock figures (``timing_ms``, what a deadline sees) are noisy under
load from other processes; ``chain_cpu`` is the same chain in CPU time of this process
(``time.process_time`` around ``process``, which runs the fault assessment itself, or around
``process`` and the bench's own assessment when it does not), which time slicing does not
inflate. The cycles of a run are loaded before it and kept out of the cyclic garbage
collector's full collections (``gc.freeze``): with a whole log in memory one such collection
took 40 ms of one scan, the bench's heap and not the pipeline's. (Until 2026-12-21 the fault
assessment's wall ms was added to a ``process`` that already held it: the double-counted
faults stage made ``chain_cpu`` exceed ``chain``.)
``extract_cpu``, ``ekf_cpu``, ``map_cpu`` and ``faults_cpu`` are the pipeline's stages in CPU
time (``CycleResult.cpu_ms``): the per-stage figures to compare across runs on a loaded machine.
``psc_ms_p50`` is compared with issue 13's measurement of the PSC before its speed-up
(1.29 ms per cycle, office): ``psc_speedup_vs_issue``.

Goals (issue 13): chain ≤ 3 ms median and ≤ 6 ms p99 on the office drive with a prior map;
≤ 10 ms p99 in SLAM at any map size (``slam_ms_p99_max``: the largest p99 of any lap of the
tour and any block of a CARMEN log); PSC ≤ 1.29 / 3 = 0.43 ms median. The last line is one
JSON object with ``chain_ms_p50``, ``chain_ms_p99``, ``slam_ms_p99_max``, ``psc_ms_p50`` and
the per-stage, per-lap and per-block figures.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # "one core": set before numpy loads

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from sonard.config.load import load_config  # noqa: E402
from sonard.config.model import SonardConfig  # noqa: E402
from sonard.cycles.jsonl import iter_cycles  # noqa: E402
from sonard.cycles.model import Cycle  # noqa: E402
from sonard.faults.assessor import FaultAssessor  # noqa: E402
from sonard.localization.slam import CoupledSlam  # noqa: E402
from sonard.maps.model import LineMap  # noqa: E402
from sonard.pipeline import CycleProcessor  # noqa: E402
from sonard.sim.scenarios import load_scenario  # noqa: E402
from sonard.sim.simulator import Simulator  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ISSUE_PSC_MS = 1.29  # issue 13: PSC per cycle, office, before the speed-up
GOAL_CHAIN_P50_MS = 3.0
GOAL_CHAIN_P99_MS = 6.0
GOAL_SLAM_P99_MS = 10.0
GOAL_PSC_MS = ISSUE_PSC_MS / 3.0
STAGES = ("extract_echoes", "extract_psc", "extract_tr", "extract_laser", "extract", "ekf",
          "map", "faults", "extract_cpu", "ekf_cpu", "map_cpu", "faults_cpu", "chain",
          "chain_cpu")
CPU_STAGES = ("extract", "ekf", "map", "faults")  # CycleResult.cpu_ms → <stage>_cpu
BLOCK = 25  # scans per block of a real log
# the coupled SLAM's step in parts (CPU ms per scan, the CARMEN logs): method → part
SLAM_PARTS = {
    "_predict_motion": "predict",  # odometry prediction with the scan alignment (ICP)
    "_window": "window",  # targets marginalised out / brought back (active window)
    "_match": "match",  # gates, full-state Jacobians, joint compatibility
    "_conclude": "update",  # the stacked EKF update
    "_observed": "observed",  # matched targets' extents and counts
    "_explore": "explore",  # the candidate pool, new targets
    "consolidate": "consolidate",  # same-wall fusion, corner phantoms
}
CARMEN_LOGS = ("aces-corrected.log.gz", "intel-corrected.log.gz")


def real_data_dir(arg: str | None) -> Path:
    """--data, else $SONARD_REAL_DATA, else shared/ beside the clone, else the workplace copy."""
    if arg:
        return Path(arg)
    env = os.environ.get("SONARD_REAL_DATA")
    if env:
        return Path(env)
    beside = ROOT.parent / "shared" / "data" / "real"
    return beside if beside.is_dir() else Path("/work/shared/data/real")


def stats(values: Sequence[float]) -> dict[str, float | None]:
    """Median, p99 and max (ms, 3 decimals)."""
    if not values:
        return {"p50": None, "p99": None, "max": None, "n": 0}
    a = np.asarray(values, dtype=np.float64)
    p50, p99 = np.percentile(a, [50.0, 99.0])
    return {"p50": round(float(p50), 3), "p99": round(float(p99), 3),
            "max": round(float(a.max()), 3), "n": int(a.size)}


def _time_parts(obj: object, parts: dict[str, str], acc: dict[str, float]) -> None:
    """Wrap the methods ``parts`` (method name → part) of ``obj`` (its instance attributes):
    each call's CPU ms is added to ``acc[part]``. A bench-side probe; the modules are not
    changed (a method that calls another wrapped one counts both: the parts are disjoint
    calls of CoupledSlam.step)."""
    for name, part in parts.items():
        method = getattr(obj, name, None)
        if method is None:
            continue

        def timed(*a: object, _m: Any = method, _p: str = part, **k: object) -> object:
            c0 = time.process_time()
            try:
                return _m(*a, **k)
            finally:
                acc[_p] = acc.get(_p, 0.0) + 1e3 * (time.process_time() - c0)

        setattr(obj, name, timed)


def run(
    cfg: SonardConfig, cycles: Iterable[Cycle], prior: LineMap | None,
    parts: dict[str, str] | None = None,
) -> tuple[list[dict[str, float]], list[int]]:
    """Every cycle through the pipeline and the fault assessment: the timing_ms of each and
    the number of map targets after it (``parts``: the localizer's methods to time as
    ``slam_<part>_cpu``, :data:`SLAM_PARTS`)."""
    proc = CycleProcessor(cfg, prior)
    assessor = FaultAssessor(cfg)
    acc: dict[str, float] = {}
    if parts and isinstance(proc.localizer, CoupledSlam):
        _time_parts(proc.localizer, parts, acc)
    timings: list[dict[str, float]] = []
    sizes: list[int] = []
    # the bench's own objects (every cycle of the run, loaded up front, the earlier runs'
    # results) out of the cyclic collector's reach: a full collection walks all tracked
    # objects, and with a whole log in memory one took 40 ms of a single scan (Intel scan
    # 63, after the ACES run) — a cost of the bench's heap, not of the pipeline's (the
    # daemon holds one cycle). The pipeline's own objects are collected as usual.
    cycles = list(cycles)
    gc.collect()
    gc.freeze()
    try:
        return _run_cycles(proc, assessor, cycles, prior, acc, timings, sizes)
    finally:
        gc.unfreeze()


def _run_cycles(
    proc: CycleProcessor, assessor: FaultAssessor, cycles: list[Cycle], prior: LineMap | None,
    acc: dict[str, float], timings: list[dict[str, float]], sizes: list[int],
) -> tuple[list[dict[str, float]], list[int]]:
    """:func:`run`'s loop over the cycles."""
    for cyc in cycles:
        acc.clear()
        c0 = time.process_time()
        result = proc.process(cyc)
        cpu = 1e3 * (time.process_time() - c0)
        timing = dict(result.timing_ms)
        timing.update({f"slam_{k}_cpu": v for k, v in acc.items()})
        for k in CPU_STAGES:
            if k in result.cpu_ms:
                timing[f"{k}_cpu"] = result.cpu_ms[k]
        if "faults" not in timing:  # as the daemon's processing task (sonard.daemon.processing)
            t0, c0 = time.perf_counter(), time.process_time()
            lost = None if result.estimate is None else bool(result.estimate.lost)
            assessor.assess(cyc, (), pose_lost=lost, now=cyc.t)
            timing["faults"] = 1e3 * (time.perf_counter() - t0)
            timing["chain"] = timing["total"] + timing["faults"]
            cpu += 1e3 * (time.process_time() - c0)
        else:  # the pipeline assessed the cycle itself: process() holds the faults stage
            timing["chain"] = timing["total"]
        timing["chain_cpu"] = cpu  # the chain in CPU time (load-proof)
        timings.append(timing)
        sizes.append(len(proc.targets()) if prior is None else 0)
    return timings, sizes


def sim_cycles(cfg: SonardConfig, path: str, laps: float, seed: int) -> tuple[list[Cycle], int]:
    """The simulated cycles of ``laps`` laps of the office drive ``path`` and cycles per lap."""
    sc = load_scenario(cfg.sim.scenario)
    dp = sc.drive_named(path)
    if dp is None:
        raise SystemExit(f"scenario {sc.name} has no drive {path!r}")
    sim = Simulator(cfg, sc, seed=seed, path=path)
    per_lap = int(dp.duration_s / sim.period) + 1
    n = int(laps * dp.duration_s / sim.period) + 1
    return [sim.cycle(k).cycle for k in range(n)], per_lap


def carmen_cycles(log: Path, tmp: Path, scans: int, sensor_count: int) -> list[Cycle]:
    """The log imported by ``sonard import carmen`` (a subprocess), first ``scans`` cycles."""
    out = tmp / (log.name.split(".")[0] + ".jsonl")
    cmd = [sys.executable, "-m", "sonard", "import", "carmen", str(log), "--out", str(out),
           "--quiet"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"sonard import carmen {log}: {done.stderr.strip()}")
    cycles = list(iter_cycles(out, sensor_count))
    return cycles[:scans] if scans > 0 else cycles


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--config", default=None, help="configuration (default config/xr4000.toml)")
    ap.add_argument("--laps", type=float, default=3.0, help="laps of the office drive")
    ap.add_argument("--slam-laps", type=float, default=12, help="laps of the office tour (SLAM)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--data", default=None, help="real-data folder (CARMEN logs)")
    ap.add_argument("--real-scans", type=int, default=0, help="first N scans per log; 0 = all")
    ap.add_argument("--no-real", action="store_true", help="skip the CARMEN logs")
    ap.add_argument("--quiet", action="store_true", help="no tables")
    args = ap.parse_args(argv)
    say = (lambda s: None) if args.quiet else print
    cfg = load_config(args.config)
    sc = load_scenario(cfg.sim.scenario)
    out: dict[str, object] = {"scenario": sc.name, "seed": args.seed}

    # 1. office drive against the prior map
    cycles, _ = sim_cycles(cfg, "drive", args.laps, args.seed)
    timings, _ = run(cfg, cycles, sc.map)
    stage = {s: stats([t[s] for t in timings if s in t]) for s in STAGES}
    stage = {s: v for s, v in stage.items() if v["n"]}
    say(f"office drive, prior map: {len(cycles)} cycles ({args.laps:g} laps), ms per cycle")
    say(f"{'stage':>15} {'p50':>8} {'p99':>8} {'max':>8}")
    for s, v in stage.items():
        say(f"{s:>15} {v['p50']:>8.3f} {v['p99']:>8.3f} {v['max']:>8.3f}")
    out["drive"] = {"cycles": len(cycles), "laps": args.laps, "stages": stage}

    # 2. office tour in SLAM
    slam_p99: list[float] = []
    slam_cpu_p99: list[float] = []  # the same figures in CPU time (load-proof)
    if args.slam_laps > 0:
        cycles, per_lap = sim_cycles(cfg, "tour", args.slam_laps, args.seed)
        timings, sizes = run(cfg, cycles, None)
        laps: list[dict[str, float | None]] = []
        say(f"\noffice tour, SLAM ({cfg.localization.slam}): {len(cycles)} cycles, "
            f"{per_lap} per lap; chain ms per lap")
        say(f"{'lap':>4} {'p50':>8} {'p99':>8} {'max':>8} {'targets':>8} {'ekf p99':>8}")
        for k in range(0, len(cycles), per_lap):
            part = timings[k : k + per_lap]
            if len(part) < per_lap // 2 and laps:
                break  # a short last part is no lap (unless it is all there is)
            row = stats([t["chain"] for t in part])
            row["cpu_p99"] = stats([t["chain_cpu"] for t in part])["p99"]
            row["targets"] = sizes[min(k + per_lap, len(sizes)) - 1]
            row["ekf_p99"] = stats([t["ekf"] for t in part])["p99"]
            laps.append(row)
            say(f"{len(laps):>4} {row['p50']:>8.3f} {row['p99']:>8.3f} {row['max']:>8.3f} "
                f"{row['targets']:>8} {row['ekf_p99']:>8.3f}")
        slam_p99 += [float(r["p99"]) for r in laps if r["p99"] is not None]
        slam_cpu_p99 += [float(r["cpu_p99"]) for r in laps if r["cpu_p99"] is not None]
        tour = {s: stats([t[s] for t in timings if s in t]) for s in STAGES}
        out["tour_slam"] = {
            "cycles": len(cycles), "laps": laps, "stages": {s: v for s, v in tour.items() if v["n"]}
        }

    # 3. CARMEN logs in SLAM
    data = real_data_dir(args.data)
    logs = [data / n for n in CARMEN_LOGS if (data / n).is_file()]
    if args.no_real or not logs:
        reason = "--no-real" if args.no_real else f"no CARMEN log in {data}"
        say(f"\nCARMEN logs: skipped ({reason})")
        out["carmen"] = {"skipped": reason}
    else:
        ccfg = load_config(str(ROOT / "config" / "carmen.toml"))
        real: dict[str, object] = {}
        with tempfile.TemporaryDirectory(prefix="bench_pipeline_") as tmp:
            for log in logs:
                cycles = carmen_cycles(
                    log, Path(tmp), args.real_scans, ccfg.sensors.sensor_count
                )
                timings, sizes = run(ccfg, cycles, None, SLAM_PARTS)
                say(f"\n{log.name}, SLAM ({ccfg.localization.slam}): {len(cycles)} scans; "
                    f"chain ms per block of {BLOCK} scans (wall; cpu: this process's CPU time)")
                say(f"{'scans':>9} {'p50':>8} {'p99':>8} {'max':>8} {'cpu p50':>8} "
                    f"{'cpu p99':>8} {'targets':>8}")
                blocks = []
                for k in range(0, len(cycles), BLOCK):
                    row = stats([t["chain"] for t in timings[k : k + BLOCK]])
                    cpu = stats([t["chain_cpu"] for t in timings[k : k + BLOCK]])
                    row["cpu_p50"], row["cpu_p99"] = cpu["p50"], cpu["p99"]
                    row["first_scan"] = k
                    row["targets"] = sizes[min(k + BLOCK, len(sizes)) - 1]
                    blocks.append(row)
                    last = min(k + BLOCK, len(cycles)) - 1
                    say(f"{k:>4}-{last:<4} {row['p50']:>8.3f} {row['p99']:>8.3f} "
                        f"{row['max']:>8.3f} {row['cpu_p50']:>8.3f} {row['cpu_p99']:>8.3f} "
                        f"{row['targets']:>8}")
                slam_p99 += [float(r["p99"]) for r in blocks if r["p99"] is not None]
                slam_cpu_p99 += [float(r["cpu_p99"]) for r in blocks
                                 if r["cpu_p99"] is not None]
                stages = sorted({k for t in timings for k in t
                                 if not k.endswith("_cpu") or k.startswith("slam_")})
                stages += [k for k in ("extract_cpu", "ekf_cpu", "chain_cpu")
                           if any(k in t for t in timings)]
                per_stage = {k: stats([t.get(k, 0.0) if k.startswith("slam_") else t[k]
                                       for t in timings if k in t or k.startswith("slam_")])
                             for k in stages}
                say("  stages p50/p99 ms: " + ", ".join(
                    f"{k} {v['p50']}/{v['p99']}" for k, v in per_stage.items()
                    if k not in ("chain", "total") and not k.startswith("slam_")))
                say("  SLAM step in parts, CPU p50/p99 ms: " + ", ".join(
                    f"{k[5:-4]} {v['p50']}/{v['p99']}" for k, v in per_stage.items()
                    if k.startswith("slam_")))
                real[log.name] = {"scans": len(cycles), "blocks": blocks,
                                  "chain": stats([t["chain"] for t in timings]),
                                  "stages": per_stage}
        out["carmen"] = real

    chain = stage["chain"]
    psc = stage.get("extract_psc", {"p50": None})
    psc_p50 = psc["p50"]
    out.update({
        "chain_ms_p50": chain["p50"],
        "chain_ms_p99": chain["p99"],
        "chain_cpu_ms_p50": stage["chain_cpu"]["p50"],
        "chain_cpu_ms_p99": stage["chain_cpu"]["p99"],
        "slam_ms_p99_max": round(max(slam_p99), 3) if slam_p99 else None,
        "slam_cpu_ms_p99_max": round(max(slam_cpu_p99), 3) if slam_cpu_p99 else None,
        "psc_ms_p50": psc_p50,
        "psc_ms_issue": ISSUE_PSC_MS,
        "psc_speedup_vs_issue": round(ISSUE_PSC_MS / psc_p50, 2) if psc_p50 else None,
    })
    goals = {
        "chain_p50": chain["p50"] is not None and chain["p50"] <= GOAL_CHAIN_P50_MS,
        "chain_p99": chain["p99"] is not None and chain["p99"] <= GOAL_CHAIN_P99_MS,
        "slam_p99": bool(slam_p99) and max(slam_p99) <= GOAL_SLAM_P99_MS,
        "psc_p50": psc_p50 is not None and psc_p50 <= GOAL_PSC_MS,
    }
    out["goals"] = goals
    out["goals_met"] = all(goals.values())
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
