"""The grasp network: a CNN of the 128×128 depth image and a latent z ∈ R¹⁰ → a top-down grasp.

The paper's policy class (§V-B, after Ren et al. 2020): a deep network whose weights are learned
and then frozen, "which takes a depth map of an object and a latent state z ∈ R¹⁰ … as input and
outputs a grasp location and orientation"; the policy distribution is a Gaussian on z. Here the
weights were learned (``train_network``) as a conditional generative model of the grasps of a
scripted planner that sees the true geometry of *generated hollow cylinders only*: the planner's
free choices are a function of a latent u ~ N(0, I) (``planner``), and the network is trained to
map (image, u) to the planner's grasp, so under z ~ N(0, I) it proposes the planner's family of
grasps of the object it sees (the untrained latent prior) and ES then moves the Gaussian. No mug
was ever shown to it and no feature is written by hand.

Architecture (numpy; weights stored and trained in float32, inference in float64 (see
``GraspNetwork._inference_weights``); ``layers`` are shared with the training code):

====================  ==========================================================================
input                 normalised depth image (``DepthCamera.normalise``), 128 × 128
height map            fixed: height above the table along each ray, in units of 10 cm, then a
                      2 × 2 average pool → 64 × 64
conv1                 16 filters 5 × 5, stride 2, ReLU → 32 × 32 × 16
conv2                 32 filters 3 × 3, stride 1 → 32 × 32 × 32 logits
pooling               each channel's spatial-softmax expected position (u, v) ∈ [−1, 1]² (64),
                      mean ReLU activation (32) and maximum (32): the encoding, 128 numbers
decoder               [encoding, z] (138) → 256 → 256 (ReLU) → 6: a reference point (x, y), a
                      radius ρ (10 cm units, offsets from the camera's centre), a direction
                      (dx, dy) and the fingertip height (10 cm units)
grasp                 the point ρ away from the reference point along (dx, dy), the fingers
                      closing along (dx, dy) (``grasp_from_output``)
====================  ==========================================================================

The encoding depends on the image only, so a task computes it once per environment and decodes
many z against it (``decode`` takes a batch of z).
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pac_certify.errors import InvalidInputError

__all__ = [
    "LATENT_DIM",
    "WEIGHTS_FILE",
    "GraspNetwork",
    "default_network",
    "height_map",
    "layers",
]

LATENT_DIM = 10
WEIGHTS_FILE = Path(__file__).with_name("data") / "grasp_network.npz"
#: the network's length unit: 10 cm
UNIT = 0.1
FORMAT = "pac-certify grasp network v2"
PARAMETERS = (
    "conv1_w",
    "conv1_b",
    "conv2_w",
    "conv2_b",
    "dec1_w",
    "dec1_b",
    "dec2_w",
    "dec2_b",
    "dec3_w",
    "dec3_b",
)


def height_map(image: np.ndarray, camera) -> np.ndarray:
    """Normalised depth (N, 128, 128) → pooled height above the table (N, 64, 64, 1), 10 cm units.

    Depth in the image is along the optical axis, so height = camera height − depth exactly.
    """
    image = np.asarray(image, dtype=np.float32)
    depth = np.float32(camera.near) + image * np.float32(camera.far - camera.near)
    height = (np.float32(camera.height) - depth) / np.float32(UNIT)
    n, h, w = height.shape
    pooled = height.reshape(n, h // 2, 2, w // 2, 2).mean(axis=(2, 4), dtype=np.float32)
    return pooled[..., None]


class layers:  # a namespace of pure functions
    """Forward passes of the network's layers (float32, NHWC); training adds the backward ones."""

    @staticmethod
    def im2col(x: np.ndarray, k: int, stride: int, pad: int) -> np.ndarray:
        """(N, H, W, C) → (N, H', W', k·k·C) patches, zero-padded by ``pad``."""
        xp = np.pad(x, ((0, 0), (pad, pad), (pad, pad), (0, 0)))
        windows = np.lib.stride_tricks.sliding_window_view(xp, (k, k), axis=(1, 2))
        windows = windows[:, ::stride, ::stride]  # (N, H', W', C, k, k)
        n, ho, wo, c = windows.shape[:4]
        return np.ascontiguousarray(windows.transpose(0, 1, 2, 4, 5, 3)).reshape(
            n, ho, wo, k * k * c
        )

    @staticmethod
    def conv(x, w, b, stride: int, pad: int) -> tuple[np.ndarray, np.ndarray]:
        """Convolution with weights (k·k·C, F): returns (output (N, H', W', F), patches)."""
        k = round(math.sqrt(w.shape[0] / x.shape[-1]))
        cols = layers.im2col(x, k, stride, pad)
        return cols @ w + b, cols

    @staticmethod
    def grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel-centre coordinates in [−1, 1]: (rows (H, 1), columns (1, W))."""
        rows = np.linspace(-1.0, 1.0, h, dtype=np.float32)[:, None]
        cols = np.linspace(-1.0, 1.0, w, dtype=np.float32)[None, :]
        return rows, cols

    @staticmethod
    def spatial_softmax(logits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, H, W, C) logits → expected (row, column) per channel (N, 2C), and the softmax."""
        n, h, w, c = logits.shape
        flat = logits.reshape(n, h * w, c)
        e = np.exp(flat - flat.max(axis=1, keepdims=True))
        p = (e / e.sum(axis=1, keepdims=True)).reshape(n, h, w, c)
        rows, cols = layers.grid(h, w)
        u = (p * rows[None, :, :, None]).sum(axis=(1, 2))
        v = (p * cols[None, :, :, None]).sum(axis=(1, 2))
        return np.concatenate([u, v], axis=1), p

    @staticmethod
    def encode(weights, hmap: np.ndarray) -> dict[str, np.ndarray]:
        """The image encoding (N, 4 × conv2 channels) and the values training needs."""
        a1, cols1 = layers.conv(hmap, weights["conv1_w"], weights["conv1_b"], 2, 2)
        h1 = np.maximum(a1, 0.0)
        a2, cols2 = layers.conv(h1, weights["conv2_w"], weights["conv2_b"], 1, 1)
        keypoints, p = layers.spatial_softmax(a2)
        means = np.maximum(a2, 0.0).mean(axis=(1, 2))
        maxima = a2.max(axis=(1, 2))
        return {
            "encoding": np.concatenate([keypoints, means, maxima], axis=1),
            "cols1": cols1,
            "a1": a1,
            "cols2": cols2,
            "a2": a2,
            "softmax": p,
        }

    @staticmethod
    def mlp(params: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> list[np.ndarray]:
        """Linear layers with ReLU between them; returns every layer's output (last: linear)."""
        outs = [x]
        for i, (w, b) in enumerate(params):
            y = outs[-1] @ w + b
            outs.append(np.maximum(y, 0.0) if i < len(params) - 1 else y)
        return outs


@dataclass(frozen=True)
class GraspNetwork:
    """Frozen weights of the grasp network, and their SHA-256 (of the weights file's bytes)."""

    weights: dict[str, np.ndarray]
    sha256: str

    @classmethod
    def load(cls, path: str | Path = WEIGHTS_FILE) -> GraspNetwork:
        """Read a weights file (``.npz``, never unpickled) and check its arrays."""
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InvalidInputError(f"grasp network weights {str(path)!r}: {exc}") from exc
        return cls.from_bytes(data, str(path))

    @classmethod
    def from_bytes(cls, data: bytes, name: str = "weights") -> GraspNetwork:
        import io
        import zipfile

        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except (ValueError, OSError, zipfile.BadZipFile) as exc:
            raise InvalidInputError(
                f"grasp network weights {name!r} are not an npz: {exc}"
            ) from exc
        missing = [k for k in PARAMETERS if k not in arrays]
        if missing or str(arrays.get("format", "")) != FORMAT:
            raise InvalidInputError(
                f"grasp network weights {name!r} are not a {FORMAT!r} file (missing {missing})"
            )
        weights = {k: np.ascontiguousarray(arrays[k], dtype=np.float32) for k in PARAMETERS}
        if not all(np.isfinite(w).all() for w in weights.values()):
            raise InvalidInputError(f"grasp network weights {name!r} contain NaN or inf")
        return cls(weights, hashlib.sha256(data).hexdigest())

    @functools.cached_property
    def _inference_weights(self) -> dict[str, np.ndarray]:
        """The weights in float64, for inference: BLAS kernels (numpy's OpenBLAS picks them by
        CPU and OPENBLAS_CORETYPE) differ in the last bits of their sums, ~1e-7 in float32
        but ~1e-16 in float64, below the 1 µm / 1 µrad to which ``policy.command`` rounds a
        grasp, so the grasp (and the rollout) is the same whichever kernel ran."""
        return {k: v.astype(np.float64) for k, v in self.weights.items()}

    def encode(self, image: np.ndarray, camera) -> np.ndarray:
        """Normalised depth image (128 × 128, or a batch N × 128 × 128) → encoding (N, 128)."""
        image = np.asarray(image)
        if image.ndim == 2:
            image = image[None]
        n = camera.resolution
        if image.shape[1:] != (n, n):
            raise InvalidInputError(f"image must have shape ({n}, {n}), got {image.shape[1:]}")
        hmap = height_map(image, camera).astype(np.float64)
        return layers.encode(self._inference_weights, hmap)["encoding"]

    def decode(self, encoding: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Raw outputs (K, 6) for one encoding (128,) and K latents z (K, 10)."""
        z = np.atleast_2d(np.asarray(z, dtype=np.float64))
        if z.shape[1] != LATENT_DIM:
            raise InvalidInputError(f"z must have {LATENT_DIM} entries, got {z.shape[1]}")
        enc = np.broadcast_to(np.asarray(encoding, dtype=np.float64), (len(z), encoding.shape[-1]))
        w = self._inference_weights
        params = [(w[f"dec{i}_w"], w[f"dec{i}_b"]) for i in (1, 2, 3)]
        return layers.mlp(params, np.concatenate([enc, z], axis=1))[-1]


def grasp_from_output(out: np.ndarray, camera) -> tuple[float, float, float, float]:
    """One decoder output row → (x, y, fingertip height, yaw), world frame.

    The grasp centre is ρ = ``out[2]`` away from the reference point ``out[0:2]`` along the
    direction ``out[3:5]``, and the fingers close along that direction (yaw).
    """
    o = np.asarray(out, dtype=np.float64)
    norm = math.hypot(o[3], o[4])
    dx, dy = (o[3] / norm, o[4] / norm) if norm > 0.0 else (1.0, 0.0)
    x = camera.center_x + UNIT * (o[0] + o[2] * dx)
    y = camera.center_y + UNIT * (o[1] + o[2] * dy)
    return float(x), float(y), float(UNIT * o[5]), math.atan2(dy, dx)


def grasp_target(
    centre_x: float, centre_y: float, radius: float, angle: float, height: float, camera
) -> np.ndarray:
    """The decoder's training target (6,) for a grasp ``radius`` from (centre_x, centre_y) at
    ``angle``, fingertips at ``height`` (the inverse of ``grasp_from_output``)."""
    return np.array(
        [
            (centre_x - camera.center_x) / UNIT,
            (centre_y - camera.center_y) / UNIT,
            radius / UNIT,
            math.cos(angle),
            math.sin(angle),
            height / UNIT,
        ],
        dtype=np.float32,
    )


@functools.lru_cache(maxsize=4)
def default_network(path: str = str(WEIGHTS_FILE)) -> GraspNetwork:
    """The shipped network (loaded once per process)."""
    return GraspNetwork.load(path)
