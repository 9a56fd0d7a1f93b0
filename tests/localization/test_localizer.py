"""The localizer against synthetic walls: convergence, gating, lost detection, reset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.localization import LocalizationConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.localization import Localizer, TargetArrays, match_lines
from tests.localization._scene import observe, wall

# a corner: a wall along y = 2 (in front when facing +y) and one along x = 1.5
CORNER = [wall(0, (-3.0, 2.0), (3.0, 2.0)), wall(1, (1.5, -3.0), (1.5, 3.0))]
TRUE = Pose2(0.0, 0.0, 0.4)


def test_converges_from_wrong_initial_pose() -> None:
    cfg = LocalizationConfig(initial_pose=(0.25, -0.2, 0.4 + 0.12), initial_std=(0.3, 0.3, 0.2))
    loc = Localizer(cfg)
    rng = np.random.default_rng(3)
    odom = Pose2(5.0, 5.0, 1.0)  # standing still: the odometry pose never changes
    est = None
    for k in range(20):
        lines = [observe(t, TRUE, rng, 0.005, 0.005) for t in CORNER]
        est = loc.step(0.25 * k, odom, lines, CORNER)
        assert est.matched >= 1
    assert est is not None
    assert math.hypot(est.pose.x - TRUE.x, est.pose.y - TRUE.y) < 0.01
    assert abs(est.pose.theta - TRUE.theta) < math.radians(0.5)
    assert not est.lost
    sd = np.sqrt(np.diag(est.cov))
    assert np.all(sd < [0.02, 0.02, 0.01])
    # the error lies within the reported 3σ
    err = est.pose.as_array() - TRUE.as_array()
    assert np.all(np.abs(err) < 3 * sd + 1e-3)


def test_first_update_moves_towards_truth() -> None:
    cfg = LocalizationConfig(initial_pose=(0.2, -0.15, 0.45), initial_std=(0.3, 0.3, 0.2))
    loc = Localizer(cfg)
    rng = np.random.default_rng(4)
    before = math.hypot(0.2 - TRUE.x, -0.15 - TRUE.y)
    est = loc.step(0.0, None, [observe(t, TRUE, rng, 0.0, 0.0) for t in CORNER], CORNER)
    assert math.hypot(est.pose.x - TRUE.x, est.pose.y - TRUE.y) < 0.3 * before
    assert est.nis > 0.0


def test_wrong_match_is_gated_out() -> None:
    """A line 0.5 m off every target (a phantom) must not be matched or pull the pose."""
    cfg = LocalizationConfig(initial_pose=TRUE.as_array().tolist(), initial_std=(0.02, 0.02, 0.01))
    rng = np.random.default_rng(5)
    good = observe(CORNER[0], TRUE, rng, 0.0, 0.0)
    phantom = ExtractedLine(
        "psc", Line(good.line.rho + 0.5, good.line.theta), good.cov, good.p1, good.p2
    )
    p = np.diag(np.square(cfg.initial_std))
    ta = TargetArrays.from_targets(CORNER)
    assert match_lines([phantom], ta, TRUE, p, cfg) == []
    both = match_lines([phantom, good], ta, TRUE, p, cfg)
    assert [(m.line_index, m.target_index) for m in both] == [(1, 0)]

    loc = Localizer(cfg)
    est = loc.step(0.0, None, [phantom], CORNER)
    assert est.matched == 0
    assert est.pose == TRUE


def test_one_to_one_assignment_prefers_the_closer_line() -> None:
    cfg = LocalizationConfig(initial_pose=TRUE.as_array().tolist(), initial_std=(0.05, 0.05, 0.02))
    rng = np.random.default_rng(6)
    good = observe(CORNER[0], TRUE, rng, 0.0, 0.0)
    near = ExtractedLine(
        "tr", Line(good.line.rho + 0.03, good.line.theta), good.cov, good.p1, good.p2
    )
    p = np.diag(np.square(cfg.initial_std))
    out = match_lines([near, good], TargetArrays.from_targets(CORNER), TRUE, p, cfg)
    assert [(m.line_index, m.target_index) for m in out] == [(1, 0)]


def test_facing_side_and_range() -> None:
    """A wall behind the robot's line of sight side or out of range is not a candidate."""
    cfg = LocalizationConfig(max_range_m=3.0)
    rng = np.random.default_rng(7)
    p = np.diag([1e-4, 1e-4, 1e-4])
    front = wall(0, (-3.0, 2.0), (3.0, 2.0))
    seen = observe(front, TRUE, rng, 0.0, 0.0)
    # the robot believes it is on the other side of the wall: the normal flips by π
    beyond = Pose2(0.0, 2.3, 0.4)
    assert match_lines([seen], TargetArrays.from_targets([front]), beyond, p, cfg) == []
    far = wall(1, (-3.0, 6.0), (3.0, 6.0))
    seen_far = observe(far, TRUE, rng, 0.0, 0.0)
    assert match_lines([seen_far], TargetArrays.from_targets([far]), TRUE, p, cfg) == []
    # a segment far along the same line does not overlap the extracted one
    side = wall(2, (20.0, 2.0), (25.0, 2.0))
    cfg2 = LocalizationConfig(max_range_m=50.0)
    assert match_lines([seen], TargetArrays.from_targets([side]), TRUE, p, cfg2) == []


