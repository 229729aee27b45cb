"""The policy π_z: the depth image and the latent z through the frozen grasp network → a grasp.

The task's parameter vector θ is z itself (``LATENT_DIM = 10``); a prior or posterior policy is a
Gaussian N(μ, diag σ²) over z (the paper's "Gaussian distribution on [the latent space] is the
policy distribution P"), drawn by the pipeline (``prior.policy = "gaussian"``). The untrained
latent prior is N(0, I): the distribution the network was trained to decode into the planner's
grasps. ``observe`` runs the part that depends on the image only (once per environment);
``command`` decodes one z.

Besides the network, the controller reads two things from the image: the height of the highest
thing it sees (``Observation.top``), where the guarded descent slows down (``scene``), and the
seen points above the table (``Observation.obstacles``), against which the open gripper's descent
is checked and, if a part of it would land on something, the grasp moved to the nearest pose that
clears everything seen (``clearance``: a collision check that knows the gripper, not the object).
Nothing is measured for the policy by hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pac_certify.errors import InvalidInputError

from .camera import DepthCamera
from .clearance import clear_grasp, obstacle_points
from .network import LATENT_DIM, GraspNetwork, grasp_from_output
from .scene import Grasp

__all__ = ["LATENT_DIM", "Observation", "command", "observe", "propose"]

#: the commanded grasp is kept inside the camera's view and above the table
_REACH = 0.12
_DIGITS = 6


@dataclass(frozen=True)
class Observation:
    """What the policy and the controller take from one depth image."""

    encoding: np.ndarray  # the network's image encoding (128,)
    top: float  # height of the highest point seen above the table, m
    obstacles: np.ndarray  # (k, 3) float32: the seen points above the table (x, y, height), m


def observe(image: np.ndarray, camera: DepthCamera, network: GraspNetwork) -> Observation:
    """Normalised depth image (128 × 128) → ``Observation``."""
    image = np.asarray(image)
    n = camera.resolution
    if image.shape != (n, n):
        raise InvalidInputError(f"image must have shape ({n}, {n}), got {image.shape}")
    points = camera.points(camera.denormalise(image))
    top = float(points[..., 2].max())
    obstacles = obstacle_points(points[..., 2], points[..., :2])
    return Observation(network.encode(image, camera)[0], max(top, 0.0), obstacles)


def propose(
    observation: Observation, z: np.ndarray, camera: DepthCamera, network: GraspNetwork
) -> Grasp:
    """The network's grasp for latent ``z`` (10 finite numbers), before the clearance check."""
    z = np.asarray(z, dtype=np.float64)
    if z.shape != (LATENT_DIM,) or not np.isfinite(z).all():
        raise InvalidInputError(
            f"params must be {LATENT_DIM} finite numbers (the latent z), got shape {z.shape}"
        )
    x, y, height, yaw = grasp_from_output(network.decode(observation.encoding, z[None])[0], camera)
    # rounded to 1 µm and 1 µrad: BLAS kernels differ in the last bits of the network's output
    # (numpy's OpenBLAS picks them by CPU and OPENBLAS_CORETYPE), and the clearance check's
    # thresholds and contact physics could amplify even those; rounded, the grasp and so the
    # outcome are the same whichever kernel ran
    return _within_reach(Grasp(x, y, max(height, 0.0), yaw), camera)


def command(
    observation: Observation, z: np.ndarray, camera: DepthCamera, network: GraspNetwork
) -> Grasp:
    """The grasp of latent ``z``: the network's (``propose``), cleared against the seen scene
    (``clearance.clear_grasp``)."""
    proposed = propose(observation, z, camera, network)
    return _within_reach(clear_grasp(proposed, observation.obstacles), camera)


def _within_reach(grasp: Grasp, camera: DepthCamera) -> Grasp:
    """``grasp`` kept inside the camera's view, rounded to 1 µm and 1 µrad."""
    x = float(np.clip(grasp.x, camera.center_x - _REACH, camera.center_x + _REACH))
    y = float(np.clip(grasp.y, camera.center_y - _REACH, camera.center_y + _REACH))
    return Grasp(*(round(value, _DIGITS) for value in (x, y, grasp.height, grasp.yaw)))
