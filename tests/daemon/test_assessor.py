"""The fault assessment stage: board and link checks, edge-triggered entries."""

from __future__ import annotations

import numpy as np

from sonard.config.model import SonardConfig
from sonard.cycles.model import DSP_OVERRUN, SUPPLY_OK, Cycle
from sonard.faults.assessor import FaultAssessor, blind_runs
from sonard.faults.events import FaultEvent


def cyc(seq: int, dead: tuple[int, ...] = (), flags: int = SUPPLY_OK) -> Cycle:
    ok = np.ones(24, dtype=np.bool_)
    ok[list(dead)] = False
    return Cycle.from_echo_lists(seq, seq * 0.25, [(0, 0, [5000.0])], 24, ok.tolist(), flags=flags)


def kinds(events: list[FaultEvent]) -> list[tuple[str, str, tuple[int, ...]]]:
    return [(e.severity, e.kind, e.sensors) for e in events]


def test_blind_runs_wrap_on_closed_ring() -> None:
    dead = [False] * 8
    for i in (0, 1, 7, 4):
        dead[i] = True
    assert sorted(blind_runs(dead, closed=True)) == [(4,), (7, 0, 1)]
    assert sorted(blind_runs(dead, closed=False)) == [(0, 1), (4,), (7,)]
    assert blind_runs([True] * 3, closed=True) == [(0, 1, 2)]
    assert blind_runs([False] * 3, closed=True) == []


def test_healthy_cycle_reports_nothing_and_all_unassessed() -> None:
    a = FaultAssessor(SonardConfig())
    conf, events = a.assess(cyc(0), now=1.0)
    assert events == []
    assert conf["simulation"] is None
    assert conf["faulty"] == []
    assert conf["unassessed"] == list(range(24))
    assert conf["overall"] is None


def test_sensor_not_ok_warns_once_and_clears() -> None:
    a = FaultAssessor(SonardConfig())
    _, ev = a.assess(cyc(0, dead=(17,)), now=1.0)
    assert kinds(ev) == [("warning", "sensor_not_ok", (17,))]
    conf, ev = a.assess(cyc(1, dead=(17,)), now=1.25)
    assert ev == []
    assert conf["faulty"] == [17]
    assert 17 not in conf["unassessed"]
    _, ev = a.assess(cyc(2), now=1.5)
    assert kinds(ev) == [("cleared", "sensor_not_ok", (17,))]


def test_blind_sector_wider_than_configured_is_critical() -> None:
    a = FaultAssessor(SonardConfig())  # blind_sector_max = 2
    _, ev = a.assess(cyc(0, dead=(22, 23)), now=1.0)
    assert [k for k in kinds(ev) if k[0] == "critical"] == []
    _, ev = a.assess(cyc(1, dead=(22, 23, 0)), now=1.25)
    assert kinds(ev) == [
        ("warning", "sensor_not_ok", (0,)),
        ("critical", "blind_sector", (22, 23, 0)),
    ]
    _, ev = a.assess(cyc(2, dead=(23,)), now=1.5)
    assert ("cleared", "blind_sector", (22, 23, 0)) in kinds(ev)


def test_supply_overrun_localization_and_link_passthrough() -> None:
    a = FaultAssessor(SonardConfig())
    link = FaultEvent(1.0, "warning", "crc_storm", "5 CRC errors/s", evidence={"rate": 5.0})
    conf, ev = a.assess(cyc(0, flags=DSP_OVERRUN), [link], pose_lost=True, now=1.0)
    assert kinds(ev) == [
        ("warning", "crc_storm", ()),
        ("critical", "supply_voltage", ()),
        ("warning", "dsp_overrun", ()),
        ("warning", "localization_lost", ()),
    ]
    assert conf["faulty"] == list(range(24))
    _, ev = a.assess(cyc(1), pose_lost=None, now=1.25)
    assert kinds(ev) == [("cleared", "supply_voltage", ()), ("cleared", "dsp_overrun", ())]
    _, ev = a.assess(cyc(2), pose_lost=False, now=1.5)
    assert kinds(ev) == [("cleared", "localization_lost", ())]
