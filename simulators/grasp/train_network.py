"""Regenerate the grasp network's weights bit for bit: ``python -m simulators.grasp.train_network``.

1. ``planner.demonstration_set``: ``n_images`` hollow cylinders of D_gen (the task's generator
   defaults, the paper's placement distribution), rendered by the task's camera, with
   ``per_image`` latents u ~ N(0, I) each and the scripted planner's grasp for each latent. No
   mug is ever used.
2. The network (``network``: CNN encoder and decoder together) is trained as a conditional
   generative model of the planner's grasps: since the planner's grasp is a known function of its
   latent, the decoder is fitted directly, (image, u) → the planner's grasp, by least squares
   (no encoder network and no KL term are needed, unlike a cVAE, whose decoder learns the same
   map for a latent it has to infer). The targets are the grasp's reference point (the cylinder's
   true centre: privileged, like the planner's view), radius, direction (cos, sin of the angle)
   and fingertip height, in the network's units (10 cm). Adam, the learning rate decaying on a
   cosine from ``learning_rate`` to ``final_learning_rate``.
3. The weights are written as an ``.npz`` with deterministic bytes (``pac_certify.store.npz_bytes``)
   and their SHA-256 printed; ``--check`` compares with the shipped file.

Deterministic: one seed, a fixed order of every operation, numpy float32 on one BLAS thread and,
on an x86-64 CPU with AVX2, the kernels the shipped file was made with (``_PINNED_KERNELS``:
OpenBLAS's Haswell kernels, numpy's AVX2 loops; the script re-executes itself with these
variables if they are not set), no framework. The same numpy and PyBullet give the same bytes on
any such CPU (checked on AVX2 and AVX-512 machines; other CPUs may give other bytes).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: the kernels the shipped weights were made with, on any x86-64 CPU with AVX2: float32 sums
#: depend on the kernel's blocking, and 60 epochs of training turn last bits into other weights
#: (OpenBLAS's AVX-512 kernels, auto-detected on such a CPU, give another file)
_PINNED_KERNELS = {
    "OPENBLAS_CORETYPE": "Haswell",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
}

import numpy as np  # noqa: E402  (after the thread variables are known)

from .camera import DepthCamera  # noqa: E402
from .envs import POSE_RANGES  # noqa: E402
from .network import (  # noqa: E402
    FORMAT,
    LATENT_DIM,
    WEIGHTS_FILE,
    GraspNetwork,
    grasp_target,
    height_map,
    layers,
)
from .planner import demonstration_set  # noqa: E402
from .shapes import GENERATOR_DEFAULTS  # noqa: E402

__all__ = ["TrainingConfig", "main", "train", "train_weights"]

CONV1, CONV2 = 16, 32
ENCODING = 4 * CONV2
HIDDEN = 256
OUTPUTS = 6


@dataclass(frozen=True)
class TrainingConfig:
    """Everything that determines the shipped weights (with numpy's and PyBullet's versions)."""

    seed: int = 20_240_611
    n_images: int = 2000
    per_image: int = 16
    epochs: int = 60
    batch: int = 24
    learning_rate: float = 2e-3
    final_learning_rate: float = 2e-5
    #: weight of the direction's squared error (a wrong direction still gives a radial pinch:
    #: the grasp's position and closing direction both follow the output direction)
    direction_weight: float = 0.1


def _init(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """He-normal weights, zero biases, float32."""

    def dense(fan_in: int, fan_out: int) -> np.ndarray:
        return (rng.standard_normal((fan_in, fan_out)) * np.sqrt(2.0 / fan_in)).astype(np.float32)

    w = {
        "conv1_w": dense(25, CONV1),
        "conv2_w": dense(9 * CONV1, CONV2),
        "dec1_w": dense(ENCODING + LATENT_DIM, HIDDEN),
        "dec2_w": dense(HIDDEN, HIDDEN),
        "dec3_w": dense(HIDDEN, OUTPUTS),
    }
    for name in list(w):
        w[name.replace("_w", "_b")] = np.zeros(w[name].shape[1], dtype=np.float32)
    return w


def _mlp_backward(params, outs, grad) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """Gradients of an ``layers.mlp`` (ReLU between layers) and of its input."""
    grads = []
    for i in range(len(params) - 1, -1, -1):
        w, _ = params[i]
        if i < len(params) - 1:
            grad = grad * (outs[i + 1] > 0)
        grads.append((outs[i].T @ grad, grad.sum(axis=0)))
        grad = grad @ w.T
    return grads[::-1], grad


def _conv_backward(cols, w, grad_out, x_shape, stride, pad):
    """Weight, bias and input gradients of ``layers.conv`` (input gradient only if stride 1)."""
    n, ho, wo, f = grad_out.shape
    g = grad_out.reshape(-1, f)
    dw = cols.reshape(-1, cols.shape[-1]).T @ g
    db = g.sum(axis=0)
    if stride != 1:
        return dw, db, None
    c = x_shape[-1]
    k = round(float(np.sqrt(w.shape[0] / c)))
    dcols = (g @ w.T).reshape(n, ho, wo, k, k, c)
    dxp = np.zeros((n, ho + 2 * pad, wo + 2 * pad, c), dtype=np.float32)
    for i in range(k):
        for j in range(k):
            dxp[:, i : i + ho, j : j + wo, :] += dcols[:, :, :, i, j, :]
    return dw, db, dxp[:, pad : pad + x_shape[1], pad : pad + x_shape[2], :]


def _encoding_backward(fwd: dict[str, np.ndarray], d_encoding: np.ndarray) -> np.ndarray:
    """Gradient of the conv2 logits from that of the encoding (keypoint rows, keypoint columns,
    channel means, channel maxima; ``layers.encode``)."""
    a2, p = fwd["a2"], fwd["softmax"]
    n, h, wd, nc = a2.shape
    du, dv, dmean, dmax = (d_encoding[:, i * nc : (i + 1) * nc] for i in range(4))
    rows, cols = layers.grid(h, wd)
    u = (p * rows[None, :, :, None]).sum(axis=(1, 2))
    v = (p * cols[None, :, :, None]).sum(axis=(1, 2))
    da2 = p * (
        du[:, None, None, :] * (rows[None, :, :, None] - u[:, None, None, :])
        + dv[:, None, None, :] * (cols[None, :, :, None] - v[:, None, None, :])
    )
    da2 += (dmean / np.float32(h * wd))[:, None, None, :] * (a2 > 0)
    flat = da2.reshape(n, h * wd, nc)
    at = a2.reshape(n, h * wd, nc).argmax(axis=1)  # (n, nc): the first maximum, as numpy's max
    flat[np.arange(n)[:, None], at, np.arange(nc)[None, :]] += dmax
    return flat.reshape(n, h, wd, nc)


def _step(w, images, latents, targets, cfg: TrainingConfig, camera) -> tuple[dict, float]:
    """Weighted mean squared error and its gradients for a batch of B images, K latents each
    (B, K, 10) and the planner's grasps as decoder targets (B, K, 6)."""
    b, k = latents.shape[:2]
    fwd = layers.encode(w, height_map(images, camera))
    enc = np.repeat(fwd["encoding"], k, axis=0)
    dec_p = [(w[f"dec{i}_w"], w[f"dec{i}_b"]) for i in (1, 2, 3)]
    z = latents.reshape(b * k, LATENT_DIM).astype(np.float32)
    d_outs = layers.mlp(dec_p, np.concatenate([enc, z], axis=1))
    err = d_outs[-1] - targets.reshape(b * k, OUTPUTS)
    weight = np.array([1, 1, 1, cfg.direction_weight, cfg.direction_weight, 1], dtype=np.float32)
    m = np.float32(b * k)
    loss = float((weight * err * err).sum() / m)
    dec_g, d_in = _mlp_backward(dec_p, d_outs, np.float32(2.0) * weight * err / m)
    d_encoding = d_in[:, :ENCODING].reshape(b, k, ENCODING).sum(axis=1)
    da2 = _encoding_backward(fwd, d_encoding)
    dw2, db2, dh1 = _conv_backward(fwd["cols2"], w["conv2_w"], da2, fwd["a1"].shape, 1, 1)
    da1 = dh1 * (fwd["a1"] > 0)
    dw1, db1, _ = _conv_backward(fwd["cols1"], w["conv1_w"], da1, (b, 64, 64, 1), 2, 2)
    grads = {"conv1_w": dw1, "conv1_b": db1, "conv2_w": dw2, "conv2_b": db2}
    for i, (gw, gb) in enumerate(dec_g, start=1):
        grads[f"dec{i}_w"], grads[f"dec{i}_b"] = gw, gb
    return grads, loss


