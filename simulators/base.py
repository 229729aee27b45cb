"""The simulator plugin API: the ``Task`` protocol, the task registry and the task checker.

A *task* turns (policy parameters, environment) into a cost in [0, 1]. It is what the
generative-prior pipeline (the paper's Alg. 1) needs from a simulator, and nothing more:

- ``sample_real(rng)`` draws an environment from the real distribution D;
- ``sample_generated(rng, **generator_params)`` draws one from the generative model D_gen;
- ``policy_dim`` and ``initial_params()`` define the policy parameter space Θ ⊆ R^d;
- ``rollout(params, env)`` runs the policy π_θ in the environment and returns C(π_θ; E).

Optional hooks with working defaults: ``rollout_batch`` / ``evaluate`` / ``rollout_pairs``
(vectorised versions, which must agree bit for bit with ``rollout``), ``presets`` (named run
configs), ``illustrate(params, env)`` (pictures for the report, as matplotlib figures),
``warm_start(generator)`` (where algorithm A starts, from the generator parameters only),
``fingerprint()`` (hashes of the data files the task depends on, part of a run's identity) and
``cost_grid`` (the values a cost can take, for the bound families).

Environments are small JSON-serialisable dicts ("specs"), so datasets can be hashed, stored
and re-run anywhere. Rollouts must be *deterministic*: the same (params, spec) gives the same
cost bit for bit, in any process, on any machine with the same library versions.

Tasks are registered explicitly (``register``) or by third-party packages through the entry-point
group ``pac_certify.simulators`` (loaded lazily, each one fault-isolated). ``check_task`` validates
a plugin with clear messages, in the spirit of Gymnasium's environment checker.
``RegisteredTask`` is the picklable factory of a registered task that the pipeline runs in its
workers; ``resolve_task(name, params)`` makes one from a name or an importable reference
``"package.module:Class"`` (what ``pac-certify run --task`` accepts).
"""

from __future__ import annotations

import abc
import difflib
import importlib
import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, ClassVar

import numpy as np

from pac_certify.errors import InvalidInputError
from pac_certify.tasks import (
    TaskRef,
    WarmStart,
    check_cost_grid_of,
    check_fingerprint,
    check_warm_start,
    is_reference,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "EnvSpec",
    "MissingDependencyError",
    "RegisteredTask",
    "Task",
    "TaskCheckError",
    "TaskCheckReport",
    "TaskInfo",
    "WarmStart",
    "check_task",
    "make",
    "register",
    "registered_tasks",
    "resolve_task",
    "task_info",
]

EnvSpec = dict[str, Any]
"""An environment: a JSON-serialisable dict (numbers, strings, lists, nested dicts)."""

ENTRY_POINT_GROUP = "pac_certify.simulators"


class MissingDependencyError(ImportError):
    """A task needs an optional dependency that is not installed; names the extra to install."""


class TaskCheckError(AssertionError):
    """``check_task`` found a plugin that breaks the ``Task`` contract."""


