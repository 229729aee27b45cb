"""Bound math: kl divergences and their inverses, test-set bounds and PAC-Bayes bounds.

Every number here may end up in a certificate, so every function is *sound*: floating-point
error can only move a bound up (an upper bound is never below its exact value, a lower bound
never above). The kl inverses are verified after they are computed (kl(q‖p) ≥ c with an error
allowance, else p is moved outward); the binomial inversion is verified with a log-space
evaluation of the tail and a rigorous error bound; budgets are rounded up operation by operation.

================================  ==========================================================
bound                             formula (Ĉ empirical cost, N environments, 1 − δ confidence)
================================  ==========================================================
``binomial_tail_inv``             sup{p : P[Bin(n, p) ≤ k] ≥ δ} (Clopper–Pearson 1934;
                                  Langford 2005, Thm 3.3)
``kl_chernoff_test_bound``        kl⁻¹(Ĉ, log(1/δ)/n) (Hoeffding 1963, Thm 1)
``pac_bayes_kl``                  kl⁻¹(Ĉ, (KL + log(ξ/δ))/N) (Seeger 2002; Maurer 2004)
``pac_bayes_quadratic``           (√(Ĉ + R) + √R)², R = (KL + log(ξ/δ))/(2N) (paper eq. (3)–(4))
``pac_bayes_mcallester``          Ĉ + √R (McAllester 1999, with Maurer's ξ)
``sample_convergence_bound``      kl⁻¹(Ĉ_L, log(2/δ′)/L) (Langford & Caruana 2002)
``pac_bayes_split_kl``            b_0 + Σ_j α_j kl⁻¹(Ĉ_j, (KL + ln(Kξ/δ))/N) (Wu & Seldin 2022)
``pac_bayes_unexpected_bernstein`` Ĉ + min_η [ψ(−η)/η·V̂ + (KL + ln(|G|/δ))/(ηN)] (Mhammedi,
                                  Grünwald & Guedj 2019)
================================  ==========================================================

The last two (defined in :mod:`pac_certify.variance_bounds`) exploit a small variance of costs
that are not 0/1; they are different inequalities from PAC-Bayes-kl, so choosing between them
needs a δ split (``certify(family=...)``).

ξ = 2√N (the paper's default) or Maurer's exact ξ(N) = Σ_k C(N,k)(k/N)^k(1 − k/N)^(N−k) ≤ 2√N.

Array functions accept scalars or numpy arrays (broadcast together) and return a Python float
for scalar input, an ndarray otherwise. The ``*_bound``/``*_test_bound`` result forms
(:func:`pac_bayes_bound`, :func:`binomial_test_bound`, :func:`test_set_bound`,
:func:`sample_convergence`, :func:`pac_bayes_sampled`) take scalars and return a frozen
:class:`BoundResult`. Bad input raises :class:`~pac_certify.InvalidInputError` naming the
argument.
"""

from __future__ import annotations

import math

import numpy as np

from . import _binomial, _kl
from ._bound_base import SUM_MARGIN as _SUM_MARGIN
from ._bound_base import XI_CHOICES, ArrayLike, BoundResult, FloatOrArray
from ._bound_base import broadcast as _broadcast
from ._bound_base import log_inv_up as _log_inv_up
from ._bound_base import log_xi_up as _log_xi_up
from ._bound_base import make_result as _result
from ._bound_base import maurer_xi_array as _maurer_xi_array
from ._bound_base import round_up as _round_up
from ._bound_base import scalar_input as _scalar
from ._bound_base import xi_words as _xi_words
from ._sums import EXACT_SUM_MAX, sum_with_error
from ._validate import (
    as_float_array,
    check_choice,
    check_delta,
    check_in_unit_interval,
    check_nonnegative,
    check_positive,
    check_positive_int,
    check_probability_vectors,
    scalar_or_array,
)
from .errors import InvalidInputError
from .variance_bounds import (
    check_cost_grid,
    pac_bayes_split_kl,
    pac_bayes_unexpected_bernstein,
    split_kl_bound,
    split_kl_parts,
    unexpected_bernstein_bound,
    unexpected_bernstein_etas,
    uniform_cost_grid,
)

