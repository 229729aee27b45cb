"""Simulator plugins that produce cost matrices for pac-certify.

>>> import simulators
>>> [t.name for t in simulators.registered_tasks()]      # doctest: +SKIP
>>> task = simulators.make("toy")                          # doctest: +SKIP

Built-in tasks are registered here by lazy reference, so importing this package imports no
simulator (and no PyBullet) until a task is made.
"""

from __future__ import annotations

from .base import (
    ENTRY_POINT_GROUP,
    EnvSpec,
    MissingDependencyError,
    RegisteredTask,
    Task,
    TaskCheckError,
    TaskCheckReport,
    TaskInfo,
    WarmStart,
    _register,
    check_task,
    make,
    register,
    registered_tasks,
    resolve_task,
    task_info,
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

# Built-in tasks: (name, lazy entry point, pip extra with its optional dependencies, description)
_BUILTIN_TASKS: tuple[tuple[str, str, str | None, str], ...] = (
    (
        "drone",
        "simulators.drone:DroneTask",
        None,
        "vision-based quadrotor navigation through obstacle fields (paper §V-A)",
    ),
    (
        "drone_paper",
        "simulators.drone.task:make_drone_paper",
        None,
        "deprecated name of 'drone' (the original code's world is now the drone task)",
    ),
    (
        "toy",
        "simulators.toy:ToyTask",
        None,
        "point robot with range beams crossing a field of discs (numpy, tests and tutorials)",
    ),
    (
        "grasp",
        "simulators.grasp:GraspTask",
        "sim",
        "Franka Panda mug grasping from an overhead depth image (paper §V-B)",
    ),
)

for _name, _entry, _extra, _description in _BUILTIN_TASKS:
    _register(TaskInfo(_name, _entry, _extra, _description, "builtin"))
