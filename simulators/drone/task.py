"""``DroneTask``: vision-based quadrotor navigation through obstacle fields (paper §V-A).

A policy maps the onboard 50×50 depth image to one of 25 motion primitives, K = 12 times in
a receding horizon; the cost is 1 − k/K (k primitives completed before the first collision).
D places ``real_n_obstacles`` = 23 cylinders (the paper's N_O); D_gen the same with another
count ``n_obstacles``. The walls, floor and ceiling of the tunnel are always there and are
not counted (the original code counted the two walls and the ceiling among its 23 and
placed 20 cylinders: set ``real_n_obstacles=20`` to mimic it). So N_O = 23 in the paper's
sweep is exactly the real distribution.

Two interchangeable backends give the same depth images and the same cost for every
rollout: ``"analytic"`` (default, vectorised numpy over all rollouts in lockstep) and
``"pybullet"`` (real PyBullet, the reference; needs ``pip install 'pac-certify[sim]'``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from pac_certify._validate import check_choice
from pac_certify.errors import InvalidInputError
from simulators.base import EnvSpec, Task

from .backend_analytic import AnalyticScenes
from .envs import Obstacles, parse_environment, sample_environment
from .episode import COSTS, EpisodeBatch, costs_from_collisions, run_episodes
from .policy import DepthPolicy
from .primitives import build_library
from .world import DroneWorld

__all__ = ["BACKENDS", "DroneTask"]

BACKENDS = ("analytic", "pybullet")
_ENV_BLOCK = 64  # environments prepared together by the analytic backend


def _check_int(value: object, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InvalidInputError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


class DroneTask(Task):
    """The drone task; constructor arguments are JSON-serialisable and returned by ``config``.

    Args:
        backend: ``"analytic"`` or ``"pybullet"``.
        real_n_obstacles: cylinders per environment of the real distribution D (23).
        cost: ``"primitives"`` (1 − k/K, the paper's) or ``"waypoints"`` (1 − f/(K·W), f the
            collision-free waypoints before the first collision, the original code's option).
        horizon: K, primitives per episode (12).
        drone_radius: radius (m) of the sphere the drone is checked as (0.2).
        policy_seed: seed of the initial network parameters.
    """

    name: ClassVar[str] = "drone"
    #: the generative model's N_O; 30 is Table I's setting (D_gen's best in Fig. 3)
    generator_defaults: ClassVar[Mapping[str, Any]] = {"n_obstacles": 30}

    def __init__(
        self,
        backend: str = "analytic",
        real_n_obstacles: int = 23,
        cost: str = "primitives",
        horizon: int = 12,
        drone_radius: float = 0.2,
        policy_seed: int = 0,
    ) -> None:
        self.backend = check_choice(backend, "backend", BACKENDS)
        self.cost = check_choice(cost, "cost", COSTS)
        self.real_n_obstacles = _check_int(real_n_obstacles, "real_n_obstacles", 0)
        self.horizon = _check_int(horizon, "horizon", 1)
        self.policy_seed = _check_int(policy_seed, "policy_seed", 0)
        if isinstance(drone_radius, bool) or not isinstance(drone_radius, (int, float)):
            raise InvalidInputError(f"drone_radius must be a number, got {drone_radius!r}")
        self.drone_radius = float(drone_radius)
        self.world = DroneWorld(horizon=self.horizon, drone_radius=self.drone_radius)
        self.library = build_library(self.world)
        self.policy = DepthPolicy(self.world.image_size, self.library.size)
        self._simulator = None
        if self.backend == "pybullet":
            from .backend_pybullet import NEAR_PLANE, PyBulletSimulator

            reach = NEAR_PLANE * math.sqrt(1.0 + 2.0 * self.world.tan_half_fov**2)
            r_hi = self.world.radius_range[1]
            clearance = self.drone_radius - (self.world.circumscribed_radius(r_hi) - r_hi)
            if reach >= clearance:
                raise InvalidInputError(
                    f"drone_radius {drone_radius!r} is too small for the pybullet backend's "
                    f"near plane ({NEAR_PLANE} m): use drone_radius > {reach + 0.002:.3f}"
                )
            self._simulator = PyBulletSimulator(self.world, self.library)

    # ------------------------------------------------------------------ Task API

    @property
    def policy_dim(self) -> int:
        return self.policy.n_params

    def initial_params(self) -> np.ndarray:
        return self.policy.initial_params(self.policy_seed)

    def sample_real(self, rng: np.random.Generator) -> EnvSpec:
        """E ~ D: ``real_n_obstacles`` cylinders."""
        return sample_environment(rng, self.real_n_obstacles, self.world)

    def sample_generated(
        self, rng: np.random.Generator, n_obstacles: int = 30, **unknown: Any
    ) -> EnvSpec:
        """E ~ D_gen(N_O = ``n_obstacles``): the same sampler with another obstacle count."""
        if unknown:
            raise InvalidInputError(
                f"unknown generator parameter(s) {sorted(unknown)} for task 'drone' "
                f"(known: {sorted(self.generator_defaults)})"
            )
        return sample_environment(rng, n_obstacles, self.world)

    def rollout(self, params: np.ndarray, env: EnvSpec) -> float:
        return float(self.evaluate(np.asarray(params)[None, :], [env])[0, 0])

    def rollout_batch(self, params: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        return self.evaluate(np.asarray(params)[None, :], envs)[0]

    def evaluate(self, params_batch: np.ndarray, envs: Sequence[EnvSpec]) -> np.ndarray:
        """Costs (P, n) of P policies on n environments, all rollouts stepped in lockstep."""
        params_batch = self._check_params(params_batch)
        outcome = self.run(params_batch, envs)
        return costs_from_collisions(outcome.first_collision, self.world, self.cost)

    def config(self) -> dict[str, Any]:
        return {
            "backend": self.backend,
            "real_n_obstacles": self.real_n_obstacles,
            "cost": self.cost,
            "horizon": self.horizon,
            "drone_radius": self.drone_radius,
            "policy_seed": self.policy_seed,
        }

    def presets(self) -> Mapping[str, Mapping[str, Any]]:
        from .presets import PRESETS

        return PRESETS

    def illustrate(self, params: np.ndarray, env: EnvSpec) -> list[tuple[str, str, Any]]:
        """The report's picture of the task: one environment and one rollout of ``params``
        (``plot.plot_rollout``; needs matplotlib, the ``report`` extra)."""
        from .plot import plot_rollout
        from .trace import rollout_trace

        trace = rollout_trace(self, params, env)
        outcome = (
            f"collided during primitive {trace.collision_step + 1}"
            if trace.collision_step is not None
            else f"completed all {self.world.horizon} primitives"
        )
        caption = (
            "Left: top view of one held-out real environment (walls at x = ±5 m, the tilted "
            "cylinders' footprints at flight height) and the motion primitives the certified "
            f"policy chose from the start at (0, 0, 2) m; the drone {outcome}. Right: the "
            "50×50 depth image it saw before its first decision."
        )
        return [
            (
                "One environment and one rollout",
                caption,
                plot_rollout(self, params, env, trace=trace),
            )
        ]

    def close(self) -> None:
        if self._simulator is not None:
            self._simulator.close()

    # ------------------------------------------------------------------ beyond the protocol

    def parse(self, env: EnvSpec) -> Obstacles:
        """The validated obstacles of a spec (raises ``InvalidInputError`` on a bad spec)."""
        return parse_environment(env, self.world)

    def run(
        self, params_batch: np.ndarray, envs: Sequence[EnvSpec], *, record_depth: bool = False
    ) -> EpisodeBatch:
        """Full outcome of every policy in every environment (collisions, primitives, path)."""
        params_batch = self._check_params(params_batch)
        parsed = [self.parse(env) for env in envs]
        if self.backend == "analytic":
            blocks = [
                self._run_block(params_batch, parsed[i : i + _ENV_BLOCK], record_depth)
                for i in range(0, len(parsed), _ENV_BLOCK)
            ]
        else:
            blocks = [self._run_block(params_batch, [env], record_depth) for env in parsed]
        if not blocks:
            p = params_batch.shape[0]
            k = self.horizon
            return EpisodeBatch(
                np.zeros((p, 0), np.int64),
                np.zeros((p, 0, k), np.int64),
                np.zeros((p, 0, k + 1, 3)),
            )
        depth = None
        if record_depth:
            depth = np.concatenate([b.first_depth for b in blocks], axis=1)
        return EpisodeBatch(
            np.concatenate([b.first_collision for b in blocks], axis=1),
            np.concatenate([b.primitives for b in blocks], axis=1),
            np.concatenate([b.positions for b in blocks], axis=1),
            depth,
        )

    def scene(self, env: EnvSpec):
        """The backend's scene of one environment (``sense``/``collide``; for tests/plots)."""
        obstacles = self.parse(env)
        if self.backend == "analytic":
            return AnalyticScenes(self.world, self.library, [obstacles])
        return self._simulator.scene(obstacles)

    def _run_block(
        self, params_batch: np.ndarray, parsed: list[Obstacles], record_depth: bool
    ) -> EpisodeBatch:
        if self.backend == "analytic":
            scene = AnalyticScenes(self.world, self.library, parsed)
        else:
            scene = self._simulator.scene(parsed[0])
        return run_episodes(
            scene,
            self.policy,
            params_batch,
            len(parsed),
            self.world,
            self.library,
            record_depth=record_depth,
        )

    def _check_params(self, params_batch: np.ndarray) -> np.ndarray:
        arr = np.asarray(params_batch, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.policy_dim:
            raise InvalidInputError(
                f"params must have shape (P, {self.policy_dim}) or ({self.policy_dim},), "
                f"got {np.shape(params_batch)}"
            )
        if not np.isfinite(arr).all():
            raise InvalidInputError("params must be finite")
        return arr
