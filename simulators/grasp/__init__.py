"""Mug grasping with a Franka Panda hand and an overhead depth camera (paper §V-B), in PyBullet.

``GraspTask`` (registered as ``grasp``) is the plugin. ``shapes`` builds the generator's hollow
cylinders, ``mugs`` the procedural real set, ``meshes`` loads (and validates) a folder of user
meshes, ``scene`` runs the PyBullet episode with the gripper of ``robot``, ``camera`` renders the
depth image, ``network`` is the learned grasp network (image + latent z → grasp), ``planner`` the
scripted cylinder grasps it was trained on (``train_network`` regenerates its weights),
``policy`` puts camera and network together, ``export`` writes the mugs as OBJ files and ``plot``
draws them. Importing this package imports PyBullet and trimesh (the ``sim`` extra).
"""

from __future__ import annotations

import trimesh  # noqa: F401  (fail here without the `sim` extra)

from .._pybullet import import_pybullet

import_pybullet()  # also for export_mugs, which needs no PyBullet itself: the package does

__all__ = ["GraspTask", "export_mugs"]


def __getattr__(name: str):
    if name == "GraspTask":
        from .task import GraspTask

        return GraspTask
    if name == "export_mugs":
        from .export import export_mugs

        return export_mugs
    raise AttributeError(name)
