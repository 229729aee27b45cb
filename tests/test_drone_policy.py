"""The numpy policy network: size, forward pass against an independent one, batch invariance."""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from simulators.drone.policy import DepthPolicy, _tree_sum


def _reference_logits(policy: DepthPolicy, params: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The same network written with sliding windows and einsum (BLAS allowed here)."""
    w = policy.unpack(params)

    def elu(z):
        return np.where(z > 0, z, np.exp(np.minimum(z, 0)) - 1)

    x = np.minimum(1.0, 0.25 / depth)
    win = sliding_window_view(x, (4, 4), axis=(1, 2))[:, ::2, ::2]  # (B, 24, 24, 4, 4)
    h1 = elu(np.einsum("bijkl,ckl->bcij", win, w["conv1_w"]) + w["conv1_b"][None, :, None, None])
    win2 = sliding_window_view(h1, (2, 2), axis=(2, 3))  # (B, 4, 23, 23, 2, 2)
    h2 = elu(np.einsum("bcijkl,ckl->bij", win2, w["conv2_w"]) + w["conv2_b"][0])
    h3 = elu(h2.reshape(len(x), -1) @ w["fc1_w"] + w["fc1_b"])
    return h3 @ w["fc2_w"] + w["fc2_b"]


def _images(rng, n):
    return rng.uniform(0.3, 20.0, (n, 50, 50))


def test_parameter_count_is_about_14k():
    policy = DepthPolicy()
    # conv 1→4 (4×4) + conv 4→1 (2×2) + Linear(23²→25) + Linear(25→25), weights and biases
    expected = (4 * 16 + 4) + (4 * 4 + 1) + (529 * 25 + 25) + (25 * 25 + 25)
    assert policy.n_params == expected == 13985
    assert policy.initial_params(0).shape == (expected,)


def test_forward_matches_reference_implementation():
    policy = DepthPolicy()
    rng = np.random.default_rng(0)
    params = policy.initial_params(3) + 0.1 * rng.standard_normal(policy.n_params)
    depth = _images(rng, 7)
    np.testing.assert_allclose(
        policy.logits(params, depth), _reference_logits(policy, params, depth), atol=1e-11
    )


def test_act_is_bitwise_batch_invariant():
    policy = DepthPolicy()
    rng = np.random.default_rng(1)
    params = policy.initial_params(0)
    depth = _images(rng, 150)
    batched = policy.logits(params, depth)
    for i in (0, 17, 149):
        assert np.array_equal(policy.logits(params, depth[i : i + 1])[0], batched[i])
    whole = policy.act(params, depth)
    assert np.array_equal(whole, np.concatenate([policy.act(params, d[None]) for d in depth]))
    assert np.array_equal(whole, policy.act(params, depth, chunk=7))
    assert np.array_equal(whole, np.argmax(batched, axis=1))


def test_tree_sum_is_accurate():
    rng = np.random.default_rng(2)
    for k in (1, 2, 25, 529, 1000):
        x = rng.standard_normal((3, k, 5))
        got = _tree_sum(x)
        for b in range(3):
            for j in range(5):
                want = math.fsum(x[b, :, j].tolist())
                assert abs(got[b, j] - want) <= 1e-12 * max(1.0, np.abs(x[b, :, j]).sum())


def test_initial_params_are_seeded_and_image_dependent():
    policy = DepthPolicy()
    a, b = policy.initial_params(0), policy.initial_params(0)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, policy.initial_params(1))
    # the initial choice depends on the image (PyTorch's default scale would not: see docstring)
    rng = np.random.default_rng(3)
    actions = policy.act(a, _images(rng, 100))
    assert len(set(actions.tolist())) >= 5
