"""The grasp task in PyBullet: the honest episode, the camera, the network, determinism, ES."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

import simulators
from pac_certify.errors import InvalidInputError
from simulators.grasp import GraspTask, export_mugs, mugs, shapes
from simulators.grasp import scene as scene_module
from simulators.grasp.network import LATENT_DIM, WEIGHTS_FILE, GraspNetwork
from simulators.grasp.planner import planner_grasp, planner_latent
from simulators.grasp.policy import observe
from simulators.grasp.presets import ES_SETTINGS
from simulators.grasp.scene import EpisodeSettings, Grasp, GraspScene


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


TYPICAL = shapes.hollow_cylinder(0.02, 0.03, 0.07)  # a 6 cm wide, 7 cm tall tube


def _pinch(scene, geometry=TYPICAL, *, dx=0.0, depth=0.02, phi=0.4, key="typical"):
    """The planner's rim pinch of a tube standing at (0.5, 0): inner pad 8 mm inside the wall."""
    scene.place_object(key, geometry, 0.5, 0.0, 0.3)
    rho = geometry.info["inner_radius"] - 0.008 + 0.04 + dx
    grasp = Grasp(0.5 + rho * math.cos(phi), rho * math.sin(phi), geometry.top_height - depth, phi)
    return scene.execute(grasp, geometry.top_height)


def test_a_rim_pinch_lifts_and_holds_the_tube_10_cm(scene):
    s = scene.settings
    assert s.lift_height == 0.10
    assert s.hold_time >= 2.0
    assert s.success_height == 0.08
    for phi in (0.0, 1.1, -2.5):
        outcome = _pinch(scene, phi=phi)
        assert outcome.success, outcome
        assert outcome.held
        assert not outcome.on_table
        assert 0.09 < outcome.object_bottom < 0.11  # it followed the hand up by ~10 cm
        # the whole episode was simulated: descent, close, the lift and the 2 s hold
        hold = round(s.hold_time / s.hold_time_step)
        assert outcome.steps > round(s.lift_time / s.time_step) + hold


def test_the_approach_starts_at_rest_3_cm_above_the_slow_descent():
    """The pre-grasp pose: the fast approach covers 3 cm, the slow descent the rest."""
    s = EpisodeSettings(stop_when_decided=False)
    assert s.start_above_descent == 0.03
    scene = GraspScene(settings=s)
    try:
        scene.place_object("typical", TYPICAL, 0.5, 0.0, 0.3)
        scene.phase_steps.clear()
        depth = 0.02
        grasp = Grasp(0.552, 0.0, TYPICAL.top_height - depth, 0.0)  # _pinch's, at phi = 0
        outcome = scene.execute(grasp, TYPICAL.top_height)
        fast = math.ceil(s.start_above_descent / (s.approach_speed * s.time_step) - 1e-9)
        slow = math.ceil((s.approach_margin + depth) / (s.descend_speed * s.time_step) - 1e-9)
        assert not outcome.guarded_stop
        assert scene.phase_steps["approach"] == fast + slow
    finally:
        scene.close()


def test_a_pre_grasp_pose_that_touches_what_the_camera_missed_starts_higher(scene):
    """Told the object is flat (observed top 0), the pre-grasp pose would put a finger inside the
    tube's wall: the hand starts at start_height instead and lands on the rim it did not see."""
    scene.place_object("typical", TYPICAL, 0.5, 0.0, 0.3)
    outcome = scene.execute(Grasp(0.565, 0.0, 0.0, 0.0), observed_top=0.0)  # a finger at r = 2.5 cm
    assert outcome.guarded_stop
    assert outcome.grasp_height == pytest.approx(TYPICAL.top_height, abs=0.01)
    assert not outcome.success


def test_a_grasp_beside_or_above_the_object_fails(scene):
    assert not _pinch(scene, dx=0.1).success  # 10 cm off: closes on nothing
    outcome = _pinch(scene, depth=-0.01)  # fingertips 1 cm above the rim
    assert not outcome.success
    assert outcome.object_bottom < 0.01


def test_a_slipping_object_fails(scene):
    """The same pinch with a nearly frictionless surface: the tube slides out during the lift
    or the hold and ends on the table, or too low."""
    from dataclasses import replace

    slippery = replace(TYPICAL, friction=0.02)
    outcome = _pinch(scene, slippery, key="slippery")
    assert not outcome.success
    assert outcome.object_bottom < 0.08
    # a heavy tube (3 kg) with the normal surface slips too: friction cannot carry it
    heavy = replace(TYPICAL, mass=3.0)
    assert not _pinch(scene, heavy, key="heavy").success


