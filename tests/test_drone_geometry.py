"""Drone geometry against independent formulas: closed forms, scipy frames, brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from simulators.drone.geometry import (
    clip_line_to_box,
    point_line_distance,
    quaternion_to_matrix,
    ray_cylinder,
    ray_prism,
    ray_tunnel,
    segment_line_distance,
)


def _random_quaternions(rng, n):
    q = rng.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _upright_hit(o, d, cx, cy, r):
    """First t > 0 where the ray meets the vertical cylinder x² + y² = r² about (cx, cy):
    via the distance h from the centre to the ray's 2-D line (a different route from the
    quadratic the code solves)."""
    d2 = np.array([d[0], d[1]])
    speed = math.hypot(*d2)
    if speed == 0.0:
        return math.inf
    u = d2 / speed
    w = np.array([cx - o[0], cy - o[1]])
    along = w @ u
    h = abs(w[0] * u[1] - w[1] * u[0])
    if h > r:
        return math.inf
    half = math.sqrt(r * r - h * h)
    for s in (along - half, along + half):
        if s > 0:
            return s / speed
    return math.inf


def test_quaternion_matrix_matches_scipy():
    rng = np.random.default_rng(0)
    q = _random_quaternions(rng, 200)
    np.testing.assert_allclose(
        quaternion_to_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-14
    )


def test_ray_upright_cylinder_known_values():
    # drone at the start, looking straight at a post 5 m ahead
    t = ray_cylinder(
        np.array([0.0, 0.0, 2.0]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 5.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.3,
    )
    assert t == pytest.approx(4.7, abs=1e-14)
    # off-centre by 0.2 m: 5 − √(0.3² − 0.2²)
    t = ray_cylinder(
        np.array([0.2, 0.0, 2.0]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 5.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.3,
    )
    assert t == pytest.approx(5.0 - math.sqrt(0.05), abs=1e-14)
    # passing 0.31 m from the axis: a miss
    assert (
        ray_cylinder(
            np.array([0.31, 0.0, 2.0]),
            np.array([0.0, 1.0, 0.0]),
            np.array([0.0, 5.0, 0.0]),
            np.array([0.0, 0.0, 1.0]),
            0.3,
        )
        == math.inf
    )


def test_ray_upright_cylinder_closed_form_random():
    rng = np.random.default_rng(1)
    axis = np.array([0.0, 0.0, 1.0])
    for _ in range(500):
        o = rng.uniform(-3, 3, 3)
        target = rng.uniform(-1, 1, 3)
        d = target - o + rng.normal(0, 0.3, 3)
        cx, cy, r = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.05, 0.5)
        if math.hypot(o[0] - cx, o[1] - cy) <= r:
            continue
        got = ray_cylinder(o, d, np.array([cx, cy, 7.0]), axis, r)
        want = _upright_hit(o, d, cx, cy, r)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12) or got == want == math.inf


def test_ray_tilted_cylinder_via_frame_transform():
    """Rotate each problem with scipy into the frame where the axis is z, then solve upright."""
    rng = np.random.default_rng(2)
    hits = 0
    for q in _random_quaternions(rng, 400):
        rot = Rotation.from_quat(q)
        centre = rng.uniform(-2, 2, 3)
        axis = rot.apply([0.0, 0.0, 1.0])
        r = rng.uniform(0.05, 0.4)
        o = centre + rng.uniform(-4, 4, 3)
        d = centre + rng.normal(0, 0.5, 3) - o
        local_o = rot.inv().apply(o - centre)
        local_d = rot.inv().apply(d)
        if math.hypot(local_o[0], local_o[1]) <= r:
            continue
        want = _upright_hit(local_o, local_d, 0.0, 0.0, r)
        got = ray_cylinder(o, d, centre, axis, r)
        hits += math.isfinite(want)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12) or got == want == math.inf
    assert hits > 100


def _first_entry(inside, t_max=30.0, steps=30001):
    """Brute force: the first t on a fine grid where ``inside(t)`` holds, refined by bisection."""
    ts = np.linspace(0.0, t_max, steps)
    flags = inside(ts)
    if not flags.any():
        return math.inf
    k = int(np.argmax(flags))
    if k == 0:
        return 0.0
    lo, hi = ts[k - 1], ts[k]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if inside(np.array([mid]))[0]:
            hi = mid
        else:
            lo = mid
    return hi


def test_ray_tilted_cylinder_brute_force():
    rng = np.random.default_rng(3)
    for q in _random_quaternions(rng, 60):
        axis = Rotation.from_quat(q).apply([0.0, 0.0, 1.0])
        centre, r = rng.uniform(-1, 1, 3), rng.uniform(0.05, 0.4)
        o = centre + rng.uniform(-5, 5, 3)
        d = centre + rng.normal(0, 0.4, 3) - o
        d /= np.linalg.norm(d)

        def inside(t, o=o, d=d, centre=centre, axis=axis, r=r):
            p = o + t[:, None] * d - centre
            return np.linalg.norm(np.cross(p, axis), axis=1) <= r

        if inside(np.array([0.0]))[0]:
            continue
        want = _first_entry(inside)
        got = ray_cylinder(o, d, centre, axis, r)
        assert got == pytest.approx(want, abs=1e-9) or got == want == math.inf


def test_ray_prism_brute_force():
    """Regular n-gon prism: inside iff n_k·q ≤ apothem for every face normal n_k (in the
    frame where the axis is z and face 0's normal is x), marched along the ray."""
    rng = np.random.default_rng(4)
    n_f = 16
    normals = np.stack(
        [np.cos(2 * np.pi * np.arange(n_f) / n_f), np.sin(2 * np.pi * np.arange(n_f) / n_f)], 1
    )
    hits = 0
    for q in _random_quaternions(rng, 80):
        rot = Rotation.from_quat(q)
        centre, apothem = rng.uniform(-1, 1, 3), rng.uniform(0.05, 0.4)
        o = centre + rng.uniform(-5, 5, 3)
        d = centre + rng.normal(0, 0.25, 3) - o
        d /= np.linalg.norm(d)

        def inside(t, o=o, d=d, centre=centre, rot=rot, apothem=apothem):
            local = rot.inv().apply(o + t[:, None] * d - centre)
            return (local[:, :2] @ normals.T).max(axis=1) <= apothem

        if inside(np.array([0.0]))[0]:
            continue
        want = _first_entry(inside)
        got = ray_prism(o, d, centre, rot.as_matrix(), apothem, n_f)
        hits += math.isfinite(want)
        assert got == pytest.approx(want, abs=1e-9) or got == want == math.inf
    assert hits > 35


def test_ray_prism_lies_between_inscribed_and_circumscribed_cylinders():
    rng = np.random.default_rng(5)
    n_f = 16
    for q in _random_quaternions(rng, 300):
        m = quaternion_to_matrix(q)
        centre, apothem = rng.uniform(-1, 1, 3), rng.uniform(0.05, 0.4)
        o = centre + rng.uniform(-5, 5, 3)
        d = centre + rng.normal(0, 0.3, 3) - o
        circum = apothem / math.cos(math.pi / n_f)
        t_out = ray_cylinder(o, d, centre, m[:, 2], circum)
        if not math.isfinite(t_out) or ray_cylinder(o, 0 * d, centre, m[:, 2], circum) < 0:
            continue
        t_in = ray_cylinder(o, d, centre, m[:, 2], apothem)
        t = ray_prism(o, d, centre, m, apothem, n_f)
        assert t >= t_out - 1e-12
        if math.isfinite(t_in):
            assert t <= t_in + 1e-12


def test_ray_tunnel_walls_floor_ceiling():
    o = np.array([0.0, 0.0, 2.0])
    assert ray_tunnel(o, np.array([1.0, 1.0, 0.0]), 5.0, 4.0) == pytest.approx(5.0)
    assert ray_tunnel(o, np.array([-0.5, 1.0, 0.0]), 5.0, 4.0) == pytest.approx(10.0)
    assert ray_tunnel(o, np.array([0.0, 1.0, 0.5]), 5.0, 4.0) == pytest.approx(4.0)
    assert ray_tunnel(o, np.array([0.0, 1.0, -0.25]), 5.0, 4.0) == pytest.approx(8.0)
    assert ray_tunnel(o, np.array([0.0, 1.0, 0.0]), 5.0, 4.0) == math.inf
    # the nearest of a wall and the ceiling
    assert ray_tunnel(o, np.array([1.0, 1.0, 1.0]), 5.0, 4.0) == pytest.approx(2.0)
    rng = np.random.default_rng(6)
    for _ in range(200):
        p = np.array([rng.uniform(-4.5, 4.5), 0.0, rng.uniform(0.5, 3.5)])
        d = np.array([rng.uniform(-2, 2), 1.0, rng.uniform(-2, 2)])
        t = ray_tunnel(p, d, 5.0, 4.0)
        hit = p + t * d
        on_face = (
            math.isclose(abs(hit[0]), 5.0, abs_tol=1e-9)
            or min(abs(hit[2]), abs(hit[2] - 4.0)) < 1e-9
        )
        assert on_face
        before = p + 0.999999 * t * d
        assert abs(before[0]) < 5.0
        assert 0.0 < before[2] < 4.0


def test_segment_line_distance_dense_sampling():
    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 1.0, 20001)
    for q in _random_quaternions(rng, 300):
        axis = Rotation.from_quat(q).apply([0.0, 0.0, 1.0])
        centre = rng.uniform(-1, 1, 3)
        p0, p1 = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
        pts = p0 + s[:, None] * (p1 - p0)
        sampled = np.linalg.norm(np.cross(pts - centre, axis), axis=1).min()
        got = segment_line_distance(p0, p1, centre, axis)
        step = np.linalg.norm(p1 - p0) / 20000
        assert got <= sampled + 1e-12
        assert got >= sampled - step
    # a point-like segment is the point-line distance
    p = np.array([1.0, 2.0, 3.0])
    a = np.array([0.0, 0.0, 1.0])
    assert segment_line_distance(p, p, np.zeros(3), a) == pytest.approx(math.hypot(1.0, 2.0))
    assert point_line_distance(p, np.zeros(3), a) == pytest.approx(math.hypot(1.0, 2.0))


def test_clip_line_to_box_dense_sampling():
    rng = np.random.default_rng(8)
    low, high = np.array([-5.0, -2.0, -0.5]), np.array([5.0, 30.0, 4.5])
    s = np.linspace(-80, 80, 160001)
    for q in _random_quaternions(rng, 100):
        axis = Rotation.from_quat(q).apply([0.0, 0.0, 1.0])
        centre = rng.uniform([-6, -3, -1], [6, 31, 5])
        s_lo, s_hi = clip_line_to_box(centre, axis, low, high)
        pts = centre + s[:, None] * axis
        inside = ((pts >= low) & (pts <= high)).all(axis=1)
        if not inside.any():
            assert s_lo > s_hi - 2e-3
            continue
        assert s[inside].min() == pytest.approx(s_lo, abs=2e-3)
        assert s[inside].max() == pytest.approx(s_hi, abs=2e-3)
