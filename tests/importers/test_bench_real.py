"""tools/bench_real.py's scoring: first-pose alignment and the trajectory error."""

from __future__ import annotations

import importlib.util
import math
import sys

import numpy as np
import pytest

from tests.conftest import ROOT


def _bench():  # noqa: ANN202 - a module loaded from tools/
    spec = importlib.util.spec_from_file_location("bench_real", ROOT / "tools" / "bench_real.py")
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_real"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_ate_is_zero_for_a_rigidly_moved_copy() -> None:
    b = _bench()
    t = np.linspace(0.0, 6.0, 50)
    ref = np.stack([t, np.sin(t), np.cos(t)], axis=1)
    c, s = math.cos(1.0), math.sin(1.0)
    est = np.stack(
        [3.0 + c * ref[:, 0] - s * ref[:, 1], -2.0 + s * ref[:, 0] + c * ref[:, 1],
         ref[:, 2] + 1.0], axis=1,
    )
    rms, mx = b.ate(est, ref)
    assert rms == pytest.approx(0.0, abs=1e-9)
    assert mx == pytest.approx(0.0, abs=1e-9)


def test_ate_of_a_heading_error_at_the_start() -> None:
    """An estimate whose first heading is 0.1 rad off: after aligning the first pose the
    error grows along the path (it is not rotated away, the first pose alone is aligned)."""
    b = _bench()
    ref = np.stack([np.arange(11.0), np.zeros(11), np.zeros(11)], axis=1)
    est = ref.copy()
    est[0, 2] = 0.1  # only the first heading differs: alignment turns the path by −0.1
    e = np.hypot(*(b.align_first(est, ref) - ref[:, :2]).T)
    assert e[0] == pytest.approx(0.0)
    assert e[10] == pytest.approx(2 * 10 * math.sin(0.05), rel=1e-9)
    rms, mx = b.ate(est, ref)
    assert mx == pytest.approx(e[10])
    assert rms == pytest.approx(float(np.sqrt(np.mean(e**2))))


def test_line_stability_follows_the_odometry() -> None:
    """A wall x = 2 (ρ 2, θ 0) seen from a robot that then drives 0.5 m forward and turns
    0.1 rad is at ρ 1.5, θ −0.1 in the new frame: it matches; a line 1 m off does not."""
    b = _bench()
    wall = {"method": "tr", "rho_m": 2.0, "theta_rad": 0.0}
    seen = {"method": "tr", "rho_m": 1.5, "theta_rad": -0.1}
    far = {"method": "tr", "rho_m": 2.5, "theta_rad": -0.1}
    res = [{"lines": [wall]}, {"lines": [seen, far]}]
    odom = [{"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0},
            {"x_m": 0.5, "y_m": 0.0, "theta_rad": 0.1}]
    s = b.line_stability(res, odom)
    assert s["stable_share"] == pytest.approx(0.5)
    assert s["match_drho_median_m"] == pytest.approx(0.0, abs=1e-9)
    assert b.line_stability(res, [None, None])["stable_share"] == pytest.approx(0.0)
