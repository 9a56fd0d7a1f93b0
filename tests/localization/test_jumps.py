"""Odometry jumps (issue #14): standing scans with large, badly known motions between them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.localization import LocalizationConfig
from sonard.config.model import SonardConfig
from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2
from sonard.localization import Localizer
from sonard.pipeline import CycleProcessor
from sonard.sim.jumps import jump_locations, jump_scenario
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator
from tests.localization._scene import observe, wall

STOPS = 17
CYCLES_PER_STOP = 2


def _jump_run(seed: int, heading_deg_per_m: float) -> tuple[float, float]:
    """Position and heading RMS of the pipeline against the office map over 17 stops, two
    cycles each, moved 0.3–0.5 m and up to 20° between stops with a drifting odometry."""
    base = SonardConfig()
    sim = base.sim.model_copy(update={
        "odom_trans_scale": 0.05, "odom_rot_scale": 0.01,
        "odom_heading_bias_rad_per_m": math.radians(heading_deg_per_m),
        "cycles_per_location": CYCLES_PER_STOP, "path": "locations",
    })
    cfg = base.model_copy(update={"sim": sim})
    sc = jump_scenario(load_scenario("office"), STOPS, seed)
    simulator = Simulator(cfg, sc, seed=seed, path="locations")
    proc = CycleProcessor(cfg, sc.map, build_map=False)
    pos, th = [], []
    for k in range(STOPS * CYCLES_PER_STOP):
        c = simulator.cycle(k)
        est = proc.process(c.cycle).estimate
        assert est is not None
        pos.append(math.hypot(est.pose.x - c.truth.x, est.pose.y - c.truth.y))
        th.append(wrap_angle(est.pose.theta - c.truth.theta))
    rms_th = float(np.sqrt(np.mean(np.square(th))))
    return float(np.sqrt(np.mean(np.square(pos)))), math.degrees(rms_th)


def test_jump_locations_are_the_issue_motions() -> None:
    sc = load_scenario("office")
    stops = jump_locations(sc.map, sc.start, STOPS, seed=4)
    assert len(stops) == STOPS
    for a, b in zip(stops, stops[1:], strict=False):
        assert 0.3 - 1e-9 <= math.hypot(b.x - a.x, b.y - a.y) <= 0.5 + 1e-9
        assert abs(wrap_angle(b.theta - a.theta)) <= math.radians(20.0) + 1e-9


@pytest.mark.parametrize(("seed", "drift"), [(0, 3.0), (3, -3.0), (5, 3.0)])
def test_pose_survives_odometry_jumps(seed: int, drift: float) -> None:
    """Issue #14: heading ≤ 1.5° RMS and position ≤ 1 cm RMS (it was 2.8° / 2.2 cm: the
    jump was taken for a velocity and the lines deskewed with it)."""
    rms_pos, rms_deg = _jump_run(seed, drift)
    assert rms_deg <= 1.5
    assert rms_pos <= 0.01


def test_a_jump_is_not_a_velocity() -> None:
    """Lines after a jump are not deskewed by the jump (the robot stood during the cycle)."""
    from sonard.config.sensors import SensorsConfig

    ring = SensorsConfig().ring()
    loc = Localizer(LocalizationConfig(), ring=ring)
    target = wall(0, (2.0, -3.0), (2.0, 3.0))
    rng = np.random.default_rng(1)
    loc.step(0.0, Pose2(0.0, 0.0, 0.0), [], [target])
    ln = observe(target, Pose2(0.0, 0.0, 0.0), rng, 0.0, 0.0)
    ln = type(ln)("tr", ln.line, ln.cov, ln.p1, ln.p2, paths=((0, 0), (1, 1), (23, 23)))
    loc.step(0.25, Pose2(0.45, 0.0, 0.3), [ln], [target])  # 1.8 m/s: a jump
    assert loc.deskewed([ln])[0].line == ln.line
    slow = Localizer(LocalizationConfig(), ring=ring)
    slow.step(0.0, Pose2(0.0, 0.0, 0.0), [], [target])
    slow.step(0.25, Pose2(0.05, 0.0, 0.0), [ln], [target])  # 0.2 m/s: driving
    assert slow.deskewed([ln])[0].line != ln.line


def test_lines_are_gated_again_after_a_jump() -> None:
    """A jump whose odometry is 4σ off along x: the wall ahead fails its gate at the
    predicted pose, the oblique wall passes; after the update with it the wall ahead is
    gated again at the corrected pose, matches and removes the error."""
    ahead = wall(0, (1.0, -2.0), (1.0, 2.0))  # normal along x
    oblique = wall(1, (2.0, -1.0), (-1.0, 2.0))  # normal at 45°
    targets = [ahead, oblique]
    cfg = LocalizationConfig(odom_calibration=False, initial_std=(0.001, 0.001, 0.001))
    loc = Localizer(cfg)
    rng = np.random.default_rng(2)
    loc.reset(Pose2(-0.5, 0.0, 0.0))
    loc.step(0.0, Pose2(-0.5, 0.0, 0.0), [], targets)
    # odometry says 0.5 m, the robot moved 0.5 m + 4σ (σ of a 0.5 m jump: 5 %/√m → 3.5 cm)
    sigma = math.sqrt(0.05**2 * 0.5 + 0.001**2)
    truth = Pose2(4.0 * sigma, 0.0, 0.0)
    lines = [observe(t, truth, rng, 0.0, 0.0) for t in targets]
    est = loc.step(0.25, Pose2(0.0, 0.0, 0.0), lines, targets)
    assert est.matched == 2
    assert {m.target_index for m in loc.last_matches} == {0, 1}
    assert abs(est.pose.x - truth.x) < 0.005
