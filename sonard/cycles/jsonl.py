"""The recorded-cycle file (interfaces.md section 3): JSON Lines, one cycle per line.

Validated at the boundary with pydantic; a bad line raises :class:`CycleFileError` naming the
file, the line number and the field.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sonard.cycles.header import is_header, parse_header
from sonard.cycles.model import MAX_ECHOES, Cycle, LaserScan
from sonard.errors import CycleFileError
from sonard.geometry.pose import Pose2
from sonard.jsonlines import load_line, numbered_lines

NonNegInt = Annotated[int, Field(ge=0, le=255)]
Tof = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class OdomRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")
    x_m: float
    y_m: float
    theta_rad: float


class LaserRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")
    angle_min_rad: float
    angle_increment_rad: float
    ranges_m: list[Annotated[float, Field(ge=0.0)] | None]


class CycleRecord(BaseModel):
    """One line of the recorded-cycle file."""

    model_config = ConfigDict(extra="ignore")
    seq: Annotated[int, Field(ge=0)]
    t: Annotated[float, Field(allow_inf_nan=False)]
    odom: OdomRecord | None = None
    sensor_ok: list[bool] | None = None
    echoes: list[tuple[NonNegInt, NonNegInt, Annotated[list[Tof], Field(max_length=MAX_ECHOES)]]]
    laser: LaserRecord | None = None


def parse_cycle(text: str, sensor_count: int, file: str = "<cycles>", line: int = 1) -> Cycle:
    """Parse one JSON line into a :class:`Cycle`; raises :class:`CycleFileError`."""
    raw = load_line(text, file, line, CycleFileError)
    try:
        rec = CycleRecord.model_validate(raw)
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "(record)"
        raise CycleFileError(file, line, loc, err["msg"]) from None
    if rec.sensor_ok is not None and len(rec.sensor_ok) != sensor_count:
        raise CycleFileError(
            file,
            line,
            "sensor_ok",
            f"has {len(rec.sensor_ok)} entries, the ring has {sensor_count}",
        )
    for k, (tx, rx, _) in enumerate(rec.echoes):
        if tx >= sensor_count or rx >= sensor_count:
            raise CycleFileError(
                file, line, f"echoes.{k}", f"sensor {max(tx, rx)} outside 0..{sensor_count - 1}"
            )
    laser = None
    if rec.laser is not None:
        ranges = np.array([math.nan if v is None else v for v in rec.laser.ranges_m], dtype=float)
        laser = LaserScan(rec.laser.angle_min_rad, rec.laser.angle_increment_rad, ranges)
    odom = None if rec.odom is None else Pose2(rec.odom.x_m, rec.odom.y_m, rec.odom.theta_rad)
    return Cycle.from_echo_lists(
        rec.seq, rec.t, rec.echoes, sensor_count, rec.sensor_ok, odom=odom, laser=laser
    )


def cycle_to_dict(cycle: Cycle) -> dict[str, Any]:
    """The recorded-cycle JSON object of a cycle."""
    out: dict[str, Any] = {"seq": cycle.seq, "t": cycle.t}
    if cycle.odom is not None:
        out["odom"] = {"x_m": cycle.odom.x, "y_m": cycle.odom.y, "theta_rad": cycle.odom.theta}
    out["sensor_ok"] = [bool(v) for v in cycle.sensor_ok]
    out["echoes"] = [[tx, rx, tofs] for tx, rx, tofs in cycle.echo_lists()]
    if cycle.laser is not None:
        out["laser"] = {
            "angle_min_rad": cycle.laser.angle_min,
            "angle_increment_rad": cycle.laser.angle_increment,
            "ranges_m": [None if not math.isfinite(v) else float(v) for v in cycle.laser.ranges],
        }
    return out


def cycle_to_json(cycle: Cycle) -> str:
    return json.dumps(cycle_to_dict(cycle), separators=(",", ":"))


def iter_cycles(
    path: str | Path,
    sensor_count: int,
    skip_bad: bool = False,
    errors: list[CycleFileError] | None = None,
) -> Iterator[Cycle]:
    """Cycles of a recorded file in order; blank lines and a header record on the first line
    (sonard.cycles.header) are skipped.

    With ``skip_bad`` a bad line is appended to ``errors`` (when given) and skipped.
    """
    name = str(path)
    first = True
    for n, text in numbered_lines(path, CycleFileError):
        if first:
            first = False
            if '"header"' in text:  # an optional header record (format version 2)
                raw = load_line(text, name, n, CycleFileError)
                if is_header(raw):
                    parse_header(raw, name, n)
                    continue
        try:
            yield parse_cycle(text, sensor_count, name, n)
        except CycleFileError as e:
            if not skip_bad:
                raise
            if errors is not None:
                errors.append(e)


def write_cycles(out: IO[str], cycles: Iterable[Cycle]) -> int:
    """Write cycles as JSON Lines; returns the count."""
    n = 0
    for c in cycles:
        out.write(cycle_to_json(c))
        out.write("\n")
        n += 1
    return n
