"""The depth-image policy: a ≈14K-parameter network, as a batched numpy forward pass.

Architecture (after the paper's ref. [Veer20, §5.1] and the original code: two small
convolutions with ELU, Linear(529→25), Linear(25→25), argmax over the primitives):

    x = min(1, 0.25 m / depth)                     50×50 nearness in (0, 1]
    conv 1→4, 4×4 kernel, stride 2, ELU            4×24×24      (68 parameters)
    conv 4→1, 2×2 kernel, stride 1, ELU            1×23×23      (17)
    linear 529→25, ELU                             25           (13 250)
    linear 25→25                                   25 logits    (650)
    primitive = argmax(logits)                     (first index on ties)

13 985 parameters in all. The input is nearness rather than depth, so that the close obstacles,
which decide the next primitive, stand out: with 1 − depth/20 every surface nearer than 3 m
falls in [0.85, 1] (and ES learned more slowly in our tests). The original applied tanh before
the argmax; tanh is strictly increasing, so it changes the choice only where float saturation
makes two logits tie at ±1, which is an artefact we leave out.

Determinism: every sum is written out elementwise (taps one after the other, the 529- and
25-long dot products as a fixed pairwise tree) instead of calling BLAS, whose summation order
may change with the batch size. So the primitive chosen for an image is bitwise the same in
any batch, which the backends' lockstep evaluation relies on (``check_task`` verifies it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DepthPolicy"]

_C1, _K1, _S1 = 4, 4, 2  # conv 1: channels, kernel, stride
_K2 = 2  # conv 2: kernel (1 output channel)
_HIDDEN = 25
_NEAR = 0.25  # m: the input is the nearness 0.25 m / depth, capped at 1


def _elu(z: np.ndarray) -> np.ndarray:
    z = np.ascontiguousarray(z)
    return np.where(z > 0.0, z, np.expm1(np.minimum(z, 0.0)))


def _tree_sum(x: np.ndarray) -> np.ndarray:
    """Sum over axis 1 in a fixed pairwise order that depends only on that axis' length."""
    while x.shape[1] > 1:
        half = x.shape[1] // 2
        y = x[:, :half] + x[:, half : 2 * half]
        if x.shape[1] % 2:
            y[:, 0] = y[:, 0] + x[:, -1]
        x = y
    return x[:, 0]


@dataclass(frozen=True)
class DepthPolicy:
    """Maps depth images (B, n, n) to primitive indices (B,) for one parameter vector θ."""

    image_size: int = 50
    n_actions: int = 25

    def __post_init__(self) -> None:
        if self.conv2_size < 1:
            raise ValueError(f"image_size {self.image_size} is too small for the network")

    # ------------------------------------------------------------------ parameter layout

    @property
    def conv1_size(self) -> int:
        return (self.image_size - _K1) // _S1 + 1

    @property
    def conv2_size(self) -> int:
        return self.conv1_size - _K2 + 1

    @property
    def shapes(self) -> dict[str, tuple[int, ...]]:
        """Named blocks of θ in order (weights stored fan-in first for the linear layers)."""
        flat = self.conv2_size**2
        return {
            "conv1_w": (_C1, _K1, _K1),
            "conv1_b": (_C1,),
            "conv2_w": (_C1, _K2, _K2),
            "conv2_b": (1,),
            "fc1_w": (flat, _HIDDEN),
            "fc1_b": (_HIDDEN,),
            "fc2_w": (_HIDDEN, self.n_actions),
            "fc2_b": (self.n_actions,),
        }

    @property
    def n_params(self) -> int:
        return int(sum(np.prod(s) for s in self.shapes.values()))

    def unpack(self, params: np.ndarray) -> dict[str, np.ndarray]:
        """Views of the blocks of a flat parameter vector."""
        out, start = {}, 0
        for name, shape in self.shapes.items():
            size = int(np.prod(shape))
            out[name] = params[start : start + size].reshape(shape)
            start += size
        return out

    def initial_params(self, seed: int) -> np.ndarray:
        """He-uniform weights U(±√(6/fan_in)) and zero biases, seeded.

        PyTorch's default U(±1/√fan_in) makes the logits almost independent of the image
        (on first images of D_gen: std over images 0.0025 against a spread of 0.12 between
        primitives; one primitive chosen for all 100 images), so ES perturbations of size
        σ ≈ 0.03 rarely change a decision. With He scaling and zero biases (std 0.053
        against 0.16) the choice already depends on the image, which ES can then shape.
        """
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x6472]))
        fan_in = {
            "conv1": _K1 * _K1,
            "conv2": _C1 * _K2 * _K2,
            "fc1": self.conv2_size**2,
            "fc2": _HIDDEN,
        }
        blocks = []
        for name, shape in self.shapes.items():
            size = int(np.prod(shape))
            if name.endswith("_b"):
                blocks.append(np.zeros(size))
            else:
                bound = np.sqrt(6.0 / fan_in[name.split("_")[0]])
                blocks.append(rng.uniform(-bound, bound, size=size))
        return np.concatenate(blocks)

    # ------------------------------------------------------------------ forward pass

    def logits(self, params: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Logits (B, n_actions) of depth images (B, n, n) under parameters θ."""
        w = self.unpack(np.asarray(params, dtype=np.float64))
        x = _NEAR / np.maximum(np.asarray(depth, dtype=np.float64), _NEAR)  # nearness
        n1, n2 = self.conv1_size, self.conv2_size
        span1 = _S1 * (n1 - 1) + 1
        h1 = np.broadcast_to(w["conv1_b"][None, :, None, None], (x.shape[0], _C1, n1, n1))
        for ki in range(_K1):
            for kj in range(_K1):
                patch = x[:, None, ki : ki + span1 : _S1, kj : kj + span1 : _S1]
                h1 = h1 + w["conv1_w"][None, :, ki, kj, None, None] * patch
        h1 = _elu(h1)
        h2 = np.broadcast_to(w["conv2_b"][0], (x.shape[0], n2, n2))
        for c in range(_C1):
            for ki in range(_K2):
                for kj in range(_K2):
                    h2 = h2 + w["conv2_w"][c, ki, kj] * h1[:, c, ki : ki + n2, kj : kj + n2]
        h2 = _elu(h2).reshape(x.shape[0], n2 * n2)
        h3 = _elu(_tree_sum(h2[:, :, None] * w["fc1_w"][None]) + w["fc1_b"])
        return _tree_sum(h3[:, :, None] * w["fc2_w"][None]) + w["fc2_b"]

    def act(self, params: np.ndarray, depth: np.ndarray, chunk: int = 64) -> np.ndarray:
        """Primitive indices (B,) chosen for depth images (B, n, n); bitwise batch-invariant."""
        depth = np.asarray(depth, dtype=np.float64)
        out = np.empty(depth.shape[0], dtype=np.intp)
        for start in range(0, depth.shape[0], chunk):
            block = self.logits(params, depth[start : start + chunk])
            out[start : start + chunk] = np.argmax(block, axis=1)
        return out
