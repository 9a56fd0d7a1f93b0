"""The map file (interfaces.md section 4), validated at the boundary: strict types (no bool
or string coercion), finite numbers only; every problem is a :class:`MapFileError` naming the
file and the field."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sonard.errors import MapFileError
from sonard.maps.model import LineMap, MapSegment

_KNOWN = ("p1", "p2", "laser_visible", "sonar_visible", "reflectivity", "cov", "observations",
          "source")


_STRICT = ConfigDict(extra="allow", strict=True, allow_inf_nan=False)


class _Seg(BaseModel):
    model_config = _STRICT
    p1: tuple[float, float]
    p2: tuple[float, float]
    laser_visible: bool = True
    sonar_visible: bool = True
    reflectivity: float = Field(default=1.0, ge=0.0, le=1.0)
    cov: tuple[tuple[float, float], tuple[float, float]] | None = None
    observations: int | None = None
    source: str | None = None


class _Map(BaseModel):
    model_config = _STRICT
    frame: str = "world"
    segments: list[_Seg]


def _error(e: ValidationError, file: str) -> MapFileError:
    err = e.errors()[0]
    if err["type"] == "json_invalid":
        why = str(err.get("ctx", {}).get("error", err["msg"]))
        return MapFileError(file, None, "", f"not JSON: {why}")
    return MapFileError(file, None, ".".join(str(p) for p in err["loc"]), err["msg"])


def parse_map(data: Any, file: str = "<map>") -> LineMap:
    """A map from a parsed JSON document, validated as its JSON text (strict JSON mode)."""
    try:
        text = json.dumps(data)
    except (TypeError, ValueError, RecursionError) as e:
        raise MapFileError(file, None, "", f"not a JSON document: {e}") from None
    try:
        m = _Map.model_validate_json(text)
    except ValidationError as e:
        raise _error(e, file) from None
    return _build(m, file)


def _build(m: _Map, file: str) -> LineMap:
    segs = []
    for k, s in enumerate(m.segments):
        if math.dist(s.p1, s.p2) == 0.0:
            raise MapFileError(file, None, f"segments.{k}", "p1 and p2 are the same point")
        dumped = s.model_dump()
        extra = {key: v for key, v in dumped.items() if key not in _KNOWN}
        segs.append(
            MapSegment(
                p1=s.p1, p2=s.p2, laser_visible=s.laser_visible, sonar_visible=s.sonar_visible,
                reflectivity=s.reflectivity, cov=s.cov, observations=s.observations,
                source=s.source, extra=extra,
            )
        )
    return LineMap(tuple(segs), m.frame)


def load_map(path: str | Path) -> LineMap:
    name = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as e:
        raise MapFileError(name, None, "", e.strerror or str(e)) from None
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise MapFileError(name, None, "", f"not UTF-8 text (byte {e.start + 1})") from None
    try:
        m = _Map.model_validate_json(raw)  # strict JSON mode; jiter bounds the nesting depth
    except ValidationError as e:
        raise _error(e, name) from None
    return _build(m, name)


def map_to_dict(m: LineMap) -> dict[str, Any]:
    segs: list[dict[str, Any]] = []
    for s in m.segments:
        d: dict[str, Any] = {"p1": list(s.p1), "p2": list(s.p2)}
        if not s.laser_visible:
            d["laser_visible"] = False
        if not s.sonar_visible:
            d["sonar_visible"] = False
        if s.reflectivity != 1.0:
            d["reflectivity"] = s.reflectivity
        if s.cov is not None:
            d["cov"] = [list(r) for r in s.cov]
        if s.observations is not None:
            d["observations"] = s.observations
        if s.source is not None:
            d["source"] = s.source
        d.update(s.extra)
        segs.append(d)
    return {"frame": m.frame, "segments": segs}


def write_map(path: str | Path, m: LineMap) -> None:
    Path(path).write_text(json.dumps(map_to_dict(m), indent=1) + "\n", encoding="utf-8")
