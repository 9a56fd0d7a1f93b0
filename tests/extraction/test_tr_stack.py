"""TR over several cycles (stack_echoes) and the refit without outlying readings
(docs/extraction-tr.md section 11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.extraction import TRConfig
from sonard.extraction.echoes import EchoSet
from sonard.extraction.tr import extract_tr, stack_echoes
from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from tests.extraction.test_tr import ring, wall_cycle  # noqa: F401  (fixture)

WALL = (1.2, 0.2)


def _one(lines: list) -> object:  # type: ignore[type-arg]
    near = [ln for ln in lines if abs(ln.line.rho - WALL[0]) < 0.05]
    assert len(near) == 1
    return near[0]


def test_standing_cycles_are_fitted_together(ring: SensorRing) -> None:  # noqa: F811
    """Four standing cycles: one line holding at least every reading the cycles' own lines
    hold, under half the θ variance, and over trials a smaller angle error than one cycle."""
    err_one, err_four = [], []
    for trial in range(6):
        sets = [
            EchoSet.from_cycle(wall_cycle(ring, [WALL], noise_m=0.006, seed=10 * trial + k), ring)
            for k in range(4)
        ]
        single = _one(extract_tr(sets[-1], ring, TRConfig()))
        stacked = _one(extract_tr(stack_echoes(sets), ring, TRConfig()))
        assert len(stacked.paths) >= sum(len(_one(extract_tr(s, ring, TRConfig())).paths)
                                         for s in sets)
        assert stacked.cov[1, 1] < 0.5 * single.cov[1, 1]
        err_one.append(abs(wrap_angle(single.line.theta - WALL[1])))
        err_four.append(abs(wrap_angle(stacked.line.theta - WALL[1])))
    assert float(np.sqrt(np.mean(np.square(err_four)))) < float(
        np.sqrt(np.mean(np.square(err_one))))


def test_moved_cycles_are_brought_into_the_last_frame(ring: SensorRing) -> None:  # noqa: F811
    """A cycle taken 0.1 m further along the wall, moved into the last cycle's frame by its
    pose there, gives the last frame's wall exactly (noise-free)."""
    rho, th = WALL
    shift = 0.1 * np.array([-math.sin(th), math.cos(th)])  # along the wall
    earlier = Pose2(float(shift[0]), float(shift[1]), 0.0)  # the earlier frame in the last
    # in the earlier frame the wall's distance is ρ − n·shift = ρ (shift is along it)
    sets = [EchoSet.from_cycle(wall_cycle(ring, [WALL]), ring) for _ in range(2)]
    stacked = stack_echoes(sets, [earlier, None])  # type: ignore[list-item]
    assert np.allclose(stacked.origin[: sets[0].count], sets[0].origin + shift)
    ln = _one(extract_tr(stacked, ring, TRConfig()))
    assert ln.line.rho == pytest.approx(rho, abs=1e-4)
    assert abs(wrap_angle(ln.line.theta - th)) < math.radians(0.01)
    with pytest.raises(ValueError, match="one frame per echo set"):
        stack_echoes(sets, [earlier])


def test_a_far_off_reading_in_a_long_window_is_left_out(ring: SensorRing) -> None:  # noqa: F811
    """One direct reading 8 cm long among four stacked cycles keeps the RMSE under 2 cm
    (test (a) alone accepts it); the refit leaves it out and the line comes back."""
    clean = EchoSet.from_cycle(wall_cycle(ring, [WALL]), ring)
    direct = [(int(a), int(b)) for a, b in zip(clean.tx, clean.rx, strict=True) if a == b]
    bad = sorted(direct, key=lambda p: abs(wrap_angle(ring.headings[p[0]] - WALL[1])))[1]
    sets = [EchoSet.from_cycle(wall_cycle(ring, [WALL], noise_m=0.002, seed=k), ring)
            for k in range(3)]
    sets.append(EchoSet.from_cycle(
        wall_cycle(ring, [WALL], noise_m=0.002, seed=3, extra_m={bad: 0.08}), ring))
    stacked = stack_echoes(sets)
    kept = _one(extract_tr(stacked, ring, TRConfig(outlier_k=0.0)))
    fixed = _one(extract_tr(stacked, ring, TRConfig()))
    assert len(fixed.paths) == len(kept.paths) - 1
    assert kept.paths.count(bad) == 4
    assert fixed.paths.count(bad) == 3
    assert abs(wrap_angle(fixed.line.theta - WALL[1])) < 0.5 * abs(
        wrap_angle(kept.line.theta - WALL[1]))
    assert abs(fixed.line.rho - WALL[0]) < abs(kept.line.rho - WALL[0])