__all__ = [
    "KINDS",
    "XI_CHOICES",
    "BoundResult",
    "binomial_tail_inv",
    "binomial_tail_inv_lower",
    "binomial_test_bound",
    "check_cost_grid",
    "kl_bernoulli",
    "kl_categorical",
    "kl_chernoff_test_bound",
    "kl_diag_gaussian",
    "kl_inv_lower",
    "kl_inv_upper",
    "maurer_xi",
    "pac_bayes_bound",
    "pac_bayes_budget",
    "pac_bayes_kl",
    "pac_bayes_mcallester",
    "pac_bayes_quadratic",
    "pac_bayes_sampled",
    "pac_bayes_split_kl",
    "pac_bayes_unexpected_bernstein",
    "sample_convergence",
    "sample_convergence_bound",
    "split_kl_bound",
    "split_kl_parts",
    "test_set_bound",
    "unexpected_bernstein_bound",
    "unexpected_bernstein_etas",
    "uniform_cost_grid",
]

KINDS: tuple[str, ...] = ("kl", "quadratic", "mcallester")


def _budget(kl: np.ndarray, n: np.ndarray, delta: np.ndarray, xi: str) -> np.ndarray:
    # the paper's eq. (4) without the 1/2: (KL + log(ξ/δ))/N, each operation rounded up
    with np.errstate(over="ignore"):
        total = _round_up(_round_up(kl + _log_xi_up(n, xi)) + _log_inv_up(delta))
        return _round_up(total / n)


def _validate_pac_bayes(
    emp: ArrayLike, kl: ArrayLike, n: ArrayLike, delta: ArrayLike, xi: str
) -> list[np.ndarray]:
    check_choice(xi, "xi", XI_CHOICES)
    return _broadcast(
        emp=check_in_unit_interval(emp, "emp"),
        kl=check_nonnegative(kl, "kl", allow_inf=True),
        n=check_positive_int(n, "n"),
        delta=check_delta(delta),
    )


# ----------------------------------------------------------------------------- kl


def kl_bernoulli(q: ArrayLike, p: ArrayLike) -> FloatOrArray:
    """kl(q‖p) = q·log(q/p) + (1−q)·log((1−q)/(1−p)), the KL divergence of Bernoulli laws.

    Exact closed forms at q ∈ {0, 1} (−log(1−p), −log p); +inf when p ∈ {0, 1} and q ≠ p.
    Computed as h(q, p) + h(1−q, 1−p) with h(a, b) = a·log(a/b) − a + b ≥ 0, both terms
    without cancellation, so it is accurate for small |p − q| too: relative error below 1e-13
    (≈ 1e-14 measured against 60-digit mpmath).
    """
    qa, pa = _broadcast(q=check_in_unit_interval(q, "q"), p=check_in_unit_interval(p, "p"))
    shape = qa.shape
    qf, pf = qa.ravel(), pa.ravel()
    with np.errstate(divide="ignore"):
        out = _kl.kl_of_floats(qf, pf)
        out = np.where(qf == 0.0, -np.log1p(-pf), out)
        out = np.where(qf == 1.0, -np.log(pf), out)
    out = np.where(qf == pf, 0.0, out)
    return scalar_or_array(out.reshape(shape))


def _kl_inv(q: ArrayLike, c: ArrayLike, upper: bool) -> FloatOrArray:
    qa, ca = _broadcast(
        q=check_in_unit_interval(q, "q"), c=check_nonnegative(c, "c", allow_inf=True)
    )
    out = _kl.kl_inv(qa.ravel(), ca.ravel(), upper)
    return scalar_or_array(out.reshape(qa.shape))


def kl_inv_upper(q: ArrayLike, c: ArrayLike) -> FloatOrArray:
    """kl⁻¹_upper(q, c) = sup{p ∈ [q, 1] : kl(q‖p) ≤ c}, for q ∈ [0, 1], c ∈ [0, ∞].

    Sound: the result is never below the exact value — it is checked to satisfy kl(q‖p) ≥ c
    with a relative allowance of 1e-12 for the evaluation of kl (whose error is < 1e-13), and
    moved up otherwise; within 1e-11 of the exact value (1e-9 is guaranteed). c = 0 → q;
    c = ∞ or q = 1 → 1; q = 0 → 1 − e^{−c}; whenever the exact value exceeds the last float
    below 1 the answer is exactly 1.0. Vectorised Newton iteration in Δ = log((1−q)/(1−p)),
    where kl is convex, started from a bracket on the right (refined Pinsker bounds).
    """
    return _kl_inv(q, c, True)


