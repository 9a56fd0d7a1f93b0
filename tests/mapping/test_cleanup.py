"""Map cleanup: corner phantoms, short duplicates, robust extent; observable wall length."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.mapping import MappingConfig
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization.types import PoseEstimate
from sonard.mapping.corners import CornerRule, absorbs, is_corner_phantom
from sonard.mapping.fusion import MapLine, robust_extent
from sonard.mapping.global_map import GlobalMap
from sonard.mapping.quality import map_quality, observable
from sonard.maps import MapSegment

Wall = tuple[tuple[float, float], tuple[float, float]]
SOUTH: Wall = ((0.0, 0.0), (3.0, 0.0))
WEST: Wall = ((0.0, 3.0), (0.0, 0.0))


def est(x: float, y: float, th: float = 0.0) -> PoseEstimate:
    return PoseEstimate(Pose2(x, y, th), np.diag([1e-6, 1e-6, 1e-7]))


def phantom_of(corner: tuple[float, float], robot: tuple[float, float], half: float,
               shift: float = 0.0) -> Wall:
    """The corner echo's line: through the corner, normal to the robot's bearing to it."""
    d = np.array(corner) - np.array(robot)
    d /= np.linalg.norm(d)
    t = np.array([-d[1], d[0]])
    c = np.array(corner) + shift * t
    a, b = c - half * t, c + half * t
    return (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))


def seg(i: int, a: tuple[float, float], b: tuple[float, float], obs: int = 20,
        cov: float = 1e-4) -> MapLine:
    ln = Line.through(a, b)
    return MapLine(i, ln.rho, ln.theta, np.diag([cov, cov]), a, b, obs, frozenset({"tr"}),
                   0.0, 0.0)


def drive_corner(gm: GlobalMap, observe, extra: list[Wall], rng) -> None:  # type: ignore[no-untyped-def]
    """The robot passes a corner's two walls and sees ``extra`` segments each cycle."""
    for k in range(12):
        e = est(0.6 + 0.05 * k, 0.8 + 0.05 * k)
        x, y = e.pose.x, e.pose.y
        lines = [observe(((x - 0.4, 0.0), (x + 0.4, 0.0)), e.pose, rng, sigma_end=0.0),
                 observe(((0.0, y + 0.4), (0.0, y - 0.4)), e.pose, rng, sigma_end=0.0)]
        lines += [observe(w, e.pose, rng, sigma_theta=0.005, sigma_end=0.0) for w in extra]
        gm.integrate(e, lines, 0.25 * k)
    gm.consolidate()


def test_corner_phantom_is_kept_but_not_published(observe, rng) -> None:  # type: ignore[no-untyped-def]
    ph = phantom_of((0.0, 0.0), (0.8, 1.0), 0.15)
    gm = GlobalMap()
    drive_corner(gm, observe, [ph], rng)
    flagged = [m for m in gm.segments() if m.corner]
    assert len(flagged) == 1
    assert flagged[0].observations == 12  # still merging its repeated echoes
    pub = gm.published()
    assert len(pub) == 2
    for m in pub:
        assert min(abs(math.remainder(m.theta, math.pi / 2)), 1.0) < math.radians(2)
    assert len(gm.to_line_map().segments) == 2
    # 6.5.3 as written: unmerged sonar segments are kept and published
    keep = GlobalMap(MappingConfig(corner_phantoms=False))
    drive_corner(keep, observe, [ph], rng)
    assert len(keep.published()) == 3


def test_real_short_walls_near_a_corner_stay(observe, rng) -> None:  # type: ignore[no-untyped-def]
    stub = ((0.5, 0.0), (0.5, 0.3))  # a short wall piece at right angles to the south wall
    chamfer = ((0.0, 0.5), (0.5, 0.0))  # a real 45° chamfer cuts the corner 0.35 m off it
    oblique = ((1.6, 1.0), (1.8, 1.2))  # a short oblique piece away from any corner
    gm = GlobalMap()
    drive_corner(gm, observe, [stub, chamfer, oblique], rng)
    assert not any(m.corner for m in gm.segments())
    assert len(gm.published()) == 5


def test_phantom_crossing_a_single_mapped_wall() -> None:
    wall = seg(0, (0.0, 2.0), (-2.0, 2.0), obs=50)  # ends where an unmapped wall meets it
    rule = CornerRule()
    ph = seg(1, (0.25, 1.80), (-0.10, 2.10), obs=30)  # ~40° to it, through its end
    assert is_corner_phantom(ph, [wall], rule)
    tee = seg(2, (-1.0, 2.0), (-1.0, 1.6))  # a real wall meeting it at right angles
    assert not is_corner_phantom(tee, [wall], rule)
    touch = seg(3, (-1.0, 2.0), (-1.25, 1.7))  # an oblique real wall ending at it
    assert not is_corner_phantom(touch, [wall], rule)
    short_wall = seg(4, (0.0, 2.0), (-0.4, 2.0))  # walls must be longer than the phantom
    assert not is_corner_phantom(ph, [short_wall], rule)


