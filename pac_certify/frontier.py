"""Global minimisation of a PAC-Bayes bound along the (empirical cost, KL) Pareto frontier.

Every bound B(q) = F(Cq, KL(q‖q0)) used here is increasing in both arguments, so its minimisers
lie on the Pareto frontier K(e) = min{KL(q‖q0) : Cq ≤ e}. That frontier is convex and decreasing
in e, and its slope is −λ, where λ is the Gibbs temperature of q_λ ∝ q0·exp(−λC) (for the exact
solver) or the dual variable of the constraint Cq ≤ e (for the REP solver).

The search is a branch and bound over a frontier parameter t (λ for the exact solver). Between
two evaluated points a and b the frontier arc lies in the triangle spanned by a, b and the point X
where their tangents meet (above the tangents by convexity, below the chord). F is increasing, so
on the arc F ≥ its minimum over the two tangent segments [b, X] and [X, a]. All three PAC-Bayes
objectives are moreover *jointly concave* in (e, KL) (kl⁻¹(q, c) is the supremum of a linear
function over slices of the convex set {kl(q‖p) ≤ c}; the quadratic bound is linear plus a
geometric mean; McAllester's is linear plus a square root), so on a segment F is smallest at an
end: the arc's lower bound is min(F(a), F(b), F(X)), which is within O(width²) of the truth. For
an objective that is only increasing, the segments' lower-left corners are used instead. An arc is
split until every arc's lower bound is within ``atol`` of the best point found: the result is a
certified global minimum (to ``atol``); F need not be unimodal along the frontier.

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


def _tangent_meet(a: FrontierPoint, b: FrontierPoint) -> tuple[float, float]:
    """X = (e_x, k_x), where the tangents at a (larger e) and b (smaller e) meet.

    Falls back to the box corner (e_b, K_a), always below the arc, when the slopes do not
    increase from a to b (numerically flat arcs) or b's tangent is vertical.
    """
    de, dk = a.emp - b.emp, b.kl - a.kl  # both ≥ 0 along the frontier
    sa, sb = a.slope, b.slope
    if not (math.isfinite(sb) and sb > sa) or de <= 0.0:
        if math.isinf(sb) and math.isfinite(sa) and de > 0.0:
            return b.emp, min(a.kl + sa * de, b.kl)  # b's tangent is the vertical e = e_b
        return b.emp, a.kl
    # tangents K = K_b − s_b (e − e_b) and K = K_a − s_a (e − e_a), written relative to b so
    # that the small quantities are differences of nearby numbers taken once
    d = min(max((dk - sa * de) / (sb - sa), 0.0), de)
    return b.emp + d, min(max(b.kl - sb * d, a.kl), b.kl)


def minimize_on_frontier(
    evaluate: Callable[[Sequence[float]], list[FrontierPoint | None]],
    objective: Callable[[np.ndarray, np.ndarray], np.ndarray],
    initial: Sequence[FrontierPoint],
    split: Callable[[float, float, int], float],
    *,
    concave: bool = True,
    atol: float = 1e-10,
    max_evaluations: int = 400,
    max_attempts: int = 4,
) -> FrontierSearch:
    """Minimise ``objective(emp, kl)`` over the frontier by branch and bound on t.

    ``objective`` must be increasing in both arguments (and jointly concave when ``concave``).
    ``initial`` are evaluated points sorted by t that cover the whole frontier (their first and
    last element are its two ends). ``evaluate(ts)`` evaluates new points (a batch, so vectorised
    frontiers pay the objective's overhead once per round) and may return None for a point it
    could not compute (a failed solve). ``split(ta, tb, attempt)`` picks a parameter strictly
    inside (ta, tb) — a different one for each failed attempt — or returns ta when the arc is
    below resolution. Arcs that cannot be split are left as they are and make the search
    ``converged=False`` if their lower bound is not within ``atol``.
    """
    points = sorted(initial, key=lambda p: p.t)
    evaluations = 0
    attempts: dict[tuple[float, float], int] = {}  # arc -> failed splits so far
    while True:
        best = min(points, key=lambda p: p.value)
        if len(points) < 2:
            return FrontierSearch(best, evaluations, 0.0, True)
        lower = _arc_lower_bounds(points, objective, concave)
        open_arcs = np.flatnonzero(lower < best.value - atol)
        gap = max(float(best.value - lower.min()), 0.0)
        if open_arcs.size == 0:
            return FrontierSearch(best, evaluations, gap, True)
        if evaluations >= max_evaluations:
            return FrontierSearch(best, evaluations, gap, False)
        # split the most promising arcs first (a few per round keeps the bookkeeping cheap)
        jobs: list[tuple[tuple[float, float], float]] = []
        for k in open_arcs[np.argsort(lower[open_arcs])]:
            arc = (points[k].t, points[k + 1].t)
            tried = attempts.get(arc, 0)
            if tried >= max_attempts:
                continue
            t = split(*arc, tried)
            if arc[0] < t < arc[1]:
                jobs.append((arc, t))
            else:  # below resolution: nothing more to learn on this arc
                attempts[arc] = max_attempts
            if len(jobs) == 4:
                break
        if not jobs:  # every open arc is unsplittable or failed too often
            return FrontierSearch(best, evaluations, gap, gap <= atol)
        for (arc, _), new in zip(jobs, evaluate([t for _, t in jobs]), strict=True):
            if new is None:
                attempts[arc] = attempts.get(arc, 0) + 1
            else:
                bisect.insort(points, new, key=lambda p: p.t)
        evaluations += len(jobs)


def _arc_lower_bounds(
    points: Sequence[FrontierPoint],
    objective: Callable[[np.ndarray, np.ndarray], np.ndarray],
    concave: bool,
) -> np.ndarray:
    """A lower bound on the objective over each arc between consecutive points."""
    meets = np.array([_tangent_meet(a, b) for a, b in itertools.pairwise(points)])
    at_meet = objective(meets[:, 0], meets[:, 1])
    if concave:  # F on a tangent segment is smallest at one of its ends
        ends = np.array([p.value for p in points])
        return np.minimum(at_meet, np.minimum(ends[:-1], ends[1:]))
    # increasing only: lower-left corners of the two segments [b, X] and [X, a]
    e_b = np.array([p.emp for p in points[1:]])
    k_a = np.array([p.kl for p in points[:-1]])
    return np.minimum(objective(e_b, meets[:, 1]), objective(meets[:, 0], k_a))
