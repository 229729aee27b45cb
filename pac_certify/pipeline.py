"""The paper's training pipeline (Alg. 1) end to end, parallel, deterministic and resumable.

For every generator setting g (``generator``, plus the sweep's grid):

1. sample m synthetic datasets Ŝ_1..Ŝ_m ~ D_gen(g)^l  (Alg. 1, line 5);
2. train one prior policy per dataset with algorithm A (``pac_certify.es``, a fixed seed each);
3. **freeze** the prior: parameters, datasets, their SHA-256 and creation times are written to the
   run folder *before* any real environment is sampled (the PAC-Bayes prior must not depend on S);

then, once for the whole run:

4. sample N real environments S ~ D^N and N_test held-out ones (distinct seeds; N is the largest
   N of the run and its sweep — each smaller N uses a prefix of the same sample, so every cost is
   computed once);
5. evaluate every prior policy on them: the m×N cost matrix C (``costs.npy``) and m×N_test;
6. optimise the posterior and certify (``pac_certify.certify``), with the held-out costs as
   validation, for every (g, N) of the sweep;
7. the data-splitting baseline of Veer et al. 2020 on the same N real environments: its m priors
   are trained by ES on datasets drawn from the first ``prior_fraction``·N real environments and
   certified on the remaining ones.

Prior policies (``prior.policy``): ``"point"`` (above) uses the ES means μ_i; ``"gaussian"`` uses
the ES search distributions N(μ_i, diag σ_i²) (the paper's grasp example): step 5 then evaluates
draws of each prior policy (``DrawUnit``; the matrix only chooses q), and step 6 draws fresh
policies from each chosen mixture posterior and certifies it with the sampled bound at δ + δ′
(``pac_certify.pipeline_gaussian``, the argument in ``pac_certify.gaussian_prior``); the baseline
and every sweep cell the same way, each from its own fresh draws.

After certification the task may contribute pictures (``Task.illustrate``, ``pac_certify.figures``)
of the posterior's highest-weight prior policy on the first held-out environment: SVG files under
``figures/``, listed in ``certificate.comparisons["figures"]``.

Work is split into units — one ES training, one policy × one chunk of environments, or one chunk
of (policy draw, environment) pairs — each
with its own ``SeedSequence`` spawn key, run on any ``Executor`` and stored atomically in a
``RunStore`` as soon as it finishes: a re-run of the same config recomputes only what is missing.

Seeds: environment j of dataset i is drawn from ``SeedSequence(prior.seed, spawn_key=(0, i, j))``,
ES of dataset i uses ``(1, i)``; real environment j uses ``SeedSequence(real.seed, (2, j))``,
held-out environment j ``(3, j)``; the baseline's dataset i at N uses ``(4, N, i)`` and its ES
``(5, N, i)``; the Gaussian mode's draws use domains 6-12 (``SEED_SCHEME_GAUSSIAN``). So every
number is a pure function of the config, whatever the backend.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import __version__
from .config import RunConfig
from .errors import InvalidInputError
from .es import ESConfig, train_es
from .executors import Executor, cached_task
from .gaussian_prior import GaussianMixture, component_draws
from .store import RunStore, json_sha256, npz_bytes, read_npz_bytes, sha256_bytes, utc_now

__all__ = [
    "BaselineCosts",
    "CostTables",
    "ESUnit",
    "EvalUnit",
    "RunResult",
    "SweepPoint",
    "compute_costs",
    "es_config",
    "run_pipeline",
    "run_unit",
]

SEED_DATASET, SEED_ES, SEED_REAL, SEED_TEST, SEED_BASELINE_DATA, SEED_BASELINE_ES = range(6)
# prior.policy = "gaussian": draws of the prior policies (the matrix that chooses q) and the
# fresh draws from each chosen posterior, each in its own domain
(
    SEED_PRIOR_DRAWS_REAL,
    SEED_PRIOR_DRAWS_TEST,
    SEED_POSTERIOR_REAL,
    SEED_POSTERIOR_TEST,
    SEED_BASELINE_PRIOR_DRAWS,
    SEED_BASELINE_POSTERIOR_REAL,
    SEED_BASELINE_POSTERIOR_TEST,
) = range(6, 13)
SEED_SCHEME = (
    "dataset i env j: SeedSequence(prior.seed, (0, i, j)); ES i: (prior.seed, (1, i)); "
    "real env j: (real.seed, (2, j)); held-out env j: (real.seed, (3, j)); "
    "baseline at N, dataset i: (real.seed, (4, N, i)); its ES: (real.seed, (5, N, i))"
)
SEED_SCHEME_GAUSSIAN = (
    "prior.policy = gaussian: draws of prior i on real env j: (real.seed, (6, i, j)), on held-out "
    "env j: (real.seed, (7, i, j)); fresh posterior draws for generator point p at N, repetition "
    "r, real env j: (real.seed, (8, p, N, r, j)), held-out env j: (real.seed, (9, p, N, r, j)); "
    "baseline at N: prior draws (real.seed, (10, N, i, j)), posterior draws on real env j "
    "(real.seed, (11, N, r, j)), on held-out env j (real.seed, (12, N, r, j))"
)

Progress = Callable[[str, int, int], None]


def _rng(entropy: int, *spawn_key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=spawn_key))


def es_config(config: RunConfig) -> ESConfig:
    """The ``[es]`` table as an ``ESConfig``."""
    return ESConfig(**config["es"])


# --------------------------------------------------------------------------- work units


@dataclass(frozen=True)
class ESUnit:
    """Train one policy with algorithm A on one dataset (ES seed: entropy + spawn key)."""

    key: str
    task: Callable[[], Any]
    envs: tuple[Any, ...]
    entropy: int
    spawn_key: tuple[int, ...]
    es: ESConfig


@dataclass(frozen=True)
class EvalUnit:
    """Costs of one policy on one chunk of environments."""

    key: str
    task: Callable[[], Any]
    params: np.ndarray
    envs: tuple[Any, ...]


@dataclass(frozen=True)
class DrawUnit:
    """Costs of explicit (policy draw, environment) pairs: row k is ``params[k]`` on ``envs[k]``.

    Used with Gaussian prior policies: draws of a prior policy, or fresh draws from a mixture
    posterior (``components[k]`` is the mixture component row k was drawn from).
    """

    key: str
    task: Callable[[], Any]
    params: np.ndarray  # k × d
    envs: tuple[Any, ...]  # k
    components: np.ndarray  # k, int64


Unit = ESUnit | EvalUnit | DrawUnit


def run_unit(unit: Unit) -> dict[str, np.ndarray]:
    """Execute one unit (in any worker process); the task is built there from its factory."""
    task = cached_task(unit.task)
    if isinstance(unit, ESUnit):
        seed = np.random.SeedSequence(unit.entropy, spawn_key=unit.spawn_key)
        res = train_es(
            task.evaluate, list(unit.envs), task.initial_params(), seed=seed, config=unit.es
        )
        return {
            "mean": np.asarray(res.mean),
            "std": np.asarray(res.std),
            "loss_history": np.asarray(res.loss_history),
            "population_loss": np.asarray(res.population_loss),
            "selected": np.array(res.selected, dtype=np.int64),
            "n_rollouts": np.array(res.n_rollouts, dtype=np.int64),
        }
    if isinstance(unit, DrawUnit):
        costs = np.asarray(task.rollout_pairs(unit.params, list(unit.envs)), dtype=np.float64)
        if costs.shape != (len(unit.envs),):
            raise InvalidInputError(
                f"task.rollout_pairs returned shape {costs.shape}, expected ({len(unit.envs)},)"
            )
        if not (np.isfinite(costs).all() and (costs >= 0).all() and (costs <= 1).all()):
            raise InvalidInputError("task.rollout_pairs returned costs outside [0, 1]")
        return {"costs": costs, "params": unit.params, "components": unit.components}
    costs = np.asarray(task.evaluate(unit.params[None, :], list(unit.envs)), dtype=np.float64)
    if costs.shape != (1, len(unit.envs)):
        raise InvalidInputError(
            f"task.evaluate returned shape {costs.shape}, expected (1, {len(unit.envs)})"
        )
    costs = costs[0]
    if not (np.isfinite(costs).all() and (costs >= 0).all() and (costs <= 1).all()):
        raise InvalidInputError("task.evaluate returned costs outside [0, 1]")
    return {"costs": costs}


def _looks_done(unit: Unit, arrays: Mapping[str, np.ndarray], dim: int) -> bool:
    """A stored unit's arrays have the shapes this unit produces (else: recompute it).

    A ``DrawUnit`` must also have been computed for exactly the same draws (bitwise), so a
    stored result is never reused for other policy parameters.
    """
    try:
        if isinstance(unit, DrawUnit):
            costs = arrays["costs"]
            return (
                costs.shape == (len(unit.envs),)
                and bool(((costs >= 0) & (costs <= 1)).all())
                and np.array_equal(arrays["params"], unit.params)
                and np.array_equal(arrays["components"], unit.components)
            )
        if isinstance(unit, ESUnit):
            t = unit.es.iterations
            return (
                arrays["mean"].shape == (dim,)
                and arrays["std"].shape == (dim,)
                and arrays["loss_history"].shape == (t + 1,)
                and arrays["population_loss"].shape == (t,)
                and arrays["selected"].shape == ()
            )
        costs = arrays["costs"]
        return costs.shape == (len(unit.envs),) and bool(((costs >= 0) & (costs <= 1)).all())
    except KeyError:
        return False


def _chunks(n: int, size: int) -> list[tuple[int, int]]:
    return [(start, min(start + size, n)) for start in range(0, n, size)]


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class BaselineCosts:
    """The data-splitting baseline at one N: priors trained on S[:n_prior], bound on the rest."""

    n_envs: int
    n_prior: int
    costs: np.ndarray  # m × (n_envs − n_prior), on S[n_prior:n_envs]
    test_costs: np.ndarray | None  # m × n_test (None with Gaussian priors: posterior draws)
    prior_sha256: str
    means: np.ndarray | None = None  # m × d, its prior policies (ES means)
    stds: np.ndarray | None = None  # m × d, the ES stds (Gaussian prior policies)


@dataclass(frozen=True)
class CostTables:
    """Everything Alg. 1 computes before the posterior: cost matrices and their provenance."""

    generator_points: tuple[dict[str, Any], ...]
    n_envs_values: tuple[int, ...]
    # per generator point: m × N_max and m × n_test; with Gaussian prior policies each entry is
    # the mean cost of prior.draws draws of the policy (used to choose q, never for the bound)
    real_costs: tuple[np.ndarray, ...]
    test_costs: tuple[np.ndarray, ...]
    initial_real_costs: np.ndarray  # the untrained policy θ_0 on the N_max real envs
    initial_test_costs: np.ndarray
    baseline: tuple[BaselineCosts, ...]
    prior: dict[str, Any]  # the frozen prior's index: hashes and creation times
    real_envs: dict[str, Any]  # seed, count, content hash, creation time
    test_envs: dict[str, Any]
    es_final_losses: tuple[np.ndarray, ...]  # per point: L(π_{μ_i}, Ŝ_i), m values
    es_initial_losses: tuple[np.ndarray, ...]
    n_rollouts: int  # rollouts represented by all units
    n_rollouts_computed: int  # rollouts computed in this session
    timings: dict[str, float] = field(default_factory=dict)
    units: dict[str, int] = field(default_factory=dict)
    prior_policy: str = "point"  # "point": costs of μ_i; "gaussian": draws of N(μ_i, σ_i²)
    prior_means: tuple[np.ndarray, ...] = ()  # per generator point: m × d
    prior_stds: tuple[np.ndarray, ...] = ()


# --------------------------------------------------------------------------- the pipeline


class _Runner:
    def __init__(
        self,
        config: RunConfig,
        task_factory: Callable[[], Any],
        executor: Executor,
        store: RunStore,
        progress: Progress | None,
        log: Callable[[str], None] | None,
    ) -> None:
        self.config = config
        self.factory = task_factory
        self.executor = executor
        self.store = store
        self.progress = progress or (lambda phase, done, total: None)
        self.log = log or (lambda message: None)
        self.task = cached_task(task_factory)
        self.dim = int(self.task.policy_dim)
        self.es = es_config(config)
        self.rollouts_computed = 0
        self.compute_seconds = 0.0

    def run_units(self, phase: str, units: Sequence[Unit]) -> dict[str, Any]:
        results: dict[str, Any] = {}
        pending = []
        for unit in units:
            got = self.store.load_unit(unit.key)
            if got is not None and _looks_done(unit, got, self.dim):
                results[unit.key] = got
            else:
                pending.append(unit)
        total = len(units)
        self.progress(phase, len(results), total)
        if pending:
            self.log(f"{phase}: {len(pending)} of {total} units to compute")
        start = time.perf_counter()
        for i, out in self.executor.map(run_unit, pending):
            unit = pending[i]
            self.store.save_unit(unit.key, out)
            results[unit.key] = out
            self.rollouts_computed += _unit_rollouts(unit, out)
            self.progress(phase, len(results), total)
        self.compute_seconds += time.perf_counter() - start
        return results

    # -------------------------------------------------------------- phase 1: the prior

    def datasets(self, p: int, generator: Mapping[str, Any]) -> list[list[Any]]:
        m, l, seed = (self.config["prior"][k] for k in ("m", "l", "seed"))
        return [
            [
                self.task.sample_generated(_rng(seed, SEED_DATASET, i, j), **generator)
                for j in range(l)
            ]
            for i in range(m)
        ]

    def train_priors(self, points: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        """ES for every (generator point, dataset); freeze and hash the prior. Returns its index."""
        index = self.store.read_json("prior/index.json")
        if index is not None and self._prior_intact(index):
            self.log("prior: frozen prior found, reusing it")
            index["sha256"] = self.store.sha256_of("prior/index.json")
            return index
        if self.store.sha256_of("envs/real.json") is not None:
            raise InvalidInputError(
                f"{self.store.root}: the frozen prior is missing or damaged but real environments "
                "were already sampled; re-freezing it now would break the guarantee that the "
                "prior was fixed before the real data. Start a new run folder"
            )
        m, seed = self.config["prior"]["m"], self.config["prior"]["seed"]
        all_datasets = [self.datasets(p, g) for p, g in enumerate(points)]
        units = [
            ESUnit(f"prior/p{p}/es/{i}", self.factory, tuple(ds[i]), seed, (SEED_ES, i), self.es)
            for p, ds in enumerate(all_datasets)
            for i in range(m)
        ]
        results = self.run_units("prior ES", units)
        records = []
        for p, (generator, datasets) in enumerate(zip(points, all_datasets, strict=True)):
            rows = [results[f"prior/p{p}/es/{i}"] for i in range(m)]
            records.append(self._freeze(f"prior/p{p}", generator, datasets, rows))
        index = {
            "frozen": utc_now(),
            "points": records,
            "task": self._task_identity(),
            "seed": seed,
            "seed_scheme": SEED_SCHEME,
            "es": self.es.to_dict(),
            "pac_certify_version": __version__,
        }
        index["sha256"] = self.store.write_json("prior/index.json", index)
        return index

    def _task_identity(self) -> dict[str, Any]:
        return {"name": self.config["task"], "params": self.config["task_params"]}

    def _freeze(self, folder, generator, datasets, rows) -> dict[str, Any]:
        created = utc_now()
        datasets_sha = self.store.write_json(f"{folder}/datasets.json", datasets)
        keys = ("mean", "std", "loss_history", "selected")
        params = {k: np.stack([r[k] for r in rows]) for k in keys}
        params["population_loss"] = np.stack([r["population_loss"] for r in rows])
        params_sha = self.store.write_file(f"{folder}/params.npz", npz_bytes(params))
        return {
            "generator": dict(generator),
            "m": len(datasets),
            "l": len(datasets[0]),
            "policy_dim": self.dim,
            "datasets_file": f"{folder}/datasets.json",
            "datasets_sha256": datasets_sha,
            "datasets_content_sha256": json_sha256(datasets),
            "params_file": f"{folder}/params.npz",
            "params_sha256": params_sha,
            "created": created,
        }

    def _prior_intact(self, index: Mapping[str, Any]) -> bool:
        for record in index.get("points", []):
            for kind in ("datasets", "params"):
                if self.store.sha256_of(record[f"{kind}_file"]) != record[f"{kind}_sha256"]:
                    return False
                if self.store.read_file(record[f"{kind}_file"]) is None:
                    return False
        return True

    def prior_params(self, record: Mapping[str, Any]) -> dict[str, np.ndarray]:
        data = self.store.read_file(record["params_file"])
        if data is None:
            raise InvalidInputError(f"the frozen prior file {record['params_file']} is damaged")
        return read_npz_bytes(data)

    # -------------------------------------------------------------- phase 2: real envs

    def real_envs(self, prior_index: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        """Sample (or reload) S and the held-out set; refuses to run before the prior is frozen."""
        real = self.store.read_json("envs/real.json")
        test = self.store.read_json("envs/test.json")
        if real is not None and test is not None:
            return real, test
        seed = self.config["real"]["seed"]
        n_max, n_test = self.config.max_n_envs, self.config["real"]["n_test"]
        prior_sha = self.store.sha256_of("prior/index.json")
        if prior_sha is None or prior_sha != prior_index.get("sha256"):
            raise InvalidInputError("internal error: real environments requested before the prior")
        out = []
        for name, domain, count in (("real", SEED_REAL, n_max), ("test", SEED_TEST, n_test)):
            specs = [self.task.sample_real(_rng(seed, domain, j)) for j in range(count)]
            record = {
                "created": utc_now(),
                "seed": seed,
                "n": count,
                "prior_index_sha256": prior_sha,
                "specs_sha256": json_sha256(specs),
                "specs": specs,
            }
            self.store.write_json(f"envs/{name}.json", record)
            out.append(record)
        return out[0], out[1]

    # -------------------------------------------------------------- phase 3: costs

    def eval_units(self, prefix: str, params: np.ndarray, envs: Sequence[Any]) -> list[EvalUnit]:
        size = self.config["execution"]["chunk_size"]
        return [
            EvalUnit(f"{prefix}/{i}/{c}", self.factory, params[i], tuple(envs[a:b]))
            for i in range(params.shape[0])
            for c, (a, b) in enumerate(_chunks(len(envs), size))
        ]

    def prior_draw_units(
        self,
        prefix: str,
        means: np.ndarray,
        stds: np.ndarray,
        envs: Sequence[Any],
        *,
        first_env: int,
        seed_key: tuple[int, ...],
    ) -> list[DrawUnit]:
        """``prior.draws`` draws of each Gaussian prior policy i on each env (chunked like
        ``eval_units``); draw d of policy i on env j (global index ``first_env + j``) comes
        from ``SeedSequence(real.seed, (*seed_key, i, first_env + j))``."""
        size = self.config["execution"]["chunk_size"]
        draws = self.config["prior"]["draws"]
        seed = self.config["real"]["seed"]
        units = []
        for i in range(means.shape[0]):
            for c, (a, b) in enumerate(_chunks(len(envs), size)):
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
                    DrawUnit(f"{prefix}/{i}/{c}", self.factory, params, pair_envs, components)
                )
        return units

    def posterior_draw_units(
        self,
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
        size = self.config["execution"]["chunk_size"]
        seed = self.config["real"]["seed"]
        units = []
        for r in range(rows):
            for c, (a, b) in enumerate(_chunks(len(envs), size)):
                drawn = [
                    mixture.draw(entropy=seed, spawn_key=(*seed_key, r, j))
                    for j in range(first_env + a, first_env + b)
                ]
                units.append(
                    DrawUnit(
                        f"{prefix}/{r}/{c}",
                        self.factory,
                        np.stack([z for _, z in drawn]),
                        tuple(envs[a:b]),
                        np.array([i for i, _ in drawn], dtype=np.int64),
                    )
                )
        return units

    @staticmethod
    def gather_draws(
        results: Mapping[str, Any], prefix: str, m: int, n: int, size: int, draws: int
    ) -> np.ndarray:
        """The m×n matrix of ``prior_draw_units``: each entry the mean of its ``draws`` costs."""
        out = np.empty((m, n))
        for i in range(m):
            for c, (a, b) in enumerate(_chunks(n, size)):
                costs = results[f"{prefix}/{i}/{c}"]["costs"].reshape(b - a, draws)
                out[i, a:b] = [math.fsum(row) / draws for row in costs.tolist()]
        return out

    @staticmethod
    def gather(results: Mapping[str, Any], prefix: str, m: int, n: int, size: int) -> np.ndarray:
        out = np.empty((m, n))
        for i in range(m):
            for c, (a, b) in enumerate(_chunks(n, size)):
                out[i, a:b] = results[f"{prefix}/{i}/{c}"]["costs"]
        return out

    def baseline_setup(self, real_specs: Sequence[Any]) -> list[dict[str, Any]]:
        cfg, m, l = self.config, self.config["prior"]["m"], self.config["prior"]["l"]
        seed = cfg["real"]["seed"]
        setups = []
        for n in cfg.n_envs_values():
            n_prior = math.floor(cfg["baseline"]["prior_fraction"] * n)
            size = min(l, n_prior)
            picks = [
                _rng(seed, SEED_BASELINE_DATA, n, i).choice(n_prior, size=size, replace=False)
                for i in range(m)
            ]
            units = [
                ESUnit(
                    f"baseline/N{n}/es/{i}",
                    self.factory,
                    tuple(real_specs[j] for j in picks[i].tolist()),
                    seed,
                    (SEED_BASELINE_ES, n, i),
                    self.es,
                )
                for i in range(m)
            ]
            setups.append({"n_envs": n, "n_prior": n_prior, "picks": picks, "es_units": units})
        return setups


def _unit_rollouts(unit: Unit, out: Mapping[str, np.ndarray]) -> int:
    if isinstance(unit, ESUnit):
        return int(out["n_rollouts"])
    return len(unit.envs)


def _check_generator_keys(task: Any, points: Sequence[Mapping[str, Any]]) -> None:
    known = dict(getattr(task, "generator_defaults", {}) or {})
    for point in points:
        unknown = sorted(set(point) - set(known))
        if unknown:
            raise InvalidInputError(
                f"unknown generator parameter {unknown[0]!r} for task {task.name!r} "
                f"(known: {', '.join(sorted(known)) or 'none'})"
            )


def compute_costs(
    config: RunConfig,
    *,
    task_factory: Callable[[], Any],
    executor: Executor,
    store: RunStore,
    progress: Progress | None = None,
    log: Callable[[str], None] | None = None,
) -> CostTables:
    """Alg. 1 up to the cost matrices (steps 1-5 and the baseline's costs), resumable.

    ``task_factory`` is a picklable zero-argument callable returning the task (e.g.
    ``executors.RegisteredTask.of(name, params)``); it is called once per worker process.
    With ``prior.policy = "gaussian"`` the matrices hold draws of the Gaussian prior policies
    (``prior.draws`` per entry, averaged) instead of costs of their means.
    """
    if store.config_hash != config.hash:
        raise InvalidInputError("the run folder belongs to another config")
    runner = _Runner(config, task_factory, executor, store, progress, log)
    return _compute_costs(runner)


def _compute_costs(runner: _Runner) -> CostTables:
    config, store = runner.config, runner.store
    gaussian = config["prior"]["policy"] == "gaussian"
    draws = config["prior"]["draws"]
    t0 = time.perf_counter()
    points = config.generator_points()
    _check_generator_keys(runner.task, points)
    m, size = config["prior"]["m"], config["execution"]["chunk_size"]
    timings: dict[str, float] = {}

    prior = runner.train_priors(points)
    timings["prior"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    real, test = runner.real_envs(prior)
    real_specs, test_specs = real["specs"], test["specs"]
    n_max, n_test = len(real_specs), len(test_specs)
    timings["sample_real"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    frozen = [runner.prior_params(record) for record in prior["points"]]
    means = [f["mean"] for f in frozen]
    stds = [f["std"] for f in frozen]
    theta0 = np.asarray(runner.task.initial_params(), dtype=np.float64)[None, :]
    units: list[Unit] = []
    for p, mean in enumerate(means):
        if gaussian:
            units += runner.prior_draw_units(
                f"draws/costs/p{p}/real", mean, stds[p], real_specs,
                first_env=0, seed_key=(SEED_PRIOR_DRAWS_REAL,),
            )  # fmt: skip
            units += runner.prior_draw_units(
                f"draws/costs/p{p}/test", mean, stds[p], test_specs,
                first_env=0, seed_key=(SEED_PRIOR_DRAWS_TEST,),
            )  # fmt: skip
        else:
            units += runner.eval_units(f"costs/p{p}/real", mean, real_specs)
            units += runner.eval_units(f"costs/p{p}/test", mean, test_specs)
    units += runner.eval_units("costs/initial/real", theta0, real_specs)
    units += runner.eval_units("costs/initial/test", theta0, test_specs)
    setups = runner.baseline_setup(real_specs) if config["baseline"]["enabled"] else []
    for setup in setups:
        units += setup["es_units"]
    results = runner.run_units("real costs", units)
    timings["real_costs"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    baseline_units: list[Unit] = []
    for setup in setups:
        n, n_prior = setup["n_envs"], setup["n_prior"]
        rows = [results[u.key] for u in setup["es_units"]]
        setup["mean"] = np.stack([r["mean"] for r in rows])
        setup["std"] = np.stack([r["std"] for r in rows])
        frozen_arrays = {"mean": setup["mean"]} | ({"std": setup["std"]} if gaussian else {})
        setup["sha256"] = sha256_bytes(npz_bytes(frozen_arrays))
        if gaussian:  # its posterior's held-out cost comes from fresh posterior draws
            baseline_units += runner.prior_draw_units(
                f"draws/baseline/N{n}/real", setup["mean"], setup["std"], real_specs[n_prior:n],
                first_env=n_prior, seed_key=(SEED_BASELINE_PRIOR_DRAWS, n),
            )  # fmt: skip
            continue
        baseline_units += runner.eval_units(
            f"baseline/N{n}/real", setup["mean"], real_specs[n_prior:n]
        )
        baseline_units += runner.eval_units(f"baseline/N{n}/test", setup["mean"], test_specs)
    base_results = runner.run_units("baseline costs", baseline_units)
    timings["baseline_costs"] = time.perf_counter() - t3

    def table(results_: Mapping[str, Any], prefix: str, n: int) -> np.ndarray:
        if gaussian:
            return runner.gather_draws(results_, f"draws/{prefix}", m, n, size, draws)
        return runner.gather(results_, prefix, m, n, size)

    baseline = tuple(
        BaselineCosts(
            n_envs=s["n_envs"],
            n_prior=s["n_prior"],
            costs=table(base_results, f"baseline/N{s['n_envs']}/real", s["n_envs"] - s["n_prior"]),
            test_costs=None
            if gaussian
            else runner.gather(base_results, f"baseline/N{s['n_envs']}/test", m, n_test, size),
            prior_sha256=s["sha256"],
            means=s["mean"],
            stds=s["std"],
        )
        for s in setups
    )
    es_final, es_initial = [], []
    for f in frozen:
        hist = f["loss_history"]
        # the loss of the returned policy (the iterate ES selected), and of θ_0
        es_final.append(hist[np.arange(hist.shape[0]), f["selected"]].copy())
        es_initial.append(hist[:, 0].copy())
    n_rollouts = sum(_unit_rollouts(u, results[u.key]) for u in units)
    n_rollouts += sum(_unit_rollouts(u, base_results[u.key]) for u in baseline_units)
    n_rollouts += int(m * len(points) * _es_rollouts(runner.es, config["prior"]["l"]))
    timings["total"] = time.perf_counter() - t0
    timings["compute"] = runner.compute_seconds
    stats = store.stats
    strip = {k: v for k, v in real.items() if k != "specs"}
    strip_test = {k: v for k, v in test.items() if k != "specs"}
    return CostTables(
        generator_points=tuple(dict(p) for p in points),
        n_envs_values=tuple(config.n_envs_values()),
        real_costs=tuple(table(results, f"costs/p{p}/real", n_max) for p in range(len(points))),
        test_costs=tuple(table(results, f"costs/p{p}/test", n_test) for p in range(len(points))),
        initial_real_costs=runner.gather(results, "costs/initial/real", 1, n_max, size)[0],
        initial_test_costs=runner.gather(results, "costs/initial/test", 1, n_test, size)[0],
        baseline=baseline,
        prior=dict(prior),
        real_envs=strip,
        test_envs=strip_test,
        es_final_losses=tuple(es_final),
        es_initial_losses=tuple(es_initial),
        n_rollouts=n_rollouts,
        n_rollouts_computed=runner.rollouts_computed,
        timings=timings,
        units={
            "computed": len(stats.computed),
            "reused": stats.reused,
            "corrupt": len(stats.corrupt),
        },
        prior_policy=config["prior"]["policy"],
        prior_means=tuple(means),
        prior_stds=tuple(stds),
    )


def _es_rollouts(es: ESConfig, l: int) -> int:
    return es.iterations * (2 * es.pairs + 1) * l + l


# --------------------------------------------------------------------------- certification


@dataclass(frozen=True)
class SweepPoint:
    """One cell of the paper's Fig. 3 / Table I: a generator setting g and a number N.

    ``bound`` and ``test_cost`` are ours (generative-model prior, all N envs for the bound);
    ``baseline_*`` are the data-splitting baseline's at the same N (``None`` when disabled).
    Each bound holds on its own with probability ≥ 1 − ``delta`` (δ with fixed prior policies,
    δ + δ′ with Gaussian ones, each cell then certified from its own fresh posterior draws);
    choosing the best cell after the fact is not covered.
    """

    generator: dict[str, Any]
    n_envs: int
    bound: float
    emp_cost: float
    kl: float
    prior_bound: float  # the bound of the uniform prior itself (q = q0, KL = 0): what q gains
    # held-out cost of the posterior q: Σ_i q_i mean_j C_test[i, j] (fixed prior policies), or
    # the mean of fresh posterior draws on the held-out envs (Gaussian prior policies)
    test_cost: float | None
    prior_test_cost: float | None  # held-out cost of the uniform prior q0
    best_prior_test_cost: float | None  # held-out cost of the single best prior policy
    baseline_bound: float | None = None
    baseline_emp_cost: float | None = None
    baseline_test_cost: float | None = None
    delta: float | None = None  # total δ of this cell's bounds

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _comparisons(
    sweep: list[SweepPoint],
    baseline_by_n: dict[int, dict[str, Any]],
    tables: CostTables,
    n_main: int,
    n_test: int,
) -> dict[str, Any]:
    """The certificate's ``comparisons``, in the layout the reports render.

    ``data_splitting``: the baseline at the main N; ``sweep``: one row per (generator, N) cell
    with the swept generator parameter's ``value`` (the paper's Fig. 3 / Table I);
    ``baseline_by_n``: the baseline at every N; ``initial_policy`` and ``es``: training evidence.
    """
    varied = sorted(
        {k for p in tables.generator_points for k, v in p.items()
         if v != tables.generator_points[0][k]}
    )  # fmt: skip
    keys = sorted(tables.generator_points[0])
    parameter = (
        varied[0] if len(varied) == 1 else (keys[0] if not varied and len(keys) == 1 else None)
    )
    rows = []
    for point in sweep:
        row = point.to_dict()
        row["value"] = point.generator[parameter] if parameter else None
        row["held_out_cost"] = row.pop("test_cost")
        row["baseline_held_out_cost"] = row.pop("baseline_test_cost")
        rows.append(row)
    baselines = []
    for n, b in sorted(baseline_by_n.items()):
        entry = {"n_envs": n, **{k: v for k, v in b.items() if k not in ("q", "test_cost")}}
        baselines.append(entry | {"held_out_cost": b["test_cost"], "q": list(b["q"])})
    main = next((b for b in baselines if b["n_envs"] == n_main), None)
    return {
        "data_splitting": main,
        "baseline_by_n": baselines,
        "sweep": {
            "parameter": parameter,
            "rows": rows,
            "note": (
                "every sweep cell is a separate certificate at its own level delta (with "
                "Gaussian prior policies: delta + delta_prime, from its own fresh posterior "
                "draws); picking the best cell after seeing the results is not covered by any "
                "of them"
            ),
        },
        "initial_policy": {
            "held_out_cost": _mean(tables.initial_test_costs) if n_test else None,
            "real_cost": _mean(tables.initial_real_costs[:n_main]),
        },
        "es": {
            "final_losses": [x.tolist() for x in tables.es_final_losses],
            "initial_losses": [x.tolist() for x in tables.es_initial_losses],
        },
    }


@dataclass(frozen=True)
class RunResult:
    """Everything a report of one pipeline run needs (numbers, not files)."""

    run_dir: str
    config: dict[str, Any]
    config_hash: str
    certificate: Any  # pac_certify.Certificate of the main (generator, N) setting
    costs: np.ndarray  # m×N (costs.npy)
    test_costs: np.ndarray  # m×N_test (costs_test.npy)
    sweep: tuple[SweepPoint, ...]
    initial_test_cost: float | None  # the untrained policy θ_0 on the held-out envs
    prior_test_costs: tuple[float, ...]  # each prior policy on the held-out envs
    timings: dict[str, float]
    n_rollouts: int
    n_rollouts_computed: int
    rollouts_per_s: float | None
    units: dict[str, int]
    tables: CostTables = field(repr=False)
    sampled_costs: np.ndarray | None = None  # R×N fresh posterior draws (Gaussian priors)
    sampled_test_costs: np.ndarray | None = None  # L′×N_test on the held-out envs
    figures: tuple[str, ...] = ()  # run-folder paths of the task's pictures

    @property
    def bound(self) -> float:
        return float(self.certificate.bound)

    @property
    def test_cost(self) -> float | None:
        validation = self.certificate.validation
        return None if not validation else float(validation["emp_cost"])

    def summary(self) -> dict[str, Any]:
        """A JSON-serialisable digest (what ``result.json`` and ``pac-certify run --json`` show)."""
        main = next(
            (
                p
                for p in self.sweep
                if p.generator == self.tables.generator_points[0]
                and p.n_envs == self.config["real"]["n_envs"]
            ),
            None,
        )
        return {
            "run_dir": self.run_dir,
            "config_hash": self.config_hash,
            "task": self.config["task"],
            "preset": self.config["preset"],
            "bound": self.bound,
            "bound_kind": self.certificate.bound_kind,
            "delta": self.certificate.delta,
            "delta_split": dict(self.certificate.delta_split),
            "prior_policy": self.tables.prior_policy,
            "posterior_draws": None
            if self.sampled_costs is None
            else int(self.sampled_costs.shape[0]),
            "n_envs": self.certificate.n_envs,
            "m": self.certificate.m,
            "emp_cost": self.certificate.emp_cost,
            "kl": self.certificate.kl,
            "test_cost": self.test_cost,
            "n_test": self.test_costs.shape[1],
            "initial_test_cost": self.initial_test_cost,
            "prior_test_costs": list(self.prior_test_costs),
            "baseline_bound": None if main is None else main.baseline_bound,
            "baseline_test_cost": None if main is None else main.baseline_test_cost,
            "sweep": [p.to_dict() for p in self.sweep],
            "timings": dict(self.timings),
            "n_rollouts": self.n_rollouts,
            "n_rollouts_computed": self.n_rollouts_computed,
            "rollouts_per_s": self.rollouts_per_s,
            "units": dict(self.units),
            "figures": list(self.figures),
        }


def _mean(x: np.ndarray) -> float:
    return math.fsum(np.asarray(x, dtype=np.float64).ravel().tolist()) / x.size


def _held_out(q: np.ndarray, test: np.ndarray) -> float | None:
    """Σ_i q_i · (1/N_test) Σ_j C_test[i, j]: the posterior's held-out cost estimate."""
    if test.shape[1] == 0:
        return None
    per_policy = np.array([_mean(row) for row in test])
    return math.fsum((np.asarray(q) * per_policy).tolist())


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
    (datasets, ES seeds, parameters) was frozen and hashed before S was sampled. With
    ``"gaussian"`` the posterior is a mixture of the Gaussian prior policies, its empirical cost
    is estimated from fresh draws, and the guarantee holds with probability ≥ 1 − δ − δ′ (see
    ``pac_certify.gaussian_prior``); the draws are written as ``sampled_costs.npy`` and
    ``sampled_costs_test.npy``.
    """
    from .certification import certify
    from .figures import illustrate_policy

    t_start = time.perf_counter()
    if store.config_hash != config.hash:
        raise InvalidInputError("the run folder belongs to another config")
    runner = _Runner(config, task_factory, executor, store, progress, log)
    tables = _compute_costs(runner)
    t0 = time.perf_counter()
    cert_cfg = config["certify"]
    delta, objective, solver = cert_cfg["delta"], cert_cfg["objective"], cert_cfg["solver"]
    n_main = config["real"]["n_envs"]
    n_test = tables.test_costs[0].shape[1]
    gaussian = tables.prior_policy == "gaussian"
    if gaussian:
        from .pipeline_gaussian import certify_cells

        cells = certify_cells(runner, tables)
        sweep, baseline_by_n = list(cells.sweep), dict(cells.baseline_by_n)
    else:
        sweep, baseline_by_n = _point_cells(tables, delta, objective, solver)
    costs = np.ascontiguousarray(tables.real_costs[0][:, :n_main])
    test_costs = np.ascontiguousarray(tables.test_costs[0])
    costs_sha = store.write_npy("costs.npy", costs)
    test_sha = store.write_npy("costs_test.npy", test_costs)
    initial_test = _mean(tables.initial_test_costs) if n_test else None
    comparisons = _comparisons(sweep, baseline_by_n, tables, n_main, n_test)
    provenance = {
        "pipeline": "generative-model prior (Alg. 1 of the paper)",
        "prior_policy": tables.prior_policy,
        "config": config.to_dict(),
        "config_hash": config.hash,
        "config_sources": list(config.sources),
        "run_created": store.created,
        "prior": {k: v for k, v in tables.prior.items()},
        "real_envs": dict(tables.real_envs),
        "test_envs": dict(tables.test_envs),
        "seed_scheme": SEED_SCHEME + ("; " + SEED_SCHEME_GAUSSIAN if gaussian else ""),
        "prior_frozen_before_real_envs": tables.prior["frozen"] < tables.real_envs["created"],
        "pac_certify_version": __version__,
    }
    names = [f"prior_{i}" for i in range(costs.shape[0])]
    if gaussian:
        main = cells.main
        inputs = {
            "costs": {
                "path": "sampled_costs.npy",
                "sha256": store.write_npy("sampled_costs.npy", main.sampled_costs),
            },
            "selection_costs": {"path": "costs.npy", "sha256": costs_sha},
            "prior_test_costs": {"path": "costs_test.npy", "sha256": test_sha},
        }
        if main.validation_costs is not None:
            inputs["validation_costs"] = {
                "path": "sampled_costs_test.npy",
                "sha256": store.write_npy("sampled_costs_test.npy", main.validation_costs),
            }
        provenance["sampled_posterior"] = cells.provenance
        certificate = main.certify(
            comparisons=comparisons,
            provenance=provenance,
            inputs=inputs,
            created=store.created,
        )
    else:
        certificate = certify(
            costs,
            delta=delta,
            objective=objective,
            solver=solver,
            policy_names=names,
            validation_costs=test_costs if n_test else None,
            comparisons=comparisons,
            provenance=provenance,
            inputs={
                "costs": {"path": "costs.npy", "sha256": costs_sha},
                "validation_costs": {"path": "costs_test.npy", "sha256": test_sha},
            },
            created=store.created,
        )
    # pictures of the posterior's highest-weight prior policy on the first held-out environment
    best = int(np.argmax(np.asarray(certificate.q)))
    env_specs = runner.store.read_json("envs/test.json" if n_test else "envs/real.json")["specs"]
    figures = illustrate_policy(
        runner.task,
        tables.prior_means[0][best],
        env_specs[0],
        store,
        context=f"the posterior's highest-weight prior policy ({names[best]}, q = "
        f"{certificate.q[best]:.3g}{', its mean' if gaussian else ''}) on the first "
        f"{'held-out' if n_test else 'real'} environment",
        log=runner.log,
    )
    if figures:
        certificate = dataclasses.replace(
            certificate, comparisons={**certificate.comparisons, "figures": figures}
        )
    store.write_file("certificate.json", (certificate.to_json() + "\n").encode())
    timings = dict(tables.timings)
    if gaussian:
        timings["posterior_draws"] = cells.seconds
    timings["certify"] = time.perf_counter() - t0 - timings.get("posterior_draws", 0.0)
    timings["compute"] = runner.compute_seconds
    timings["total"] = time.perf_counter() - t_start
    computed = runner.rollouts_computed
    result = RunResult(
        run_dir=str(store.root),
        config=config.to_dict(),
        config_hash=config.hash,
        certificate=certificate,
        costs=costs,
        test_costs=test_costs,
        sweep=tuple(sweep),
        initial_test_cost=initial_test,
        prior_test_costs=tuple(_mean(row) for row in test_costs) if n_test else (),
        timings=timings,
        n_rollouts=tables.n_rollouts + (cells.n_rollouts if gaussian else 0),
        n_rollouts_computed=computed,
        rollouts_per_s=computed / timings["compute"] if computed and timings["compute"] else None,
        units=_unit_counts(store),
        tables=tables,
        sampled_costs=cells.main.sampled_costs if gaussian else None,
        sampled_test_costs=cells.main.validation_costs if gaussian else None,
        figures=tuple(f["path"] for f in figures),
    )
    store.write_json("result.json", result.summary())
    return result


def _unit_counts(store: RunStore) -> dict[str, int]:
    stats = store.stats
    return {"computed": len(stats.computed), "reused": stats.reused, "corrupt": len(stats.corrupt)}


def _point_cells(
    tables: CostTables, delta: float, objective: str, solver: str
) -> tuple[list[SweepPoint], dict[int, dict[str, Any]]]:
    """Every (generator, N) cell and the baseline with fixed prior policies (the μ_i)."""
    from . import bounds
    from .certification import data_splitting_baseline
    from .posterior import optimize_posterior

    n_test = tables.test_costs[0].shape[1]
    baseline_by_n = {}
    for b in tables.baseline:
        res = data_splitting_baseline(
            b.costs, n_prior_envs=b.n_prior, delta=delta, objective=objective
        )
        res["test_cost"] = _held_out(np.asarray(res["q"]), b.test_costs)
        res["prior_sha256"] = b.prior_sha256
        baseline_by_n[b.n_envs] = res
    sweep = []
    for p, generator in enumerate(tables.generator_points):
        test = tables.test_costs[p]
        per_policy = [_mean(row) for row in test] if n_test else []
        for n in tables.n_envs_values:
            sub = tables.real_costs[p][:, :n]
            res = optimize_posterior(sub, delta=delta, objective=objective, solver=solver)
            at_prior = _mean(sub)  # Ĉ(q0) for the uniform prior
            prior_bound = min(
                float(fn(at_prior, 0.0, n, delta))
                for fn in (
                    bounds.pac_bayes_kl,
                    bounds.pac_bayes_quadratic,
                    bounds.pac_bayes_mcallester,
                )
            )
            base = baseline_by_n.get(n)
            sweep.append(
                SweepPoint(
                    generator=dict(generator),
                    n_envs=n,
                    bound=float(min(res.bounds.values())),
                    emp_cost=float(res.emp_cost),
                    kl=float(res.kl),
                    prior_bound=prior_bound,
                    test_cost=_held_out(np.asarray(res.q), test),
                    prior_test_cost=_mean(test) if n_test else None,
                    best_prior_test_cost=min(per_policy) if n_test else None,
                    baseline_bound=None if base is None else float(base["bound"]),
                    baseline_emp_cost=None if base is None else float(base["emp_cost"]),
                    baseline_test_cost=None if base is None else base["test_cost"],
                    delta=delta,
                )
            )
    return sweep, baseline_by_n
