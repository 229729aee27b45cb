"""ES-trained priors beat the initial policy on generated environments (the presets' ES).

A small antithetic NES written here (the pipeline's ``pac_certify.es`` is the real one):
separable NES with rank-based utilities and Adam, the algorithm of Veer et al. 2020 §4.1,
with the presets' hyper-parameters σ = 0.03 and step 0.03.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulators.drone import DroneTask
from simulators.drone.presets import PRESETS


def _utilities(losses: np.ndarray) -> np.ndarray:
    """Rank-based utilities for minimisation (Wierstra et al. 2014), ties share the average."""
    lam = len(losses)
    raw = np.array([max(0.0, math.log(lam / 2 + 1) - math.log(r)) for r in range(1, lam + 1)])
    by_rank = raw / raw.sum() - 1.0 / lam
    order = np.argsort(losses, kind="stable")
    out = np.empty(lam)
    ranked = losses[order]
    start = 0
    while start < lam:
        stop = start + 1
        while stop < lam and ranked[stop] == ranked[start]:
            stop += 1
        out[order[start:stop]] = by_rank[start:stop].mean()
        start = stop
    return out


def _nes(task, envs, theta, *, seed, iterations, pairs, sigma, learning_rate):
    """Antithetic separable NES (mean and per-coordinate log σ) driven by Adam."""
    rng = np.random.default_rng(seed)
    mu, log_sigma = theta.copy(), np.full(theta.size, math.log(sigma))
    m = np.zeros(2 * theta.size)
    v = np.zeros(2 * theta.size)
    for t in range(1, iterations + 1):
        s = np.exp(log_sigma)
        eps = rng.standard_normal((pairs, theta.size))
        z = np.concatenate([eps, -eps])
        u = _utilities(task.evaluate(mu + s * z, envs).mean(axis=1))
        grad = np.concatenate(
            [s * (u[:, None] * z).sum(0), 0.5 * (u[:, None] * (z * z - 1)).sum(0)]
        )
        m = 0.9 * m + 0.1 * grad
        v = 0.999 * v + 0.001 * grad * grad
        step = (m / (1 - 0.9**t)) / (np.sqrt(v / (1 - 0.999**t)) + 1e-8)
        mu = mu + learning_rate * step[: theta.size]
        log_sigma = np.maximum(log_sigma + learning_rate * step[theta.size :], math.log(1e-3))
    return mu


@pytest.fixture(scope="module")
def task():
    return DroneTask()


def test_es_priors_beat_the_initial_policy_on_generated_envs(task):
    """Two priors, each trained on its own dataset of 12 generated environments (N_O = 30),
    both better than the initial policy on 200 held-out generated environments."""
    es = PRESETS["laptop"]["es"]
    held_out = [
        task.sample_generated(np.random.default_rng([21, i]), n_obstacles=30) for i in range(200)
    ]
    real = [task.sample_real(np.random.default_rng([22, i])) for i in range(200)]
    theta0 = task.initial_params()
    priors = []
    for dataset in (20, 30):
        train = [
            task.sample_generated(np.random.default_rng([dataset, i]), n_obstacles=30)
            for i in range(12)
        ]
        priors.append(
            _nes(
                task,
                train,
                theta0,
                seed=dataset,
                iterations=10,
                pairs=6,
                sigma=es["sigma"],
                learning_rate=es["learning_rate"],
            )
        )
    costs = task.evaluate(np.stack([theta0, *priors]), held_out).mean(axis=1)
    before, after = costs[0], costs[1:]
    assert (after < before).all(), costs
    assert after.mean() < before - 0.04, costs
    # also on the real distribution D (23 obstacles), which the generator only approximates
    on_real = task.evaluate(np.stack([theta0, *priors]), real).mean(axis=1)
    assert on_real[1:].mean() < on_real[0], on_real


def test_es_is_deterministic_given_its_seed(task):
    train = [
        task.sample_generated(np.random.default_rng([23, i]), n_obstacles=30) for i in range(6)
    ]
    theta0 = task.initial_params()
    kw = {"iterations": 2, "pairs": 3, "sigma": 0.03, "learning_rate": 0.03}
    a = _nes(task, train, theta0, seed=5, **kw)
    assert np.array_equal(a, _nes(task, train, theta0, seed=5, **kw))
    assert not np.array_equal(a, _nes(task, train, theta0, seed=6, **kw))
