"""Validation of the input keys ``odom`` and ``laser`` (interfaces.md 6) with pydantic.

A bad payload is counted per key and logged (rate-limited), never raised: the daemon keeps
running whatever a controller publishes.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sonard.cycles.model import LaserScan
from sonard.geometry.pose import Pose2

log = logging.getLogger("sonard.bus")

Finite = Annotated[float, Field(allow_inf_nan=False)]


class OdomMsg(BaseModel):
    """``odom``: {"t", "x_m", "y_m", "theta_rad"} (extra fields ignored)."""

    model_config = ConfigDict(extra="ignore", frozen=True)
    t: Finite
    x_m: Finite
    y_m: Finite
    theta_rad: Finite

    @property
    def pose(self) -> Pose2:
        return Pose2(self.x_m, self.y_m, self.theta_rad)


class PoseResetMsg(BaseModel):
    """``pose/reset`` query: {"x_m", "y_m", "theta_rad"} (body or selector parameters)."""

    model_config = ConfigDict(extra="ignore", frozen=True)
    x_m: Finite
    y_m: Finite
    theta_rad: Finite


class LaserMsg(BaseModel):
    """``laser``: {"t", "angle_min_rad", "angle_increment_rad", "ranges_m"}; null = no return."""

    model_config = ConfigDict(extra="ignore", frozen=True)
    t: Finite
    angle_min_rad: Finite
    angle_increment_rad: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    ranges_m: Annotated[
        list[Annotated[float, Field(ge=0.0)] | None], Field(min_length=1, max_length=100_000)
    ]

    @property
    def scan(self) -> LaserScan:
        r = np.array(
            [math.nan if v is None or not math.isfinite(v) else v for v in self.ranges_m],
            dtype=np.float64,
        )
        return LaserScan(self.angle_min_rad, self.angle_increment_rad, r)


@dataclass(slots=True)
class InputValidator:
    """Parses input payloads, counting and logging bad ones (at most one log line per key/s)."""

    accepted: dict[str, int] = field(default_factory=lambda: {"odom": 0, "laser": 0})
    rejected: dict[str, int] = field(default_factory=lambda: {"odom": 0, "laser": 0})
    _last_log: dict[str, float] = field(default_factory=dict)

    def _bad(self, name: str, why: str) -> None:
        self.rejected[name] = self.rejected.get(name, 0) + 1
        now = time.monotonic()
        if now - self._last_log.get(name, -1e9) >= 1.0:
            self._last_log[name] = now
            log.warning(
                "bad payload on %s rejected (%d so far): %s", name, self.rejected[name], why
            )

    def _parse(self, name: str, model: type[BaseModel], payload: bytes) -> BaseModel | None:
        try:
            msg = model.model_validate_json(payload)
        except ValidationError as e:
            err = e.errors()[0]
            loc = ".".join(str(p) for p in err["loc"]) or "(payload)"
            self._bad(name, f"{loc}: {err['msg']}")
            return None
        except ValueError as e:  # undecodable bytes
            self._bad(name, str(e))
            return None
        self.accepted[name] = self.accepted.get(name, 0) + 1
        return msg

    def odom(self, payload: bytes) -> OdomMsg | None:
        m = self._parse("odom", OdomMsg, payload)
        return m if isinstance(m, OdomMsg) else None

    def laser(self, payload: bytes) -> LaserMsg | None:
        m = self._parse("laser", LaserMsg, payload)
        return m if isinstance(m, LaserMsg) else None
