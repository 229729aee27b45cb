"""Shared output helpers for sub-commands: JSON to stdout, compact number formatting."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np


def _plain(value: Any) -> Any:
    """Convert numpy scalars/arrays and tuples to JSON-native types; NaN/inf become null."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return _plain(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def emit_json(obj: Any) -> None:
    """Write ``obj`` as one JSON document to stdout (numbers as numbers)."""
    json.dump(_plain(obj), sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def fmt(x: float, digits: int = 6) -> str:
    """A number for humans: ``0.1381``, ``1.2e-07``."""
    return f"{x:.{digits}g}"


def fmt_directed(x: float | None, digits: int, rounding: str) -> str:
    """``x`` to ``digits`` significant digits rounded ``"up"`` (upper bounds) or ``"down"``
    (lower bounds, success rates), from the digits JSON stores (repr): never optimistic."""
    from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal

    if x is None or not math.isfinite(x):
        return "inf" if x is None or x > 0 else "-inf"
    exact = Decimal(repr(float(x)))
    if exact == 0:
        return "0"
    quantum = Decimal(1).scaleb(exact.adjusted() - digits + 1)
    mode = ROUND_CEILING if rounding == "up" else ROUND_FLOOR
    return f"{exact.quantize(quantum, rounding=mode).normalize():g}"


def percent_floor(x: float) -> str:
    """A fraction as a percentage with two decimals, rounded down (a guaranteed rate)."""
    from decimal import ROUND_FLOOR, Decimal

    return f"{(Decimal(repr(float(x))) * 100).quantize(Decimal('0.01'), ROUND_FLOOR)}%"
