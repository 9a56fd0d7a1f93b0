"""Validation of the input keys ``odom`` and ``laser`` (interfaces.md 6) with pydantic.

A bad payload is counted per key and per kind and logged (the first of each kind, then at
most once a minute per kind), never raised: the daemon keeps running whatever a controller
publishes. Strict types (``true`` is not a number, ``"1"`` is not a number), finite numbers,
and the bounds of ``[inputs]`` (message size, laser beams, span and ranges, odometry range;
:mod:`sonard.cycles.bounds`), so the work one message costs is bounded by the configuration.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sonard.cycles.bounds import InputBounds, laser_problem, odom_problem
from sonard.cycles.model import LaserScan
from sonard.geometry.pose import Pose2

log = logging.getLogger("sonard.bus")

Finite = Annotated[float, Field(allow_inf_nan=False)]


class OdomMsg(BaseModel):
    """``odom``: {"t", "x_m", "y_m", "theta_rad"} (extra fields ignored)."""

    model_config = ConfigDict(extra="ignore", frozen=True, strict=True)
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

    model_config = ConfigDict(extra="ignore", frozen=True, strict=True)
    t: Finite
    angle_min_rad: Finite
    angle_increment_rad: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    ranges_m: Annotated[
        list[Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None],
        Field(min_length=1, max_length=100_000),
    ]

    @property
    def scan(self) -> LaserScan:
        r = np.array(
            [math.nan if v is None or not math.isfinite(v) else v for v in self.ranges_m],
            dtype=np.float64,
        )
        return LaserScan(self.angle_min_rad, self.angle_increment_rad, r)


LOG_REPEAT_S = 60.0  # a kind already logged is logged again at most this often


@dataclass(slots=True)
class InputValidator:
    """Parses input payloads, counting bad ones per key (``rejected``) and per kind
    (``kinds``, e.g. ``"laser.ranges_m"``); the first of each kind is logged, then at most one
    line per kind every :data:`LOG_REPEAT_S`."""

    bounds: InputBounds = field(default_factory=InputBounds)
    accepted: dict[str, int] = field(default_factory=lambda: {"odom": 0, "laser": 0})
    rejected: dict[str, int] = field(default_factory=lambda: {"odom": 0, "laser": 0})
    kinds: dict[str, int] = field(default_factory=dict)
    _last_log: dict[str, float] = field(default_factory=dict)

    def _bad(self, name: str, kind: str, why: str) -> None:
        self.rejected[name] = self.rejected.get(name, 0) + 1
        key = f"{name}.{kind}"
        n = self.kinds[key] = self.kinds.get(key, 0) + 1
        now = time.monotonic()
        if now - self._last_log.get(key, -1e18) >= LOG_REPEAT_S:
            self._last_log[key] = now
            log.warning(
                "bad payload on %s rejected (%s: %d so far, %d on %s): %s",
                name, kind, n, self.rejected[name], name, why,
            )

    def _parse(self, name: str, model: type[BaseModel], payload: bytes) -> BaseModel | None:
        if len(payload) > self.bounds.max_message_bytes:
            self._bad(
                name, "size",
                f"{len(payload)} bytes, at most {self.bounds.max_message_bytes} "
                "(inputs.max_message_bytes)",
            )
            return None
        try:
            msg = model.model_validate_json(payload)
        except ValidationError as e:
            err = e.errors()[0]
            if err["type"] == "json_invalid":
                self._bad(name, "json", f"not JSON: {err['msg']}")
                return None
            loc = ".".join(str(p) for p in err["loc"] if not isinstance(p, int)) or "(payload)"
            full = ".".join(str(p) for p in err["loc"]) or "(payload)"
            self._bad(name, loc, f"{full}: {err['msg']}")
            return None
        except ValueError as e:  # undecodable bytes
            self._bad(name, "json", str(e))
            return None
        return msg

    def _ok(self, name: str) -> None:
        self.accepted[name] = self.accepted.get(name, 0) + 1

    def odom(self, payload: bytes) -> OdomMsg | None:
        m = self._parse("odom", OdomMsg, payload)
        if not isinstance(m, OdomMsg):
            return None
        bad = odom_problem(m.x_m, m.y_m, m.theta_rad, self.bounds)
        if bad is not None:
            self._bad("odom", bad[0], f"{bad[0]}: {bad[1]}")
            return None
        self._ok("odom")
        return m

    def laser(self, payload: bytes) -> LaserMsg | None:
        m = self._parse("laser", LaserMsg, payload)
        if not isinstance(m, LaserMsg):
            return None
        n = len(m.ranges_m)
        bad = (
            ("ranges_m", f"{n} beams, at most {self.bounds.laser_max_beams}")
            if n > self.bounds.laser_max_beams
            else laser_problem(m.angle_min_rad, m.angle_increment_rad, m.scan.ranges, self.bounds)
        )
        if bad is not None:
            self._bad("laser", bad[0], f"{bad[0]}: {bad[1]}")
            return None
        self._ok("laser")
        return m
