"""Fault detection through the per-cycle chain (the daemon's and replay's): declare,
diagnose, mask, reintegrate; link and board faults stay in the same assessment."""

from __future__ import annotations

from sonard.config.model import SonardConfig
from sonard.pipeline import CycleProcessor
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator


def test_dead_sensor_declared_masked_and_reintegrated() -> None:
    cfg = SonardConfig()
    scen = load_scenario("office")
    healthy = Simulator(cfg, scen, faults=FaultSet(), seed=3, path="static")
    dead = Simulator(cfg, scen, faults=FaultSet.parse(["1:dead"]), seed=3, path="static")
    proc = CycleProcessor(cfg, scen.map)
    declared_at = cleared_at = None
    masked_lines = 0
    for k in range(26):
        sc = dead.cycle(k) if 4 <= k < 14 else healthy.cycle(k)
        res = proc.process(sc.cycle, now=float(k))
        conf = res.confidence
        assert conf is not None
        assert len(conf["simulation"]) == 24
        assert conf["model"] == "map"
        for ev in res.events:
            assert ev.sensors == (1,), ev  # no false alarm on the neighbours
            if ev.severity == "warning":
                assert ev.kind == "dead"
                assert ev.evidence["diagnosis"] == "dead"
                declared_at = k
            elif ev.severity == "cleared":
                cleared_at = k
        if declared_at is not None and cleared_at is None:
            assert 1 in conf["faulty"]
            assert proc.excluded[1]
            masked_lines += sum(1 for ln in res.lines if any(1 in p for p in ln.paths))
    assert declared_at is not None
    assert declared_at - 4 + 1 <= 3
    assert cleared_at is not None
    assert cleared_at > 14
    assert masked_lines == 0
    assert not proc.excluded[1]
    assert 1 not in res.confidence["faulty"]


def test_no_evidence_is_unassessed_not_healthy() -> None:
    """Open space: nothing heard, nothing expected — every sensor unassessed."""
    import numpy as np

    from sonard.cycles.model import Cycle

    cfg = SonardConfig()
    proc = CycleProcessor(cfg, None, localize=False)
    ring = proc.ring
    tof = np.full((ring.paths.count, 4), np.nan)
    cyc = Cycle(0, 0.0, ring.paths.tx, ring.paths.rx, tof, np.ones(24, np.bool_))
    res = proc.process(cyc)
    assert res.confidence is not None
    assert res.confidence["unassessed"] == list(range(24))
    assert res.confidence["faulty"] == []
