"""Gaussian prior policies: mixture draws, the rounded-up mean, and the data-processing claim."""

from __future__ import annotations

from fractions import Fraction

import mpmath as mp
import numpy as np
import pytest

from pac_certify import InvalidInputError
from pac_certify.bounds import kl_categorical
from pac_certify.gaussian_prior import (
    GaussianMixture,
    component_draws,
    mean_rounded_up,
    pick_component,
)


def test_pick_component_is_the_inverse_cdf_and_skips_zero_weights():
    weights = [0.0, 0.25, 0.0, 0.5, 0.25, 0.0]
    cumulative = list(np.cumsum(weights))
    for u in [*np.linspace(0.0, 0.999999, 997).tolist(), 0.25, 0.75, 1.0, 1.5]:
        got = pick_component(cumulative, weights, u)
        assert weights[got] > 0.0
        # brute force: the first component whose interval [F_{i-1}, F_i) contains u
        lo = 0.0
        expected = 4  # u beyond the last running sum: the last component of positive weight
        for i, w in enumerate(weights):
            if w > 0 and lo <= u < lo + w:
                expected = i
                break
            lo += w
        assert got == expected, u


def test_mixture_draws_follow_q_and_the_component_gaussians():
    means = np.array([[0.0, 0.0], [5.0, -5.0], [100.0, 100.0]])
    stds = np.array([[1.0, 2.0], [0.5, 0.5], [1.0, 1.0]])
    mixture = GaussianMixture(np.array([0.2, 0.8, 0.0]), means, stds)
    n = 20_000
    draws = [mixture.draw(entropy=7, spawn_key=(9, j)) for j in range(n)]
    comps = np.array([i for i, _ in draws])
    z = np.stack([x for _, x in draws])
    assert not (comps == 2).any()  # weight 0: never drawn
    share = (comps == 1).mean()
    assert abs(share - 0.8) < 4 * np.sqrt(0.8 * 0.2 / n)
    for i in (0, 1):
        eps = (z[comps == i] - means[i]) / stds[i]
        assert np.abs(eps.mean(axis=0)).max() < 0.1
        assert np.abs(eps.std(axis=0) - 1.0).max() < 0.05
    # a pure function of (entropy, spawn key)
    again = mixture.draw(entropy=7, spawn_key=(9, 123))
    assert again[0] == draws[123][0]
    assert np.array_equal(again[1], draws[123][1])
    assert not np.array_equal(mixture.draw(entropy=7, spawn_key=(9, 124))[1], again[1])


def test_component_draws_shape_and_seed():
    mean, std = np.array([1.0, -2.0, 3.0]), np.array([0.1, 0.2, 0.3])
    a = component_draws(mean, std, 4, entropy=1, spawn_key=(6, 0, 5))
    b = component_draws(mean, std, 4, entropy=1, spawn_key=(6, 0, 5))
    assert a.shape == (4, 3)
    assert np.array_equal(a, b)
    assert np.abs((a - mean) / std).max() < 6
    with pytest.raises(InvalidInputError):
        component_draws(mean, np.zeros(3), 1, entropy=1, spawn_key=(0,))
    with pytest.raises(InvalidInputError, match="q must sum to 1"):
        GaussianMixture(np.array([0.5, 0.6]), np.zeros((2, 1)), np.ones((2, 1)))


def test_mean_rounded_up_is_never_below_the_exact_mean():
    rng = np.random.default_rng(3)
    for size in (1, 7, 1000, 12_345):
        x = rng.random(size)
        exact = sum(Fraction(v) for v in x.tolist()) / size
        got = mean_rounded_up(x)
        assert Fraction(got) >= exact
        assert got - float(exact) < 1e-12
    assert mean_rounded_up(np.ones(10)) == 1.0
    with pytest.raises(InvalidInputError):
        mean_rounded_up(np.array([]))


def _mixture_kl_1d(q, q0, mus, sigmas) -> mp.mpf:
    """KL(Σ q_i N(μ_i, σ_i²) ‖ Σ q0_i N(μ_i, σ_i²)) by numerical integration (mpmath)."""

    def density(weights, x):
        return mp.fsum(
            w * mp.npdf(x, mu, s) for w, mu, s in zip(weights, mus, sigmas, strict=True) if w
        )

    def integrand(x):
        p = density(q, x)
        return p * mp.log(p / density(q0, x)) if p > 0 else mp.mpf(0)

    lo = min(mu - 12 * s for mu, s in zip(mus, sigmas, strict=True))
    hi = max(mu + 12 * s for mu, s in zip(mus, sigmas, strict=True))
    points = sorted({lo, hi, *mus})
    return mp.quad(integrand, points)


@pytest.mark.parametrize(
    ("q", "mus", "sigmas"),
    [
        ([0.7, 0.2, 0.1], [0.0, 1.0, 3.0], [0.5, 0.5, 1.0]),  # overlapping components
        ([0.9, 0.1, 0.0], [0.0, 10.0, 20.0], [0.3, 0.3, 0.3]),  # well separated: ≈ equality
        ([0.34, 0.33, 0.33], [0.0, 0.1, 0.2], [1.0, 1.0, 1.0]),  # almost the prior
    ],
)
def test_data_processing_the_mixture_kl_is_at_most_the_weights_kl(q, mus, sigmas):
    """The docstring's claim KL(P‖P0) ≤ KL(q‖q0), checked by integrating the mixture KL."""
    q0 = [1 / 3] * 3
    mixture_kl = _mixture_kl_1d(q, q0, mus, sigmas)
    weights_kl = kl_categorical(np.array(q), np.array(q0))
    assert 0 <= mixture_kl <= weights_kl
    if mus[1] - mus[0] > 5:  # separated components: the bound is nearly tight
        assert mixture_kl > 0.99 * weights_kl
