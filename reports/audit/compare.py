"""How a recorded number is compared with the number re-derived from evidence.

Bounds are compared **one-sided**: an upper bound (``bound``, ``upper``, ``kl``, an empirical
cost, a δ, …) recorded *below* the recomputed one fails whatever the tolerance — floating-point
error may only make a bound more conservative — and one recorded above it by more than the
tolerance is reported as not matching; a lower end (``lower``, ``success_rate``) the other way
round. Every other float must match to the tolerance, integers, strings, booleans and nulls
exactly. The direction of a field is read from the last key of its path (``DIRECTIONS``).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator, Mapping
from typing import Any

from .checks import Check

__all__ = ["DIRECTIONS", "close", "compare_field", "differences", "direction"]

UP, DOWN = "up", "down"
# the last key of a field's path -> which side is conservative for it
_UPPER_KEYS = (
    "bound", "upper", "emp_cost_bound", "uncapped", "sample_convergence_bound", "budget",
    "baseline_bound", "prior_bound", "kl", "emp_cost", "emp", "mean", "emp_estimate",
    "emp_cost_estimate", "baseline_emp_cost", "held_out_cost", "baseline_held_out_cost",
    "test_cost", "prior_test_cost", "best_prior_test_cost", "real_cost", "delta", "delta_prime",
)  # fmt: skip
DIRECTIONS: Mapping[str, str] = {
    **dict.fromkeys(_UPPER_KEYS, UP),
    "lower": DOWN,
    "success_rate": DOWN,
}
_PATH = re.compile(r"\[\d+\]")


def direction(path: str) -> str | None:
    """``"up"``, ``"down"`` or None (two-sided) for a field path like ``bounds.kl.bound``."""
    parts = [p for p in _PATH.sub("", path).split(".") if p]
    if len(parts) >= 2 and parts[-2] == "delta_split":
        return UP  # a share of δ: a larger one claims less
    return DIRECTIONS.get(parts[-1]) if parts else None


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, Mapping):
        return "object"
    if isinstance(value, (list, tuple)):
        return "array"
    return type(value).__name__


def show(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    text = json.dumps(value, ensure_ascii=False, default=str)
    return text if len(text) <= 80 else text[:77] + "…"


def number_problem(
    recorded: float, recomputed: float, tolerance: float, side: str | None
) -> str | None:
    """Why ``recorded`` does not stand for ``recomputed`` (None: it does)."""
    diff = recorded - recomputed
    if side == UP and diff < 0.0:
        return (
            f"certificate says {recorded!r}, below the recomputed {recomputed!r} by "
            f"{-diff:.3g}: an upper bound may never be lower (whatever the tolerance)"
        )
    if side == DOWN and diff > 0.0:
        return (
            f"certificate says {recorded!r}, above the recomputed {recomputed!r} by "
            f"{diff:.3g}: a lower end may never be higher (whatever the tolerance)"
        )
    if not abs(diff) <= tolerance:
        return (
            f"certificate says {recorded!r}, recomputed {recomputed!r} "
            f"(|Δ| = {abs(diff):.3g} > {tolerance:g})"
        )
    return None


def differences(
    recorded: Any,
    recomputed: Any,
    path: str,
    tolerance: float,
    *,
    one_sided: bool = True,
    ignore: frozenset[str] = frozenset(),
) -> Iterator[tuple[str, str, float]]:
    """Yield (path, description, |Δ|) for every difference; also yields matches as ("", "", |Δ|)
    for numbers so the caller can count them and report the largest deviation.

    ``one_sided=False`` compares every float two-sided (for numbers that depend on an
    optimiser's last digits; their one-sided proof is made elsewhere). Keys whose path is in
    ``ignore`` (those the schema does not describe: listed as asserted) are skipped."""
    kr, kc = _kind(recorded), _kind(recomputed)
    if {kr, kc} == {"integer", "number"}:
        kr = kc = "number"  # JSON does not tell 1.0 from 1
    if kr != kc:
        yield (
            path,
            f"certificate has {kr} {show(recorded)}, recomputed {kc} {show(recomputed)}",
            0.0,
        )
        return
    if kr == "object":
        for key in recorded:
            if key not in recomputed and f"{path}.{key}" not in ignore:
                yield f"{path}.{key}", "in the certificate but not recomputed", 0.0
        for key in recomputed:
            if key not in recorded:
                yield (
                    f"{path}.{key}",
                    f"missing from the certificate (recomputed {show(recomputed[key])})",
                    0.0,
                )
            else:
                yield from differences(
                    recorded[key], recomputed[key], f"{path}.{key}", tolerance,
                    one_sided=one_sided, ignore=ignore,
                )  # fmt: skip
    elif kr == "array":
        if len(recorded) != len(recomputed):
            yield (
                path,
                f"certificate has {len(recorded)} entries, recomputed {len(recomputed)}",
                0.0,
            )
            return
        for i, (a, b) in enumerate(zip(recorded, recomputed, strict=True)):
            yield from differences(
                a, b, f"{path}[{i}]", tolerance, one_sided=one_sided, ignore=ignore
            )
    elif kr == "number":
        a, b = float(recorded), float(recomputed)
        if not (math.isfinite(a) and math.isfinite(b)):
            if a != b:
                yield path, f"certificate says {a!r}, recomputed {b!r}", 0.0
            return
        problem = number_problem(a, b, tolerance, direction(path) if one_sided else None)
        if problem:
            yield path, problem, abs(a - b)
        else:
            yield "", "", abs(a - b)
    elif recorded != recomputed:
        yield path, f"certificate says {show(recorded)}, recomputed {show(recomputed)}", 0.0


def compare_field(
    name: str,
    recorded: Any,
    recomputed: Any,
    tolerance: float,
    *,
    one_sided: bool = True,
    ignore: frozenset[str] = frozenset(),
) -> Check:
    """One check comparing a whole (possibly nested) field with its recomputation."""
    problems, numbers, worst = [], 0, 0.0
    for where, text, delta in differences(
        recorded, recomputed, name, tolerance, one_sided=one_sided, ignore=ignore
    ):
        if where:
            problems.append(text if where == name else f"{where}: {text}")
        else:
            numbers += 1
            worst = max(worst, delta)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        return Check(name, False, problems[0] + more)
    if numbers == 0:
        return Check(name, True, f"matches: {show(recorded)}")
    if numbers == 1 and not isinstance(recorded, (Mapping, list)):
        return Check(name, True, f"{recorded!r} matches (|Δ| = {worst:.3g})")
    return Check(name, True, f"all {numbers} numbers match (max |Δ| = {worst:.3g})")


def close(
    name: str, recorded: Any, expected: Any, tolerance: float, what: str, side: Any = "auto"
) -> Check:
    """``recorded`` against one recomputed number; ``side`` defaults to ``direction(name)``."""
    side = direction(name) if side == "auto" else side
    if recorded is None or expected is None or not math.isfinite(expected):
        same = (recorded is None) == (expected is None or not math.isfinite(expected))
        return Check(name, same, f"{what}: certificate {recorded!r}, recomputed {expected!r}")
    if _kind(recorded) not in ("number", "integer"):
        return Check(name, False, f"{what}: certificate has {show(recorded)}, not a number")
    problem = number_problem(float(recorded), float(expected), tolerance, side)
    if problem is None:
        delta = abs(float(recorded) - float(expected))
        return Check(name, True, f"{what}: {recorded!r} (|Δ| = {delta:.3g})")
    return Check(name, False, f"{what}: {problem}")
