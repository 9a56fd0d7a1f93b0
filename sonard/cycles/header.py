"""The recorded-cycle file's optional header record (format version 2, docs/interfaces.md 3).

The first line of a version-2 file may be ``{"header": {...}}``: the format version, the
sensor geometry the cycles were recorded with (the ``[sensors]`` section as JSON, or
``null`` when there is no sonar) and the source (what wrote the file, from what). A version-1
file has no header; both are read. ``sonard replay`` warns when the header's geometry
disagrees with the configuration's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sonard.config.sensors import SensorsConfig
from sonard.errors import CycleFileError
from sonard.jsonlines import numbered_lines

FORMAT = "sonard-cycles"
VERSION = 2  # 1: no header; 2: optional header record on the first line
HEADER_KEY = "header"


class CycleFileHeader(BaseModel):
    """The header record's content."""

    model_config = ConfigDict(extra="allow")
    format: str = FORMAT
    version: int = Field(VERSION, ge=1)
    sensors: dict[str, Any] | None = None  # the [sensors] section; null = no sonar
    laser: dict[str, Any] | None = None  # what the scans are (scanner, offsets), free form
    source: dict[str, Any] = Field(default_factory=dict)  # kind, file, program, options


def is_header(raw: Any) -> bool:
    return isinstance(raw, dict) and HEADER_KEY in raw and "echoes" not in raw


def header_record(
    source: dict[str, Any],
    sensors: SensorsConfig | None,
    laser: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The header line's JSON object for a file recorded with ``sensors`` from ``source``."""
    from sonard import __version__

    src = {"program": f"sonard {__version__}", **source}
    geo = None if sensors is None else sensors.model_dump(mode="json", exclude_none=True)
    body = CycleFileHeader(sensors=geo, laser=laser, source=src)
    return {HEADER_KEY: body.model_dump(mode="json", exclude_none=True)}


def parse_header(raw: Any, file: str, line: int) -> CycleFileHeader:
    """Validate a header record; raises :class:`CycleFileError` naming the field."""
    try:
        h = CycleFileHeader.model_validate(raw[HEADER_KEY])
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "(record)"
        raise CycleFileError(file, line, f"header.{loc}", err["msg"]) from None
    if h.format != FORMAT:
        raise CycleFileError(file, line, "header.format", f"is {h.format!r}, not {FORMAT!r}")
    if h.version > VERSION:
        raise CycleFileError(
            file, line, "header.version", f"{h.version} is newer than this sonard reads ({VERSION})"
        )
    if h.sensors is not None:
        try:
            SensorsConfig.model_validate(h.sensors)
        except ValidationError as e:
            err = e.errors()[0]
            loc = ".".join(str(p) for p in err["loc"]) or "(section)"
            raise CycleFileError(file, line, f"header.sensors.{loc}", err["msg"]) from None
    return h


def read_header(path: str | Path) -> CycleFileHeader | None:
    """The header of a recorded-cycle file, ``None`` when its first line is a cycle."""
    name = str(path)
    # binary-safe (a line that is not UTF-8 is an error naming it); unreadable: CycleFileError
    for n, text in numbered_lines(path, CycleFileError):
        try:
            raw = json.loads(text)
        except (ValueError, RecursionError):  # not JSON, nested too deeply
            return None  # the cycle reader reports it
        return parse_header(raw, name, n) if is_header(raw) else None
    return None


def geometry_differences(header: CycleFileHeader, cfg: SensorsConfig) -> list[str]:
    """How the header's sensor geometry differs from the configuration's (empty: agrees).

    Compared: the sensor count, each sensor's position (1 mm) and heading (0.1°), the cone,
    the range limits and the temperature; a header without sensors (laser only) agrees.
    """
    if header.sensors is None:
        return []
    rec = SensorsConfig.model_validate(header.sensors)
    a, b = rec.ring(), cfg.ring()
    out: list[str] = []
    if a.count != b.count:
        return [f"{a.count} sensors in the recording, {b.count} in the configuration"]
    for i, (ma, mb) in enumerate(zip(a.mounts, b.mounts, strict=True)):
        if math.hypot(ma.x - mb.x, ma.y - mb.y) > 1e-3:
            out.append(f"sensor {i} at ({ma.x:.3f}, {ma.y:.3f}) m, configured ({mb.x:.3f}, "
                       f"{mb.y:.3f}) m")
        dh = math.degrees(math.remainder(ma.heading - mb.heading, 2.0 * math.pi))
        if abs(dh) > 0.1:
            out.append(f"sensor {i} heading {math.degrees(ma.heading):.1f}°, configured "
                       f"{math.degrees(mb.heading):.1f}°")
    for key in ("cone_deg", "neighbors", "closed", "range_min_m", "range_max_m",
                "temperature_c"):
        va, vb = getattr(rec, key), getattr(cfg, key)
        if va != vb:
            out.append(f"{key} {va} in the recording, {vb} configured")
    return out
