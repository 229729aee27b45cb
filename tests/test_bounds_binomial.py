"""Binomial tail inversion and test-set bounds: mpmath references and Monte-Carlo coverage."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats
from test_bounds_mpref import PREC, mp_binom_cdf, mp_binom_sf

from pac_certify import InvalidInputError
from pac_certify.bounds import (
    BoundResult,
    binomial_tail_inv,
    binomial_tail_inv_lower,
    binomial_test_bound,
    kl_chernoff_test_bound,
    kl_inv_upper,
)
from pac_certify.bounds import (
    test_set_bound as set_bound,  # (as: pytest would collect a name starting with test_)
)

# (k, n, delta) covering the edge cases of the issue: δ down to 1e-300, n up to 1e6, k = 0,
# k = n − 1, k = n, δ close to 1 (the answer below k/n)
CASES = [
    (0, 1, 0.5),
    (0, 1, 1e-300),
    (1, 1, 0.3),
    (0, 10, 0.05),
    (3, 100, 0.01),
    (3, 100, 5e-12),
    (3, 100, 1e-300),
    (99, 100, 1e-300),
    (99, 100, 0.01),
    (50, 100, 0.9),
    (50, 100, 1 - 1e-9),
    (10, 20, 5e-12),
    (0, 5, 1 - 1e-12),
    (5, 6, 0.3),
    (0, 10**6, 1e-300),
    (3, 10**6, 1e-12),
    (1000, 10**6, 1e-300),
    (1000, 10**6, 0.5),
    (10**6 - 1, 10**6, 1e-300),
    (10**6 - 1, 10**6, 0.5),
    (10**6, 10**6, 0.01),
]


def _check_upper(k: int, n: int, delta: float, p: float, tol: float = 1e-9) -> None:
    if k == n:
        assert p == 1.0
        return
    assert p == 1.0 or mp_binom_cdf(k, n, p) <= delta, "unsound: P[Bin(n,p) <= k] > delta"
    inner = p - tol
    assert inner <= 0 or mp_binom_cdf(k, n, inner) > delta, "not within tol of the exact value"


def _check_lower(k: int, n: int, delta: float, p: float, tol: float = 1e-9) -> None:
    if k == 0:
        assert p == 0.0
        return
    assert p == 0.0 or mp_binom_sf(k, n, p) <= delta, "unsound: P[Bin(n,p) >= k] > delta"
    inner = p + tol
    assert inner >= 1 or mp_binom_sf(k, n, inner) > delta, "not within tol of the exact value"


@pytest.mark.parametrize(("k", "n", "delta"), CASES)
def test_binomial_tail_inv_sound_and_tight(k, n, delta):
    _check_upper(k, n, delta, binomial_tail_inv(k, n, delta))
    _check_lower(k, n, delta, binomial_tail_inv_lower(k, n, delta))


@pytest.mark.parametrize(("n", "delta"), [(1, 0.5), (10, 0.01), (10**6, 1e-300), (7, 1e-12)])
def test_closed_forms_at_k_0_and_k_n(n, delta):
    # P[Bin(n,p) ≤ 0] = (1−p)^n: p* = 1 − δ^(1/n); P[Bin(n,p) ≥ n] = p^n: p* = δ^(1/n)
    with mp.workprec(PREC):
        exact_up = -mp.expm1(mp.log(delta) / n)
        exact_lo = mp.exp(mp.log(delta) / n)
        up, lo = (
            mp.mpf(binomial_tail_inv(0, n, delta)),
            mp.mpf(binomial_tail_inv_lower(n, n, delta)),
        )
        assert exact_up <= up <= exact_up + 1e-12
        assert exact_lo - 1e-12 <= lo <= exact_lo


def test_agrees_with_scipy_where_scipy_is_reliable():
    # moderate δ: scipy's beta quantiles are fine there (an independent implementation)
    for k, n, delta in [(0, 20, 0.05), (3, 100, 0.05), (17, 40, 0.025), (500, 1000, 0.1)]:
        ref_up = stats.beta.ppf(1 - delta, k + 1, n - k)
        ref_lo = stats.beta.ppf(delta, k, n - k + 1) if k else 0.0
        assert abs(binomial_tail_inv(k, n, delta) - ref_up) < 1e-9
        assert abs(binomial_tail_inv_lower(k, n, delta) - ref_lo) < 1e-9


def test_tighter_than_chernoff_and_ordered():
    for k, n, delta in [(0, 50, 0.01), (3, 100, 1e-6), (40, 100, 0.05), (999, 1000, 1e-100)]:
        exact = binomial_tail_inv(k, n, delta)
        assert k / n <= exact <= kl_chernoff_test_bound(k / n, n, delta)
        assert binomial_tail_inv_lower(k, n, delta) <= k / n


def test_vectorised_and_types():
    assert type(binomial_tail_inv(3, 100, 0.01)) is float
    ks = np.array([[0, 3, 100], [5, 5, 5]])
    out = binomial_tail_inv(ks, 100, np.array([[0.01], [0.1]]))
    assert out.shape == (2, 3)
    assert out[0, 1] == binomial_tail_inv(3, 100, 0.01)
    assert out[1, 0] == binomial_tail_inv(5, 100, 0.1)
    assert out[0, 2] == 1.0
    assert binomial_tail_inv_lower(0, 10, 0.1) == 0.0


@settings(max_examples=150, deadline=None)
@given(
    n=st.integers(1, 300),
    frac=st.floats(0.0, 1.0),
    delta=st.one_of(
        st.floats(1e-6, 0.999), st.floats(1e-300, 1e-20), st.sampled_from([0.5, 1e-300])
    ),
)
def test_property_sound_and_tight_against_mpmath(n, frac, delta):
    k = round(frac * n)
    _check_upper(k, n, delta, binomial_tail_inv(k, n, delta))
    _check_lower(k, n, delta, binomial_tail_inv_lower(k, n, delta))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 200), frac=st.floats(0.0, 1.0), d1=st.floats(1e-12, 0.99))
def test_property_monotone(n, frac, d1):
    k = round(frac * n)
    d2 = d1 / 3
    if k < n:
        assert binomial_tail_inv(k, n, d1) <= binomial_tail_inv(k + 1, n, d1)
    assert binomial_tail_inv(k, n, d1) <= binomial_tail_inv(k, n, d2)  # smaller δ: larger
    assert binomial_tail_inv_lower(k, n, d2) <= binomial_tail_inv_lower(k, n, d1)


# ---------------------------------------------------------------- Monte-Carlo coverage


def _exact_failure_rate(n: int, p: float, delta: float, upper: bool) -> float:
    """P_k[bound(k) misses p], computed from the definition with mpmath (not the code)."""
    if upper:  # binomial_tail_inv(k) < p  ⇔  P_p[X ≤ k] < δ
        ks = [k for k in range(n + 1) if mp_binom_cdf(k, n, p) < delta]
        return float(mp_binom_cdf(max(ks), n, p)) if ks else 0.0
    ks = [k for k in range(n + 1) if mp_binom_sf(k, n, p) < delta]  # lower(k) > p
    return float(mp_binom_sf(min(ks), n, p)) if ks else 0.0


@pytest.mark.parametrize("upper", [True, False])
def test_monte_carlo_coverage_binomial(upper):
    n, p, delta, trials = 50, 0.4, 0.1, 20000
    rng = np.random.default_rng(20260101)
    k = rng.binomial(n, p, size=trials)
    if upper:
        missed = binomial_tail_inv(k, n, delta) < p
    else:
        missed = binomial_tail_inv_lower(k, n, delta) > p
    rate = missed.mean()
    sigma = math.sqrt(delta * (1 - delta) / trials)
    assert rate <= delta + 3 * sigma
    # not absurdly conservative: the exact one-sided bound misses as often as discreteness allows
    exact = _exact_failure_rate(n, p, delta, upper)
    assert exact > 0.08  # this (n, p) was chosen so that the test has power
    assert abs(rate - exact) <= 4 * math.sqrt(exact * (1 - exact) / trials)


def test_monte_carlo_coverage_kl_chernoff_non_binary_costs():
    n, delta, trials = 40, 0.1, 20000
    a, b = 0.05, 0.15  # Beta costs piled up near 0 and 1 (but not 0/1): mean 0.25
    rng = np.random.default_rng(7)
    costs = rng.beta(a, b, size=(trials, n))
    bounds = kl_chernoff_test_bound(costs.mean(axis=1), n, delta)
    rate = (bounds < a / (a + b)).mean()
    assert rate <= delta + 3 * math.sqrt(delta * (1 - delta) / trials)
    assert rate > 0.0  # the bound does fail sometimes: it is not vacuous


# ---------------------------------------------------------------- test_set_bound and results


def test_test_set_bound_binary_uses_the_exact_bound():
    costs = np.r_[np.zeros(97), np.ones(3)]
    res = set_bound(costs, 0.01)
    assert isinstance(res, BoundResult)
    assert res.kind == "binomial"
    assert res.value == binomial_tail_inv(3, 100, 0.01)
    assert res.inputs["k"] == 3
    assert res.inputs["n"] == 100
    assert res.delta == 0.01
    assert not res.vacuous
    assert "Clopper" in res.theorem


def test_test_set_bound_non_binary_uses_kl_chernoff():
    costs = np.r_[np.zeros(96), np.ones(3), 0.5]
    res = set_bound(costs, 0.01)
    assert res.kind == "kl-chernoff"
    mean = res.inputs["mean"]
    assert mean >= 3.5 / 100  # the mean is rounded up, never down
    assert mean - 3.5 / 100 < 1e-15
    assert res.value == kl_inv_upper(mean, res.details["budget"])
    assert res.details["budget"] >= math.log(100) / 100
    assert res.value >= binomial_tail_inv(3, 100, 0.01)  # more cost than the 3 failures


def test_binomial_test_bound_result():
    res = binomial_test_bound(0, 10, 1e-300)
    assert res.value == 1.0
    assert res.vacuous
    assert res.to_dict()["bound"] == 1.0


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((5, 3, 0.1), "k"),
        ((-1, 3, 0.1), "k"),
        ((1.5, 3, 0.1), "k"),
        ((1, 0, 0.1), "n"),
        ((1, 2.5, 0.1), "n"),
        ((1, 3, 0.0), "delta"),
        ((1, 3, 1.0), "delta"),
        ((1, 3, math.nan), "delta"),
        (("a", 3, 0.1), "k"),
    ],
)
def test_binomial_bad_input(args, name):
    for fn in (binomial_tail_inv, binomial_tail_inv_lower, binomial_test_bound):
        with pytest.raises(InvalidInputError, match=rf"^{name} "):
            fn(*args)


@pytest.mark.parametrize(
    ("costs", "delta", "name"),
    [
        ([0.1, 1.2], 0.1, "costs"),
        ([[0.1, 0.2]], 0.1, "costs"),
        ([], 0.1, "costs"),
        ([0.1, 0.2], 0.0, "delta"),
        ([0.1, 0.2], [0.1, 0.2], "delta"),
    ],
)
def test_test_set_bound_bad_input(costs, delta, name):
    with pytest.raises(InvalidInputError, match=rf"^{name} "):
        set_bound(costs, delta)


def test_kl_chernoff_bad_input():
    with pytest.raises(InvalidInputError, match=r"^mean "):
        kl_chernoff_test_bound(1.5, 10, 0.1)
    with pytest.raises(InvalidInputError, match=r"^n "):
        kl_chernoff_test_bound(0.5, -3, 0.1)
