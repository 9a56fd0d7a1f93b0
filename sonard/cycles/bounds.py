"""Bounds on one input (a laser scan, an odometry pose) from ``[inputs]``: the one check used
by the recorded-cycle reader and the daemon's Zenoh inputs. Pure; a problem is returned as
``(field, reason)``, the field doubling as the kind counted and logged once."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.config.inputs import InputsConfig


@dataclass(frozen=True, slots=True)
class InputBounds:
    """Limits of one input; the defaults are those of ``[inputs]``."""

    max_message_bytes: int = 1_048_576
    laser_max_beams: int = 4096
    laser_max_span_rad: float = 2.0 * math.pi
    laser_range_max_m: float = 100.0
    odom_max_abs_m: float = 100_000.0
    odom_max_abs_rad: float = 1.0e6

    @staticmethod
    def from_config(c: InputsConfig) -> InputBounds:
        return InputBounds(
            max_message_bytes=c.max_message_bytes,
            laser_max_beams=c.laser_max_beams,
            laser_max_span_rad=math.radians(c.laser_max_span_deg),
            laser_range_max_m=c.laser_range_max_m,
            odom_max_abs_m=c.odom_max_abs_m,
            odom_max_abs_rad=c.odom_max_abs_rad,
        )


def laser_problem(
    angle_min: float, angle_increment: float, ranges: NDArray[np.float64], b: InputBounds
) -> tuple[str, str] | None:
    """What is wrong with a scan (``ranges`` NaN = no return), or None."""
    n = int(ranges.shape[0])
    if n == 0:
        return "ranges_m", "no beams"
    if n > b.laser_max_beams:
        return "ranges_m", f"{n} beams, at most {b.laser_max_beams} (inputs.laser_max_beams)"
    if not math.isfinite(angle_min) or abs(angle_min) > 2.0 * math.pi:
        return "angle_min_rad", f"{angle_min} outside ±2π"
    if not math.isfinite(angle_increment) or angle_increment <= 0.0:
        return "angle_increment_rad", f"{angle_increment} is not a positive number"
    span = angle_increment * (n - 1)
    if span > b.laser_max_span_rad * (1.0 + 1e-9):
        return "angle_increment_rad", (
            f"{n} beams {angle_increment} rad apart span {math.degrees(span):.1f}°, at most "
            f"{math.degrees(b.laser_max_span_rad):.1f}° (inputs.laser_max_span_deg)"
        )
    r = ranges[~np.isnan(ranges)]
    if r.shape[0] and not (
        np.all(np.isfinite(r)) and float(r.min()) >= 0.0 and float(r.max()) <= b.laser_range_max_m
    ):
        bad = r[~(np.isfinite(r) & (r >= 0.0) & (r <= b.laser_range_max_m))]
        return "ranges_m", (
            f"{bad.shape[0]} ranges outside 0..{b.laser_range_max_m} m (first {float(bad[0])}; "
            "inputs.laser_range_max_m)"
        )
    return None


def odom_problem(x: float, y: float, theta: float, b: InputBounds) -> tuple[str, str] | None:
    """What is wrong with an odometry pose, or None."""
    for name, v, lim in (
        ("x_m", x, b.odom_max_abs_m),
        ("y_m", y, b.odom_max_abs_m),
        ("theta_rad", theta, b.odom_max_abs_rad),
    ):
        if not math.isfinite(v) or abs(v) > lim:
            return name, f"{v} outside ±{lim:g}"
    return None
