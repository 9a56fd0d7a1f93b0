"""``[acquisition]``: ring buffer, reconnect and link-monitor settings (docs/acquisition.md)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from sonard.config.base import Section


class AcquisitionConfig(Section):
    ring_buffer_cycles: Annotated[int, Field(ge=1)] = 64  # recent cycles kept
    reconnect_initial_s: Annotated[float, Field(gt=0.0)] = 0.1  # first reconnect delay
    reconnect_max_s: Annotated[float, Field(gt=0.0)] = 5.0  # backoff cap (delay doubles)
    max_frame_bytes: Annotated[int, Field(ge=64)] = 8192  # longer candidate frames: too_long
    late_factor: Annotated[float, Field(gt=1.0)] = 1.5  # a frame later than this × period
    link_lost_s: Annotated[float, Field(gt=0.0)] = 1.0  # no frame for this long: link lost
    error_storm_per_s: Annotated[float, Field(gt=0.0)] = 2.0  # bad frames/s: crc/trunc storm
    storm_window_s: Annotated[float, Field(gt=0.0)] = 5.0  # window of the storm rates
    debounce_cycles: Annotated[int, Field(ge=1)] = 2  # board flags must persist this long
    use_host_time: bool = True  # serial source: Cycle.t = host monotonic time of arrival