def test_the_gripper_starts_in_free_space_and_descends(scene):
    """Nothing is teleported into contact: the open hand starts above every object the task
    accepts and the guarded descent stops on a rim it lands on."""
    s = scene.settings
    tallest = mugs.mug(int(np.argmax([mugs.mug_params(i).height for i in range(50)])))
    assert tallest.top_height < s.start_height - 0.03
    scene.place_object("tall", tallest, 0.5, 0.0, 0.0)
    # a grasp that puts one finger right on the rim: the descent stops there
    p = mugs.mug_params(tallest.info["index"])
    r = p.rim_radius - p.wall / 2
    outcome = scene.execute(Grasp(0.5 + r + 0.04, 0.0, 0.02, 0.0), tallest.top_height)
    assert outcome.guarded_stop
    assert outcome.grasp_height > tallest.top_height - 0.01


@pytest.fixture(scope="module")
def full_scene():
    """Every step simulated: the speed levers of ``EpisodeSettings`` off."""
    s = GraspScene(
        settings=EpisodeSettings(
            kinematic_free_space=False, stop_when_decided=False, sleep_until_touched=False
        )
    )
    yield s
    s.close()


def test_the_speed_levers_keep_the_outcome_of_every_kind_of_episode(full_scene):
    """With every speed lever on (the optional free-space one too) a success, a miss, a landing
    above the rim and a slip end as in the fully simulated episode; a decided failure stops
    early, a success simulates the whole lift and hold."""
    from dataclasses import replace

    scene = GraspScene(settings=EpisodeSettings(kinematic_free_space=True))
    slippery = replace(TYPICAL, friction=0.02)
    cases = {
        "success": {},
        "miss": {"dx": 0.1},
        "above the rim": {"depth": -0.01},
        "slip": {"geometry": slippery, "key": "slippery"},
    }
    s = scene.settings
    for name, kw in cases.items():
        fast, full = _pinch(scene, **kw), _pinch(full_scene, **kw)
        assert fast.success == full.success == (name == "success"), name
        assert fast.on_table == full.on_table, name
        assert fast.steps < full.steps, name  # the free-space approach is not simulated
        if name == "success":
            assert fast.steps > round(s.lift_time / s.time_step) + round(
                s.hold_time / s.hold_time_step
            )
            assert fast.object_bottom == pytest.approx(full.object_bottom, abs=0.005)
    # a miss is decided once the hand has risen out of reach, during the lift: the hold is not
    # simulated
    miss, full_miss = _pinch(scene, dx=0.1), _pinch(full_scene, dx=0.1)
    assert full_miss.steps - miss.steps > round(s.hold_time / s.hold_time_step)
    scene.close()


def test_free_space_steps_end_out_of_reach_of_the_object(scene):
    """The kinematically followed part of a descent ends with the gripper's lowest point more
    than the clearance above the object's bounding box; the steps after it are simulated."""
    s = scene.settings
    scene.place_object("typical", TYPICAL, 0.5, 0.0, 0.3)
    scene.robot.start(0.5, 0.0, s.start_height, 0.0)
    from simulators.grasp.scene import pb

    pb.performCollisionDetection(physicsClientId=scene.client)
    below_tip = scene.robot.tip_height() - scene._gripper_bottom()
    n = 100
    z_from, z_to = s.start_height, 0.0
    free = scene._free_steps(z_from, z_to, n)
    assert 0 < free < n
    top = pb.getAABB(scene._object, -1, physicsClientId=scene.client)[1][2]
    end_of_free = z_from - free * (z_from - z_to) / n
    assert end_of_free - below_tip > top + s.free_space_clearance
    after = z_from - (free + 1) * (z_from - z_to) / n  # one more step could be within reach
    assert after - below_tip <= top + s.free_space_clearance + 1e-9


def test_failure_is_certain_only_out_of_the_grippers_reach(scene):
    """An object standing on the table is a certain failure with the hand parked 1 m up, not
    with the hand just above it (it could still be grasped), nor when it is held aloft."""
    scene.place_object("typical", TYPICAL, 0.5, 0.0, 0.3)
    assert scene._failure_certain()  # place_object parks the hand
    scene.robot.start(0.5, 0.0, TYPICAL.top_height + 0.03, 0.0)
    from simulators.grasp.scene import pb

    pb.performCollisionDetection(physicsClientId=scene.client)
    assert not scene._failure_certain()
    held = _pinch(scene)
    assert held.success
    assert not scene._failure_certain()


def test_depth_image_sees_the_object_and_not_the_gripper(scene):
    cam = scene.camera
    assert cam.crop_fraction == pytest.approx(0.256 / 1.4)  # crop of the 90° image from 0.7 m
    scene.place_object("typical", TYPICAL, 0.5, 0.0, 0.0)
    scene.robot.start(0.5, 0.0, 0.1, 0.0)  # the hand right in the view: invisible
    image = cam.normalise(scene.render_depth())
    assert image.shape == (128, 128)
    heights = cam.height - cam.denormalise(image)
    assert heights.max() == pytest.approx(TYPICAL.top_height, abs=2e-3)
    scene.remove_object()
    heights = cam.height - cam.denormalise(cam.normalise(scene.render_depth()))
    assert np.abs(heights).max() < 1e-3  # only the table


