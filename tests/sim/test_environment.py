"""Junctions and corners of the simulated world: crossings, overshoots, near-junctions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.sim.acoustics import simulate_echoes
from sonard.sim.environment import Environment

Seg = tuple[tuple[float, float], tuple[float, float]]


@pytest.fixture
def ring(xr4000_config) -> SensorRing:
    return load_config(xr4000_config).sensors.ring()


def corner_set(env: Environment) -> set[tuple[float, float, int, int]]:
    """(x, y, bisector°, half opening°) of every corner, rounded."""
    return {
        (round(float(x), 4), round(float(y), 4), round(math.degrees(b)) % 360,
         round(math.degrees(h)))
        for (x, y), b, h in zip(env.corners, env.corner_bisector, env.corner_half_opening,
                                strict=True)
    }


def lengths(ring: SensorRing, env: Environment, pose: tuple[float, float, float],
            pairs: list[tuple[int, int]]) -> list[float]:
    e = simulate_echoes(ring, env, np.array(pose))
    return [float(e.length_m[ring.paths.index[tx, rx], 0]) for tx, rx in pairs]


def test_overshooting_room_corner_is_still_a_corner(ring: SensorRing) -> None:
    # a room corner at (1, 1) whose walls run 2 cm past it, seen along its bisector
    over = Environment.from_segments([((1.0, -1.0), (1.0, 1.02)), ((1.02, 1.0), (-1.0, 1.0))])
    exact = Environment.from_segments([((1.0, -1.0), (1.0, 1.0)), ((1.0, 1.0), (-1.0, 1.0))])
    # the crossing makes four 90° wedges at (1, 1): the room's and three behind the stubs
    assert corner_set(over) == {(1.0, 1.0, b, 45) for b in (45, 135, 225, 315)}
    pose = (0.0, 0.0, 0.785398)
    pairs = [(0, 0), (0, 1), (0, 23)]
    got = lengths(ring, over, pose, pairs)
    assert got == pytest.approx([2.32843, 2.33873, 2.33873], abs=1e-5)
    assert got == pytest.approx(lengths(ring, exact, pose, pairs), abs=1e-12)
    e = simulate_echoes(ring, over, np.array(pose))
    assert bool(e.is_corner[ring.paths.index[0, 0], 0])


def test_crossing_walls_equal_the_walls_split_at_the_crossing(ring: SensorRing) -> None:
    crossing: list[Seg] = [((0.5, -0.5), (1.5, 0.5)), ((0.5, 0.5), (1.5, -0.5))]
    split: list[Seg] = [((0.5, -0.5), (1.0, 0.0)), ((1.0, 0.0), (1.5, 0.5)),
                        ((0.5, 0.5), (1.0, 0.0)), ((1.0, 0.0), (1.5, -0.5))]
    env_x, env_s = Environment.from_segments(crossing), Environment.from_segments(split)
    assert corner_set(env_x) == {(1.0, 0.0, b, 45) for b in (0, 90, 180, 270)}
    assert corner_set(env_s) == corner_set(env_x)
    # the robot looks into the wedge opening towards −x: sensor 0 hears the crossing point
    ex = simulate_echoes(ring, env_x, Pose2(0.0, 0.0, 0.0))
    p0 = ring.paths.index[0, 0]
    assert ex.length_m[p0, 0] == pytest.approx(2.0 * (1.0 - float(ring.positions[0, 0])))
    assert bool(ex.is_corner[p0, 0])
    # from every side (inside each of the four wedges) the echoes equal the split walls'
    for pose in [(0.0, 0.0, 0.0), (2.0, 0.0, 2.0), (1.0, 1.1, -1.4), (1.0, -1.0, 1.7)]:
        a = simulate_echoes(ring, env_x, np.array(pose)).length_m
        b = simulate_echoes(ring, env_s, np.array(pose)).length_m
        np.testing.assert_allclose(a, b, atol=1e-9)
        assert np.isfinite(a).sum() > 0


def test_t_contacts_short_and_overshooting_stem_have_the_apex_on_the_bar() -> None:
    bar: Seg = ((1.0, -1.0), (1.0, 1.0))
    for end in (0.995, 1.0, 1.005):  # stem stops 5 mm short, meets, overshoots 5 mm
        env = Environment.from_segments([bar, ((0.4, 0.6), (end, 0.0))])
        assert env.corner_count == 2
        assert np.allclose(env.corners[:, 0], 1.0)  # on the bar's line, not at the stem's end
        assert np.allclose(env.corners[:, 1], 0.6 * (1.0 - 0.6 / (end - 0.4)))


def test_near_junction_apex_does_not_depend_on_segment_order(ring: SensorRing) -> None:
    a: Seg = ((1.0, 0.0), (0.5, 0.5))
    b: Seg = ((1.005, 0.0), (0.505, -0.5))  # end points 5 mm apart
    envs = [Environment.from_segments(s) for s in ([a, b], [b, a], [a[::-1], b[::-1]])]
    for env in envs:
        assert env.corner_count == 1
        # the intersection of the two wall lines x + y = 1 and x − y = 1.005
        np.testing.assert_allclose(env.corners[0], [1.0025, -0.0025], atol=1e-12)
    t = ring.positions[0]
    expect = 2.0 * math.hypot(1.0025 - t[0], -0.0025 - t[1])
    got = [lengths(ring, env, (0.0, 0.0, 0.0), [(0, 0)])[0] for env in envs]
    assert got == pytest.approx([expect] * 3, abs=1e-12)
    assert expect == pytest.approx(1.50501, abs=1e-5)


def test_gap_wider_than_the_tolerance_is_no_corner() -> None:
    env = Environment.from_segments([((1.0, 0.0), (0.5, 0.5)), ((1.015, 0.0), (0.515, -0.5))])
    assert env.corner_count == 0


def test_corners_are_invariant_under_segment_order_and_direction() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        pts = rng.uniform(-2.0, 2.0, size=(8, 2, 2)).round(3)
        pts[1, 0] = pts[0, 1] + rng.uniform(-0.004, 0.004, 2)  # a near-junction
        pts[2, 0] = 0.5 * (pts[3, 0] + pts[3, 1])  # a T on segment 3
        segs: list[Seg] = [(tuple(p[0]), tuple(p[1])) for p in pts]  # type: ignore[misc]
        ref = corner_set(Environment.from_segments(segs))
        perm = rng.permutation(len(segs))
        flipped = [segs[k] if rng.random() < 0.5 else segs[k][::-1] for k in perm]
        assert corner_set(Environment.from_segments(flipped)) == ref


def test_y_junction_wedges_and_grazing_view(ring: SensorRing) -> None:
    c = (1.0, 0.0)

    def ray(deg: float, length: float = 0.5) -> Seg:
        r = math.radians(deg)
        return c, (c[0] + length * math.cos(r), c[1] + length * math.sin(r))

    env = Environment.from_segments([ray(120), ray(240), ray(180, 0.3)])
    # the third wall (along 180°) splits the 120° wedge into two 60° corners
    assert corner_set(env) == {(1.0, 0.0, 150, 30), (1.0, 0.0, 210, 30)}
    # sensor 0 looks exactly along the third wall: on both openings' boundary, no corner echo
    e = simulate_echoes(ring, env, Pose2(0.0, 0.0, 0.0))
    p0 = ring.paths.index[0, 0]
    assert not e.is_corner[p0].any()
    # a little off the wall the sensor is inside one opening and hears the corner
    e = simulate_echoes(ring, env, Pose2(0.0, 0.01, 0.0))
    assert e.is_corner[p0].any()
