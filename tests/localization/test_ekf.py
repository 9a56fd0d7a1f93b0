"""Numerical health of the filter: guards, Joseph form, 10,000 random steps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.localization import LocalizationConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization import Localizer, PoseEKF, make_spd, residual
from sonard.mapping.types import MapTarget
from tests.localization._scene import wall

BOX = [
    wall(0, (-3.0, -2.0), (3.0, -2.0)),
    wall(1, (3.0, -2.0), (3.0, 2.0)),
    wall(2, (3.0, 2.0), (-3.0, 2.0)),
    wall(3, (-3.0, 2.0), (-3.0, -2.0)),
    wall(4, (0.0, -0.5), (0.0, 0.5)),  # a thin partition seen from both sides
]


def test_make_spd_repairs_bad_matrices() -> None:
    bad = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, -1e-3]])  # indefinite
    fixed = make_spd(bad, 1e-9)
    assert np.allclose(fixed, fixed.T)
    assert np.linalg.eigvalsh(fixed).min() >= 1e-9 * 0.999
    asym = np.array([[1.0, 0.3], [0.1, 2.0]])
    assert np.allclose(make_spd(asym), [[1.0, 0.2], [0.2, 2.0]])
    with pytest.raises(ValueError, match="non-finite"):
        make_spd(np.array([[np.nan, 0.0], [0.0, 1.0]]))


def test_joseph_update_equals_standard_form() -> None:
    """For the optimal gain the Joseph form equals eq. 5.19, P − W S Wᵀ."""
    rng = np.random.default_rng(1)
    a = rng.normal(size=(3, 3))
    p0 = a @ a.T + np.eye(3) * 0.1
    ekf = PoseEKF(np.zeros(3), p0)
    h = rng.normal(size=(4, 3))
    r = np.diag([0.01, 0.02, 0.03, 0.04])
    z = rng.normal(size=4) * 0.1
    res = ekf.update(z, np.zeros(4), h, r, residual)
    assert np.allclose(ekf.p, p0 - res.gain @ res.s @ res.gain.T, atol=1e-10)
    assert np.allclose(ekf.x, wrap(res.gain @ residual(z, np.zeros(4))))


def wrap(x: np.ndarray) -> np.ndarray:
    out = x.copy()
    out[2] = math.remainder(out[2], 2 * math.pi)
    return out


def test_residual_wraps_angles() -> None:
    nu = residual(np.array([1.0, math.pi - 0.01]), np.array([0.5, -math.pi + 0.01]))
    assert np.allclose(nu, [0.5, -0.02])


def quick_observe(
    target: MapTarget, pose: Pose2, rng: np.random.Generator, sigma: float
) -> ExtractedLine:
    """Like ``observe`` but cheaper: the robot-frame line with noise, ends not projected."""
    line, _ = target.line.to_robot(pose)
    noisy = Line.normalized(line.rho + rng.normal(0, sigma), line.theta + rng.normal(0, sigma))
    ends = pose.to_local(np.array([target.p1, target.p2]))
    cov = np.diag([sigma**2, sigma**2])
    return ExtractedLine("psc", noisy, cov, (ends[0, 0], ends[0, 1]), (ends[1, 0], ends[1, 1]))


@pytest.mark.parametrize("plant_name", ["holonomic", "differential"])
def test_covariance_stays_spd_over_random_steps(plant_name: str) -> None:
    """10,000 random steps: motions, noisy and wrong lines, extreme covariances, resets."""
    rng = np.random.default_rng(2026)
    cfg = LocalizationConfig(plant=plant_name, initial_std=(0.02, 0.02, 0.01), lost_after_s=1.0,
                             relocalise_when_lost=False)  # the filter alone
    loc = Localizer(cfg)
    truth = Pose2(0.5, 0.3, 0.0)
    odom = Pose2(0.0, 0.0, 0.0)
    n_steps = 5_000  # per plant: 10,000 steps over the two parametrisations
    matched = 0
    for k in range(n_steps):
        d = rng.uniform(-0.05, 0.15)
        dth = rng.normal(0.0, 0.1)
        move = Pose2(d, rng.normal(0.0, 0.005) if plant_name == "holonomic" else 0.0, dth)
        nxt = truth.compose(move)
        if abs(nxt.x) > 2.6 or abs(nxt.y) > 1.6:  # keep inside the box: turn instead
            move = Pose2(0.0, 0.0, rng.uniform(-1.0, 1.0))
            nxt = truth.compose(move)
        truth = nxt
        noisy = Pose2(move.x * (1 + rng.normal(0, 0.05)), move.y, move.theta + rng.normal(0, 0.01))
        odom = odom.compose(noisy)
        lines: list[ExtractedLine] = []
        for t in BOX:
            if rng.random() < 0.5:
                scale = 10.0 ** rng.uniform(-4, -1)
                ln = quick_observe(t, truth, rng, scale)
                if rng.random() < 0.5:  # extreme claimed covariance, incl. near-singular
                    c = 10.0 ** rng.uniform(-14, 0)
                    ln = ExtractedLine(ln.method, ln.line, np.diag([c, c * 10]), ln.p1, ln.p2)
                lines.append(ln)
        if rng.random() < 0.2:  # a phantom line
            lines.append(
                ExtractedLine(
                    "tr",
                    Line.normalized(rng.uniform(0, 3), rng.uniform(-3, 3)),
                    np.diag([1e-4, 1e-3]),
                    (0.0, 0.0),
                    (0.5, 0.0),
                )
            )
        odom_in = None if rng.random() < 0.05 else odom
        est = loc.step(0.25 * k, odom_in, lines, BOX)
        matched += est.matched
        p = est.cov
        assert np.array_equal(p, p.T), k
        assert np.linalg.eigvalsh(p).min() > 0.0, k
        assert np.all(np.isfinite(est.pose.as_array()))
        if k % 1000 == 999:
            loc.reset(truth)
    assert matched > n_steps  # the filter was really updating
