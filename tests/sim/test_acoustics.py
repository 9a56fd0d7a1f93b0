"""Hand-computed echo cases and an independent brute-force check of the specular model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.geometry.sound import speed_of_sound
from sonard.maps.model import MapSegment
from sonard.sim.acoustics import Radiation, _merge, shortest_distances, simulate_echoes
from sonard.sim.environment import Environment


@pytest.fixture
def ring(xr4000_config) -> SensorRing:
    return load_config(xr4000_config).sensors.ring()


def path(ring: SensorRing, tx: int, rx: int) -> int:
    return int(ring.paths.index[tx, rx])


def single(cone_deg: float = 60.0) -> SensorRing:
    return SensorRing.uniform(
        1, 0.25, 2 * math.pi, 0.0, cone=math.radians(cone_deg), neighbors=0, closed=False,
        range_min=0.2, range_max=2.0, speed_of_sound=speed_of_sound(20.0),
    )


def test_wall_one_metre_ahead_of_sensor_0(ring: SensorRing) -> None:
    env = Environment.from_segments([((1.25, -3.0), (1.25, 3.0))])
    e = simulate_echoes(ring, env, Pose2(0.0, 0.0, 0.0))
    p = path(ring, 0, 0)
    assert e.length_m[p, 0] == pytest.approx(2.0, abs=1e-9)
    assert e.n_echoes[p] == 1
    c = speed_of_sound(20.0)
    assert e.tof_us(c)[p, 0] == pytest.approx(2.0 / c * 1e6, abs=1e-6)
    assert e.tof_us(c)[p, 0] == pytest.approx(5823.3, abs=0.5)  # c = 343.45 m/s
    assert shortest_distances(ring, e)[p] == pytest.approx(1.0)


def test_wall_ahead_seen_from_a_moved_robot(ring: SensorRing) -> None:
    # robot at (1, 2) looking along +y: sensor 0 at (1, 2.25); wall y = 3.25
    env = Environment.from_segments([((-3.0, 3.25), (5.0, 3.25))])
    e = simulate_echoes(ring, env, Pose2(1.0, 2.0, math.pi / 2))
    assert e.length_m[path(ring, 0, 0), 0] == pytest.approx(2.0, abs=1e-9)


def test_cross_echo_by_the_mirror_construction(ring: SensorRing) -> None:
    wall_x = 1.25
    env = Environment.from_segments([((wall_x, -3.0), (wall_x, 3.0))])
    e = simulate_echoes(ring, env, Pose2(0.0, 0.0, 0.0))
    tx = np.array([0.25, 0.0])
    a = math.radians(15.0)
    rx = np.array([0.25 * math.cos(a), 0.25 * math.sin(a)])
    mirror = np.array([2 * wall_x - rx[0], rx[1]])
    expect = float(np.hypot(*(mirror - tx)))
    assert e.length_m[path(ring, 0, 1), 0] == pytest.approx(expect, abs=1e-9)
    assert e.length_m[path(ring, 1, 0), 0] == pytest.approx(expect, abs=1e-9)
    # (0, 22): the specular point is 33.5° off sensor 22's axis: outside its cone
    assert e.n_echoes[path(ring, 0, 22)] == 0


@pytest.mark.parametrize(("normal_deg", "heard"), [(25.0, True), (35.0, False), (-35.0, False)])
def test_wall_inside_and_outside_the_cone(normal_deg: float, heard: bool) -> None:
    r = single()
    n = math.radians(normal_deg)
    foot = np.array([0.25, 0.0]) + 1.0 * np.array([math.cos(n), math.sin(n)])
    t = np.array([-math.sin(n), math.cos(n)])
    env = Environment.from_segments([(tuple(foot - 2 * t), tuple(foot + 2 * t))])
    e = simulate_echoes(r, env, Pose2(0.0, 0.0, 0.0), attenuation=False)
    assert bool(e.n_echoes[0] == 1) == heard
    if heard:
        assert e.length_m[0, 0] == pytest.approx(2.0)


def test_occluded_wall() -> None:
    r = single()
    wall = ((1.25, -3.0), (1.25, 3.0))
    # a strip nearly along the beam axis: its own normal is 76° off-axis (no echo), but it
    # crosses the perpendicular to the wall
    strip = ((0.6, -0.05), (1.0, 0.05))
    free = simulate_echoes(r, Environment.from_segments([wall]), Pose2(0.0, 0.0, 0.0))
    assert free.n_echoes[0] == 1
    e = simulate_echoes(r, Environment.from_segments([wall, strip]), Pose2(0.0, 0.0, 0.0))
    assert e.n_echoes[0] == 0
    # a sonar-invisible strip does not occlude
    ghost = MapSegment(strip[0], strip[1], sonar_visible=False)
    e = simulate_echoes(
        r, Environment.from_segments([MapSegment(*wall), ghost]), Pose2(0.0, 0.0, 0.0)
    )
    assert e.n_echoes[0] == 1


def test_corner_echo_retro_reflects() -> None:
    r = single()
    corner = (1.5, 0.0)
    env = Environment.from_segments([(corner, (0.5, 1.0)), (corner, (0.5, -1.0))])
    assert env.corner_count == 1
    assert env.corner_half_opening[0] == pytest.approx(math.pi / 4)
    assert abs(env.corner_bisector[0]) == pytest.approx(math.pi)
    e = simulate_echoes(r, env, Pose2(0.0, 0.0, 0.0))
    # both walls' perpendiculars are 45° off-axis: only the corner answers, at 2·1.25 m
    assert e.n_echoes[0] == 1
    assert e.length_m[0, 0] == pytest.approx(2.5)
    assert bool(e.is_corner[0, 0])


def test_convex_edge_gives_no_echo() -> None:
    r = single()
    edge = (1.25, 0.0)
    env = Environment.from_segments([(edge, (2.25, 1.0)), (edge, (2.25, -1.0))])
    assert env.corner_count == 1  # the concave side faces away (+x)
    assert env.corner_bisector[0] == pytest.approx(0.0)
    e = simulate_echoes(r, env, Pose2(0.0, 0.0, 0.0))
    assert e.n_echoes[0] == 0


def test_room_corner_cross_echo(ring: SensorRing) -> None:
    # corner of a room 1.5 m ahead along the bisector of sensors 0 and 1? No: along sensor 0
    env = Environment.from_segments([((1.5, 0.0), (0.5, 1.0)), ((1.5, 0.0), (0.5, -1.0))])
    e = simulate_echoes(ring, env, Pose2(0.0, 0.0, 0.0))
    a = math.radians(15.0)
    rx = np.array([0.25 * math.cos(a), 0.25 * math.sin(a)])
    expect = 1.25 + float(np.hypot(1.5 - rx[0], rx[1]))
    p = path(ring, 0, 1)
    assert e.length_m[p, 0] == pytest.approx(expect)
    assert bool(e.is_corner[p, 0])


def test_dead_time_only_for_the_transmitter(ring: SensorRing) -> None:
    env = Environment.from_segments([((0.4, -3.0), (0.4, 3.0))])  # 0.15 m from sensor 0
    e = simulate_echoes(ring, env, Pose2(0.0, 0.0, 0.0))
    assert e.n_echoes[path(ring, 0, 0)] == 0
    a = math.radians(15.0)
    rx = np.array([0.25 * math.cos(a), 0.25 * math.sin(a)])
    expect = float(np.hypot(0.8 - rx[0] - 0.25, rx[1]))
    assert e.length_m[path(ring, 0, 1), 0] == pytest.approx(expect)
    assert e.length_m[path(ring, 0, 1), 0] < 0.4
    # 0.21 m away: the direct echo is measured again
    env = Environment.from_segments([((0.46, -3.0), (0.46, 3.0))])
    e = simulate_echoes(ring, env, Pose2(0.0, 0.0, 0.0))
    assert e.length_m[path(ring, 0, 0), 0] == pytest.approx(0.42)


def test_range_shrinks_off_axis() -> None:
    rad = Radiation.for_cone(math.radians(30.0), -3.0)
    assert rad.gain(math.radians(30.0)) == pytest.approx(10 ** (-3 / 20))
    assert rad.gain(0.0) == pytest.approx(1.0)
    r = single()
    # wall at 1.9 m straight ahead: heard; at 1.9 m with the perpendicular 25° off: not
    # (L_max = 4 m · P(25°)² ≈ 3.2 m < 3.8 m)
    for ang, heard in ((0.0, True), (25.0, False)):
        n = math.radians(ang)
        foot = np.array([0.25, 0.0]) + 1.9 * np.array([math.cos(n), math.sin(n)])
        t = np.array([-math.sin(n), math.cos(n)])
        env = Environment.from_segments([(tuple(foot - 3 * t), tuple(foot + 3 * t))])
        e = simulate_echoes(r, env, Pose2(0.0, 0.0, 0.0))
        assert bool(e.n_echoes[0] == 1) == heard
    # reflectivity scales the range
    env = Environment.from_segments([MapSegment((2.15, -3.0), (2.15, 3.0), reflectivity=0.4)])
    assert simulate_echoes(r, env, Pose2(0.0, 0.0, 0.0)).n_echoes[0] == 0


def test_echoes_merge_within_the_pulse() -> None:
    merge = 300e-6 * speed_of_sound(20.0)  # 0.103 m of path
    cand = np.array([[2.0, 2.05, 2.5, np.nan, 3.0, 3.05, 3.2, 3.5]])
    out = _merge(cand, merge, 4, 8)
    assert out.length_m[0].tolist() == [2.0, 2.5, 3.0, 3.2]  # 2.05, 3.05 merged; 3.5 5th
    assert out.feature[0].tolist() == [0, 2, 4, 6]
    # a chain of overlapping echoes is one long echo
    out = _merge(np.array([[1.0, 1.09, 1.18, 1.5]]), merge, 4, 4)
    assert out.length_m[0, :2].tolist() == [1.0, 1.5]


def _brute(
    tx: np.ndarray, rx: np.ndarray, p1: np.ndarray, p2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum of |tx − p| + |p − rx| over p on the segment, by sampling and refinement;
    rows of (M, 2) arrays (or single points, broadcast): (M,) totals, (M, 2) points,
    (M,) whether the minimum is interior to the segment. The sum of distances is convex
    along the segment: the sampled minimum's neighbours bracket the true one, each round
    narrows the bracket 50-fold."""
    tx, rx, p1, p2 = np.broadcast_arrays(*(np.atleast_2d(np.asarray(v, float))
                                          for v in (tx, rx, p1, p2)))
    m = tx.shape[0]
    lo, hi = np.zeros(m), np.ones(m)
    rows = np.arange(m)
    for _ in range(6):
        w = np.linspace(lo, hi, 201, axis=1)  # (M, 201)
        pts = p1[:, None, :] + w[..., None] * (p2 - p1)[:, None, :]
        total = (np.hypot(pts[..., 0] - tx[:, None, 0], pts[..., 1] - tx[:, None, 1])
                 + np.hypot(pts[..., 0] - rx[:, None, 0], pts[..., 1] - rx[:, None, 1]))
        k = np.argmin(total, axis=1)
        step = (hi - lo) / 200
        wk = w[rows, k]
        lo, hi = np.maximum(0.0, wk - 2 * step), np.minimum(1.0, wk + 2 * step)
    interior = (1e-6 < wk) & (wk < 1 - 1e-6)
    return total[rows, k], pts[rows, k], interior


