"""Simulation scenarios: a map, a 17-location path, continuous drives and a start pose.

Scenario file (JSON, ``config/scenarios/<name>.json``)::

    {"map": <map file object, interfaces.md section 4>,
     "paths": {"locations": [[x, y, theta], ...],
               "drive": {"waypoints": [[x, y], ...], "speed_m_s": 0.2,
                         "turn_rate_rad_s": 0.5},
               "drives": {"tour": {<like drive>}, ...}},
     "start": [x, y, theta]}

``drive`` is the default drive (path name ``drive``); ``drives`` adds further named drives
(optional; a name must not be ``static``, ``locations`` or ``drive``). Each drive moves
along the waypoint polyline at ``speed_m_s`` looking along each leg, and turns on the spot
at ``turn_rate_rad_s`` at every waypoint (including the first, from the start heading);
when the last waypoint equals the first, it loops, otherwise it stops there.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

import sonard
from sonard.errors import InputFileError
from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2
from sonard.maps.mapfile import parse_map
from sonard.maps.model import LineMap
from sonard.sim.environment import Environment

SCENARIO_DIR = Path(sonard.__file__).resolve().parent.parent / "config" / "scenarios"
# an installed wheel may carry copies as package data
PACKAGED_DIR = Path(sonard.__file__).resolve().parent / "data" / "scenarios"

FloatArray = NDArray[np.float64]


class ScenarioFileError(InputFileError):
    """A scenario file is malformed."""


class _Drive(BaseModel):
    model_config = ConfigDict(extra="forbid")
    waypoints: Annotated[list[tuple[float, float]], Field(min_length=2)]
    speed_m_s: Annotated[float, Field(gt=0.0)] = 0.2
    turn_rate_rad_s: Annotated[float, Field(gt=0.0)] = 0.5


RESERVED_PATHS = ("static", "locations", "drive")


class _Paths(BaseModel):
    model_config = ConfigDict(extra="forbid")
    locations: list[tuple[float, float, float]] = Field(default_factory=list)
    drive: _Drive | None = None
    drives: dict[str, _Drive] = Field(default_factory=dict)

    @field_validator("drives")
    @classmethod
    def _names(cls, v: dict[str, _Drive]) -> dict[str, _Drive]:
        for k in v:
            if k in RESERVED_PATHS or not k:
                raise ValueError(f"drive name {k!r} is reserved or empty")
        return v


class _Scenario(BaseModel):
    model_config = ConfigDict(extra="allow")
    map: dict[str, Any]
    paths: _Paths = Field(default_factory=_Paths)
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class DrivePath:
    """Piecewise motion: turn to each leg's heading, then drive it (time-parametrised)."""

    start: Pose2
    waypoints: FloatArray  # (W, 2)
    speed_m_s: float
    turn_rate_rad_s: float

    @property
    def closed(self) -> bool:
        return bool(np.allclose(self.waypoints[0], self.waypoints[-1], atol=1e-6))

    def _pieces(self) -> list[tuple[float, Pose2, Pose2]]:
        """(duration, pose at start, pose at end) of each turn and straight piece."""
        out: list[tuple[float, Pose2, Pose2]] = []
        pose = self.start
        pts = [(float(p[0]), float(p[1])) for p in self.waypoints]
        if math.dist((pose.x, pose.y), pts[0]) > 1e-9:
            pts.insert(0, (pose.x, pose.y))
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            ln = math.dist(a, b)
            if ln < 1e-9:
                continue
            head = math.atan2(b[1] - a[1], b[0] - a[0])
            turn = wrap_angle(head - pose.theta)
            here = Pose2(a[0], a[1], pose.theta)
            if abs(turn) > 1e-9:
                out.append((abs(turn) / self.turn_rate_rad_s, here, Pose2(a[0], a[1], head)))
            out.append((ln / self.speed_m_s, Pose2(a[0], a[1], head), Pose2(b[0], b[1], head)))
            pose = Pose2(b[0], b[1], head)
        if self.closed:
            turn = wrap_angle(self.start.theta - pose.theta)
            if abs(turn) > 1e-9:
                back = Pose2(pose.x, pose.y, self.start.theta)
                out.append((abs(turn) / self.turn_rate_rad_s, pose, back))
        return out

    @property
    def duration_s(self) -> float:
        return sum(p[0] for p in self._pieces())

    def pose_at(self, t: float) -> Pose2:
        pieces = self._pieces()
        if not pieces:
            return self.start
        total = sum(p[0] for p in pieces)
        if self.closed and total > 0.0:
            t = t % total
        for dur, a, b in pieces:
            if t <= dur:
                f = t / dur if dur > 0 else 1.0
                return Pose2(
                    a.x + f * (b.x - a.x),
                    a.y + f * (b.y - a.y),
                    wrap_angle(a.theta + f * wrap_angle(b.theta - a.theta)),
                )
            t -= dur
        return pieces[-1][2]


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    map: LineMap
    environment: Environment
    start: Pose2
    locations: tuple[Pose2, ...]
    drive: DrivePath | None
    # further named drives (paths.drives), in file order
    drives: tuple[tuple[str, DrivePath], ...] = ()

    def drive_named(self, name: str) -> DrivePath | None:
        """The drive called ``name`` (``drive``: the default drive), None if there is none."""
        if name == "drive":
            return self.drive
        return dict(self.drives).get(name)

    @property
    def path_names(self) -> tuple[str, ...]:
        """The path names a Simulator accepts for this scenario."""
        out = ["static"]
        if self.locations:
            out.append("locations")
        if self.drive is not None:
            out.append("drive")
        return (*out, *(n for n, _ in self.drives))


