"""The drone task (paper §V-A): a quadrotor with a depth camera crossing obstacle fields.

>>> import simulators
>>> task = simulators.make("drone")                      # analytic backend
>>> rng = np.random.default_rng(0)                        # doctest: +SKIP
>>> env = task.sample_generated(rng, n_obstacles=30)      # doctest: +SKIP
>>> task.rollout(task.initial_params(), env)              # doctest: +SKIP

PyBullet is imported only by the ``"pybullet"`` backend.
"""

from __future__ import annotations

from .task import BACKENDS, DroneTask
from .world import DroneWorld

__all__ = ["BACKENDS", "DroneTask", "DroneWorld"]
