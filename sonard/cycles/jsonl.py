"""The recorded-cycle file (interfaces.md section 3): JSON Lines, one cycle per line.

Validated at the boundary with pydantic in strict mode (no bool or string coercion, no NaN or
infinity); a bad line raises :class:`CycleFileError` naming the file, the line number and the
field. Beyond the types: times of flight within the frame's 0..65535 µs, at most
:data:`MAX_ECHOES` per path, every path one of the ring's (when the ring's paths are given),
no path twice in a cycle, a laser scan and odometry within ``[inputs]``
(:mod:`sonard.cycles.bounds`), ``t`` never decreasing from one cycle to the next.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sonard.cycles.bounds import InputBounds, laser_problem, odom_problem
from sonard.cycles.header import is_header, parse_header
from sonard.cycles.model import MAX_ECHOES, Cycle, LaserScan
from sonard.errors import CycleFileError
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import EchoPaths
from sonard.jsonlines import load_line, numbered_lines

NonNegInt = Annotated[int, Field(ge=0, le=255)]
Tof = Annotated[float, Field(ge=0.0, le=65535.0)]  # the frame's u16 µs
_STRICT = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class OdomRecord(BaseModel):
    model_config = _STRICT
    x_m: float
    y_m: float
    theta_rad: float


class LaserRecord(BaseModel):
    model_config = _STRICT
    angle_min_rad: float
    angle_increment_rad: Annotated[float, Field(gt=0.0)]
    ranges_m: list[Annotated[float, Field(ge=0.0)] | None]


class CycleRecord(BaseModel):
    """One line of the recorded-cycle file."""

    model_config = ConfigDict(extra="ignore", strict=True, allow_inf_nan=False)
    seq: Annotated[int, Field(ge=0)]
    t: float
    odom: OdomRecord | None = None
    sensor_ok: list[bool] | None = None
    echoes: list[tuple[NonNegInt, NonNegInt, Annotated[list[Tof], Field(max_length=MAX_ECHOES)]]]
    laser: LaserRecord | None = None


def _validate(text: str, file: str, line: int) -> CycleRecord:
    try:
        # JSON mode: strict types, JSON arrays for tuples; jiter bounds the nesting depth
        return CycleRecord.model_validate_json(text)
    except ValidationError as e:
        err = e.errors()[0]
        if err["type"] == "json_invalid":
            why = str(err.get("ctx", {}).get("error", err["msg"]))
            raise CycleFileError(file, line, "", f"not JSON: {why}") from None
        loc = ".".join(str(p) for p in err["loc"]) or "(record)"
        raise CycleFileError(file, line, loc, err["msg"]) from None


def parse_cycle(
    text: str,
    sensor_count: int,
    file: str = "<cycles>",
    line: int = 1,
    *,
    paths: EchoPaths | None = None,
    bounds: InputBounds | None = None,
) -> Cycle:
    """Parse one JSON line into a :class:`Cycle`; raises :class:`CycleFileError`.

    With ``paths`` (the ring's echo paths) a (tx, rx) the ring does not have is an error."""
    rec = _validate(text, file, line)
    b = bounds if bounds is not None else InputBounds()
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
    _check_paths(rec, sensor_count, paths, file, line)
    laser = None
    if rec.laser is not None:
        lr = rec.laser
        ranges = np.array([math.nan if v is None else v for v in lr.ranges_m], dtype=float)
        bad = laser_problem(lr.angle_min_rad, lr.angle_increment_rad, ranges, b)
        if bad is not None:
            raise CycleFileError(file, line, f"laser.{bad[0]}", bad[1])
        laser = LaserScan(lr.angle_min_rad, lr.angle_increment_rad, ranges)
    odom = None
    if rec.odom is not None:
        o = rec.odom
        bad = odom_problem(o.x_m, o.y_m, o.theta_rad, b)
        if bad is not None:
            raise CycleFileError(file, line, f"odom.{bad[0]}", bad[1])
        odom = Pose2(o.x_m, o.y_m, o.theta_rad)
    return Cycle.from_echo_lists(
        rec.seq, rec.t, rec.echoes, sensor_count, rec.sensor_ok, odom=odom, laser=laser
    )


def _check_paths(
    rec: CycleRecord, n: int, paths: EchoPaths | None, file: str, line: int
) -> None:
    if not rec.echoes:
        return
    key = np.array([tx * n + rx for tx, rx, _ in rec.echoes], dtype=np.int64)
    if paths is not None:
        idx = paths.index.reshape(-1)[key] if paths.index.shape[0] == n else None
        if idx is None:
            raise CycleFileError(file, line, "echoes", f"the ring's paths are not for {n} sensors")
        missing = np.flatnonzero(idx < 0)
        if missing.shape[0]:
            k = int(missing[0])
            tx, rx, _ = rec.echoes[k]
            raise CycleFileError(
                file, line, f"echoes.{k}", f"path ({tx}, {rx}) is not an echo path of the ring"
            )
    order = np.argsort(key, kind="stable")
    dup = np.flatnonzero(key[order][1:] == key[order][:-1])
    if dup.shape[0]:
        k = int(order[dup[0] + 1])
        tx, rx, _ = rec.echoes[k]
        raise CycleFileError(file, line, f"echoes.{k}", f"path ({tx}, {rx}) given twice")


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
    *,
    paths: EchoPaths | None = None,
    bounds: InputBounds | None = None,
) -> Iterator[Cycle]:
    """Cycles of a recorded file in order; blank lines and a header record on the first line
    (sonard.cycles.header) are skipped.

    With ``skip_bad`` a bad line (including one not valid UTF-8, or whose ``t`` is before the
    previous good cycle's) is appended to ``errors`` (when given) and skipped.
    """
    name = str(path)
    last_t = -math.inf
    first = True
    for n, text in numbered_lines(path, CycleFileError, skip_bad=skip_bad, errors=errors):
        if first:
            first = False
            if '"header"' in text:  # an optional header record (format version 2)
                raw = load_line(text, name, n, CycleFileError)
                if is_header(raw):
                    parse_header(raw, name, n)
                    continue
        try:
            c = parse_cycle(text, sensor_count, name, n, paths=paths, bounds=bounds)
            if c.t < last_t:
                raise CycleFileError(name, n, "t", f"{c.t} is before the previous cycle's {last_t}")
        except CycleFileError as e:
            if not skip_bad:
                raise
            if errors is not None:
                errors.append(e)
            continue
        last_t = c.t
        yield c


def write_cycles(out: IO[str], cycles: Iterable[Cycle]) -> int:
    """Write cycles as JSON Lines; returns the count."""
    n = 0
    for c in cycles:
        out.write(cycle_to_json(c))
        out.write("\n")
        n += 1
    return n
