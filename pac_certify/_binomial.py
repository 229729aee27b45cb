"""Private numerics for binomial tails: log-space CDF with an error bound, sound tail inversion,
and Maurer's ξ(N).

Binomial probabilities are computed in log space from Loader's (2000) saddle-point form

    log C(n,j) p^j (1−p)^(n−j) = stirlerr(n) − stirlerr(j) − stirlerr(n−j)
                                 − h(j, np) − h(n−j, n(1−p)) + ½·log(n / (2π j (n−j))),

with h(a, b) = a·log(a/b) − a + b ≥ 0 (see :mod:`pac_certify._kl`) and stirlerr(m) =
log m! − [(m+½)·log m − m + ½·log 2π]. Nothing cancels, so a tail probability as small as
1e-300 keeps (almost) full relative precision, for n up to 1e6 and beyond. A tail is the pmf at
its largest term times a sum of ratios of consecutive terms, which decrease geometrically;
the sum is truncated with a rigorous geometric bound on the remainder.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ._kl import UNIT_ROUNDOFF, bregman, kl_inv, round_up

__all__ = ["log_binom_cdf", "maurer_xi_int", "stirlerr", "tail_inv"]

_U = UNIT_ROUNDOFF
_LOG_2PI = math.log(2.0 * math.pi)
_STIRLING_SERIES_FROM = 16  # m ≥ 16: asymptotic series; below: from lgamma
_XI_CHUNK = 1 << 20  # terms of ξ(n) summed per vectorised chunk


def stirlerr(m: np.ndarray) -> np.ndarray:
    """stirlerr(m) = log m! − [(m + ½)·log m − m + ½·log 2π] for integers m ≥ 1 (float array).

    Absolute error below 3e-14 (lgamma branch, m < 16) and 1e-16 (series branch).
    """
    m = np.asarray(m, dtype=np.float64)
    out = np.empty_like(m)
    big = m >= _STIRLING_SERIES_FROM
    mb = m[big]
    inv = 1.0 / mb
    inv2 = inv * inv
    # 1/(12m) − 1/(360m³) + 1/(1260m⁵) − 1/(1680m⁷) + 1/(1188m⁹); next term < 2e-16 at m = 16
    out[big] = inv * (
        1.0 / 12 - inv2 * (1.0 / 360 - inv2 * (1.0 / 1260 - inv2 * (1.0 / 1680 - inv2 / 1188)))
    )
    for idx in np.flatnonzero(~big):
        k = float(m.flat[idx])
        out.flat[idx] = math.lgamma(k + 1.0) - ((k + 0.5) * math.log(k) - k + 0.5 * _LOG_2PI)
    return out


def _log_pmf(j: int, n: int, p: float, omp: float) -> tuple[float, float]:
    """(log P[Bin(n,p) = j], error bound); (p, omp = 1 − p): the smaller one is exact."""
    if j == 0 or j == n:
        x_small = min(p, omp)
        log_small, log_large = math.log(x_small), math.log1p(-x_small)
        log_x = log_small if (j == n) == (p <= omp) else log_large
        value = n * log_x
        return value, 4.0 * _U * abs(value) + 2.0 * _U * n
    # diff = n·p − j, computed from the smaller (exact) of p, 1 − p
    diff = n * p - j if p <= omp else (n - j) - n * omp
    h = float(
        bregman(
            np.array([j, n - j], dtype=np.float64),
            np.array([n * p, n * omp]),
            np.array([diff, -diff]),
        ).sum()
    )
    st = stirlerr(np.array([n, j, n - j], dtype=np.float64))
    value = float(st[0] - st[1] - st[2]) - h + 0.5 * math.log(n / (2.0 * math.pi * j * (n - j)))
    # h: relative error < 200u; n·p etc. rounded: < 4u·n; stirlerr and the log term: < 1e-13
    err = 256.0 * _U * h + 8.0 * _U * n + 4.0 * _U * abs(value) + 1e-13
    return value, err


def _ratio_sum(count: int, first_num: int, first_den: int, w: float) -> tuple[float, float, int]:
    """Σ_{i=0}^{count} R_i, R_0 = 1, R_i = R_{i−1}·w·(first_num − i + 1)/(first_den + i − 1).

    The ratios decrease in i; once they are < 1 and the terms negligible the sum is cut and the
    geometric bound on the remainder is returned as ``tail``. Returns (sum, tail, terms used).
    """
    total, last, i0, block = 1.0, 1.0, 1, 64
    tail = 0.0
    while i0 <= count:
        i = np.arange(i0, min(i0 + block, count + 1), dtype=np.float64)
        ratios = (first_num - i + 1.0) / (first_den + i - 1.0) * w
        terms = last * np.cumprod(ratios)
        total += float(terms.sum())
        last = float(terms[-1])
        i0 += i.size
        if i0 > count:
            break
        r_next = (first_num - i0 + 1.0) / (first_den + i0 - 1.0) * w
        if r_next < 1.0:
            tail = last * r_next / (1.0 - r_next)
            if tail <= 2.0**-60 * total:
                return total, tail, i0
        block = min(2 * block, 8192)
    return total, 0.0, i0  # every term was summed: nothing left over


def log_binom_cdf(k: int, n: int, p: float, omp: float) -> tuple[float, float, float]:
    """log P[Bin(n, p) ≤ k] for 0 ≤ k < n and 0 < p < 1, given omp = 1 − p.

    Of (p, omp) the smaller must be exact and the other its rounded complement. Returns
    (value, err, slope): |value − true| ≤ err, and slope ≈ d/dp log P[Bin(n,p) ≤ k] < 0.
    """
    if p * (n + 1) >= k:
        # terms t_j grow up to j = k: F = t_k · Σ_i t_{k−i}/t_k, ratios (k−i+1)/(n−k+i)·(1−p)/p
        log_t, err_t = _log_pmf(k, n, p, omp)
        s, tail, used = _ratio_sum(k, k, n - k + 1, omp / p)
        value = log_t + math.log(s + tail)
        err = err_t + 8.0 * _U * (used + 4) + tail / s + 2.0 * _U * abs(value)
        slope = -(n - k) / (omp * (s + tail))
        return value, err, slope
    # p below the mode: F = 1 − G, G = P[X ≥ k+1] = t_{k+1} · Σ_i t_{k+1+i}/t_{k+1} (G ≤ 1/2)
    log_t, err_t = _log_pmf(k + 1, n, p, omp)
    s, tail, used = _ratio_sum(n - k - 1, n - k - 1, k + 2, p / omp)
    g = math.exp(log_t) * (s + tail)
    value = math.log1p(-g)
    rel_g = math.expm1(err_t + 8.0 * _U * (used + 4)) + tail / s
    err = rel_g * g / (1.0 - g) * 1.01 + 2.0 * _U * abs(value) + 1e-300
    slope = -(k + 1) * math.exp(log_t) / (p * (1.0 - g))
    return value, err, slope


def _log_cdf_at(k: int, n: int, x: float, lower: bool) -> tuple[float, float, float]:
    """log P[Bin(n, x) ≤ k] (upper problem) or log P[Bin(n, x) ≥ k] (lower problem) at exact x,
    with its error bound and the slope d/dx."""
    if not lower:
        return log_binom_cdf(k, n, x, 1.0 - x)
    # P[X ≥ k] = P[Y ≤ n − k] with Y = n − X ~ Bin(n, 1 − x)
    value, err, slope = log_binom_cdf(n - k, n, 1.0 - x, x)
    return value, err, -slope


def tail_inv(k: int, n: int, delta: float, lower: bool) -> float:
    """Sound binomial tail inversion for one (k, n, δ).

    upper (``lower=False``, 0 ≤ k < n): returns p ≥ sup{p : P[Bin(n,p) ≤ k] ≥ δ}, verified by
    log P[Bin(n,p) ≤ k] + err ≤ log δ. lower (0 < k ≤ n): returns p ≤ inf{p : P[Bin(n,p) ≥ k] ≥ δ}.

    Newton's method on φ(x) = log F(x) − target: F, a survival function of a Beta law with both
    parameters ≥ 1, is log-concave, so from a point on the safe side the iterates stay on the
    safe side and converge monotonically; any start is moved to the safe side by one step.
    """
    from scipy import special  # a fast, roughly right start; never trusted for the answer

    log_delta = math.log(delta)
    log_delta_lo = log_delta - 2.0 * _U * abs(log_delta)  # below the exact log δ
    # Chernoff: P[X ≤ k] ≤ exp(−n·kl(k/n‖p)) for p ≥ k/n — a sound bracket on the safe side
    budget = float(round_up(round_up(-log_delta, 2) / n))
    mean = k / n
    if not lower:
        safe = float(kl_inv(np.array([float(round_up(mean))]), np.array([budget]), True)[0])
        if k == 0:
            start = -math.expm1(log_delta / n)  # closed form 1 − δ^(1/n)
        else:
            start = float(special.betainccinv(k + 1, n - k, delta))
    else:
        down = float(np.nextafter(mean, 0.0))
        safe = float(kl_inv(np.array([down]), np.array([budget]), False)[0])
        if k == n:
            start = math.exp(log_delta / n)  # closed form δ^(1/n)
        else:
            start = float(special.betaincinv(k, n - k + 1, delta))
    sign = 1.0 if not lower else -1.0  # +1: the safe side is to the right
    edge = 1.0 if not lower else 0.0

    def evaluate(x: float) -> tuple[float, float, float]:
        return _log_cdf_at(k, n, x, lower)

    if safe == edge:
        # the bracket reached the edge: if even the last float before it is not provably on the
        # safe side, the exact answer lies beyond it and the edge is the only sound float
        safe = 1.0 - 2.0**-53 if not lower else 2.0**-1022
        value, err, _ = evaluate(safe)
        if value + err > log_delta_lo:
            return edge
    if not (math.isfinite(start) and 0.0 < start < 1.0):
        start = safe
    start = min(start, safe) if not lower else max(start, safe)

    value, err, slope = evaluate(start)
    target = log_delta_lo - 4.0 * err  # aim inside, so that the verification passes at once
    x = start
    for _ in range(200):
        step = (value - target) / slope
        new = x - step
        # stay within the safe bracket and inside (0, 1)
        new = min(new, safe) if not lower else max(new, safe)
        if not (0.0 < new < 1.0):
            new = 0.5 * (x + edge)
        moved = abs(new - x)
        x = new
        value, err, slope = evaluate(x)
        if moved <= 1e-15 * x:
            break
    # verification: move outward until log F(x) + err ≤ log δ (exact arithmetic: F(x) ≤ δ)
    for _ in range(2000):
        if value + err <= log_delta_lo:
            return x
        deficit = value + err - log_delta_lo
        bump = max(2.0 * deficit / abs(slope), 4.0 * math.ulp(x))
        x = x + sign * bump
        if (x >= 1.0) if not lower else (x <= 0.0):
            return edge
        value, err, slope = evaluate(x)
    return edge  # unreachable in practice; the edge is always sound


@lru_cache(maxsize=128)
def maurer_xi_int(n: int) -> float:
    """ξ(n) = Σ_k C(n,k) (k/n)^k (1 − k/n)^(n−k), rounded up (relative margin 1e-12).

    With p = k/n both h-terms of the pmf vanish, so every term is the positive number
    exp(stirlerr(n) − stirlerr(k) − stirlerr(n−k)) · sqrt(n / (2π k (n−k))); the k = 0 and
    k = n terms are 1. Each term has relative error < 1e-13 and the pairwise sum adds < 1e-13.
    """
    if n == 1:
        return 2.0
    st_n = float(stirlerr(np.array([float(n)]))[0])
    partial = []
    for start in range(1, n, _XI_CHUNK):  # chunks bound the memory for very large n
        ks = np.arange(start, min(start + _XI_CHUNK, n), dtype=np.float64)
        log_terms = (
            st_n - stirlerr(ks) - stirlerr(n - ks) + 0.5 * np.log(n / (2.0 * np.pi * ks * (n - ks)))
        )
        partial.append(float(np.sum(np.exp(log_terms))))
    total = 2.0 + math.fsum(partial)
    return float(round_up(total * (1.0 + 1e-12), 2))