def test_the_network_is_the_shipped_file_and_its_hash_is_the_task_fingerprint(task):
    import hashlib

    net = GraspNetwork.load()
    assert net.sha256 == hashlib.sha256(WEIGHTS_FILE.read_bytes()).hexdigest()
    assert task.fingerprint() == {"grasp_network_sha256": net.sha256}
    assert WEIGHTS_FILE.stat().st_size < 500_000  # a small data file
    # never unpickled: a file with an object array is refused
    with pytest.raises(InvalidInputError, match=r"not an npz|not a"):
        GraspNetwork.from_bytes(b"PK\x03\x04junk")


def test_the_policy_depends_on_the_image_and_on_z(task):
    envs = [task.sample_generated(np.random.default_rng([5, i])) for i in range(2)]
    scene = task._scene_()
    grasps = []
    for env in envs:
        scene.place_object(json.dumps(env["object"]), task.geometry(env["object"]), 0.5, 0.0, 0.0)
        obs = observe(task.camera.normalise(scene.render_depth()), task.camera, task.network)
        out = task.network.decode(obs.encoding, np.eye(LATENT_DIM)[:3])
        grasps.append(out)
        assert obs.top == pytest.approx(env["object"]["height"], abs=2e-3)
    assert not np.allclose(grasps[0], grasps[1])  # another object, other grasps
    assert not np.allclose(grasps[0][0], grasps[0][1])  # another z, another grasp


def test_check_task_passes_via_the_registry():
    t = simulators.make("grasp")
    try:
        report = simulators.check_task(t, n_envs=2)
    finally:
        t.close()
    assert report.name == "grasp"
    assert report.policy_dim == LATENT_DIM


_PROBE = """
import json, sys
import numpy as np
from simulators.grasp import GraspTask
cases = json.loads(sys.argv[1])
task = GraspTask()
out = []
for z, env in cases:
    rec = task.run_episode(np.array(z), env)
    out.append([rec.cost, rec.outcome.object_bottom, rec.outcome.steps])
print(json.dumps(out))
"""


def test_rollouts_are_deterministic_across_history_and_processes(task):
    rng = np.random.default_rng(11)
    envs = [task.sample_generated(np.random.default_rng([7, i])) for i in range(2)]
    envs += [task.sample_real(np.random.default_rng([8, i])) for i in range(2)]
    cases = [(list(rng.standard_normal(LATENT_DIM)), env) for env in envs]
    here = {}
    for z, env in reversed(cases):
        task.rollout(np.ones(LATENT_DIM) * 0.3, envs[0])  # unrelated history in between
        rec = task.run_episode(np.array(z), env)
        here[json.dumps(env, sort_keys=True)] = [
            rec.cost,
            rec.outcome.object_bottom,
            rec.outcome.steps,
        ]
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(cases)],
        capture_output=True,
        text=True,
        cwd=REPO,
        # another BLAS kernel (OpenBLAS's generic SSE3 one): the network's sums differ in their
        # last bits, the grasps and outcomes must not
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "OPENBLAS_CORETYPE": "Prescott"},
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    fresh = json.loads(proc.stdout.strip().splitlines()[-1])
    for (_, env), values in zip(cases, fresh, strict=True):
        assert here[json.dumps(env, sort_keys=True)] == values  # bit for bit (floats via JSON)


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:  # resident pages (Linux, as CI)
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_a_full_scene_is_replaced_and_rollouts_do_not_change(monkeypatch):
    """PyBullet frees an object's shapes only with its client: a scene holds at most
    SHAPE_BUDGET objects' shapes and is then replaced, the outcomes unchanged."""
    envs = [GraspTask().sample_real(np.random.default_rng([31, i])) for i in range(5)]
    z = np.full(LATENT_DIM, 0.2)
    roomy = GraspTask()
    expected = [roomy.run_episode(z, env).outcome for env in envs]
    roomy.close()
    monkeypatch.setattr(scene_module, "SHAPE_BUDGET", 2)
    task = GraspTask()
    scenes = []
    for env, outcome in zip(envs + envs[::-1], expected + expected[::-1], strict=True):
        assert task.run_episode(z, env).outcome == outcome
        assert task._scene.n_shapes <= 2
        if not scenes or task._scene is not scenes[-1]:
            scenes.append(task._scene)
    assert len(scenes) >= 4  # ten objects placed, two per scene at most
    task.close()


