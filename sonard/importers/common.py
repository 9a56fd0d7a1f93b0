"""What every importer shares: the error type, bad-input policy, progress and the output file.

An importer turns a foreign recording into the recorded-cycle file (interfaces.md section 3,
docs/real-data.md). A malformed line or message raises :class:`ImportInputError` naming the
file, the position (line number or message index) and what is wrong; with ``skip_bad`` it is
counted in :class:`BadInput` and the import carries on.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from sonard.errors import InputFileError
from sonard.geometry.pose import Pose2


class ImportInputError(InputFileError):
    """A foreign recording is malformed: ``file:position: field: reason``."""


@dataclass(slots=True)
class BadInput:
    """The bad-input policy of one import: stop at the first error or count and carry on."""

    skip_bad: bool = False
    errors: list[ImportInputError] = field(default_factory=list)

    def report(self, err: ImportInputError) -> None:
        """Raise ``err`` (stop) or count it (``skip_bad``)."""
        if not self.skip_bad:
            raise err
        self.errors.append(err)

    @property
    def count(self) -> int:
        return len(self.errors)


class Progress:
    """Progress of a long import on stderr.

    On a terminal a live line (every 0.1 s); otherwise one line every ``period_s`` (only files
    that take that long print anything before the summary).
    """

    def __init__(
        self, label: str, total: float | None, stream: IO[str] | None = None,
        period_s: float = 5.0, enabled: bool = True,
    ) -> None:
        self.label = label
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        self.period = 0.1 if self.tty else period_s
        self.enabled = enabled
        self._last = time.monotonic()
        self._shown = False

    def update(self, done: float, what: str) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < self.period:
            return
        self._last = now
        frac = f"{100.0 * done / self.total:5.1f} % " if self.total else ""
        msg = f"sonard import {self.label}: {frac}{what}"
        if self.tty:
            self.stream.write(f"\r{msg}\x1b[K")
            self._shown = True
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._shown:
            self.stream.write("\n")
            self.stream.flush()


class AtomicJsonLines:
    """A JSON Lines file written next to its destination and renamed into place on success;
    on an exception the partial file is removed and the destination left untouched."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.count = 0
        self._fh: IO[str] | None = None
        self._tmp: str | None = None

    def __enter__(self) -> AtomicJsonLines:
        folder = self.path.parent if str(self.path.parent) else Path(".")
        try:
            fd, self._tmp = tempfile.mkstemp(
                prefix=f".{self.path.name}.", suffix=".part", dir=folder
            )
        except OSError as e:
            raise ImportInputError(str(self.path), None, "", e.strerror or str(e)) from None
        self._fh = os.fdopen(fd, "w", encoding="utf-8")
        return self

    def write(self, record: dict[str, Any], count: bool = True) -> None:
        """Write one record (``count=False``: a header, not counted)."""
        assert self._fh is not None
        self._fh.write(json.dumps(record, separators=(",", ":"), allow_nan=False))
        self._fh.write("\n")
        self.count += int(count)

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        assert self._fh is not None
        assert self._tmp is not None
        self._fh.close()
        if exc_type is None:
            os.replace(self._tmp, self.path)
        else:
            with contextlib.suppress(OSError):
                os.unlink(self._tmp)


@contextlib.contextmanager
def optional_writer(path: str | Path | None) -> Iterator[AtomicJsonLines | None]:
    """:class:`AtomicJsonLines` when a path is given, else ``None``."""
    if path is None:
        yield None
        return
    with AtomicJsonLines(path) as w:
        yield w


def interpolate_poses(
    ts: NDArray[np.float64], poses: NDArray[np.float64], t: float
) -> tuple[float, float, float] | None:
    """The pose (x, y, θ) at time t between samples (ts ascending, poses (N, 3)); θ along the
    shorter arc; clamped to the first / last sample outside; ``None`` without samples."""
    m = ts.shape[0]
    if m == 0:
        return None
    j = int(np.searchsorted(ts, t, side="right"))
    if j <= 0:
        return float(poses[0, 0]), float(poses[0, 1]), float(poses[0, 2])
    if j >= m:
        return float(poses[-1, 0]), float(poses[-1, 1]), float(poses[-1, 2])
    t0, t1 = float(ts[j - 1]), float(ts[j])
    a, b = Pose2(*poses[j - 1].tolist()), Pose2(*poses[j].tolist())
    p = a.lerp(b, 0.0 if t1 <= t0 else (t - t0) / (t1 - t0))
    return p.x, p.y, p.theta
