"""Lines measured while the robot moves through one cycle's firing groups."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from sonard.config.localization import LocalizationConfig
from sonard.config.model import SonardConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.localization import Localizer
from sonard.localization.matching import jointly_compatible, match_lines
from sonard.localization.measurement import TargetArrays
from sonard.localization.motion import deskew, rotated
from tests.localization._scene import observe, wall


def skewed_line(true: Line, origins: np.ndarray, taus: np.ndarray, v: np.ndarray) -> ExtractedLine:
    """The common tangent (least squares) of the circles measured at the firing times."""
    n = np.array([math.cos(true.theta), math.sin(true.theta)])
    r = true.rho - origins @ n - (n @ v) * taus

    def res(q: np.ndarray) -> np.ndarray:
        return q[0] - origins @ np.array([math.cos(q[1]), math.sin(q[1])]) - r

    q = least_squares(res, np.array([true.rho, true.theta])).x
    line = Line.normalized(float(q[0]), float(q[1]))
    return ExtractedLine("tr", line, np.diag([1e-4, 1e-3]), (1.0, 1.0), (-1.0, 1.0))


def test_deskew_restores_the_line_at_the_cycle_start() -> None:
    ang = np.radians([75.0, 90.0, 105.0, 120.0])
    origins = 0.25 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    taus = np.array([0.10, 0.12, 0.14, 0.0])  # sensors 5, 6, 7, 8 of an 8-group ring
    # (the wrap from group 7 to group 0 makes the range errors non-linear along the wall)
    true = Line.normalized(1.2, math.radians(95.0))
    v = np.array([0.05, 0.3])  # driving towards the wall
    skewed = skewed_line(true, origins, taus, v)
    assert abs(math.degrees(wrap_angle(skewed.line.theta - true.theta))) > 1.0
    fixed = deskew(skewed, origins, taus, v)
    assert abs(fixed.line.rho - true.rho) < 2e-3
    assert abs(math.degrees(wrap_angle(fixed.line.theta - true.theta))) < 0.2
    # at rest nothing changes
    still = deskew(skewed, origins, taus, np.zeros(2))
    assert still.line.rho == pytest.approx(skewed.line.rho, abs=1e-12)
    assert still.line.theta == pytest.approx(skewed.line.theta, abs=1e-12)


def test_rotated_line() -> None:
    base = Line(1.0, 0.2)
    ends = [
        base.foot(),
        (base.foot()[0] - 0.3 * math.sin(0.2), base.foot()[1] + 0.3 * math.cos(0.2)),
    ]
    ln = ExtractedLine("tr", base, np.eye(2) * 1e-4, ends[0], ends[1])
    out = rotated(ln, 0.1)
    assert out.line.rho == pytest.approx(1.0)
    assert out.line.theta == pytest.approx(0.3)
    # the end points stay on the turned line
    for p in (out.p1, out.p2):
        assert p[0] * math.cos(0.3) + p[1] * math.sin(0.3) == pytest.approx(1.0)


def test_joint_compatibility_drops_the_contradicting_match() -> None:
    """Two matches, each inside its own gate, that cannot both hold: one goes."""
    targets = [wall(0, (-3.0, 2.0), (3.0, 2.0)), wall(1, (-3.0, -2.0), (3.0, -2.0))]
    pose = Pose2(0.0, 0.0, 0.0)
    rng = np.random.default_rng(1)
    a = observe(targets[0], pose, rng, 0.0, 0.0)
    b = observe(targets[1], pose, rng, 0.0, 0.0)
    # both walls appear 2.5σ closer: alone plausible, together a contradiction in y
    sig = 0.05
    cfg = LocalizationConfig()
    p = np.diag([sig**2, sig**2, 1e-6])
    cov = np.diag([1e-6, 1e-6])
    a2 = ExtractedLine("tr", Line(a.line.rho - 2.5 * sig, a.line.theta), cov, a.p1, a.p2)
    b2 = ExtractedLine("tr", Line(b.line.rho - 2.5 * sig, b.line.theta), cov, b.p1, b.p2)
    ms = match_lines([a2, b2], TargetArrays.from_targets(targets), pose, p, cfg)
    assert len(ms) == 2
    assert len(jointly_compatible(ms, p, cfg)) == 1


def test_simulated_office_drive_with_the_ring() -> None:
    """Real simulator and TR extraction: the pose stays within the bench goals."""
    from sonard.extraction import extract
    from sonard.pipeline import prior_targets
    from sonard.sim.simulator import Simulator

    cfg = SonardConfig()
    sim = Simulator(cfg, "office", seed=3, path="drive")
    ring = cfg.sensors.ring()
    targets = prior_targets(sim.scenario.map)
    loc = Localizer(cfg.localization, ring=ring)
    errs, head = [], []
    for k in range(80):
        c = sim.cycle(k)
        if k == 0:
            loc.reset(c.odom)
        lines = extract(c.cycle, ring, cfg.extraction, ["tr"])
        est = loc.step(c.cycle.t, c.odom, lines, targets)
        errs.append(math.hypot(est.pose.x - c.truth.x, est.pose.y - c.truth.y))
        head.append(wrap_angle(est.pose.theta - c.truth.theta))
        assert not est.lost
    assert math.sqrt(np.mean(np.square(errs))) < 0.03
    assert math.degrees(math.sqrt(np.mean(np.square(head)))) < 1.5
