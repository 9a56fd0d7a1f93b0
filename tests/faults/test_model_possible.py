"""What a healthy sensor may hear (sonard.faults.model.PossibleEchoes) simulated lazily:
the paths asked for only, a few per cycle, give the rows of the whole table."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from sonard.config.model import SonardConfig
from sonard.faults.model import PossibleEchoes, SimulationModel
from sonard.geometry.ring import SensorRing
from sonard.sim import acoustics
from sonard.sim.environment import Environment
from sonard.sim.schedule import FiringSchedule
from sonard.sim.simulator import Simulator


def _office_drive() -> tuple[
    SensorRing, SimulationModel, SimulationModel, Simulator, Environment, NDArray[np.int64]
]:
    """The ring, its model and the model widened by 8°, the office drive's simulator, the
    office and the firing groups."""
    ring = SonardConfig().sensors.ring()
    model = SimulationModel.for_ring(ring)
    wide = SimulationModel.for_ring(replace(ring, cone=ring.cone + math.radians(8.0)))
    sim = Simulator(SonardConfig(), "office", seed=1, path="drive")
    groups = FiringSchedule.for_ring(ring).group_of()
    return ring, model, wide, sim, sim.scenario.environment, groups


@pytest.mark.parametrize("compiled", [True, False])
def test_lazy_rows_are_the_full_tables(compiled: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Along the office drive (moving: each sensor at its firing pose), with crosstalk in
    the firing groups and rough walls: ``at`` on a few paths at a time, in any order and
    repeated, returns each path's finite entries of ``table()`` over all paths, in order;
    and the compiled and numpy geometry agree."""
    if not compiled:
        monkeypatch.setattr(acoustics, "_acousticsc", None)
    ring, model, wide, sim, env, groups = _office_drive()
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


def test_one_compiled_pass_is_the_composition_of_the_simulations(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The table's rows in one compiled pass (sonard.sim.multipath.possible_rows_compiled:
    the widened cone, the crosstalk, the configured cone on the near walls and their rough
    returns) are those of the simulations one after the other (``table`` without the pass),
    bit for bit and column for column, on the office drive and on random poses all over the
    office, with and without firing groups and rough walls, on random path subsets; and
    with the whole numpy fallback too (numpy's trigonometry libm's)."""
    from tests.conftest import numpy_is_libm

    if acoustics._acousticsc is None:  # pragma: no cover - no compiler at install time
        pytest.skip("compiled kernel not built")
    ring, model, wide, sim, env, groups = _office_drive()
    rng = np.random.default_rng(7)
    lo, hi = env.p1.min(axis=0), env.p1.max(axis=0)
    npath = ring.paths.count
    poses_all = [sim.sensor_poses(float(t)) for t in np.arange(0.0, 40.0, 2.0)]
    for _ in range(30):
        pose = np.array([*rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)])
        poses_all.append(pose + rng.normal(0.0, 0.01, (ring.count, 3)))
    extra = 0
    for i, poses in enumerate(poses_all):
        for gain, grp in ((0.3, groups), (1.0, groups), (0.5, None), (0.0, groups)):
            for sub in (None, np.unique(rng.choice(npath, size=int(rng.integers(1, 30))))):
                echoes = PossibleEchoes(model, wide, env, poses, gain, grp)
                got = echoes.table(sub)
                assert echoes._rows_compiled(*echoes._prepare(),
                                             np.arange(npath) if sub is None else sub) is not None
                with monkeypatch.context() as m:
                    m.setattr(PossibleEchoes, "_rows_compiled", lambda *a: None)
                    want = PossibleEchoes(model, wide, env, poses, gain, grp).table(sub)
                    assert got.shape == want.shape
                    assert got.tobytes() == want.tobytes()
                    if numpy_is_libm() and i % 5 == 0:
                        m.setattr(acoustics, "_acousticsc", None)
                        ref = PossibleEchoes(model, wide, env, poses, gain, grp).table(sub)
                        assert ref.shape == got.shape
                        np.testing.assert_array_equal(ref, got)
                extra += int(np.isfinite(got[:, 4:]).sum())
    assert extra > 1000  # crosstalk and rough returns in the extra columns
