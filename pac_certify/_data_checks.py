"""Warnings a statistician would give before trusting a certificate made from a cost matrix.

None of these changes a number: the bound is valid whenever its assumptions hold. They flag
inputs that are probably not what the caller meant (a transposed matrix, rewards given as costs,
the same environment counted twice) or a sample too small to certify anything useful.
"""

from __future__ import annotations

import math

import numpy as np

from . import bounds
from .costs import CostMatrix

__all__ = ["SMALL_N", "data_warnings"]

SMALL_N = 30  # fewer real environments than this: "very small", the bound floor is stated
TRANSPOSED_RATIO = 2  # m ≥ this × N: the matrix is probably transposed
REWARD_LEVEL, REWARD_SHARE = 0.9, 0.5  # more than half of the costs ≥ 0.9: rewards?


def best_possible_bound(n_envs: int, delta: float, *, m: int, xi: str = "2sqrtn") -> float:
    """The smallest B any cost matrix with N = ``n_envs`` columns could be certified with.

    Zero empirical cost everywhere: the exact test-set bound 1 − δ^{1/N} for one policy, the
    PAC-Bayes-kl bound kl⁻¹(0, log(ξ/δ)/N) at q = q0 (KL = 0) for several.
    """
    if m == 1:
        return float(bounds.binomial_tail_inv(0, n_envs, delta))
    return float(bounds.pac_bayes_kl(0.0, 0.0, n_envs, delta, xi=xi))


def _duplicate_columns(costs: np.ndarray) -> tuple[int, tuple[int, int] | None]:
    """(number of columns that repeat an earlier one, one such (earlier, later) pair).

    Only columns with at least three distinct costs are compared: for those an exact repeat
    by chance is implausible, whereas two i.i.d. environments often give the same 0/1 pattern.
    """
    ordered = np.sort(costs, axis=0)
    graded = 1 + np.count_nonzero(np.diff(ordered, axis=0), axis=0) >= 3
    seen: dict[bytes, int] = {}
    repeats, example = 0, None
    for j in np.flatnonzero(graded):
        key = np.ascontiguousarray(costs[:, j]).tobytes()
        if key in seen:
            repeats += 1
            example = example or (seen[key], int(j))
        else:
            seen[key] = int(j)
    return repeats, example


def data_warnings(matrix: CostMatrix, *, delta: float, xi: str = "2sqrtn") -> list[str]:
    """Plain-words warnings about the cost matrix itself (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from pac_certify.costs import as_cost_matrix
    >>> from pac_certify._data_checks import data_warnings
    >>> warnings = data_warnings(as_cost_matrix(np.zeros((400, 12))), delta=0.01)
    >>> [w.split(":")[0] for w in warnings]
    ['400 policies but only N = 12 environments', 'only N = 12 real environments']
    """
    costs = np.asarray(matrix.costs)
    m, n = matrix.m, matrix.n_envs
    out: list[str] = []
    if m > 1 and m >= TRANSPOSED_RATIO * n:
        out.append(
            f"{m} policies but only N = {n} environments: is the matrix transposed? Rows must "
            "be policies and columns environments (pass orient='envs', CLI --orient envs, "
            "when the rows are environments)"
        )
    if n < SMALL_N:
        floor = math.floor(best_possible_bound(n, delta, m=m, xi=xi) * 1000) / 1000
        out.append(
            f"only N = {n} real environments: even with no failure at all nothing could be "
            f"certified below B = {floor:g} at δ = {delta:g}; the certificate is weak "
            "(about 100 or more environments are needed for a useful bound)"
        )
    high = float(np.mean(costs >= REWARD_LEVEL))
    if high > REWARD_SHARE:
        out.append(
            f"{high:.0%} of the costs are ≥ {REWARD_LEVEL:g}: if these numbers are rewards or "
            "successes (higher is better), certify 1 − value instead; B bounds a cost "
            "(lower is better)"
        )
    repeats, example = _duplicate_columns(costs)
    if repeats:
        a, b = example  # type: ignore[misc]
        out.append(
            f"{repeats} environment(s) have exactly the same costs as another for every policy "
            f"(e.g. {matrix.env_names[a]!r} and {matrix.env_names[b]!r}): if the same "
            "environment was evaluated twice, the environments are not independent draws and "
            "the bound is optimistic"
        )
    names = matrix.env_names
    if len(set(names)) < n:
        counts: dict[str, int] = {}
        for name in names:
            counts[name] = counts.get(name, 0) + 1
        dup = [k for k, c in counts.items() if c > 1]
        out.append(
            f"{n - len(counts)} environment name(s) repeat (e.g. {dup[0]!r} "
            f"{counts[dup[0]]} times): if these are the same environment, they are not "
            "independent draws and the bound is optimistic"
        )
    return out
