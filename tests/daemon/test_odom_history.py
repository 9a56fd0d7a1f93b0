"""A cycle is paired with the odometry of the moment it was decoded (sonard/daemon/state.py)."""

from __future__ import annotations

import math

import pytest

from sonard.daemon.state import OdomHistory
from sonard.geometry.pose import Pose2


def test_no_odometry_yet_is_none() -> None:
    assert OdomHistory().at(1.0) is None


def test_a_cycle_between_two_samples_gets_the_interpolated_pose() -> None:
    h = OdomHistory()
    h.add(10.0, Pose2(0.0, 0.0, 0.0))
    h.add(10.1, Pose2(0.05, 0.0, 0.02))
    h.add(10.2, Pose2(0.10, 0.01, 0.04))
    p = h.at(10.15)
    assert p is not None
    assert p.x == pytest.approx(0.075)
    assert p.y == pytest.approx(0.005)
    assert p.theta == pytest.approx(0.03)


def test_a_cycle_that_waited_in_the_backlog_gets_its_own_odometry_not_the_newest() -> None:
    # decoded at 10.05 s, handed to the pipeline after newer odometry arrived
    h = OdomHistory()
    for k in range(6):
        h.add(10.0 + 0.1 * k, Pose2(0.1 * k, 0.0, 0.0))
    p = h.at(10.05)
    assert p is not None
    assert p.x == pytest.approx(0.05)


def test_heading_is_interpolated_on_the_shorter_arc() -> None:
    h = OdomHistory()
    h.add(0.0, Pose2(0.0, 0.0, math.pi - 0.1))
    h.add(1.0, Pose2(0.0, 0.0, -math.pi + 0.1))
    p = h.at(0.5)
    assert p is not None
    assert abs(abs(p.theta) - math.pi) < 1e-9  # through ±π, not through 0


def test_outside_the_samples_the_nearest_end_is_used() -> None:
    h = OdomHistory()
    h.add(5.0, Pose2(1.0, 0.0, 0.0))
    h.add(6.0, Pose2(2.0, 0.0, 0.0))
    before, after = h.at(4.0), h.at(7.0)
    assert before is not None
    assert before.x == 1.0
    assert after is not None
    assert after.x == 2.0


def test_an_arrival_time_that_goes_back_does_not_reorder_the_history() -> None:
    h = OdomHistory()
    h.add(5.0, Pose2(1.0, 0.0, 0.0))
    h.add(4.0, Pose2(2.0, 0.0, 0.0))  # clamped to 5.0: the newer sample wins from then on
    p = h.at(5.5)
    assert p is not None
    assert p.x == 2.0


def test_odometry_that_stopped_coming_is_missing_not_a_robot_standing_still() -> None:
    h = OdomHistory()
    h.add(5.0, Pose2(1.0, 0.0, 0.0))
    h.add(6.0, Pose2(2.0, 0.0, 0.0))
    assert h.at(6.5, max_age_s=1.0) is not None
    assert h.at(7.5, max_age_s=1.0) is None
    assert h.at(5.5, max_age_s=0.1) is not None  # between two samples: interpolated
