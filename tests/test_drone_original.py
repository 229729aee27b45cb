"""The original code's drone world, rebuilt (``simulators.drone.original``): its geometry facts,
what the camera sees against TinyRenderer and an independent ray caster, collisions against
Bullet, the policy against an independent forward pass, compiled against interpreted."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import _env
from numpy.lib.stride_tricks import sliding_window_view
from scipy.spatial.transform import Rotation

from simulators.drone._jit import njit
from simulators.drone.collide import (
    HULL,
    SIDE_PLANES,
    TOUCH,
    gjk_distance,
    waypoint_collides,
)
from simulators.drone.envs import (
    BOX_CORES,
    build_scenes,
    parse_environment,
    sample_environment,
)
from simulators.drone.episode import costs_from_outcome, run_rollouts
from simulators.drone.meshes import DRONE_HULL_XY, cylinder_visual_mesh
from simulators.drone.policy import C1B, C1W, C2B, C2W, F1B, F1W, F2B, F2W, N_PARAMS, SHAPES, act
from simulators.drone.primitives import build_library, quaternion_matrix
from simulators.drone.render import depth_image
from simulators.drone.world import CAMERA, FAR, IMAGE_SIZE, SKY_DEPTH, START


@pytest.fixture(scope="module")
def client():
    import pybullet

    cid = pybullet.connect(pybullet.DIRECT)
    yield pybullet, cid
    pybullet.disconnect(cid)


# --------------------------------------------------------------------------- geometry facts


def test_primitive_library_is_the_originals():
    lib = build_library()
    assert lib.trajectory.shape == (25, 21, 3)
    assert lib.n_waypoints == 20
    end = lib.end_offsets
    # primitive 5i + j ends near (0.94·dx_i, ~1.17, 0.94·dz_j); corners 0.94328 / 1.165625
    np.testing.assert_allclose(end[0], [-0.9432807, 1.165625, -0.9432807], atol=1e-6)
    np.testing.assert_allclose(end[24], [0.9432807, 1.165625, 0.9432807], atol=1e-6)
    np.testing.assert_allclose(end[12], [0.0, 1.1878125, 0.0], atol=1e-12)
    assert np.allclose(np.abs(end[:, [0, 2]]).max(), 0.94575, atol=1e-5)
    assert end[:, 1].min() == pytest.approx(1.165625)
    assert end[:, 1].max() == pytest.approx(1.1878125)
    # the first waypoint is the first of the 4,000 dense samples: y = 1.25/4000
    assert lib.trajectory[:, 0, 1] == pytest.approx(1.25 / 4000)
    # arc-length resampling: consecutive waypoints equally spaced to within one dense step
    gaps = np.linalg.norm(np.diff(lib.trajectory, axis=1), axis=2)
    assert (np.abs(gaps[:, :-1] - np.median(gaps[:, :-1], axis=1)[:, None]) < 2e-3).all()
    # z accelerations are 0 (the original's heading quirk); tilted waypoints, level at the end
    assert (lib.accelerations[:, :, 2] == 0).all()
    level = quaternion_matrix((0, 0, math.sin(math.pi / 8), math.cos(math.pi / 8)))
    assert np.allclose(lib.rotations[:, -1], level)
    assert not np.allclose(lib.rotations[0, 0], level)


def test_camera_pose_is_the_originals():
    # R·(0.12, 0.12, −0.09) with R the yaw π/4, looking along R·(1, 1, −0.11)
    np.testing.assert_allclose(CAMERA.offset, [0.0, 0.24 / math.sqrt(2), -0.09], atol=1e-12)
    pitch = math.degrees(math.atan2(-CAMERA.forward[2], CAMERA.forward[1]))
    assert pitch == pytest.approx(math.degrees(math.atan(0.11 / math.sqrt(2))), abs=1e-9)
    assert 4.4 < pitch < 4.5
    assert CAMERA.tan_half_fov == pytest.approx(math.tan(math.radians(65)))
    assert pytest.approx(999.0244, abs=1e-4) == SKY_DEPTH


def _hull_surface_points(n_edge: int = 40) -> np.ndarray:
    """Dense points on the drone hull's surface (side quads and caps), body frame."""
    xy, pts = DRONE_HULL_XY, []
    for a in range(32):
        b = (a + 1) % 32
        for u in np.linspace(0, 1, n_edge):
            for z in np.linspace(-0.05, 0.05, 9):
                pts.append([*(xy[a] * (1 - u) + xy[b] * u), z])
    grid = np.linspace(-0.3, 0.3, 41)
    for x in grid:
        for y in grid:
            pts += [[x, y, 0.05], [x, y, -0.05]]
    p = np.array(pts)
    return p[((p[:, :2] @ SIDE_PLANES[:, :2].T) <= SIDE_PLANES[:, 2] + 1e-12).all(axis=1)]


def _brute_cylinder_distance(world_points: np.ndarray, core: np.ndarray) -> float:
    w = world_points - core[:3]
    s = w @ core[3:6]
    rho = np.linalg.norm(w - s[:, None] * core[3:6], axis=1)
    d = np.hypot(np.maximum(rho - core[6], 0), np.maximum(np.abs(s) - core[7], 0))
    return float(d.min())


