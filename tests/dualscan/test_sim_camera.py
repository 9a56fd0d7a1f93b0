"""The dual-scanner simulator and the camera boundary detection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.dualscan.camera import Camera, EdgeRules, match_boundaries, vertical_edges
from sonard.dualscan.fused import apply_constraints
from sonard.dualscan.geometry import DualScanner
from sonard.dualscan.walls import extract_walls, fix_ends
from sonard.geometry.pose import Pose2
from sonard.sim.dualscan import (
    DualScene,
    ScanNoise,
    Surface,
    rectangular_room,
    render,
    simulate_scan,
    sonar_readings,
    visible_ends,
)

G = DualScanner()
CAM = Camera()
QUIET = ScanNoise(sigma_range_m=0.0, multipath=0.0, pixel_sigma=0.0)


def _one_wall() -> DualScene:
    return DualScene("wall", (Surface((2.0, -8.0), (2.0, 8.0), 150.0),), (Pose2(0, 0, 0),))


def test_sim_situations_and_incidence_limit() -> None:
    rng = np.random.default_rng(0)
    theta, d1, d2 = sonar_readings(_one_wall(), Pose2(0, 0, 0), G, QUIET, rng)
    phi = np.abs(np.remainder(theta + np.pi, 2 * np.pi) - np.pi)
    s = G.separation_m / 2
    # situation 1: perpendicular distances of S1 (y = +s cos θ ...) and S2
    k = int(np.argmin(np.abs(theta - math.radians(5.4))))
    x1 = -s * math.sin(theta[k])
    assert d1[k] == pytest.approx(2.0 - x1, abs=1e-9)
    assert d2[k] == pytest.approx(2.0 + x1, abs=1e-9)
    # situation 2: the beam edge's point: D / cos(φ − β/2)
    k = int(np.argmin(np.abs(theta - math.radians(18.0))))
    assert d1[k] == pytest.approx((2.0 + s * math.sin(theta[k])) / math.cos(theta[k] - G.half_beam))
    # beyond α (and looking away): no echo without multipath
    assert np.all(np.isnan(d1[phi > G.max_incidence_rad]))
    assert np.all(np.isfinite(d1[phi <= G.max_incidence_rad - 1e-6]))
    # the fused distance puts every accepted reading on the wall
    fr = apply_constraints(theta, d1, d2, G)
    np.testing.assert_allclose(fr.points()[:, 0], 2.0, atol=1e-9)


def test_sim_multipath_is_rejected_or_gated() -> None:
    scene = rectangular_room()
    rng = np.random.default_rng(5)
    noise = ScanNoise(multipath=1.0)
    s = simulate_scan(scene, scene.positions[0], G, noise, rng)
    fr = apply_constraints(s.theta, s.d1, s.d2, G)
    rej = fr.rejections()
    assert rej["pair"] + rej["incidence"] > 10  # erroneous readings are caught
    walls = extract_walls(fr, G)
    assert len(walls) == 4
    for w in walls:
        assert min(abs(w.line.rho - r) for r in (1.6, 2.0, 1.2, 1.5)) < 0.02


def test_render_places_a_vertical_edge_at_the_corner_bearing() -> None:
    scene = DualScene("two", (Surface((2.0, -3.0), (2.0, 0.5), 200.0),
                              Surface((2.0, 0.5), (2.0, 3.0), 80.0)), (Pose2(0, 0, 0),))
    img = render(scene, Pose2(0, 0, 0), 0.0, CAM, QUIET, np.random.default_rng(0))
    assert img.shape == (CAM.height_px, CAM.width_px)
    col = CAM.cx_px - CAM.fx_px * 0.5 / 2.0  # tan(bearing) = 0.5 / 2
    row = int(CAM.cy_px)
    assert img[row, int(col) - 2] < 100 < img[row, int(col) + 3]  # dark left, bright right
    edges = vertical_edges(img, CAM)
    assert len(edges) == 1
    assert edges[0].column == pytest.approx(col, abs=0.6)


def _synthetic(edges_at: list[float], greys: list[float], noise: float,
               seed: int) -> np.ndarray:
    """Grey k+1 right of edge k (pixel j covers [j − 0.5, j + 0.5], partial coverage blends);
    a horizontal edge and a short vertical one outside the active window."""
    rng = np.random.default_rng(seed)
    x = np.arange(CAM.width_px)[None, :] + 0.5  # right border of each pixel
    img = np.full((CAM.height_px, CAM.width_px), greys[0])
    for c, gv in zip(edges_at, greys[1:], strict=True):
        frac = np.clip(x - c, 0.0, 1.0)  # partial pixel coverage
        img = img * (1 - frac) + gv * frac
    img[: int(CAM.cy_px) - 20, :] += 40.0  # horizontal edge above the window
    img[:10, 40:] -= 30.0  # vertical edge only in the top rows
    img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("noise", [0.0, 4.0])
def test_vertical_edges_on_a_synthetic_image(noise: float) -> None:
    truth = [70.3, 151.0, 260.6]
    img = _synthetic(truth, [90.0, 170.0, 60.0, 140.0], noise, seed=2)
    edges = vertical_edges(img, CAM)
    assert [e.polarity for e in edges] == [1, -1, 1]
    # pixel j covers [j − 0.5, j + 0.5]: the edge's column is c itself, to a fraction of a pixel
    np.testing.assert_allclose([e.column for e in edges], truth, atol=0.15)


def test_weak_edges_stay_below_the_dynamic_threshold() -> None:
    img = _synthetic([100.0], [120.0, 126.0], 3.0, seed=4)
    assert vertical_edges(img, CAM) == []


def test_matching_across_consecutive_images() -> None:
    # a boundary at bearing 0.1 rad seen in two images taken 18° apart, a spurious edge in one
    b = 0.1
    rules = EdgeRules()
    a0, a1 = 0.0, math.radians(18.0)
    c0 = CAM.cx_px - CAM.fx_px * math.tan(b - a0)
    c1 = CAM.cx_px - CAM.fx_px * math.tan(b - a1)
    i0 = _synthetic([30.0, c0 - 0.5], [200.0, 220.0, 90.0], 2.0, seed=1)
    i1 = _synthetic([c1 - 0.5], [200.0, 90.0], 2.0, seed=3)
    out = match_boundaries([(a0, i0), (a1, i1)], CAM, rules, closed=False)
    assert out.size == 1
    assert out[0] == pytest.approx(b, abs=math.radians(0.1))


def _off(a: tuple[float, float], b: tuple[float, float], m: np.ndarray) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    return abs(dx * (m[1] - a[1]) - dy * (m[0] - a[0])) / math.hypot(dx, dy)


def test_camera_fixes_the_end_points() -> None:
    scene = rectangular_room()
    pose = scene.positions[0]
    rng = np.random.default_rng(11)
    s = simulate_scan(scene, pose, G, ScanNoise(), rng, CAM)
    fr = apply_constraints(s.theta, s.d1, s.d2, G)
    walls = extract_walls(fr, G)
    b = match_boundaries([(float(s.theta[k]), im) for k, im in s.images], CAM)
    assert b.size == 4  # the four corners
    fixed = fix_ends(walls, b)
    for w, f in zip(walls, fixed, strict=True):
        mid = np.mean([w.p1, w.p2], axis=0)
        k = int(np.argmin([_off(sf.p1, sf.p2, mid) for sf in scene.surfaces]))
        truth = visible_ends(scene, pose, k, math.atan2(mid[1], mid[0]))
        assert truth is not None
        err_cam = max(math.dist(f.p1, truth[0]), math.dist(f.p2, truth[1]))
        err_sonar = max(math.dist(w.p1, truth[0]), math.dist(w.p2, truth[1]))
        assert f.camera_ends == (True, True)
        assert err_cam < 0.03
        assert err_sonar > 3 * err_cam


def test_fix_ends_takes_the_boundary_nearest_the_sonar_end_and_respects_occluders() -> None:
    from dataclasses import replace as dc_replace

    from sonard.dualscan.fused import FusedReadings
    from sonard.dualscan.pq import hesse_cov, pq_from_hesse
    from sonard.dualscan.walls import Wall

    u = pq_from_hesse(2.0, 0.0)  # the wall x = 2
    line, cov = hesse_cov(u, np.eye(2) * 1e-6)
    wall = Wall(u=u, cov_pq=np.eye(2) * 1e-6, line=line, cov=cov, p1=(2.0, -0.9),
                p2=(2.0, 0.9), steps=(), history=np.zeros((0, 2)))
    b_hi = math.atan2(0.9, 2.0)
    # boundaries: 5° inside the upper sonar end (the wall's real end: echoes from the end
    # itself stretched the sonar extent), and 20° beyond it; one 30° below the lower end
    bounds = np.array([b_hi - math.radians(5), b_hi + math.radians(20),
                       -b_hi - math.radians(30)])
    (f,) = fix_ends([wall], bounds, inward_rad=math.radians(13))
    assert f.camera_ends == (True, True)
    assert f.p2[1] == pytest.approx(2.0 * math.tan(b_hi - math.radians(5)))
    assert f.p1[1] == pytest.approx(2.0 * math.tan(-b_hi - math.radians(30)))
    # a reading 1 m in front of the wall 10° below the lower end hides the wall beyond it
    n = 1
    fused = FusedReadings(theta=np.array([-b_hi - math.radians(10)]), d1=np.ones(n),
                          d2=np.ones(n), d=np.ones(n), sigma_d=np.ones(n), psi=np.zeros(n),
                          sigma_psi=np.ones(n), side=np.ones(n),
                          situation=np.ones(n, dtype=np.int8),
                          verdict=np.zeros(n, dtype=np.int8))
    (g,) = fix_ends([wall], bounds, fused, inward_rad=math.radians(13))
    assert g.camera_ends == (False, True)
    assert g.p1 == wall.p1
    assert dc_replace(g, camera_ends=(True, True)).p2 == f.p2
