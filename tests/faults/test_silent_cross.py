"""A silent sensor's cross pairs silent both ways while its partner hears (beyond the text):
a healthy sensor loses such an echo only when both directions drop out, a dead one never
hears it — each such pair is a verdict by itself (evidence.EvidenceRows.cycle,
``faults.silent_cross_p_healthy``); and an echo a sensor heard before it fell silent on every
pair is lost while the neighbourhood's lines still predict it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.model import SonardConfig
from sonard.faults.confidence import ArcElements, PairReadings, confidences, pair_readings
from sonard.faults.diagnosis import SensorTracker
from sonard.faults.evidence import CycleEvidence, EvidenceRows
from sonard.faults.rows import AssessmentRows
from sonard.pipeline import CycleProcessor
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator

CFG = SonardConfig()
RING = CFG.sensors.ring()
ROWS = AssessmentRows.from_ring(RING)
ARCS = ArcElements.build(ROWS, RING, CFG.faults.arc_points)
DMAX = RING.range_max
PAIR = {(int(a), int(b)): q for q, (a, b) in enumerate(zip(ROWS.pair_a, ROWS.pair_b, strict=True))}
L_SILENT_X = math.log(CFG.faults.p_faulty / CFG.faults.silent_cross_p_healthy)


def _readings(heard: dict[tuple[int, int], float], one_way: tuple[int, int] | None = None
              ) -> PairReadings:
    """Every path listened; the given pairs heard both ways at that distance (m, a cross
    pair's length as twice the distance: close enough here); ``one_way``: a pair heard in
    the direction a → b only."""
    p = RING.paths
    length = np.full(p.count, np.nan)
    for (a, b), d in heard.items():
        length[p.index[a, b]] = length[p.index[b, a]] = 2.0 * d
    if one_way is not None:
        length[p.index[one_way]] = 2.0 * 1.67
    return pair_readings(ROWS, RING, length, np.ones(p.count, np.bool_), CFG.faults.consistency_m)


def _model() -> np.ndarray:
    """A prior map's model: a wall 1.66 m in front of sensor 12 that sensor 13 reaches on its
    cross pair with 12 only (1.67 m), and other walls the ring hears as predicted."""
    sim = np.full(ROWS.pair_count, DMAX)
    sim[PAIR[12, 12]] = 1.66
    sim[PAIR[11, 12]] = 1.66
    sim[PAIR[12, 13]] = 1.67
    for s in (0, 1, 2, 20, 21, 22):
        sim[PAIR[s, s]] = 1.0
    return sim


def _cycle(er: EvidenceRows, real: PairReadings, sim: np.ndarray) -> CycleEvidence:
    res = confidences(ROWS, ARCS, real, sim, CFG.faults.alpha_m, CFG.faults.sigma_rho_m)
    avail = np.ones(int(ROWS.pair_order.max()) + 1, np.bool_)
    return er.cycle(real, sim, res.nb_x, DMAX, np.zeros(RING.count, np.bool_), avail,
                    model_complete=True)


def _ring_hears(extra: dict[tuple[int, int], float]) -> dict[tuple[int, int], float]:
    base = {(s, s): 1.0 for s in (0, 1, 2, 20, 21, 22)}
    return {**base, (12, 12): 1.66, (11, 12): 1.66, **extra}


def test_a_silent_cross_pair_whose_partner_hears_is_a_verdict_by_itself() -> None:
    er = EvidenceRows(ROWS, ARCS, CFG.faults, RING)
    ev = _cycle(er, _readings(_ring_hears({})), _model())
    # sensor 13 heard nothing; its only expected echo is the cross pair with 12, which
    # hears the wall itself: one pair, and yet a verdict, worth a double dropout
    assert ev.informative[13] == 1
    assert ev.silent_cross is not None
    assert ev.silent_cross[13] == 1
    assert ev.need[13] == 1
    assert ev.llr[13] >= L_SILENT_X - 1e-9
    assert ev.llr[13] > CFG.faults.cycle_llr_max
    # the partner is not blamed for it
    assert ev.llr[12] <= 0.0


def test_not_when_the_partner_hears_nothing_or_one_direction_heard() -> None:
    sim = _model()
    # the partner silent too (both dead, or nothing there): no such verdict
    real = _readings({(s, s): 1.0 for s in (0, 1, 2, 20, 21, 22)})
    ev = _cycle(EvidenceRows(ROWS, ARCS, CFG.faults, RING), real, sim)
    assert ev.silent_cross is not None
    assert ev.silent_cross[13] == 0
    assert ev.llr[13] <= CFG.faults.cycle_llr_max
    # one direction heard (the error code): not silent both ways
    ev = _cycle(EvidenceRows(ROWS, ARCS, CFG.faults, RING),
                _readings(_ring_hears({}), one_way=(12, 13)), sim)
    assert ev.silent_cross is not None
    assert ev.silent_cross[13] == 0


def test_one_cycles_silent_cross_pairs_are_one_pairs_worth() -> None:
    """They share the sensor's one firing in that cycle: a covered sensor whose ringing was
    lost once looks dead for that cycle (sonard replay of a covered sensor: declared dead in
    its first cycle when each pair counted) — one cycle never declares on them."""
    sim = _model()
    sim[PAIR[14, 14]] = 1.66
    sim[PAIR[13, 14]] = 1.67
    real = _readings(_ring_hears({(14, 14): 1.66}))
    er = EvidenceRows(ROWS, ARCS, CFG.faults, RING)
    ev = _cycle(er, real, sim)
    assert ev.silent_cross is not None
    assert ev.silent_cross[13] == 2
    assert ev.llr[13] == pytest.approx(L_SILENT_X)
    assert ev.llr[13] - CFG.faults.cusum_drift < CFG.faults.declare_llr
    # … and two cycles do
    tracker = SensorTracker(RING.count, CFG.faults)
    assert tracker.update(ev)[0] == []
    assert tracker.update(_cycle(er, real, sim))[0] == [13]


def _declared_within(scene: str, path: str, prior: bool, sensor: int, seed: int,
                     goal: int = 3, onset: int = 8, cycles: int = 14) -> int | None:
    """The bench's dead-sensor run (tools/bench_faults.py, default noise): the cycle after
    the onset (1-based) at which ``sensor`` was declared dead; no other sensor declared."""
    scen = load_scenario(scene)
    healthy = Simulator(CFG, scen, faults=FaultSet(), seed=seed, path=path)
    dead = Simulator(CFG, scen, faults=FaultSet.parse([f"{sensor}:dead"]), seed=seed, path=path)
    proc = CycleProcessor(CFG, scen.map if prior else None)
    for k in range(cycles):
        sc = dead.cycle(k) if k >= onset else healthy.cycle(k)
        res = proc.process(sc.cycle, now=float(k))
        for ev in res.events:
            if ev.severity == "warning" and ev.sensors and ev.kind != "blind_sector":
                assert ev.sensors == (sensor,), ev
                assert ev.kind == "dead"
                return k - onset + 1
    return None


def test_a_dead_sensor_whose_one_cross_path_reaches_a_wall_its_neighbour_hears() -> None:
    """Office drive, prior map: sensor 13 dead; in the first two cycles its only echo is the
    cross path with 12 at 1.67–1.72 m, a wall 12 hears directly — one pair per cycle,
    below min_rows: never declared before (unassessed)."""
    lat = _declared_within("office", "drive", True, 13, seed=4)
    assert lat is not None
    assert lat <= 3


def test_echoes_lost_when_a_sensor_fell_silent_count_while_the_lines_predict_them() -> None:
    """Corridor drive, SLAM: sensor 13 dead in front of a wall 11 and 12 hear (1.37 m and
    receding); its cross pair with 12, heard before the onset, is predicted by the
    neighbours' lines in the second cycle too — an echo lost since the sensor fell silent,
    not one that was never there: declared in 2 cycles (never before)."""
    lat = _declared_within("corridor", "drive", False, 13, seed=4)
    assert lat is not None
    assert lat <= 3
