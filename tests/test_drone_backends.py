"""The analytic backend against the PyBullet reference: depth images, collisions, costs."""

from __future__ import annotations

import numpy as np
import pytest

from simulators.drone import DroneTask
from simulators.drone.geometry import point_line_distance

N_COST_ENVS = 200


@pytest.fixture(scope="module")
def pair():
    analytic, pybullet = DroneTask(), DroneTask(backend="pybullet")
    yield analytic, pybullet
    pybullet.close()


def _free_positions(task, env, rng, n):
    """Grid positions of the drone (as rollouts reach them) that are collision-free."""
    obstacles = task.parse(env)
    out = []
    while len(out) < n:
        p = np.array(
            [0.5 * rng.integers(-4, 5), 1.25 * rng.integers(0, 10), 2.0 + 0.5 * rng.integers(-2, 3)]
        )
        clear = point_line_distance(p, obstacles.centre, obstacles.axis) - obstacles.radius
        if (clear > task.world.drone_radius).all() and abs(p[0]) < 4.8 and 0.2 < p[2] < 3.8:
            out.append(p)
    return np.array(out)


def test_pybullet_projection_unprojects_to_the_camera_model_rays(pair):
    analytic, pybullet = pair
    scene = pybullet.scene(analytic.sample_real(np.random.default_rng(0)))
    from simulators.drone.camera import ray_directions

    model = ray_directions(analytic.world).reshape(-1, 3)
    for eye in ([0.0, 0.0, 2.0], [1.5, 6.25, 1.0]):
        rays = scene.unprojected_rays(np.array(eye))
        np.testing.assert_allclose(rays, model, rtol=1e-6, atol=1e-6)


def test_depth_images_agree(pair):
    """Policy input: identical to rounding. TinyRenderer's own depth: within 1e-3 m wherever
    its visibility is not decided by float32 rounding (the flagged pixels, a few %)."""
    analytic, pybullet = pair
    rng = np.random.default_rng(1)
    n_images = flagged = 0
    for i in range(40):
        env = analytic.sample_generated(np.random.default_rng([2, i]), n_obstacles=30)
        a_scene, p_scene = analytic.scene(env), pybullet.scene(env)
        eyes = _free_positions(analytic, env, rng, 3)
        zeros = np.zeros(len(eyes), dtype=np.intp)
        exact = a_scene.sense(zeros, eyes)
        np.testing.assert_allclose(p_scene.sense(zeros, eyes), exact, rtol=0, atol=1e-9)
        for eye, want in zip(eyes, exact, strict=True):
            raw, seg = p_scene.render_raw(eye)
            ambiguous = np.zeros(want.size, dtype=bool)
            ambiguous[p_scene._ambiguous(p_scene._view(eye), eye)] = True
            ambiguous = ambiguous.reshape(want.shape)
            assert np.abs(raw - want)[~ambiguous].max() <= 1e-3
            assert (seg[want < analytic.world.max_depth] >= 0).all() or ambiguous.any()
            flagged += int(ambiguous.sum())
            n_images += 1
    assert flagged / (n_images * 2500) < 0.1
    assert (exact < analytic.world.max_depth).any()


def test_collisions_agree_on_random_primitives(pair):
    analytic, pybullet = pair
    rng = np.random.default_rng(3)
    hits = 0
    for i in range(25):
        env = analytic.sample_generated(np.random.default_rng([4, i]), n_obstacles=30)
        a_scene, p_scene = analytic.scene(env), pybullet.scene(env)
        pos = _free_positions(analytic, env, rng, 20)
        prim = rng.integers(0, 25, len(pos))
        zeros = np.zeros(len(pos), dtype=np.intp)
        want = a_scene.collide(zeros, pos, prim)
        assert np.array_equal(p_scene.collide(zeros, pos, prim), want)
        hits += int((want >= 0).sum())
    assert hits > 50


