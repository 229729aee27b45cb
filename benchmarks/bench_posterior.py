"""Benchmark: exact (Gibbs-family search) vs REP (CVXPY + Clarabel) posterior optimisation.

Run:  python benchmarks/bench_posterior.py [--quick]

Per-policy mean costs are drawn from a continuous distribution (every policy has a distinct cost:
the worst case for the exact solver, which works on distinct cost levels), N = 1000, δ = 0.01,
uniform prior, kl objective. Prints time per solve and |bound_exact − bound_rep|, and the
speed-up of exact over REP measured in the same run.
"""

from __future__ import annotations

import argparse
import functools
import time

import numpy as np

from pac_certify import optimize_posterior


def timed(fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes (CI smoke run)")
    args = parser.parse_args()
    rep_sizes = [10, 100, 1000] if args.quick else [10, 100, 1000, 10_000]
    exact_sizes = rep_sizes + ([100_000] if args.quick else [100_000, 1_000_000])
    n_envs, delta = 1000, 0.01
    rng = np.random.default_rng(0)
    print(f"{'m':>9} {'exact [s]':>10} {'REP [s]':>9} {'speed-up':>9} {'|Δ bound|':>10} "
          f"{'bound':>8} {'evals':>6} {'REP solves':>10}")  # fmt: skip
    for m in exact_sizes:
        means = np.round(rng.beta(2, 6, size=m), 12)
        solve = functools.partial(optimize_posterior, means, n_envs=n_envs, delta=delta)
        t_exact, exact = timed(solve, 3 if m < 1e6 else 2)
        row = f"{m:>9} {t_exact:>10.4f}"
        if m in rep_sizes:
            t_rep, rep = timed(functools.partial(solve, solver="rep"), 1)
            diff = abs(exact.bound - rep.bound)
            solves = rep.solver_info["solves"]
            row += f" {t_rep:>9.3f} {t_rep / t_exact:>8.0f}x {diff:>10.2e}"
        else:
            row += f" {'-':>9} {'-':>9} {'-':>10}"
            solves = "-"
        row += f" {exact.bound:>8.5f} {exact.iterations:>6} {solves!s:>10}"
        print(row, flush=True)


if __name__ == "__main__":
    main()
