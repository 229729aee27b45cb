"""The prior of Alg. 1: datasets → algorithm A → frozen, hashed prior (lines 4-6).

For every generator setting g (``generator`` and the sweep's grid points):

1. sample m synthetic datasets Ŝ_1..Ŝ_m ~ D_gen(g)^l (line 5; seeds ``seeds.DATASET``);
2. run the deterministic algorithm A on each (line 4): ES (``pac_certify.es``) with a fixed seed
   (``seeds.ES``), started from the task's initial parameters or, with ``prior.warm_start``, from
   ``Task.warm_start(g)`` — computed from g alone, before any real environment exists;
3. **freeze** the prior: datasets, parameters, warm starts, their SHA-256 and creation times go
   into the run folder (``prior/``, indexed by ``prior/index.json``) *before* any real
   environment is sampled — the PAC-Bayes prior (q0 uniform over the m policies, line 6) must
   not depend on S. A damaged prior is refused once real environments exist.

``algorithm_record`` describes A for the certificate (``provenance.algorithm``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import __version__
from ..errors import InvalidInputError
from ..store import json_sha256, npz_bytes, read_npz_bytes, utc_now
from . import seeds
from .context import RunContext
from .units import ESUnit, WarmStartUnit, params_sha256, run_unit

__all__ = [
    "FrozenPrior",
    "algorithm_record",
    "check_generator_keys",
    "freeze_priors",
    "synthetic_datasets",
]

INDEX = "prior/index.json"
A_NAME = (
    "evolution strategies (SNES, antithetic sampling, rank utilities; pac_certify.es) with a "
    "fixed seed per dataset"
)
FROM_INITIAL = "ES from the task's initial parameters (Task.initial_params)"
#: what A returns, by ``es.select`` (``pac_certify.es.train_es``)
OUTPUT = {
    "best": (
        "the ES iterate (μ_t, σ_t), t = 0..iterations, with the lowest loss on all l "
        "environments of its own dataset Ŝ_i (t = 0 is the start itself; the latest on ties)"
    ),
    "last": "the last ES iterate",
}


@dataclass(frozen=True)
class FrozenPrior:
    """The frozen prior of every generator point, as read back from the run folder."""

    index: dict[str, Any]  # prior/index.json plus its own "sha256"
    params: tuple[dict[str, np.ndarray], ...]  # per point: mean, std, loss_history, selected, …
    starts: tuple[np.ndarray, ...]  # per point: where ES started (warm start or θ_0)

    @property
    def means(self) -> tuple[np.ndarray, ...]:
        return tuple(p["mean"] for p in self.params)

    @property
    def stds(self) -> tuple[np.ndarray, ...]:
        return tuple(p["std"] for p in self.params)


def check_generator_keys(task: Any, points: Sequence[Mapping[str, Any]]) -> None:
    """Every generator key must be a keyword of ``task.sample_generated``."""
    known = dict(getattr(task, "generator_defaults", {}) or {})
    for point in points:
        unknown = sorted(set(point) - set(known))
        if unknown:
            raise InvalidInputError(
                f"unknown generator parameter {unknown[0]!r} for task {task.name!r} "
                f"(known: {', '.join(sorted(known)) or 'none'})"
            )


def synthetic_datasets(ctx: RunContext, generator: Mapping[str, Any]) -> list[list[Any]]:
    """Ŝ_1..Ŝ_m ~ D_gen(generator)^l (Alg. 1, line 5): env j of dataset i from ``seeds.DATASET``."""
    m, l, seed = (ctx.config["prior"][k] for k in ("m", "l", "seed"))
    return [
        [ctx.task.sample_generated(seeds.DATASET.rng(seed, i, j), **generator) for j in range(l)]
        for i in range(m)
    ]


def _initial(ctx: RunContext) -> np.ndarray:
    return np.asarray(ctx.task.initial_params(), dtype=np.float64)


def _warm_starts(ctx: RunContext, points: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Run (or reload) ``Task.warm_start`` of every point; nothing here sees a real env."""
    units = [
        WarmStartUnit(f"prior/p{p}/warm_start", ctx.factory, dict(g)) for p, g in enumerate(points)
    ]
    results = ctx.units.run("warm start", units)
    return [results[u.key] for u in units]


