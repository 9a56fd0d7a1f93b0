"""A drive whose odometry is missing for a while (the base's driver started late, its Zenoh
route not up yet): the map being built is no fault model in those cycles, nor are the targets
first mapped in them, so no sensor of a faultless ring is declared faulty (seen in the daemon
end to end: three sensors "dead", a blind-sector stop, while the emulator drove 0.8 m and
turned 66° before the odometry came) — and a dead sensor still is."""

from __future__ import annotations

import dataclasses

from sonard.config.load import parse_config
from sonard.pipeline import CycleProcessor
from sonard.sim.faults import FaultSet
from sonard.sim.simulator import Simulator

FIRST, ODOM_FROM = 29, 64  # the daemon's first processed cycle, the odometry's first


def sensor_entries(odom_from: int, last: int, faults: list[str] | None = None
                   ) -> list[tuple[int, str, tuple[int, ...]]]:
    cfg = parse_config({"daemon": {"cycle_period_s": 0.1}})
    sim = Simulator(cfg, faults=FaultSet.parse(faults or [], 24))
    proc = CycleProcessor(cfg, None)
    out = []
    for seq in range(last):
        sc = sim.cycle(seq)  # every cycle: the simulator's odometry integrates
        if seq < FIRST:
            continue
        odom = sc.odom if seq >= odom_from else None
        res = proc.process(dataclasses.replace(sc.cycle, odom=None), odom, now=float(seq))
        out += [(seq, e.kind, e.sensors) for e in res.events
                if e.sensors and e.severity != "cleared"]
    return out


def test_no_sensor_is_declared_faulty_during_or_after_an_odometry_gap() -> None:
    # cycles 53-62 (dead 0, 23, 22, a blind sector) in the gap, 85-184 after it, before
    assert sensor_entries(ODOM_FROM, 190) == []


def test_the_same_drive_with_odometry_declares_nothing_either() -> None:
    assert sensor_entries(FIRST, 100) == []


def test_a_dead_sensor_is_still_declared_across_the_gap() -> None:
    got = sensor_entries(ODOM_FROM, 100, ["14:dead"])
    assert got, "dead sensor 14 not declared"
    assert got[0][1:] == ("dead", (14,))
    assert all(s == (14,) for _, _, s in got), got


def test_no_sensor_is_declared_in_an_odometry_gap_at_4_hz() -> None:
    """The same drive at the text's 250 ms cycle: without odometry the neighbourhood's memory
    (earlier cycles' lines moved by the pose) is not used — moved by a pose that walks at
    random it predicted walls where there are none (healthy sensors 5, 6, 7, 18 and 19
    declared dead, a blind-sector stop, in the gap)."""
    cfg = parse_config({"daemon": {"cycle_period_s": 0.25}})
    sim = Simulator(cfg, faults=FaultSet.parse([], 24))
    proc = CycleProcessor(cfg, None)
    out = []
    for seq in range(12, 76):  # the gap from cycle 12 to 26 (3 s to 6.5 s of the drive)
        sc = sim.cycle(seq)
        odom = sc.odom if seq >= 26 else None
        res = proc.process(dataclasses.replace(sc.cycle, odom=None), odom, now=float(seq))
        out += [(seq, e.kind, e.sensors) for e in res.events if e.sensors]
    assert out == []
