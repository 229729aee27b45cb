"""``DroneTask``: the drone experiment of paper §V-A in the original code's world.

Registered as ``"drone"`` (``"drone_paper"`` is a deprecated alias of it). A policy θ (13,943
parameters, ``policy``) maps the 50 × 50 depth image to one of the 25 primitives, K = 12
times; the cost is 1 − k/K (``cost="primitives"``, the paper's) or the original's per-waypoint
cost (``cost="waypoints"``). D has N_O = 23 obstacles (the ceiling, two walls and 20
cylinders), D_gen(N_O) the same with another N_O.
θ = 0 is the original's DepthFilter policy and ES's starting point (μ₀ = 0).

Backends: ``"analytic"`` (the exact kernels of this package, compiled with numba when it is
installed) and ``"pybullet"`` (the original scene in PyBullet, ``backend_pybullet``: the
reference, bitwise-equal costs).
"""

from __future__ import annotations

import warnings
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from pac_certify._validate import check_choice
from pac_certify.bounds import uniform_cost_grid
from pac_certify.errors import InvalidInputError
from simulators.base import EnvSpec, Task, WarmStart

from . import weights
from .envs import (
    SPEC_KEYS,
    Obstacles,
    Scene,
    build_scenes,
    parse_environment,
    sample_environment,
)
from .episode import COSTS, N_WAYPOINTS, costs_from_outcome, run_rollouts
from .policy import N_PARAMS
from .world import HORIZON

__all__ = ["BACKENDS", "DroneTask", "make_drone_paper"]

BACKENDS = ("analytic", "pybullet")
#: parsed environments kept per process (~25 KB each, ~400 MB when full): more than the paper
#: preset's N + N_test = 14,480, since the pipeline evaluates every prior policy on all of them
_CACHE_SIZE = 16_384
#: packed scenes kept per task (``DroneTask.run``): at most this many environment lists, of at
#: most ``_SCENE_CACHE_ENVS`` environments in all (~60 KB each packed), so that ES's repeated
#: calls on the same dataset Ŝ_i do not re-pack it; a longer list is packed and not kept
_SCENE_CACHE_SIZE = 8
_SCENE_CACHE_ENVS = 4_096


