"""UTF-8 JSON payloads (interfaces.md 5/6): encoding with NaN → null and numpy values."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def _default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, (set, frozenset, tuple)):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _clean(o: Any) -> Any:
    """Replace non-finite floats (not valid JSON) by null, recursively."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, np.generic):
        return _clean(o.item())
    return o


def encode(obj: Any) -> bytes:
    """Compact UTF-8 JSON; NaN/inf become null (strict JSON for any subscriber)."""
    try:
        text = json.dumps(obj, separators=(",", ":"), allow_nan=False, default=_default)
    except ValueError:
        text = json.dumps(_clean(obj), separators=(",", ":"), allow_nan=False, default=_default)
    return text.encode("utf-8")


def decode(payload: bytes) -> Any:
    """Parse a UTF-8 JSON payload; raises ``ValueError`` (incl. JSON/Unicode errors)."""
    return json.loads(payload.decode("utf-8"))
