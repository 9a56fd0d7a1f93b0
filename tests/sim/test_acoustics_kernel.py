"""The compiled echo geometry (sonard/sim/_acousticsc.c) gives the numpy code's echoes, bit for bit.

The kernel repeats the numpy code's operations in the same order (sensor poses, mirror
construction, cone, dead time, range with the piston characteristic, occlusion, corners, the
merge), so every echo length and feature must be the same double and index. Its J1 is
scipy's (Cephes) evaluated the same way, its trigonometry the C library's, which is what numpy
uses for float64 on x86-64 without AVX-512 (checked below); where numpy's own SIMD routines
differ from it by an ulp, the comparison allows 1e-12.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from scipy.special import j1

from sonard.config.load import load_config
from sonard.geometry.ring import SensorRing
from sonard.maps.model import MapSegment
from sonard.sim import acoustics
from sonard.sim.acoustics import PathEchoes, Radiation, simulate_echoes, simulate_pairs
from sonard.sim.environment import Environment
from sonard.sim.scenarios import load_scenario
from tests.conftest import numpy_is_libm

# the compiled kernels call libm; bit-identity needs numpy's ufuncs to be libm too
EXACT = numpy_is_libm()


def _same(a: PathEchoes, b: PathEchoes) -> None:
    assert a.segment_count == b.segment_count
    np.testing.assert_array_equal(a.feature, b.feature)
    if EXACT:
        np.testing.assert_array_equal(a.length_m, b.length_m)
    else:  # pragma: no cover - numpy's SIMD trigonometry (AVX-512)
        np.testing.assert_allclose(a.length_m, b.length_m, rtol=0.0, atol=1e-12)


def _both(
    monkeypatch: pytest.MonkeyPatch, fn: Callable[..., PathEchoes], *args: Any, **kw: Any
) -> tuple[PathEchoes, PathEchoes]:
    """fn(*args, **kw) compiled, then in numpy."""
    compiled = fn(*args, **kw)
    with monkeypatch.context() as m:
        m.setattr(acoustics, "_acousticsc", None)
        reference = fn(*args, **kw)
    return compiled, reference


@pytest.fixture(scope="module")
def ring() -> SensorRing:
    return load_config(None).sensors.ring()


def _poses(env: Environment, count: int, seed: int) -> np.ndarray:
    """Robot poses spread over the environment's extent, headings all round."""
    rng = np.random.default_rng(seed)
    pts = np.concatenate([env.p1, env.p2])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    xy = rng.uniform(lo, hi, size=(count, 2))
    return np.column_stack([xy, rng.uniform(-4.0, 4.0, count)])


def test_compiled_kernel_is_built() -> None:
    """setup.py builds the kernel (a compiler is present here and in CI): the fault
    assessment's simulation model runs compiled."""
    assert acoustics._acousticsc is not None


