"""The compiled echo set (``_pscc.echoes``) gives :meth:`EchoSet.from_cycle_numpy`'s rows, value
for value (issue 13: the set's numpy gathers were a tenth of the extraction's cost).

Each row is computed on its own by the same operations (c·t, then sqrt((0.5 c t)² − s²)), so
the arrays must be equal in dtype, shape and every element: first and later echoes, excluded
sensors, the harsh level's dropouts and spurious echoes, the wheelchair's paths, out-of-range
and unknown paths.
"""

from __future__ import annotations

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.config.sim import SimConfig
from sonard.cycles.model import Cycle
from sonard.extraction import echoes as echoes_module
from sonard.extraction.echoes import EchoSet
from sonard.geometry.ring import SensorRing
from sonard.sim.noise import HARSH
from sonard.sim.simulator import Simulator


def test_echo_kernel_is_built() -> None:
    assert echoes_module._pscc is not None, "_pscc is not built: pip install -e . (C compiler)"
    assert hasattr(echoes_module._pscc, "echoes"), "a stale _pscc build: pip install -e . again"


def _same(a: EchoSet, b: EchoSet) -> None:
    for name in EchoSet.__slots__:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        assert x.shape == y.shape, name
        np.testing.assert_array_equal(x, y, err_msg=name)


@pytest.fixture(scope="module")
def cycles() -> list[tuple[SensorRing, Cycle]]:
    out = []
    for path, extra in ((None, {}), (None, HARSH), ("config/wheelchair.toml", HARSH)):
        base = load_config(path)
        cfg = base.model_copy(update={"sim": SimConfig(**{**base.sim.model_dump(), **extra})})
        sim = Simulator(cfg, cfg.sim.scenario, seed=5, path="drive")
        out += [(sim.ring, sim.cycle(k).cycle) for k in range(0, 60, 4)]
    return out


@pytest.mark.parametrize("later", [False, True])
def test_kernel_rows_equal_numpy(cycles: list[tuple[SensorRing, Cycle]], later: bool) -> None:
    rng = np.random.default_rng(11)
    n = 0
    for ring, cyc in cycles:
        for exclude in (None, rng.random(ring.count) < 0.2, np.zeros(ring.count + 3, bool)):
            got = EchoSet.from_cycle(cyc, ring, later, exclude)
            _same(got, EchoSet.from_cycle_numpy(cyc, ring, later, exclude))
            n += got.count
    assert n > 1000


def test_unknown_paths_and_out_of_range_echoes_are_dropped_alike(
    cycles: list[tuple[SensorRing, Cycle]],
) -> None:
    ring, cyc = cycles[0]
    tof = np.array(cyc.tof_us, dtype=np.float64)
    tof[::3, 0] = 1e6  # far beyond range_max · 1.5
    tof[1::5, 0] = 1.0  # shorter than the half separation of a cross path: no circle
    tx = np.array(cyc.tx)
    tx[::7] = ring.count + 2  # no sensor of the ring: no path
    odd = Cycle(seq=cyc.seq, t=cyc.t, tx=tx, rx=cyc.rx, tof_us=tof, sensor_ok=cyc.sensor_ok)
    for later in (False, True):
        got = EchoSet.from_cycle(odd, ring, later)
        want = EchoSet.from_cycle_numpy(odd, ring, later)
        assert 0 < want.count < EchoSet.from_cycle_numpy(cyc, ring, later).count
        _same(got, want)
