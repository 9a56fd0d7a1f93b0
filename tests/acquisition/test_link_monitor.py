"""Link monitor: timing, sequence, error storms and board-level flags → fault events."""

from __future__ import annotations

import numpy as np

from sonard.acquisition.frame import DecoderCounters
from sonard.acquisition.link_monitor import LinkMonitor
from sonard.config.load import parse_config
from sonard.cycles.model import DSP_OVERRUN, SUPPLY_OK, Cycle
from sonard.faults.events import FaultEvent

N = 8


def cyc(seq: int, bad: tuple[int, ...] = (), flags: int = SUPPLY_OK) -> Cycle:
    ok = np.ones(N, dtype=bool)
    ok[list(bad)] = False
    return Cycle.from_echo_lists(seq, 0.0, [(0, 0, [1000.0])], N, ok.tolist(), flags=flags)


def kinds(ev: list[FaultEvent]) -> list[tuple[str, str, tuple[int, ...]]]:
    return [(e.kind, e.severity, e.sensors) for e in ev]


def mon(**kw: object) -> LinkMonitor:
    return LinkMonitor(N, 0.25, **kw)  # type: ignore[arg-type]


def test_healthy_stream_emits_nothing() -> None:
    m = mon()
    for k in range(20):
        assert m.on_cycle(cyc(k), 0.25 * k) == []
        assert m.tick(0.25 * k + 0.1, DecoderCounters(frames=k)) == []
    s = m.stats
    assert (s.frames, s.late, s.lost_cycles, s.duplicates, s.out_of_order) == (20, 0, 0, 0, 0)
    assert m.active == []


def test_sequence_gaps_duplicates_out_of_order_and_wrap() -> None:
    m = mon()
    t = 0.0
    for seq in (65533, 65534, 65535, 0, 3, 3, 2, 4):
        m.on_cycle(cyc(seq), t)
        t += 0.25
    s = m.stats
    assert s.lost_cycles == 2  # 1 and 2 skipped (2 arrives later, out of order)
    assert s.duplicates == 1
    assert s.out_of_order == 1
    assert s.last_seq == 4


def test_late_frames_against_the_period() -> None:
    m = mon(late_factor=1.5)
    for t in (0.0, 0.25, 0.5, 0.9, 1.15, 1.6):
        m.on_cycle(cyc(int(t * 4)), t)
    assert m.stats.late == 2
    assert abs(m.stats.max_interval_s - 0.45) < 1e-9


def test_link_lost_and_cleared() -> None:
    m = mon(link_lost_s=1.0, start_t=10.0)
    assert m.tick(10.9) == []
    ev = m.tick(11.1)
    assert kinds(ev) == [("link_lost", "critical", ())]
    assert not m.link_up
    assert m.tick(12.0) == []  # once
    ev = m.on_cycle(cyc(0), 12.5)
    assert kinds(ev) == [("link_lost", "cleared", ())]
    assert m.tick(13.0) == []
    assert kinds(m.tick(13.6)) == [("link_lost", "critical", ())]
    assert m.stats.links_lost == 2


def test_crc_storm_and_truncation_storm_with_hysteresis() -> None:
    m = mon(error_storm_per_s=2.0, storm_window_s=5.0, link_lost_s=1e9)
    c = DecoderCounters()
    ev_all = []
    t = 0.0
    for _ in range(20):  # 3 corrupt frames per second
        t += 1 / 3
        c.crc += 1
        ev_all += m.tick(t, c)
    assert kinds(ev_all) == [("crc_storm", "warning", ())]
    assert ev_all[0].evidence["rate_per_s"] >= 2.0
    assert 2.0 <= m.stats.corrupt_per_s <= 3.2
    assert m.stats.truncated_per_s == 0.0
    ev_all = []
    for _ in range(30):  # quiet
        t += 0.5
        ev_all += m.tick(t, c)
    assert kinds(ev_all) == [("crc_storm", "cleared", ())]
    ev_all = []
    for _ in range(12):
        t += 0.25
        c.truncated += 1
        ev_all += m.tick(t, c)
    assert kinds(ev_all) == [("truncation_storm", "warning", ())]


