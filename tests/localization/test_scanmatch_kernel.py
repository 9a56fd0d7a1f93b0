"""The laser front end's kernels (sonard/extraction/_laserc.c) against their numpy references:
the ICP (scanmatch._icp_numpy: the same pairs, steps and winner, poses within 1e-12) and the laser
extraction's split (laser._split_groups_numpy: the same groups)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sonard.config.extraction import LaserLinesConfig
from sonard.config.localization import ScanMatchConfig
from sonard.cycles.model import LaserScan
from sonard.extraction import laser
from sonard.extraction.laser import extract_laser
from sonard.localization import scanmatch
from sonard.localization.scanmatch import Reference, _icp_compiled, _icp_numpy, sample_segments

pytestmark = pytest.mark.skipif(scanmatch._laserc is None, reason="kernel not built")

_ROOM = np.array([
    [[-3.0, -2.0], [6.0, -2.0]], [[6.0, -2.0], [6.0, 1.5]], [[6.0, 1.5], [1.0, 1.5]],
    [[1.0, 1.5], [1.0, 4.0]], [[1.0, 4.0], [-3.0, 4.0]], [[-3.0, 4.0], [-3.0, -2.0]],
])


def _to_robot(seg: np.ndarray, pose: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (seg - pose[:2]) @ np.array([[c, -s], [s, c]])


def _same(p: ScanMatchConfig, scan: np.ndarray, ref: np.ndarray,
          starts: list[np.ndarray]) -> bool:
    """Both ICPs on one input; True when they found a pose (asserting it is the same)."""
    samples = sample_segments(scan, p.spacing_m)
    r = Reference(ref, p.spacing_m)
    want = _icp_numpy(samples, r, starts, p)
    got = _icp_compiled(samples, r, starts, p)
    assert (want is None) == (got is None)
    if want is None or got is None:
        return False
    assert got[3].shape == want[3].shape  # the same samples paired in the last step
    assert np.allclose(got[0], want[0], rtol=0.0, atol=1e-12)
    assert np.allclose(got[1], want[1], rtol=1e-12, atol=1e-12)
    assert got[2] == pytest.approx(want[2], rel=1e-12)
    assert np.allclose(got[3], want[3], rtol=0.0, atol=1e-12)
    return True


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The room with random clutter, the scan of it from a random pose (robot frame, noisy,
    a random part of the walls missing) and the pose."""
    clutter = []
    for _ in range(int(rng.integers(0, 12))):
        a = rng.uniform([-2.5, -1.5], [5.5, 3.5])
        ang = rng.uniform(0.0, math.pi)
        clutter.append([a, a + rng.uniform(0.05, 1.5) * np.array([math.cos(ang), math.sin(ang)])])
    world = np.concatenate([_ROOM, np.asarray(clutter).reshape(-1, 2, 2)])
    pose = np.array([rng.uniform(-1.0, 3.0), rng.uniform(-1.0, 2.0),
                     rng.uniform(-math.pi, math.pi)])
    seen = world[rng.random(world.shape[0]) < 0.85]
    scan = _to_robot(seen, pose) + rng.normal(0.0, 0.01, seen.shape)
    return world, scan, pose


@pytest.mark.parametrize("seed", range(8))
def test_compiled_icp_is_the_numpy_icp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = ScanMatchConfig()
    found = 0
    for _ in range(12):
        world, scan, pose = _scene(rng)
        starts = [pose + rng.normal(0.0, [0.15, 0.15, 0.08])
                  for _ in range(int(rng.integers(1, 4)))]
        found += _same(p, scan, world, starts)
    assert found >= 6  # most of them align: the comparison is not between two failures


def test_compiled_icp_is_the_numpy_icp_with_other_settings() -> None:
    rng = np.random.default_rng(11)
    p = ScanMatchConfig(iterations=9, max_dist_m=1.3, min_dist_m=0.07, huber_m=0.005,
                        max_angle_rad=0.6, spacing_m=0.05)
    found = 0
    for _ in range(10):
        world, scan, pose = _scene(rng)
        found += _same(p, scan, world, [pose + rng.normal(0.0, [0.3, 0.3, 0.1])])
    assert found >= 5


def test_duplicated_reference_and_tiny_references() -> None:
    """Exact ties (every reference sample twice), fewer than 3 reference samples (k < 3),
    a reference out of reach (no pairs: None from both)."""
    p = ScanMatchConfig()
    pose = np.array([0.4, -0.2, 0.1])
    scan = _to_robot(_ROOM, pose)
    x0 = [pose + [0.05, -0.03, 0.02]]
    assert _same(p, scan, np.concatenate([_ROOM, _ROOM]), x0)
    _same(p, scan, np.array([[[-3.0, -2.0], [-2.85, -2.0]]]), x0)  # two samples
    _same(p, scan, np.array([[[-3.0, -2.0], [-2.96, -2.0]]]), x0)  # one sample
    assert not _same(p, scan, _ROOM + [100.0, 0.0], x0)


# ------------------------------------------------------------------ the laser split (4.2)


def _polyline(rng: np.random.Generator) -> np.ndarray:
    """Points along a few random connected walls, noisy, in order (a scan's run)."""
    corners = np.cumsum(rng.uniform(-2.0, 2.0, (int(rng.integers(2, 7)), 2)), axis=0)
    pts = [a + np.linspace(0.0, 1.0, int(rng.integers(2, 40)), endpoint=False)[:, None] * (b - a)
           for a, b in zip(corners[:-1], corners[1:], strict=True)]
    out = np.concatenate([*pts, corners[-1:]])
    return out + rng.normal(0.0, float(rng.choice([0.0, 0.002, 0.02])), out.shape)


@pytest.mark.parametrize("seed", range(6))
def test_compiled_split_is_the_numpy_split(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(40):
        pts = _polyline(rng)
        for rmse_max in (0.005, 0.02, 0.1):
            for first in (False, True):
                assert laser.split_groups(pts, rmse_max, first) == laser._split_groups_numpy(
                    pts, rmse_max, first)
    same = np.zeros((7, 2))  # a zero chord: the farthest point by distance to the first
    same[3] = [0.5, 0.2]
    assert laser.split_groups(same, 0.01) == laser._split_groups_numpy(same, 0.01)
    assert laser.split_groups(np.zeros((1, 2)), 0.01) == []


def test_extraction_with_the_compiled_split_is_bit_identical(
        monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    cfg = LaserLinesConfig()
    n = 361
    for _ in range(5):
        ang = -math.pi / 2 + math.pi / (n - 1) * np.arange(n)
        r = 3.0 + np.cumsum(rng.normal(0.0, 0.05, n))
        r[rng.random(n) < 0.03] = np.nan
        scan = LaserScan(float(ang[0]), math.pi / (n - 1), np.abs(r))
        got = extract_laser(scan, cfg)
        with monkeypatch.context() as m:
            m.setattr(laser, "_laserc", None)
            want = extract_laser(scan, cfg)
        assert len(got) == len(want)
        assert len(got) >= 3
        for a, b in zip(got, want, strict=True):
            for f in dataclasses.fields(a):
                va, vb = getattr(a, f.name), getattr(b, f.name)
                assert np.array_equal(va, vb) if isinstance(va, np.ndarray) else va == vb
