"""Song & Tang 1996 rerun on the simulator: walls, boundaries, the 7-position merge.

Experiments (paper section IV), each at ``--seeds`` noise seeds and two noise levels
(``default``: σ = 5 mm per reading, 3 grey levels per pixel, 30 % multipath where no surface
echoes; ``large``: 15 mm, 8 grey levels, 60 % multipath):

- **IV-A** rectangular walled space, one scan: per wall |Δρ|, |Δθ| of the EDKF line against
  the true wall (robot frame), readings rejected per constraint;
  The same readings with d = (d1 + d2)/2 on the platform axis (no fused distance: the
  beam-opening error of Fig. 2 kept) give the ``uncorrected_*`` figures;
- **IV-B** room with a rectangular table, one scan: walls as above, and the end-point errors
  of every segment against the true ends of its visible part, sonar only (outermost fused
  readings) and with the camera's boundaries (II-E);
- **IV-C** L-shaped room with a cabinet scanned from 7 positions: walls moved to the world
  frame (p, q with P' = J P Jᵀ) and merged point by point with ``similar``/``merge``; quality
  after 7: merged segments per true surface, their Δρ, Δθ, end-point errors against the true
  surface ends, coverage, spurious segments; also sonard's global map with
  ``fusion = "song-tang"`` fed the same walls.

A wall's true surface is the one first hit along the bearing of its midpoint. Goals (issue 15):
every wall of IV-A/B within 0.02 m and 1° at the default noise; the mean camera end-point
error at least 3× smaller than sonar only.

Prints a table, then ONE last JSON line:
    {"max_drho_m", "max_dtheta_deg", "endpoint_err_camera_m", "endpoint_err_sonar_only_m",
     "endpoint_ratio", "goals_met", "levels": {"default": {...}, "large": {...}}, ...}
The top-level figures are those of the default noise level.

    python tools/bench_song_tang.py [--config C] [--seeds N] [--quiet]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from sonard.config.load import load_config  # noqa: E402
from sonard.config.mapping import MappingConfig  # noqa: E402
from sonard.config.model import SonardConfig  # noqa: E402
from sonard.dualscan.merge import PQSegment, merge_all  # noqa: E402
from sonard.dualscan.pq import frame_change  # noqa: E402
from sonard.dualscan.process import ScanSetup, process_scan  # noqa: E402
from sonard.dualscan.walls import Wall, extract_walls  # noqa: E402
from sonard.geometry.lines import Line, wrap_angle  # noqa: E402
from sonard.geometry.pose import Pose2  # noqa: E402
from sonard.localization.types import PoseEstimate  # noqa: E402
from sonard.mapping.global_map import GlobalMap  # noqa: E402
from sonard.sim.dualscan import (  # noqa: E402
    DualScene,
    ScanNoise,
    as_record,
    first_hits,
    merge_scene,
    rectangular_room,
    simulate_scan,
    table_room,
    visible_ends,
)

LEVELS = {"default": ScanNoise(0.005, 0.3, 3.0), "large": ScanNoise(0.015, 0.6, 8.0)}
PAPER = "Song & Tang report no figures for IV-A/B/C beyond the plots (Fig. 6, 9, 10)"


def _truth_line(scene: DualScene, k: int, pose: Pose2 | None) -> Line:
    a, b = scene.arrays(pose)
    return Line.through((float(a[k, 0]), float(a[k, 1])), (float(b[k, 0]), float(b[k, 1])))


def _surface_of(scene: DualScene, pose: Pose2, w: Wall) -> int:
    mid = 0.5 * (np.array(w.p1) + np.array(w.p2))
    k, _ = first_hits(scene, pose, np.array([math.atan2(mid[1], mid[0])]))
    return int(k[0])


def _dline(est: Line, true: Line) -> tuple[float, float]:
    dt = wrap_angle(est.theta - true.theta)
    dr = est.rho - true.rho
    if abs(dt) > math.pi / 2:  # opposite normal: compare the flipped line
        dt, dr = wrap_angle(dt + math.pi), est.rho + true.rho
    return abs(dr), abs(math.degrees(dt))


def one_scan(scene: DualScene, setup: ScanSetup, noise: ScanNoise, seed: int,
             pose: Pose2) -> tuple[Any, list[dict[str, Any]]]:
    rng = np.random.default_rng(seed)
    sim = simulate_scan(scene, pose, setup.scanner, noise, rng, setup.camera)
    rec, imgs = as_record(sim, 0, 0.0)
    res = process_scan(rec, list(zip([r.step for r in rec.images], imgs, strict=True)), setup)
    rows = []
    # baseline without the fused distance (Fig. 2's error kept): d = (d1 + d2)/2 on the axis
    raw = replace(res.fused, d=np.where(res.fused.accepted, 0.5 * (rec.d1 + rec.d2), np.nan))
    for w in extract_walls(raw, setup.scanner, setup.walls):
        k = _surface_of(scene, pose, w)
        dr, dt = _dline(w.line, _truth_line(scene, k, pose))
        rows.append({"surface": scene.surfaces[k].name, "uncorrected": True, "drho": dr,
                     "dtheta": dt, "readings": len(w.steps)})
    for w, s in zip(res.walls, res.sonar_walls, strict=True):
        k = _surface_of(scene, pose, s)
        dr, dt = _dline(w.line, _truth_line(scene, k, pose))
        mid = 0.5 * (np.array(s.p1) + np.array(s.p2))
        ve = visible_ends(scene, pose, k, math.atan2(mid[1], mid[0]))
        row: dict[str, Any] = {"surface": scene.surfaces[k].name, "readings": len(w.steps),
                               "drho": dr, "dtheta": dt}
        if ve is not None:
            row["err_sonar"] = [math.dist(s.p1, ve[0]), math.dist(s.p2, ve[1])]
            row["err_camera"] = [math.dist(w.p1, ve[0]), math.dist(w.p2, ve[1])]
        rows.append(row)
    return res, rows


def merge_experiment(setup: ScanSetup, mcfg: MappingConfig, noise: ScanNoise,
                     seed: int) -> dict[str, Any]:
    """IV-C: 7 positions, frame change and similar/merge point by point."""
    scene = merge_scene()
    rng = np.random.default_rng(seed)
    merged: list[PQSegment] = []
    gm = GlobalMap(mcfg.model_copy(update={"fusion": "song-tang", "min_observations": 1}))
    after: list[int] = []
    for n, pose in enumerate(scene.positions):
        sim = simulate_scan(scene, pose, setup.scanner, noise, rng, setup.camera)
        rec, imgs = as_record(sim, n, float(n))
        res = process_scan(rec, list(zip([r.step for r in rec.images], imgs, strict=True)),
                           setup)
        new = []
        for w in res.walls:
            ug, pg = frame_change(w.u, w.cov_pq, pose)
            ends = pose.to_world(np.array([w.p1, w.p2]))
            new.append(PQSegment(ug, pg, (float(ends[0, 0]), float(ends[0, 1])),
                                 (float(ends[1, 0]), float(ends[1, 1]))))
        merged = merge_all(merged + new, mcfg.theta_step_rad, mcfg.rho_step_m, mcfg.max_gap_m)
        after.append(len(merged))
        gm.integrate(PoseEstimate(pose, np.diag([1e-6, 1e-6, 1e-8])),
                     [w.as_extracted() for w in res.walls], float(n))
        gm.consolidate(float(n))
    return {"paper_merge": _quality(scene, [(s.line, s.p1, s.p2) for s in merged]),
            "global_map": _quality(scene, [(m.line, m.p1, m.p2) for m in gm.published()]),
            "segments_after_each": after}


def _quality(scene: DualScene, segs: list[tuple[Line, tuple[float, float],
                                                tuple[float, float]]]) -> dict[str, Any]:
    used = [False] * len(segs)
    per = []
    for k, sf in enumerate(scene.surfaces):
        tl = _truth_line(scene, k, None)
        a, b = np.array(sf.p1), np.array(sf.p2)
        dvec = (b - a) / np.linalg.norm(b - a)
        length = float(np.linalg.norm(b - a))
        on = []
        for i, (ln, p1, p2) in enumerate(segs):
            dr, dt = _dline(ln, tl)
            mid = 0.5 * (np.array(p1) + np.array(p2))
            s_mid = float((mid - a) @ dvec)
            if dr < 0.05 and dt < 3.0 and abs(float(tl.distance(mid))) < 0.05 \
                    and -0.1 < s_mid < length + 0.1:
                on.append(i)
                used[i] = True
        if not on:
            per.append({"surface": sf.name, "segments": 0, "coverage": 0.0})
            continue
        iv = sorted((min(float((np.array(segs[i][1]) - a) @ dvec),
                         float((np.array(segs[i][2]) - a) @ dvec)),
                     max(float((np.array(segs[i][1]) - a) @ dvec),
                         float((np.array(segs[i][2]) - a) @ dvec))) for i in on)
        cover, lo, hi = 0.0, iv[0][0], iv[0][1]
        for s0, s1 in iv[1:]:
            if s0 > hi:
                cover += max(0.0, min(hi, length) - max(lo, 0.0))
                lo, hi = s0, s1
            else:
                hi = max(hi, s1)
        cover += max(0.0, min(hi, length) - max(lo, 0.0))
        best = max(on, key=lambda i: math.dist(segs[i][1], segs[i][2]))
        ln, p1, p2 = segs[best]
        dr, dt = _dline(ln, tl)
        e = min(math.dist(p1, sf.p1) + math.dist(p2, sf.p2),
                math.dist(p1, sf.p2) + math.dist(p2, sf.p1)) / 2
        per.append({"surface": sf.name, "segments": len(on), "coverage": cover / length,
                    "drho": dr, "dtheta": dt, "end_err": e})
    return {"per_surface": per, "spurious": int(sum(not u for u in used)),
            "segments": len(segs)}


def run_level(setup: ScanSetup, mcfg: MappingConfig, noise: ScanNoise, seeds: list[int],
              quiet: bool) -> dict[str, Any]:
    walls: list[dict[str, Any]] = []
    plain: list[dict[str, Any]] = []
    rej = {"range": 0, "pair": 0, "incidence": 0, "accepted": 0}
    for exp, scene in (("IV-A", rectangular_room()), ("IV-B", table_room())):
        for seed in seeds:
            res, rows = one_scan(scene, setup, noise, seed, scene.positions[0])
            for k, v in res.fused.rejections().items():
                rej[k] += v
            for r in rows:
                r["exp"], r["seed"] = exp, seed
            walls.extend(r for r in rows if not r.get("uncorrected"))
            plain.extend(r for r in rows if r.get("uncorrected"))
    es = [e for r in walls if "err_sonar" in r for e in r["err_sonar"]]
    ec = [e for r in walls if "err_camera" in r for e in r["err_camera"]]
    merges = [merge_experiment(setup, mcfg, noise, s) for s in seeds]
    if not quiet:
        print(f"{'exp':5} {'seed':>4} {'surface':7} {'n':>3} {'Δρ mm':>7} {'Δθ °':>6} "
              f"{'end sonar m':>12} {'end camera m':>13}")
        for r in walls:
            print(f"{r['exp']:5} {r['seed']:4d} {r['surface']:7} {r['readings']:3d} "
                  f"{1e3 * r['drho']:7.2f} {r['dtheta']:6.3f} "
                  f"{max(r.get('err_sonar', [math.nan])):12.3f} "
                  f"{max(r.get('err_camera', [math.nan])):13.3f}")
        print(f"readings: {rej}")
        for s, m in zip(seeds, merges, strict=True):
            for key in ("paper_merge", "global_map"):
                q = m[key]
                cells = " ".join(f"{p['surface']}:{p['segments']}/{p['coverage']:.2f}"
                                 f"/{p.get('end_err', math.nan):.3f}"
                                 for p in q["per_surface"])
                print(f"IV-C seed {s} {key:11}: {q['segments']} segments, {q['spurious']} "
                      f"spurious; surface:segments/coverage/end error m  {cells}")
            print(f"IV-C seed {s} segments after each position: {m['segments_after_each']}")
    merged = [p for m in merges for p in m["paper_merge"]["per_surface"] if "drho" in p]
    out = {
        "max_drho_m": max(r["drho"] for r in walls),
        "max_dtheta_deg": max(r["dtheta"] for r in walls),
        "median_drho_m": float(np.median([r["drho"] for r in walls])),
        "median_dtheta_deg": float(np.median([r["dtheta"] for r in walls])),
        "walls": len(walls),
        "uncorrected_max_drho_m": max((r["drho"] for r in plain), default=math.nan),
        "uncorrected_max_dtheta_deg": max((r["dtheta"] for r in plain), default=math.nan),
        "endpoint_err_camera_m": float(np.mean(ec)),
        "endpoint_err_sonar_only_m": float(np.mean(es)),
        "endpoint_err_camera_max_m": float(np.max(ec)),
        "endpoint_ratio": float(np.mean(es) / max(np.mean(ec), 1e-9)),
        "rejections": rej,
        "merge_max_drho_m": max(p["drho"] for p in merged),
        "merge_max_dtheta_deg": max(p["dtheta"] for p in merged),
        "merge_mean_end_err_m": float(np.mean([p["end_err"] for p in merged])),
        "merge_mean_coverage": float(np.mean([p["coverage"] for m in merges
                                              for p in m["paper_merge"]["per_surface"]])),
        "merge_surfaces_one_segment": float(np.mean([p["segments"] == 1 for m in merges
                                                     for p in m["paper_merge"]["per_surface"]])),
        "merge_spurious": int(sum(m["paper_merge"]["spurious"] for m in merges)),
        "global_map_mean_coverage": float(np.mean([p["coverage"] for m in merges
                                                   for p in m["global_map"]["per_surface"]])),
        "global_map_spurious": int(sum(m["global_map"]["spurious"] for m in merges)),
    }
    out["goals_met"] = bool(out["max_drho_m"] <= 0.02 and out["max_dtheta_deg"] <= 1.0
                            and out["endpoint_ratio"] >= 3.0)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=None)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    cfg = load_config(args.config) if args.config else SonardConfig()
    setup = cfg.dual_scanner.setup()
    seeds = list(range(1, args.seeds + 1))
    t0 = time.perf_counter()
    levels = {}
    for name, noise in LEVELS.items():
        if not args.quiet:
            print(f"== noise level {name}: {noise}")
        # the configuration describes the sensor: σ of a reading as simulated
        lv_setup = replace(setup, scanner=replace(setup.scanner,
                                                  sigma_range_m=noise.sigma_range_m))
        levels[name] = run_level(lv_setup, cfg.mapping, noise, seeds, args.quiet)
    d = levels["default"]
    out = {k: d[k] for k in ("max_drho_m", "max_dtheta_deg", "endpoint_err_camera_m",
                             "endpoint_err_sonar_only_m", "endpoint_ratio")}
    out["goals_met"] = d["goals_met"]
    out["levels"] = levels
    out["seeds"] = seeds
    out["paper"] = PAPER
    out["seconds"] = time.perf_counter() - t0
    if not args.quiet:
        for name, lv in levels.items():
            print(f"{name}: max Δρ {lv['max_drho_m']:.4f} m, max Δθ {lv['max_dtheta_deg']:.3f}° "
                  f"(without the fused distance {lv['uncorrected_max_drho_m']:.4f} m, "
                  f"{lv['uncorrected_max_dtheta_deg']:.3f}°), "
                  f"end points camera {lv['endpoint_err_camera_m']:.3f} m vs sonar only "
                  f"{lv['endpoint_err_sonar_only_m']:.3f} m (×{lv['endpoint_ratio']:.1f}); "
                  f"merge max Δρ {lv['merge_max_drho_m']:.4f} m, Δθ "
                  f"{lv['merge_max_dtheta_deg']:.3f}°, coverage {lv['merge_mean_coverage']:.2f}")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
