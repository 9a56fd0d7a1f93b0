"""``[acquisition]``: ring buffer, reconnect and link-monitor settings."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from sonard.config.base import Section


class AcquisitionConfig(Section):
    ring_buffer_cycles: Annotated[int, Field(ge=1)] = 64
    reconnect_initial_s: Annotated[float, Field(gt=0.0)] = 0.1
    reconnect_max_s: Annotated[float, Field(gt=0.0)] = 5.0
    max_frame_bytes: Annotated[int, Field(ge=64)] = 8192
    late_factor: Annotated[float, Field(gt=1.0)] = 1.5  # a frame later than this × period
    link_lost_s: Annotated[float, Field(gt=0.0)] = 1.0  # no frame for this long: link lost
    error_storm_per_s: Annotated[float, Field(gt=0.0)] = 2.0
