"""The recorded-cycle file: round trip, numpy layout, and errors naming line and field."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sonard.cycles import Cycle, LaserScan
from sonard.cycles.jsonl import cycle_to_dict, iter_cycles, parse_cycle, write_cycles
from sonard.errors import CycleFileError
from sonard.geometry import Pose2

LINE = {
    "seq": 17,
    "t": 4.25,
    "odom": {"x_m": 1.0, "y_m": 0.5, "theta_rad": 0.1},
    "sensor_ok": [True] * 24,
    "echoes": [[0, 0, [5830.0]], [0, 1, [9120.0, 5902.5]], [1, 0, []]],
    "laser": {"angle_min_rad": -3.14159, "angle_increment_rad": 0.5, "ranges_m": [1.5, None]},
}


def test_parse_holds_arrays_per_path() -> None:
    c = parse_cycle(json.dumps(LINE), 24)
    assert c.seq == 17
    assert c.t == 4.25
    assert c.tx.tolist() == [0, 0, 1]
    assert c.rx.tolist() == [0, 1, 0]
    assert c.tof_us.shape == (3, 4)
    assert c.n_echoes.tolist() == [1, 2, 0]
    assert c.tof_us[1, :2].tolist() == [5902.5, 9120.0]  # sorted ascending
    assert c.odom == Pose2(1.0, 0.5, 0.1)
    assert c.laser is not None
    assert math.isnan(c.laser.ranges[1])
    tx, rx, tof = c.first_echoes()
    assert tof.tolist() == [5830.0, 5902.5]


def test_round_trip(tmp_path: Path) -> None:
    c = parse_cycle(json.dumps(LINE), 24)
    buf = io.StringIO()
    assert write_cycles(buf, [c, c]) == 2
    f = tmp_path / "c.jsonl"
    f.write_text(buf.getvalue() + "\n")
    back = list(iter_cycles(f, 24))
    assert len(back) == 2
    d = cycle_to_dict(back[0])
    assert d["echoes"] == [[0, 0, [5830.0]], [0, 1, [5902.5, 9120.0]], [1, 0, []]]
    assert d["laser"]["ranges_m"] == [1.5, None]


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.pop("seq"), "seq"),
        (lambda d: d.update(t="soon"), "t"),
        (lambda d: d.update(echoes=[[0, 0, [-1.0]]]), "echoes.0.2.0"),
        (lambda d: d.update(echoes=[[0, 0, [1.0, 2.0, 3.0, 4.0, 5.0]]]), "echoes.0.2"),
        (lambda d: d.update(echoes=[[30, 0, [1.0]]]), "echoes.0"),
        (lambda d: d.update(sensor_ok=[True] * 3), "sensor_ok"),
        (lambda d: d["odom"].pop("theta_rad"), "odom.theta_rad"),
    ],
)
def test_bad_line_names_line_and_field(tmp_path: Path, mutate: object, field: str) -> None:
    bad = json.loads(json.dumps(LINE))
    mutate(bad)  # type: ignore[operator]
    f = tmp_path / "c.jsonl"
    f.write_text(json.dumps(LINE) + "\n" + json.dumps(bad) + "\n")
    with pytest.raises(CycleFileError) as e:
        list(iter_cycles(f, 24))
    assert e.value.line == 2
    assert e.value.field == field, str(e.value)
    assert f"{f}:2" in str(e.value)


def test_not_json_and_skip_bad(tmp_path: Path) -> None:
    f = tmp_path / "c.jsonl"
    f.write_text(json.dumps(LINE) + "\n{oops\n" + json.dumps(LINE) + "\n")
    with pytest.raises(CycleFileError, match=r"c.jsonl:2: not JSON"):
        list(iter_cycles(f, 24))
    errors: list[CycleFileError] = []
    assert len(list(iter_cycles(f, 24, skip_bad=True, errors=errors))) == 2
    assert [e.line for e in errors] == [2]


def test_laser_points_and_all_echoes() -> None:
    scan = LaserScan(0.0, math.pi / 2, np.array([1.0, np.nan, 2.0]))
    assert np.allclose(scan.points(), [[1.0, 0.0], [-2.0, 0.0]])
    c = Cycle.from_echo_lists(1, 0.0, [(0, 0, [1.0, 2.0]), (1, 1, [3.0])], 2)
    tx, rx, tof, rank = c.all_echoes()
    assert tof.tolist() == [1.0, 2.0, 3.0]
    assert rank.tolist() == [0, 1, 0]