def parse_scenario(data: Any, file: str = "<scenario>", name: str | None = None) -> Scenario:
    try:
        sc = _Scenario.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "(scenario)"
        raise ScenarioFileError(file, None, loc, err["msg"]) from None
    m = parse_map(sc.map, file)
    start = Pose2(*sc.start)

    def mk(d: _Drive) -> DrivePath:
        return DrivePath(
            start, np.array(d.waypoints, dtype=np.float64), d.speed_m_s, d.turn_rate_rad_s
        )

    drive = mk(sc.paths.drive) if sc.paths.drive is not None else None
    drives = tuple((k, mk(d)) for k, d in sc.paths.drives.items())
    nm = name if name is not None else str(data.get("name", Path(file).stem))
    return Scenario(
        nm, m, Environment.from_map(m), start,
        tuple(Pose2(*p) for p in sc.paths.locations), drive, drives,
    )


def scenario_names() -> list[str]:
    return sorted({p.stem for d in (SCENARIO_DIR, PACKAGED_DIR) for p in d.glob("*.json")})


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A scenario by name (``config/scenarios/<name>.json``) or by file path."""
    p = Path(name_or_path)
    if not p.suffix and not p.exists():
        p = SCENARIO_DIR / f"{name_or_path}.json"
        if not p.exists():
            p = PACKAGED_DIR / f"{name_or_path}.json"
        if not p.exists():
            raise ScenarioFileError(
                str(name_or_path), None, "",
                f"no such scenario (known: {', '.join(scenario_names())})",
            )
    name = str(p)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise ScenarioFileError(name, None, "", e.strerror or str(e)) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ScenarioFileError(name, e.lineno, "", f"not JSON: {e.msg}") from None
    if not isinstance(data, dict):
        raise ScenarioFileError(name, None, "", "not a JSON object")
    return parse_scenario(data, name, p.stem)


def map_scenario(m: LineMap, name: str = "map", start: Pose2 | None = None) -> Scenario:
    """A scenario of a bare map (static pose)."""
    s = start or Pose2(0.0, 0.0, 0.0)
    return Scenario(name, m, Environment.from_map(m), s, (), None)
