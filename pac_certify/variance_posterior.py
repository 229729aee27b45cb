"""Posterior optimisation for the split-kl and un-expected Bernstein bound families.

Given the per-policy statistics of the m×N cost matrix and the prior q0, find the q over the m
policies with the smallest bound of :mod:`pac_certify.variance_bounds`:

- **un-expected Bernstein — exact.** For one learning rate η the bound
  Ĉ(q) + a_η·V̂(q) + (KL(q‖q0) + ln(|G|/δ))/(ηN) is linear in q plus KL/(ηN), minimised over the
  simplex by the Gibbs posterior q_η ∝ q0·exp(−ηN·(Ĉ_i + a_η·V̂_i)), with minimum
  −ln Σ_i q0_i e^{−ηN(Ĉ_i + a_η V̂_i)}/(ηN) + ln(|G|/δ)/(ηN) (Donsker–Varadhan). The bound is the
  minimum over the finite grid G, and min_q min_η = min_η min_q: the best of the |G| Gibbs
  posteriors is the global minimiser. The reported gap compares its (sound) bound with the
  smallest of those closed-form minima.
- **split-kl — exact for K = 1, a local search otherwise.** With one part the bound is a function
  of (Ĉ_1(q), KL) increasing in both and jointly concave, so the certified frontier search of
  :mod:`pac_certify.gibbs` is exact. With K ≥ 2 parts it depends on K linear statistics of q
  through the concave kl⁻¹ and is not convex in q; no frontier argument holds. Its minimisers
  lie in the K-parameter family q_λ ∝ q0·exp(−Σ_j λ_j Ĉ_ij) (each minimises KL at its part
  means), and a stationary point satisfies λ_j = N·α_j·∂_e kl⁻¹(Ĉ_j, t) / Σ_k α_k·∂_t kl⁻¹(Ĉ_k, t).
  The search starts from the best Gibbs posterior in the mean cost (a 1-D search: the family of
  the PAC-Bayes-kl optimum) and iterates that condition with a line search per step. Its status
  says "local" — the result is a sound bound at a good q, not a certified global minimum.

Whatever the search did, the reported bound is the family's bound *evaluated soundly at the
returned q* from upper bounds on its statistics (``split_kl_at``, ``bernstein_at``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from . import _kl
from ._bound_base import BoundResult, log_xi_up
from ._sums import mean_upper
from ._validate import as_scalar, check_choice, check_delta, check_probability_vector
from .bounds import XI_CHOICES, kl_categorical
from .costs import as_cost_matrix
from .errors import InvalidInputError
from .posterior import certified_emp_cost, mean_cost_bounds
from .variance_bounds import (
    check_cost_grid,
    pac_bayes_split_kl,
    split_kl_bound,
    split_kl_parts,
    unexpected_bernstein_bound,
    unexpected_bernstein_etas,
)

__all__ = [
    "CostStatistics",
    "FamilyPosterior",
    "bernstein_at",
    "optimize_bernstein",
    "optimize_split_kl",
    "split_kl_at",
]

_PARTS_CHUNK = 1 << 22  # entries of the (rows × N × K) parts array built at once
_MAX_ITERATIONS = 60


@dataclass(frozen=True)
class CostStatistics:
    """Upper bounds on the per-policy statistics of an m×N cost matrix that the bounds use.

    ``means_upper`` Ĉ_i and ``second_upper`` (1/N)·Σ_j C_ij² (m,), and with a cost ``grid``
    the means of the K parts of the costs on it, ``parts_upper`` (m, K)
    (:func:`~pac_certify.variance_bounds.split_kl_parts`).
    """

    n_envs: int
    means_upper: np.ndarray
    second_upper: np.ndarray
    grid: np.ndarray | None = None
    parts_upper: np.ndarray | None = None

    @property
    def m(self) -> int:
        return int(self.means_upper.size)

    @classmethod
    def from_costs(cls, costs: object, *, grid: object = None) -> CostStatistics:
        """The statistics of a cost matrix (``grid``: the cost grid for split-kl, optional)."""
        matrix = as_cost_matrix(costs)
        c = np.asarray(matrix.costs, dtype=np.float64)
        _, means_upper, n = mean_cost_bounds(matrix)
        squares = c * c  # exact for 0 and 1; otherwise rounded to nearest: move up one ulp
        squares = np.where((c == 0.0) | (c == 1.0), squares, np.nextafter(squares, np.inf))
        second = np.minimum(mean_upper(squares, axis=1), 1.0)
        if grid is None:
            return cls(n, means_upper, second)
        b = check_cost_grid(grid)
        rows = max(1, _PARTS_CHUNK // (n * (b.size - 1)))
        parts = np.concatenate(
            [
                mean_upper(split_kl_parts(c[i : i + rows], b), axis=1)
                for i in range(0, matrix.m, rows)
            ]
        )
        return cls(n, means_upper, second, b, np.minimum(parts, 1.0))


@dataclass(frozen=True)
class FamilyPosterior:
    """The posterior one bound family chose and its bound, evaluated soundly at that q."""

    family: str
    q: np.ndarray
    result: BoundResult
    emp_cost: float
    kl: float
    solver: str
    status: str
    iterations: int
    time_s: float
    optimality_gap: float | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "info", MappingProxyType(dict(self.info)))

    @property
    def bound(self) -> float:
        return self.result.value

    def solver_record(self) -> dict[str, Any]:
        """The certificate's ``solver`` entry (no wall-clock time: certificates reproduce)."""
        return {
            "name": self.solver,
            "status": self.status,
            "iterations": self.iterations,
            "optimality_gap": self.optimality_gap,
            "temperature": None,
            "info": {"family": self.family, **self.info},
        }