def kl_inv_lower(q: ArrayLike, c: ArrayLike) -> FloatOrArray:
    """kl⁻¹_lower(q, c) = inf{p ∈ [0, q] : kl(q‖p) ≤ c}, for q ∈ [0, 1], c ∈ [0, ∞].

    Sound: never above the exact value (verified like :func:`kl_inv_upper`). c = 0 → q;
    c = ∞ or q = 0 → 0; q = 1 → e^{−c}; exact values below the smallest subnormal (5e-324) are 0.0.
    """
    return _kl_inv(q, c, False)


# ----------------------------------------------------------------------------- test-set


def _validate_binomial(k: ArrayLike, n: ArrayLike, delta: ArrayLike) -> list[np.ndarray]:
    ka, na, da = _broadcast(
        k=check_positive_int(k, "k", minimum=0),
        n=check_positive_int(n, "n"),
        delta=check_delta(delta),
    )
    over = ka > na
    if over.any():
        i = int(np.flatnonzero(over.ravel())[0])
        where = "" if ka.ndim == 0 else f" at index {i}"
        raise InvalidInputError(
            f"k must be <= n (k failures among n environments), got k={int(ka.ravel()[i])} > "
            f"n={int(na.ravel()[i])}{where}"
        )
    return [ka, na, da]


def _tail_inv_array(k: ArrayLike, n: ArrayLike, delta: ArrayLike, lower: bool) -> FloatOrArray:
    ka, na, da = _validate_binomial(k, n, delta)
    triples = np.stack([ka.ravel().astype(np.float64), na.ravel().astype(np.float64), da.ravel()])
    uniq, inverse = np.unique(triples.T, axis=0, return_inverse=True)
    vals = np.empty(uniq.shape[0])
    for i, (kk, nn, dd) in enumerate(uniq):
        kk, nn = int(kk), int(nn)
        if not lower and kk == nn:
            vals[i] = 1.0
        elif lower and kk == 0:
            vals[i] = 0.0
        else:
            vals[i] = _binomial.tail_inv(kk, nn, float(dd), lower)
    return scalar_or_array(vals[inverse.ravel()].reshape(ka.shape))


def binomial_tail_inv(k: ArrayLike, n: ArrayLike, delta: ArrayLike) -> FloatOrArray:
    """sup{p : P[Bin(n, p) ≤ k] ≥ δ}: the exact test-set bound (one-sided Clopper–Pearson).

    With probability ≥ 1 − δ over n fresh environments, the failure probability of one fixed
    policy that failed k times is at most this (Langford 2005, Thm 3.3). k = n → 1.0. Sound:
    the result p is verified to satisfy log P[Bin(n, p) ≤ k] + err ≤ log δ, where the tail is
    computed in log space (Loader's saddle-point pmf and a geometric tail sum) with a rigorous
    error bound ``err``; valid for δ down to 1e-300 and n up to 1e6 (and beyond), accurate to
    ~1e-12. scipy's incomplete-beta inverse only provides the starting point.

    Examples
    --------
    >>> from pac_certify import bounds
    >>> f"{bounds.binomial_tail_inv(3, 100, 0.01):.4f}"  # 3 failures in 100 trials
    '0.0970'
    """
    return _tail_inv_array(k, n, delta, lower=False)


def binomial_tail_inv_lower(k: ArrayLike, n: ArrayLike, delta: ArrayLike) -> FloatOrArray:
    """inf{p : P[Bin(n, p) ≥ k] ≥ δ}: the one-sided Clopper–Pearson lower bound; k = 0 → 0.0.

    Sound downward (never above the exact value). For a two-sided 1 − δ interval use
    [binomial_tail_inv_lower(k, n, δ/2), binomial_tail_inv(k, n, δ/2)].
    """
    return _tail_inv_array(k, n, delta, lower=True)


def kl_chernoff_test_bound(mean: ArrayLike, n: ArrayLike, delta: ArrayLike) -> FloatOrArray:
    """kl⁻¹_upper(mean, log(1/δ)/n): test-set bound for costs in [0, 1] that are not 0/1.

    With probability ≥ 1 − δ over n i.i.d. costs in [0, 1] with mean μ and empirical mean Ĉ,
    kl(Ĉ‖μ) ≤ log(1/δ)/n or Ĉ ≥ μ (Hoeffding 1963, Thm 1, the Chernoff bound in kl form).
    """
    ma, na, da = _broadcast(
        mean=check_in_unit_interval(mean, "mean"),
        n=check_positive_int(n, "n"),
        delta=check_delta(delta),
    )
    budget = _round_up(_log_inv_up(da) / na)
    out = _kl.kl_inv(ma.ravel(), budget.ravel(), True)
    return scalar_or_array(out.reshape(ma.shape))


