"""Reading JSON Lines files with errors that name the file and the line."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sonard.errors import InputFileError

MAX_LINE_BYTES = 64 * 1024 * 1024  # a longer line is an error (a binary file without newlines)


def numbered_lines(
    path: str | Path,
    error: type[InputFileError] = InputFileError,
    *,
    skip_bad: bool = False,
    errors: list[Any] | None = None,
) -> Iterator[tuple[int, str]]:
    """(line number, text) of every non-blank line; an unreadable file raises ``error``, so
    does a line that is not UTF-8 text (a binary file), unless ``skip_bad``: then the error is
    appended to ``errors`` and the line skipped."""
    name = str(path)
    try:
        fh = open(path, "rb")  # noqa: SIM115
    except OSError as e:
        raise error(name, None, "", e.strerror or str(e)) from None
    with fh:
        n = 0
        while True:
            try:
                raw = fh.readline(MAX_LINE_BYTES + 1)
                long = len(raw) > MAX_LINE_BYTES
                rest = raw
                while long and rest and not rest.endswith(b"\n"):
                    rest = fh.readline(MAX_LINE_BYTES)  # the rest of the line: skipped
            except OSError as e:  # a directory, a device gone
                raise error(name, n + 1 if n else None, "", e.strerror or str(e)) from None
            if not raw:
                return
            n += 1
            try:
                if long:
                    raise ValueError(f"longer than {MAX_LINE_BYTES} bytes")
                text = raw.decode("utf-8")
            except ValueError as e:
                why = (
                    f"not UTF-8 text (byte {e.start + 1}; a binary file?)"
                    if isinstance(e, UnicodeDecodeError)
                    else f"line {e}"
                )
                err = error(name, n, "", why)
                if not skip_bad:
                    raise err from None
                if errors is not None:
                    errors.append(err)
                continue
            if text.strip():
                yield n, text


def load_line(
    text: str, file: str, line: int, error: type[InputFileError] = InputFileError
) -> Any:
    """One line's JSON value; malformed JSON raises ``error`` naming file, line and column."""
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as e:
        raise error(file, line, "", f"not JSON: {e.msg} at column {e.colno}") from None
    except RecursionError:
        raise error(file, line, "", "not JSON: nested too deeply") from None
    except ValueError as e:  # NaN, Infinity
        raise error(file, line, "", f"not JSON: {e}") from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")
