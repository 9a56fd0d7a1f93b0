"""Laser split-and-merge (4.2) on ray-cast room scans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.extraction import ExtractionConfig, LaserLinesConfig
from sonard.cycles.model import Cycle, LaserScan
from sonard.extraction import extract
from sonard.extraction.laser import extract_laser, fit_line, line_covariance, split_groups
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line

Wall = tuple[tuple[float, float], tuple[float, float]]

ROOM: list[Wall] = [
    ((2.0, -1.5), (2.0, 1.0)),
    ((2.0, 1.0), (-1.0, 1.0)),
    ((-1.0, 1.0), (-1.0, -1.5)),
    ((-1.0, -1.5), (2.0, -1.5)),
]
BOX: list[Wall] = [  # a box in front of the wall x = 2; only its face x = 1 is seen
    ((1.0, 0.2), (1.3, 0.2)),
    ((1.3, 0.2), (1.3, -0.2)),
    ((1.3, -0.2), (1.0, -0.2)),
    ((1.0, -0.2), (1.0, 0.2)),
]


def raycast(
    walls: list[Wall], n: int = 720, start: float = -math.pi, noise: float = 0.0, seed: int = 0
) -> LaserScan:
    """Nearest hit of each beam of a 360° scan from the origin."""
    ang = start + 2.0 * math.pi / n * np.arange(n)
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    best = np.full(n, np.inf)
    for a, b in walls:
        p, d = np.array(a), np.array(b) - np.array(a)
        det = -u[:, 0] * d[1] + u[:, 1] * d[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (-p[0] * d[1] + p[1] * d[0]) / det  # along the beam
            w = (u[:, 0] * p[1] - u[:, 1] * p[0]) / det  # along the wall
        hit = (np.abs(det) > 1e-12) & (s > 0) & (w >= 0) & (w <= 1)
        best = np.where(hit & (s < best), s, best)
    r = np.where(np.isfinite(best), best, np.nan)
    if noise:
        r = r + np.random.default_rng(seed).normal(0.0, noise, n)
    return LaserScan(start, 2.0 * math.pi / n, r)


def real(lines: list[ExtractedLine]) -> list[ExtractedLine]:
    return [ln for ln in lines if not ln.pseudo]


def matches(ln: ExtractedLine, wall: Wall, drho: float = 0.01, dth: float = 1.0) -> bool:
    t = Line.through(*wall)
    d = abs(math.remainder(ln.line.theta - t.theta, 2.0 * math.pi))
    return abs(ln.line.rho - t.rho) <= drho and math.degrees(d) <= dth


def test_fit_line_closed_form_matches_eigen_solution() -> None:
    rng = np.random.default_rng(3)
    t = rng.uniform(-1.0, 1.0, 50)
    pts = np.stack([0.7 + 0.3 * t, -0.4 + t], axis=1) + rng.normal(0.0, 0.01, (50, 2))
    f = fit_line(pts)
    d = pts - pts.mean(axis=0)
    w, v = np.linalg.eigh(d.T @ d)
    normal = v[:, 0]
    assert abs(abs(math.cos(f.theta) * normal[0] + math.sin(f.theta) * normal[1]) - 1.0) < 1e-9
    assert f.rmse == pytest.approx(math.sqrt(w[0] / 50.0), rel=1e-9)
    resid = pts @ np.array([math.cos(f.theta), math.sin(f.theta)]) - f.rho
    assert f.rmse == pytest.approx(float(np.sqrt(np.mean(resid**2))), rel=1e-9)


def test_room_with_box_real_and_pseudo_segments() -> None:
    lines = extract_laser(raycast(ROOM + BOX, noise=0.003), LaserLinesConfig())
    reals = real(lines)
    assert len(reals) == 6  # four walls (x = 2 seen in two pieces) ... and the box front
    for w in [ROOM[1], ROOM[2], ROOM[3], BOX[3]]:
        assert sum(matches(ln, w) for ln in reals) == 1
    assert sum(matches(ln, ROOM[0]) for ln in reals) == 2
    pseudo = [ln for ln in lines if ln.pseudo]
    assert len(pseudo) == 2  # along the beams past the box's edges
    assert all(ln.line.rho < 0.4 for ln in pseudo)
    # corners at the intersections of consecutive lines
    corners = {(round(x, 2), round(y, 2)) for ln in lines for x, y in (ln.p1, ln.p2)}
    for c in [(2.0, 1.0), (-1.0, 1.0), (-1.0, -1.5), (2.0, -1.5)]:
        assert any(math.dist(c, k) < 0.03 for k in corners)
    for ln in lines:
        assert abs(float(ln.line.distance(np.array(ln.p1)))) < 1e-9
        assert ln.paths == ()
        assert ln.method == "laser"


@pytest.mark.parametrize("start_deg", [-180.0, -90.0, 0.0, 37.0])
def test_wrap_around_fusion(start_deg: float) -> None:
    """Wherever the scan starts, the wall it starts on comes out as one line."""
    scan = raycast(ROOM, start=math.radians(start_deg), noise=0.002)
    reals = real(extract_laser(scan, LaserLinesConfig()))
    assert len(reals) == 4
    for w in ROOM:
        assert sum(matches(ln, w) for ln in reals) == 1


def test_split_groups_share_dividing_points() -> None:
    pts = np.array(
        [[1.0, y] for y in np.linspace(-1, 1, 21)] + [[x, 1.0] for x in np.linspace(0.9, -1, 20)]
    )
    groups = split_groups(pts, 0.02)
    assert groups[0][0] == 0
    assert groups[-1][1] == len(pts) - 1
    for (_, j), (i, _) in zip(groups, groups[1:], strict=False):
        assert i == j
    assert len(groups) == 2


def test_scanner_transition_pseudo_segment() -> None:
    """Two antipodal scanners: the samples either side of their seam at 0° (a gap) lie on
    different surfaces; the segment bridging them is pseudo, the walls are not."""
    walls: list[Wall] = [
        ((1.5, -2.0), (1.5, 0.0)),
        ((1.5, 0.0), (2.0, 0.0)),
        ((2.0, 0.0), (2.0, 2.0)),
    ]
    walls += [((2.0, 2.0), (-1.5, 2.0)), ((-1.5, 2.0), (-1.5, -2.0)), ((-1.5, -2.0), (1.5, -2.0))]
    scan = raycast(walls)
    ang = scan.angles
    r = scan.ranges.copy()
    r[np.abs(np.remainder(ang + math.pi, 2 * math.pi) - math.pi) < math.radians(1.2)] = np.nan
    scan = LaserScan(scan.angle_min, scan.angle_increment, r)
    cfg = LaserLinesConfig(transitions_deg=[0.0, 180.0], pseudo_rho_m=0.0)
    lines = extract_laser(scan, cfg)
    pseudo = [ln for ln in lines if ln.pseudo]
    # The no-return run at the seam at 0° breaks the groups and is bridged by a pseudo
    # segment, with or without the configured transitions.
    assert len(pseudo) == 1
    assert min(pseudo[0].p1[0], pseudo[0].p2[0]) >= 1.4
    assert len(lines) - len(pseudo) == 5
    plain = extract_laser(scan, LaserLinesConfig(pseudo_rho_m=0.0))
    assert sum(ln.pseudo for ln in plain) == 1


def _spans(ln: ExtractedLine, y0: float, y1: float, x: float) -> bool:
    """Whether a line segment near x = ``x`` covers part of y ∈ (y0, y1)."""
    ys = sorted([ln.p1[1], ln.p2[1]])
    near = abs(ln.p1[0] - x) < 0.05 and abs(ln.p2[0] - x) < 0.05
    return near and ys[0] < y1 - 0.05 and ys[1] > y0 + 0.05


def test_no_real_segment_across_a_window_without_returns() -> None:
    """The office's east wall x = 3 has 1.5 m of glass (y ∈ [−0.5, 1]) the laser sees through:
    no real segment may span it; a pseudo segment bridges it."""
    from sonard.config.load import load_config
    from sonard.sim.simulator import Simulator

    cfg = load_config(None)
    sim = Simulator(cfg, "office", noise=True, seed=1, path="locations", laser=True)
    for seq in range(17):
        sc = sim.cycle(seq)
        assert sc.laser is not None
        lines = extract_laser(sc.laser, cfg.extraction.laser)
        # to the world frame: the window is at x = 3, y ∈ [−0.5, 1]
        pose = sc.truth
        world = []
        for ln in lines:
            a = pose.to_world(np.array([ln.p1]))[0]
            b = pose.to_world(np.array([ln.p2]))[0]
            world.append((ln, (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))))
        for ln, a, b in world:
            moved = ExtractedLine(ln.method, ln.line, ln.cov, a, b, (), ln.pseudo)
            if _spans(moved, -0.5, 1.0, 3.0):
                assert ln.pseudo, f"cycle {seq}: real segment {a}–{b} across the window"
        assert any(ln.pseudo and _spans(
            ExtractedLine(ln.method, ln.line, ln.cov, a, b, (), True), -0.5, 1.0, 3.0
        ) for ln, a, b in world)


def test_scan_breaks_at_gaps_not_at_single_dropouts() -> None:
    scan = raycast(ROOM, noise=0.002)
    r = scan.ranges.copy()
    r[100] = np.nan  # one dropout on a wall: no break
    scan1 = LaserScan(scan.angle_min, scan.angle_increment, r)
    assert len(real(extract_laser(scan1, LaserLinesConfig()))) == 4
    r[100:104] = np.nan  # four beams without return: a break
    scan2 = LaserScan(scan.angle_min, scan.angle_increment, r)
    lines = extract_laser(scan2, LaserLinesConfig())
    assert len(real(lines)) == 5
    assert sum(ln.pseudo for ln in lines) == 1


def test_covariance_matches_monte_carlo() -> None:
    wall: Wall = ((1.5, -1.0), (1.5, 1.5))
    sigma = 0.01
    est = []
    pred = None
    for seed in range(150):
        scan = raycast([wall], noise=sigma, seed=seed)
        ok = np.isfinite(scan.ranges)
        pts = scan.points()
        f = fit_line(pts)
        line = Line.normalized(f.rho, f.theta)
        est.append((line.rho, line.theta))
        if pred is None:
            pred = line_covariance(line, pts, scan.angles[ok], sigma)
    e = np.array(est)
    assert pred is not None
    emp = np.cov(e.T)
    assert emp[0, 0] == pytest.approx(pred[0, 0], rel=0.35)
    assert emp[1, 1] == pytest.approx(pred[1, 1], rel=0.35)
    assert np.sign(emp[0, 1]) == np.sign(pred[0, 1])


def test_dispatcher_runs_laser_only_with_a_scan() -> None:
    from sonard.config.sensors import SensorsConfig

    ring = SensorsConfig().ring()
    empty = Cycle.from_echo_lists(0, 0.0, [], ring.count)
    assert extract(empty, ring, ExtractionConfig(), ["laser"]) == []
    with_scan = Cycle.from_echo_lists(0, 0.0, [], ring.count, laser=raycast(ROOM))
    lines = extract(with_scan, ring, ExtractionConfig(), ["laser"])
    assert len(real(lines)) == 4
