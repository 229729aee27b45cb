"""Posterior optimisation: the q over m prior policies with the smallest PAC-Bayes bound.

This is the paper's Alg. 1, line 7 (eq. (11)): given the m×N cost matrix C of the prior policies
on N real environments and the prior q0 (fixed before the real environments were seen),

    q* = argmin_q  B(Cq, KL(q‖q0); N, δ)     over the probability simplex,

where B is the PAC-Bayes-kl bound (``objective="kl"``, Maurer/Seeger), the paper's quadratic bound
(``"quadratic"``, eq. (3)-(4)) or McAllester's (``"mcallester"``). Two solvers:

- ``"exact"`` (default): certified global search over the Gibbs family q_λ ∝ q0·exp(−λC), which
  contains every minimiser (``pac_certify.gibbs``);
- ``"rep"``: relative entropy programs in CVXPY solved with Clarabel (``pac_certify.rep``).

Whatever the solver returns, the reported numbers are recomputed from the returned q with
``pac_certify.bounds``, with the empirical cost and the KL rounded *up*, so the reported bound can
never be lower than what q certifies. Guarantee (for the minimiser or any other q): with
probability ≥ 1 − δ over the i.i.d. draw of the N environments, the expected cost on a new
environment of a policy drawn from q is at most ``bound`` — simultaneously for all q, which is
what makes optimising q on the same data legitimate.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from . import bounds
from ._sums import sum_with_error
from ._validate import (
    as_scalar,
    check_choice,
    check_delta,
    check_in_unit_interval,
    check_positive,
    check_positive_int,
    check_probability_vector,
)
from .costs import CostMatrix, as_cost_matrix
from .errors import InvalidInputError

__all__ = [
    "OBJECTIVES",
    "SOLVERS",
    "PosteriorResult",
    "certified_emp_cost",
    "mean_cost_bounds",
    "optimize_posterior",
    "posterior_at",
]

OBJECTIVES = ("kl", "quadratic", "mcallester")
EXACT_OPTIONS = ("atol", "max_evaluations")  # solve_exact's tuning knobs (solver_options)
SOLVERS = ("exact", "rep")
XI_CHOICES = ("2sqrtn", "maurer")

_BOUND_FUNCTIONS = {
    "kl": bounds.pac_bayes_kl,
    "quadratic": bounds.pac_bayes_quadratic,
    "mcallester": bounds.pac_bayes_mcallester,
}
_U = 2.0**-53  # unit roundoff of float64


@dataclass(frozen=True)
class PosteriorResult:
    """The optimised posterior and everything it certifies.

    ``bound`` is the ``objective``'s bound at ``q``; ``bounds`` holds every kind at the same q and
    δ (they all follow from one PAC-Bayes inequality, so the smallest — always ``kl`` — is valid).
    ``emp_cost`` and ``kl`` are upper bounds on Cq and KL(q‖q0) (rounded up from exact sums).
    """

    q: np.ndarray
    bound: float
    objective: str
    emp_cost: float
    kl: float
    n_envs: int
    delta: float
    xi: str
    bounds: Mapping[str, float]
    solver: str
    status: str
    iterations: int
    time_s: float
    temperature: float | None = None
    optimality_gap: float = 0.0
    solver_info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def m(self) -> int:
        return int(self.q.size)

    @property
    def effective_policies(self) -> float:
        """1 / Σ q_i² — how many policies the posterior effectively spreads over."""
        return float(1.0 / np.dot(self.q, self.q))

    @property
    def vacuous(self) -> bool:
        return self.bound >= 1.0

    def bound_result(self, kind: str | None = None) -> bounds.BoundResult:
        """The bound of ``kind`` (default: the objective) at q as a ``bounds.BoundResult``."""
        kind = check_choice(kind or self.objective, "kind", OBJECTIVES)
        return bounds.pac_bayes_bound(
            self.emp_cost, self.kl, self.n_envs, self.delta, kind=kind, xi=self.xi
        )

    def top_policies(self, k: int = 5) -> list[tuple[int, float]]:
        """The k policies with the largest posterior weight, as (index, weight)."""
        order = np.argsort(-self.q, kind="stable")[:k]
        return [(int(i), float(self.q[i])) for i in order if self.q[i] > 0.0]


def _ndim(costs: object) -> int:
    try:
        return int(np.ndim(costs))
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise InvalidInputError(
            "costs must be an m×N matrix (rows of equal length) or a vector of m mean costs"
        ) from exc


def _checked_solver_options(options: object, solver: str) -> dict[str, Any]:
    """``solver_options`` by name: the exact search's two, or Clarabel's settings (``rep``)."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise InvalidInputError(f"solver_options must be a mapping, got {type(options).__name__}")
    if solver == "exact":
        known: tuple[str, ...] = EXACT_OPTIONS
    else:
        import clarabel

        settings = clarabel.DefaultSettings()
        known = tuple(k for k in dir(settings) if not k.startswith("_") and k != "default")
    unknown = [k for k in options if k not in known]
    if unknown:
        listed = ", ".join(known) if solver == "exact" else "the fields of clarabel.DefaultSettings"
        raise InvalidInputError(
            f"solver_options: {unknown[0]!r} is not an option of solver {solver!r} "
            f"(known: {listed})"
        )
    out = dict(options)
    if "atol" in out and solver == "exact":
        out["atol"] = as_scalar(check_positive(out["atol"], "solver_options['atol']"), "atol")
    if "max_evaluations" in out and solver == "exact":
        name = "solver_options['max_evaluations']"
        out["max_evaluations"] = int(
            as_scalar(check_positive_int(out["max_evaluations"], name), name)
        )
    return out