def _off(v: np.ndarray, heading: float) -> float:
    return abs((math.atan2(v[1], v[0]) - heading + math.pi) % (2 * math.pi) - math.pi)


def test_single_walls_match_brute_force(ring: SensorRing) -> None:
    rng = np.random.default_rng(7)
    pos, head = ring.positions, ring.headings
    checked = heard = 0
    for _ in range(25):
        ang = rng.uniform(-math.pi, math.pi)
        dist = rng.uniform(0.4, 1.8)
        n = np.array([math.cos(ang), math.sin(ang)])
        t = np.array([-n[1], n[0]])
        a, b = rng.uniform(-1.5, -0.1), rng.uniform(0.1, 1.5)
        p1, p2 = dist * n + a * t, dist * n + b * t
        env = Environment.from_segments([(tuple(p1), tuple(p2))])
        e = simulate_echoes(ring, env, Pose2(0.0, 0.0, 0.0), attenuation=False)
        totals, qs, interiors = _brute(pos[ring.paths.tx], pos[ring.paths.rx], p1, p2)
        for k in range(ring.paths.count):
            tx, rx = pos[ring.paths.tx[k]], pos[ring.paths.rx[k]]
            total, q, interior = float(totals[k]), qs[k], bool(interiors[k])
            expect = (
                interior
                and _off(q - tx, head[ring.paths.tx[k]]) <= ring.cone / 2
                and _off(q - rx, head[ring.paths.rx[k]]) <= ring.cone / 2
                and total <= 2 * ring.range_max
                and not (ring.paths.tx[k] == ring.paths.rx[k] and total < 2 * ring.range_min)
            )
            # cone edges within 0.1° are ambiguous for the sampled minimiser
            near_edge = min(
                abs(_off(q - tx, head[ring.paths.tx[k]]) - ring.cone / 2),
                abs(_off(q - rx, head[ring.paths.rx[k]]) - ring.cone / 2),
            ) < math.radians(0.1)
            if near_edge:
                continue
            checked += 1
            assert bool(e.n_echoes[k] == 1) == expect, (k, total)
            if expect:
                heard += 1
                assert e.length_m[k, 0] == pytest.approx(total, abs=1e-3)
    assert checked > 3000
    assert heard > 100


