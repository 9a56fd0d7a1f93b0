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


def _first_declaration(
    spec: str, prior: bool, cycles: int, onset: int = 3, seed: int = 2, path: str = "static"
) -> tuple[int | None, str | None, float | None, set[int]]:
    cfg = SonardConfig()
    scen = load_scenario("office")
    healthy = Simulator(cfg, scen, faults=FaultSet(), seed=seed, path=path)
    faulty = Simulator(cfg, scen, faults=FaultSet.parse([spec]), seed=seed, path=path)
    proc = CycleProcessor(cfg, scen.map if prior else None)
    sensor = int(spec.split(":")[0])
    others: set[int] = set()
    for k in range(cycles):
        sc = faulty.cycle(k) if k >= onset else healthy.cycle(k)
        res = proc.process(sc.cycle, now=float(k))
        for ev in res.events:
            if ev.severity != "warning" or not ev.sensors:
                continue
            if ev.sensors == (sensor,):
                size = ev.evidence.get("size")
                return k - onset + 1, ev.kind, size if isinstance(size, float) else None, others
            others.update(ev.sensors)
    return None, None, None, others


def _assert_declared(
    got: tuple[int | None, str | None, float | None, set[int]],
    within: int, kind: str, size: float, tol: float, strict: bool = False,
) -> None:
    """Declared within ``within`` cycles with its kind and size (± ``tol``), nobody else."""
    latency, k, sz, others = got
    assert latency is not None
    assert latency <= within
    assert k == kind
    assert sz is not None
    assert abs(sz - size) < tol if strict else abs(sz - size) <= tol
    assert others == set()


def test_covered_sensor_is_covered_within_three_cycles_without_a_map() -> None:
    """The covered signature needs no model: a ringing direct echo just past the dead time,
    at a constant distance, that no cross path to its first neighbours and no neighbour's
    direct path hears."""
    got = _first_declaration("13:covered", prior=False, cycles=8)
    _assert_declared(got, within=3, kind="covered", size=0.223, tol=0.02, strict=True)


def test_squinting_sensor_is_found_with_its_offset() -> None:
    """A sensor turned by 20° that still hears, at distances the turned cone explains: the
    heading search over turned cones finds it and its offset (prior map)."""
    got = _first_declaration("9:squinting:20", prior=True, cycles=12)
    _assert_declared(got, within=8, kind="squinting", size=20.0, tol=4.0)


def test_squint_towards_a_neighbour_is_found_though_every_overlap_agrees() -> None:
    """Sensor 21 turned by 20° towards sensor 22 hears a wall 22 hears too (every overlap
    agrees, no pair is bad); only the prior map says its configured cone cannot see it. The
    map's outvoted disagreement starts the heading search, which finds the offset."""
    got = _first_declaration(
        "21:squinting:20", prior=True, cycles=16, onset=8, seed=6, path="drive"
    )
    _assert_declared(got, within=8, kind="squinting", size=20.0, tol=4.0)


def test_a_squinting_sensor_stays_declared_while_it_squints() -> None:
    """Its rows agree with its neighbours' (the turned cone hears real walls), so the
    recovery CUSUM climbs; it is not reintegrated while a turned cone still explains its
    readings better than the configured heading (it was cleared and declared again)."""
    cfg = SonardConfig()
    scen = load_scenario("office")
    healthy = Simulator(cfg, scen, faults=FaultSet(), seed=6, path="drive")
    faulty = Simulator(cfg, scen, faults=FaultSet.parse(["21:squinting:20"]), seed=6, path="drive")
    proc = CycleProcessor(cfg, scen.map)
    kinds: list[tuple[str, str]] = []
    for k in range(24):
        res = proc.process((faulty if k >= 8 else healthy).cycle(k).cycle, now=float(k))
        kinds += [(ev.kind, ev.severity) for ev in res.events if ev.sensors == (21,)]
    assert kinds == [("squinting", "warning")]


def test_covered_next_to_a_wall_at_the_edge_of_a_neighbours_cone() -> None:
    """Sensor 20 hears a wall at 0.38 m at the edge of its cone, which the map's model
    predicts in one cycle and not in the next (the pose estimate moves by millimetres): a
    reading the model agreed with in the last cycles is still the modelled wall, so it does
    not block the covered signature of sensor 21 next to it."""
    latency, kind, _, others = _first_declaration(
        "21:covered:1300", prior=True, cycles=12, onset=8, seed=6
    )
    assert latency is not None
    assert latency <= 3
    assert kind == "covered"
    assert others == set()


def test_dead_sensor_declared_without_a_prior_map() -> None:
    """With only the map being built (SLAM), a dead sensor is silent on every path: the
    lines its neighbours (and it, before it died) extracted predict echoes it misses."""
    latency, kind, _, others = _first_declaration("17:dead", prior=False, cycles=7)
    assert latency is not None
    assert latency <= 3
    assert kind == "dead"
    assert others == set()


def test_hallucinating_sensor_is_hallucinating_within_three_cycles_without_a_map() -> None:
    """Reciprocity needs no model: the directions sensor 21 receives hold echoes the
    directions its neighbours receive from it lack — even facing open space, where its
    first echoes have nothing to disagree with."""
    latency, kind, _, others = _first_declaration("21:hallucinating:1.0", prior=False, cycles=7)
    assert latency is not None
    assert latency <= 3
    assert kind == "hallucinating"
    assert others == set()


def test_covered_sensor_in_front_of_a_near_wall_is_covered_with_the_map() -> None:
    """Sensor 17 faces a wall at 0.36 m that its neighbours hear directly: their readings are
    the mapped wall (the model predicts them), and the ringing at 0.22 m comes before the
    wall the map puts in its cone — a healthy sensor would hear that wall."""
    got = _first_declaration("17:covered", prior=True, cycles=8)
    _assert_declared(got, within=3, kind="covered", size=0.223, tol=0.02, strict=True)
