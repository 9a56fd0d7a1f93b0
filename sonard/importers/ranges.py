"""Per-sensor range tables (such as the SCITOS G5 24-sonar CSV) → recorded cycles.

One row per cycle: the ranges of the ring's sensors (metres, one column each, then anything
else — the SCITOS table's action label — ignored). ``[importer] csv_columns`` gives the
``[sensors]`` index of each range column; a range at or above ``no_return_m`` means no echo.
Each range becomes a direct echo with time of flight 2·r/c (c from ``sensors.temperature_c``),
so that the direct distance c·tof/2 of interfaces.md section 3 is the range again. Row k has
``t = k · csv_period_s``; there is no odometry.

Cells are separated by commas, else by semicolons, else by blanks or tabs. Lines starting
with ``#`` are comments. A first row whose range cells are all not numbers is a header row and
skipped; a malformed last row without a line end (a file cut off while written) is dropped
and said so (``notes``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonard.importers.common import BadInput, ImportInputError

FloatArray = NDArray[np.float64]


def direct_echoes(
    ranges: Sequence[float] | FloatArray, sensors: Sequence[int], no_return_m: float, c: float
) -> list[list[Any]]:
    """``[s, s, [tof µs]]`` for each (sensor, range); ``[s, s, []]`` for no echo."""
    out: list[list[Any]] = []
    for s, r in sorted(zip(sensors, ranges, strict=True)):
        r = float(r)
        if math.isfinite(r) and 0.0 < r < no_return_m:
            out.append([int(s), int(s), [round(2.0e6 * r / c, 3)]])
        else:
            out.append([int(s), int(s), []])
    return out


def column_sensors(columns: Sequence[int], sensor_count: int, name: str) -> list[int]:
    """The sensor of each range column; the identity when ``columns`` is empty."""
    cols = list(columns) if columns else list(range(sensor_count))
    if sorted(cols) != list(range(sensor_count)):
        raise ImportInputError(
            name, None, "importer.csv_columns",
            f"must name each of the {sensor_count} sensors once, is {cols}",
        )
    return cols


def _cells(text: str) -> list[str]:
    body = text.strip()
    for sep in (",", ";"):
        if sep in body:
            return [v.strip() for v in body.split(sep)]
    return body.split()


def _is_number(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True


def cycles(
    rows: Iterable[tuple[int, str]],
    name: str,
    sensors: Sequence[int],
    no_return_m: float,
    c: float,
    period_s: float,
    bad: BadInput,
    notes: list[str] | None = None,
) -> Iterator[dict[str, Any]]:
    """Recorded-cycle records of the table's rows (number, text); bad rows go to ``bad``,
    what was skipped on purpose (a header row, a truncated last row) to ``notes``."""
    n = len(sensors)
    seq = 0
    row = -1  # data rows so far, bad ones included: row k was read at k · period_s
    for line, text in rows:
        cells = _cells(text)
        if not any(cells) or cells[0].startswith("#"):
            continue
        if row == -1 and not any(_is_number(v) for v in cells[:n]):
            if notes is not None:
                notes.append(f"{name}:{line}: header row skipped ({', '.join(cells[:3])}, …)")
            row = -2  # only the first row can be a header
            continue
        row = max(row, -1) + 1
        try:
            if len(cells) < n:
                raise ImportInputError(name, line, "", f"{len(cells)} columns, need {n} ranges")
            try:
                r = [float(v) for v in cells[:n]]
            except ValueError as e:
                raise ImportInputError(name, line, "range", f"not a number ({e})") from None
            k = next((i for i, v in enumerate(r) if not math.isfinite(v) or v < 0.0), None)
            if k is not None:
                raise ImportInputError(name, line, f"column {k + 1}", f"range {r[k]} is invalid")
        except ImportInputError as e:
            if not text.endswith("\n"):  # only the last line of a file can lack its line end
                if notes is not None:
                    notes.append(f"dropped the unterminated last row (truncated file): {e}")
                continue
            bad.report(e)
            continue
        yield {
            "seq": seq,
            "t": round(row * period_s, 6),
            "echoes": direct_echoes(r, sensors, no_return_m, c),
        }
        seq += 1