def test_group_poses_move_the_transmitters(ring: SensorRing) -> None:
    env = Environment.from_segments([((1.25, -3.0), (1.25, 3.0))])
    poses = np.zeros((ring.count, 3))
    poses[0, 0] = 0.1  # sensor 0 fired when the robot was 0.1 m further ahead
    e = simulate_echoes(ring, env, poses)
    assert e.length_m[path(ring, 0, 0), 0] == pytest.approx(1.8)
    assert e.length_m[path(ring, 1, 1), 0] == pytest.approx(
        simulate_echoes(ring, env, Pose2(0, 0, 0)).length_m[path(ring, 1, 1), 0]
    )


def test_corners_of_a_room_with_a_t_junction_and_an_l_wall() -> None:
    room = [((0, 0), (4, 0)), ((4, 0), (4, 3)), ((4, 3), (0, 3)), ((0, 3), (0, 0))]
    partition = [((2.0, 3.0), (2.0, 2.0))]  # T-junction on the north wall
    lwall = [((1.0, 1.0), (2.0, 1.0)), ((2.0, 1.0), (2.0, 0.5))]  # free-standing L
    env = Environment.from_segments(room + partition + lwall)
    got = {(round(float(x), 3), round(float(y), 3), round(math.degrees(b)), round(math.degrees(h)))
           for (x, y), b, h in zip(env.corners, env.corner_bisector, env.corner_half_opening,
                                   strict=True)}
    assert got == {
        (0.0, 0.0, 45, 45), (4.0, 0.0, 135, 45), (4.0, 3.0, -135, 45), (0.0, 3.0, -45, 45),
        (2.0, 3.0, -135, 45), (2.0, 3.0, -45, 45),  # both sides of the partition
        (2.0, 1.0, -135, 45),  # the L's concave side faces (−x, −y); its convex side no corner
    }


