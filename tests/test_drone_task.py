"""The drone task: plugin contract, cost definition on constructed scenes, sampling, presets."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import simulators
from pac_certify import InvalidInputError
from pac_certify.config import DEFAULTS
from simulators.drone import DroneTask
from simulators.drone.episode import LIBRARY
from simulators.drone.plot import plot_rollout
from simulators.drone.policy import F2B, N_PARAMS
from simulators.drone.trace import rollout_trace
from simulators.drone.world import START

BACKENDS = ("analytic", "pybullet")
K, W = 12, 20  # primitives per episode, waypoints executed per primitive
#: the body's half extents (a cylinder r 0.3 m × 0.1 m, level): sideways and vertically
BODY_HALF_XY, BODY_HALF_Z = 0.3, 0.05
#: how far the tilted body and Bullet's contact margin may move a contact (m)
SLACK = 0.04


@pytest.fixture(scope="module")
def tasks():
    made = {b: simulators.make("drone", backend=b) for b in BACKENDS}
    yield made
    for task in made.values():
        task.close()


def _constant_policy(primitive: int) -> np.ndarray:
    """θ whose score picks ``primitive`` whatever the depth (±10 → 1000·tanh(±10) ≈ ±1000,
    more than the filter's ≤ 999): the score index k with |k // 5 − 4| + 5·(k % 5) = primitive."""
    (k,) = [k for k in range(25) if abs(k // 5 - 4) + 5 * (k % 5) == primitive]
    params = np.zeros(N_PARAMS)
    params[F2B : F2B + 25] = -10.0
    params[F2B + k] = 10.0
    return params


def _primitive(dx: float, dz: float) -> int:
    """The original's numbering: dx outer, dz inner, both over linspace(−1, 1, 5)."""
    offsets = [-1.0, -0.5, 0.0, 0.5, 1.0]
    return offsets.index(dx) * 5 + offsets.index(dz)


EMPTY = {"radii": [], "centres": [], "quaternions": []}
#: a vertical post of radius 0.1 m straight ahead at y = 8
POST_AHEAD = {"radii": [0.1], "centres": [[0.0, 8.0, 0.0]], "quaternions": [[0, 0, 0, 1.0]]}


@pytest.mark.parametrize("backend", BACKENDS)
def test_check_task(tasks, backend):
    report = simulators.check_task(tasks[backend], n_envs=4)
    assert report.policy_dim == 13943
    assert len(report.checks) == 9  # incl. cost_grid, fingerprint and warm_start


def test_registered_and_rebuilt_from_config(tasks):
    names = [info.name for info in simulators.registered_tasks()]
    assert "drone" in names
    task = tasks["analytic"]
    config = task.config()
    assert json.loads(json.dumps(config)) == config
    again = simulators.make("drone", **config)
    envs = [task.sample_real(np.random.default_rng([4, i])) for i in range(5)]
    theta = task.initial_params()
    assert np.array_equal(again.evaluate(theta[None], envs), task.evaluate(theta[None], envs))
    with pytest.warns(FutureWarning, match="drone_paper"):
        alias = simulators.make("drone_paper")
    assert alias.config() == DroneTask().config()


# where the drone first touches, written out from the tunnel's geometry: (axis, sign, surface)
CASES = [
    # always right (dx = +1): the right wall's inner face x = 4.9
    (EMPTY, 1.0, 0.0, (0, +1, 4.9 - BODY_HALF_XY)),
    # always left: the left wall x = −4.9
    (EMPTY, -1.0, 0.0, (0, -1, -4.9 + BODY_HALF_XY)),
    # always up (dz = +1): the ceiling's underside z = 4.0
    (EMPTY, 0.0, 1.0, (2, +1, 4.0 - BODY_HALF_Z)),
    # always down: the floor z = 0
    (EMPTY, 0.0, -1.0, (2, -1, 0.0 + BODY_HALF_Z)),
    # straight on into the post: its surface y = 8 − 0.1
    (POST_AHEAD, 0.0, 0.0, (1, +1, 8.0 - 0.1 - BODY_HALF_XY)),
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("env", "dx", "dz", "contact"), CASES)
def test_cost_definition_on_constructed_scenes(tasks, backend, env, dx, dz, contact):
    params = _constant_policy(_primitive(dx, dz))
    trace = rollout_trace(tasks["analytic"], params, env)  # the path (the costs: both)
    assert set(trace.primitives) == {_primitive(dx, dz)}
    # the path is the library's primitive repeated from the start (0, 0, 2)
    step = LIBRARY.end_offsets[_primitive(dx, dz)]
    path = np.concatenate(
        [np.array(START) + k * step + LIBRARY.waypoints[_primitive(dx, dz)] for k in range(K)]
    )
    np.testing.assert_allclose(trace.waypoints, path[: len(trace.waypoints)], atol=1e-12)
    # the first contact: the first waypoint whose body reaches the surface (within SLACK)
    axis, sign, reach = contact
    ahead = sign * (path[:, axis] - reach)
    assert ahead[len(trace.waypoints) - 1] >= -SLACK
    assert (ahead[: len(trace.waypoints) - 1] <= SLACK).all()
    first = len(trace.waypoints) - 1
    assert trace.collision_step == first // W
    assert trace.collision_waypoint == first % W
    want = {"primitives": 1.0 - (first // W) / K, "waypoints": 1.0 - first / (K * W - 1)}
    for cost, value in want.items():
        task = DroneTask(backend=backend, cost=cost)
        assert task.rollout(params, env) == pytest.approx(value, abs=1e-15)
        task.close()


def test_a_completed_episode_costs_zero():
    task = DroneTask()
    straight = _primitive(0.0, 0.0)
    trace = rollout_trace(task, _constant_policy(straight), EMPTY)
    assert trace.cost == 0.0
    assert trace.collision_point is None
    assert trace.primitives == (straight,) * K
    np.testing.assert_allclose(
        trace.positions[-1], np.array(START) + K * LIBRARY.end_offsets[straight], atol=1e-12
    )


def _assert_on_grid(costs, grid):
    nearest = np.abs(costs[..., None] - np.asarray(grid)).min(axis=-1)
    assert (nearest <= 1e-12).all()
    assert ((costs >= 0) & (costs <= 1)).all()


def test_costs_are_in_the_unit_interval_and_on_the_grid(tasks):
    task = tasks["analytic"]
    rng = np.random.default_rng(0)
    theta = task.initial_params()
    params = theta + 0.01 * rng.standard_normal((6, theta.size))
    envs = [
        task.sample_generated(np.random.default_rng([5, i]), n_obstacles=n)
        for i, n in enumerate([3, 5, 10, 23, 30, 40] * 5)
    ]
    costs = task.evaluate(params, envs)
    assert costs.shape == (6, 30)
    _assert_on_grid(costs, task.cost_grid)
    assert len(np.unique(costs)) > 3
    fine_task = DroneTask(cost="waypoints")
    fine = fine_task.evaluate(params, envs)
    _assert_on_grid(fine, fine_task.cost_grid)
    # the finer cost credits the waypoints flown inside the colliding primitive
    assert (fine <= costs + 1e-12).all()
    assert (fine >= costs - 1.0 / K - 1e-12).all()


def test_deterministic_and_json_invariant(tasks):
    task = tasks["analytic"]
    envs = [task.sample_real(np.random.default_rng([6, i])) for i in range(8)]
    again = [json.loads(json.dumps(e)) for e in envs]
    theta = task.initial_params()
    params = np.stack([theta, theta + 0.01])
    assert np.array_equal(task.evaluate(params, envs), task.evaluate(params, again))
    assert np.array_equal(task.evaluate(params, envs)[1], task.rollout_batch(params[1], envs))


def test_parse_cache_keys_are_the_parsed_numbers():
    """One cache entry per distinct float64 input: a spec and its JSON round trip (or ints for
    floats) share one; a sign of zero or a last bit makes another."""
    task = DroneTask()
    env = task.sample_real(np.random.default_rng(3))
    assert task.parse(json.loads(json.dumps(env))) is task.parse(env)
    whole = {**env, "centres": [[round(x), round(y), 0] for x, y, _ in env["centres"]]}
    assert task.parse(whole) is task.parse(
        {**whole, "centres": [[float(v) for v in c] for c in whole["centres"]]}
    )
    signed = {**env, "centres": [[x, y, -0.0] for x, y, _ in env["centres"]]}
    bumped = {**env, "radii": [np.nextafter(env["radii"][0], 1.0), *env["radii"][1:]]}
    for other in (signed, bumped):
        assert task.parse(other) is not task.parse(env)
    assert len(task._parsed) == 4


def test_packed_scenes_are_cached_per_environment_list(monkeypatch):
    """``run`` packs an environment list once (the same costs from the cached scene), keyed on
    the parsed numbers; another list gets another scene; the cache stays within its bounds."""
    from simulators.drone import task as task_module

    task = DroneTask()
    envs = [task.sample_real(np.random.default_rng([8, i])) for i in range(6)]
    params = np.stack([task.initial_params(), task.initial_params() + 0.02])
    first = task.evaluate(params, envs)
    (scene,) = task._scenes.values()
    assert np.array_equal(task.evaluate(params, [json.loads(json.dumps(e)) for e in envs]), first)
    assert len(task._scenes) == 1
    assert next(iter(task._scenes.values())) is scene  # the same scene, used again
    fresh = DroneTask().evaluate(params, envs)  # packed anew by another task
    assert first.tobytes() == fresh.tobytes()
    reordered = envs[::-1]
    assert np.array_equal(task.evaluate(params, reordered), first[:, ::-1])
    assert len(task._scenes) == 2
    assert {s.n_envs for s in task._scenes.values()} == {6}
    assert task._scene(reordered, [task_module._cache_key(e) for e in reordered]) is not scene
    monkeypatch.setattr(task_module, "_SCENE_CACHE_SIZE", 3)
    monkeypatch.setattr(task_module, "_SCENE_CACHE_ENVS", 10)
    for k in range(1, 6):
        task.evaluate(params[:1], envs[:k])
        assert len(task._scenes) <= 3
        assert sum(s.n_envs for s in task._scenes.values()) <= 10
    assert [s.n_envs for s in task._scenes.values()] == [4, 5]  # the latest within 10
    task.evaluate(params[:1], envs * 2)  # 12 > 10 environments: packed, not kept
    assert [s.n_envs for s in task._scenes.values()] == [4, 5]


def test_real_and_generated_obstacle_counts(tasks):
    task = tasks["analytic"]
    assert len(task.sample_real(np.random.default_rng(0))["radii"]) == 23 - 3
    assert len(task.sample_generated(np.random.default_rng(0))["radii"]) == 30 - 3
    assert task.sample_generated(np.random.default_rng(0), n_obstacles=3) == EMPTY


def test_bad_input_is_rejected_with_the_argument_named():
    task = DroneTask()
    with pytest.raises(InvalidInputError, match="backend"):
        DroneTask(backend="mujoco")
    with pytest.raises(InvalidInputError, match="cost"):
        DroneTask(cost="time")
    with pytest.raises(InvalidInputError, match="real_n_obstacles"):
        DroneTask(real_n_obstacles=2)
    with pytest.raises(InvalidInputError, match="n_radius"):
        task.sample_generated(np.random.default_rng(0), n_radius=3)
    with pytest.raises(InvalidInputError, match="n_obstacles"):
        task.sample_generated(np.random.default_rng(0), n_obstacles=2.5)
    with pytest.raises(InvalidInputError, match="n_obstacles"):
        task.sample_generated(np.random.default_rng(0), n_obstacles=2)
    theta = task.initial_params()
    with pytest.raises(InvalidInputError, match="missing"):
        task.rollout(theta, {"radii": [], "centres": []})
    with pytest.raises(InvalidInputError, match="radii"):
        task.rollout(theta, {**POST_AHEAD, "radii": [-0.1]})
    with pytest.raises(InvalidInputError, match="centres"):
        task.rollout(theta, {**POST_AHEAD, "centres": [[0.0, 1.0]]})
    with pytest.raises(InvalidInputError, match="finite"):
        task.rollout(theta, {**POST_AHEAD, "radii": [float("nan")]})
    with pytest.raises(InvalidInputError, match="equal lengths"):
        task.rollout(theta, {**POST_AHEAD, "radii": [0.1, 0.2]})
    with pytest.raises(InvalidInputError, match="zero quaternion"):
        task.rollout(theta, {**POST_AHEAD, "quaternions": [[0, 0, 0, 0.0]]})
    with pytest.raises(InvalidInputError, match="params"):
        task.rollout(theta[:-1], EMPTY)
    with pytest.raises(InvalidInputError, match="drone_radius"):
        DroneTask(backend="pybullet", drone_radius=0.1)


@pytest.mark.parametrize(
    ("policy_of", "env_of", "match"),
    [
        ([0], [1], r"env_of must index envs \(0 ≤ env_of < 1\)"),  # the kernel segfaulted
        ([0], [-1], "env_of must index envs"),
        ([1], [0], "policy_of must index params_batch"),
        ([0.0], [0], "policy_of must be a 1-D array of integer indices"),
        ([[0]], [0], "policy_of must be a 1-D array"),
        ([0, 0], [0], "equally long"),
    ],
)
def test_rollout_indices_are_checked_before_the_kernel(policy_of, env_of, match):
    task = DroneTask()
    theta = np.atleast_2d(task.initial_params())
    with pytest.raises(InvalidInputError, match=match):
        task.run(theta, np.asarray(policy_of), np.asarray(env_of), [EMPTY])
    out = task.run(theta, np.array([0]), np.array([0]), [EMPTY])  # the valid call still runs
    assert out["step"].shape == (1,)


def _evaluate_in_a_worker(task, theta, envs):
    try:
        return task.evaluate(np.atleast_2d(theta), envs)
    finally:
        task.close()


def test_pybullet_task_ships_to_a_worker_process(tasks):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    task = tasks["pybullet"]
    envs = [task.sample_real(np.random.default_rng([8, i])) for i in range(3)]
    theta = task.initial_params()
    before = task.evaluate(theta[None], envs)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        after = pool.submit(_evaluate_in_a_worker, task, theta, envs).result()
    assert np.array_equal(after, before)


def test_costs_do_not_depend_on_the_number_of_workers(tasks):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    task = tasks["analytic"]
    envs = [task.sample_real(np.random.default_rng([9, i])) for i in range(12)]
    params = np.stack([task.initial_params(), task.warm_start({"n_obstacles": 30}).params])
    serial = task.evaluate(params, envs)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=context) as pool:
        parts = [pool.submit(_evaluate_in_a_worker, task, params, envs[k::3]) for k in range(3)]
        chunks = [part.result() for part in parts]
    spread = np.empty_like(serial)
    for k, chunk in enumerate(chunks):
        spread[:, k::3] = chunk
    assert np.array_equal(spread, serial)


def test_missing_pybullet_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pybullet", None)  # makes `import pybullet` fail
    with pytest.raises(simulators.MissingDependencyError, match=r"pac-certify\[sim\]"):
        DroneTask(backend="pybullet")
    with pytest.raises(simulators.MissingDependencyError, match=r"pac-certify\[sim\]"):
        simulators.make("drone", backend="pybullet")
    DroneTask()  # the analytic backend does not need it


def test_rollout_picture(tasks):
    task = tasks["analytic"]
    env = task.sample_real(np.random.default_rng(3))
    params = _constant_policy(_primitive(0.0, 0.0))
    trace = rollout_trace(task, params, env)
    assert trace.cost == task.rollout(params, env)
    assert trace.first_depth.shape == (50, 50)
    steps = np.diff(np.vstack([trace.positions[:1], trace.waypoints]), axis=0)
    assert (steps[:, 1] > 0).all()  # flying straight: only forward
    np.testing.assert_allclose(steps[:, [0, 2]], 0.0, atol=1e-12)
    fig = plot_rollout(task, params, env, trace=trace)
    assert len(fig.axes) == 3  # top view, depth image, colour bar
    top = fig.axes[0]
    assert len(top.patches) > 0
    assert len(top.lines) >= 3


def test_presets_use_the_schema_and_valid_task_arguments():
    task = DroneTask()
    presets = task.presets()
    assert {"demo", "smoke", "laptop", "paper"} <= set(presets)
    for name, preset in presets.items():
        assert set(preset) <= set(DEFAULTS), name
        for table, value in preset.items():
            if table not in ("task_params", "generator"):
                assert set(value) <= set(DEFAULTS[table]), (name, table)
        DroneTask(**preset.get("task_params", {}))
        assert set(preset.get("generator", {})) <= set(task.generator_defaults)
        assert set(preset.get("sweep", {}).get("generator", {})) <= set(task.generator_defaults)
    paper = presets["paper"]
    assert paper["prior"]["m"] == 50
    assert paper["prior"]["l"] == 50
    assert paper["sweep"]["n_envs"] == [980, 1480, 4480]
    # Table I is the paper's N_O = 30 (§V-A): one generator setting, three N
    assert paper["generator"]["n_obstacles"] == 30
    assert paper["sweep"]["generator"] == {}
    assert presets["laptop"]["sweep"]["generator"]["n_obstacles"] == [10, 15, 20, 23, 25, 30]
    assert len(presets["laptop"]["sweep"]["n_envs"]) >= 2


def test_importing_the_task_imports_neither_pybullet_nor_matplotlib():
    import subprocess

    code = (
        "import sys, numpy as np, simulators\n"
        "t = simulators.make('drone')\n"
        "t.rollout(t.initial_params(), t.sample_real(np.random.default_rng(0)))\n"
        "print('pybullet' in sys.modules, 'matplotlib' in sys.modules)\n"
    )
    from conftest import REPO, _env

    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=_env(), cwd=REPO
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]
