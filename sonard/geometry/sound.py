"""Speed of sound and time-of-flight conversions (dissertation 2.1.2, eq. 2.1, 2.2, 4.94)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

KAPPA_AIR = 1.402  # adiabatic exponent
R_AIR = 287.0  # J/(kg K)
T0_K = 273.15

FloatArray = NDArray[np.float64]


def speed_of_sound(temperature_c: float) -> float:
    """c = sqrt(kappa R T) (eq. 2.2); 343.4 m/s at 20 °C."""
    return float(np.sqrt(KAPPA_AIR * R_AIR * (T0_K + temperature_c)))


def tof_to_direct_distance(tof_us: ArrayLike, c: float) -> FloatArray:
    """Direct echo: d = c·Δt/2 (eq. 2.1); time of flight in µs, distance in m."""
    return np.asarray(tof_us, dtype=np.float64) * (c * 0.5e-6)


def tof_to_cross_path(tof_us: ArrayLike, c: float) -> FloatArray:
    """Cross echo: the total path transmitter → target → receiver, m = c·Δt."""
    return np.asarray(tof_us, dtype=np.float64) * (c * 1e-6)


def cross_circle_radius(path_m: ArrayLike, half_separation_m: ArrayLike) -> FloatArray:
    """Radius of the circle about the virtual sensor that approximates a cross echo's ellipse.

    Eq. 4.94: r = sqrt((m/2)² − s²), m the total path, s half the sensor separation. This is
    the ellipse's semi-minor axis, exact for a reflection point on the bisector (a wall
    parallel to the baseline). Paths shorter than the separation give NaN (no ellipse).
    """
    half = 0.5 * np.asarray(path_m, dtype=np.float64)
    s = np.asarray(half_separation_m, dtype=np.float64)
    sq = half * half - s * s
    with np.errstate(invalid="ignore"):
        return np.where(sq >= 0.0, np.sqrt(np.maximum(sq, 0.0)), np.nan)
