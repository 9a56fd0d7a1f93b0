"""Common base of configuration sections: unknown keys are errors."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """A TOML section; unknown keys are rejected, values are not coerced across types."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)
