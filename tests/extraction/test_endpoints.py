"""End points from the outermost perpendicular reflection lines (4.3.1, Fig. 4.20)."""

from __future__ import annotations

import math

import numpy as np

from sonard.extraction.echoes import EchoSet
from sonard.extraction.endpoints import perpendicular_feet, point_at, segment_endpoints
from sonard.geometry.lines import Line


def echo_set(origins: list[tuple[float, float]]) -> EchoSet:
    n = len(origins)
    ints = np.arange(n, dtype=np.int64)
    ones = np.ones(n)
    return EchoSet(
        path=ints,
        tx=ints,
        rx=ints,
        rank=np.zeros(n, dtype=np.int64),
        path_m=2.0 * ones,
        range_m=ones,
        origin=np.array(origins, dtype=np.float64).reshape(-1, 2),
        axis=np.zeros(n),
        half_width=np.full(n, math.radians(30.0)),
        half_separation=np.zeros(n),
    )


def test_outermost_feet_define_the_segment() -> None:
    line = Line.normalized(1.2, 0.0)  # x = 1.2, direction (0, 1)
    echoes = echo_set([(0.25, 0.0), (0.2, 0.12), (0.2, -0.12), (0.0, 0.25), (-0.25, 0.0)])
    p1, p2 = segment_endpoints(line, echoes, np.array([0, 1, 2, 1], dtype=np.int64))
    assert p1 == (1.2, -0.12)
    assert p2 == (1.2, 0.12)
    # members outside the list do not count; order follows the line direction
    p1, p2 = segment_endpoints(line, echoes, np.array([3, 0], dtype=np.int64))
    assert math.isclose(p1[1], 0.0, abs_tol=1e-12)
    assert math.isclose(p2[1], 0.25)


def test_feet_lie_on_oblique_line_and_are_perpendicular() -> None:
    line = Line.normalized(1.0, math.radians(130.0))
    origins = [(0.1, 0.2), (-0.2, 0.1), (0.0, -0.25)]
    echoes = echo_set(origins)
    p1, p2 = segment_endpoints(line, echoes, np.arange(3, dtype=np.int64))
    for p in (p1, p2):
        assert abs(float(line.distance(np.array(p)))) < 1e-12
    t = perpendicular_feet(line, np.array(origins))
    for o, ti in zip(origins, t, strict=True):
        foot = np.array(point_at(line, float(ti)))
        d = np.array(o) - foot
        assert abs(float(d @ np.array([-math.sin(line.theta), math.cos(line.theta)]))) < 1e-12
    assert math.isclose(math.dist(p1, p2), float(t.max() - t.min()))


def test_single_sensor_and_no_members() -> None:
    line = Line.normalized(2.0, math.pi / 2)
    echoes = echo_set([(0.3, 0.0)])
    p1, p2 = segment_endpoints(line, echoes, np.array([0], dtype=np.int64))
    assert p1 == p2
    assert math.isclose(p1[0], 0.3)
    assert math.isclose(p1[1], 2.0)
    q1, q2 = segment_endpoints(line, echoes, np.array([], dtype=np.int64))
    assert q1 == q2
    assert math.isclose(q1[1], 2.0)