def _freeze_point(
    ctx: RunContext,
    folder: str,
    generator: Mapping[str, Any],
    datasets: list[list[Any]],
    rows: list[Mapping[str, np.ndarray]],
    warm: Mapping[str, np.ndarray] | None,
) -> dict[str, Any]:
    store = ctx.store
    created = utc_now()
    datasets_sha = store.write_json(f"{folder}/datasets.json", datasets)
    keys = ("mean", "std", "loss_history", "selected")
    params = {k: np.stack([r[k] for r in rows]) for k in keys}
    params["population_loss"] = np.stack([r["population_loss"] for r in rows])
    params_sha = store.write_file(f"{folder}/params.npz", npz_bytes(params))
    record = {
        "generator": dict(generator),
        "m": len(datasets),
        "l": len(datasets[0]),
        "policy_dim": ctx.dim,
        "datasets_file": f"{folder}/datasets.json",
        "datasets_sha256": datasets_sha,
        "datasets_content_sha256": json_sha256(datasets),
        "params_file": f"{folder}/params.npz",
        "params_sha256": params_sha,
        "created": created,
    }
    if warm is not None:
        file = f"{folder}/warm_start.npz"
        record["warm_start"] = {
            "description": str(warm["description"]),
            "sha256": str(warm["sha256"]),
            "params_sha256": params_sha256(warm["params"]),
            "n_rollouts": int(warm["n_rollouts"]),
            "file": file,
            "file_sha256": store.write_file(file, npz_bytes({"params": warm["params"]})),
        }
    return record


def _files(record: Mapping[str, Any]) -> list[tuple[str, str]]:
    files = [(record[f"{k}_file"], record[f"{k}_sha256"]) for k in ("datasets", "params")]
    if "warm_start" in record:
        files.append((record["warm_start"]["file"], record["warm_start"]["file_sha256"]))
    return files


def _intact(ctx: RunContext, index: Mapping[str, Any]) -> bool:
    for record in index.get("points", []):
        for file, sha in _files(record):
            if ctx.store.sha256_of(file) != sha or ctx.store.read_file(file) is None:
                return False
    return True


def _read_npz(ctx: RunContext, file: str) -> dict[str, np.ndarray]:
    data = ctx.store.read_file(file)
    if data is None:
        raise InvalidInputError(f"the frozen prior file {file} is damaged")
    return read_npz_bytes(data)


def _load(ctx: RunContext, index: dict[str, Any]) -> FrozenPrior:
    records = index["points"]
    params = tuple(_read_npz(ctx, r["params_file"]) for r in records)
    starts = tuple(
        _read_npz(ctx, r["warm_start"]["file"])["params"] if "warm_start" in r else _initial(ctx)
        for r in records
    )
    return FrozenPrior(index=index, params=params, starts=starts)


def algorithm_record(ctx: RunContext, index: Mapping[str, Any]) -> dict[str, Any]:
    """What algorithm A was: ES settings, where ES started and what it returned
    (``provenance.algorithm``)."""
    record: dict[str, Any] = {
        "name": A_NAME,
        "es": ctx.es.to_dict(),
        "output": OUTPUT[ctx.es.select],
    }
    warm = [(r["generator"], r["warm_start"]) for r in index["points"] if "warm_start" in r]
    if not warm:
        record["start"] = FROM_INITIAL
        return record
    record["start"] = (
        "ES from the task's warm start for each generator setting (Task.warm_start), computed "
        "from the generator parameters only, before any real environment was sampled"
    )
    record["warm_starts"] = [
        {"generator": dict(g), **{k: w[k] for k in ("description", "sha256", "params_sha256")}}
        for g, w in warm
    ]
    return record


def _es_unit(
    ctx: RunContext, p: int, i: int, datasets: list[list[Any]], start: np.ndarray
) -> ESUnit:
    """Algorithm A on dataset i of generator point p (line 4), with its fixed seed."""
    seed = ctx.config["prior"]["seed"]
    return ESUnit(
        f"prior/p{p}/es/{i}", ctx.factory, tuple(datasets[i]), seed, seeds.ES.key(i), ctx.es, start
    )


_ES_KEYS = ("mean", "std", "loss_history", "population_loss", "selected")


def _same_as_frozen(
    arrays: Mapping[str, np.ndarray] | None, params: Mapping[str, Any], i: int
) -> bool:
    return arrays is not None and all(
        k in arrays and np.array_equal(arrays[k], params[k][i]) for k in _ES_KEYS
    )


