"""Validation at the boundary: turn user input into float arrays or raise InvalidInputError.

Every public function of the core calls these before doing any math, so the messages are
uniform: they name the argument and the first offending value with its position.
"""

from __future__ import annotations

import numbers
from collections.abc import Hashable, Sequence

import numpy as np

from ._sums import accurate_sum
from .errors import InvalidInputError

__all__ = [
    "as_float_array",
    "as_names",
    "as_scalar",
    "check_choice",
    "check_delta",
    "check_in_unit_interval",
    "check_nonnegative",
    "check_positive",
    "check_positive_int",
    "check_probability_vector",
    "check_probability_vectors",
    "first_bad",
    "first_duplicate",
    "real_array",
    "scalar_or_array",
]


def first_bad(arr: np.ndarray, bad: np.ndarray) -> str:
    """Describe the first element of ``arr`` flagged by the boolean mask ``bad``."""
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    value = (arr[idx] if arr.ndim else arr[()]).item()  # a Python number: prints as 1.5
    where = "" if arr.ndim == 0 else f" at index {idx[0] if len(idx) == 1 else idx}"
    return f"{value!r}{where}"


def _shown(x: object) -> str:
    """``repr(x)``, cut short: messages stay one readable line whatever the input."""
    text = " ".join(repr(x).split())
    return text if len(text) <= 80 else f"{text[:60]}… ({type(x).__name__})"


def real_array(
    x: object, name: str, *, copy: bool = False, expected: str = "a number or an array of numbers"
) -> np.ndarray:
    """``x`` as a float64 array of any shape, without losing anything in the conversion.

    Refused with ``InvalidInputError``: ``None``, text, ragged nested lists, anything that is not
    a real number, and complex numbers (casting would silently drop the imaginary part).
    ``copy=True`` always returns a new array; ``expected`` says what ``x`` should be.
    """
    what = f"{name} must be {expected}"
    if x is None or isinstance(x, (str, bytes)):
        raise InvalidInputError(f"{what}, got {x!r}")
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as exc:  # ragged nesting, failing __array__
        raise InvalidInputError(f"{what} of one shape, got {_shown(x)}") from exc
    if raw.dtype == object:
        bad = [v for v in raw.flat if not isinstance(v, numbers.Real)][:1]
        if bad:
            kind = "the complex" if isinstance(bad[0], numbers.Complex) else "the entry"
            raise InvalidInputError(f"{what}, got {kind} {_shown(bad[0])}")
    elif raw.dtype.kind == "c":
        raise InvalidInputError(
            f"{name} must be real numbers, got complex ones (dtype {raw.dtype}): {_shown(x)}"
        )
    elif raw.dtype.kind not in "biuf":
        raise InvalidInputError(f"{what}, got dtype {raw.dtype}: {_shown(x)}")
    try:
        return raw.astype(np.float64, copy=copy)
    except (TypeError, ValueError, OverflowError) as exc:  # e.g. an int beyond float64
        raise InvalidInputError(f"{what} that fit in float64, got {_shown(x)}") from exc


def as_scalar(arr: np.ndarray, name: str) -> float:
    """The one number of a checked array: a list or array of several is refused."""
    if np.ndim(arr) != 0:
        raise InvalidInputError(
            f"{name} must be a single number, got an array of shape {np.shape(arr)}"
        )
    return float(arr)


def first_duplicate(values: Sequence[Hashable]) -> Hashable | None:
    """The first value seen a second time, or ``None`` (linear time)."""
    seen: set[Hashable] = set()
    for value in values:
        if value in seen:
            return value
        seen.add(value)
    return None


def as_names(value: object, name: str) -> tuple[str, ...] | None:
    """A list of option names (e.g. ``family``): a bare string is one name, never its letters;
    ``None`` stays ``None`` (the caller's default)."""
    if value is None:
        return None
    if isinstance(value, str):
        return (value,)
    try:
        items = tuple(value)  # type: ignore[call-overload]
    except TypeError:
        raise InvalidInputError(
            f"{name} must be a name or a list of names, got {_shown(value)}"
        ) from None
    bad = [v for v in items if not isinstance(v, str)]
    if bad:
        raise InvalidInputError(f"{name} must contain names (strings), got {_shown(bad[0])}")
    return items


def as_float_array(x: object, name: str, *, allow_inf: bool = False) -> np.ndarray:
    """``x`` as a float64 array; rejects non-numbers, NaN and (unless allowed) ±inf."""
    arr = real_array(x, name)
    if arr.size == 0:
        raise InvalidInputError(f"{name} must not be empty")
    nan = np.isnan(arr)
    if nan.any():
        raise InvalidInputError(f"{name} must not be NaN, got {first_bad(arr, nan)}")
    if not allow_inf:
        inf = np.isinf(arr)
        if inf.any():
            raise InvalidInputError(f"{name} must be finite, got {first_bad(arr, inf)}")
    return arr


