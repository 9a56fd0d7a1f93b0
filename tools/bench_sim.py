"""Speed of the simulator: one 168-path cycle per scenario (goal: well under 50 ms).

    python tools/bench_sim.py [--cycles N]

Prints a table, then one line of JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from sonard.config.load import load_config
from sonard.sim.acoustics import simulate_echoes
from sonard.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parent.parent
GOAL_MS = 50.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=200)
    args = ap.parse_args()
    cfg = load_config(ROOT / "config" / "xr4000.toml")
    rows = []
    for name in ("office", "corridor", "rectangle"):
        sim = Simulator(cfg, name, noise=True, path="drive", laser=False)
        sim.cycle(0)
        t0 = time.perf_counter()
        for k in range(1, args.cycles + 1):
            sim.cycle(k)
        cyc_ms = (time.perf_counter() - t0) / args.cycles * 1e3
        env = sim.scenario.environment
        pose = sim.pose_at(0.0)
        t0 = time.perf_counter()
        for _ in range(args.cycles):
            simulate_echoes(sim.ring, env, pose)
        geo_ms = (time.perf_counter() - t0) / args.cycles * 1e3
        sim_l = Simulator(cfg, name, noise=True, path="drive", laser=True)
        t0 = time.perf_counter()
        for k in range(args.cycles // 4):
            sim_l.cycle(k)
        las_ms = (time.perf_counter() - t0) / max(1, args.cycles // 4) * 1e3
        rows.append({
            "scenario": name, "segments": env.segment_count, "corners": env.corner_count,
            "paths": sim.ring.paths.count, "geometry_ms": round(geo_ms, 3),
            "cycle_ms": round(cyc_ms, 3), "cycle_laser_ms": round(las_ms, 3),
        })
    print(f"{'scenario':<10} {'segs':>4} {'corners':>7} {'paths':>5} {'geom ms':>8} "
          f"{'cycle ms':>8} {'+laser ms':>9}")
    for r in rows:
        print(f"{r['scenario']:<10} {r['segments']:>4} {r['corners']:>7} {r['paths']:>5} "
              f"{r['geometry_ms']:>8.3f} {r['cycle_ms']:>8.3f} {r['cycle_laser_ms']:>9.3f}")
    worst = max(r["cycle_laser_ms"] for r in rows)
    print(json.dumps({"bench": "sim", "goal_ms": GOAL_MS, "worst_cycle_ms": worst,
                      "ok": worst < GOAL_MS, "rows": rows}))


if __name__ == "__main__":
    main()