_THEOREM_BINOMIAL = (
    "exact binomial tail inversion, one-sided Clopper–Pearson (Langford 2005, Thm 3.3)"
)
_THEOREM_CHERNOFF = "Chernoff–Hoeffding kl test-set bound (Hoeffding 1963, Thm 1; Langford 2005)"


def binomial_test_bound(k: int, n: int, delta: float) -> BoundResult:
    """Result form of :func:`binomial_tail_inv` (kind ``"binomial"``) for scalar k, n, δ."""
    for value, name in ((k, "k"), (n, "n"), (delta, "delta")):
        _scalar(value, name)
    ka, na, da = _validate_binomial(k, n, delta)
    value = float(binomial_tail_inv(ka, na, da))
    kk, nn = int(ka), int(na)
    return _result(
        value,
        "binomial",
        _THEOREM_BINOMIAL,
        float(da),
        {"k": kk, "n": nn, "delta": float(da)},
        {"emp": kk / nn},
    )


def test_set_bound(costs: ArrayLike, delta: float) -> BoundResult:
    """Bound on the expected cost of one fixed policy from its costs on n fresh environments.

    ``costs`` is a 1-D array in [0, 1] (the environments must not have been used to choose the
    policy). All 0/1 → the exact binomial bound (kind ``"binomial"``); otherwise the
    kl-Chernoff bound on the mean (kind ``"kl-chernoff"``; the mean is computed with
    math.fsum and rounded up). Holds with probability ≥ 1 − δ.
    """
    _scalar(delta, "delta")
    arr = check_in_unit_interval(costs, "costs")
    if arr.ndim != 1:
        raise InvalidInputError(
            f"costs must be a 1-D array (one cost per environment), got shape {arr.shape}"
        )
    da = float(check_delta(delta))
    n = int(arr.size)
    binary = bool(np.all((arr == 0.0) | (arr == 1.0)))
    if binary:
        k = int(np.count_nonzero(arr))
        result = binomial_test_bound(k, n, da)
        return _result(
            result.value,
            "binomial",
            _THEOREM_BINOMIAL,
            da,
            {"n": n, "k": k, "delta": da},
            result.details,
        )
    mean = min(float(_round_up(math.fsum(arr.tolist()) / n, 2)), 1.0)
    value = float(kl_chernoff_test_bound(mean, n, da))
    budget = float(_round_up(_log_inv_up(np.float64(da)) / n))
    return _result(
        value,
        "kl-chernoff",
        _THEOREM_CHERNOFF,
        da,
        {"n": n, "mean": mean, "delta": da},
        {"budget": budget},
    )


# ----------------------------------------------------------------------------- PAC-Bayes


def maurer_xi(n: ArrayLike) -> FloatOrArray:
    """Maurer's ξ(N) = Σ_{k=0}^{N} C(N,k) (k/N)^k (1 − k/N)^(N−k), rounded up.

    E[exp(N·kl(Ĉ‖C))] ≤ ξ(N) for N i.i.d. costs in [0, 1] (Maurer 2004, Thm 1), and
    √N ≤ ξ(N) ≤ 2√N. Every term is computed in log space (no cancellation), summed, and the
    sum raised by a relative 1e-12 (the computation errs by < 1e-13). Vectorised over k: N = 1e6
    takes ~0.1 s; results are cached per N.
    """
    na = check_positive_int(n, "n")
    return scalar_or_array(_maurer_xi_array(na))


def pac_bayes_budget(
    kl: ArrayLike, n: ArrayLike, delta: ArrayLike, *, xi: str = "2sqrtn"
) -> FloatOrArray:
    """(KL + log(ξ/δ))/N, rounded up: the right-hand side of the PAC-Bayes-kl inequality.

    ξ = 2√N (``xi="2sqrtn"``, the paper's Theorem 1) or Maurer's ξ(N) (``xi="maurer"``,
    smaller, equally valid). The paper's R(P, P0) of eq. (4) is half of it.
    """
    check_choice(xi, "xi", XI_CHOICES)
    kla, na, da = _broadcast(
        kl=check_nonnegative(kl, "kl", allow_inf=True),
        n=check_positive_int(n, "n"),
        delta=check_delta(delta),
    )
    return scalar_or_array(_budget(kla, na, da, xi))


