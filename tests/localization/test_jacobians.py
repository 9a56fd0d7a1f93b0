"""Plant and measurement Jacobians against central finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from sonard.config.localization import LocalizationConfig
from sonard.geometry.lines import Line, wrap_angles
from sonard.geometry.pose import Pose2
from sonard.localization import plant
from sonard.localization.measurement import TargetArrays, predict_target, predict_targets
from sonard.mapping.types import MapTarget

EPS = 1e-6


def numeric_jacobian(f, x: np.ndarray, angle_rows: tuple[int, ...] = ()) -> np.ndarray:
    cols = []
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = EPS
        diff = f(x + dx) - f(x - dx)
        for r in angle_rows:
            diff[r] = wrap_angles(np.array(diff[r]))
        cols.append(diff / (2 * EPS))
    return np.stack(cols, axis=1)


CASES = [
    (np.array([1.0, -2.0, 0.3]), np.array([0.12, 0.03, 0.05])),
    (np.array([-0.5, 4.0, 3.0]), np.array([0.30, -0.1, -0.4])),
    (np.array([2.0, 1.0, -1.7]), np.array([-0.08, 0.0, 0.2])),
]


@pytest.mark.parametrize(("x", "u"), CASES)
def test_holonomic_jacobians(x: np.ndarray, u: np.ndarray) -> None:
    f_x = plant.holonomic_jacobian(x, u)
    assert np.allclose(f_x, numeric_jacobian(lambda s: plant.holonomic_f(s, u), x, (2,)), atol=1e-7)
    g = plant.holonomic_control_jacobian(x, u)
    assert np.allclose(g, numeric_jacobian(lambda v: plant.holonomic_f(x, v), u, (2,)), atol=1e-7)


def test_holonomic_matches_pose_composition() -> None:
    """Eq. 5.35 is the composition of the pose with the robot-frame motion."""
    x, u = CASES[1]
    out = plant.holonomic_f(x, u)
    ref = Pose2(*x).compose(Pose2(*u))
    assert np.allclose(out, ref.as_array())


@pytest.mark.parametrize(("x", "u"), CASES)
def test_differential_jacobians(x: np.ndarray, u: np.ndarray) -> None:
    f_x = plant.differential_jacobian(x, u)
    num = numeric_jacobian(lambda s: plant.differential_f(s, u), x, (2,))
    assert np.allclose(f_x, num, atol=1e-7)

    def f_of_input(v: np.ndarray) -> np.ndarray:
        d, dth = v  # (d, Δθ) as the odometry delta of a unicycle chord
        return plant.differential_f(x, np.array([d * np.cos(dth / 2), d * np.sin(dth / 2), dth]))

    d, dth = plant.unicycle_input(u)
    if d > 0:
        g = plant.differential_control_jacobian(x, u)
        num_g = numeric_jacobian(f_of_input, np.array([d, dth]), (2,))
        assert np.allclose(g, num_g, atol=1e-6)


def test_differential_reproduces_arc_odometry() -> None:
    """A unicycle arc expressed as an odometry delta is reproduced exactly."""
    start = Pose2(1.0, 2.0, 0.4)
    r, ang = 1.5, 0.3  # radius, turned angle
    delta = Pose2(r * np.sin(ang), r * (1 - np.cos(ang)), ang)
    end = start.compose(delta)
    u = plant.control_from_odometry(start, end)
    assert np.allclose(plant.differential_f(start.as_array(), u), end.as_array())


@pytest.mark.parametrize("plant_name", ["holonomic", "differential"])
def test_process_noise_grows_with_motion(plant_name: str) -> None:
    cfg = LocalizationConfig(plant=plant_name)
    x = np.array([0.0, 0.0, 0.5])
    q0 = plant.predict(x, np.zeros(3), cfg).q
    q1 = plant.predict(x, np.array([0.1, 0.0, 0.05]), cfg).q
    q2 = plant.predict(x, np.array([0.3, 0.0, 0.15]), cfg).q
    assert np.all(np.linalg.eigvalsh(q0) > 0)
    assert np.trace(q0) < np.trace(q1) < np.trace(q2)
    assert q0[2, 2] < q1[2, 2] < q2[2, 2]


POSES = [Pose2(0.3, -0.2, 0.1), Pose2(3.0, 1.0, -2.5), Pose2(-1.0, 4.0, 1.6)]
LINES = [Line.normalized(2.0, 0.3), Line.normalized(0.5, -2.0), Line.normalized(5.0, 3.0)]


def _z(line: Line, x: np.ndarray) -> np.ndarray:
    r, _ = line.to_robot(Pose2(*x))
    return np.array([r.rho, r.theta])


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("line", LINES)
def test_measurement_jacobian(pose: Pose2, line: Line) -> None:
    """Eq. 5.45 (with sonard's ρ ≥ 0 sign) against differences of Line.to_robot."""
    x = pose.as_array()
    num = numeric_jacobian(lambda s: _z(line, s), x, (1,))
    target = MapTarget(0, line, (0.0, 0.0), (1.0, 0.0))
    z, h, _ = predict_target(target, pose)
    assert np.allclose(h, num, atol=1e-6)
    assert np.allclose(line.jacobian_to_robot_wrt_pose(pose), num, atol=1e-6)
    pred = predict_targets(TargetArrays.from_targets([target]), pose)
    assert np.allclose(pred.h[0], num, atol=1e-6)
    assert np.allclose(pred.z[0], z)


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("line", LINES)
def test_target_covariance_to_robot(pose: Pose2, line: Line) -> None:
    """A SLAM target's covariance moves to the robot frame with ∂ẑ/∂(ρt, θt)."""
    c = np.array([[4e-4, 1e-5], [1e-5, 9e-4]])

    def z_of_t(t: np.ndarray) -> np.ndarray:
        r, _ = Line(float(t[0]), float(t[1])).to_robot(pose)
        return np.array([r.rho, r.theta])

    j = numeric_jacobian(z_of_t, np.array([line.rho, line.theta]), (1,))
    target = MapTarget(0, line, (0.0, 0.0), (1.0, 0.0), c)
    pred = predict_targets(TargetArrays.from_targets([target]), pose)
    assert np.allclose(pred.r[0], j @ c @ j.T, atol=1e-10)
    _, _, r_scalar = predict_target(target, pose)
    assert np.allclose(pred.r[0], r_scalar, atol=1e-12)
