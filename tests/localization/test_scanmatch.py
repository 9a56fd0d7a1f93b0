"""Scan-to-local-map alignment of laser lines (sonard.localization.scanmatch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.localization import ScanMatchConfig
from sonard.localization.scanmatch import (
    Reference,
    align,
    fuse_motion,
    rotation_candidates,
    sample_segments,
)


def _room() -> np.ndarray:
    """Walls of an L-shaped room with a few short clutter pieces (world frame)."""
    return np.array([
        [[-3.0, -2.0], [6.0, -2.0]], [[6.0, -2.0], [6.0, 1.5]], [[6.0, 1.5], [1.0, 1.5]],
        [[1.0, 1.5], [1.0, 4.0]], [[1.0, 4.0], [-3.0, 4.0]], [[-3.0, 4.0], [-3.0, -2.0]],
        [[2.0, -0.5], [2.3, -0.5]], [[-1.0, 2.0], [-1.0, 2.4]],
    ])


def _to_robot(seg: np.ndarray, pose: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (seg - pose[:2]) @ np.array([[c, -s], [s, c]])


def test_sample_segments_spacing_and_normals() -> None:
    s = sample_segments(np.array([[[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 0.04]]]), 0.1)
    assert s.size == 11  # ten along the 1 m segment, one at the midpoint of the short one
    assert np.allclose(s.points[:10, 0], np.arange(10) * 0.1 + 0.05)
    assert np.allclose(np.abs(s.normals[:10]), [0.0, 1.0])
    assert np.allclose(s.points[10], [0.0, 0.02])


def test_rotation_candidates_find_the_turn() -> None:
    room = _room()
    turned = _to_robot(room, np.array([0.0, 0.0, math.radians(-12.0)]))  # room turned by +12°
    best = rotation_candidates(room, turned, math.radians(20.0))[0]
    assert best == pytest.approx(math.radians(12.0), abs=math.radians(1.0))


@pytest.mark.parametrize("err", [(0.15, -0.1, 8.0), (-0.2, 0.05, -15.0), (0.0, 0.0, 0.0)])
def test_align_recovers_the_pose_from_a_wrong_guess(err: tuple[float, float, float]) -> None:
    cfg = ScanMatchConfig()
    truth = np.array([0.8, 0.3, 0.4])
    rng = np.random.default_rng(3)
    scan = _to_robot(_room(), truth) + rng.normal(0.0, 0.005, (8, 2, 2))
    guess = truth + np.array([err[0], err[1], math.radians(err[2])])
    found = align(scan, Reference(_room(), cfg.spacing_m), guess, cfg)
    assert found is not None
    assert np.hypot(*(found.pose[:2] - truth[:2])) < 0.02
    assert abs(math.remainder(found.pose[2] - truth[2], 2 * math.pi)) < math.radians(0.5)
    assert np.all(np.linalg.eigvalsh(found.cov) > 0.0)


def test_align_refuses_a_scan_that_does_not_overlap() -> None:
    cfg = ScanMatchConfig()
    elsewhere = _room() + np.array([40.0, 0.0])
    assert align(_room(), Reference(elsewhere, cfg.spacing_m), np.zeros(3), cfg) is None


def test_corridor_leaves_its_length_to_the_odometry() -> None:
    """Two parallel walls: the alignment says nothing along them; fused with the odometry the
    position along the corridor is the odometry's, across it the scan's."""
    cfg = ScanMatchConfig()
    corridor = np.array([[[-10.0, -1.0], [10.0, -1.0]], [[-10.0, 1.0], [10.0, 1.0]]])
    truth = np.array([0.0, 0.2, 0.0])
    found = align(_to_robot(corridor, truth), Reference(corridor, cfg.spacing_m),
                  np.array([0.3, 0.1, 0.02]), cfg)
    assert found is not None
    assert abs(found.pose[1] - 0.2) < 0.01
    sd = np.sqrt(np.diag(found.cov))
    assert sd[0] > 100.0 * sd[1]  # along the corridor: no information
    u, q, _ = fuse_motion(np.array([0.3, 0.1, 0.02]), np.diag([0.01, 0.01, 0.001]),
                          found.pose, found.cov)
    assert u[0] == pytest.approx(0.3, abs=0.01)
    assert u[1] == pytest.approx(0.2, abs=0.01)
    assert q[0, 0] <= 0.01
    assert q[1, 1] < 1e-3


def test_fuse_motion_is_the_information_weighted_mean() -> None:
    u, q, k = fuse_motion(np.array([1.0, 0.0, 0.1]), np.eye(3) * 0.04,
                          np.array([1.2, 0.2, 0.1 + 2 * math.pi]), np.eye(3) * 0.01)
    assert np.allclose(u, [1.16, 0.16, 0.1])  # weights 0.2 / 0.8, heading on the odometry's branch
    assert np.allclose(q, np.eye(3) * 0.008)
    assert np.allclose(k, np.eye(3) * 0.2)
