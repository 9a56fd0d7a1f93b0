"""CycleProcessor's per-stage CPU time (CycleResult.cpu_ms) beside the wall-clock timing_ms."""

from __future__ import annotations

import time

from sonard.config.load import load_config
from sonard.pipeline import CycleProcessor
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator


def test_cpu_ms_has_every_stage_and_adds_up_to_the_total() -> None:
    cfg = load_config(None)
    sc = load_scenario("office")
    sim = Simulator(cfg, sc, seed=1, path="drive")
    proc = CycleProcessor(cfg, sc.map)
    for k in range(12):
        c0 = time.process_time()
        res = proc.process(sim.cycle(k).cycle)
        outside = 1e3 * (time.process_time() - c0)
        cpu = res.cpu_ms
        assert set(cpu) == {"extract", "ekf", "map", "faults", "total"}
        assert all(v >= 0.0 for v in cpu.values())
        parts = cpu["extract"] + cpu["ekf"] + cpu["map"] + cpu["faults"]
        assert abs(parts - cpu["total"]) < 1e-6
        assert cpu["total"] <= outside + 1e-6  # measured inside process()
        assert "cpu_ms" not in res.record()  # not part of the result record
