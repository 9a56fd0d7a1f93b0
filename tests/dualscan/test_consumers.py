"""EDKF lines (``method: "edkf"``) consumed by the EKF localisation of the ring's pipeline."""

from __future__ import annotations

import math

import numpy as np

from sonard.config.dualscan import DualScannerConfig
from sonard.config.localization import LocalizationConfig
from sonard.dualscan.fused import apply_constraints
from sonard.dualscan.walls import extract_walls
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization.localizer import Localizer
from sonard.mapping.types import MapTarget
from sonard.sim.dualscan import ScanNoise, rectangular_room, simulate_scan


def test_localizer_corrects_its_pose_with_edkf_lines() -> None:
    scene = rectangular_room()
    setup = DualScannerConfig().setup()
    truth = Pose2(0.3, -0.2, 0.1)
    sim = simulate_scan(scene, truth, setup.scanner, ScanNoise(), np.random.default_rng(3))
    walls = extract_walls(apply_constraints(sim.theta, sim.d1, sim.d2, setup.scanner),
                          setup.scanner, setup.walls)
    lines = [w.as_extracted() for w in walls]
    assert {ln.method for ln in lines} == {"edkf"}
    assert all(ln.cov.shape == (2, 2) and np.all(np.linalg.eigvalsh(ln.cov) > 0)
               for ln in lines)
    targets = [MapTarget(i, Line.through(s.p1, s.p2), s.p1, s.p2)
               for i, s in enumerate(scene.surfaces)]
    loc = Localizer(LocalizationConfig())
    start = Pose2(0.36, -0.25, 0.13)
    loc.reset(start, np.diag([0.05**2, 0.05**2, 0.035**2]))
    est = loc.step(0.0, None, lines, targets)
    err0 = math.hypot(start.x - truth.x, start.y - truth.y)
    err = math.hypot(est.pose.x - truth.x, est.pose.y - truth.y)
    assert est.matched >= 3
    assert err < 0.2 * err0
    assert abs(est.pose.theta - truth.theta) < math.radians(0.5)
