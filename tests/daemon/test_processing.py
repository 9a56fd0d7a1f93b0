"""The processing task's own pieces: the echoes record and the collector's pause meter."""

from __future__ import annotations

import gc
import json

import numpy as np

from sonard.bus.codec import encode
from sonard.config.model import SonardConfig
from sonard.cycles.jsonl import cycle_to_dict, parse_cycle
from sonard.cycles.model import Cycle, LaserScan
from sonard.daemon.gcpause import GcPauses
from sonard.daemon.processing import echoes_record
from sonard.emulator import BoardEmulator

LINE = {
    "seq": 17,
    "t": 4.25,
    "odom": {"x_m": 1.0, "y_m": 0.5, "theta_rad": 0.1},
    "sensor_ok": [True] * 20 + [False] * 4,
    "echoes": [[0, 0, [5830.0]], [0, 1, [9120.0, 5902.5]], [1, 0, []], [2, 3, [1.0, 2.0, 3.0]]],
    "laser": {"angle_min_rad": -3.14159, "angle_increment_rad": 0.5, "ranges_m": [1.5, None]},
}


def test_echoes_record_is_the_recorded_cycle_record() -> None:
    c = parse_cycle(json.dumps(LINE), 24)
    assert echoes_record(c) == cycle_to_dict(c)
    assert encode(echoes_record(c)) == encode(cycle_to_dict(c))
    # and on emulated cycles (full ring, up to four echoes per path), with an infinite range
    em = BoardEmulator(SonardConfig(), seed=3)
    for _ in range(3):
        cyc = em.next().cycle
        assert encode(echoes_record(cyc)) == encode(cycle_to_dict(cyc))
    scan = LaserScan(-1.0, 0.25, np.array([1.0, np.nan, np.inf, 2.5]))
    bare = Cycle(
        seq=1, t=0.5, tx=np.array([0]), rx=np.array([0]),
        tof_us=np.full((1, 4), np.nan), sensor_ok=np.ones(24, np.bool_), laser=scan,
    )
    assert echoes_record(bare) == cycle_to_dict(bare)
    assert echoes_record(bare)["laser"]["ranges_m"] == [1.0, None, None, 2.5]
    assert "odom" not in echoes_record(bare)


def test_gc_pauses_counts_collections_by_generation() -> None:
    meter = GcPauses()
    assert meter.summary() == {"p50": None, "p99": None, "max": None}
    meter.install()
    try:
        gc.collect(0)
        gc.collect(2)
    finally:
        meter.remove()
    assert meter.counts[0] >= 1
    assert meter.counts[2] >= 1
    s = meter.summary()
    assert s["max"] is not None
    assert s["max"] >= 0.0
    assert meter.log_fields()["gc_collections"].count(",") == 2
    assert meter._callback not in gc.callbacks
