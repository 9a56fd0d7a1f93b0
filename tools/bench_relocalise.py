"""Relocalisation bench (issue #14): global localisation against the office map.

    python tools/bench_relocalise.py [--trials 100] [--kidnaps 100] [--seed 1] [--quiet]
                                     [--config FILE] [--noise default|harsh]
                                     [--only s3,k17,…] [--trace] [--dump FILE]

Cycles of the office ``tour`` (it visits the whole room) from sonard.sim.simulator with the
bench odometry (5 % translation, 3°/m heading, 1 % rotation drift plus the simulator's
random part) and the echo noise at ``--noise`` (``default`` or the documented ``harsh`` level,
sonard.sim.noise.HARSH), run through sonard.pipeline.CycleProcessor exactly as ``sonard
replay`` does:

- **random start**: a trial starts at a random cycle of the tour (a random place and heading
  in the office) with ``relocalise_at_start``: no initial pose. It succeeds when the first
  estimate that is not ``lost`` (the relocalisation's) comes within ``--cycles`` (10) cycles
  and within 0.3 m of the truth; a *wrong* relocalisation is one further than 0.3 m (or 10°).
- **kidnap**: the filter tracks the tour from the true pose for 20 cycles, then the robot is
  carried 1.8–2.2 m to another place of the tour without odometry (the odometry goes on from
  where it was). The pipeline must declare the pose ``lost`` and, from there,
  relocalise (``relocalise_when_lost``) within ``--cycles`` cycles; counted from the first
  ``lost`` cycle.

Trials alternate between two simulated tours (seeds ``--seed`` and ``--seed`` + 1). Prints a
per-trial table (a line per trial as it ends: ``s<i>`` the i-th random start, ``k<i>`` the
i-th kidnap) and, last, one JSON line: ``found_share`` (random start, within the cycles
and right), ``wrong`` (all trials), ``kidnap_found_share``, cycles to relocalise (median,
max), ``goals_met`` (≥ 95 % both, no wrong relocalisation).

``--only s3,k17`` runs only those trials (the same ones as in the full run: every trial's
start is drawn all the same), to iterate on the failing ones; the shares are then over the
trials run. ``--trace`` prints, for every relocalising cycle of each trial run, the
relocaliser's state (``Relocaliser.trace``) with the error of its best pose against the truth.
``--dump FILE`` writes that state of every relocalising cycle as JSON lines with the
confirmation switched off, so that every trial runs ``3 × --cycles`` cycles and a
confirmation rule can be replayed offline on the same evidence (the carried hypotheses do
not depend on it). Caveat: a relocalisation started by a false ``lost`` in a kidnap trial's
20 tracking cycles never ends there, so the kidnap meets a running relocalisation; such
trials are those whose first dumped cycle has ``cycle`` > 1 (leave them out).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TextIO

import numpy as np

from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2
from sonard.pipeline import CycleProcessor
from sonard.sim.noise import NOISE_LEVELS
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator

WRONG_M = 0.3
WRONG_DEG = 10.0
GOAL_SHARE = 0.95


@dataclass(frozen=True, slots=True)
class Tour:
    truth: list[Pose2]
    cycles: list[Cycle]


def make_tour(cfg: SonardConfig, seed: int) -> Tour:
    sc = load_scenario("office")
    sim = Simulator(cfg, sc, seed=seed, path="tour")
    dp = sc.drive_named("tour")
    assert dp is not None
    n = int(dp.duration_s / sim.period)
    out = [sim.cycle(k) for k in range(n)]
    return Tour([c.truth for c in out], [c.cycle for c in out])


def error(est: Pose2, truth: Pose2) -> tuple[float, float]:
    return (
        math.hypot(est.x - truth.x, est.y - truth.y),
        math.degrees(abs(wrap_angle(est.theta - truth.theta))),
    )


@dataclass(frozen=True, slots=True)
class Trial:
    kind: str
    start: int
    cycles: int | None  # to the relocalisation (None: not within the run)
    err_m: float | None
    err_deg: float | None
    lost_at: int | None = None  # kidnap: cycles from the kidnap to the first lost estimate

    @property
    def wrong(self) -> bool:
        return self.err_m is not None and (
            self.err_m > WRONG_M or (self.err_deg or 0.0) > WRONG_DEG
        )


class Tracer:
    """``--trace`` (print) and ``--dump`` (JSON lines) of the relocaliser's state per cycle."""

    def __init__(self, show: bool, dump: TextIO | None) -> None:
        self.show, self.dump = show, dump
        self.trial = ""
        self._held: object | None = None

    @property
    def on(self) -> bool:
        return self.show or self.dump is not None

    def begin(self, trial: str) -> None:
        self.trial, self._held = trial, None
        if self.show:
            print(trial, flush=True)

    def cycle(self, proc: CycleProcessor, truth: Pose2, i: int) -> None:
        """The running relocaliser's state of this cycle; the relocaliser of the previous
        cycle is held (the localizer drops it in the cycle that succeeds)."""
        reloc = getattr(proc.localizer, "_reloc", None)
        if reloc is not None:
            self._held = reloc
        if self._held is None:
            return
        info = dict(getattr(self._held, "trace", {}))
        if int(info.get("cycle", -1)) != getattr(self._held, "cycles", -2):
            return
        best = info.pop("best", None)
        arrays = {k: info.pop(k) for k in list(info) if isinstance(info[k], np.ndarray)}
        err = ""
        if isinstance(best, Pose2):
            e, d = error(best, truth)
            info["err_m"], info["err_deg"] = round(e, 3), round(d, 2)
            err = f" best_err {e:.2f} m {d:.1f}°"
        if self.dump is not None:
            self.dump.write(json.dumps({"trial": self.trial, "i": i, **info}) + "\n")
        if self.show:
            if "poses" in arrays:  # the scored pose nearest the truth: its scores and rank
                err += _near(arrays, truth)
            print(f"    {i:3d}{err} " + " ".join(f"{k} {v}" for k, v in info.items()),
                  flush=True)


