"""The privileged planner's search (``simulators.drone.planner``) against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("numba")  # the brute force below calls the compiled contact test

from simulators.drone.envs import build_scenes, parse_environment, sample_environment
from simulators.drone.episode import LIBRARY, contact_arrays, primitive_contact
from simulators.drone.planner import MARGINS, inflate, plan_progress, plan_values
from simulators.drone.world import HORIZON

W = LIBRARY.n_waypoints
FULL = HORIZON * W


def _scene(seed, n_obstacles=30):
    spec = sample_environment(np.random.default_rng(seed), n_obstacles)
    return build_scenes([parse_environment(spec)])


def _brute_force(scene, position, step, margin):
    """Max progress over every sequence of the primitives left (k ≥ HORIZON − 2)."""
    boxes, *arrays = contact_arrays()
    cores, boxes = inflate(scene.cores, boxes, margin)
    near = np.empty((len(cores), 8))
    world = np.empty((arrays[2].shape[2], 3))
    centre = np.empty(3)
    ends = LIBRARY.end_offsets

    def contact(pos, prim):
        return primitive_contact(*pos, prim, 0, len(cores), cores, boxes, *arrays, near, world,
                                 centre)  # fmt: skip

    firsts = np.empty(25, np.int64)
    for first in range(25):
        best = -1
        for rest in itertools.product(range(25), repeat=HORIZON - step - 1):
            pos, progress = np.array(position, float), None
            for k, prim in enumerate((first, *rest)):
                hit = contact(pos, prim)
                if hit >= 0:
                    progress = (step + k) * W + hit
                    break
                pos = pos + ends[prim]
            best = max(best, FULL if progress is None else progress)
            if best == FULL:
                break
        firsts[first] = best
    return firsts


@pytest.mark.parametrize("margin", [0.0, 0.6])
def test_search_finds_the_best_sequence(margin):
    rng = np.random.default_rng(7)
    checked = 0
    for seed in range(6):
        scene = _scene(seed)
        # states two primitives before the horizon, spread over the tunnel
        for _ in range(3):
            step = HORIZON - 2
            position = np.array([rng.uniform(-4, 4), 1.17 * step, rng.uniform(0.6, 3.4)])
            got, _ = plan_progress(scene, np.zeros(1), position[None], np.array([step]),
                                   margin=margin)  # fmt: skip
            expected = _brute_force(scene, position, step, margin)
            assert np.array_equal(got[0], expected), (seed, position)
            checked += int((expected < FULL).sum())
    assert checked > 0  # some first primitives do not get through: the test has teeth


def test_values_rank_by_margin_then_progress():
    scene = _scene(3)
    env, pos, step = (
        np.zeros(4),
        np.array([[0, 0, 2.0], [1, 3.5, 2], [-2, 5.8, 1], [2, 8, 3]]),
        (np.array([0, 3, 5, 7])),
    )
    values = plan_values(scene, env, pos, step)
    progress0, _ = plan_progress(scene, env, pos, step)
    through = np.zeros_like(values)
    for margin in MARGINS:
        progress, _ = plan_progress(scene, env, pos, step, margin=margin)
        assert (progress <= progress0).all()  # a wider berth never gets farther
        through += progress == FULL
    assert np.array_equal(values, through * (FULL + 1) + progress0)
    assert len(np.unique(values)) > 1


def test_budget_gives_lower_bounds():
    scene = _scene(11)
    env, pos, step = np.zeros(2), np.array([[0, 0, 2.0], [1.0, 2.3, 2.5]]), np.array([0, 2])
    full, checks = plan_progress(scene, env, pos, step, margin=0.8)
    cut, cut_checks = plan_progress(scene, env, pos, step, margin=0.8, budget=30)
    assert cut_checks < checks
    assert (cut <= full).all()
