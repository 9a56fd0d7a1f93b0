"""An intermittent sensor (dead in some cycles, healthy in the others) is diagnosed as such
even when the CUSUM declares it in the same cycle as the window test: its window holds good
cycles between strongly bad ones; a sensor that went dead has its good cycles before."""

from __future__ import annotations

import numpy as np

from sonard.config.model import SonardConfig
from sonard.faults.diagnosis import SensorTracker
from sonard.faults.evidence import NCAT, CycleEvidence

CFG = SonardConfig().faults
N = 24


def _ev(llr0: float) -> CycleEvidence:
    """Sensor 0 with a verdict of ``llr0`` (> 0: silent where echoes are expected, else
    hearing them as expected); no other sensor informative."""
    bad = llr0 > 0
    z = np.zeros(N, np.int64)
    inf = z.copy()
    inf[0] = 2
    nb = z.copy()
    nb[0] = 2 if bad else 0
    llr = np.zeros(N)
    llr[0] = llr0
    heard = np.zeros(N, np.bool_)
    heard[0] = not bad
    return CycleEvidence(
        inf, nb, llr, np.zeros((N, NCAT), np.int64), heard, np.ones(N, np.bool_),
        np.full(N, np.nan), np.full(N, np.nan), np.ones(N, np.int64), np.zeros(N, np.bool_),
    )


def _declared_as(seq: list[float]) -> tuple[int, str]:
    tr = SensorTracker(N, CFG)
    for k, v in enumerate(seq):
        new, _ = tr.update(_ev(v))
        if new:
            assert new == [0]
            return k, tr.diagnose(0).kind
    raise AssertionError("never declared")


def test_good_cycles_between_bad_ones_make_it_intermittent() -> None:
    strong, good = 5.19, -4.0  # a silent cross pair's cycle; an agreeing one
    k, kind = _declared_as([good, good, strong, good, strong, good, strong, strong])
    # the CUSUM reaches declare_llr in the last cycle, when the window holds 4 strongly bad
    # cycles with good ones between them
    assert k == 7
    assert kind == "intermittent"


def test_a_sensor_that_went_dead_stays_dead() -> None:
    strong, good = 5.19, -4.0
    k, kind = _declared_as([good, good, good, good, strong, strong])
    assert k == 5
    assert kind == "dead"
