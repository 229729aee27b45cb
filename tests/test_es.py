"""Algorithm A (NES with antithetic sampling): determinism, fitness shaping, convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pac_certify import InvalidInputError
from pac_certify.es import ESConfig, ESResult, rank_utilities, train_es
from pac_certify.executors import make_executor
from simulators.toy import ToyTask

TARGET = np.array([0.8, -0.5, 0.3])


def quadratic_costs(thetas: np.ndarray, envs) -> np.ndarray:
    """Env e shifts the target by e['shift']; cost = min(1, ‖θ − target − shift‖² / 4)."""
    shifts = np.array([e["shift"] for e in envs])
    d = thetas[:, None, :] - TARGET[None, None, :] - shifts[None, :, :]
    return np.minimum(1.0, (d * d).sum(axis=2) / 4.0)


ENVS = [{"shift": [0.01 * i, -0.01 * i, 0.0]} for i in range(5)]


def test_rank_utilities_follow_wierstra_eq_13():
    lam = 6
    raw = [max(0.0, math.log(lam / 2 + 1) - math.log(r)) for r in range(1, lam + 1)]
    expected_by_rank = [v / sum(raw) - 1 / lam for v in raw]
    losses = np.array([0.5, 0.1, 0.9, 0.3, 0.7, 0.2])  # ranks: 4, 1, 6, 3, 5, 2
    u = rank_utilities(losses)
    ranks = [4, 1, 6, 3, 5, 2]
    assert u == pytest.approx([expected_by_rank[r - 1] for r in ranks], abs=1e-15)
    assert math.fsum(u) == pytest.approx(0.0, abs=1e-15)
    # invariant to monotone transformations of the losses
    assert np.array_equal(rank_utilities(losses**3 + 7), u)


def test_tied_losses_share_their_utilities():
    u = rank_utilities(np.array([0.2, 0.2, 0.1, 0.5]))
    assert u[0] == u[1]
    assert u[2] > u[0] > u[3]
    assert np.all(rank_utilities(np.full(4, 0.3)) == rank_utilities(np.full(4, 0.3))[0])


def test_es_converges_on_a_quadratic():
    cfg = ESConfig(iterations=150, pairs=6, sigma=0.3, learning_rate=0.05)
    res = train_es(quadratic_costs, ENVS, np.zeros(3), seed=0, config=cfg)
    assert isinstance(res, ESResult)
    assert res.initial_loss == pytest.approx(np.mean(quadratic_costs(np.zeros((1, 3)), ENVS)))
    assert res.final_loss < 0.02 * res.initial_loss
    assert np.abs(res.mean - (TARGET + np.array([0.02, -0.02, 0.0]))).max() < 0.1
    assert res.loss_history.shape == (151,)
    assert res.population_loss.shape == (150,)
    assert res.n_rollouts == 150 * (2 * 6 + 1) * 5 + 5
    assert res.std.shape == (3,)
    assert (res.std >= cfg.min_sigma).all()
    with pytest.raises(ValueError, match="read-only"):
        res.mean[0] = 1.0


def test_sgd_optimizer_also_descends():
    cfg = ESConfig(iterations=60, pairs=6, sigma=0.3, learning_rate=1.0, optimizer="sgd")
    res = train_es(quadratic_costs, ENVS, np.zeros(3), seed=1, config=cfg)
    assert res.final_loss < 0.2 * res.initial_loss


def test_same_seed_same_bits_other_seed_other_result():
    cfg = ESConfig(iterations=10, pairs=4, sigma=0.2)
    a = train_es(quadratic_costs, ENVS, np.zeros(3), seed=np.random.SeedSequence(5, spawn_key=(1,)))
    b = train_es(quadratic_costs, ENVS, np.zeros(3), seed=np.random.SeedSequence(5, spawn_key=(1,)))
    c = train_es(quadratic_costs, ENVS, np.zeros(3), seed=6, config=cfg)
    assert np.array_equal(a.mean, b.mean)
    assert np.array_equal(a.std, b.std)
    assert np.array_equal(a.loss_history, b.loss_history)
    assert not np.array_equal(a.mean, c.mean)


def _evaluate_row(args):
    theta, envs = args
    return ToyTask().evaluate(theta[None, :], envs)[0]


def test_parallel_population_evaluation_gives_the_same_bits():
    """ES with the population farmed out to a 2-process pool = ES evaluated in-process."""
    task = ToyTask()
    envs = [task.sample_generated(np.random.default_rng([7, k])) for k in range(8)]
    cfg = ESConfig(iterations=6, pairs=3, sigma=0.3, learning_rate=0.1)
    serial = train_es(task.evaluate, envs, task.initial_params(), seed=3, config=cfg)
    with make_executor("process", workers=2) as pool:

        def parallel(thetas, envs):
            rows = dict(pool.map(_evaluate_row, [(t, envs) for t in thetas]))
            return np.stack([rows[i] for i in range(len(thetas))])

        farmed = train_es(parallel, envs, task.initial_params(), seed=3, config=cfg)
    assert np.array_equal(serial.mean, farmed.mean)
    assert np.array_equal(serial.std, farmed.std)
    assert np.array_equal(serial.loss_history, farmed.loss_history)


def test_trained_toy_prior_beats_the_initial_policy_on_real_envs():
    task = ToyTask()
    dataset = [task.sample_generated(np.random.default_rng([1, k])) for k in range(15)]
    real = [task.sample_real(np.random.default_rng([2, j])) for j in range(300)]
    cfg = ESConfig(iterations=25, pairs=6, sigma=0.3, learning_rate=0.1)
    res = train_es(task.evaluate, dataset, task.initial_params(), seed=0, config=cfg)
    assert res.final_loss < res.initial_loss
    initial = task.evaluate(task.initial_params()[None], real).mean()
    trained = task.evaluate(res.mean[None], real).mean()
    assert trained < initial - 0.1, (trained, initial)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pairs": 0}, "pairs"),
        ({"iterations": -1}, "iterations"),
        ({"sigma": 0.0}, "sigma"),
        ({"learning_rate": float("nan")}, "learning_rate"),
        ({"optimizer": "rmsprop"}, "optimizer"),
        ({"sigma": 0.01, "min_sigma": 0.1}, "min_sigma"),
        ({"pairs": True}, "pairs"),
    ],
)
def test_bad_config_is_rejected(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        ESConfig(**kwargs)


def test_bad_evaluate_output_is_rejected():
    with pytest.raises(InvalidInputError, match="shape"):
        train_es(lambda t, e: np.zeros((1, 1)), ENVS, np.zeros(3), seed=0)
    with pytest.raises(InvalidInputError, match=r"\[0, 1\]"):
        train_es(lambda t, e: np.full((len(t), len(e)), 2.0), ENVS, np.zeros(3), seed=0)
    with pytest.raises(InvalidInputError, match="empty"):
        train_es(quadratic_costs, [], np.zeros(3), seed=0)


def test_select_best_returns_the_iterate_with_the_lowest_dataset_loss():
    """A huge step overshoots: "best" returns the best μ_t seen, "last" the final iterate."""
    envs = ENVS
    theta0 = np.full(3, 0.5)
    common = {"iterations": 12, "pairs": 3, "sigma": 0.2, "learning_rate": 3.0}
    best = train_es(quadratic_costs, envs, theta0, seed=1, config=ESConfig(**common))
    last = train_es(quadratic_costs, envs, theta0, seed=1, config=ESConfig(**common, select="last"))
    history = best.loss_history
    assert np.array_equal(history, last.loss_history)  # same run, only the output differs
    assert best.final_loss == history.min()
    assert best.selected == max(np.flatnonzero(history == history.min()))
    expected = quadratic_costs(best.mean[None, :], envs).mean()
    assert expected == pytest.approx(history.min(), abs=1e-15)
    assert last.selected == len(history) - 1
    assert last.final_loss == history[-1]  # last is the final iterate...
    assert quadratic_costs(last.mean[None, :], envs).mean() == pytest.approx(history[-1])
    assert last.final_loss > best.final_loss  # ...which the overshoot made worse
