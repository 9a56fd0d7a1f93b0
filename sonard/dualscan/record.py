"""The recorded dual scan (docs/interfaces.md section 8, version 1): one 360° scan per record.

    {"format": "sonard-dualscan", "version": 1, "seq": 0, "t": 0.0,
     "pose": {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0},
     "angles_rad": [0.0, 0.0314, ...], "d1_m": [1.52, null, ...], "d2_m": [1.49, null, ...],
     "images": [{"step": 0, "file": "scan0000_step000.pgm"}, ...]}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.pose import Pose2

FORMAT = "sonard-dualscan"
VERSION = 1
FloatArray = NDArray[np.float64]


class ScanRecordError(ValueError):
    """A bad field: ``field`` names it."""

    def __init__(self, field_name: str, reason: str) -> None:
        self.field = field_name
        self.reason = reason
        super().__init__(f"{field_name}: {reason}")


@dataclass(frozen=True, slots=True)
class ImageRef:
    """A camera image taken at step ``step``, stored in ``file`` beside the scan file."""

    step: int
    file: str


@dataclass(frozen=True, slots=True)
class DualScanRecord:
    """One 360° scan: platform angles, readings per step (NaN: none), images, scan pose."""

    seq: int
    t: float
    angles: FloatArray
    d1: FloatArray
    d2: FloatArray
    pose: Pose2 | None = None
    images: tuple[ImageRef, ...] = field(default=())

    def as_record(self) -> dict[str, Any]:
        def num(a: FloatArray) -> list[float | None]:
            return [None if not math.isfinite(v) else float(v) for v in a]

        out: dict[str, Any] = {"format": FORMAT, "version": VERSION, "seq": self.seq,
                               "t": self.t}
        if self.pose is not None:
            out["pose"] = {"x_m": self.pose.x, "y_m": self.pose.y,
                           "theta_rad": self.pose.theta}
        out["angles_rad"] = [float(a) for a in self.angles]
        out["d1_m"] = num(self.d1)
        out["d2_m"] = num(self.d2)
        if self.images:
            out["images"] = [{"step": i.step, "file": i.file} for i in self.images]
        return out


def is_dualscan(obj: object) -> bool:
    """Whether a decoded JSON record is a dual scan (its ``format``)."""
    return isinstance(obj, dict) and obj.get("format") == FORMAT


def _num(v: object, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        raise ScanRecordError(name, f"expected a finite number, got {v!r}")
    return float(v)


def _array(obj: dict[str, Any], name: str, nullable: bool) -> FloatArray:
    v = obj.get(name)
    if not isinstance(v, list):
        raise ScanRecordError(name, "expected a list of numbers")
    out = np.empty(len(v))
    for i, x in enumerate(v):
        if x is None and nullable:
            out[i] = np.nan
        else:
            out[i] = _num(x, f"{name}[{i}]")
    return out


def parse_record(obj: object) -> DualScanRecord:
    """Validate one decoded JSON record; errors name the field."""
    if not isinstance(obj, dict):
        raise ScanRecordError("(record)", "expected a JSON object")
    if obj.get("format") != FORMAT:
        raise ScanRecordError("format", f"expected {FORMAT!r}")
    if obj.get("version") != VERSION:
        raise ScanRecordError("version", f"unsupported version {obj.get('version')!r}")
    known = {"format", "version", "seq", "t", "pose", "angles_rad", "d1_m", "d2_m", "images"}
    extra = sorted(set(obj) - known)
    if extra:
        raise ScanRecordError(extra[0], "unknown field")
    seq = obj.get("seq")
    if isinstance(seq, bool) or not isinstance(seq, int):
        raise ScanRecordError("seq", "expected an integer")
    t = _num(obj.get("t"), "t")
    angles = _array(obj, "angles_rad", False)
    d1 = _array(obj, "d1_m", True)
    d2 = _array(obj, "d2_m", True)
    if not (angles.size == d1.size == d2.size) or angles.size == 0:
        raise ScanRecordError("d1_m", f"angles_rad, d1_m and d2_m need the same non-zero "
                                      f"length (got {angles.size}, {d1.size}, {d2.size})")
    pose = None
    if obj.get("pose") is not None:
        p = obj["pose"]
        if not isinstance(p, dict):
            raise ScanRecordError("pose", "expected an object")
        pose = Pose2(_num(p.get("x_m"), "pose.x_m"), _num(p.get("y_m"), "pose.y_m"),
                     _num(p.get("theta_rad"), "pose.theta_rad"))
    images: list[ImageRef] = []
    for i, im in enumerate(obj.get("images") or []):
        if not isinstance(im, dict) or not isinstance(im.get("file"), str):
            raise ScanRecordError(f"images[{i}].file", "expected a file name")
        step = im.get("step")
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < angles.size:
            raise ScanRecordError(f"images[{i}].step", f"expected a step 0..{angles.size - 1}")
        images.append(ImageRef(step, im["file"]))
    return DualScanRecord(seq=seq, t=t, angles=angles, d1=d1, d2=d2, pose=pose,
                          images=tuple(images))