def _near(arrays: dict[str, np.ndarray], truth: Pose2) -> str:
    out = ""
    for prefix, score_key in (("all_", "all_line_score"), ("", "score")):
        poses = arrays[prefix + "poses"]
        d = np.hypot(poses[:, 0] - truth.x, poses[:, 1] - truth.y)
        dth = np.degrees(np.abs(np.remainder(poses[:, 2] - truth.theta + math.pi, 2 * math.pi)
                                - math.pi))
        near = np.flatnonzero((d < 0.1) & (dth < 4.0))
        tag = "all" if prefix else "scored"
        if not near.size:
            out += f" | {tag}: truth absent"
            close = np.flatnonzero((d < 0.3) & (dth < 10.0))
            if close.size:  # the nearest pose within a wrong relocalisation's bounds
                sc = arrays[score_key]
                k = int(close[np.argmin(d[close] + 0.02 * dth[close])])
                out += (f" (nearest {d[k]:.2f} m {dth[k]:.1f}° score {sc[k]:.2f}"
                        f" rank {int(np.sum(sc > sc[k]))})")
            continue
        sc = arrays[score_key]
        k = int(near[np.argmax(sc[near])])
        rank = int(np.sum(sc > sc[k]))
        out += f" | {tag}: truth score {sc[k]:.2f} rank {rank}"
        if not prefix:
            out += f" lines {arrays['line_score'][k]:.1f} n {int(arrays['counts'][k])}"
    return out


def random_start(
    cfg: SonardConfig, tour: Tour, k0: int, max_cycles: int, trace: Tracer | None = None
) -> Trial:
    loc = cfg.localization.model_copy(update={"relocalise_at_start": True})
    proc = CycleProcessor(cfg.model_copy(update={"localization": loc}),
                          load_scenario("office").map, build_map=False)
    for i in range(3 * max_cycles):
        k = (k0 + i) % len(tour.cycles)
        est = proc.process(tour.cycles[k]).estimate
        assert est is not None
        if trace is not None:
            trace.cycle(proc, tour.truth[k], i + 1)
        if not est.lost:
            e, d = error(est.pose, tour.truth[k])
            return Trial("start", k0, i + 1, e, d)
    return Trial("start", k0, None, None, None)