def decoder_targets(demos, camera) -> np.ndarray:
    """The planner's grasps of a ``DemonstrationSet`` as decoder targets (n, k, 6)."""
    return np.array(
        [
            [grasp_target(*centre, *grasp, camera) for grasp in per]
            for centre, per in zip(demos.centres, demos.grasps, strict=True)
        ],
        dtype=np.float32,
    )


def train_weights(images, latents, targets, cfg: TrainingConfig, camera, log=print) -> dict:
    """Fit the network to images (n, 128, 128), latents (n, K, 10) and targets (n, K, 6)."""
    rng = np.random.default_rng([cfg.seed, 1])
    w = _init(rng)
    adam_m = {k: np.zeros_like(v) for k, v in w.items()}
    adam_v = {k: np.zeros_like(v) for k, v in w.items()}
    b1, b2, eps, t = np.float32(0.9), np.float32(0.999), np.float32(1e-8), 0
    n = len(images)
    steps = cfg.epochs * -(-n // cfg.batch)
    for epoch in range(cfg.epochs):
        order = rng.permutation(n)
        total = 0.0
        for start in range(0, n, cfg.batch):
            idx = np.sort(order[start : start + cfg.batch])
            grads, loss = _step(w, images[idx], latents[idx], targets[idx], cfg, camera)
            total += loss * len(idx)
            cosine = 0.5 * (1.0 + np.cos(np.pi * t / steps))
            lr = np.float32(
                cfg.final_learning_rate + (cfg.learning_rate - cfg.final_learning_rate) * cosine
            )
            t += 1
            for name in sorted(w):
                g = grads[name].astype(np.float32)
                adam_m[name] = b1 * adam_m[name] + (1 - b1) * g
                adam_v[name] = b2 * adam_v[name] + (1 - b2) * g * g
                m_hat = adam_m[name] / np.float32(1 - 0.9**t)
                v_hat = adam_v[name] / np.float32(1 - 0.999**t)
                w[name] = (w[name] - lr * m_hat / (np.sqrt(v_hat) + eps)).astype(np.float32)
        log(f"epoch {epoch + 1}/{cfg.epochs}: mean squared error {total / n:.5f}")
    return w


def train(cfg: TrainingConfig = TrainingConfig(), log=print) -> bytes:
    """Demonstrations, training, and the weights file's bytes."""
    from pac_certify.store import npz_bytes

    camera = DepthCamera()
    t0 = time.process_time()
    demos = demonstration_set(
        cfg.seed, cfg.n_images, cfg.per_image, GENERATOR_DEFAULTS, POSE_RANGES, camera
    )
    log(f"{cfg.n_images} demonstration images in {time.process_time() - t0:.1f} s CPU")
    targets = decoder_targets(demos, camera)
    weights = train_weights(demos.images, demos.latents, targets, cfg, camera, log)
    meta = {"format": np.array(FORMAT), "training": np.array(repr(asdict(cfg)))}
    data = npz_bytes({**weights, **meta})
    GraspNetwork.from_bytes(data)  # the file loads as the network
    log(f"trained in {time.process_time() - t0:.1f} s CPU")
    return data


def _has_avx2() -> bool:
    """An x86-64 CPU with AVX2 (the pinned kernels' instruction set), as Linux reports it."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            return any(line.startswith("flags") and " avx2" in line for line in fh)
    except OSError:
        return False


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(WEIGHTS_FILE), help="weights file to write")
    parser.add_argument(
        "--check", action="store_true", help="do not write; exit 1 unless the bytes equal --out's"
    )
    args = parser.parse_args(argv)
    data = train(log=lambda message: print(message, file=sys.stderr))
    import hashlib

    digest = hashlib.sha256(data).hexdigest()
    out = Path(args.out)
    if args.check:
        same = out.is_file() and out.read_bytes() == data
        print(f"sha256 {digest}: {'identical to' if same else 'DIFFERENT from'} {out}")
        return 0 if same else 1
    from pac_certify.store import atomic_write

    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, data)
    print(f"sha256 {digest}: wrote {out}")
    return 0


if __name__ == "__main__":
    wanted = dict.fromkeys(_THREAD_VARS, "1")  # one BLAS thread, from the start
    if _has_avx2():
        wanted.update(_PINNED_KERNELS)
    if any(os.environ.get(k) != v for k, v in wanted.items()):
        env = {**os.environ, **wanted}
        os.execve(sys.executable, [sys.executable, "-m", __spec__.name, *sys.argv[1:]], env)
    raise SystemExit(main())