def _pac_bayes_values(
    emp: np.ndarray, kl: np.ndarray, n: np.ndarray, delta: np.ndarray, kind: str, xi: str
) -> tuple[np.ndarray, np.ndarray]:
    """(uncapped bound, budget) for validated, broadcast arrays."""
    budget = _budget(kl, n, delta, xi)
    if kind == "kl":
        value = _kl.kl_inv(emp.ravel(), budget.ravel(), True).reshape(emp.shape)
        return value, budget
    r = budget / 2.0  # eq. (4): R = (KL + log(2√N/δ))/(2N) (exact halving)
    with np.errstate(over="ignore", invalid="ignore"):
        sqrt_r = _round_up(np.sqrt(r))
        if kind == "quadratic":  # eq. (3): (√(Ĉ + R) + √R)²
            s = _round_up(_round_up(np.sqrt(_round_up(emp + r))) + sqrt_r)
            value = _round_up(s * s)
        else:  # McAllester via Pinsker: Ĉ + √(budget/2)
            value = _round_up(emp + sqrt_r)
    return value, budget


def pac_bayes_kl(
    emp: ArrayLike, kl: ArrayLike, n: ArrayLike, delta: ArrayLike, *, xi: str = "2sqrtn"
) -> FloatOrArray:
    """PAC-Bayes-kl bound kl⁻¹_upper(Ĉ, (KL + log(ξ/δ))/N) (Seeger 2002; Maurer 2004).

    With probability ≥ 1 − δ over N i.i.d. environments, simultaneously for all posteriors P,
    kl(Ĉ_S(P)‖C_D(P)) ≤ (KL(P‖P0) + log(ξ/δ))/N. ``emp`` = Ĉ ∈ [0, 1], ``kl`` = KL(P‖P0) ≥ 0
    (inf allowed → 1), ``n`` = N ≥ 1. The tightest of the three PAC-Bayes bounds here.

    Examples
    --------
    >>> from pac_certify import bounds
    >>> f"{bounds.pac_bayes_kl(0.1381, 3.91, 980, 0.01):.4f}"  # Ĉ, KL, N, δ
    '0.1995'
    >>> bool(bounds.pac_bayes_quadratic(0.1381, 3.91, 980, 0.01) >= 0.1995)
    True
    """
    ea, ka, na, da = _validate_pac_bayes(emp, kl, n, delta, xi)
    return scalar_or_array(_pac_bayes_values(ea, ka, na, da, "kl", xi)[0])


def pac_bayes_quadratic(
    emp: ArrayLike, kl: ArrayLike, n: ArrayLike, delta: ArrayLike, *, xi: str = "2sqrtn"
) -> FloatOrArray:
    """The paper's Theorem 1, eq. (3)–(4): (√(Ĉ + R) + √R)², R = (KL + log(ξ/δ))/(2N); capped at 1.

    It follows from the PAC-Bayes-kl inequality and kl(q‖p) ≥ (p − q)²/(2p), so it is never
    below :func:`pac_bayes_kl`. Rounded up operation by operation.
    """
    ea, ka, na, da = _validate_pac_bayes(emp, kl, n, delta, xi)
    return scalar_or_array(np.minimum(_pac_bayes_values(ea, ka, na, da, "quadratic", xi)[0], 1.0))


def pac_bayes_mcallester(
    emp: ArrayLike, kl: ArrayLike, n: ArrayLike, delta: ArrayLike, *, xi: str = "2sqrtn"
) -> FloatOrArray:
    """McAllester-style bound Ĉ + √((KL + log(ξ/δ))/(2N)); capped at 1.

    From the PAC-Bayes-kl inequality and Pinsker's kl(q‖p) ≥ 2(p − q)² (McAllester 1999 with
    Maurer's 2004 constant), so it is never below :func:`pac_bayes_kl`.
    """
    ea, ka, na, da = _validate_pac_bayes(emp, kl, n, delta, xi)
    return scalar_or_array(np.minimum(_pac_bayes_values(ea, ka, na, da, "mcallester", xi)[0], 1.0))


_PAC_BAYES_KIND = {
    "kl": ("pac-bayes-kl", "Maurer (2004) / Seeger (2002) PAC-Bayes-kl"),
    "quadratic": ("pac-bayes-quadratic", "paper Theorem 1, eq. (3)-(4) (quadratic PAC-Bayes)"),
    "mcallester": ("pac-bayes-mcallester", "McAllester (1999) PAC-Bayes via Pinsker"),
}