def kidnap(
    cfg: SonardConfig, tour: Tour, k1: int, k2: int, max_cycles: int,
    trace: Tracer | None = None,
) -> Trial:
    """Track 20 cycles up to k1, then go on from k2 with the odometry continued from k1."""
    proc = CycleProcessor(cfg, load_scenario("office").map, build_map=False)
    proc.reset_pose(tour.truth[k1 - 20])
    for k in range(k1 - 20, k1 + 1):
        c = tour.cycles[k]
        proc.process(c)
    o1, o2 = tour.cycles[k1].odom, tour.cycles[k2].odom
    assert o1 is not None
    assert o2 is not None
    shift = o1.compose(o2.inverse())  # odometry continues from where it was
    lost_at: int | None = None
    t1 = tour.cycles[k1].t
    for i in range(1, 200):
        k = (k2 + i) % len(tour.cycles)
        c = tour.cycles[k]
        assert c.odom is not None
        moved = replace(c, t=t1 + 0.25 * i, odom=shift.compose(c.odom))
        est = proc.process(moved).estimate
        assert est is not None
        if est.lost and lost_at is None:
            lost_at = i
        if trace is not None and lost_at is not None:
            trace.cycle(proc, tour.truth[k], i - lost_at + 1)
        if lost_at is not None and not est.lost:
            e, d = error(est.pose, tour.truth[k])
            return Trial("kidnap", k1, i - lost_at, e, d, lost_at)
        if lost_at is not None and i - lost_at > 3 * max_cycles:
            break
    return Trial("kidnap", k1, None, None, None, lost_at)


