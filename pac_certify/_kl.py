"""Private numerics for the Bernoulli kl divergence and its sound inverses.

Public wrappers (validation, scalar/array convention) live in :mod:`pac_certify.bounds`.

Accuracy model. Every kl value is assembled from two Bregman terms

    h(a, b) = a·log(a/b) − a + b ≥ 0,          kl(q‖p) = h(q, p) + h(1−q, 1−p),

(the "−a + b" parts cancel exactly because q + (1−q) = p + (1−p) = 1). Each term is
non-negative and computed without catastrophic cancellation: for |x| = |b/a − 1| < 1/8 through
the series h = a·g(x), g(x) = x − log1p(x) = 2u²/(1−u) − 2u³(1/3 + u²/5 + …), u = x/(2+x);
otherwise directly as (b − a) − a·log(b/a), where the subtraction loses at most a factor ~17.
With inputs carrying relative errors of a few units of roundoff u = 2⁻⁵³ the computed kl has a
relative error of a few hundred u at most (≈ 1.4e-14 worst seen against high-precision mpmath;
the tests check < 1e-13); the soundness checks below use the far larger allowance
:data:`KL_REL_ERR` = 1e-12, plus :data:`KL_ABS_ERR` = 1e-320 for underflow.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "KL_ABS_ERR",
    "KL_REL_ERR",
    "bregman",
    "g_minus_log1p",
    "kl_eval",
    "kl_inv",
    "round_down",
    "round_up",
]

UNIT_ROUNDOFF = 2.0**-53
KL_REL_ERR = 1e-12  # allowance on the relative error of kl_eval (true error < ~1e-14)
KL_ABS_ERR = 1e-320  # allowance for absolute (underflow) errors of kl_eval (≈ 2000 × 2⁻¹⁰⁷⁴)
# Newton stops once a step is below this fraction of Δ: convergence is quadratic, so the
# remaining relative error is ~1e-18, far inside the 4·KL_REL_ERR the target is inflated by
_NEWTON_RTOL = 1e-9
_SERIES_LIMIT = 0.125  # |x| below this: series for x − log1p(x); above: direct formula
# 1/3, 1/5, 1/7, ...: with |u| ≤ 1/15 the truncation error after 8 terms is below 1e-20
_SERIES = tuple(1.0 / (2 * k + 3) for k in range(8))
_TINY, _HUGE = 1e-300, 1e300
_TOP_UPPER = 2.0**-53  # 1 − p at p = nextafter(1, 0): p* above this rounds up to exactly 1.0
_BOTTOM_LOWER = 2.0**-1074  # smallest subnormal: a lower inverse below it is returned as 0.0


def round_up(x: np.ndarray | float, ulps: int = 1) -> np.ndarray:
    """Move ``x`` up by ``ulps`` units in the last place (toward +inf)."""
    out = np.asarray(x, dtype=np.float64)
    for _ in range(ulps):
        out = np.nextafter(out, np.inf)
    return out


def round_down(x: np.ndarray | float, ulps: int = 1) -> np.ndarray:
    """Move ``x`` down by ``ulps`` units in the last place (toward −inf)."""
    out = np.asarray(x, dtype=np.float64)
    for _ in range(ulps):
        out = np.nextafter(out, -np.inf)
    return out


def _g_series(x: np.ndarray) -> np.ndarray:
    """x − log1p(x) for |x| < 1/8, without cancellation (u = x/(2+x), |u| ≤ 1/15)."""
    u = x / (2.0 + x)
    v = u * u
    poly = np.full_like(v, _SERIES[-1])
    for coef in _SERIES[-2::-1]:
        poly = poly * v + coef
    return 2.0 * v * (1.0 / (1.0 - u) - u * poly)


def g_minus_log1p(x: np.ndarray, one_plus_x: np.ndarray) -> np.ndarray:
    """g(x) = x − log1p(x) ≥ 0 for x > −1; ``one_plus_x`` is 1 + x computed independently
    (as a ratio) so that log(1+x) stays accurate when x is close to −1."""
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(all="ignore"):
        small = np.abs(x) < _SERIES_LIMIT
        out = x - np.log(one_plus_x)
        if small.any():
            out = np.where(small, _g_series(np.where(small, x, 0.0)), out)
    return out


def bregman(a: np.ndarray, b: np.ndarray, diff: np.ndarray) -> np.ndarray:
    """h(a, b) = a·log(a/b) − a + b ≥ 0 for a, b ≥ 0, given ``diff`` = b − a accurately.

    h(0, b) = b; h(a, 0) = +inf for a > 0. (Branches by index sets: np.where with an
    unpredictable mask is several times slower.)
    """
    a, b, diff = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (a, b, diff)))
    shape = a.shape
    a, b, diff = a.ravel(), b.ravel(), diff.ravel()
    with np.errstate(all="ignore"):
        x = diff / a
        ratio = b / a
        out = diff - a * np.log(ratio)
        # ratio over/underflows or a or b is 0: log b − log a, and the special values
        extreme = np.flatnonzero(~((ratio > _TINY) & (ratio < _HUGE)))
        if extreme.size:
            ae, be = a[extreme], b[extreme]
            val = diff[extreme] - ae * (np.log(be) - np.log(ae))
            val[ae == 0.0] = be[ae == 0.0]
            val[(be == 0.0) & (ae > 0.0)] = np.inf
            out[extreme] = val
        small = np.flatnonzero(np.abs(x) < _SERIES_LIMIT)
        if small.size:
            out[small] = a[small] * _g_series(x[small])
    return out.reshape(shape)


def kl_eval(
    q: np.ndarray, omq: np.ndarray, p: np.ndarray, omp: np.ndarray, d: np.ndarray
) -> np.ndarray:
    """kl(q‖p) from q, 1−q, p, 1−p and d = p − q (each with a relative error of a few u)."""
    return bregman(q, p, d) + bregman(omq, omp, -d)


def kl_of_floats(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """kl(q‖p) for exact float inputs q, p ∈ [0, 1] (complements rounded, d = p − q rounded)."""
    return kl_eval(q, 1.0 - q, p, 1.0 - p, p - q)


def _kl_lower_bound(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """A value provably ≤ kl(q‖p) for exact floats q, p (allowance KL_REL_ERR, KL_ABS_ERR)."""
    kl = kl_of_floats(q, p)
    return kl * (1.0 - KL_REL_ERR) - KL_ABS_ERR


def _newton_upper(a: np.ndarray, oma: np.ndarray, c: np.ndarray, om_min: float) -> np.ndarray:
    """Root Δ ≥ 0 of kl(a‖b) = c with b = 1 − oma·e^{−Δ} ∈ (a, 1), by Halley/Newton in Δ.

    F(Δ) = kl(a‖b(Δ)) − c is convex and increasing in Δ with F'(Δ) = (b − a)/b and
    F''(Δ) = (1 − b)·a/b², so Newton's iterates started to the right of the root stay to its
    right and decrease monotonically; Halley's correction (bounded) makes the convergence cubic.
    Only an approximation: the caller verifies the result and moves it to the safe side.
    The start is the smallest of three right brackets: the refined Pinsker bounds
    kl(a‖b) ≥ (b−a)²/(2b), ≥ (b−a)²/(2(1−a)), ≥ 2(b−a)², the linear bound
    kl(a‖b) ≥ (1−a)·Δ + a·log a, and Δ_top where 1 − b = ``om_min``.
    Requires 0 < a < 1 and 0 < c < inf; returns Δ (capped at Δ_top).
    """
    with np.errstate(all="ignore"):
        sqrt_c = np.sqrt(c)  # (products like c·c or a·c may underflow: factor the roots)
        t = np.minimum(
            np.minimum(c + sqrt_c * np.sqrt(c + 2.0 * a), np.sqrt(2.0) * sqrt_c * np.sqrt(oma)),
            np.sqrt(0.5) * sqrt_c,
        )
        delta_t = np.where(t < oma, -np.log1p(-t / oma), np.inf)
        delta_lin = (c - a * _log_a(a, oma)) / oma
        delta_top = np.log(oma) - math.log(om_min)  # (oma/om_min may overflow)
        delta = np.minimum(np.minimum(delta_t, delta_lin) * (1.0 + 1e-12), delta_top)
        # work on a compacted copy of the unfinished elements; re-compact only when at least a
        # quarter has finished (gathers cost about as much as an iteration's arithmetic, and a
        # converged element just stays put under further steps)
        idx = np.flatnonzero(delta > 0.0)
        dl, aa, om_a, cc, top = delta[idx], a[idx], oma[idx], c[idx], delta_top[idx]
        # finished elements are frozen: each result must not depend on what else is in the
        # batch (bitwise identical to a scalar call)
        finished = np.zeros(idx.size, dtype=bool)
        for _ in range(100):
            if idx.size == 0:
                break
            em = np.expm1(-dl)
            d = -om_a * em
            omb = om_a * np.exp(-dl)  # not om_a·(1 + em): that cancels when Δ is large
            b = aa + d
            f = kl_eval(aa, om_a, b, omb, d) - cc
            step = f / (d / b)  # Newton, F' = d/b ∈ (0, 1] (f·b/d can under- or overflow)
            # Halley's correction, F'' = (1−b)·a/b²: cubic convergence near the root (far from
            # it the correction factor is limited to [0.8, 1.33], a damped/boosted Newton step)
            ratio = np.clip(0.5 * (f / d) * (aa / d) * omb, -0.25, 0.25)
            step = step / (1.0 - ratio)
            ok = np.isfinite(step) & (d > 0.0)
            # stay in (0, Δ_top]: at most a 10-fold decrease per step (fmax also drops NaN)
            new = np.where(ok, np.fmax(np.minimum(dl - step, top), 0.1 * dl), dl)
            # converged: the next step would be ~1e-18 relative (rounding noise in kl moves
            # Δ by ~1e-14 relative, far below the tolerance)
            done = ~ok | (np.abs(step) <= _NEWTON_RTOL * dl)
            dl = np.where(finished, dl, new)
            finished |= done
            n_done = int(np.count_nonzero(finished))
            if n_done == idx.size:
                break
            if 4 * n_done >= idx.size:
                delta[idx] = dl
                keep = ~finished
                idx, dl, aa, om_a, cc, top = (
                    idx[keep],
                    dl[keep],
                    aa[keep],
                    om_a[keep],
                    cc[keep],
                    top[keep],
                )
                finished = np.zeros(idx.size, dtype=bool)
        delta[idx] = dl
    return delta


def _log_a(a: np.ndarray, oma: np.ndarray) -> np.ndarray:
    """log a, accurate also when a = 1 − oma is within rounding of 1 (log1p(−oma))."""
    return np.where(a < 0.5, np.log(a), np.log1p(-oma))


def _maybe_top(a: np.ndarray, oma: np.ndarray, c: np.ndarray, om_min: float) -> np.ndarray:
    """False where a right bracket of the root (see _newton_upper) lies below Δ_top."""
    with np.errstate(all="ignore"):
        bracket = (c - a * _log_a(a, oma)) / oma
        t = np.sqrt(0.5 * c)
        bracket = np.minimum(bracket, np.where(t < oma, -np.log1p(-t / oma), np.inf))
        return ~(bracket * (1.0 - 1e-9) < np.log(oma) - math.log(om_min))


def _is_top(a: np.ndarray, oma: np.ndarray, c: np.ndarray, om_min: float) -> np.ndarray:
    """True where kl(a‖1 − om_min) < c for sure, i.e. the root lies beyond 1 − om_min."""
    omb = np.full_like(a, om_min)
    b = 1.0 - omb
    d = oma - omb
    kl = kl_eval(a, oma, b, omb, d)
    return kl * (1.0 + KL_REL_ERR) + KL_ABS_ERR < c


def _bump_until_sound(q: np.ndarray, c: np.ndarray, p: np.ndarray, upper: bool) -> np.ndarray:
    """Move p outward (up for ``upper``, down otherwise) until kl(q‖p) ≥ c provably.

    Since kl(q‖·) is increasing on [q, 1] and decreasing on [0, q], a p with kl(q‖p) ≥ c lies
    on the safe side of the exact inverse. The ends 1 (upper, q < 1) and 0 (lower, q > 0) have
    kl = +inf, so the loop terminates; steps double each round.
    """
    bad = np.flatnonzero(_kl_lower_bound(q, p) < c)
    step = np.maximum(4.0 * np.spacing(p[bad]), 4.0 * KL_REL_ERR * np.abs(p[bad] - q[bad]))
    for _ in range(1200):
        if bad.size == 0:
            break
        if upper:
            cand = np.minimum(p[bad] + step, 1.0)
        else:
            cand = np.maximum(p[bad] - step, 0.0)
        p[bad] = cand
        still = _kl_lower_bound(q[bad], cand) < c[bad]
        bad, step = bad[still], 2.0 * step[still]
    if bad.size:  # unreachable: the ends are always sound
        p[bad] = 1.0 if upper else 0.0
    return p


def kl_inv(q: np.ndarray, c: np.ndarray, upper: bool) -> np.ndarray:
    """Sound kl inverse on flat, validated float arrays (q ∈ [0,1], c ∈ [0, inf]).

    upper: the returned p is ≥ sup{p ∈ [q,1] : kl(q‖p) ≤ c};
    lower: the returned p is ≤ inf{p ∈ [0,q] : kl(q‖p) ≤ c}.
    """
    q = np.asarray(q, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    out = np.empty_like(q)
    with np.errstate(all="ignore"):
        # trivial cases: c = 0 → q; c = inf → the end of the interval; q at the far end
        far_end = 1.0 if upper else 0.0
        trivial_q = (q == far_end) | (c == np.inf)
        out[trivial_q] = far_end
        zero_c = (c == 0.0) & ~trivial_q
        out[zero_c] = q[zero_c]
        general = np.flatnonzero(~trivial_q & ~zero_c)
        if general.size:
            qq, cc = q[general], c[general]
            # target a slightly larger budget so the verification below passes at once
            target = cc * (1.0 + 4.0 * KL_REL_ERR) + 4.0 * KL_ABS_ERR
            res = np.empty_like(qq)
            near = (qq == 0.0) if upper else (qq == 1.0)
            # q at the near end: closed forms 1 − e^{−c} (upper, q = 0) and e^{−c} (lower, q = 1)
            if near.any():
                cn = target[near]
                res[near] = round_up(-np.expm1(-cn), 2) if upper else round_down(np.exp(-cn), 2)
            rest = np.flatnonzero(~near)
            if rest.size:
                qr, cr = qq[rest], target[rest]
                omq = 1.0 - qr
                # mirror the lower problem: kl(q‖p) = kl(1−q‖1−p), and 1−p ≥ 1−q
                a, oma = (qr, omq) if upper else (omq, qr)
                om_min = _TOP_UPPER if upper else _BOTTOM_LOWER
                top = _maybe_top(a, oma, cr, om_min)
                top[top] = _is_top(a[top], oma[top], cr[top], om_min)
                sub = np.flatnonzero(~top)
                val = np.full_like(qr, far_end)
                if sub.size:
                    dl = _newton_upper(a[sub], oma[sub], cr[sub], om_min)
                    if upper:
                        d = -oma[sub] * np.expm1(-dl)
                        val[sub] = np.minimum(round_up(a[sub] + d, 2), 1.0)
                    else:
                        val[sub] = np.maximum(round_down(oma[sub] * np.exp(-dl), 2), 0.0)
                res[rest] = val
            res = np.clip(res, qq, 1.0) if upper else np.clip(res, 0.0, qq)
            out[general] = _bump_until_sound(qq, cc, res, upper)
    return out
