"""The coupled SLAM's compiled explore loop (``_laserc.explore``, CoupledSlam._explore_compiled)
against its numpy reference (CoupledSlam._explore_numpy): the same decisions (which lines
start, join or merge into candidates, which candidates become targets), the same state and
candidates to rounding (on the build machine to the bit: the kernel forms numpy's 2 × 2
products and LAPACK's 2 × 2 solves in their order)."""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from sonard.config.localization import LocalizationConfig
from sonard.config.mapping import MappingConfig
from sonard.geometry.pose import Pose2
from sonard.localization import slam as slam_module
from sonard.localization.slam import CoupledSlam
from tests.localization._scene import observe, wall

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import bench_pipeline  # noqa: E402

pytestmark = pytest.mark.skipif(slam_module._laserc is None, reason="kernel not built")

ATOL = 1e-9


def _pair(**mapping: object) -> tuple[CoupledSlam, CoupledSlam]:
    """Two filters of one configuration: the compiled loop and the numpy one."""
    out = []
    for compiled in (True, False):
        s = CoupledSlam(LocalizationConfig(), MappingConfig(**mapping))  # type: ignore[arg-type]
        s.reset(Pose2(0.0, 0.0, 0.0))
        s.compiled_explore = compiled
        out.append(s)
    return out[0], out[1]


