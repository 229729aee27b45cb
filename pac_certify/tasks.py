"""Tasks as the core sees them: factories, importable references, warm starts, fingerprints.

The core never imports a simulator package (``simulators`` sits above it). A task reaches the
pipeline as a *factory*: a picklable zero-argument callable that builds it, called once per
worker process (``executors.cached_task``). Factories that are hashable frozen values are built
once per worker:

- ``TaskRef("package.module:Class", params_json)``: a class found by ``importlib`` and called
  with the constructor arguments ``params`` (this module; no registry involved);
- ``simulators.RegisteredTask(name, params_json)``: a task of the simulator registry (what the
  CLI, the composition root, passes for ``--task toy``).

``resolve_reference(task, params)`` is the core's resolver of a run config's ``task`` (only
importable references); the CLI passes ``simulators.resolve_task``, which knows the registry.

Three optional hooks of a task are read here, so that the pipeline can rely on their form:

- ``Task.warm_start(generator) -> WarmStart | None``: the starting point of algorithm A for one
  generator setting, computed from the generator parameters only (``check_warm_start``);
- ``Task.fingerprint() -> {name: sha256}``: hashes of the data files the task depends on, e.g.
  trained network weights (``check_fingerprint``); part of a run's identity, so editing them
  invalidates a resume instead of silently reusing stale units;
- ``Task.cost_grid -> tuple[float, ...] | None``: the values a cost can take, fixed before any
  data (``check_cost_grid_of``), e.g. {0, 1/12, …, 1} for 1 − k/12; ``certify`` then chooses its
  bound families on it (``pac_certify.families``) without an assumption about the data.
"""

from __future__ import annotations

import importlib
import json
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = [
    "TaskRef",
    "WarmStart",
    "check_cost_grid_of",
    "check_fingerprint",
    "check_warm_start",
    "is_reference",
    "resolve_reference",
]

