"""The motion-primitive library of the original code (paper §V-A, Fig. 2b), regenerated.

The original (irom-lab/PAC-Vision-Planning, ``primitives/gen_quad_prim.py``) builds each of the
25 primitives the same way, and so do we (our own code, the same recipe):

1. a dense path over T = 1 s (20 steps of 0.05 s) with 4,000 samples t_s = s·T/4000, s = 1..4000:
   x = dx·σ(6.5(t − T/2)), y = 1.25·t, z = dz·σ(6.5(t − T/2)), σ the logistic function (the
   gain of the library files the original simulator loads; its generator script says 6), for the end
   point (dx, dz) ∈ {−1, −0.5, 0, 0.5, 1}², primitive k = 5·i + j ↔ (dx_i, dz_j);
2. resampled at equal arc length: L = the path's length, v = L/T; walking the path, a sample is
   kept whenever the length accumulated since the last kept one reaches v·dt (the first sample
   is always kept, and the last one is appended) — 21 waypoints;
3. accelerations from the changing heading angles (the original's finite differences, which
   leave the z-acceleration at 0): 19 values per primitive.

The drone executes the first 20 waypoints (relative to where the primitive starts) and is
checked for collisions at each of them; the 21st is never used. So one primitive advances the
drone by waypoint 19: 0.9433–0.9458 m sideways for |dx| = 1 and 1.1656–1.1878 m forward,
depending on the primitive. While flying through waypoint t < 19 the body is tilted along the
thrust direction (a_x, a_y, a_z + 9.8) (differential flatness, Mellinger & Kumar 2011, eq. (6))
and yawed by π/4; at waypoint 19 it is level again (yaw π/4), and so it is whenever the camera
takes an image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["YAW_QUATERNION", "PrimitiveLibrary", "build_library", "quaternion_matrix"]

_N_SIDE = 5  # end points per axis
_OFFSETS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # np.linspace(-1, 1, 5)
_T, _DT = 1.0, 0.05  # primitive duration (20 steps of 0.05 s)
_VY = 1.25  # forward speed of the dense path (m/s)
_STEPS = 4000  # samples of the dense path
_GAIN = 6.5  # the shipped library files were generated with σ(6.5(t − T/2))
_GRAVITY = 9.8
#: PyBullet's getQuaternionFromEuler([0, 0, π/4]): the drone's constant yaw (x, y, z, w)
YAW_QUATERNION = (0.0, 0.0, math.sin(math.pi / 8.0), math.cos(math.pi / 8.0))


def quaternion_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (x, y, z, w), normalised the way Bullet's
    ``btMatrix3x3::setRotation`` does (s = 2/|q|²)."""
    x, y, z, w = (float(v) for v in q)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    return np.array(
        [
            [1.0 - (yy + zz), xy - wz, xz + wy],
            [xy + wz, 1.0 - (xx + zz), yz - wx],
            [xz - wy, yz + wx, 1.0 - (xx + yy)],
        ]
    )


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _dense_path(dx: float, dz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(0.0, _T, _STEPS + 1)
    s = _sigmoid((t - _T / 2.0) * _GAIN)
    return (dx * s)[1:], (t * _VY)[1:], (dz * s)[1:]


def _resample(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, float]:
    """Indices kept by the original's arc-length resampling, and the speed v = L/T."""
    seg = ((x[1:] - x[:-1]) ** 2 + (y[1:] - y[:-1]) ** 2 + (z[1:] - z[:-1]) ** 2) ** 0.5
    total = 0.0
    for value in seg.tolist():
        total += value
    v = total / _T
    step = v * _DT
    kept = []
    acc = total  # the original does not reset the accumulator before walking the path
    for i, value in enumerate(seg.tolist()):
        acc += value
        if acc >= step:
            kept.append(i)
            acc = 0.0
    kept.append(x.size - 1)
    return np.array(kept), v


def _accelerations(way: np.ndarray, v: float) -> np.ndarray:
    """(W − 2, 3) accelerations from the heading angles, as the original computes them."""
    heading = way[1:] - way[:-1]
    heading[:, 2] = 0.0  # the original's heading takes z from the same waypoint twice
    norm = np.sqrt((heading**2).sum(axis=1))
    theta = np.arccos(np.clip(heading / norm[:, None], -1.0, 1.0))
    dtheta = (theta[1:] - theta[:-1]) / _DT
    return -v * np.sin(theta[:-1]) * dtheta


def _vecs_to_quaternion(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The original's shortest-arc quaternion rotating a onto b (x, y, z, w), normalised."""
    out = np.empty(4)
    out[:3] = np.cross(a, b)
    out[3] = np.linalg.norm(a) * np.linalg.norm(b) + a @ b
    return out / np.linalg.norm(out)


def _quaternion_product(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    w = p[3] * q[3] - p[:3] @ q[:3]
    return np.concatenate([p[3] * q[:3] + q[3] * p[:3] + np.cross(p[:3], q[:3]), [w]])


@dataclass(frozen=True)
class PrimitiveLibrary:
    """Relative geometry of the 25 primitives (independent of where they start)."""

    #: (P, W + 1, 3) the original's waypoints (W + 1 = 21), relative to the primitive's start
    trajectory: np.ndarray
    #: (P, W - 1, 3) accelerations at waypoints 0..W − 2
    accelerations: np.ndarray
    #: (P, W, 3, 3) body rotation at each executed waypoint (tilted, then level at W − 1)
    rotations: np.ndarray
    #: (P, 2) end point (dx, dz) the primitive was generated for
    targets: np.ndarray
    #: (P, W, 4) the body quaternions (x, y, z, w) behind ``rotations``
    quaternions: np.ndarray

    @property
    def size(self) -> int:
        return int(self.trajectory.shape[0])

    @property
    def n_waypoints(self) -> int:
        """Waypoints executed (and checked) per primitive: 20."""
        return int(self.rotations.shape[1])

    @property
    def waypoints(self) -> np.ndarray:
        """(P, W, 3) executed waypoints relative to the start."""
        return self.trajectory[:, : self.n_waypoints]

    @property
    def end_offsets(self) -> np.ndarray:
        """(P, 3) where each primitive leaves the drone (its last executed waypoint)."""
        return self.trajectory[:, self.n_waypoints - 1]


@lru_cache(maxsize=1)
def build_library() -> PrimitiveLibrary:
    """The original's 25 primitives (deterministic; computed once per process)."""
    trajectories, accelerations, rotations, targets, quats = [], [], [], [], []
    level = quaternion_matrix(YAW_QUATERNION)
    yaw = np.array(YAW_QUATERNION)
    for dx in _OFFSETS:
        for dz in _OFFSETS:
            x, y, z = _dense_path(dx, dz)
            kept, v = _resample(x, y, z)
            way = np.stack([x[kept], y[kept], z[kept]], axis=1)
            acc = _accelerations(way, v)
            rot, qs = [], []
            for a in acc[: way.shape[0] - 2]:
                tilt = _vecs_to_quaternion(
                    np.array([0.0, 0.0, 1.0]), a + np.array([0.0, 0.0, _GRAVITY])
                )
                q = _quaternion_product(tilt, yaw)
                rot.append(quaternion_matrix(q))
                qs.append(q)
            rot.append(level)
            qs.append(yaw)
            trajectories.append(way)
            accelerations.append(acc)
            rotations.append(np.stack(rot))
            quats.append(np.stack(qs))
            targets.append((dx, dz))
    lib = PrimitiveLibrary(
        trajectory=np.stack(trajectories),
        accelerations=np.stack(accelerations),
        rotations=np.stack(rotations),
        targets=np.array(targets),
        quaternions=np.stack(quats),
    )
    for arr in (lib.trajectory, lib.accelerations, lib.rotations, lib.targets, lib.quaternions):
        arr.setflags(write=False)
    return lib
