"""World transform of a line and its covariance (6.2) against finite differences and Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.mapping.fusion import kalman_merge, mahalanobis2, orthogonal_regression, regions
from sonard.mapping.transform import jacobian_to_world_wrt_pose, line_to_world

CASES = [
    (Line(1.2, 0.3), Pose2(0.5, -0.2, 0.4)),
    (Line(0.8, -2.5), Pose2(3.0, 1.0, -1.2)),
    (Line(0.3, 2.9), Pose2(-1.0, 2.0, 2.0)),
    (Line(2.0, 0.0), Pose2(-2.5, 0.1, 0.0)),  # flips to ρ ≥ 0 in the world
]


def _world(v: np.ndarray) -> np.ndarray:
    """(ρr, θr, X, Y, Φ) → (ρw, θw) with the world line normalised."""
    lw, _ = Line(float(v[0]), float(v[1])).to_world(Pose2(float(v[2]), float(v[3]), float(v[4])))
    return np.array([lw.rho, lw.theta])


@pytest.mark.parametrize(("line", "pose"), CASES)
def test_pose_jacobian_matches_finite_differences(line: Line, pose: Pose2) -> None:
    j = jacobian_to_world_wrt_pose(line, pose)
    v0 = np.array([line.rho, line.theta, pose.x, pose.y, pose.theta])
    f0 = _world(v0)
    h = 1e-6
    num = np.empty((2, 3))
    for k in range(3):
        v = v0.copy()
        v[2 + k] += h
        d = _world(v) - f0
        d[1] = wrap_angle(d[1])
        num[:, k] = d / h
    np.testing.assert_allclose(j, num, atol=1e-5)


@pytest.mark.parametrize(("line", "pose"), CASES)
def test_world_covariance_matches_monte_carlo(line: Line, pose: Pose2) -> None:
    rng = np.random.default_rng(7)
    cov_l = np.array([[4e-4, 5e-5], [5e-5, 9e-4]])
    cov_p = np.array([[1e-3, 2e-4, 1e-4], [2e-4, 2e-3, -3e-4], [1e-4, -3e-4, 4e-4]])
    lw, cov_w = line_to_world(line, cov_l, pose, cov_p)
    n = 100_000
    lv = rng.multivariate_normal([line.rho, line.theta], cov_l, n)
    pv = rng.multivariate_normal([pose.x, pose.y, pose.theta], cov_p, n)
    tw = lv[:, 1] + pv[:, 2]
    rw = lv[:, 0] + pv[:, 0] * np.cos(tw) + pv[:, 1] * np.sin(tw)
    # same orientation as the nominal world line (the sampled ρ keeps its sign branch)
    flip = np.cos(tw - lw.theta) < 0.0
    rw = np.where(flip, -rw, rw)
    tw = lw.theta + np.remainder(tw + np.where(flip, np.pi, 0.0) - lw.theta + np.pi,
                                 2 * np.pi) - np.pi
    mc = np.cov(np.vstack([rw, tw]))
    assert np.mean(rw) == pytest.approx(lw.rho, abs=3e-3)
    np.testing.assert_allclose(cov_w, mc, rtol=0.05, atol=2e-5)


def test_without_pose_covariance_only_the_line_jacobian() -> None:
    line, pose = Line(1.0, 0.2), Pose2(1.0, 2.0, 0.3)
    cov = np.diag([1e-4, 1e-4])
    _, a = line_to_world(line, cov, pose, None)
    _, b = line.to_world(pose, cov)
    assert b is not None
    np.testing.assert_allclose(a, b)


def test_kalman_merge_is_the_information_weighted_mean() -> None:
    p1, p2 = np.diag([1e-4, 4e-4]), np.diag([3e-4, 1e-4])
    u, p = kalman_merge(np.array([1.0, 0.1]), p1, np.array([1.1, 0.2]), p2)
    info = np.linalg.inv(p1) + np.linalg.inv(p2)
    assert p is not None
    np.testing.assert_allclose(p, np.linalg.inv(info), rtol=1e-12)
    ref = np.linalg.solve(info, np.linalg.inv(p1) @ [1.0, 0.1] + np.linalg.inv(p2) @ [1.1, 0.2])
    np.testing.assert_allclose(u, ref, rtol=1e-12)
    u0, p0 = kalman_merge(np.array([1.0, 0.1]), None, np.array([1.1, 0.2]), p2)
    assert p0 is None
    np.testing.assert_allclose(u0, [1.0, 0.1])


def test_kalman_merge_wraps_the_angle() -> None:
    u, _ = kalman_merge(np.array([1.0, math.pi - 0.01]), np.eye(2) * 1e-4,
                        np.array([1.0, -math.pi + 0.01]), np.eye(2) * 1e-4)
    assert abs(wrap_angle(float(u[1]) - math.pi)) < 1e-9


def test_mahalanobis_about_a_point_is_frame_free() -> None:
    c = np.diag([1e-4, 1e-4])
    a = Line(5.0, 0.0)  # x = 5
    b = Line(5.01, 0.0)
    at = np.array([5.0, 0.0])
    assert mahalanobis2(a.rho, a.theta, None, b.rho, b.theta, c, at) == pytest.approx(1.0)


def test_orthogonal_regression() -> None:
    pts = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    line, rmse = orthogonal_regression(pts)
    assert line.rho == pytest.approx(1.0)
    assert line.theta == pytest.approx(math.pi / 2)
    assert rmse == pytest.approx(0.0, abs=1e-12)


def test_regions_single_linkage_over_delaunay() -> None:
    ends = np.array([
        [[0.0, 0.0], [1.0, 0.0]], [[1.3, 0.0], [2.0, 0.0]],  # linked end to end (0.3 m)
        [[5.0, 5.0], [5.0, 6.0]],  # far away
        [[2.0, 0.2], [2.0, 1.0]],  # corner with the second
    ])
    lab = regions(ends, 0.5)
    assert lab[0] == lab[1] == lab[3]
    assert lab[2] != lab[0]
    assert len(set(regions(ends, 0.1))) == 4


def test_map_quality_scores_mapped_and_spurious_length() -> None:
    from sonard.mapping.quality import map_quality
    from sonard.maps import MapSegment

    truth = [MapSegment((0.0, 0.0), (4.0, 0.0)), MapSegment((4.0, 0.0), (4.0, 2.0))]
    built = [
        MapSegment((0.0, 0.02), (3.0, 0.02)),  # 3 m of the first wall, within 5 cm
        MapSegment((4.0, 0.0), (4.0, 1.0)),  # 1 m of the second
        MapSegment((1.0, 1.0), (2.0, 1.0)),  # 1 m spurious
        MapSegment((3.0, 0.0), (4.0, 0.1)),  # 5.7° off: spurious, maps nothing
    ]
    q = map_quality(built, truth)
    assert q.true_length_m == pytest.approx(6.0)
    assert q.mapped_length_m == pytest.approx(4.1, abs=0.03)  # 5 cm beyond the ends count
    assert q.spurious_length_m == pytest.approx(1.0 + math.hypot(1.0, 0.1), abs=0.02)
    assert q.mapped_share == pytest.approx(4.1 / 6.0, abs=0.01)