# ----------------------------------------------------------------------------- evaluation at q


def _normalised(q: object, m: int) -> np.ndarray:
    arr = np.clip(np.asarray(q, dtype=np.float64), 0.0, None)
    if arr.shape != (m,) or not arr.sum() > 0.0:
        raise InvalidInputError(f"q must be a non-negative vector of {m} weights, got {arr.shape}")
    arr = arr / float(np.sum(arr))
    arr.setflags(write=False)
    return arr


def split_kl_at(
    q: object, prior: np.ndarray, stats: CostStatistics, delta: float, *, xi: str = "2sqrtn"
) -> BoundResult:
    """The split-kl bound certified by the posterior q (upper bounds on its part means, KL)."""
    if stats.parts_upper is None or stats.grid is None:
        raise InvalidInputError("split-kl needs the cost grid: CostStatistics.from_costs(grid=…)")
    qa = _normalised(q, stats.m)
    parts = certified_emp_cost(qa, stats.parts_upper)
    kl = float(kl_categorical(qa, prior))
    return split_kl_bound(parts, kl, stats.n_envs, delta, grid=stats.grid, xi=xi)


def bernstein_at(q: object, prior: np.ndarray, stats: CostStatistics, delta: float) -> BoundResult:
    """The un-expected Bernstein bound certified by q (upper bounds on Ĉ(q), V̂(q), KL)."""
    qa = _normalised(q, stats.m)
    emp = certified_emp_cost(qa, stats.means_upper)
    second = certified_emp_cost(qa, stats.second_upper)
    kl = float(kl_categorical(qa, prior))
    return unexpected_bernstein_bound(emp, second, kl, stats.n_envs, delta)


def _prior(prior: object, m: int) -> np.ndarray:
    if prior is None:
        return np.full(m, 1.0 / m)
    return check_probability_vector(prior, "prior", length=m)


