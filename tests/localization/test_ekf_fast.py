"""The filter's fast paths against their definitions: make_spd's one-factorisation check,
the update's LAPACK solves, the target arrays cached per target set."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from sonard.config.localization import LocalizationConfig
from sonard.geometry.pose import Pose2
from sonard.localization import PoseEKF, make_spd, residual
from sonard.localization.matching import match_lines
from sonard.localization.measurement import TargetArrays, predict_targets
from tests.localization._scene import observe, wall

FloatArray = NDArray[np.float64]


def _reference_spd(p: FloatArray, floor: float) -> FloatArray:
    """make_spd by its definition: symmetrise, clip the eigenvalues to ``floor``."""
    a: FloatArray = 0.5 * (p + p.T)
    w, v = np.linalg.eigh(a)
    if w[0] >= floor:
        return a
    out: FloatArray = (v * np.maximum(w, floor)) @ v.T
    return 0.5 * (out + out.T)


@pytest.mark.parametrize("n", [1, 2, 3, 6, 20])
def test_make_spd_equals_the_eigenvalue_definition(n: int) -> None:
    rng = np.random.default_rng(n)
    for k in range(200):
        a = rng.normal(size=(n, n))
        if k % 3 == 0:
            p = a @ a.T + 1e-3 * np.eye(n)  # positive definite: returned symmetrised
        elif k % 3 == 1:
            p = a + a.T  # indefinite: clipped
        else:
            p = np.outer(a[0], a[0])  # rank one: clipped
        floor = 1e-9
        got = make_spd(p, floor)
        assert np.allclose(got, _reference_spd(p, floor), atol=1e-9, rtol=1e-9)
        assert np.array_equal(got, got.T)
        assert np.linalg.eigvalsh(got).min() >= floor * (1.0 - 1e-6) - 1e-12


def test_make_spd_rejects_non_finite_but_not_large_entries() -> None:
    big = np.diag([6e307, 6e307, 6e307, 1.0])  # the entries' sum overflows; still finite
    with np.errstate(over="ignore"):
        assert not math.isfinite(float(big.sum()))
        assert np.array_equal(make_spd(big), big)
    for bad in (np.inf, -np.inf, np.nan):
        p = np.eye(3)
        p[1, 2] = p[2, 1] = bad
        with pytest.raises(ValueError, match="non-finite"):
            make_spd(p)


def test_update_equals_the_textbook_equations() -> None:
    """x + W ν, P − W S Wᵀ and ν' S⁻¹ ν with W = P Hᵀ S⁻¹ by numpy's solve, for well-posed
    S and for S with an eigenvalue below the floor (clipped by make_spd, then factorised)."""
    rng = np.random.default_rng(3)
    for k in range(100):
        n, m = 3 + k % 4, 2 * (1 + k % 3)
        a = rng.normal(size=(n, n))
        p0 = a @ a.T + 0.05 * np.eye(n)
        clipped = k % 10 == 0
        floor = 1e-3 if clipped else 1e-12
        ekf = PoseEKF(rng.normal(size=n) * 0.1, p0, floor)
        h = rng.normal(size=(m, n))
        r = np.eye(m) * (1e-14 if clipped else 0.01)
        if clipped:
            h[1] = h[0]  # two identical rows: S singular but for R, clipped to the floor
        z = rng.normal(size=m) * 0.05
        x0, pp = ekf.x.copy(), ekf.p.copy()
        res = ekf.update(z, np.zeros(m), h, r, residual)
        s = make_spd(h @ pp @ h.T + make_spd(r, floor), floor)
        assert (np.linalg.eigvalsh(h @ pp @ h.T + r).min() < floor) == clipped
        gain = np.linalg.solve(s, h @ pp).T
        nu = residual(z, np.zeros(m))
        assert np.allclose(res.gain, gain, rtol=1e-6, atol=1e-8)
        assert math.isclose(res.nis, float(nu @ np.linalg.solve(s, nu)), rel_tol=1e-6,
                            abs_tol=1e-8)
        x = x0 + gain @ nu
        x[2] = math.remainder(x[2], 2.0 * math.pi)
        assert np.allclose(ekf.x, x, atol=1e-8)
        assert np.allclose(ekf.p, make_spd(pp - gain @ s @ gain.T, floor), atol=1e-8)


BOX = [
    wall(0, (-3.0, -2.0), (3.0, -2.0)),
    wall(1, (3.0, -2.0), (3.0, 2.0)),
    wall(2, (3.0, 2.0), (-3.0, 2.0), np.diag([1e-4, 1e-4])),  # a SLAM target: uncertain
    wall(3, (-3.0, 2.0), (-3.0, -2.0)),
    wall(4, (0.0, -0.5), (0.0, 0.5)),
]


def _uncached(ta: TargetArrays) -> TargetArrays:
    return TargetArrays(ta.rho, ta.theta, ta.p1, ta.p2, ta.cov)


def test_cached_target_arrays_give_the_same_matches_as_computed_ones() -> None:
    cfg = LocalizationConfig()
    rng = np.random.default_rng(5)
    for targets in (BOX, [replace(t, cov=None) for t in BOX]):
        ta = TargetArrays.from_targets(targets)
        assert ta.stationary == all(t.cov is None for t in targets)
        for _ in range(30):
            pose = Pose2(rng.uniform(-1.5, 1.5), rng.uniform(-1.0, 1.0), rng.uniform(-3, 3))
            lines = [observe(t, pose, rng) for t in targets[:4]]
            p = np.diag([0.02, 0.02, 0.01]) ** 2
            guess = Pose2(pose.x + 0.02, pose.y - 0.01, pose.theta + 0.01)
            fast = match_lines(lines, ta, guess, p, cfg)
            slow = match_lines(lines, _uncached(ta), guess, p, cfg)
            assert [(m.line_index, m.target_index) for m in fast] == [
                (m.line_index, m.target_index) for m in slow]
            assert fast, "the walls in view match"
            for a, b in zip(fast, slow, strict=True):
                assert np.array_equal(a.z_pred, b.z_pred)
                assert np.array_equal(a.h, b.h)
                assert np.array_equal(a.r, b.r)
                assert a.d2 == b.d2
            pa, pb = predict_targets(ta, guess), predict_targets(_uncached(ta), guess)
            assert np.array_equal(pa.z, pb.z)
            assert np.array_equal(pa.r, pb.r)
