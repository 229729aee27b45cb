"""Global minimisation of a PAC-Bayes bound along the (empirical cost, KL) Pareto frontier.

Every bound B(q) = F(Cq, KL(q‖q0)) used here is increasing in both arguments, so its minimisers
lie on the Pareto frontier K(e) = min{KL(q‖q0) : Cq ≤ e}. That frontier is convex and decreasing
in e, and its slope is −λ, where λ is the Gibbs temperature of q_λ ∝ q0·exp(−λC) (for the exact
solver) or the dual variable of the constraint Cq ≤ e (for the REP solver).

The search below is a branch and bound over a frontier parameter t (λ for the exact solver):
between two evaluated points a, b the frontier lies above both tangent lines, which gives a
lower bound on F over the whole arc; an arc is split until every arc's lower bound is within
``atol`` of the best point found. The result is therefore a certified global minimum (to
``atol``), not merely a local one — F need not be unimodal along the frontier.

Convention: as t increases, the empirical cost e(t) decreases and KL(t) increases.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["FrontierPoint", "FrontierSearch", "minimize_on_frontier"]


@dataclass(frozen=True)
class FrontierPoint:
    """One point of the frontier: parameter t, empirical cost e, KL, slope s = −dK/de ≥ 0."""

    t: float
    emp: float
    kl: float
    slope: float
    value: float


@dataclass(frozen=True)
class FrontierSearch:
    """Result of ``minimize_on_frontier``."""

    best: FrontierPoint
    evaluations: int
    #: best.value minus the smallest lower bound of any remaining arc (≤ atol when converged)
    gap: float
    converged: bool


def _arc_lower_bound(a: FrontierPoint, b: FrontierPoint) -> tuple[float, float, float, float]:
    """Corners of the region that contains the frontier arc between a (larger e) and b.

    Returns (e1, k1, e2, k2): F on the arc is ≥ min(F(e1, k1), F(e2, k2)).
    """
    e_lo, e_hi = b.emp, a.emp
    k_lo, k_hi = a.kl, b.kl
    sa, sb = a.slope, b.slope
    if not (math.isfinite(sb) and sb > sa) or e_hi <= e_lo:
        return e_lo, k_lo, e_lo, k_lo  # box corner only
    # intersection of the tangent lines K = K_a − s_a (e − e_a) and K = K_b − s_b (e − e_b)
    e_x = (b.kl - a.kl + sb * b.emp - sa * a.emp) / (sb - sa)
    e_x = min(max(e_x, e_lo), e_hi)
    k_x = min(max(a.kl - sa * (e_x - a.emp), k_lo), k_hi)
    return e_lo, k_x, e_x, k_lo


def minimize_on_frontier(
    point: Callable[[float], FrontierPoint],
    objective: Callable[[np.ndarray, np.ndarray], np.ndarray],
    initial: Sequence[FrontierPoint],
    split: Callable[[float, float], float],
    *,
    atol: float = 1e-10,
    max_evaluations: int = 400,
) -> FrontierSearch:
    """Minimise ``objective(emp, kl)`` over the frontier by branch and bound on t.

    ``initial`` are evaluated points sorted by t that cover the whole frontier (their first and
    last element are its two ends); ``point(t)`` evaluates a new point; ``split(ta, tb)`` picks a
    parameter strictly inside (ta, tb) (or returns ta/tb when the arc cannot be split further).
    """
    points = sorted(initial, key=lambda p: p.t)
    ts = [p.t for p in points]
    evaluations = 0
    while True:
        best = min(points, key=lambda p: p.value)
        arcs = [_arc_lower_bound(a, b) for a, b in itertools.pairwise(points)]
        if not arcs:
            return FrontierSearch(best, evaluations, 0.0, True)
        corners = np.array(arcs, dtype=np.float64)
        lower = np.minimum(
            objective(corners[:, 0], corners[:, 1]), objective(corners[:, 2], corners[:, 3])
        )
        open_arcs = np.flatnonzero(lower < best.value - atol)
        gap = float(best.value - lower.min())
        if open_arcs.size == 0:
            return FrontierSearch(best, evaluations, max(gap, 0.0), True)
        if evaluations >= max_evaluations:
            return FrontierSearch(best, evaluations, gap, False)
        progressed = False
        # split the most promising arcs first (a few per round keeps the loop vectorised)
        chosen = open_arcs[np.argsort(lower[open_arcs])][:4]
        for a, b in [(points[k], points[k + 1]) for k in chosen]:
            t = split(a.t, b.t)
            if not (a.t < t < b.t) or t in ts:
                continue
            j = bisect.bisect(ts, t)
            ts.insert(j, t)
            points.insert(j, point(t))
            evaluations += 1
            progressed = True
        if not progressed:  # arcs too narrow to split in floating point: accept
            return FrontierSearch(best, evaluations, max(gap, 0.0), gap <= atol)
