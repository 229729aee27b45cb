"""Benchmark of pac_certify.bounds: speed against baselines and accuracy against mpmath.

Run from a checkout:  PYTHONPATH=. python benchmarks/bench_bounds.py [--quick]

Prints one table with
- throughput of the vectorised kl_inv_upper on 1e6 random (q, c) pairs, against a per-element
  scipy.optimize.brentq baseline (timed on a subsample and extrapolated), and their ratio;
- the worst absolute error and the worst soundness violation of kl_inv_upper / kl_inv_lower
  against 80-digit mpmath bisection on random pairs plus edge cases (a violation is an upper
  inverse below, or a lower inverse above, the exact value; it must be 0);
- the same for binomial_tail_inv / binomial_tail_inv_lower (mpmath root of the exact tail),
  with the time per inversion against scipy's (unverified) beta quantile.
Throughputs use CPU time of this (single-threaded) process, so other load on a shared machine
distorts them less than wall time; still, compare ratios from the same run.
"""

from __future__ import annotations

import argparse
import math
import time

import mpmath as mp
import numpy as np
from scipy import optimize, stats

from pac_certify.bounds import (
    binomial_tail_inv,
    binomial_tail_inv_lower,
    kl_inv_lower,
    kl_inv_upper,
)

# ----------------------------------------------------------------------------- references


def mp_kl(q, p):
    """kl(q‖p) in mpmath at the current precision (q, p mpf or float), 0·log 0 = 0."""
    q, p = mp.mpf(q), mp.mpf(p)
    t1 = mp.mpf(0) if q == 0 else (mp.inf if p == 0 else q * mp.log(q / p))
    if q == 1:
        t2 = mp.mpf(0)
    elif p == 1:
        t2 = mp.inf
    else:
        t2 = (1 - q) * mp.log1p((p - q) / (1 - p))
    return t1 + t2


def mp_kl_inv(q: float, c: float, upper: bool) -> mp.mpf:
    with mp.workdps(80):
        qm, cm = mp.mpf(q), mp.mpf(c)
        lo, hi = (qm, mp.mpf(1)) if upper else (mp.mpf(0), qm)
        for _ in range(200):
            mid = (lo + hi) / 2
            inside = mp_kl(qm, mid) <= cm
            if upper:
                lo, hi = (mid, hi) if inside else (lo, mid)
            else:
                lo, hi = (lo, mid) if inside else (mid, hi)
        return lo if upper else hi


def mp_log_cdf(k: int, n: int, p, q=None) -> mp.mpf:
    """log P[Bin(n, p) ≤ k] at 50 digits (q = 1 − p, given exactly if p is close to 1): terms
    from j = k down, cut at relative 1e-45."""
    with mp.workdps(50):
        p = mp.mpf(p)
        q = 1 - p if q is None else mp.mpf(q)
        if k >= n:
            return mp.mpf(0)
        log_t = mp.loggamma(n + 1) - mp.loggamma(k + 1) - mp.loggamma(n - k + 1)
        log_t += (k * mp.log(p) if k else 0) + (n - k) * mp.log(q)
        total, term, j = mp.mpf(1), mp.mpf(1), k
        biggest = mp.mpf(1)
        while j > 0:
            term *= j / mp.mpf(n - j + 1) * q / p
            total += term
            biggest = max(biggest, term)
            j -= 1
            if term < mp.mpf(10) ** -45 * total and term < biggest:
                break
        return log_t + mp.log(total)


def mp_tail_root(k: int, n: int, delta: float, p_ret: float, upper: bool) -> mp.mpf:
    """The exact inverse near p_ret: root of log P[Bin ≤ k] = log δ (or of the ≥ k tail)."""
    with mp.workdps(50):
        target = mp.log(delta)
        if upper:
            f = lambda x: mp_log_cdf(k, n, x) - target  # noqa: E731
        else:
            f = lambda x: mp_log_cdf(n - k, n, 1 - x, x) - target  # noqa: E731
        width = mp.mpf(1e-7) * max(p_ret, 1e-300)
        a = mp.mpf(p_ret)
        b = a - width if upper else a + width
        for _ in range(60):
            if f(b) >= 0:  # f(p_ret) <= 0: the root lies between
                break
            width *= 4
            b = max(a - width, mp.mpf(0)) if upper else min(a + width, mp.mpf(1))
        return _illinois(f, b, a)


