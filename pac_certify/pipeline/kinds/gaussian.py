"""``prior.policy = "gaussian"``: prior policy i is the ES distribution N(μ_i, diag σ_i²) (§V-B).

The prior is the uniform mixture P0 = Σ_i q0_i N(μ_i, σ_i²), the posterior P = Σ_i q_i N(μ_i, σ_i²)
(the argument, including KL(P‖P0) ≤ KL(q‖q0), is in ``pac_certify.gaussian_prior``).

1. The selection matrix: entry (i, j) is the mean cost of ``prior.draws`` draws of policy i on
   env j (seeds ``SELECTION_DRAWS_*``); it only chooses q (line 7's REP), never enters a bound.
2. A cell: q by ``optimize_posterior`` on it; then, with q fixed, fresh independent draws from the
   mixture — R per real env (``certify.posterior_draws``), L′ per held-out env
   (``certify.validation_draws``), seeds ``POSTERIOR_*`` used for nothing else — as resumable
   ``DrawUnit``s; certified by ``certify_sampled(..., kl=KL(q‖q0), per_env_draws=True)``: with
   probability ≥ 1 − δ − δ′ the mixture's expected cost on a new env is ≤ the bound. The baseline
   the same way from its own draws.
3. The certificate: the main cell's sampled certificate; the draws are ``sampled_costs.npy`` and
   ``sampled_costs_test.npy``, their mixture components ``sampled_components.npz``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ... import bounds
from ..._validate import check_probability_vector
from ...certificate import Certificate
from ...certification import certify_sampled
from ...gaussian_prior import GaussianMixture, component_draws, mean_rounded_up
from ...posterior import optimize_posterior
from ...store import npz_bytes
from .. import seeds
from ..context import RunContext
from ..units import DrawUnit, Unit, chunks, gather
from .base import Cell, CellPlan, CellResult, MainCertificate, PriorKind

__all__ = ["KL_NOTE", "GaussianPrior", "SampledCell"]

KL_NOTE = (
    "KL(sum_i q_i N(mu_i, sigma_i^2) || sum_i q0_i N(mu_i, sigma_i^2)) <= KL(q || q0) by the "
    "data-processing inequality (both mixtures push q and q0 through the same kernel "
    "i -> N(mu_i, sigma_i^2)); the certificate uses KL(q || q0), rounded up"
)


@dataclass(frozen=True)
class SampledCell:
    """One certified mixture posterior: q, its fresh draws and the settings of its bound."""

    q: np.ndarray  # m mixture weights (chosen on the prior-draw matrix)
    prior: np.ndarray  # q0, uniform
    kl: float  # KL(q‖q0), rounded up
    sampled_costs: np.ndarray  # R × N: row r, env j = one fresh draw from the mixture
    components: np.ndarray  # R × N: the component each draw came from
    validation_costs: np.ndarray | None  # L′ × N_test fresh draws on held-out envs
    validation_components: np.ndarray | None
    delta: float
    delta_prime: float

    def certify(self, **kwargs: Any) -> Certificate:
        """``certify_sampled`` of this cell (extra keyword arguments are passed on)."""
        return certify_sampled(
            self.sampled_costs,
            kl=self.kl,
            delta=self.delta,
            delta_prime=self.delta_prime,
            kind="kl",
            per_env_draws=True,
            q=self.q,
            prior=self.prior,
            validation_costs=self.validation_costs,
            **kwargs,
        )


def _choose_q(costs: np.ndarray, config: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, float]:
    """q by ``optimize_posterior`` on the prior-draw matrix; q0 uniform; KL(q‖q0) rounded up.

    KL is computed exactly as ``certify_sampled`` recomputes it from the recorded weights.
    """
    m = costs.shape[0]
    cert = config["certify"]
    prior = check_probability_vector(np.full(m, 1.0 / m), "prior")
    if m == 1:
        q = np.ones(1)
    else:
        res = optimize_posterior(
            costs, delta=cert["delta"], objective=cert["objective"], solver=cert["solver"]
        )
        q = check_probability_vector(res.q, "q")
    # the same operations as certify_sampled's check that KL(q‖q0) ≤ kl
    weights = check_probability_vector(q, "q")
    kl = float(bounds.kl_categorical(weights, check_probability_vector(prior, "prior")))
    return q, prior, kl


def _prior_bound(costs: np.ndarray, draws: int, n: int, delta: float, delta_prime: float) -> float:
    """The uniform prior's own sampled bound (q = q0, KL = 0) from the prior-draw matrix.

    q0 was fixed before these draws, and with equal weights the mean of the m·n·draws costs is
    a mean of independent [0, 1] variables with expectation C_S(P0).
    """
    m = costs.shape[0]
    # each entry is a correctly rounded mean of `draws` costs (relative error ≤ 2⁻⁵³): one more
    # relative 2⁻⁵² and an ulp keep the estimate above the exact mean of the raw draws
    emp = min(float(np.nextafter(mean_rounded_up(costs) * (1.0 + 2.0**-52), np.inf)), 1.0)
    return float(
        bounds.pac_bayes_sampled(emp, m * n * draws, 0.0, n, delta, delta_prime, kind="kl").value
    )


def _posterior_draw_units(
    ctx: RunContext,
    prefix: str,
    mixture: GaussianMixture,
    envs: Sequence[Any],
    rows: int,
    *,
    first_env: int,
    seed_key: tuple[int, ...],
) -> list[DrawUnit]:
    """Fresh draws from the mixture posterior: ``rows`` independent draws per env, row r on
    env j from ``SeedSequence(real.seed, (*seed_key, r, first_env + j))``."""
    seed = ctx.config["real"]["seed"]
    units = []
    for r in range(rows):
        for c, (a, b) in enumerate(chunks(len(envs), ctx.chunk_size)):
            drawn = [
                mixture.draw(entropy=seed, spawn_key=(*seed_key, r, j))
                for j in range(first_env + a, first_env + b)
            ]
            units.append(
                DrawUnit(
                    f"{prefix}/{r}/{c}",
                    ctx.factory,
                    np.stack([z for _, z in drawn]),
                    tuple(envs[a:b]),
                    np.array([i for i, _ in drawn], dtype=np.int64),
                )
            )
    return units


class GaussianPrior(PriorKind):
    """Prior policies that are the ES search distributions N(μ_i, diag σ_i²)."""

    name: ClassVar[str] = "gaussian"
    description: ClassVar[str] = (
        "prior policy i is the ES search distribution N(mu_i, diag sigma_i^2) of A(S_i)"
    )
    seed_domains = seeds.POLICY_DRAW_DOMAINS
    held_out_from_selection: ClassVar[bool] = False  # the posterior's own fresh draws
    figure_note: ClassVar[str] = ", its mean"
    task_methods: ClassVar[tuple[str, ...]] = ("rollout_pairs",)

    # ------------------------------------------------------------ 1. the selection matrix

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
        """``prior.draws`` draws of each prior policy i on each env (chunked as ``eval_units``);
        draw d of policy i on env j (global index ``first_env + j``) comes from
        ``SeedSequence(real.seed, (*seed_key, i, first_env + j))``."""
        draws = ctx.config["prior"]["draws"]
        seed = ctx.config["real"]["seed"]
        units: list[Unit] = []
        for i in range(means.shape[0]):
            for c, (a, b) in enumerate(chunks(len(envs), ctx.chunk_size)):
                params = np.concatenate(
                    [
                        component_draws(
                            means[i], stds[i], draws, entropy=seed, spawn_key=(*seed_key, i, j)
                        )
                        for j in range(first_env + a, first_env + b)
                    ]
                )
                pair_envs = tuple(env for env in envs[a:b] for _ in range(draws))
                components = np.full(len(pair_envs), i, dtype=np.int64)
                units.append(
                    DrawUnit(f"draws/{prefix}/{i}/{c}", ctx.factory, params, pair_envs, components)
                )
        return units

    def selection_matrix(
        self, ctx: RunContext, results: Mapping[str, Any], prefix: str, m: int, n: int
    ) -> np.ndarray:
        """Each entry the exact mean of its ``prior.draws`` costs."""
        draws = ctx.config["prior"]["draws"]
        out = np.empty((m, n))
        for i in range(m):
            for c, (a, b) in enumerate(chunks(n, ctx.chunk_size)):
                costs = results[f"draws/{prefix}/{i}/{c}"]["costs"].reshape(b - a, draws)
                out[i, a:b] = [math.fsum(row) / draws for row in costs.tolist()]
        return out

    def baseline_prior_arrays(self, means: np.ndarray, stds: np.ndarray) -> dict[str, np.ndarray]:
        return {"mean": means, "std": stds}

    # ------------------------------------------------------------ 2. certifying the cells

    def plan_cell(self, ctx: RunContext, cell: Cell) -> CellPlan:
        """Choose q, then plan R fresh draws per real env and L′ per held-out env."""
        cert = ctx.config["certify"]
        q, prior, kl = _choose_q(cell.selection, ctx.config)
        mixture = GaussianMixture(q, cell.means, cell.stds)
        real_units = _posterior_draw_units(
            ctx, f"{cell.key}/real", mixture, cell.envs, cert["posterior_draws"],
            first_env=cell.n_prior, seed_key=cell.draw_seeds[0],
        )  # fmt: skip
        test_units = _posterior_draw_units(
            ctx, f"{cell.key}/test", mixture, cell.test_envs, cert["validation_draws"],
            first_env=0, seed_key=cell.draw_seeds[1],
        )  # fmt: skip
        return CellPlan(units=tuple(real_units + test_units), state=(q, prior, kl))

    def _sampled(
        self, ctx: RunContext, cell: Cell, plan: CellPlan, results: Mapping[str, Any]
    ) -> SampledCell:
        cert, size = ctx.config["certify"], ctx.chunk_size
        rows, val_rows = cert["posterior_draws"], cert["validation_draws"]
        n, n_test = cell.n_bound, len(cell.test_envs)
        q, prior, kl = plan.state
        real, test = f"{cell.key}/real", f"{cell.key}/test"
        return SampledCell(
            q=q,
            prior=prior,
            kl=kl,
            sampled_costs=gather(results, real, rows, n, size),
            components=gather(results, real, rows, n, size, "components"),
            validation_costs=gather(results, test, val_rows, n_test, size) if n_test else None,
            validation_components=gather(results, test, val_rows, n_test, size, "components")
            if n_test
            else None,
            delta=cert["delta"],
            delta_prime=cert["delta_prime"],
        )

    def certify_cell(
        self, ctx: RunContext, cell: Cell, plan: CellPlan, results: Mapping[str, Any]
    ) -> CellResult:
        sampled = self._sampled(ctx, cell, plan, results)
        c = sampled.certify(created="")
        return CellResult(
            bound=float(c.bound),
            emp_cost=float(c.emp_cost),
            kl=float(c.kl),
            prior_bound=_prior_bound(
                cell.selection,
                ctx.config["prior"]["draws"],
                cell.n_bound,
                sampled.delta,
                sampled.delta_prime,
            ),
            test_cost=None if not c.validation else float(c.validation["emp_cost"]),
            delta=float(c.delta),
            state=sampled,
        )

    def certify_baseline(
        self, ctx: RunContext, cell: Cell, plan: CellPlan, results: Mapping[str, Any]
    ) -> dict[str, Any]:
        c = self._sampled(ctx, cell, plan, results).certify(created="")
        return {
            "name": "data splitting (Veer et al. 2020)",
            "bound": float(c.bound),
            "bound_kind": c.bound_kind,
            "emp_cost": float(c.emp_cost),
            "kl": float(c.kl),
            "n_envs_total": cell.n_envs,
            "n_envs_prior": cell.n_prior,
            "n_envs_bound": cell.n_bound,
            "delta": float(c.delta),  # total: δ + δ′, rounded up
            "delta_prime": ctx.config["certify"]["delta_prime"],
            "delta_split": dict(c.delta_split),
            "posterior_draws": ctx.config["certify"]["posterior_draws"],
            "n_samples": int(c.sampled["n_samples"]),  # posterior_draws · n_envs_bound
            "emp_cost_bound": float(c.sampled["emp_cost_bound"]),  # sample convergence at δ′
            "q": c.q,
            "test_cost": None if not c.validation else float(c.validation["emp_cost"]),
            "prior_sha256": cell.prior_sha256,
        }

    # ------------------------------------------------------------ 3. the certificate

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
        store, config = ctx.store, ctx.config
        main: SampledCell = result.state
        components = {"real": main.components}
        if main.validation_components is not None:
            components["test"] = main.validation_components
        components_sha = store.write_file("sampled_components.npz", npz_bytes(components))
        inputs = {
            "costs": {
                "path": "sampled_costs.npy",
                "sha256": store.write_npy("sampled_costs.npy", main.sampled_costs),
            },
            "selection_costs": dict(files["costs"]),
            "prior_test_costs": dict(files["test_costs"]),
        }
        if main.validation_costs is not None:
            inputs["validation_costs"] = {
                "path": "sampled_costs_test.npy",
                "sha256": store.write_npy("sampled_costs_test.npy", main.validation_costs),
            }
        cert = config["certify"]
        sampled_posterior = {
            "posterior": "mixture sum_i q_i N(mu_i, diag sigma_i^2) of the m Gaussian prior "
            "policies (ES mean and std of each synthetic dataset)",
            "prior": "uniform mixture (q0 = 1/m), frozen before the real environments",
            "selection": "q = optimize_posterior on costs.npy (prior.draws draws of each prior "
            "policy per real environment), used only to choose q",
            "kl": KL_NOTE,
            "draws": "for every real environment and r = 1..posterior_draws: i ~ q, "
            "z = mu_i + sigma_i * eps, eps ~ N(0, I), fresh seeds drawn after q was fixed",
            "prior_draws": config["prior"]["draws"],
            "posterior_draws": cert["posterior_draws"],
            "validation_draws": cert["validation_draws"],
            "delta": cert["delta"],
            "delta_prime": cert["delta_prime"],
            "components_file": "sampled_components.npz",
            "components_sha256": components_sha,
        }
        certificate = main.certify(
            comparisons=comparisons,
            provenance={**provenance, "sampled_posterior": sampled_posterior},
            inputs=inputs,
            created=store.created,
        )
        return MainCertificate(certificate, main.sampled_costs, main.validation_costs)
