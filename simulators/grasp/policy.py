"""The grasp policy: a fixed network from (depth image, latent z ∈ R¹⁰) to a top-down grasp.

The paper (§V-B) keeps a network fixed and puts the policy distribution on its latent input z:
"the latent space acts as the space of policy parameters Θ and the Gaussian distribution on it is
the policy distribution P". There are no pretrained weights here, so the fixed network is built
from parts whose meaning is known:

1. **Perception (fixed, hand-designed).** The normalised depth image is turned back into metric
   depth and back-projected with the camera's intrinsics into world points. Pixels more than
   3 mm above the table are the object. From them: the *rim centre* (mean x, y of the points within
   4 mm of the highest point: the top rim, which for a mug excludes the lower handle and for any
   object is free of perspective bias), the *silhouette centroid* (mean of the object pixels'
   rays intersected with the table plane: what a 2-D detector would report, biased by perspective
   for tall objects away from the optical axis), the *top height*, the *principal axis* of the
   object points' x, y covariance and the *handle offset* (mean of all object points minus the rim
   centre: for a mug it points to the handle, for a cylinder it is ~0).
2. **Grasp decoder (fixed, linear in z).** z moves the grasp relative to what perception found
   (lengths in metres; each unit of z is a sensible step):

   ====  ==============================================================================
   z0    centre: silhouette centroid (z0 = 0) → rim centre (z0 = 1), linear blend
   z1-2  centre offset along / across the principal axis, 1 cm per unit
   z3    centre shift along the handle offset, in units of that offset (−1: away from it)
   z4    fingertip depth below the observed top, 1 cm per unit
   z5    fingertip depth below the top as a share of the object's height, 10 % per unit
   z6    yaw offset, 0.5 rad per unit
   z7    yaw base: across the principal axis (0) → across the handle offset (1)
   z8-9  centre offset along / across the fingers' closing direction, 1 cm per unit
   ====  ==============================================================================

   z = 0 is the decoder's untrained mean proposal: grasp the silhouette centroid with the
   fingertips level with the observed top, closing across the principal axis. Measured (100
   envs each): it lifts 58 % of generated cylinders and 43 % of mugs, while z = (1, 0, 0, 0, 1,
   0, …) (rim centre, fingertips 1 cm deep) lifts 100 % of both. What matters (60 envs, random
   yaw): the depth (exact centre; fingertips 0 / 2 / 5 / 10 mm below the top → 62 / 95 / 97 /
   100 % of cylinders), the centre (fingertips 1 cm deep; off by 3 / 6 / 10 mm → 100 / 90 / 80 %:
   a finger lands on the rim and the guarded descent stops there) and, on mugs only, the yaw
   once the grasp is deep (fingertips 2.5 / 4 cm deep: closing along the handle lifts 76 / 69 %,
   across it 100 %). Cylinders teach the depth and the centre but not the yaw: that is the gap
   between D_gen and D that the posterior has to handle.

**Training and certification (Alg. 1 with a Gaussian on z).** The task's parameter vector θ is
z itself (``policy_dim = 10``, ``initial_params() = 0``), and ``rollout(z, env)`` is deterministic.
ES (the pipeline's algorithm A) trains a Gaussian search distribution N(μ, diag σ²) over z on each
synthetic dataset Ŝ_i of cylinders; the i-th prior policy is that distribution N(μ_i, diag σ_i²)
(or, for a deterministic prior, its mean μ_i). The posterior is a mixture Σ q_i N(μ_i, σ_i²) over
the m priors; its KL to the prior mixture is at most KL(q ‖ q0) (data processing), and its empirical
cost is estimated by sampling z, certified with the sample-convergence bound. The pipeline does
exactly this with ``[prior] policy = "gaussian"`` (the grasp presets; ``pac_certify.gaussian_prior``
has the argument).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pac_certify.errors import InvalidInputError

from .camera import DepthCamera
from .shapes import FINGER_TIP_BELOW_TARGET

__all__ = [
    "LATENT_DIM",
    "GraspCommand",
    "ObjectFeatures",
    "decode_grasp",
    "extract_features",
    "policy_grasp",
]

LATENT_DIM = 10
OBJECT_THRESHOLD = 0.003  # points this high above the table belong to the object
RIM_BAND = 0.004  # points within this of the top are the rim
DEFAULT_TIP_DEPTH = 0.0  # z = 0 puts the fingertips level with the observed top
WORKSPACE_CENTER = (0.5, 0.0)


@dataclass(frozen=True)
class ObjectFeatures:
    """What the fixed perception layer measures in one depth image (world frame, metres)."""

    found: bool
    rim_center: tuple[float, float]
    silhouette_center: tuple[float, float]
    top_height: float
    axis_angle: float  # angle of the principal (long) axis of the object's x, y spread
    elongation: float  # 1 - λ_min / λ_max of that spread, in [0, 1]
    handle_offset: tuple[float, float]  # mean of all object points minus the rim centre
    n_pixels: int


@dataclass(frozen=True)
class GraspCommand:
    """The decoder's output: grasp-target position, height and closing-direction yaw."""

    x: float
    y: float
    height: float  # of the grasp target (between the pads); fingertips are 7.2 mm lower
    yaw: float  # in (-π/2, π/2]


