"""The fixed geometry of the drone task, as in the original code (paper §V-A).

irom-lab/PAC-Vision-Planning (``envs/Quad_Env.py``, ``envs/Quad_Simulator.py``), which the paper
builds on, places in every environment:

- a floor: ``plane.urdf``, drawn as a 1,000 m × 1,000 m square at z = 0, colliding as a
  500 × 500 × 10 m box below it;
- the first three of its N_O "obstacles": a ceiling box (x ∈ [−5, 5] colliding, [−5.1, 5.1]
  drawn, y ∈ [0, 14], z ∈ [4.0, 4.2]) and two side walls (x ∈ ±[4.9, 5.1], y ∈ [0, 14],
  z ∈ [0, 4]);
- N_O − 3 cylinders 10 m long centred at z = 0 (on the floor, half of each below it), radius
  U[0.05, 0.30] m, centre (x, y) ~ U[−5, 5] × U[0, 14], orientation the normalised quaternion
  (n₁, 0, n₂, 1), n₁, n₂ ~ N(0, 1);
- the quadrotor at (0, 0, 2), yawed by π/4, colliding as the convex hull of its URDF cylinder
  (radius 0.3 m, length 0.1 m), with a depth camera at R·(0.12, 0.12, −0.09) from its centre
  looking along R·(1, 1, −0.11) (about 4.5° down), 130° field of view, near 0.01, far 1,000,
  50 × 50 pixels.

An environment is rejected (here: the offending cylinder redrawn, which gives the same
distribution) when any obstacle comes within 1.25 m of the drone's body at the start.
Frame: x to the right, y along the tunnel, z up.
"""

from __future__ import annotations

import math

import numpy as np

from .primitives import YAW_QUATERNION, quaternion_matrix

__all__ = [
    "BOXES",
    "CAMERA",
    "CYLINDER_LENGTH",
    "FIELD_X",
    "FIELD_Y",
    "HORIZON",
    "IMAGE_SIZE",
    "RADIUS_RANGE",
    "SKY_DEPTH",
    "START",
    "START_CLEARANCE",
    "Camera",
]

FIELD_X = (-5.0, 5.0)
FIELD_Y = (0.0, 14.0)
RADIUS_RANGE = (0.05, 0.30)
CYLINDER_LENGTH = 10.0
START = (0.0, 0.0, 2.0)
START_CLEARANCE = 1.25
HORIZON = 12
IMAGE_SIZE = 50
N_FIXED_OBSTACLES = 3  # the ceiling and the two walls count among the original's N_O

#: Collision boxes (centre, half extents): ceiling, left wall, right wall, floor — the
#: original's collision shapes (the floor is plane.urdf's box).
BOXES = np.array(
    [
        [0.0, 7.0, 4.1, 5.0, 7.0, 0.1],
        [-5.0, 7.0, 2.0, 0.1, 7.0, 2.0],
        [5.0, 7.0, 2.0, 0.1, 7.0, 2.0],
        [0.0, 0.0, -5.0, 250.0, 250.0, 5.0],
    ]
)
BOXES.setflags(write=False)
#: What the camera can see of the boxes from inside the tunnel (their inner faces; the rest
#: is back-facing and culled): ceiling underside z = 4.0 over |x| ≤ 5.1 (its visual box is
#: 0.1 m wider than its collision box), walls x = ±4.9, floor z = 0 over |x|, |y| ≤ 500.
CEILING_Z, CEILING_HALF_X, WALL_X, WALL_TOP, TUNNEL_Y = 4.0, 5.1, 4.9, 4.0, (0.0, 14.0)
FLOOR_HALF = 500.0
NEAR, FAR = 0.01, 1000.0
FOV_DEG = 130.0
#: what the original's depth reads for open sky: its float32 linearisation of a cleared
#: z-buffer, far·near / (far − (far − near)·1.0) in float32, ≈ 999.02 (not 1,000)
SKY_DEPTH = float(
    np.float32(FAR * NEAR) / (np.float32(FAR) - np.float32(FAR - NEAR) * np.float32(1.0))
)


class Camera:
    """The onboard camera when the body is level (as it is whenever an image is taken).

    ``offset`` is the camera position relative to the drone's centre; ``forward``, ``right`` and
    ``up`` its orthonormal frame (gluLookAt's); ``tan_half_fov`` = tan(65°). Pixel (i, j) is
    TinyRenderer's sample at normalised device coordinates (u_j, v_i) = (−1 + 2j/n,
    1 − 2(i + 1)/n) — the corner of the pixel, not its centre — and its ray is
    d = forward + tan·u_j·right + tan·v_i·up, whose parameter at a hit is the hit's depth
    along the optical axis (what a linearised z-buffer holds).
    """

    def __init__(self) -> None:
        rot = quaternion_matrix(YAW_QUATERNION)
        self.offset = rot @ np.array([0.12, 0.12, -0.09])
        look = rot @ np.array([1.0, 1.0, -0.11])
        up0 = rot @ np.array([0.0, 0.0, 1.0])
        self.forward = look / math.sqrt(float(look @ look))
        right = np.cross(self.forward, up0)
        self.right = right / math.sqrt(float(right @ right))
        self.up = np.cross(self.right, self.forward)
        self.look = look
        self.tan_half_fov = math.tan(math.radians(FOV_DEG) / 2.0)
        n = IMAGE_SIZE
        self.u = -1.0 + 2.0 * np.arange(n) / n
        self.v = 1.0 - 2.0 * (np.arange(n) + 1.0) / n
        for arr in (self.offset, self.forward, self.right, self.up, self.u, self.v):
            arr.setflags(write=False)

    def rays(self) -> np.ndarray:
        """(n, n, 3) ray of every pixel (rows top-down), unit component along ``forward``."""
        t = self.tan_half_fov
        return (
            self.forward[None, None, :]
            + (t * self.u)[None, :, None] * self.right[None, None, :]
            + (t * self.v)[:, None, None] * self.up[None, None, :]
        )


CAMERA = Camera()
