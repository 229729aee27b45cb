"""PAC-Bayes bounds, Maurer's ξ, sampled posteriors, KL divergences and result objects."""

from __future__ import annotations

import dataclasses
import json
import math

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special
from test_bounds_mpref import mp_kl_inv, mp_maurer_xi

from pac_certify import InvalidInputError
from pac_certify import bounds as B

DPS = 50


def mp_budget(kl: float, n: int, delta: float, xi: mp.mpf | None = None) -> mp.mpf:
    """(KL + log(ξ/δ))/N with ξ = 2√N unless given."""
    with mp.workdps(DPS):
        xi = 2 * mp.sqrt(n) if xi is None else xi
        return (mp.mpf(kl) + mp.log(xi / mp.mpf(delta))) / n


def mp_quadratic(emp: float, budget: mp.mpf) -> mp.mpf:
    with mp.workdps(DPS):
        r = budget / 2
        return (mp.sqrt(mp.mpf(emp) + r) + mp.sqrt(r)) ** 2


def mp_mcallester(emp: float, budget: mp.mpf) -> mp.mpf:
    with mp.workdps(DPS):
        return mp.mpf(emp) + mp.sqrt(budget / 2)


PB_CASES = [
    (0.1381, 3.91, 980, 0.01),  # an example in the paper's range
    (0.0, 0.0, 1, 0.5),
    (0.0, 0.0, 10**6, 1e-300),
    (0.5, 100.0, 500, 1e-10),
    (0.999, 0.01, 50, 0.05),
    (1.0, 0.0, 100, 0.01),
    (0.054, 1.2, 500, 0.01),
    (1e-12, 1e-9, 10**5, 0.1),
]


# ---------------------------------------------------------------- budget and ξ


@pytest.mark.parametrize(("emp", "kl", "n", "delta"), PB_CASES)
def test_budget_is_rounded_up_and_tight(emp, kl, n, delta):
    got = mp.mpf(B.pac_bayes_budget(kl, n, delta))
    ref = mp_budget(kl, n, delta)
    assert ref <= got <= ref * (1 + 1e-14)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 30, 100, 1000])
def test_maurer_xi_against_mpmath(n):
    got, ref = mp.mpf(B.maurer_xi(n)), mp_maurer_xi(n)
    assert ref <= got <= ref * (1 + 1e-11)


def test_maurer_xi_value_quoted_in_the_issue_and_the_2sqrtn_bound():
    assert abs(B.maurer_xi(30) - 7.55) < 0.005
    # ξ(N) ≤ 2√N for every N (Maurer 2004 proves it for N ≥ 8; small N checked here directly)
    for n in range(1, 60):
        assert mp_maurer_xi(n) <= 2 * mp.sqrt(n)


