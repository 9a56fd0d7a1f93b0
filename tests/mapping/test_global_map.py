"""Global map building: fusion, separation, extent, round trip, bounded size."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonard.config.mapping import MappingConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization.types import PoseEstimate
from sonard.mapping.global_map import GlobalMap
from sonard.mapping.transform import line_to_world
from sonard.maps import LineMap, MapSegment, load_map, write_map

POSE_COV = np.diag([1e-4, 1e-4, 1e-5])


def est(x: float, y: float, th: float, cov: np.ndarray = POSE_COV) -> PoseEstimate:
    return PoseEstimate(Pose2(x, y, th), cov)


def on_wall(m_line: Line, wall: tuple[tuple[float, float], tuple[float, float]],
            tol_rho: float = 0.05, tol_theta: float = math.radians(3)) -> bool:
    ref = Line.through(*wall)
    dt = abs(math.remainder(m_line.theta - ref.theta, math.pi))
    d = np.abs(m_line.distance(np.array(wall)))
    return dt < tol_theta and float(d.max()) < tol_rho


def test_two_noisy_observations_fuse_into_one(observe, rng) -> None:  # type: ignore[no-untyped-def]
    wall = ((2.0, -1.0), (2.0, 1.0))
    gm = GlobalMap()
    poses = [est(0.0, 0.0, 0.0), est(0.2, 0.1, 0.1)]
    obs_covs = []
    for k, e in enumerate(poses):
        ln = observe(wall, e.pose, rng)
        _, cw = line_to_world(ln.line, ln.cov, e.pose, e.cov)
        obs_covs.append(cw)
        gm.integrate(e, [ln], float(k))
    gm.consolidate()
    segs = gm.segments()
    assert len(segs) == 1
    m = segs[0]
    assert m.observations == 2
    assert m.cov is not None
    for cw in obs_covs:
        assert m.cov[0, 0] < cw[0, 0]
        assert m.cov[1, 1] < cw[1, 1]
        assert np.linalg.det(m.cov) < np.linalg.det(cw)
    assert on_wall(m.line, wall)
    [t] = gm.targets()
    assert t.observations == 2
    assert t.cov is not None


def test_single_observation_is_kept_but_not_published(observe) -> None:  # type: ignore[no-untyped-def]
    gm = GlobalMap()
    gm.integrate(est(0, 0, 0, np.zeros((3, 3))), [observe(((2.0, -1.0), (2.0, 1.0)),
                                                          Pose2(0, 0, 0))], 0.0)
    gm.consolidate()
    assert len(gm) == 1
    assert gm.targets() == []


@pytest.mark.parametrize("fusion", ["clustering", "regression"])
def test_parallel_walls_03m_apart_stay_separate(observe, rng, fusion) -> None:  # type: ignore[no-untyped-def]
    walls = [((0.0, 1.0), (3.0, 1.0)), ((0.0, 1.3), (3.0, 1.3))]
    gm = GlobalMap(MappingConfig(fusion=fusion))
    for k in range(40):
        e = est(0.5 + 0.05 * k, 0.0, rng.normal(0, 0.01))
        gm.integrate(e, [observe(w, e.pose, rng) for w in walls], 0.25 * k)
        if k % 4 == 3:
            gm.consolidate()
    gm.consolidate()
    pub = gm.published()
    assert len(pub) == 2
    for w in walls:
        matches = [m for m in pub if on_wall(m.line, w, tol_rho=0.05)]
        assert len(matches) == 1
        assert matches[0].length > 2.5


@pytest.mark.parametrize("fusion", ["clustering", "regression"])
def test_wall_seen_in_pieces_merges_its_extent(observe, rng, fusion) -> None:  # type: ignore[no-untyped-def]
    wall = ((0.0, 1.0), (4.0, 1.0))
    gm = GlobalMap(MappingConfig(fusion=fusion))
    # two far pieces first (separate), then a bridging piece, then each again
    pieces = [(0.0, 1.0), (3.0, 4.0), (0.9, 3.1), (0.0, 1.0), (3.0, 4.0), (0.9, 3.1)]
    for k, (a, b) in enumerate(pieces):
        e = est(0.5 * (a + b), 0.0, 0.0)
        gm.integrate(e, [observe(((a, 1.0), (b, 1.0)), e.pose, rng, sigma_end=0.0)], float(k))
        if k == 1:
            assert len(gm) == 2
    gm.consolidate()
    pub = gm.published()
    assert len(pub) == 1
    m = pub[0]
    assert on_wall(m.line, wall)
    xs = sorted([m.p1[0], m.p2[0]])
    assert xs[0] == pytest.approx(0.0, abs=0.1)
    assert xs[1] == pytest.approx(4.0, abs=0.1)
    assert m.observations == 6


def test_consolidate_merges_overlapping_map_segments(observe) -> None:  # type: ignore[no-untyped-def]
    gm = GlobalMap()
    e = est(0.0, 0.0, 0.0, np.zeros((3, 3)))
    gm.integrate(e, [observe(((0.0, 1.0), (1.0, 1.0)), e.pose)], 0.0)
    gm.integrate(e, [observe(((3.0, 1.0), (4.0, 1.0)), e.pose)], 0.0)
    gm.integrate(e, [observe(((0.5, 1.0), (3.5, 1.0)), e.pose)], 0.0)  # merges into one side
    assert len(gm) == 2
    gm.consolidate()
    assert len(gm) == 1
    m = gm.segments()[0]
    assert m.observations == 3
    assert m.length == pytest.approx(4.0, abs=1e-6)


def test_distinct_walls_at_a_corner_and_a_doorway_stay_apart(observe) -> None:  # type: ignore[no-untyped-def]
    walls = [((0.0, 2.0), (2.0, 2.0)), ((2.9, 2.0), (5.0, 2.0)), ((5.0, 2.0), (5.0, -1.0))]
    gm = GlobalMap()
    for k in range(8):
        e = est(1.0 + 0.3 * k, 0.0, 0.0, np.zeros((3, 3)))
        gm.integrate(e, [observe(w, e.pose) for w in walls], float(k))
        gm.consolidate()
    pub = gm.published()
    assert len(pub) == 3
    for w in walls:
        [m] = [m for m in pub if on_wall(m.line, w, 0.01)
               and abs(m.length - math.dist(*w)) < 1e-6]
        assert m.observations == 8


def test_laser_unmerged_discarded_sonar_kept_pseudo_ignored(observe) -> None:  # type: ignore[no-untyped-def]
    gm = GlobalMap(MappingConfig(laser_unmerged_ttl_s=1.0))
    e = est(0.0, 0.0, 0.0)
    sonar = observe(((2.0, -1.0), (2.0, 1.0)), e.pose, method="psc")
    laser = observe(((-2.0, -1.0), (-2.0, 1.0)), e.pose, method="laser")
    p = observe(((0.0, 3.0), (1.0, 3.0)), e.pose, method="laser")
    pseudo = ExtractedLine("laser", p.line, p.cov, p.p1, p.p2, pseudo=True)
    gm.integrate(e, [sonar, laser, pseudo], 0.0)
    assert len(gm) == 2
    gm.consolidate(5.0)
    [m] = gm.segments()
    assert m.methods == {"psc"}


def test_prior_segments_without_cov_are_stationary(observe, rng) -> None:  # type: ignore[no-untyped-def]
    prior = LineMap((MapSegment((2.0, -1.0), (2.0, 1.0)),))
    gm = GlobalMap.from_line_map(prior)
    for k in range(10):
        e = est(0.0, 0.0, 0.0)
        gm.integrate(e, [observe(((2.03, -1.5), (2.03, 0.5)), e.pose, rng)], float(k))
        gm.consolidate()
    [t] = gm.targets()
    assert t.cov is None
    assert t.line.rho == pytest.approx(2.0)
    assert t.line.theta == pytest.approx(0.0)
    assert min(t.p1[1], t.p2[1]) < -1.3  # the extent grew
    assert t.observations == 10


def test_round_trip_through_the_map_file(observe, rng, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    walls = [((0.0, 2.0), (3.0, 2.0)), ((3.0, 2.0), (3.0, -1.0))]
    gm = GlobalMap()
    for k in range(6):
        e = est(0.2 * k, 0.0, 0.01 * k)
        gm.integrate(e, [observe(w, e.pose, rng) for w in walls], float(k))
    gm.consolidate()
    lm = gm.to_line_map()
    assert len(lm.segments) == 2
    for s in lm.segments:
        assert s.cov is not None
        assert s.observations == 6
        assert s.source == "psc"
        assert {"rho_m", "theta_rad"} <= set(s.extra)
    f = tmp_path / "map.json"
    write_map(f, lm)
    back = GlobalMap.from_line_map(load_map(f))
    lm2 = back.to_line_map()
    assert len(lm2.segments) == len(lm.segments)
    for a, b in zip(lm.segments, lm2.segments, strict=True):
        assert a.p1 == pytest.approx(b.p1, abs=1e-12)
        assert a.p2 == pytest.approx(b.p2, abs=1e-12)
        assert np.allclose(a.cov, b.cov, rtol=0, atol=1e-15)
        assert a.observations == b.observations
        assert a.source == b.source
        assert a.extra["rho_m"] == pytest.approx(b.extra["rho_m"], abs=1e-12)
    # a continued SLAM map: targets keep their covariance; a prior without cov stays fixed
    assert all(t.cov is not None for t in back.targets())


def test_prior_round_trip_keeps_extras(tmp_path: Path) -> None:
    prior = LineMap((MapSegment((0.0, 0.0), (4.0, 0.0), laser_visible=False, reflectivity=0.5,
                                extra={"name": "glass"}),))
    lm = GlobalMap.from_line_map(prior).to_line_map()
    [s] = lm.segments
    assert not s.laser_visible
    assert s.reflectivity == 0.5
    assert s.extra["name"] == "glass"
    assert s.cov is None
    assert s.observations is None
    assert s.source is None
    f = tmp_path / "m.json"
    write_map(f, lm)
    [s2] = load_map(f).segments
    assert s2.extra["name"] == "glass"
    assert not s2.laser_visible


def test_map_size_bounded_over_1000_observations(observe, rng) -> None:  # type: ignore[no-untyped-def]
    walls = [((-2.0, 2.0), (3.0, 2.0)), ((3.0, 2.0), (3.0, -2.0)), ((3.0, -2.0), (-2.0, -2.0)),
             ((-2.0, -2.0), (-2.0, 2.0))]
    gm = GlobalMap()
    sizes = []
    for k in range(1000):
        x, y, th = rng.normal(0, 0.02), rng.normal(0, 0.02), rng.normal(0, 0.01)
        e = est(x, y, th)
        gm.integrate(e, [observe(w, e.pose, rng, sigma_end=0.05) for w in walls], 0.25 * k)
        if k % 4 == 3:
            gm.consolidate()
        sizes.append(len(gm))
    assert max(sizes[100:]) <= max(sizes[:100])
    assert len(gm.published()) == 4
    assert len(gm) <= 8
    assert sum(m.observations for m in gm.segments()) == 4000
    for w in walls:
        [m] = [m for m in gm.published() if on_wall(m.line, w)]
        assert m.observations > 900
        assert m.cov is not None
        assert m.cov[0, 0] >= 0.005**2 * 0.999


def test_similar_merge_joins_a_few_degrees_apart_but_not_parallel_walls() -> None:
    from sonard.mapping.fusion import MapLine, similar_merge

    def seg(i: int, a: tuple[float, float], b: tuple[float, float], obs: int) -> MapLine:
        ln = Line.through(a, b)
        return MapLine(i, ln.rho, ln.theta, np.diag([1e-4, 1e-4]), a, b, obs,
                       frozenset({"tr"}), 0.0, 0.0)

    a = seg(0, (0.0, 1.0), (2.0, 1.0), 10)
    b = seg(1, (0.5, 0.95), (2.5, 1.09), 5)  # 4° off, overlapping
    c = seg(2, (0.0, 1.3), (2.0, 1.3), 10)  # parallel wall 0.3 m away
    d = seg(3, (3.5, 1.0), (4.5, 1.0), 10)  # collinear beyond a 1 m doorway
    out = similar_merge([a, b, c, d], [10], 0.10, 1.5 * 0.0628, 0.4, (0.005, 0.005))
    assert len(out) == 3
    [m] = [m for m in out if m.observations == 15]
    assert on_wall(m.line, ((0.0, 1.0), (2.5, 1.0)), tol_rho=0.05)
    assert max(m.p1[0], m.p2[0]) == pytest.approx(2.5, abs=0.01)


def test_cost_per_line_does_not_grow_with_the_map(observe, rng) -> None:  # type: ignore[no-untyped-def]
    gm = GlobalMap()
    e0 = est(0.0, 0.0, 0.0, np.zeros((3, 3)))
    walls = [((1.3 * i, 1.3 * j), (1.3 * i + 0.8, 1.3 * j + 0.1 * (i % 3)))
             for i in range(40) for j in range(40)]
    for w in walls:
        gm.integrate(e0, [observe(w, e0.pose)] * 2, 0.0)
    gm.consolidate()
    assert len(gm) == len(walls)
    before = gm.comparisons
    local = walls[:10]
    for k in range(50):
        e = est(rng.normal(0, 0.01), rng.normal(0, 0.01), 0.0)
        gm.integrate(e, [observe(w, e.pose, rng) for w in local], 1.0 + k)
    assert (gm.comparisons - before) / (50 * len(local)) <= 12  # a few neighbours, not 1600
    assert len(gm) == len(walls)


def test_integrate_consolidates_every_period(observe) -> None:  # type: ignore[no-untyped-def]
    gm = GlobalMap(MappingConfig(consolidate_period_s=1.0))
    e = est(0.0, 0.0, 0.0, np.zeros((3, 3)))
    gm.integrate(e, [observe(((0.0, 1.0), (1.0, 1.0)), e.pose)], 0.0)
    gm.integrate(e, [observe(((3.0, 1.0), (4.0, 1.0)), e.pose)], 0.25)
    gm.integrate(e, [observe(((0.5, 1.0), (3.5, 1.0)), e.pose)], 0.5)
    assert len(gm) == 2
    gm.integrate(e, [], 1.0)  # one period after the first cycle
    assert len(gm) == 1
    off = GlobalMap(MappingConfig(consolidate_period_s=0.0))
    for k, (a, b) in enumerate([(0.0, 1.0), (3.0, 4.0), (0.5, 3.5)]):
        off.integrate(e, [observe(((a, 1.0), (b, 1.0)), e.pose)], 10.0 * k)
    assert len(off) == 2


@pytest.mark.parametrize("flag", ["second_echo", "refit"])
def test_a_second_echo_or_refit_line_joins_a_segment_but_starts_none(observe, flag) -> None:  # type: ignore[no-untyped-def]
    """Lines of TR's second-echo pass and refit lines (ExtractedLine.seeds_map) may merge into
    a map segment they are similar to, never start one (docs/mapping.md, "Lines that start
    no target"): a spurious one would stay in the map."""
    from dataclasses import replace

    e = est(0.0, 0.0, 0.0)
    wall = ((2.0, -1.0), (2.0, 1.0))
    ghost = replace(observe(((-1.0, 1.5), (1.0, 1.5)), e.pose, method="tr"), **{flag: True})
    gm = GlobalMap()
    for k in range(5):
        gm.integrate(e, [ghost], float(k))
    gm.consolidate()
    assert len(gm) == 0
    assert gm.targets() == []
    # along an existing segment it is one more observation of it
    gm.integrate(e, [observe(wall, e.pose, method="tr")], 5.0)
    gm.integrate(e, [replace(observe(wall, e.pose, method="tr"), **{flag: True})], 6.0)
    [m] = gm.segments()
    assert m.observations == 2
    assert on_wall(m.line, wall)
    # the flag is no part of the record (interfaces.md section 5)
    assert flag not in ghost.as_record()
    assert not ghost.seeds_map
