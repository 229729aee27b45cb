"""Independent high-precision references (mpmath) for the bound tests, and checks of them.

Nothing here calls pac_certify: every reference is the textbook formula evaluated in
arbitrary precision (2500 bits unless stated: enough to hold 1 − q exactly for any double q and
to survive the cancellation in kl at any double inputs).
"""

from __future__ import annotations

import math
from fractions import Fraction

import mpmath as mp

PREC = 2500  # bits
MP_ONE = mp.mpf(1)


def mp_kl(q: float, p: float | mp.mpf) -> mp.mpf:
    """kl(q‖p) = q·log(q/p) + (1−q)·log((1−q)/(1−p)) with 0·log 0 = 0, at PREC bits."""
    with mp.workprec(PREC):
        q, p = mp.mpf(q), mp.mpf(p)
        t1 = mp.mpf(0) if q == 0 else (mp.inf if p == 0 else q * mp.log(q / p))
        t2 = mp.mpf(0) if q == 1 else (mp.inf if p == 1 else (1 - q) * mp.log((1 - q) / (1 - p)))
        return t1 + t2


def mp_kl_inv(q: float, c: float, upper: bool, dps: int = 80) -> mp.mpf:
    """sup{p ∈ [q,1] : kl(q‖p) ≤ c} (upper) or inf{p ∈ [0,q] : kl(q‖p) ≤ c} by bisection.

    ~200 bisection steps at ``dps`` digits; kl evaluated with log1p to avoid cancellation.
    The returned value is within 2⁻²⁰⁰ ≈ 6e-61 of the exact one (for c ≥ 1e-30).
    """
    with mp.workdps(dps):
        qm, cm = mp.mpf(q), mp.mpf(c)

        def kl(p):
            t1 = mp.mpf(0) if qm == 0 else (mp.inf if p == 0 else qm * mp.log(qm / p))
            if qm == 1:
                t2 = mp.mpf(0)
            elif p == 1:
                t2 = mp.inf
            else:
                t2 = (1 - qm) * mp.log1p((p - qm) / (1 - p))
            return t1 + t2

        lo, hi = (qm, mp.mpf(1)) if upper else (mp.mpf(0), qm)
        for _ in range(200):
            mid = (lo + hi) / 2
            inside = kl(mid) <= cm
            if upper:
                lo, hi = (mid, hi) if inside else (lo, mid)
            else:
                lo, hi = (lo, mid) if inside else (mid, hi)
            if hi - lo < mp.mpf(10) ** (-dps + 5):
                break
        return lo if upper else hi


def mp_binom_cdf(k: int, n: int, p: float) -> mp.mpf:
    """P[Bin(n, p) ≤ k] by direct summation of C(n,j) p^j (1−p)^(n−j) at PREC bits."""
    with mp.workprec(PREC):
        p = mp.mpf(p)
        q = 1 - p
        if k >= n:
            return MP_ONE
        if k < 0:
            return mp.mpf(0)
        if p == 0:
            return MP_ONE
        if p == 1:
            return mp.mpf(0)
        if k <= n - k - 1:  # sum the k+1 terms j = 0..k
            t = q**n
            total = t
            for j in range(k):
                t = t * (n - j) / (j + 1) * p / q
                total += t
            return total
        # fewer terms on the other side: 1 − Σ_{j=k+1}^{n} (PREC bits keep ~700 digits)
        t = p**n
        total = t
        for j in range(n, k + 1, -1):
            t = t * j / (n - j + 1) * q / p
            total += t
        return 1 - total


def mp_binom_sf(k: int, n: int, p: float) -> mp.mpf:
    """P[Bin(n, p) ≥ k]."""
    with mp.workprec(PREC):
        return 1 - mp_binom_cdf(k - 1, n, p) if k > 0 else MP_ONE


def mp_maurer_xi(n: int) -> mp.mpf:
    """ξ(N) = Σ_k C(N,k) (k/N)^k (1 − k/N)^(N−k) (with 0^0 = 1), at 40 digits."""
    with mp.workdps(40):
        total = mp.mpf(0)
        for k in range(n + 1):
            x = mp.mpf(k) / n
            term = mp.binomial(n, k)
            if k:
                term *= x**k
            if n - k:
                term *= (1 - x) ** (n - k)
            total += term
        return total


# ---------------------------------------------------------------- checks of the references


def test_mp_kl_matches_closed_forms():
    with mp.workprec(PREC):
        assert abs(mp_kl(0.0, 0.5) - mp.log(2)) < mp.mpf(10) ** -700  # −log(1 − p)
        assert abs(mp_kl(1.0, 0.25) - mp.log(4)) < mp.mpf(10) ** -700
        # symmetric pair, exact rationals: kl(1/4‖3/4) = ½·log 3
        assert abs(mp_kl(0.25, 0.75) - mp.log(3) / 2) < mp.mpf(10) ** -700
    assert mp_kl(0.3, 0.3) == 0
    assert mp_kl(0.3, 0.0) == mp.inf
    assert mp_kl(0.3, 1.0) == mp.inf


def test_mp_kl_inv_inverts():
    for q, c in [(0.1, 0.05), (0.9, 2.0), (0.5, 1e-12), (0.0, 1.0)]:
        p = mp_kl_inv(q, c, upper=True)
        assert abs(mp_kl(q, p) - c) < 1e-40
        if q > 0:
            p = mp_kl_inv(q, c, upper=False)
            assert abs(mp_kl(q, p) - c) < 1e-40
    # closed form at q = 0: 1 − e^{−c}
    with mp.workdps(80):
        assert abs(mp_kl_inv(0.0, 3.0, upper=True) - (1 - mp.exp(-3))) < mp.mpf(10) ** -55


def test_mp_binom_cdf_matches_exact_rationals():
    for k, n, p in [(0, 5, 0.25), (2, 7, 0.5), (6, 7, 0.75), (3, 10, 0.125)]:
        pf = Fraction(p)
        exact = sum(Fraction(math.comb(n, j)) * pf**j * (1 - pf) ** (n - j) for j in range(k + 1))
        with mp.workprec(PREC):
            assert abs(mp_binom_cdf(k, n, p) - mp.mpf(exact.numerator) / exact.denominator) < (
                mp.mpf(10) ** -600
            )
    with mp.workprec(PREC):
        assert abs(mp_binom_sf(3, 10, 0.125) - (1 - mp_binom_cdf(2, 10, 0.125))) < (
            mp.mpf(10) ** -600
        )


def test_mp_maurer_xi_small_cases():
    assert mp_maurer_xi(1) == 2
    assert abs(mp_maurer_xi(2) - mp.mpf(5) / 2) < 1e-35  # 1 + 2·¼ + 1
    # the value quoted in the issue: ξ(30) ≈ 7.55
    assert abs(mp_maurer_xi(30) - 7.55) < 0.005
