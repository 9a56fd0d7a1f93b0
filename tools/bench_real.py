"""Real-data bench (issue #12): the whole chain on recordings made by real robots.

    python tools/bench_real.py [--data DIR] [--config config/carmen.toml] [--logs aces,intel,LOG…]
                               [--odom chained|logged] [--cycles N] [--keep DIR] [--quiet]

For each CARMEN log in the data folder (``--data``; default ``$SONARD_REAL_DATA``, else
``shared/data/real`` beside the clone, else ``/work/shared/data/real``): ``sonard import carmen``
(with ``--truth``), then ``sonard replay`` without a map (SLAM), both as subprocesses exactly as
an operator runs them. Scored against the corrected poses, first pose aligned (the estimate
is moved rigidly so that its first pose is the first corrected pose):

- absolute trajectory error (ATE, position) RMS and max of the odometry alone and of sonard,
  over all scans (a cycle without a pose counts as lost and is left out of the ATE);
- lost cycles (``pose.lost`` or no pose), in all and after the first ten;
- map segments (``--map-out``);
- ms per scan (the result record's ``timing_ms.total``) median and p99, and the replay's wall
  time. Timing figures are noisy on a shared machine; accuracy figures are not.

The sonar recordings (``--sonar scitos,pioneer``; ``--sonar ""`` for none): the SCITOS G5
table through ``sonard import ranges`` with ``config/scitos.toml`` and the Pioneer 3-DX bag
through ``sonard import rosbag`` with ``config/pioneer3dx.toml``, replayed without a map.
These sensors are taken as healthy; scored from the result records:

- lines per cycle (PSC, TR) and cycles with at least one line;
- line stability from cycle to cycle: the share of a cycle's lines that match a line of the
  same method in the previous cycle (ρ within 0.10 m, θ within 10°, the previous line moved
  into the current robot frame by the odometry when there is any), and the median |Δρ|, |Δθ|
  of those matches;
- the fault assessment's false alarms: for each sensor the share of cycles in which the
  result record's ``confidence.faulty`` lists it; ``faulty_share_max`` is the worst sensor,
  ``faulty_any_share`` the share of cycles with any sensor declared faulty; goal: no sensor
  faulty in more than 1 % of cycles;
- whether the replay finished (it must never fail on them).

Prints tables, then as the last line one JSON object: ``{"logs": {name: {"ate_rms_m",
"ate_max_m", "odom_ate_rms_m", "odom_ate_max_m", "lost", "lost_after_10", "map_segments",
"ms_per_scan_median", "ms_per_scan_p99", "ms_per_scan_p99_by_quarter", "cycles"}}, "sonar":
{name: {…}}, "goals": …}``. The CARMEN goals (issue #12): sonard's ATE RMS at most a third of
the odometry's, no cycle lost after the first ten, p99 ≤ 50 ms per scan at every map size (over
the log and in each of its quarters, the map growing along it; a quarter of ACES is 110 scans,
so its p99 is about its second-slowest scan: stricter than the log's p99, and noisier).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CARMEN_LOGS = {"aces": "aces-corrected.log.gz", "intel": "intel-corrected.log.gz"}


def default_data_dir() -> Path:
    """``$SONARD_REAL_DATA``, else ``shared/data/real`` beside the clone, else the workplace."""
    env = os.environ.get("SONARD_REAL_DATA")
    if env:
        return Path(env)
    beside = ROOT.parent / "shared" / "data" / "real"
    return beside if beside.is_dir() else Path("/work/shared/data/real")


def sonard(*args: str | Path, quiet: bool = True) -> float:
    """Run ``python -m sonard ARGS``; returns the wall time, raises on a non-zero exit."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "sonard", *map(str, args)],
        capture_output=True, text=True, cwd=ROOT, env=env, check=False,
    )
    if r.returncode != 0:
        raise SystemExit(f"bench_real: sonard {' '.join(map(str, args))} failed:\n{r.stderr}")
    if not quiet and r.stderr:
        sys.stderr.write(r.stderr)
    return time.monotonic() - t0


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """The records of a JSON Lines file, a header record (cycle format 2) left out."""
    with open(path, encoding="utf-8") as fh:
        recs = [json.loads(line) for line in fh if line.strip()]
    return [r for r in recs if not ("header" in r and "echoes" not in r)]