def test_sampled_environments_are_the_originals():
    surface = _hull_surface_points() @ quaternion_matrix(
        (0, 0, math.sin(math.pi / 8), math.cos(math.pi / 8))
    ).T + np.array(START)
    for n_obstacles in (10, 23, 30):
        for i in range(10):
            env = sample_environment(np.random.default_rng([1, n_obstacles, i]), n_obstacles)
            assert json.loads(json.dumps(env)) == env
            r = np.array(env["radii"])
            c = np.array(env["centres"])
            q = np.array(env["quaternions"])
            assert len(r) == n_obstacles - 3  # the ceiling and the two walls are counted
            assert ((r >= 0.05) & (r <= 0.3)).all()
            assert (c[:, 2] == 0).all()
            assert (np.abs(c[:, 0]) <= 5).all()
            assert ((c[:, 1] >= 0) & (c[:, 1] <= 14)).all()
            assert (q[:, 1] == 0).all()
            assert np.allclose(np.linalg.norm(q, axis=1), 1)
            # start clearance: no obstacle within 1.25 m of the drone's body
            for core in parse_environment(env).cores:
                assert _brute_cylinder_distance(surface, core) - TOUCH >= 1.25 - 1e-9


# --------------------------------------------------------------------------- what is drawn


def _rays_from_pybullet(view, proj, n):
    mv = np.array(view).reshape(4, 4).T
    mp = np.array(proj).reshape(4, 4).T
    inv = np.linalg.inv(mp @ mv)
    u = -1 + 2 * np.arange(n) / n
    v = 1 - 2 * (np.arange(n) + 1) / n
    uu, vv = np.meshgrid(u, v)
    ndc = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size), np.ones(uu.size)], 1)
    far = ndc @ inv.T
    ndc[:, 2] = -1
    near = ndc @ inv.T
    far, near = far[:, :3] / far[:, 3:], near[:, :3] / near[:, 3:]
    return near, far - near


def _convex_hit(vertices, triangles, origin, direction):
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    offset = (normal * a).sum(1)
    num = origin @ normal.T - offset
    den = direction @ normal.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -num / den
    t_in = np.where(den < 0, t, -np.inf).max(1)
    t_out = np.where(den > 0, t, np.inf).min(1)
    return (t_in <= t_out) & (t_out > 0) & ~((den == 0) & (num > 0)).any(1)


def test_cylinder_mesh_is_what_tinyrenderer_draws(client):
    """High-zoom TinyRenderer masks of GEOM_CYLINDER visuals against the reproduced mesh:
    equal except on the mask's boundary pixels; a true cylinder differs by hundreds."""
    pybullet, cid = client
    rng = np.random.default_rng(0)
    n = 200
    round_mismatch = 0
    for radius in (0.05, 0.11, 0.2, 0.3):
        pybullet.resetSimulation(physicsClientId=cid)
        q = np.array([rng.standard_normal(), 0, rng.standard_normal(), 1.0])
        q /= np.linalg.norm(q)
        vis = pybullet.createVisualShape(
            pybullet.GEOM_CYLINDER, radius=radius, length=10, physicsClientId=cid
        )
        pybullet.createMultiBody(0, -1, vis, baseOrientation=q.tolist(), physicsClientId=cid)
        rot = quaternion_matrix(q)
        target = rot[:, 2] * rng.uniform(-4, 4)
        side = np.cross(rot[:, 2], rng.normal(size=3))
        eye = target + 1.2 * side / np.linalg.norm(side)  # looking across the axis
        view = pybullet.computeViewMatrix(eye.tolist(), target.tolist(), [0, 0, 1])
        proj = pybullet.computeProjectionMatrixFOV(20.0, 1.0, 0.01, 100)
        seg = pybullet.getCameraImage(
            n, n, view, proj, renderer=pybullet.ER_TINY_RENDERER, physicsClientId=cid
        )[4]
        drawn = np.asarray(seg).reshape(n, n) >= 0
        verts, tris = cylinder_visual_mesh(radius, 10.0)
        o, d = _rays_from_pybullet(view, proj, n)
        mine = _convex_hit(verts @ rot.T, tris, o, d).reshape(n, n)
        edge = np.zeros_like(mine)
        for axis in (0, 1):
            change = np.diff(mine, axis=axis) != 0
            lo = [slice(None)] * 2
            hi = [slice(None)] * 2
            lo[axis], hi[axis] = slice(None, -1), slice(1, None)
            edge[tuple(lo)] |= change
            edge[tuple(hi)] |= change
        assert drawn.sum() > 2000
        assert ((drawn != mine) & ~edge).sum() == 0
        assert (drawn != mine).sum() <= 3
        # the round cylinder would not do
        w = o - 0.0
        a = rot[:, 2]
        wp, dp = w - (w @ a)[:, None] * a, d - (d @ a)[:, None] * a
        qa, qb = (dp * dp).sum(1), (wp * dp).sum(1)
        disc = qb**2 - qa * ((wp * wp).sum(1) - radius**2)
        round_hit = (disc >= 0) & (-qb + np.sqrt(np.maximum(disc, 0)) > 0)
        round_mismatch += int((round_hit.reshape(n, n) != drawn).sum())
    assert round_mismatch > 100


