"""``[sensors]``: the sensor geometry (interfaces.md section 1)."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, model_validator

from sonard.config.base import Section
from sonard.geometry.ring import SensorMount, SensorRing, overlap
from sonard.geometry.sound import speed_of_sound


class MountConfig(Section):
    x_m: float  # robot frame, forward
    y_m: float  # robot frame, left
    heading_deg: float  # sensor axis, counter-clockwise from +x


class SensorsConfig(Section):
    count: Annotated[int, Field(ge=1, le=32)] | None = None  # sensors of a uniform ring (24)
    radius_m: Annotated[float, Field(gt=0.0)] = 0.25  # ring radius
    spacing_deg: Annotated[float, Field(gt=0.0, le=360.0)] = 15.0  # angle between neighbours
    first_angle_deg: float = 0.0  # sensor 0 looks along this; index grows counter-clockwise
    cone_deg: Annotated[float, Field(gt=0.0, le=360.0)] = 60.0  # full horizontal cone (3.3)
    neighbors: Annotated[int, Field(ge=0, le=16)] = 3  # cross echoes up to this neighbour
    closed: bool = True  # the last sensor neighbours the first
    range_min_m: Annotated[float, Field(ge=0.0)] = 0.20  # direct echoes nearer: dead time
    range_max_m: Annotated[float, Field(gt=0.0)] = 2.00  # attainable range on the axis
    temperature_c: Annotated[float, Field(ge=-60.0, le=80.0)] = 20.0  # air, for c (eq. 2.2)
    mount: list[MountConfig] | None = None  # explicit mounts in periphery order

    @model_validator(mode="after")
    def _geometry(self) -> SensorsConfig:
        n = self.sensor_count
        if self.mount is not None and self.count is not None and self.count != len(self.mount):
            raise ValueError(
                f"count: {self.count} disagrees with the {len(self.mount)} "
                "[[sensors.mount]] entries"
            )
        if self.mount is not None and not 1 <= len(self.mount) <= 32:
            raise ValueError(f"mount: {len(self.mount)} mounts, the frame allows 1..32")
        if self.range_min_m >= self.range_max_m:
            raise ValueError(
                f"range_min_m: {self.range_min_m} is not below range_max_m {self.range_max_m}"
            )
        if self.neighbors >= max(n, 1) and self.neighbors > 0:
            raise ValueError(f"neighbors: {self.neighbors} is not below the sensor count {n}")
        if self.neighbors > 0 and n > 1:
            # pairs whose cones never overlap are left out of the path set (SensorRing.
            # disjoint_pairs; check-config lists them); refused only when no pair overlaps
            # at all: then every configured cross echo is impossible
            heads = self._headings()
            cone = math.radians(self.cone_deg)
            pairs = [
                (i, (i + d) % n)
                for i in range(n)
                for d in range(1, self.neighbors + 1)
                if self.closed or i + d < n
            ]
            best = max((overlap(heads[i], heads[j], cone)[1] for i, j in pairs), default=1.0)
            if best <= 0.0:
                raise ValueError(
                    f"neighbors: the cones of sensors up to {self.neighbors} apart never "
                    f"overlap, not one pair (cone_deg {self.cone_deg}): no cross echo is "
                    "possible; set neighbors = 0 or widen the cone"
                )
        return self

    @property
    def sensor_count(self) -> int:
        if self.mount is not None:
            return len(self.mount)
        return self.count if self.count is not None else 24

    def _headings(self) -> list[float]:
        if self.mount is not None:
            return [math.radians(m.heading_deg) for m in self.mount]
        first = math.radians(self.first_angle_deg)
        step = math.radians(self.spacing_deg)
        return [first + i * step for i in range(self.sensor_count)]

    @property
    def speed_of_sound(self) -> float:
        return speed_of_sound(self.temperature_c)

    def ring(self) -> SensorRing:
        """The sensor ring this section describes."""
        kw = dict(
            cone=math.radians(self.cone_deg),
            neighbors=self.neighbors,
            closed=self.closed,
            range_min=self.range_min_m,
            range_max=self.range_max_m,
            speed_of_sound=self.speed_of_sound,
        )
        if self.mount is not None:
            mounts = tuple(
                SensorMount(m.x_m, m.y_m, math.radians(m.heading_deg)) for m in self.mount
            )
            return SensorRing(mounts=mounts, **kw)  # type: ignore[arg-type]
        return SensorRing.uniform(
            self.sensor_count,
            self.radius_m,
            math.radians(self.spacing_deg),
            math.radians(self.first_angle_deg),
            **kw,
        )
