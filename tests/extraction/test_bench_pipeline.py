"""tools/bench_pipeline.py on a short drive, and the per-method extraction timing it reads."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from sonard.config.load import load_config
from sonard.pipeline import CycleProcessor
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[2]


def test_pipeline_times_each_extractor() -> None:
    cfg = load_config(None)
    sc = load_scenario("office")
    sim = Simulator(cfg, sc, seed=1, path="drive")
    proc = CycleProcessor(cfg, sc.map)
    timing = proc.process(sim.cycle(0).cycle).timing_ms
    assert {"extract_echoes", "extract_psc", "extract_tr", "extract", "ekf", "map"} <= set(timing)
    parts = timing["extract_echoes"] + timing["extract_psc"] + timing["extract_tr"]
    assert 0.0 < parts <= timing["extract"]
    assert timing["extract"] <= timing["total"]


def test_bench_pipeline_last_line_is_the_summary() -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "bench_pipeline.py"), "--laps", "0.1",
         "--slam-laps", "0.05", "--no-real", "--quiet"],
        capture_output=True, text=True, check=True, timeout=300,
    )
    out = json.loads(done.stdout.strip().splitlines()[-1])
    for key in ("chain_ms_p50", "chain_ms_p99", "slam_ms_p99_max", "psc_ms_p50"):
        assert isinstance(out[key], float), key
    stages = out["drive"]["stages"]
    assert {"extract_psc", "extract_tr", "ekf", "map", "faults", "chain"} <= set(stages)
    assert stages["chain"]["p50"] >= stages["extract_psc"]["p50"]
    assert out["tour_slam"]["laps"]
    assert out["carmen"] == {"skipped": "--no-real"}
