"""``[inputs]``: bounds on what the daemon (Zenoh ``odom``, ``laser``) and ``sonard replay``
(recorded cycles) accept. An input outside them is rejected and counted (daemon) or an error
naming the file, line and field (replay; counted with ``--skip-bad``), never processed: the
work per input stays bounded by these values."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from sonard.config.base import Section


class InputsConfig(Section):
    max_message_bytes: Annotated[int, Field(ge=1024)] = 1_048_576  # larger Zenoh payloads dropped
    laser_max_beams: Annotated[int, Field(ge=1, le=100_000)] = 4096  # beams of one laser scan
    laser_max_span_deg: Annotated[float, Field(gt=0.0, le=360.0)] = 360.0  # beams span ≤ this
    laser_range_max_m: Annotated[float, Field(gt=0.0)] = 100.0  # a longer range is rejected
    odom_max_abs_m: Annotated[float, Field(gt=0.0)] = 100_000.0  # |x|, |y| of odometry ≤ this
    odom_max_abs_rad: Annotated[float, Field(gt=0.0)] = 1.0e6  # |θ| of odometry ≤ this
