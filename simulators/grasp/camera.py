"""The overhead depth camera: 128×128 depth images of the table, and their back-projection.

The original setup is a pinhole camera with a 90° field of view, 0.7 m above the table, looking
straight down, whose image is cropped to the workspace and whose depth is normalised. Cropping the
central part of a pinhole image is exactly a pinhole camera with a narrower frustum (same centre,
same focal length in pixels of the crop), so the camera renders the crop directly: a
``resolution``² image of the ``footprint``-wide square of the table under the camera, i.e. the
central ``crop_fraction`` (≈ 18 %) of the 90° image. Rendering the crop directly is exact and
renders 128² pixels instead of the ≈ 700² the full image would need at the same pixel density.

Depth is returned in metres along the optical axis and, for the policy, normalised to [0, 1]
between the near and far planes. ``points`` turns a depth image back into world points with the
same intrinsics, so the policy can measure the object in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DepthCamera"]


@dataclass(frozen=True)
class DepthCamera:
    """Overhead pinhole depth camera; all lengths in metres, world z up, table top at z = 0."""

    center_x: float = 0.5  # the camera looks down at (center_x, center_y, 0)
    center_y: float = 0.0
    height: float = 0.7  # above the table
    full_fov_deg: float = 90.0  # field of view of the uncropped image
    footprint: float = 0.256  # side of the imaged square on the table
    resolution: int = 128
    near: float = 0.4
    far: float = 0.8

    @property
    def crop_fraction(self) -> float:
        """Share of the full 90° image's width that the crop keeps."""
        full_width = 2.0 * self.height * math.tan(math.radians(self.full_fov_deg) / 2.0)
        return self.footprint / full_width

    @property
    def fov_deg(self) -> float:
        """Vertical (= horizontal) field of view of the cropped image."""
        return 2.0 * math.degrees(math.atan(self.footprint / (2.0 * self.height)))

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (the same for the full image and the crop)."""
        return self.resolution / (2.0 * math.tan(math.radians(self.fov_deg) / 2.0))

    def view_matrix(self, pb) -> tuple[float, ...]:
        """PyBullet view matrix: image rows run along +x (away from the robot), columns along +y."""
        eye = [self.center_x, self.center_y, self.height]
        return pb.computeViewMatrix(eye, [self.center_x, self.center_y, 0.0], [1.0, 0.0, 0.0])

    def projection_matrix(self, pb) -> tuple[float, ...]:
        return pb.computeProjectionMatrixFOV(self.fov_deg, 1.0, self.near, self.far)

    def depth_from_buffer(self, zbuffer: np.ndarray) -> np.ndarray:
        """Metric depth (m, along the optical axis) from OpenGL's non-linear z-buffer in [0, 1]."""
        zb = np.asarray(zbuffer, dtype=np.float64)
        return self.far * self.near / (self.far - (self.far - self.near) * zb)

    def normalise(self, depth: np.ndarray) -> np.ndarray:
        """Depth mapped to [0, 1]: 0 at the near plane, 1 at the far plane (the network input)."""
        return np.clip((depth - self.near) / (self.far - self.near), 0.0, 1.0)

    def denormalise(self, image: np.ndarray) -> np.ndarray:
        return self.near + np.asarray(image, dtype=np.float64) * (self.far - self.near)

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Per pixel, the (x, y) world offset of its ray per metre of depth."""
        n = self.resolution
        k = np.arange(n, dtype=np.float64)
        # TinyRenderer samples each pixel at its integer corner, and PyBullet flips the image
        # vertically: row i sees the ray through (n/2 - 1 - i), column j through (j - n/2), in
        # pixels from the optical axis (measured: the rim centre of a cylinder comes back to
        # within 0.1 mm with this, 0.9 mm off with pixel centres at +0.5)
        row = (n / 2.0 - 1.0 - k) / self.focal_px  # towards +x (image up = world +x)
        col = (k - n / 2.0) / self.focal_px  # towards -y
        dx = np.repeat(row[:, None], n, axis=1)
        dy = -np.repeat(col[None, :], n, axis=0)
        return dx, dy

    def points(self, depth: np.ndarray) -> np.ndarray:
        """World points (n_rows, n_cols, 3) seen by each pixel of a metric depth image."""
        dx, dy = self.pixel_rays()
        x = self.center_x + dx * depth
        y = self.center_y + dy * depth
        z = self.height - depth
        return np.stack([x, y, z], axis=-1)

    def render(self, pb, client: int) -> np.ndarray:
        """Metric depth image (resolution × resolution, float64) from a PyBullet client."""
        n = self.resolution
        _, _, _, zbuffer, _ = pb.getCameraImage(
            n,
            n,
            self.view_matrix(pb),
            self.projection_matrix(pb),
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK,
            physicsClientId=client,
        )
        return self.depth_from_buffer(np.asarray(zbuffer, dtype=np.float64).reshape(n, n))
