"""The vectorised paths of the real-data chain give what the per-item definitions give.

Corner phantoms of many short targets at once (:func:`corner_phantoms`) against the single
test :func:`is_corner_phantom`; the laser lines' batched covariances and O(1) split RMSE
against :func:`line_covariance` + :func:`model_error` and :func:`fit_line`; the scan
matcher's starts run round by round against each start run alone.
"""

from __future__ import annotations

import math

import numpy as np

from sonard.config.extraction import LaserLinesConfig
from sonard.config.localization import ScanMatchConfig
from sonard.cycles.model import LaserScan
from sonard.extraction.laser import (
    _covariances,
    _prefix_rmse,
    extract_laser,
    fit_line,
    line_covariance,
    model_error,
)
from sonard.geometry.lines import Line
from sonard.landmarks.corners import CornerRule, corner_phantoms, is_corner_phantom
from sonard.landmarks.segments import MapLine
from sonard.localization.scanmatch import Reference, _icp, sample_segments


def _line(k: int, p1: np.ndarray, p2: np.ndarray, fixed: bool = False) -> MapLine:
    ln = Line.through((float(p1[0]), float(p1[1])), (float(p2[0]), float(p2[1])))
    d = np.array([-math.sin(ln.theta), math.cos(ln.theta)])
    a, b = (p1, p2) if float(p1 @ d) <= float(p2 @ d) else (p2, p1)
    return MapLine(id=k, rho=ln.rho, theta=ln.theta, cov=None if fixed else np.eye(2) * 1e-4,
                   p1=(float(a[0]), float(a[1])), p2=(float(b[0]), float(b[1])),
                   observations=3, methods=frozenset({"laser"}), first_t=0.0, last_t=0.0)


def _corner_scene(rng: np.random.Generator) -> list[MapLine]:
    """Walls meeting at corners, short pieces near the corners (some phantoms, some not)."""
    out: list[MapLine] = []
    for _ in range(4):
        c = rng.uniform(-4.0, 4.0, 2)
        a = rng.uniform(0.0, math.pi)
        b = a + math.pi / 2 + rng.uniform(-0.4, 0.4)
        for ang in (a, b):
            u = np.array([math.cos(ang), math.sin(ang)])
            out.append(_line(len(out), c + 0.05 * u, c + rng.uniform(1.0, 3.0) * u))
        for _ in range(6):  # short pieces around the corner, in every direction
            m = c + rng.normal(0.0, 0.15, 2)
            ang = rng.uniform(0.0, math.pi)
            u = np.array([math.cos(ang), math.sin(ang)]) * rng.uniform(0.05, 0.35)
            out.append(_line(len(out), m - u, m + u, fixed=bool(rng.random() < 0.1)))
    return out


def test_corner_phantoms_of_all_at_once_equal_the_single_test() -> None:
    rng = np.random.default_rng(7)
    rule = CornerRule()
    flagged = short = 0
    for _ in range(6):
        lines = _corner_scene(rng)
        single = [k for k, s in enumerate(lines) if is_corner_phantom(s, lines, rule)]
        assert corner_phantoms(lines, rule) == single
        flagged += len(single)
        short += sum(0.0 < s.length <= rule.max_length_m and not s.fixed for s in lines)
    assert 5 < flagged < short - 5  # the scenes hold phantoms and short non-phantoms


def _scan(rng: np.random.Generator, n: int = 360) -> LaserScan:
    """A noisy 360° scan of a room with clutter and a few missing beams."""
    ang = -math.pi + 2.0 * math.pi / n * np.arange(n)
    r = 3.0 / np.maximum(np.abs(np.cos(ang)), np.abs(np.sin(ang)) * 1.5)
    r = r + rng.normal(0.0, 0.01, n)
    r[rng.random(n) < 0.03] = np.nan
    r[40:47] = 0.8 + rng.normal(0.0, 0.01, 7)  # a chair leg
    return LaserScan(-math.pi, 2.0 * math.pi / n, r)


def test_laser_covariances_and_split_rmse_equal_the_definitions() -> None:
    rng = np.random.default_rng(3)
    cfg = LaserLinesConfig(line_sigma_m=0.015, line_sigma_theta_rad=0.005)
    scan = _scan(rng)
    ok = np.isfinite(scan.ranges)
    b, r = scan.angles[ok], scan.ranges[ok]
    pts = np.stack([r * np.cos(b), r * np.sin(b)], axis=1)
    rmse = _prefix_rmse(pts)
    for i, j in [(0, 1), (0, 5), (10, 60), (3, 200), (0, pts.shape[0] - 1)]:
        assert math.isclose(rmse(i, j), fit_line(pts[i : j + 1]).rmse, rel_tol=1e-6,
                            abs_tol=1e-12)
    groups = [np.arange(0, 9), np.arange(20, 80), np.arange(100, 103)]
    lines = []
    for idx in groups:
        f = fit_line(pts[idx])
        lines.append((Line.normalized(f.rho, f.theta), idx))
    got = _covariances(lines, pts, b, cfg)
    for (ln, idx), c in zip(lines, got, strict=True):
        want = (line_covariance(ln, pts[idx], b[idx], cfg.range_sigma_m)
                + model_error(ln, pts[idx], cfg.line_sigma_m, cfg.line_sigma_theta_rad))
        assert np.allclose(c, want, rtol=1e-9, atol=0.0)
    out = extract_laser(scan, cfg)
    assert sum(not ln.pseudo for ln in out) >= 4
    assert all(np.all(np.linalg.eigvalsh(ln.cov) > 0.0) for ln in out)


def test_icp_starts_in_lockstep_end_where_each_start_alone_ends() -> None:
    room = np.array([
        [[-3.0, -2.0], [6.0, -2.0]], [[6.0, -2.0], [6.0, 1.5]], [[6.0, 1.5], [1.0, 1.5]],
        [[1.0, 1.5], [1.0, 4.0]], [[1.0, 4.0], [-3.0, 4.0]], [[-3.0, 4.0], [-3.0, -2.0]],
    ])
    p = ScanMatchConfig()
    ref = Reference(room, p.spacing_m)
    pose = np.array([0.4, -0.2, 0.1])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    scan = sample_segments((room - pose[:2]) @ np.array([[c, -s], [s, c]]), p.spacing_m)
    starts = [pose + [0.1, -0.05, 0.03], pose + [0.1, -0.05, 0.03 + 1e-7],
              pose + [-0.15, 0.1, -0.08]]
    both = _icp(scan, ref, starts, p)
    alone = [_icp(scan, ref, [x0], p) for x0 in starts]
    assert both is not None
    assert all(a is not None for a in alone)
    best = max((a for a in alone if a is not None), key=lambda a: a[2])
    assert np.allclose(both[0], best[0], atol=1e-6)
    assert np.allclose(both[0], pose, atol=1e-3)