_IDENTIFIER = r"[A-Za-z_][A-Za-z0-9_]*"
_REFERENCE = re.compile(rf"^{_IDENTIFIER}(\.{_IDENTIFIER})*:{_IDENTIFIER}(\.{_IDENTIFIER})*$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
# what the pipeline calls on a task: a built object without these is not a task
_TASK_METHODS = ("initial_params", "sample_real", "sample_generated", "evaluate")

TaskFactory = Callable[[], Any]
Resolver = Callable[[str, Mapping[str, Any]], TaskFactory]


def is_reference(task: str) -> bool:
    """``True`` for an importable reference ``"package.module:Class"``."""
    return isinstance(task, str) and bool(_REFERENCE.match(task))


def _params_json(params: Mapping[str, Any] | None) -> str:
    return json.dumps(dict(params or {}), sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class TaskRef:
    """Picklable factory of the task class ``reference`` = ``"package.module:Class"``.

    ``TaskRef.of("simulators.toy:ToyTask", {"hidden": 2})()`` imports ``simulators.toy`` and
    returns ``ToyTask(hidden=2)``. ``params_json`` is the canonical JSON of the constructor
    arguments (hashable, so each worker builds the task once).
    """

    reference: str
    params_json: str = "{}"

    def __post_init__(self) -> None:
        if not is_reference(self.reference):
            raise InvalidInputError(
                f"task reference must look like 'package.module:Class', got {self.reference!r}"
            )

    @classmethod
    def of(cls, reference: str, params: Mapping[str, Any] | None = None) -> TaskRef:
        return cls(reference, _params_json(params))

    @property
    def name(self) -> str:
        """The run config's ``task``: the reference itself."""
        return self.reference

    @property
    def params(self) -> dict[str, Any]:
        return json.loads(self.params_json)

    def __call__(self) -> Any:
        module_name, _, attr = self.reference.partition(":")
        try:
            target: Any = importlib.import_module(module_name)
        except ImportError as exc:
            raise InvalidInputError(
                f"task {self.reference!r}: cannot import {module_name!r}: {exc}"
            ) from exc
        try:
            for part in attr.split("."):
                target = getattr(target, part)
        except AttributeError as exc:
            raise InvalidInputError(
                f"task {self.reference!r}: {module_name!r} has no attribute {attr!r}"
            ) from exc
        try:
            task = target(**self.params)
        except TypeError as exc:
            raise InvalidInputError(f"task_params for task {self.reference!r}: {exc}") from exc
        missing = [name for name in _TASK_METHODS if not callable(getattr(task, name, None))]
        if missing:
            raise InvalidInputError(
                f"task {self.reference!r} built a {type(task).__name__} without "
                f"{', '.join(missing)}: not a task (see simulators.Task)"
            )
        return task


def resolve_reference(task: str, params: Mapping[str, Any] | None = None) -> TaskRef:
    """The core's task resolver: ``TaskRef`` of an importable reference, nothing else.

    A registered name (``"toy"``) is refused with a message naming the resolver that knows the
    registry: the core does not import ``simulators``.
    """
    if not is_reference(task):
        raise InvalidInputError(
            f"task {task!r} is not an importable reference 'package.module:Class'; a registered "
            "task name is resolved by its registry: pass resolve=simulators.resolve_task (what "
            "`pac-certify run` does)"
        )
    return TaskRef.of(task, params)


# --------------------------------------------------------------------------- the two hooks


@dataclass(frozen=True)
class WarmStart:
    """What ``Task.warm_start(generator)`` returns: where algorithm A starts for that generator.

    ``params`` is the starting parameter vector θ_0 (shape ``(policy_dim,)``, e.g. a base network
    trained beforehand on environments of the same generative model D_gen only);
    ``description`` says in a sentence how it was obtained; ``sha256`` identifies it (e.g. the
    hash of the weights file and of the recipe that made it); ``n_rollouts`` counts the rollouts
    spent on it now (0 if it was loaded). Recorded in the frozen prior and the certificate.
    """

    params: np.ndarray
    description: str
    sha256: str
    n_rollouts: int = 0

    def __post_init__(self) -> None:
        params = np.array(self.params, dtype=np.float64, copy=True)
        if params.ndim != 1 or params.size == 0 or not np.isfinite(params).all():
            raise InvalidInputError("WarmStart.params must be a finite non-empty 1-D vector")
        params.setflags(write=False)
        object.__setattr__(self, "params", params)
        if not isinstance(self.description, str) or not self.description.strip():
            raise InvalidInputError("WarmStart.description must be a non-empty sentence")
        if not isinstance(self.sha256, str) or not _SHA256.match(self.sha256):
            raise InvalidInputError(
                f"WarmStart.sha256 must be 64 lowercase hex digits, got {self.sha256!r}"
            )
        if isinstance(self.n_rollouts, bool) or not isinstance(self.n_rollouts, int):
            raise InvalidInputError(f"WarmStart.n_rollouts must be an int, got {self.n_rollouts!r}")
        if self.n_rollouts < 0:
            raise InvalidInputError(f"WarmStart.n_rollouts must be >= 0, got {self.n_rollouts}")


def check_warm_start(task: Any, generator: Mapping[str, Any]) -> WarmStart | None:
    """``task.warm_start(generator)``, checked: ``None`` or a ``WarmStart`` of the right size.

    A task without the hook has no warm start (``None``).
    """
    hook = getattr(task, "warm_start", None)
    if hook is None:
        return None
    out = hook(dict(generator))
    if out is None:
        return None
    if not isinstance(out, WarmStart):
        raise InvalidInputError(
            f"task {getattr(task, 'name', '')!r}: warm_start must return a "
            f"pac_certify.tasks.WarmStart or None, got {type(out).__name__}"
        )
    dim = int(task.policy_dim)
    if out.params.shape != (dim,):
        raise InvalidInputError(
            f"task {getattr(task, 'name', '')!r}: warm_start returned parameters of shape "
            f"{out.params.shape}, expected ({dim},)"
        )
    return out


def check_fingerprint(task: Any) -> dict[str, str]:
    """``task.fingerprint()``, checked: a ``{name: sha256}`` dict, sorted (``{}`` without it)."""
    hook = getattr(task, "fingerprint", None)
    out = {} if hook is None else hook()
    if not isinstance(out, Mapping) or not all(
        isinstance(k, str) and isinstance(v, str) and _SHA256.match(v) for k, v in out.items()
    ):
        raise InvalidInputError(
            f"task {getattr(task, 'name', '')!r}: fingerprint() must return a dict of "
            f"name -> 64-hex sha256 strings, got {out!r}"
        )
    return dict(sorted(out.items()))


def check_cost_grid_of(task: Any) -> tuple[float, ...] | None:
    """``task.cost_grid``, checked (strictly increasing values in [0, 1]); ``None`` without it."""
    from .variance_bounds import check_cost_grid

    grid = getattr(task, "cost_grid", None)
    if grid is None:
        return None
    name = f"task {getattr(task, 'name', '')!r}: cost_grid"
    return tuple(float(b) for b in check_cost_grid(grid, name))