class Task(abc.ABC):
    """A robot task: environments from D and D_gen, a policy space, deterministic rollouts.

    Subclasses set ``name`` and ``generator_defaults`` and implement the abstract methods.
    ``rollout_batch`` and ``evaluate`` have correct (looping) defaults; fast tasks override them
    with vectorised versions that must return exactly the same numbers.
    """

    #: registry name of the task, e.g. ``"drone"``
    name: ClassVar[str] = ""
    #: keyword arguments accepted by ``sample_generated`` with their default values
    generator_defaults: ClassVar[Mapping[str, Any]] = {}

    @property
    @abc.abstractmethod
    def policy_dim(self) -> int:
        """Dimension d of the policy parameter vector θ."""

    @abc.abstractmethod
    def initial_params(self) -> np.ndarray:
        """The untrained policy's parameters, shape ``(policy_dim,)``; deterministic."""

    @abc.abstractmethod
    def sample_real(self, rng: np.random.Generator) -> EnvSpec:
        """One environment E ~ D (the real distribution), as a JSON-serialisable spec."""

    @abc.abstractmethod
    def sample_generated(self, rng: np.random.Generator, **generator_params: Any) -> EnvSpec:
        """One environment from the generative model D_gen(generator_params)."""

    @abc.abstractmethod
    def rollout(self, params: np.ndarray, env: EnvSpec) -> float:
        """Cost C(π_θ; E) ∈ [0, 1] of the policy with parameters ``params`` in ``env``."""

    def rollout_batch(self, params: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        """Costs of one policy on many environments, shape ``(len(envs),)``."""
        return np.array([self.rollout(params, env) for env in envs], dtype=np.float64)

    def rollout_pairs(self, params_batch: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        """Costs of policy k (row k of ``params_batch``) on ``envs[k]``, shape ``(len(envs),)``.

        Used for sampled policies (one draw per environment, e.g. Gaussian prior policies).
        """
        params_batch = np.atleast_2d(np.asarray(params_batch, dtype=np.float64))
        if params_batch.shape[0] != len(envs):
            raise InvalidInputError(
                f"rollout_pairs needs one parameter row per env, got {params_batch.shape[0]} "
                f"rows and {len(envs)} envs"
            )
        return np.array(
            [self.rollout(p, env) for p, env in zip(params_batch, envs, strict=True)],
            dtype=np.float64,
        )

    def evaluate(self, params_batch: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        """Costs of P policies (rows of ``params_batch``) on n environments, shape ``(P, n)``."""
        params_batch = np.atleast_2d(np.asarray(params_batch, dtype=np.float64))
        return np.stack([self.rollout_batch(p, envs) for p in params_batch]).reshape(
            len(params_batch), len(envs)
        )

    def config(self) -> dict[str, Any]:
        """JSON-serialisable constructor arguments; ``make(name, **config())`` rebuilds the task."""
        return {}

    def presets(self) -> Mapping[str, Mapping[str, Any]]:
        """Named run configurations (``smoke``, ``laptop``, ``paper``, …) as config overrides."""
        return {}

    def illustrate(self, params: np.ndarray, env: EnvSpec) -> list[tuple[str, str, Any]]:
        """Optional pictures for the report: ``(title, caption, matplotlib Figure)`` triples.

        The pipeline calls this once after certification, for the posterior's highest-weight
        prior policy on the first held-out environment, and saves each figure as SVG in the run
        folder (``figures/``). Import matplotlib inside the method (it is the optional
        ``report`` extra; an ``ImportError`` here makes the pipeline skip the pictures). Build
        figures with ``matplotlib.figure.Figure`` (not pyplot, no global state). Default: none.
        """
        return []

    def warm_start(self, generator: Mapping[str, Any]) -> WarmStart | None:
        """Optional: where algorithm A starts for one generator setting (default: ``None``).

        With ``[prior] warm_start = true`` the pipeline calls this once per generator point
        (``generator`` holds the keyword arguments of ``sample_generated``), *before* any real
        environment is sampled, and starts ES on every synthetic dataset of that point from
        ``WarmStart.params`` instead of ``initial_params()``; the result is frozen and hashed
        with the prior and recorded in the certificate (``provenance.algorithm``). E.g. a base
        network trained beforehand on environments drawn from the same D_gen(generator).

        Rules (what keeps the certificate valid): depend on ``generator`` and on the task's own
        fixed data and seeds only — never on environments of the real distribution D; be
        deterministic (the same generator gives the same parameters, bit for bit); return a
        ``pac_certify.tasks.WarmStart`` (parameters of shape ``(policy_dim,)``, a one-sentence
        description, a SHA-256 identifying it) or ``None`` for "no warm start".
        """
        return None

    def fingerprint(self) -> dict[str, str]:
        """Optional: ``{name: sha256}`` of the data files the task depends on (default ``{}``).

        E.g. shipped trained network weights. Recorded in the frozen prior's index and part of
        the run folder's identity, so editing such a file makes a resume refuse the folder
        instead of reusing units computed with the old file.
        """
        return {}

    @property
    def cost_grid(self) -> tuple[float, ...] | None:
        """Optional: the values a cost can take, fixed before any data (default ``None``).

        E.g. ``pac_certify.bounds.uniform_cost_grid(12)`` for a cost 1 − k/12, ``(0.0, 1.0)``
        for success/failure. With a grid the pipeline's ``certify`` chooses its bound families
        on it (``auto``: PAC-Bayes-kl, split-kl on this grid and un-expected Bernstein, δ split
        between them; ``[certify] family``) without an assumption about the data; every cost
        must lie on it. ``None``: PAC-Bayes-kl alone unless the config asks otherwise.
        """
        return None

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op unless overridden
        """Release simulator resources (e.g. a PyBullet client). Safe to call twice."""

    def __enter__(self) -> Task:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- registry


@dataclass(frozen=True)
class TaskInfo:
    """What the registry knows about a task before importing it."""

    name: str
    entry_point: str | Callable[..., Task]
    extra: str | None = None
    description: str = ""
    source: str = "builtin"


_REGISTRY: dict[str, TaskInfo] = {}
_ENTRY_POINTS_LOADED: list[bool] = [False]


def register(
    name: str,
    entry_point: str | Callable[..., Task],
    *,
    extra: str | None = None,
    description: str = "",
    override: bool = False,
) -> None:
    """Register a task under ``name``.

    ``entry_point`` is a factory (a ``Task`` subclass or function) or a lazy reference
    ``"package.module:ClassName"`` imported only when the task is made. ``extra`` names the
    pip extra of ``pac-certify`` that provides the task's optional dependencies.
    """
    _register(TaskInfo(name, entry_point, extra, description, "user"), override=override)


def _register(info: TaskInfo, *, override: bool = False) -> None:
    if not isinstance(info.name, str) or not info.name.isidentifier():
        raise InvalidInputError(f"task name must be a Python identifier, got {info.name!r}")
    if info.name in _REGISTRY and not override:
        raise InvalidInputError(
            f"task {info.name!r} is already registered (pass override=True to replace it)"
        )
    _REGISTRY[info.name] = info


def _load_entry_points() -> None:
    """Register third-party tasks from the entry-point group, once, each fault-isolated."""
    if _ENTRY_POINTS_LOADED[0]:
        return
    _ENTRY_POINTS_LOADED[0] = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _REGISTRY:
            continue
        try:
            _register(TaskInfo(ep.name, ep.value, None, "", f"entry point {ep.value}"))
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not break the others
            warnings.warn(
                f"ignoring simulator entry point {ep.name!r} ({ep.value}): {exc}", stacklevel=2
            )


def registered_tasks() -> list[TaskInfo]:
    """All known tasks (built-in, registered and from entry points), sorted by name."""
    _load_entry_points()
    return [_REGISTRY[name] for name in sorted(_REGISTRY)]


def task_info(name: str) -> TaskInfo:
    """Registry entry for ``name``; unknown names get a "did you mean" suggestion."""
    if name not in _REGISTRY:
        _load_entry_points()
    if name not in _REGISTRY:
        known = sorted(_REGISTRY)
        close = difflib.get_close_matches(str(name), known, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise InvalidInputError(
            f"unknown task {name!r}.{hint} Registered tasks: {', '.join(known) or '(none)'}"
        )
    return _REGISTRY[name]


def _resolve(info: TaskInfo) -> Callable[..., Task]:
    if callable(info.entry_point):
        return info.entry_point
    module_name, _, attr = info.entry_point.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        missing = getattr(exc, "name", None) or str(exc)
        if info.extra:
            raise MissingDependencyError(
                f"task {info.name!r} needs {missing!r}, which is not installed: "
                f"pip install 'pac-certify[{info.extra}]'"
            ) from exc
        raise MissingDependencyError(
            f"task {info.name!r} could not be imported from {module_name!r}: {exc}"
        ) from exc
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise MissingDependencyError(
            f"task {info.name!r}: {module_name!r} has no attribute {attr!r}"
        ) from exc


def make(name: str, **kwargs: Any) -> Task:
    """Build the task registered as ``name`` with constructor arguments ``kwargs``."""
    task = _resolve(task_info(name))(**kwargs)
    if not isinstance(task, Task):
        raise TaskCheckError(
            f"task {name!r}: the factory returned {type(task).__name__}, not a Task"
        )
    return task


@dataclass(frozen=True)
class RegisteredTask:
    """Picklable factory: ``RegisteredTask("toy", '{"hidden": 0}')()`` → ``make("toy", hidden=0)``.

    ``params_json`` is the canonical JSON of the constructor arguments (hashable, so workers can
    cache the built task).
    """

    name: str
    params_json: str = "{}"

    @classmethod
    def of(cls, name: str, params: Mapping[str, Any] | None = None) -> RegisteredTask:
        text = json.dumps(dict(params or {}), sort_keys=True, separators=(",", ":"))
        return cls(name, text)

    @property
    def params(self) -> dict[str, Any]:
        return json.loads(self.params_json)

    def __call__(self) -> Task:
        try:
            return make(self.name, **self.params)
        except TypeError as exc:
            raise InvalidInputError(f"task_params for task {self.name!r}: {exc}") from exc


def resolve_task(task: str, params: Mapping[str, Any] | None = None) -> RegisteredTask | TaskRef:
    """The task factory for a run config's ``task``: a registered name or ``"module:Class"``.

    Pass it as ``resolve=`` to ``pac_certify.experiment_config`` and
    ``pac_certify.run_experiment`` to run registered tasks from Python.
    """
    if is_reference(task):
        return TaskRef.of(task, params)
    task_info(task)  # an unknown name fails here, with a suggestion
    return RegisteredTask.of(task, params)


# --------------------------------------------------------------------------- checker


@dataclass(frozen=True)
class TaskCheckReport:
    """What ``check_task`` verified, for logs and tests."""

    name: str
    policy_dim: int
    n_rollouts: int
    checks: tuple[str, ...] = field(default_factory=tuple)


def _fail(task: Task, message: str) -> TaskCheckError:
    return TaskCheckError(f"task {task.name or type(task).__name__!r}: {message}")


def _check_spec(task: Task, spec: object, origin: str) -> EnvSpec:
    if not isinstance(spec, dict):
        raise _fail(task, f"{origin} must return a dict spec, got {type(spec).__name__}")
    try:
        text = json.dumps(spec, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise _fail(task, f"{origin} returned a spec that is not plain JSON: {exc}") from exc
    if json.loads(text) != spec:
        raise _fail(task, f"{origin} returned a spec that changes in a JSON round trip")
    return json.loads(text)


def _check_cost(task: Task, cost: object, where: str) -> float:
    if isinstance(cost, (bool, np.bool_)) or not isinstance(
        cost, (float, int, np.floating, np.integer)
    ):
        raise _fail(task, f"rollout must return a number, got {type(cost).__name__} {where}")
    value = float(cost)
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise _fail(task, f"rollout returned cost {value!r} outside [0, 1] {where}")
    return value


def check_task(
    task: Task, *, n_envs: int = 3, seed: int = 0, warm_start: bool = True
) -> TaskCheckReport:
    """Validate that ``task`` honours the ``Task`` contract; raise ``TaskCheckError`` if not.

    Checks: a name and a positive ``policy_dim``; deterministic, finite initial parameters of the
    right shape; seeded, JSON-round-trippable specs from both distributions; costs are numbers in
    [0, 1]; rollouts are deterministic and give the same cost on a JSON-round-tripped spec;
    ``rollout_batch``, ``evaluate`` and ``rollout_pairs`` agree bit for bit with ``rollout``;
    ``fingerprint()`` is a dict of SHA-256 strings and stable; ``warm_start`` at the default
    generator is ``None`` or a ``WarmStart`` of the right shape, the same twice (skip this one
    with ``warm_start=False`` if the hook is expensive).
    """
    checks: list[str] = []
    if not isinstance(task, Task):
        raise TaskCheckError(f"{type(task).__name__} is not a simulators.Task")
    if not task.name:
        raise _fail(task, "the class attribute `name` is empty")
    dim = task.policy_dim
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise _fail(task, f"policy_dim must be a positive int, got {dim!r}")
    theta0 = np.asarray(task.initial_params())
    if theta0.shape != (dim,) or theta0.dtype != np.float64:
        raise _fail(
            task,
            f"initial_params() must be float64 of shape ({dim},), "
            f"got {theta0.dtype} {theta0.shape}",
        )
    if not np.isfinite(theta0).all():
        raise _fail(task, "initial_params() contains NaN or inf")
    if not np.array_equal(theta0, task.initial_params()):
        raise _fail(task, "initial_params() is not deterministic")
    checks.append("initial_params: shape, dtype, finite, deterministic")

    samplers: list[tuple[str, Callable[[np.random.Generator], object]]] = [
        ("sample_real", task.sample_real),
        ("sample_generated", lambda rng: task.sample_generated(rng, **task.generator_defaults)),
    ]
    envs: list[EnvSpec] = []
    for label, sampler in samplers:
        first = [
            _check_spec(task, sampler(np.random.default_rng([seed, i])), label)
            for i in range(n_envs)
        ]
        again = [
            _check_spec(task, sampler(np.random.default_rng([seed, i])), label)
            for i in range(n_envs)
        ]
        if first != again:
            raise _fail(task, f"{label} is not a pure function of the rng seed")
        if n_envs > 1 and all(spec == first[0] for spec in first):
            raise _fail(task, f"{label} returned the same spec for {n_envs} different seeds")
        envs.extend(first)
        checks.append(f"{label}: seeded, JSON round trip, varies with the seed")

    rng = np.random.default_rng(seed)
    scale = max(1.0, float(np.max(np.abs(theta0))))
    params = [theta0, theta0 + 0.1 * scale * rng.standard_normal(dim)]
    n_rollouts = 0
    for k, theta in enumerate(params):
        single = []
        for j, env in enumerate(envs):
            where = f"(params #{k}, env #{j})"
            cost = _check_cost(task, task.rollout(theta.copy(), env), where)
            if (
                _check_cost(task, task.rollout(theta.copy(), json.loads(json.dumps(env))), where)
                != cost
            ):
                raise _fail(task, f"rollout is not deterministic {where}")
            single.append(cost)
            n_rollouts += 2
        batch = np.asarray(task.rollout_batch(theta.copy(), envs), dtype=np.float64)
        if batch.shape != (len(envs),) or not np.array_equal(batch, np.array(single)):
            raise _fail(task, f"rollout_batch disagrees with rollout for params #{k}")
        n_rollouts += len(envs)
    grid = np.asarray(task.evaluate(np.stack(params), envs), dtype=np.float64)
    expected = np.stack([task.rollout_batch(p.copy(), envs) for p in params])
    if grid.shape != expected.shape or not np.array_equal(grid, expected):
        raise _fail(task, "evaluate disagrees with rollout_batch")
    n_rollouts += 2 * grid.size
    pair_params = np.stack([params[j % len(params)] for j in range(len(envs))])
    pairs = np.asarray(task.rollout_pairs(pair_params.copy(), envs), dtype=np.float64)
    if pairs.shape != (len(envs),) or not np.array_equal(
        pairs, np.array([expected[j % len(params), j] for j in range(len(envs))])
    ):
        raise _fail(task, "rollout_pairs disagrees with rollout")
    n_rollouts += len(envs)
    checks.append("rollout: costs in [0, 1], deterministic, JSON-spec invariant")
    checks.append("rollout_batch, evaluate and rollout_pairs agree bit for bit with rollout")
    config = task.config()
    try:
        json.dumps(config, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise _fail(task, f"config() is not JSON-serialisable: {exc}") from exc
    checks.append("config: JSON-serialisable")
    try:
        fingerprint = check_fingerprint(task)
    except InvalidInputError as exc:
        raise _fail(task, str(exc)) from exc
    if check_fingerprint(task) != fingerprint:
        raise _fail(task, "fingerprint() is not deterministic")
    checks.append("fingerprint: name -> sha256, deterministic")
    try:
        declared = check_cost_grid_of(task)
    except InvalidInputError as exc:
        raise TaskCheckError(str(exc)) from exc
    if declared is not None:
        off = [c for c in grid.flatten() if min(abs(c - b) for b in declared) > 1e-9]
        if off:
            raise _fail(task, f"rollout returned cost {off[0]!r}, not on its cost_grid")
    checks.append("cost_grid: None or increasing values in [0, 1] holding the costs")
    if warm_start:
        generator = dict(task.generator_defaults)
        try:
            first = check_warm_start(task, generator)
            second = check_warm_start(task, generator)
        except InvalidInputError as exc:
            raise _fail(task, str(exc)) from exc
        if (first is None) != (second is None) or (
            first is not None
            and (
                not np.array_equal(first.params, second.params)
                or (first.description, first.sha256) != (second.description, second.sha256)
            )
        ):
            raise _fail(task, "warm_start is not deterministic")
        checks.append("warm_start: None or a WarmStart of shape (policy_dim,), deterministic")
    return TaskCheckReport(task.name, int(dim), n_rollouts, tuple(checks))