def test_drone_hull_is_pybullets(client, tmp_path):
    pybullet, cid = client
    from simulators.drone.scene_pybullet import drone_urdf

    pybullet.resetSimulation(physicsClientId=cid)
    body = pybullet.loadURDF(drone_urdf(str(tmp_path)), useFixedBase=1, physicsClientId=cid)
    count, verts = pybullet.getMeshData(body, -1, physicsClientId=cid)
    assert count == 64
    got = np.array(sorted(map(tuple, np.round(verts, 9))))
    want = np.array(sorted(map(tuple, np.round(HULL, 9))))
    np.testing.assert_array_equal(got, want)


def _brute_depth(obstacles, eye):
    """Depth by brute force: every pixel's ray against every front-facing drawn triangle
    (Möller–Trumbore) and the tunnel's visible faces, written independently of the kernel."""
    rays = CAMERA.rays().reshape(-1, 3)
    depth = np.full(len(rays), np.inf)

    def plane(t, inside):
        hit = eye + t[:, None] * rays
        ok = inside(hit) & (t >= 0.01)
        return np.where(ok, t, np.inf)

    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, value, _lim in ((2, 0.0, None), (2, 4.0, 5.1), (0, -4.9, None), (0, 4.9, None)):
            t = (value - eye[axis]) / rays[:, axis]
            t = np.where(t > 0, t, np.inf)
            if axis == 2 and value == 0.0:
                t = plane(t, lambda h: (np.abs(h[:, 0]) <= 500) & (np.abs(h[:, 1]) <= 500))
            elif axis == 2:
                t = plane(t, lambda h: (np.abs(h[:, 0]) <= 5.1) & (h[:, 1] >= 0) & (h[:, 1] <= 14))
            else:
                t = plane(
                    t,
                    lambda h: (h[:, 1] >= 0) & (h[:, 1] <= 14) & (h[:, 2] >= 0) & (h[:, 2] <= 4),
                )
            depth = np.minimum(depth, t)
        for verts, tris in zip(obstacles.vertices, obstacles.triangles, strict=True):
            # Möller–Trumbore against every front-facing triangle, the nearest hit wins
            a, b, c = (verts[tris[:, k]] for k in range(3))
            e1, e2 = b - a, c - a
            front = (np.cross(e1, e2) @ eye - (np.cross(e1, e2) * a).sum(1)) > 0
            a, e1, e2 = a[front], e1[front], e2[front]
            if not len(a):
                continue
            p = np.cross(rays[:, None, :], e2[None])
            det = (p * e1[None]).sum(-1)
            s = eye[None, None, :] - a[None]
            u = (s * p).sum(-1) / det
            q = np.cross(s, e1[None])
            v = (q * rays[:, None, :]).sum(-1) / det
            t = (q * e2[None]).sum(-1) / det
            hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0.01)
            depth = np.minimum(depth, np.where(hit, t, np.inf).min(axis=1))
    return np.where(depth > 1000, SKY_DEPTH, depth).reshape(50, 50)


def test_depth_equals_an_independent_ray_caster():
    rng = np.random.default_rng(2)
    for i in range(6):
        env = parse_environment(sample_environment(np.random.default_rng([2, i]), 30))
        scene = build_scenes([env])
        for _ in range(3):
            body = np.array([rng.uniform(-3, 3), 1.17 * rng.integers(0, 11), rng.uniform(1, 3)])
            eye = body + CAMERA.offset
            got, _ = depth_image(scene, 0, eye)
            np.testing.assert_allclose(got, _brute_depth(env, eye), rtol=1e-12, atol=1e-12)


def test_floor_cull_changes_no_pixel():
    """Skipping the mesh spans below the floor gives the bits of drawing everything, over the
    cylinders' surface ids too (eyes low and high, where rows straddle the floor line)."""
    from simulators.drone import render

    rng = np.random.default_rng(4)
    n = IMAGE_SIZE
    cam, uv, poly = (
        np.empty((render._MAX_VERTS, 3)),
        np.empty((render._MAX_VERTS, 2)),
        np.empty(render._POLY_SHAPE),
    )
    for i in range(4):
        scene = build_scenes(
            [parse_environment(sample_environment(np.random.default_rng([4, i]), 30))]
        )
        for height in (0.03, 0.05, 0.3, 1.0, 2.5):
            eye = np.array([rng.uniform(-4, 4), rng.uniform(0, 12), height])
            got, got_winner = depth_image(scene, 0, eye)
            full, winner = np.empty((n, n)), np.empty((n, n), np.int64)
            render._tunnel_image(*eye, render._RX, render._RY, render._RZ, full, winner)
            for c in range(scene.cyl_start[1]):
                render._draw_cylinder(
                    eye, c, scene.face_start, scene.planes, scene.vert_start, scene.verts,
                    scene.tris, cam, uv, poly, full, winner, 4 + c, False,
                )  # fmt: skip
            sky = full > FAR
            full[sky], winner[sky] = SKY_DEPTH, -1
            assert full.tobytes() == got.tobytes()
            assert np.array_equal(winner, got_winner)


