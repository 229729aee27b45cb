"""The grasp task in PyBullet: scripted grasps, the camera, determinism, the Task contract, ES."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

import simulators
from pac_certify.errors import InvalidInputError
from simulators.grasp import GraspTask, export_mugs, shapes
from simulators.grasp.policy import LATENT_DIM, decode_grasp, extract_features
from simulators.grasp.scene import Grasp, GraspScene
from simulators.grasp.shapes import FINGER_TIP_BELOW_TARGET


@pytest.fixture(scope="module")
def scene():
    s = GraspScene()
    yield s
    s.close()


@pytest.fixture(scope="module")
def task():
    t = GraspTask()
    yield t
    t.close()


TYPICAL = shapes.hollow_cylinder(0.015, 0.03, 0.065)  # a 6 cm wide, 6.5 cm tall tube


def _scripted(scene, dx: float, dy: float, depth: float = 0.015, yaw: float = 0.3):
    """Top-down grasp of TYPICAL at (0.5, 0): fingertips ``depth`` below the top."""
    scene.reset_arm()
    scene.place_object("typical", TYPICAL, 0.5, 0.0, 0.2)
    height = TYPICAL.top_height - depth + FINGER_TIP_BELOW_TARGET
    return scene.execute(Grasp(0.5 + dx, dy, height, yaw))


def test_scripted_grasp_lifts_a_typical_cylinder(scene):
    for yaw in (0.0, 0.8, -1.2):
        outcome = _scripted(scene, 0.0, 0.0, yaw=yaw)
        assert outcome.success
        # lifted by ~10 cm (the object's lowest point follows the hand)
        assert 0.07 < outcome.object_bottom < 0.12
        assert outcome.touching


@pytest.mark.parametrize(("dx", "dy"), [(0.1, 0.0), (0.0, -0.1), (-0.0707, 0.0707)])
def test_scripted_grasp_aimed_10_cm_off_fails(scene, dx, dy):
    outcome = _scripted(scene, dx, dy)
    assert not outcome.success
    assert outcome.object_bottom < 0.01  # the object never left the table
    assert not outcome.touching


def test_grasp_above_the_object_fails(scene):
    assert not _scripted(scene, 0.0, 0.0, depth=-0.01).success  # fingertips 1 cm above the top


def test_depth_image_locates_the_object(scene):
    """Back-projected rim centre and top height match the object's true pose (sub-pixel)."""
    cam = scene.camera
    assert cam.crop_fraction == pytest.approx(0.256 / 1.4)  # crop of the 90° image from 0.7 m
    rng = np.random.default_rng(3)
    for _ in range(4):
        x, y = rng.uniform(0.45, 0.55), rng.uniform(-0.05, 0.05)
        scene.place_object("typical", TYPICAL, x, y, 0.0)
        image = cam.normalise(scene.render_depth())
        assert image.shape == (128, 128)
        assert image.min() >= 0.0
        assert image.max() <= 1.0
        f = extract_features(image, cam)
        assert f.found
        assert math.dist(f.rim_center, (x, y)) < 5e-4  # pixels are 2 mm on the table
        assert f.top_height == pytest.approx(TYPICAL.top_height, abs=2e-3)
        # the silhouette centroid is pushed away from the optical axis by perspective
        assert math.dist(f.silhouette_center, (x, y)) > math.dist(f.rim_center, (x, y))
    scene.remove_object()
    empty = extract_features(cam.normalise(scene.render_depth()), cam)
    assert not empty.found


def test_mug_handle_is_seen(scene):
    """The handle offset points to the handle; closing across it avoids the handle."""
    g = shapes.mug(5)
    yaw = 1.0
    scene.place_object("mug5", g, 0.5, 0.0, yaw)
    f = extract_features(scene.camera.normalise(scene.render_depth()), scene.camera)
    angle = math.atan2(f.handle_offset[1], f.handle_offset[0])
    assert abs((angle - yaw + math.pi) % (2 * math.pi) - math.pi) < 0.15
    z = np.zeros(LATENT_DIM)
    z[7] = 1.0  # yaw base: across the handle offset
    cmd = decode_grasp(f, z)
    assert abs(math.cos(cmd.yaw - yaw)) < 0.15  # closing direction ⟂ handle


