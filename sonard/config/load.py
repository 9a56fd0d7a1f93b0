"""Loading a TOML configuration with errors that name the file, key and reason."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from sonard.config.model import SonardConfig
from sonard.errors import ConfigError

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent.parent / "config" / "xr4000.toml"


def _key(loc: tuple[int | str, ...]) -> str:
    parts: list[str] = []
    for p in loc:
        if isinstance(p, int):
            parts[-1:] = [f"{parts[-1]}[{p}]"] if parts else [f"[{p}]"]
        else:
            parts.append(p)
    return ".".join(parts) or "(file)"


def parse_config(data: dict[str, Any], file: str = "<config>") -> SonardConfig:
    """Validate a parsed TOML document."""
    try:
        return SonardConfig.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        loc = tuple(err["loc"])
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "value_error":
            # our validators say "key: reason" about a key inside the section
            msg = msg.removeprefix("Value error, ")
            head, sep, rest = msg.partition(": ")
            if sep and head.isidentifier():
                loc, msg = (*loc, head), rest
        raise ConfigError(file, _key(loc), msg) from None


def load_config(path: str | Path | None = None) -> SonardConfig:
    """Read and validate a TOML file; ``None`` gives the built-in defaults (the XR4000 ring)."""
    if path is None:
        return SonardConfig()
    name = str(path)
    try:
        text = Path(path).read_bytes()
    except OSError as e:
        raise ConfigError(name, "(file)", e.strerror or str(e)) from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(name, "(file)", "not UTF-8 text") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(name, "(file)", f"not valid TOML: {e}") from None
    return parse_config(data, name)
