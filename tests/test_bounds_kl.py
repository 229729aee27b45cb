"""kl_bernoulli and the kl inverses against high-precision mpmath references."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_bounds_mpref import mp_kl, mp_kl_inv

from pac_certify import InvalidInputError
from pac_certify.bounds import kl_bernoulli, kl_inv_lower, kl_inv_upper

TINY = 5e-324
ONE_MINUS = 1.0 - 2.0**-53  # the last float below 1
EDGE_Q = [0.0, 1.0, 0.5, 0.1, 0.9, 1e-12, 1.0 - 1e-12, 1e-300, TINY, ONE_MINUS, 0.3, 0.999]
EDGE_C = [0.0, math.inf, 1e-15, 1e-12, 1e-6, 0.01, 0.5, 1.0, 10.0, 1e3, 1e4, 1e300]


def _sound(q: float, c: float, p: float, upper: bool) -> bool:
    """p is on the safe side of the exact inverse: kl(q‖p) ≥ c, or p is the interval's end."""
    end = 1.0 if upper else 0.0
    return p == end or (p == q and c == 0.0) or mp_kl(q, p) >= c


def _tight(q: float, c: float, p: float, upper: bool, tol: float = 1e-9) -> bool:
    """The exact inverse lies within ``tol`` of p: kl(q‖p ∓ tol) < c (or p ∓ tol is past q)."""
    inner = p - tol if upper else p + tol
    if (upper and inner <= q) or (not upper and inner >= q):
        return True
    return mp_kl(q, inner) < c


# ---------------------------------------------------------------- kl_bernoulli


def test_kl_bernoulli_relative_error_against_mpmath():
    rng = np.random.default_rng(11)
    m = 400
    q = np.concatenate(
        [rng.random(m), 10.0 ** rng.uniform(-300, 0, m), 1 - 10.0 ** rng.uniform(-16, 0, m)]
    )
    rel = 10.0 ** rng.uniform(-15, 1, q.size) * rng.choice([-1.0, 1.0], q.size)
    p = np.concatenate([np.clip(q * (1 + rel), 0, 1), np.clip(1 - (1 - q) * (1 + rel), 0, 1)])
    q = np.concatenate([q, q])
    got = kl_bernoulli(q, p)
    worst = mp.mpf(0)
    for qi, pi, gi in zip(q, p, got, strict=True):
        ref = mp_kl(qi, pi)
        if ref == 0 or ref == mp.inf:
            assert gi == float(ref)
        elif ref > 1e-300:
            worst = max(worst, abs(mp.mpf(gi) - ref) / ref)
    assert worst < 1e-13  # the inverses' soundness checks allow 1e-12


def test_kl_bernoulli_exact_cases():
    p = np.array([0.0, 1e-300, 0.25, 0.5, 1 - 1e-16, 1.0])
    with np.errstate(divide="ignore"):
        np.testing.assert_array_equal(kl_bernoulli(0.0, p), -np.log1p(-p))
        np.testing.assert_array_equal(kl_bernoulli(1.0, p), -np.log(p))
    assert kl_bernoulli(0.3, 0.0) == math.inf
    assert kl_bernoulli(0.3, 1.0) == math.inf
    assert kl_bernoulli(0.0, 1.0) == math.inf
    assert kl_bernoulli(1.0, 0.0) == math.inf
    assert kl_bernoulli(0.3, 0.3) == 0.0
    assert kl_bernoulli(0.0, 0.0) == 0.0


def test_kl_bernoulli_small_difference_has_no_cancellation():
    # kl(q‖q+ε) ≈ ε²/(2q(1−q)): the naive formula loses ~all digits at ε = 1e-9
    for q, eps in [(0.3, 1e-9), (0.5, 1e-12), (1e-6, 1e-15), (0.999, -1e-11)]:
        ref = mp_kl(q, q + eps)
        assert abs(kl_bernoulli(q, q + eps) - ref) <= 1e-13 * ref


