"""``[sim]``: the simulator and DSP board emulator."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from sonard.config.base import Section


class SimConfig(Section):
    scenario: str = "office"
    seed: int = 1
    noise: bool = True
    tof_sigma_us: Annotated[float, Field(ge=0.0)] = 20.0