def test_costs_identical_on_many_environments(pair):
    """The same cost for every rollout on 200 seeded environments and three policies: the
    initial one, a perturbed one, and one that favours flying straight (long episodes)."""
    analytic, pybullet = pair
    envs = [
        analytic.sample_generated(np.random.default_rng([5, i]), n_obstacles=n)
        for i, n in enumerate([23, 30, 15, 23] * (N_COST_ENVS // 4))
    ]
    theta = analytic.initial_params()
    rng = np.random.default_rng(6)
    params = np.stack([theta, theta + 0.03 * rng.standard_normal(theta.size), theta])
    analytic.policy.unpack(params[2])["fc2_b"][12] += 3.0  # primitive 12: dx = dz = 0
    want = analytic.evaluate(params, envs)
    got = pybullet.evaluate(params, envs)
    assert np.array_equal(got, want)
    assert want.mean(axis=1)[2] < want.mean(axis=1)[0]  # the straight flyer survives longer
    assert len(np.unique(want)) >= 8


def test_one_client_reset_per_environment_does_not_leak(pair):
    analytic, pybullet = pair
    env = analytic.sample_real(np.random.default_rng(7))
    sim = pybullet._simulator

    def rss_mb():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2**20

    eye = np.array([0.0, 0.0, 2.0])

    def use_once():
        scene = sim.scene(analytic.parse(env))
        scene.sense(np.zeros(1, np.intp), eye[None])
        scene.collide(np.zeros(1, np.intp), eye[None], np.array([12]))

    for _ in range(20):
        use_once()
    client = sim._client
    before = rss_mb()
    for _ in range(150):
        use_once()
    assert sim._client == client  # the same client, reused
    # removeBody + removeCollisionShape would leak ~0.1 MB per environment, and fresh vertex
    # lists handed to createVisualShape ~0.6 MB (see PyBulletSimulator.unit_prism)
    assert rss_mb() - before < 5.0


def _cyrus_beck_depth(task, env, eye):
    """Depth image by brute force: every pixel's ray against every obstacle's prism (clipped
    against all 16 faces in the obstacle's frame) and the four tunnel planes."""
    from simulators.drone.camera import ray_directions
    from simulators.drone.geometry import quaternion_to_matrix

    world = task.world
    rays = ray_directions(world).reshape(-1, 3)
    n_f = world.n_facets
    ang = 2 * np.pi * np.arange(n_f) / n_f
    depth = np.full(len(rays), world.max_depth)
    for plane_axis, offset in ((0, 5.0), (0, -5.0), (2, 0.0), (2, 4.0)):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (offset - eye[plane_axis]) / rays[:, plane_axis]
        depth = np.where(t > 0, np.minimum(depth, t), depth)
    for r, c, q in zip(env["radii"], env["centres"], env["quaternions"], strict=True):
        rot = quaternion_to_matrix(np.asarray(q, float) / np.linalg.norm(q))
        o = rot.T @ (eye - np.asarray(c))
        d = rays @ rot  # rows: Rᵀ d
        n_o = o[0] * np.cos(ang) + o[1] * np.sin(ang)  # (faces,)
        n_d = d[:, :1] * np.cos(ang) + d[:, 1:2] * np.sin(ang)  # (pixels, faces)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (r - n_o) / n_d
        t_in = np.where(n_d < 0, t, -np.inf).max(axis=1)
        t_out = np.where(n_d > 0, t, np.inf).min(axis=1)
        hit = (t_in <= t_out) & (t_in > 0)
        depth = np.where(hit, np.minimum(depth, t_in), depth)
    return depth.reshape(world.image_size, world.image_size)


def test_analytic_depth_equals_brute_force_ray_casting(pair):
    analytic, _ = pair
    rng = np.random.default_rng(9)
    for i in range(12):
        env = analytic.sample_generated(np.random.default_rng([10, i]), n_obstacles=30)
        eyes = _free_positions(analytic, env, rng, 3)
        got = analytic.scene(env).sense(np.zeros(len(eyes), np.intp), eyes)
        for eye, image in zip(eyes, got, strict=True):
            np.testing.assert_allclose(image, _cyrus_beck_depth(analytic, env, eye), atol=1e-9)
