"""The time-base test of miscalibration (evidence.time_base, SensorTracker): both directions
of a cross pair measure the same path, so a sensor whose time base is scaled reads every
first echo it receives ``scale`` × the one its partners receive from it."""

from __future__ import annotations

import numpy as np

from sonard.config.model import SonardConfig
from sonard.faults.diagnosis import SensorTracker
from sonard.faults.evidence import NCAT, CycleEvidence, time_base
from sonard.faults.rows import AssessmentRows

CFG = SonardConfig()
RING = CFG.sensors.ring()
ROWS = AssessmentRows.from_ring(RING)
TOL = CFG.faults.consistency_m
DEV = CFG.faults.scale_dev
N = RING.count


def _scene(rng: np.random.Generator | None = None) -> np.ndarray:
    """Every path hears one wall echo at 1.2 m + 0.1 m per neighbour order, both ways."""
    p = RING.paths
    lengths = np.full((p.count, 4), np.nan)
    order = np.minimum(np.abs(p.tx - p.rx), N - np.abs(p.tx - p.rx))
    lengths[:, 0] = 1.2 + 0.1 * order
    if rng is not None:
        lengths[:, 0] += rng.normal(0.0, 0.004, p.count)
    return lengths


def _scaled(lengths: np.ndarray, sensor: int, scale: float) -> np.ndarray:
    out = lengths.copy()
    out[RING.paths.rx == sensor] *= scale
    return out


def test_a_scaled_receiver_is_off_with_every_partner_and_only_it() -> None:
    declared = np.zeros(N, np.bool_)
    pairs, ratio = time_base(ROWS, _scaled(_scene(), 5, 1.3), declared, TOL, DEV)
    assert pairs[5] == 6  # three neighbours each side, compared both ways
    row = ratio[5][np.isfinite(ratio[5])]
    assert row.size == 6
    np.testing.assert_allclose(row, 1.3, rtol=1e-9)
    # each partner is off with sensor 5 only, by the inverse ratio
    for j in (2, 3, 4, 6, 7, 8):
        off = np.flatnonzero(np.isfinite(ratio[j]))
        assert off.tolist() == [5]
        np.testing.assert_allclose(ratio[j, 5], 1.0 / 1.3, rtol=1e-9)
    # a healthy ring is off nowhere
    _, clean = time_base(ROWS, _scene(), declared, TOL, DEV)
    assert not np.isfinite(clean).any()


def test_a_lost_first_echo_is_not_a_scale() -> None:
    lengths = _scene()
    p = RING.paths
    ab = int(p.lookup(np.array([5]), np.array([6]))[0])
    lengths[ab, 1] = lengths[ab, 0] * 1.25  # a second echo behind the wall …
    ba = int(p.lookup(np.array([6]), np.array([5]))[0])
    lengths[ba, 0] = lengths[ab, 1]  # … the only one the other direction heard
    _, ratio = time_base(ROWS, lengths, np.zeros(N, np.bool_), TOL, DEV)
    assert not np.isfinite(ratio).any()


def _evidence(pairs: np.ndarray, ratio: np.ndarray) -> CycleEvidence:
    z = np.zeros(N, np.int64)
    nan = np.full(N, np.nan)
    return CycleEvidence(
        z, z, np.zeros(N), np.zeros((N, NCAT), np.int64), np.zeros(N, np.bool_),
        np.zeros(N, np.bool_), nan, nan, np.ones(N, np.int64), np.zeros(N, np.bool_),
        scale_pairs=pairs, scale_ratio=ratio,
    )


def test_the_tracker_declares_the_miscalibrated_sensor_with_its_scale_and_no_partner() -> None:
    tracker = SensorTracker(N, CFG.faults)
    rng = np.random.default_rng(3)
    declared: list[tuple[int, int]] = []
    for k in range(8):
        lengths = _scaled(_scene(rng), 5, 1.3)
        pairs, ratio = time_base(ROWS, lengths, tracker.declared, TOL, DEV)
        new, back = tracker.update(_evidence(pairs, ratio))
        assert not back
        declared += [(k, i) for i in new]
    assert [i for _, i in declared] == [5]
    assert declared[0][0] <= 2
    d = tracker.diagnose(5)
    assert d.kind == "miscalibrated"
    assert d.size is not None
    assert abs(d.size - 1.3) < 0.02


def test_the_tracker_stays_quiet_on_a_healthy_ring() -> None:
    tracker = SensorTracker(N, CFG.faults)
    rng = np.random.default_rng(4)
    for _ in range(40):
        pairs, ratio = time_base(ROWS, _scene(rng), tracker.declared, TOL, DEV)
        new, _ = tracker.update(_evidence(pairs, ratio))
        assert not new