def _first_hit(o: np.ndarray, target: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> float:
    """Distance along the ray o → target to the first segment it meets (inf if none)."""
    d = (target - o) / np.hypot(*(target - o))
    best = math.inf
    for a, b in zip(p1, p2, strict=True):
        s = b - a
        den = d[0] * s[1] - d[1] * s[0]
        if abs(den) < 1e-12:
            continue
        w = a - o
        t = (w[0] * s[1] - w[1] * s[0]) / den
        u = (w[0] * d[1] - w[1] * d[0]) / den
        if t > 1e-9 and -1e-9 <= u <= 1 + 1e-9:
            best = min(best, t)
    return best


@pytest.mark.parametrize("where", [(0.0, 0.0, 0.0), (0.8, 0.8, 1.5707963), (-0.9, 0.3, 3.14159)])
def test_office_matches_an_independent_ray_cast(ring: SensorRing, where: tuple) -> None:
    from sonard.sim.scenarios import load_scenario

    env = load_scenario("office").environment
    pose = Pose2(*where)
    e = simulate_echoes(ring, env, pose, attenuation=False)
    world = pose.to_world(ring.positions)
    head = ring.headings + pose.theta
    half = ring.cone / 2
    merge = 300e-6 * ring.speed_of_sound
    compared = 0
    brute = []  # per segment, over all paths at once
    for s in range(env.segment_count):
        a, b = env.p1[s], env.p2[s]
        u = (b - a) / np.hypot(*(b - a))
        brute.append(_brute(world[ring.paths.tx], world[ring.paths.rx], a - 0.01 * u,
                            b + 0.01 * u))
    for k in range(ring.paths.count):
        i, j = ring.paths.tx[k], ring.paths.rx[k]
        tx, rx = world[i], world[j]
        cands: list[float] = []
        ambiguous = False
        for s in range(env.segment_count):
            a, b = env.p1[s], env.p2[s]
            u = (b - a) / np.hypot(*(b - a))
            total, q, interior = (float(brute[s][0][k]), brute[s][1][k], bool(brute[s][2][k]))
            if not interior:
                continue
            w = float((q - a) @ u)
            if min(abs(w), abs(w - float(np.hypot(*(b - a))))) < 1e-3:
                ambiguous = True  # the specular point is at the segment's end
                continue
            if not 0.0 < w < float(np.hypot(*(b - a))):
                continue
            offs = (_off(q - tx, head[i]), _off(q - rx, head[j]))
            if min(abs(o - half) for o in offs) < math.radians(0.2):
                ambiguous = True
                continue
            if max(offs) > half:
                continue
            if total > 2 * ring.range_max or (i == j and total < 2 * ring.range_min):
                continue
            lt, lr = float(np.hypot(*(q - tx))), float(np.hypot(*(q - rx)))
            ht, hr = _first_hit(tx, q, env.p1, env.p2), _first_hit(rx, q, env.p1, env.p2)
            if ht < lt - 2e-3 or hr < lr - 2e-3:
                continue
            cands.append(total)
        for c in range(env.corner_count):
            cp = env.corners[c]
            offs = (_off(cp - tx, head[i]), _off(cp - rx, head[j]))
            opening = (_off(tx - cp, env.corner_bisector[c]), _off(rx - cp, env.corner_bisector[c]))
            if max(offs) > half or max(opening) >= env.corner_half_opening[c]:
                continue
            lt, lr = float(np.hypot(*(cp - tx))), float(np.hypot(*(cp - rx)))
            total = lt + lr
            if total > 2 * ring.range_max or (i == j and total < 2 * ring.range_min):
                continue
            if _first_hit(tx, cp, env.p1, env.p2) < lt - 2e-3:
                continue
            if _first_hit(rx, cp, env.p1, env.p2) < lr - 2e-3:
                continue
            cands.append(total)
        if ambiguous:
            continue
        cands.sort()
        kept = [x for n, x in enumerate(cands) if n == 0 or x - cands[n - 1] > merge][:4]
        got = [float(v) for v in e.length_m[k] if np.isfinite(v)]
        assert len(got) == len(kept), (k, got, kept)
        np.testing.assert_allclose(got, kept, atol=1e-3)
        compared += len(kept)
    assert compared > 10


def test_simulation_model_of_7_2(ring: SensorRing) -> None:
    from sonard.sim import simulated_distances

    env = Environment.from_segments([((1.25, -3.0), (1.25, 3.0))])
    d = simulated_distances(ring, env, Pose2(0.0, 0.0, 0.0), fill=ring.range_max)
    assert d.shape == (168,)
    assert d[path(ring, 0, 0)] == pytest.approx(1.0)
    s = ring.paths.half_separation[path(ring, 0, 1)]
    m = simulate_echoes(ring, env, Pose2(0, 0, 0)).length_m[path(ring, 0, 1), 0]
    assert d[path(ring, 0, 1)] == pytest.approx(math.sqrt((m / 2) ** 2 - s**2))  # eq. 4.94
    assert d[path(ring, 12, 12)] == ring.range_max  # facing away: no echo, drawn at d_max


def test_reciprocity_and_rigid_motion_invariance(ring: SensorRing) -> None:
    from sonard.sim.scenarios import load_scenario

    env = load_scenario("office").environment
    pose = Pose2(0.25, 0.8, 2.0)
    e = simulate_echoes(ring, env, pose)
    back = ring.paths.index[ring.paths.rx, ring.paths.tx]
    # a static robot: tx → rx and rx → tx travel the same paths (the cones are the same)
    np.testing.assert_allclose(np.nan_to_num(e.length_m), np.nan_to_num(e.length_m[back]))
    # move the world and the robot together: nothing changes
    g = Pose2(-3.0, 7.0, 1.1)
    moved = Environment.from_segments(
        [
            MapSegment(tuple(g.to_world(a)), tuple(g.to_world(b)), reflectivity=float(r))
            for a, b, r in zip(env.p1, env.p2, env.reflectivity, strict=True)
        ]
    )
    e2 = simulate_echoes(ring, moved, g.compose(pose))
    np.testing.assert_allclose(np.nan_to_num(e2.length_m), np.nan_to_num(e.length_m), atol=1e-9)
    assert e.n_echoes.sum() > 20
