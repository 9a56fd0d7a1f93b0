"""Coupled SLAM at any map size: only the targets near the robot are in the filter's state,
the others wait in the stored map and come back into it in range (docs/mapping.md,
*Bounded cost*)."""

from __future__ import annotations

import statistics
import time

import numpy as np

from sonard.config.localization import LocalizationConfig
from sonard.config.mapping import MappingConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Segment
from sonard.geometry.pose import Pose2
from sonard.localization.slam import CoupledSlam, segment_distances
from sonard.maps.model import LineMap, MapSegment

ROOM = 3.0  # side of a square room
SPACING = 10.0  # between room centres: a neighbour's walls are beyond the 8 m active radius


def _seen(p1: tuple[float, float], p2: tuple[float, float], pose: Pose2,
          rng: np.random.Generator) -> ExtractedLine:
    """The world segment p1–p2 seen from ``pose`` (robot frame), ρ and θ noisy by 3 mm / mrad."""
    seg = Segment.from_points(p1, p2).transformed(pose.inverse())
    line = seg.line
    noisy = type(line).normalized(line.rho + rng.normal(0.0, 0.003),
                                  line.theta + rng.normal(0.0, 0.003))
    s = Segment.on_line(noisy, seg.p1, seg.p2)
    return ExtractedLine("laser", noisy, np.diag([0.003**2, 0.003**2]), s.p1, s.p2)


def _room(cx: float, cy: float) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    h = 0.5 * ROOM
    c = [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)]
    return [(c[k], c[(k + 1) % 4]) for k in range(4)]


