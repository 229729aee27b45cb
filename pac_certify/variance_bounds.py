"""PAC-Bayes bounds that exploit a small variance of the costs: split-kl and un-expected Bernstein.

The PAC-Bayes-kl bound is the tightest choice for 0/1 costs, but it only sees the mean of a cost
that takes many values. The two families here can be much tighter when the costs concentrate:

================================  ==========================================================
bound                             formula (Ĉ_j, Ĉ, V̂: empirical means under q; N environments)
================================  ==========================================================
``pac_bayes_split_kl``            b_0 + Σ_j α_j kl⁻¹(Ĉ_j, (KL + ln(K·ξ/δ))/N), the costs split
                                  into K binary parts on their grid b_0 < … < b_K (Wu & Seldin
                                  2022, PAC-Bayes-split-kl)
``pac_bayes_unexpected_bernstein`` Ĉ + min_{η ∈ G} [ψ(−η)/η · V̂ + (KL + ln(|G|/δ))/(ηN)],
                                  V̂ the empirical second moment (Mhammedi, Grünwald & Guedj
                                  2019, PAC-Bayes-Unexpected-Bernstein)
================================  ==========================================================

Both hold with probability ≥ 1 − δ over the N i.i.d. environments, simultaneously for every
posterior q (each pays its free parameter — the K parts, the |G| learning rates — in δ, as the
papers do). They are *different* inequalities from PAC-Bayes-kl: taking the smaller of them and
PAC-Bayes-kl is only valid with δ split between the families (``certify(family=...)`` does it).

Soundness as in :mod:`pac_certify.bounds`: every floating-point operation is rounded so that the
reported bound can only be larger than the exact value; the kl inverses are the verified,
outward-rounded ones of :mod:`pac_certify._kl`.
"""

from __future__ import annotations

import math

import numpy as np

from . import _kl
from ._bound_base import (
    XI_CHOICES,
    ArrayLike,
    BoundResult,
    FloatOrArray,
    broadcast,
    log_inv_up,
    log_xi_up,
    make_result,
    round_up,
    scalar_input,
    xi_words,
)
from ._sums import UNIT_ROUNDOFF, sum_with_error
from ._validate import (
    as_scalar,
    check_choice,
    check_delta,
    check_in_unit_interval,
    check_nonnegative,
    check_positive_int,
    first_bad,
    scalar_or_array,
)
from .errors import InvalidInputError

__all__ = [
    "MAX_ETA_GRID",
    "check_cost_grid",
    "pac_bayes_split_kl",
    "pac_bayes_unexpected_bernstein",
    "split_kl_bound",
    "split_kl_parts",
    "unexpected_bernstein_bound",
    "unexpected_bernstein_etas",
    "uniform_cost_grid",
]

#: cap on the size K of the learning-rate grid (reached only for δ within ~1e-17 of 1)
MAX_ETA_GRID = 60
# relative allowance for the evaluation of ψ(−η) = −η − log(1 − η) (its error is < 1e-15)
_PSI_MARGIN = 1e-12
_U = UNIT_ROUNDOFF


# ----------------------------------------------------------------------------- the cost grid


def check_cost_grid(grid: ArrayLike, name: str = "cost_grid") -> np.ndarray:
    """``grid`` as a strictly increasing float array b_0 < b_1 < … < b_K in [0, 1] with K ≥ 1."""
    arr = check_in_unit_interval(grid, name)
    if arr.ndim != 1 or arr.size < 2:
        raise InvalidInputError(
            f"{name} must list at least two cost values (a 1-D array), got {arr.tolist()!r}"
        )
    steps = np.diff(arr)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0])
        raise InvalidInputError(
            f"{name} must be strictly increasing, got {arr[i]!r} then {arr[i + 1]!r} at index {i}"
        )
    return arr


def uniform_cost_grid(levels: int) -> np.ndarray:
    """The grid {0, 1/L, 2/L, …, 1} of a cost with L + 1 levels (e.g. the drone's 1 − k/12)."""
    count = int(as_scalar(check_positive_int(levels, "levels"), "levels"))
    return np.arange(count + 1, dtype=np.float64) / count


