"""Certify every cell of a run with Gaussian prior policies (``prior.policy = "gaussian"``).

For each (generator point p, N) of the run and for the data-splitting baseline at each N:

1. choose q with ``optimize_posterior`` on the matrix of prior-policy draws (``CostTables``);
2. with q fixed, draw fresh independent policies from the mixture Σ q_i N(μ_i, σ_i²): R per real
   environment (``certify.posterior_draws``) and L′ per held-out one
   (``certify.validation_draws``), in seed domains used for nothing else;
3. certify with ``certify_sampled(..., kl=KL(q‖q0), per_env_draws=True)``: with probability
   ≥ 1 − δ − δ′ the mixture's expected cost on a new environment is ≤ the bound
   (``pac_certify.gaussian_prior`` gives the argument, including KL(P‖P0) ≤ KL(q‖q0)).

The fresh draws are ordinary work units (``DrawUnit``) in the run store, so they are resumable and
bitwise identical on every backend; a stored unit is reused only for exactly the same draws.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import bounds
from ._validate import check_probability_vector
from .certificate import Certificate
from .certification import certify_sampled
from .gaussian_prior import GaussianMixture, mean_rounded_up
from .pipeline import (
    SEED_BASELINE_POSTERIOR_REAL,
    SEED_BASELINE_POSTERIOR_TEST,
    SEED_POSTERIOR_REAL,
    SEED_POSTERIOR_TEST,
    CostTables,
    SweepPoint,
    _chunks,
    _mean,
    _Runner,
)
from .posterior import optimize_posterior
from .store import npz_bytes

__all__ = ["GaussianCells", "SampledCell", "certify_cells"]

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


@dataclass(frozen=True)
class GaussianCells:
    """The certified cells of a run: the sweep rows, the baseline, the main cell."""

    sweep: tuple[SweepPoint, ...]
    baseline_by_n: Mapping[int, dict[str, Any]]
    main: SampledCell
    provenance: dict[str, Any]
    n_rollouts: int
    seconds: float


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


def certify_cells(runner: _Runner, tables: CostTables) -> GaussianCells:
    """Choose q, draw fresh posterior samples (resumable units) and certify every cell."""
    t0 = time.perf_counter()
    config = runner.config
    cert = config["certify"]
    delta, delta_prime = cert["delta"], cert["delta_prime"]
    rows, val_rows = cert["posterior_draws"], cert["validation_draws"]
    draws = config["prior"]["draws"]
    size = config["execution"]["chunk_size"]
    real_specs = runner.store.read_json("envs/real.json")["specs"]
    test_specs = runner.store.read_json("envs/test.json")["specs"]
    n_test = len(test_specs)

    plans: list[dict[str, Any]] = []
    units = []

    def plan(key: str, costs, means, stds, envs, first_env, seeds, extra) -> None:
        q, prior, kl = _choose_q(costs, config)
        mixture = GaussianMixture(q, means, stds)
        real_units = runner.posterior_draw_units(
            f"{key}/real", mixture, envs, rows, first_env=first_env, seed_key=seeds[0]
        )
        test_units = runner.posterior_draw_units(
            f"{key}/test", mixture, test_specs, val_rows, first_env=0, seed_key=seeds[1]
        )
        units.extend(real_units + test_units)
        plans.append({"key": key, "q": q, "prior": prior, "kl": kl, "n": len(envs), **extra})

    for p in range(len(tables.generator_points)):
        for n in tables.n_envs_values:
            plan(
                f"posterior/p{p}/N{n}",
                tables.real_costs[p][:, :n],
                tables.prior_means[p],
                tables.prior_stds[p],
                real_specs[:n],
                0,
                ((SEED_POSTERIOR_REAL, p, n), (SEED_POSTERIOR_TEST, p, n)),
                {"p": p, "n_envs": n},
            )
    for b in tables.baseline:
        plan(
            f"posterior/baseline/N{b.n_envs}",
            b.costs,
            b.means,
            b.stds,
            real_specs[b.n_prior : b.n_envs],
            b.n_prior,
            ((SEED_BASELINE_POSTERIOR_REAL, b.n_envs), (SEED_BASELINE_POSTERIOR_TEST, b.n_envs)),
            {"baseline": b},
        )
    results = runner.run_units("posterior draws", units)

    cells: dict[str, SampledCell] = {}
    for item in plans:
        key, n = item["key"], item["n"]
        cells[key] = SampledCell(
            q=item["q"],
            prior=item["prior"],
            kl=item["kl"],
            sampled_costs=runner.gather(results, f"{key}/real", rows, n, size),
            components=_gather_components(results, f"{key}/real", rows, n, size),
            validation_costs=runner.gather(results, f"{key}/test", val_rows, n_test, size)
            if n_test
            else None,
            validation_components=_gather_components(results, f"{key}/test", val_rows, n_test, size)
            if n_test
            else None,
            delta=delta,
            delta_prime=delta_prime,
        )

    baseline_by_n: dict[int, dict[str, Any]] = {}
    for item in plans:
        if "baseline" not in item:
            continue
        b = item["baseline"]
        c = cells[item["key"]].certify(created="")
        baseline_by_n[b.n_envs] = {
            "name": "data splitting (Veer et al. 2020)",
            "bound": float(c.bound),
            "bound_kind": c.bound_kind,
            "emp_cost": float(c.emp_cost),
            "kl": float(c.kl),
            "n_envs_total": b.n_envs,
            "n_envs_prior": b.n_prior,
            "n_envs_bound": b.n_envs - b.n_prior,
            "delta": float(c.delta),  # total: δ + δ′, rounded up
            "delta_prime": delta_prime,
            "delta_split": dict(c.delta_split),
            "posterior_draws": rows,
            "n_samples": int(c.sampled["n_samples"]),  # posterior_draws · n_envs_bound
            "emp_cost_bound": float(c.sampled["emp_cost_bound"]),  # sample convergence at δ′
            "q": c.q,
            "test_cost": None if not c.validation else float(c.validation["emp_cost"]),
            "prior_sha256": b.prior_sha256,
        }

    sweep = []
    main = None
    n_main = config["real"]["n_envs"]
    for item in plans:
        if "baseline" in item:
            continue
        p, n = item["p"], item["n_envs"]
        cell = cells[item["key"]]
        c = cell.certify(created="")
        test = tables.test_costs[p]
        base = baseline_by_n.get(n)
        sweep.append(
            SweepPoint(
                generator=dict(tables.generator_points[p]),
                n_envs=n,
                bound=float(c.bound),
                emp_cost=float(c.emp_cost),
                kl=float(c.kl),
                prior_bound=_prior_bound(tables.real_costs[p][:, :n], draws, n, delta, delta_prime),
                test_cost=None if not c.validation else float(c.validation["emp_cost"]),
                prior_test_cost=_mean(test) if n_test else None,
                best_prior_test_cost=min(_mean(row) for row in test) if n_test else None,
                baseline_bound=None if base is None else base["bound"],
                baseline_emp_cost=None if base is None else base["emp_cost"],
                baseline_test_cost=None if base is None else base["test_cost"],
                delta=float(c.delta),
            )
        )
        if p == 0 and n == n_main:
            main = cell
    if main is None:  # pragma: no cover - real.n_envs is always one of n_envs_values()
        raise RuntimeError("internal error: no cell for real.n_envs")
    components = {"real": main.components}
    if main.validation_components is not None:
        components["test"] = main.validation_components
    components_sha = runner.store.write_file("sampled_components.npz", npz_bytes(components))
    provenance = {
        "posterior": "mixture sum_i q_i N(mu_i, diag sigma_i^2) of the m Gaussian prior "
        "policies (ES mean and std of each synthetic dataset)",
        "prior": "uniform mixture (q0 = 1/m), frozen before the real environments",
        "selection": "q = optimize_posterior on costs.npy (prior.draws draws of each prior "
        "policy per real environment), used only to choose q",
        "kl": KL_NOTE,
        "draws": "for every real environment and r = 1..posterior_draws: i ~ q, "
        "z = mu_i + sigma_i * eps, eps ~ N(0, I), fresh seeds drawn after q was fixed",
        "prior_draws": draws,
        "posterior_draws": rows,
        "validation_draws": val_rows,
        "delta": delta,
        "delta_prime": delta_prime,
        "components_file": "sampled_components.npz",
        "components_sha256": components_sha,
    }
    n_rollouts = sum(len(u.envs) for u in units)
    return GaussianCells(
        sweep=tuple(sweep),
        baseline_by_n=baseline_by_n,
        main=main,
        provenance=provenance,
        n_rollouts=n_rollouts,
        seconds=time.perf_counter() - t0,
    )


def _gather_components(
    results: Mapping[str, Any], prefix: str, rows: int, n: int, size: int
) -> np.ndarray:
    out = np.empty((rows, n), dtype=np.int64)
    for r in range(rows):
        for c, (a, b) in enumerate(_chunks(n, size)):
            out[r, a:b] = results[f"{prefix}/{r}/{c}"]["components"]
    return out
