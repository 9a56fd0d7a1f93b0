"""``[extraction]``: PSC, TR and laser line extraction (dissertation 4.2, 4.3)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from sonard.config.base import Section


class PSCConfig(Section):
    points_per_arc: Annotated[int, Field(ge=2)] = 11  # np
    rho_bins: Annotated[int, Field(ge=4)] = 100
    theta_bins: Annotated[int, Field(ge=4)] = 100
    rho_step_m: Annotated[float, Field(gt=0.0)] = 0.03
    theta_step_rad: Annotated[float, Field(gt=0.0)] = 0.0628
    fir_size: Annotated[int, Field(ge=1)] = 11
    fir_cutoff: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.2  # fc / fN


class TRConfig(Section):
    solver: Literal["exact", "approximate", "1d"] = "exact"
    min_window: Annotated[int, Field(ge=2)] = 6
    rmse_max_m: Annotated[float, Field(gt=0.0)] = 0.02


class LaserLinesConfig(Section):
    rmse_max_m: Annotated[float, Field(gt=0.0)] = 0.02
    pseudo_rho_m: Annotated[float, Field(ge=0.0)] = 0.4
    range_sigma_m: Annotated[float, Field(gt=0.0)] = 0.01


class ExtractionConfig(Section):
    methods: list[Literal["psc", "tr", "laser"]] = Field(default_factory=lambda: ["psc", "tr"])
    later_echoes: bool = False
    psc: PSCConfig = Field(default_factory=PSCConfig)
    tr: TRConfig = Field(default_factory=TRConfig)
    laser: LaserLinesConfig = Field(default_factory=LaserLinesConfig)