def test_cylinders_culled_out_of_view_draw_nothing():
    """``render._out_of_view``: every drawn-mesh vertex lies within the capsule it assumes
    (core + ``_MESH_REACH``), and a cylinder it culls draws no pixel when drawn alone; from
    eyes all over the tunnel it culls most of the cylinders that draw nothing."""
    from simulators.drone import render
    from simulators.drone.render import cylinder_depth

    rng = np.random.default_rng(12)
    culled = empty = 0
    alone = np.empty((IMAGE_SIZE, IMAGE_SIZE))
    for i in range(8):
        scene = build_scenes(
            [parse_environment(sample_environment(np.random.default_rng([12, i]), 30))]
        )
        for c in range(scene.cyl_start[1]):
            centre, axis, radius, half = np.split(scene.cores[c], [3, 6, 7])
            rel = scene.verts[scene.vert_start[c] : scene.vert_start[c + 1]] - centre
            along = rel @ axis
            radial = np.linalg.norm(rel - along[:, None] * axis, axis=1)
            assert (np.abs(along) <= half[0] + 0.002).all()
            assert (radial <= radius[0] + 0.003).all()
        for _ in range(6):
            eye = np.array([rng.uniform(-4.5, 4.5), rng.uniform(-1, 14), rng.uniform(0.05, 3.9)])
            for c in range(scene.cyl_start[1]):
                cylinder_depth(eye, c, scene.face_start, scene.planes, scene.vert_start,
                               scene.verts, scene.tris, alone)  # fmt: skip
                drawn = np.isfinite(alone).any()
                empty += not drawn
                if render._out_of_view(eye, scene.cores[c]):
                    culled += 1
                    assert not drawn
    assert culled > 0.8 * empty > 0


def _reference_depth(scene, eye):
    """Every front triangle drawn row by row over its whole bounding box, each row's span
    from the exact edge crossings (u_a + (v − v_a)(u_b − u_a)/(v_b − v_a)), no culling: what
    the kernel's division-free walk must reproduce bit for bit."""
    from simulators.drone import render

    n = IMAGE_SIZE
    half = n / 2.0
    out, winner = np.empty((n, n)), np.empty((n, n), np.int64)
    render._tunnel_image(*eye, render._RX, render._RY, render._RZ, out, winner)
    tan, near = CAMERA.tan_half_fov, 0.01
    for c in range(scene.cyl_start[1]):
        v0, v1 = scene.vert_start[c], scene.vert_start[c + 1]
        rel = scene.verts[v0:v1] - eye
        cam = [(r @ CAMERA.right, r @ CAMERA.up, r @ CAMERA.forward) for r in rel]
        for f in range(scene.face_start[c], scene.face_start[c + 1]):
            nx, ny, nz, d = scene.planes[f]
            num = d - (nx * eye[0] + ny * eye[1] + nz * eye[2])
            if not num < 0.0:
                continue
            poly = []
            for a in range(3):
                p, q = scene.tris[f, a] - v0, scene.tris[f, (a + 1) % 3] - v0
                (xa, ya, za), (xb, yb, zb) = cam[p], cam[q]
                if za >= near:
                    poly.append((xa / (za * tan), ya / (za * tan)))
                if (za - near) * (zb - near) < 0.0:
                    s = (near - za) / (zb - za)
                    poly.append(((xa + s * (xb - xa)) / (near * tan),
                                 (ya + s * (yb - ya)) / (near * tan)))  # fmt: skip
            for i in range(n):
                v = 1.0 - 2.0 * (i + 1.0) / n
                lo, hi = math.inf, -math.inf
                for a in range(len(poly)):
                    (ua, va), (ub, vb) = poly[a], poly[(a + 1) % len(poly)]
                    if len(poly) >= 3 and (va - v) * (vb - v) <= 0.0:
                        if va == vb:
                            lo, hi = min(lo, ua, ub), max(hi, ua, ub)
                        else:
                            u = ua + (v - va) * (ub - ua) / (vb - va)
                            lo, hi = min(lo, u), max(hi, u)
                if lo > hi:
                    continue
                for j in range(max(0, math.ceil((lo + 1.0) * half)),
                               min(n - 1, math.floor((hi + 1.0) * half)) + 1):  # fmt: skip
                    den = nx * render._RX[i, j] + ny * render._RY[i, j] + nz * render._RZ[i, j]
                    t = num / den if den < 0.0 else math.inf
                    if t < out[i, j]:
                        out[i, j], winner[i, j] = t, 4 + c
    sky = out > FAR
    out[sky], winner[sky] = SKY_DEPTH, -1
    return out, winner