def _check(arr: np.ndarray, bad: np.ndarray, name: str, rule: str) -> np.ndarray:
    if bad.any():
        raise InvalidInputError(f"{name} must {rule}, got {first_bad(arr, bad)}")
    return arr


def check_in_unit_interval(x: object, name: str) -> np.ndarray:
    """``x`` with every entry in the closed interval [0, 1] (costs, empirical means)."""
    arr = as_float_array(x, name)
    return _check(arr, (arr < 0.0) | (arr > 1.0), name, "lie in [0, 1]")


def check_delta(x: object, name: str = "delta") -> np.ndarray:
    """A confidence parameter: every entry in the open interval (0, 1)."""
    arr = as_float_array(x, name)
    return _check(arr, (arr <= 0.0) | (arr >= 1.0), name, "lie in (0, 1)")


def check_nonnegative(x: object, name: str, *, allow_inf: bool = False) -> np.ndarray:
    """Every entry ≥ 0 (a KL divergence, a kl budget); +inf allowed only if asked."""
    arr = as_float_array(x, name, allow_inf=allow_inf)
    return _check(arr, arr < 0.0, name, "be >= 0")


def check_positive(x: object, name: str) -> np.ndarray:
    """Every entry finite and > 0 (a standard deviation, a scale)."""
    arr = as_float_array(x, name)
    return _check(arr, arr <= 0.0, name, "be > 0")


def check_positive_int(x: object, name: str, *, minimum: int = 1) -> np.ndarray:
    """Integer-valued entries ≥ ``minimum`` (sample sizes), returned as an int64 array."""
    if isinstance(x, (bool, str, bytes)):
        raise InvalidInputError(f"{name} must be an integer >= {minimum}, got {x!r}")
    arr = as_float_array(x, name)
    non_int = arr != np.floor(arr)
    _check(arr, non_int, name, "be an integer")
    _check(arr, arr < minimum, name, f"be an integer >= {minimum}")
    if (arr > 2**53).any():
        raise InvalidInputError(f"{name} is too large to be exact in float64")
    return arr.astype(np.int64)


def check_probability_vector(
    x: object, name: str, *, length: int | None = None, atol: float = 1e-9
) -> np.ndarray:
    """A 1-D probability vector: finite, ≥ 0, sums to 1 within ``atol``, of ``length`` entries.

    Returned renormalised exactly (divided by its float sum) so downstream math sees Σ = 1.
    """
    arr = as_float_array(x, name)
    if arr.ndim != 1:
        raise InvalidInputError(f"{name} must be a 1-D vector, got shape {arr.shape}")
    if length is not None and arr.shape[0] != length:
        raise InvalidInputError(
            f"{name} must have {length} entries (one per policy), got {arr.shape[0]}"
        )
    _check(arr, arr < 0.0, name, "be >= 0")
    total = accurate_sum(arr)
    if not abs(total - 1.0) <= atol:
        raise InvalidInputError(f"{name} must sum to 1, got sum {total!r}")
    return arr / total


def check_probability_vectors(x: object, name: str, *, atol: float = 1e-9) -> np.ndarray:
    """Probability vectors along the last axis of an array of any shape (a 0-d input is not one).

    Finite, ≥ 0, each vector sums to 1 within ``atol``; returned renormalised (each vector
    divided by its float sum). A 1-D input is one vector, as in :func:`check_probability_vector`.
    """
    arr = as_float_array(x, name)
    if arr.ndim == 0:
        raise InvalidInputError(f"{name} must be a probability vector, got the scalar {x!r}")
    _check(arr, arr < 0.0, name, "be >= 0")
    rows = arr.reshape(-1, arr.shape[-1])
    totals = np.array([accurate_sum(row) for row in rows])
    bad = ~(np.abs(totals - 1.0) <= atol)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        pos = tuple(int(j) for j in np.unravel_index(i, arr.shape[:-1]))
        where = "" if arr.ndim == 1 else f" (vector {pos[0] if len(pos) == 1 else pos})"
        raise InvalidInputError(f"{name} must sum to 1{where}, got sum {float(totals[i])!r}")
    return arr / totals.reshape((*arr.shape[:-1], 1))


def check_choice(value: object, name: str, choices: tuple[str, ...]) -> str:
    """``value`` must be one of ``choices`` (a string option such as ``objective``)."""
    if not isinstance(value, str) or value not in choices:
        raise InvalidInputError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return value


def scalar_or_array(out: np.ndarray) -> float | np.ndarray:
    """Return a Python float for 0-d results, the array otherwise (the bounds' convention)."""
    return float(out) if np.ndim(out) == 0 else out
