"""Numbers for people, rounded in the safe direction.

An upper bound shown with four significant digits is rounded *up* (0.209213 → 0.2093), a lower
bound *down*, so a document never states a guarantee stronger than the certificate's number.
Everything else is rounded to nearest. The rounding is exact decimal arithmetic on the digits
certificate.json stores for the number (its shortest repr). Standard library only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import ROUND_CEILING, ROUND_FLOOR, ROUND_HALF_EVEN, Decimal

__all__ = ["ROUNDINGS", "Num", "format_number", "num", "percent"]

ROUNDINGS = {"up": ROUND_CEILING, "down": ROUND_FLOOR, "nearest": ROUND_HALF_EVEN}
SIGNIFICANT = 4


def _quantize(value: Decimal, digits: int, rounding: str) -> Decimal:
    """``value`` rounded to ``digits`` significant digits in the direction ``rounding``."""
    if value == 0:
        return value
    exponent = value.adjusted() - digits + 1
    out = value.quantize(Decimal(1).scaleb(exponent), rounding=ROUNDINGS[rounding])
    if out.adjusted() > value.adjusted():  # 0.99995 → 1.000: keep the digit count
        out = out.quantize(Decimal(1).scaleb(exponent + 1), rounding=ROUNDINGS[rounding])
    return out


def format_number(
    value: float | int | Decimal | None, digits: int = SIGNIFICANT, rounding: str = "nearest"
) -> str:
    """``value`` with ``digits`` significant digits, rounded ``up``, ``down`` or to ``nearest``.

    Integers are shown exactly; ``None`` (a non-finite number in the JSON) as ``∞``; plain
    notation for 1e-4 ≤ |x| < 1e6, scientific otherwise; no trailing zeros. A float is rounded
    from its shortest repr, the digits certificate.json stores.
    """
    if value is None:
        return "∞"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "∞" if value > 0 else "−∞"
    # a float is taken as the decimal digits the JSON stores for it (its shortest repr)
    exact = Decimal(repr(value)) if isinstance(value, float) else Decimal(value)
    if exact == 0:
        return "0"
    rounded = _quantize(exact, digits, rounding)
    if Decimal("1e-4") <= abs(rounded) < Decimal("1e6"):
        text = f"{rounded:f}"
        if "." in text:
            text = text.rstrip("0").rstrip(".")
    else:
        mantissa, _, exponent = f"{rounded:.{digits - 1}e}".partition("e")
        if "." in mantissa:
            mantissa = mantissa.rstrip("0").rstrip(".")
        text = f"{mantissa}e{int(exponent)}"
    return text


def percent(value: float | Decimal | None, rounding: str, decimals: int = 2) -> str:
    """``value`` (a fraction) as a percentage with ``decimals`` decimals, rounded ``rounding``."""
    if value is None:
        return "—"
    exact = (value if isinstance(value, Decimal) else Decimal(value)) * 100
    quantum = Decimal(1).scaleb(-decimals)
    return f"{exact.quantize(quantum, rounding=ROUNDINGS[rounding]):f}%"


@dataclass(frozen=True)
class Num:
    """A number as shown (``text``) with its exact value and where it lives in the JSON.

    ``field`` is the JSON path (``"bound"``, ``"bounds.kl.value"``, ``"q[3]"``) or ``""`` for a
    derived number, then described by ``derived`` (e.g. ``"1 - bound"``). Documents carry
    ``value`` in full precision (``data-value`` in the HTML) so they can be checked against the
    JSON without parsing rounded text.
    """

    text: str
    value: float | int | None
    field: str = ""
    rounding: str = "nearest"
    derived: str = ""

    def __str__(self) -> str:
        return self.text

    @property
    def exact(self) -> str:
        """The value as JSON writes it (shortest round-trip repr), ``null`` for non-finite."""
        if self.value is None:
            return "null"
        if isinstance(self.value, bool):
            return str(self.value).lower()
        return repr(self.value)


def num(
    value: float | int | None,
    field: str = "",
    rounding: str = "nearest",
    *,
    digits: int = SIGNIFICANT,
    derived: str = "",
) -> Num:
    """Wrap a number from the certificate for display (see ``Num``)."""
    if value is not None and not isinstance(value, (int, float)):
        raise TypeError(f"{field or derived or 'value'} must be a number, got {value!r}")
    return Num(format_number(value, digits, rounding), value, field, rounding, derived)
