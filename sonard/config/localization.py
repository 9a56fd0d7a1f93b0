"""``[localization]``: the EKF (dissertation chapter 5)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from sonard.config.base import Section


class LocalizationConfig(Section):
    plant: Literal["holonomic", "differential"] = "holonomic"
    wheel_base_m: Annotated[float, Field(gt=0.0)] = 0.55
    gate_chi2: Annotated[float, Field(gt=0.0)] = 9.21  # χ²(2 dof) at 99 %
    lost_after_s: Annotated[float, Field(gt=0.0)] = 5.0
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