def test_two_wall_corner_needs_the_line_through_the_corner() -> None:
    south, west = seg(0, *SOUTH), seg(1, *WEST)
    rule = CornerRule()
    on = seg(2, *phantom_of((0.0, 0.0), (1.0, 1.2), 0.12, shift=0.15))  # beside the corner
    assert is_corner_phantom(on, [south, west], rule)
    off = seg(3, *phantom_of((0.1, 0.1), (1.0, 1.0), 0.12))  # 0.14 m inside the corner
    assert not is_corner_phantom(off, [south, west], rule)
    far_walls = [seg(4, (2.0, 0.0), (4.0, 0.0)), seg(5, (0.0, 4.0), (0.0, 2.0))]
    assert not is_corner_phantom(on, far_walls, rule)  # the corner is 2 m from both walls
    assert not is_corner_phantom(on, [south], rule)  # one wall, not crossed


def test_short_duplicate_a_few_degrees_off_is_absorbed(observe, rng) -> None:  # type: ignore[no-untyped-def]
    a = seg(0, (0.0, 1.0), (2.0, 1.0), obs=50, cov=1e-5)
    dup = seg(1, (0.8, 1.01), (1.0, 0.99), obs=2)  # 5.7° off, on the wall
    assert absorbs(a, dup, 0.10, 3 * 0.0628)
    assert not absorbs(dup, a, 0.10, 3 * 0.0628)
    beside = seg(2, (0.8, 1.15), (1.0, 1.13), obs=2)  # 0.14 m off the wall
    assert not absorbs(a, beside, 0.10, 3 * 0.0628)
    beyond = seg(3, (2.3, 1.01), (2.5, 0.99), obs=2)  # past the wall's end
    assert not absorbs(a, beyond, 0.10, 3 * 0.0628)
    gm = GlobalMap(MappingConfig(merge_gate_chi2=0.0))
    e = est(1.0, 0.0)
    for k in range(6):
        gm.integrate(e, [observe(((0.0, 1.0), (2.0, 1.0)), e.pose, rng, sigma_end=0.0)], k)
    gm.integrate(e, [observe(((0.8, 1.01), (1.0, 0.99)), e.pose)] * 2, 6.0)
    gm.consolidate()
    [m] = gm.segments()
    assert m.observations == 8


def test_published_extent_ignores_a_stray_end_point(observe, rng) -> None:  # type: ignore[no-untyped-def]
    wall = ((0.0, 1.0), (2.0, 1.0))
    ends = {}
    for stray in (0.0, 0.05):
        gm = GlobalMap(MappingConfig(extent_stray_m=stray))
        e = est(1.0, 0.0)
        for k in range(40):
            gm.integrate(e, [observe(wall, e.pose, rng, sigma_rho=0.0, sigma_theta=0.0,
                                     sigma_end=0.01)], 0.1 * k)
        gm.integrate(e, [observe(((1.0, 1.0), (2.3, 1.0)), e.pose)], 4.0)  # 0.3 m overshoot
        gm.consolidate()
        [m] = gm.published()
        ends[stray] = max(m.p1[0], m.p2[0])
        assert max(gm.segments()[0].p1[0], gm.segments()[0].p2[0]) == pytest.approx(2.3)
    assert ends[0.0] == pytest.approx(2.3)  # 6.4.1: the outermost projection
    assert ends[0.05] == pytest.approx(2.0, abs=0.04)  # the stray is dropped, the end stays
    line = Line(1.0, math.pi / 2)
    pts = np.array([[x, 1.0] for x in (-0.3, 0.0, 0.01, 0.02, 1.0, 1.01, 1.3, 1.32)])
    q1, q2 = robust_extent(line, pts, 0.05)
    assert sorted((q1[0], q2[0])) == pytest.approx([0.0, 1.32])  # two ends close: kept
    q1, q2 = robust_extent(line, pts[[0, 6]], 0.05)
    assert sorted((q1[0], q2[0])) == pytest.approx([-0.3, 1.3])  # two points: nothing dropped


def test_observable_needs_range_line_of_sight_and_facing() -> None:
    walls = [MapSegment((-1.0, 2.0), (1.0, 2.0)),  # wall ahead, 2 m long
             MapSegment((-0.25, 1.0), (0.25, 1.0)),  # a screen in front of its middle
             MapSegment((-1.0, -5.0), (1.0, -5.0))]  # out of range
    path = np.array([[x, 0.0] for x in np.linspace(-0.5, 0.5, 101)])
    pts, w, ok = observable(walls, path, 2.5)
    wall = np.abs(pts[:, 1] - 2.0) < 1e-9
    seen = float(w[wall & ok].sum())
    assert seen == pytest.approx(1.0 - 0.5, abs=0.03)  # |x| ≤ 0.5 except behind the screen
    assert not ok[np.abs(pts[:, 1] + 5.0) < 1e-9].any()
    assert float(w[(np.abs(pts[:, 1] - 1.0) < 1e-9) & ok].sum()) == pytest.approx(0.5, abs=0.02)
    # sensors facing away see nothing
    _, _, back = observable(walls, path, 2.5, headings=np.full(len(path), -math.pi / 2),
                            half_width=0.3)
    assert not back[wall].any()
    q = map_quality([MapSegment((-0.5, 2.01), (-0.25, 2.01))], walls, positions=path,
                    reach_m=2.5)
    assert q.observable_length_m == pytest.approx(1.0, abs=0.03)
    # x −0.5 … −0.25 is observable and mapped; −0.55 … −0.2 is mapped (5 cm tolerance)
    assert q.mapped_share_observable == pytest.approx(0.25 / 1.0, abs=0.02)
    assert q.mapped_share == pytest.approx(0.35 / 4.5, abs=0.005)
