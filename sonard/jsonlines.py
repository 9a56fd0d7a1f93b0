"""Reading JSON Lines files with errors that name the file and the line."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sonard.errors import InputFileError


def numbered_lines(
    path: str | Path, error: type[InputFileError] = InputFileError
) -> Iterator[tuple[int, str]]:
    """(line number, text) of every non-blank line; an unreadable file raises ``error``."""
    name = str(path)
    try:
        fh = open(path, encoding="utf-8")  # noqa: SIM115
    except OSError as e:
        raise error(name, None, "", e.strerror or str(e)) from None
    with fh:
        for n, text in enumerate(fh, start=1):
            if text.strip():
                yield n, text


def load_line(
    text: str, file: str, line: int, error: type[InputFileError] = InputFileError
) -> Any:
    """One line's JSON value; malformed JSON raises ``error`` naming file, line and column."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(file, line, "", f"not JSON: {e.msg} at column {e.colno}") from None
