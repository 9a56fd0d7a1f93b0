"""The fault assessment stage: link-monitor events, faulty/unassessed sensors, lost pose."""

from __future__ import annotations

import numpy as np

from sonard.acquisition.link_monitor import LinkMonitor
from sonard.config.model import SonardConfig
from sonard.cycles.model import SUPPLY_OK, Cycle
from sonard.faults.assessor import FaultAssessor
from sonard.faults.events import FaultEvent


def cyc(seq: int, dead: tuple[int, ...] = (), flags: int = SUPPLY_OK) -> Cycle:
    ok = np.ones(24, dtype=np.bool_)
    ok[list(dead)] = False
    return Cycle.from_echo_lists(seq, seq * 0.25, [(0, 0, [5000.0])], 24, ok.tolist(), flags=flags)


def kinds(events: list[FaultEvent]) -> list[tuple[str, str, tuple[int, ...]]]:
    return [(e.severity, e.kind, e.sensors) for e in events]


def test_healthy_cycle_reports_nothing_and_all_unassessed() -> None:
    a = FaultAssessor(SonardConfig())
    conf, events = a.assess(cyc(0), now=1.0)
    assert events == []
    assert conf["simulation"] is None  # no model: step 2 only (7.5)
    assert len(conf["neighborhood"]) == 24
    assert conf["overall"] == conf["neighborhood"]
    assert conf["threshold"] == [round(1.0 / 35.0, 4)] * 24  # tf = 1/mn
    assert conf["faulty"] == []
    assert conf["unassessed"] == list(range(24))


def test_with_the_real_link_monitor_sensor_declared_and_cleared() -> None:
    cfg = SonardConfig()
    mon = LinkMonitor.from_config(cfg)
    a = FaultAssessor(cfg)
    logged: list[FaultEvent] = []
    seen_faulty = []
    for k in range(8):
        c = cyc(k, dead=(17,) if 1 <= k <= 4 else ())
        conf, ev = a.assess(c, mon.on_cycle(c, 0.25 * k), now=float(k))
        logged += ev
        seen_faulty.append(conf["faulty"])
    assert kinds(logged) == [
        ("warning", "sensor_not_ok", (17,)),
        ("cleared", "sensor_not_ok", (17,)),
    ]
    assert seen_faulty[0] == []
    assert seen_faulty[1] == [17]  # not fired this cycle: faulty now, before the debounce
    assert seen_faulty[5] == [17]  # fires again, still declared until the clearing
    assert seen_faulty[7] == []


def test_supply_makes_every_sensor_faulty() -> None:
    a = FaultAssessor(SonardConfig())
    conf, _ = a.assess(cyc(0, flags=0))
    assert conf["faulty"] == list(range(24))
    assert conf["unassessed"] == []
    sup = FaultEvent(1.0, "critical", "supply_voltage", "missing")
    a.assess(cyc(1, flags=0), [sup])
    conf, _ = a.assess(cyc(2))  # flag back, not yet cleared by the monitor
    assert conf["faulty"] == list(range(24))
    conf, _ = a.assess(cyc(3), [FaultEvent(2.0, "cleared", "supply_voltage", "back")])
    assert conf["faulty"] == []


def test_localization_lost_and_link_passthrough() -> None:
    a = FaultAssessor(SonardConfig())
    link = FaultEvent(1.0, "warning", "crc_storm", "5 CRC errors/s", evidence={"rate": 5.0})
    _, ev = a.assess(cyc(0), [link], pose_lost=True, now=1.0)
    assert kinds(ev) == [("warning", "crc_storm", ()), ("warning", "localization_lost", ())]
    _, ev = a.assess(cyc(1), pose_lost=None, now=1.25)
    assert ev == []
    _, ev = a.assess(cyc(2), pose_lost=True, now=1.5)
    assert ev == []
    _, ev = a.assess(cyc(3), pose_lost=False, now=1.75)
    assert kinds(ev) == [("cleared", "localization_lost", ())]