def extract_features(image: np.ndarray, camera: DepthCamera) -> ObjectFeatures:
    """Fixed perception: normalised depth image → ``ObjectFeatures`` (deterministic)."""
    image = np.asarray(image, dtype=np.float64)
    n = camera.resolution
    if image.shape != (n, n):
        raise InvalidInputError(f"image must have shape ({n}, {n}), got {image.shape}")
    depth = camera.denormalise(image)
    points = camera.points(depth)
    z = points[..., 2]
    mask = z > OBJECT_THRESHOLD
    count = int(mask.sum())
    if count < 4:
        c = WORKSPACE_CENTER
        return ObjectFeatures(False, c, c, 0.0, 0.0, 0.0, (0.0, 0.0), count)
    obj = points[mask]
    top = float(obj[:, 2].max())
    rim = obj[obj[:, 2] > top - RIM_BAND]
    rim_center = rim[:, :2].mean(axis=0)
    # the silhouette: each object pixel's ray continued down to the table plane z = 0
    dx, dy = camera.pixel_rays()
    sil = np.stack(
        [camera.center_x + dx[mask] * camera.height, camera.center_y + dy[mask] * camera.height],
        axis=1,
    )
    sil_center = sil.mean(axis=0)
    xy = obj[:, :2]
    mean = xy.mean(axis=0)
    cov = np.cov((xy - mean).T)
    evals, evecs = np.linalg.eigh(cov)  # ascending
    major = evecs[:, 1]
    axis_angle = math.atan2(float(major[1]), float(major[0]))
    elongation = float(1.0 - evals[0] / evals[1]) if evals[1] > 0 else 0.0
    offset = mean - rim_center
    return ObjectFeatures(
        found=True,
        rim_center=(float(rim_center[0]), float(rim_center[1])),
        silhouette_center=(float(sil_center[0]), float(sil_center[1])),
        top_height=top,
        axis_angle=axis_angle,
        elongation=elongation,
        handle_offset=(float(offset[0]), float(offset[1])),
        n_pixels=count,
    )


def _wrap_half_turn(angle: float) -> float:
    """Angle modulo π, in (-π/2, π/2] (a parallel gripper's yaw is defined modulo π)."""
    a = math.fmod(angle + math.pi / 2.0, math.pi)
    if a <= 0.0:
        a += math.pi
    return a - math.pi / 2.0


def decode_grasp(features: ObjectFeatures, z: np.ndarray) -> GraspCommand:
    """Fixed decoder: features + latent z → grasp (the table in the module docstring)."""
    z = np.asarray(z, dtype=np.float64)
    if z.shape != (LATENT_DIM,):
        raise InvalidInputError(f"z must have shape ({LATENT_DIM},), got {z.shape}")
    if not np.isfinite(z).all():
        raise InvalidInputError("z must be finite")
    f = features
    rim, sil = np.asarray(f.rim_center), np.asarray(f.silhouette_center)
    handle = np.asarray(f.handle_offset)
    # yaw: the closing direction, across the principal axis or across the handle offset,
    # blended as doubled angles (yaw is defined modulo π)
    across_axis = f.axis_angle + math.pi / 2.0
    across_handle = math.atan2(handle[1], handle[0]) + math.pi / 2.0
    w = float(z[7])
    vx = (1.0 - w) * math.cos(2.0 * across_axis) + w * math.cos(2.0 * across_handle)
    vy = (1.0 - w) * math.sin(2.0 * across_axis) + w * math.sin(2.0 * across_handle)
    base_yaw = 0.5 * math.atan2(vy, vx) if (vx or vy) else 0.0
    yaw = _wrap_half_turn(base_yaw + 0.5 * float(z[6]))

    axis = np.array([math.cos(f.axis_angle), math.sin(f.axis_angle)])
    axis_perp = np.array([-axis[1], axis[0]])
    close = np.array([math.cos(yaw), math.sin(yaw)])
    close_perp = np.array([-close[1], close[0]])
    center = (
        sil
        + z[0] * (rim - sil)
        + 0.01 * (z[1] * axis + z[2] * axis_perp)
        + z[3] * handle
        + 0.01 * (z[8] * close + z[9] * close_perp)
    )
    tip = f.top_height - DEFAULT_TIP_DEPTH - 0.01 * z[4] - 0.1 * z[5] * f.top_height
    # keep the command inside what the arm can do: on the table or above it, in the camera's view
    tip = float(np.clip(tip, 0.0, f.top_height + 0.05))
    lo = np.array(WORKSPACE_CENTER) - 0.12
    hi = np.array(WORKSPACE_CENTER) + 0.12
    center = np.clip(center, lo, hi)
    return GraspCommand(float(center[0]), float(center[1]), tip + FINGER_TIP_BELOW_TARGET, yaw)


def policy_grasp(image: np.ndarray, z: np.ndarray, camera: DepthCamera) -> GraspCommand:
    """The whole network: normalised depth image and latent z → grasp command."""
    return decode_grasp(extract_features(image, camera), z)