def _check_int(value: object, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InvalidInputError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


#: constructor arguments of the dense drone world this task replaced (issue 10)
_REMOVED = {
    "drone_radius": "the drone now collides as the original's body hull (r 0.3 m × 0.1 m)",
    "policy_seed": "θ = 0 (the DepthFilter policy) is the initial policy, nothing is random",
}


def _check_removed(removed: Mapping[str, Any]) -> None:
    for key in removed:
        if key in _REMOVED:
            raise InvalidInputError(
                f"drone task parameter {key!r} was removed with the dense drone world (issue 10: "
                f"the drone task is now the original code's world): {_REMOVED[key]}"
            )
        raise InvalidInputError(
            f"unknown drone task parameter {key!r} (known: backend, real_n_obstacles, cost, "
            "horizon)"
        )


def _cache_key(env: object) -> tuple | None:
    """The parse cache's key: the exact float64 arrays ``parse_environment`` converts the spec's
    lists into (equal keys parse to identical environments), None if they do not convert."""
    if not isinstance(env, Mapping) or set(env) != set(SPEC_KEYS):
        return None
    try:
        arrays = [np.asarray(env[k], dtype=np.float64) for k in SPEC_KEYS]
    except (TypeError, ValueError):
        return None
    return tuple((a.shape, a.tobytes()) for a in arrays)


def make_drone_paper(**params: Any) -> DroneTask:
    """The deprecated registry name ``"drone_paper"``: the same task as ``"drone"``."""
    warnings.warn(
        "task 'drone_paper' is now the default drone task: use 'drone' (the name "
        "'drone_paper' will be removed)",
        FutureWarning,
        stacklevel=2,
    )
    return DroneTask(**params)


class DroneTask(Task):
    """The drone task in the original code's world; JSON-serialisable constructor arguments.

    Args:
        backend: ``"analytic"`` or ``"pybullet"``.
        real_n_obstacles: N_O of the real distribution D (23: the ceiling, two walls, 20
            cylinders).
        cost: ``"primitives"`` (1 − k/K) or ``"waypoints"`` (the original's).
        horizon: K, primitives per episode (12).
    """

    name: ClassVar[str] = "drone"
    #: the generative model's N_O; 30 is Table I's setting
    generator_defaults: ClassVar[Mapping[str, Any]] = {"n_obstacles": 30}

    def __init__(
        self,
        backend: str = "analytic",
        real_n_obstacles: int = 23,
        cost: str = "primitives",
        horizon: int = HORIZON,
        **removed: Any,
    ) -> None:
        _check_removed(removed)
        self.backend = check_choice(backend, "backend", BACKENDS)
        self.cost = check_choice(cost, "cost", COSTS)
        self.real_n_obstacles = _check_int(real_n_obstacles, "real_n_obstacles", 3)
        self.horizon = _check_int(horizon, "horizon", 1)
        self._parsed: OrderedDict[tuple, Obstacles] = OrderedDict()
        self._scenes: OrderedDict[tuple, Scene] = OrderedDict()
        self._simulator = None
        if self.backend == "pybullet":
            from .backend_pybullet import PyBulletReference

            self._simulator = PyBulletReference()

    # ------------------------------------------------------------------ Task API

    @property
    def policy_dim(self) -> int:
        return N_PARAMS

    def initial_params(self) -> np.ndarray:
        """θ = 0: the network outputs 0 and the policy is the DepthFilter alone (ES's μ₀)."""
        return np.zeros(N_PARAMS)

    def sample_real(self, rng: np.random.Generator) -> EnvSpec:
        """E ~ D: ``real_n_obstacles`` obstacles."""
        return sample_environment(rng, self.real_n_obstacles)

    def sample_generated(
        self, rng: np.random.Generator, n_obstacles: int = 30, **unknown: Any
    ) -> EnvSpec:
        """E ~ D_gen(N_O = ``n_obstacles``)."""
        if unknown:
            raise InvalidInputError(
                f"unknown generator parameter(s) {sorted(unknown)} for task {self.name!r} "
                f"(known: {sorted(self.generator_defaults)})"
            )
        return sample_environment(rng, n_obstacles)

    def rollout(self, params: np.ndarray, env: EnvSpec) -> float:
        return float(self.evaluate(np.asarray(params)[None, :], [env])[0, 0])

    def rollout_batch(self, params: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        return self.evaluate(np.asarray(params)[None, :], envs)[0]

    def evaluate(self, params_batch: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        """Costs (P, n) of P policies on n environments."""
        params_batch = self._check_params(params_batch)
        p, n = params_batch.shape[0], len(envs)
        policy_of = np.repeat(np.arange(p), n)
        env_of = np.tile(np.arange(n), p)
        return self._costs(params_batch, policy_of, env_of, envs).reshape(p, n)

    def rollout_pairs(self, params_batch: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        """Costs of policy k on ``envs[k]``."""
        params_batch = self._check_params(params_batch)
        if params_batch.shape[0] != len(envs):
            raise InvalidInputError(
                f"rollout_pairs needs one parameter row per env, got {params_batch.shape[0]} "
                f"rows and {len(envs)} envs"
            )
        idx = np.arange(len(envs))
        return self._costs(params_batch, idx, idx, envs)

    def config(self) -> dict[str, Any]:
        return {
            "backend": self.backend,
            "real_n_obstacles": self.real_n_obstacles,
            "cost": self.cost,
            "horizon": self.horizon,
        }

    def presets(self) -> Mapping[str, Mapping[str, Any]]:
        from .presets import PRESETS

        return PRESETS

    @property
    def cost_grid(self) -> tuple[float, ...]:
        """The values a cost can take, fixed before any data (for split-kl and ``auto``):
        {0, 1/K, …, 1} for 1 − k/K, {0, 1/(K·W − 1), …, 1} for the per-waypoint cost."""
        levels = self.horizon if self.cost == "primitives" else self.horizon * N_WAYPOINTS - 1
        return tuple(uniform_cost_grid(levels).tolist())

    def illustrate(self, params: np.ndarray, env: EnvSpec) -> list[tuple[str, str, Any]]:
        """The report's picture of the task: one environment and one rollout of ``params``
        (``plot.plot_rollout``; needs matplotlib, the ``report`` extra)."""
        from .plot import plot_rollout
        from .trace import rollout_trace

        trace = rollout_trace(self, params, env)
        outcome = (
            f"touched an obstacle during primitive {trace.collision_step + 1}"
            if trace.collision_step is not None
            else f"completed all {self.horizon} primitives"
        )
        caption = (
            "Left: top view of one held-out real environment (walls at x = ±5 m, the tilted "
            "cylinders' axes inside the flight volume 0 ≤ z ≤ 4 m) and the motion primitives "
            f"the certified policy chose from the start at (0, 0, 2) m; the drone {outcome}. "
            "Right: the 50×50 depth image it saw before its first decision."
        )
        return [("One environment and one rollout", caption,
                 plot_rollout(self, params, env, trace=trace))]  # fmt: skip

    def warm_start(self, generator: Mapping[str, Any]) -> WarmStart | None:
        """The shipped base network for this N_O (``data/base_no{N_O}.npz``), if there is one.

        It was trained by ``imitation.train_base_network`` on D_gen(N_O) only — DAgger of a
        privileged planner (its recipe's ``planner``), fixed seeds, no real environment —
        and is regenerated by ``python -m simulators.drone.train_base``. ``None``
        (no warm start) for an N_O without shipped weights.
        """
        n_obstacles = int(generator.get("n_obstacles", self.generator_defaults["n_obstacles"]))
        return weights.load_base(n_obstacles)

    def fingerprint(self) -> dict[str, str]:
        """SHA-256 of every shipped base network (part of a run's identity)."""
        return weights.fingerprint()

    # ------------------------------------------------------------------ beyond the protocol

    def parse(self, env: EnvSpec) -> Obstacles:
        """The validated environment (cached per process: parsing builds 20 meshes)."""
        return self._parse(env, _cache_key(env))

    def _parse(self, env: EnvSpec, key: tuple | None) -> Obstacles:
        if key is not None and key in self._parsed:
            self._parsed.move_to_end(key)
            return self._parsed[key]
        parsed = parse_environment(env)
        parsed.packed  # noqa: B018 - pack its meshes now, with the parsing (cached with it)
        if key is not None:
            self._parsed[key] = parsed
            while len(self._parsed) > _CACHE_SIZE:
                self._parsed.popitem(last=False)
        return parsed

    def run(
        self,
        params_batch: np.ndarray,
        policy_of: np.ndarray,
        env_of: np.ndarray,
        envs: Sequence[EnvSpec],
        *,
        record_depth: bool = False,
    ) -> dict[str, np.ndarray]:
        """The full outcome of rollouts (policy_of[r], env_of[r]) (``episode.run_rollouts``).

        Raises
        ------
        InvalidInputError
            When ``policy_of`` / ``env_of`` are not equally long integer index arrays into
            ``params_batch`` / ``envs`` (the compiled kernel does not check its indices).
        """
        policy_of = _rollout_index(policy_of, len(params_batch), "policy_of", "params_batch")
        env_of = _rollout_index(env_of, len(envs), "env_of", "envs")
        if policy_of.shape != env_of.shape:
            raise InvalidInputError(
                f"policy_of and env_of must be equally long, got {policy_of.size} and {env_of.size}"
            )
        keys = [_cache_key(env) for env in envs]
        if self._simulator is not None:
            parsed = [self._parse(env, key) for env, key in zip(envs, keys, strict=True)]
            return self._simulator.run(params_batch, policy_of, env_of, parsed, self.horizon)
        scene = self._scene(envs, keys)
        return run_rollouts(
            params_batch, policy_of, env_of, scene, horizon=self.horizon, record_depth=record_depth
        )

    def _scene(self, envs: Sequence[EnvSpec], keys: list[tuple | None]) -> Scene:
        """``envs`` parsed and packed (``envs.build_scenes``), cached by their parse-cache keys
        (equal keys: identical environments, so an identical scene)."""
        cacheable = len(envs) <= _SCENE_CACHE_ENVS and all(k is not None for k in keys)
        key = tuple(keys)
        if cacheable and key in self._scenes:
            self._scenes.move_to_end(key)
            return self._scenes[key]
        scene = build_scenes([self._parse(env, k) for env, k in zip(envs, keys, strict=True)])
        if cacheable:
            self._scenes[key] = scene
            total = sum(s.n_envs for s in self._scenes.values())
            while len(self._scenes) > _SCENE_CACHE_SIZE or total > _SCENE_CACHE_ENVS:
                total -= self._scenes.popitem(last=False)[1].n_envs
        return scene

    def close(self) -> None:
        if self._simulator is not None:
            self._simulator.close()

    def _costs(self, params_batch, policy_of, env_of, envs) -> np.ndarray:
        if len(policy_of) == 0:
            return np.zeros(0)
        out = self.run(params_batch, policy_of, env_of, envs)
        return costs_from_outcome(out["step"], out["waypoint"], self.cost, self.horizon)

    def _check_params(self, params_batch: np.ndarray) -> np.ndarray:
        arr = np.asarray(params_batch, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != N_PARAMS:
            raise InvalidInputError(
                f"params must have shape (P, {N_PARAMS}) or ({N_PARAMS},), "
                f"got {np.shape(params_batch)}"
            )
        if not np.isfinite(arr).all():
            raise InvalidInputError("params must be finite")
        return arr


def _rollout_index(index: Any, size: int, name: str, into: str) -> np.ndarray:
    """``index`` as a 1-D int64 array of valid positions into a sequence of length ``size``."""
    array = np.asarray(index)
    if array.ndim != 1 or (array.size and array.dtype.kind not in "iu"):
        raise InvalidInputError(
            f"{name} must be a 1-D array of integer indices, got {array.dtype} of shape "
            f"{array.shape}"
        )
    if array.size and (array.min() < 0 or array.max() >= size):
        raise InvalidInputError(
            f"{name} must index {into} (0 ≤ {name} < {size}), got values from {array.min()} "
            f"to {array.max()}"
        )
    return array.astype(np.int64, copy=False)