def _gibbs(log_q0: np.ndarray, energy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of q ∝ q0·exp(−energy) (stable softmax) and their KL(q‖q0) (float estimates)."""
    w = log_q0 - energy
    w = w - w.max(axis=-1, keepdims=True)
    q = np.exp(w)
    z = q.sum(axis=-1, keepdims=True)
    q = q / z
    log_ratio = w - np.log(z) - log_q0  # log(q/q0)
    kl = np.sum(np.where(q > 0.0, q * log_ratio, 0.0), axis=-1)
    return q, np.maximum(kl, 0.0)


def _full(q_support: np.ndarray, support: np.ndarray, m: int) -> np.ndarray:
    q = np.zeros(m)
    q[support] = q_support
    return q


# ---------------------------------------------------------------- un-expected Bernstein


def optimize_bernstein(
    stats: CostStatistics, *, prior: object = None, delta: float
) -> FamilyPosterior:
    """The posterior with the smallest PAC-Bayes-Unexpected-Bernstein bound (exact, see module)."""
    delta = as_scalar(check_delta(delta), "delta")
    q0 = _prior(prior, stats.m)
    start = time.perf_counter()
    support = np.flatnonzero(q0 > 0.0)
    log_q0 = np.log(q0[support])
    n = stats.n_envs
    etas = unexpected_bernstein_etas(n, delta)
    log_term = math.log(etas.size / delta)
    best: BoundResult | None = None
    best_q = q0
    lowest = math.inf
    for eta in etas.tolist():
        slope = (-eta - math.log1p(-eta)) / eta  # ψ(−η)/η, b = 1
        energy = eta * n * (stats.means_upper[support] + slope * stats.second_upper[support])
        q_support, _ = _gibbs(log_q0, energy)
        shift = float(energy.min())  # Donsker–Varadhan: min_q B_η = −ln E_q0[e^{−λ d}]/λ + …
        log_z = math.log(float(np.sum(np.exp(log_q0 - (energy - shift)))))
        lowest = min(lowest, ((shift - log_z) + log_term) / (eta * n))
        q = _full(q_support, support, stats.m)
        result = bernstein_at(q, q0, stats, delta)
        if best is None or result.value < best.value:
            best, best_q = result, q
    assert best is not None  # the grid has at least one point
    gap = max(best.value - lowest, 0.0) if best.value < 1.0 else 0.0
    return FamilyPosterior(
        family="bernstein",
        q=_normalised(best_q, stats.m),
        result=best,
        emp_cost=float(best.inputs["emp"]),
        kl=float(best.inputs["kl"]),
        solver="exact (Gibbs posterior per learning rate)",
        status="optimal" if gap <= 1e-9 else "not certified optimal",
        iterations=int(etas.size),
        time_s=time.perf_counter() - start,
        optimality_gap=float(gap),
        info={"eta": float(best.details["eta"]), "grid_size": int(etas.size)},
    )


# ----------------------------------------------------------------------------- split-kl


@dataclass
class _SplitProblem:
    """The split-kl objective on the prior's support, in float (for the search only)."""

    parts: np.ndarray  # (s, K) part means of the supported policies
    alpha: np.ndarray  # (K,) grid steps
    base: float  # b_0
    log_q0: np.ndarray
    n: int
    log_term: float  # ln(K·ξ/δ)

    def evaluate(self, lams: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bound values, q rows and (e, t, p) pieces at a batch of λ vectors (B, K)."""
        q, kl = _gibbs(self.log_q0, lams @ self.parts.T)
        e = np.clip(q @ self.parts, 0.0, 1.0)
        t = (kl + self.log_term) / self.n
        p = _kl.kl_inv(e.reshape(-1), np.repeat(t, e.shape[1]), True).reshape(e.shape)
        return self.base + p @ self.alpha, q, np.stack([e, np.broadcast_to(t[:, None], e.shape), p])

    def stationary_lambda(self, pieces: np.ndarray) -> np.ndarray | None:
        """λ_j = N·α_j·∂_e kl⁻¹ / Σ_k α_k·∂_t kl⁻¹ at one point (None: every part is vacuous)."""
        e, _, p = pieces
        live = (p < 1.0) & (p > e)
        if not live.any():
            return None
        with np.errstate(divide="ignore", invalid="ignore"):
            d_t = np.where(live, p * (1.0 - p) / (p - e), 0.0)  # 1 / ∂kl/∂p
            ratio = np.log(p * (1.0 - e)) - np.log(np.maximum(e, 1e-300) * (1.0 - p))
            d_e = np.where(live, ratio * d_t, 0.0)  # −(∂kl/∂e)/(∂kl/∂p)
        g_t = float(self.alpha @ d_t)
        if not g_t > 0.0:
            return None
        return np.minimum(self.n * self.alpha * d_e / g_t, 1e6 * self.n)


def _split_problem(
    stats: CostStatistics, support: np.ndarray, log_q0: np.ndarray, delta: float, xi: str
) -> _SplitProblem:
    assert stats.parts_upper is not None
    assert stats.grid is not None
    k = stats.grid.size - 1
    log_xi = float(log_xi_up(np.array(stats.n_envs), xi))
    return _SplitProblem(
        parts=stats.parts_upper[support],
        alpha=np.diff(stats.grid),
        base=float(stats.grid[0]),
        log_q0=log_q0,
        n=stats.n_envs,
        log_term=math.log(k) + log_xi + math.log(1.0 / delta),
    )


def _search_split(problem: _SplitProblem) -> tuple[np.ndarray, int, bool]:
    """λ of the best point found: 1-D search along λ = s·α, then the stationarity iteration."""
    evaluations = 0

    def batch(lams: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nonlocal evaluations
        evaluations += len(lams)
        values, _, pieces = problem.evaluate(lams)
        return values, pieces

    # 1-D: the Gibbs posteriors in the mean cost (the PAC-Bayes-kl optimum's family)
    scales = np.concatenate([[0.0], np.geomspace(1e-3, 1e3, 61) * problem.n])
    values, _ = batch(scales[:, None] * problem.alpha)
    i = int(np.argmin(values))
    lo, hi = scales[max(i - 1, 0)], scales[min(i + 1, scales.size - 1)]
    scales = np.linspace(lo, hi, 33)
    values, _ = batch(scales[:, None] * problem.alpha)
    lam = scales[int(np.argmin(values))] * problem.alpha
    values, pieces = batch(lam[None, :])
    best_value, pieces = values[0], pieces[:, 0]
    converged = False
    for _ in range(_MAX_ITERATIONS):
        target = problem.stationary_lambda(pieces)
        if target is None:
            converged = True
            break
        step = target - lam
        if np.linalg.norm(step) <= 1e-9 * max(np.linalg.norm(lam), 1.0):
            converged = True
            break
        # line search on λ + s·(target − λ): a coarse grid, then a finer one around its best
        steps = np.linspace(0.0, 1.5, 16)
        values, _ = batch(lam + steps[:, None] * step)
        j = int(np.argmin(values))
        fine = np.linspace(steps[max(j - 1, 0)], steps[min(j + 1, steps.size - 1)], 21)
        values, all_pieces = batch(lam + fine[:, None] * step)
        j = int(np.argmin(values))
        if not values[j] < best_value - 1e-15 * best_value:
            converged = True  # no descent along the stationarity direction: a local minimum
            break
        lam, best_value, pieces = lam + fine[j] * step, values[j], all_pieces[:, j]
    return lam, evaluations, converged


def optimize_split_kl(
    stats: CostStatistics,
    *,
    prior: object = None,
    delta: float,
    xi: str = "2sqrtn",
    candidates: Sequence[np.ndarray] = (),
) -> FamilyPosterior:
    """The posterior with the smallest PAC-Bayes-split-kl bound on ``stats.grid`` (see module).

    ``candidates`` (e.g. the PAC-Bayes-kl optimum) are evaluated as well; the best q wins.
    """
    from .gibbs import solve_exact

    delta = as_scalar(check_delta(delta), "delta")
    xi = check_choice(xi, "xi", XI_CHOICES)
    if stats.parts_upper is None or stats.grid is None:
        raise InvalidInputError("split-kl needs the cost grid: CostStatistics.from_costs(grid=…)")
    q0 = _prior(prior, stats.m)
    start = time.perf_counter()
    support = np.flatnonzero(q0 > 0.0)
    k = stats.grid.size - 1
    if k == 1:  # one part: a function of (Ĉ_1(q), KL), increasing and concave — exact
        grid = stats.grid

        def objective(e: np.ndarray, kl: np.ndarray) -> np.ndarray:
            parts = np.clip(np.asarray(e, dtype=np.float64), 0.0, 1.0)[..., None]
            return np.asarray(pac_bayes_split_kl(parts, kl, stats.n_envs, delta, grid=grid, xi=xi))

        exact = solve_exact(stats.parts_upper[:, 0], q0, objective)
        q, iterations = exact.q, exact.search.evaluations
        converged, solver = exact.search.converged, "exact (Gibbs frontier, one part)"
        status = "optimal" if converged else "not certified optimal"
        gap: float | None = exact.search.gap
    else:
        problem = _split_problem(stats, support, np.log(q0[support]), delta, xi)
        lam, iterations, converged = _search_split(problem)
        q = _full(problem.evaluate(lam[None, :])[1][0], support, stats.m)
        solver = "local search (Gibbs start + stationarity iteration)"
        status = (
            "local: stationary point (split-kl is not convex in q)"
            if converged
            else "local: stopped at the iteration limit"
        )
        gap = None
    best_q, best = q, split_kl_at(q, q0, stats, delta, xi=xi)
    for candidate in candidates:
        result = split_kl_at(candidate, q0, stats, delta, xi=xi)
        if result.value < best.value:
            best_q, best = candidate, result
    return FamilyPosterior(
        family="split-kl",
        q=_normalised(best_q, stats.m),
        result=best,
        emp_cost=float(certified_emp_cost(_normalised(best_q, stats.m), stats.means_upper)),
        kl=float(best.inputs["kl"]),
        solver=solver,
        status=status,
        iterations=int(iterations),
        time_s=time.perf_counter() - start,
        optimality_gap=gap,
        info={"n_parts": k, "converged": bool(converged)},
    )
