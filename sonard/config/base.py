"""Common base of configuration sections: unknown keys are errors, values strictly typed.

Strict (pydantic strict mode): no coercion across types: ``count = "24"``, ``count = true`` or
``publish_echoes = 1`` are errors; an integer is accepted where a float is meant (TOML's
``1`` for ``1.0``). Non-finite floats (``nan``, ``inf``, which TOML can spell) are errors.
Fixed-length arrays read from TOML lists use :data:`TomlTuple` items.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, Strict

# a float item of a fixed-length TOML array: strict and finite inside a lax (list → tuple) field
StrictFloat = Annotated[float, Strict()]
# a fixed-length array field (TOML has lists, not tuples): Annotated[tuple[...], TomlTuple]
TomlTuple = Field(strict=False)


class Section(BaseModel):
    """A TOML section; unknown keys are rejected, values are not coerced across types."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)