def pac_bayes_bound(
    emp: float, kl: float, n: int, delta: float, *, kind: str = "kl", xi: str = "2sqrtn"
) -> BoundResult:
    """Result form of :func:`pac_bayes_kl` / :func:`pac_bayes_quadratic` /
    :func:`pac_bayes_mcallester` (``kind``), for scalar inputs."""
    check_choice(kind, "kind", KINDS)
    for value, name in ((emp, "emp"), (kl, "kl"), (n, "n"), (delta, "delta")):
        _scalar(value, name)
    ea, ka, na, da = _validate_pac_bayes(emp, kl, n, delta, xi)
    value, budget = _pac_bayes_values(ea, ka, na, da, kind, xi)
    label, theorem = _PAC_BAYES_KIND[kind]
    return _result(
        float(value),
        label,
        f"{theorem}, {_xi_words(xi)}",
        float(da),
        {"emp": float(ea), "kl": float(ka), "n": int(na), "delta": float(da), "xi": xi},
        {"budget": float(budget), "uncapped": float(value), "log_xi": float(_log_xi_up(na, xi))},
    )


# ----------------------------------------------------------------------------- sampled posteriors


def _sample_budget(n_samples: np.ndarray, delta: np.ndarray, two_sided: bool) -> np.ndarray:
    log_term = _log_inv_up(delta)
    if two_sided:
        log_term = _round_up(_round_up(math.log(2.0), 2) + log_term)
    return _round_up(log_term / n_samples)


def sample_convergence_bound(
    emp_estimate: ArrayLike, n_samples: ArrayLike, delta: ArrayLike, *, two_sided: bool = True
) -> FloatOrArray:
    """kl⁻¹_upper(Ĉ_L, log(2/δ′)/L): bound on the empirical cost of a continuous posterior.

    Ĉ_L is the mean, over L policies drawn i.i.d. from the posterior P, of each policy's
    empirical cost on the N environments; the target Ĉ_S(P) is its expectation. By the
    Chernoff–Hoeffding inequality in kl form for i.i.d. variables in [0, 1] (Hoeffding 1963,
    Thm 1), with probability ≥ 1 − δ′ over the L samples, Ĉ_S(P) ≤ kl⁻¹_upper(Ĉ_L, log(2/δ′)/L)
    — the "sample convergence bound" of Langford & Caruana (2002), used this way by Majumdar
    et al. and Veer et al. The factor 2 comes from the two-sided statement
    P[kl(Ĉ_L‖Ĉ_S) > ε] ≤ 2e^{−Lε}; for this one-sided (upper) use, P[Ĉ_L < Ĉ_S and kl > ε] ≤
    e^{−Lε} already, so log(1/δ′)/L is also valid (``two_sided=False``). The default keeps the
    published, slightly more conservative log(2/δ′). ``delta`` is δ′.
    """
    ea, la, da = _broadcast(
        emp_estimate=check_in_unit_interval(emp_estimate, "emp_estimate"),
        n_samples=check_positive_int(n_samples, "n_samples"),
        delta=check_delta(delta),
    )
    budget = _sample_budget(la, da, two_sided)
    return scalar_or_array(_kl.kl_inv(ea.ravel(), budget.ravel(), True).reshape(ea.shape))


_THEOREM_SAMPLE = "sample convergence bound (Langford & Caruana 2002), kl-Chernoff over L samples"


def sample_convergence(
    emp_estimate: float, n_samples: int, delta: float, *, two_sided: bool = True
) -> BoundResult:
    """Result form of :func:`sample_convergence_bound` (kind ``"sample-convergence"``)."""
    for value, name in ((emp_estimate, "emp_estimate"), (n_samples, "n_samples"), (delta, "delta")):
        _scalar(value, name)
    value = float(sample_convergence_bound(emp_estimate, n_samples, delta, two_sided=two_sided))
    la, da = int(check_positive_int(n_samples, "n_samples")), float(check_delta(delta))
    budget = float(_sample_budget(np.int64(la), np.float64(da), two_sided))
    return _result(
        value,
        "sample-convergence",
        f"{_THEOREM_SAMPLE}, log({'2' if two_sided else '1'}/δ′)/L",
        da,
        {"emp_estimate": float(emp_estimate), "n_samples": la, "delta": da},
        {"budget": budget, "two_sided": "yes" if two_sided else "no"},
    )