def test_costs_are_binary_and_z_matters(task):
    envs = [task.sample_generated(np.random.default_rng([5, i])) for i in range(6)]
    envs += [task.sample_real(np.random.default_rng([6, i])) for i in range(6)]
    good = np.zeros(LATENT_DIM)
    good[0], good[4] = 1.0, 1.0  # rim centre, fingertips 1 cm below the top
    bad = np.zeros(LATENT_DIM)
    bad[4] = -2.0  # fingertips 2 cm above the top
    for z in (task.initial_params(), good, bad):
        costs = [task.rollout(z, env) for env in envs]
        assert set(costs) <= {0.0, 1.0}
    assert sum(task.rollout(good, e) for e in envs) <= 1
    assert sum(task.rollout(bad, e) for e in envs) == len(envs)


def test_check_task_passes_via_the_registry():
    t = simulators.make("grasp")
    try:
        report = simulators.check_task(t)
    finally:
        t.close()
    assert report.name == "grasp"
    assert report.policy_dim == LATENT_DIM
    info = simulators.task_info("grasp")
    assert info.extra == "sim"


_PROBE = """
import json, sys
import numpy as np
from simulators.grasp import GraspTask
cases = json.loads(sys.argv[1])
task = GraspTask()
out = []
for z, env in cases:
    rec = task.run_episode(np.array(z), env)
    out.append([rec.cost, rec.outcome.object_bottom, rec.outcome.slip_speed])
print(json.dumps(out))
"""


def test_rollouts_are_deterministic_across_history_and_processes(task):
    rng = np.random.default_rng(11)
    envs = [task.sample_generated(np.random.default_rng([7, i])) for i in range(3)]
    envs += [task.sample_real(np.random.default_rng([8, i])) for i in range(3)]
    cases = [(list(0.5 * rng.standard_normal(LATENT_DIM)), env) for env in envs]
    # in this process, after other rollouts, in reverse order
    here = {}
    for z, env in reversed(cases):
        task.rollout(np.ones(LATENT_DIM) * 0.3, envs[0])  # unrelated history in between
        rec = task.run_episode(np.array(z), env)
        here[json.dumps(env, sort_keys=True)] = [
            rec.cost,
            rec.outcome.object_bottom,
            rec.outcome.slip_speed,
        ]
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(cases)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    fresh = json.loads(proc.stdout.strip().splitlines()[-1])
    for (_, env), values in zip(cases, fresh, strict=True):
        assert here[json.dumps(env, sort_keys=True)] == values  # bit for bit (floats via JSON)


def test_user_meshes_as_the_real_set(tmp_path):
    export_mugs(tmp_path / "mine", 2)
    t = GraspTask(real="meshes", mesh_folder=str(tmp_path / "mine"), cache_dir=str(tmp_path))
    try:
        env = t.sample_real(np.random.default_rng(0))
        assert env["object"]["kind"] == "mesh"
        json.dumps(env)
        z = np.zeros(LATENT_DIM)
        z[0], z[4] = 1.0, 1.0
        assert t.rollout(z, env) in (0.0, 1.0)
        assert t.rollout(z, env) == t.rollout(z, json.loads(json.dumps(env)))
    finally:
        t.close()
    with pytest.raises(InvalidInputError, match="mesh_folder"):
        GraspTask(real="meshes")


def test_bad_specs_and_params_are_rejected(task):
    env = task.sample_generated(np.random.default_rng(0))
    with pytest.raises(InvalidInputError, match="params"):
        task.rollout(np.zeros(3), env)
    with pytest.raises(InvalidInputError, match=r"pose\.x"):
        task.rollout(np.zeros(LATENT_DIM), {**env, "pose": {"x": "a", "y": 0, "yaw": 0}})
    with pytest.raises(InvalidInputError, match=r"object\.kind"):
        task.rollout(np.zeros(LATENT_DIM), {**env, "object": {"kind": "teapot"}})
    with pytest.raises(InvalidInputError, match="unknown generator parameter"):
        task.sample_generated(np.random.default_rng(0), n_obstacles=3)


# ----------------------------------------------------------------------------- a tiny NES


