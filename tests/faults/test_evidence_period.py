"""The decisions' time base (``faults.evidence_period_s``, beyond the text): the counts of the
fault decisions (declare within 3 cycles, covered in 2, the windows) are of the text's 250 ms
measurement cycle. A faster ring gets its confidences every cycle, but its evidence only from
cycles a period apart: consecutive 25 ms cycles see the same geometry (a faultless 40 Hz SLAM
run of the emulator declared a healthy sensor dead twice in 100 s with every cycle as
evidence, none with this time base; docs/faults.md)."""

from __future__ import annotations

import json

from sonard.config.model import SonardConfig
from sonard.pipeline import CycleProcessor
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator


def _config(period_s: float, evidence_period_s: float) -> SonardConfig:
    return SonardConfig.model_validate(
        {"daemon": {"cycle_period_s": period_s},
         "faults": {"evidence_period_s": evidence_period_s}}
    )


def test_a_40_hz_ring_decides_on_the_250_ms_time_base() -> None:
    """At 40 Hz a dead sensor is declared within three 250 ms cycles, from one cycle in ten;
    the confidences are every cycle's own."""
    cfg = _config(0.025, 0.25)
    scen = load_scenario("office")
    sim = Simulator(cfg, scen, faults=FaultSet.parse(["1:dead"]), seed=3, path="static")
    proc = CycleProcessor(cfg, scen.map)
    declared_t = None
    cs_prev = None
    changed = 0
    for k in range(40):
        sc = sim.cycle(k)
        res = proc.process(sc.cycle, now=sc.cycle.t)
        conf = res.confidence
        assert conf is not None
        assert conf["simulation"] is not None
        changed += cs_prev is not None and conf["simulation"] != cs_prev
        cs_prev = conf["simulation"]
        for ev in res.events:
            assert ev.sensors == (1,), ev
            assert ev.kind == "dead"
            declared_t = sc.cycle.t if declared_t is None else declared_t
        if declared_t is not None:
            assert 1 in conf["faulty"]
    # evidence cycles at t = 0, 0.25, 0.5 and 0.75 s: four tracker updates in 40 cycles
    assert proc.assessor.tracker.k == 4
    assert declared_t is not None
    assert declared_t <= 0.5 + 1e-9  # the 2nd or 3rd evidence cycle
    assert changed >= 30  # the range noise of every cycle shows in its confidences


def test_every_cycle_is_evidence_when_the_time_base_is_off() -> None:
    """``evidence_period_s = 0``: every 40 Hz cycle updates the decisions."""
    cfg = _config(0.025, 0.0)
    scen = load_scenario("office")
    sim = Simulator(cfg, scen, faults=FaultSet(), seed=3, path="static")
    proc = CycleProcessor(cfg, scen.map)
    for k in range(12):
        sc = sim.cycle(k)
        proc.process(sc.cycle, now=sc.cycle.t)
    assert proc.assessor.tracker.k == 12


def test_at_the_texts_250_ms_cycle_every_cycle_is_evidence() -> None:
    """At 4 Hz the time base changes nothing: records and entries identical to those with
    every cycle as evidence (a faulty drive: dead, hallucinating and covered sensors)."""
    scen = load_scenario("office")
    faults = FaultSet.parse(["3:dead", "11:hallucinating", "17:covered"])
    out = []
    for evidence_period_s in (0.25, 0.0):
        cfg = _config(0.25, evidence_period_s)
        sim = Simulator(cfg, scen, faults=faults, seed=4, path="drive")
        proc = CycleProcessor(cfg, scen.map)
        log = []
        for k in range(30):
            sc = sim.cycle(k)
            res = proc.process(sc.cycle, now=sc.cycle.t)
            log.append(json.dumps(res.confidence, sort_keys=True))
            log += [f"{ev.kind} {ev.severity} {ev.sensors} {ev.t}" for ev in res.events]
        out.append(log)
    assert out[0] == out[1]
    assert any(" warning " in line for line in out[0])  # the faults were declared
