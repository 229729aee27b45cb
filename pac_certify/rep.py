"""The REP solver: relative entropy programs in CVXPY, solved with Clarabel (exponential cone).

The paper's eq. (11) (and the kl-objective version of Veer et al. 2020, §4.2) minimises a
PAC-Bayes bound over the simplex. With the epigraph trick on the empirical cost, for a fixed level
τ the inner problem is a relative entropy program (REP), convex:

    K(τ) = min_q KL(q‖q0)   s.t.   Cq ≤ τ,  Σ q = 1,  q ≥ 0,

and the bound is minimised over τ ∈ [min C, Cq0] by the certified frontier search of
``pac_certify.frontier`` (the frontier's slope −dK/dτ is the dual variable of Cq ≤ τ).
A solve that does not end with status ``optimal`` raises ``SolverError``: an inaccurate solve is
never turned into a certificate.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .frontier import FrontierPoint, FrontierSearch, minimize_on_frontier

__all__ = ["RelativeEntropyProgram", "SolverError", "solve_rep"]


class SolverError(RuntimeError):
    """A convex solver did not reach an optimal, accurate solution."""


class RelativeEntropyProgram:
    """The CVXPY model of K(τ) (built once; τ is a parameter, so re-solves skip compilation).

    KL(q‖q0) is written as Σ q_i·(−log q0_i) − Σ entr(q_i), which equals Σ q_i log(q_i/q0_i) on
    the simplex; with Clarabel it is markedly more robust than ``rel_entr(q, q0)`` when the
    posterior is far from the prior (τ near min C).
    """

    #: settings tried, in order, when Clarabel stops with a numerical failure
    FALLBACK_SETTINGS: tuple[dict[str, Any], ...] = (
        {},
        {"max_step_fraction": 0.9},
        {"equilibrate_enable": False},
        {"max_step_fraction": 0.8, "equilibrate_enable": False},
    )

    def __init__(self, means: np.ndarray, prior: np.ndarray) -> None:
        import cvxpy as cp  # imported here: the exact solver and the bound math never need it

        self._cp = cp
        self.q = cp.Variable(means.size, nonneg=True, name="q")
        self.tau = cp.Parameter(name="tau")
        self.cost_constraint = means @ self.q <= self.tau
        kl = -np.log(prior) @ self.q - cp.sum(cp.entr(self.q))  # = KL(q‖q0) when Σq = 1
        self.problem = cp.Problem(cp.Minimize(kl), [cp.sum(self.q) == 1, self.cost_constraint])

    def solve(
        self, tau: float, *, solver: str = "CLARABEL", **solver_options: Any
    ) -> tuple[np.ndarray, float, int]:
        """Solve at level τ; returns (q, dual of Cq ≤ τ, iterations). Raises SolverError.

        ``solver_options`` go to ``Problem.solve``; if the solve fails numerically, it is
        retried with each of ``FALLBACK_SETTINGS`` added. Only status ``optimal`` is accepted.
        """
        self.tau.value = float(tau)
        failures = []
        for extra in self.FALLBACK_SETTINGS:
            try:
                self.problem.solve(solver=solver, **{**solver_options, **extra})
            except self._cp.error.SolverError as exc:
                failures.append(f"{extra or 'defaults'}: {exc}")
                continue
            if self.problem.status == self._cp.OPTIMAL:
                break
            failures.append(f"{extra or 'defaults'}: status {self.problem.status!r}")
        else:
            raise SolverError(f"{solver} failed at tau={tau!r}: " + "; ".join(failures))
        q = np.clip(np.asarray(self.q.value, dtype=np.float64), 0.0, None)
        dual = float(self.cost_constraint.dual_value)
        stats = self.problem.solver_stats
        return q / q.sum(), max(dual, 0.0), int(stats.num_iters or 0)


@dataclass(frozen=True)
class REPSolution:
    q: np.ndarray
    tau: float
    search: FrontierSearch
    iterations: int
    solves: int
    info: Mapping[str, Any] = field(default_factory=dict)


def solve_rep(
    means: np.ndarray,
    prior: np.ndarray,
    objective: Callable[[np.ndarray, np.ndarray], np.ndarray],
    kl: Callable[[np.ndarray, np.ndarray], float],
    *,
    atol: float = 1e-8,
    max_solves: int = 200,
    solver_options: Mapping[str, Any] | None = None,
) -> REPSolution:
    """Minimise ``objective(Cq, KL(q‖q0))`` with a sequence of REPs (CVXPY + Clarabel).

    ``kl(q, q0)`` computes the KL of a returned q (the solver's objective value is not trusted).
    """
    options = dict(solver_options or {})
    support = np.flatnonzero(prior > 0.0)
    c, p0 = means[support], prior[support]
    c_min = float(c.min())
    e_prior = float(c @ p0)
    cheapest = c == c_min
    restricted = np.where(cheapest, p0, 0.0) / p0[cheapest].sum()
    cache: dict[float, np.ndarray] = {}
    counters = {"iterations": 0, "solves": 0}

    def full(q_support: np.ndarray) -> np.ndarray:
        q = np.zeros(means.size)
        q[support] = q_support
        return q

    def make_point(t: float, q: np.ndarray, slope: float) -> FrontierPoint:
        cache[t] = q
        emp = float(c @ q)
        div = kl(full(q), prior)
        value = float(objective(np.array([emp]), np.array([div]))[0])
        return FrontierPoint(t, emp, div, slope, value)

    if e_prior - c_min <= 0.0:  # all supported policies cost the same
        point = make_point(-e_prior, p0, 0.0)
        return REPSolution(full(p0), e_prior, FrontierSearch(point, 0, 0.0, True), 0, 0)

    program = RelativeEntropyProgram(c, p0)

    def solve_at(t: float) -> FrontierPoint:
        q, dual, iters = program.solve(-t, **options)
        counters["iterations"] += iters
        counters["solves"] += 1
        return make_point(t, q, dual)

    def split(ta: float, tb: float, attempt: int) -> float:
        # below ~1e-11 in τ the solver's own accuracy dominates: stop splitting
        if tb - ta < 1e-11:
            return ta
        return ta + (0.5, 0.3, 0.7, 0.15)[attempt % 4] * (tb - ta)

    failures: list[str] = []

    def try_solve(t: float) -> FrontierPoint | None:
        try:
            return solve_at(t)
        except SolverError as exc:  # the search routes around it; recorded in the result
            failures.append(str(exc))
            return None

    # t = −τ so that, as t grows, the empirical cost falls and KL rises (frontier convention)
    fractions = (0.9, 0.7, 0.5, 0.35, 0.2, 0.1, 0.05, 0.02, 0.005)
    grid = [try_solve(-(c_min + x * (e_prior - c_min))) for x in fractions]
    initial = [make_point(-e_prior, p0, 0.0), *(p for p in grid if p is not None)]
    initial.append(make_point(-c_min, restricted, math.inf))
    search = minimize_on_frontier(
        lambda ts: [try_solve(t) for t in ts],
        objective,
        initial,
        split,
        atol=atol,
        max_evaluations=max_solves,
    )
    best_t = search.best.t
    return REPSolution(
        full(cache[best_t]),
        -best_t,
        search,
        counters["iterations"],
        counters["solves"],
        {"failed_solves": len(failures), "first_failure": failures[0] if failures else None},
    )