def _grid_steps(grid: np.ndarray) -> np.ndarray:
    """α_j = b_j − b_{j−1}, each rounded up (exact when the subtraction is: Fast2Sum's error)."""
    alpha = grid[1:] - grid[:-1]
    error = (grid[1:] - alpha) - grid[:-1]  # exact: b_j − b_{j−1} = α + error (b_j ≥ b_{j−1} ≥ 0)
    return np.where(error > 0.0, np.nextafter(alpha, np.inf), alpha)


def split_kl_parts(costs: ArrayLike, grid: ArrayLike) -> np.ndarray:
    """The K parts Z_j ∈ [0, 1] of costs Z on the grid b_0 < … < b_K: shape ``costs.shape + (K,)``.

    Z_j = 1 if Z ≥ b_j, 0 if Z ≤ b_{j−1}, else (Z − b_{j−1})/(b_j − b_{j−1}), so that
    Z = b_0 + Σ_j α_j Z_j with α_j = b_j − b_{j−1} for every Z ∈ [b_0, b_K] (and Z < b_0 +
    Σ_j α_j Z_j below the grid). For costs *on* the grid every part is binary, Z_j = 1[Z ≥ b_j]:
    the decomposition of Wu & Seldin (2022); for K = 2 and the grid {a, μ, b} the parts are
    1 − Z⁻/(μ − a) and Z⁺/(b − μ), their ternary split. Fractional parts are rounded up by four
    ulps (three roundings — Z − b_{j−1}, b_j − b_{j−1} and the quotient — each within a relative
    u, and an ulp is at least u relative), so Σ_j α_j Z_j never falls below the exact value.
    Costs above the top of the grid b_K raise ``InvalidInputError`` (the identity would fail).
    """
    z = check_in_unit_interval(costs, "costs")
    b = check_cost_grid(grid)
    above = z > b[-1]
    if above.any():
        raise InvalidInputError(
            f"costs must not exceed the top of the cost grid {b[-1]!r}, got {first_bad(z, above)}"
        )
    lower, upper = b[:-1], b[1:]
    zz = z[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = round_up((zz - lower) / (upper - lower), 4)
    parts = np.where(zz >= upper, 1.0, np.where(zz <= lower, 0.0, np.minimum(frac, 1.0)))
    return parts


# ----------------------------------------------------------------------------- split-kl


def _validate_split(
    part_emp: ArrayLike, kl: ArrayLike, n: ArrayLike, delta: ArrayLike, grid: ArrayLike, xi: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    check_choice(xi, "xi", XI_CHOICES)
    b = check_cost_grid(grid)
    parts = check_in_unit_interval(part_emp, "part_emp")
    k = b.size - 1
    if parts.ndim == 0 or parts.shape[-1] != k:
        raise InvalidInputError(
            f"part_emp must hold one empirical mean per part of the grid along its last axis "
            f"(K = {k}), got shape {parts.shape}"
        )
    kla, na, da, _ = broadcast(
        kl=check_nonnegative(kl, "kl", allow_inf=True),
        n=check_positive_int(n, "n"),
        delta=check_delta(delta),
        part_emp=parts[..., 0],
    )
    parts = np.broadcast_to(parts, (*kla.shape, k))
    return parts, kla, na, da, b


def _split_budget(kl: np.ndarray, n: np.ndarray, delta: np.ndarray, k: int, xi: str) -> np.ndarray:
    """(KL + ln ξ + ln K + ln(1/δ))/N, each operation rounded up (ln K: δ/K for each part)."""
    with np.errstate(over="ignore"):
        total = round_up(round_up(kl + log_xi_up(n, xi)) + log_inv_up(delta))
        if k > 1:
            total = round_up(total + round_up(math.log(k), 2))
        return round_up(total / n)


def _split_values(
    parts: np.ndarray, kl: np.ndarray, n: np.ndarray, delta: np.ndarray, b: np.ndarray, xi: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(uncapped bound, budget, per-part upper bounds) for validated, broadcast arrays."""
    k = b.size - 1
    budget = _split_budget(kl, n, delta, k, xi)
    flat_c = np.broadcast_to(budget[..., None], parts.shape).reshape(-1)
    upper = _kl.kl_inv(parts.reshape(-1).astype(np.float64), flat_c.copy(), True)
    upper = upper.reshape(parts.shape)
    terms = _grid_steps(b) * upper  # each product within a relative u of the exact one
    total, err = sum_with_error(terms)
    err = err + 1.01 * _U * np.sum(np.abs(terms), axis=-1)
    value = round_up(b[0] + round_up(total + err))
    return value, budget, upper


def pac_bayes_split_kl(
    part_emp: ArrayLike,
    kl: ArrayLike,
    n: ArrayLike,
    delta: ArrayLike,
    *,
    grid: ArrayLike,
    xi: str = "2sqrtn",
) -> FloatOrArray:
    """PAC-Bayes-split-kl bound b_0 + Σ_j α_j kl⁻¹(Ĉ_j, (KL + ln(K·ξ/δ))/N), capped at 1.

    The PAC-Bayes-split-kl inequality of Wu & Seldin ("Split-kl and PAC-Bayes-split-kl
    inequalities for ternary random variables", NeurIPS 2022) in its form for costs on a finite
    grid b_0 < b_1 < … < b_K: split each cost into its K binary parts (:func:`split_kl_parts`),
    C = b_0 + Σ_j α_j C_j with α_j = b_j − b_{j−1} and C_j = 1[C ≥ b_j]; the PAC-Bayes-kl
    inequality (Seeger 2002; Maurer 2004: E[exp(N·kl(Ĉ_j‖C_j))] ≤ ξ(N) for [0, 1]-valued
    variables) holds for each part at δ/K, simultaneously for all posteriors q, so by the union
    bound over the K parts, with probability ≥ 1 − δ, for all q,

        E_q[C] ≤ b_0 + Σ_j α_j kl⁻¹_upper(Ĉ_j(q), (KL(q‖q0) + ln(K·ξ/δ))/N).

    With K = 2, grid {a, μ, b} and ξ = 2√N this is the paper's bound
    μ + (b − μ)·kl⁻¹,+(Ĉ⁺/(b − μ), ·) − (μ − a)·kl⁻¹,−(Ĉ⁻/(μ − a), ·) with ln(4√N/δ)
    (kl⁻¹_lower(1 − x, c) = 1 − kl⁻¹_upper(x, c)); with K = 1 it is the PAC-Bayes-kl bound of the
    cost rescaled to the grid's range.

    ``part_emp`` = (Ĉ_1, …, Ĉ_K) ∈ [0, 1]^K along the last axis (the q-average of the parts'
    empirical means; pass upper bounds of them), broadcast with ``kl`` = KL(q‖q0) (inf allowed
    → vacuous), ``n`` = N and ``delta``. ``grid`` is b_0 < … < b_K in [0, 1]; ``xi`` "2sqrtn"
    (2√N, the paper's) or "maurer" (Maurer's exact ξ(N)). Sound: the budget, each kl⁻¹ and the
    weighted sum are rounded up.
    """
    parts, kla, na, da, b = _validate_split(part_emp, kl, n, delta, grid, xi)
    value = _split_values(parts, kla, na, da, b, xi)[0]
    return scalar_or_array(np.minimum(value, 1.0))


_THEOREM_SPLIT = "PAC-Bayes-split-kl (Wu & Seldin 2022)"


def split_kl_bound(
    part_emp: ArrayLike,
    kl: float,
    n: int,
    delta: float,
    *,
    grid: ArrayLike,
    xi: str = "2sqrtn",
) -> BoundResult:
    """Result form of :func:`pac_bayes_split_kl` (kind ``"split-kl"``) for one posterior.

    ``inputs`` records the part means, the grid, KL, N, δ and ξ; ``details`` the budget and the
    upper bound on each part's expected value.
    """
    for value, name in ((kl, "kl"), (n, "n"), (delta, "delta")):
        scalar_input(value, name)
    parts, kla, na, da, b = _validate_split(part_emp, kl, n, delta, grid, xi)
    if parts.ndim != 1:
        raise InvalidInputError(f"part_emp must be one vector of K means, got {parts.shape}")
    value, budget, upper = _split_values(parts, kla, na, da, b, xi)
    k = b.size - 1
    return make_result(
        float(value),
        "split-kl",
        f"{_THEOREM_SPLIT}: PAC-Bayes-kl (Maurer 2004) for each of the K = {k} binary parts of "
        f"the cost grid at δ/K, union bound; {xi_words(xi)}",
        float(da),
        {
            "part_emp": tuple(float(x) for x in parts),
            "grid": tuple(float(x) for x in b),
            "kl": float(kla),
            "n": int(na),
            "delta": float(da),
            "xi": xi,
        },
        {
            "budget": float(budget),
            "n_parts": k,
            "part_bounds": tuple(float(x) for x in upper),
            "uncapped": float(value),
        },
    )


# ---------------------------------------------------------------- un-expected Bernstein


def _eta_grid_size(n: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """|G| = K = ⌈log₂(½·√(N / ln(1/δ)))⌉, at least 1 and at most ``MAX_ETA_GRID``."""
    with np.errstate(divide="ignore"):
        k = np.ceil(0.5 * np.log2(n) - 0.5 * np.log2(-np.log(delta)) - 1.0)
    return np.clip(np.nan_to_num(k, nan=1.0), 1, MAX_ETA_GRID).astype(np.int64)


def unexpected_bernstein_etas(n: int, delta: float) -> np.ndarray:
    """The learning rates G = {1/2, 1/4, …, 1/2^K}, K = ⌈log₂(½√(N/ln(1/δ)))⌉ (b = 1).

    The grid of Mhammedi, Grünwald & Guedj (2019) for losses in [0, b], b = 1 here; it depends
    on N and δ only, so it is fixed before the environments are drawn. K is at least 1 (the
    formula gives K ≤ 0 for N ≤ 4·ln(1/δ)) and at most ``MAX_ETA_GRID``.
    """
    na = check_positive_int(n, "n")
    da = check_delta(delta)
    scalar_input(na, "n")
    scalar_input(da, "delta")
    k = int(_eta_grid_size(na, da))
    return 0.5 ** np.arange(1, k + 1, dtype=np.float64)


def _psi_over_eta_up(eta: np.ndarray) -> np.ndarray:
    """An upper bound on ψ(−η)/η = (−η − ln(1 − η))/η, ψ(u) = u − ln(1 + u) (b = 1)."""
    psi = _kl.g_minus_log1p(-eta, 1.0 - eta)  # 1 − η is exact for η = 2^−i
    return round_up(round_up(psi * (1.0 + _PSI_MARGIN)) / eta)


def _bernstein_values(
    emp: np.ndarray, second: np.ndarray, kl: np.ndarray, n: np.ndarray, delta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(uncapped bound, best η, grid size K) for validated, broadcast arrays."""
    k = _eta_grid_size(n, delta)
    with np.errstate(over="ignore", invalid="ignore"):
        complexity = round_up(
            round_up(kl + round_up(np.log(k.astype(np.float64)), 2)) + log_inv_up(delta)
        )
        best = np.full(emp.shape, np.inf)
        best_eta = np.full(emp.shape, 0.5)
        for i in range(1, int(k.max(initial=1)) + 1):
            eta = 0.5**i
            variance_term = round_up(_psi_over_eta_up(np.float64(eta)) * second)
            kl_term = round_up(complexity * 2.0**i / n)  # ·2^i is exact; the division rounds up
            value = round_up(round_up(emp + variance_term) + kl_term)
            value = np.where(i <= k, value, np.inf)
            better = value < best
            best = np.where(better, value, best)
            best_eta = np.where(better, eta, best_eta)
    return best, best_eta, k


def _validate_bernstein(
    emp: ArrayLike, second_moment: ArrayLike, kl: ArrayLike, n: ArrayLike, delta: ArrayLike
) -> list[np.ndarray]:
    return broadcast(
        emp=check_in_unit_interval(emp, "emp"),
        second_moment=check_in_unit_interval(second_moment, "second_moment"),
        kl=check_nonnegative(kl, "kl", allow_inf=True),
        n=check_positive_int(n, "n"),
        delta=check_delta(delta),
    )


def pac_bayes_unexpected_bernstein(
    emp: ArrayLike, second_moment: ArrayLike, kl: ArrayLike, n: ArrayLike, delta: ArrayLike
) -> FloatOrArray:
    """PAC-Bayes-Unexpected-Bernstein bound Ĉ + min_{η∈G} [ψ(−η)/η·V̂ + (KL + ln(|G|/δ))/(ηN)].

    The PAC-Bayes un-expected Bernstein inequality of Mhammedi, Grünwald & Guedj ("PAC-Bayes
    un-expected Bernstein inequality", NeurIPS 2019) for costs in [0, b], b = 1, a data-free
    prior and no reference predictor: for Z ≤ b and η ∈ (0, 1/b),
    E[exp(η·E[Z] − η·Z − ψ(−ηb)/b²·Z²)] ≤ 1 with ψ(u) = u − ln(1 + u) (their un-expected
    Bernstein inequality, after Fan, Grama & Liu 2012); the change of measure then gives, with
    probability ≥ 1 − δ, for all q, E_q[C] ≤ Ĉ(q) + ψ(−η)/η·V̂(q) + (KL(q‖q0) + ln(1/δ))/(ηN)
    for one fixed η, and the union bound over their grid G = {1/2, …, 1/2^K},
    K = ⌈log₂(½√(N/ln(1/δ)))⌉ (:func:`unexpected_bernstein_etas`), pays ln(|G|/δ) for the best η.

    ``emp`` = Ĉ(q) = Σ_i q_i Ĉ_i and ``second_moment`` = V̂(q) = Σ_i q_i (1/N)Σ_j C_ij² (not
    centred: the "un-expected" second moment), both in [0, 1] — pass upper bounds; ``kl`` =
    KL(q‖q0) (inf → vacuous), ``n`` = N, ``delta``, all broadcast. Capped at 1. Sound: ψ(−η)
    is evaluated without cancellation (the series of x − log1p(x)) and raised by a relative
    1e-12, every operation rounded up, and the minimum taken over upper bounds.
    """
    ea, va, ka, na, da = _validate_bernstein(emp, second_moment, kl, n, delta)
    return scalar_or_array(np.minimum(_bernstein_values(ea, va, ka, na, da)[0], 1.0))


_THEOREM_BERNSTEIN = "PAC-Bayes-Unexpected-Bernstein (Mhammedi, Grünwald & Guedj 2019)"


def unexpected_bernstein_bound(
    emp: float, second_moment: float, kl: float, n: int, delta: float
) -> BoundResult:
    """Result form of :func:`pac_bayes_unexpected_bernstein` (kind ``"unexpected-bernstein"``)."""
    for value, name in (
        (emp, "emp"),
        (second_moment, "second_moment"),
        (kl, "kl"),
        (n, "n"),
        (delta, "delta"),
    ):
        scalar_input(value, name)
    ea, va, ka, na, da = _validate_bernstein(emp, second_moment, kl, n, delta)
    value, eta, k = _bernstein_values(ea, va, ka, na, da)
    size = int(k)
    return make_result(
        float(value),
        "unexpected-bernstein",
        f"{_THEOREM_BERNSTEIN}, costs in [0, 1] (b = 1), union bound over the {size} learning "
        f"rates η ∈ {{1/2, …, 1/2^{size}}}",
        float(da),
        {
            "emp": float(ea),
            "second_moment": float(va),
            "kl": float(ka),
            "n": int(na),
            "delta": float(da),
        },
        {"eta": float(eta), "grid_size": size, "uncapped": float(value)},
    )
