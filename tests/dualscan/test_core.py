"""Song & Tang core maths: constraints, fused distance, EDKF, frame change, similar/merge."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.dualscan.edkf import WallFilter, measurement_terms
from sonard.dualscan.fused import (
    OK,
    REJECT_INCIDENCE,
    REJECT_PAIR,
    REJECT_RANGE,
    apply_constraints,
    fused_distance,
    incidence,
)
from sonard.dualscan.geometry import DualScanner
from sonard.dualscan.merge import PQSegment, merge, merge_all, similar
from sonard.dualscan.pq import (
    frame_change,
    hesse_cov,
    hesse_from_pq,
    jacobian_hesse_wrt_pq,
    jacobian_to_global,
    jacobian_to_global_wrt_pose,
    pq_from_hesse,
    to_global,
)
from sonard.geometry.pose import Pose2

G = DualScanner()


def brute_force_reading(sensor: np.ndarray, axis: float, rho: float, normal: float) -> float:
    """Nearest point of the wall x·cos n + y·sin n = rho inside the beam, by dense sampling."""
    angles = axis + np.linspace(-G.half_beam, G.half_beam, 200001)
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    den = dirs @ np.array([math.cos(normal), math.sin(normal)])
    num = rho - sensor @ np.array([math.cos(normal), math.sin(normal)])
    with np.errstate(divide="ignore"):
        t = num / den
    t = t[(den > 0) & (t > 0)]
    return float(t.min())


def pair_readings(axis: float, rho: float, normal: float) -> tuple[float, float]:
    b = np.array([-math.sin(axis), math.cos(axis)]) * G.separation_m / 2
    return brute_force_reading(b, axis, rho, normal), brute_force_reading(-b, axis, rho, normal)


@pytest.mark.parametrize("phi_deg", [-9.0, -3.0, 0.0, 4.0, 10.5])
def test_fused_distance_situation_1(phi_deg: float) -> None:
    rho, axis = 2.0, 0.3
    normal = axis + math.radians(phi_deg)
    d1, d2 = pair_readings(axis, rho, normal)
    psi, sit = incidence(np.array([d1]), np.array([d2]), G)
    assert sit[0] == 1
    assert psi[0] == pytest.approx(abs(math.radians(phi_deg)), abs=2e-4)
    d = fused_distance(np.array([d1]), np.array([d2]), G)[0]
    assert d == pytest.approx(rho / math.cos(normal - axis), abs=1e-5)  # the axis meets the wall
    # a single transducer's reading misplaces the wall (Fig. 2), the fused one does not
    if abs(phi_deg) > 3:
        assert abs(0.5 * (d1 + d2) - rho / math.cos(normal - axis)) > 1e-3


@pytest.mark.parametrize("phi_deg", [-24.0, -15.0, 12.0, 18.0, 24.5])
def test_fused_distance_situation_2(phi_deg: float) -> None:
    rho, axis = 3.0, -1.0
    normal = axis + math.radians(phi_deg)
    d1, d2 = pair_readings(axis, rho, normal)
    psi, sit = incidence(np.array([d1]), np.array([d2]), G)
    assert sit[0] == 2
    assert psi[0] == pytest.approx(abs(math.radians(phi_deg)), abs=2e-4)
    d = fused_distance(np.array([d1]), np.array([d2]), G)[0]
    assert d == pytest.approx(rho / math.cos(normal - axis), abs=1e-4)
    # the nearer transducer tells the side of the normal
    fr = apply_constraints(np.array([axis]), np.array([d1]), np.array([d2]), G)
    assert fr.side[0] == math.copysign(1.0, phi_deg)


def test_constraint_1_range() -> None:
    fr = apply_constraints(np.zeros(4), np.array([0.25, 1.0, 10.5, math.nan]),
                           np.array([0.35, 1.0, 9.0, 1.0]), G)
    assert list(fr.verdict) == [REJECT_RANGE, OK, REJECT_RANGE, REJECT_RANGE]
    assert fr.rejections() == {"range": 3, "pair": 0, "incidence": 0, "accepted": 1}


def test_constraint_2_pair_consistency() -> None:
    # |d1 − d2| sin(β/2) < S_d: 0.30 / sin 11° = 1.572 m
    lim = G.separation_m / math.sin(G.half_beam)
    fr = apply_constraints(np.zeros(3), np.array([1.0, 1.0, 1.0]),
                           np.array([1.0 + lim + 0.01, 1.0 + lim - 0.01, 1.0]), G)
    assert fr.verdict[0] == REJECT_PAIR
    assert fr.verdict[1] != REJECT_PAIR
    assert fr.rejections()["pair"] == 1


def test_constraint_3_incidence() -> None:
    # readings of walls at 20° and 30° incidence: the second is beyond α = 25°
    a = pair_readings(0.0, 2.0, math.radians(20.0))
    b = pair_readings(0.0, 2.0, math.radians(30.0))
    fr = apply_constraints(np.zeros(2), np.array([a[0], b[0]]), np.array([a[1], b[1]]), G)
    assert list(fr.verdict) == [OK, REJECT_INCIDENCE]
    assert fr.rejections() == {"range": 0, "pair": 0, "incidence": 1, "accepted": 1}
    assert math.isnan(fr.d[1])


def _wall_readings(rho: float, normal: float, noise: float, seed: int = 1):
    rng = np.random.default_rng(seed)
    th = normal + np.radians(np.arange(-24.0, 24.1, 1.8))
    pairs = np.array([pair_readings(t, rho, normal) for t in th])
    pairs += rng.normal(0.0, noise, pairs.shape)
    return th, pairs[:, 0], pairs[:, 1]


def test_edkf_converges_on_known_wall() -> None:
    rho, normal = 1.7, 0.8
    th, d1, d2 = _wall_readings(rho, normal, 0.005)
    fr = apply_constraints(th, d1, d2, G)
    assert fr.accepted.all()
    k0 = 0
    f = WallFilter.from_reading(fr.d[k0], th[k0], fr.psi[k0], fr.side[k0])
    traces = []
    for k in range(th.size):
        f.update(float(fr.d[k]), float(th[k]), float(fr.sigma_d[k]), 1e-4)
        traces.append(np.trace(f.P))
    line, cov = hesse_cov(f.x, f.P)
    assert line.rho == pytest.approx(rho, abs=0.01)
    assert line.theta == pytest.approx(normal, abs=math.radians(1.0))
    assert traces[-1] < traces[0]
    # the covariance is honest: the error within 4 σ
    assert abs(line.rho - rho) < 4 * math.sqrt(cov[0, 0]) + 1e-3


def test_edkf_matches_equations_14_to_16() -> None:
    """WallFilter (filterpy) against eqs. 11–16 written out."""
    rho, normal = 2.5, -2.0
    th, d1, d2 = _wall_readings(rho, normal, 0.01, seed=7)
    fr = apply_constraints(th, d1, d2, G)
    assert fr.accepted.all()
    f = WallFilter.from_reading(fr.d[0], th[0], fr.psi[0], fr.side[0])
    x, p = f.x.reshape(2, 1), f.P
    for k in range(th.size):
        d, t, sd, st = float(fr.d[k]), float(th[k]), float(fr.sigma_d[k]), 2e-3
        f.update(d, t, sd, st)
        pp, qq = float(x[0, 0]), float(x[1, 0])
        c = np.array([[d * math.cos(t), d * math.sin(t)]])  # eq. 12
        y = -(pp * d * math.cos(t) + qq * d * math.sin(t) - 1.0) + float((c @ x)[0, 0])  # eq. 11
        fb = np.array([[pp * math.cos(t) + qq * math.sin(t),
                        d * (qq * math.cos(t) - pp * math.sin(t))]])
        r = fb @ np.diag([sd**2, st**2]) @ fb.T  # eq. 13
        kk = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)  # eq. 14
        x = x + kk @ (y - c @ x)  # eq. 15
        p = (np.eye(2) - kk @ c) @ p  # eq. 16
        np.testing.assert_allclose(f.x, x.ravel(), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(f.P, p, rtol=1e-6, atol=1e-14)
    y, c, r = measurement_terms(f.x, 2.0, 0.1, 0.01, 0.0)
    assert y == pytest.approx(1.0)


def test_hesse_conversion_and_covariance() -> None:
    u = pq_from_hesse(1.5, 2.2)
    ln = hesse_from_pq(u)
    assert (ln.rho, ln.theta) == (pytest.approx(1.5), pytest.approx(2.2))
    j = jacobian_hesse_wrt_pq(u)
    h = 1e-7
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        a, b = hesse_from_pq(u + e), hesse_from_pq(u - e)
        num = [(a.rho - b.rho) / (2 * h), (a.theta - b.theta) / (2 * h)]
        np.testing.assert_allclose(j[:, i], num, rtol=1e-5)


def test_frame_change_maps_points_and_jacobian_by_finite_differences() -> None:
    u = np.array([0.4, -0.3])
    pose = Pose2(1.2, -0.7, 0.9)
    ug = to_global(u, pose)
    # points of the robot-frame line land on the global line
    ln = hesse_from_pq(u)
    pts = ln.project(np.array([[0.0, 5.0], [3.0, -2.0], [-4.0, 1.0]]))
    pg = pose.to_world(pts)
    np.testing.assert_allclose(pg @ ug, 1.0, atol=1e-12)
    j = jacobian_to_global(u, pose)
    h = 1e-7
    num = np.column_stack([(to_global(u + e, pose) - to_global(u - e, pose)) / (2 * h)
                           for e in np.eye(2) * h])
    np.testing.assert_allclose(j, num, rtol=1e-6, atol=1e-9)
    jx = jacobian_to_global_wrt_pose(u, pose)
    nump = []
    for e in np.eye(3) * h:
        a = to_global(u, Pose2(pose.x + e[0], pose.y + e[1], pose.theta + e[2]))
        b = to_global(u, Pose2(pose.x - e[0], pose.y - e[1], pose.theta - e[2]))
        nump.append((a - b) / (2 * h))
    np.testing.assert_allclose(jx, np.column_stack(nump), rtol=1e-6, atol=1e-9)
    cov = np.array([[1e-3, 2e-4], [2e-4, 5e-4]])
    ug2, covg = frame_change(u, cov, pose)
    np.testing.assert_allclose(covg, j @ cov @ j.T)
    # Monte Carlo agrees with P' = J P Jᵀ for small P
    rng = np.random.default_rng(3)
    small = cov * 1e-4
    samples = rng.multivariate_normal(u, small, 20000)
    out = np.array([to_global(s, pose) for s in samples])
    np.testing.assert_allclose(np.cov(out.T), j @ small @ j.T, rtol=0.05, atol=1e-12)


def _seg(rho: float, theta: float, a: float, b: float, sig: float = 0.01) -> PQSegment:
    u = pq_from_hesse(rho, theta)
    ln = hesse_from_pq(u)
    foot = np.array(ln.foot())
    d = np.array([-math.sin(theta), math.cos(theta)])
    p1, p2 = foot + a * d, foot + b * d
    cov = np.diag([sig**2, sig**2])
    return PQSegment(u=u, cov=cov, p1=(p1[0], p1[1]), p2=(p2[0], p2[1]))


def test_similar_conditions() -> None:
    ths, ds, dp = math.radians(5.0), 0.1, 0.4
    base = _seg(2.0, 0.0, -1.0, 1.0)
    assert similar(base, _seg(2.03, 0.01, 0.5, 2.0), ths, ds, dp)
    assert not similar(base, _seg(2.0, math.radians(7.0), -0.5, 0.5), ths, ds, dp)  # 1) angle
    assert not similar(base, _seg(2.15, 0.0, -0.5, 0.5), ths, ds, dp)  # 2), 3) distance
    assert similar(base, _seg(2.0, 0.0, 1.3, 2.0), ths, ds, dp)  # 4) gap 0.3 < dp
    assert not similar(base, _seg(2.0, 0.0, 1.5, 2.0), ths, ds, dp)  # 4) gap 0.5 > dp
    # a short segment tilted so one end is far from the other line: 2) or 3) fails
    assert not similar(base, _seg(2.0, math.radians(4.0), 2.0, 4.0), ths, ds, dp)


def test_merge_is_the_kalman_update() -> None:
    a = _seg(2.0, 0.1, -1.0, 0.5, sig=0.02)
    b = _seg(2.04, 0.12, 0.0, 1.5, sig=0.01)
    m = merge(a, b)
    k = a.cov @ np.linalg.inv(a.cov + b.cov)
    np.testing.assert_allclose(m.u, a.u + k @ (b.u - a.u))
    np.testing.assert_allclose(m.cov, a.cov - k @ a.cov, atol=1e-15)
    assert np.trace(m.cov) < min(np.trace(a.cov), np.trace(b.cov))
    ln = m.line
    s = [np.array(p) @ np.array([-math.sin(ln.theta), math.cos(ln.theta)]) for p in (m.p1, m.p2)]
    assert s[0] == pytest.approx(-1.0, abs=0.05)
    assert s[1] == pytest.approx(1.5, abs=0.05)
    assert m.observations == 2
    out = merge_all([a, b, _seg(4.0, 1.5, 0, 1)], math.radians(5), 0.1, 0.4)
    assert len(out) == 2
