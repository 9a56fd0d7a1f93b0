"""The dual scanner's fixed geometry (Song & Tang 1996, section II)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class DualScanner:
    """Two parallel transducers on a platform turned about the robot's z axis.

    At platform angle θ the emission axis is a = (cos θ, sin θ); transducer S1 sits at
    +separation/2 along the baseline b = (−sin θ, cos θ) (left of the axis), S2 at
    −separation/2; the camera is on the rotation axis (the robot-frame origin + ``offset``).
    """

    separation_m: float = 0.30  # S_d, distance between S1 and S2
    beam_rad: float = math.radians(22.0)  # β, full beam opening angle
    max_incidence_rad: float = math.radians(25.0)  # α, largest axis-to-normal angle echoing
    step_rad: float = math.radians(1.8)  # platform step
    range_min_m: float = 0.30
    range_max_m: float = 10.0
    sigma_range_m: float = 0.005  # σ of one reading d1 or d2 (EDKF measurement noise)
    sigma_angle_rad: float = 0.0  # σ of the platform angle (EDKF measurement noise)

    @property
    def half_beam(self) -> float:
        return 0.5 * self.beam_rad

    @property
    def steps(self) -> int:
        """Steps in one 360° scan (200 at 1.8°)."""
        return int(round(2.0 * math.pi / self.step_rad))
