"""The Zenoh input payloads issue 17 names, each rejected and counted by kind."""

from __future__ import annotations

import json

import pytest

from sonard.bus.payloads import InputValidator
from sonard.cycles.bounds import InputBounds

ODOM = {"t": 1.0, "x_m": 0.5, "y_m": 0.0, "theta_rad": 0.1}
LASER = {"t": 1.0, "angle_min_rad": -3.1, "angle_increment_rad": 0.01, "ranges_m": [1.0, None]}


@pytest.mark.parametrize(
    ("payload", "kind"),
    [
        (b'{"t": true, "x_m": false, "y_m": 0, "theta_rad": 0}', "odom.t"),
        (b'{"t": 1, "x_m": "1.5", "y_m": 0, "theta_rad": 0}', "odom.x_m"),
        (b'{"t": 1, "x_m": NaN, "y_m": 0, "theta_rad": 0}', "odom.x_m"),
        (b'{"t": 1, "x_m": 0, "y_m": Infinity, "theta_rad": 0}', "odom.y_m"),
        (json.dumps({**ODOM, "x_m": 1e300}).encode(), "odom.x_m"),
    ],
)
def test_bad_odom_is_rejected_and_counted(payload: bytes, kind: str) -> None:
    v = InputValidator()
    assert v.odom(payload) is None
    assert v.rejected["odom"] == 1
    assert v.kinds == {kind: 1}
    assert v.odom(json.dumps(ODOM).encode()) is not None


@pytest.mark.parametrize(
    ("change", "kind"),
    [
        ({"angle_increment_rad": 0.0}, "laser.angle_increment_rad"),
        ({"angle_increment_rad": True}, "laser.angle_increment_rad"),
        ({"ranges_m": [0.0, 1e6] * 10}, "laser.ranges_m"),
        ({"ranges_m": [1.0] * 40_000, "angle_increment_rad": 1.5e-4}, "laser.ranges_m"),
        ({"angle_increment_rad": 0.1, "ranges_m": [1.0] * 100}, "laser.angle_increment_rad"),
    ],
    ids=["increment_0", "increment_bool", "range_1e6", "40000_beams", "span_over_360"],
)
def test_bad_laser_is_rejected_and_counted(change: dict[str, object], kind: str) -> None:
    v = InputValidator()
    assert v.laser(json.dumps({**LASER, **change}).encode()) is None
    assert v.laser(b'{"t": 1, "angle_min_rad": 0, "angle_increment_rad": NaN, "ranges_m": [1]}') \
        is None
    assert v.rejected["laser"] == 2
    assert v.kinds[kind] >= 1
    assert v.laser(json.dumps(LASER).encode()) is not None


def test_message_size_bound() -> None:
    v = InputValidator(InputBounds(max_message_bytes=2048))
    assert v.laser(json.dumps({**LASER, "ranges_m": [1.0] * 1000}).encode()) is None
    assert v.kinds == {"laser.size": 1}
