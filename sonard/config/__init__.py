"""Configuration: TOML validated by pydantic (interfaces.md sections 1 and 1b)."""

from sonard.config.load import load_config, parse_config
from sonard.config.model import SonardConfig

__all__ = ["SonardConfig", "load_config", "parse_config"]
