"""Structured logs on stderr: logfmt lines (``level=… logger=… msg="…" key=value``).

Under systemd (``$JOURNAL_STREAM`` set) the timestamp is left to journald and the level is
also given as a ``<N>`` syslog prefix so ``journalctl -p`` filters work.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from typing import Any

_SYSLOG = {"DEBUG": 7, "INFO": 6, "WARNING": 4, "ERROR": 3, "CRITICAL": 2}
_STD = set(vars(logging.LogRecord("", 0, "", 0, "", None, None))) | {"message", "asctime"}


def _q(v: Any) -> str:
    s = str(v)
    if s == "" or any(c in s for c in ' "=\n\t'):
        s = '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    return s


class LogfmtFormatter(logging.Formatter):
    """``ts=… level=info logger=sonard.daemon msg="…"`` plus any ``extra=`` fields."""

    def __init__(self, journald: bool = False) -> None:
        super().__init__()
        self.journald = journald

    def format(self, record: logging.LogRecord) -> str:
        parts = []
        if self.journald:
            parts.append(f"<{_SYSLOG.get(record.levelname, 6)}>")
        else:
            ts = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
            parts.append(f"ts={ts}.{int(record.msecs):03d}Z")
        parts.append(f"level={record.levelname.lower()}")
        parts.append(f"logger={record.name}")
        parts.append(f"msg={_q(record.getMessage())}")
        for k, v in vars(record).items():
            if k not in _STD and not k.startswith("_"):
                parts.append(f"{k}={_q(v)}")
        if record.exc_info:
            parts.append(f"exc={_q(self.formatException(record.exc_info))}")
        return " ".join(parts)


def setup_logging(level: str = "info") -> None:
    """Route the ``sonard`` loggers to stderr in logfmt."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(LogfmtFormatter(journald=bool(os.environ.get("JOURNAL_STREAM"))))
    root = logging.getLogger("sonard")
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    root.propagate = False
