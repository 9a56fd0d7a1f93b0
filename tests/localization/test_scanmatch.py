"""Scan-to-local-map alignment of laser lines (sonard.localization.scanmatch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.localization import LocalizationConfig, ScanMatchConfig
from sonard.config.mapping import MappingConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, Segment
from sonard.geometry.pose import Pose2
from sonard.localization.scanmatch import (
    Reference,
    align,
    fuse_motion,
    rotation_candidates,
    sample_segments,
)
from sonard.localization.slam import CoupledSlam
from sonard.maps.model import LineMap, MapSegment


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


# --------------------------------------------------------------------------- the lost test


def _laser(world: np.ndarray, pose: Pose2, rng: np.random.Generator, sigma_rho: float,
           sigma_theta: float) -> list[ExtractedLine]:
    """The world segments ``world`` (n, 2, 2) as laser lines seen from ``pose``: each line
    off by N(0, σ) in ρ and θ (a real wall's disagreement from scan to scan), its claimed
    covariance that of the point model (σρ 1 mm, σθ 0.01°: far too small, as on the real
    logs; docs/real-data.md)."""
    out = []
    for p1, p2 in world:
        seg = Segment.from_points(tuple(p1), tuple(p2)).transformed(pose.inverse())
        line = Line.normalized(seg.line.rho + rng.normal(0.0, sigma_rho),
                               seg.line.theta + rng.normal(0.0, sigma_theta))
        s = Segment.on_line(line, seg.p1, seg.p2)
        out.append(ExtractedLine("laser", line, np.diag([1e-6, 3e-8]), s.p1, s.p2))
    return out


def _outdated_map_run(**loc: object) -> tuple[list[bool], list[int]]:
    """Lost flags and matches of SLAM continuing a map whose corridor walls are 0.3 m off
    (the walls y = ±1.3 were mapped, the corridor is ±1.0 wide, with door frames every 3 m
    that the map does not have): 0.5 m per scan, 2 s apart; every scan aligns with the last
    ones, no line passes a target's gate."""
    cfg = LocalizationConfig(odom_calibration=False, lost_after_s=1.5, **loc)  # type: ignore[arg-type]
    old = LineMap(tuple(MapSegment(p1=(-2.0, y), p2=(12.0, y), cov=((1e-4, 0.0), (0.0, 1e-6)),
                                   observations=5, source="laser") for y in (-1.3, 1.3)))
    slam = CoupledSlam.from_line_map(old, cfg, MappingConfig())
    rng = np.random.default_rng(4)
    lost, matched = [], []
    for k in range(10):
        pose = Pose2(0.5 * k, 0.0, 0.0)
        view = [[[pose.x - 6.0, y], [pose.x + 6.0, y]] for y in (-1.0, 1.0)]
        view += [[[d, 1.0], [d, 1.3]] for d in range(-1, 11, 3) if abs(d - pose.x) < 5.0]
        est = slam.step(2.0 * k, pose, _laser(np.array(view), pose, rng, 0.0005, 0.0001))
        lost.append(est.lost)
        matched.append(est.matched)
    return lost, matched


def test_an_unmatched_scan_aligned_drive_is_not_lost() -> None:
    """SLAM on an outdated map: lines and targets but no match while every scan aligns with
    the last ones. The pose is held by the measured motion: not lost, and the walls as they
    are now are mapped (then matched). With a bound on the σ grown since the last match that
    the drive exceeds, the clock runs: lost after ``lost_after_s`` (one scan), and a lost pose
    maps nothing, so it stays lost."""
    lost, matched = _outdated_map_run()
    assert matched[0] == 0
    assert not any(lost)
    assert all(m > 0 for m in matched[4:])  # the corridor's walls mapped from the held pose
    lost, matched = _outdated_map_run(lost_held_position_sigma_m=0.001)
    assert not lost[0]
    assert all(lost[2:])
    assert not any(matched)


def test_a_kidnapped_laser_robot_is_lost() -> None:
    """SLAM in the room, then the robot is carried 4 m and turned (the odometry does not
    move): the scan does not align with the last ones and its lines fit no target: lost
    after ``lost_after_s`` — also while the next scans align with the first one seen there
    (an alignment after a refused one may be to the place the robot was carried to) — and a
    lost pose maps nothing, so the room it was carried to never matches."""
    cfg = LocalizationConfig(odom_calibration=False, lost_after_s=1.5)
    slam = CoupledSlam(cfg, MappingConfig())
    rng = np.random.default_rng(5)
    room = _room()
    t = 0.0
    for k in range(8):
        pose = Pose2(0.1 * k, 0.05 * k, 0.02 * k)
        assert not slam.step(t, pose, _laser(room, pose, rng, 0.002, 0.001)).lost
        t += 1.0
    assert slam.active_count >= 4
    odom = Pose2(0.7, 0.35, 0.14)  # the wheels stand while the robot is carried
    carried = Pose2(4.0, 2.5, 0.14 + math.radians(70.0))
    elsewhere = _room() + np.array([6.0, 5.0])  # a room the map does not have
    lost = []
    for _ in range(8):
        lost.append(slam.step(t, odom, _laser(elsewhere, carried, rng, 0.002, 0.001)).lost)
        t += 1.0
    assert not lost[0]
    assert all(lost[2:])