@pytest.mark.parametrize("name", ["office", "rectangle", "corridor"])
def test_compiled_echoes_equal_numpy(
    name: str, ring: SensorRing, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = Environment.from_map(load_scenario(name).map)
    heard = 0
    for k, pose in enumerate(_poses(env, 12, seed=len(name))):
        attenuation = k % 3 != 2
        a, b = _both(monkeypatch, simulate_echoes, ring, env, pose, attenuation=attenuation)
        _same(a, b)
        heard += int(np.isfinite(a.length_m).sum())
    assert heard > 100  # echoes are compared, not only empty rows


def test_per_sensor_poses_subsets_and_pairs(
    ring: SensorRing, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = Environment.from_map(load_scenario("office").map)
    rng = np.random.default_rng(5)
    for pose in _poses(env, 6, seed=7):
        per = pose[None, :] + rng.normal(0.0, [0.05, 0.05, 0.03], size=(ring.count, 3))
        _same(*_both(monkeypatch, simulate_echoes, ring, env, per))
        sub = np.sort(rng.choice(ring.paths.count, 40, replace=False))
        _same(*_both(monkeypatch, simulate_echoes, ring, env, per, subset=sub))
        tx = rng.integers(0, ring.count, 30)
        rx = (tx + rng.integers(-2, 3, 30)) % ring.count
        _same(*_both(monkeypatch, simulate_pairs, ring, env, per, tx, rx))


def test_narrow_cone_reflectivity_hidden_walls_and_one_echo(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A narrow cone (the assessor's pessimistic model), walls of low reflectivity, a wall the
    sonar does not see (no echo, no occlusion), a room with corners; at most one echo."""
    cfg = load_config(None)
    ring = cfg.sensors.ring()
    narrow = SensorRing(ring.mounts, 0.5 * ring.cone, ring.neighbors, ring.closed,
                        ring.range_min, ring.range_max, ring.speed_of_sound)
    segs = [
        MapSegment((-2.0, -1.5), (2.5, -1.5), reflectivity=0.5),
        MapSegment((2.5, -1.5), (2.5, 2.0)),
        MapSegment((2.5, 2.0), (-2.0, 2.0), reflectivity=0.8),
        MapSegment((-2.0, 2.0), (-2.0, -1.5)),
        MapSegment((0.8, -0.2), (0.8, 0.9), sonar_visible=False),
        MapSegment((-1.2, 0.6), (-0.4, 1.2)),
    ]
    env = Environment.from_segments(segs)
    assert env.corner_count >= 4
    rad = Radiation.for_cone(0.5 * narrow.cone, -6.0)
    for pose in _poses(env, 10, seed=11):
        _same(*_both(monkeypatch, simulate_echoes, ring, env, pose))
        _same(*_both(monkeypatch, simulate_echoes, narrow, env, pose, radiation=rad))
        _same(*_both(monkeypatch, simulate_echoes, ring, env, pose, max_echoes=1,
                     pulse_us=900.0))


def test_empty_world(ring: SensorRing, monkeypatch: pytest.MonkeyPatch) -> None:
    env = Environment.from_segments([])
    a, b = _both(monkeypatch, simulate_echoes, ring, env, np.zeros(3))
    _same(a, b)
    assert not np.isfinite(a.length_m).any()


def test_kernel_j1_is_scipys_and_wrap_is_numpys() -> None:
    kernel = acoustics._acousticsc
    assert kernel is not None
    x = np.random.default_rng(2).uniform(0.0, 5.0, 3000)
    got = np.array([kernel.j1(float(v)) for v in x])
    np.testing.assert_array_equal(got, j1(x))
    a = np.random.default_rng(4).uniform(-30.0, 30.0, 3000)
    a[:4] = [-math.pi, math.pi, 3 * math.pi, 0.0]
    np.testing.assert_array_equal([kernel.wrap(float(v)) for v in a], acoustics._wrap(a))


def test_first_echo_distances_are_eq_4_94_of_geometry_sound(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The compiled first-echo distances (eq. 4.94) are cross_circle_radius's, bit for bit
    and NaN for NaN: no echo, a path shorter than the sensor separation, a direct path, an
    exact grazing length; on the echoes of a ring and on random lengths."""
    from sonard.geometry.sound import cross_circle_radius

    assert acoustics._acousticsc is not None
    rng = np.random.default_rng(5)
    hs = rng.uniform(0.0, 0.4, 500)
    hs[:10] = 0.0
    length = rng.uniform(0.0, 10.0, (500, 4))
    length[rng.random((500, 4)) < 0.3] = np.nan
    length[10:20, 0] = 2.0 * hs[10:20]  # (m/2)² − s² = 0
    length[20:30, 0] = 2.0 * hs[20:30] * 0.999  # shorter than the separation: NaN
    length[30, 0] = np.inf
    echoes = PathEchoes(length, np.zeros((500, 4), dtype=np.int64), 0)
    got = acoustics.first_echo_distances(echoes, hs)
    want = cross_circle_radius(length[:, 0], hs)
    assert got.tobytes() == np.asarray(want, np.float64).tobytes()
    monkeypatch.setattr(acoustics, "_acousticsc", None)
    assert acoustics.first_echo_distances(echoes, hs).tobytes() == got.tobytes()
    assert np.isnan(got[20:30]).all()
    assert (got[10:20] == 0.0).all()
