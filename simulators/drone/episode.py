"""The receding-horizon episode (paper §V-A), stepped in lockstep for many rollouts at once.

Each of the K steps: every rollout still flying observes a depth image, its policy picks a
primitive, the primitive is executed and checked for collisions; a collision ends the
rollout. The cost is 1 − k/K, k the number of primitives completed before the first
collision (0 if all K complete); or, with ``cost="waypoints"``, 1 − f/(K·W), f the number of
collision-free waypoints before the first collision.

The runner is backend-agnostic: a *scene* object provides ``sense(env_index, position)`` →
depth images and ``collide(env_index, position, primitive)`` → first colliding waypoint
(−1 if none), both per rollout. It never mixes rollouts, so results are batch-invariant as
long as the scene's are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .policy import DepthPolicy
from .primitives import PrimitiveLibrary
from .world import DroneWorld

__all__ = ["COSTS", "EpisodeBatch", "Scene", "costs_from_collisions", "run_episodes"]

COSTS = ("primitives", "waypoints")


class Scene(Protocol):
    def sense(self, env_index: np.ndarray, position: np.ndarray) -> np.ndarray: ...

    def collide(
        self, env_index: np.ndarray, position: np.ndarray, primitive: np.ndarray
    ) -> np.ndarray: ...


@dataclass(frozen=True)
class EpisodeBatch:
    """Outcome of P×n rollouts (policy p in environment e)."""

    #: (P, n) global index of the first colliding waypoint (0 .. K·W−1), −1 if none
    first_collision: np.ndarray
    #: (P, n, K) primitive chosen at each step, −1 after the rollout ended
    primitives: np.ndarray
    #: (P, n, K+1, 3) position at the start of each step (start, then primitive end points)
    positions: np.ndarray
    #: (P, n, H, W) the first depth image of each rollout, if recorded
    first_depth: np.ndarray | None = None


def costs_from_collisions(first_collision: np.ndarray, world: DroneWorld, cost: str) -> np.ndarray:
    """C(π; E) ∈ [0, 1] from the first colliding waypoint (−1: none) — paper §V-A."""
    first = np.asarray(first_collision)
    horizon, n_way = world.horizon, world.n_waypoints
    if cost == "primitives":
        completed = np.where(first < 0, horizon, first // n_way)  # k primitives completed
        return 1.0 - completed / horizon  # 1 − k/K
    if cost == "waypoints":
        free = np.where(first < 0, horizon * n_way, first)
        return 1.0 - free / (horizon * n_way)
    raise ValueError(f"unknown cost {cost!r}")


def run_episodes(
    scene: Scene,
    policy: DepthPolicy,
    params_batch: np.ndarray,
    n_envs: int,
    world: DroneWorld,
    library: PrimitiveLibrary,
    *,
    record_depth: bool = False,
) -> EpisodeBatch:
    """Run every policy (rows of ``params_batch``) in every environment 0..n_envs−1."""
    n_pol = params_batch.shape[0]
    horizon, n_way = world.horizon, world.n_waypoints
    position = np.empty((n_pol, n_envs, horizon + 1, 3))
    position[:, :, 0] = world.start
    alive = np.ones((n_pol, n_envs), dtype=bool)
    first = np.full((n_pol, n_envs), -1, dtype=np.int64)
    chosen = np.full((n_pol, n_envs, horizon), -1, dtype=np.int64)
    first_depth = None
    for step in range(horizon):
        pol, env = np.nonzero(alive)
        if pol.size == 0:
            position[:, :, step:] = position[:, :, step : step + 1]
            break
        here = position[pol, env, step]
        depth = scene.sense(env, here)
        if record_depth and step == 0:
            first_depth = depth.reshape(n_pol, n_envs, *depth.shape[1:])
        action = np.empty(pol.size, dtype=np.intp)
        bounds = np.searchsorted(pol, np.arange(n_pol + 1))
        for p in range(n_pol):
            lo, hi = bounds[p], bounds[p + 1]
            if hi > lo:
                action[lo:hi] = policy.act(params_batch[p], depth[lo:hi])
        hit = scene.collide(env, here, action)
        chosen[pol, env, step] = action
        crashed = hit >= 0
        first[pol[crashed], env[crashed]] = step * n_way + hit[crashed]
        alive[pol[crashed], env[crashed]] = False
        position[:, :, step + 1] = position[:, :, step]
        position[pol, env, step + 1] = here + library.end_offsets[action]
    return EpisodeBatch(first, chosen, position, first_depth)