def test_kl_bernoulli_types_and_broadcasting():
    assert type(kl_bernoulli(0.2, 0.3)) is float
    out = kl_bernoulli(np.array([[0.1], [0.2]]), np.array([0.3, 0.4, 0.5]))
    assert isinstance(out, np.ndarray)
    assert out.shape == (2, 3)
    assert out[1, 2] == kl_bernoulli(0.2, 0.5)


# ---------------------------------------------------------------- inverses: edge cases


@pytest.mark.parametrize("upper", [True, False])
def test_kl_inv_edge_grid_sound_and_tight(upper):
    inv = kl_inv_upper if upper else kl_inv_lower
    qs, cs = np.meshgrid(EDGE_Q, EDGE_C)
    got = inv(qs, cs)
    for q, c, p in zip(qs.ravel(), cs.ravel(), got.ravel(), strict=True):
        assert _sound(q, c, p, upper), (q, c, p)
        assert _tight(q, c, p, upper), (q, c, p)
        if upper:
            assert q <= p <= 1.0
        else:
            assert 0.0 <= p <= q


@pytest.mark.parametrize("upper", [True, False])
def test_kl_inv_against_bisection_reference(upper):
    inv = kl_inv_upper if upper else kl_inv_lower
    cases = [(q, c) for q in EDGE_Q for c in [1e-15, 1e-9, 1e-3, 0.3, 2.0, 30.0]]
    got = inv([q for q, _ in cases], [c for _, c in cases])
    worst = 0.0
    for (q, c), p in zip(cases, got, strict=True):
        ref = mp_kl_inv(q, c, upper)
        err = float(mp.mpf(p) - ref)
        assert (err >= -1e-55) if upper else (err <= 1e-55), (q, c, p, ref)  # sound
        worst = max(worst, abs(err))
    assert worst <= 1e-9


def test_kl_inv_special_values():
    assert kl_inv_upper(0.3, 0.0) == 0.3
    assert kl_inv_lower(0.3, 0.0) == 0.3
    assert kl_inv_upper(0.3, math.inf) == 1.0
    assert kl_inv_lower(0.3, math.inf) == 0.0
    assert kl_inv_upper(1.0, 0.7) == 1.0
    assert kl_inv_lower(0.0, 0.7) == 0.0
    assert kl_inv_upper(0.5, 1e3) == 1.0  # 1 − p* ≈ e^{−2000}: only 1.0 is sound
    assert kl_inv_lower(0.5, 1e3) == 0.0  # p* ≈ e^{−2000} < 2^−1022
    # closed forms at the near end: kl(0‖p) = −log(1−p), kl(1‖p) = −log p. The verification
    # allows kl a relative error of 1e-12, which costs at most ~1e-12·c·dp/dc = 1e-12·c·e^{−c}
    with mp.workdps(50):
        for c in [1e-15, 1e-3, 1.0, 20.0, 700.0]:
            slack = 5e-12 * c * mp.exp(-c)
            up, exact_up = mp.mpf(kl_inv_upper(0.0, c)), 1 - mp.exp(-c)
            assert exact_up <= up <= exact_up + slack + 4 * math.ulp(float(exact_up))
            lo, exact_lo = mp.mpf(kl_inv_lower(1.0, c)), mp.exp(-c)
            assert exact_lo - slack - 4 * math.ulp(float(exact_lo)) <= lo <= exact_lo


def test_kl_inv_tiny_budget_moves_by_the_right_amount():
    # c = 1e-15 at q = 0.5: p* − q = √(c/2)·(1 + O(√c)) ≈ 2.236e-8 (an answer of q would be
    # sound-looking only if one forgot the budget; an answer of q + √(c/2)·1.01 is too loose)
    p = kl_inv_upper(0.5, 1e-15)
    assert abs((p - 0.5) / math.sqrt(0.5e-15) - 1.0) < 1e-6


def test_kl_inv_is_elementwise_identical_to_scalar_calls():
    rng = np.random.default_rng(5)
    q = rng.random(64)
    c = 10.0 ** rng.uniform(-12, 2, 64)
    for inv in (kl_inv_upper, kl_inv_lower):
        arr = inv(q, c)
        assert [inv(float(a), float(b)) for a, b in zip(q, c, strict=True)] == arr.tolist()


