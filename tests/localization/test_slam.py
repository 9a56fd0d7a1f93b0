"""Coupled SLAM (5.51–5.52): Jacobians, the full-state update, loop closing, calibration,
fusion of same-wall targets, phantoms, reset and numerical health."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sonard.config.localization import LocalizationConfig
from sonard.config.mapping import MappingConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, Segment, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.localization.ekf import PoseEKF
from sonard.localization.slam import (
    CoupledSlam,
    target_jacobian,
    world_line_jacobians,
)
from sonard.maps.mapfile import load_map, write_map
from tests.localization._scene import observe, wall

EPS = 1e-6


def _slam(calibrate: bool = False, **loc: object) -> CoupledSlam:
    cfg = LocalizationConfig(odom_calibration=calibrate, **loc)  # type: ignore[arg-type]
    s = CoupledSlam(cfg, MappingConfig())
    s.reset(Pose2(0.0, 0.0, 0.0))
    return s


def _line_diff(a: Line, b: Line) -> np.ndarray:
    return np.array([a.rho - b.rho, wrap_angle(a.theta - b.theta)])


def _seen(p1: tuple[float, float], p2: tuple[float, float], pose: Pose2) -> ExtractedLine:
    """The world segment p1–p2, seen exactly from ``pose`` (robot frame, σ = 1 cm)."""
    seg = Segment.from_points(p1, p2).transformed(pose.inverse())
    return ExtractedLine("tr", seg.line, np.diag([1e-4, 1e-4]), seg.p1, seg.p2)


def _piece(y: float, x1: float, x2: float, pose: Pose2) -> ExtractedLine:
    """The stretch x1…x2 of the wall y = const, seen exactly from ``pose``."""
    return _seen((x1, y), (x2, y), pose)


def _wall_x(lines: list, x: float) -> float:
    """The map line nearest to the vertical wall x = const, as its x."""
    vertical = [m for m in lines if abs(math.cos(m.theta)) > 0.99]
    best = min(vertical, key=lambda m: abs(abs(m.rho) - abs(x)))
    return float(best.rho * math.copysign(1.0, math.cos(best.theta)))


# --------------------------------------------------------------------------- Jacobians


@pytest.mark.parametrize("seed", range(5))
def test_target_jacobian_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(50):
        angle = float(rng.uniform(-math.pi, math.pi))
        target = Line.normalized(float(rng.uniform(0.1, 4.0)), angle)
        at = Pose2(*rng.uniform(-3.0, 3.0, 2), float(rng.uniform(-math.pi, math.pi)))
        base, _ = target.to_robot(at)
        if base.rho < 1e-3:
            continue  # the sign of the prediction flips there
        j = target_jacobian(target, at)
        for col, d in enumerate(np.eye(2) * EPS):
            moved, _ = Line(target.rho + d[0], target.theta + d[1]).to_robot(at)
            num = _line_diff(moved, base) / EPS
            np.testing.assert_allclose(j[:, col], num, atol=1e-5)


@pytest.mark.parametrize("seed", range(5))
def test_world_line_jacobians_match_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    for _ in range(50):
        angle = float(rng.uniform(-math.pi, math.pi))
        line_r = Line.normalized(float(rng.uniform(0.1, 3.0)), angle)
        at = Pose2(*rng.uniform(-3.0, 3.0, 2), float(rng.uniform(-math.pi, math.pi)))
        line_w, g_pose, g_line = world_line_jacobians(line_r, at)
        if line_w.rho < 1e-3:
            continue
        for col, d in enumerate(np.eye(3) * EPS):
            moved, _ = line_r.to_world(Pose2(at.x + d[0], at.y + d[1], at.theta + d[2]))
            np.testing.assert_allclose(g_pose[:, col], _line_diff(moved, line_w) / EPS,
                                       atol=1e-5)
        for col, d in enumerate(np.eye(2) * EPS):
            moved, _ = Line(line_r.rho + d[0], line_r.theta + d[1]).to_world(at)
            np.testing.assert_allclose(g_line[:, col], _line_diff(moved, line_w) / EPS,
                                       atol=1e-5)


# --------------------------------------------------------------------------- the filter


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return a @ a.T + n * np.eye(n) * 0.1


def test_prediction_moves_only_the_leading_states() -> None:
    """Prediction of the pose block: the targets after it are stationary (5.51)."""
    rng = np.random.default_rng(7)
    n = 9
    p = _random_spd(rng, n)
    x = rng.normal(size=n)
    ekf = PoseEKF(x, p)
    f = np.eye(3) + rng.normal(scale=0.1, size=(3, 3))
    q = np.diag([0.01, 0.02, 0.003])
    x_pred = x[:3] + 0.1
    ekf.predict(x_pred, f, q)
    np.testing.assert_allclose(ekf.x[3:], x[3:])
    np.testing.assert_allclose(ekf.p[:3, :3], f @ p[:3, :3] @ f.T + q, atol=1e-12)
    np.testing.assert_allclose(ekf.p[:3, 3:], f @ p[:3, 3:], atol=1e-12)
    np.testing.assert_allclose(ekf.p[3:, 3:], p[3:, 3:], atol=1e-12)  # targets stationary


def test_expanded_joseph_update_equals_the_joseph_form() -> None:
    """The O(n²m) update of a large state equals (I − WH) P (I − WH)ᵀ + W R Wᵀ."""
    rng = np.random.default_rng(8)
    n, m = 11, 4
    p = _random_spd(rng, n)
    x = rng.normal(size=n)
    x[2] = 0.3
    h = rng.normal(size=(m, n))
    r = _random_spd(rng, m) * 0.1
    z, zp = rng.normal(size=m), rng.normal(size=m)
    ekf = PoseEKF(x, p)
    res = ekf.update(z, zp, h, r)
    w = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
    i_wh = np.eye(n) - w @ h
    np.testing.assert_allclose(res.gain, w, atol=1e-10)
    np.testing.assert_allclose(ekf.p, i_wh @ p @ i_wh.T + w @ r @ w.T, atol=1e-9)
    x_new = x + w @ (z - zp)
    x_new[2] = wrap_angle(float(x_new[2]))
    np.testing.assert_allclose(ekf.x, x_new, atol=1e-10)


# --------------------------------------------------------------------------- behaviour

NORTH = wall(0, (-2.0, 1.0), (6.0, 1.0))
WEST = wall(1, (-1.0, -2.0), (-1.0, 2.0))
EAST = wall(2, (4.0, -2.0), (4.0, 2.0))


def test_new_walls_become_targets_after_promote_observations() -> None:
    slam = _slam()
    rng = np.random.default_rng(1)
    odom = Pose2(0.0, 0.0, 0.0)
    need = slam.mapping.promote_observations
    for k in range(need):
        assert len(slam) == 0
        slam.step(0.25 * k, odom, [observe(w, Pose2(0, 0, 0), rng, 0.003, 0.003)
                                   for w in (NORTH, WEST)])
    assert len(slam) == 2
    assert slam.state_size == 3 + 2 * 2
    built = slam.to_line_map()
    assert len(built.segments) == 2
    for seg in built.segments:
        assert seg.cov is not None
        assert seg.observations == need


def test_closing_the_loop_moves_a_wall_mapped_from_a_drifted_pose() -> None:
    """The east wall is mapped after a wheel slip; seeing the west wall again corrects both
    the pose and, through their correlation, the east wall (the decoupled map cannot)."""
    slam = _slam(trans_noise_frac=0.1)
    rng = np.random.default_rng(2)
    t, truth, odom = 0.0, Pose2(0.0, 0.0, 0.0), Pose2(0.0, 0.0, 0.0)

    def cycle(walls: tuple) -> None:
        nonlocal t
        slam.step(t, odom, [observe(w, truth, rng, 0.002, 0.002) for w in walls])
        t += 0.25

    for _ in range(4):
        cycle((NORTH, WEST))
    for _ in range(12):  # east along the north wall: x unobservable; the odometry slips
        truth = Pose2(truth.x + 0.25, 0.0, 0.0)
        odom = Pose2(odom.x + 0.25 + 0.0125, 0.0, 0.0)  # +5 %: 0.15 m after 3 m
        cycle((NORTH,))
    for _ in range(4):
        cycle((NORTH, EAST))
    east_before = _wall_x(slam.map_lines(), 4.0)
    assert east_before - 4.0 > 0.08  # placed from the drifted pose
    for _ in range(12):  # back west, the odometry now exact; halfway both walls are seen
        truth = Pose2(truth.x - 0.25, 0.0, 0.0)
        odom = Pose2(odom.x - 0.25, 0.0, 0.0)
        cycle((NORTH, EAST) if truth.x > 2.0 else (NORTH, EAST, WEST) if truth.x > 1.4
              else (NORTH, WEST))
    for _ in range(4):
        cycle((NORTH, WEST))
    assert abs(slam.pose.x - truth.x) < 0.02
    east_after = _wall_x(slam.map_lines(), 4.0)
    assert abs(east_after - 4.0) < 0.02


def test_calibration_learns_the_odometry_scale() -> None:
    """Driving between two walls seen at once makes the scale observable: odometry 8 % long."""
    slam = _slam(calibrate=True)
    rng = np.random.default_rng(3)
    t, truth, odom = 0.0, Pose2(0.0, 0.0, 0.0), Pose2(0.0, 0.0, 0.0)
    walls = (NORTH, WEST, EAST)
    slam.step(t, odom, [observe(w, truth, rng, 0.003, 0.002) for w in walls])
    for leg in range(6):
        step = 0.2 if leg % 2 == 0 else -0.2
        for _ in range(10):
            truth = Pose2(truth.x + step, 0.0, 0.0)
            odom = Pose2(odom.x + 1.08 * step, 0.0, 0.0)
            slam.step(t, odom, [observe(w, truth, rng, 0.003, 0.002) for w in walls])
            t += 0.25
    s, r, b = slam.calibration
    assert s == pytest.approx(1.0 / 1.08 - 1.0, abs=0.01)
    assert abs(b) < 0.02
    assert abs(r) < 0.05
    assert abs(slam.pose.x - truth.x) < 0.02


def test_two_targets_on_one_wall_are_fused() -> None:
    slam = _slam()
    at = Pose2(0.0, 0.0, 0.0)
    t = 0.0
    for x1, x2 in ((0.0, 1.0), (1.5, 2.5)):  # 0.5 m apart: neither matched nor similar
        for _ in range(slam.mapping.promote_observations):
            slam.step(t, at, [_piece(1.0, x1, x2, at)])
            t += 0.25
    assert len(slam) == 2
    for _ in range(2):  # bridges the gap; twice, as one stray end does not stretch a target
        slam.step(t, at, [_piece(1.0, 0.8, 1.7, at)])
        t += 0.25
    slam.consolidate(t)
    assert len(slam) == 1
    (m,) = slam.map_lines()
    assert m.rho == pytest.approx(1.0, abs=1e-3)
    xs = sorted((m.p1[0], m.p2[0]))
    assert xs[0] == pytest.approx(0.0, abs=0.02)
    assert xs[1] == pytest.approx(2.5, abs=0.02)
    assert slam.state_size == 3 + 2


def test_a_doorway_is_not_bridged() -> None:
    """Two pieces of one wall line 0.9 m apart stay two targets, even when the pose is
    uncertain enough for the matching to accept the far piece as the near target."""
    slam = _slam()
    at = Pose2(0.0, 0.0, 0.0)
    t = 0.0
    for _ in range(slam.mapping.promote_observations):
        slam.step(t, at, [_piece(1.0, -1.0, 0.5, at)])
        t += 0.25
    # the pose becomes uncertain along the wall (a relocalisation): the matching margin now
    # exceeds the 0.9 m gap, so the far piece also passes as the near target
    slam.reset(at, np.diag([0.3**2, 0.01**2, 0.005**2]))
    for _ in range(8):
        slam.step(t, at, [_piece(1.0, 1.4, 2.4, at)])
        t += 0.25
    slam.consolidate(t)
    spans = sorted(sorted((m.p1[0], m.p2[0])) for m in slam.map_lines())
    assert len(spans) == 2, spans
    assert spans[0][1] == pytest.approx(0.5, abs=0.05)
    assert spans[1][0] == pytest.approx(1.4, abs=0.05)


def test_a_corner_phantom_does_not_become_a_target() -> None:
    slam = _slam()
    at = Pose2(0.0, 0.0, 0.0)
    north = _piece(1.0, -1.0, 1.5, at)
    east = _seen((1.5, -1.0), (1.5, 1.0), at)
    # the phantom: a short line through the corner (1.5, 1.0), 45° to both walls
    c, d = np.array([1.5, 1.0]), np.array([1.0, -1.0]) / math.sqrt(2.0)
    phantom = _seen(tuple(c - 0.15 * d), tuple(c + 0.15 * d), at)
    for k in range(3 * slam.mapping.promote_observations):
        slam.step(0.25 * k, at, [north, east] if k < 3 else [north, east, phantom])
    assert len(slam) == 2
    assert all(m.length > 1.0 for m in slam.map_lines())


@pytest.mark.parametrize("flag", ["second_echo", "refit"])
def test_a_second_echo_or_refit_line_never_starts_a_target(flag: str) -> None:
    """A line of TR's second-echo pass or a refit line (ExtractedLine.seeds_map) seen in
    every cycle never becomes a target; along a target it still updates it (docs/mapping.md,
    "Lines that start no target": 7bb712e's second-echo lines took the SLAM tour's spurious
    share 0.040 -> 0.126)."""
    slam = _slam()
    at = Pose2(0.0, 0.0, 0.0)
    north = _piece(1.0, -1.0, 1.5, at)
    ghost = replace(_seen((1.5, -1.0), (1.5, 1.0), at), **{flag: True})
    for k in range(3 * slam.mapping.promote_observations):
        slam.step(0.25 * k, at, [north, ghost])
    assert len(slam) == 1
    [m] = slam.map_lines()
    assert abs(math.sin(m.theta)) > 0.99  # the wall y = 1
    seen = m.observations
    slam.step(10.0, at, [replace(north, **{flag: True})])
    assert slam.map_lines()[0].observations == seen + 1


def test_a_line_behind_a_mapped_wall_does_not_become_a_target() -> None:
    """A concave corner's phantom whose line runs on behind one of its walls, the other wall
    not mapped (the office tour's alcove corner): sound does not pass through the mapped
    wall, so it starts no target (landmarks.corners.seen_through_wall)."""
    slam = _slam()
    at = Pose2(0.0, 0.0, 0.0)
    north = _piece(1.0, -1.0, 1.5, at)
    # 45° to the wall y = 1, from its corner at (1.2, 1.0) to 0.1 m behind it
    behind = _seen((1.2, 1.0), (1.1, 1.1), at)
    # the same line in front of the wall (0.1 m before it): a real short wall
    front = _seen((-0.4, 0.9), (-0.5, 0.8), at)
    for k in range(3 * slam.mapping.promote_observations):
        slam.step(0.25 * k, at, [north] if k < 3 else [north, behind, front])
    ends = sorted(round(float(np.mean([m.p1[0], m.p2[0]])), 2) for m in slam.map_lines())
    assert len(slam) == 2, ends
    assert ends[0] == pytest.approx(-0.45, abs=0.02)  # the one in front


def test_a_line_without_a_usable_covariance_does_not_become_a_target() -> None:
    slam = _slam()
    at = Pose2(0.0, 0.0, 0.0)
    good = _piece(1.0, -1.0, 1.0, at)
    bad = replace(_seen((1.5, -1.0), (1.5, 1.0), at), cov=np.diag([-1e-4, 1e-4]))
    for k in range(3 * slam.mapping.promote_observations):
        slam.step(0.25 * k, at, [good, bad])
    assert len(slam) == 1
    assert abs(math.sin(slam.map_lines()[0].theta)) > 0.99  # the wall y = 1


def test_the_start_pose_defines_the_map_frame() -> None:
    """Without targets the pose has no uncertainty relative to the map it starts."""
    slam = CoupledSlam(LocalizationConfig(initial_pose=(1.0, 2.0, 0.5)), MappingConfig())
    assert slam.pose == Pose2(1.0, 2.0, 0.5)
    assert float(np.abs(slam.cov).max()) < 1e-9


def test_reset_keeps_the_map_uncorrelated_with_the_new_pose() -> None:
    slam = _slam(calibrate=True)
    rng = np.random.default_rng(4)
    for k in range(4):
        slam.step(0.25 * k, Pose2(0, 0, 0), [observe(w, Pose2(0, 0, 0), rng, 0.003, 0.003)
                                            for w in (NORTH, WEST)])
    lines_before = [(m.rho, m.theta) for m in slam.map_lines()]
    slam.reset(Pose2(0.5, 0.2, 0.1))
    assert slam.pose == Pose2(0.5, 0.2, 0.1)
    assert [(m.rho, m.theta) for m in slam.map_lines()] == lines_before
    np.testing.assert_allclose(slam.cov, np.diag(np.square(slam.cfg.initial_std)))
    p = slam._ekf.p
    assert np.all(p[:3, 3:] == 0.0)
    assert len(slam.calibration) == 3


def test_map_round_trips_through_the_map_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    slam = _slam()
    rng = np.random.default_rng(5)
    for k in range(4):
        slam.step(0.25 * k, Pose2(0, 0, 0), [observe(w, Pose2(0, 0, 0), rng, 0.003, 0.003)
                                            for w in (NORTH, WEST)])
    built = slam.to_line_map()
    path = tmp_path / "m.json"
    write_map(path, built)
    back = load_map(path)
    assert len(back.segments) == 2
    for a, b in zip(built.segments, back.segments, strict=True):
        assert a.p1 == pytest.approx(b.p1)
        assert a.p2 == pytest.approx(b.p2)
        assert b.cov is not None
        assert b.observations == a.observations


def test_covariance_stays_spd_over_random_steps() -> None:
    """2,000 random motions with noisy, missing and wrong lines and a few resets."""
    slam = _slam(calibrate=True)
    rng = np.random.default_rng(2027)
    walls = [NORTH, WEST, EAST, wall(3, (-2.0, -1.5), (6.0, -1.5))]
    truth, odom, t = Pose2(0.0, 0.0, 0.0), Pose2(0.0, 0.0, 0.0), 0.0
    for k in range(2000):
        step = Pose2(float(rng.uniform(-0.1, 0.15)), float(rng.uniform(-0.05, 0.05)),
                     float(rng.uniform(-0.3, 0.3)))
        nxt = truth.compose(step)
        if -0.8 < nxt.x < 3.8 and -1.3 < nxt.y < 0.8:
            truth = nxt
            odom = odom.compose(Pose2(step.x * 1.03, step.y * 1.03, step.theta + 0.01))
        seen = [w for w in walls if rng.random() < 0.7]
        lines = [observe(w, truth, rng, 0.01, 0.01) for w in seen]
        if rng.random() < 0.1:  # a phantom
            lines.append(ExtractedLine("tr", Line.normalized(float(rng.uniform(0.3, 2.0)),
                                                             float(rng.uniform(-3, 3))),
                                       np.diag([1e-3, 1e-3]), (0.5, -0.2), (0.5, 0.2)))
        est = slam.step(t, odom, lines)
        assert est.pose == slam.pose  # also after a fusion that moved it (consolidate)
        t += 0.25
        if k % 500 == 499:
            slam.reset(truth)
        if k % 50 == 0:
            p = slam._ekf.p
            np.testing.assert_allclose(p, p.T, atol=1e-12)
            assert float(np.linalg.eigvalsh(p).min()) > 0.0
    assert 4 <= len(slam) <= 12
    assert math.hypot(slam.pose.x - truth.x, slam.pose.y - truth.y) < 0.1


def _run_rooms(slam: CoupledSlam, steps: int, seed: int) -> None:
    """A walk past many walls, several of them confirmed in the same cycle."""
    rng = np.random.default_rng(seed)
    walls = [wall(k, (-2.0 + 1.5 * k, 1.0 + 0.1 * k), (-1.0 + 1.5 * k, 1.0 + 0.1 * k))
             for k in range(8)] + [NORTH, WEST, EAST]
    truth = odom = Pose2(0.0, 0.0, 0.0)
    for k in range(steps):
        step = Pose2(0.08, float(rng.uniform(-0.01, 0.01)), float(rng.uniform(-0.02, 0.02)))
        truth = truth.compose(step)
        odom = odom.compose(Pose2(step.x * 1.02, step.y, step.theta + 0.003))
        lines = [observe(w, truth, rng, 0.005, 0.005) for w in walls]
        slam.step(0.25 * k, odom, lines)


@pytest.mark.parametrize("seed", [3, 4])
def test_new_targets_checked_once_per_pass_give_the_same_state(seed: int) -> None:
    """The covariance check after the whole pass instead of after each new target (a leading
    block of a positive definite P is positive definite) changes nothing, to the bit."""
    a, b = _slam(calibrate=True), _slam(calibrate=True)
    b.defer_target_checks = False
    _run_rooms(a, 40, seed)
    _run_rooms(b, 40, seed)
    assert len(a) == len(b) >= 6
    np.testing.assert_array_equal(a._ekf.x, b._ekf.x)
    np.testing.assert_array_equal(a._ekf.p, b._ekf.p)
    assert [m.id for m in a._marks] == [m.id for m in b._marks]


def test_a_pass_whose_check_fails_is_undone_and_run_again(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """When the augmented covariance is not kept as it is, the pass is run again with the
    check after each new target: the same state as that way from the start."""
    import sonard.localization.slam as slam_module

    reruns = []
    original = CoupledSlam._explore_pass

    def counted(self, *args, defer):  # type: ignore[no-untyped-def]
        if not defer:
            reruns.append(1)
        return original(self, *args, defer=defer)

    a, b = _slam(), _slam()
    b.defer_target_checks = False
    monkeypatch.setattr(CoupledSlam, "_explore_pass", counted)
    monkeypatch.setattr(slam_module.np, "array_equal", lambda x, y: False)
    _run_rooms(a, 30, 5)
    monkeypatch.undo()
    _run_rooms(b, 30, 5)
    assert reruns  # the fallback ran
    np.testing.assert_array_equal(a._ekf.x, b._ekf.x)
    np.testing.assert_array_equal(a._ekf.p, b._ekf.p)
