"""The ``toy`` task: contract, geometry against hand-computed cases, batch = single, speed."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import simulators
from pac_certify import InvalidInputError
from simulators.toy import ToyTask
from simulators.toy import task as toy


def test_registered_and_passes_check_task():
    assert "toy" in [t.name for t in simulators.registered_tasks()]
    for kwargs in ({}, {"hidden": 4}, {"n_beams": 3}):
        task = simulators.make("toy", **kwargs)
        report = simulators.check_task(task)
        assert report.policy_dim == task.policy_dim
        assert simulators.make("toy", **task.config()).config() == task.config()


def test_policy_dimensions():
    assert ToyTask().policy_dim == 7 + 2  # weights for 7 beams and x/W, plus a bias
    assert ToyTask(n_beams=5, hidden=3).policy_dim == 3 * (5 + 2) + 3 + 1


def _env(*discs):
    return {"discs": [list(map(float, d)) for d in discs]}


def test_straight_policy_hits_a_disc_dead_ahead_at_the_predicted_step():
    task = ToyTask()
    theta = np.zeros(task.policy_dim)  # a = softsign(0) = 0: straight ahead
    # disc at (0, 5) with radius 0.3: touched once the robot's centre is within 0.4 of it,
    # i.e. once y >= 4.6; positions after k steps are y_k = 10 k / 12, so step 6 (y: 4.17 → 5.0)
    # collides and 5 steps were completed: cost 1 − 5/12.
    assert task.rollout(theta, _env((0, 5, 0.3))) == pytest.approx(1 - 5 / 12, abs=0)
    # the same disc shifted sideways by more than 0.4 is never touched
    assert task.rollout(theta, _env((0.41, 5, 0.3))) == 0.0
    assert task.rollout(theta, {"discs": []}) == 0.0


def test_steering_into_the_wall_collides_on_the_fourth_step():
    task = ToyTask()
    theta = np.zeros(task.policy_dim)
    theta[-1] = 1e9  # bias: a ≈ 1, x_k ≈ 0.6 k; the wall is touched when x > 2 − 0.1 (k = 4)
    assert task.rollout(theta, {"discs": []}) == 1 - 3 / 12


def test_beam_readings_match_closed_form_distances():
    task = ToyTask()
    x = np.zeros((1, 1))
    y = np.zeros((1, 1))
    cx, cy, cr, valid = toy._disc_arrays([_env((0, 3, 0.5))])
    inputs = task._observe(x, y, cx, cy, cr, valid)
    # centre beam (slope 0) hits the disc at distance 3 − 0.5
    assert inputs[3][0, 0] == pytest.approx(1 - 2.5 / 4)
    # the outermost beams (slope ±2.5) hit the walls x = ±2 at distance 2·√(1 + 2.5²)/2.5
    wall = 2 * math.sqrt(1 + 2.5**2) / 2.5
    assert inputs[0][0, 0] == pytest.approx(1 - wall / 4)
    assert inputs[6][0, 0] == pytest.approx(1 - wall / 4)
    assert inputs[7][0, 0] == 0.0  # x / W


def test_evaluate_equals_rollout_bitwise_on_mixed_batches():
    task = ToyTask(hidden=3)
    rng = np.random.default_rng(3)
    envs = [task.sample_real(np.random.default_rng([0, i])) for i in range(5)]
    envs += [task.sample_generated(np.random.default_rng([1, i]), n_discs=i) for i in range(5)]
    thetas = task.initial_params() + 0.7 * rng.standard_normal((4, task.policy_dim))
    batch = task.evaluate(thetas, envs)
    single = np.array([[task.rollout(p, e) for e in envs] for p in thetas])
    assert np.array_equal(batch, single)
    # reordering the batch (different padding, shapes) does not change any bit
    perm = rng.permutation(len(envs))
    assert np.array_equal(
        task.evaluate(thetas[::-1], [envs[j] for j in perm]), batch[::-1][:, perm]
    )
    assert len(set(batch.ravel().tolist())) > 2  # a non-trivial cost landscape


def test_real_and_generated_distributions_differ_as_documented():
    task = ToyTask()
    real = task.sample_real(np.random.default_rng(0))
    gen = task.sample_generated(np.random.default_rng(0))
    assert len(real["discs"]) == toy.REAL_N_DISCS == 10
    assert len(gen["discs"]) == task.generator_defaults["n_discs"] == 4
    radii = np.array(
        [d[2] for i in range(50) for d in task.sample_real(np.random.default_rng(i))["discs"]]
    )
    assert radii.min() >= 0.15
    assert radii.max() <= 0.4


@pytest.mark.parametrize(
    "kwargs",
    [{"n_discs": -1}, {"n_discs": 2.5}, {"radius_min": 0.5, "radius_max": 0.2}, {"radius_min": 0}],
)
def test_bad_generator_params_are_rejected(kwargs):
    with pytest.raises(InvalidInputError):
        ToyTask().sample_generated(np.random.default_rng(0), **kwargs)


def test_bad_inputs_are_rejected():
    task = ToyTask()
    with pytest.raises(InvalidInputError, match="shape"):
        task.evaluate(np.zeros((2, 3)), [{"discs": []}])
    with pytest.raises(InvalidInputError, match="envs\\[0\\]"):
        task.evaluate(np.zeros((1, task.policy_dim)), [{"obstacles": []}])
    with pytest.raises(InvalidInputError, match="hidden"):
        ToyTask(hidden=-1)


def test_at_least_2000_rollouts_per_second_on_one_core():
    task = ToyTask()
    envs = [task.sample_real(np.random.default_rng([0, i])) for i in range(50)]
    thetas = np.random.default_rng(0).standard_normal((17, task.policy_dim))
    task.evaluate(thetas, envs)  # warm-up
    start = time.perf_counter()
    task.evaluate(thetas, envs)
    rate = thetas.shape[0] * len(envs) / (time.perf_counter() - start)
    assert rate >= 2000, rate
