"""The drone task (paper §V-A): a quadrotor with a depth camera crossing obstacle fields.

Public API:

- ``DroneTask`` (registered as ``"drone"``): the ``simulators.Task``; constructor arguments
  ``backend`` (``"analytic"`` | ``"pybullet"``), ``real_n_obstacles`` (23), ``cost``
  (``"primitives"`` | ``"waypoints"``), ``horizon`` (12), ``drone_radius`` (0.2 m),
  ``policy_seed`` (0); ``sample_generated(rng, n_obstacles=30)``; ``presets()`` with
  ``smoke``, ``demo``, ``laptop`` and ``paper``; ``run`` for the full outcome of a batch.
- ``rollout_trace(task, params, env)``: one rollout as data (``RolloutTrace``).
- ``plot_rollout(task, params, env)``: a matplotlib figure of it (``report`` extra).
- ``DroneWorld``: the fixed geometry (tunnel, camera, primitives, sampling ranges).

>>> import numpy as np, simulators
>>> task = simulators.make("drone")
>>> env = task.sample_generated(np.random.default_rng(0), n_obstacles=30)
>>> 0.0 <= task.rollout(task.initial_params(), env) <= 1.0
True

PyBullet is imported only by the ``"pybullet"`` backend, matplotlib only by ``plot_rollout``.
"""

from __future__ import annotations

from .plot import plot_rollout
from .task import BACKENDS, DroneTask
from .trace import RolloutTrace, rollout_trace
from .world import DroneWorld

__all__ = ["BACKENDS", "DroneTask", "DroneWorld", "RolloutTrace", "plot_rollout", "rollout_trace"]
