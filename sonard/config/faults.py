"""``[faults]``: sensor fault assessment and the fault protocol (dissertation chapter 7)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from sonard.config.base import Section


class FaultsConfig(Section):
    alpha_m: Annotated[float, Field(gt=0.0)] = 0.1  # f(x) = exp(−(x/α)²), 7.3
    threshold: Annotated[float, Field(ge=0.0, le=1.0)] = 1.0 / 42.0  # tf, 7.5
    blind_sector_max: Annotated[int, Field(ge=1)] = 2  # wider blind sectors are critical
