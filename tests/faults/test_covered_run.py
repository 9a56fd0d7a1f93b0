"""The covered signature's run in the tracker: a cycle with a single spurious cross echo
(``covered_hold``) holds a run and, when the echo is on a partner's reception
(``covered_start``), may start one; declaring takes a full signature."""

from __future__ import annotations

import numpy as np

from sonard.config.model import SonardConfig
from sonard.faults.diagnosis import SensorTracker
from sonard.faults.evidence import NCAT, CycleEvidence

CFG = SonardConfig()
N = CFG.sensors.ring().count


def _ev(
    covered: set[int], hold: set[int], d: float = 0.225, partner_heard: bool = True
) -> CycleEvidence:
    z = np.zeros(N, np.int64)
    direct = np.full(N, np.nan)
    for i in covered | hold:
        direct[i] = d
    cov = np.zeros(N, np.bool_)
    cov[sorted(covered)] = True
    hol = np.zeros(N, np.bool_)
    hol[sorted(hold)] = True
    return CycleEvidence(
        z, z, np.zeros(N), np.zeros((N, NCAT), np.int64), np.zeros(N, np.bool_),
        np.zeros(N, np.bool_), direct, np.full(N, np.nan), np.ones(N, np.int64), cov,
        covered_hold=hol, covered_start=hol if partner_heard else np.zeros(N, np.bool_),
    )


def test_a_spurious_echo_cycle_starts_a_run_a_full_signature_declares() -> None:
    t = SensorTracker(N, CFG.faults)
    assert t.update(_ev(set(), {5})) == ([], [])  # held signature: a run, no declaration
    assert t.update(_ev(set(), {5})) == ([], [])  # … held again: still none
    new, _ = t.update(_ev({5}, set()))  # the full signature at the same distance
    assert new == [5]
    assert t.diagnose(5).kind == "covered"


def test_held_cycles_alone_never_declare() -> None:
    t = SensorTracker(N, CFG.faults)
    for _ in range(10):
        new, _ = t.update(_ev(set(), {5}))
        assert new == []


def test_an_echo_on_its_own_reception_does_not_start_a_run() -> None:
    """A hallucinating sensor's extra echo is on a direction it receives: such a held cycle
    holds a run but does not start one."""
    t = SensorTracker(N, CFG.faults)
    assert t.update(_ev(set(), {5}, partner_heard=False)) == ([], [])
    assert t.cov_run[5] == 0
    new, _ = t.update(_ev({5}, set()))
    assert new == []  # one full signature: a run of one
    new, _ = t.update(_ev(set(), {5}, partner_heard=False))
    assert new == []  # held
    new, _ = t.update(_ev({5}, set()))
    assert new == [5]


def _recovering(d: float = float("nan")) -> CycleEvidence:
    """A cycle of clear health evidence for every sensor, direct paths at ``d``."""
    z = np.zeros(N, np.int64)
    return CycleEvidence(
        np.full(N, 3, np.int64), z, np.full(N, -CFG.faults.cycle_llr_max),
        np.zeros((N, NCAT), np.int64), np.ones(N, np.bool_), np.ones(N, np.bool_),
        np.full(N, d), np.full(N, np.nan), np.ones(N, np.int64), np.zeros(N, np.bool_),
    )


def test_a_reintegrated_sensor_is_not_declared_covered_again_by_the_old_run() -> None:
    """Recovery with a silent direct path holds the covered run (a dropped ringing echo);
    once the sensor is reintegrated that run is over: it takes a new signature to declare
    it again (the 40 Hz SLAM tour flickered warning/cleared every 3–4 cycles)."""
    t = SensorTracker(N, CFG.faults)
    t.update(_ev({5}, set()))
    new, _ = t.update(_ev({5}, set()))
    assert new == [5]
    back: list[int] = []
    for _ in range(20):
        _, back = t.update(_recovering())
        if back:
            break
    assert back == [5]
    for _ in range(6):
        new, back = t.update(_recovering())
        assert new == []
        assert back == []
    assert not t.declared[5]
    t.update(_ev({5}, set()))  # the signature again: a run of one
    new, _ = t.update(_ev({5}, set()))
    assert new == [5]