def _as_means(
    costs: object, n_envs: object
) -> tuple[np.ndarray, np.ndarray, int, CostMatrix | None]:
    """Per-policy mean costs (nearest) and their certified upper bounds, plus N."""
    if isinstance(costs, CostMatrix) or _ndim(costs) == 2:
        matrix = as_cost_matrix(costs)
        n = matrix.n_envs
        if (
            n_envs is not None
            and int(as_scalar(check_positive_int(n_envs, "n_envs"), "n_envs")) != n
        ):
            raise InvalidInputError(
                f"n_envs={n_envs!r} disagrees with the cost matrix's {n} columns"
            )
        sums = np.sum(matrix.costs, axis=1)
        # Σ of N floats in [0, 1]: exact for 0/1 costs, else |error| ≤ γ_N · Σ (Higham, Thm 4.2)
        rel = 0.0 if matrix.binary else 1.01 * n * _U
        sums_up = np.nextafter(sums * (1.0 + rel), np.inf) if rel else sums
        # a correctly rounded quotient moved up one ulp is ≥ the exact quotient
        return sums / n, np.nextafter(sums_up / n, np.inf), n, matrix
    if np.ndim(costs) != 1:
        raise InvalidInputError(
            f"costs must be an m×N matrix or a vector of m mean costs, got shape {np.shape(costs)}"
        )
    if n_envs is None:
        raise InvalidInputError(
            "costs is a vector of per-policy mean costs: pass n_envs (the number of "
            "environments each mean was computed on), or pass the m×N matrix"
        )
    means = check_in_unit_interval(costs, "costs")
    return means, means, int(as_scalar(check_positive_int(n_envs, "n_envs"), "n_envs")), None


def certified_emp_cost(q: np.ndarray, means_upper: np.ndarray) -> float | np.ndarray:
    """An upper bound on Σ q_i·C_i / Σ q_i from per-policy upper means (rounded up).

    ``means_upper`` is a vector (m,) → a float, or an (m, K) matrix of K statistics per policy
    (e.g. the split-kl parts) → an array of K upper bounds.
    """
    products = q * means_upper if means_upper.ndim == 1 else (q[:, None] * means_upper).T
    total, total_err = sum_with_error(products)  # each product within a relative u
    mass, mass_err = sum_with_error(q)
    upper_total = (total + total_err) * (1.0 + 2 * _U)
    emp = np.nextafter(upper_total / (float(mass) - float(mass_err)) * (1.0 + 2 * _U), np.inf)
    return min(float(emp), 1.0) if means_upper.ndim == 1 else np.minimum(emp, 1.0)


