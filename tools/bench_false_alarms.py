"""False-alarm bench (issue #11, "must not cry wolf"): faultless runs, fault entries counted.

Every sensor is healthy; every perceptual fault entry is a false alarm. Runs a grid of
configs × scenes × paths × noise levels × seeds × models (prior map, SLAM) and prints per run
the entries by kind and the faulty sensor-cycles, then a table and a last JSON line.

Noise levels: ``default`` (the simulator's), ``harsh`` (sonard.sim.noise.HARSH), ``mid``
(halfway: range noise, dropouts, spurious, temperature halfway; ghosts, rough walls and
crosstalk at half their gain / probability), ``max`` (HARSH with the issue's maxima, 10 %
dropouts and 5 % spurious echoes). ``--sim key=value,...`` overrides sim keys on top (e.g.
``crosstalk_prob=0`` to find which artefact drives which kind).

  .venv/bin/python tools/bench_false_alarms.py --cases office:tour,office:drive \\
      --levels default,mid,harsh --seeds 1,2 --cycles 300 --models map,slam

``--cases`` items are ``scene:path`` or ``config/scene:path`` (config file stem in config/,
default xr4000; e.g. ``wheelchair/corridor:drive``). ``--detail`` prints every entry (cycle,
sensor, kind, diagnosis figures). ``--rate HZ`` runs the ring at that cycle rate instead of the
configuration's (``daemon.cycle_period_s``; the robot drives the same path in the same time,
e.g. ``--rate 40`` with ``--cycles 4000`` for 100 s at 40 Hz: the decisions' time base,
``faults.evidence_period_s``). ``--faults key=value,...`` overrides fault keys (e.g.
``evidence_period_s=0``: every cycle is evidence).
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from sonard.config.load import load_config
from sonard.pipeline import CycleProcessor
from sonard.sim.faults import FaultSet
from sonard.sim.noise import HARSH
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator

PERCEPTUAL_IGNORED = {"localization_lost", "blind_sector"}  # not a sensor's fault entry


def level_overrides(level: str) -> dict[str, float]:
    if level == "default":
        return {}
    if level == "harsh":
        return dict(HARSH)
    if level == "mid":
        from sonard.config.sim import SimConfig

        base = SimConfig()
        out: dict[str, float] = {}
        for k, v in HARSH.items():
            b = float(getattr(base, k))
            out[k] = b + 0.5 * (float(v) - b)
        return out
    if level == "max":
        return {**HARSH, "dropout_prob": 0.10, "spurious_prob": 0.05}
    raise SystemExit(f"unknown level {level!r} (default, mid, harsh, max)")


def parse_sim(spec: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in filter(None, spec.split(",")):
        k, _, v = item.partition("=")
        out[k.strip()] = float(v)
    return out


def run(
    case: tuple[str, str, str, str, int, int, str, dict[str, float], bool, float,
                dict[str, float]]
) -> dict[str, Any]:
    config, scene, path, level, seed, cycles, model, extra, detail, rate, fover = case
    cfg = load_config(f"config/{config}.toml")
    if rate > 0.0:
        cfg = cfg.model_copy(
            update={"daemon": cfg.daemon.model_copy(update={"cycle_period_s": 1.0 / rate})}
        )
    over = {**level_overrides(level), **extra}
    cfg = cfg.model_copy(update={"sim": cfg.sim.model_copy(update=over),
                                 "faults": cfg.faults.model_copy(update=fover)})
    scen = load_scenario(scene)
    sim = Simulator(cfg, scen, faults=FaultSet(), seed=seed, path=path)
    proc = CycleProcessor(cfg, scen.map if model == "map" else None)
    kinds: collections.Counter[str] = collections.Counter()
    other: collections.Counter[str] = collections.Counter()
    faulty_sc = 0
    sensors: collections.Counter[int] = collections.Counter()
    entries: list[dict[str, Any]] = []
    t0 = time.process_time()
    n = proc.ring.count
    for k in range(cycles):
        res = proc.process(sim.cycle(k).cycle, now=float(k))
        for ev in res.events:
            if ev.severity == "cleared":
                continue
            if ev.kind in PERCEPTUAL_IGNORED:
                other[ev.kind] += 1
                continue
            kinds[ev.kind] += 1
            for s in ev.sensors:
                sensors[int(s)] += 1
            if detail:
                fig = {
                    key: (round(v, 3) if isinstance(v, float) else v)
                    for key, v in (ev.evidence or {}).items()
                    if key not in ("heading_deg", "x_m", "y_m", "t_cycle")
                }
                entries.append({"cycle": k, "sensors": list(ev.sensors), "kind": ev.kind,
                                "evidence": fig})
        if res.confidence:
            faulty_sc += len(res.confidence.get("faulty", []))
    out: dict[str, Any] = {
        "config": config, "scene": scene, "path": path, "level": level, "seed": seed,
        "model": model, "sim": extra, "rate_hz": round(1.0 / cfg.daemon.cycle_period_s, 3),
        "cycles": cycles, "sensor_cycles": cycles * n,
        "entries": dict(kinds), "entries_total": int(sum(kinds.values())),
        "faulty_sensor_cycles": faulty_sc, "sensors": dict(sorted(sensors.items())),
        "other": dict(other), "cpu_s": round(time.process_time() - t0, 1),
    }
    if detail:
        out["detail"] = entries
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="office:drive,office:tour,wheelchair/corridor:drive")
    ap.add_argument("--levels", default="default,mid,harsh,max")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--cycles", type=int, default=300)
    ap.add_argument("--models", default="map,slam")
    ap.add_argument("--sim", default="", help="sim overrides key=value,... on top of the level")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--detail", action="store_true", help="print every entry")
    ap.add_argument("--rate", type=float, default=0.0,
                    help="cycle rate in Hz (default: the configuration's daemon.cycle_period_s)")
    ap.add_argument("--faults", default="", help="faults overrides key=value,...")
    args = ap.parse_args(argv)
    extra = parse_sim(args.sim)
    cases = []
    for c in filter(None, args.cases.split(",")):
        head, _, path = c.partition(":")
        config, _, scene = head.rpartition("/")
        for level in filter(None, args.levels.split(",")):
            for model in filter(None, args.models.split(",")):
                for seed in (int(s) for s in args.seeds.split(",")):
                    cases.append((config or "xr4000", scene, path or "drive", level, seed,
                                  args.cycles, model, extra, args.detail, args.rate,
                                  parse_sim(args.faults)))
    results: list[dict[str, Any]] = []
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as ex:
            for r in ex.map(run, cases):
                results.append(r)
                print(json.dumps(r), flush=True)
    else:
        for c in cases:
            r = run(c)
            results.append(r)
            print(json.dumps(r), flush=True)
    print()
    print(f"{'config':<10} {'scene':<9} {'path':<6} {'level':<8} {'model':<5} {'seed':>4} "
          f"{'entries':>7} {'faulty s-c':>10} {'of':>7}  kinds")
    for r in results:
        print(f"{r['config']:<10} {r['scene']:<9} {r['path']:<6} {r['level']:<8} "
              f"{r['model']:<5} {r['seed']:>4} {r['entries_total']:>7} "
              f"{r['faulty_sensor_cycles']:>10} {r['sensor_cycles']:>7}  {r['entries']}")
    total_sc = sum(r["sensor_cycles"] for r in results)
    total_e = sum(r["entries_total"] for r in results)
    total_f = sum(r["faulty_sensor_cycles"] for r in results)
    by_kind: collections.Counter[str] = collections.Counter()
    for r in results:
        by_kind.update(r["entries"])
    print(f"total: {total_e} false entries, {total_f} faulty of {total_sc} faultless "
          f"sensor-cycles ({1e4 * total_f / max(total_sc, 1):.1f} per 10,000)")
    print(json.dumps({
        "runs": len(results), "sensor_cycles": total_sc, "false_entries": total_e,
        "faulty_sensor_cycles": total_f, "entries_by_kind": dict(by_kind),
        "false_alarms_per_10k": round(1e4 * total_f / max(total_sc, 1), 2),
        "sim": extra, "faults": parse_sim(args.faults),
        "per_run": [
            {k: r[k] for k in ("config", "scene", "path", "level", "model", "seed", "rate_hz",
                               "entries_total", "faulty_sensor_cycles")}
            for r in results
        ],
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
