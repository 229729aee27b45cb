"""The scripted grasp planner whose demonstrations taught the grasp network (cylinders only).

It sees what a perception system cannot: the cylinder's true centre, inner radius r and height.
From them it proposes the family of grasps a parallel gripper can make of any tube from above, a
**rim pinch**: the wall between the fingers at an angle φ around the axis, the inner finger's pad
a share f of the way from the inner wall to the axis (``inside`` = f · r; the hand opens fully,
8 cm), closing along the radius, the fingertips ``depth`` below the rim. The free choices are a
pure function of a latent vector u ∈ R¹⁰ (``planner_grasp``), so under u ~ N(0, I) the planner
draws

- φ = atan2(u₂, u₁), uniform on the circle;
- f = Φ(u₃), uniform on [0, 1];
- depth = 40 mm · Φ(u₄), uniform on [0, 40] mm (at most the height less 1 cm);
- u₅ … u₁₀ unused (the network learns to ignore them);

(Φ the standard normal CDF). The family is deliberately wider than what works: a pad at the
inner wall lands on the rim, one at the axis of a narrow hole leaves the finger's back against
the far wall, fingertips at the rim close on nothing. Which members succeed on cylinders is for
algorithm A (ES over the network's latent) to find, and which succeed on the real mugs for the
PAC-Bayes posterior. Nothing here knows about mugs.

``demonstration_set`` renders the depth images the network is trained on (with the task's own
camera and scene) next to each image's latents and planner grasps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from .camera import DepthCamera
from .network import LATENT_DIM
from .robot import FINGER_OPEN
from .shapes import hollow_cylinder, sample_cylinder_dims

__all__ = [
    "DemonstrationSet",
    "PlannerGrasp",
    "demonstration_set",
    "planner_grasp",
    "planner_latent",
]

MIN_HOLE = 0.013  # m: a finger (17.5 × 14 mm at the tip) fits a hole of this radius
#: the inner pad's share f of the way from the inner wall to the axis, and the fingertips' depth
#: below the rim (m), that u ~ N(0, I) spreads uniformly over
INSIDE_RANGE = (0.0, 1.0)
DEPTH_RANGE = (0.0, 0.04)


@dataclass(frozen=True)
class PlannerGrasp:
    """A rim pinch in the cylinder's frame: the grasp centre ``radius`` from the axis at angle
    ``angle`` (also the closing direction), the fingertips at ``height`` above the table."""

    radius: float
    angle: float
    height: float

    def world(self, x: float, y: float) -> tuple[float, float, float, float]:
        """(x, y, fingertip height, yaw) of the grasp for a cylinder standing at (x, y)."""
        return (
            x + self.radius * math.cos(self.angle),
            y + self.radius * math.sin(self.angle),
            self.height,
            self.angle,
        )


def planner_grasp(dims: Mapping[str, float], u: np.ndarray) -> PlannerGrasp:
    """The planner's rim pinch of a cylinder with ``dims`` for the latent ``u`` (10,)."""
    u = np.asarray(u, dtype=np.float64)
    if u.shape != (LATENT_DIM,):
        raise ValueError(f"u must have shape ({LATENT_DIM},), got {u.shape}")
    r_in, height = dims["inner_radius"], dims["height"]
    if r_in < MIN_HOLE:
        raise ValueError(f"the planner needs a hole a finger fits (inner radius >= {MIN_HOLE})")
    angle = math.atan2(u[1], u[0])
    inside = r_in * (INSIDE_RANGE[0] + (INSIDE_RANGE[1] - INSIDE_RANGE[0]) * float(ndtr(u[2])))
    depth = DEPTH_RANGE[0] + (DEPTH_RANGE[1] - DEPTH_RANGE[0]) * float(ndtr(u[3]))
    depth = min(depth, height - 0.01)
    return PlannerGrasp(r_in - inside + FINGER_OPEN, angle, height - depth)


def planner_latent(angle: float, inside: float, depth: float) -> np.ndarray:
    """The latent u (10,) of the pinch at ``angle`` with the pad the share ``inside`` of the way
    from the inner wall to the axis and the fingertips ``depth`` m below the rim (u₅ … u₁₀ = 0);
    the inverse of ``planner_grasp``."""
    u = np.zeros(LATENT_DIM)
    u[0], u[1] = math.cos(angle), math.sin(angle)
    for i, (value, (lo, hi)) in enumerate(((inside, INSIDE_RANGE), (depth, DEPTH_RANGE)), 2):
        if not lo < value < hi:
            raise ValueError(f"{value!r} is outside the planner's range ({lo}, {hi})")
        u[i] = float(ndtri((value - lo) / (hi - lo)))
    return u


@dataclass(frozen=True)
class DemonstrationSet:
    """Images (n, 128, 128) float32; the true centres (n, 2) of the cylinders; each image's
    latents (n, k, 10) and planner grasps (n, k, 3) as (radius, angle, height)."""

    images: np.ndarray
    centres: np.ndarray
    latents: np.ndarray
    grasps: np.ndarray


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
    centres = np.empty((n_images, 2))
    latents = np.empty((n_images, k, LATENT_DIM))
    grasps = np.empty((n_images, k, 3))
    try:
        for i in range(n_images):
            dims = sample_cylinder_dims(rng, **generator)
            x, y, yaw = (rng.uniform(*pose_ranges[key]) for key in ("x", "y", "yaw"))
            scene.place_object(f"demo{i}", hollow_cylinder(**dims), x, y, yaw)
            images[i] = camera.normalise(scene.render_depth())
            centres[i] = (x, y)
            latents[i] = rng.standard_normal((k, LATENT_DIM))
            for j in range(k):
                g = planner_grasp(dims, latents[i, j])
                grasps[i, j] = (g.radius, g.angle, g.height)
    finally:
        scene.close()
    return DemonstrationSet(images, centres, latents, grasps)