def test_rasterizer_walk_equals_exact_rows():
    """The kernel (rows found without a division, rows below the floor clipped off, image-space
    culling) gives the bits of drawing every triangle row by row with exact crossings — eyes
    on rollout heights, low over the floor, and grazing the meshes (near-plane clipping)."""
    rng = np.random.default_rng(9)
    for i in range(3):
        scene = build_scenes(
            [parse_environment(sample_environment(np.random.default_rng([9, i]), 30))]
        )
        eyes = [np.array([rng.uniform(-4, 4), rng.uniform(0, 12), h]) for h in (0.05, 1.0, 2.0)]
        for _ in range(3):  # next to a mesh vertex: triangles cross the near plane
            eyes.append(scene.verts[rng.integers(len(scene.verts))] + rng.normal(0, 0.05, 3))
        for eye in eyes:
            got, got_winner = depth_image(scene, 0, eye)
            want, want_winner = _reference_depth(scene, eye)
            assert got.tobytes() == want.tobytes()
            assert np.array_equal(got_winner, want_winner)


def test_depth_is_what_tinyrenderer_sees(client):
    """The original scene in PyBullet: the same surface at every pixel except on a few
    boundary pixels, TinyRenderer's float32 depth within its precision."""
    pybullet, cid = client
    from simulators.drone.scene_pybullet import OriginalScene

    rng = np.random.default_rng(3)
    mismatched = images = 0
    for i in range(10):
        env = parse_environment(sample_environment(np.random.default_rng([3, i]), 30))
        scene = build_scenes([env])
        original = OriginalScene(pybullet, cid, env)
        for _ in range(3):
            body = np.array([rng.uniform(-3, 3), 1.17 * rng.integers(0, 11), rng.uniform(1, 3)])
            depth, surface = depth_image(scene, 0, body + CAMERA.offset)
            tr_depth, tr_surface = original.camera_image(body)
            mismatched += int((surface != tr_surface).sum())
            same = (surface == tr_surface) & (surface >= 0)
            assert np.abs(tr_depth - depth)[same].max() <= 1e-3 * depth[same].max()
            images += 1
    assert mismatched <= images  # at most ~one boundary pixel per image (measured: 1 in 60)


# --------------------------------------------------------------------------- collisions


def test_collisions_agree_with_bullet(client):
    pybullet, cid = client
    from simulators.drone.scene_pybullet import OriginalScene

    lib = build_library()
    rng = np.random.default_rng(4)
    decided = hits = 0
    for i in range(12):
        env = parse_environment(sample_environment(np.random.default_rng([4, i]), 30))
        original = OriginalScene(pybullet, cid, env)
        for _ in range(40):
            j = rng.integers(env.n)
            centre = env.centre[j] + rng.uniform(-4.5, 4.5) * env.rotation[j][:, 2]
            centre = centre + rng.normal(0, 0.3, 3)
            if not (0.1 < centre[2] < 3.9 and abs(centre[0]) < 4.6):
                continue
            rot = lib.rotations[rng.integers(25), rng.integers(20)]
            q = Rotation.from_matrix(rot).as_quat()
            original.pose_drone(centre, q)
            rot = quaternion_matrix(q)
            world = centre + HULL @ rot.T
            mine = waypoint_collides(world, centre, rot, env.cores, BOX_CORES, DRONE_HULL_XY,
                                     SIDE_PLANES)  # fmt: skip
            bullet = original.drone_distance(0.05)
            if abs(bullet) > 1e-5:
                assert mine == (bullet < 0), (i, centre, bullet)
                decided += 1
                hits += bool(mine)
            if 1e-5 < bullet < 0.05:
                cyl = min(gjk_distance(world, 0, c, -1.0, math.inf) for c in env.cores)
                box = min(gjk_distance(world, 1, b, -1.0, math.inf) for b in BOX_CORES)
                assert min(cyl, box) - TOUCH == pytest.approx(bullet, abs=1e-5)
    assert decided > 150
    assert 30 < hits < decided - 30


def test_gjk_distance_against_brute_force():
    surface = _hull_surface_points(60)
    rng = np.random.default_rng(5)
    for k in range(150):
        rot = Rotation.random(random_state=k).as_matrix()
        axis = rng.normal(size=3)
        core = np.array([*rng.normal(0, 0.4, 3), *(axis / np.linalg.norm(axis)),
                         rng.uniform(0.05, 0.3), 4.999])  # fmt: skip
        got = gjk_distance(HULL @ rot.T, 0, core, -1.0, math.inf)
        want = _brute_cylinder_distance(surface @ rot.T, core)
        if want > 1e-3:
            assert want - 2e-3 <= got <= want + 1e-10  # sampled: an upper bound, a little high
        else:
            assert got < 3e-3


# --------------------------------------------------------------------------- the policy


def _reference_scores(theta, depth):
    """The original network with sliding windows and einsum, and the filter by reshaping."""
    blocks, off = {}, 0
    for name, shape in SHAPES.items():
        size = int(np.prod(shape))
        blocks[name] = theta[off : off + size].reshape(shape)
        off += size

    def elu(z):
        return np.where(z > 0, z, np.expm1(np.minimum(z, 0)))

    win = sliding_window_view(depth, (4, 4))[::2, ::2]  # (24, 24, 4, 4)
    h1 = np.einsum("ijkl,ckl->cij", win, blocks["conv1_w"][:, 0])
    h1 = elu(h1 + blocks["conv1_b"][:, None, None])
    win2 = sliding_window_view(h1, (2, 2), axis=(1, 2))  # (2, 23, 23, 2, 2)
    h2 = elu(np.einsum("cijkl,ckl->ij", win2, blocks["conv2_w"][0]) + blocks["conv2_b"][0])
    h3 = elu(blocks["fc1_w"] @ h2.ravel() + blocks["fc1_b"])
    net = 1000 * np.tanh(blocks["fc2_w"] @ h3 + blocks["fc2_b"])
    crop = depth[9:34, 13:38].reshape(5, 5, 5, 5).mean(axis=(1, 3)).ravel()
    return net + crop