def _building(targets: int) -> LineMap:
    """``targets`` wall segments: square rooms on a grid, room 0 around the origin."""
    walls: list[tuple[tuple[float, float], tuple[float, float]]] = []
    side = int(np.ceil(np.sqrt(targets / 4.0)))
    for k in range(side * side):
        walls += _room(SPACING * (k % side), SPACING * (k // side))
    cov = ((1e-4, 0.0), (0.0, 1e-4))
    return LineMap(tuple(MapSegment(p1=a, p2=b, cov=cov, observations=5, source="laser")
                         for a, b in walls[:targets]))


def _slam(line_map: LineMap) -> CoupledSlam:
    cfg = LocalizationConfig(odom_calibration=False)
    slam = CoupledSlam.from_line_map(line_map, cfg, MappingConfig())
    slam.reset(Pose2(0.0, 0.0, 0.0), np.diag([1e-4, 1e-4, 1e-4]))
    return slam


def test_step_cost_does_not_grow_with_the_map() -> None:
    """Median step time over 200 steps with 1,000 map targets within 3× of that with 50
    (the two filters stepped alternately, so machine load hits both alike)."""
    small, big = _slam(_building(50)), _slam(_building(1000))
    assert len(small) == 50
    assert len(big) == 1000
    rng = np.random.default_rng(3)
    room = _room(0.0, 0.0)
    times: dict[int, list[float]] = {50: [], 1000: []}
    for k in range(200):
        a = 0.4 * np.sin(0.05 * k)
        pose = Pose2(a, 0.5 * a, 0.1 * a)
        lines = [_seen(p, q, pose, rng) for p, q in room]
        for n, slam in ((50, small), (1000, big)):
            t0 = time.perf_counter()
            est = slam.step(0.25 * k, pose, lines)
            times[n].append(time.perf_counter() - t0)
            assert est.matched >= 3
    assert big.active_count == small.active_count == 4  # only room 0 is within 8 m
    ratio = statistics.median(times[1000]) / statistics.median(times[50])
    assert ratio <= 3.0, f"1000 targets: {ratio:.2f}× the step time of 50"


def test_the_map_keeps_growing_beyond_the_state_and_comes_back_into_it() -> None:
    """A corridor of 1 m wall pieces 0.6 m apart (doorways: each its own target) driven 40 m
    out and back with at most 16 targets in the state: every piece is mapped, the state stays
    bounded, and on the way back the pieces mapped on the way out are matched again (the same
    ids) and keep the pose on track."""
    cfg = LocalizationConfig(odom_calibration=False)
    mapping = MappingConfig(max_landmarks=16, active_radius_m=3.0, active_hysteresis_m=1.0)
    slam = CoupledSlam(cfg, mapping)
    slam.reset(Pose2(0.0, 0.0, 0.0))
    rng = np.random.default_rng(5)
    pieces = [((1.6 * k, y), (1.6 * k + 1.0, y)) for k in range(-1, 27) for y in (-1.0, 1.0)]
    pieces += [((1.6 * k + 1.0, y), (1.6 * k + 1.0, 1.4 * y)) for k in range(-1, 27)
               for y in (-1.0, 1.0)]  # the niches' sides: the position along the corridor
    out = [0.1 * k for k in range(400)]
    path = out + out[::-1]
    odom_err = 0.0
    worst = 0.0
    biggest_state = 0
    ids_out: set[int] = set()
    for k, x in enumerate(path):
        back = k >= len(out)
        truth = Pose2(x, 0.0, 0.0)
        odom_err += 0.002 if k > 0 else 0.0  # the odometry gains 2 mm a step
        odom = Pose2(x + odom_err, 0.0, 0.0)
        seen = [_seen(p, q, truth, rng) for p, q in pieces
                if abs(0.5 * (p[0] + q[0]) - x) < 2.5]
        slam.step(0.25 * k, odom, seen)
        biggest_state = max(biggest_state, slam.active_count)
        if not back:
            ids_out = {m.id for m in slam.map_lines()}
        else:
            worst = max(worst, abs(slam.pose.x - x))
    assert biggest_state <= 16 + 2  # the cap, plus this cycle's new targets before the trim
    assert len(slam) >= 100  # the 104 pieces the robot came within 2.5 m of
    assert slam.active_count <= 16
    assert len(ids_out) >= 100
    back_ids = {lm.id for lm in slam._marks}
    assert back_ids <= ids_out  # the pieces near the start are the old targets, back again
    assert worst < 0.15, f"pose off by {worst:.3f} m on the way back"
    built = slam.to_line_map()
    assert len(built.segments) == len(slam)
    true_seg = np.array(pieces, dtype=np.float64)
    # the first 10 m, mapped before the pose drifted (SLAM drift grows along the corridor,
    # as much with the whole map in the state), and matched again on the way back
    ends = [e for s in built.segments for e in (s.p1, s.p2) if e[0] < 10.0]
    off = np.array([segment_distances(np.array(e), true_seg).min() for e in ends])
    assert len(ends) >= 40
    assert np.mean(off < 0.05) >= 0.95, f"{np.mean(off < 0.05):.2f} of the ends within 5 cm"


def _corridor(slam: CoupledSlam, steps: int) -> None:
    """Down a corridor of 1 m wall pieces: targets leave and enter the state every few steps."""
    rng = np.random.default_rng(7)
    pieces = [((1.6 * k, y), (1.6 * k + 1.0, y)) for k in range(-1, 12) for y in (-1.0, 1.0)]
    path = [0.1 * k for k in range(steps // 2)]
    for k, x in enumerate(path + path[::-1]):
        truth = Pose2(x, 0.0, 0.0)
        seen = [_seen(p, q, truth, rng) for p, q in pieces
                if abs(0.5 * (p[0] + q[0]) - x) < 2.5]
        slam.step(0.25 * k, Pose2(x + 0.001 * k, 0.0, 0.0), seen)


def _corridor_slam(defer: bool) -> CoupledSlam:
    mapping = MappingConfig(max_landmarks=8, active_radius_m=2.0, active_hysteresis_m=0.5)
    slam = CoupledSlam(LocalizationConfig(odom_calibration=False), mapping)
    slam.reset(Pose2(0.0, 0.0, 0.0))
    slam.defer_target_checks = defer
    return slam


def test_the_window_checked_once_gives_the_same_state(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Targets leaving and entering the state in one cycle: the covariance checked once for
    both changes, after each, or (the check failing) undone and redone give the same state."""
    import sonard.localization.slam as slam_module

    runs = {}
    for name, defer in (("once", True), ("each", False)):
        runs[name] = _corridor_slam(defer)
        _corridor(runs[name], 160)
    both = []
    original = CoupledSlam._activate

    def counted(self, enter, check=True):  # type: ignore[no-untyped-def]
        if check and enter.size and len(self._stored) > 0:
            both.append(1)
        return original(self, enter, check)

    monkeypatch.setattr(CoupledSlam, "_activate", counted)
    monkeypatch.setattr(slam_module.np, "array_equal", lambda x, y: False)
    runs["redone"] = _corridor_slam(True)
    _corridor(runs["redone"], 160)
    monkeypatch.undo()
    assert both  # targets came back into the state, the check redone
    assert len(runs["once"]) >= 10
    for name in ("each", "redone"):
        np.testing.assert_array_equal(runs[name]._ekf.x, runs["once"]._ekf.x)
        np.testing.assert_array_equal(runs[name]._ekf.p, runs["once"]._ekf.p)
        assert [m.id for m in runs[name]._marks] == [m.id for m in runs["once"]._marks]
        assert len(runs[name]) == len(runs["once"])
