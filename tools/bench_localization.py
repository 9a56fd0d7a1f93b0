"""Localization bench: the simulated office drive with drifting odometry (issue #6).

    python tools/bench_localization.py [--loops 3] [--seed 1] [--scenario office]
                                       [--path drive|tour] [--slam coupled|decoupled] [--quiet]
                                       [--noise default|harsh] [--config config/wheelchair.toml]

Cycles come from the scenario's drive (``--path``: ``drive``, the default, or another named
drive of the scenario such as the office ``tour`` that visits the whole room;
sonard.sim.simulator: echo model, echo noise at ``--noise`` (``default`` or the documented
``harsh`` level, sonard.sim.noise.HARSH, docs/simulation.md), firing
groups along the motion, odometry drift of 5 % translation, 3°/m heading and 1 % rotation
unless overridden, plus the simulator's random odometry part) and run through the same
per-cycle chain as the daemon and ``sonard replay`` (sonard.pipeline.CycleProcessor), once
with the scenario map as prior map (localization) and once without (SLAM). Prints a per-cycle
error table and, as the last line, one JSON object:

- ``rms_pos_m``, ``max_pos_m``, ``rms_theta_deg``: EKF against the prior map;
- ``odom``: the same for odometry alone;
- ``slam``: the EKF in SLAM mode and its map, scored by ``sonard.mapping.quality`` against
  the scenario's sonar-visible walls, sampled every 1 cm. A true wall point is *mapped* when
  a built segment passes within 5 cm of it at a direction within 3°; a built point is
  *spurious* when no true wall does. The shares say what they are relative to
  (``shares_relative_to``):
  - ``mapped_share`` = ``mapped_m`` / ``observable_m``, the *observable* true wall length: the
    wall points that lie on the perpendicular of an echo path's (virtual) sensor at one of the
    drive's true poses (a specular echo returns along the wall normal), within
    ``sensors.range_max_m`` of it, inside that path's detection angle (the sensor faces the
    wall) and with no other wall between them (line of sight; this also removes the far
    faces of closed objects and walls behind others);
  - ``mapped_share_total`` = ``mapped_total_m`` / ``true_m``, the whole sonar-visible true
    wall length of the map, seen or not;
  - ``spurious_share`` = ``spurious_m`` / ``built_m``, the built map's length.
- ``goals_met``: the prior-map goals; ``slam_goals_met``: the SLAM map goals on the observable
  length; ``slam_goals_met_total``: the same on the whole true wall length (``mapped_share_total``;
  met by the office tour, which passes within reach of nearly every wall, not by the short drive).

Goals: prior map position RMS ≤ 0.03 m and heading RMS ≤ 1.5°; SLAM ``mapped_share`` ≥ 0.80
and ``spurious_share`` ≤ 0.10. The issue asks for "≥ 80 % of the true wall length mapped";
the bench compares against the observable length because a map can only hold what the
drive lets the sonar see: on the office drive 6.5 m of the 24.3 m of walls are observable
(the rest is beyond 2 m of every sensor, behind the rack or the movable wall, or faces
away), so ``mapped_share_total`` stays near 0.27 however good the map is (a little more
than 6.5 / 24.3: the beams also catch wall points slightly off the sensors' perpendiculars).
Both are printed. ``--path tour`` drives the whole office (19.4 m observable; docs/mapping.md,
"The office tour"): the coupled SLAM (``--slam coupled``, the default) meets the goals there,
the decoupled strategy (``--slam decoupled``) does not.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.extraction import extract
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.localization import Localizer
from sonard.localization.slam import CoupledSlam
from sonard.mapping.global_map import GlobalMap
from sonard.mapping.quality import map_quality
from sonard.maps.model import LineMap
from sonard.pipeline import POSE_METHODS, CycleProcessor, prior_targets, uses_coupled_slam
from sonard.sim.environment import Environment
from sonard.sim.faults import FaultSet
from sonard.sim.noise import NOISE_LEVELS
from sonard.sim.scenarios import Scenario, load_scenario
from sonard.sim.simulator import Simulator

MAP_TOL_M = 0.05
MAP_TOL_RAD = math.radians(3.0)
SLAM_MAPPED_MIN = 0.80  # of the observable true wall length (module doc)
SLAM_SPURIOUS_MAX = 0.10  # of the built length


@dataclass(frozen=True, slots=True)
class Drive:
    truth: list[Pose2]
    odom: list[Pose2]
    cycles: list[Cycle]


def make_drive(
    sc: Scenario,
    cfg: SonardConfig,
    loops: float,
    seed: int,
    faults: FaultSet | None = None,
    path: str = "drive",
) -> Drive:
    """Cycles of ``loops`` laps of the scenario drive ``path`` from sonard.sim.Simulator."""
    dp = sc.drive_named(path)
    if dp is None:
        raise SystemExit(f"scenario {sc.name} has no drive {path!r} ({', '.join(sc.path_names)})")
    sim = Simulator(cfg, sc, seed=seed, path=path, faults=faults)
    n = int(loops * dp.duration_s / sim.period) + 1
    truth, odom, cycles = [], [], []
    for k in range(n):
        c = sim.cycle(k)
        truth.append(c.truth)
        odom.append(c.odom)
        cycles.append(c.cycle)
    return Drive(truth, odom, cycles)


@dataclass(frozen=True, slots=True)
class Errors:
    pos: np.ndarray
    theta: np.ndarray

    @staticmethod
    def of(est: Sequence[Pose2], truth: Sequence[Pose2]) -> Errors:
        pos = np.array([math.hypot(e.x - t.x, e.y - t.y) for e, t in zip(est, truth, strict=True)])
        th = np.array([wrap_angle(e.theta - t.theta) for e, t in zip(est, truth, strict=True)])
        return Errors(pos, th)

    def summary(self) -> dict[str, float]:
        return {
            "rms_pos_m": round(float(np.sqrt(np.mean(self.pos**2))), 4),
            "max_pos_m": round(float(np.max(self.pos)), 4),
            "rms_theta_deg": round(math.degrees(float(np.sqrt(np.mean(self.theta**2)))), 3),
            "max_theta_deg": round(math.degrees(float(np.max(np.abs(self.theta)))), 3),
        }


@dataclass(frozen=True, slots=True)
class Run:
    poses: list[Pose2]
    matched: list[int]
    lost: list[bool]
    built: LineMap | None
    ms_per_cycle: float


def extract_all(cfg: SonardConfig, drive: Drive) -> list[list[ExtractedLine]]:
    """The lines of every cycle by the method the pipeline uses for the pose."""
    ring = cfg.sensors.ring()
    methods = tuple(m for m in POSE_METHODS if m in cfg.extraction.methods)[:1]
    return [extract(c, ring, cfg.extraction, methods) for c in drive.cycles]


def run_chain(
    cfg: SonardConfig, drive: Drive, lines: list[list[ExtractedLine]], prior: LineMap | None
) -> Run:
    """Localizer (with the ring: lines moved to the cycle start) against the prior map, or in
    SLAM mode CoupledSlam (``localization.slam = "coupled"``) or Localizer → GlobalMap. With
    a prior map the Localizer has its walls and corners (``environment``), as in the
    pipeline: the matching refuses lines turned towards a wall's corner (docs/localization.md,
    "Lines next to a concave corner")."""
    ring = cfg.sensors.ring()
    coupled = uses_coupled_slam(cfg, prior)
    env = Environment.from_map(prior) if prior is not None else None
    loc = (CoupledSlam(cfg.localization, cfg.mapping, ring=ring) if coupled
           else Localizer(cfg.localization, ring=ring, environment=env))
    loc.reset(drive.odom[0])  # recorded odometry is world-aligned at the start
    targets = prior_targets(prior) if prior is not None else None
    gmap = GlobalMap(cfg.mapping) if prior is None and not coupled else None
    poses, matched, lost = [], [], []
    t0 = time.perf_counter()
    for cyc, cyc_lines in zip(drive.cycles, lines, strict=True):
        tg = targets if targets is not None else gmap.targets() if gmap is not None else None
        est = loc.step(cyc.t, cyc.odom, [ln for ln in cyc_lines if not ln.pseudo], tg)
        if gmap is not None and not est.lost:
            gmap.integrate(est, loc.deskewed(cyc_lines), cyc.t)  # decoupled SLAM (5.4)
        poses.append(est.pose)
        matched.append(est.matched)
        lost.append(est.lost)
    ms = 1e3 * (time.perf_counter() - t0) / max(len(drive.cycles), 1)
    built = None
    if gmap is not None:
        gmap.consolidate()
        built = gmap.to_line_map()
    elif isinstance(loc, CoupledSlam):
        loc.consolidate()
        built = loc.to_line_map()
    return Run(poses, matched, lost, built, ms)


def run_pipeline(cfg: SonardConfig, drive: Drive, prior: LineMap | None) -> Run:
    """The same through sonard.pipeline.CycleProcessor, exactly as ``sonard replay`` runs."""
    proc = CycleProcessor(cfg, prior, build_map=prior is None)
    poses, matched, lost = [], [], []
    t0 = time.perf_counter()
    for cyc in drive.cycles:
        est = proc.process(cyc).estimate
        if est is None:
            raise SystemExit("the pipeline produced no pose estimate")
        poses.append(est.pose)
        matched.append(est.matched)
        lost.append(est.lost)
    ms = 1e3 * (time.perf_counter() - t0) / max(len(drive.cycles), 1)
    return Run(poses, matched, lost, proc.line_map() if prior is None else None, ms)


def slam_map_quality(
    built: LineMap, truth_map: LineMap, truth: Sequence[Pose2], ring: SensorRing, reach_m: float
) -> dict[str, object]:
    """The SLAM map scored by sonard.mapping.quality (5 cm / 3°, sampled every 1 cm).

    ``mapped_share`` is relative to the observable true wall length, ``mapped_share_total``
    to the whole sonar-visible true wall length (module doc). The viewpoints are the echo
    paths' (virtual) sensors of the ring at every true pose, with their axes and half
    detection angles.
    """
    walls = LineMap(tuple(s for s in truth_map.segments if s.sonar_visible))
    paths = ring.paths
    view, head = [], []
    for p in truth:
        view.append(p.to_world(paths.origin))
        head.append(paths.axis + p.theta)
    pos = np.array(view, dtype=np.float64)  # (poses, paths, 2)
    steps = np.hypot(*np.diff(pos, axis=0).transpose(2, 0, 1)) if len(truth) > 1 else None
    tol = 0.5 * float(steps.max()) if steps is not None else None
    q = map_quality(
        built, walls, MAP_TOL_M, math.degrees(MAP_TOL_RAD), positions=pos.reshape(-1, 2),
        reach_m=reach_m, headings=np.concatenate(head),
        half_width=np.tile(paths.half_width, len(truth)), along_tol_m=tol,
    )
    obs = q.observable_length_m or 0.0
    share_obs = q.mapped_share_observable or 0.0
    return {
        "observable_m": round(obs, 3),
        "mapped_m": round(q.mapped_observable_m or 0.0, 3),
        "mapped_share": round(share_obs, 4),
        "true_m": round(q.true_length_m, 3),
        "mapped_total_m": round(q.mapped_length_m, 3),
        "mapped_share_total": round(q.mapped_share, 4),
        "built_m": round(q.built_length_m, 3),
        "spurious_m": round(q.spurious_length_m, 3),
        "spurious_share": round(q.spurious_share, 4),
        "shares_relative_to": {
            "mapped_share": "observable_m: sonar-visible true walls on the perpendicular of a "
            f"(virtual) sensor at a true pose, within {reach_m:g} m, inside its detection "
            "angle, in line of sight",
            "mapped_share_total": "true_m: all sonar-visible true walls",
            "spurious_share": "built_m: the built map length",
        },
        "segments": len(built.segments),
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--config", help="configuration file (default: built-in defaults)")
    ap.add_argument("--scenario", default="office")
    ap.add_argument("--path", default="drive", help="the scenario drive (default: drive)")
    ap.add_argument("--loops", type=float, default=3.0, help="laps of the scenario drive")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trans-drift", type=float, default=0.05, help="odometry translation scale")
    ap.add_argument("--heading-drift", type=float, default=3.0, help="odometry heading °/m")
    ap.add_argument("--rot-drift", type=float, default=0.01, help="odometry rotation scale")
    ap.add_argument("--fault", action="append", default=[], help="sim fault, e.g. 5:squinting:10")
    ap.add_argument("--no-slam", action="store_true")
    ap.add_argument(
        "--slam",
        choices=("coupled", "decoupled"),
        help="SLAM strategy (localization.slam; default: the configuration's, coupled)",
    )
    ap.add_argument(
        "--pipeline", action="store_true", help="run through sonard.pipeline.CycleProcessor"
    )
    ap.add_argument("--quiet", action="store_true", help="no per-cycle table")
    ap.add_argument("--noise", choices=tuple(NOISE_LEVELS), default="default",
                    help="noise level of the echoes (sonard.sim.noise.NOISE_LEVELS)")
    args = ap.parse_args(argv)

    base = load_config(args.config) if args.config else SonardConfig()
    sim_cfg = base.sim.model_copy(
        update={
            **NOISE_LEVELS[args.noise],
            "odom_trans_scale": args.trans_drift,
            "odom_rot_scale": args.rot_drift,
            "odom_heading_bias_rad_per_m": math.radians(args.heading_drift),
        }
    )
    loc_cfg = base.localization
    if args.slam:
        loc_cfg = loc_cfg.model_copy(update={"slam": args.slam})
    cfg = base.model_copy(update={"sim": sim_cfg, "localization": loc_cfg})
    sc = load_scenario(args.scenario)
    faults = FaultSet.parse(args.fault, cfg.sensors.ring().count) if args.fault else None
    drive = make_drive(sc, cfg, args.loops, args.seed, faults, args.path)
    if args.pipeline:
        prior = run_pipeline(cfg, drive, sc.map)
        slam = None if args.no_slam else run_pipeline(cfg, drive, None)
    else:
        lines = extract_all(cfg, drive)
        prior = run_chain(cfg, drive, lines, sc.map)
        slam = None if args.no_slam else run_chain(cfg, drive, lines, None)

    e_ekf = Errors.of(prior.poses, drive.truth)
    e_odo = Errors.of(drive.odom, drive.truth)
    e_slam = Errors.of(slam.poses, drive.truth) if slam is not None else None
    if not args.quiet:
        head = f"{'k':>4} {'t_s':>6} {'ekf_m':>7} {'ekf_deg':>7} {'odo_m':>7} {'odo_deg':>7} "
        head += f"{'match':>5} {'lost':>4}"
        if e_slam is not None:
            head += f" {'slam_m':>7} {'slam_deg':>8}"
        print(head)
        for k, cyc in enumerate(drive.cycles):
            row = (
                f"{k:4d} {cyc.t:6.2f} {e_ekf.pos[k]:7.3f} {math.degrees(e_ekf.theta[k]):7.2f} "
                f"{e_odo.pos[k]:7.3f} {math.degrees(e_odo.theta[k]):7.2f} "
                f"{prior.matched[k]:5d} {int(prior.lost[k]):4d}"
            )
            if e_slam is not None:
                row += f" {e_slam.pos[k]:7.3f} {math.degrees(e_slam.theta[k]):8.2f}"
            print(row)
    out: dict[str, object] = {
        "scenario": sc.name,
        "path": args.path,
        "noise": args.noise,
        "faults": list(args.fault),
        "chain": "pipeline" if args.pipeline else "localizer+slam",
        "slam_strategy": cfg.localization.slam,
        "cycles": len(drive.cycles),
        "distance_m": round(
            sum(
                math.hypot(b.x - a.x, b.y - a.y)
                for a, b in zip(drive.truth, drive.truth[1:], strict=False)
            ),
            2,
        ),
        **e_ekf.summary(),
        "lost_cycles": int(sum(prior.lost)),
        "matched_mean": round(float(np.mean(prior.matched)), 2),
        "ms_per_cycle": round(prior.ms_per_cycle, 2),  # localizer (+ extraction with --pipeline)
        "odom": e_odo.summary(),
    }
    if slam is not None and e_slam is not None:
        quality = (
            slam_map_quality(
                slam.built, sc.map, drive.truth, cfg.sensors.ring(), cfg.sensors.range_max_m
            )
            if slam.built is not None
            else {}
        )
        out["slam"] = {**e_slam.summary(), "lost_cycles": int(sum(slam.lost)), **quality}
    ok = e_ekf.summary()
    out["goals_met"] = bool(ok["rms_pos_m"] <= 0.03 and ok["rms_theta_deg"] <= 1.5)
    if slam is not None and "slam" in out:
        sq = out["slam"]
        assert isinstance(sq, dict)
        out["slam_goals_met"] = bool(
            sq.get("mapped_share", 0.0) >= SLAM_MAPPED_MIN
            and sq.get("spurious_share", 1.0) <= SLAM_SPURIOUS_MAX
        )
        # the words taken literally: of all true wall length, seen or not
        out["slam_goals_met_total"] = bool(
            sq.get("mapped_share_total", 0.0) >= SLAM_MAPPED_MIN
            and sq.get("spurious_share", 1.0) <= SLAM_SPURIOUS_MAX
        )
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
