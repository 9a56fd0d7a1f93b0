"""Lines next to a concave corner (docs/localization.md, "Lines next to a concave corner").

A corner's echoes make a phantom line across the bearing to it; next to the corner of a wall
they mix with the wall's echoes and turn the fitted line towards that bearing. Matched with
the wall, such a line turned the wheelchair's heading by 1–6° per update while it turned in
place by the office's south-west corner (+1.4° → +15.8° in 8 cycles, lost at cycle 115).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.localization.matching import corner_refused
from sonard.localization.measurement import TargetArrays, predict_targets
from sonard.pipeline import CycleProcessor, prior_targets
from sonard.sim.environment import Environment
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[2]


def _line(rho: float, theta_deg: float, paths: tuple[tuple[int, int], ...]) -> ExtractedLine:
    return ExtractedLine("tr", Line.normalized(rho, math.radians(theta_deg)),
                         np.diag([0.01**2, 0.02**2]), (rho, -0.5), (rho, 0.5), paths)


def test_a_line_turned_towards_the_corner_is_refused_for_its_wall() -> None:
    """The office's south wall (y = −1.5) and its south-west corner (−1.5, −1.5) from the pose
    of cycle 107 of the wheelchair run: the wall at θ = 30.9°, the corner's bearing 12.5°;
    the phantom (12.5°) and the mixture TR fitted (22.8°, w = 0.44) are refused, the wall
    itself and a line 3° off it towards the corner (w = 0.16) are not."""
    cfg = load_config(ROOT / "config" / "wheelchair.toml")
    ring = cfg.sensors.ring()
    sc = load_scenario("office")
    env = Environment.from_map(sc.map)
    targets = prior_targets(sc.map)
    ta = TargetArrays.from_targets(targets)
    pose = Pose2(-0.9, 0.3, -2.1107477261562497)
    theta = predict_targets(ta, pose).z[:, 1]
    south = next(i for i, t in enumerate(targets) if t.p1 == (-1.5, -1.5) and t.p2[1] == -1.5)
    assert math.degrees(theta[south]) == pytest.approx(30.9, abs=0.1)
    front = ((1, 1), (1, 2), (2, 2), (2, 3), (3, 3), (3, 4), (4, 4))
    lines = [_line(1.897, 12.5, front), _line(1.871, 22.8, front),
             _line(1.80, 30.9, front), _line(1.82, 27.9, front)]
    refused = corner_refused(lines, [t.id for t in targets], theta, env, ring, pose)
    assert refused is not None
    assert refused[:, south].tolist() == [True, True, False, False]
    # the same lines from sensors that do not see the corner (the rear face) are not refused
    rear = ((10, 10), (10, 11), (11, 11))
    out = corner_refused([_line(1.871, 22.8, rear)], [t.id for t in targets], theta, env,
                         ring, pose)
    assert out is None or not out[0, south]


def test_wheelchair_turning_in_place_by_a_corner_keeps_its_heading() -> None:
    """The wheelchair in the office (prior map, default noise, seed 7) turning in place at
    29°/s by the south-west corner (cycles 106–112): heading error < 2° and never lost over
    the first 130 cycles (it was +15.8° at cycle 113 and lost from 115 on)."""
    cfg = load_config(ROOT / "config" / "wheelchair.toml")
    sim = Simulator(cfg, "office", seed=7)
    proc = CycleProcessor(cfg, sim.scenario.map)
    worst = 0.0
    for k in range(130):
        c = sim.cycle(k)
        est = proc.process(c.cycle).estimate
        assert est is not None
        assert not est.lost, k
        worst = max(worst, abs(math.degrees(wrap_angle(est.pose.theta - c.truth.theta))))
    assert worst < 2.0
