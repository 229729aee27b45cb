"""Independent high-precision references (mpmath, 60 digits) for the bound math.

Written from the definitions, without calling pac_certify, so tests can compare against them.
"""

from __future__ import annotations

import mpmath as mp

mp.mp.dps = 60


def kl(q, p) -> mp.mpf:
    """kl(q‖p) for Bernoulli means, exactly (0 log 0 = 0)."""
    q, p = mp.mpf(q), mp.mpf(p)
    out = mp.mpf(0)
    if q > 0:
        out += q * mp.log(q / p)
    if q < 1:
        out += (1 - q) * mp.log((1 - q) / (1 - p))
    return out


def kl_inv_upper(q, c, iterations: int = 230) -> mp.mpf:
    """sup{p ∈ [q, 1] : kl(q‖p) ≤ c} by bisection."""
    q, c = mp.mpf(q), mp.mpf(c)
    lo, hi = q, mp.mpf(1)
    if q == 1 or (q < 1 and kl(q, hi - mp.mpf(10) ** -58) <= c):
        return mp.mpf(1)
    for _ in range(iterations):
        mid = (lo + hi) / 2
        if kl(q, mid) <= c:
            lo = mid
        else:
            hi = mid
    return hi


def kl_categorical(q, q0) -> mp.mpf:
    """KL(q‖q0) = Σ q_i log(q_i / q0_i), exactly, with 0 log 0 = 0."""
    return mp.fsum(
        mp.mpf(a) * mp.log(mp.mpf(a) / mp.mpf(b)) for a, b in zip(q, q0, strict=False) if a > 0
    )


def dot(q, c) -> mp.mpf:
    return mp.fsum(mp.mpf(a) * mp.mpf(b) for a, b in zip(q, c, strict=False))


def budget(kl_value, n, delta) -> mp.mpf:
    """(KL + log(2√N/δ))/N — the paper's Theorem 1."""
    return (mp.mpf(kl_value) + mp.log(2 * mp.sqrt(n) / mp.mpf(delta))) / n


def pac_bayes_kl(emp, kl_value, n, delta) -> mp.mpf:
    return kl_inv_upper(emp, budget(kl_value, n, delta))


def pac_bayes_quadratic(emp, kl_value, n, delta) -> mp.mpf:
    r = budget(kl_value, n, delta) / 2
    return min(mp.mpf(1), (mp.sqrt(mp.mpf(emp) + r) + mp.sqrt(r)) ** 2)


def pac_bayes_mcallester(emp, kl_value, n, delta) -> mp.mpf:
    return min(mp.mpf(1), mp.mpf(emp) + mp.sqrt(budget(kl_value, n, delta) / 2))


PAC_BAYES = {
    "kl": pac_bayes_kl,
    "quadratic": pac_bayes_quadratic,
    "mcallester": pac_bayes_mcallester,
}


def binomial_cdf(k: int, n: int, p) -> mp.mpf:
    """P[Bin(n, p) ≤ k] by direct summation."""
    p = mp.mpf(p)
    return mp.fsum(mp.binomial(n, i) * p**i * (1 - p) ** (n - i) for i in range(k + 1))


def binomial_tail_inv(k: int, n: int, delta, iterations: int = 200) -> mp.mpf:
    """sup{p : P[Bin(n, p) ≤ k] ≥ δ} by bisection (the CDF decreases in p)."""
    if k >= n:
        return mp.mpf(1)
    lo, hi = mp.mpf(0), mp.mpf(1)
    for _ in range(iterations):
        mid = (lo + hi) / 2
        if binomial_cdf(k, n, mid) >= delta:
            lo = mid
        else:
            hi = mid
    return hi