def _antithetic_nes(task, envs, *, iterations, pairs, sigma, lr, seed):
    """Plain antithetic NES on the latent mean (Wierstra et al. 2014), seeded; returns μ."""
    rng = np.random.default_rng(seed)
    mu = task.initial_params()
    for _ in range(iterations):
        eps = rng.standard_normal((pairs, mu.size))
        diff = [
            np.mean([task.rollout(mu + sigma * e, env) for env in envs])
            - np.mean([task.rollout(mu - sigma * e, env) for env in envs])
            for e in eps
        ]
        grad = (np.asarray(diff)[:, None] * eps).mean(axis=0) / (2.0 * sigma)
        mu = mu - lr * grad
    return mu


def test_a_prior_trained_by_es_beats_the_initial_policy(task):
    train = [task.sample_generated(np.random.default_rng([10, i])) for i in range(8)]
    held_out = [task.sample_generated(np.random.default_rng([11, i])) for i in range(24)]
    mu = _antithetic_nes(task, train, iterations=8, pairs=4, sigma=0.5, lr=1.0, seed=0)
    initial = np.mean([task.rollout(task.initial_params(), e) for e in held_out])
    trained = np.mean([task.rollout(mu, e) for e in held_out])
    assert initial >= 0.25  # the untrained decoder touches the top: often too shallow
    assert trained <= initial - 0.25


def test_report_picture_and_pixel_projection(task):
    from simulators.grasp.plot import grasp_figure, project_to_pixels

    cam = task.camera
    depth = np.full((cam.resolution, cam.resolution), cam.height - 0.05)  # a plane 5 cm high
    pts = cam.points(depth)
    for i, j in ((0, 0), (17, 99), (127, 64)):
        col, row = project_to_pixels(cam, *pts[i, j])
        assert (row, col) == pytest.approx((i, j), abs=1e-9)
    fig = grasp_figure(task, mugs=(0, 1), n_cylinders=1)
    assert len(fig.axes) == 3 + 2  # three meshes, the depth image, the text panel
    image_axes = fig.axes[3]
    assert image_axes.images[0].get_array().shape == (cam.resolution, cam.resolution)
    assert len(image_axes.lines) >= 3  # two fingers and the closing line


def _rollout_in_a_worker(task, z, env):
    """Runs in a spawned worker: the task arrived pickled, without a PyBullet client."""
    try:
        return task._scene is None, task.rollout(z, env), task.config()
    finally:
        task.close()


def test_task_ships_to_a_worker_process_without_its_client(task):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    env = task.sample_real(np.random.default_rng(4))
    z = np.zeros(LATENT_DIM)
    z[0], z[4] = 1.0, 1.0
    expected = task.rollout(z, env)  # the parent's client exists now; it must not travel
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        fresh, cost, config = pool.submit(_rollout_in_a_worker, task, z, env).result()
    assert fresh  # a fresh client is made on first use in the worker
    assert cost == expected
    assert config == task.config()


def test_presets_use_schema_keys_and_the_requested_sizes(task):
    from pac_certify.config import resolve_config

    presets = task.presets()
    assert set(presets) == {"smoke", "laptop", "paper"}
    for name in presets:  # every key is in the pipeline's schema, every value valid
        config = resolve_config({"task": "grasp", "preset": name}, presets=presets)
        assert config.get("prior.policy") == "gaussian", name
        total = config.get("certify.delta") + config.get("certify.delta_prime")
        assert total == pytest.approx(0.05 if name == "smoke" else 0.01), name
    assert presets["laptop"]["prior"]["m"] == 10
    assert presets["laptop"]["real"]["n_envs"] == 200
    assert (presets["paper"]["prior"]["m"], presets["paper"]["prior"]["l"]) == (50, 50)
    assert presets["paper"]["real"]["n_envs"] == 500
    smoke = presets["smoke"]
    es_rollouts = (
        smoke["prior"]["m"]
        * smoke["es"]["iterations"]
        * 2
        * smoke["es"]["pairs"]
        * smoke["prior"]["l"]
    )
    assert es_rollouts <= 500  # ≤ 25 s of ES at the planning rate of 20 rollouts/s/core
    presets["smoke"]["prior"]["m"] = 99  # a copy: the task's presets are not changed
    assert task.presets()["smoke"]["prior"]["m"] == 3


def test_missing_pybullet_names_the_sim_extra():
    code = (
        "import sys; sys.modules['pybullet'] = None\n"
        "import simulators\n"
        "try:\n"
        "    simulators.make('grasp')\n"
        "except simulators.MissingDependencyError as exc:\n"
        "    print(exc)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "pac-certify[sim]" in proc.stdout
    assert "pybullet" in proc.stdout