def _check_es_units(
    ctx: RunContext, points: Sequence[Mapping[str, Any]], prior: FrozenPrior
) -> None:
    """On resume: every ES unit of the frozen prior must still be the file the manifest hashed
    and hold the frozen numbers. A missing, damaged or different one is recomputed (A is
    deterministic and sees only its synthetic dataset, never a real environment) and must
    reproduce the frozen prior bit for bit: then it is restored, else the run is refused."""
    m = ctx.config["prior"]["m"]
    damaged = [
        (p, i)
        for p in range(len(points))
        for i in range(m)
        if not _same_as_frozen(ctx.store.load_unit(f"prior/p{p}/es/{i}"), prior.params[p], i)
    ]
    if not damaged:
        return
    keys = ", ".join(f"prior/p{p}/es/{i}" for p, i in damaged[:3])
    ctx.log(
        f"prior: {len(damaged)} ES unit(s) of the frozen prior ({keys}) are missing, damaged or "
        "differ from it; recomputing them to check the frozen prior"
    )
    datasets = {}
    for p in sorted({p for p, _ in damaged}):
        datasets[p] = synthetic_datasets(ctx, points[p])
        if json_sha256(datasets[p]) != prior.index["points"][p]["datasets_content_sha256"]:
            raise InvalidInputError(
                f"{ctx.store.root}: the task no longer draws the frozen prior's synthetic "
                f"datasets of generator point {p}; the run cannot be checked or resumed"
            )
    units = [_es_unit(ctx, p, i, datasets[p], prior.starts[p]) for p, i in damaged]
    for k, out in ctx.units.executor.map(run_unit, units):
        p, i = damaged[k]
        if not _same_as_frozen(out, prior.params[p], i):
            raise InvalidInputError(
                f"{ctx.store.root}: the frozen prior (prior/p{p}/params.npz, policy {i}) is not "
                f"what algorithm A computes on its dataset (unit {units[k].key} recomputed); "
                "the run folder was altered. Start a new --out folder"
            )
        ctx.store.save_unit(units[k].key, out)


def freeze_priors(ctx: RunContext, points: Sequence[Mapping[str, Any]]) -> FrozenPrior:
    """A for every (generator point, dataset); freeze and hash the prior (or reload it)."""
    store = ctx.store
    check_generator_keys(ctx.task, points)
    index = store.read_json(INDEX)
    if index is not None and _intact(ctx, index):
        ctx.log("prior: frozen prior found, reusing it")
        index["sha256"] = store.sha256_of(INDEX)
        prior = _load(ctx, index)
        _check_es_units(ctx, points, prior)
        return prior
    if store.sha256_of("envs/real.json") is not None:
        raise InvalidInputError(
            f"{store.root}: the frozen prior is missing or damaged but real environments "
            "were already sampled; re-freezing it now would break the guarantee that the "
            "prior was fixed before the real data. Start a new run folder"
        )
    m, seed = ctx.config["prior"]["m"], ctx.config["prior"]["seed"]
    warm = _warm_starts(ctx, points) if ctx.config["prior"]["warm_start"] else None
    starts = [w["params"] for w in warm] if warm else [_initial(ctx)] * len(points)
    all_datasets = [synthetic_datasets(ctx, g) for g in points]
    units = [
        _es_unit(ctx, p, i, ds, starts[p]) for p, ds in enumerate(all_datasets) for i in range(m)
    ]
    results = ctx.units.run("prior ES", units)
    records = [
        _freeze_point(
            ctx,
            f"prior/p{p}",
            generator,
            datasets,
            [results[f"prior/p{p}/es/{i}"] for i in range(m)],
            warm[p] if warm else None,
        )
        for p, (generator, datasets) in enumerate(zip(points, all_datasets, strict=True))
    ]
    index = {
        "frozen": utc_now(),
        "points": records,
        "task": {
            "name": ctx.config["task"],
            "params": ctx.config["task_params"],
            "fingerprint": dict(ctx.fingerprint),
        },
        "seed": seed,
        "seed_scheme": seeds.describe(seeds.SEED_DOMAINS[:2]),
        "es": ctx.es.to_dict(),
        "pac_certify_version": __version__,
    }
    index["algorithm"] = algorithm_record(ctx, index)
    index["sha256"] = store.write_json(INDEX, index)
    return _load(ctx, index)