def mean_cost_bounds(costs: object) -> tuple[np.ndarray, np.ndarray, int]:
    """(nearest, upper bound) of each policy's empirical mean cost, and N, of an m×N matrix.

    The numbers every PAC-Bayes family starts from (the upper bounds are what the bounds use).
    """
    means, means_upper, n, _ = _as_means(costs, None)
    return means, means_upper, n


def optimize_posterior(
    costs: object,
    *,
    prior: object = None,
    delta: float,
    objective: str = "kl",
    solver: str = "exact",
    n_envs: int | None = None,
    xi: str = "2sqrtn",
    solver_options: Mapping[str, Any] | None = None,
) -> PosteriorResult:
    """Find the posterior q over the m policies that minimises the ``objective`` bound.

    Parameters
    ----------
    costs:
        The m×N cost matrix (entries in [0, 1]) or a length-m vector of per-policy mean costs
        together with ``n_envs``.
    prior:
        q0, fixed before the real environments were seen; default uniform. Zero entries are
        allowed (those policies get q_i = 0).
    delta:
        Confidence parameter in (0, 1).
    objective:
        ``"kl"`` (tightest), ``"quadratic"`` (the paper's eq. (11)) or ``"mcallester"``.
    solver:
        ``"exact"`` (Gibbs-family search, default) or ``"rep"`` (CVXPY + Clarabel).
    xi:
        ``"2sqrtn"`` (the paper's log(2√N/δ) term) or ``"maurer"`` (Maurer's exact ξ(N)).
    solver_options:
        For ``"rep"``: passed to CVXPY's ``Problem.solve`` (e.g. Clarabel tolerances). For
        ``"exact"``: the search's ``atol`` and ``max_evaluations``.

    Returns
    -------
    PosteriorResult
        q, the bound of ``objective`` at q (and every kind in ``bounds``), the empirical cost and
        the KL (both rounded up), the solver's status.

    Examples
    --------
    >>> import numpy as np, pac_certify
    >>> costs = np.random.default_rng(0).binomial(1, 0.2, size=(10, 500)).astype(float)
    >>> res = pac_certify.optimize_posterior(costs, delta=0.01)
    >>> f"{res.bound:.4f}", res.status, res.top_policies(1)[0][0]
    ('0.2496', 'optimal', 7)
    """
    objective = check_choice(objective, "objective", OBJECTIVES)
    solver = check_choice(solver, "solver", SOLVERS)
    xi = check_choice(xi, "xi", XI_CHOICES)
    delta = as_scalar(check_delta(delta), "delta")
    options = _checked_solver_options(solver_options, solver)
    means, means_upper, n, _ = _as_means(costs, n_envs)
    if means.ndim != 1:
        raise InvalidInputError(f"costs must describe m policies, got shape {means.shape}")
    m = means.size
    q0 = (
        np.full(m, 1.0 / m) if prior is None else check_probability_vector(prior, "prior", length=m)
    )
    bound_fn = _BOUND_FUNCTIONS[objective]

    def f(emp: np.ndarray, kl: np.ndarray) -> np.ndarray:
        return np.asarray(bound_fn(np.clip(emp, 0.0, 1.0), kl, n, delta, xi=xi), dtype=float)

    start = time.perf_counter()
    if solver == "exact":
        from .gibbs import solve_exact

        exact = solve_exact(means, q0, f, **options)
        q, temperature = exact.q, exact.lam
        status = "optimal" if exact.search.converged else "not certified optimal"
        iterations = exact.search.evaluations
        gap, info = exact.search.gap, {"temperature": exact.lam}
    else:
        from .rep import solve_rep

        try:
            rep = solve_rep(means, q0, f, bounds.kl_categorical, solver_options=options)
        except (TypeError, ValueError, OverflowError) as exc:
            if not options or isinstance(exc, InvalidInputError):
                raise
            raise InvalidInputError(
                f"solver_options {options!r} refused by Clarabel: {exc}"
            ) from exc
        q, iterations, temperature = rep.q, rep.iterations, None
        status = "optimal" if rep.search.converged else "not certified optimal"
        gap = rep.search.gap
        info = {"tau": rep.tau, "solves": rep.solves, "backend": "CLARABEL", **rep.info}
    elapsed = time.perf_counter() - start
    return _certify_q(
        q, q0, means_upper, n, delta, objective, xi, solver, status, iterations, elapsed,
        temperature, gap, info,
    )  # fmt: skip