def _illinois(f, a, b):
    """Root of f in the bracket [a, b] (f(a), f(b) of opposite signs), Illinois regula falsi."""
    fa, fb = f(a), f(b)
    side = 0
    for _ in range(100):
        c = (a * fb - b * fa) / (fb - fa)
        fc = f(c)
        if fc == 0 or abs(b - a) < mp.mpf(10) ** -45 * abs(c):
            return c
        if (fc > 0) == (fb > 0):
            b, fb = c, fc
            if side == -1:
                fa /= 2
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb /= 2
            side = 1
        if abs(fc) < mp.mpf(10) ** -40:
            return c
    return c


# ----------------------------------------------------------------------------- kl inverse


def kl_float(q: float, p: float) -> float:
    t1 = 0.0 if q == 0 else q * math.log(q / p)
    t2 = 0.0 if q == 1 else (1 - q) * math.log((1 - q) / (1 - p))
    return t1 + t2


def brentq_inv_upper(q: float, c: float) -> float:
    hi = 1.0 - 1e-15
    if kl_float(q, hi) <= c:
        return 1.0
    return optimize.brentq(lambda p: kl_float(q, p) - c, q, hi, xtol=1e-14, rtol=1e-14)


def bench_kl(n_pairs: int, n_brentq: int, n_mp: int, rng: np.random.Generator) -> list[tuple]:
    rows = []
    q = rng.random(n_pairs)
    c = 10.0 ** rng.uniform(-6, 1, n_pairs)
    kl_inv_upper(q[:1000], c[:1000])  # warm-up
    best_cpu, best_wall = math.inf, math.inf
    for _ in range(3):
        t0, w0 = time.process_time(), time.perf_counter()
        kl_inv_upper(q, c)
        best_cpu = min(best_cpu, time.process_time() - t0)
        best_wall = min(best_wall, time.perf_counter() - w0)
    rate = n_pairs / best_cpu
    sub = rng.choice(n_pairs, n_brentq, replace=False)
    t0 = time.process_time()
    for i in sub:
        brentq_inv_upper(float(q[i]), float(c[i]))
    rate_brentq = n_brentq / (time.process_time() - t0)
    rows.append(
        (
            "kl_inv_upper, 1e6 pairs (vectorised)",
            f"{rate:.3g} /s",
            f"best of 3: {best_cpu:.3f} s CPU, {best_wall:.3f} s wall",
        )
    )
    rows.append(
        (f"scipy brentq per element ({n_brentq} timed)", f"{rate_brentq:.3g} /s", "CPU time")
    )
    rows.append(("ratio vectorised / brentq", f"{rate / rate_brentq:.0f}x", "same run"))

    # accuracy and soundness vs mpmath: random pairs plus the edge cases of the issue
    edge_q = [0.0, 1.0, 0.5, 1e-12, 1 - 1e-12, 5e-324, 1e-300, 1 - 2.0**-53]
    edge_c = [0.0, math.inf, 1e-15, 1e-12, 1.0, 1e3, 1e4]
    qs = [a for a in edge_q for _ in edge_c]
    cs = [b for _ in edge_q for b in edge_c]
    m = max(n_mp - len(qs), 0)
    qs += np.concatenate(
        [
            rng.random(m // 2),
            10.0 ** rng.uniform(-300, 0, m // 4),
            1 - 10.0 ** rng.uniform(-15, 0, m - m // 2 - m // 4),
        ]
    ).tolist()
    cs += (10.0 ** rng.uniform(-15, 3.5, m)).tolist()
    for name, fn, upper in (
        ("kl_inv_upper", kl_inv_upper, True),
        ("kl_inv_lower", kl_inv_lower, False),
    ):
        got = fn(np.array(qs), np.array(cs))
        worst_err, worst_violation, where = 0.0, 0.0, None
        for qi, ci, pi in zip(qs, cs, got.tolist(), strict=True):
            if ci == 0 or math.isinf(ci):
                ref = mp.mpf(qi) if ci == 0 else mp.mpf(1.0 if upper else 0.0)
            elif (upper and qi == 1) or (not upper and qi == 0):
                ref = mp.mpf(qi)
            else:
                ref = mp_kl_inv(qi, ci, upper)
            err = float(mp.mpf(pi) - ref)
            violation = -err if upper else err
            if abs(err) > worst_err:
                worst_err, where = abs(err), (qi, ci)
            worst_violation = max(worst_violation, violation)
        rows.append(
            (
                f"{name} vs mpmath ({len(qs)} pairs)",
                f"max |err| {worst_err:.2e}",
                f"max violation {max(worst_violation, 0.0):.1e} (at q, c = {where[0]:.3g}, {where[1]:.3g})",
            )
        )
    return rows


# ----------------------------------------------------------------------------- binomial


def bench_binomial(n_cases: int, rng: np.random.Generator) -> list[tuple]:
    rows = []
    n = np.unique(np.round(10.0 ** rng.uniform(0, 5, n_cases)).astype(int))[:n_cases]
    n = rng.choice(n, n_cases)
    k = np.minimum(np.round(rng.random(n_cases) ** 2 * n).astype(int), n)
    delta = 10.0 ** rng.uniform(-300, math.log10(0.5), n_cases)
    edge = [
        (0, 10**6, 1e-300),
        (3, 10**6, 1e-12),
        (999999, 10**6, 1e-300),
        (10, 20, 5e-12),
        (0, 1, 0.5),
    ]
    k = np.r_[k, [e[0] for e in edge]]
    n = np.r_[n, [e[1] for e in edge]]
    delta = np.r_[delta, [e[2] for e in edge]]
    t0 = time.process_time()
    up = binomial_tail_inv(k, n, delta)
    t_ours = (time.process_time() - t0) / k.size
    t0 = time.process_time()
    lo = binomial_tail_inv_lower(k, n, delta)
    t_ours_lo = (time.process_time() - t0) / k.size
    t0 = time.process_time()
    for kk, nn, dd in zip(k, n, delta, strict=True):
        if kk < nn:
            stats.beta.ppf(1 - dd, kk + 1, nn - kk)
    t_scipy = (time.process_time() - t0) / k.size
    rows.append(("binomial_tail_inv, per inversion", f"{t_ours * 1e3:.2f} ms", f"{k.size} cases"))
    rows.append(("binomial_tail_inv_lower, per inversion", f"{t_ours_lo * 1e3:.2f} ms", ""))
    rows.append(
        ("scipy beta.ppf (unverified), per call", f"{t_scipy * 1e3:.3f} ms", "baseline, CPU time")
    )
    scipy_bad = 0
    for name, vals, upper in (
        ("binomial_tail_inv", up, True),
        ("binomial_tail_inv_lower", lo, False),
    ):
        worst_err, worst_violation = 0.0, 0.0
        for kk, nn, dd, pp in zip(
            k.tolist(), n.tolist(), delta.tolist(), vals.tolist(), strict=True
        ):
            if (upper and kk == nn) or (not upper and kk == 0):
                continue
            if (upper and pp == 1.0) or (not upper and pp == 0.0):
                continue  # the edge: always sound; the exact value is beyond the last float
            ref = mp_tail_root(kk, nn, dd, pp, upper)
            err = float(mp.mpf(pp) - ref)
            worst_err = max(worst_err, abs(err))
            worst_violation = max(worst_violation, -err if upper else err)
            if upper:
                sp = stats.beta.ppf(1 - dd, kk + 1, nn - kk)
                scipy_bad += bool(sp < ref)
        rows.append(
            (
                f"{name} vs mpmath",
                f"max |err| {worst_err:.2e}",
                f"max violation {max(worst_violation, 0.0):.1e}",
            )
        )
    rows.append(
        ("scipy beta.ppf below the exact bound", f"{scipy_bad} of {k.size} cases", "(unsound)")
    )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller samples (a smoke run)")
    parser.add_argument("--seed", type=int, default=20261214)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    n_pairs = 10**6
    n_brentq, n_mp, n_binom = (2000, 200, 40) if args.quick else (20000, 2000, 300)
    rows = bench_kl(n_pairs, n_brentq, n_mp, rng) + bench_binomial(n_binom, rng)
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'value':<22}  note")
    print("-" * (width + 60))
    for name, value, note in rows:
        print(f"{name:<{width}}  {value:<22}  {note}")


if __name__ == "__main__":
    main()