def kidnap_pairs(tour: Tour, rng: np.random.Generator, n: int) -> list[tuple[int, int]]:
    xy = np.array([[p.x, p.y] for p in tour.truth])
    out: list[tuple[int, int]] = []
    while len(out) < n:
        k1 = int(rng.integers(40, len(xy) - 1))
        d = np.hypot(*(xy - xy[k1]).T)
        far = np.flatnonzero((d >= 1.8) & (d <= 2.2))
        if far.size:
            out.append((k1, int(rng.choice(far))))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--config", help="configuration file (default: built-in defaults)")
    ap.add_argument("--trials", type=int, default=100, help="random-start trials")
    ap.add_argument("--kidnaps", type=int, default=100, help="kidnap trials")
    ap.add_argument("--cycles", type=int, default=10, help="cycles allowed to relocalise")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quiet", action="store_true", help="no per-trial table")
    ap.add_argument("--noise", choices=tuple(NOISE_LEVELS), default="default",
                    help="noise level of the echoes (sonard.sim.noise.NOISE_LEVELS)")
    ap.add_argument("--only", default="",
                    help="run only these trials: s<i> random start, k<i> kidnap (comma list)")
    ap.add_argument("--trace", action="store_true",
                    help="print the relocaliser's state in every relocalising cycle")
    ap.add_argument("--dump", default="",
                    help="write the relocaliser's state of every cycle as JSON lines to this "
                         "file, never confirming (to study confirmation rules offline)")
    args = ap.parse_args(argv)
    only = {x.strip() for x in args.only.split(",") if x.strip()}

    base = load_config(args.config) if args.config else SonardConfig()
    sim = base.sim.model_copy(update={
        "odom_trans_scale": 0.05, "odom_rot_scale": 0.01,
        "odom_heading_bias_rad_per_m": math.radians(3.0),
        **NOISE_LEVELS[args.noise],
    })
    cfg = base.model_copy(update={"sim": sim})
    dump = open(args.dump, "w") if args.dump else None  # noqa: SIM115
    if dump is not None:  # every trial runs its full length: never confirmed
        cfg = cfg.model_copy(update={"localization": cfg.localization.model_copy(
            update={"reloc_confirm_cycles": 10**6})})
    tracer = Tracer(args.trace, dump) if args.trace or dump is not None else None
    tours = [make_tour(cfg, args.seed), make_tour(cfg, args.seed + 1)]
    rng = np.random.default_rng([args.seed, 14])
    trials: list[Trial] = []
    if not args.quiet:
        print(f"{'trial':>5} {'kind':>6} {'start':>5} {'lost_at':>7} {'cycles':>6} {'err_m':>6} "
              f"{'err_deg':>7}", flush=True)

    def show(name: str, tr: Trial) -> None:
        trials.append(tr)
        if args.quiet:
            return
        print(
            f"{name:>5} {tr.kind:>6} {tr.start:5d} "
            f"{tr.lost_at if tr.lost_at is not None else '-':>7} "
            f"{tr.cycles if tr.cycles is not None else '-':>6} "
            f"{tr.err_m if tr.err_m is not None else float('nan'):6.3f} "
            f"{tr.err_deg if tr.err_deg is not None else float('nan'):7.2f}"
            + ("  WRONG" if tr.wrong else "")
            + ("  MISS" if tr.cycles is None or tr.cycles > args.cycles else ""),
            flush=True,
        )

    t0 = time.perf_counter()
    starts_k = [int(rng.integers(0, len(tours[i % 2].cycles))) for i in range(args.trials)]
    for i, k0 in enumerate(starts_k):
        if not only or f"s{i}" in only:
            if tracer is not None:
                tracer.begin(f"s{i}")
            show(f"s{i}", random_start(cfg, tours[i % 2], k0, args.cycles, tracer))
    t_start = time.perf_counter() - t0
    pairs = [kidnap_pairs(tours[i % 2], rng, 1)[0] for i in range(args.kidnaps)]
    for i, (k1, k2) in enumerate(pairs):
        if not only or f"k{i}" in only:
            if tracer is not None:
                tracer.begin(f"k{i}")
            show(f"k{i}", kidnap(cfg, tours[i % 2], k1, k2, args.cycles, tracer))

    def found(tr: Trial) -> bool:
        return tr.cycles is not None and tr.cycles <= args.cycles and not tr.wrong

    starts = [tr for tr in trials if tr.kind == "start"]
    kids = [tr for tr in trials if tr.kind == "kidnap"]
    right = [tr for tr in trials if tr.cycles is not None and not tr.wrong]
    cyc = [tr.cycles for tr in starts if tr.cycles is not None]
    kcyc = [tr.cycles for tr in kids if tr.cycles is not None]
    out: dict[str, object] = {
        "scenario": "office",
        "path": "tour",
        "noise": args.noise,
        "max_cycles": args.cycles,
        "trials": len(starts),
        "found_share": round(sum(map(found, starts)) / max(len(starts), 1), 3),
        "cycles_median": float(np.median(cyc)) if cyc else None,
        "cycles_max": int(max(cyc)) if cyc else None,
        "kidnaps": len(kids),
        "kidnap_declared_lost": sum(1 for tr in kids if tr.lost_at is not None),
        "kidnap_lost_after_median": (
            float(np.median([tr.lost_at for tr in kids if tr.lost_at is not None]))
            if any(tr.lost_at is not None for tr in kids) else None
        ),
        "kidnap_found_share": round(sum(map(found, kids)) / max(len(kids), 1), 3),
        "kidnap_cycles_median": float(np.median(kcyc)) if kcyc else None,
        "kidnap_cycles_max": int(max(kcyc)) if kcyc else None,
        "wrong": sum(1 for tr in trials if tr.wrong),
        "err_m_max": round(max((tr.err_m or 0.0) for tr in right), 4) if right else None,
        "err_deg_max": round(max((tr.err_deg or 0.0) for tr in right), 2) if right else None,
        "s_per_start_trial": round(t_start / max(len(starts), 1), 3),
    }
    out["goals_met"] = bool(
        out["found_share"] >= GOAL_SHARE  # type: ignore[operator]
        and (not kids or out["kidnap_found_share"] >= GOAL_SHARE)  # type: ignore[operator]
        and out["wrong"] == 0
    )
    print(json.dumps(out))
    if dump is not None:
        dump.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