def pac_bayes_sampled(
    emp_estimate: float,
    n_samples: int,
    kl: float,
    n: int,
    delta: float,
    delta_prime: float,
    *,
    kind: str = "kl",
    xi: str = "2sqrtn",
    two_sided: bool = True,
) -> BoundResult:
    """PAC-Bayes bound for a posterior whose empirical cost is only estimated from L samples.

    First Ĉ_S(P) ≤ C̄ := :func:`sample_convergence_bound` (Ĉ_L, L, δ′) with probability ≥ 1 − δ′
    over the samples; then the PAC-Bayes bound of ``kind`` at δ is evaluated at C̄ (every bound
    here is increasing in Ĉ). By the union bound the result holds with probability
    ≥ 1 − δ − δ′; the result's ``delta`` is δ + δ′ (rounded up).
    """
    check_choice(kind, "kind", KINDS)
    check_choice(xi, "xi", XI_CHOICES)
    for value, name in (
        (emp_estimate, "emp_estimate"),
        (n_samples, "n_samples"),
        (kl, "kl"),
        (n, "n"),
        (delta, "delta"),
        (delta_prime, "delta_prime"),
    ):
        _scalar(value, name)
    ea = float(check_in_unit_interval(emp_estimate, "emp_estimate"))
    la = int(check_positive_int(n_samples, "n_samples"))
    ka = float(check_nonnegative(kl, "kl", allow_inf=True))
    na = int(check_positive_int(n, "n"))
    da = float(check_delta(delta))
    dpa = float(check_delta(delta_prime, "delta_prime"))
    total = float(_round_up(da + dpa))
    if not total < 1.0:
        raise InvalidInputError(f"delta + delta_prime must be < 1, got {da!r} + {dpa!r}")
    c_bar = float(sample_convergence_bound(ea, la, dpa, two_sided=two_sided))
    result = pac_bayes_bound(c_bar, ka, na, da, kind=kind, xi=xi)
    return _result(
        result.details["uncapped"],
        "pac-bayes-sampled",
        f"{result.theorem} at δ, applied to the {_THEOREM_SAMPLE} at δ′; union bound",
        total,
        {
            "emp_estimate": ea,
            "n_samples": la,
            "kl": ka,
            "n": na,
            "delta": da,
            "delta_prime": dpa,
            "kind": kind,
            "xi": xi,
        },
        {
            "sample_convergence_bound": c_bar,
            "budget": result.details["budget"],
            "uncapped": result.details["uncapped"],
            "pac_bayes_kind": result.kind,
        },
    )


# ----------------------------------------------------------------------------- KL divergences


