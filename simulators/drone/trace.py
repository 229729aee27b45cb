"""One rollout as data: where the drone went, what it chose, where it collided."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simulators.base import EnvSpec

from .episode import LIBRARY

__all__ = ["RolloutTrace", "rollout_trace"]


@dataclass(frozen=True)
class RolloutTrace:
    """The path of one policy in one environment (the same numbers ``rollout`` computes)."""

    cost: float
    #: primitives executed, in order (the last one is the colliding one, if any)
    primitives: tuple[int, ...]
    #: (k + 1, 3) start of each executed primitive, then the end of the last one (after a
    #: collision: its start again)
    positions: np.ndarray
    #: (w, 3) every checked waypoint up to the first colliding one (inclusive)
    waypoints: np.ndarray
    #: index (0-based) of the primitive in which the drone first collided, None if it did not
    collision_step: int | None
    #: index of the first colliding waypoint within that primitive, None if none
    collision_waypoint: int | None
    #: (50, 50) the first depth image
    first_depth: np.ndarray

    @property
    def collision_point(self) -> np.ndarray | None:
        """Position of the first colliding waypoint, None if the episode completed."""
        return None if self.collision_step is None else self.waypoints[-1]


def rollout_trace(task, params: np.ndarray, env: EnvSpec) -> RolloutTrace:
    """Trace of ``task`` (a ``DroneTask``) running ``params`` in ``env``."""
    params = np.asarray(params, dtype=np.float64)
    out = task.run(params[None, :], np.zeros(1, np.int64), np.zeros(1, np.int64), [env],
                   record_depth=True)  # fmt: skip
    step, way = int(out["step"][0]), int(out["waypoint"][0])
    chosen = [int(k) for k in out["primitives"][0] if k >= 0]
    # the start of every step; after a collision the kernel repeats the last start
    positions = out["positions"][0, : len(chosen) + 1].copy()
    paths = [positions[i] + LIBRARY.waypoints[k] for i, k in enumerate(chosen)]
    waypoints = np.concatenate(paths) if paths else np.zeros((0, 3))
    if step >= 0:
        waypoints = waypoints[: step * LIBRARY.n_waypoints + way + 1]
    cost = float(task.evaluate(params[None, :], [env])[0, 0])
    return RolloutTrace(
        cost=cost,
        primitives=tuple(chosen),
        positions=positions,
        waypoints=waypoints,
        collision_step=None if step < 0 else step,
        collision_waypoint=None if step < 0 else way,
        first_depth=out["first_depth"][0].copy(),
    )