def posterior_at(
    q: object,
    costs: object,
    *,
    prior: object = None,
    delta: float,
    objective: str = "kl",
    xi: str = "2sqrtn",
    as_given: bool = False,
) -> PosteriorResult:
    """Every PAC-Bayes-kl-family number certified by a *given* posterior q (no optimisation).

    The PAC-Bayes-kl inequality holds simultaneously for every q, so this is as valid as the
    optimum — e.g. for the posterior another bound family chose. ``solver`` is ``"given"``.
    ``as_given=True`` takes q exactly as given (validated, not renormalised): for the q a
    certificate records, the numbers bitwise as ``optimize_posterior`` reported them (how
    ``verify`` re-derives a certificate's bounds, whatever solver made it).
    """
    objective = check_choice(objective, "objective", OBJECTIVES)
    xi = check_choice(xi, "xi", XI_CHOICES)
    delta = as_scalar(check_delta(delta), "delta")
    _, means_upper, n, _ = _as_means(costs, None)
    m = means_upper.size
    q0 = (
        np.full(m, 1.0 / m) if prior is None else check_probability_vector(prior, "prior", length=m)
    )
    weights = check_probability_vector(q, "q", length=m)
    if as_given:
        weights = np.array(q, dtype=np.float64)  # the numbers the certificate records
    return _certify_q(
        weights, q0, means_upper, n, delta, objective, xi, "given", "given", 0, 0.0, None, 0.0,
        {}, renormalise=not as_given,
    )  # fmt: skip


def _certify_q(
    q: np.ndarray,
    q0: np.ndarray,
    means_upper: np.ndarray,
    n: int,
    delta: float,
    objective: str,
    xi: str,
    solver: str,
    status: str,
    iterations: int,
    elapsed: float,
    temperature: float | None,
    gap: float,
    info: Mapping[str, Any],
    *,
    renormalise: bool = True,
) -> PosteriorResult:
    """Recompute every reported number from q alone (the solver's own values are discarded).

    A solver's q is clipped to ≥ 0 and renormalised first; ``renormalise=False`` takes q as
    given (``posterior_at(..., as_given=True)``: the numbers of a recorded q).
    """
    if renormalise:
        q = np.clip(np.asarray(q, dtype=np.float64), 0.0, None)
        q = q / float(np.sum(q))
    q.setflags(write=False)
    emp = certified_emp_cost(q, means_upper)
    kl = float(bounds.kl_categorical(q, q0))
    values = {kind: float(fn(emp, kl, n, delta, xi=xi)) for kind, fn in _BOUND_FUNCTIONS.items()}
    return PosteriorResult(
        q=q,
        bound=values[objective],
        objective=objective,
        emp_cost=emp,
        kl=kl,
        n_envs=n,
        delta=delta,
        xi=xi,
        bounds=MappingProxyType(values),
        solver=solver,
        status=status,
        iterations=int(iterations),
        time_s=float(elapsed),
        temperature=temperature,
        optimality_gap=float(gap),
        solver_info=MappingProxyType(dict(info)),
    )