def test_policy_against_an_independent_forward_pass():
    from simulators.drone.policy import kernel_layout, policy_scores

    assert N_PARAMS == 13943
    rng = np.random.default_rng(6)
    for k in range(20):
        theta = rng.normal(0, 0.05 if k else 0.0, N_PARAMS)
        depth = rng.uniform(0.3, 30.0, (50, 50))
        depth[rng.uniform(size=(50, 50)) < 0.1] = SKY_DEPTH
        out = np.empty(25)
        weights = kernel_layout(theta)
        policy_scores(weights, depth, np.empty((2, 24, 24)), np.empty(529), np.empty(25), out)
        want = _reference_scores(theta, depth)
        np.testing.assert_allclose(out, want, rtol=1e-10, atol=1e-9)
        r, c = divmod(int(np.argmax(want)), 5)
        assert act(theta, depth) == abs(r - 4) + 5 * c


@njit
def _scores_summed_one_by_one(weights, depth, h1, h2, h3, out):
    """The forward pass as it was written before fc1 was vectorised: every sum one chain from
    its bias, terms in PyTorch's order (the bits ``policy_scores`` must keep)."""
    for ch in range(2):
        for i in range(24):
            for j in range(24):
                s = weights[C1B + ch]
                for a in range(4):
                    for b in range(4):
                        s += weights[C1W + 16 * ch + 4 * a + b] * depth[2 * i + a, 2 * j + b]
                h1[ch, i, j] = s if s >= 0.0 else math.expm1(s)
    for i in range(23):
        for j in range(23):
            s = weights[C2B]
            for ch in range(2):
                for a in range(2):
                    for b in range(2):
                        s += weights[C2W + 4 * ch + 2 * a + b] * h1[ch, i + a, j + b]
            h2[23 * i + j] = s if s >= 0.0 else math.expm1(s)
    for o in range(25):
        s = weights[F1B + o]
        for k in range(529):
            s += weights[F1W + 25 * k + o] * h2[k]
        h3[o] = s if s >= 0.0 else math.expm1(s)
    for r in range(5):
        for c in range(5):
            s = 0.0
            for a in range(5):
                for b in range(5):
                    s += depth[9 + 5 * r + a, 13 + 5 * c + b]
            out[5 * r + c] = s / 25.0
    for o in range(25):
        s = weights[F2B + o]
        for k in range(25):
            s += weights[F2W + 25 * o + k] * h3[k]
        out[o] = 1000.0 * math.tanh(s) + out[o]


def test_policy_scores_keep_the_bits_of_sums_one_by_one():
    """The vectorised forward pass against the plain one, bit for bit, on rendered images (D
    and D_gen, from rollouts) and random ones, for θ = 0, the base network, perturbations of
    it and random networks."""
    from simulators.drone.policy import kernel_layout, policy_scores
    from simulators.drone.weights import load_base

    rng = np.random.default_rng(14)
    envs = [parse_environment(sample_environment(np.random.default_rng([14, i]), 23 + i % 8))
            for i in range(40)]  # fmt: skip
    base = load_base(30).params
    out = run_rollouts(base[None, :], np.zeros(40, int), np.arange(40), build_scenes(envs),
                       record_depth=True)  # fmt: skip
    images = list(out["first_depth"])
    for _ in range(40):
        depth = rng.uniform(0.05, 40.0, (50, 50))
        depth[rng.uniform(size=(50, 50)) < rng.uniform()] = SKY_DEPTH
        images.append(depth)
    thetas = [np.zeros(N_PARAMS), base, base + 0.01 * rng.standard_normal(N_PARAMS)]
    thetas += [rng.normal(0, 0.1, N_PARAMS) for _ in range(3)]
    scratch = (np.empty((2, 24, 24)), np.empty(529), np.empty(25))
    for theta in thetas:
        weights = kernel_layout(theta)
        for depth in images:
            got, want = np.empty(25), np.empty(25)
            policy_scores(weights, depth, *scratch, got)
            _scores_summed_one_by_one(weights, depth, *scratch, want)
            assert got.tobytes() == want.tobytes()


