"""Result records (interfaces.md section 5) read back from a replay output file."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sonard.errors import InputFileError
from sonard.jsonlines import load_line, numbered_lines

Cov2 = tuple[tuple[float, float], tuple[float, float]]


class LineRecord(BaseModel):
    model_config = ConfigDict(extra="allow")
    method: Literal["psc", "tr", "laser", "edkf"]
    frame: Literal["robot", "world"] = "robot"
    rho_m: Annotated[float, Field(ge=0.0)]
    theta_rad: float
    cov: Cov2
    p1: tuple[float, float]
    p2: tuple[float, float]
    paths: list[tuple[int, int]] = Field(default_factory=list)


class PoseRecord(BaseModel):
    model_config = ConfigDict(extra="allow")
    x_m: float
    y_m: float
    theta_rad: float
    cov: list[list[float]]
    lost: bool = False


class ConfidenceRecord(BaseModel):
    model_config = ConfigDict(extra="allow")
    simulation: list[float] | None = None
    neighborhood: list[float] | None = None
    overall: list[float] | None = None
    faulty: list[int] = Field(default_factory=list)
    unassessed: list[int] = Field(default_factory=list)


class ResultRecord(BaseModel):
    model_config = ConfigDict(extra="allow")
    seq: int
    t: float
    lines: list[LineRecord]
    pose: PoseRecord | None = None
    confidence: ConfidenceRecord | None = None
    timing_ms: dict[str, float] = Field(default_factory=dict)


def iter_results(path: str | Path) -> Iterator[ResultRecord]:
    """Result records of a file in order; a bad line raises :class:`InputFileError`."""
    name = str(path)
    for n, text in numbered_lines(path):
        try:
            yield ResultRecord.model_validate(load_line(text, name, n))
        except ValidationError as e:
            err = e.errors()[0]
            loc = ".".join(str(p) for p in err["loc"])
            raise InputFileError(name, n, loc, err["msg"]) from None
