"""The original scene in PyBullet, built the way ``envs/Quad_Env.py`` builds it (our own code).

- the floor: a 1,000 m square drawn at z = 0 (``plane.urdf``'s mesh) colliding as a
  500 × 500 × 10 m box below it;
- one multibody whose links are the ceiling box, the two wall boxes and the cylinders
  (``GEOM_BOX`` / ``GEOM_CYLINDER`` collision and visual shapes, link positions in the world);
- the drone's collision body: the quadrotor URDF's cylinder (radius 0.3, length 0.1), loaded
  from a minimal URDF so that PyBullet makes the same convex hull of it. Its visual mesh is
  left out: with the camera where it is, the original's quadrotor mesh covers none of the
  50 × 50 pixel samples (checked against the original assets while writing this).

``camera_image`` renders the onboard camera with TinyRenderer as the original does
(``getCameraImage`` with the view from ``computeViewMatrix`` and a 130° projection, near
0.01, far 1,000) and returns the float64 linearised depth and a surface id per pixel in
``render``'s numbering.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Sequence
from typing import Any

import numpy as np

from .envs import Obstacles
from .primitives import YAW_QUATERNION
from .render import FIRST_CYLINDER
from .world import BOXES, CAMERA, CEILING_HALF_X, CYLINDER_LENGTH, FAR, FLOOR_HALF, NEAR

__all__ = ["OriginalScene", "drone_urdf"]

_DRONE_URDF = """<?xml version="1.0"?>
<robot name="quadrotor_collision">
  <link name="base_link">
    <inertial><mass value="0.5"/><inertia ixx="0.0023" ixy="0" ixz="0" iyy="0.0023"
      iyz="0" izz="0.004"/></inertial>
    <collision><origin rpy="0 0 0" xyz="0 0 0"/>
      <geometry><cylinder radius=".3" length=".1"/></geometry></collision>
  </link>
</robot>
"""


def drone_urdf(folder: str) -> str:
    """Write the drone's collision-only URDF into ``folder``; returns its path."""
    path = os.path.join(folder, "quadrotor_collision.urdf")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(_DRONE_URDF)
    return path


class OriginalScene:
    """One environment in a PyBullet client (``resetSimulation`` first: one scene at a time)."""

    def __init__(self, pb: Any, client: int, obstacles: Obstacles) -> None:
        self.pb, self.client = pb, client
        kw = {"physicsClientId": client}
        pb.resetSimulation(**kw)
        h = FLOOR_HALF
        floor_vis = pb.createVisualShape(
            pb.GEOM_MESH,
            vertices=[[h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0], [-h, -h, 0.0]],
            indices=[0, 1, 2, 0, 2, 3],
            **kw,
        )
        floor_box = BOXES[3]
        floor_col = pb.createCollisionShape(
            pb.GEOM_BOX,
            halfExtents=floor_box[3:].tolist(),
            collisionFramePosition=floor_box[:3].tolist(),
            **kw,
        )
        self.floor = pb.createMultiBody(0, floor_col, floor_vis, **kw)
        pos, col, vis, orn = [], [], [], []
        for k, box in enumerate(BOXES[:3]):
            half = box[3:].tolist()
            drawn = [CEILING_HALF_X, half[1], half[2]] if k == 0 else half
            pos.append(box[:3].tolist())
            col.append(pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, **kw))
            vis.append(pb.createVisualShape(pb.GEOM_BOX, halfExtents=drawn, **kw))
            orn.append([0.0, 0.0, 0.0, 1.0])
        for k in range(obstacles.n):
            r = float(obstacles.radius[k])
            pos.append(obstacles.centre[k].tolist())
            col.append(
                pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=CYLINDER_LENGTH, **kw)
            )
            vis.append(
                pb.createVisualShape(pb.GEOM_CYLINDER, radius=r, length=CYLINDER_LENGTH, **kw)
            )
            orn.append(obstacles.quaternion[k].tolist())
        m = len(pos)
        self.obstacles = pb.createMultiBody(
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=-1,
            basePosition=[0, 0, 0],
            baseOrientation=[0, 0, 0, 1],
            linkMasses=[0.0] * m,
            linkCollisionShapeIndices=col,
            linkVisualShapeIndices=vis,
            linkPositions=pos,
            linkOrientations=orn,
            linkParentIndices=[0] * m,
            linkInertialFramePositions=[[0, 0, 0]] * m,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * m,
            linkJointTypes=[pb.JOINT_FIXED] * m,
            linkJointAxis=[[0, 0, 1]] * m,
            **kw,
        )
        with tempfile.TemporaryDirectory() as folder:
            self.drone = pb.loadURDF(
                drone_urdf(folder),
                basePosition=[0, 0, 2],
                baseOrientation=list(YAW_QUATERNION),
                useFixedBase=1,
                **kw,
            )
        # a URDF link without a visual is drawn with its collision shape: hide it (alpha 0 is
        # not drawn); the original's quadrotor mesh covers no pixel sample anyway (see above)
        pb.changeVisualShape(self.drone, -1, rgbaColor=[0, 0, 0, 0], **kw)
        self.projection = pb.computeProjectionMatrixFOV(
            fov=130.0, aspect=1.0, nearVal=NEAR, farVal=FAR, **kw
        )

    def view(self, position: Sequence[float]) -> list[float]:
        eye = np.asarray(position, float) + CAMERA.offset
        return self.pb.computeViewMatrix(
            eye.tolist(), (eye + 0.1 * CAMERA.look).tolist(), [0.0, 0.0, 1.0],
            physicsClientId=self.client,
        )  # fmt: skip

    def camera_image(self, position: Sequence[float], n: int = 50) -> tuple[np.ndarray, np.ndarray]:
        """TinyRenderer's linearised depth (n, n) and surface ids (n, n) with the drone at
        ``position`` (level, yaw π/4)."""
        pb = self.pb
        _, _, _, zbuf, seg = pb.getCameraImage(
            n, n, self.view(position), self.projection, renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=self.client,
        )  # fmt: skip
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(n, n)
        depth = FAR * NEAR / (FAR - (FAR - NEAR) * zbuf)
        seg = np.asarray(seg, dtype=np.int64).reshape(n, n)
        body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
        link = np.where(seg >= 0, (seg >> 24) - 1, -1)
        surface = np.full((n, n), -1, dtype=np.int64)
        surface[body == self.floor] = 0
        on = body == self.obstacles
        # links 0 ceiling, 1 left wall, 2 right wall, 3.. cylinders
        surface[on] = np.where(link[on] < 3, link[on] + 1, link[on] - 3 + FIRST_CYLINDER)
        return depth, surface

    def pose_drone(self, position: Sequence[float], quaternion: Sequence[float]) -> None:
        self.pb.resetBasePositionAndOrientation(
            self.drone, list(position), list(quaternion), physicsClientId=self.client
        )

    def drone_distance(self, threshold: float) -> float:
        """Smallest distance PyBullet reports between the drone and the obstacles or the floor
        (``math.inf`` if none is within ``threshold``)."""
        best = math.inf
        for other in (self.obstacles, self.floor):
            for point in self.pb.getClosestPoints(
                self.drone, other, threshold, physicsClientId=self.client
            ):
                best = min(best, point[8])
        return best