def _same(a: CoupledSlam, b: CoupledSlam) -> None:
    """The same targets (ids, counts, extents) and candidates, states within ATOL."""
    assert [m.id for m in a._marks] == [m.id for m in b._marks]
    assert [st.mark.id for st in a._stored] == [st.mark.id for st in b._stored]
    np.testing.assert_allclose(a._ekf.x, b._ekf.x, rtol=0.0, atol=ATOL)
    np.testing.assert_allclose(a._ekf.p, b._ekf.p, rtol=0.0, atol=ATOL)
    for ma, mb in zip(a._marks, b._marks, strict=True):
        assert (ma.observations, ma.methods, ma.first_t, ma.last_t) == (
            mb.observations, mb.methods, mb.first_t, mb.last_t)
        np.testing.assert_allclose(ma.ends, mb.ends, rtol=0.0, atol=ATOL)
    assert len(a._pool) == len(b._pool)
    for ca, cb in zip(a._pool, b._pool, strict=True):
        assert (ca.id, ca.observations, ca.methods, ca.first_t, ca.last_t, ca.prior,
                ca.corner) == (cb.id, cb.observations, cb.methods, cb.first_t, cb.last_t,
                               cb.prior, cb.corner)
        assert ca.cov is not None
        assert cb.cov is not None
        assert ca.ext is not None
        assert cb.ext is not None
        np.testing.assert_allclose([ca.rho, ca.theta, *ca.p1, *ca.p2],
                                   [cb.rho, cb.theta, *cb.p1, *cb.p2], rtol=0.0, atol=ATOL)
        np.testing.assert_allclose(ca.cov, cb.cov, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(ca.ext, cb.ext, rtol=0.0, atol=ATOL)


def _walls(rng: np.random.Generator) -> list:
    """Rooms along a corridor with short pieces (candidates that stay short for a while),
    and oblique clutter."""
    out = [wall(k, (-2.0 + 1.5 * k, 1.0 + 0.1 * k), (-1.0 + 1.5 * k, 1.0 + 0.1 * k))
           for k in range(8)]
    out += [wall(20, (-3.0, -1.5), (12.0, -1.5)), wall(21, (-3.0, -1.5), (-3.0, 2.0))]
    for k in range(6):
        x, y = float(rng.uniform(0.0, 10.0)), float(rng.uniform(-1.2, 0.8))
        a = float(rng.uniform(0.0, math.pi))
        ln = float(rng.uniform(0.08, 0.6))
        out.append(wall(30 + k, (x, y), (x + ln * math.cos(a), y + ln * math.sin(a))))
    return out


@pytest.mark.parametrize(("seed", "mapping"), [
    (1, {}),
    (2, {"promote_observations": 12}),  # long-lived candidates: > 2 EXT_KEEP end points
    (3, {"max_landmarks": 4}),  # stored targets near the robot among the walls
    (4, {"merge_gate_chi2": 0.0}),  # the χ² form of similar off
    (5, {"promote_observations": 6, "min_length_m": 0.5}),
])
def test_the_compiled_explore_loop_takes_the_numpy_loops_decisions(
        seed: int, mapping: dict[str, object]) -> None:
    rng = np.random.default_rng(seed)
    walls = _walls(rng)
    a, b = _pair(**mapping)
    truth = odom = Pose2(0.0, 0.0, 0.0)
    for k in range(90):
        step = Pose2(0.11, float(rng.uniform(-0.01, 0.01)), float(rng.uniform(-0.03, 0.03)))
        truth = truth.compose(step)
        odom = odom.compose(Pose2(step.x * 1.03, step.y, step.theta + 0.004))
        sig = float(rng.uniform(0.003, 0.03))
        lines = [observe(w, truth, rng, sig, sig) for w in walls if rng.random() < 0.8]
        a.step(0.25 * k, odom, lines)
        b.step(0.25 * k, odom, lines)
        _same(a, b)
    assert len(a) >= 6  # targets were made
    assert any(c.observations > 1 for c in a._pool) or mapping == {}


def test_the_kernel_keeps_the_reference_on_a_carmen_log() -> None:
    """The first scans of the ACES log (config/carmen.toml) both ways: the same map and
    poses (skipped without the real-data folder)."""
    from sonard.config.load import load_config
    from sonard.pipeline import CycleProcessor

    data = bench_pipeline.real_data_dir(None)
    log = data / "aces-corrected.log.gz"
    if not log.is_file():
        pytest.skip(f"no CARMEN log in {data}")
    cfg = load_config(str(ROOT / "config" / "carmen.toml"))
    with tempfile.TemporaryDirectory() as tmp:
        cycles = bench_pipeline.carmen_cycles(log, Path(tmp), 120, cfg.sensors.sensor_count)
    procs = [CycleProcessor(cfg, None), CycleProcessor(cfg, None)]
    loc_a, loc_b = procs[0].localizer, procs[1].localizer
    assert isinstance(loc_a, CoupledSlam)
    assert isinstance(loc_b, CoupledSlam)
    loc_b.compiled_explore = False
    for cyc in cycles:
        procs[0].process(cyc)
        procs[1].process(cyc)
        _same(loc_a, loc_b)
    assert len(loc_a) >= 20


@pytest.mark.parametrize(("count", "start", "n_pool"), [(17, 0, 1), (100_000, 0, 1), (-2, 0, 1),
                                                        (2, -1, 1), (2, 2, 1), (2, 0, -1)])
def test_explore_refuses_counts_beyond_its_arrays(count: int, start: int, n_pool: int) -> None:
    """A pool row holds at most 2 EXT_KEEP end points, the items start within the items and
    the pool is not negative: else the kernel raises instead of writing past its rows (a pool
    row of 17 end points had overwritten the next row, 100,000 crashed)."""
    keep = 8  # landmarks.segments.EXT_KEEP
    items = np.array([[1.0, 0.0, 1e-2, 0, 0, 1e-3, 1.0, -0.5, 1.0, 0.5]])
    pool = np.zeros((2, 11))
    pool[0] = [1.0, 0.0, 1.0, -1.0, 1.0, 1.0, 1e-2, 0, 0, 1e-3, 0.0]
    ext = np.zeros((2, 2 * keep + 2, 2))
    ext[1] = 777.0
    ints = np.zeros((2, 2), dtype=np.int64)
    ints[0] = (1, count)
    params = np.array([0.2, 0.1, 0.5, 9.0, 0.01, 0.001, 0.5, 100.0, 1.0])
    act = np.empty(1, dtype=np.int64)
    with pytest.raises(ValueError, match="explore"):
        slam_module._laserc.explore(items, np.zeros((0, 10)), 0, pool, ext, ints, n_pool, start,
                                    params, act)
    assert np.all(ext[1] == 777.0)  # the next row untouched
