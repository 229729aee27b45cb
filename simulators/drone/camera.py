"""The onboard depth camera: a pinhole looking along +y, rays through TinyRenderer's samples.

PyBullet's TinyRenderer evaluates pixel (row i, column j) of a W×H image at the *corner*
point of normalised device coordinates u_j = −1 + 2j/W, v_i = 1 − 2(i+1)/H (measured; it
rasterises at integer raster coordinates and flips the rows), not at the pixel centre.
Both backends use exactly these rays, so a pixel means the same ray everywhere.

The ray of pixel (i, j) from the camera at the drone's centre is d = (t·u_j, 1, t·v_i) with
t = tan(fov/2): x to the right, z up. Because d_y = 1, the ray parameter of a hit *is* its
depth, the distance along the optical axis (linearised z-buffer depth).
"""

from __future__ import annotations

import numpy as np

from .world import DroneWorld

__all__ = ["pixel_coordinates", "ray_directions"]


def pixel_coordinates(world: DroneWorld) -> tuple[np.ndarray, np.ndarray]:
    """(u, v): the normalised image-plane coordinates of the columns (W,) and rows (H,)."""
    n = world.image_size
    u = -1.0 + 2.0 * np.arange(n) / n
    v = 1.0 - 2.0 * (np.arange(n) + 1.0) / n
    return u, v


def ray_directions(world: DroneWorld) -> np.ndarray:
    """Ray directions (H, W, 3) in the world frame, unit y-component (depth = ray parameter)."""
    u, v = pixel_coordinates(world)
    t = world.tan_half_fov
    d = np.empty((v.size, u.size, 3))
    d[..., 0] = (t * u)[None, :]
    d[..., 1] = 1.0
    d[..., 2] = (t * v)[:, None]
    return d
