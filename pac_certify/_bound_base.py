"""Shared pieces of the bound modules: the ``BoundResult`` object, argument broadcasting and the
rounded-up log(ξ/δ) terms.

Private: :mod:`pac_certify.bounds` re-exports what is public (``BoundResult``), and the bound
modules (:mod:`pac_certify.bounds`, :mod:`pac_certify.variance_bounds`) build on the rest.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from . import _binomial, _kl
from ._json import json_native
from .errors import InvalidInputError

XI_CHOICES: tuple[str, ...] = ("2sqrtn", "maurer")

ArrayLike = Any  # a number or an array of numbers
FloatOrArray = float | np.ndarray

# Relative margin added to sums of non-negative terms computed with relative error < 1e-13
# (the KL divergences, ξ(N)); documented in each function.
SUM_MARGIN = 1e-12

round_up = _kl.round_up


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class BoundResult:
    """One certified bound and what it rests on (scipy.stats-style result object).

    ``value`` holds with probability ≥ 1 − ``delta`` over the draw of the environments (for
    :func:`pac_bayes_sampled`, ``delta`` is the total δ + δ′). ``vacuous`` is True when the
    bound reached 1 (a cost in [0, 1] is always ≤ 1): the value is then reported as 1.0 and
    ``details["uncapped"]`` keeps the formula's value. ``inputs`` are the arguments, ``details``
    derived quantities (the budget, ξ, intermediate bounds); both are read-only mappings.
    """

    value: float
    kind: str
    theorem: str
    delta: float
    inputs: Mapping[str, float | int | str]
    vacuous: bool
    details: Mapping[str, float | int | str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inputs", MappingProxyType(dict(self.inputs)))
        object.__setattr__(self, "details", MappingProxyType(dict(self.details)))

    def __hash__(self) -> int:
        return hash(
            (
                self.value,
                self.kind,
                self.theorem,
                self.delta,
                tuple(sorted(self.inputs.items())),
                self.vacuous,
                tuple(sorted(self.details.items())),
            )
        )

    def __float__(self) -> float:
        return self.value

    @property
    def confidence(self) -> float:
        """1 − δ (rounded to the nearest float; informational)."""
        return 1.0 - self.delta

    def to_dict(self) -> dict[str, Any]:
        """JSON-native dict: ``bound``, ``kind``, ``theorem``, ``delta``, ``vacuous``,
        ``inputs`` and ``details`` (non-finite numbers, e.g. KL = inf, become None)."""
        return {
            "bound": float(self.value),
            "kind": self.kind,
            "theorem": self.theorem,
            "delta": float(self.delta),
            "vacuous": bool(self.vacuous),
            "inputs": {k: json_native(v) for k, v in self.inputs.items()},
            "details": {k: json_native(v) for k, v in self.details.items()},
        }


def make_result(
    value: float,
    kind: str,
    theorem: str,
    delta: float,
    inputs: Mapping[str, Any],
    details: Mapping[str, Any] | None = None,
) -> BoundResult:
    details = dict(details or {})
    vacuous = bool(value >= 1.0)
    if vacuous:
        value = 1.0
    return BoundResult(float(value), kind, theorem, float(delta), inputs, vacuous, details)


# ----------------------------------------------------------------------------- helpers


def broadcast(**named: np.ndarray) -> list[np.ndarray]:
    try:
        return list(np.broadcast_arrays(*named.values()))
    except ValueError as exc:
        shapes = ", ".join(f"{k} {np.shape(v)}" for k, v in named.items())
        raise InvalidInputError(f"shapes do not broadcast together: {shapes}") from exc


def scalar_input(x: object, name: str) -> np.ndarray:
    try:
        ndim = np.ndim(x)
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise InvalidInputError(f"{name} must be a scalar, got {x!r}") from exc
    if ndim != 0:
        raise InvalidInputError(
            f"{name} must be a scalar for the result form, got shape {np.shape(x)}; "
            "the array functions (e.g. pac_bayes_kl) accept arrays"
        )
    return x  # type: ignore[return-value]


def log_inv_up(delta: np.ndarray) -> np.ndarray:
    """An upper bound on log(1/δ) (np.log errs by < 1 ulp; two ulps up)."""
    return round_up(-np.log(delta), 2)


def log_2sqrtn_up(n: np.ndarray) -> np.ndarray:
    """An upper bound on log(2√N) = log 2 + ½·log N."""
    return round_up(round_up(math.log(2.0), 2) + 0.5 * round_up(np.log(n), 2))


def log_xi_up(n: np.ndarray, xi: str) -> np.ndarray:
    log_xi = log_2sqrtn_up(n)
    if xi == "maurer":  # ξ(N) ≤ 2√N (Maurer 2004); keep the smaller valid upper bound
        log_xi = np.minimum(log_xi, round_up(np.log(maurer_xi_array(n)), 2))
    return log_xi


def maurer_xi_array(n: np.ndarray) -> np.ndarray:
    n = np.asarray(n)
    uniq, inverse = np.unique(n.ravel(), return_inverse=True)
    vals = np.array([_binomial.maurer_xi_int(int(v)) for v in uniq], dtype=np.float64)
    return vals[inverse].reshape(n.shape)


def xi_words(xi: str) -> str:
    return "ξ = 2√N" if xi == "2sqrtn" else "Maurer's ξ(N)"
