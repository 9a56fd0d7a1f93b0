"""What a healthy sensor may hear (sonard.faults.model.PossibleEchoes) simulated lazily:
the paths asked for only, a few per cycle, give the rows of the whole table."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sonard.config.model import SonardConfig
from sonard.faults.model import PossibleEchoes, SimulationModel
from sonard.sim import acoustics
from sonard.sim.schedule import FiringSchedule
from sonard.sim.simulator import Simulator


@pytest.mark.parametrize("compiled", [True, False])
def test_lazy_rows_are_the_full_tables(compiled: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Along the office drive (moving: each sensor at its firing pose), with crosstalk in
    the firing groups and rough walls: ``at`` on a few paths at a time, in any order and
    repeated, returns each path's finite entries of ``table()`` over all paths, in order;
    and the compiled and numpy geometry agree."""
    if not compiled:
        monkeypatch.setattr(acoustics, "_acousticsc", None)
    cfg = SonardConfig()
    ring = cfg.sensors.ring()
    model = SimulationModel.for_ring(ring)
    wide = SimulationModel.for_ring(replace(ring, cone=ring.cone + math.radians(8.0)))
    sim = Simulator(cfg, "office", seed=1, path="drive")
    env = sim.scenario.environment
    groups = FiringSchedule.for_ring(ring).group_of()
    rng = np.random.default_rng(4)
    npath = ring.paths.count
    heard = 0
    for t in np.arange(0.0, 30.0, 3.0):
        poses = sim.sensor_poses(float(t))
        for gain, grp in ((0.3, groups), (0.5, None)):
            full = PossibleEchoes(model, wide, env, poses, gain, grp).table()
            lazy = PossibleEchoes(model, wide, env, poses, gain, grp)
            for _ in range(4):
                paths = rng.choice(npath, size=int(rng.integers(1, 8)), replace=True)
                got = lazy.at(paths)
                for i, p in enumerate(paths.tolist()):
                    want = full[p][np.isfinite(full[p])]
                    row = got[i][np.isfinite(got[i])]
                    np.testing.assert_array_equal(row, want)
                    heard += want.size
    assert heard > 100
