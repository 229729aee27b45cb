"""Regenerate the grasp network's weights bit for bit: ``python -m simulators.grasp.train_network``.

1. ``planner.demonstration_set``: ``n_images`` hollow cylinders of D_gen (the task's generator
   defaults, the paper's placement distribution), rendered by the task's camera, with
   ``per_image`` scripted-planner grasps each. No mug is ever used.
2. A conditional VAE (Kingma & Welling 2014; Sohn et al. 2015; the policy class of Ren et al. 2020)
   is trained on (image, grasp) pairs: the encoder q(z | image encoding, grasp) gives (μ, log σ²)
   of z ∈ R¹⁰, the decoder (``network``) maps (image encoding, z) back to the grasp; the loss is
   the squared error over 2·``recon_sigma``² plus ``beta`` · KL(q ‖ N(0, I)), minimised with Adam.
   The encoder (used in training only) sees the grasp in the cylinder's frame (relative to its
   true centre, privileged information like the planner's): z then codes *which* grasp of the
   object (angle, depth, …) and the decoder has to find the object in the image, so one z means
   the same grasp on every object. The CNN, the encoder and the decoder are trained together;
   only the CNN and the decoder are kept.
3. The weights are written as an ``.npz`` with deterministic bytes (``pac_certify.store.npz_bytes``)
   and their SHA-256 printed; ``--check`` compares with the shipped file.

Deterministic: one seed, a fixed order of every operation, numpy float32 on one BLAS thread (the
script re-executes itself with ``OPENBLAS_NUM_THREADS=1`` etc. if they are not set), no
framework. The same numpy and PyBullet on the same kind of CPU give the same bytes. The whole run
takes ~5 minutes of CPU on one core.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

import numpy as np  # noqa: E402  (after the thread variables are known)

from .camera import DepthCamera  # noqa: E402
from .envs import POSE_RANGES  # noqa: E402
from .network import (  # noqa: E402
    FORMAT,
    LATENT_DIM,
    UNIT,
    WEIGHTS_FILE,
    GraspNetwork,
    grasp_target,
    height_map,
    layers,
)
from .planner import demonstration_set  # noqa: E402
from .shapes import GENERATOR_DEFAULTS  # noqa: E402

__all__ = ["TrainingConfig", "main", "train", "train_weights"]

ENCODING = 48
HIDDEN = 128


@dataclass(frozen=True)
class TrainingConfig:
    """Everything that determines the shipped weights (with numpy's and PyBullet's versions)."""

    seed: int = 20_240_611
    n_images: int = 800
    per_image: int = 8
    epochs: int = 100
    batch: int = 32
    learning_rate: float = 2e-3
    beta: float = 0.5
    recon_sigma: float = 0.05


def _init(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """He-normal weights, zero biases, float32."""

    def dense(fan_in: int, fan_out: int) -> np.ndarray:
        return (rng.standard_normal((fan_in, fan_out)) * np.sqrt(2.0 / fan_in)).astype(np.float32)

    w = {
        "conv1_w": dense(25, 16),
        "conv2_w": dense(9 * 16, 16),
        "dec1_w": dense(ENCODING + LATENT_DIM, HIDDEN),
        "dec2_w": dense(HIDDEN, HIDDEN),
        "dec3_w": dense(HIDDEN, 5),
        "enc1_w": dense(ENCODING + 5, HIDDEN),
        "enc2_w": dense(HIDDEN, HIDDEN),
        "enc3_w": dense(HIDDEN, 2 * LATENT_DIM),
    }
    w["enc3_w"] *= np.float32(0.1)  # start with q ≈ N(0, I): the KL term starts near 0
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


def _step(w, images, targets, relative, rng, cfg: TrainingConfig, camera) -> tuple[dict, float]:
    """Loss and gradients of one batch of images (B) with their grasps (B, K, 5), the decoder's
    targets, and the same grasps in the object's frame (B, K, 5), the encoder's input."""
    b, k = targets.shape[:2]
    fwd = layers.encode(w, height_map(images, camera))
    enc = np.repeat(fwd["encoding"], k, axis=0)
    t = targets.reshape(b * k, 5)
    t_rel = relative.reshape(b * k, 5)
    m = np.float32(b * k)
    enc_p = [(w[f"enc{i}_w"], w[f"enc{i}_b"]) for i in (1, 2, 3)]
    dec_p = [(w[f"dec{i}_w"], w[f"dec{i}_b"]) for i in (1, 2, 3)]
    q_outs = layers.mlp(enc_p, np.concatenate([enc, t_rel], axis=1))
    mu, logvar = q_outs[-1][:, :LATENT_DIM], q_outs[-1][:, LATENT_DIM:]
    std = np.exp(np.float32(0.5) * logvar)
    eps = rng.standard_normal(mu.shape).astype(np.float32)
    z = mu + std * eps
    d_outs = layers.mlp(dec_p, np.concatenate([enc, z], axis=1))
    err = d_outs[-1] - t
    s2 = np.float32(cfg.recon_sigma**2)
    beta = np.float32(cfg.beta)
    kl = np.float32(0.5) * (mu * mu + std * std - logvar - 1.0)
    loss = float((err * err).sum() / (2.0 * s2) / m + beta * kl.sum() / m)

    dec_g, d_in = _mlp_backward(dec_p, d_outs, err / s2 / m)
    d_enc = d_in[:, :ENCODING]
    dz = d_in[:, ENCODING:]
    dmu = dz + beta * mu / m
    dlogvar = dz * eps * np.float32(0.5) * std + beta * np.float32(0.5) * (std * std - 1.0) / m
    enc_g, dq_in = _mlp_backward(enc_p, q_outs, np.concatenate([dmu, dlogvar], axis=1))
    d_enc = d_enc + dq_in[:, :ENCODING]
    d_encoding = d_enc.reshape(b, k, ENCODING).sum(axis=1)

    # the image encoding: keypoints (rows, then columns, 16 channels each) and channel means
    a2, p = fwd["a2"], fwd["softmax"]
    nc = a2.shape[-1]
    du, dv, dmean = (d_encoding[:, i * nc : (i + 1) * nc] for i in range(3))
    rows, cols = layers.grid(a2.shape[1], a2.shape[2])
    u = (p * rows[None, :, :, None]).sum(axis=(1, 2))
    v = (p * cols[None, :, :, None]).sum(axis=(1, 2))
    da2 = p * (
        du[:, None, None, :] * (rows[None, :, :, None] - u[:, None, None, :])
        + dv[:, None, None, :] * (cols[None, :, :, None] - v[:, None, None, :])
    )
    da2 += (dmean / np.float32(a2.shape[1] * a2.shape[2]))[:, None, None, :] * (a2 > 0)
    dw2, db2, dh1 = _conv_backward(fwd["cols2"], w["conv2_w"], da2, fwd["a1"].shape, 1, 1)
    da1 = dh1 * (fwd["a1"] > 0)
    dw1, db1, _ = _conv_backward(fwd["cols1"], w["conv1_w"], da1, (b, 64, 64, 1), 2, 2)

    grads = {"conv1_w": dw1, "conv1_b": db1, "conv2_w": dw2, "conv2_b": db2}
    for prefix, g in (("dec", dec_g), ("enc", enc_g)):
        for i, (gw, gb) in enumerate(g, start=1):
            grads[f"{prefix}{i}_w"], grads[f"{prefix}{i}_b"] = gw, gb
    return grads, loss


def train_weights(
    images, grasps, centres, cfg: TrainingConfig, camera, log=print
) -> dict[str, np.ndarray]:
    """Train the cVAE on images (n, 128, 128), grasps (n, K, 4) and the objects' true centres
    (n, 2); return the network's weights."""
    rng = np.random.default_rng([cfg.seed, 1])
    w = _init(rng)
    targets = np.stack(
        [np.stack([grasp_target(*g, camera) for g in per]) for per in grasps]
    ).astype(np.float32)
    relative = targets.copy()
    offset = (centres - np.array([camera.center_x, camera.center_y])) / UNIT
    relative[:, :, :2] -= offset[:, None, :].astype(np.float32)
    adam_m = {k: np.zeros_like(v) for k, v in w.items()}
    adam_v = {k: np.zeros_like(v) for k, v in w.items()}
    b1, b2, eps, t = np.float32(0.9), np.float32(0.999), np.float32(1e-8), 0
    lr = np.float32(cfg.learning_rate)
    n = len(images)
    for epoch in range(cfg.epochs):
        order = rng.permutation(n)
        total = 0.0
        for start in range(0, n, cfg.batch):
            idx = np.sort(order[start : start + cfg.batch])
            grads, loss = _step(w, images[idx], targets[idx], relative[idx], rng, cfg, camera)
            total += loss * len(idx)
            t += 1
            for name in sorted(w):
                g = grads[name].astype(np.float32)
                adam_m[name] = b1 * adam_m[name] + (1 - b1) * g
                adam_v[name] = b2 * adam_v[name] + (1 - b2) * g * g
                m_hat = adam_m[name] / np.float32(1 - 0.9**t)
                v_hat = adam_v[name] / np.float32(1 - 0.999**t)
                w[name] = (w[name] - lr * m_hat / (np.sqrt(v_hat) + eps)).astype(np.float32)
        log(f"epoch {epoch + 1}/{cfg.epochs}: loss {total / n:.4f}")
    return {k: v for k, v in w.items() if not k.startswith("enc")}


def train(cfg: TrainingConfig = TrainingConfig(), log=print) -> bytes:
    """Demonstrations, training, and the weights file's bytes."""
    from pac_certify.store import npz_bytes

    camera = DepthCamera()
    t0 = time.process_time()
    demos = demonstration_set(
        cfg.seed, cfg.n_images, cfg.per_image, GENERATOR_DEFAULTS, POSE_RANGES, camera
    )
    log(f"{cfg.n_images} demonstration images in {time.process_time() - t0:.1f} s CPU")
    weights = train_weights(demos.images, demos.grasps, demos.centres, cfg, camera, log)
    meta = {"format": np.array(FORMAT), "training": np.array(repr(asdict(cfg)))}
    data = npz_bytes({**weights, **meta})
    GraspNetwork.from_bytes(data)  # the file loads as the network
    log(f"trained in {time.process_time() - t0:.1f} s CPU")
    return data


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
    if any(os.environ.get(v) != "1" for v in _THREAD_VARS):  # one BLAS thread, from the start
        env = {**os.environ, **dict.fromkeys(_THREAD_VARS, "1")}
        os.execve(sys.executable, [sys.executable, "-m", __spec__.name, *sys.argv[1:]], env)
    raise SystemExit(main())
