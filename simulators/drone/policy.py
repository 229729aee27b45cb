"""The original's policy: a 13,943-parameter network plus a fixed depth prior (DepthFilter).

irom-lab/PAC-Vision-Planning ``policy/quad_policy.py`` and ``envs/Quad_Simulator.py``:

    score = 1000·tanh(net(depth)) + filter(depth)             (25 values)
    net:    conv 1→2, 4×4 kernel, stride 2, ELU               2×24×24   (34 parameters)
            conv 2→1, 2×2 kernel, stride 1, ELU               1×23×23   (9)
            linear 529→25, ELU; linear 25→25                   25        (13,250 + 650)
    filter: the mean depth of each 5×5 block of the crop depth[9:34, 13:38] (a fixed 5×5
            all-ones convolution with stride 5, divided by 25), rows then columns
    k = argmax(score) (first on ties), r = k // 5, c = k % 5, primitive = |r − 4| + 5c

The input is the raw depth (open sky ≈ 999), so the filter alone steers towards the deepest
block of the view — a strong prior: θ = 0 (ES's μ₀ = 0) makes the network output 0 and the
policy *is* the filter. Parameters are laid out in PyTorch's ``parameters()`` order (weights
(out, in, kh, kw), then biases; linear weights (out, in)), so the original's weight files map
onto θ one to one.

Everything is float64 and summed in a fixed order (taps in order, dot products left to
right), in the numba-compilable subset of Python: a primitive is bitwise the same for an image
in any batch, compiled or not.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["N_PARAMS", "SHAPES", "act", "filter_scores", "kernel_layout", "policy_scores"]

SHAPES = {
    "conv1_w": (2, 1, 4, 4),
    "conv1_b": (2,),
    "conv2_w": (1, 2, 2, 2),
    "conv2_b": (1,),
    "fc1_w": (25, 529),
    "fc1_b": (25,),
    "fc2_w": (25, 25),
    "fc2_b": (25,),
}
N_PARAMS = int(sum(np.prod(s) for s in SHAPES.values()))  # 13,943
_OFF = np.cumsum([0] + [int(np.prod(s)) for s in SHAPES.values()])
C1W, C1B, C2W, C2B, F1W, F1B, F2W, F2B = (int(x) for x in _OFF[:8])
_ROW0, _COL0, _BLOCK = 9, 13, 5  # the filter's crop depth[9:34, 13:38] in 5×5 blocks
_SCALE = 1000.0
_FC1_QUADS = 529 - 529 % 4  # fc1's inputs taken four at a time, then the rest one by one


@njit
def _elu(x: float) -> float:
    return x if x >= 0.0 else math.expm1(x)  # expm1(±0) = ±0: the same bits, no call


@njit
def _elu_all(h) -> None:
    """ELU in place over a layer's sums, apart from the loops that compute them (so that those
    keep their weights in registers across the libm calls)."""
    for k in range(h.shape[0]):
        h[k] = _elu(h[k])


@njit
def filter_scores(depth, out) -> None:
    """The DepthFilter: mean depth of the 25 blocks, rows top-down then columns."""
    for r in range(5):
        for c in range(5):
            s = 0.0
            for a in range(_BLOCK):
                for b in range(_BLOCK):
                    s += depth[_ROW0 + _BLOCK * r + a, _COL0 + _BLOCK * c + b]
            out[5 * r + c] = s / 25.0


def kernel_layout(thetas: np.ndarray) -> np.ndarray:
    """θ (d,) or (P, d) rearranged for ``policy_scores``: the same numbers with the fc1 weights
    stored input-major ((529, 25) instead of (25, 529)), so that its 25 sums run side by side."""
    thetas = np.asarray(thetas, dtype=np.float64)
    out = np.array(thetas, dtype=np.float64, order="C", copy=True)
    block = thetas[..., F1W:F1B].reshape(*thetas.shape[:-1], 25, 529)
    out[..., F1W:F1B] = np.swapaxes(block, -1, -2).reshape(*thetas.shape[:-1], 529 * 25)
    return out


@njit
def policy_scores(weights, depth, h1, h2, h3, out) -> None:
    """score = 1000·tanh(net(depth)) + filter(depth) into ``out`` (25,); ``weights`` is θ in
    ``kernel_layout``; h1 (2, 24, 24), h2 (529,), h3 (25,) are scratch buffers.

    Every sum starts from its bias and adds its terms in PyTorch's order (input channel, kernel
    row, kernel column; linear inputs left to right). fc1's 25 sums of 529 terms run side by
    side (a loop over the outputs, which the compiler vectorises), four inputs a pass, each sum
    still adding them left to right.
    """
    for ch in range(2):
        for i in range(24):
            for j in range(24):
                s = weights[C1B + ch]
                for a in range(4):
                    for b in range(4):
                        s += weights[C1W + 16 * ch + 4 * a + b] * depth[2 * i + a, 2 * j + b]
                h1[ch, i, j] = s
    _elu_all(h1.reshape(-1))
    for i in range(23):
        for j in range(23):
            s = weights[C2B]
            for ch in range(2):
                for a in range(2):
                    for b in range(2):
                        s += weights[C2W + 4 * ch + 2 * a + b] * h1[ch, i + a, j + b]
            h2[23 * i + j] = s
    _elu_all(h2)
    for o in range(25):
        h3[o] = weights[F1B + o]
    for k in range(0, _FC1_QUADS, 4):  # weights[F1W + 25·k + o]: input k, output o
        x0, x1, x2, x3 = h2[k], h2[k + 1], h2[k + 2], h2[k + 3]
        base = F1W + 25 * k
        for o in range(25):
            s = h3[o] + weights[base + o] * x0
            s += weights[base + 25 + o] * x1
            s += weights[base + 50 + o] * x2
            h3[o] = s + weights[base + 75 + o] * x3
    for k in range(_FC1_QUADS, 529):
        x = h2[k]
        base = F1W + 25 * k
        for o in range(25):
            h3[o] += weights[base + o] * x
    _elu_all(h3)
    filter_scores(depth, out)
    for o in range(25):
        s = weights[F2B + o]
        base = F2W + 25 * o
        for k in range(25):
            s += weights[base + k] * h3[k]
        out[o] = _SCALE * math.tanh(s) + out[o]


@njit
def score_to_primitive(scores) -> int:
    """argmax (first on ties) → (r, c) = divmod(k, 5) → primitive |r − 4| + 5c."""
    k = 0
    for i in range(1, 25):
        if scores[i] > scores[k]:
            k = i
    r, c = k // 5, k % 5
    return abs(r - 4) + 5 * c


def act(theta: np.ndarray, depth: np.ndarray) -> int:
    """The primitive the policy θ picks for one depth image (50, 50)."""
    out = np.empty(25)
    policy_scores(
        kernel_layout(theta), np.asarray(depth, float),
        np.empty((2, 24, 24)), np.empty(529), np.empty(25), out,
    )  # fmt: skip
    return int(score_to_primitive(out))