def test_isolated_errors_are_no_storm() -> None:
    m = mon(link_lost_s=1e9)
    c = DecoderCounters()
    ev = []
    for k in range(100):
        if k % 10 == 0:
            c.crc += 1
        ev += m.tick(k * 0.1, c)
    assert ev == []


def test_counter_reset_is_not_a_storm_or_negative() -> None:
    m = mon(link_lost_s=1e9)
    m.tick(0.0, DecoderCounters(crc=50))
    assert kinds(m.tick(10.0, DecoderCounters(crc=50))) == []
    assert m.tick(20.0, DecoderCounters(crc=1)) == []  # a new decoder


def test_sensor_not_ok_debounced_and_cleared() -> None:
    m = mon(debounce_cycles=2)
    assert m.on_cycle(cyc(0, bad=(3,)), 0.0) == []  # one glitch: nothing
    assert m.on_cycle(cyc(1), 0.25) == []
    assert m.on_cycle(cyc(2, bad=(3,)), 0.5) == []
    ev = m.on_cycle(cyc(3, bad=(3,)), 0.75)
    assert kinds(ev) == [("sensor_not_ok", "warning", (3,))]
    assert m.on_cycle(cyc(4, bad=(3,)), 1.0) == []
    assert m.on_cycle(cyc(5), 1.25) == []
    ev = m.on_cycle(cyc(6), 1.5)
    assert kinds(ev) == [("sensor_not_ok", "cleared", (3,))]


def test_blind_sector_critical_across_the_wrap() -> None:
    m = mon(debounce_cycles=1, blind_sector_max=2)
    ev = m.on_cycle(cyc(0, bad=(0, 1)), 0.0)
    assert [k for k, s, _ in kinds(ev)] == ["sensor_not_ok", "sensor_not_ok"]
    ev = m.on_cycle(cyc(1, bad=(7, 0, 1)), 0.25)
    assert ("blind_sector", "critical", (7, 0, 1)) in kinds(ev)
    assert ("sensor_not_ok", "warning", (7,)) in kinds(ev)
    ev = m.on_cycle(cyc(2, bad=(0, 1)), 0.5)
    assert set(kinds(ev)) == {
        ("sensor_not_ok", "cleared", (7,)),
        ("blind_sector", "cleared", (7, 0, 1)),
    }


def test_open_ring_does_not_wrap() -> None:
    m = mon(debounce_cycles=1, blind_sector_max=2, closed=False)
    ev = m.on_cycle(cyc(0, bad=(7, 0, 1)), 0.0)
    assert not any(k == "blind_sector" for k, _, _ in kinds(ev))


def test_supply_voltage_immediately_and_dsp_overrun_debounced() -> None:
    m = mon(debounce_cycles=2)
    ev = m.on_cycle(cyc(0, flags=DSP_OVERRUN), 0.0)
    assert kinds(ev) == [("supply_voltage", "critical", ())]
    ev = m.on_cycle(cyc(1, flags=DSP_OVERRUN), 0.25)
    assert kinds(ev) == [("dsp_overrun", "warning", ())]
    assert {k for k, _ in m.active} == {"supply_voltage", "dsp_overrun"}
    m.on_cycle(cyc(2), 0.5)
    ev = m.on_cycle(cyc(3), 0.75)
    assert set(kinds(ev)) == {("supply_voltage", "cleared", ()), ("dsp_overrun", "cleared", ())}


def test_from_config() -> None:
    cfg = parse_config(
        {"sensors": {"count": 24}, "acquisition": {"link_lost_s": 2.5}, "faults": {}}
    )
    m = LinkMonitor.from_config(cfg, start_t=1.0)
    assert m.sensor_count == 24
    assert m.link_lost_s == 2.5
    assert m.tick(3.4) == []
    assert len(m.tick(3.6)) == 1
