"""Sensor geometry, distance conversions and frame transforms against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonard.config import load_config
from sonard.geometry import Line, Pose2, SensorRing, cross_circle_radius, speed_of_sound
from sonard.geometry.lines import wrap_angle


@pytest.fixture(scope="module")
def ring() -> SensorRing:
    from tests.conftest import CONFIG_DIR

    return load_config(CONFIG_DIR / "xr4000.toml").sensors.ring()


def test_speed_of_sound_at_20c() -> None:
    # sqrt(1.402 * 287 * 293.15) = sqrt(117955.88...) = 343.447 m/s
    assert speed_of_sound(20.0) == pytest.approx(343.447, abs=1e-3)
    assert speed_of_sound(0.0) == pytest.approx(math.sqrt(1.402 * 287 * 273.15))


def test_path_counts(ring: SensorRing) -> None:
    p = ring.paths
    assert p.count == 168
    assert int(p.is_direct.sum()) == 24
    assert int((~p.is_direct).sum()) == 144
    # every ordered pair of neighbours up to 3 apart, both ways, once
    pairs = set(zip(p.tx.tolist(), p.rx.tolist(), strict=True))
    assert len(pairs) == 168
    assert (0, 23) in pairs
    assert (23, 0) in pairs
    assert (0, 21) in pairs
    assert (0, 20) not in pairs


def test_detection_domains(ring: SensorRing) -> None:
    p = ring.paths
    sep = np.minimum((p.tx - p.rx) % 24, (p.rx - p.tx) % 24)
    widths = np.degrees(2 * p.half_width)
    for k, expected in enumerate((60.0, 45.0, 30.0, 15.0)):
        assert np.allclose(widths[sep == k], expected)
    # the virtual sensor of (0, 1) sits midway on the bisector at 7.5°
    k = p.index[0, 1]
    assert math.degrees(p.axis[k]) == pytest.approx(7.5)
    mid = 0.5 * (ring.positions[0] + ring.positions[1])
    assert np.allclose(p.origin[k], mid)
    # s = half the chord between sensors 15° apart on a 0.25 m ring
    assert p.half_separation[k] == pytest.approx(0.25 * math.sin(math.radians(7.5)))
    # wrap-around: (23, 0) is centred on −7.5°
    assert math.degrees(p.axis[p.index[23, 0]]) == pytest.approx(-7.5)


def test_open_arrangement_has_no_wraparound() -> None:
    ring = SensorRing.uniform(
        5, 0.3, math.radians(15), cone=math.radians(60), neighbors=2, closed=False,
        range_min=0.2, range_max=2.0, speed_of_sound=343.0,
    )
    pairs = set(zip(ring.paths.tx.tolist(), ring.paths.rx.tolist(), strict=True))
    assert (0, 4) not in pairs
    assert (4, 0) not in pairs
    assert ring.paths.count == 5 + 2 * (4 + 3)


def test_direct_distance_hand_computed(ring: SensorRing) -> None:
    c = ring.speed_of_sound
    # 1 m → tof = 2 / c = 5823.3 µs
    tof = 2.0 / c * 1e6
    d = ring.distances(np.array([ring.paths.index[0, 0]]), np.array([tof]))
    assert d[0] == pytest.approx(1.0, abs=1e-12)


def test_cross_distance_hand_computed(ring: SensorRing) -> None:
    # a wall parallel to the chord of sensors 0 and 1 at distance 1 m from the chord midpoint:
    # the mirror path is 2·sqrt(1 + s²); eq. 4.94 gives back r = 1 exactly.
    k = ring.paths.index[0, 1]
    s = ring.paths.half_separation[k]
    m = 2.0 * math.sqrt(1.0 + s * s)
    tof = m / ring.speed_of_sound * 1e6
    r = ring.distances(np.array([k]), np.array([tof]))
    assert r[0] == pytest.approx(1.0, abs=1e-12)
    assert cross_circle_radius(1.0, 0.3)[()] == pytest.approx(math.sqrt(0.25 - 0.09))
    assert math.isnan(cross_circle_radius(0.1, 0.3)[()])


def test_line_normalisation() -> None:
    line = Line.normalized(-1.0, 0.0)
    assert line.rho == 1.0
    assert line.theta == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == math.pi
    through = Line.through((1.0, -1.0), (1.0, 1.0))
    assert through.rho == pytest.approx(1.0)
    assert through.theta == pytest.approx(0.0)


@settings(max_examples=200, deadline=None)
@given(
    rho=st.floats(0.0, 5.0),
    theta=st.floats(-math.pi, math.pi),
    x=st.floats(-3, 3),
    y=st.floats(-3, 3),
    phi=st.floats(-math.pi, math.pi),
)
def test_line_transform_round_trip_with_covariance(
    rho: float, theta: float, x: float, y: float, phi: float
) -> None:
    pose = Pose2(x, y, phi)
    line = Line.normalized(rho, theta)
    cov = np.array([[1e-4, 2e-5], [2e-5, 4e-4]])
    world, wcov = line.to_world(pose, cov)
    back, bcov = world.to_robot(pose, wcov)
    assert back.rho == pytest.approx(line.rho, abs=1e-9)
    if line.rho > 1e-6:
        assert abs(wrap_angle(back.theta - line.theta)) < 1e-9
        assert bcov is not None
        assert np.allclose(bcov, cov, atol=1e-12)
    # points on the robot-frame line land on the world-frame line
    pts = line.project(np.array([[0.3, 0.7], [-1.0, 2.0]]))
    assert np.allclose(world.distance(pose.to_world(pts)), 0.0, atol=1e-9)


def test_line_covariance_jacobian_against_finite_differences() -> None:
    pose = Pose2(1.3, -0.4, 0.7)
    line = Line(1.1, 0.4)
    cov = np.diag([1e-4, 4e-4])
    _, wcov = line.to_world(pose, cov)
    eps = 1e-6
    j = np.zeros((2, 2))
    for k in range(2):
        d = np.zeros(2)
        d[k] = eps
        lp, _ = Line(line.rho + d[0], line.theta + d[1]).to_world(pose)
        lm, _ = Line(line.rho - d[0], line.theta - d[1]).to_world(pose)
        j[:, k] = [(lp.rho - lm.rho) / (2 * eps), wrap_angle(lp.theta - lm.theta) / (2 * eps)]
    assert wcov is not None
    assert np.allclose(wcov, j @ cov @ j.T, rtol=1e-6, atol=1e-14)


def test_jacobian_wrt_pose_against_finite_differences() -> None:
    world = Line(3.0, 0.9)
    pose = Pose2(0.5, 0.2, 0.3)
    j = world.jacobian_to_robot_wrt_pose(pose)
    eps = 1e-6
    num = np.zeros((2, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        lp, _ = world.to_robot(Pose2(*(pose.as_array() + d)))
        lm, _ = world.to_robot(Pose2(*(pose.as_array() - d)))
        num[:, k] = [(lp.rho - lm.rho) / (2 * eps), wrap_angle(lp.theta - lm.theta) / (2 * eps)]
    assert np.allclose(j, num, atol=1e-7)


def test_pose_composition_and_relative_motion() -> None:
    a = Pose2(1.0, 2.0, math.pi / 2)
    step = Pose2(0.5, 0.0, 0.1)
    b = a.compose(step)
    assert (b.x, b.y) == pytest.approx((1.0, 2.5))
    rel = b.relative_to(a)
    assert (rel.x, rel.y, rel.theta) == pytest.approx((0.5, 0.0, 0.1))
    pts = np.array([[1.0, 0.0], [0.0, 1.0]])
    assert np.allclose(a.to_local(a.to_world(pts)), pts)