def test_odometry_only_follows_odometry() -> None:
    cfg = LocalizationConfig(initial_pose=(1.0, 1.0, 0.5))
    loc = Localizer(cfg)
    o0 = Pose2(10.0, -3.0, 2.0)
    step = Pose2(0.1, 0.01, 0.03)
    odom = o0
    loc.step(0.0, odom, [], [])
    est_pose = Pose2(1.0, 1.0, 0.5)
    covs = []
    for k in range(1, 30):
        odom = odom.compose(step)
        est_pose = est_pose.compose(step)
        est = loc.step(0.25 * k, odom, [], [])
        covs.append(np.trace(est.cov))
    assert np.allclose(est.pose.as_array(), est_pose.as_array(), atol=1e-9)
    assert all(b > a for a, b in zip(covs, covs[1:], strict=False))


def test_odometry_jump_is_not_motion() -> None:
    loc = Localizer(LocalizationConfig())
    loc.step(0.0, Pose2(0.0, 0.0, 0.0), [], [])
    est = loc.step(0.25, Pose2(50.0, 0.0, 0.0), [], [])
    assert est.pose == Pose2(0.0, 0.0, 0.0)


def test_lost_after_no_matches_and_recovery() -> None:
    # the flag itself (relocalise_when_lost would take over once lost: test_relocalise.py)
    cfg = LocalizationConfig(
        initial_pose=TRUE.as_array().tolist(), lost_after_s=1.0, relocalise_when_lost=False
    )
    loc = Localizer(cfg)
    rng = np.random.default_rng(8)
    good = [observe(t, TRUE, rng) for t in CORNER]
    # lines that match nothing (0.5 m off)
    bad = [
        ExtractedLine(g.method, Line(g.line.rho + 0.5, g.line.theta), g.cov, g.p1, g.p2)
        for g in good
    ]
    assert not loc.step(0.0, TRUE, good, CORNER).lost
    assert not loc.step(0.25, TRUE, bad, CORNER).lost
    assert not loc.step(1.0, TRUE, bad, CORNER).lost
    est = loc.step(1.25, TRUE, bad, CORNER)
    assert est.lost
    assert est.matched == 0
    est = loc.step(1.5, TRUE, [observe(t, TRUE, rng) for t in CORNER], CORNER)
    assert not est.lost
    assert est.matched == 2


def test_nothing_to_match_is_not_lost() -> None:
    """No lines or no targets (empty SLAM map, open space): dead reckoning, not lost."""
    loc = Localizer(LocalizationConfig(lost_after_s=1.0))
    rng = np.random.default_rng(9)
    lines = [observe(t, TRUE, rng) for t in CORNER]
    for k in range(20):
        assert not loc.step(
            0.25 * k, TRUE, [] if k % 2 else lines, [] if k % 2 == 0 else CORNER
        ).lost


