"""Inputs the assessment must take in its stride: a real ring without cross echoes and with
many no-returns (SCITOS G5, skipped without the real recordings) and a squinting sensor whose
true cones meet other neighbours than configured."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from sonard.config.model import SonardConfig
from sonard.config.sensors import SensorsConfig
from sonard.cycles.model import Cycle
from sonard.faults.assessor import FaultAssessor
from sonard.sim.faults import FaultSet
from sonard.sim.simulator import Simulator


def test_scitos_ring_healthy_sensors_are_not_declared(real_data: Path) -> None:
    """Direct echoes only, 5.0 m = no echo, no odometry, no map: step 2 alone. The sensors
    are healthy: none may be declared (≤ 1 % of the cycles is the goal; here 0)."""
    rows = [
        line.strip().split(",")
        for line in (real_data / "scitos-g5-24sonar.csv").read_text().splitlines()
        if line.strip()
    ][:450]
    data = np.array([[float(v) for v in r[:24]] for r in rows])
    # dataset sensor 1 looks forward, numbering clockwise: ours counter-clockwise
    cfg = SonardConfig(sensors=SensorsConfig(count=24, radius_m=0.29, range_max_m=5.0))
    a = FaultAssessor(cfg)
    c = a.ring.speed_of_sound
    order = np.array([(24 - k) % 24 for k in range(24)])
    idx = np.arange(24)
    faulty = assessed = 0
    for s, row in enumerate(data):
        d = np.full(24, np.nan)
        d[order] = row
        tof = np.full((24, 4), np.nan)
        tof[:, 0] = np.where(d < 4.99, 2.0 * d / c * 1e6, np.nan)
        conf, events = a.assess(Cycle(s, s / 9.0, idx, idx, tof, np.ones(24, np.bool_)), now=s)
        assert conf["simulation"] is None
        assert [e for e in events if e.severity != "cleared"] == []
        faulty += len(conf["faulty"])
        assessed += 24 - len(conf["unassessed"])
    assert faulty == 0
    assert assessed > 0.5 * 24 * len(data)  # most sensor-cycles had evidence (agreement)


def test_squinting_cycle_keeps_the_configured_paths() -> None:
    cfg = SonardConfig()
    sim = Simulator(cfg, "office", faults=FaultSet.parse(["5:squinting:20"]), path="static")
    assert sim.true_ring.paths.count < sim.ring.paths.count  # a 3rd-neighbour overlap is gone
    cyc = sim.cycle(0).cycle
    assert cyc.tof_us.shape[0] == cyc.tx.shape[0] == sim.ring.paths.count
    gone = sim.true_ring.paths.lookup(sim.ring.paths.tx, sim.ring.paths.rx) < 0
    assert np.isnan(cyc.tof_us[gone]).all()


def test_model_on_path_subsets_and_trial_pairs_equals_the_full_simulation() -> None:
    """The fault model's cheaper calls (a subset of paths; arbitrary pairs of an extended
    ring, as the squint search uses) give the full simulation's results bit for bit."""
    import copy
    import math

    from sonard.faults.model import SimulationModel
    from sonard.geometry.ring import SensorMount
    from sonard.sim.scenarios import load_scenario

    ring = SonardConfig().sensors.ring()
    env = load_scenario("office").environment
    model = SimulationModel.for_ring(ring)
    pose = np.array([1.0, 1.5, 0.4])
    full = model.distances(env, pose)
    sub = np.array([0, 5, 17, 40, 99])
    part = model.distances(env, pose, subset=sub)
    assert np.array_equal(part[sub], full[sub], equal_nan=True)
    assert np.isnan(np.delete(part, sub)).all()
    # sensor 4 turned by 10° as an appended copy: its paths equal a ring rebuilt turned
    m = ring.mounts[4]
    turned_m = SensorMount(m.x, m.y, m.heading + math.radians(10.0))
    view = copy.copy(ring)
    object.__setattr__(view, "mounts", (*ring.mounts, turned_m))
    mine = np.flatnonzero((ring.paths.tx == 4) | (ring.paths.rx == 4))
    tx = np.where(ring.paths.tx[mine] == 4, ring.count, ring.paths.tx[mine])
    rx = np.where(ring.paths.rx[mine] == 4, ring.count, ring.paths.rx[mine])
    got = model.pair_distances(env, pose, tx, rx, ring.paths.half_separation[mine], ring=view)
    mounts = list(ring.mounts)
    mounts[4] = turned_m
    rebuilt = dataclasses.replace(ring, mounts=tuple(mounts))
    ref = dataclasses.replace(model, ring=rebuilt).distances(env, pose)
    ids = rebuilt.paths.lookup(ring.paths.tx[mine], ring.paths.rx[mine])
    want = np.where(ids >= 0, ref[np.maximum(ids, 0)], np.nan)
    assert np.array_equal(got, want, equal_nan=True)