def test_maurer_xi_large_n():
    n = 10**6
    got = B.maurer_xi(n)
    # asymptotics ξ(N) = √(πN/2) + 2/3 + √(2π)/(24√N) + O(1/N)
    asym = math.sqrt(math.pi * n / 2) + 2 / 3 + math.sqrt(2 * math.pi) / (24 * math.sqrt(n))
    assert abs(got - asym) < 1e-6
    # an independent float computation (lgamma form, cancellation-prone but fine to 1e-7)
    k = np.arange(n + 1, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_terms = (
            special.gammaln(n + 1)
            - special.gammaln(k + 1)
            - special.gammaln(n - k + 1)
            + special.xlogy(k, k / n)
            + special.xlogy(n - k, 1 - k / n)
        )
    assert abs(got - math.fsum(np.exp(log_terms).tolist())) < 1e-7 * got
    assert math.sqrt(n) <= got <= 2 * math.sqrt(n)


def test_maurer_xi_vectorised():
    out = B.maurer_xi([[1, 30], [30, 100]])
    assert out.shape == (2, 2)
    assert out[0, 1] == out[1, 0] == B.maurer_xi(30)


# ---------------------------------------------------------------- the three bounds


@pytest.mark.parametrize(("emp", "kl", "n", "delta"), PB_CASES)
@pytest.mark.parametrize("xi", ["2sqrtn", "maurer"])
def test_pac_bayes_bounds_against_mpmath(emp, kl, n, delta, xi):
    xi_val = None if xi == "2sqrtn" or n > 2000 else mp_maurer_xi(n)
    if xi == "maurer" and n > 2000:
        xi_val = mp.mpf(B.maurer_xi(n))  # checked separately above; ≥ the exact ξ
    budget = mp_budget(kl, n, delta, xi_val)
    ref_kl = mp_kl_inv(emp, float(budget), upper=True) if budget < 1e300 else mp.mpf(1)
    got_kl = B.pac_bayes_kl(emp, kl, n, delta, xi=xi)
    # float(budget) may round down by half an ulp: allow that much (2e-16 relative) below
    assert got_kl >= ref_kl * (1 - 1e-15)
    assert got_kl - ref_kl <= 1e-9
    for fn, ref in ((B.pac_bayes_quadratic, mp_quadratic), (B.pac_bayes_mcallester, mp_mcallester)):
        exact = min(ref(emp, budget), mp.mpf(1))
        got = fn(emp, kl, n, delta, xi=xi)
        # ξ(N) carries a documented relative margin of 1e-12: allow for it with Maurer's ξ
        assert exact <= got <= exact * (1 + (1e-14 if xi == "2sqrtn" else 1e-11))


def test_pac_bayes_kl_example_value():
    # B = kl⁻¹(0.1381, (3.91 + log(2√980/0.01))/980), by bisection at 50 digits
    ref = mp_kl_inv(0.1381, float(mp_budget(3.91, 980, 0.01)), upper=True)
    assert abs(B.pac_bayes_kl(0.1381, 3.91, 980, 0.01) - ref) < 1e-12


def test_vacuous_bounds_are_flagged_not_silently_clamped():
    for kind in B.KINDS:
        res = B.pac_bayes_bound(0.3, 1e4, 100, 0.01, kind=kind)
        assert res.value == 1.0
        assert res.vacuous
        if kind != "kl":
            assert res.details["uncapped"] > 1.0
        res = B.pac_bayes_bound(0.3, math.inf, 100, 0.01, kind=kind)
        assert res.value == 1.0
        assert res.vacuous
    assert not B.pac_bayes_bound(0.1381, 3.91, 980, 0.01).vacuous
    assert B.pac_bayes_quadratic(0.9, 50.0, 100, 0.01) == 1.0


def test_array_forms_broadcast():
    emp = np.array([0.0, 0.1, 0.2])
    n = np.array([[100], [1000]])
    for fn in (B.pac_bayes_kl, B.pac_bayes_quadratic, B.pac_bayes_mcallester):
        out = fn(emp, 2.0, n, 0.05)
        assert out.shape == (2, 3)
        assert out[1, 2] == fn(0.2, 2.0, 1000, 0.05)
    assert type(B.pac_bayes_kl(0.1, 1.0, 10, 0.1)) is float


emps = st.one_of(st.floats(0.0, 1.0), st.floats(0.0, 1e-6), st.sampled_from([0.0, 1.0]))
kls = st.one_of(st.floats(0.0, 200.0), st.floats(0.0, 1e-6))
ns = st.integers(1, 5000)
deltas = st.one_of(st.floats(1e-12, 0.999), st.sampled_from([1e-300, 0.5]))


@settings(max_examples=150, deadline=None)
@given(emp=emps, kl=kls, n=ns, delta=deltas)
def test_property_ordering_of_the_bounds(emp, kl, n, delta):
    for xi in B.XI_CHOICES:
        b_kl = B.pac_bayes_kl(emp, kl, n, delta, xi=xi)
        b_quad = B.pac_bayes_quadratic(emp, kl, n, delta, xi=xi)
        b_mca = B.pac_bayes_mcallester(emp, kl, n, delta, xi=xi)
        assert emp <= b_kl <= b_quad <= 1.0
        assert b_kl <= b_mca <= 1.0
    for fn in (B.pac_bayes_kl, B.pac_bayes_quadratic, B.pac_bayes_mcallester):
        assert fn(emp, kl, n, delta, xi="maurer") <= fn(emp, kl, n, delta, xi="2sqrtn")


@settings(max_examples=100, deadline=None)
@given(emp=emps, kl=kls, n=ns, delta=deltas, bump=st.floats(1e-6, 1.0))
def test_property_monotone_in_emp_kl_and_delta(emp, kl, n, delta, bump):
    for fn in (B.pac_bayes_kl, B.pac_bayes_quadratic, B.pac_bayes_mcallester):
        base = fn(emp, kl, n, delta)
        assert base <= fn(min(emp + bump, 1.0), kl, n, delta) + 1e-11
        assert base <= fn(emp, kl + bump, n, delta) + 1e-11
        assert base <= fn(emp, kl, n, delta * bump) + 1e-11  # smaller δ: larger bound


def test_monte_carlo_coverage_pac_bayes_kl_fixed_posterior():
    # a data-independent posterior over m policies with known Bernoulli failure rates
    rng = np.random.default_rng(99)
    m, n, delta, trials = 5, 50, 0.1, 4000
    p = np.array([0.1, 0.2, 0.3, 0.25, 0.4])
    q = np.array([0.4, 0.3, 0.1, 0.1, 0.1])
    q0 = np.full(m, 0.2)
    kl = B.kl_categorical(q, q0)
    costs = (rng.random((trials, m, n)) < p[None, :, None]).astype(float)
    emp = costs.mean(axis=2) @ q
    bound = B.pac_bayes_kl(emp, kl, n, delta)
    assert (bound < q @ p).mean() <= delta + 3 * math.sqrt(delta * (1 - delta) / trials)
    # PAC-Bayes at KL = 0 is never tighter than the kl-Chernoff test-set bound (log 2√N ≥ 0)
    emp0 = costs.mean(axis=2) @ q0
    assert np.all(B.pac_bayes_kl(emp0, 0.0, n, delta) >= B.kl_chernoff_test_bound(emp0, n, delta))


# ---------------------------------------------------------------- result objects


def test_bound_result_form():
    res = B.pac_bayes_bound(0.1381, 3.91, 980, 0.01, kind="quadratic", xi="maurer")
    assert res.kind == "pac-bayes-quadratic"
    assert "eq. (3)-(4)" in res.theorem
    assert res.value == B.pac_bayes_quadratic(0.1381, 3.91, 980, 0.01, xi="maurer")
    assert float(res) == res.value
    assert dict(res.inputs) == {"emp": 0.1381, "kl": 3.91, "n": 980, "delta": 0.01, "xi": "maurer"}
    assert res.details["budget"] == B.pac_bayes_budget(3.91, 980, 0.01, xi="maurer")
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.value = 0.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        res.inputs["emp"] = 0.0  # type: ignore[index]
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["bound"] == res.value
    assert d["kind"] == res.kind
    assert d["vacuous"] is False
    assert d["inputs"]["n"] == 980
    assert hash(res) == hash(
        B.pac_bayes_bound(0.1381, 3.91, 980, 0.01, kind="quadratic", xi="maurer")
    )
    kl_res = B.pac_bayes_bound(0.1381, 3.91, 980, 0.01)
    assert kl_res.kind == "pac-bayes-kl"
    assert "Maurer" in kl_res.theorem
    assert B.pac_bayes_bound(0.1, 1, 10, 0.1, kind="mcallester").kind == "pac-bayes-mcallester"


def test_to_dict_with_infinite_kl_is_strict_json():
    d = B.pac_bayes_bound(0.1, math.inf, 10, 0.1).to_dict()
    json.dumps(d, allow_nan=False)
    assert d["inputs"]["kl"] is None
    assert d["vacuous"] is True


def test_result_forms_take_scalars_only():
    with pytest.raises(InvalidInputError, match="scalar"):
        B.pac_bayes_bound([0.1, 0.2], 1.0, 10, 0.1)
    with pytest.raises(InvalidInputError, match=r"^kind "):
        B.pac_bayes_bound(0.1, 1.0, 10, 0.1, kind="catoni")


# ---------------------------------------------------------------- sampled posteriors


def test_sample_convergence_bound_against_mpmath():
    for emp, l, dp in [(0.1, 1000, 0.01), (0.0, 10, 0.5), (0.7, 10**5, 1e-9)]:
        with mp.workdps(DPS):
            c = float(mp.log(2 / mp.mpf(dp)) / l)
        ref = mp_kl_inv(emp, c, upper=True)
        got = B.sample_convergence_bound(emp, l, dp)
        assert ref * (1 - 1e-15) <= got <= ref + 1e-9
        one_sided = B.sample_convergence_bound(emp, l, dp, two_sided=False)
        assert emp <= one_sided < got
    res = B.sample_convergence(0.1, 1000, 0.01)
    assert res.kind == "sample-convergence"
    assert "Langford" in res.theorem
    assert res.value == B.sample_convergence_bound(0.1, 1000, 0.01)


def test_pac_bayes_sampled_composes_and_states_total_confidence():
    res = B.pac_bayes_sampled(0.1, 1000, 3.0, 980, 0.01, 0.001)
    c_bar = B.sample_convergence_bound(0.1, 1000, 0.001)
    assert res.details["sample_convergence_bound"] == c_bar
    assert res.value == B.pac_bayes_kl(c_bar, 3.0, 980, 0.01)
    assert res.kind == "pac-bayes-sampled"
    assert res.delta >= 0.011
    assert res.delta - 0.011 < 1e-17
    assert res.inputs["delta_prime"] == 0.001
    assert res.value > B.pac_bayes_kl(0.1, 3.0, 980, 0.01)
    quad = B.pac_bayes_sampled(0.1, 1000, 3.0, 980, 0.01, 0.001, kind="quadratic")
    assert quad.value == B.pac_bayes_quadratic(c_bar, 3.0, 980, 0.01)
    with pytest.raises(InvalidInputError, match="delta_prime"):
        B.pac_bayes_sampled(0.1, 1000, 3.0, 980, 0.6, 0.5)
    with pytest.raises(InvalidInputError, match=r"^n_samples "):
        B.pac_bayes_sampled(0.1, 0, 3.0, 980, 0.01, 0.01)
    with pytest.raises(InvalidInputError, match=r"^delta_prime "):
        B.pac_bayes_sampled(0.1, 10, 3.0, 980, 0.01, 0.0)


# ---------------------------------------------------------------- KL divergences


def mp_kl_cat(q: np.ndarray, q0: np.ndarray) -> mp.mpf:
    """KL of the exactly normalised vectors q/Σq, q0/Σq0 (the sums taken in high precision)."""
    with mp.workdps(DPS):
        s, s0 = mp.fsum(map(mp.mpf, q.tolist())), mp.fsum(map(mp.mpf, q0.tolist()))
        total = mp.mpf(0)
        for a, b in zip(q.tolist(), q0.tolist(), strict=True):
            if a > 0:
                if b == 0:
                    return mp.inf
                total += mp.mpf(a) / s * mp.log((mp.mpf(a) / s) / (mp.mpf(b) / s0))
        return total


def test_kl_categorical_against_mpmath():
    rng = np.random.default_rng(3)
    cases = [
        (np.array([0.5, 0.25, 0.125, 0.125]), np.full(4, 0.25)),
        (np.array([0.5, 0.5, 0.0]), np.array([0.25, 0.25, 0.5])),  # 0·log 0 = 0: KL = log 2
        (np.full(1000, 1e-3), np.full(1000, 1e-3)),
    ]
    for m in (3, 50, 2000):
        q = rng.dirichlet(np.full(m, 0.3))
        q0 = rng.dirichlet(np.full(m, 5.0))
        cases.append((q, q0))
        near = q * (1 + 1e-9 * rng.standard_normal(m))
        cases.append((q, near / math.fsum(near)))  # nearly equal: KL ~ 1e-18
    for q, q0 in cases:
        ref = mp_kl_cat(q, q0)
        got = B.kl_categorical(q, q0)
        assert ref <= got <= ref * (1 + 1e-11) + 1e-300
    assert B.kl_categorical([0.25, 0.75], [0.25, 0.75]) == 0.0
    assert B.kl_categorical([0.5, 0.5, 0.0], [0.5, 0.0, 0.5]) == math.inf


def test_kl_categorical_is_never_below_the_kl_of_the_normalised_vectors():
    """Float vectors whose sums are not exactly 1 describe q/Σq: the KL of the unnormalised
    numbers (what this function computed before) fell below it by up to ~1e-25."""
    rng = np.random.default_rng(11)
    for _ in range(400):
        m = int(rng.integers(2, 30))
        q = rng.dirichlet(np.ones(m))
        q0 = q * (1 + rng.uniform(-1, 1, m) * 10.0 ** rng.uniform(-17, -12))
        q0 = q0 / q0.sum()  # float sums off 1 by a few ulps
        ref = mp_kl_cat(q, q0)
        got = B.kl_categorical(q, q0)
        assert ref <= got <= ref * (1 + 1e-9) + 1e-40
    for m in (3, 50, 2000):  # sums off 1 by up to 1e-9: KL of q/Σq, tiny next to the offset
        q = rng.dirichlet(np.full(m, 0.3))
        q0 = q * (1 + 1e-9 * rng.standard_normal(m))
        ref = mp_kl_cat(q, q0)
        assert ref <= B.kl_categorical(q, q0) <= ref + 1e-30


def test_kl_categorical_rows():
    q = np.array([[0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    out = B.kl_categorical(q, [0.25, 0.25, 0.5])
    assert out.shape == (2,)
    assert out[0] == B.kl_categorical(q[0], [0.25, 0.25, 0.5])
    assert out[1] >= math.log(2)
    assert out[1] - math.log(2) < 1e-11


@pytest.mark.parametrize(
    ("q", "q0", "name"),
    [
        ([0.5, 0.6], [0.5, 0.5], "q"),
        ([1.5, -0.5], [0.5, 0.5], "q"),
        ([0.5, 0.5], [0.5, 0.5, 0.0], "q"),
        ([0.5, 0.5], [0.9, 0.2], "q0"),
        ([0.5, math.nan], [0.5, 0.5], "q"),
        (0.5, [0.5, 0.5], "q"),
    ],
)
def test_kl_categorical_bad_input(q, q0, name):
    with pytest.raises(InvalidInputError, match=rf"^{name} "):
        B.kl_categorical(q, q0)


def mp_kl_gauss(mu, sigma, mu0, sigma0) -> mp.mpf:
    with mp.workdps(DPS):
        total = mp.mpf(0)
        for m, s, m0, s0 in zip(mu, sigma, mu0, sigma0, strict=True):
            m, s, m0, s0 = (mp.mpf(v) for v in (m, s, m0, s0))
            total += (s**2 + (m - m0) ** 2) / (2 * s0**2) - mp.mpf(1) / 2 + mp.log(s0 / s)
        return total


def test_kl_diag_gaussian_against_mpmath():
    rng = np.random.default_rng(4)
    d = 10
    cases = [
        (np.zeros(d), np.ones(d), np.zeros(d), np.ones(d)),
        (rng.normal(size=d), np.exp(rng.normal(size=d)), rng.normal(size=d), np.ones(d)),
        (np.zeros(d), 1 + 1e-9 * rng.standard_normal(d), np.zeros(d), np.ones(d)),  # tiny KL
        (np.zeros(3), np.array([1e-8, 1e3, 0.5]), np.ones(3), np.array([1.0, 1e-2, 2.0])),
    ]
    for mu, sigma, mu0, sigma0 in cases:
        ref = mp_kl_gauss(mu, sigma, mu0, sigma0)
        got = B.kl_diag_gaussian(mu, sigma, mu0, sigma0)
        assert ref <= got <= ref * (1 + 1e-11) + 1e-300
    assert B.kl_diag_gaussian(0.0, 1.0, 0.0, 1.0) == 0.0
    assert B.kl_diag_gaussian([[0.0, 1.0]], [[1.0, 1.0]], 0.0, 1.0).shape == (1,)
    with pytest.raises(InvalidInputError, match=r"^sigma "):
        B.kl_diag_gaussian(0.0, 0.0, 0.0, 1.0)
    with pytest.raises(InvalidInputError, match=r"^sigma0 "):
        B.kl_diag_gaussian(0.0, 1.0, 0.0, -1.0)
    with pytest.raises(InvalidInputError, match=r"^mu "):
        B.kl_diag_gaussian(math.inf, 1.0, 0.0, 1.0)


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("args", "kwargs", "name"),
    [
        ((1.5, 1.0, 10, 0.1), {}, "emp"),
        ((-0.1, 1.0, 10, 0.1), {}, "emp"),
        ((0.1, -1.0, 10, 0.1), {}, "kl"),
        ((0.1, math.nan, 10, 0.1), {}, "kl"),
        ((0.1, 1.0, -3, 0.1), {}, "n"),
        ((0.1, 1.0, 0, 0.1), {}, "n"),
        ((0.1, 1.0, 10.5, 0.1), {}, "n"),
        ((0.1, 1.0, 10, 0.0), {}, "delta"),
        ((0.1, 1.0, 10, 1.0), {}, "delta"),
        ((0.1, 1.0, 10, 0.1), {"xi": "3sqrtn"}, "xi"),
        (("x", 1.0, 10, 0.1), {}, "emp"),
    ],
)
def test_pac_bayes_bad_input(args, kwargs, name):
    for fn in (B.pac_bayes_kl, B.pac_bayes_quadratic, B.pac_bayes_mcallester, B.pac_bayes_bound):
        with pytest.raises(InvalidInputError, match=rf"^{name} "):
            fn(*args, **kwargs)


def test_budget_and_xi_bad_input():
    with pytest.raises(InvalidInputError, match=r"^n "):
        B.maurer_xi(0)
    with pytest.raises(InvalidInputError, match=r"^kl "):
        B.pac_bayes_budget(-1.0, 10, 0.1)
    with pytest.raises(InvalidInputError, match=r"^emp_estimate "):
        B.sample_convergence_bound(1.1, 10, 0.1)
