"""One rollout as data: where the drone went, what it chose, where it collided."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simulators.base import EnvSpec

__all__ = ["RolloutTrace", "rollout_trace"]


@dataclass(frozen=True)
class RolloutTrace:
    """The path of one policy in one environment (the same numbers ``rollout`` computes)."""

    cost: float
    #: primitives executed, in order (the last one is the colliding one, if any)
    primitives: tuple[int, ...]
    #: (k + 1, 3) start of each executed primitive, then the end of the last one
    positions: np.ndarray
    #: (w, 3) every checked waypoint up to the first colliding one (inclusive)
    waypoints: np.ndarray
    #: index (0-based) of the primitive in which the drone first collided, None if it did not
    collision_step: int | None
    #: global index of the first colliding waypoint (0 .. K·W − 1), None if none
    collision_waypoint: int | None
    #: (H, W) the first depth image
    first_depth: np.ndarray

    @property
    def collision_point(self) -> np.ndarray | None:
        """Position of the first colliding waypoint, None if the episode completed."""
        return None if self.collision_waypoint is None else self.waypoints[-1]


def rollout_trace(task, params: np.ndarray, env: EnvSpec) -> RolloutTrace:
    """Trace of ``task`` (a ``DroneTask``) running ``params`` in ``env``."""
    params = np.asarray(params, dtype=np.float64)
    batch = task.run(params[None, :], [env], record_depth=True)
    first = int(batch.first_collision[0, 0])
    chosen = [int(k) for k in batch.primitives[0, 0] if k >= 0]
    n_way = task.world.n_waypoints
    positions = batch.positions[0, 0, : len(chosen) + 1].copy()
    way = [positions[i] + task.library.waypoints[k] for i, k in enumerate(chosen)]
    waypoints = np.concatenate(way) if way else np.zeros((0, 3))
    if first >= 0:
        waypoints = waypoints[: first + 1]
    cost = float(task.evaluate(params[None, :], [env])[0, 0])
    return RolloutTrace(
        cost=cost,
        primitives=tuple(chosen),
        positions=positions,
        waypoints=waypoints,
        collision_step=None if first < 0 else first // n_way,
        collision_waypoint=None if first < 0 else first,
        first_depth=batch.first_depth[0, 0].copy(),
    )