def test_filter_policy_on_the_real_distribution():
    """θ = 0 is the original's DepthFilter alone; on D it survives most of the tunnel."""
    specs = [sample_environment(np.random.default_rng([7, i]), 23) for i in range(60)]
    envs = [parse_environment(spec) for spec in specs]
    scene = build_scenes(envs)
    out = run_rollouts(np.zeros((1, N_PARAMS)), np.zeros(60, int), np.arange(60), scene)
    cost = costs_from_outcome(out["step"], out["waypoint"], "primitives")
    assert 0.15 < cost.mean() < 0.45
    # batch invariance: one rollout alone gives the same outcome
    one = run_rollouts(np.zeros((1, N_PARAMS)), [0], [17], scene)
    assert one["step"][0] == out["step"][17]
    assert one["waypoint"][0] == out["waypoint"][17]
    waypoint_cost = costs_from_outcome(out["step"], out["waypoint"], "waypoints")
    assert ((waypoint_cost <= cost + 1e-12) | (out["step"] < 0)).all()


_CHILD = """
import json, sys, numpy as np
from simulators.drone._jit import JIT_ENABLED
from simulators.drone.envs import build_scenes, parse_environment, sample_environment
from simulators.drone.episode import run_rollouts
from simulators.drone.policy import N_PARAMS
env = parse_environment(sample_environment(np.random.default_rng(11), 23))
theta = np.random.default_rng(12).normal(0, 0.02, (1, N_PARAMS))
out = run_rollouts(theta, [0], [0], build_scenes([env]), horizon=3, record_depth=True)
print(json.dumps({"jit": JIT_ENABLED, "step": int(out["step"][0]), "way": int(out["waypoint"][0]),
                  "prims": out["primitives"][0].tolist(),
                  "depth": out["first_depth"][0].tobytes().hex()}))
"""


@pytest.mark.slow
def test_compiled_and_interpreted_kernels_agree_bit_for_bit():
    results = []
    for disable in ("", "1"):
        env = _env()
        env["PAC_CERTIFY_NO_JIT"] = disable
        proc = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                              env=env, timeout=900)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert results[0].pop("jit") is True
    assert results[1].pop("jit") is False
    assert results[0] == results[1]


def test_compiled_kernels_are_recompiled_when_a_module_they_call_changes(tmp_path):
    """numba's cache alone keeps a kernel compiled with the old version of a function it calls
    from another file; ``_jit.njit`` stamps the cache with the whole package's sources."""
    package = tmp_path / "kernels"
    package.mkdir()
    (package / "outer.py").write_text(
        "from simulators.drone._jit import njit\nfrom inner import value\n\n\n"
        "@njit\ndef outer(x):\n    return value(x)\n"
    )
    script = "import json; from outer import outer; print(json.dumps(outer(1.0)))"
    env = _env()
    env["PYTHONPATH"] = os.pathsep.join([str(package), env["PYTHONPATH"]])
    env["PAC_CERTIFY_NO_JIT"] = ""
    results = []
    for factor in (2.0, 3.0, 3.0):
        (package / "inner.py").write_text(
            f"from simulators.drone._jit import njit\n\n\n@njit\ndef value(x):\n"
            f"    return {factor} * x\n"
        )
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              env=env, cwd=package, timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        results.append(json.loads(proc.stdout))
    assert results == [2.0, 3.0, 3.0]
    assert list((package / "__pycache__").glob("outer.outer-*.nbi"))  # it was cached


def test_imitation_gradient_matches_finite_differences():
    """The base network's hand-written backprop against central differences of the loss."""
    from simulators.drone.imitation import _backward, _forward, _init

    rng = np.random.default_rng(8)
    theta = _init(rng)
    x = rng.uniform(0.5, 20.0, (3, 50, 50))
    f = rng.uniform(0.5, 20.0, (3, 25))
    y = np.array([3, 17, 24])
    temperature = 20.0

    def loss(th):
        scores, _ = _forward(th, x, f)
        z = scores / temperature
        z = z - z.max(axis=1, keepdims=True)
        return float((np.log(np.exp(z).sum(1)) - z[np.arange(3), y]).mean())

    scores, cache = _forward(theta, x, f)
    z = scores / temperature
    p = np.exp(z - z.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    p[np.arange(3), y] -= 1.0
    grad = _backward(theta, cache, p / (temperature * 3))
    for k in [*rng.choice(N_PARAMS, 40, replace=False).tolist(), 0, 33, 34, 42, 13942]:
        e = np.zeros(N_PARAMS)
        e[k] = 1e-6
        numeric = (loss(theta + e) - loss(theta - e)) / 2e-6
        assert numeric == pytest.approx(grad[k], rel=1e-4, abs=1e-8), k


def test_drone_paper_task_contract_and_smoke_run(tmp_path):
    import simulators

    task = simulators.make("drone")
    report = simulators.check_task(task, n_envs=3)
    assert report.policy_dim == 13943
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "pac_certify", "run", "--task", "drone", "--preset",
         "smoke", "--set", "prior.warm_start=true", "--out", str(out), "--backend", "serial",
         "--quiet"],
        capture_output=True, text=True, env=_env(), timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    cert = json.loads((out / "certificate.json").read_text())
    assert cert["provenance"]["prior_frozen_before_real_envs"] is True
    assert cert["bound"] >= cert["validation"]["emp_cost"]
    assert cert["validation"]["consistent"] is True
    # algorithm A started from the shipped base network, and the certificate says so
    (warm,) = cert["provenance"]["algorithm"]["warm_starts"]
    assert warm["sha256"] == task.warm_start({"n_obstacles": 30}).sha256
    assert "D_gen(N_O = 30) only" in warm["description"]


