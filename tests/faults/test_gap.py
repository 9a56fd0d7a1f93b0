"""The gap signature (evidence.EvidenceRows.gap): a sensor silent on every pair while both
periphery neighbours hear one plane directly is missing that plane on its direct path and its
cross pairs with them — model-free, so also with SLAM and without any model."""

from __future__ import annotations

import numpy as np

from sonard.config.model import SonardConfig
from sonard.faults.confidence import ArcElements, PairReadings, confidences, pair_readings
from sonard.faults.evidence import MISSING, CycleEvidence, EvidenceRows
from sonard.faults.rows import AssessmentRows

CFG = SonardConfig()
RING = CFG.sensors.ring()
ROWS = AssessmentRows.from_ring(RING)
ARCS = ArcElements.build(ROWS, RING, CFG.faults.arc_points)
DMAX = RING.range_max


def _readings(direct: dict[int, float]) -> PairReadings:
    """Every path listened; only the given sensors' direct paths hear (distance in m)."""
    p = RING.paths
    length = np.full(p.count, np.nan)
    for s, d in direct.items():
        length[p.index[s, s]] = 2.0 * d
    return pair_readings(
        ROWS, RING, length, np.ones(p.count, np.bool_), CFG.faults.consistency_m
    )


def _cycle(er: EvidenceRows, real: PairReadings, sim: np.ndarray | None = None,
           complete: bool = True) -> CycleEvidence:
    res = confidences(ROWS, ARCS, real, sim, CFG.faults.alpha_m, CFG.faults.sigma_rho_m)
    avail = np.ones(int(ROWS.pair_order.max()) + 1, np.bool_)
    return er.cycle(real, sim, res.nb_x, DMAX, np.zeros(RING.count, np.bool_), avail,
                    model_complete=complete)


def _rows() -> EvidenceRows:
    return EvidenceRows(ROWS, ARCS, CFG.faults, RING)


def test_geometry_of_the_24_ring() -> None:
    er = _rows()
    mine = er.gap_sensor == 5
    pairs = {(int(ROWS.pair_a[ROWS.sim_pair[q]]), int(ROWS.pair_b[ROWS.sim_pair[q]]))
             for q in er.gap_op[mine]}
    assert pairs == {(5, 5), (4, 5), (5, 6)}  # direct and both first cross pairs
    assert set(er.gap_left[mine]) == {4}
    assert set(er.gap_right[mine]) == {6}


def test_silent_between_two_neighbours_hearing_one_plane() -> None:
    er = _rows()
    real = _readings({4: 1.00, 6: 1.02, 3: 1.04, 7: 1.05})
    ev = _cycle(er, real)
    assert er.gap_prev[5]
    # one cycle is no evidence yet (two walls at equal distances, a dropout of the
    # next sensor out that would have shown an edge: a healthy sensor between was "dead")
    assert ev.bad[5] == 0
    ev = _cycle(er, real)
    assert ev.bad[5] == 3
    assert ev.informative[5] == 3
    assert ev.categories[5, MISSING] == 3
    assert ev.llr[5] > CFG.faults.cycle_llr_max  # held two cycles: strong
    # the neighbours themselves hear: nothing against them from it
    assert ev.bad[4] == 0
    assert ev.bad[6] == 0


def _twice(real: PairReadings) -> tuple[EvidenceRows, CycleEvidence]:
    """A fresh assessment's second cycle of the same readings (the gap counts once held)."""
    er = _rows()
    _cycle(er, real)
    return er, _cycle(er, real)


def test_no_gap_when_the_neighbours_hear_different_things() -> None:
    er, ev = _twice(_readings({4: 1.0, 6: 1.3}))  # two planes
    assert not ev.bad[5]
    assert not er.gap_prev.any()
    assert not _twice(_readings({4: 1.0}))[1].bad[5]  # one neighbour only
    assert not _twice(_readings({4: 1.7, 6: 1.7}))[1].bad[5]  # beyond gap_max_m


def test_no_gap_when_the_sensor_hears_or_a_convex_edge_points_at_it() -> None:
    assert not _twice(_readings({4: 1.0, 6: 1.0, 5: 1.0}))[1].bad[5]
    # the faces of an edge pointing at 5 come nearer outwards: 3 and 7 nearer than 4 and 6
    er, ev = _twice(_readings({4: 1.0, 6: 1.0, 3: 0.97, 7: 0.97}))
    assert not ev.bad[5]
    assert not er.gap_prev[5]


def test_a_map_predicting_silence_vetoes_it() -> None:
    er = _rows()
    real = _readings({4: 1.0, 6: 1.0})
    sim = np.full(ROWS.pair_count, DMAX)  # the (prior) map: nothing in front of anyone
    _cycle(er, real, sim, complete=True)
    ev = _cycle(er, real, sim, complete=True)
    assert not er.gap_prev[5]
    assert ev.categories[5, MISSING] == 0
    # a self-built (incomplete) model does not veto
    er2 = _rows()
    _cycle(er2, real, sim, complete=False)
    assert er2.gap_prev[5]


def test_off_by_config() -> None:
    cfg = CFG.faults.model_copy(update={"gap_evidence": False})
    er = EvidenceRows(ROWS, ARCS, cfg, RING)
    _cycle(er, _readings({4: 1.0, 6: 1.0}))
    assert _cycle(er, _readings({4: 1.0, 6: 1.0})).bad[5] == 0
