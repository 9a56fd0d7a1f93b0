"""``[mapping]``: global map building (dissertation chapter 6)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from sonard.config.base import Section


class MappingConfig(Section):
    rho_step_m: Annotated[float, Field(gt=0.0)] = 0.10
    theta_step_rad: Annotated[float, Field(gt=0.0)] = 0.0628
