"""JSON-native values: what certificates, CLI output and result objects serialise."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["json_native"]


def json_native(value: Any) -> Any:
    """A copy with numpy scalars/arrays → Python numbers/lists, tuples → lists, mappings →
    dicts with string keys, and NaN/±inf → None (JSON has no such numbers)."""
    if isinstance(value, Mapping):
        return {str(k): json_native(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_native(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_native(value.tolist())
    if isinstance(value, np.generic):
        return json_native(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
