"""The error hierarchy of sonard.

::

    SonardError
     ├── ConfigError        a configuration file or key is wrong (CLI exit 2)
     ├── InputFileError     a recorded-cycle, map or result file is wrong (CLI exit 2)
     │    ├── CycleFileError
     │    └── MapFileError
     ├── LinkError          the serial link to the DSP board failed (the daemon reconnects)
     └── EnvironmentalError the machine, not the configuration (an endpoint in use): exit 1,
                            so systemd restarts the service

Every message names the file, line or key and what is wrong.
"""

from __future__ import annotations


class SonardError(Exception):
    """Base of all errors sonard raises on purpose."""


class ConfigError(SonardError):
    """A configuration error: ``file: key: reason``."""

    def __init__(self, file: str, key: str, reason: str) -> None:
        self.file = file
        self.key = key
        self.reason = reason
        super().__init__(f"{file}: {key}: {reason}")


class InputFileError(SonardError):
    """Bad content in an input file: ``file:line: field: reason``."""

    def __init__(self, file: str, line: int | None, field: str, reason: str) -> None:
        self.file = file
        self.line = line
        self.field = field
        self.reason = reason
        where = f"{file}:{line}" if line is not None else file
        super().__init__(f"{where}: {field}: {reason}" if field else f"{where}: {reason}")


class CycleFileError(InputFileError):
    """A recorded-cycle (JSON Lines) file is malformed."""


class MapFileError(InputFileError):
    """A map file is malformed."""


class LinkError(SonardError):
    """The serial link to the DSP board failed."""


class EnvironmentalError(SonardError):
    """A failure of the environment, not of the configuration (e.g. a Zenoh endpoint another
    process holds): the CLI exits 1, which the systemd unit retries (2 it does not)."""