def test_kl_inv_types_and_broadcasting():
    assert type(kl_inv_upper(0.1, 0.2)) is float
    assert type(kl_inv_lower(np.float64(0.1), np.array(0.2))) is float
    out = kl_inv_upper(np.array([0.1, 0.2, 0.3]), np.array([[0.01], [0.1]]))
    assert out.shape == (2, 3)
    assert out[1, 2] == kl_inv_upper(0.3, 0.1)


# ---------------------------------------------------------------- properties

unit = st.floats(0.0, 1.0)
unit_edges = st.one_of(
    unit,
    st.floats(0.0, 1e-10),
    st.floats(1e-300, 1e-250),
    st.floats(1 - 1e-9, 1.0),
    st.sampled_from([0.0, 1.0, TINY, ONE_MINUS]),
)
budget = st.one_of(
    st.floats(0.0, 50.0),
    st.floats(1e-16, 1e-6),
    st.floats(1e2, 1e5),
    st.sampled_from([0.0, math.inf, 1e-300, TINY]),
)


@settings(max_examples=300, deadline=None)
@given(q=unit_edges, c=budget)
def test_property_sound_and_tight_against_mpmath(q, c):
    for upper, inv in ((True, kl_inv_upper), (False, kl_inv_lower)):
        p = inv(q, c)
        assert _sound(q, c, p, upper)
        assert _tight(q, c, p, upper)


@settings(max_examples=200, deadline=None)
@given(q=unit_edges, c=budget)
def test_property_kl_at_the_inverse_is_c_within_rounding(q, c):
    """kl(q‖p) ≥ c at the returned p, and ≤ c a few ulps (plus 1e-11·|p−q|) further in."""
    for upper, inv in ((True, kl_inv_upper), (False, kl_inv_lower)):
        p = inv(q, c)
        if p in (0.0, 1.0) or c in (0.0, math.inf):
            continue
        slack = 8 * math.ulp(p) + 1e-11 * abs(p - q)
        inner = p - slack if upper else p + slack
        if (inner > q) if upper else (inner < q):
            assert kl_bernoulli(q, inner) <= c + 1e-318  # (absolute rounding of subnormals)


@settings(max_examples=200, deadline=None)
@given(q1=unit, q2=unit, c1=budget, c2=budget)
def test_property_monotone(q1, q2, c1, c2):
    """The exact inverses are monotone in q and c; the computed ones within their 1e-11."""
    (qa, qb), (ca, cb) = sorted((q1, q2)), sorted((c1, c2))
    tol = 1e-11
    assert kl_inv_upper(qa, ca) <= kl_inv_upper(qb, ca) + tol
    assert kl_inv_upper(qa, ca) <= kl_inv_upper(qa, cb) + tol
    assert kl_inv_lower(qa, ca) <= kl_inv_lower(qb, ca) + tol
    assert kl_inv_lower(qa, cb) <= kl_inv_lower(qa, ca) + tol


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((-0.1, 0.1), "q"),
        ((1.1, 0.1), "q"),
        ((math.nan, 0.1), "q"),
        (("abc", 0.1), "q"),
        (([], 0.1), "q"),
        ((0.5, -1.0), "c"),
        ((0.5, math.nan), "c"),
        ((0.5, "x"), "c"),
        ((0.5, [0.1, -0.2]), "c"),
    ],
)
def test_kl_inv_bad_input(args, name):
    for inv in (kl_inv_upper, kl_inv_lower):
        with pytest.raises(InvalidInputError, match=rf"^{name} "):
            inv(*args)


def test_kl_inv_shape_mismatch():
    with pytest.raises(InvalidInputError, match="broadcast"):
        kl_inv_upper([0.1, 0.2], [0.1, 0.2, 0.3])


@pytest.mark.parametrize(
    ("args", "name"), [((-0.1, 0.5), "q"), ((0.5, 2.0), "p"), ((0.5, math.inf), "p")]
)
def test_kl_bernoulli_bad_input(args, name):
    with pytest.raises(InvalidInputError, match=rf"^{name} "):
        kl_bernoulli(*args)