def test_rebuilt_objects_do_not_grow_the_process_memory(monkeypatch):
    """Each object placed in a new scene builds its shapes again: their memory must be freed
    with the scene (measured: a visual shape built from a vertex list leaked ~1 MB a mug, one
    read from a new path for every scene ~0.2 MB)."""
    monkeypatch.setattr(scene_module, "SHAPE_BUDGET", 1)
    task = GraspTask()
    envs = [task.sample_real(np.random.default_rng([32, i])) for i in range(3)]
    z = np.zeros(LATENT_DIM)
    for env in envs:  # warm: the mugs' geometries and observations are cached
        task.rollout(z, env)
    before = _rss_mb()
    for _ in range(40):  # 120 scenes, 120 objects' shapes built and dropped
        for env in envs:
            task.rollout(z, env)
    assert _rss_mb() - before < 8.0
    task.close()


def test_evaluate_on_worker_processes_equals_serial(task):
    """Determinism across workers: the pipeline's process pool gives the serial costs."""
    from pac_certify.executors import make_executor
    from simulators import RegisteredTask

    envs = [task.sample_real(np.random.default_rng([9, i])) for i in range(4)]
    zs = np.random.default_rng(3).standard_normal((2, LATENT_DIM))
    serial = task.evaluate(zs, envs)
    factory = RegisteredTask.of("grasp", {})
    with make_executor("process", workers=2) as executor:
        parts = dict(executor.map(_evaluate_one, [(factory, zs, [e]) for e in envs]))
    pooled = np.stack([parts[j][:, 0] for j in range(len(envs))], axis=1)
    assert np.array_equal(pooled, serial)


def _evaluate_one(args):
    from pac_certify.executors import cached_task

    factory, zs, envs = args
    return cached_task(factory).evaluate(zs, envs)


def test_user_meshes_as_the_real_set(tmp_path):
    export_mugs(tmp_path / "mine", 2)
    t = GraspTask(real="meshes", mesh_folder=str(tmp_path / "mine"), cache_dir=str(tmp_path))
    try:
        env = t.sample_real(np.random.default_rng(0))
        assert env["object"]["kind"] == "mesh"
        z = np.zeros(LATENT_DIM)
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
    with pytest.raises(InvalidInputError, match="robot"):
        GraspTask(robot="gantry")


def test_the_planners_family_holds_good_and_bad_pinches(task):
    """The teacher's family of grasps: the pad halfway from the inner wall to the axis, 2.5 cm
    deep, lifts every cylinder; one 5 % of the way (on the rim of a thick wall) fails on some.
    Which members work is left to ES, so the family must hold both."""
    scene = task._scene_()
    outcomes = {"good": [], "bad": []}
    for i in range(8):
        env = task.sample_generated(np.random.default_rng([12, i]))
        o, p = env["object"], env["pose"]
        dims = {k: o[k] for k in ("inner_radius", "outer_radius", "height")}
        for name, inside in (("good", 0.5), ("bad", 0.05)):
            scene.place_object(f"planner{i}", task.geometry(o), p["x"], p["y"], p["yaw"])
            u = planner_latent(angle=float(i), inside=inside, depth=0.025)  # any angle
            grasp = Grasp(*planner_grasp(dims, u).world(p["x"], p["y"]))
            outcomes[name].append(scene.execute(grasp, o["height"]).success)
    assert all(outcomes["good"]), outcomes
    assert not all(outcomes["bad"]), outcomes


def test_presets_use_schema_keys_and_the_requested_sizes(task):
    from pac_certify.config import resolve_config

    presets = task.presets()
    assert set(presets) == {"smoke", "demo", "laptop", "paper"}
    for name in presets:
        config = resolve_config({"task": "grasp", "preset": name}, presets=presets)
        assert config.get("prior.policy") == "gaussian", name
        assert config.get("es.sigma") == ES_SETTINGS["sigma"]  # around the latent prior's mean
        total = config.get("certify.delta") + config.get("certify.delta_prime")
        assert total == pytest.approx(0.05 if name == "smoke" else 0.01), name
    assert presets["laptop"]["real"]["n_envs"] == 500
    assert (presets["paper"]["prior"]["m"], presets["paper"]["prior"]["l"]) == (50, 50)
    assert presets["paper"]["real"]["n_envs"] == 500
    assert presets["paper"]["execution"]["backend"] == "dask"
    # seeds whose mugs were studied (102) or whose certificate was seen before the preset
    # changed (103) are retired; the certified draws are independent of every choice made
    seeds = [presets[name]["real"]["seed"] for name in ("demo", "laptop", "paper")]
    assert len(set(seeds)) == 3, seeds
    assert not set(seeds) & {102, 103}, seeds


def test_episode_settings_are_validated_by_construction():
    s = EpisodeSettings()
    assert s.steps(s.hold_time) == round(s.hold_time / s.time_step)
