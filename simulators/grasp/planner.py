"""The scripted grasp planner whose demonstrations taught the grasp network (cylinders only).

It sees what a perception system cannot: the cylinder's true centre, radii and height. From them
it proposes the grasp a parallel gripper can make of any tube from above, at random where there
is freedom (the spread the network's latent z learns to represent): a **rim pinch**, the wall
between the fingers at an angle φ ~ U[−π, π) around the axis, the inner finger's pad 4–14 mm
inside the inner wall (the hand opens fully, 8 cm), closing along the radius, fingertips 1.2–3 cm
below the rim. (A grasp around the whole tube works only for the narrower ones; the planner does
not demonstrate it.)

``demonstration_set`` renders the depth images the network is trained on (with the task's own
camera and scene) next to each image's planner grasps. Nothing here knows about mugs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .camera import DepthCamera
from .robot import FINGER_OPEN
from .shapes import hollow_cylinder, sample_cylinder_dims

__all__ = ["DemonstrationSet", "demonstration_set", "planner_grasps"]

MIN_HOLE = 0.013  # m: a finger (17.5 × 14 mm at the tip) fits a hole of this radius


def planner_grasps(
    rng: np.random.Generator,
    dims: Mapping[str, float],
    x: float,
    y: float,
    k: int,
) -> np.ndarray:
    """``k`` planner grasps (x, y, fingertip height, yaw) of a cylinder standing at (x, y)."""
    r_in, height = dims["inner_radius"], dims["height"]
    if r_in < MIN_HOLE:
        raise ValueError(f"the planner needs a hole a finger fits (inner radius >= {MIN_HOLE})")
    out = np.empty((k, 4))
    for i in range(k):
        phi = rng.uniform(-math.pi, math.pi)
        inside = rng.uniform(0.004, 0.014)
        rho = r_in - inside + FINGER_OPEN  # grasp centre = inner pad + half the opening
        depth = rng.uniform(0.012, min(0.03, height - 0.01))
        out[i] = (x + rho * math.cos(phi), y + rho * math.sin(phi), height - depth, phi)
    return out


@dataclass(frozen=True)
class DemonstrationSet:
    """Images (n, 128, 128) float32, each image's planner grasps (n, k, 4) and the true centres
    (n, 2) of the cylinders (privileged: only the training-time encoder sees them)."""

    images: np.ndarray
    grasps: np.ndarray
    centres: np.ndarray


def demonstration_set(
    seed: int,
    n_images: int,
    k: int,
    generator: Mapping[str, float],
    pose_ranges: Mapping[str, tuple[float, float]],
    camera: DepthCamera,
) -> DemonstrationSet:
    """Render ``n_images`` random cylinders of D_gen(``generator``), with ``k`` grasps each."""
    from .scene import GraspScene

    rng = np.random.default_rng(seed)
    scene = GraspScene(camera)
    images = np.empty((n_images, camera.resolution, camera.resolution), dtype=np.float32)
    grasps = np.empty((n_images, k, 4))
    centres = np.empty((n_images, 2))
    try:
        for i in range(n_images):
            dims = sample_cylinder_dims(rng, **generator)
            x, y, yaw = (rng.uniform(*pose_ranges[key]) for key in ("x", "y", "yaw"))
            scene.place_object(f"demo{i}", hollow_cylinder(**dims), x, y, yaw)
            images[i] = camera.normalise(scene.render_depth())
            grasps[i] = planner_grasps(rng, dims, x, y, k)
            centres[i] = (x, y)
    finally:
        scene.close()
    return DemonstrationSet(images, grasps, centres)
