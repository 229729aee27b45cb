"""The drone task (paper §V-A): a quadrotor with a depth camera crossing obstacle fields, in
the original code's world (irom-lab/PAC-Vision-Planning, which the paper builds on), rebuilt
exactly.

Public API:

- ``DroneTask`` (registered as ``"drone"``; ``"drone_paper"`` is a deprecated alias): the
  ``simulators.Task``; constructor arguments ``backend`` (``"analytic"`` | ``"pybullet"``),
  ``real_n_obstacles`` (23: the ceiling, two walls and 20 cylinders), ``cost``
  (``"primitives"`` | ``"waypoints"``), ``horizon`` (12); ``sample_generated(rng,
  n_obstacles=30)``; ``presets()`` with ``smoke``, ``demo``, ``laptop`` and ``paper``;
  ``warm_start`` (the shipped base networks of algorithm A), ``cost_grid``; ``run`` for the
  full outcome of a batch.
- ``rollout_trace(task, params, env)``: one rollout as data (``RolloutTrace``).
- ``plot_rollout(task, params, env)``: a matplotlib figure of it (``report`` extra).

Modules: ``primitives`` (the original's 25 primitives, bit for bit), ``world`` (tunnel, start,
camera), ``meshes`` (what TinyRenderer draws for a cylinder; the drone's hull), ``envs`` (D and
D_gen(N_O), start-clearance rejection, parsing), ``collide`` (contacts on Bullet's true shapes),
``render`` (exact depth images), ``policy`` (the original network and its DepthFilter),
``episode`` (the rollout kernel, numba-compiled when installed), ``task``, ``presets``,
``imitation`` and ``train_base`` (the base networks of the warm start, from D_gen only),
``scene_pybullet`` / ``backend_pybullet`` / ``tinyrenderer`` (the PyBullet reference).

>>> import numpy as np, simulators
>>> task = simulators.make("drone")
>>> env = task.sample_generated(np.random.default_rng(0), n_obstacles=30)
>>> 0.0 <= task.rollout(task.initial_params(), env) <= 1.0
True

PyBullet is imported only by the ``"pybullet"`` backend, matplotlib only by ``plot_rollout``.
"""

from __future__ import annotations

import warnings
from typing import Any

from .plot import plot_rollout
from .task import BACKENDS, DroneTask
from .trace import RolloutTrace, rollout_trace

__all__ = ["BACKENDS", "DroneTask", "RolloutTrace", "plot_rollout", "rollout_trace"]


def __getattr__(name: str) -> Any:
    if name == "PaperDroneTask":
        warnings.warn(
            "PaperDroneTask is now simulators.drone.DroneTask", FutureWarning, stacklevel=2
        )
        return DroneTask
    if name == "DroneWorld":
        raise AttributeError(
            "simulators.drone.DroneWorld was removed with the dense drone world (issue 10); "
            "the original world's geometry is in simulators.drone.world"
        )
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