def align_first(est: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Positions (N, 2) of the poses ``est`` (N, 3) moved rigidly so that est[0] = ref[0]."""
    d = ref[0, 2] - est[0, 2]
    c, s = math.cos(d), math.sin(d)
    p = est[:, :2] - est[0, :2]
    return np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]], axis=1) + ref[0, :2]


def ate(est: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(RMS, max) position error after aligning the first poses."""
    if est.shape[0] == 0:
        return math.nan, math.nan
    e = np.hypot(*(align_first(est, ref) - ref[:, :2]).T)
    return float(np.sqrt(np.mean(e**2))), float(e.max())


def pose_array(recs: Sequence[dict[str, Any] | None]) -> np.ndarray:
    return np.array([[r["x_m"], r["y_m"], r["theta_rad"]] for r in recs if r is not None])


@dataclass(frozen=True, slots=True)
class CarmenScore:
    cycles: int
    ate_rms_m: float
    ate_max_m: float
    odom_ate_rms_m: float
    odom_ate_max_m: float
    lost: int
    lost_after_10: int
    map_segments: int
    ms_per_scan_median: float
    ms_per_scan_p99: float
    ms_per_scan_p99_by_quarter: tuple[float, ...]  # the map grows along the log
    replay_wall_s: float

    def as_dict(self) -> dict[str, Any]:
        def r(v: Any) -> Any:
            if isinstance(v, float):
                return round(v, 4)
            return [r(x) for x in v] if isinstance(v, tuple) else v

        return {k: r(getattr(self, k)) for k in self.__slots__}


def score_carmen(cycles: Path, truth: Path, results: Path, map_file: Path,
                 wall_s: float) -> CarmenScore:
    cyc = read_jsonl(cycles)
    ref_all = pose_array(read_jsonl(truth))
    res = read_jsonl(results)
    if not (len(cyc) == len(res) == ref_all.shape[0]):
        raise SystemExit(f"bench_real: {len(cyc)} cycles, {len(res)} results, "
                         f"{ref_all.shape[0]} truth poses")
    odom = pose_array([c.get("odom") for c in cyc])
    o_rms, o_max = ate(odom, ref_all) if odom.shape[0] == len(cyc) else (math.nan, math.nan)
    has = [r["pose"] is not None for r in res]
    est = pose_array([r["pose"] for r in res])
    ref = ref_all[np.asarray(has, dtype=bool)]
    s_rms, s_max = ate(est, ref)
    lost_flags = [r["pose"] is None or bool(r["pose"].get("lost")) for r in res]
    ms = np.array([r["timing_ms"]["total"] for r in res])
    segs = len(json.loads(map_file.read_text())["segments"]) if map_file.is_file() else 0
    return CarmenScore(
        cycles=len(res),
        ate_rms_m=s_rms, ate_max_m=s_max, odom_ate_rms_m=o_rms, odom_ate_max_m=o_max,
        lost=sum(lost_flags), lost_after_10=sum(lost_flags[10:]), map_segments=segs,
        ms_per_scan_median=float(np.median(ms)), ms_per_scan_p99=float(np.percentile(ms, 99)),
        ms_per_scan_p99_by_quarter=tuple(
            float(np.percentile(q, 99)) for q in np.array_split(ms, 4) if q.size
        ),
        replay_wall_s=wall_s,
    )


def run_carmen(name: str, log: Path, work: Path, config: Path, odom: str, limit: int,
               quiet: bool) -> CarmenScore:
    cycles, truth = work / f"{name}.jsonl", work / f"{name}-truth.jsonl"
    results, map_file = work / f"{name}-results.jsonl", work / f"{name}-map.json"
    # the import's warnings (odometry missing, truth that is odometry, damaged lines) are
    # always shown: on an unseen log they say what the figures mean
    sonard("import", "carmen", log, "--out", cycles, "--truth", truth, "--odom", odom,
           quiet=False)
    if limit:
        for p, extra in ((cycles, 1), (truth, 0)):  # the cycle file starts with its header
            lines = p.read_text().splitlines(keepends=True)[: limit + extra]
            p.write_text("".join(lines))
    wall = sonard("replay", cycles, "--config", config, "--out", results, "--map-out",
                  map_file, quiet=quiet)
    return score_carmen(cycles, truth, results, map_file, wall)


SONAR = {
    "scitos": ("ranges", "scitos-g5-24sonar.csv", "scitos.toml"),
    "pioneer": ("rosbag", "pioneer3dx-corridor/short_corredor_fast_250822.bag", "pioneer3dx.toml"),
}
MATCH_RHO_M = 0.10
MATCH_THETA_RAD = math.radians(10.0)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _moved(lines: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Lines (ρ, θ) (K, 2) of the previous robot frame in the current one, the robot having
    moved by d = (dx, dy, dθ) in the previous frame; ρ ≥ 0 kept by flipping the normal."""
    rho = lines[:, 0] - (d[0] * np.cos(lines[:, 1]) + d[1] * np.sin(lines[:, 1]))
    th = lines[:, 1] - d[2]
    flip = rho < 0.0
    return np.stack([np.abs(rho), _wrap(np.where(flip, th + math.pi, th))], axis=1)


def line_stability(res: list[dict[str, Any]], odom: list[dict[str, Any] | None]) -> dict[str, Any]:
    """Share of lines matching a line of the previous cycle (module doc) and match errors."""
    matched = total = 0
    drho: list[float] = []
    dth: list[float] = []
    for k in range(1, len(res)):
        d = np.zeros(3)
        a, b = odom[k - 1], odom[k]
        if a is not None and b is not None:
            c, s_ = math.cos(a["theta_rad"]), math.sin(a["theta_rad"])
            dx, dy = b["x_m"] - a["x_m"], b["y_m"] - a["y_m"]
            d = np.array([c * dx + s_ * dy, -s_ * dx + c * dy,
                          float(_wrap(np.array(b["theta_rad"] - a["theta_rad"])))])
        for method in ("psc", "tr"):
            cur = np.array([[ln["rho_m"], ln["theta_rad"]] for ln in res[k]["lines"]
                            if ln["method"] == method]).reshape(-1, 2)
            prev = np.array([[ln["rho_m"], ln["theta_rad"]] for ln in res[k - 1]["lines"]
                             if ln["method"] == method]).reshape(-1, 2)
            total += cur.shape[0]
            if cur.shape[0] == 0 or prev.shape[0] == 0:
                continue
            p = _moved(prev, d)
            er = np.abs(cur[:, None, 0] - p[None, :, 0])
            et = np.abs(_wrap(cur[:, None, 1] - p[None, :, 1]))
            ok = (er <= MATCH_RHO_M) & (et <= MATCH_THETA_RAD)
            cost = np.where(ok, er / MATCH_RHO_M + et / MATCH_THETA_RAD, np.inf)
            best = np.argmin(cost, axis=1)
            hit = np.isfinite(cost[np.arange(cur.shape[0]), best])
            matched += int(hit.sum())
            drho.extend(er[np.arange(cur.shape[0]), best][hit].tolist())
            dth.extend(et[np.arange(cur.shape[0]), best][hit].tolist())
    return {
        "stable_share": matched / total if total else math.nan,
        "match_drho_median_m": float(np.median(drho)) if drho else math.nan,
        "match_dtheta_median_deg": math.degrees(float(np.median(dth))) if dth else math.nan,
    }


def score_sonar(cycles: Path, results: Path, sensors: int, ok: bool, wall_s: float,
                why: str) -> dict[str, Any]:
    cyc = read_jsonl(cycles)
    res = read_jsonl(results) if results.is_file() else []
    n = len(res)
    out: dict[str, Any] = {"cycles_imported": len(cyc), "cycles": n, "replay_ok": ok,
                           "replay_wall_s": round(wall_s, 1)}
    if not ok:
        out["replay_error"] = why
    if n == 0:
        return out
    per = [len(r["lines"]) for r in res]
    by_method = {m: sum(1 for r in res for ln in r["lines"] if ln["method"] == m) / n
                 for m in ("psc", "tr")}
    faulty = np.zeros((n, sensors), dtype=bool)
    assessed = 0
    for k, r in enumerate(res):
        conf = r.get("confidence") or {}
        if conf:
            assessed += 1
        for s_ in conf.get("faulty", []) or []:
            if 0 <= int(s_) < sensors:
                faulty[k, int(s_)] = True
    share = faulty.mean(axis=0)
    ms = np.array([r["timing_ms"]["total"] for r in res])
    out.update({
        "lines_per_cycle": float(np.mean(per)),
        "lines_per_cycle_psc": by_method["psc"],
        "lines_per_cycle_tr": by_method["tr"],
        "cycles_with_lines_share": float(np.mean(np.array(per) > 0)),
        **line_stability(res, [c.get("odom") for c in cyc[:n]]),
        "assessed_cycles": assessed,
        "faulty_share_max": float(share.max()),
        "faulty_share_max_sensor": int(share.argmax()),
        "faulty_any_share": float(faulty.any(axis=1).mean()),
        "ms_per_cycle_median": float(np.median(ms)),
        "ms_per_cycle_p99": float(np.percentile(ms, 99)),
    })
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}


def run_sonar(name: str, data: Path, work: Path, limit: int, quiet: bool) -> dict[str, Any]:
    kind, rel, conf = SONAR[name]
    config = ROOT / "config" / conf
    cycles, results = work / f"{name}.jsonl", work / f"{name}-results.jsonl"
    sonard("import", kind, data / rel, "--config", config, "--out", cycles, quiet=quiet)
    if limit:
        lines = cycles.read_text().splitlines(keepends=True)[: limit + 1]
        cycles.write_text("".join(lines))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "sonard", "replay", str(cycles), "--config", str(config),
         "--out", str(results)], capture_output=True, text=True, cwd=ROOT, env=env, check=False,
    )
    wall = time.monotonic() - t0
    if not quiet and r.stderr:
        sys.stderr.write(r.stderr)
    from sonard.config import load_config

    count = load_config(config).sensors.sensor_count
    why = r.stderr.strip().splitlines()[-1] if r.returncode != 0 and r.stderr.strip() else ""
    return score_sonar(cycles, results, count, r.returncode == 0, wall, why)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=default_data_dir())
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "carmen.toml")
    ap.add_argument("--logs", default=",".join(CARMEN_LOGS),
                    help="CARMEN logs: aces,intel, or paths of other CARMEN logs")
    ap.add_argument("--odom", choices=("chained", "logged", "laser"), default="chained",
                    help="the import's --odom (laser: the laser lines' own odometry fields, "
                         "for logs without ODOM lines)")
    ap.add_argument("--sonar", default=",".join(SONAR), help="sonar recordings: scitos,pioneer")
    ap.add_argument("--cycles", type=int, default=0, help="only the first N scans (0: all)")
    ap.add_argument("--keep", type=Path, help="keep imported files, results and maps here")
    ap.add_argument("--quiet", action="store_true", help="no replay summaries on stderr")
    args = ap.parse_args(argv)
    if not args.data.is_dir():
        print(f"bench_real: no real recordings at {args.data} (set --data or "
              "SONARD_REAL_DATA)", file=sys.stderr)
        print(json.dumps({"logs": {}, "skipped": f"no data at {args.data}"}))
        return 0
    names = [n.strip() for n in args.logs.split(",") if n.strip()]
    sonar_names = [n.strip() for n in args.sonar.split(",") if n.strip()]
    bad_sonar = [n for n in sonar_names if n not in SONAR]
    if bad_sonar:
        raise SystemExit(f"bench_real: unknown sonar recording {bad_sonar[0]!r} "
                         f"(known: {', '.join(SONAR)})")
    paths = {n: Path(n) for n in names if n not in CARMEN_LOGS and Path(n).is_file()}
    unknown = [n for n in names if n not in CARMEN_LOGS and n not in paths]
    if unknown:
        known = ", ".join(CARMEN_LOGS)
        raise SystemExit(f"bench_real: unknown log {unknown[0]!r} (known: {known})")
    scores: dict[str, CarmenScore] = {}
    with tempfile.TemporaryDirectory(prefix="bench_real.") as tmp:
        work = args.keep if args.keep is not None else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for name in names:
            log = paths[name] if name in paths else args.data / CARMEN_LOGS[name]
            if not log.is_file():
                print(f"bench_real: {log} absent, skipped", file=sys.stderr)
                continue
            key = log.name.split(".")[0] if name in paths else name
            scores[key] = run_carmen(key, log, work, args.config, args.odom, args.cycles,
                                     args.quiet)
        sonar: dict[str, dict[str, Any]] = {}
        for name in sonar_names:
            if not (args.data / SONAR[name][1]).is_file():
                print(f"bench_real: {args.data / SONAR[name][1]} absent, skipped", file=sys.stderr)
                continue
            sonar[name] = run_sonar(name, args.data, work, args.cycles, args.quiet)
    print(f"CARMEN logs, odometry {args.odom}, config {args.config.name}, SLAM without a map "
          "(ATE: position error, first pose aligned)")
    head = (f"{'log':<7}{'scans':>6}{'odom RMS':>10}{'odom max':>10}{'ATE RMS':>9}"
            f"{'ATE max':>9}{'ratio':>7}{'lost':>6}{'lost>10':>8}{'segs':>6}{'ms med':>8}"
            f"{'ms p99':>8}{'wall s':>8}  p99 by quarter (map growing)")
    print(head)
    for name, s in scores.items():
        ratio = s.ate_rms_m / s.odom_ate_rms_m if s.odom_ate_rms_m > 0 else math.nan
        print(f"{name:<7}{s.cycles:>6}{s.odom_ate_rms_m:>10.2f}{s.odom_ate_max_m:>10.2f}"
              f"{s.ate_rms_m:>9.2f}{s.ate_max_m:>9.2f}{ratio:>7.2f}{s.lost:>6}"
              f"{s.lost_after_10:>8}{s.map_segments:>6}{s.ms_per_scan_median:>8.1f}"
              f"{s.ms_per_scan_p99:>8.1f}{s.replay_wall_s:>8.1f}  "
              + " ".join(f"{q:.1f}" for q in s.ms_per_scan_p99_by_quarter))
    print()
    print("Sonar recordings (sensors taken as healthy), no map: lines per cycle, line "
          "stability, fault false alarms")
    print(f"{'rec':<8}{'cycles':>7}{'lines/c':>8}{'psc/c':>7}{'tr/c':>7}{'with':>6}"
          f"{'stable':>7}{'dρ cm':>7}{'dθ °':>6}{'faulty max':>11}{'any':>7}{'ms p99':>8}"
          f"{'ok':>4}")
    for name, q in sonar.items():
        if "lines_per_cycle" not in q:
            print(f"{name:<8}{q['cycles']:>7}  replay ok: {q['replay_ok']}")
            continue
        print(f"{name:<8}{q['cycles']:>7}{q['lines_per_cycle']:>8.2f}"
              f"{q['lines_per_cycle_psc']:>7.2f}{q['lines_per_cycle_tr']:>7.2f}"
              f"{q['cycles_with_lines_share']:>6.2f}{q['stable_share']:>7.2f}"
              f"{100 * q['match_drho_median_m']:>7.1f}{q['match_dtheta_median_deg']:>6.1f}"
              f"{q['faulty_share_max']:>11.3f}{q['faulty_any_share']:>7.3f}"
              f"{q['ms_per_cycle_p99']:>8.1f}{'yes' if q['replay_ok'] else 'NO':>4}")
    goals: dict[str, dict[str, bool]] = {
        name: {
            "ate_third_of_odom": bool(s.ate_rms_m <= s.odom_ate_rms_m / 3.0),
            "none_lost_after_10": s.lost_after_10 == 0,
            # at every map size: in each quarter of the log, not only over all of it
            "p99_le_50ms": max((s.ms_per_scan_p99, *s.ms_per_scan_p99_by_quarter)) <= 50.0,
        }
        for name, s in scores.items()
    }
    for name, q in sonar.items():
        goals[name] = {
            "replay_ok": bool(q["replay_ok"]),
            "faulty_le_1pct": bool(q.get("faulty_share_max", 1.0) <= 0.01),
        }
    print(json.dumps({"odom": args.odom, "logs": {n: s.as_dict() for n, s in scores.items()},
                      "sonar": sonar, "goals": goals}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