N_COST_ENVS = 200


@pytest.mark.slow
def test_costs_identical_to_the_pybullet_reference():
    """The same cost for every rollout on 200 seeded environments and three policies — the
    DepthFilter (θ = 0), a perturbed network, one biased towards a sideways primitive — and
    TinyRenderer never robustly seeing another surface than the analytic camera."""
    import simulators
    from simulators.drone.policy import F2B

    analytic = simulators.make("drone")
    pybullet = simulators.make("drone", backend="pybullet")
    try:
        envs = [
            analytic.sample_generated(np.random.default_rng([5, i]), n_obstacles=n)
            for i, n in enumerate([23, 30, 15, 23] * (N_COST_ENVS // 4))
        ]
        rng = np.random.default_rng(6)
        theta1 = 0.01 * rng.standard_normal(N_PARAMS)
        theta2 = theta1.copy()
        theta2[F2B + 10] += 0.5  # score index 10: primitive 2 (left)
        params = np.stack([np.zeros(N_PARAMS), theta1, theta2])
        want = analytic.evaluate(params, envs)
        got = pybullet.evaluate(params, envs)
        assert np.array_equal(got, want)
        assert pybullet._simulator.disagreements == 0
        assert len(np.unique(want)) >= 8
        assert (want.mean(axis=1) < 0.9).all()
    finally:
        pybullet.close()


def test_warm_start_is_the_shipped_base_network_trained_on_generated_envs_only(monkeypatch):
    import hashlib

    import simulators
    from simulators.drone import imitation
    from simulators.drone.train_base import base_path

    task = simulators.make("drone")
    warm = task.warm_start({"n_obstacles": 30})
    data = base_path(30).read_bytes()
    assert warm.sha256 == hashlib.sha256(data).hexdigest()
    assert warm.params.shape == (N_PARAMS,)
    assert np.abs(warm.params).max() > 0  # a trained network, not the filter's θ = 0
    # the certificate's account of algorithm A names the planner the recipe used
    assert "'planner': 'search'" in warm.description
    assert "depth-first search over primitive sequences" in warm.description
    # one base network per N_O of the generator sweep, each in the run's identity
    from simulators.drone.train_base import SWEEP_N_O

    assert task.fingerprint() == {
        f"drone/data/base_no{n}.npz": task.warm_start({"n_obstacles": n}).sha256 for n in SWEEP_N_O
    }
    assert task.warm_start({"n_obstacles": 17}) is None  # nothing shipped for that N_O
    # the recipe draws generated environments of its own N_O and nothing else
    drawn = []

    def recording(rng, n_obstacles):
        drawn.append(n_obstacles)
        return sample_environment(rng, n_obstacles)

    monkeypatch.setattr(imitation, "sample_environment", recording)
    monkeypatch.setattr(
        type(task), "sample_real", lambda *a: pytest.fail("a real environment was drawn")
    )
    config = imitation.ImitationConfig(n_obstacles=15, envs_per_round=2, rounds=1, epochs=1)
    theta, record = imitation.train_base_network(config, log=lambda m: None)
    assert drawn == [15, 15]
    assert theta.shape == (N_PARAMS,)
    assert record["history"][0]["states"] >= 2


def test_reduced_base_recipe_is_reproducible_bit_for_bit(tmp_path):
    from simulators.drone import imitation
    from simulators.drone.train_base import BASE_CONFIG, write_base

    # the shipped recipe's settings (cosine schedule, early stopping on D_gen validation envs)
    # with far fewer environments, rounds and epochs
    reduced = {**BASE_CONFIG, "envs_per_round": 3, "rounds": 2, "epochs": 2, "validation_envs": 3}
    config = imitation.ImitationConfig(n_obstacles=30, **reduced)
    assert config.lr_schedule == "cosine"
    runs = [imitation.train_base_network(config, log=lambda m: None) for _ in range(2)]
    (theta, record), (again, record_again) = runs
    assert np.array_equal(theta, again)
    assert record == record_again
    digests = [write_base(t, config, r, tmp_path / f"base{i}.npz") for i, (t, r) in enumerate(runs)]
    assert digests[0] == digests[1]
    # the kept network is the one of the lowest validation cost (on D_gen), the filter included
    assert record["selected"] == "filter" or record["selected"].startswith("round ")
    assert record["validation_cost"] <= min(row["validation_cost"] for row in record["history"])
    # the cosine schedule takes other steps than the constant rate
    constant = dataclasses.replace(config, lr_schedule="constant", validation_envs=0)
    other, _ = imitation.train_base_network(constant, log=lambda m: None)
    plain, _ = imitation.train_base_network(
        dataclasses.replace(config, validation_envs=0), log=lambda m: None
    )
    assert not np.array_equal(other, plain)
    from pac_certify import InvalidInputError

    for name in ("lr_schedule", "target", "planner"):
        with pytest.raises(InvalidInputError, match=name):
            imitation.ImitationConfig(**{name: "linear"})
