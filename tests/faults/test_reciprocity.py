"""The reciprocity test of hallucination (evidence.reciprocity): both directions of a cross
pair hear the same echoes; only the receiving sensor's extra echoes count against it."""

from __future__ import annotations

import numpy as np

from sonard.config.model import SonardConfig
from sonard.faults.evidence import reciprocity
from sonard.faults.rows import AssessmentRows

CFG = SonardConfig()
RING = CFG.sensors.ring()
ROWS = AssessmentRows.from_ring(RING)
TOL = CFG.faults.consistency_m


def _scene() -> np.ndarray:
    """Every path hears one wall echo at 2.0 m + 0.1 m per neighbour order, both ways."""
    p = RING.paths
    lengths = np.full((p.count, 4), np.nan)
    order = np.minimum(np.abs(p.tx - p.rx), RING.count - np.abs(p.tx - p.rx))
    lengths[:, 0] = 2.0 + 0.1 * order
    return lengths


def _run(lengths: np.ndarray, prev: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    listened = np.ones(RING.paths.count, np.bool_)
    declared = np.zeros(RING.count, np.bool_)
    return reciprocity(ROWS, lengths, listened, prev, declared, TOL, 0.2)


def test_extra_echoes_count_against_the_receiver_only() -> None:
    lengths = _scene()
    p = RING.paths
    into_5 = (p.rx == 5) & (p.tx != 5)
    lengths[into_5, 1] = 3.1  # an echo only the directions 5 receives hear
    pairs, extra = _run(lengths)
    assert pairs[5] == 6  # three neighbours each side
    assert extra[5] == 6
    assert extra[np.arange(RING.count) != 5].sum() == 0  # its partners are clean


def test_a_scaled_time_base_and_a_persisting_echo_are_not_extra() -> None:
    lengths = _scene()
    p = RING.paths
    into_5 = (p.rx == 5) & (p.tx != 5)
    scaled = lengths.copy()
    scaled[into_5] *= 1.3  # miscalibrated: the other direction lacks echoes too
    assert _run(scaled)[1].sum() == 0
    lengths[into_5, 1] = 3.1
    prev = lengths.copy()  # the same echo last cycle: a real reflector (dropout elsewhere)
    assert _run(lengths, prev)[1].sum() == 0


def test_a_declared_partner_is_not_compared() -> None:
    lengths = _scene()
    listened = np.ones(RING.paths.count, np.bool_)
    declared = np.zeros(RING.count, np.bool_)
    declared[6] = True
    pairs, _ = reciprocity(ROWS, lengths, listened, None, declared, TOL, 0.2)
    assert pairs[5] == 5
    assert pairs[6] == 6  # the declared sensor's own receptions are still compared
