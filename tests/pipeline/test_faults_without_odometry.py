"""A drive whose odometry is missing for a while (the base's driver started late, its Zenoh
route not up yet): the map being built is no fault model in those cycles, so no sensor of a
faultless ring is declared faulty (seen in the daemon end to end: three sensors "dead", a
blind-sector stop, while the emulator drove 0.8 m and turned 66° before the odometry came)."""

from __future__ import annotations

import dataclasses

from sonard.config.load import parse_config
from sonard.faults.events import FaultEvent
from sonard.pipeline import CycleProcessor
from sonard.sim.simulator import Simulator

FIRST, ODOM_FROM, LAST = 29, 64, 64  # the daemon's first processed cycle, the odometry's first


def sensor_entries(odom_from: int) -> list[tuple[int, FaultEvent]]:
    cfg = parse_config({"daemon": {"cycle_period_s": 0.1}})
    sim = Simulator(cfg)
    proc = CycleProcessor(cfg, None)
    out = []
    for seq in range(LAST):
        sc = sim.cycle(seq)  # every cycle: the simulator's odometry integrates
        if seq < FIRST:
            continue
        odom = sc.odom if seq >= odom_from else None
        res = proc.process(dataclasses.replace(sc.cycle, odom=None), odom, now=float(seq))
        out += [(seq, e) for e in res.events if e.sensors]
    return out


def test_no_sensor_is_declared_faulty_while_the_odometry_is_missing() -> None:
    got = sensor_entries(ODOM_FROM)
    assert not got, [(s, e.kind, e.sensors) for s, e in got]


def test_the_same_drive_with_odometry_declares_nothing_either() -> None:
    got = sensor_entries(FIRST)
    assert not got, [(s, e.kind, e.sensors) for s, e in got]
