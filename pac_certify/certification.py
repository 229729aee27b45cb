"""``certify``: from a cost matrix (and a prior) to a ``Certificate``.

The default certificate is the paper's: the posterior q optimised for the chosen objective, with
every PAC-Bayes bound kind evaluated at q at the full δ. All three kinds follow from the same
PAC-Bayes-kl inequality (Maurer 2004), so reporting the smallest of them — always the kl one — at
the same δ is valid. Choosing between *different* families (PAC-Bayes vs the Occam/union bound
over single policies) is only done when asked (``family=("pac-bayes", "occam")``): δ is then
split evenly across the families (a union bound) and the split is recorded; the smaller bound is
never picked after the fact at the full δ. The variance-sensitive families ``split-kl`` and
``bernstein`` (and ``auto``, which adds them for costs that are not 0/1) are chosen the same way;
see ``pac_certify.families`` for what must be fixed before the data (the cost grid).

Special cases:
- one policy (m = 1): PAC-Bayes adds nothing, the certificate is the exact test-set bound
  (binomial tail inversion for 0/1 costs, kl-Chernoff for costs in [0, 1]);
- a continuous posterior estimated from L sampled policies: ``certify_sampled`` (sample
  convergence bound at δ′, then PAC-Bayes at δ; total confidence 1 − δ − δ′).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import bounds
from ._data_checks import data_warnings
from ._sums import sum_with_error
from ._validate import (
    as_names,
    as_scalar,
    check_choice,
    check_delta,
    check_nonnegative,
    check_positive_int,
)
from .certificate import Certificate, guarantee_sentence
from .costs import CostMatrix, CostsLike, as_cost_matrix, matrix_sha256
from .deployment import deployment_record, sampled_deployment_record
from .errors import InvalidInputError
from .families import FAMILIES, compete, plan_families
from .posterior import OBJECTIVES, SOLVERS, XI_CHOICES, PosteriorResult, optimize_posterior
from .provenance import environment_info, utc_now

__all__ = [
    "FAMILIES",
    "certify",
    "certify_sampled",
    "data_splitting_baseline",
    "diagnostics",
    "occam_bound",
    "validation_summary",
]

PER_POLICY_LIMIT = 5000  # per-policy intervals are listed in full up to this many policies


def occam_bound(matrix: CostMatrix, prior: np.ndarray, delta: float) -> dict[str, Any]:
    """Finite-class (Occam / union) bound, simultaneously for every single policy i:

    C_D(π_i) ≤ binomial_tail_inv(k_i, N, δ·q0_i)  (0/1 costs; k_i failures), or the
    kl-Chernoff bound kl⁻¹(Ĉ_i, log(1/(δ q0_i))/N) for costs in [0, 1].
    Returns the best single policy and its bound.
    """
    n = matrix.n_envs
    weights = np.asarray(prior, dtype=np.float64)
    # a policy whose δ·q0_i is 0 (q0_i = 0, or the product underflows) is certified nothing
    supported = np.flatnonzero(delta * weights > 0.0)
    if supported.size == 0:
        per_unique, inverse = np.zeros(0), np.zeros(0, dtype=np.int64)
        method = "none: δ·q0_i underflows to 0 for every policy"
    elif matrix.binary:
        failures = np.rint(matrix.costs.sum(axis=1)).astype(np.int64)
        keys = np.stack([failures[supported], weights[supported]], axis=1)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        per_unique = bounds.binomial_tail_inv(
            uniq[:, 0].astype(np.int64), n, np.minimum(delta * uniq[:, 1], 0.5)
        )
        method = "binomial tail inversion (Clopper–Pearson), δ·q0_i per policy"
    else:
        means = matrix.costs.mean(axis=1)
        keys = np.stack([means[supported], weights[supported]], axis=1)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        # means rounded up by a relative 2n·u so the inversion starts from a safe value
        mean_up = np.minimum(np.nextafter(uniq[:, 0] * (1 + 2.02 * n * 2.0**-53), np.inf), 1.0)
        per_unique = bounds.kl_chernoff_test_bound(mean_up, n, np.minimum(delta * uniq[:, 1], 0.5))
        method = "kl-Chernoff test-set bound, δ·q0_i per policy"
    values = np.ones(matrix.m)
    values[supported] = np.asarray(per_unique).reshape(-1)[inverse.reshape(-1)]
    best = int(np.argmin(values))
    return {
        "bound": float(values[best]),
        "policy": best,
        "policy_name": matrix.policy_names[best],
        "emp_cost": float(matrix.costs[best].mean()),
        "delta": float(delta),
        "method": method,
        "theorem": "Occam / finite-class union bound over the m prior policies",
        "vacuous": bool(values[best] >= 1.0),
    }


def _per_policy(matrix: CostMatrix, delta: float) -> dict[str, Any] | None:
    """Each policy's empirical cost with its own two-sided test-set interval at level δ."""
    if matrix.m > PER_POLICY_LIMIT:
        return None
    n = matrix.n_envs
    means = matrix.costs.mean(axis=1)
    half = delta / 2.0
    if matrix.binary:
        k = np.rint(matrix.costs.sum(axis=1)).astype(np.int64)
        lower = bounds.binomial_tail_inv_lower(k, n, half)
        upper = bounds.binomial_tail_inv(k, n, half)
        method = "Clopper–Pearson, two-sided"
    else:
        budget = math.log(1.0 / half) / n
        lower = bounds.kl_inv_lower(means, budget)
        upper = bounds.kl_inv_upper(means, budget)
        method = "kl-Chernoff, two-sided"
    return {
        "emp_cost": np.asarray(means).tolist(),
        "lower": np.atleast_1d(lower).tolist(),
        "upper": np.atleast_1d(upper).tolist(),
        "delta": float(delta),
        "method": method + " (each policy on its own; informational, not simultaneous)",
    }