def _sums_for_kl(qa: np.ndarray, q0a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per vector: a lower bound on S = Σq and a lower bound on g((S0 − S)/S) ≥ 0.

    g(x) = x − log(1 + x) = Σ_{k≥2} (−x)^k/k ≥ x²/2 − x³/3 + x⁴/4 − 0.21|x|⁵ for |x| ≤ 1e-3 (the
    tail after k = 4 is at most |x|⁵/(5(1 − |x|))), and ≥ x²/(2(1 + max(x, 0))) for any x > −1
    (from log(1 + x) ≤ x − x²/2 for x < 0 and log(1 + x) ≤ x(2 + x)/(2(1 + x)) for x ≥ 0).
    Up to ``EXACT_SUM_MAX`` entries S and S0 − S are correctly rounded (math.fsum), so that
    tiny KLs keep their relative accuracy;
    beyond that S comes from np.sum with its rigorous γ_n error bound and g is bounded below by
    0 (an absolute slack of ~(n·1e-16)², negligible next to the log(ξ/δ) term of any bound).
    """
    n = qa.shape[-1]
    rows_q, rows_q0 = qa.reshape(-1, n), q0a.reshape(-1, n)
    if n <= EXACT_SUM_MAX:
        s = np.array([math.fsum(r.tolist()) for r in rows_q])
        d = np.array(
            [
                math.fsum([*r0.tolist(), *(-r).tolist()])
                for r, r0 in zip(rows_q, rows_q0, strict=True)
            ]
        )
        s_low = s * (1.0 - 2.0 * _kl.UNIT_ROUNDOFF)
        with np.errstate(all="ignore"):
            x = d / s
            ax = np.abs(x)
            series = x * x * (0.5 - x / 3.0 + x * x / 4.0 - 0.21 * ax**3)  # |x| ≤ 1e-3
            g_low = np.where(ax <= 1e-3, series, x * x / (2.0 * (1.0 + np.maximum(x, 0.0))))
            g_low = g_low * (1.0 - 1e-12) - 1e-300
        return s_low, np.maximum(np.nan_to_num(g_low, nan=0.0, posinf=0.0), 0.0)
    total, err = sum_with_error(rows_q)
    return total - err, np.zeros(rows_q.shape[0])


def kl_categorical(q: ArrayLike, q0: ArrayLike) -> FloatOrArray:
    """KL(q̄‖q̄0) = Σ_i q̄_i·log(q̄_i/q̄0_i) of the probability vectors along the last axis, rounded up.

    q̄ = q/Σq and q̄0 = q0/Σq0 are the inputs normalised exactly (not in floating point), so the
    result is never below the KL of the distributions the given numbers describe, even when
    their float sums are not exactly 1. 0·log(0/x) = 0; +inf when q puts mass where q0 has
    none. Both inputs are validated (≥ 0, sum to 1 within 1e-9).

    With h(a, b) = a·log(a/b) − a + b ≥ 0, S = Σq, S0 = Σq0 and g(x) = x − log(1 + x) ≥ 0,
    KL(q̄‖q̄0) = Σ_i h(q_i, q0_i)/S − g((S0 − S)/S) exactly; every term is non-negative (no
    cancellation between terms), the sum carries its rigorous γ_n error bound
    (``pac_certify._sums``), each h is raised by a relative 1e-12 (its evaluation errs by
    < 1e-13), S and g are bounded below (``_sums_for_kl``) and the result is raised by one
    ulp, so it is never below the exact KL. 1-D input → float; otherwise an array over the
    leading axes.
    """
    check_probability_vectors(q, "q")
    check_probability_vectors(q0, "q0")
    qa, q0a = as_float_array(q, "q"), as_float_array(q0, "q0")  # as given, not renormalised
    if qa.shape[-1] != q0a.shape[-1]:
        raise InvalidInputError(
            f"q and q0 must have the same length, got {qa.shape[-1]} and {q0a.shape[-1]}"
        )
    qa, q0a = _broadcast(q=qa, q0=q0a)
    terms = _kl.bregman(qa, q0a, q0a - qa)
    total, total_err = sum_with_error(terms)
    s_low, g_low = (v.reshape(total.shape) for v in _sums_for_kl(qa, q0a))
    with np.errstate(invalid="ignore"):
        kl = (total + total_err) * (1.0 + _SUM_MARGIN) / s_low - g_low
        kl = np.where(np.isinf(total), np.inf, np.maximum(_round_up(kl), 0.0))
    kl = np.where(np.all(qa == q0a, axis=-1), 0.0, kl)  # identical vectors: exactly 0
    return scalar_or_array(kl)


def kl_diag_gaussian(
    mu: ArrayLike, sigma: ArrayLike, mu0: ArrayLike, sigma0: ArrayLike
) -> FloatOrArray:
    """KL(N(μ, diag σ²) ‖ N(μ0, diag σ0²)) = ½ Σ_i [ρ_i² − 1 − log ρ_i² + (μ_i − μ0_i)²/σ0_i²],
    ρ_i = σ_i/σ0_i, summed over the last axis (a 0-d input is one dimension); rounded up.

    Each term is computed without cancellation (ρ² − 1 − log ρ² via the series of x − log1p(x)
    with x = (σ − σ0)(σ + σ0)/σ0²), then the sum is raised by a relative 1e-12 and one ulp.
    """
    mua = as_float_array(mu, "mu")
    sa = check_positive(sigma, "sigma")
    mu0a = as_float_array(mu0, "mu0")
    s0a = check_positive(sigma0, "sigma0")
    mua, sa, mu0a, s0a = _broadcast(mu=mua, sigma=sa, mu0=mu0a, sigma0=s0a)
    with np.errstate(over="ignore", under="ignore"):
        rho = sa / s0a
        x = ((sa - s0a) / s0a) * ((sa + s0a) / s0a)  # ρ² − 1
        var_term = 0.5 * _kl.bregman(np.ones_like(rho), rho * rho, x)  # ½(ρ² − 1 − log ρ²)
        z = (mua - mu0a) / s0a
        terms = var_term + 0.5 * z * z
        same = (mua == mu0a) & (sa == s0a)
        total = np.sum(terms, axis=-1) if terms.ndim else terms
        same = np.all(same, axis=-1) if same.ndim else same
        kl = np.where(same, 0.0, _round_up(total * (1.0 + _SUM_MARGIN)))  # identical: exactly 0
    return scalar_or_array(kl)