def test_lost_when_innovation_stays_high() -> None:
    """Lines noisier than their covariance claims keep the NIS high: the pose is lost."""
    cfg = LocalizationConfig(
        initial_pose=TRUE.as_array().tolist(), lost_nis_per_dof=3.0, gate_chi2=500.0,
        relocalise_when_lost=False,
    )
    loc = Localizer(cfg)
    rng = np.random.default_rng(9)
    lost = []
    for k in range(40):
        lines = [observe(t, TRUE, rng, 0.01, 0.01) for t in CORNER]
        # claimed σ five times too small
        lines = [
            ExtractedLine(ln.method, ln.line, np.diag([0.002**2, 0.002**2]), ln.p1, ln.p2)
            for ln in lines
        ]
        lost.append(loc.step(0.25 * k, TRUE, lines, CORNER).lost)
    assert not lost[0]
    assert all(lost[-10:])
    # honest covariances: the smoothed NIS falls back and the pose is found again
    for k in range(40, 80):
        lines = [observe(t, TRUE, rng, 0.01, 0.01) for t in CORNER]
        est = loc.step(0.25 * k, TRUE, lines, CORNER)
    assert not est.lost


def test_reset_and_provider() -> None:
    cfg = LocalizationConfig()
    loc = Localizer(cfg, targets_provider=lambda: CORNER)
    loc.reset(Pose2(0.05, -0.05, 0.42), np.diag([0.01, 0.01, 0.004]))
    assert loc.pose == Pose2(0.05, -0.05, 0.42)
    rng = np.random.default_rng(10)
    est = loc.step(0.0, None, [observe(t, TRUE, rng, 0.002, 0.002) for t in CORNER])
    assert est.matched == 2
    with pytest.raises(ValueError, match="3×3"):
        loc.reset(TRUE, np.eye(2))


def test_slam_targets_with_covariance_weigh_less() -> None:
    """Uncertain (SLAM) targets pull the pose less than stationary prior-map targets."""
    start = (0.1, -0.1, 0.45)
    rng = np.random.default_rng(11)
    lines = [observe(t, TRUE, rng, 0.0, 0.0) for t in CORNER]
    uncertain = [wall(t.id, t.p1, t.p2, np.diag([0.05**2, 0.03**2])) for t in CORNER]
    moves = []
    for targets in (CORNER, uncertain):
        loc = Localizer(LocalizationConfig(initial_pose=start, initial_std=(0.2, 0.2, 0.1)))
        est = loc.step(0.0, None, lines, targets)
        assert est.matched == 2
        moves.append(math.hypot(est.pose.x - start[0], est.pose.y - start[1]))
    assert moves[1] < moves[0]


def test_pseudo_lines_are_not_matched() -> None:
    cfg = LocalizationConfig(initial_pose=TRUE.as_array().tolist())
    rng = np.random.default_rng(12)
    ln = observe(CORNER[0], TRUE, rng)
    pseudo = ExtractedLine("laser", ln.line, ln.cov, ln.p1, ln.p2, pseudo=True)
    assert Localizer(cfg).step(0.0, None, [pseudo], CORNER).matched == 0


@pytest.mark.parametrize(("slot", "limit_deg"), [(0.02, 0.3), (0.0, None)])
def test_motion_during_the_cycle_is_compensated(slot: float, limit_deg: float | None) -> None:
    """Turning on the spot: each line is measured when its sensor's group fires."""
    cfg = LocalizationConfig(initial_pose=TRUE.as_array().tolist(), firing_slot_s=slot)
    loc = Localizer(cfg)
    rng = np.random.default_rng(13)
    turn = 0.15  # rad per 0.25 s cycle
    truth, odom = TRUE, Pose2(0.0, 0.0, 0.0)
    errs = []
    for k in range(30):
        lines = []
        for target, sensor in zip(CORNER, (5, 14), strict=True):  # groups 5 and 6
            tau = (sensor % 8) * 0.02
            at = truth.compose(Pose2(0.0, 0.0, turn * tau / 0.25))
            ln = observe(target, at, rng, 0.002, 0.002)
            lines.append(
                ExtractedLine(ln.method, ln.line, ln.cov, ln.p1, ln.p2, ((sensor, sensor),))
            )
        est = loc.step(0.25 * k, odom, lines, CORNER)
        errs.append(abs(wrap_angle(est.pose.theta - truth.theta)))
        truth = truth.compose(Pose2(0.0, 0.0, turn))
        odom = odom.compose(Pose2(0.0, 0.0, turn))
    worst = math.degrees(max(errs[5:]))
    if limit_deg is not None:
        assert worst < limit_deg
    else:  # uncompensated, the heading is biased by about half a group delay
        assert worst > 1.0