def diagnostics(
    matrix: CostMatrix,
    posterior_q: np.ndarray,
    prior: np.ndarray,
    *,
    bound: float | None = None,
    delta: float | None = None,
    xi: str = "2sqrtn",
) -> dict[str, Any]:
    """Why a bound is what it is: effective sizes, duplicate policies, uninformative envs; with
    ``delta``, also the warnings about the data itself (``_data_checks.data_warnings``)."""
    costs = np.asarray(matrix.costs)
    distinct_rows = int(np.unique(costs, axis=0).shape[0])
    same_everywhere = np.all(costs == costs[:1, :], axis=0)
    eff_post = float(1.0 / np.dot(posterior_q, posterior_q))
    eff_prior = float(1.0 / np.dot(prior, prior))
    warnings: list[str] = []
    if bound is not None and bound >= 1.0:
        warnings.append("the bound is vacuous (B ≥ 1): more real environments are needed")
    if matrix.m > 1 and eff_prior < 2.0:
        warnings.append(
            f"the prior is nearly degenerate (effective number of policies {eff_prior:.3g})"
        )
    if matrix.m > 1 and distinct_rows < max(2, matrix.m // 2):
        warnings.append(
            f"only {distinct_rows} of {matrix.m} policies behave differently on the real "
            "environments: the posterior has little to choose from"
        )
    if matrix.m > 1 and same_everywhere.mean() > 0.5:
        warnings.append(
            f"{same_everywhere.mean():.0%} of the environments give every policy the same cost: "
            "they cannot inform the choice of posterior"
        )
    if delta is not None:
        warnings += data_warnings(matrix, delta=delta, xi=xi)
    return {
        "effective_policies": eff_post,
        "effective_prior_policies": eff_prior,
        "distinct_rows": distinct_rows,
        "identical_env_fraction": float(same_everywhere.mean()),
        "warnings": warnings,
    }


def validation_summary(
    per_env_costs: np.ndarray, bound: float, delta: float, *, source: str
) -> dict[str, Any]:
    """Held-out (or hardware) evidence: mean cost, its own two-sided interval, consistency.

    ``per_env_costs`` are the posterior's costs on n_test fresh environments (Σ_i q_i C_ij for a
    held-out matrix, or 0/1 outcomes of trials with policies sampled from q). The interval is
    Clopper–Pearson for 0/1 outcomes, kl-Chernoff otherwise, at level δ (δ/2 per side).
    "Consistent" means the interval's lower end does not exceed the certified bound.
    """
    x = np.asarray(per_env_costs, dtype=np.float64).reshape(-1)
    n = int(x.size)
    binary = bool(np.all((x == 0.0) | (x == 1.0)))
    mean = float(math.fsum(x.tolist()) / n)
    half = delta / 2.0
    if binary:
        k = round(x.sum())
        lower = float(bounds.binomial_tail_inv_lower(k, n, half))
        upper = float(bounds.binomial_tail_inv(k, n, half))
        method = "Clopper–Pearson, two-sided"
    else:
        budget = math.log(1.0 / half) / n
        lower = float(bounds.kl_inv_lower(mean, budget))
        upper = float(bounds.kl_inv_upper(mean, budget))
        method = "kl-Chernoff, two-sided"
    out: dict[str, Any] = {
        "source": source,
        "n_test": n,
        "emp_cost": mean,
        "lower": lower,
        "upper": upper,
        "delta": float(delta),
        "method": method,
        "consistent": bool(lower <= bound),
    }
    if binary:
        out["failures"] = round(x.sum())
        out["success_rate"] = 1.0 - mean
    return out


def _held_out_rows(held: CostMatrix, policy_names: Sequence[str]) -> np.ndarray:
    """The held-out costs in the row order of the certified policies: matched by name when
    both matrices name their policies, else by position."""
    default = tuple(str(i) for i in range(held.m))
    if held.policy_names == tuple(policy_names) or held.policy_names == default:
        rows = np.asarray(held.costs)
    elif tuple(policy_names) != tuple(str(i) for i in range(len(policy_names))):
        unknown = [p for p in held.policy_names if p not in set(policy_names)]
        missing = [p for p in policy_names if p not in set(held.policy_names)]
        if unknown or missing:
            raise InvalidInputError(
                "validation_costs must name the same policies as the costs "
                f"(missing {missing[:3]}, unknown {unknown[:3]})"
            )
        order = {name: i for i, name in enumerate(held.policy_names)}
        rows = np.asarray(held.costs)[[order[p] for p in policy_names]]
    else:
        rows = np.asarray(held.costs)
    if rows.shape[0] != len(policy_names):
        raise InvalidInputError(
            f"validation_costs must have one row per policy ({len(policy_names)}), "
            f"got {rows.shape[0]}"
        )
    return rows


def _validation(
    validation_costs: object,
    validation_trials: object,
    q: np.ndarray,
    bound: float,
    delta: float,
    policy_names: Sequence[str],
    orient: str = "policies",
    long: Sequence[str] | None = None,
) -> dict[str, Any] | None:
    if validation_costs is None and validation_trials is None:
        return None
    if validation_costs is not None and validation_trials is not None:
        raise InvalidInputError("pass validation_costs or validation_trials, not both")
    if validation_costs is not None:
        held = as_cost_matrix(validation_costs, name="validation_costs", orient=orient, long=long)
        return validation_summary(
            q @ _held_out_rows(held, policy_names), bound, delta, source="held-out environments"
        )
    trials = as_cost_matrix(validation_trials, name="validation_trials")
    return validation_summary(
        np.asarray(trials.costs).reshape(-1), bound, delta, source="trials of the posterior"
    )


def _bound_vs_n(
    matrix: CostMatrix,
    prior: np.ndarray,
    delta: float,
    objective: str,
    xi: str,
    points: int = 6,
) -> tuple[dict[str, Any], ...]:
    """The optimised bound on the first N' environments, for a few N' ≤ N (informational).

    Each point is its own certificate at level δ on a prefix of the data; the curve shows how the
    bound would tighten with more real environments. Skipped for very large problems.
    """
    n = matrix.n_envs
    if matrix.m == 1 or n < 8 or matrix.m * n > 5_000_000:
        return ()
    sizes = sorted({round(n * f) for f in np.geomspace(1 / 16, 1, points)} - {0})
    curve = []
    for size in sizes:
        sub = as_cost_matrix(np.asarray(matrix.costs)[:, :size])
        res = optimize_posterior(sub, prior=prior, delta=delta, objective=objective, xi=xi)
        curve.append(
            {"n_envs": size, "bound": res.bounds["kl"], "emp_cost": res.emp_cost, "kl": res.kl}
        )
    return tuple(curve)


def certify(
    costs: CostsLike,
    *,
    prior: ArrayLike | None = None,
    delta: float = 0.01,
    objective: str = "kl",
    solver: str = "exact",
    xi: str = "2sqrtn",
    family: str | Sequence[str] | None = None,
    cost_grid: Sequence[float] | None = None,
    policy_names: Sequence[str] | None = None,
    env_names: Sequence[str] | None = None,
    orient: str = "policies",
    long: Sequence[str] | None = None,
    validation_costs: CostsLike | None = None,
    validation_trials: ArrayLike | None = None,
    comparisons: Mapping[str, Any] | None = None,
    inputs: Mapping[str, Any] | None = None,
    provenance: Mapping[str, Any] | None = None,
    created: str | None = None,
    bound_vs_n: bool = True,
    solver_options: Mapping[str, Any] | None = None,
) -> Certificate:
    """Certify the best posterior over m policies from their m×N cost matrix.

    Guarantee: with probability ≥ 1 − δ over the i.i.d. draw of the N environments (from the
    deployment distribution), a policy drawn from the returned posterior afresh for each
    deployment has expected cost at most ``certificate.bound`` on a new environment, on average
    over that draw — provided the prior was fixed before the environments were seen and costs
    lie in [0, 1]. ``certificate.deployment`` says how to deploy it, and which single policy is
    covered (with its own bound, on the same event) if one fixed policy must be deployed.

    Parameters
    ----------
    costs : array_like, pandas.DataFrame, xarray.DataArray or CostMatrix
        The m×N costs in [0, 1] (rows policies, columns environments; see
        :func:`pac_certify.costs.as_cost_matrix` for DataFrames, long tables and names).
    prior : array_like, optional
        q0 over the m policies, fixed before the real environments were seen; default uniform.
    delta : float
        Confidence parameter δ in (0, 1).
    objective : {"kl", "quadratic", "mcallester"}
        The bound the posterior minimises (B is always the smallest kind at that q).
    solver : {"exact", "rep"}
        Posterior search (see :func:`pac_certify.optimize_posterior`).
    xi : {"2sqrtn", "maurer"}
        The log(ξ/δ) term: the paper's 2√N or Maurer's exact ξ(N).
    family : str or sequence of str, optional
        The bound families that compete for δ (split evenly, recorded in ``delta_split``):
        ``"pac-bayes"`` (always included), ``"occam"``, ``"split-kl"``, ``"bernstein"``, or
        ``"auto"`` — PAC-Bayes-kl alone for 0/1 costs (exactly the classic certificate), plus
        split-kl and un-expected Bernstein otherwise. Each posterior family optimises its own q
        at its share; the certified q is the one with the smallest bound, and every family's
        bound is reported at that q (``bounds``). Default: ``"auto"`` when ``cost_grid`` is
        declared — the choice then rests on nothing but the declaration — and
        ``("pac-bayes",)`` otherwise, so that no assumption is ever added silently (pass
        ``family="auto"`` to accept the inferred grid).
    cost_grid : sequence of float, optional
        The values the cost can take, known before the data (e.g. {k/12} for the drone, {0, 1}
        for a grasp): every cost must lie on it, and ``auto`` and split-kl use it. Without it a
        needed grid is inferred from the matrix and the assumption this rests on is recorded in
        ``diagnostics["families"]`` (see ``pac_certify.families``).
    policy_names, env_names : sequence of str, optional
        Override the names ``costs`` carries.
    orient : {"policies", "envs"}
        What the rows of a wide table are.
    long : (str, str, str), optional
        The (policy, environment, cost) columns of a long DataFrame.
    validation_costs : array_like or DataFrame, optional
        m×N_test costs on fresh environments never used for the bound (rows matched to the
        policies by name when both are named); reported with their own interval.
    validation_trials : array_like, optional
        0/1 or [0, 1] outcomes of the deployed posterior (e.g. hardware trials).
    comparisons, inputs, provenance : mapping, optional
        Recorded as given: baselines, input files and hashes (for ``verify``), where the data
        came from.
    created : str, optional
        Timestamp to record; default now (UTC). Pass it for byte-reproducible output.
    bound_vs_n : bool
        Also compute the bound on prefixes of the environments (the "bound vs N" plot).
    solver_options : mapping, optional
        Passed to the posterior solver.

    Returns
    -------
    Certificate
        B, its guarantee in words, every bound kind, the posterior, how to deploy it,
        diagnostics and warnings, validation evidence and provenance.

    Raises
    ------
    InvalidInputError
        Bad costs, prior, δ or option, naming the argument and the offending value.

    Examples
    --------
    >>> import numpy as np, pandas as pd, pac_certify
    >>> rng = np.random.default_rng(0)
    >>> failures = rng.uniform(size=(3, 500)) < [[0.05], [0.1], [0.3]]
    >>> table = pd.DataFrame(failures * 1.0, index=["ppo", "sac", "bc"])
    >>> cert = pac_certify.certify(table, delta=0.01, created="2026-01-01T00:00:00+00:00")
    >>> f"{cert.bound:.4f}", cert.n_envs, cert.m
    ('0.0902', 500, 3)
    >>> cert.deployment["best_single"]["policy_name"]
    'ppo'
    >>> cert.guarantee.split(", i.e.")[0][-90:]
    'same distribution (on average over the random draw of a policy from q for each deployment)'
    """
    delta = as_scalar(check_delta(delta), "delta")
    objective = check_choice(objective, "objective", OBJECTIVES)
    solver = check_choice(solver, "solver", SOLVERS)
    xi = check_choice(xi, "xi", XI_CHOICES)
    family = as_names(family, "family")  # a bare string is one name, never its letters
    matrix = as_cost_matrix(
        costs, policy_names=policy_names, env_names=env_names, orient=orient, long=long
    )
    if family is None:
        family = "auto" if cost_grid is not None else ("pac-bayes",)
    plan = plan_families(family, matrix, delta, cost_grid=cost_grid)
    split = dict(plan.delta_split)
    settings: dict[str, Any] = {
        "delta": delta,
        "objective": objective,
        "solver": solver,
        "xi": xi,
        "family": list(plan.requested),
        "bound_vs_n": bool(bound_vs_n),
    }
    if plan.grid_source == "declared":
        settings["cost_grid"] = list(plan.cost_grid or ())
    common: dict[str, Any] = {
        "n_envs": matrix.n_envs,
        "m": matrix.m,
        "objective": objective,
        "xi": xi,
        "family": tuple(split),
        "costs_binary": matrix.binary,
        "policy_names": matrix.policy_names,
        "created": created or utc_now(),
        "inputs": _inputs(matrix, inputs),
        "comparisons": dict(comparisons or {}),
        "provenance": dict(provenance or {}),
        "environment": environment_info(),
        "settings": settings,
    }
    if matrix.m == 1:
        return _certify_single(matrix, prior, delta, validation_costs, validation_trials, common)
    prior_vec = _prior(prior, matrix.m)
    common["inputs"].setdefault("prior", {})["content_sha256"] = matrix_sha256(prior_vec)
    result = optimize_posterior(
        matrix,
        prior=prior_vec,
        delta=split["pac-bayes"],
        objective=objective,
        solver=solver,
        xi=xi,
        solver_options=solver_options,
    )
    contest = compete(plan, matrix, prior_vec, result, objective=objective, xi=xi)
    solver_record = _solver_info(result) if contest.solver is None else contest.solver
    result = contest.posterior  # the PAC-Bayes-kl numbers at the certified q
    results = [result.bound_result(kind) for kind in OBJECTIVES] + list(contest.results)
    pac_bounds = {r.kind: r.to_dict() for r in results}
    best = min(results, key=lambda r: r.value)
    bound, kind, theorem = best.value, best.kind, best.theorem
    # the Occam bound is computed only when it was paid for with its share of δ: an unpaid
    # bound next to B would invite choosing between them after the fact
    occam = None
    if "occam" in split:
        occam = occam_bound(matrix, prior_vec, split["occam"]) | {"role": "competes (δ split)"}
        if occam["bound"] < bound:
            bound, kind, theorem = occam["bound"], "occam", occam["theorem"]
    q = np.asarray(result.q)
    if kind == "occam":  # the certified object is then the single best policy
        q = np.zeros(matrix.m)
        q[occam["policy"]] = 1.0
    deployment = deployment_record(
        matrix,
        q,
        prior_vec,
        bound=bound,
        delta=split["pac-bayes"],
        xi=xi,
        single=occam["policy"] if kind == "occam" else None,
        occam=occam if "occam" in split else None,
        bound_kind=kind,
    )
    return Certificate(
        guarantee=guarantee_sentence(
            bound=bound,
            delta=delta,
            n_envs=matrix.n_envs,
            binary=matrix.binary,
            single_policy=deployment["mode"] == "single",
            sampled=False,
            policy_name=deployment.get("policy_name"),
        ),
        bound=float(bound),
        bound_kind=kind,
        theorem=theorem,
        vacuous=bool(bound >= 1.0),
        delta=delta,
        delta_split=split,
        emp_cost=float(result.emp_cost) if kind != "occam" else occam["emp_cost"],
        kl=float(result.kl) if kind != "occam" else deployment["kl"],  # KL(δ_i‖q0) = −log q0_i
        q=tuple(q.tolist()),
        prior=tuple(prior_vec.tolist()),
        bounds=pac_bounds,
        solver=solver_record,
        diagnostics=_with_families(
            diagnostics(matrix, q, prior_vec, bound=bound, delta=delta, xi=xi), contest.record
        ),
        occam=occam,
        per_policy=_per_policy(matrix, delta),
        validation=_validation(
            validation_costs, validation_trials, q, bound, delta, matrix.policy_names, orient, long
        ),
        bound_vs_n=_bound_vs_n(matrix, prior_vec, split["pac-bayes"], objective, xi)
        if bound_vs_n
        else (),
        deployment=deployment,
        **common,
    )


def _with_families(diag: dict[str, Any], record: dict[str, Any] | None) -> dict[str, Any]:
    if record is not None:
        diag["families"] = record
        if record["cost_grid_source"] == "inferred from the data":
            diag["warnings"] = [
                *diag["warnings"],
                "the cost grid was inferred from the data, an assumption (see "
                "diagnostics.families); declare it (cost_grid, --cost-grid) to avoid it",
            ]
    return diag


def _prior(prior: object, m: int) -> np.ndarray:
    from ._validate import check_probability_vector

    if prior is None:
        return np.full(m, 1.0 / m)
    return check_probability_vector(prior, "prior", length=m)


def _inputs(matrix: CostMatrix, inputs: Mapping[str, Any] | None) -> dict[str, Any]:
    record: dict[str, Any] = {
        "costs": {
            "content_sha256": matrix.sha256,
            "shape": [matrix.m, matrix.n_envs],
        }
    }
    if matrix.source is not None:
        record["costs"].update({"path": matrix.source, "sha256": matrix.source_sha256})
    for key, value in (inputs or {}).items():
        record[key] = record.get(key, {}) | dict(value) if isinstance(value, Mapping) else value
    return record


def _solver_info(result: PosteriorResult) -> dict[str, Any]:
    # no wall-clock times here: the same inputs must give a byte-identical certificate
    return {
        "name": result.solver,
        "status": result.status,
        "iterations": result.iterations,
        "optimality_gap": result.optimality_gap,
        "temperature": result.temperature,
        "info": dict(result.solver_info),
    }


def _certify_single(
    matrix: CostMatrix,
    prior: object,
    delta: float,
    validation_costs: object,
    validation_trials: object,
    common: dict[str, Any],
) -> Certificate:
    """m = 1: the exact test-set bound of one fixed policy (PAC-Bayes adds nothing)."""
    if prior is not None:
        _prior(prior, 1)
    row = np.asarray(matrix.costs)[0]
    result = bounds.test_set_bound(row, delta)
    q = np.ones(1)
    deployment = deployment_record(
        matrix, q, q, bound=result.value, delta=delta, xi="2sqrtn", single=0
    )
    return Certificate(
        guarantee=guarantee_sentence(
            bound=result.value,
            delta=delta,
            n_envs=matrix.n_envs,
            binary=matrix.binary,
            single_policy=True,
            sampled=False,
            policy_name=matrix.policy_names[0],
        ),
        bound=float(result.value),
        bound_kind=result.kind,
        theorem=result.theorem + " (one fixed policy: the exact test-set bound)",
        vacuous=bool(result.vacuous),
        delta=delta,
        delta_split={result.kind: delta},
        emp_cost=float(row.mean()),
        kl=0.0,
        q=(1.0,),
        prior=(1.0,),
        bounds={result.kind: result.to_dict()},
        solver={"name": "none", "status": "not needed (m = 1)", "iterations": 0},
        diagnostics=diagnostics(matrix, q, q, delta=delta),
        per_policy=_per_policy(matrix, delta),
        validation=_validation(
            validation_costs, validation_trials, q, result.value, delta, matrix.policy_names
        ),
        deployment=deployment,
        **common,
    )


def certify_sampled(
    sampled_costs: object,
    *,
    kl: float,
    delta: float,
    delta_prime: float,
    kind: str = "kl",
    xi: str = "2sqrtn",
    per_env_draws: bool = False,
    q: object = None,
    prior: object = None,
    validation_costs: object = None,
    comparisons: Mapping[str, Any] | None = None,
    inputs: Mapping[str, Any] | None = None,
    provenance: Mapping[str, Any] | None = None,
    created: str | None = None,
) -> Certificate:
    """Certify a continuous posterior P from L policies sampled from it (Ren et al. 2020 style).

    ``sampled_costs`` is the L×N matrix of L policies drawn i.i.d. from P (after P was chosen)
    on the N real environments; ``kl`` is KL(P‖P0) (or an upper bound on it). With
    ``per_env_draws=True`` every entry used its own independent draw from P (row r, env j: a
    fresh policy), so the L·N entries are independent [0, 1] variables whose mean has
    expectation C_S(P), and the sample convergence bound uses n = L·N (Hoeffding 1963 holds for
    independent, not identically distributed, bounded variables). ``q``/``prior`` optionally
    record the mixture weights over the prior components that define P (e.g. a posterior over
    m Gaussian prior policies) and must then satisfy KL(q‖q0) ≤ ``kl``.
    ``validation_costs`` (L′×N_test) are sampled policies on held-out environments. First the sample
    convergence bound (Langford & Caruana 2002) bounds the exact empirical cost C_S(P) with
    probability ≥ 1 − δ′ over the policy samples, then the PAC-Bayes bound is applied at δ:
    the guarantee holds with probability ≥ 1 − δ − δ′. ``inputs`` (file paths and hashes) are
    recorded for ``verify`` as in ``certify``.
    """
    matrix = as_cost_matrix(sampled_costs, name="sampled_costs")
    delta = as_scalar(check_delta(delta), "delta")
    delta_prime = as_scalar(check_delta(delta_prime, "delta_prime"), "delta_prime")
    if delta + delta_prime >= 1.0:
        raise InvalidInputError(f"delta + delta_prime must be < 1, got {delta + delta_prime!r}")
    kl_value = as_scalar(check_nonnegative(kl, "kl"), "kl")
    kind = check_choice(kind, "kind", OBJECTIVES)
    n = matrix.n_envs
    n_samples = matrix.m * n if per_env_draws else matrix.m
    total_cost, err = sum_with_error(np.asarray(matrix.costs).reshape(-1))
    # the estimate Ĉ_L, rounded up (the bound is increasing in it)
    emp_estimate = min(float(np.nextafter((total_cost + err) / matrix.costs.size, np.inf)), 1.0)
    weights, prior_weights = _mixture(q, prior, kl_value)
    result = bounds.pac_bayes_sampled(
        emp_estimate, n_samples, kl_value, n, delta, delta_prime, kind=kind, xi=xi
    )
    total = float(result.delta)  # δ + δ′ rounded up: the stated confidence is never optimistic
    sample_bound = bounds.sample_convergence(emp_estimate, n_samples, delta_prime)
    return Certificate(
        guarantee=guarantee_sentence(
            bound=result.value,
            delta=total,
            n_envs=n,
            binary=matrix.binary,
            single_policy=False,
            sampled=True,
        ),
        bound=float(result.value),
        bound_kind=result.kind,
        theorem=result.theorem,
        vacuous=bool(result.vacuous),
        delta=total,
        delta_split={"pac-bayes": delta, "sample-convergence": delta_prime},
        n_envs=n,
        m=weights.size,
        objective=kind,
        xi=xi,
        family=("pac-bayes",),
        costs_binary=matrix.binary,
        emp_cost=emp_estimate,
        kl=kl_value,
        q=tuple(weights.tolist()),
        prior=tuple(prior_weights.tolist()),
        policy_names=tuple(f"component_{i}" for i in range(weights.size))
        if q is not None
        else matrix.policy_names,
        bounds={result.kind: result.to_dict(), sample_bound.kind: sample_bound.to_dict()},
        solver={"name": "none", "status": "sampled posterior", "iterations": 0},
        diagnostics={"warnings": [], "n_samples": n_samples, "per_env_draws": per_env_draws},
        created=created or utc_now(),
        inputs=_inputs(matrix, inputs),
        sampled={
            "n_samples": n_samples,
            "n_sampled_policies": matrix.m,
            "per_env_draws": per_env_draws,
            "emp_cost_estimate": emp_estimate,
            "emp_cost_bound": sample_bound.value,
            "delta_prime": delta_prime,
        },
        validation=None
        if validation_costs is None
        else validation_summary(
            np.asarray(as_cost_matrix(validation_costs, name="validation_costs").costs).mean(0),
            result.value,
            total,
            source="policies sampled from the posterior on held-out environments",
        ),
        comparisons=dict(comparisons or {}),
        provenance=dict(provenance or {}),
        environment=environment_info(),
        settings={
            "delta": delta,
            "delta_prime": delta_prime,
            "kind": kind,
            "xi": xi,
            "per_env_draws": per_env_draws,
        },
        deployment=sampled_deployment_record(result.value),
    )


def _mixture(q: object, prior: object, kl: float) -> tuple[np.ndarray, np.ndarray]:
    """Mixture weights (q, q0) of a sampled posterior; checks KL(q‖q0) ≤ the stated kl."""
    if q is None:
        if prior is not None:
            raise InvalidInputError("prior is only meaningful together with q")
        return np.ones(1), np.ones(1)
    from ._validate import check_probability_vector

    weights = check_probability_vector(q, "q")
    prior_weights = _prior(prior, weights.size)
    needed = float(bounds.kl_categorical(weights, prior_weights))
    if needed > kl:
        raise InvalidInputError(f"kl={kl!r} is below KL(q‖q0) = {needed!r} of the given q")
    return weights, prior_weights


def data_splitting_baseline(
    costs_on_rest: object,
    *,
    n_prior_envs: int,
    prior: object = None,
    delta: float = 0.01,
    objective: str = "kl",
    family: str | Sequence[str] | None = None,
    cost_grid: Sequence[float] | None = None,
) -> dict[str, Any]:
    """The data-splitting baseline of Veer et al. 2020, for comparison at the same N.

    Of N = n_prior_envs + N_rest real environments, the first ``n_prior_envs`` trained the prior
    policies (so they are fixed before the rest is seen) and the bound is computed on the
    remaining N_rest only, whose m×N_rest costs are ``costs_on_rest``. With ``family`` or
    ``cost_grid`` the bound is ``certify``'s with them (the same families as ours); without,
    the PAC-Bayes-kl bound.
    """
    n_prior = int(
        as_scalar(check_positive_int(n_prior_envs, "n_prior_envs", minimum=0), "n_prior_envs")
    )
    matrix = as_cost_matrix(costs_on_rest, name="costs_on_rest")
    families: dict[str, Any] = {}  # with families: how B was chosen, for ``verify``
    if family is not None or cost_grid is not None:
        cert = certify(
            matrix, prior=prior, delta=delta, objective=objective, family=family,
            cost_grid=cost_grid, bound_vs_n=False,
        )  # fmt: skip
        bound, q, emp, kl = cert.bound, np.asarray(cert.q), cert.emp_cost, cert.kl
        recorded = cert.to_dict()
        families = {key: recorded[key] for key in ("bound_kind", "delta_split", "bounds", "occam")}
    elif matrix.m == 1:
        result = bounds.test_set_bound(np.asarray(matrix.costs)[0], delta)
        bound, q, emp, kl = result.value, np.ones(1), float(matrix.costs.mean()), 0.0
    else:
        res = optimize_posterior(matrix, prior=prior, delta=delta, objective=objective)
        bound, q, emp, kl = res.bounds["kl"], np.asarray(res.q), res.emp_cost, res.kl
    return {
        "name": "data splitting (Veer et al. 2020)",
        "bound": float(bound),
        "emp_cost": float(emp),
        "kl": float(kl),
        "n_envs_total": n_prior + matrix.n_envs,
        "n_envs_prior": n_prior,
        "n_envs_bound": matrix.n_envs,
        "delta": float(delta),
        "q": q.tolist(),
        **families,
    }
