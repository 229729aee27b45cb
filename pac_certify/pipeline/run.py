"""Alg. 1 end to end (lines 1-8): the orchestration of the stages, on one screen.

prior (lines 4-6, ``priors``) → S and the cost tables (line 1 and line 7's C, ``evaluate``) →
q and the bound for every cell (line 7, ``certify``) → the certificate of the main cell, the
task's pictures, ``result.json``. Each stage stores its units as they finish, so a re-run of
the same config in the same folder resumes.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .. import __version__
from ..config import RunConfig
from ..errors import InvalidInputError
from ..executors import Executor
from ..figures import illustrate_policy
from ..store import RunStore
from . import seeds
from .certify import certify_cells, comparisons
from .context import RunContext
from .evaluate import CostTables, cost_tables
from .kinds import PriorKind, policy_name, prior_kind
from .priors import algorithm_record, check_generator_keys
from .result import RunResult
from .stats import exact_mean
from .units import Progress

__all__ = ["check_runnable", "freeze_prior_only", "run_pipeline"]


def check_runnable(config: RunConfig, task: Any) -> None:
    """What can be refused before a run folder exists: the generator keys of every point and
    the task methods the kind of prior policy calls (``task`` is built from the config)."""
    check_generator_keys(task, config.generator_points())
    kind = prior_kind(config["prior"]["policy"])
    missing = [name for name in kind.task_methods if not callable(getattr(task, name, None))]
    if missing:
        raise InvalidInputError(
            f"prior.policy = {kind.name!r} needs task.{missing[0]}, which task "
            f"{config['task']!r} does not have"
        )


def _provenance(ctx: RunContext, kind: PriorKind, tables: CostTables) -> dict[str, Any]:
    config = ctx.config
    return {
        "pipeline": "generative-model prior (Alg. 1 of the paper)",
        "prior_policy": kind.name,
        "prior_policy_description": kind.description,
        "algorithm": algorithm_record(ctx, tables.prior),
        "config": config.to_dict(),
        "config_hash": config.hash,
        "config_sources": list(config.sources),
        "task_fingerprint": dict(ctx.fingerprint),
        "run_created": ctx.store.created,
        "prior": dict(tables.prior),
        "real_envs": dict(tables.real_envs),
        "test_envs": dict(tables.test_envs),
        "seed_scheme": seeds.describe(seeds.SEED_DOMAINS[:6] + kind.seed_domains),
        "prior_frozen_before_real_envs": tables.prior["frozen"] < tables.real_envs["created"],
        "pac_certify_version": __version__,
    }


def run_pipeline(
    config: RunConfig,
    *,
    task_factory: Callable[[], Any],
    executor: Executor,
    store: RunStore,
    progress: Progress | None = None,
    log: Callable[[str], None] | None = None,
) -> RunResult:
    """Alg. 1 end to end: costs (``compute_costs``), then posterior, certificate and comparisons.

    The main certificate is for the first generator setting (``[generator]``) at N =
    ``real.n_envs``, with the held-out costs as validation and the sweep and baseline tables as
    ``comparisons``. Writes ``costs.npy``, ``costs_test.npy``, ``certificate.json`` and
    ``result.json`` into the run folder, and the task's pictures (``Task.illustrate``) under
    ``figures/``.

    Guarantee with ``prior.policy = "point"`` (Theorem 2 of the paper): with probability ≥ 1 − δ
    over the N real environments, the posterior's expected cost is ≤ the bound, because the prior
    (datasets, warm starts, ES seeds, parameters) was frozen and hashed before S was sampled.
    With ``"gaussian"`` the posterior is a mixture of the Gaussian prior policies, its empirical
    cost is estimated from fresh draws, and the guarantee holds with probability ≥ 1 − δ − δ′
    (see ``pac_certify.gaussian_prior``); the draws are written as ``sampled_costs.npy`` and
    ``sampled_costs_test.npy``.
    """
    t_start = time.perf_counter()
    ctx = RunContext.open(config, task_factory, executor, store, progress, log)
    kind = prior_kind(config["prior"]["policy"])
    tables = cost_tables(ctx, kind)
    t0 = time.perf_counter()
    cells = certify_cells(ctx, kind, tables)
    n_main, n_test = config["real"]["n_envs"], tables.test_costs[0].shape[1]
    costs = np.ascontiguousarray(cells.main.selection)
    test_costs = np.ascontiguousarray(cells.main.held_out)
    files = {
        "costs": {"path": "costs.npy", "sha256": store.write_npy("costs.npy", costs)},
        "test_costs": {
            "path": "costs_test.npy",
            "sha256": store.write_npy("costs_test.npy", test_costs),
        },
    }
    made = kind.certificate(
        ctx,
        cells.main,
        cells.main_result,
        files=files,
        comparisons=comparisons(cells, tables, n_main),
        provenance=_provenance(ctx, kind, tables),
    )
    certificate = made.certificate
    # pictures of the posterior's highest-weight prior policy on the first held-out environment
    best = int(np.argmax(np.asarray(certificate.q)))
    specs = store.read_json("envs/test.json" if n_test else "envs/real.json")["specs"]
    figures = illustrate_policy(
        ctx.task,
        tables.prior_means[0][best],
        specs[0],
        store,
        context=f"the posterior's highest-weight prior policy ({policy_name(best)}, q = "
        f"{certificate.q[best]:.3g}{kind.figure_note}) on the first "
        f"{'held-out' if n_test else 'real'} environment",
        log=ctx.log,
    )
    if figures:
        certificate = dataclasses.replace(
            certificate, comparisons={**certificate.comparisons, "figures": figures}
        )
    store.write_file("certificate.json", (certificate.to_json() + "\n").encode())
    timings = dict(tables.timings)
    if cells.n_rollouts:
        timings["posterior_draws"] = cells.seconds
    timings["certify"] = time.perf_counter() - t0 - timings.get("posterior_draws", 0.0)
    timings["compute"] = ctx.units.compute_seconds
    timings["total"] = time.perf_counter() - t_start
    computed = ctx.units.rollouts_computed
    stats = store.stats
    result = RunResult(
        run_dir=str(store.root),
        config=config.to_dict(),
        config_hash=config.hash,
        certificate=certificate,
        costs=costs,
        test_costs=test_costs,
        sweep=cells.sweep,
        initial_test_cost=exact_mean(tables.initial_test_costs) if n_test else None,
        prior_test_costs=tuple(exact_mean(row) for row in test_costs) if n_test else (),
        timings=timings,
        n_rollouts=tables.n_rollouts + cells.n_rollouts,
        n_rollouts_computed=computed,
        rollouts_per_s=computed / timings["compute"] if computed and timings["compute"] else None,
        units={
            "computed": len(stats.computed),
            "reused": stats.reused,
            "corrupt": len(stats.corrupt),
        },
        tables=tables,
        sampled_costs=made.sampled_costs,
        sampled_test_costs=made.sampled_test_costs,
        figures=tuple(f["path"] for f in figures),
    )
    store.write_json("result.json", result.summary())
    return result


def freeze_prior_only(
    config: RunConfig,
    *,
    task_factory: Callable[[], Any],
    executor: Executor,
    store: RunStore,
    progress: Progress | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Alg. 1's lines 4-6 only: train, freeze and hash the prior, then stop — before any real
    environment is drawn — so that a commitment to it (``pac-certify commit-prior``) can be
    handed to an auditor first. Running ``run_pipeline`` on the same folder later resumes from
    the frozen prior. Returns the prior index (``prior/index.json``)."""
    from .priors import freeze_priors

    ctx = RunContext.open(config, task_factory, executor, store, progress, log)
    return dict(freeze_priors(ctx, config.generator_points()).index)
