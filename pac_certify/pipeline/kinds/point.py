"""``prior.policy = "point"``: prior policy i is the ES mean μ_i = A(Ŝ_i) (Alg. 1 as written).

1. The selection matrix is the cost matrix itself: C[i, j] = C(π_{μ_i}, E_j), one rollout each
   (the paper's cost vector C of line 7, per environment).
2. A cell is certified exactly from it, as the main certificate is: ``certification.certify``
   (q by the REP of line 7, the tightest PAC-Bayes bound at δ — Theorem 2: the prior was frozen
   before S was drawn — with the bound families of ``[certify] family`` on the task's declared
   ``cost_grid``); the baseline by ``certification.data_splitting_baseline`` on its split, with
   the same families.
3. The certificate is ``certification.certify`` of the main cell's m×N matrix, with the
   held-out matrix as validation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from ... import bounds
from ...certification import certify, data_splitting_baseline
from ...tasks import check_cost_grid_of
from ..context import RunContext
from ..stats import exact_mean, held_out_cost
from ..units import Unit, eval_units, gather
from .base import Cell, CellPlan, CellResult, MainCertificate, PriorKind, policy_name

__all__ = ["PointPrior"]


def bound_families(ctx: RunContext) -> dict[str, Any]:
    """``family`` and ``cost_grid`` for ``certify``: the ``[certify] family`` key ("": certify's
    default) and the task's declared cost grid (``Task.cost_grid``; None without one)."""
    family = ctx.config["certify"]["family"]
    return {"family": family or None, "cost_grid": check_cost_grid_of(ctx.task)}


class PointPrior(PriorKind):
    """Fixed prior policies: the ES means μ_i."""

    name: ClassVar[str] = "point"
    description: ClassVar[str] = "prior policy i is the ES mean mu_i = A(S_i) (a fixed policy)"

    def selection_units(
        self,
        ctx: RunContext,
        prefix: str,
        means: np.ndarray,
        stds: np.ndarray,
        envs: Sequence[Any],
        *,
        first_env: int,
        seed_key: tuple[int, ...],
    ) -> list[Unit]:
        return eval_units(ctx.factory, prefix, means, envs, ctx.chunk_size)

    def selection_matrix(
        self, ctx: RunContext, results: Mapping[str, Any], prefix: str, m: int, n: int
    ) -> np.ndarray:
        return gather(results, prefix, m, n, ctx.chunk_size)

    def baseline_prior_arrays(self, means: np.ndarray, stds: np.ndarray) -> dict[str, np.ndarray]:
        return {"mean": means}

    def certify_cell(
        self, ctx: RunContext, cell: Cell, plan: CellPlan, results: Mapping[str, Any]
    ) -> CellResult:
        cert = ctx.config["certify"]
        delta, n = cert["delta"], cell.n_bound
        res = certify(
            np.ascontiguousarray(cell.selection),
            delta=delta,
            objective=cert["objective"],
            solver=cert["solver"],
            bound_vs_n=False,
            **bound_families(ctx),
        )
        at_prior = exact_mean(cell.selection)  # Ĉ(q0) for the uniform prior
        prior_bound = min(
            float(fn(at_prior, 0.0, n, delta))
            for fn in (
                bounds.pac_bayes_kl,
                bounds.pac_bayes_quadratic,
                bounds.pac_bayes_mcallester,
            )
        )
        held_out = cell.held_out
        return CellResult(
            bound=float(res.bound),
            emp_cost=float(res.emp_cost),
            kl=float(res.kl),
            prior_bound=prior_bound,
            test_cost=None if held_out is None else held_out_cost(np.asarray(res.q), held_out),
            delta=delta,
        )

    def certify_baseline(
        self, ctx: RunContext, cell: Cell, plan: CellPlan, results: Mapping[str, Any]
    ) -> dict[str, Any]:
        cert = ctx.config["certify"]
        res = data_splitting_baseline(
            cell.selection,
            n_prior_envs=cell.n_prior,
            delta=cert["delta"],
            objective=cert["objective"],
            **bound_families(ctx),
        )
        res["test_cost"] = held_out_cost(np.asarray(res["q"]), cell.held_out)
        res["prior_sha256"] = cell.prior_sha256
        return res

    def certificate(
        self,
        ctx: RunContext,
        cell: Cell,
        result: CellResult,
        *,
        files: Mapping[str, Mapping[str, str]],
        comparisons: Mapping[str, Any],
        provenance: Mapping[str, Any],
    ) -> MainCertificate:
        cert = ctx.config["certify"]
        costs, test = cell.selection, cell.held_out
        has_test = test is not None and test.shape[1] > 0
        return MainCertificate(
            certify(
                np.ascontiguousarray(costs),
                delta=cert["delta"],
                objective=cert["objective"],
                solver=cert["solver"],
                policy_names=[policy_name(i) for i in range(costs.shape[0])],
                validation_costs=np.ascontiguousarray(test) if has_test else None,
                comparisons=comparisons,
                provenance=provenance,
                # no held-out environments (real.n_test = 0): no validation input to re-read
                inputs={"costs": files["costs"]}
                | ({"validation_costs": files["test_costs"]} if has_test else {}),
                created=ctx.store.created,
                **bound_families(ctx),
            )
        )
